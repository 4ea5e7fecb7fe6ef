"""The bench ⇄ DUT wire protocol: typed messages with fixed 8-byte little-endian payloads.

Every message is one identifier byte plus exactly 8 payload bytes, so the same
codec serves a classic CAN frame (identifier = ``can_base_id`` + message id) and a
serial frame (COBS-stuffed, CRC-16 protected, see :mod:`drivers.framing`).
The layouts are documented for firmware engineers in docs/protocol.md.

Per control period the bench sends REFERENCE, (TRUTH_* in ideal-sensing runs),
SENSOR_POS and SENSOR_CUR; the DUT computes on SENSOR_CUR and answers ACTUATION
with the echoed sequence number.

Protocol version 2 adds configuration between runs: PARAM_SET (id 0x40 + parameter id,
the 8-byte value), PARAM_GET (readback request) answered by PARAM_VALUE (0x60 +
parameter id) or NACK (with a reason code), and IDENT_CAPS / IDENT_BUILD after IDENT
(supported controllers and parameters, firmware build id). The parameters themselves
(ids, types, units, ranges) are the table in ``dsp_sim/controllers/wire_parameters.py``. A
version-1 DUT answers IDENT only: the bench runs it, but cannot configure it.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, fields
from enum import IntEnum
from typing import ClassVar

from drivers.errors import FrameError, UnknownIdError

PROTOCOL_VERSION = 2
#: versions the bench can talk to: a v1 DUT runs, but takes no settings
SUPPORTED_VERSIONS = (1, 2)
PAYLOAD_BYTES = 8
#: PARAM_SET = PARAM_SET_BASE + parameter id, PARAM_VALUE = PARAM_VALUE_BASE + id
PARAM_SET_BASE = 0x40
PARAM_VALUE_BASE = 0x60
PARAM_SLOTS = 32
SEQ_MODULO = 1 << 16
#: CAN identifier = base_id + message id: the default base, and the highest one that keeps
#: every message id (≤ 0x7F) an 11-bit identifier
DEFAULT_BASE_ID = 0x100
MAX_BASE_ID = 0x7FF - 0x7F


class MsgId(IntEnum):
    HELLO = 0x01          # bench → DUT
    IDENT = 0x02          # DUT → bench
    CONTROL = 0x03        # bench → DUT: reset / stop
    PARAM_GET = 0x04      # bench → DUT (v2): read a parameter back
    NACK = 0x05           # DUT → bench (v2): a PARAM_SET / PARAM_GET refused, with a reason
    IDENT_CAPS = 0x06     # DUT → bench (v2): after IDENT: supported parameters, controllers
    IDENT_BUILD = 0x07    # DUT → bench (v2): after IDENT_CAPS: firmware build id
    COMMITTED = 0x08      # DUT → bench (v2, CAP_COMMIT): the staged settings are applied
    REFERENCE = 0x10      # bench → DUT: θ* of the coming sample
    TRUTH_THETA = 0x11    # bench → DUT, ideal sensing only (simulation aid)
    TRUTH_OMEGA = 0x12
    TRUTH_ID = 0x13
    TRUTH_IQ = 0x14
    SENSOR_POS = 0x18     # bench → DUT: encoder count
    SENSOR_CUR = 0x19     # bench → DUT: phase-current codes, DC bus — completes a sample
    ACTUATION = 0x20      # DUT → bench


class Command(IntEnum):
    RESET = 1             # forget controller state (new run)
    STOP = 2              # end of session: the DUT may exit
    COMMIT = 3            # (v2, CAP_COMMIT) check the staged settings together, apply them


class NackReason(IntEnum):
    UNKNOWN_PARAM = 1     # no parameter with this id (in this firmware)
    UNSUPPORTED = 2       # known, but this firmware cannot change it (only its default)
    OUT_OF_RANGE = 3      # outside the range this firmware accepts
    BAD_VALUE = 4         # not finite, not an integer, an unknown enum code, or a
                          # combination the controller refuses (lambda_omega = lambda_i = 0)
    BUSY = 5              # not now (e.g. mid-run); retry after CONTROL RESET


class NackRule(IntEnum):
    """NACK byte 3: which cross-parameter rule a refused write or COMMIT breaks."""

    NONE = 0
    LAMBDAS_BOTH_ZERO = 1  # lambda_omega = lambda_i = 0: the cost would be 0 for every vector


# HELLO mode flags
FLAG_LOCKSTEP = 0x01
FLAG_TRUTH = 0x02         # TRUTH_* frames precede each sample (ideal sensing)
# ACTUATION status flags
ACT_OVERRUN = 0x01        # the DUT's loop time exceeded Ts
ACT_FAULT = 0x02          # the DUT is in a fault state (it holds V0); `horizon` is the code
#: the DUT's fault codes: with ACT_FAULT set, ACTUATION's `horizon` field carries one of
#: these (docs/protocol.md, "Drive protection"); latched until CONTROL RESET
FAULT_NONE = 0
FAULT_OVERCURRENT = 1     # a measured phase current above protect_overcurrent_a
FAULT_NO_MOTION = 2       # current above protect_no_motion_a, the count unchanged for
                          # protect_no_motion_periods: encoder lost or rotor locked
FAULT_UNDERVOLTAGE = 3    # the DC link below protect_vdc_min_v
FAULT_OVERVOLTAGE = 4     # the DC link above protect_vdc_max_v
FAULT_BENCH_TRIP = 5      # a SENSE_TRIPPED sample: the plant's own protection tripped
DUT_FAULTS = {
    FAULT_OVERCURRENT: "over-current",
    FAULT_NO_MOTION: "no motion (encoder lost or rotor locked)",
    FAULT_UNDERVOLTAGE: "DC-link under-voltage",
    FAULT_OVERVOLTAGE: "DC-link over-voltage",
    FAULT_BENCH_TRIP: "bench trip (SENSE_TRIPPED)",
}
# IDENT_CAPS feature bits (byte 5; a DUT of the first v2 sends 0 there)
CAP_COMMIT = 0x01         # PARAM_SETs are staged and applied together by CONTROL COMMIT
# SENSOR_POS status flags
SENSE_TRIPPED = 0x01      # the plant tripped; this is the last sample


def _check_uint(name: str, value: int, bits: int) -> None:
    if not 0 <= int(value) < (1 << bits):
        raise FrameError(f"{name} = {value} does not fit an unsigned {bits}-bit field")


@dataclass(frozen=True)
class Message:
    """Base of all messages; subclasses declare ``ID`` and ``FORMAT`` (struct, 8 bytes)."""

    ID: ClassVar[MsgId]
    FORMAT: ClassVar[str]

    def pack(self) -> bytes:
        try:
            return struct.pack(self.FORMAT, *self._fields())
        except struct.error as err:
            raise FrameError(f"cannot encode {type(self).__name__}: {err}") from err

    def _fields(self) -> tuple:
        return tuple(getattr(self, f.name) for f in fields(self))

    @classmethod
    def unpack(cls, payload: bytes) -> "Message":
        if len(payload) != PAYLOAD_BYTES:
            raise FrameError(f"{cls.__name__} payload must be {PAYLOAD_BYTES} bytes, "
                             f"got {len(payload)}")
        return cls(*struct.unpack(cls.FORMAT, payload))


@dataclass(frozen=True)
class Hello(Message):
    """Bench → DUT at session start: protocol version, control period, mode flags."""

    ID: ClassVar = MsgId.HELLO
    FORMAT: ClassVar = "<HIBB"
    version: int = PROTOCOL_VERSION
    ts_ns: int = 100_000
    flags: int = 0
    reserved: int = 0


@dataclass(frozen=True)
class Ident(Message):
    """DUT → bench answer to HELLO: its protocol version and firmware name/version."""

    ID: ClassVar = MsgId.IDENT
    FORMAT: ClassVar = "<HBB4s"
    version: int = PROTOCOL_VERSION
    fw_major: int = 0
    fw_minor: int = 0
    name: bytes = b"????"

    @property
    def firmware(self) -> str:
        return f"{self.name.decode('ascii', 'replace').rstrip(chr(0))} " \
               f"{self.fw_major}.{self.fw_minor}"


@dataclass(frozen=True)
class Control(Message):
    ID: ClassVar = MsgId.CONTROL
    FORMAT: ClassVar = "<BB6x"
    command: int = Command.RESET
    reason: int = 0

    def _fields(self):
        return (self.command, self.reason)


@dataclass(frozen=True)
class ParamGet(Message):
    """Bench → DUT (v2): send parameter ``pid``'s value back (PARAM_VALUE, or NACK)."""

    ID: ClassVar = MsgId.PARAM_GET
    FORMAT: ClassVar = "<B7s"
    pid: int = 0
    reserved: bytes = bytes(7)        # sent as 0x00, kept as received


