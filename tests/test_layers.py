"""The folder tree is the architecture: the layer contracts hold and nothing imports in a circle.

The contracts are pyproject.toml's ``[tool.importlinter]`` (docs/architecture.md draws
the same layers); ``lint-imports`` checks them on the import graph grimp builds, lazy
imports inside functions included.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import grimp

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("hil", "dsp_sim", "reports", "runrecord", "drivers", "plant_rt")


def test_lint_imports_keeps_every_layer_contract():
    """The installed ``lint-imports`` (the entry point beside this interpreter)."""
    script = Path(sys.executable).with_name("lint-imports")
    cmd = [str(script)] if script.exists() else \
        [sys.executable, "-c", "import sys; from importlinter.cli import lint_imports_command;"
                               " sys.exit(lint_imports_command())"]
    proc = subprocess.run([*cmd, "--no-cache"], cwd=REPO, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
    assert "0 broken" in proc.stdout and "KEPT" in proc.stdout


def _cycles(graph) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.find_modules_directly_imported_by(v):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10_000))
    for module in sorted(graph.modules):
        if module not in index:
            visit(module)
    return found


def test_no_module_imports_itself_through_others():
    """No import circle anywhere, a package's ``__init__`` included (the two the
    architecture review found, cli → pil → cli and pytest_plugin ↔ pytest_verdicts, are
    gone; so is any new one)."""
    cycles = _cycles(grimp.build_graph(*PACKAGES))
    assert not cycles, "import circles: " + "; ".join(" ↔ ".join(c) for c in cycles)


def test_the_bench_package_has_a_handful_of_entries():
    """hil/ is its subpackages (their names are the architecture), not 30 modules side by
    side."""
    entries = sorted(p.name for p in (REPO / "hil").iterdir()
                     if p.name != "__pycache__" and (p.suffix == ".py" or p.is_dir()))
    assert len(entries) <= 10, entries
    assert {"plan", "run", "dut", "targets", "session", "conformance", "pytest_plugin",
            "cli"} <= set(entries)
