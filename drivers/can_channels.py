"""A CAN channel of its own for every bench session on this host (python-can ``udp_multicast``).

``udp_multicast`` is a bus made of an IPv4 multicast group on UDP port 43113. Two bench
sessions on one host that use the same group hear each other's frames, and so do
sessions on *different* groups unless the socket is told otherwise: python-can binds
every bus to ``*:43113``, and Linux then delivers to it every group that any socket on
the host has joined (``IP_MULTICAST_ALL``, on by default). So isolation takes two parts:

1. a group no other live session uses — :func:`session_group` draws one at random from
   239.64.0.0/10 (22 bits; never the hand-given 239.74.163.0/24) and claims it with a
   lock file ``<tempdir>/pmsm-hil-can/<group>.lock`` held under ``flock`` for the life
   of the process. The kernel drops the lock when the process ends, however it ends,
   so the lock of a dead session is stale by construction: the next claimer takes it
   over (and :func:`claim_group` sweeps such files away);
2. :class:`drivers.can_link.CanLink` turns ``IP_MULTICAST_ALL`` off on its socket, so it
   receives only the group it joined.

What reaches the DUT process is the group itself, in its link spec
(``can:udp_multicast:239.x.y.z``, :func:`drivers.registry.open_child_link`).

A channel given by hand (a bench file's ``[link] channel`` of a board, a test's fixed
group) is used as given; ``"auto"``, ``""`` and the old fixed default ``239.74.163.2``
mean "a group of this session's own".
"""

from __future__ import annotations

import ipaddress
import logging
import os
import secrets
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

log = logging.getLogger(__name__)

#: channel values that ask for a group of the session's own
AUTO = "auto"
LEGACY_DEFAULT_GROUP = "239.74.163.2"
OWN_GROUP_CHANNELS = frozenset({AUTO, "", LEGACY_DEFAULT_GROUP})
#: where session groups are drawn from, and the /24 of hand-given groups they avoid
SESSION_NET = ipaddress.IPv4Network("239.64.0.0/10")
HAND_GIVEN_NET = ipaddress.IPv4Network("239.74.163.0/24")
LOCK_DIR_NAME = "pmsm-hil-can"
_TRIES = 64
_SWEEP_MAX = 256


def lock_dir() -> Path:
    return Path(tempfile.gettempdir()) / LOCK_DIR_NAME


def wants_own_group(interface: str, channel: str | None) -> bool:
    """True when a spawned DUT's CAN channel should be a group of the session's own."""
    return interface == "udp_multicast" and (channel or "") in OWN_GROUP_CHANNELS


@dataclass
class ChannelClaim:
    """A multicast group this process holds; ``release`` (idempotent) gives it back."""

    group: str
    path: Path | None = None
    _fd: int | None = field(default=None, repr=False)

    def release(self) -> None:
        fd, self._fd = self._fd, None
        if fd is None:
            return
        try:
            if self.path is not None and _same_file(fd, self.path):
                os.unlink(self.path)          # still ours (we hold the lock): remove it
        except OSError:
            pass
        finally:
            os.close(fd)                      # closing drops the flock

    def forget(self) -> None:
        """Drop this process's copy of the lock without giving the group up (a forked
        child: the parent still holds the group)."""
        fd, self._fd = self._fd, None
        if fd is not None:
            try:
                os.close(fd)
            except OSError:
                pass

    @property
    def held(self) -> bool:
        return self._fd is not None


def _fcntl():
    try:
        import fcntl
        return fcntl
    except ImportError:                       # not POSIX: random groups without locks
        return None


def _same_file(fd: int, path: Path) -> bool:
    try:
        a, b = os.fstat(fd), os.stat(path)
    except OSError:
        return False
    return (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)


def _try_lock(path: Path):
    """Open ``path`` and take its flock without waiting: the fd, or None (held by a live
    process). Raises OSError when the folder is unusable."""
    fcntl = _fcntl()
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    if not _same_file(fd, path):              # unlinked by its releaser meanwhile: not a claim
        os.close(fd)
        return None
    return fd


