"""A misbehaving DUT for fault tests: the reference simulated DSP plus injected faults.

    python tests/fake_dut.py --link serial:/dev/pts/N [--die-after K] [--silent-after K]
        [--late-every K --late-s S] [--duplicate] [--stale-first] [--garbage-every K]
        [--version V] [--unknown-can-id] [--close-port-after K] [--constant-state S]
        [--refuse NAME] [--misreport NAME] [--without-controller NAME]

``--close-port-after K`` closes the DUT's end of the link (the pty slave, or its CAN
socket) after K answers and stays alive, as a board whose UART or CAN controller died
would; ``--constant-state S`` answers every sample with switching state S (a stuck
gate driver: one active vector for ever).

It takes its settings over the wire as the simulated DSP does (protocol v2);
``--version 1`` makes it a version-1 DUT (IDENT only: it cannot take settings);
``--refuse NAME`` answers every PARAM_SET of parameter NAME with NACK UNSUPPORTED;
``--misreport NAME`` reads parameter NAME back as 1.5 times what it holds;
``--without-controller NAME`` is a build without controller NAME: a PARAM_SET of
``controller`` to NAME is answered NACK UNSUPPORTED, any other controller is taken (its
IDENT_CAPS still claims NAME: a port bug); ``--build-without NAME`` is the same build
done right: NAME is also left out of IDENT_CAPS controller_mask.

Porting bugs, one per conformance clause family (tests/test_conformance.py):
``--first-v2`` is a DUT of the first protocol v2 (no CAP_COMMIT: each write applied at
once, the lambda rule checked per write) — a conforming DUT, not a bug;
``--no-crc-check`` takes frames whatever their CRC; ``--no-resend-cache`` runs the
controller again on a re-sent period; ``--wrong-nack`` answers an out-of-range value with
NACK BAD_VALUE; ``--float32 NAME`` keeps parameter NAME as a 32-bit float (a port to a DSP
whose ``double`` is 32 bit); ``--window-late`` gives the window speed estimator the
previous period's encoder count (an estimator off by one period).

Each fault is a real behaviour on the real transport (bytes on a pty, frames on a
CAN bus), so the bench under test is exercised end to end.
"""

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import struct  # noqa: E402

import numpy as np  # noqa: E402

from drivers.protocol import (Actuation, Ident, IdentCaps, Nack, NackReason,  # noqa: E402
                              ParamGet, ParamSet, ParamValue, SensorCur, SensorPos)
