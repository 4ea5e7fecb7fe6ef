"""The ``emulated`` target: the plant here, the controller in another process, every
period's frames over a real transport (pty serial or CAN).

Two timing modes (ARCHITECTURE.md):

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

import time
from dataclasses import dataclass, field

import numpy as np

from drivers.errors import LinkError
from drivers.protocol import (FLAG_LOCKSTEP, FLAG_TRUTH, SENSE_TRIPPED, Actuation, Reference,
                              SensorCur, SensorPos, TruthId, TruthIq, TruthOmega, TruthTheta,
                              seq16)
from plant_rt import layout as PL
from plant_rt.emulator import PlantEmulator
from plant_rt.errors import ConfigError, PlantTrip
from plant_rt.load import load_torque_at

from .closed_loop import RECORD_COLUMNS
from .dut_process import DutOptions, DutSession
from .errors import DutError
from .experiments import Case, Experiment, SweepPoint
from .model_target import RunResult, build_configs, compute_metrics

TIMINGS = ("lockstep", "realtime")


@dataclass(frozen=True)
class EmulatedOptions:
    dut: DutOptions = field(default_factory=DutOptions)
    timing: str = "lockstep"
    response_timeout_s: float = 1.0       # lockstep: wait per attempt
    retries: int = 2                      # lockstep: re-sends of a period before giving up
    max_silent_periods: int = 2000        # realtime: no actuation at all (not even a late
                                          # one) for this many periods = DUT dead
    #: fault injection after the handshake: (tx FaultSpec, rx FaultSpec, seed), see
    #: drivers/faulty_link.py; None in normal runs
    faults: tuple | None = None

    def __post_init__(self):
        if self.timing not in TIMINGS:
            raise ConfigError(f"timing = {self.timing!r} is not allowed: choose one of "
                              f"{', '.join(TIMINGS)}")


def _int32(count: float) -> int:
    """Wrap the plant's unbounded count into the 32-bit signed wire field."""
    return int((int(count) + 2**31) % 2**32 - 2**31)


class _Sender:
    """Encodes one period's sample onto the link."""

    def __init__(self, link, truth: bool):
        self.link = link
        self.truth = truth

    def send(self, k: int, theta_ref: float, meas: np.ndarray, status: int = 0) -> None:
        seq = seq16(k)
        msgs = [Reference(float(theta_ref))]
        if self.truth:
            msgs += [TruthTheta(float(meas[PL.M_THETA_E])), TruthOmega(float(meas[PL.M_OMEGA_E])),
                     TruthId(float(meas[PL.M_ID])), TruthIq(float(meas[PL.M_IQ]))]
        msgs.append(SensorPos(seq=seq, encoder_count=_int32(meas[PL.M_ENC_COUNT]),
                              status=status))
        msgs.append(SensorCur(seq=seq, adc_a=int(meas[PL.M_ADC_A]), adc_b=int(meas[PL.M_ADC_B]),
                              vdc_dv=int(round(meas[PL.M_VDC] * 10))))
        self.link.send_batch(msgs)


#: lockstep runs write their log every this many periods: a killed run keeps its data
LIVE_LOG_PERIODS = 1000


