"""The ``emulated`` target: the plant here, the controller in another process, every
period's frames over a real transport (pty serial or CAN).

Two timing modes (docs/architecture.md):

* **lockstep** — the plant waits for the actuation of period k before stepping.
  Deterministic and bit-identical to the ``model`` target (same arithmetic on the
  same float64 values). A period whose actuation does not come within
  ``response_timeout_s`` is re-sent up to ``retries`` times (a lost or corrupted
  frame), then the run ends with a :class:`~hil.errors.DutError`.
* **realtime** — the bench is paced by the wall clock at fs (busy-wait on
  ``perf_counter_ns``; the DUT blocks on the link, only one process spins). An
  actuation that is not in by the end of its period is *late*: the previous
  switching state is held, the miss is counted and logged.
"""

from __future__ import annotations

import gc
import os
import time
import weakref
from dataclasses import dataclass, field, replace

import numpy as np

from drivers.errors import LinkError
from drivers.protocol import (ACT_FAULT, FLAG_LOCKSTEP, FLAG_TRUTH, SENSE_TRIPPED, SEQ_MODULO, Actuation,
                              Message, Reference, SensorCur, SensorPos, TruthId, TruthIq, TruthOmega,
                              TruthTheta, seq16)
from plant_rt.emulator import PlantEmulator
from plant_rt.errors import ConfigError, PlantTrip
from plant_rt.layout import TRIP_REASONS
from plant_rt.sample import Sample

from hil.dut.cpu_claim import check_cpu
from hil.dut.dut_process import DutOptions, DutSession
from hil.errors import BenchSetupError, DutCannotConfigure, DutConfigMismatch, DutError
from hil.run.recorder import (R_APPLIED, R_BENCH_LATENESS, R_LATE, R_LOOP_TIME_DUT, R_RESPONSE,
                              new_record, new_view, record_answer, record_columns,
                              record_plant, record_sample)
from hil.plan.run_plan import RunPlan, plan_run
from hil.run.log_run import dut_record
from hil.run.run_result import RunResult
from hil.targets.base import TIMINGS, result_of


@dataclass(frozen=True)
class EmulatedOptions:
    dut: DutOptions = field(default_factory=DutOptions)
    timing: str = "lockstep"
    response_timeout_s: float = 1.0       # lockstep: wait per attempt
    retries: int = 2                      # lockstep: re-sends of a period before giving up
    max_silent_periods: int = 2000        # realtime: no actuation at all (not even a late
                                          # one) for this many periods = DUT dead
    #: realtime: above this share of late periods a run is INCONCLUSIVE (bench file
    #: [timing] late_fraction_max)
    late_fraction_max: float = 0.01
    #: fault injection after the handshake: (tx FaultSpec, rx FaultSpec, seed), see
    #: drivers/faulty_link.py; None in normal runs
    faults: tuple | None = None
    #: one DUT process (or board link) for all runs of this target, CONTROL RESET between
    #: runs, as a board would be (the factory's targets: CLI and pytest sessions); False:
    #: a fresh DUT process per run (scripts and tests that call ``run`` alone)
    keep_dut: bool = False
    #: "compiled": on a serial link the period's sample is recorded and framed in numba
    #: and written at once (hil/targets/period_kernels.py); "reference": message objects
    #: and the recorder called from Python — the readable path, the one a CAN link and
    #: fault injection always take. Same frames, same numbers.
    codec: str = "compiled"
    #: how long both ends poll the link for the next frame before blocking in select():
    #: a process woken from select() runs 50–100 µs later on a VM than one that polled
    #: (docs/performance.md). None: LOCKSTEP_SPIN_US in lockstep while this target holds
    #: one of the host's poll slots (hil/dut/cpu_claim.py: two polling sessions on two
    #: cores slow each other fivefold), else 0; 0 in real time (there the bench spins on
    #: its clock anyway and only one process may spin)
    spin_us: float | None = None
    #: real time: run the bench loop and the DUT process it starts on this one CPU (the
    #: others stay free for the kernel). On a 2-core VM this took 10 kHz from 11–27 % to
    #: 0.03–0.3 % late periods: a DUT woken on its own idle core answers 50–100 µs later
    #: (docs/performance.md). "auto": a CPU no other session on this host holds
    #: (hil/dut/cpu_claim.py), for a DUT process the bench starts; None: no pinning.
    #: Lockstep runs never pin (both ends poll).
    cpu: int | str | None = "auto"

    def __post_init__(self):
        if self.timing not in TIMINGS:
            raise ConfigError(f"timing = {self.timing!r} is not allowed: choose one of "
                              f"{', '.join(TIMINGS)}")
        if self.spin_us is not None and not 0 <= self.spin_us <= 1e6:
            raise ConfigError(f"spin_us = {self.spin_us!r} is not allowed: 0 … 1e6 µs")
        if self.cpu is not None and self.cpu != "auto":
            check_cpu(self.cpu)
        if self.codec not in CODECS:
            raise ConfigError(f"codec = {self.codec!r} is not allowed: choose one of "
                              f"{', '.join(CODECS)}")


