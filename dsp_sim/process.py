"""The simulated DSP build as a process: ``hil dsp-sim --link SPEC``.

It behaves as the firmware on the TMS320F2812 would: answers HELLO with its
IDENT (protocol v2: + IDENT_CAPS + IDENT_BUILD), takes its settings over the wire
(PARAM_SET, answered by PARAM_VALUE or NACK; PARAM_GET reads one back), resets its
controller on CONTROL/RESET, and on every completed sample
(SENSOR_POS + SENSOR_CUR with the same sequence number) decodes the codes,
runs one controller period and answers ACTUATION with the echoed sequence, the
switching state, the horizon P and its measured loop time. It blocks on the
link between frames (never spins: on 2 cores only the bench may spin).

Any program that speaks docs/protocol.md can take its place (``--dut-cmd``).
"""

from __future__ import annotations

import argparse
import logging
import sys
import time

import numpy as np

from drivers.errors import LinkError
from drivers.protocol import (CAP_COMMIT, FLAG_TRUTH, PROTOCOL_VERSION, SUPPORTED_VERSIONS,
                              Actuation, Command, Committed, Control, Hello, Ident, IdentBuild,
                              IdentCaps, MsgId, Nack, NackReason, NackRule, ParamGet, ParamSet,
                              ParamValue, Reference, SensorCur, SensorPos, TruthId, TruthIq,
                              TruthOmega, TruthTheta)
from drivers.registry import open_link
from plant_rt.errors import ConfigError, HilError
from plant_rt.sample import SampleBuffer

from dsp_sim import kernels as K
from dsp_sim.controllers import layout as CL
from dsp_sim.controllers import wire_parameters as P
from dsp_sim.controllers.controller import controller_reset, controller_step
from dsp_sim.controllers.settings import ControllerParams
from dsp_sim.controllers.registry import CONTROLLERS

log = logging.getLogger("dsp_sim.process")
FIRMWARE_NAME = b"SIMD"
FIRMWARE_VERSION = (2, 0)
#: IDENT_BUILD: which build this is (the simulated DSP: the reference controller in Python)
BUILD_ID = b"py-ref"
#: TRUTH_* message → its number in the assembly kernels (0 = θ … 3 = i_q)
_TRUTH_INDEX = {TruthTheta: 0, TruthOmega: 1, TruthId: 2, TruthIq: 3}


