"""Start, handshake with and always clean up the DUT: the simulated DSP build or any
external program that speaks the protocol (``--dut-cmd``), on a fresh pty or CAN bus.

The session is a context manager: on normal exit it sends CONTROL/STOP; on any
exit (test failure, Ctrl-C) it terminates, then kills, the DUT's whole process
group, closes the link and the pty — no orphans.
"""

from __future__ import annotations

import os
import shlex
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass

from drivers.errors import LinkError
from drivers.protocol import (PROTOCOL_VERSION, SUPPORTED_VERSIONS, Command, Committed,
                              Control, Hello, Ident, IdentBuild, IdentCaps, MsgId, Nack,
                              ParamGet, ParamSet, ParamValue)
from drivers.registry import TRANSPORTS, open_child_link, open_link

from dsp_sim.controllers import wire_parameters as P
from dsp_sim.controllers.settings import ControllerParams
from hil.errors import BenchSetupError, DutCannotConfigure, DutConfigMismatch, DutError

#: how long the bench waits for the answer to one PARAM_SET / PARAM_GET (and for
#: IDENT_CAPS / IDENT_BUILD after a version-2 IDENT), per attempt; 3 attempts
PARAM_TIMEOUT_S = 1.0
PARAM_ATTEMPTS = 3


@dataclass(frozen=True)
class DutOptions:
    """How to reach the DUT. ``dut_cmd`` may contain ``{link}`` (the DUT-side link spec).
    Settings never go on a DUT's command line: the bench writes them over the wire before
    every run (protocol v2, :meth:`DutSession.configure`)."""

    link: str = "serial"                       # "serial" (pty pair) | "can"
    can_interface: str = "udp_multicast"
    can_channel: str = "239.74.163.2"
    #: CAN identifier = can_base_id + message id (None: 0x100), carried to the DUT in its
    #: link spec
    can_base_id: int | None = None
    dut_cmd: str | None = None
    startup_timeout_s: float = 60.0
    expect_name: str | None = None             # e.g. "SIMD": refuse another firmware
    #: a real board (target hil): open this link, start no process
    link_spec: object = None
    #: (DUT link spec, spin_us) → argv: the bench's own builds of a DUT program (the SIL
    #: firmware, hil/targets/sil_build.py); None: ``dut_cmd``, else the simulated DSP
    dut_argv: object = None
    #: the simulated DSP's frame handling (``hil dsp-sim --codec``): "compiled" on a
    #: serial link, or "reference" (a message object per frame)
    dsp_codec: str = "compiled"
    #: our own DUT programs (the simulated DSP, the firmware's host build) poll their link
    #: this long for the next frame before blocking (``--spin-us``); 0: block at once.
    #: The emulated target sets it from its timing (EmulatedOptions.spin_us)
    spin_us: float = 0.0
    #: run the DUT process on this CPU only (EmulatedOptions.cpu); None: anywhere
    cpu: int | None = None


def write_order(wanted: dict[int, bytes], staged: bool) -> list[tuple[int, bytes]]:
    """The order the bench writes a run's settings in. A DUT that stages them for COMMIT
    takes any order (id order); a DUT that applies each write at once (the first v2)
    checks the lambda rule on every write, so the lambdas that become non-zero go first:
    no intermediate state then has both at 0 (going from lambda_omega = 1, lambda_i = 0
    to 0, 1 writes lambda_i first)."""
    order = sorted(wanted.items())
    if staged:
        return order
    lambdas = {P.BY_NAME["lambda_omega"].pid, P.BY_NAME["lambda_i"].pid}

    def rank(item):
        pid, raw = item
        if pid not in lambdas:
            return 1
        return 0 if P.decode_value(P.BY_ID[pid], raw) != 0 else 2
    return sorted(order, key=rank)