#: how the bench frames a period (EmulatedOptions.codec)
CODECS = ("compiled", "reference")
#: lockstep: how long each end polls for the other's frame before blocking (a lockstep
#: answer takes ≈ 20 µs over a socket, ≈ 120 µs over a pty; the next sample follows an
#: answer after the bench's ≈ 15 µs of work)
LOCKSTEP_SPIN_US = 300.0


def _int32(count: float) -> int:
    """Wrap the plant's unbounded count into the 32-bit signed wire field."""
    return int((int(count) + 2**31) % 2**32 - 2**31)


def period_messages(k: int, theta_ref: float, meas: np.ndarray, truth: bool,
                    status: int = 0) -> list:
    """Period k's group, in the order docs/protocol.md gives: REFERENCE, (TRUTH_*),
    SENSOR_POS, SENSOR_CUR."""
    seq = seq16(k)
    s = Sample.of(meas)
    msgs = [Reference(float(theta_ref))]
    if truth:
        msgs += [TruthTheta(s.theta_e_rad), TruthOmega(s.omega_e_rad_s), TruthId(s.i_d_a),
                 TruthIq(s.i_q_a)]
    msgs.append(SensorPos(seq=seq, encoder_count=_int32(s.encoder_count), status=status))
    msgs.append(SensorCur(seq=seq, adc_a=int(s.adc_a), adc_b=int(s.adc_b),
                          vdc_dv=int(round(s.vdc_v * 10))))
    return msgs


# how a path's simple_periods left the period it returns
AS_USUAL, TRIPPED, RECORDED = "as usual", "tripped", "recorded"


@dataclass
class Sent:
    """simple_periods: the period's frames went at ``t_sent_s`` (perf_counter);
    ``first``: the first message back if one was read ([msg], msg may be None)."""
    t_sent_s: float
    first: list


def _wait_ms(timeout_s: float) -> int:
    """A lockstep time-out in whole ms for a kernel's poll(2) (rounded up)."""
    return int(timeout_s * 1e3 + 0.999)


class _Sender:
    """Encodes one period's sample onto the link."""

    def __init__(self, link, truth: bool):
        self.link = link
        self.truth = truth

    def send(self, k: int, theta_ref: float, meas: np.ndarray, status: int = 0) -> None:
        self.link.send_batch(period_messages(k, theta_ref, meas, self.truth, status))


class _ReferencePath:
    """The readable per-period path: the recorder's kernels called one by one from
    Python, the sample sent as message objects (any link)."""

    def __init__(self, run: "_Run", link, truth: bool):
        self.run = run
        self.sender = _Sender(link, truth)
        self.meas = None

    def record(self, k: int) -> None:
        """Record the start of period k (true state, the sample's view)."""
        self.meas = _record(self.run, k)

    def send(self, k: int) -> None:
        """Send period k's sample (again, on a lockstep retry)."""
        self.sender.send(k, self.run.theta_ref[k], self.meas)

    def receive(self, k: int, timeout_s: float) -> Message | None:
        """The next message from the DUT within ``timeout_s`` (:meth:`Link.recv`)."""
        return self.run.dut.link.recv(timeout_s)

    def simple_periods(self, k: int, stop: int, timeout_s: float) -> tuple[int, object]:
        """Lockstep periods k … stop−1 done at once, as far as they go the simple way (a
        path that can: :class:`_CompiledPath`); returns the period reached and how:
        AS_USUAL (nothing of it done: the loop does it, or k = stop), TRIPPED (the
        period before stepped and tripped), RECORDED (recorded, not sent) or a
        :class:`Sent` (recorded, sent, maybe the first message back)."""
        return k, AS_USUAL

    def apply(self, k: int, act: Actuation | None, state: int) -> bool:
        """Step the plant with ``state``; False when it tripped (the run ends)."""
        return _apply(self.run, k, act, state)

    def warm_up(self) -> None:
        """Call every kernel the real-time loop calls once, on this path's (scratch) run,
        so that none is loaded inside the paced loop (a first call takes milliseconds)."""
        self.record(0)
        self.apply(0, None, 0)

    def apply_and_send_next(self, k: int, act: Actuation | None, state: int,
                            more: bool) -> int | None:
        """A real-time period's turn: step the plant with ``state``, then (``more``)
        record and send period k+1. The perf_counter_ns at which k+1's frames went (0
        without ``more``), or None when the plant tripped (the run ends)."""
        if not self.apply(k, act, state):
            return None
        if not more:
            return 0
        self.record(k + 1)
        sent_ns = time.perf_counter_ns()
        self.send(k + 1)
        return sent_ns