@dataclass(frozen=True)
class Nack(Message):
    """DUT → bench (v2): the message ``msg_id`` about parameter ``pid`` is refused."""

    ID: ClassVar = MsgId.NACK
    FORMAT: ClassVar = "<BBBB4s"
    msg_id: int = 0
    pid: int = 0
    reason: int = 0
    #: the cross-parameter rule broken (NackRule), 0 for a value refused on its own
    rule: int = 0
    reserved: bytes = bytes(4)        # sent as 0x00, kept as received

    @property
    def reason_text(self) -> str:
        try:
            return NackReason(self.reason).name
        except ValueError:
            return f"reason {self.reason}"

    @property
    def rule_text(self) -> str:
        try:
            return NackRule(self.rule).name
        except ValueError:
            return f"rule {self.rule}"


@dataclass(frozen=True)
class IdentCaps(Message):
    """DUT → bench (v2), right after IDENT: bit i of ``param_mask`` = parameter id i can
    be set; bit c of ``controller_mask`` = controller code c is implemented; ``features``
    (byte 5) = optional behaviours (CAP_COMMIT), 0 in a DUT of the first v2."""

    ID: ClassVar = MsgId.IDENT_CAPS
    FORMAT: ClassVar = "<IBB2s"
    param_mask: int = 0
    controller_mask: int = 0
    features: int = 0
    reserved: bytes = bytes(2)        # sent as 0x00, kept as received

    @property
    def commits(self) -> bool:
        """Settings are staged and applied together by CONTROL COMMIT (transactional)."""
        return bool(self.features & CAP_COMMIT)


