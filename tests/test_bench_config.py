"""Bench files: the example loads; every bad value names the file, table and key."""

import subprocess
import sys
from pathlib import Path

import pytest

from drivers.link_budget import CAN_FRAME_BITS_WORST, link_budget
from hil.targets.bench_config import load_bench, parse_bench
from hil.cli import main
from hil.targets.factory import TargetRequest, open_target
from plant_rt.errors import ConfigError

ROOT = Path(__file__).resolve().parent.parent


def test_example_bench_file_loads_with_defaults():
    cfg = load_bench(ROOT / "bench.example.toml")
    assert cfg.target == "emulated" and cfg.link_type is None and cfg.timing == "lockstep"
    # expect_name is left commented out: a copy must not refuse the user's own firmware
    assert cfg.expect_name is None and cfg.fs_hz == 10_000
    target = open_target(TargetRequest(bench=str(ROOT / "bench.example.toml")))
    assert target.name == "emulated" and target.timing == "lockstep"
    assert target.options.dut.expect_name is None and target.options.dut.link_spec is None
    assert target.link == "socket"       # our own DUT program: the local socket


@pytest.mark.parametrize("kind, command, link, expected", [
    ("emulated", None, None, "socket"), ("sil", None, None, "socket"),
    ("emulated", "my-firmware --port {link}", None, "serial"),
    ("sil", "my-firmware --port {link}", None, "serial"),
    ("emulated", None, "serial", "serial"), ("emulated", None, "can", "can")])
def test_the_default_link_is_the_socket_only_for_our_own_dut_programs(kind, command, link,
                                                                      expected):
    from hil.targets.factory import check_request
    checked = check_request(TargetRequest(kind=kind, dut_cmd=command, link=link))
    assert checked.bench.link_type == expected


@pytest.mark.parametrize("doc, words", [
    ({"target": {"kind": "fpga"}}, "[target] kind = 'fpga' is not allowed: choose one of "
                                   "emulated, sil, pil, hil"),
    ({"link": {"type": "usb"}}, "[link] type = 'usb' is not allowed"),
    ({"link": {"baud": 9600}}, "unknown key [link] baud; allowed are type, url, baudrate"),
    ({"links": {}}, "unknown table [links]"),
    ({"link": {"baudrate": "fast"}}, "[link] baudrate = 'fast' must be a int"),
    ({"timing": {"fs_hz": 0}}, "[timing] fs_hz = 0.0 is out of range: must be 1 … 100000"),
    ({"timing": {"mode": "asap"}}, "[timing] mode = 'asap' is not allowed"),
    ({"timing": {"fs_hz": 5000}}, "[timing] fs_hz = 5000: every experiment runs at the "
                                  "paper's control rate, 10000 Hz"),
    ({"timing": {"late_fraction_max": 1.5}}, "[timing] late_fraction_max = 1.5 is out of "
                                             "range: must be 0.0 … 1.0"),
    ({"station": {"operator": 7}}, "[station] operator = 7 must be a str"),
    ({"timing": {"retries": True}}, "[timing] retries = True must be a int"),
    ({"target": {"kind": "hil"}}, "[link] url is required for target 'hil'"),
    ({"target": {"kind": "sil"}}, "target 'sil' needs [dut] command"),
    ({"link": {"bitrate": 5}}, "[link] bitrate = 5 is out of range"),
])
def test_bad_bench_values_name_the_key(doc, words):
    with pytest.raises(ConfigError) as exc:
        parse_bench(doc, "my-bench.toml")
    assert "my-bench.toml" in str(exc.value) and words in str(exc.value)