def run_emulated(exp: Experiment, case: Case, point: SweepPoint, controller: str,
                 overrides: dict | None = None, plant=None, *,
                 options: EmulatedOptions | None = None, logger=None) -> RunResult:
    """Run one (case, point, controller) against a DUT process; never leaves one behind.

    ``logger(result) -> RunLog`` opens the run's log before the run starts; lockstep
    runs then write it every LIVE_LOG_PERIODS periods (real-time runs only at the end,
    so that logging never makes a period late).
    """
    options = options or EmulatedOptions()
    plant_cfg, control = build_configs(exp, controller, point, overrides, plant)
    n = int(round(exp.duration_s / plant_cfg.ts_s))
    t = np.arange(n) * plant_cfg.ts_s
    theta_ref = case.reference.values(t)
    truth = control.sensing == "ideal"
    flags = (FLAG_LOCKSTEP if options.timing == "lockstep" else 0) | (FLAG_TRUTH if truth else 0)
    rec = {name: np.full(n, np.nan) for name in RECORD_COLUMNS}
    extra = {"loop_time_dut_us": np.full(n, np.nan), "late": np.zeros(n, dtype=bool),
             "response_us": np.full(n, np.nan), "bench_lateness_us": np.full(n, np.nan)}
    result = RunResult(experiment=exp.id, case=case.label, point=point.label,
                       controller=controller, sensing=exp.sensing, plant=plant_cfg,
                       control=control, data={}, periods_planned=n, periods_done=0, trip=None,
                       host_wall_s=0.0, target=_target_name(options.dut),
                       timing=options.timing, link=options.dut.link)
    done = 0
    t_wall = time.perf_counter()
    session = None
    flush = None
    if logger is not None:
        result.log = logger(result)
        if options.timing == "lockstep":
            from .run_logging import with_derived

            def flush(upto: int) -> None:
                result.log.write_blocks(with_derived({**rec, **extra}), upto, plant_cfg.ts_s)
    try:
        with DutSession(options.dut, control, plant_cfg.ts_s, flags) as dut:
            session = dut
            result.dut = dut.ident.firmware
            dut.reset()
            if options.faults is not None:
                from drivers.faulty_link import FaultyLink
                tx, rx, seed = options.faults
                dut.link = FaultyLink(dut.link, tx=tx, rx=rx, seed=seed)
            emu = PlantEmulator(plant_cfg, case.load)
            loop = _lockstep if options.timing == "lockstep" else _realtime
            t_wall = time.perf_counter()
            sender = _Sender(dut.link, truth)
            done = loop(_Run(dut, emu, sender, theta_ref, rec, extra, options, result,
                             control.kp, flush))
            if result.trip:   # tell the DUT, as the drive's fault line would
                sender.send(done, theta_ref[done - 1], emu.sample(), SENSE_TRIPPED)
            result.link_stats = dut.link.stats.as_dict()
            result.events = _events(dut.link)
            if options.faults is not None:
                result.link_stats["faults_injected"] = dict(dut.link.injected)
    except (DutError, LinkError) as err:
        result.error = str(err)
        if session is not None and session.link is not None:
            result.link_stats = session.link.stats.as_dict()
            result.events = _events(session.link)
        done = max(done, int(np.sum(~np.isnan(rec["applied_state"]))))
    result.host_wall_s = time.perf_counter() - t_wall
    result.periods_done = done
    result.data = {k: v[:done].copy() for k, v in {**rec, **extra}.items()}
    result.metrics = compute_metrics(result, exp)
    if done and np.any(~np.isnan(result.data["loop_time_dut_us"])):
        lt = result.data["loop_time_dut_us"]
        result.metrics.setdefault("loop_time_us", {}).update(
            {"dut_mean": float(np.nanmean(lt)), "dut_max": float(np.nanmax(lt)),
             "dut_p99": float(np.nanpercentile(lt, 99))})
    if options.timing == "realtime" and done:
        late = result.data["late"]
        result.metrics["late_periods"] = int(np.sum(late))
        result.metrics["late_fraction"] = float(np.mean(late))
        bl = result.data["bench_lateness_us"]
        result.metrics["bench_lateness_us"] = {
            "p50": float(np.nanpercentile(bl, 50)), "p99": float(np.nanpercentile(bl, 99)),
            "max": float(np.nanmax(bl))}
    return result


def _target_name(dut: DutOptions) -> str:
    """Which rung of the target ladder this run is on (ARCHITECTURE.md)."""
    if dut.link_spec is not None:
        return "hil"
    if dut.dut_argv is not None:
        return "sil"
    if dut.dut_cmd:
        return "external-sil"
    return "emulated"


def _events(link) -> list:
    """Link events as plain dicts, times relative to the run (wall clock)."""
    if not link.events:
        return []
    t0 = link.events[0].time_s
    return [{"time_s": e.time_s - t0, "kind": e.kind, "detail": e.detail} for e in link.events]


def _record(rec, extra, k, t_k, theta_ref_k, emu, kp, load):
    """Store the true state at the start of period k (``load`` = breakpoint arrays)."""
    st = emu.state
    rec["time_s"][k] = t_k
    rec["theta_ref_rad"][k] = theta_ref_k
    rec["theta_rad"][k] = st[PL.S_THETA_E]
    rec["omega_rad_s"][k] = st[PL.S_OMEGA_E]
    rec["i_d_a"][k] = st[PL.S_ID]
    rec["i_q_a"][k] = st[PL.S_IQ]
    rec["load_nm"][k] = load_torque_at(t_k, load[0], load[1])
    # ω* as the bench sees it (the DUT does not report its own): Kp·(θ* − θ_true)
    rec["omega_ref_rad_s"][k] = kp * (theta_ref_k - st[PL.S_THETA_E])


def _apply(emu, rec, extra, k, act: Actuation, state: int, result) -> bool:
    rec["chosen_state"][k] = state
    if act is not None:
        rec["horizon"][k] = act.horizon
        extra["loop_time_dut_us"][k] = act.loop_time_us
    try:
        emu.step(state)
    except PlantTrip as trip:
        result.trip = trip.reason
        rec["applied_state"][k] = emu.applied_state
        return False
    rec["applied_state"][k] = emu.applied_state
    return True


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
    """Everything a timing loop works on, for one run."""

    dut: DutSession
    emu: PlantEmulator
    sender: _Sender
    theta_ref: np.ndarray
    rec: dict                 # RECORD_COLUMNS arrays
    extra: dict               # emulated-only arrays (lateness, DUT loop time, …)
    options: EmulatedOptions
    result: RunResult
    kp: float
    flush: object = None      # flush(upto): write the live log (lockstep only)


