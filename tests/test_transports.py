"""The transport table: every entry parses its own example, prints it back, reads a
bench file's [link], and links the bench to a DUT process it starts."""

import pytest

from drivers.registry import TRANSPORTS, open_child_link, parse_link_spec
from hil.targets.bench_config import parse_bench
from plant_rt.errors import ConfigError


@pytest.mark.parametrize("kind", TRANSPORTS)
def test_each_transport_parses_its_example_and_prints_it_back(kind):
    t = TRANSPORTS[kind]
    spec = parse_link_spec(t.example)
    assert spec.kind == kind and str(spec) == t.example


def test_a_bench_file_link_becomes_a_typed_spec_without_a_string_round_trip():
    serial = parse_bench({"target": {"kind": "hil"},
                          "link": {"url": "/dev/ttyUSB7", "baudrate": 921600}}, "b.toml")
    assert serial.link_spec() == parse_link_spec("serial:/dev/ttyUSB7@921600")
    can = parse_bench({"target": {"kind": "hil"},
                       "link": {"type": "can", "interface": "pcan", "channel": "PCAN_USBBUS1",
                                "bitrate": 1_000_000}}, "b.toml")
    assert can.link_spec() == parse_link_spec("can:pcan:PCAN_USBBUS1@1000000")


def test_an_unknown_transport_names_the_choices():
    with pytest.raises(ConfigError, match="'serial:URL\\[@BAUD\\]'.*'can:INTERFACE"):
        parse_link_spec("usb:/dev/x")
    with pytest.raises(ConfigError, match="choose one of serial, can"):
        open_child_link("usb")


def test_a_serial_child_link_is_a_fresh_pty():
    child = open_child_link("serial")
    try:
        assert child.dut_spec.startswith("serial:/dev/pts/")
        child.dut_has_opened()
    finally:
        child.link.shutdown()
        child.close()


def test_events_past_the_list_limit_are_counted_not_lost_silently():
    from drivers.registry import open_link
    link = open_link("serial:loop://")
    try:
        for k in range(1322):
            link.event("late" if k % 2 else "stale", f"period {k}")
        assert len(link.events) == 1000 and link.stats.events_dropped == 322
        assert link.event_counts == {"stale": 661, "late": 661}
        assert link.events[-1].detail == "period 1321"      # the latest are kept
    finally:
        link.shutdown()