class _CompiledPath(_ReferencePath):
    """The same work in kernels (serial links, hil/targets/period_kernels.py): a lockstep
    run's simple periods many to a call, a real-time turn (step, next sample out) in
    one, and otherwise each piece in its own call."""

    def __init__(self, run: "_Run", link, truth: bool):
        super().__init__(run, link, truth)
        from drivers import fd_kernels
        from hil.targets import period_kernels
        self._k = period_kernels
        self.link = link
        self.truth = truth
        self.frames = 7 if truth else 3
        self.tx = np.zeros(period_kernels.PERIOD_TX_BYTES, dtype=np.uint8)
        self.raw = np.zeros(16, dtype=np.uint8)
        self.f64 = np.zeros(1)
        self.n = 0
        #: the answer read off the descriptor in numba (take_answer) where the link has
        #: a non-blocking one and the host's poll(2) can be called from a kernel
        fd = getattr(link, "fileno", None) if fd_kernels.AVAILABLE and \
            hasattr(link, "give_back") else None
        self.fd = fd if fd is not None and not os.get_blocking(fd) else None
        self.rx = np.zeros(4096, dtype=np.uint8)
        self.fields = np.zeros(5, dtype=np.int64)
        self.pfd = np.zeros(2, dtype=np.int32)
        self.clock = np.zeros(2, dtype=np.int64)
        self.out = np.zeros(6, dtype=np.int64)

    def record(self, k: int) -> None:
        run, emu = self.run, self.run.emu
        self.meas = emu.sample_buf
        self.n = self._k.begin_period(run.rec[k], emu.state, emu.params, emu.sample_buf,
                                      run.view, run.c, run.theta_ref[k], run.load_t,
                                      run.load_v, k, self.truth, self.tx, self.raw, self.f64)

    def send(self, k: int) -> None:
        if self.n < 0:                       # a field that does not fit: say which
            return super().send(k)
        self.link.write_raw(self.tx[:self.n].data)
        self.link.stats.sent += self.frames

    def receive(self, k: int, timeout_s: float) -> Message | None:
        """The DUT's answer of period k read and checked in one kernel when it is the
        only thing that came (the common case); anything else — another frame, a bad
        one, a partial one at the time-out, a failed read — is handed to the link's
        reference path, which judges, counts and words it as :meth:`Link.recv` does."""
        link = self.link
        if self.fd is None or not link.holds_no_input():
            return link.recv(timeout_s)
        t0 = time.perf_counter()
        result, end = self._k.take_answer(self.fd, self.rx, 0, self.raw, self.fields,
                                          self.pfd, self.clock, seq16(k),
                                          int(link.spin_s * 1e9), _wait_ms(timeout_s))
        return self._taken(result, end, timeout_s, t0)

    def _taken(self, result: int, end: int, timeout_s: float, t0: float) -> Message | None:
        """What :meth:`Link.recv` would have returned, from take_answer's result: its
        answer, or the bytes it read handed back to the link's reference path."""
        K, link = self._k, self.link
        if result == K.GOT:
            link.stats.received += 1
            f = self.fields
            return Actuation(seq=int(f[K.A_SEQ]), state=int(f[K.A_STATE]),
                             flags=int(f[K.A_FLAGS]), horizon=int(f[K.A_HORIZON]),
                             loop_time_100ns=int(f[K.A_LOOP]))
        if end:
            link.give_back(self.rx[:end].tobytes())
        if result != K.NOTHING:
            return link.recv(max(0.0, timeout_s - (time.perf_counter() - t0)))
        msg = link.recv(0.0) if end else None       # a whole packet may be in by now
        if msg is None and timeout_s:
            link.stats.timeouts += 1                 # as Link.recv counts a time-out
        return msg

    def simple_periods(self, k: int, stop: int, timeout_s: float) -> tuple[int, object]:
        """Periods k … stop−1 in one kernel call (period_kernels.lockstep_periods) while
        each goes the simple way; see :meth:`_ReferencePath.simple_periods`."""
        link, run, K = self.link, self.run, self._k
        if self.fd is None or not link.holds_no_input():
            return k, AS_USUAL
        emu, out = run.emu, self.out
        done, why = K.lockstep_periods(
            k, stop, run.rec, emu.state, emu.params, emu.sample_buf, run.view, run.c,
            run.theta_ref, run.load_t, run.load_v, self.truth, self.tx, self.raw, self.f64,
            self.fd, self.rx, self.fields, self.pfd, self.clock, int(link.spin_s * 1e9),
            _wait_ms(timeout_s), out)
        self.meas = emu.sample_buf
        answered = done - k + (why == K.TRIPPED)
        link.stats.sent += self.frames * (answered + (why in (K.WRITE_SHORT,
                                                              K.ANSWER_ASIDE)))
        link.stats.received += answered
        if why == K.ALL_DONE:
            return done, AS_USUAL
        if why == K.TRIPPED:
            self._tripped(int(out[K.O_TRIP]))
            return done, TRIPPED
        # a retry sends period `done` again (send()); -1: a field that does not fit
        self.n = -1 if why == K.NOT_FRAMED else int(out[K.O_FRAMED])
        if why == K.NOT_FRAMED:
            return done, RECORDED
        t_sent = out[K.O_SENT_NS] / 1e9              # the perf_counter clock (Linux)
        if why == K.WRITE_SHORT:
            link.write_raw(self.tx[int(out[K.O_WRITTEN]):self.n].data)
            return done, Sent(t_sent, [])
        return done, Sent(t_sent, [self._taken(int(out[K.O_RESULT]), int(out[K.O_RX_END]),
                                               timeout_s, t_sent)])

    def warm_up(self) -> None:
        super().warm_up()
        run, emu, K = self.run, self.run.emu, self._k
        K.take_answer(-1, self.rx, 0, self.raw, self.fields, self.pfd, self.clock, 0, 0, 0)
        K.end_and_begin(run.rec, 0, False, emu.state, emu.params, 0, np.nan, np.nan, np.nan,
                        emu.sample_buf, run.view, run.c, run.theta_ref, run.load_t,
                        run.load_v, self.truth, self.tx, self.raw, self.f64, -1, self.pfd,
                        self.clock, 0, self.out)

    def apply_and_send_next(self, k: int, act: Actuation | None, state: int,
                            more: bool) -> int | None:
        """The same turn in one kernel call (period_kernels.end_and_begin) where the
        link has a non-blocking descriptor; a field that does not fit, or a write that
        would wait, is finished by the readable path."""
        if self.fd is None:
            return super().apply_and_send_next(k, act, state, more)
        run, emu, K, out = self.run, self.run.emu, self._k, self.out
        horizon, fault = answer_fields(act)
        trip = K.end_and_begin(run.rec, k, more, emu.state, emu.params, state, horizon,
                               fault, act.loop_time_us if act is not None else np.nan,
                               emu.sample_buf, run.view, run.c, run.theta_ref, run.load_t,
                               run.load_v, self.truth, self.tx, self.raw, self.f64,
                               self.fd, self.pfd, self.clock, 0, out)
        if trip:
            self._tripped(trip)
            return None
        if not more:
            return 0
        self.meas = emu.sample_buf
        self.n = int(out[K.O_FRAMED])
        if self.n < 0:                        # the reference path says which field
            sent_ns = time.perf_counter_ns()
            super().send(k + 1)
            return sent_ns
        written = int(out[K.O_WRITTEN])
        if written < self.n:                  # the socket is full: Python waits for room
            self.link.write_raw(self.tx[written:self.n].data)
        self.link.stats.sent += self.frames
        return int(out[K.O_SENT_NS])

    def apply(self, k: int, act: Actuation | None, state: int) -> bool:
        run, emu = self.run, self.run.emu
        horizon, fault = answer_fields(act)
        trip = self._k.end_period(run.rec[k], emu.state, emu.params, state, horizon, fault,
                                  act.loop_time_us if act is not None else np.nan,
                                  run.load_t, run.load_v, emu.sample_buf)
        if trip:
            self._tripped(trip)
            return False
        return True

    def _tripped(self, code: int) -> None:
        """Book a kernel's trip code as the run's trip reason (the plant's own words)."""
        emu = self.run.emu
        self.run.trip = PlantTrip(TRIP_REASONS[code], emu.time_s, emu.period).reason


