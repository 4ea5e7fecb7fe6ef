"""docs/writing-test-cases.md §9, the worked fault test with a capture, runs as written:
its three files are taken from the page into a lab folder of their own and pytest runs
them there (a lab's own experiment, thresholds file and test, on the emulated DSP)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_the_fault_example_of_the_docs_runs_as_written(tmp_path):
    page = (ROOT / "docs" / "writing-test-cases.md").read_text()
    section = page[page.index("## 9. A fault test"):]
    blocks = re.findall(r"```(?:python|toml)\n(.*?)```", section, re.S)
    written = []
    for body in blocks:
        name = body.splitlines()[0].split("# ", 1)[1].strip().replace("my-lab/", "")
        path = tmp_path / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(body)
        written.append(name)
    assert sorted(written) == ["testcases/conftest.py", "testcases/lab-thresholds.toml",
                               "testcases/test_x3_cable_off.py"]
    p = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                        "testcases", "--thresholds", "testcases/lab-thresholds.toml"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-2000:]
    assert "1 passed" in p.stdout and "verdict PASS" in p.stdout
