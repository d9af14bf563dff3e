"""Rig link frames: the byte layouts of docs/rig-link.md, the CRC, and the receiver's sequence rules."""

from __future__ import annotations

import re
import struct
import zlib
from pathlib import Path

import pytest

from rig_worker.link import protocol as lp

DOC = Path(__file__).resolve().parents[3] / "docs" / "rig-link.md"


def _doc_bytes(after: str, lines: int) -> bytes:
    """The hex bytes of the worked example in docs/rig-link.md that follows the line containing `after`."""
    text = DOC.read_text()
    block = text[text.index(after) :].split("```")[1].strip().splitlines()[:lines]
    return bytes.fromhex(
        " ".join(re.findall(r"\b[0-9a-f]{2}\b", " ".join(line.split("  ")[0] for line in block)))
    )


def test_the_worked_command_example_in_the_document_is_what_the_code_sends() -> None:
    frame = lp.command_frame(0x12345678, 1, 1.5, -0.25, 7, lp.CMD_HYDRAULICS_ENABLE | lp.CMD_VALVES_ENABLE)
    assert frame == _doc_bytes("The worker's first COMMAND", 3)
    # decoded by hand, as an integrator would: header, payload, CRC-32 over the rest
    magic, version, kind, length, session, seq = struct.unpack_from("<4sBBHII", frame)
    assert (magic, version, kind, length, session, seq) == (b"RLNK", 1, 4, 16, 0x12345678, 1)
    assert struct.unpack_from("<ffIHH", frame, 16) == (1.5, -0.25, 7, 3, 0)
    assert struct.unpack_from("<I", frame, 32)[0] == zlib.crc32(frame[:32]) == 0xA3FDF255
    assert zlib.crc32(b"123456789") == 0xCBF43926  # the check value the document quotes


def test_the_worked_measurement_example_round_trips() -> None:
    status = lp.ST_HYDRAULICS_ON | lp.ST_VALVES_ENABLED
    frame = lp.measurement_frame(
        0x12345678,
        8,
        1234567,
        1,
        status,
        (0.0625, 0.0625),
        (10.6e6, 10.4e6, 10.6e6, 10.4e6),
        21e6,
        (0, 0, 0, 0),
    )
    assert len(frame) == 84 and frame == _doc_bytes("The rig's MEASUREMENT seq 8", 6)
    header, payload = lp.unpack(frame)
    assert (header.kind, header.session, header.seq) == (lp.MEASUREMENT, 0x12345678, 8)
    clock, ack, st, values, supply, responses = lp.parse_measurement(payload)
    assert (clock, ack, st) == (1234567, 1, 0x21)
    assert values == pytest.approx((0.0625, 0.0625, 10.6e6, 10.4e6, 10.6e6, 10.4e6), rel=1e-7)
    assert supply == pytest.approx(21e6, rel=1e-7) and responses == (0, 0, 0, 0)


def test_handshake_frames_round_trip() -> None:
    hello = lp.Hello(0xCAFEF00D)
    header, payload = lp.unpack(hello.frame())
    assert header.kind == lp.HELLO and lp.Hello.parse(payload) == hello
    welcome = lp.Welcome(0xCAFEF00D, 1000, 20, 2, 4, "bench-2 PLC", (1, 2, 3, 4))
    header, payload = lp.unpack(welcome.frame(0x12345678))
    assert header.session == 0x12345678 and lp.Welcome.parse(payload) == welcome
    reject = lp.Reject(7, lp.REASON_BUSY, "another worker drives this rig")
    assert lp.Reject.parse(lp.unpack(reject.frame())[1]) == reject


@pytest.mark.parametrize("where", [0, 4, 5, 7, 10, 20, 35])
def test_any_flipped_byte_or_wrong_length_is_refused(where: int) -> None:
    frame = bytearray(lp.command_frame(1, 2, 0.5, 0.5, 0, 3))
    frame[where] ^= 0x01
    with pytest.raises(lp.FrameError):
        lp.unpack(bytes(frame))
    with pytest.raises(lp.FrameError):
        lp.unpack(lp.command_frame(1, 2, 0.5, 0.5, 0, 3)[:-1])


def test_another_version_is_refused_except_a_hello_the_rig_must_answer() -> None:
    with pytest.raises(lp.FrameError, match="version 2"):
        lp.unpack(lp.pack(lp.COMMAND, 1, 1, bytes(16), version=2))
    header, _ = lp.unpack(lp.Hello(5).frame(version=2))
    assert header.version == 2


def test_the_sequence_gate_applies_only_newer_frames_and_counts_the_rest() -> None:
    gate = lp.SequenceGate()
    arrivals = [1, 2, 2, 4, 3, 5, 9, 8, 10]
    applied = [s for s in arrivals if gate.accept(s)]
    assert applied == [1, 2, 4, 5, 9, 10]
    assert (gate.duplicates, gate.reordered, gate.lost) == (1, 2, 1 + 3)
    wrap = lp.SequenceGate()  # serial-number arithmetic across the u32 wrap
    assert [wrap.accept(s) for s in (0xFFFFFFFE, 0xFFFFFFFF, 0, 1, 0xFFFFFFFF)] == [
        True,
        True,
        True,
        True,
        False,
    ]


def test_status_words_read_as_the_document_names_them() -> None:
    assert lp.describe_status(lp.ST_ESTOP | lp.ST_HYDRAULICS_ON) == "e-stop"
    assert lp.describe_status(lp.ST_INTERLOCK_OPEN) == "interlock open, hydraulics off"
    assert lp.describe_status(lp.ST_HYDRAULICS_ON | lp.ST_VALVES_ENABLED) == "ok"