def _period_path(run: "_Run", link, truth: bool) -> _ReferencePath:
    """The compiled path where the link takes frame bytes and the run asks for it."""
    if run.options.codec == "compiled" and getattr(link, "takes_frame_bytes", False):
        return _CompiledPath(run, link, truth)
    return _ReferencePath(run, link, truth)


#: lockstep runs write their log every this many periods: a killed run keeps its data
LIVE_LOG_PERIODS = 1000


class EmulatedTarget:
    """Runs every plan against a DUT on a link: a spawned process or a board.

    ``name`` is the rung its runs are labelled with (emulated, sil, pil, external-sil,
    hil): the target table (:mod:`hil.targets.kinds`) that opens it knows it; a script
    that makes one itself says which (default: the simulated DSP's rung).
    """

    thread_safe = False
    logs_live = True
    _duts: list          # the session's DutSession, if any (a list: shared with the finalizer)

    def __init__(self, options: EmulatedOptions | None = None, name: str = "emulated"):
        options = options or EmulatedOptions()
        self._claims = []         # CPU or poll-slot claims (a list: shared with the finalizer)
        if options.spin_us is None:
            options = replace(options, spin_us=self._lockstep_spin_us()
                              if options.timing == "lockstep" else 0.0)
        if options.dut.spin_us != options.spin_us:
            options = replace(options, dut=replace(options.dut, spin_us=options.spin_us))
        cpu = options.cpu if options.timing == "realtime" else None
        if cpu == "auto":
            cpu = None
            if options.dut.link_spec is None:       # a DUT process this bench starts
                from hil.dut.cpu_claim import claim_cpu
                claim = claim_cpu()
                if claim is not None:
                    self._claims.append(claim)
                    cpu = claim.cpu
        options = replace(options, cpu=cpu)
        if options.dut.cpu != cpu:
            options = replace(options, dut=replace(options.dut, cpu=cpu))
        self.options = options
        self._duts = []
        self.name = name
        self.timing = self.options.timing
        self.link = self.options.dut.link
        # a script that never calls close(): its session's DUT still gets STOP at exit
        self._finalizer = weakref.finalize(self, _close_dut, self._duts, self._claims)

    def _lockstep_spin_us(self) -> float:
        """LOCKSTEP_SPIN_US while this target holds one of the host's poll slots, else 0:
        two polling lockstep sessions on two cores slow each other down fivefold
        (hil/dut/cpu_claim.py)."""
        from hil.dut.cpu_claim import claim_poll_slot
        claim = claim_poll_slot()
        if claim is None:
            return 0.0
        self._claims.append(claim)
        return LOCKSTEP_SPIN_US

    def describe(self) -> str:
        cpu = self.options.cpu
        shared = f", bench and DUT on CPU {cpu}" if cpu is not None else ""
        return f"target {self.name}, link {self.link}, timing {self.timing}{shared}"

    @property
    def _dut(self) -> DutSession | None:
        return self._duts[0] if self._duts else None

    @_dut.setter
    def _dut(self, dut: DutSession | None) -> None:
        self._duts[:] = [dut] if dut is not None else []

    def close(self) -> None:
        """End the DUT session (CONTROL STOP, the process waited for or killed) and give
        the claimed CPU back."""
        self._drop_dut(stop=True)
        while self._claims:
            self._claims.pop().release()

    @property
    def kept_dut(self) -> DutSession | None:
        """The session's DUT if one is open (a later run, or ``dut_session``, reuses it)."""
        return self._dut

    def forget_dut(self) -> None:
        """Let go of the session's DUT without STOP (it has ended: ``hil conformance``
        stopped it); the next run starts a new one."""
        self._drop_dut(stop=False)

    def _drop_dut(self, stop: bool = False) -> None:
        dut, self._dut = self._dut, None
        if dut is not None:
            dut.close(stop=stop)

    def dut_session(self, ts_s: float, flags: int) -> DutSession:
        """The session's DUT, handshaken with HELLO(``ts_s``, ``flags``) and kept for the
        runs that follow (``hil conformance`` talks to it frame by frame)."""
        if not self.options.keep_dut:
            raise BenchSetupError("dut_session() needs a target that keeps its DUT "
                                  "(EmulatedOptions.keep_dut)")
        return self._open_dut(ts_s, flags)

    def _open_dut(self, ts_s: float, flags: int) -> DutSession:
        """The DUT for this run: the session's (a new HELLO for this run's mode), or a
        new one when there is none or its process has ended (idle time-out)."""
        dut = self._dut if self.options.keep_dut else None
        if dut is not None and dut.proc is not None and dut.proc.poll() is not None:
            self._drop_dut()
            dut = None
        if dut is None:
            dut = DutSession(self.options.dut, ts_s, flags)
            dut.__enter__()              # start + handshake; closes itself if that fails
        else:
            try:
                _quiet(dut.link)         # what the last run left on the link is not this run's
                dut.hello(ts_s, flags)
            except BaseException:
                self._drop_dut()
                raise
        if self.options.keep_dut:
            self._dut = dut
        if hasattr(dut.link, "spin_s"):      # (a real-time loop polls on its own)
            dut.link.spin_s = self.options.spin_us * 1e-6 if self.timing == "lockstep" \
                else 0.0
        return dut

    def run(self, plan: RunPlan, log=None) -> RunResult:
        """Run one plan against a DUT process (or board); never leaves a process behind.

        ``log`` (an open RunLog) gets the record every LIVE_LOG_PERIODS periods in
        lockstep runs (real-time runs write only at the end, so that logging never
        makes a period late).
        """
        options = self.options
        n = plan.periods
        theta_ref = plan.theta_ref()
        truth = plan.control.sensing == "ideal"
        flags = ((FLAG_LOCKSTEP if options.timing == "lockstep" else 0)
                 | (FLAG_TRUTH if truth else 0))
        load_t, load_v = plan.load.arrays()
        run = _Run(plan=plan, options=options, theta_ref=theta_ref, rec=new_record(n),
                   c=plan.control.as_array(), log=log if options.timing == "lockstep" else None,
                   load_t=load_t, load_v=load_v)
        t_wall = time.perf_counter()
        session = None
        done = 0
        keep = False                   # the DUT session outlives this run
        clean = True                   # no error: the DUT gets CONTROL STOP when closed
        base_link = None
        try:
            dut = session = self._open_dut(plan.ts_s, flags)
            base_link = dut.link
            run.dut_ident = dut.ident.firmware
            # protocol v2: write the run's settings, read them back (refused if they
            # differ; skipped if the DUT cannot take them), then RESET
            run.dut_settings = dut.configure(plan.control)
            run.dut_build = dut.build
            if log is not None:     # the log knows its DUT before the first period: a run
                log.add_meta("dut", dut_record(run.dut_ident, run.dut_build,  # killed from
                                               run.dut_settings))             # here says it
            dut.reset()
            run.shared_bus = dut.link.shared_bus     # (before any fault wrapper)
            if options.faults is not None:
                from drivers.faulty_link import FaultyLink
                tx, rx, seed = options.faults
                dut.link = FaultyLink(dut.link, tx=tx, rx=rx, seed=seed)
            run.dut = dut
            run.emu = PlantEmulator(plan.plant, plan.load)
            run.path = _period_path(run, dut.link, truth)
            loop = _lockstep if options.timing == "lockstep" else _realtime
            t_wall = time.perf_counter()
            done = loop(run)
            if run.shared_bus and options.timing == "lockstep":
                _drain(run, done - 1)
            if run.trip:   # tell the DUT, as the drive's fault line would
                _Sender(dut.link, truth).send(done, theta_ref[done - 1], run.emu.sample(),
                                              SENSE_TRIPPED)
            run.link_stats = _link_stats(dut.link)
            run.events = _events(dut.link)
            if options.faults is not None:
                run.link_stats["faults_injected"] = dict(dut.link.injected)
            # a faulty run's link may still carry its duplicates: a fresh DUT next
            keep = options.keep_dut and options.faults is None
        except (DutCannotConfigure, DutConfigMismatch):
            keep = options.keep_dut    # the DUT is fine: a run with other settings may go
            raise                      # no run is made: the caller says so (skip / error)
        except BenchSetupError:
            raise                      # no run can be made at all: the caller says so once
        except (DutError, LinkError) as err:
            clean = False
            run.error = str(err)
            if session is not None and session.link is not None:
                run.link_stats = _link_stats(session.link)
                run.events = _events(session.link)
            done = max(done, int(np.sum(~np.isnan(run.rec[:, R_APPLIED]))))
        except BaseException:
            clean = False
            raise
        finally:
            wrapper = None
            if session is not None and base_link is not None:
                if session.link is not base_link:
                    wrapper = session.link
                session.link = base_link           # (without a fault wrapper)
            if session is not None and not keep:
                if session is self._dut:
                    self._dut = None
                session.close(stop=clean)
            if wrapper is not None and not keep:   # (its DUT is closed: the link under
                wrapper.shutdown()                 #  it is shut already, a no-op)
        return result_of(plan, record_columns(run.rec, done), periods=done, trip=run.trip,
                         host_wall_s=time.perf_counter() - t_wall, target=self.name,
                         timing=options.timing, link=options.dut.link, dut=run.dut_ident,
                         link_stats=run.link_stats, error=run.error, events=run.events,
                         late_fraction_max=options.late_fraction_max,
                         dut_build=run.dut_build, dut_settings=run.dut_settings)


