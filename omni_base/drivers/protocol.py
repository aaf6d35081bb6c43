"""Serial protocol v1 between the host and the motor board (spec: docs/serial-protocol.md).

Frame (all multi-byte fields little-endian)::

    0xA5 0x5A | version u8 | length u8 | type u8 | seq u8 | payload[length] | crc u16

The CRC is CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor), i.e.
``binascii.crc_hqx(frame[2:-2], 0xFFFF)``: it covers version, length, type, seq and payload.

This module is pure Python: message dataclasses with ``pack()``/``unpack()`` and a streaming
:class:`FrameParser` that resynchronizes after garbage and never raises.
"""

from __future__ import annotations

import binascii
import enum
import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar, NamedTuple

SYNC = b"\xa5\x5a"
PROTOCOL_VERSION = 1
HEADER_SIZE = 6  # sync(2) + version + length + type + seq
CRC_SIZE = 2
MAX_PAYLOAD = 64
CRC_INIT = 0xFFFF
N_WHEELS = 3
MRAD_PER_RAD = 1000.0
US_PER_S = 1_000_000

_INT32_MIN, _INT32_MAX = -(2**31), 2**31 - 1


class ProtocolError(ValueError):
    """A message cannot be encoded or a payload does not decode to its message type."""


class MessageType(enum.IntEnum):
    """Message type byte. Host → board below 0x80, board → host from 0x80."""

    HELLO = 0x01
    SET_WHEEL_VELOCITIES = 0x02
    STOP = 0x03
    HEARTBEAT = 0x04
    HELLO_ACK = 0x81
    ENCODER_REPORT = 0x82
    STATUS = 0x83


class Fault(enum.IntFlag):
    """Board fault bits carried by STATUS (``fault_flags`` u16)."""

    NONE = 0
    WATCHDOG = 0x0001  # no motion command within watchdog_ms: motors stopped
    NOT_CONFIGURED = 0x0002  # no HELLO since boot: motion commands are ignored
    STALL = 0x0004  # a wheel is commanded but does not turn
    DRIVER = 0x0008  # motor driver reports a fault (over-current, over-temperature)
    UNDERVOLTAGE = 0x0010  # supply below the drivers' minimum
    RX_ERRORS = 0x0020  # the board discarded corrupt bytes since the last STATUS
    SPEED_CLAMPED = 0x0040  # a command exceeded the board's speed limit and was clamped


class BoardState(enum.IntEnum):
    """Board state byte carried by STATUS."""

    BOOTED = 0  # powered up, waiting for HELLO
    IDLE = 1  # configured, motors stopped (STOP, watchdog, or zero command)
    RUNNING = 2  # configured, executing a velocity command


class Frame(NamedTuple):
    """One CRC-checked frame as received."""

    msg_type: int
    seq: int
    payload: bytes


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE of ``data``."""
    return binascii.crc_hqx(data, CRC_INIT)


def encode_frame(msg_type: int, seq: int, payload: bytes = b"") -> bytes:
    """Wrap a payload in a v1 frame."""
    if len(payload) > MAX_PAYLOAD:
        raise ProtocolError(f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD}")
    if not 0 <= msg_type <= 0xFF:
        raise ProtocolError(f"message type {msg_type} is not a byte")
    body = struct.pack("<BBBB", PROTOCOL_VERSION, len(payload), msg_type, seq & 0xFF) + payload
    return SYNC + body + struct.pack("<H", crc16(body))


def rad_s_to_mrad_s(speed_rad_s: float) -> int:
    """Wire encoding of a wheel speed: int32 mrad/s, rounded, saturated; NaN and ±inf are
    rejected (an infinite command is a bug upstream, not a request for full speed)."""
    if not math.isfinite(speed_rad_s):
        raise ProtocolError(f"wheel speed is not finite: {speed_rad_s!r}")
    return max(_INT32_MIN, min(_INT32_MAX, round(speed_rad_s * MRAD_PER_RAD)))


# --- messages ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Hello:
    """Host → board handshake. Zero periods ask for the board's defaults."""

    TYPE: ClassVar[MessageType] = MessageType.HELLO
    FORMAT: ClassVar[str] = "<BHH"
    protocol_version: int = PROTOCOL_VERSION
    watchdog_ms: int = 0
    report_period_ms: int = 0

    def pack(self) -> bytes:
        return struct.pack(
            self.FORMAT, self.protocol_version, self.watchdog_ms, self.report_period_ms
        )


