"""Helpers shared by several test files (imported as `helpers`: tests/ is on sys.path)."""

import json
import os
import shlex
import shutil
import subprocess
import sys
from html.parser import HTMLParser

import pytest


def plant_1khz_unprotected():
    """The plant at 1 kHz with its protections off, for real-time tests that a busy host
    must still keep up with (the 10 kHz controller is not tuned for 1 kHz: it would trip)."""
    from plant_rt.params import PlantConfig, ProtectionParams
    return PlantConfig(ts_s=1e-3, protection=ProtectionParams(max_current_a=1e6,
                                                              max_speed_rpm=1e6))


#: tests/fake_dut.py: the reference simulated DSP plus one injected misbehaviour
FAKE_DUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "fake_dut.py")


def fake_dut(*flags: str) -> str:
    """A ``[dut] command`` / ``--dut-cmd`` that runs tests/fake_dut.py with ``flags``
    (``{link}`` is left for the bench to fill in)."""
    return " ".join((shlex.quote(sys.executable), shlex.quote(FAKE_DUT), "--link {link}",
                     *flags))


def child_processes(parent: int | None = None) -> dict[int, str]:
    """Live (non-zombie) children of ``parent`` (default: this process): pid → command line."""
    me, out = parent or os.getpid(), {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
            if int(fields[1]) != me or fields[0] == "Z":
                continue
            with open(f"/proc/{entry}/cmdline", "rb") as fh:
                out[int(entry)] = fh.read().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
    return out


class HtmlBalance(HTMLParser):
    """Records tags seen and every end tag that does not close the innermost open one."""

    VOID = {"area", "base", "br", "col", "embed", "hr", "img", "input", "link", "meta",
            "param", "source", "track", "wbr"}

    def __init__(self):
        super().__init__()
        self.stack, self.errors, self.seen = [], [], set()

    def handle_starttag(self, tag, attrs):
        self.seen.add(tag)
        if tag not in self.VOID:
            self.stack.append(tag)

    def handle_startendtag(self, tag, attrs):
        self.seen.add(tag)

    def handle_endtag(self, tag):
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(f"</{tag}> closes {self.stack[-1:]} at {self.getpos()}")
            if tag in self.stack:
                while self.stack.pop() != tag:
                    pass
        else:
            self.stack.pop()


def run_in_netns(script: str, cwd=None, timeout_s: float = 300) -> dict:
    """Run a Python script in a private network namespace with a multicast route on lo;
    return the JSON of its last line of output.

    udp_multicast needs that route (without it the sender gets ENETUNREACH); a namespace
    keeps the host's routing untouched and the traffic on this machine's loopback only.
    """
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        pytest.skip("CAN over udp_multicast needs `unshare` and `ip` (util-linux, iproute2) "
                    "to make a private network namespace with a multicast route")
    probe = subprocess.run(["unshare", "-n", "true"], capture_output=True)
    if probe.returncode != 0:
        pytest.skip(f"cannot create a network namespace (unshare -n): "
                    f"{probe.stderr.decode().strip()} — needs root or CAP_SYS_ADMIN")
    shell = ("ip link set lo up && ip route add 239.0.0.0/8 dev lo && "
             f"exec {shlex.quote(sys.executable)} -c {shlex.quote(script)}")
    out = subprocess.run(["unshare", "-n", "sh", "-c", shell], capture_output=True, text=True,
                         timeout=timeout_s, cwd=cwd)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def read_page(path) -> str:
    """A report page's HTML without its ``<wbr>`` break hints (reports.render.breakable
    puts one after each ``_``, ``/``, ``::`` … of a name), so a test finds a metric or
    test name as it is written."""
    from pathlib import Path
    return Path(path).read_text(encoding="utf-8").replace("<wbr>", "")
