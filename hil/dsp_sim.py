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
from drivers.protocol import (ACT_OVERRUN, FLAG_TRUTH, PROTOCOL_VERSION, SUPPORTED_VERSIONS,
                              Actuation, Command, Control, Hello, Ident, IdentBuild,
                              IdentCaps, Nack, NackReason, ParamGet, ParamSet, ParamValue,
                              Reference, SensorCur, SensorPos, TruthId, TruthIq, TruthOmega,
                              TruthTheta)
from drivers.registry import open_link
from plant_rt.errors import ConfigError, HilError
from plant_rt.sample import SampleBuffer

from .controllers import layout as CL
from .controllers import parameters as P
from .controllers.controller import controller_reset, controller_step
from .controllers.params import ControllerParams
from .controllers.registry import CONTROLLERS

log = logging.getLogger("hil.dsp_sim")
FIRMWARE_NAME = b"SIMD"
FIRMWARE_VERSION = (2, 0)
#: IDENT_BUILD: which build this is (the simulated DSP: the reference controller in Python)
BUILD_ID = b"py-ref"
_TRUTH_SLOT = {TruthTheta: "theta_e_rad", TruthOmega: "omega_e_rad_s", TruthId: "i_d_a",
               TruthIq: "i_q_a"}


class SimulatedDsp:
    """Protocol state machine around the reference controller (no I/O of its own)."""

    def __init__(self, control: ControllerParams | None = None, ts_s: float | None = None):
        control = control or ControllerParams()     # power-on: the table's defaults
        self.control = control
        self.c = control.as_array()
        self.x = np.zeros(CL.NX)
        self.out = np.zeros(CL.NO)
        self.sample = SampleBuffer()
        self.meas = self.sample.array          # what controller_step reads
        self.theta_ref = 0.0
        self.pos_seq = None
        self.ts_ns = int(round((ts_s or control.ts_s) * 1e9))
        self.periods = 0
        self.last_answer: Actuation | None = None
        self.raw_count = None       # last 32-bit count from the wire
        self.count = 0              # multi-turn count, unwrapped as firmware does
        # a sample is complete only as REFERENCE (+ 4 TRUTH) → SENSOR_POS → SENSOR_CUR,
        # all since the last computed one: REFERENCE and TRUTH carry no sequence number,
        # so order is what tells a fresh value from a late or reordered one
        self.truth_expected = False
        self.have_ref = False
        self.truth_seen: set = set()
        self.pos_ok = False
        self.mismatched_samples = 0
        controller_reset(self.c, self.x)

    def handle(self, msg):
        """Process one message; returns the reply (or None), or the string "stop"."""
        if isinstance(msg, SensorCur):
            return self._compute(msg)
        if isinstance(msg, SensorPos):
            if self.pos_ok and msg.seq == self.pos_seq:
                # the same period again (a duplicate, or a re-send after a lost
                # SENSOR_CUR): keep the sample, but what preceded it belongs to it
                self.have_ref = False
                self.truth_seen = set()
                return None
            self.pos_seq = msg.seq
            self.pos_ok = self.have_ref and (not self.truth_expected
                                             or len(self.truth_seen) == len(_TRUTH_SLOT))
            # REFERENCE/TRUTH are consumed by the SENSOR_POS that follows them: a stray
            # late frame can then never pass for the next period's
            self.have_ref = False
            self.truth_seen = set()
            if self.raw_count is None:
                self.count = msg.encoder_count
            else:   # difference modulo 2**32: the 32-bit counter may wrap
                self.count += (msg.encoder_count - self.raw_count + 2**31) % 2**32 - 2**31
            self.raw_count = msg.encoder_count
            self.sample.set("encoder_count", self.count)
            return None
        if isinstance(msg, Reference):
            self.theta_ref = msg.theta_ref_rad
            self.have_ref = True
            return None
        slot = _TRUTH_SLOT.get(type(msg))
        if slot is not None:
            self.sample.set(slot, msg.value)
            self.truth_seen.add(slot)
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
            self.ts_ns = msg.ts_ns
            self.truth_expected = bool(msg.flags & FLAG_TRUTH)
            return (Ident(version=PROTOCOL_VERSION, fw_major=FIRMWARE_VERSION[0],
                          fw_minor=FIRMWARE_VERSION[1], name=FIRMWARE_NAME),
                    IdentCaps(param_mask=(1 << len(P.PARAMETERS)) - 1,
                              controller_mask=sum(1 << s.code for s in CONTROLLERS.values())),
                    IdentBuild(build=BUILD_ID))
        if isinstance(msg, Control):
            if msg.command == Command.STOP:
                return "stop"
            self._reset()
        return None

    def _set(self, msg: ParamSet):
        """PARAM_SET: validate with the table's rule, apply at once (the controller is
        left in its RESET state), answer the value now held; NACK when refused."""
        p = P.BY_ID.get(msg.pid)
        if p is None:
            return Nack(msg_id=msg.ID, pid=msg.pid, reason=NackReason.UNKNOWN_PARAM)
        value = P.decode_value(p, msg.value)
        why = P.check_value(p, value)
        if why is not None:
            reason = NackReason.BAD_VALUE if p.choices or (
                isinstance(value, float) and value != value) else NackReason.OUT_OF_RANGE
            log.info("PARAM_SET %s = %r refused: %s", p.name, value, why)
            return Nack(msg_id=msg.ID, pid=msg.pid, reason=reason)
        try:
            control = P.control_with(self.control, p, value)
        except (ConfigError, TypeError) as err:      # e.g. lambda_omega = lambda_i = 0
            log.info("PARAM_SET %s = %r refused: %s", p.name, value, err)
            return Nack(msg_id=msg.ID, pid=msg.pid, reason=NackReason.BAD_VALUE)
        self.control = control
        self.c = control.as_array()
        self._reset()
        return ParamValue(pid=p.pid, value=P.encode_value(p, p.value_of(control)))

    def _reset(self) -> None:
        """CONTROL RESET (and every accepted PARAM_SET): the power-on state of the
        controller and of the sample assembly, with the settings held."""
        controller_reset(self.c, self.x)
        self.pos_seq = None
        self.periods = 0
        self.last_answer = None
        self.raw_count = None
        self.have_ref = False
        self.truth_seen = set()
        self.pos_ok = False

    def _compute(self, msg: SensorCur):
        if self.last_answer is not None and msg.seq == self.last_answer.seq:
            # the bench re-sent a period (our answer was lost or late): answer again
            # without running the controller twice, so its state stays exact
            self.pos_ok = False
            return self.last_answer
        if msg.seq != self.pos_seq or not self.pos_ok:
            # SENSOR_POS, REFERENCE or a TRUTH frame of this period lost or out of order:
            # stay silent, the bench re-sends the period (lockstep) or counts it late
            self.mismatched_samples += 1
            self.pos_ok = False
            return None
        self.pos_ok = False
        self.sample.set_currents(msg.adc_a, msg.adc_b, msg.vdc_dv / 10.0)
        t0 = time.perf_counter_ns()
        state = controller_step(self.c, self.x, self.theta_ref, self.meas, self.out)
        dt_ns = time.perf_counter_ns() - t0
        self.periods += 1
        self.last_answer = Actuation(seq=msg.seq, state=int(state),
                                     flags=ACT_OVERRUN if dt_ns > self.ts_ns else 0,
                                     horizon=int(self.out[CL.O_HORIZON]),
                                     loop_time_100ns=min(dt_ns // 100, 0xFFFF))
        return self.last_answer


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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="hil dsp-sim", description=__doc__.split("\n\n")[0])
    ap.add_argument("--link", required=True, help="serial:/dev/pts/N or can:INTERFACE:CHANNEL")
    ap.add_argument("--idle-timeout", type=float, default=30.0,
                    help="exit after this many seconds without a frame (default 30)")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="dsp-sim: %(message)s")
    try:
        # compile (or load from cache) before the first frame arrives; the settings come
        # over the wire (PARAM_SET): power-on are the table's defaults
        warm = SimulatedDsp()
        warm.handle(Reference(0.0))
        warm.handle(SensorPos(seq=0))
        warm.handle(SensorCur(seq=0, adc_a=2048, adc_b=2048, vdc_dv=5400))
        dsp = SimulatedDsp()
        link = open_link(args.link, role="dut")
    except HilError as err:
        print(f"dsp-sim: error: {err}", file=sys.stderr)
        return 2
    try:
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