def _close_dut(duts: list, claims: list) -> None:
    """(weakref.finalize / interpreter exit) the DUT of a target nobody closed."""
    while duts:
        duts.pop().close(stop=True)
    while claims:
        claims.pop().release()


def _quiet(link) -> None:
    """Before a run on a session's link: drop what is already in (a late answer of the
    last run) and start the run's counters and events from zero."""
    from drivers.link import LinkStats
    for _ in range(10_000):
        if link.recv(0.0) is None:
            break
    link.stats = LinkStats()
    link.events.clear()
    link.event_counts = {}


def _link_stats(link) -> dict:
    """The link's counters, with every event counted by kind (kept in the list or not)."""
    return {**link.stats.as_dict(), "events_by_kind": dict(link.event_counts)}


def _events(link) -> list:
    """Link events as plain dicts, times relative to the run (wall clock)."""
    if not link.events:
        return []
    t0 = link.events[0].time_s
    return [{"time_s": e.time_s - t0, "kind": e.kind, "detail": e.detail} for e in link.events]


def _record(run: "_Run", k: int) -> np.ndarray:
    """Record the start of period k (true state, the sample's view); return the sample."""
    row = run.rec[k]
    record_plant(row, run.emu.state, run.theta_ref[k], run.load_t, run.load_v)
    meas = run.emu.sample()
    record_sample(row, run.view, run.c, run.theta_ref[k], meas)
    return meas


