"""Serial transport over pyserial: any URL pyserial accepts (``/dev/ttyUSB0``,
``/dev/pts/N``, ``loop://``, ``socket://host:port``, ``rfc2217://…``).

Frames are COBS + CRC-16 (:mod:`drivers.framing`). Reading the master side of a
pty whose slave was closed raises EIO: that is how a vanished DUT looks, and it
becomes a :class:`~hil.errors.LinkError` naming the port.
"""

from __future__ import annotations

import os
import select
import time
import tty
from collections import deque

from drivers.errors import LinkError, require
from drivers.framing import DELIMITER, Deframer, decode_packet, encode_frame
from drivers.link import Link, give_way
from drivers.protocol import Message


#: most bytes taken per read (a 10 kHz period is 13–104 bytes each way)
READ_CHUNK = 65536


_pyserial = None


def _serial():
    """pyserial, imported once: looked up on every read and write (its exception types),
    an import per call cost ≈ 4 µs, 8 % of a lockstep E7 period."""
    global _pyserial
    if _pyserial is None:
        _pyserial = require("serial", "pyserial", "serial link")
    return _pyserial


class SerialLink(Link):
    """COBS/CRC frames over a pyserial port."""

    #: compiled loops may write whole periods of frames they framed themselves
    #: (:mod:`drivers.wire_kernels`) with :meth:`write_raw`
    takes_frame_bytes = True
    #: poll this long for bytes before blocking in select() (0: block at once); the
    #: descriptor must be non-blocking (ptys from :class:`PtyPair` and pyserial's are)
    spin_s = 0.0

    def __init__(self, url: str, baudrate: int = 3_000_000, role: str = "bench", port=None):
        super().__init__(role)
        self.name = f"serial:{url}"
        self.url = url
        self.baudrate = baudrate
        serial = _serial()
        if port is None:
            try:
                port = serial.serial_for_url(url, baudrate=baudrate, timeout=0,
                                             write_timeout=1.0)
            except (serial.SerialException, ValueError, OSError) as err:
                self._closed = True
                raise LinkError(f"cannot open serial port {url!r}: {err}. Check the bench "
                                "file's link.url (and that no other program holds the port)") \
                    from err
        self._port = port
        try:
            self._fileno = port.fileno()
        except (AttributeError, OSError, ValueError, Exception):  # loop:// has none
            self._fileno = None
        self._deframer = Deframer()
        self._pending: deque = deque()

    def _send(self, msg: Message) -> None:
        self.write_raw(encode_frame(msg))

    def _send_batch(self, msgs) -> None:
        self.write_raw(b"".join(encode_frame(m) for m in msgs))

    def write_raw(self, data: bytes) -> None:
        """Write bytes as they are (also used by fault-injection tests)."""
        serial = _serial()
        try:
            self._port.write(data)
        except (serial.SerialException, OSError) as err:
            raise LinkError(f"{self.name}: write failed: {err} (peer gone?)") from err

    def _recv_internal(self, timeout_s):
        # a frame may arrive in pieces (UARTs, USB adapters): keep reading until the
        # caller's deadline, not just until the first chunk
        deadline = None if timeout_s is None else time.perf_counter() + timeout_s
        while not self._pending:
            remaining = None if deadline is None else max(0.0, deadline - time.perf_counter())
            data = self._read_some(remaining)
            if not data:
                if deadline is None:
                    continue
                return None
            self._pending.extend(self._deframer.feed(data))
        return decode_packet(self._pending.popleft())

    # --- for compiled loops (dsp_sim/loop.py, the bench's compiled period path) ---
    @property
    def fileno(self) -> int | None:
        """The port's file descriptor (None for URL handlers without one)."""
        return self._fileno

    def take_buffered(self) -> bytes:
        """Bytes received but not yet taken by :meth:`recv`, re-framed as they came, and
        forgotten here: a compiled loop takes over the link's input from this point."""
        data = b"".join(p + DELIMITER for p in self._pending) + self._deframer.take()
        self._pending.clear()
        return data

    def holds_no_input(self) -> bool:
        """Nothing received and not yet taken by :meth:`recv`: a compiled reader may
        read the descriptor itself (the order of bytes stays the link's)."""
        return not self._pending and not self._deframer.pending_bytes

    def give_back(self, data: bytes) -> None:
        """Bytes a compiled reader took off the descriptor but leaves to :meth:`recv`
        (which then judges and counts them), in the order they came."""
        self._pending.extend(self._deframer.feed(data))

    def read_available(self, timeout_s) -> bytes:
        """Whatever bytes arrive within ``timeout_s`` (None: block until some do); b""
        on a timeout. Raises LinkError when the port is gone."""
        return self._read_some(timeout_s)

    def _read_some(self, timeout_s) -> bytes:
        """Whatever bytes arrive within ``timeout_s`` (None: block until some do).

        The port stays non-blocking (timeout 0); waiting is a select() on its file
        descriptor. Changing pyserial's ``timeout`` per call would reconfigure the
        tty (tcsetattr) every frame, which costs more than the frame itself.
        """
        serial = _serial()
        try:
            if self._fileno is not None:
                if self.spin_s > 0 and timeout_s != 0:
                    data, timeout_s = self._spin_read(timeout_s)
                    if data:
                        return data
                ready, _, _ = select.select([self._fileno], [], [], timeout_s)
                if not ready:
                    return b""
                # straight from the descriptor (it is non-blocking): pyserial's read
                # would select() again and ask FIONREAD first, ≈ 5 µs per frame
                try:
                    data = os.read(self._fileno, READ_CHUNK)
                except BlockingIOError:
                    return b""
                if not data:
                    raise OSError(0, "the port reports data but returned none "
                                     "(disconnected?)")
                return data
            # URL handlers without a file descriptor (loop://, socket:// on some
            # versions): poll with pyserial's own timeout.
            if self._port.timeout != timeout_s:
                self._port.timeout = timeout_s
            return self._port.read(max(1, self._port.in_waiting))
        except (serial.SerialException, OSError) as err:
            raise LinkError(f"{self.name}: read failed: {err} — the DUT closed the port "
                            "or died") from err

    def _spin_read(self, timeout_s):
        """Poll the (non-blocking) descriptor for up to ``spin_s``: (bytes, the time-out
        left for select). On a VM a process woken from select() costs 50–100 µs more than
        one that was polling (docs/performance.md)."""
        t_end = time.perf_counter() + (self.spin_s if timeout_s is None
                                       else min(self.spin_s, timeout_s))
        fd = self._fileno
        while True:
            try:
                data = os.read(fd, READ_CHUNK)
            except BlockingIOError:
                data = b""
            if data:
                return data, timeout_s
            # (a tty in raw mode with VMIN = 0 reads b"" when empty: not an end of file;
            # a vanished pty peer raises EIO)
            if time.perf_counter() >= t_end:
                break
            give_way()
        if timeout_s is None:
            return b"", None
        return b"", max(0.0, timeout_s - self.spin_s)

    def _shutdown(self) -> None:
        try:
            self._port.close()
        except Exception:  # noqa: BLE001 — closing a dead port must not raise
            pass