class SimulatedDsp:
    """Protocol state machine around the reference controller (no I/O of its own).

    The period frames go through the compiled assembly kernels of :mod:`dsp_sim.kernels`
    (the same ones the compiled serial loop calls); the rest — HELLO, CONTROL, PARAM_* —
    is Python here.
    """

    #: IDENT_CAPS features: settings are staged and applied together by CONTROL COMMIT
    #: (a subclass with 0 behaves as a DUT of the first protocol v2: each write at once)
    FEATURES = CAP_COMMIT

    def __init__(self, control: ControllerParams | None = None, ts_s: float | None = None):
        control = control or ControllerParams()     # power-on: the table's defaults
        self.control = control
        #: CAP_COMMIT: parameter id → value written since the last COMMIT / RESET / HELLO
        self.staged: dict = {}
        self.c = control.as_array()
        self.x = np.zeros(CL.NX)
        self.out = np.zeros(CL.NO)
        self.sample = SampleBuffer()
        self.meas = self.sample.array          # what controller_step reads
        #: the sample assembly's state (dsp_sim/kernels.py A_* slots)
        self.asm = K.new_state(int(round((ts_s or control.ts_s) * 1e9)))
        controller_reset(self.c, self.x)

    @property
    def periods(self) -> int:
        """Samples computed since the last RESET."""
        return int(self.asm[K.A_PERIODS])

    @property
    def mismatched_samples(self) -> int:
        return int(self.asm[K.A_MISMATCHED])

    @property
    def last_answer(self) -> Actuation | None:
        a = self.asm
        if a[K.A_LAST_SEQ] == K.NONE:
            return None
        return Actuation(seq=int(a[K.A_LAST_SEQ]), state=int(a[K.A_LAST_STATE]),
                         flags=int(a[K.A_LAST_FLAGS]), horizon=int(a[K.A_LAST_HORIZON]),
                         loop_time_100ns=int(a[K.A_LAST_LOOP]))

    def handle(self, msg):
        """Process one message; returns the reply (or None), or the string "stop"."""
        if isinstance(msg, SensorCur):
            verdict = K.on_sensor_cur(self.asm, self.meas, msg.seq, msg.adc_a, msg.adc_b,
                                      msg.vdc_dv)
            if verdict == K.ANSWER_AGAIN:
                # the bench re-sent a period (our answer was lost or late): answer again
                # without running the controller twice, so its state stays exact
                return self.last_answer
            if verdict == K.SILENT:
                # SENSOR_POS, REFERENCE or a TRUTH frame of this period lost or out of
                # order: stay silent, the bench re-sends the period or counts it late
                return None
            self.compute()
            return self.last_answer
        if isinstance(msg, SensorPos):
            K.on_sensor_pos(self.asm, self.meas, msg.seq, msg.encoder_count, msg.status)
            return None
        if isinstance(msg, Reference):
            K.on_reference(self.asm, msg.theta_ref_rad)
            return None
        which = _TRUTH_INDEX.get(type(msg))
        if which is not None:
            K.on_truth(self.asm, self.meas, which, msg.value)
            return None
        if isinstance(msg, ParamSet):
            return self._set(msg)
        if isinstance(msg, ParamGet):
            p = P.BY_ID.get(msg.pid)
            if p is None:
                return Nack(msg_id=msg.ID, pid=msg.pid, reason=NackReason.UNKNOWN_PARAM)
            return ParamValue(pid=p.pid, value=P.encode_value(p, p.value_of(self.control)))
        if isinstance(msg, Hello):
            if msg.version not in SUPPORTED_VERSIONS:
                log.error("bench speaks protocol %d, this firmware %d", msg.version,
                          PROTOCOL_VERSION)
            self.asm[K.A_TS_NS] = msg.ts_ns
            self.asm[K.A_TRUTH_EXPECTED] = 1.0 if msg.flags & FLAG_TRUTH else 0.0
            self.staged.clear()
            return (Ident(version=PROTOCOL_VERSION, fw_major=FIRMWARE_VERSION[0],
                          fw_minor=FIRMWARE_VERSION[1], name=FIRMWARE_NAME),
                    IdentCaps(param_mask=(1 << len(P.PARAMETERS)) - 1,
                              controller_mask=sum(1 << s.code for s in CONTROLLERS.values()),
                              features=self.FEATURES),
                    IdentBuild(build=BUILD_ID))
        if isinstance(msg, Control):
            if msg.command == Command.STOP:
                return "stop"
            if msg.command == Command.COMMIT and self.FEATURES & CAP_COMMIT:
                return self._commit()
            if msg.command == Command.RESET:
                self.staged.clear()
                self._reset()
        return None

    def compute(self) -> None:
        """One controller period on the assembled sample; the DSP's loop time is the
        controller step's own (what an ISR measures from sample to actuation)."""
        t0 = time.perf_counter_ns()
        state = controller_step(self.c, self.x, self.asm[K.A_THETA_REF], self.meas, self.out)
        dt_ns = time.perf_counter_ns() - t0
        K.answered(self.asm, state, self.out, dt_ns)

    def _set(self, msg: ParamSet):
        """PARAM_SET: check the value on its own (its range; non-zero bytes beyond a
        narrow type are refused); with CAP_COMMIT stage it for COMMIT, else apply it at
        once (the controller left in its RESET state). Answers the value staged or
        held, or NACK."""
        p = P.BY_ID.get(msg.pid)
        if p is None:
            return Nack(msg_id=msg.ID, pid=msg.pid, reason=NackReason.UNKNOWN_PARAM)
        reason = P.refusal(p, msg.value)
        if reason is not None:
            log.info("PARAM_SET %s = %s refused: %s", p.name, msg.value.hex(), reason.name)
            return Nack(msg_id=msg.ID, pid=msg.pid, reason=reason)
        value = P.decode_value(p, msg.value)
        if self.FEATURES & CAP_COMMIT:
            self.staged[p.pid] = value
            return ParamValue(pid=p.pid, value=P.encode_value(p, value))
        try:
            control = P.control_with(self.control, p, value)
        except (ConfigError, TypeError) as err:      # e.g. lambda_omega = lambda_i = 0
            log.info("PARAM_SET %s = %r refused: %s", p.name, value, err)
            return Nack(msg_id=msg.ID, pid=msg.pid, reason=NackReason.BAD_VALUE,
                        rule=NackRule.LAMBDAS_BOTH_ZERO)
        self._apply(control)
        return ParamValue(pid=p.pid, value=P.encode_value(p, p.value_of(control)))

    def _commit(self):
        """CONTROL COMMIT: the staged values and the held ones checked together (the
        cross-parameter rules), applied all or none; COMMITTED or NACK naming the rule."""
        staged, self.staged = self.staged, {}
        try:
            control = P.control_with_values(self.control, staged)
        except (ConfigError, TypeError) as err:        # lambda_omega = lambda_i = 0
            log.info("COMMIT refused: %s", err)
            return Nack(msg_id=MsgId.CONTROL, pid=P.BY_NAME["lambda_omega"].pid,
                        reason=NackReason.BAD_VALUE, rule=NackRule.LAMBDAS_BOTH_ZERO)
        self._apply(control)
        return Committed(staged=min(len(staged), 255))

    def _apply(self, control: ControllerParams) -> None:
        self.control = control
        self.c = control.as_array()
        self._reset()

    def _reset(self) -> None:
        """CONTROL RESET (and every accepted PARAM_SET): the power-on state of the
        controller and of the sample assembly, with the settings held."""
        controller_reset(self.c, self.x)
        K.reset(self.asm)