def test_malformed_and_missing_bench_files(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[link\ntype = serial\n")
    with pytest.raises(ConfigError, match="bad.toml is not valid TOML"):
        load_bench(bad)
    with pytest.raises(ConfigError, match="not found.*bench.example.toml"):
        load_bench(tmp_path / "absent.toml")


def test_hil_target_with_an_absent_board_fails_clearly(tmp_path, capsys):
    """--target hil on a port that does not exist: one clear line, exit 2, no hang."""
    bench = tmp_path / "board.toml"
    bench.write_text('[target]\nkind = "hil"\n[link]\ntype = "serial"\n'
                     'url = "/dev/ttyUSB_absent_for_test"\n[dut]\nstartup_timeout_s = 1\n')
    runs = tmp_path / "runs"
    code = main(["run", "E7", "--target", "hil", "--bench", str(bench), "--controller", "aave",
                 "--runs-dir", str(runs)])
    err = capsys.readouterr()
    assert code == 2 and err.out == ""
    progress, error = err.err.strip().splitlines()      # what it tried, then why not
    assert progress.startswith("E7 ") and "on target hil" in progress
    assert "cannot reach the board: cannot open serial port '/dev/ttyUSB_absent_for_test'" \
        in error
    # no run happened: no session folder, no log, no runs/latest
    assert not runs.exists() or not any(runs.iterdir())


def test_hil_target_with_a_board_that_never_answers_times_out(tmp_path, capsys):
    """A port that opens but where nothing answers HELLO (here a pty nobody reads)."""
    import os
    import tty
    master, slave = os.openpty()
    tty.setraw(master)
    try:
        bench = tmp_path / "board.toml"
        bench.write_text(f'[target]\nkind = "hil"\n[link]\ntype = "serial"\n'
                         f'url = "{os.ttyname(slave)}"\n[dut]\nstartup_timeout_s = 1\n')
        code = main(["run", "E7", "--target", "hil", "--bench", str(bench),
                     "--controller", "aave"])
        out = capsys.readouterr()
        assert code == 3
        assert "did not answer HELLO within 1 s" in out.err + out.out
    finally:
        os.close(master)
        os.close(slave)


def test_link_budget_numbers():
    """Worst-case stuffed classic CAN frame, 11-bit id, 8 bytes: 111 + ⌊97/4⌋ = 135 bits."""
    assert CAN_FRAME_BITS_WORST == 135
    serial = link_budget("serial", 12_000_000, 10_000, "codes")
    assert serial.bits_down == 3 * 13 * 10 and serial.bits_up == 130 and serial.feasible
    can = link_budget("can", 1_000_000, 10_000, "codes")
    assert not can.feasible
    assert can.bits_down + can.bits_up == 4 * 135
    assert can.max_fs_hz == pytest.approx(0.8 * 1e6 / 540)
    text = can.explain()
    assert "not feasible" in text and "6,750,000 bit/s" in text and "fs ≤ 1,481 Hz" in text


@pytest.mark.timing
def test_realtime_on_an_infeasible_link_is_refused_with_numbers(tmp_path, capsys):
    bench = tmp_path / "slow.toml"
    bench.write_text('[target]\nkind = "hil"\n[link]\ntype = "serial"\nurl = "/dev/ttyS0"\n'
                     'baudrate = 115200\n[timing]\nmode = "realtime"\n')
    assert main(["run", "E7", "--target", "hil", "--bench", str(bench)]) == 2
    err = capsys.readouterr().err
    assert "not feasible in real time" in err and "115,200 bit/s" in err
    assert len(err.strip().splitlines()) == 1


def test_vcan_socketcan_when_the_kernel_has_it():
    """socketcan/vcan matters on lab PCs; these kernels often lack the vcan module."""
    probe = subprocess.run(["unshare", "-n", "sh", "-c",
                            "ip link add dev vcan0 type vcan && ip link set vcan0 up"],
                           capture_output=True, text=True)
    if probe.returncode != 0:
        pytest.skip("socketcan vcan unavailable on this kernel: `ip link add dev vcan0 type "
                    f"vcan` said: {probe.stderr.strip()}")
    script = ("from drivers.registry import open_link; from drivers.protocol import *; "
              "a=open_link('can:socketcan:vcan0','bench'); b=open_link('can:socketcan:vcan0',"
              "'dut'); a.send(Hello()); m=b.recv(1.0); print(type(m).__name__); "
              "a.shutdown(); b.shutdown()")
    out = subprocess.run(["unshare", "-n", "sh", "-c",
                          "ip link add dev vcan0 type vcan && ip link set vcan0 up && "
                          f"{sys.executable} -c \"{script}\""], capture_output=True, text=True)
    assert out.stdout.strip() == "Hello", out.stderr


def test_udp_multicast_without_a_route_is_a_clear_error():
    script = ("from drivers.can_link import CanLink\n"
              "try:\n    CanLink('udp_multicast', '239.74.163.5')\n"
              "except Exception as e:\n    print(type(e).__name__, e)\n")
    out = subprocess.run(["unshare", "-n", sys.executable, "-c", script], capture_output=True,
                         text=True, timeout=60)
    if out.returncode != 0 and "unshare" in out.stderr:
        pytest.skip(f"cannot create a network namespace: {out.stderr.strip()}")
    assert out.stdout.startswith("LinkError cannot open CAN bus udp_multicast:239.74.163.5")
    assert "ip route add 239.0.0.0/8 dev lo" in out.stdout


def test_can_base_id_reaches_the_link_and_is_checked(tmp_path):
    p = tmp_path / "b.toml"
    p.write_text('[target]\nkind = "emulated"\n[link]\ntype = "can"\nbase_id = 0x200\n')
    target = open_target(TargetRequest(bench=str(p)))
    assert target.options.dut.can_base_id == 0x200
    p.write_text('[target]\nkind = "emulated"\n[link]\ntype = "can"\nbase_id = 0x7F0\n')
    with pytest.raises(ConfigError, match=r"\[link\] base_id = 2032: a CAN base identifier "
                                          r"must be an integer 0 … 0x780"):
        load_bench(p)