class PtyPair:
    """A raw-mode pty pair for a DUT process on this machine: the bench opens the
    master, the DUT the slave path (``/dev/pts/N``).

    ``tty.setraw`` is applied at once: a fresh pty is in cooked mode and would
    echo or mangle bytes (0x03 → ^C) otherwise.
    """

    def __init__(self):
        self.master_fd, self.slave_fd = os.openpty()
        tty.setraw(self.master_fd)
        tty.setraw(self.slave_fd)
        os.set_blocking(self.master_fd, False)     # SerialLink.spin_s polls it
        self.slave_path = os.ttyname(self.slave_fd)

    def close_slave(self) -> None:
        """Close our copy of the slave once the DUT has opened it (EIO then means: DUT gone)."""
        if self.slave_fd is not None:
            os.close(self.slave_fd)
            self.slave_fd = None

    def master_link(self, role: str = "bench") -> SerialLink:
        """A SerialLink on the master side (owns the master fd from now on)."""
        port = _FdPort(self.master_fd)
        self.master_fd = None
        return SerialLink(f"pty-master->{self.slave_path}", role=role, port=port)

    def close(self) -> None:
        for fd in (self.master_fd, self.slave_fd):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self.master_fd = self.slave_fd = None


class _FdPort:
    """Minimal pyserial-like port on a raw file descriptor (the pty master).

    pyserial cannot open a pty *master* by path; this gives SerialLink the four
    calls it uses (timeout, in_waiting, read, write, close) with select().
    """

    def __init__(self, fd: int):
        self.fd = fd
        self.timeout = 0

    def fileno(self) -> int:
        return self.fd

    @property
    def in_waiting(self) -> int:
        import fcntl
        import struct
        import termios
        buf = fcntl.ioctl(self.fd, termios.FIONREAD, b"\0\0\0\0")
        return struct.unpack("i", buf)[0]

    def read(self, n: int) -> bytes:
        import select
        r, _, _ = select.select([self.fd], [], [], self.timeout)
        if not r:
            return b""
        try:
            return os.read(self.fd, max(n, 1))
        except OSError as err:
            raise OSError(err.errno, f"pty master read: {err.strerror} (slave closed)") from err

    def write(self, data: bytes) -> int:
        view = memoryview(data)
        while view:
            try:
                n = os.write(self.fd, view)
            except BlockingIOError:              # the pty's buffer is full: wait for room
                if not select.select([], [self.fd], [], 1.0)[1]:
                    raise OSError(0, "write blocked for 1 s: the other end is not "
                                     "reading") from None
                continue
            view = view[n:]
        return len(data)

    def close(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None