def _guarded(loop):
    """Run a timing loop; a LinkError becomes a DutError naming period, seq and time."""
    def wrapper(run: _Run) -> int:
        try:
            return loop(run, **_unpack(run))
        except LinkError as err:
            raise _lost(run.dut, run.emu.period, run.emu.config.ts_s, err) from err
    return wrapper


def _unpack(run: _Run) -> dict:
    return {"dut": run.dut, "emu": run.emu, "sender": run.sender, "theta_ref": run.theta_ref,
            "rec": run.rec, "extra": run.extra, "options": run.options, "result": run.result,
            "kp": run.kp}


@_guarded
def _lockstep(run, *, dut, emu, sender, theta_ref, rec, extra, options, result, kp) -> int:
    link = dut.link
    n = theta_ref.size
    ts = emu.config.ts_s
    load = emu.load.arrays()
    for k in range(n):
        if run.flush is not None and k and k % LIVE_LOG_PERIODS == 0:
            run.flush(k)
        t_k = k * ts
        _record(rec, extra, k, t_k, theta_ref[k], emu, kp, load)
        meas = emu.sample()
        act = None
        for attempt in range(options.retries + 1):
            t_sent = time.perf_counter()
            sender.send(k, theta_ref[k], meas)
            deadline = t_sent + options.response_timeout_s
            while act is None:
                remaining = deadline - time.perf_counter()
                if remaining <= 0:
                    break
                msg = link.recv(remaining)
                if isinstance(msg, Actuation):
                    if msg.seq == seq16(k):
                        act = msg
                    else:
                        link.stats.stale += 1
                        link.event("stale", f"actuation seq {msg.seq} while waiting for "
                                            f"{seq16(k)} (duplicate or out of order)")
            if act is not None:
                extra["response_us"][k] = (time.perf_counter() - t_sent) * 1e6
                break
            dut.check_alive(f"at period {k}")
            link.event("retry", f"no actuation for period {k} (seq {seq16(k)}) within "
                                f"{options.response_timeout_s:g} s, attempt {attempt + 1}")
        if act is None:
            raise DutError(f"the DUT stopped answering on {link.name}: no actuation for period "
                           f"{k} (last good seq {seq16(k - 1) if k else 'none'}) after "
                           f"{options.retries + 1} attempts of {options.response_timeout_s:g} s; "
                           f"{k * ts:.4f} s of the run done{dut.stderr_tail()}")
        if not _apply(emu, rec, extra, k, act, act.state, result):
            return k + 1
    return n


def _spin_until(t_ns: int) -> None:
    while time.perf_counter_ns() < t_ns:
        pass


@_guarded
def _realtime(run, *, dut, emu, sender, theta_ref, rec, extra, options, result, kp) -> int:
    link = dut.link
    n = theta_ref.size
    ts = emu.config.ts_s
    ts_ns = int(round(ts * 1e9))
    load = emu.load.arrays()
    held = 0
    silent = 0
    # warm up the bench's own jitted paths outside the paced loop (first call ≈ 4 ms)
    PlantEmulator(emu.config, emu.load).step(0)
    load_torque_at(0.0, load[0], load[1])
    t0 = time.perf_counter_ns() + 2_000_000
    _spin_until(t0)
    _record(rec, extra, 0, 0.0, theta_ref[0], emu, kp, load)
    sent_ns = time.perf_counter_ns()
    sender.send(0, theta_ref[0], emu.sample())
    for k in range(n):
        deadline = t0 + (k + 1) * ts_ns
        act = None
        while True:
            msg = link.recv(0.0)
            now = time.perf_counter_ns()
            if isinstance(msg, Actuation):
                silent = 0                       # late or not, the DUT is alive
                if msg.seq == seq16(k) and act is None:
                    act = msg
                    extra["response_us"][k] = (now - sent_ns) / 1e3
                else:
                    link.stats.stale += 1
                continue                         # drain everything already received
            if now >= deadline:
                break
            if act is not None:
                _spin_until(deadline)
                break
        extra["bench_lateness_us"][k] = (time.perf_counter_ns() - deadline) / 1e3
        if act is None:
            extra["late"][k] = True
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
        if not _apply(emu, rec, extra, k, act, state, result):
            return k + 1
        if k + 1 < n:
            _record(rec, extra, k + 1, (k + 1) * ts, theta_ref[k + 1], emu, kp, load)
            sent_ns = time.perf_counter_ns()
            sender.send(k + 1, theta_ref[k + 1], emu.sample())
    return n