def _apply(run: "_Run", k: int, act: Actuation | None, state: int) -> bool:
    """Step the plant with ``state``; False when it tripped (the run ends)."""
    row = run.rec[k]
    if act is not None:
        row[R_LOOP_TIME_DUT] = act.loop_time_us
    try:
        run.emu.step(state)
    except PlantTrip as trip:
        run.trip = trip.reason
    horizon, fault = answer_fields(act)
    record_answer(row, state, horizon, run.emu.applied_state, fault)
    return run.trip is None


def answer_fields(act: Actuation | None) -> tuple[float, float]:
    """(horizon, fault code) of an answer for the record: NaN, NaN without one; with
    ACT_FAULT the horizon field is the DUT's fault code (docs/protocol.md). Always floats:
    an int would make numba compile a second version mid-run."""
    if act is None:
        return np.nan, np.nan
    if act.flags & ACT_FAULT:
        return np.nan, float(act.horizon)
    return float(act.horizon), 0.0


def _lost(dut, k: int, ts: float, err: Exception) -> DutError:
    """A LinkError mid-run, re-raised with what an engineer needs to know."""
    time.sleep(0.05)   # let a crashed DUT's exit status arrive
    code = dut.proc.poll() if dut.proc is not None else None
    status = f"; the DUT process exited with code {code}" if code is not None else ""
    return DutError(f"the DUT link {dut.link.name} was lost at period {k} (last good seq "
                    f"{seq16(k - 1) if k else 'none'}), {k * ts:.4f} s of the run done: "
                    f"{err}{status}{dut.stderr_tail()}")