def serve(link, dsp: SimulatedDsp, idle_timeout_s: float | None = None) -> int:
    """Answer frames until STOP (returns 0), idle timeout (returns 4) or link loss (5)."""
    while True:
        msg = link.recv(timeout_s=idle_timeout_s)
        if msg is None:
            if idle_timeout_s is not None:
                log.error("no frame for %.1f s: bench gone, exiting", idle_timeout_s)
                return 4
            continue
        reply = dsp.handle(msg)
        if reply == "stop":
            return 0
        if isinstance(reply, tuple):
            link.send_batch(reply)
        elif reply is not None:
            link.send(reply)


def controller_from_json(text: str) -> ControllerParams:
    """ControllerParams from JSON text (tools and tests; the DUT's command line takes no
    settings any more): validated settings, or ConfigError for anything else (bad JSON,
    JSON nested too deeply, an integer of more than 4300 digits, a bad setting)."""
    import json
    try:
        doc = json.loads(text)
    except (ValueError, RecursionError) as err:     # JSONDecodeError is a ValueError
        raise ConfigError(f"controller settings are not valid JSON: {err}") from None
    return ControllerParams.from_dict(doc)


def warm_up(codec: str) -> None:
    """Compile (or load from numba's cache) every kernel a period uses, before the first
    frame: else the first real sample pays it (≈ 3 ms: dozens of late periods)."""
    sample = (Reference(0.0), SensorPos(seq=0),
              SensorCur(seq=0, adc_a=2048, adc_b=2048, vdc_dv=5400))
    warm = SimulatedDsp()
    for msg in sample:
        warm.handle(msg)
    if codec == "compiled":
        from drivers.framing import encode_frame
        from dsp_sim.loop import warm_up_compiled
        warm_up_compiled(SimulatedDsp(), b"".join(encode_frame(m) for m in sample))


#: how the DSP takes its frames: the compiled serial loop (dsp_sim/loop.py) or the
#: readable path (a message object per frame, :func:`serve`)
CODECS = ("compiled", "reference")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="hil dsp-sim", description=__doc__.split("\n\n")[0])
    ap.add_argument("--link", required=True, help="serial:/dev/pts/N or can:INTERFACE:CHANNEL")
    ap.add_argument("--idle-timeout", type=float, default=30.0,
                    help="exit after this many seconds without a frame (default 30)")
    ap.add_argument("--codec", choices=CODECS, default="compiled",
                    help="compiled (default): period frames handled in numba on a serial "
                         "link; reference: every frame a message object (the readable "
                         "path, any link)")
    ap.add_argument("--spin-us", type=float, default=0.0,
                    help="poll the link this many µs for the next frame before blocking "
                         "(default 0: block at once; a lockstep bench sets it, see "
                         "docs/performance.md)")
    args = ap.parse_args(argv)
    if not 0 <= args.spin_us <= 1e6:
        ap.error(f"--spin-us {args.spin_us:g}: must be 0 … 1000000")
    logging.basicConfig(level=logging.INFO, format="dsp-sim: %(message)s")
    try:
        # compile (or load from cache) before the first frame arrives; the settings come
        # over the wire (PARAM_SET): power-on are the table's defaults
        warm_up(args.codec)
        dsp = SimulatedDsp()
        link = open_link(args.link, role="dut")
        if hasattr(link, "spin_s"):
            link.spin_s = args.spin_us * 1e-6
    except HilError as err:
        print(f"dsp-sim: error: {err}", file=sys.stderr)
        return 2
    try:
        if args.codec == "compiled" and getattr(link, "fileno", None) is not None:
            from dsp_sim.loop import serve_compiled
            return serve_compiled(link, dsp, args.idle_timeout)
        return serve(link, dsp, args.idle_timeout)
    except LinkError as err:
        print(f"dsp-sim: link lost: {err}", file=sys.stderr)
        return 5
    except KeyboardInterrupt:
        return 130
    finally:
        link.shutdown()


if __name__ == "__main__":
    sys.exit(main())
