"""Protocol v1: framing, CRC, message round trips, and the streaming parser's robustness.

The shared vectors (test/vectors/protocol_v1.json) are checked here against the Python
implementation and against the example table of docs/serial-protocol.md, so the three cannot drift;
the C firmware's host tests read the same file.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from omni_base.drivers import protocol as p
from omni_base.drivers import protocol_link as link

ROOT = Path(__file__).resolve().parents[1]
VECTORS = json.loads((ROOT / "test" / "vectors" / "protocol_v1.json").read_text(encoding="utf-8"))
FRAME_VECTORS = {v["name"]: v for v in VECTORS["frames"]}


def test_crc_is_ccitt_false_check_value() -> None:
    # The catalogue check value of CRC-16/CCITT-FALSE ("123456789" → 0x29B1).
    assert p.crc16(b"123456789") == 0x29B1
    crc = VECTORS["crc"]
    assert p.crc16(crc["check_input_ascii"].encode("ascii")) == int(crc["check"], 16)
    assert (int(crc["poly"], 16), int(crc["init"], 16)) == (0x1021, p.CRC_INIT)
    assert VECTORS["inter_byte_timeout_ms"] == round(p.INTER_BYTE_TIMEOUT_S * 1000)


def _message_from_fields(vector: dict) -> p.Message:
    cls = {c.TYPE: c for c in p.MESSAGE_CLASSES}[vector["type_byte"]]
    assert cls.TYPE.name == vector["type"]
    kwargs = {k: tuple(v) if isinstance(v, list) else v for k, v in vector["fields"].items()}
    return cls(**kwargs)


@pytest.mark.parametrize("name", sorted(FRAME_VECTORS))
def test_every_vector_frame_encodes_from_and_decodes_to_its_fields(name: str) -> None:
    vector = FRAME_VECTORS[name]
    raw = bytes.fromhex(vector["hex"])
    message = _message_from_fields(vector)
    assert p.encode_message(message, vector["seq"]) == raw
    assert raw[6:-2] == bytes.fromhex(vector["payload"]) and raw[3] == len(raw) - 8
    assert p.crc16(raw[2:-2]) == int(vector["crc"], 16) == int.from_bytes(raw[-2:], "little")
    (frame,) = p.FrameParser().feed(raw)
    assert (frame.msg_type, frame.seq) == (vector["type_byte"], vector["seq"])
    assert p.decode_message(frame) == message


@pytest.mark.parametrize("stream", VECTORS["streams"], ids=lambda s: s["name"])
def test_resync_vectors(stream: dict) -> None:
    parser = p.FrameParser()
    decode_errors = 0
    for step in stream["steps"]:
        frames = parser.feed(bytes.fromhex(step["hex"]), step["at_ms"] / 1000)
        got = [{"type": f.msg_type, "seq": f.seq, "payload": f.payload.hex()} for f in frames]
        assert got == step["frames"], step
        assert parser.holding == step["holding"], step
        for frame in frames:
            try:
                p.decode_message(frame, to_board=True)
            except p.ProtocolError:
                decode_errors += 1
    assert parser.stats.errors == stream["rx_errors"]
    assert parser.stats.errors + decode_errors == stream["board_rx_errors"]


def test_the_documents_example_frames_are_the_vectors() -> None:
    doc = (ROOT / "docs" / "serial-protocol.md").read_text(encoding="utf-8")
    rows = re.findall(r"^\| `(\w+)` \| .+ \| `((?:[0-9a-f]{2} )+[0-9a-f]{2})` \|$", doc, re.M)
    assert rows, "no example table found"
    in_doc = {name: bytes.fromhex(hex_bytes) for name, hex_bytes in rows}
    assert len(in_doc) == len(rows), "a vector appears twice in the document"
    in_file = {n: bytes.fromhex(v["hex"]) for n, v in FRAME_VECTORS.items()}
    worked = in_file.pop("set_wheel_velocities")  # printed as the worked example instead
    assert in_doc == in_file
    # The worked example's byte line, with its separators removed.
    lines = [ln for ln in doc.splitlines() if ln.startswith("a5 5a | 01 |")]
    assert len(lines) == 1
    assert bytes.fromhex(re.sub(r"[|\s]", "", lines[0])) == worked


def test_worked_example_from_the_spec() -> None:
    # The exact bytes printed in docs/serial-protocol.md.
    frame = p.encode_message(p.SetWheelVelocities.from_rad_s([1.5, -2.0, 0.25]), seq=7)
    assert frame.hex(" ") == "a5 5a 01 0c 02 07 dc 05 00 00 30 f8 ff ff fa 00 00 00 cf 9e"
    hello = p.encode_message(p.Hello(1, 200, 10), seq=0)
    assert hello.hex(" ") == "a5 5a 01 05 01 00 01 c8 00 0a 00 73 70"


@pytest.mark.parametrize(
    "message",
    [
        p.Hello(1, 150, 5),
        p.HelloAck(1, 1, 0, 3, 16, 1, 200, 10, 300, 0xDEADBEEF),
        p.Hello(1, 150, 5, 1),
        p.HelloAck(1, 1, 1, 3, 32, 1, 200, 3, 512, 9, 1, 2, 19200, -1),
        p.SetGains(0, 65535, 1),
        p.Gains(333, 200, 5000),
        p.SetWheelVelocities((1000, -2000, 0)),
        p.Stop(),
        p.Heartbeat(123456),
        p.EncoderReport(7, 4_000_000_000, (0, 65535, 0xFFFFFFFF)),
        p.Status(7, 10, int(p.Fault.STALL | p.Fault.WATCHDOG), 1, 255, 3, (-5, 0, 5)),
        p.Hello(1, 150, 5, 2),
        p.HelloAck(1, 1, 2, 3, 32, 1, 200, 3, 512, 9, 2, 4, 1000, 30000, 24000, 19800),
        p.Status(7, 10, int(p.Fault.ESTOP), 1, 255, 3, (-5, 0, 5), 65535),
    ],
)
def test_every_message_round_trips(message: p.Message) -> None:
    frames = p.FrameParser().feed(p.encode_message(message, seq=200))
    assert len(frames) == 1 and frames[0].seq == 200
    assert p.decode_message(frames[0]) == message


def test_speed_encoding_rounds_and_saturates() -> None:
    assert p.rad_s_to_mrad_s(1.0004) == 1000
    assert p.rad_s_to_mrad_s(-1.0006) == -1001
    assert p.rad_s_to_mrad_s(1e12) == 2**31 - 1
    assert p.rad_s_to_mrad_s(-1e12) == -(2**31)
    for bad in ("nan", "inf", "-inf"):
        with pytest.raises(p.ProtocolError, match="not finite"):
            p.rad_s_to_mrad_s(float(bad))
    with pytest.raises(p.ProtocolError):
        p.SetWheelVelocities.from_rad_s([0.0, float("inf"), 0.0])


def test_wrong_payload_length_and_unknown_type_are_protocol_errors() -> None:
    with pytest.raises(p.ProtocolError, match="expected 12"):
        p.decode_message(p.Frame(p.MessageType.SET_WHEEL_VELOCITIES, 0, b"\x00" * 11))
    with pytest.raises(p.ProtocolError, match="unknown message type 0x7f"):
        p.decode_message(p.Frame(0x7F, 0, b""))


def test_parser_resynchronizes_after_garbage_partial_and_corrupt_frames() -> None:
    good = [p.encode_message(p.Heartbeat(i), seq=i) for i in range(4)]
    corrupt = bytearray(good[1])
    corrupt[8] ^= 0x40
    stream = (
        b"\x00\xa5\xa5\x5a\xff garbage"
        + good[0][:7]  # a partial frame, then a complete one begins inside its "payload"
        + good[0]
        + bytes(corrupt)
        + b"\xa5\x5a\x02\x00"  # a sync with a wrong version
        + good[2]
        + good[3]
    )
    parser = p.FrameParser()
    frames = []
    for i in range(0, len(stream), 3):  # dribble the bytes in, 3 at a time
        frames.extend(parser.feed(stream[i : i + 3]))
    assert [f.seq for f in frames] == [0, 2, 3]
    assert parser.stats.frames == 3
    assert parser.stats.crc_errors >= 2  # the corrupt frame and the truncated one
    assert parser.stats.bad_headers >= 1


def test_parser_keeps_a_trailing_sync_half() -> None:
    frame = p.encode_message(p.Stop(), seq=9)
    parser = p.FrameParser()
    assert parser.feed(b"\x11\x22" + frame[:1]) == []
    assert [f.seq for f in parser.feed(frame[1:])] == [9]


@settings(max_examples=300, deadline=None)
@given(st.lists(st.binary(max_size=120), max_size=8))
def test_parser_never_raises_and_never_yields_a_crc_failing_frame(chunks: list[bytes]) -> None:
    parser = p.FrameParser()
    stream = b"".join(chunks)
    for chunk in chunks:
        for frame in parser.feed(chunk):
            assert len(frame.payload) <= p.MAX_PAYLOAD
            # The frame with its correct CRC occurred verbatim in the input: the CRC the parser
            # accepted was the one on the wire, not a corrupted one.
            assert p.encode_frame(frame.msg_type, frame.seq, frame.payload) in stream


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 255), st.binary(max_size=12)), max_size=4), st.data())
def test_mutated_valid_streams_never_yield_a_crc_failing_frame(frames, data) -> None:
    stream = bytearray(b"".join(p.encode_frame(t, i, pl) for i, (t, pl) in enumerate(frames)))
    for _ in range(data.draw(st.integers(0, 4))):
        if stream:
            index = data.draw(st.integers(0, len(stream) - 1))
            stream[index] = data.draw(st.integers(0, 255))
    parser = p.FrameParser()
    for frame in parser.feed(bytes(stream)):
        assert p.encode_frame(frame.msg_type, frame.seq, frame.payload) in stream


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.tuples(st.integers(0, 255), st.binary(max_size=p.MAX_PAYLOAD)), min_size=1, max_size=6
    ),
    st.binary(max_size=40),
    st.integers(1, 17),
)
def test_valid_frames_survive_leading_garbage_and_any_chunking(
    frames: list[tuple[int, bytes]], garbage: bytes, chunk: int
) -> None:
    # Garbage may contain a false sync whose length swallows real frames until its CRC fails;
    # the parser must then rescan from inside and still find every real frame. A trailing
    # frame-sized flush of zeros completes any false header that is still pending.
    encoded = [p.encode_frame(t, i, payload) for i, (t, payload) in enumerate(frames)]
    stream = garbage + b"".join(encoded) + bytes(p.HEADER_SIZE + p.MAX_PAYLOAD + p.CRC_SIZE)
    parser = p.FrameParser()
    got = []
    for i in range(0, len(stream), chunk):
        got.extend(parser.feed(stream[i : i + chunk]))
    real = [p.Frame(t, i, payload) for i, (t, payload) in enumerate(frames)]
    # Every real frame appears, in order (garbage could, astronomically rarely, add a frame).
    it = iter(got)
    assert all(any(g == r for g in it) for r in real)


def test_the_documents_link_budget_table_is_the_budget_functions() -> None:
    doc = (ROOT / "docs" / "serial-protocol.md").read_text(encoding="utf-8")
    rows = re.findall(r"^\| (\d+) \| (\d+) \| (\d+) \| (\d+) \|$", doc, re.M)
    assert [int(r[0]) for r in rows] == [
        9600,
        19200,
        38400,
        57600,
        115200,
        230400,
        460800,
        921600,
        1_000_000,
    ]
    for baud, usable, period_ms, rate_hz in (map(int, r) for r in rows):
        assert usable == round(link.link_bytes_per_s(baud))
        assert period_ms == link.min_report_period_ms(baud)
        assert rate_hz == link.max_command_rate_hz(baud)
        # The period fits: reports + the STATUS budget within 90 % of the line.
        load = link.ENCODER_REPORT_FRAME_BYTES * 1000 / period_ms + 15 * link.STATUS_FRAME_BYTES
        assert load <= link.link_bytes_per_s(baud)
    assert link.min_report_period_ms(115200) == 3  # 2 ms needs 14 kB/s: more than 115200 carries
    assert link.min_report_period_ms(None) == link.MIN_REPORT_PERIOD_MS == 2


def test_decode_refuses_the_wrong_direction_when_asked() -> None:
    status = p.Frame(p.MessageType.STATUS, 0, bytes(26))
    assert isinstance(p.decode_message(status), p.Status)
    with pytest.raises(p.ProtocolError, match="board → host"):
        p.decode_message(status, to_board=True)
    with pytest.raises(p.ProtocolError, match="host → board"):
        p.decode_message(p.Frame(p.MessageType.STOP, 0, b""), to_board=False)


def test_hello_and_hello_ack_lengths_select_the_minor_version() -> None:
    assert len(p.Hello(1, 200, 10).pack()) == 5 and len(p.Hello(1, 200, 10, 1).pack()) == 6
    for size in (4, 7):
        with pytest.raises(p.ProtocolError, match="expected 5 or 6"):
            p.decode_message(p.Frame(p.MessageType.HELLO, 0, bytes(size)))
    with pytest.raises(p.ProtocolError, match="expected 16, 24 or 28"):
        p.decode_message(p.Frame(p.MessageType.HELLO_ACK, 0, bytes(20)))
    # v1.2: HELLO_ACK and STATUS carry the supply; the 26-byte STATUS has none
    ack = p.HelloAck.unpack(bytes(24) + bytes.fromhex("e02eac26"))
    assert (ack.minor_version, ack.supply_nominal_mv, ack.undervoltage_mv) == (0, 12000, 9900)
    assert p.HelloAck.unpack(bytes(24)).supply_nominal_mv is None
    assert p.Status.unpack(bytes(26)).supply_mv is None
    assert p.Status.unpack(bytes(26) + bytes.fromhex("5e2e")).supply_v == pytest.approx(11.870)
    assert p.Status.unpack(bytes(28)).supply_v is None  # 0: not measured yet
    with pytest.raises(p.ProtocolError, match="expected 26 or 28"):
        p.decode_message(p.Frame(p.MessageType.STATUS, 0, bytes(27)))
    assert p.SetGains.from_gains(0.0333, 0.02, 0.5) == p.SetGains(333, 200, 5000)
    assert p.Gains(333, 200, 5000).gains == pytest.approx((0.0333, 0.02, 0.5))
    with pytest.raises(p.ProtocolError, match="kp"):
        p.SetGains.from_gains(0.1, 7.0, 0.0)
