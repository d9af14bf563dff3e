"""Rig link protocol version 1: fixed-size little-endian UDP frames with a CRC-32 (docs/rig-link.md).

Every frame: a 16-byte header (magic, version, type, payload length, session id, sequence
number), the payload, then CRC-32 (zlib.crc32, IEEE 802.3) of everything before it. Standard
library only, so the emulator and small test processes load it without numpy.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass

MAGIC = b"RLNK"
VERSION = 1

# frame types
HELLO = 1  # worker -> rig: open a session
WELCOME = 2  # rig -> worker: session accepted, rig identity and channel layout
REJECT = 3  # rig -> worker: session refused, with the reason
COMMAND = 4  # worker -> rig, every loop period
MEASUREMENT = 5  # rig -> worker, every rig cycle
BYE = 6  # either way: the session ends (the rig nulls its valves)

HEADER = struct.Struct("<4sBBHII")  # magic, version, type, payload length, session id, sequence
CRC = struct.Struct("<I")

# payloads
HELLO_PAYLOAD = struct.Struct(
    "<IHHH2x"
)  # nonce, loop period [us], actuators wanted, response channels wanted
WELCOME_PAYLOAD = struct.Struct("<IHHBB2x32s8B")
# nonce echo, rig cycle [us], command watchdog [ms], actuators, response channels, rig identity (UTF-8,
# NUL padded), response channel codes (RESPONSE_CHANNELS, 0 = unused)
REJECT_PAYLOAD = struct.Struct("<IH2x56s")  # nonce echo, reason code, reason text (UTF-8, NUL padded)
COMMAND_PAYLOAD = struct.Struct(
    "<ffIHH"
)  # u front [V], u rear [V], last measurement seq seen, flags, reserved
MEASUREMENT_PAYLOAD = struct.Struct("<QIIffffffff4f")
# rig clock [us], last command seq applied, status bits, x front [m], x rear [m], p_A front, p_B front,
# p_A rear, p_B rear, supply pressure [Pa], spare (0), response channels (4 x f32, SI, see codes)
BYE_PAYLOAD = struct.Struct("<H2x")  # reason code

N_RESPONSES = 4

# COMMAND flags
CMD_HYDRAULICS_ENABLE = 1 << 0  # request hydraulic pressure (the rig's own interlocks decide)
CMD_VALVES_ENABLE = 1 << 1  # follow the valve commands (clear: the rig holds its valves at null)

# MEASUREMENT status bits
ST_HYDRAULICS_ON = 1 << 0  # supply pressure present and within 80 % of nominal
ST_ESTOP = 1 << 1  # an e-stop is pressed (the rig dumps pressure on its own)
ST_INTERLOCK_OPEN = 1 << 2  # a guard/door interlock is open
ST_STROKE_LIMIT = 1 << 3  # the rig's own hard stroke limit tripped (valves nulled by the rig)
ST_COMMAND_WATCHDOG = 1 << 4  # commands stopped for the watchdog time: valves nulled, latched for the session
ST_VALVES_ENABLED = 1 << 5  # the rig is following the valve commands
ST_SENSOR_FAULT = 1 << 6  # the rig's own transducer diagnostics report a fault

STATUS_NAMES = {
    ST_HYDRAULICS_ON: "hydraulics on",
    ST_ESTOP: "e-stop",
    ST_INTERLOCK_OPEN: "interlock open",
    ST_STROKE_LIMIT: "rig stroke limit",
    ST_COMMAND_WATCHDOG: "rig command watchdog",
    ST_VALVES_ENABLED: "valves enabled",
    ST_SENSOR_FAULT: "rig sensor fault",
}
# bits that stop a run at once (with ST_HYDRAULICS_ON cleared)
ST_FAULTS = ST_ESTOP | ST_INTERLOCK_OPEN | ST_STROKE_LIMIT | ST_COMMAND_WATCHDOG | ST_SENSOR_FAULT

# response channel codes (WELCOME lists one per MEASUREMENT response slot)
RESPONSE_CHANNELS = {
    0: ("unused", ""),
    1: ("wheel_pan_front_acc", "m/s^2"),
    2: ("wheel_pan_rear_acc", "m/s^2"),
    3: ("bike_heave_acc", "m/s^2"),
    4: ("bike_pitch_rate", "rad/s"),
}

# REJECT / BYE reason codes
REASON_NONE = 0
REASON_VERSION = 1  # protocol version not supported
REASON_LAYOUT = 2  # channel layout (actuators / response channels) not available
REASON_BUSY = 3  # another session is active
REASON_ESTOP = 4  # e-stop pressed
REASON_SHUTDOWN = 5  # the sender is shutting down
REASON_END_OF_RUN = 6  # the worker's run ended


def describe_status(bits: int) -> str:
    """Plain words for the fault bits set (and hydraulics off), e.g. 'e-stop, hydraulics off'."""
    words = [name for bit, name in STATUS_NAMES.items() if bits & bit and bit & ST_FAULTS]
    if not bits & ST_HYDRAULICS_ON:
        words.append("hydraulics off")
    return ", ".join(words) or "ok"


class FrameError(ValueError):
    """A datagram that is not a valid frame (bad magic, version, length or CRC); never applied."""


@dataclass(frozen=True)
class Header:
    version: int
    kind: int
    session: int
    seq: int


def pack(kind: int, session: int, seq: int, payload: bytes, version: int = VERSION) -> bytes:
    head = HEADER.pack(MAGIC, version, kind, len(payload), session, seq & 0xFFFFFFFF)
    body = head + payload
    return body + CRC.pack(zlib.crc32(body))


_SIZES = {
    HELLO: HELLO_PAYLOAD.size,
    WELCOME: WELCOME_PAYLOAD.size,
    REJECT: REJECT_PAYLOAD.size,
    COMMAND: COMMAND_PAYLOAD.size,
    MEASUREMENT: MEASUREMENT_PAYLOAD.size,
    BYE: BYE_PAYLOAD.size,
}


def unpack(data: bytes) -> tuple[Header, bytes]:
    """(header, payload) of a frame; FrameError for anything that must not be applied."""
    if len(data) < HEADER.size + CRC.size:
        raise FrameError(f"short datagram ({len(data)} bytes)")
    (crc,) = CRC.unpack_from(data, len(data) - CRC.size)
    if zlib.crc32(data[: -CRC.size]) != crc:
        raise FrameError("CRC mismatch")
    magic, version, kind, length, session, seq = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise FrameError("bad magic")
    if len(data) != HEADER.size + length + CRC.size or _SIZES.get(kind) != length:
        raise FrameError(f"bad length {len(data)} for frame type {kind}")
    if version != VERSION and kind not in (HELLO, REJECT):  # a HELLO of another version gets a REJECT
        raise FrameError(f"protocol version {version}, this side speaks {VERSION}")
    return Header(version, kind, session, seq), data[HEADER.size : HEADER.size + length]


def _text(value: str, size: int) -> bytes:
    raw = value.encode("utf-8")[:size]
    return raw + b"\0" * (size - len(raw))


def _untext(raw: bytes) -> str:
    return raw.rstrip(b"\0").decode("utf-8", "replace")


@dataclass(frozen=True)
class Hello:
    nonce: int
    period_us: int = 1000
    actuators: int = 2
    responses: int = N_RESPONSES

    def frame(self, seq: int = 0, version: int = VERSION) -> bytes:
        payload = HELLO_PAYLOAD.pack(self.nonce, self.period_us, self.actuators, self.responses)
        return pack(HELLO, 0, seq, payload, version)

    @classmethod
    def parse(cls, payload: bytes) -> Hello:
        return cls(*HELLO_PAYLOAD.unpack(payload))


@dataclass(frozen=True)
class Welcome:
    nonce: int
    cycle_us: int
    watchdog_ms: int
    actuators: int
    responses: int
    identity: str
    response_codes: tuple[int, ...]

    def frame(self, session: int) -> bytes:
        codes = (list(self.response_codes) + [0] * 8)[:8]
        payload = WELCOME_PAYLOAD.pack(
            self.nonce,
            self.cycle_us,
            self.watchdog_ms,
            self.actuators,
            self.responses,
            _text(self.identity, 32),
            *codes,
        )
        return pack(WELCOME, session, 0, payload)

    @classmethod
    def parse(cls, payload: bytes) -> Welcome:
        nonce, cycle, wd, act, resp, ident, *codes = WELCOME_PAYLOAD.unpack(payload)
        return cls(nonce, cycle, wd, act, resp, _untext(ident), tuple(codes[:resp]))


@dataclass(frozen=True)
class Reject:
    nonce: int
    reason: int
    text: str

    def frame(self) -> bytes:
        return pack(REJECT, 0, 0, REJECT_PAYLOAD.pack(self.nonce, self.reason, _text(self.text, 56)))

    @classmethod
    def parse(cls, payload: bytes) -> Reject:
        nonce, reason, text = REJECT_PAYLOAD.unpack(payload)
        return cls(nonce, reason, _untext(text))


def command_frame(session: int, seq: int, u0: float, u1: float, ack: int, flags: int) -> bytes:
    return pack(COMMAND, session, seq, COMMAND_PAYLOAD.pack(u0, u1, ack & 0xFFFFFFFF, flags, 0))


def parse_command(payload: bytes) -> tuple[float, float, int, int]:
    """(u front [V], u rear [V], ack, flags)."""
    u0, u1, ack, flags, _ = COMMAND_PAYLOAD.unpack(payload)
    return u0, u1, ack, flags


def measurement_frame(
    session: int,
    seq: int,
    clock_us: int,
    ack: int,
    status: int,
    x: tuple[float, float],
    p: tuple[float, float, float, float],
    supply_pa: float,
    responses: tuple[float, float, float, float],
) -> bytes:
    payload = MEASUREMENT_PAYLOAD.pack(
        clock_us, ack & 0xFFFFFFFF, status, x[0], x[1], p[0], p[1], p[2], p[3], supply_pa, 0.0, *responses
    )
    return pack(MEASUREMENT, session, seq, payload)


def parse_measurement(payload: bytes) -> tuple[int, int, int, tuple[float, ...], float, tuple[float, ...]]:
    """(rig clock [us], ack, status, (x0, x1, pA0, pB0, pA1, pB1), supply [Pa], responses)."""
    v = MEASUREMENT_PAYLOAD.unpack(payload)
    return v[0], v[1], v[2], v[3:9], v[9], v[11:15]


def bye_frame(session: int, seq: int, reason: int) -> bytes:
    return pack(BYE, session, seq, BYE_PAYLOAD.pack(reason))


class SequenceGate:
    """Receiver-side rule: apply a frame only if its sequence number is newer than the last applied.

    Counts duplicates (same sequence), reordered/stale ones (older) and the gaps (lost frames).
    Sequence numbers are u32 and compared with serial-number arithmetic (RFC 1982).
    """

    def __init__(self) -> None:
        self.last: int | None = None
        self.applied = 0
        self.duplicates = 0
        self.reordered = 0
        self.lost = 0

    def accept(self, seq: int) -> bool:
        if self.last is None:
            self.last = seq
            self.applied += 1
            return True
        diff = (seq - self.last) & 0xFFFFFFFF
        if diff == 0:
            self.duplicates += 1
            return False
        if diff >= 0x80000000:  # older than the last applied
            self.reordered += 1
            return False
        self.lost += diff - 1
        self.last = seq
        self.applied += 1
        return True