@dataclass(frozen=True)
class Committed(Message):
    """DUT → bench (v2, CAP_COMMIT): answer to CONTROL COMMIT when the staged settings
    were checked together and applied; ``staged`` = how many PARAM_SETs it applied."""

    ID: ClassVar = MsgId.COMMITTED
    FORMAT: ClassVar = "<B7s"
    staged: int = 0
    reserved: bytes = bytes(7)        # sent as 0x00, kept as received


@dataclass(frozen=True)
class IdentBuild(Message):
    """DUT → bench (v2), right after IDENT_CAPS: a build id, 8 ASCII bytes (0x00-padded),
    e.g. a short git hash or a build number."""

    ID: ClassVar = MsgId.IDENT_BUILD
    FORMAT: ClassVar = "<8s"
    build: bytes = b""

    @property
    def text(self) -> str:
        return self.build.decode("ascii", "replace").rstrip("\0")


@dataclass(frozen=True)
class _ParamSlot(Message):
    """A message whose identifier carries a parameter id (0 … PARAM_SLOTS − 1) and whose
    8 bytes are that parameter's value (encoding: dsp_sim/controllers/wire_parameters.py)."""

    BASE: ClassVar[int]
    FORMAT: ClassVar = "<8s"
    pid: int = 0
    value: bytes = bytes(8)

    def __post_init__(self):
        if not 0 <= self.pid < PARAM_SLOTS:
            raise FrameError(f"parameter id {self.pid} is not 0 … {PARAM_SLOTS - 1}")

    @property
    def ID(self) -> int:          # noqa: N802 (the message id, as every message's)
        return self.BASE + self.pid

    def _fields(self) -> tuple:
        return (bytes(self.value),)

    @classmethod
    def unpack(cls, payload: bytes) -> "Message":
        raise TypeError(f"{cls.__name__}: the parameter id is in the message id: use "
                        "unpack_id(msg_id, payload) or decode()")

    @classmethod
    def unpack_id(cls, msg_id: int, payload: bytes) -> "Message":
        if len(payload) != PAYLOAD_BYTES:
            raise FrameError(f"{cls.__name__} payload must be {PAYLOAD_BYTES} bytes, "
                             f"got {len(payload)}")
        return cls(msg_id - cls.BASE, bytes(payload))


@dataclass(frozen=True)
class ParamSet(_ParamSlot):
    """Bench → DUT (v2): set parameter ``pid`` to ``value``; the DUT answers PARAM_VALUE
    with the value it now holds, or NACK."""

    BASE: ClassVar = PARAM_SET_BASE


@dataclass(frozen=True)
class ParamValue(_ParamSlot):
    """DUT → bench (v2): the value parameter ``pid`` holds (answer to PARAM_SET/GET)."""

    BASE: ClassVar = PARAM_VALUE_BASE


@dataclass(frozen=True)
class Reference(Message):
    """θ* (electrical rad) for the sample that follows; float64 so lockstep is bit-exact."""

    ID: ClassVar = MsgId.REFERENCE
    FORMAT: ClassVar = "<d"
    theta_ref_rad: float = 0.0


@dataclass(frozen=True)
class _Truth(Message):
    FORMAT: ClassVar = "<d"
    value: float = 0.0


