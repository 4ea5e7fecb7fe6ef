"""The rungs of the target ladder, listed once: CLI choices, pytest choices, bench files
and the factory all read this table."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class TargetKind:
    name: str
    help: str
    in_bench_file: bool          # allowed as ``[target] kind`` in a bench file


TARGET_KINDS: dict[str, TargetKind] = {k.name: k for k in (
    TargetKind("model", "reference controller in this process (numba), no link", False),
    TargetKind("emulated", "the simulated DSP build in its own process, over a pty or CAN "
                           "(or your program: --dut-cmd / [dut] command)", True),
    TargetKind("sil", "the C firmware's host build, over a pty", True),
    TargetKind("pil", "the C firmware bare metal on an emulated Cortex-M4F (QEMU), over "
                      "its UART on a pty", True),
    TargetKind("hil", "the board the bench file's [link] names", True),
)}
BENCH_TARGET_KINDS = tuple(k.name for k in TARGET_KINDS.values() if k.in_bench_file)


def kinds_help() -> str:
    return "; ".join(f"{k.name}: {k.help}" for k in TARGET_KINDS.values())
