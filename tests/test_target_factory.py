"""The one target factory: which options apply where, bench files, per-worker CAN groups.

The CLI and the pytest plugin both translate their options into a TargetRequest; these
tests talk to the factory directly (tests/test_cli.py and tests/test_plugin.py check that
both front ends say the same)."""

import textwrap

import pytest

from hil.targets.base import Target
from hil.targets.factory import TargetRequest, check_request, open_target
from hil.targets.kinds import BENCH_TARGET_KINDS, TARGET_KINDS
from plant_rt.errors import ConfigError


def bench(tmp_path, text, name="b.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return str(path)


def test_every_target_made_satisfies_the_target_protocol():
    for req in (TargetRequest(kind="model"), TargetRequest(kind="emulated")):
        target = open_target(req)
        assert isinstance(target, Target)
        assert target.name == req.kind and target.describe()


@pytest.mark.parametrize("option", ["link", "timing", "dut_cmd"])
def test_dut_options_on_the_model_target_name_the_option(option):
    value = {"link": "can", "timing": "realtime", "dut_cmd": "fw {link}"}[option]
    with pytest.raises(ConfigError, match=f"--{option.replace('_', '-')} applies to a target "
                                          "with a DUT"):
        check_request(TargetRequest(kind="model", **{option: value}))


def test_the_bench_file_chooses_the_target_when_none_is_asked_for(tmp_path):
    path = bench(tmp_path, """
        [target]
        kind = "emulated"
        [dut]
        command = "my-firmware --link {link}"
    """)
    target = open_target(TargetRequest(bench=path))
    assert target.name == "external-sil"           # a program of the user's as the DUT
    assert target.options.dut.dut_cmd == "my-firmware --link {link}"


def test_an_explicit_target_that_contradicts_the_bench_file_is_refused(tmp_path):
    path = bench(tmp_path, """
        [target]
        kind = "sil"
        [dut]
        command = "fw {link}"
    """)
    with pytest.raises(ConfigError, match=r"--target emulated conflicts with the bench file "
                                          r".*b\.toml: its \[target\] kind is 'sil'"):
        check_request(TargetRequest(kind="emulated", bench=path))


def test_a_board_needs_a_bench_file_that_names_one(tmp_path):
    with pytest.raises(ConfigError, match="no --bench given"):
        check_request(TargetRequest(kind="hil"))
    path = bench(tmp_path, "[target]\nkind = \"emulated\"\n")
    with pytest.raises(ConfigError, match=r"--target hil conflicts with the bench file .*"
                                          r"its \[target\] kind is 'emulated'"):
        check_request(TargetRequest(kind="hil", bench=path))


def test_each_xdist_worker_gets_its_own_can_group_but_a_board_keeps_its_channel(tmp_path):
    a = check_request(TargetRequest(kind="emulated", link="can", worker_index=0))
    b = check_request(TargetRequest(kind="emulated", link="can", worker_index=1))
    assert a.bench.can_channel != b.bench.can_channel
    board = bench(tmp_path, """
        [target]
        kind = "hil"
        [link]
        type = "can"
        interface = "socketcan"
        channel = "can0"
    """)
    c = check_request(TargetRequest(bench=board, worker_index=1))
    assert c.kind == "hil" and c.bench.can_channel == "can0"


def test_the_table_of_rungs_is_what_bench_files_and_options_offer():
    assert set(BENCH_TARGET_KINDS) == set(TARGET_KINDS) - {"model"}
    with pytest.raises(ConfigError, match="choose one of model, emulated, sil, pil, hil"):
        check_request(TargetRequest(kind="fpga"))


def test_a_sil_bench_with_a_command_runs_that_command_as_external_sil(tmp_path):
    """The bench file's [dut] command (or --dut-cmd) is the user's program, not the
    reference firmware: its rung is external-sil (the reference build only without one)."""
    path = bench(tmp_path, """
        [target]
        kind = "sil"
        [dut]
        command = "my-firmware --link {link}"
    """)
    target = open_target(TargetRequest(bench=path))
    assert target.name == "external-sil" and target.options.dut.dut_argv is None
    assert target.options.dut.dut_cmd == "my-firmware --link {link}"
    target = open_target(TargetRequest(kind="emulated", dut_cmd="fw {link}"))
    assert target.name == "external-sil" and target.options.keep_dut