@dataclass(frozen=True)
class HelloAck:
    """Board → host handshake answer: what the board is and the settings it applied."""

    TYPE: ClassVar[MessageType] = MessageType.HELLO_ACK
    FORMAT: ClassVar[str] = "<BBBBBBHHHI"
    protocol_version: int
    firmware_major: int
    firmware_minor: int
    n_wheels: int
    counter_bits: int
    accepted: int  # 1: handshake accepted; 0: protocol version not supported
    watchdog_ms: int
    report_period_ms: int
    encoder_ppr: int
    boot_id: int

    def pack(self) -> bytes:
        return struct.pack(
            self.FORMAT,
            self.protocol_version,
            self.firmware_major,
            self.firmware_minor,
            self.n_wheels,
            self.counter_bits,
            self.accepted,
            self.watchdog_ms,
            self.report_period_ms,
            self.encoder_ppr,
            self.boot_id,
        )


@dataclass(frozen=True)
class SetWheelVelocities:
    """Host → board: motor speeds, int32 mrad/s on the wire, rad/s here. Feeds the watchdog."""

    TYPE: ClassVar[MessageType] = MessageType.SET_WHEEL_VELOCITIES
    FORMAT: ClassVar[str] = "<iii"
    wheel_speeds_mrad_s: tuple[int, int, int]

    @classmethod
    def from_rad_s(cls, speeds_rad_s: Sequence[float]) -> SetWheelVelocities:
        if len(speeds_rad_s) != N_WHEELS:
            raise ProtocolError(f"expected {N_WHEELS} wheel speeds, got {len(speeds_rad_s)}")
        return cls(tuple(rad_s_to_mrad_s(float(v)) for v in speeds_rad_s))  # type: ignore[arg-type]

    @property
    def wheel_speeds_rad_s(self) -> tuple[float, ...]:
        return tuple(v / MRAD_PER_RAD for v in self.wheel_speeds_mrad_s)

    def pack(self) -> bytes:
        return struct.pack(self.FORMAT, *self.wheel_speeds_mrad_s)


@dataclass(frozen=True)
class Stop:
    """Host → board: motors to zero now."""

    TYPE: ClassVar[MessageType] = MessageType.STOP
    FORMAT: ClassVar[str] = "<"

    def pack(self) -> bytes:
        return b""


@dataclass(frozen=True)
class Heartbeat:
    """Host → board liveness ping; the board answers with STATUS. Does not feed the watchdog."""

    TYPE: ClassVar[MessageType] = MessageType.HEARTBEAT
    FORMAT: ClassVar[str] = "<I"
    host_time_ms: int

    def pack(self) -> bytes:
        return struct.pack(self.FORMAT, self.host_time_ms & 0xFFFFFFFF)


@dataclass(frozen=True)
class EncoderReport:
    """Board → host: board time and the three raw counters (low ``counter_bits`` valid)."""

    TYPE: ClassVar[MessageType] = MessageType.ENCODER_REPORT
    FORMAT: ClassVar[str] = "<IIIII"
    boot_id: int
    board_time_us: int
    counts: tuple[int, int, int]

    def pack(self) -> bytes:
        return struct.pack(
            self.FORMAT,
            self.boot_id,
            self.board_time_us & 0xFFFFFFFF,
            *(c & 0xFFFFFFFF for c in self.counts),
        )


@dataclass(frozen=True)
class Status:
    """Board → host: state, fault bits and the speeds the board is actually commanding."""

    TYPE: ClassVar[MessageType] = MessageType.STATUS
    FORMAT: ClassVar[str] = "<IIHBBHiii"
    boot_id: int
    board_time_us: int
    fault_flags: int
    state: int
    last_command_seq: int
    rx_error_count: int
    applied_speeds_mrad_s: tuple[int, int, int]

    @property
    def faults(self) -> Fault:
        return Fault(self.fault_flags & 0xFFFF)

    def pack(self) -> bytes:
        return struct.pack(
            self.FORMAT,
            self.boot_id,
            self.board_time_us & 0xFFFFFFFF,
            self.fault_flags,
            self.state,
            self.last_command_seq & 0xFF,
            min(self.rx_error_count, 0xFFFF),
            *self.applied_speeds_mrad_s,
        )


