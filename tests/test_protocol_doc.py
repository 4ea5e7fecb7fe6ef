"""docs/protocol.md's worked examples are what the bench really sends and answers.

The one-period hex dump (E1, period 1000) is parsed from the page, decoded with the
bench's codec and compared with the bench's own encoding of that period of E1; one
controller step with the documented horizon chooses the documented state. The
udp_multicast datagram is decoded with msgpack/python-can as a DUT would.
"""

import re
from pathlib import Path

import numpy as np
import pytest

from drivers.framing import decode_frame, encode_frame
from drivers.protocol import (Actuation, Reference, SensorCur, SensorPos, TruthId, TruthIq,
                              TruthOmega, TruthTheta, decode, seq16)
from dsp_sim.controllers import layout as CL
from dsp_sim.controllers.controller import controller_reset, controller_step
from hil.plan.experiments import EXPERIMENTS
from hil.plan.run_plan import build_configs
from hil.targets.emulated import _int32
from plant_rt import layout as PL
from plant_rt.emulator import PlantEmulator

DOC = (Path(__file__).resolve().parent.parent / "docs" / "protocol.md").read_text()
K = 1000


def _section(title: str) -> str:
    start = DOC.index(title)
    return DOC[start:DOC.index("\n### ", start + 1)]


def _rows(text: str) -> list[tuple[str, bytes, bytes]]:
    """(message name, payload, serial frame) of every table row with hex cells."""
    rows = []
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 4 and cells[2].startswith("`") and re.fullmatch(
                r"`[0-9a-f ]+`", cells[3]):
            rows.append((cells[0], bytes.fromhex(cells[2].strip("`")),
                         bytes.fromhex(cells[3].strip("`"))))
    return rows


@pytest.fixture(scope="module")
def period():
    """What the bench sends in period K of E1 (aave), and the controller's state there."""
    exp = EXPERIMENTS["E1"]
    case, point = exp.cases[0], exp.points()[0]
    plant_cfg, control = build_configs(exp, "aave", point)
    emu = PlantEmulator(plant_cfg, case.load)
    theta_ref = case.reference.values(np.arange(K + 1) * plant_cfg.ts_s)
    c, x, out = control.as_array(), np.zeros(CL.NX), np.zeros(CL.NO)
    controller_reset(c, x)
    for k in range(K + 1):
        m = emu.sample()
        if k == K:
            break
        emu.step(int(controller_step(c, x, theta_ref[k], m, out)))
    seq = seq16(K)
    msgs = [Reference(float(theta_ref[K])), TruthTheta(float(m[PL.M_THETA_E])),
            TruthOmega(float(m[PL.M_OMEGA_E])), TruthId(float(m[PL.M_ID])),
            TruthIq(float(m[PL.M_IQ])),
            SensorPos(seq=seq, encoder_count=_int32(m[PL.M_ENC_COUNT])),
            SensorCur(seq=seq, adc_a=int(m[PL.M_ADC_A]), adc_b=int(m[PL.M_ADC_B]),
                      vdc_dv=int(round(m[PL.M_VDC] * 10)))]
    return msgs, c, x, theta_ref[K], m


def test_the_documented_period_is_what_the_bench_sends(period):
    msgs, *_ = period
    rows = _rows(_section("### Worked example: one period of E1"))
    down = [r for r in rows if r[0] != "ACTUATION"]
    assert [name for name, _, _ in down] == ["REFERENCE", "TRUTH_THETA", "TRUTH_OMEGA",
                                             "TRUTH_ID", "TRUTH_IQ", "SENSOR_POS",
                                             "SENSOR_CUR"]
    for (name, payload, frame), msg in zip(down, msgs):
        assert decode(msg.ID, payload) == msg, name
        assert decode_frame(frame[:-1]) == msg and frame == encode_frame(msg), name


def test_the_documented_answer_is_what_the_controller_chooses(period):
    msgs, c, x, theta_ref, meas = period
    (name, payload, frame), = [r for r in _rows(_section("### Worked example: one period"))
                               if r[0] == "ACTUATION"]
    act = decode_frame(frame[:-1])
    assert isinstance(act, Actuation) and act.pack() == payload
    assert act.seq == K and act.horizon == int(x[CL.X_HORIZON]) == 1
    out = np.zeros(CL.NO)
    # the DUT's sample: only what came over the wire (ideal sensing: the TRUTH values)
    wire = np.zeros_like(meas)
    for slot, msg in ((PL.M_THETA_E, msgs[1]), (PL.M_OMEGA_E, msgs[2]), (PL.M_ID, msgs[3]),
                      (PL.M_IQ, msgs[4])):
        wire[slot] = msg.value
    wire[PL.M_VDC] = msgs[6].vdc_dv / 10.0
    assert controller_step(c, x.copy(), msgs[0].theta_ref_rad, wire, out) == act.state == 3


def test_the_documented_udp_multicast_datagram_decodes():
    msgpack = pytest.importorskip("msgpack")
    pytest.importorskip("can")
    from can.interfaces.udp_multicast.utils import pack_message, unpack_message
    text = _section("### Joining the udp_multicast CAN link")
    block = re.search(r"datagram\n\n((?:      [0-9a-f ]+\n)+)", text).group(1)
    data = bytes.fromhex(" ".join(block.split()))
    assert len(data) == 162 and "162-byte" in text
    doc = msgpack.unpackb(data, raw=False)
    assert list(doc) == ["timestamp", "arbitration_id", "is_extended_id", "is_remote_frame",
                         "is_error_frame", "channel", "dlc", "data", "is_fd",
                         "bitrate_switch", "error_state_indicator"]
    frame = unpack_message(data)
    assert frame.arbitration_id == 0x120 and not frame.is_extended_id and frame.dlc == 8
    act = decode(frame.arbitration_id - 0x100, bytes(frame.data))
    assert act == Actuation(seq=1000, state=3, flags=0, horizon=1, loop_time_100ns=123)
    assert pack_message(frame) == data