@dataclass(frozen=True)
class TruthTheta(_Truth):
    ID: ClassVar = MsgId.TRUTH_THETA


@dataclass(frozen=True)
class TruthOmega(_Truth):
    ID: ClassVar = MsgId.TRUTH_OMEGA


@dataclass(frozen=True)
class TruthId(_Truth):
    ID: ClassVar = MsgId.TRUTH_ID


@dataclass(frozen=True)
class TruthIq(_Truth):
    ID: ClassVar = MsgId.TRUTH_IQ


@dataclass(frozen=True)
class SensorPos(Message):
    """Encoder count latched at the start of period ``seq`` (signed 32-bit counter)."""

    ID: ClassVar = MsgId.SENSOR_POS
    FORMAT: ClassVar = "<HiBB"
    seq: int = 0
    encoder_count: int = 0
    status: int = 0
    reserved: int = 0


@dataclass(frozen=True)
class SensorCur(Message):
    """Phase a/b ADC codes and DC-bus voltage (0.1 V units) of period ``seq``."""

    ID: ClassVar = MsgId.SENSOR_CUR
    FORMAT: ClassVar = "<HHHH"
    seq: int = 0
    adc_a: int = 0
    adc_b: int = 0
    vdc_dv: int = 0


@dataclass(frozen=True)
class Actuation(Message):
    """DUT → bench: switching state for sample ``seq``, horizon P, loop time in 0.1 µs."""

    ID: ClassVar = MsgId.ACTUATION
    FORMAT: ClassVar = "<HBBHH"
    seq: int = 0
    state: int = 0
    flags: int = 0
    horizon: int = 1
    loop_time_100ns: int = 0

    def __post_init__(self):
        if not 0 <= self.state <= 7:
            raise FrameError(f"Actuation.state = {self.state} is not a switching state 0 … 7")

    @property
    def loop_time_us(self) -> float:
        return self.loop_time_100ns / 10.0


MESSAGE_TYPES: dict[int, type[Message]] = {
    cls.ID: cls for cls in (Hello, Ident, Control, ParamGet, Nack, IdentCaps, IdentBuild,
                            Committed,
                            Reference, TruthTheta, TruthOmega, TruthId, TruthIq, SensorPos,
                            SensorCur, Actuation)
}
#: the fixed-identifier messages of version 1 (the rest is version 2)
V1_IDS = frozenset({MsgId.HELLO, MsgId.IDENT, MsgId.CONTROL, MsgId.REFERENCE,
                    MsgId.TRUTH_THETA, MsgId.TRUTH_OMEGA, MsgId.TRUTH_ID, MsgId.TRUTH_IQ,
                    MsgId.SENSOR_POS, MsgId.SENSOR_CUR, MsgId.ACTUATION})
for _slot in range(PARAM_SLOTS):
    MESSAGE_TYPES[PARAM_SET_BASE + _slot] = ParamSet
    MESSAGE_TYPES[PARAM_VALUE_BASE + _slot] = ParamValue
PARAM_SET_IDS = frozenset(range(PARAM_SET_BASE, PARAM_SET_BASE + PARAM_SLOTS))
PARAM_VALUE_IDS = frozenset(range(PARAM_VALUE_BASE, PARAM_VALUE_BASE + PARAM_SLOTS))
TRUTH_TYPES = (TruthTheta, TruthOmega, TruthId, TruthIq)


def message_name(msg_id: int) -> str:
    """The name of a message id: ``"HELLO"``, ``"PARAM_SET_04"`` …"""
    if msg_id in PARAM_SET_IDS:
        return f"PARAM_SET_{msg_id - PARAM_SET_BASE:02d}"
    if msg_id in PARAM_VALUE_IDS:
        return f"PARAM_VALUE_{msg_id - PARAM_VALUE_BASE:02d}"
    return MsgId(msg_id).name


def decode(msg_id: int, payload: bytes) -> Message:
    """Typed message from an id and an 8-byte payload; :class:`FrameError` otherwise."""
    cls = MESSAGE_TYPES.get(msg_id)
    if cls is None:
        raise UnknownIdError(f"unknown message id 0x{msg_id:02x}")
    try:
        if issubclass(cls, _ParamSlot):
            return cls.unpack_id(msg_id, bytes(payload))
        return cls.unpack(bytes(payload))
    except (struct.error, TypeError, ValueError) as err:
        raise FrameError(f"bad {cls.__name__} payload {bytes(payload).hex()}: {err}") from err


def seq16(k: int) -> int:
    """Sequence number of period k on the wire (wraps at 2**16)."""
    return k % SEQ_MODULO
