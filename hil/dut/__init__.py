"""The DUT as a process on a link: start it, say HELLO, write and read back its settings
(protocol v2), stop it; and the CPU a real-time bench shares with it."""