def _draw_group(rng) -> str:
    while True:
        addr = SESSION_NET[rng(SESSION_NET.num_addresses)]
        if addr not in HAND_GIVEN_NET and int(addr) & 0xFF not in (0, 255):
            return str(addr)


def _sweep(folder: Path) -> None:
    """Remove lock files whose owner has died (their flock is free)."""
    try:
        names = sorted(os.listdir(folder))[:_SWEEP_MAX]
    except OSError:
        return
    for name in names:
        if not name.endswith(".lock"):
            continue
        path = folder / name
        try:
            fd = _try_lock(path)
        except OSError:
            continue
        if fd is not None:
            try:
                os.unlink(path)
            except OSError:
                pass
            os.close(fd)


def claim_group(rng=secrets.randbelow) -> ChannelClaim:
    """Draw a multicast group and claim it for this process (see the module docstring).

    Without a usable lock folder (or off POSIX) the group is only random: a collision
    is then about one in four million per pair of live sessions, and
    :class:`~drivers.can_link.CanLink` still counts any frame of another session.
    """
    folder = lock_dir()
    if _fcntl() is not None:
        try:
            folder.mkdir(mode=0o777, exist_ok=True)
            if folder.stat().st_uid == os.getuid():
                os.chmod(folder, 0o1777)          # shared by every user, like /tmp
            _sweep(folder)
            for _ in range(_TRIES):
                group = _draw_group(rng)
                path = folder / f"{group}.lock"
                fd = _try_lock(path)
                if fd is None:
                    continue                      # a live session has it: draw again
                os.ftruncate(fd, 0)
                os.write(fd, f"{os.getpid()}\n".encode())
                return ChannelClaim(group, path, fd)
            log.warning("no free CAN multicast group after %d draws in %s; using an "
                        "unclaimed one", _TRIES, folder)
        except OSError as err:
            log.warning("cannot claim a CAN multicast group in %s (%s); using a random "
                        "unclaimed one", folder, err)
    return ChannelClaim(_draw_group(rng))


#: this process's groups: (pid, tag) → claim; released when the process exits
_SESSION: dict[tuple, ChannelClaim] = {}


def session_group(tag=None) -> str:
    """The group of this session (this process; ``tag``: e.g. an xdist worker index, so
    that callers in one process can still ask for separate groups). Claimed on first use,
    held until the process exits (the kernel drops the lock if it is killed)."""
    key = (os.getpid(), tag)
    claim = _SESSION.get(key)
    if claim is None:
        if not _SESSION:
            import atexit
            atexit.register(release_session_groups)
        for inherited in [k for k in _SESSION if k[0] != key[0]]:
            _SESSION.pop(inherited).forget()   # the parent's claim, copied by fork
        claim = _SESSION[key] = claim_group()
    return claim.group


def release_session_groups() -> None:
    for key in [k for k in _SESSION if k[0] == os.getpid()]:
        _SESSION.pop(key).release()


def child_channel(interface: str, channel: str | None) -> str:
    """The channel a DUT process this bench starts is to use: the session's own group
    where one is wanted (:func:`wants_own_group`), else the channel as given."""
    return session_group() if wants_own_group(interface, channel) else str(channel)


def held_groups() -> dict[str, int | None]:
    """Groups claimed by live sessions on this host → the pid in the lock file (for tests
    and for people: which sessions are on which group)."""
    out: dict[str, int | None] = {}
    folder = lock_dir()
    try:
        names = os.listdir(folder)
    except OSError:
        return out
    fcntl = _fcntl()
    for name in names:
        if not name.endswith(".lock") or fcntl is None:
            continue
        path = folder / name
        try:
            with open(path, "rb") as fh:
                try:
                    fcntl.flock(fh.fileno(), fcntl.LOCK_SH | fcntl.LOCK_NB)
                except OSError:
                    text = fh.read().decode(errors="replace").strip()
                    out[name[:-len(".lock")]] = int(text) if text.isdigit() else None
                    continue
                # free: nobody holds it (stale), not a live group
        except OSError:
            continue
    return out