Message = Hello | HelloAck | SetWheelVelocities | Stop | Heartbeat | EncoderReport | Status


def _unpack(cls: type, payload: bytes) -> Message:
    size = struct.calcsize(cls.FORMAT)
    if len(payload) != size:
        raise ProtocolError(f"{cls.TYPE.name} payload is {len(payload)} bytes, expected {size}")
    fields = struct.unpack(cls.FORMAT, payload)
    if cls is SetWheelVelocities:
        return cls(tuple(fields))
    if cls is EncoderReport:
        return cls(fields[0], fields[1], tuple(fields[2:]))
    if cls is Status:
        return cls(*fields[:6], tuple(fields[6:]))
    return cls(*fields)


_BY_TYPE: dict[int, type] = {
    cls.TYPE: cls
    for cls in (Hello, HelloAck, SetWheelVelocities, Stop, Heartbeat, EncoderReport, Status)
}


def decode_message(frame: Frame) -> Message:
    """Payload of a CRC-checked frame → message; ProtocolError for unknown types/lengths."""
    cls = _BY_TYPE.get(frame.msg_type)
    if cls is None:
        raise ProtocolError(f"unknown message type 0x{frame.msg_type:02x}")
    return _unpack(cls, frame.payload)


def encode_message(message: Message, seq: int) -> bytes:
    """A message as one complete frame."""
    return encode_frame(message.TYPE, seq, message.pack())


# --- receiving --------------------------------------------------------------------------------
@dataclass
class ParserStats:
    """Counters for diagnostics (frame error rate) — monotonically increasing."""

    frames: int = 0
    crc_errors: int = 0
    bad_headers: int = 0  # wrong version or impossible length after a sync pattern
    discarded_bytes: int = 0  # bytes skipped while hunting for sync

    @property
    def errors(self) -> int:
        return self.crc_errors + self.bad_headers


class FrameParser:
    """Streaming frame decoder: ``feed(chunk) -> list[Frame]``.

    Never raises on any input, never returns a frame whose CRC fails. After a bad header or CRC it
    resumes the search one byte after the rejected sync pattern, so a real frame that starts inside
    garbage (or inside a corrupted frame) is still found.
    """

    def __init__(self, max_buffer: int = 4096) -> None:
        self._buffer = bytearray()
        self._max_buffer = max(max_buffer, HEADER_SIZE + MAX_PAYLOAD + CRC_SIZE)
        self.stats = ParserStats()

    def reset(self) -> None:
        """Forget any partial frame (e.g. after reconnecting); statistics are kept."""
        self._buffer.clear()

    def feed(self, data: bytes) -> list[Frame]:
        frames: list[Frame] = []
        buf = self._buffer
        buf.extend(data)
        stats = self.stats
        start = 0
        while True:
            idx = buf.find(SYNC, start)
            if idx < 0:
                # Keep a trailing 0xA5: it may be the first half of the next sync.
                keep = 1 if len(buf) > start and buf[-1] == SYNC[0] else 0
                stats.discarded_bytes += len(buf) - start - keep
                del buf[: len(buf) - keep]
                break
            stats.discarded_bytes += idx - start
            if len(buf) - idx < HEADER_SIZE:
                del buf[:idx]
                break
            version, length = buf[idx + 2], buf[idx + 3]
            if version != PROTOCOL_VERSION or length > MAX_PAYLOAD:
                stats.bad_headers += 1
                start = idx + 1
                continue
            end = idx + HEADER_SIZE + length + CRC_SIZE
            if len(buf) < end:
                del buf[:idx]
                break
            body = bytes(buf[idx + 2 : end - CRC_SIZE])
            received_crc = buf[end - 2] | (buf[end - 1] << 8)
            if crc16(body) != received_crc:
                stats.crc_errors += 1
                start = idx + 1
                continue
            frames.append(Frame(body[2], body[3], body[4:]))
            stats.frames += 1
            start = end
        if len(buf) > self._max_buffer:  # unreachable with MAX_PAYLOAD, kept as a guard
            stats.discarded_bytes += len(buf)
            buf.clear()
        return frames