@dataclass
class _Run:
    """Everything a timing loop works on, for one run (mutable while the run goes)."""

    plan: RunPlan
    options: EmulatedOptions
    theta_ref: np.ndarray
    rec: np.ndarray                 # recorder.new_record(n)
    c: np.ndarray                   # the controller parameters (Kp, decoding) as an array
    log: object = None              # open RunLog: written every LIVE_LOG_PERIODS (lockstep)
    view: np.ndarray = field(default_factory=new_view)
    dut: DutSession | None = None
    emu: PlantEmulator | None = None
    path: "_ReferencePath | None" = None
    dut_ident: str | None = None
    dut_build: str | None = None
    dut_settings: dict | None = None
    trip: str | None = None
    error: str | None = None
    link_stats: dict | None = None
    events: list = field(default_factory=list)

    load_t: np.ndarray | None = None      # the load schedule's breakpoints
    load_v: np.ndarray | None = None
    #: a bus other sessions may share (CAN): ACTUATIONs that cannot be this DUT's are
    #: counted as foreign_frames (point to point they stay stale: no one else is there)
    shared_bus: bool = False
    #: the answer taken for each seq: seq → (period, Actuation)
    answers: dict = field(default_factory=dict)

    def flush(self, upto: int) -> None:
        if self.log is not None:
            from hil.run.log_run import with_derived
            self.log.write_blocks(with_derived(record_columns(self.rec, upto, copy=False)),
                                  upto, self.plan.ts_s)


def _foreign(run: _Run, k: int, msg: Actuation) -> bool:
    """Is ``msg`` — an ACTUATION not taken as the answer of period k, the latest period
    sent — another session's? Counted as a foreign frame if so (else the caller counts
    it stale: this DUT's duplicate or late answer). Only on a shared bus: a seq this run
    has not sent yet, or an answer for a period that differs from the one taken for it
    (this DUT re-sends the stored answer, docs/protocol.md section 2)."""
    if not run.shared_bus:
        return False
    link = run.dut.link
    back = (seq16(k) - msg.seq) % SEQ_MODULO
    if back > k:
        link.foreign_frame(f"actuation seq {msg.seq} at period {k}: this run has not sent "
                           "that seq (another session on the bus)")
        return True
    taken = run.answers.get(msg.seq)
    if taken is not None and taken[0] == k - back and taken[1] != msg:
        link.foreign_frame(f"actuation seq {msg.seq} (state {msg.state}, P {msg.horizon}) "
                           f"differs from the answer taken for period {k - back} (state "
                           f"{taken[1].state}, P {taken[1].horizon}): two talkers answer "
                           "on the bus")
        return True
    return False


def _drain(run: _Run, k: int) -> None:
    """After a lockstep run on a shared bus: classify what is already in (own answers were
    all taken, so anything left is a duplicate or another session's)."""
    link = run.dut.link
    for _ in range(10_000):
        msg = link.recv(0.0)
        if msg is None:
            return
        if isinstance(msg, Actuation) and not _foreign(run, k, msg):
            link.stats.stale += 1


def _guarded(loop):
    """Run a timing loop; a LinkError becomes a DutError naming period, seq and time.

    Python's cyclic garbage collector is off while the loop runs: a full collection
    walks every object of the process (numba's and numpy's included) and must not land
    inside a paced period. The loop makes no reference cycles; what it allocates is
    freed by reference counting as before.
    """
    def wrapper(run: _Run) -> int:
        collecting = gc.isenabled()
        gc.disable()
        try:
            return loop(run)
        except LinkError as err:
            raise _lost(run.dut, run.emu.period, run.emu.config.ts_s, err) from err
        finally:
            if collecting:
                gc.enable()
    return wrapper


