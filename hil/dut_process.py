"""Start, handshake with and always clean up the DUT: the simulated DSP build or any
external program that speaks the protocol (``--dut-cmd``), on a fresh pty or CAN bus.

The session is a context manager: on normal exit it sends CONTROL/STOP; on any
exit (test failure, Ctrl-C) it terminates, then kills, the DUT's whole process
group, closes the link and the pty — no orphans.
"""

from __future__ import annotations

import json
import os
import shlex
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass

from drivers.errors import LinkError
from drivers.protocol import PROTOCOL_VERSION, Command, Control, Hello, Ident
from drivers.registry import TRANSPORTS, open_child_link, open_link

from .controllers.params import ControllerParams
from .errors import BenchSetupError, DutError


@dataclass(frozen=True)
class DutOptions:
    """How to reach the DUT. ``dut_cmd`` may contain ``{link}`` (the DUT-side link spec)
    and ``{controller_json}`` (the experiment's controller settings as JSON)."""

    link: str = "serial"                       # "serial" (pty pair) | "can"
    can_interface: str = "udp_multicast"
    can_channel: str = "239.74.163.2"
    dut_cmd: str | None = None
    startup_timeout_s: float = 60.0
    expect_name: str | None = None             # e.g. "SIMD": refuse another firmware
    #: a real board (target hil): open this link, start no process
    link_spec: object = None
    #: (controller params, DUT link spec) → argv, for DUTs configured by command-line
    #: arguments per run (the SIL firmware build, hil/sil.py)
    dut_argv: object = None


class DutSession:
    """A running DUT with an open, handshaken link (``.link``) and its ``.ident``."""

    def __init__(self, options: DutOptions, control: ControllerParams, ts_s: float, flags: int):
        if options.link not in TRANSPORTS:
            raise DutError(f"link {options.link!r} is not supported: use "
                           f"{' or '.join(repr(k) for k in TRANSPORTS)}")
        self.options = options
        self.control = control
        self.ts_s = ts_s
        self.flags = flags
        self.proc = None
        self.link = None
        self.ident: Ident | None = None
        self._child = None
        self._stderr = None
        self.started_s = None

    # --- lifecycle ---
    def __enter__(self) -> "DutSession":
        try:
            self._start()
            self._handshake()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close(stop=exc_type is None)

    def _start(self) -> None:
        if self.options.link_spec is not None:
            try:
                self.link = open_link(self.options.link_spec, role="bench")
            except LinkError as err:
                raise BenchSetupError(f"cannot reach the board: {err}") from err
            self.cmd = [f"(board on {self.link.name})"]
            return
        self._child = open_child_link(self.options.link, self.options.can_interface,
                                      self.options.can_channel)
        self.link = self._child.link
        dut_link = self._child.dut_spec
        if self.options.dut_argv is not None:
            cmd = list(self.options.dut_argv(self.control, dut_link))
        elif self.options.dut_cmd:
            cmd = shlex.split(self.options.dut_cmd.replace("{link}", dut_link).replace(
                "{controller_json}", shlex.quote(json.dumps(self.control.to_dict()))))
        else:
            cmd = [sys.executable, "-m", "hil.dsp_sim", "--link", dut_link,
                   "--controller-json", json.dumps(self.control.to_dict())]
        self._stderr = tempfile.TemporaryFile()
        self.cmd = cmd
        try:
            self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL,
                                         stdout=subprocess.DEVNULL, stderr=self._stderr,
                                         start_new_session=True)
        except OSError as err:
            raise BenchSetupError(f"cannot start the DUT {cmd[0]!r}: {err}") from err
        self.started_s = time.monotonic()

    def _handshake(self) -> None:
        deadline = time.monotonic() + self.options.startup_timeout_s
        while time.monotonic() < deadline:
            self.check_alive("during the handshake")
            self.link.send(Hello(ts_ns=int(round(self.ts_s * 1e9)), flags=self.flags))
            t_wait = time.monotonic() + 0.25
            while time.monotonic() < t_wait:
                msg = self.link.recv(0.05)
                if isinstance(msg, Ident):
                    self._accept_ident(msg)
                    return
        raise DutError(f"the DUT did not answer HELLO within {self.options.startup_timeout_s:g} "
                       f"s on {self.link.name} (command: {' '.join(self.cmd)[:200]})"
                       f"{self.stderr_tail()}")

    def _accept_ident(self, ident: Ident) -> None:
        if ident.version != PROTOCOL_VERSION:
            raise DutError(f"protocol version mismatch: the bench speaks version "
                           f"{PROTOCOL_VERSION}, the DUT ({ident.firmware}) version "
                           f"{ident.version}; update the firmware or the bench")
        name = ident.name.decode("ascii", "replace").rstrip("\0")
        if self.options.expect_name and name != self.options.expect_name:
            raise DutError(f"wrong DUT: expected firmware {self.options.expect_name!r}, "
                           f"it identifies as {ident.firmware!r}")
        self.ident = ident
        if self._child is not None:
            self._child.dut_has_opened()   # from now on EIO on read means: the DUT is gone

    def reset(self) -> None:
        self.link.send(Control(command=Command.RESET))

    def check_alive(self, when: str = "") -> None:
        if self.proc is not None and self.proc.poll() is not None:
            raise DutError(f"the DUT process exited with code {self.proc.returncode} {when}"
                           f"{self.stderr_tail()}")

    def stderr_tail(self, n_bytes: int = 800) -> str:
        if self._stderr is None:
            return ""
        try:
            self._stderr.seek(0)
            text = self._stderr.read().decode("utf-8", "replace").strip()
        except (OSError, ValueError):
            return ""
        return f"\n--- DUT stderr (last {n_bytes} bytes) ---\n{text[-n_bytes:]}" if text else ""

    def close(self, stop: bool = True) -> None:
        if self.link is not None and not self.link.closed and stop:
            try:
                self.link.send(Control(command=Command.STOP))
            except LinkError:
                pass
        if self.proc is not None and self.proc.poll() is None:
            try:
                self.proc.wait(timeout=1.0 if stop else 0.05)
            except subprocess.TimeoutExpired:
                self._signal_group(signal.SIGTERM)
                try:
                    self.proc.wait(timeout=2.0)
                except subprocess.TimeoutExpired:
                    self._signal_group(signal.SIGKILL)
                    self.proc.wait(timeout=5.0)
        if self.link is not None:
            self.link.shutdown()
        if self._child is not None:
            self._child.close()
        if self._stderr is not None:
            self._stderr.close()
            self._stderr = None

    def _signal_group(self, sig) -> None:
        try:
            os.killpg(self.proc.pid, sig)
        except (ProcessLookupError, PermissionError):
            pass