class DutSession:
    """A running DUT with an open, handshaken link (``.link``) and its ``.ident``."""

    def __init__(self, options: DutOptions, ts_s: float, flags: int):
        if options.link not in TRANSPORTS:
            raise DutError(f"link {options.link!r} is not supported: use "
                           f"{' or '.join(repr(k) for k in TRANSPORTS)}")
        self.options = options
        self.ts_s = ts_s
        self.flags = flags
        self.proc = None
        self.link = None
        self.ident: Ident | None = None
        #: version 2: what the DUT says it supports, and its build id
        self.caps: IdentCaps | None = None
        self.build: str | None = None
        #: the settings the DUT confirmed by readback for the coming run (name → value)
        self.confirmed: dict | None = None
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
                                      self.options.can_channel, self.options.can_base_id)
        self.link = self._child.link
        dut_link = self._child.dut_spec
        if self.options.dut_argv is not None:
            cmd = list(self.options.dut_argv(dut_link, self.options.spin_us))
        elif self.options.dut_cmd:
            if "{controller_json}" in self.options.dut_cmd:
                raise BenchSetupError(
                    "the DUT command has a {controller_json} placeholder: protocol v2 "
                    "configures the DUT over the wire before every run (PARAM_SET, "
                    "docs/protocol.md), a DUT command carries no settings; remove it")
            cmd = shlex.split(self.options.dut_cmd.replace("{link}", dut_link))
        else:
            cmd = [sys.executable, "-m", "dsp_sim.process", "--link", dut_link,
                   "--codec", self.options.dsp_codec,
                   "--spin-us", f"{self.options.spin_us:g}"]
        self._stderr = tempfile.TemporaryFile()
        self.cmd = cmd
        try:
            self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL,
                                         stdout=subprocess.DEVNULL, stderr=self._stderr,
                                         start_new_session=True,
                                         pass_fds=self._child.pass_fds)
        except OSError as err:
            raise BenchSetupError(f"cannot start the DUT {cmd[0]!r}: {err}") from err
        if self.options.cpu is not None:
            try:
                os.sched_setaffinity(self.proc.pid, {self.options.cpu})
            except OSError as err:
                raise BenchSetupError(f"cannot pin the DUT to CPU {self.options.cpu}: "
                                      f"{err}") from err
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

    def hello(self, ts_s: float, flags: int) -> None:
        """A new HELLO on the open session (a new run's Ts and mode flags)."""
        self.ts_s, self.flags = ts_s, flags
        self._handshake()

    def _accept_ident(self, ident: Ident) -> None:
        if ident.version not in SUPPORTED_VERSIONS:
            raise DutError(f"protocol version mismatch: the bench speaks version "
                           f"{PROTOCOL_VERSION} (and {', '.join(map(str, SUPPORTED_VERSIONS[:-1]))}), "
                           f"the DUT ({ident.firmware}) version {ident.version}; update the "
                           "firmware or the bench")
        if ident.version >= 2:
            self._read_caps(ident)
        name = ident.name.decode("ascii", "replace").rstrip("\0")
        if self.options.expect_name and name != self.options.expect_name:
            raise DutError(f"wrong DUT: expected firmware {self.options.expect_name!r}, "
                           f"it identifies as {ident.firmware!r}")
        self.ident = ident
        if self._child is not None:
            self._child.dut_has_opened()   # from now on EIO on read means: the DUT is gone

    def _read_caps(self, ident: Ident) -> None:
        """A version-2 DUT sends IDENT_CAPS and IDENT_BUILD right after IDENT."""
        caps = build = None
        deadline = time.monotonic() + PARAM_TIMEOUT_S * PARAM_ATTEMPTS
        while (caps is None or build is None) and time.monotonic() < deadline:
            msg = self.link.recv(0.05)
            if isinstance(msg, IdentCaps):
                caps = msg
            elif isinstance(msg, IdentBuild):
                build = msg
        if caps is None or build is None:
            raise DutError(f"the DUT ({ident.firmware}) says protocol version 2 but sent no "
                           f"{'IDENT_CAPS' if caps is None else 'IDENT_BUILD'} after its IDENT "
                           "(docs/protocol.md, section 3)")
        self.caps, self.build = caps, build.text

    @property
    def firmware(self) -> str:
        return self.ident.firmware if self.ident is not None else "?"

    def configure(self, control: ControllerParams) -> dict:
        """Write the run's settings, read every one back, and return what the DUT confirmed
        (parameter name → value). :class:`DutCannotConfigure` when the DUT cannot take a
        setting (protocol 1, a parameter or controller it lacks, a NACK);
        :class:`DutConfigMismatch` when the readback differs from what was written."""
        wanted = P.wire_settings(control)
        if self.ident is None or self.ident.version < 2 or self.caps is None:
            version = self.ident.version if self.ident is not None else "?"
            raise DutCannotConfigure(
                f"DUT {self.firmware} cannot set {', '.join(p.name for p in P.PARAMETERS)}: "
                f"it speaks protocol version {version}, which takes no settings, so the "
                "bench cannot make it run this run's settings")
        missing = [p.name for p in P.PARAMETERS if not self.caps.param_mask >> p.pid & 1]
        if missing:
            raise DutCannotConfigure(f"DUT {self.firmware} cannot set {', '.join(missing)} "
                                     "(not in its IDENT_CAPS)")
        code = P.BY_NAME["controller"].choices
        code = dict(code)[control.controller]
        if not self.caps.controller_mask >> code & 1:
            raise DutCannotConfigure(f"DUT {self.firmware} cannot set controller "
                                     f"{control.controller} (not in its IDENT_CAPS)")
        for pid, raw in write_order(wanted, staged=self.caps.commits):
            answer = self._param_request(ParamSet(pid=pid, value=raw), expect=raw)
            if isinstance(answer, Nack):
                p = P.BY_ID[pid]
                raise DutCannotConfigure(
                    f"DUT {self.firmware} cannot set {p.name} = {P.shown(p, raw)} "
                    f"{p.unit}".rstrip() + f": it answered NACK {answer.reason_text}"
                    + (f" ({answer.rule_text})" if answer.rule else ""))
        if self.caps.commits:
            self.commit()
        confirmed, wrong = {}, []
        for pid, raw in wanted.items():
            p = P.BY_ID[pid]
            answer = self._param_request(ParamGet(pid=pid), expect=raw)
            if isinstance(answer, Nack):
                raise DutConfigMismatch(f"DUT {self.firmware} took {p.name} but refuses to "
                                        f"read it back (NACK {answer.reason_text})")
            if answer.value != raw:
                wrong.append(f"{p.name} = {P.shown(p, answer.value)} (written "
                             f"{P.shown(p, raw)})")
            confirmed[p.name] = P.decode_value(p, answer.value)
        if wrong:
            raise DutConfigMismatch(f"DUT {self.firmware} reads back other settings than the "
                                    f"bench wrote: {'; '.join(wrong)}; the run is refused"
                                    f"{self.stderr_tail()}")
        self.confirmed = confirmed
        return confirmed

    def commit(self) -> None:
        """CONTROL COMMIT (a DUT with CAP_COMMIT): the staged settings applied together,
        or :class:`DutCannotConfigure` naming the rule the DUT says they break."""
        for _attempt in range(PARAM_ATTEMPTS):
            self.link.send(Control(command=Command.COMMIT))
            deadline = time.monotonic() + PARAM_TIMEOUT_S
            while (remaining := deadline - time.monotonic()) > 0:
                answer = self.link.recv(remaining)
                if isinstance(answer, Committed):
                    return
                if isinstance(answer, Nack) and answer.msg_id == MsgId.CONTROL:
                    raise DutCannotConfigure(
                        f"DUT {self.firmware} refuses the run's settings as a whole: COMMIT "
                        f"answered NACK {answer.reason_text} ({answer.rule_text})")
            self.check_alive("while committing the settings")
        raise DutError(f"the DUT ({self.firmware}) says CAP_COMMIT but did not answer CONTROL "
                       f"COMMIT within {PARAM_ATTEMPTS} x {PARAM_TIMEOUT_S:g} s on "
                       f"{self.link.name}{self.stderr_tail()}")

    def _param_request(self, msg, expect: bytes | None = None) -> ParamValue | Nack:
        """Send a PARAM_SET / PARAM_GET and wait for its PARAM_VALUE or NACK.

        On a shared bus (CAN) another session's DUT may answer too: a PARAM_VALUE other
        than ``expect`` is then counted as a foreign frame and the bench waits for one that
        matches (if none comes, the last other one is returned: the readback differs)."""
        other = None
        for _attempt in range(PARAM_ATTEMPTS):
            self.link.send(msg)
            deadline = time.monotonic() + PARAM_TIMEOUT_S
            while True:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    break
                answer = self.link.recv(remaining)
                if isinstance(answer, ParamValue) and answer.pid == msg.pid:
                    if expect is None or answer.value == expect or not self.link.shared_bus:
                        return answer
                    other = answer
                    self.link.foreign_frame(
                        f"PARAM_VALUE of parameter {msg.pid} = {answer.value.hex()} while "
                        f"waiting for {expect.hex()}: another session's DUT on the bus?")
                    continue
                if isinstance(answer, Nack) and answer.pid == msg.pid and \
                        answer.msg_id == msg.ID:
                    return answer
            if other is not None:
                return other
            self.check_alive(f"while configuring ({type(msg).__name__} {msg.pid})")
        raise DutError(f"the DUT ({self.firmware}) did not answer {type(msg).__name__} of "
                       f"parameter {P.BY_ID[msg.pid].name if msg.pid in P.BY_ID else msg.pid} "
                       f"within {PARAM_ATTEMPTS} x {PARAM_TIMEOUT_S:g} s on {self.link.name}"
                       f"{self.stderr_tail()}")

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
