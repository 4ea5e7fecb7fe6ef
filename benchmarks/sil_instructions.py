#!/usr/bin/env python
"""Instructions per control period of the C reference firmware, beside the F2812 model.

Run from the repository root::

    python benchmarks/sil_instructions.py            # E8's three controllers, 3 s each
    python benchmarks/sil_instructions.py --quick    # 0.5 s of each stream

For each of E8's configurations (MPSC, conventional NMPSC N = 3, AAVE N2 = 4, and the
aave-rising variant with N2 = 4, whose horizon keeps moving as the paper's bench did, on the
E7 setup: realistic sensing, 12-bit ADC codes, encoder counts, 2 N·m load step) it

1. records the sensor stream of a closed-loop run of the Python reference controller
   (plant_rt.PlantEmulator + dsp_sim.controllers.controller_step) and writes it as the exact bytes
   the bench would send (HELLO, CONTROL RESET, per period REFERENCE, SENSOR_POS,
   SENSOR_CUR, then CONTROL STOP);
2. replays that file through the host build of each numeric type with
   ``pmsm_fw --replay FILE --replay-out OUT`` under
   ``valgrind --tool=callgrind --toggle-collect=FUNCTION``, once for ``ctl_step`` (the
   controller: decode, position loop, 8-vector search, horizon law) and once for
   ``pfw_feed`` (everything per received chunk: COBS, CRC, message handling and the
   controller), and divides the instruction count (Ir) by the number of periods;
   The same is measured with builds made with ``-DPMSM_NO_EARLY_EXIT`` (every candidate
   over the whole horizon: 8·P Heun steps, the worst case a timing budget must cover;
   same choices);
3. checks the replayed choices against the Python reference (agreement %);
4. prints a table beside the F2812 model of dsp_sim/controllers/loop_time.py (750 + 3000·P cycles at
   150 MHz, i.e. 5 µs + 20 µs·P), mean over the same periods.

Host instructions (x86-64 here) are not C28x cycles: the two columns are shown side by
side, not converted. The early exit of the search (a candidate stops once its partial
cost reaches the best full cost) means the host evaluates fewer than 8·P Heun steps; the
F2812 model counts all of them, as the paper's measurements did.

Without valgrind the script says so and exits 0; numbers only, nothing asserted.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import platform
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
if importlib.util.find_spec("plant_rt") is None:     # not pip-installed: use this checkout
    sys.path.insert(0, str(REPO))

CONFIGS = (("mpsc", "mpsc", 1), ("nmpsc N=3", "nmpsc", 3), ("aave N2=4", "aave", 4),
           ("aave-rising N2=4", "aave-rising", 4))
TOTALS = re.compile(r"^(?:summary|totals):\s*(\d+)", re.M)


def record(controller: str, n2: int, seconds: float | None):
    """Sensor stream + reference choices of one closed-loop run on the E7 setup."""
    from dsp_sim.controllers import layout as CL
    from dsp_sim.controllers.controller import controller_reset, controller_step
    from hil.plan.experiments import EXPERIMENTS, SweepPoint
    from hil.plan.run_plan import build_configs
    from plant_rt.emulator import PlantEmulator
    exp = EXPERIMENTS["E8"]
    if seconds:
        exp = dataclasses.replace(exp, duration_s=seconds)
    case = exp.cases[0]
    point = SweepPoint(controller, (("n2", n2),))
    plant_cfg, control = build_configs(exp, controller, point)
    n = int(round(exp.duration_s / plant_cfg.ts_s))
    theta_ref = case.reference.values(np.arange(n) * plant_cfg.ts_s)
    emu = PlantEmulator(plant_cfg, case.load)
    c, x, out = control.as_array(), np.zeros(CL.NX), np.zeros(CL.NO)
    controller_reset(c, x)
    meas = np.zeros((n, 8))
    states, horizons = np.zeros(n, dtype=int), np.zeros(n, dtype=int)
    for k in range(n):
        meas[k] = emu.sample()
        states[k] = controller_step(c, x, theta_ref[k], meas[k], out)
        horizons[k] = out[CL.O_HORIZON]
        emu.step(int(states[k]))
    return control, theta_ref, meas, states, horizons


def wire_bytes(theta_ref, meas, control) -> bytes:
    """The bench's bytes: HELLO, the run's settings (PARAM_SET, protocol v2), RESET, the
    periods, STOP."""
    from drivers.framing import encode_frame
    from drivers.protocol import (FLAG_LOCKSTEP, Command, Control, Hello, ParamSet, Reference,
                                  SensorCur, SensorPos, seq16)
    from dsp_sim.controllers.wire_parameters import wire_settings
    from hil.targets.emulated import _int32
    from plant_rt import layout as PL
    out = [encode_frame(Hello(flags=FLAG_LOCKSTEP))]
    out += [encode_frame(ParamSet(pid=pid, value=raw))
            for pid, raw in wire_settings(control).items()]
    out.append(encode_frame(Control(command=Command.RESET)))
    for k in range(theta_ref.size):
        m, seq = meas[k], seq16(k)
        out += [encode_frame(Reference(float(theta_ref[k]))),
                encode_frame(SensorPos(seq=seq, encoder_count=_int32(m[PL.M_ENC_COUNT]))),
                encode_frame(SensorCur(seq=seq, adc_a=int(m[PL.M_ADC_A]),
                                       adc_b=int(m[PL.M_ADC_B]),
                                       vdc_dv=int(round(m[PL.M_VDC] * 10))))]
    out.append(encode_frame(Control(command=Command.STOP)))
    return b"".join(out)


def actuations(path: Path):
    from drivers.framing import Deframer, decode_frame
    from drivers.protocol import Actuation
    msgs = [decode_frame(p) for p in Deframer().feed(path.read_bytes())]
    return [m for m in msgs if isinstance(m, Actuation)]


def callgrind_ir(argv, function: str, workdir: Path) -> int:
    out = workdir / f"callgrind.{function}.out"
    cmd = ["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}",
           f"--toggle-collect={function}", *argv]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=1200)
    if proc.returncode != 0:
        raise RuntimeError(f"valgrind failed ({proc.returncode}): {proc.stderr[-2000:]}")
    m = TOTALS.search(out.read_text())
    if not m:
        raise RuntimeError(f"no totals in {out}")
    return int(m.group(1))


def build_worst_case(numeric: str, folder: Path) -> Path | None:
    """The host build with -DPMSM_NO_EARLY_EXIT in ``folder`` (None without make)."""
    from hil.targets import sil_build as sil
    make = shutil.which("make")
    if make is None:
        return None
    target = folder / f"pmsm_fw_{numeric}"
    subprocess.run([make, "--no-print-directory", "-C", str(sil.FIRMWARE), f"CC={sil.compiler()}",
                    f"BUILD={folder}", "EXTRA_CFLAGS=-DPMSM_NO_EARLY_EXIT", str(target)],
                   check=True, capture_output=True, text=True)
    return target


def replay_argv(binary, control, stream: Path, answers: Path) -> list:
    """(``control`` is in the stream: PARAM_SET frames, see wire_bytes.)"""
    return [str(binary), "--replay", str(stream), "--replay-out", str(answers)]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="0.5 s streams instead of 3 s")
    args = ap.parse_args(argv)
    from hil.targets import sil_build as sil
    from dsp_sim.controllers.loop_time import F2812_CLOCK_HZ, f2812_cycles
    if shutil.which("valgrind") is None:
        print("SKIP: valgrind not installed (apt-get install valgrind): no instruction counts")
        return 0
    try:
        binaries = {n: sil.build(n) for n in sil.NUMERICS}
    except sil.SilUnavailable as err:
        print(f"SKIP: {err}")
        return 0
    seconds = 0.5 if args.quick else None
    print(f"machine: {platform.machine()} {platform.processor() or ''}; "
          f"{subprocess.run(['valgrind', '--version'], capture_output=True, text=True).stdout.strip()}")
    rows = []
    with tempfile.TemporaryDirectory(prefix="sil-ir-") as tmp:
        work = Path(tmp)
        worst = {n: build_worst_case(n, work / "worst") for n in sil.NUMERICS}
        for label, controller, n2 in CONFIGS:
            control, theta_ref, meas, ref_states, ref_p = record(controller, n2, seconds)
            stream = work / f"{controller}.bin"
            stream.write_bytes(wire_bytes(theta_ref, meas, control))
            n = theta_ref.size
            f2812 = f2812_cycles(ref_p)
            for numeric, binary in binaries.items():
                answers = work / f"{controller}.{numeric}.out"
                cmd = replay_argv(binary, control, stream, answers)
                ir_ctl = callgrind_ir(cmd, "ctl_step", work)
                ir_all = callgrind_ir(cmd, "pfw_feed", work)
                acts = actuations(answers)
                states = np.array([a.state for a in acts])
                agree = float(np.mean(states == ref_states)) if states.size == n else float("nan")
                ir_worst = float("nan")
                if worst[numeric] is not None:
                    answers_w = work / f"{controller}.{numeric}.worst.out"
                    ir_worst = callgrind_ir(replay_argv(worst[numeric], control, stream,
                                                        answers_w), "ctl_step", work) / n
                    same = [a.state for a in actuations(answers_w)] == list(states)
                    if not same:
                        print(f"note: {label} {numeric}: the no-early-exit build chose "
                              "differently")
                rows.append((label, numeric, n, float(np.mean(ref_p)), ir_ctl / n, ir_worst,
                             ir_all / n, 100 * agree, float(np.mean(f2812)),
                             float(np.mean(f2812)) / F2812_CLOCK_HZ * 1e6))
    header = ("controller", "build", "periods", "mean P", "Ir/period ctl_step",
              "no early exit", "Ir/period firmware", "agree %", "F2812 model cycles",
              "F2812 model µs")
    table = [header] + [(r[0], r[1], str(r[2]), f"{r[3]:.3f}", f"{r[4]:.0f}", f"{r[5]:.0f}",
                         f"{r[6]:.0f}", f"{r[7]:.3f}", f"{r[8]:.0f}", f"{r[9]:.2f}")
                        for r in rows]
    widths = [max(len(row[i]) for row in table) for i in range(len(header))]
    print()
    print("instructions per control period (callgrind Ir, E8 setup) beside the F2812 model "
          "(750 + 3000·P cycles at 150 MHz)")
    for i, row in enumerate(table):
        print("  ".join(cell.rjust(w) if i and j > 1 else cell.ljust(w)
                        for j, (cell, w) in enumerate(zip(row, widths))))
        if i == 0:
            print("  ".join("-" * w for w in widths))
    print()
    for numeric in binaries:
        pts = [(r[3], r[5]) for r in rows if r[1] == numeric and r[0] in ("mpsc", "nmpsc N=3")]
        if len(pts) == 2 and not any(np.isnan(v) for _, v in pts):
            (p1, i1), (p3, i3) = sorted(pts)
            per_p = (i3 - i1) / (p3 - p1)
            print(f"worst case, {numeric} build: ≈ {i1 - per_p * p1:.0f} + {per_p:.0f}·P host "
                  f"instructions per period ({per_p / 8:.0f} per Heun step and cost term); "
                  "F2812 model: 750 + 3000·P cycles (375 per step)")
    print()
    print("Ir/period ctl_step: the controller alone (mean); no early exit: the same with "
          "-DPMSM_NO_EARLY_EXIT (8·P Heun steps every period, the worst case); firmware: "
          "+ framing, CRC, message handling (pfw_feed). Host instructions are not C28x "
          "cycles.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