@_guarded
def _lockstep(run: _Run) -> int:
    """Each period waits for its answer. A path that can does the periods that go the
    simple way in one call (``simple_periods``: one good answer each, no retry), up to
    the next live-log block; the rest, and what it hands back, go period by period."""
    path, options = run.path, run.options
    n = run.theta_ref.size
    fused = not run.shared_bus      # (a shared bus books every answer: run.answers)
    k = 0
    while k < n:
        if k and k % LIVE_LOG_PERIODS == 0:
            run.flush(k)
        how = AS_USUAL
        if fused:
            stop = min(n, (k // LIVE_LOG_PERIODS + 1) * LIVE_LOG_PERIODS)
            k, how = path.simple_periods(k, stop, options.response_timeout_s)
            if how is TRIPPED:
                return k + 1
            if k == stop:
                continue
        if not _lockstep_period(run, k, how):
            return k + 1
        k += 1
    return n


def _lockstep_period(run: _Run, k: int, how) -> bool:
    """Period k the readable way, from where ``simple_periods`` left it (``how``); False
    when the plant tripped (the run ends)."""
    dut, path, options = run.dut, run.path, run.options
    link = dut.link
    if how is AS_USUAL:
        path.record(k)
    act = None
    for attempt in range(options.retries + 1):
        if isinstance(how, Sent) and attempt == 0:
            t_sent, first = how.t_sent_s, how.first
        else:
            t_sent, first = time.perf_counter(), []
            path.send(k)
        deadline = t_sent + options.response_timeout_s
        while act is None:
            if first:
                msg = first.pop()
            else:
                remaining = deadline - time.perf_counter()
                if remaining <= 0:
                    break
                msg = path.receive(k, remaining)
            if isinstance(msg, Actuation):
                if msg.seq == seq16(k):
                    act = msg
                    run.answers[msg.seq] = (k, msg)
                elif not _foreign(run, k, msg):
                    link.stats.stale += 1
                    link.event("stale", f"actuation seq {msg.seq} while waiting for "
                                        f"{seq16(k)} (duplicate or out of order)")
        if act is not None:
            run.rec[k, R_RESPONSE] = (time.perf_counter() - t_sent) * 1e6
            break
        dut.check_alive(f"at period {k}")
        link.event("retry", f"no actuation for period {k} (seq {seq16(k)}) within "
                            f"{options.response_timeout_s:g} s, attempt {attempt + 1}")
    if act is None:
        raise DutError(f"the DUT stopped answering on {link.name}: no actuation for period "
                       f"{k} (last good seq {seq16(k - 1) if k else 'none'}) after "
                       f"{options.retries + 1} attempts of {options.response_timeout_s:g} s; "
                       f"{k * run.emu.config.ts_s:.4f} s of the run done{dut.stderr_tail()}")
    return path.apply(k, act, act.state)


def _spin_until(t_ns: int, give_way=None) -> None:
    while time.perf_counter_ns() < t_ns:
        if give_way is not None:
            give_way()


def _no_wait() -> None:
    pass


def _pinned(loop):
    """Run a real-time loop on ``options.cpu`` (this thread only; restored after)."""
    def wrapper(run: _Run) -> int:
        cpu = run.options.cpu
        if cpu is None:
            return loop(run)
        before = os.sched_getaffinity(0)
        os.sched_setaffinity(0, {cpu})
        try:
            return loop(run)
        finally:
            os.sched_setaffinity(0, before)
    return wrapper


@_pinned
@_guarded
def _realtime(run: _Run) -> int:
    dut, emu, path, options, rec = run.dut, run.emu, run.path, run.options, run.rec
    link = dut.link
    n = run.theta_ref.size
    ts = emu.config.ts_s
    ts_ns = int(round(ts * 1e9))
    held = 0
    silent = 0
    # warm up the bench's own jitted paths (plant step, recorder) outside the paced loop
    # (first call ≈ 4 ms), on a scratch plant and record
    scratch = _Run(plan=run.plan, options=options, theta_ref=run.theta_ref,
                   rec=new_record(1), c=run.c, emu=PlantEmulator(emu.config, emu.load),
                   load_t=run.load_t, load_v=run.load_v)
    type(path)(scratch, None, path.sender.truth).warm_up()
    t0 = time.perf_counter_ns() + 2_000_000
    _spin_until(t0)
    path.record(0)
    sent_ns = time.perf_counter_ns()
    path.send(0)
    # sharing its CPU with the DUT, the loop hands the CPU over whenever the DUT can run
    # (sched_yield): else the scheduler may let a woken DUT wait for the rest of the
    # bench's time slice — milliseconds, dozens of late periods
    give_way = os.sched_yield if options.cpu is not None else _no_wait
    for k in range(n):
        deadline = t0 + (k + 1) * ts_ns
        act = None
        while True:
            give_way()
            msg = path.receive(k, 0.0)
            now = time.perf_counter_ns()
            if isinstance(msg, Actuation):
                if msg.seq == seq16(k) and act is None:
                    silent = 0                   # late or not, the DUT is alive
                    act = msg
                    if run.shared_bus:           # (a growing dict: resizes take ms)
                        run.answers[msg.seq] = (k, msg)
                    rec[k, R_RESPONSE] = (now - sent_ns) / 1e3
                elif not _foreign(run, k, msg):
                    silent = 0
                    link.stats.stale += 1
                continue                         # drain everything already received
            if now >= deadline:
                break
            if act is not None:
                _spin_until(deadline, give_way)
                break
        rec[k, R_BENCH_LATENESS] = (time.perf_counter_ns() - deadline) / 1e3
        if act is None:
            rec[k, R_LATE] = 1.0
            link.stats.late += 1
            silent += 1
            link.event("late", f"no actuation for period {k} by its deadline; holding state "
                               f"{held}")
            if silent >= options.max_silent_periods:
                dut.check_alive(f"at period {k}")
                raise DutError(f"the DUT stopped answering on {link.name}: no actuation at "
                               f"all for {silent} periods (since period {k - silent + 1}); "
                               f"{k * ts:.4f} s of the run done{dut.stderr_tail()}")
            state = held
        else:
            state = held = act.state
        sent_ns = path.apply_and_send_next(k, act, state, k + 1 < n)
        if sent_ns is None:
            return k + 1
    return n


def run_emulated(exp, case, point, controller: str, overrides: dict | None = None,
                 plant=None, *, options: EmulatedOptions | None = None,
                 log=None) -> RunResult:
    """One (case, point, controller) of ``exp`` against a DUT (scripts and tests)."""
    target = EmulatedTarget(options)
    try:
        return target.run(plan_run(exp, case, point, controller, overrides, plant), log=log)
    finally:
        target.close()