from dsp_sim import kernels as K  # noqa: E402
from dsp_sim.controllers.wire_parameters import BY_NAME, decode_value, encode_value  # noqa: E402
from drivers.registry import open_link  # noqa: E402
from dsp_sim.process import SimulatedDsp, warm_up  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--link", required=True)
    ap.add_argument("--die-after", type=int)
    ap.add_argument("--silent-after", type=int)
    ap.add_argument("--late-every", type=int)
    ap.add_argument("--late-s", type=float, default=0.0)
    ap.add_argument("--duplicate", action="store_true")
    ap.add_argument("--stale-first", action="store_true")
    ap.add_argument("--garbage-every", type=int)
    ap.add_argument("--version", type=int)
    ap.add_argument("--unknown-can-id", action="store_true")
    ap.add_argument("--close-port-after", type=int)
    ap.add_argument("--constant-state", type=int)
    ap.add_argument("--refuse")
    ap.add_argument("--misreport")
    ap.add_argument("--without-controller")
    ap.add_argument("--build-without")
    ap.add_argument("--first-v2", action="store_true")
    ap.add_argument("--no-crc-check", action="store_true")
    ap.add_argument("--no-resend-cache", action="store_true")
    ap.add_argument("--wrong-nack", action="store_true")
    ap.add_argument("--float32")
    ap.add_argument("--window-late", action="store_true")
    a = ap.parse_args()
    if a.build_without:
        a.without_controller = a.build_without
    if a.no_crc_check:
        import drivers.serial_link
        drivers.serial_link.decode_packet = _decode_ignoring_crc
    controller = BY_NAME["controller"]
    # as the simulated DSP does: the kernels are compiled (or loaded from numba's cache)
    # before the first frame, else a cold cache makes the first answer seconds late and
    # a test with a short response time-out sees re-sends that no fault of its made
    warm_up("reference")
    dsp = SimulatedDsp()
    if a.first_v2:
        dsp.FEATURES = 0
    link = open_link(a.link, role="dut")
    answered = 0
    previous = None
    while True:
        msg = link.recv(timeout_s=20.0)
        if msg is None:
            return 4
        if a.no_resend_cache and isinstance(msg, SensorCur):
            dsp.asm[K.A_LAST_SEQ] = K.NONE       # forget the stored answer: compute again
        if a.float32 and isinstance(msg, ParamSet) and msg.pid == BY_NAME[a.float32].pid:
            (v,) = struct.unpack("<d", msg.value)
            msg = ParamSet(pid=msg.pid, value=struct.pack("<d", float(np.float32(v))))
        if a.window_late and isinstance(msg, SensorPos):
            count = msg.encoder_count
            if dsp.control.speed_estimator == "window" and previous is not None:
                msg = SensorPos(seq=msg.seq, encoder_count=previous, status=msg.status)
            previous = count
        if a.refuse and isinstance(msg, ParamSet) and msg.pid == BY_NAME[a.refuse].pid:
            link.send(Nack(msg_id=msg.ID, pid=msg.pid, reason=NackReason.UNSUPPORTED))
            continue
        if a.without_controller and isinstance(msg, ParamSet) and msg.pid == controller.pid \
                and decode_value(controller, msg.value) == a.without_controller:
            link.send(Nack(msg_id=msg.ID, pid=msg.pid, reason=NackReason.UNSUPPORTED))
            continue
        reply = dsp.handle(msg)
        if a.wrong_nack and isinstance(reply, Nack) and reply.reason == NackReason.OUT_OF_RANGE:
            reply = Nack(msg_id=reply.msg_id, pid=reply.pid, reason=NackReason.BAD_VALUE)
        if a.misreport and isinstance(msg, ParamGet) and isinstance(reply, ParamValue) \
                and reply.pid == BY_NAME[a.misreport].pid:
            p = BY_NAME[a.misreport]
            print(f"fake_dut: misreporting {p.name}", file=sys.stderr, flush=True)
            reply = ParamValue(pid=p.pid, value=encode_value(p, decode_value(p, reply.value)
                                                             * 1.5))
        if reply == "stop":
            return 0
        if reply is None:
            continue
        if isinstance(reply, tuple) and isinstance(reply[0], Ident):
            if a.build_without:
                caps = reply[1]
                code = dict(controller.choices)[a.build_without]
                reply = (reply[0], IdentCaps(param_mask=caps.param_mask,
                                             controller_mask=caps.controller_mask & ~(1 << code),
                                             features=caps.features), reply[2])
            if a.version is not None:      # another protocol version: IDENT alone
                reply = Ident(version=a.version, fw_major=9, fw_minor=9, name=b"FAKE")
            else:
                link.send_batch(reply)
                continue
        if isinstance(reply, Actuation):
            answered += 1
            if a.die_after is not None and answered > a.die_after:
                os._exit(3)                      # crash: no goodbye, port closed by the OS
            if a.close_port_after is not None and answered > a.close_port_after:
                link.shutdown()                  # the port goes away, the process stays
                print(f"fake_dut: closed {a.link} at {time.time():.6f}", file=sys.stderr,
                      flush=True)
                while True:
                    time.sleep(1.0)
            if a.constant_state is not None:
                reply = Actuation(seq=reply.seq, state=a.constant_state, flags=reply.flags,
                                  horizon=reply.horizon,
                                  loop_time_100ns=reply.loop_time_100ns)
            if a.silent_after is not None and answered > a.silent_after:
                continue                         # alive but mute
            if a.late_every and answered % a.late_every == 0:
                time.sleep(a.late_s)
            if a.garbage_every and answered % a.garbage_every == 0:
                link.write_raw(b"\x07\x13\x37\xff\x00")                 # framing garbage
                link.write_raw(b"\x0c" + b"\x55" * 11 + b"\x00")       # valid COBS, bad CRC
                link.write_raw(b"\x03\x20\x01")                        # truncated: no delimiter…
                link.write_raw(b"\x00")                                # …until here
            if a.unknown_can_id:
                link.send_raw(0x7E0, b"\x01\x02")
            if a.stale_first and reply.seq > 0:
                link.send(Actuation(seq=(reply.seq - 1) % 65536, state=7, horizon=1))
        link.send(reply)
        if a.duplicate and isinstance(reply, Actuation):
            link.send(reply)


def _decode_ignoring_crc(packet: bytes):
    """drivers.framing.decode_packet without the CRC check (the --no-crc-check bug)."""
    from drivers.cobs import CobsDecodeError, cobs_decode
    from drivers.errors import FrameError
    from drivers.protocol import decode
    try:
        raw = cobs_decode(packet)
    except CobsDecodeError as err:
        raise FrameError(str(err)) from err
    if len(raw) != 11:
        raise FrameError(f"frame of {len(raw)} bytes")
    return decode(raw[0], raw[1:9])


if __name__ == "__main__":
    sys.exit(main())
