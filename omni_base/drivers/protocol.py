"""Serial protocol v1.x between the host and the motor board (spec: docs/serial-protocol.md).

Frame (all multi-byte fields little-endian)::

    0xA5 0x5A | version u8 | length u8 | type u8 | seq u8 | payload[length] | crc u16

The CRC is CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor), i.e.
``binascii.crc_hqx(frame[2:-2], 0xFFFF)``: it covers version, length, type, seq and payload.

The header version byte is 1 for every v1.x; the minor version (v1.0 … v1.3) is negotiated
in HELLO: its length says whether the host names one, its last byte which (§4).

This module is pure Python: message dataclasses with ``pack()``/``unpack()`` and a streaming
:class:`FrameParser` that resynchronizes after garbage, drops a partial frame after the inter-byte
timeout, counts receive errors by the spec's rules and never raises.
"""

from __future__ import annotations

import binascii
import enum
import math
import struct
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import ClassVar, NamedTuple

SYNC = b"\xa5\x5a"
PROTOCOL_VERSION = 1  # the frame header's version byte, the same for every v1.x
PROTOCOL_MINOR = 3  # the highest minor version this implementation speaks
INTER_BYTE_TIMEOUT_S = 0.020  # a partial frame with no byte for this long is dropped (§2)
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
    SET_GAINS = 0x05  # v1.1
    HELLO_ACK = 0x81
    ENCODER_REPORT = 0x82
    STATUS = 0x83
    GAINS = 0x84  # v1.1
    IMU_REPORT = 0x85  # v1.3

    @property
    def to_board(self) -> bool:
        return self < 0x80


class Fault(enum.IntFlag):
    """Board fault bits carried by STATUS (``fault_flags`` u16)."""

    NONE = 0
    WATCHDOG = 0x0001  # no motion command within watchdog_ms: motors stopped
    NOT_CONFIGURED = 0x0002  # no HELLO since boot: motion commands are ignored
    STALL = 0x0004  # a wheel is commanded but does not turn
    DRIVER = 0x0008  # motor driver reports a fault (over-current, over-temperature)
    UNDERVOLTAGE = 0x0010  # supply below the drivers' minimum
    RX_ERRORS = 0x0020  # rx_error_count rose since the last STATUS sent
    SPEED_CLAMPED = 0x0040  # a command exceeded the board's speed limit and was clamped
    PWM_SATURATED = 0x0080  # a wheel's velocity loop held full duty for 0.1 s (firmware)
    ESTOP = 0x0100  # the wired e-stop stopped the motors: latched until the host clears it (§6.10)
    ESTOP_OPEN = 0x0200  # the wired e-stop loop is open now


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


# Link budget (§1): frame sizes on the wire, the STATUS rate a board sends (10/s periodic + 5/s
# in reply to the host's heartbeats) and the share of the line a direction may fill.
ENCODER_REPORT_FRAME_BYTES = HEADER_SIZE + 20 + CRC_SIZE
STATUS_FRAME_BYTES = HEADER_SIZE + 26 + CRC_SIZE
IMU_REPORT_FRAME_BYTES = HEADER_SIZE + 28 + CRC_SIZE
IMU_REPORTS_PER_S = 100  # v1.3: one IMU_REPORT every IMU_PERIOD_MS when the board has the part
IMU_PERIOD_MS = 10
SET_WHEEL_VELOCITIES_FRAME_BYTES = HEADER_SIZE + 12 + CRC_SIZE
HEARTBEAT_FRAME_BYTES = HEADER_SIZE + 4 + CRC_SIZE
BUDGET_STATUS_PER_S = 15
BUDGET_HEARTBEATS_PER_S = 5
LINK_UTILISATION = 0.9
BITS_PER_BYTE_8N1 = 10
MIN_REPORT_PERIOD_MS = 2


def link_bytes_per_s(baudrate: int) -> float:
    """Usable bytes/s of one direction at ``baudrate`` 8N1 (``LINK_UTILISATION`` of the line)."""
    return LINK_UTILISATION * baudrate / BITS_PER_BYTE_8N1


def min_report_period_ms(baudrate: int | None, imu: bool = False) -> int:
    """The shortest report period (whole ms) whose board → host traffic fits ``baudrate`` 8N1;
    None is a USB CDC-ACM board, limited only by ``MIN_REPORT_PERIOD_MS``. The board clamps
    the period asked for in HELLO to this; ``imu``: with the v1.3 IMU reports beside (a board
    with the part, minor 3 in effect)."""
    if baudrate is None:
        return MIN_REPORT_PERIOD_MS
    spare = link_bytes_per_s(baudrate) - BUDGET_STATUS_PER_S * STATUS_FRAME_BYTES
    if imu:
        spare -= IMU_REPORTS_PER_S * IMU_REPORT_FRAME_BYTES
    if spare <= ENCODER_REPORT_FRAME_BYTES * 1000 / 100:
        raise ProtocolError(f"{baudrate} baud cannot carry reports every 100 ms")
    return max(MIN_REPORT_PERIOD_MS, math.ceil(ENCODER_REPORT_FRAME_BYTES * 1000 / spare))


def max_command_rate_hz(baudrate: int) -> int:
    """The highest SET_WHEEL_VELOCITIES rate (whole Hz) that fits host → board at ``baudrate``
    8N1 next to the heartbeats."""
    spare = link_bytes_per_s(baudrate) - BUDGET_HEARTBEATS_PER_S * HEARTBEAT_FRAME_BYTES
    return math.floor(spare / SET_WHEEL_VELOCITIES_FRAME_BYTES)


def rad_s_to_mrad_s(speed_rad_s: float) -> int:
    """Wire encoding of a wheel speed: int32 mrad/s, rounded, saturated; NaN and ±inf are
    rejected (an infinite command is a bug upstream, not a request for full speed)."""
    if not math.isfinite(speed_rad_s):
        raise ProtocolError(f"wheel speed is not finite: {speed_rad_s!r}")
    return max(_INT32_MIN, min(_INT32_MAX, round(speed_rad_s * MRAD_PER_RAD)))


# --- messages ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Hello:
    """Host → board handshake. Zero periods ask for the board's defaults.

    ``minor_version`` None is the 5-byte v1.0 HELLO; a number (1 for v1.1) makes it the 6-byte
    form, which asks for the extended HELLO_ACK and GAINS.
    """

    TYPE: ClassVar[MessageType] = MessageType.HELLO
    FORMAT: ClassVar[str] = "<BHH"
    protocol_version: int = PROTOCOL_VERSION
    watchdog_ms: int = 0
    report_period_ms: int = 0
    minor_version: int | None = None

    def pack(self) -> bytes:
        head = struct.pack(
            self.FORMAT, self.protocol_version, self.watchdog_ms, self.report_period_ms
        )
        return head if self.minor_version is None else head + bytes([self.minor_version])

    @classmethod
    def unpack(cls, payload: bytes) -> Hello:
        if len(payload) == 5:
            return cls(*struct.unpack(cls.FORMAT, payload))
        if len(payload) == 6:
            return cls(*struct.unpack(cls.FORMAT, payload[:5]), payload[5])
        raise ProtocolError(f"HELLO payload is {len(payload)} bytes, expected 5 or 6")


@dataclass(frozen=True)
class HelloAck:
    """Board → host handshake answer: what the board is and the settings it applied.

    The v1.1 fields (None in the 16-byte v1.0 answer) are sent in reply to a 6-byte HELLO; the
    v1.2 ones (None below minor 2) when the minor in effect is 2 or more (28 bytes), the v1.3
    ones (None below minor 3) when it is 3 (42 bytes): the board's IMU, ``imu_part`` 0 for none.
    """

    TYPE: ClassVar[MessageType] = MessageType.HELLO_ACK
    FORMAT: ClassVar[str] = "<BBBBBBHHHI"
    FORMAT_V1_1: ClassVar[str] = "<BBHi"
    FORMAT_V1_2: ClassVar[str] = "<HH"
    FORMAT_V1_3: ClassVar[str] = "<BBHIIH"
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
    minor_version: int | None = None  # minor in effect: min(host's, board's)
    decoding_factor: int | None = None  # counts per encoder pulse: 1, 2 or 4
    gear_ratio_milli: int | None = None  # motor revolutions per wheel revolution × 1000
    max_wheel_speed_mrad_s: int | None = None  # the board's own clamp
    supply_nominal_mv: int | None = None  # v1.2: the supply its duty is scaled to; 0: none
    undervoltage_mv: int | None = None  # v1.2: its UNDERVOLTAGE threshold; 0: none
    imu_part: int | None = None  # v1.3: ImuPart; 0: the board has no IMU (no IMU_REPORT)
    imu_flags: int | None = None  # v1.3: reserved, 0
    imu_period_ms: int | None = None  # v1.3: IMU_REPORT period; 0 without a part
    gyro_lsb_nrad_s: int | None = None  # v1.3: one LSB of the gyro outputs, nrad/s
    accel_lsb_um_s2: int | None = None  # v1.3: one LSB of the accelerometer outputs, µm/s²
    imu_tick_us: int | None = None  # v1.3: the integration tick: yaw = yaw_sum·LSB·tick

    @property
    def extended(self) -> bool:
        return self.minor_version is not None

    @property
    def has_imu(self) -> bool:
        """The board sends IMU_REPORT (v1.3 in effect and a part found at power-up)."""
        return bool(self.imu_part) and bool(self.imu_period_ms)

    def pack(self) -> bytes:
        head = struct.pack(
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
        if not self.extended:
            return head
        v1_1 = struct.pack(
            self.FORMAT_V1_1,
            self.minor_version,
            self.decoding_factor,
            self.gear_ratio_milli,
            self.max_wheel_speed_mrad_s,
        )
        if self.supply_nominal_mv is None:
            return head + v1_1
        v1_2 = struct.pack(self.FORMAT_V1_2, self.supply_nominal_mv, self.undervoltage_mv)
        if self.imu_part is None:
            return head + v1_1 + v1_2
        v1_3 = struct.pack(
            self.FORMAT_V1_3,
            self.imu_part,
            self.imu_flags or 0,
            self.imu_period_ms,
            self.gyro_lsb_nrad_s,
            self.accel_lsb_um_s2,
            self.imu_tick_us,
        )
        return head + v1_1 + v1_2 + v1_3

    @classmethod
    def unpack(cls, payload: bytes) -> HelloAck:
        if len(payload) == 16:
            return cls(*struct.unpack(cls.FORMAT, payload))
        if len(payload) in (24, 28, 42):
            return cls(
                *struct.unpack(cls.FORMAT, payload[:16]),
                *struct.unpack(cls.FORMAT_V1_1, payload[16:24]),
                *(struct.unpack(cls.FORMAT_V1_2, payload[24:28]) if len(payload) >= 28 else ()),
                *(struct.unpack(cls.FORMAT_V1_3, payload[28:]) if len(payload) == 42 else ()),
            )
        raise ProtocolError(
            f"HELLO_ACK payload is {len(payload)} bytes, expected 16, 24 or 28 (42 from v1.3)"
        )


@dataclass(frozen=True)
class SetWheelVelocities:
    """Host → board: wheel-shaft speeds, int32 mrad/s on the wire, rad/s here. Feeds the
    watchdog."""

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

    @classmethod
    def unpack(cls, payload: bytes) -> SetWheelVelocities:
        return cls(tuple(_fields(cls, payload)))  # type: ignore[arg-type]


@dataclass(frozen=True)
class Stop:
    """Host → board: motor targets to zero now."""

    TYPE: ClassVar[MessageType] = MessageType.STOP
    FORMAT: ClassVar[str] = "<"

    def pack(self) -> bytes:
        return b""

    @classmethod
    def unpack(cls, payload: bytes) -> Stop:
        _fields(cls, payload)
        return cls()


@dataclass(frozen=True)
class Heartbeat:
    """Host → board liveness ping; the board answers with STATUS. Does not feed the watchdog."""

    TYPE: ClassVar[MessageType] = MessageType.HEARTBEAT
    FORMAT: ClassVar[str] = "<I"
    host_time_ms: int

    def pack(self) -> bytes:
        return struct.pack(self.FORMAT, self.host_time_ms & 0xFFFFFFFF)

    @classmethod
    def unpack(cls, payload: bytes) -> Heartbeat:
        return cls(*_fields(cls, payload))


GAIN_SCALE = 10_000  # gains travel as u16 × 10⁴


@dataclass(frozen=True)
class _GainsBase:
    """Per-wheel velocity-loop gains ×10⁴: feed-forward (PWM duty per rad/s), proportional
    (duty per rad/s) and integral (duty per rad)."""

    FORMAT: ClassVar[str] = "<HHH"
    kff_e4: int
    kp_e4: int
    ki_e4: int

    @classmethod
    def from_gains(cls, kff: float, kp: float, ki: float) -> _GainsBase:
        values = []
        for name, gain in (("kff", kff), ("kp", kp), ("ki", ki)):
            scaled = gain * GAIN_SCALE
            if not (math.isfinite(scaled) and 0 <= round(scaled) <= 0xFFFF):
                raise ProtocolError(f"gain {name}={gain!r} is outside 0 … {0xFFFF / GAIN_SCALE}")
            values.append(round(scaled))
        return cls(*values)

    @property
    def gains(self) -> tuple[float, float, float]:
        return (self.kff_e4 / GAIN_SCALE, self.kp_e4 / GAIN_SCALE, self.ki_e4 / GAIN_SCALE)

    def pack(self) -> bytes:
        return struct.pack(self.FORMAT, self.kff_e4, self.kp_e4, self.ki_e4)

    @classmethod
    def unpack(cls, payload: bytes) -> _GainsBase:
        return cls(*_fields(cls, payload))


@dataclass(frozen=True)
class SetGains(_GainsBase):
    """Host → board (v1.1): set the board's velocity-loop gains."""

    TYPE: ClassVar[MessageType] = MessageType.SET_GAINS


@dataclass(frozen=True)
class Gains(_GainsBase):
    """Board → host (v1.1): the gains in effect after the board's clamping."""

    TYPE: ClassVar[MessageType] = MessageType.GAINS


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

    @classmethod
    def unpack(cls, payload: bytes) -> EncoderReport:
        fields = _fields(cls, payload)
        return cls(fields[0], fields[1], tuple(fields[2:]))  # type: ignore[arg-type]


@dataclass(frozen=True)
class Status:
    """Board → host: state, fault bits and the speeds the board is actually commanding.

    ``supply_mv`` (v1.2, 28 bytes; None in the 26-byte form): the supply the board measures,
    0 while it has no reading yet.
    """

    TYPE: ClassVar[MessageType] = MessageType.STATUS
    FORMAT: ClassVar[str] = "<IIHBBHiii"
    FORMAT_V1_2: ClassVar[str] = "<H"
    boot_id: int
    board_time_us: int
    fault_flags: int
    state: int
    last_command_seq: int
    rx_error_count: int
    applied_speeds_mrad_s: tuple[int, int, int]
    supply_mv: int | None = None

    @property
    def faults(self) -> Fault:
        return Fault(self.fault_flags & 0xFFFF)

    @property
    def supply_v(self) -> float | None:
        """The measured supply in volts; None when not reported or not measured yet."""
        return None if not self.supply_mv else self.supply_mv / 1000.0

    def pack(self) -> bytes:
        head = struct.pack(
            self.FORMAT,
            self.boot_id,
            self.board_time_us & 0xFFFFFFFF,
            self.fault_flags,
            self.state,
            self.last_command_seq & 0xFF,
            min(self.rx_error_count, 0xFFFF),
            *self.applied_speeds_mrad_s,
        )
        if self.supply_mv is None:
            return head
        return head + struct.pack(self.FORMAT_V1_2, self.supply_mv)

    @classmethod
    def unpack(cls, payload: bytes) -> Status:
        size = struct.calcsize(cls.FORMAT)
        if len(payload) == size + 2:
            fields = struct.unpack(cls.FORMAT, payload[:size])
            (supply,) = struct.unpack(cls.FORMAT_V1_2, payload[size:])
            return cls(*fields[:6], tuple(fields[6:]), supply)  # type: ignore[arg-type]
        if len(payload) != size:
            raise ProtocolError(
                f"STATUS payload is {len(payload)} bytes, expected {size} or {size + 2}"
            )
        fields = struct.unpack(cls.FORMAT, payload)
        return cls(*fields[:6], tuple(fields[6:]))  # type: ignore[arg-type]


class ImuPart(enum.IntEnum):
    """The IMU a v1.3 board reports in HELLO_ACK (``imu_part``)."""

    NONE = 0
    LSM6DSO = 1  # ST LSM6DSO / LSM6DSOX on SPI (docs/firmware.md)


class ImuFlag(enum.IntFlag):
    """IMU_REPORT ``flags``: what happened since the previous IMU_REPORT."""

    NONE = 0
    READ_ERROR = 0x01  # a tick's read failed: that tick integrated the previous reading
    GYRO_SATURATED = 0x02  # a z-rate reading at full scale: the true rate may be beyond
    NO_DATA = 0x04  # the part has no reading yet (after power-up): the fields are zero


@dataclass(frozen=True)
class ImuReport:
    """Board → host (v1.3): the board's gyro and accelerometer, and the yaw it integrates.

    ``yaw_sum`` is the sum of the z-rate readings (raw LSB), one per integration tick, since
    power-up, wrapping modulo 2³²: the board's yaw is yaw_sum · gyro LSB · tick, and no report
    lost loses heading (the next one carries the sum). ``ticks`` (u16, wrapping) counts the
    ticks summed, so a rate over two reports is Δyaw_sum / Δticks · LSB. The raw readings are
    the latest tick's, in the part's frame (z up on a board lying flat: the base's yaw rate).
    """

    TYPE: ClassVar[MessageType] = MessageType.IMU_REPORT
    FORMAT: ClassVar[str] = "<IIiH3h3hBB"
    boot_id: int
    board_time_us: int  # the latest tick integrated
    yaw_sum: int
    ticks: int
    gyro_raw: tuple[int, int, int]
    accel_raw: tuple[int, int, int]
    flags: int = 0

    def pack(self) -> bytes:
        yaw = ((self.yaw_sum + 2**31) & 0xFFFFFFFF) - 2**31
        return struct.pack(
            self.FORMAT,
            self.boot_id,
            self.board_time_us & 0xFFFFFFFF,
            yaw,
            self.ticks & 0xFFFF,
            *self.gyro_raw,
            *self.accel_raw,
            self.flags,
            0,
        )

    @classmethod
    def unpack(cls, payload: bytes) -> ImuReport:
        f = _fields(cls, payload)
        return cls(f[0], f[1], f[2], f[3], tuple(f[4:7]), tuple(f[7:10]), f[10])  # type: ignore[arg-type]


Message = (
    Hello
    | HelloAck
    | SetWheelVelocities
    | Stop
    | Heartbeat
    | SetGains
    | Gains
    | EncoderReport
    | Status
    | ImuReport
)
MESSAGE_CLASSES: tuple[type, ...] = (
    Hello,
    HelloAck,
    SetWheelVelocities,
    Stop,
    Heartbeat,
    SetGains,
    Gains,
    EncoderReport,
    Status,
    ImuReport,
)


def _fields(cls: type, payload: bytes) -> tuple:
    size = struct.calcsize(cls.FORMAT)
    if len(payload) != size:
        raise ProtocolError(f"{cls.TYPE.name} payload is {len(payload)} bytes, expected {size}")
    return struct.unpack(cls.FORMAT, payload)


_BY_TYPE: dict[int, type] = {cls.TYPE: cls for cls in MESSAGE_CLASSES}


def decode_message(frame: Frame, to_board: bool | None = None) -> Message:
    """Payload of a CRC-checked frame → message; ProtocolError for unknown types/lengths, and
    for a type of the wrong direction when the receiver says which side it is (``to_board``)."""
    cls = _BY_TYPE.get(frame.msg_type)
    if cls is None:
        raise ProtocolError(f"unknown message type 0x{frame.msg_type:02x}")
    if to_board is not None and cls.TYPE.to_board != to_board:
        side = "board → host" if to_board else "host → board"
        raise ProtocolError(f"{cls.TYPE.name} is a {side} message")
    return cls.unpack(frame.payload)


def encode_message(message: Message, seq: int) -> bytes:
    """A message as one complete frame."""
    return encode_frame(message.TYPE, seq, message.pack())


# --- receiving --------------------------------------------------------------------------------
@dataclass
class ParserStats:
    """Counters for diagnostics (frame error rate) — monotonically increasing.

    ``errors`` is the receive-error count of §2: one per rejected sync candidate (bad header or
    CRC), one per partial frame dropped by the inter-byte timeout, and one per run of bytes
    skipped while hunting for sync (bytes skipped just after a rejected candidate belong to that
    rejection and are not counted again). Type and payload-length errors are the decoder's to
    count: the parser only frames.
    """

    frames: int = 0
    crc_errors: int = 0
    bad_headers: int = 0  # wrong version or impossible length after a sync pattern
    timeouts: int = 0  # partial frames dropped after INTER_BYTE_TIMEOUT_S without a byte
    skipped_runs: int = 0  # runs of bytes skipped while hunting for sync
    discarded_bytes: int = 0  # bytes skipped while hunting for sync

    @property
    def errors(self) -> int:
        return self.crc_errors + self.bad_headers + self.timeouts + self.skipped_runs


class FrameParser:
    """Streaming frame decoder: ``feed(chunk, now_s) -> list[Frame]``.

    Never raises on any input, never returns a frame whose CRC fails. After a bad header or CRC it
    resumes the search one byte after the rejected sync pattern, so a real frame that starts inside
    garbage (or inside a corrupted frame) is still found. A partial frame that has seen no byte for
    ``inter_byte_timeout_s`` is dropped the same way (``expire``), so a truncated frame or a
    corrupted length never holds the frames behind it for long, and a final one not forever.
    """

    def __init__(
        self, max_buffer: int = 4096, inter_byte_timeout_s: float = INTER_BYTE_TIMEOUT_S
    ) -> None:
        self._buffer = bytearray()
        self._max_buffer = max(max_buffer, HEADER_SIZE + MAX_PAYLOAD + CRC_SIZE)
        self._timeout_s = inter_byte_timeout_s
        self._last_byte_s: float | None = None
        # True while skipped bytes belong to an error already counted (a rejected candidate or a
        # run already counted); a good frame ends it.
        self._in_error = False
        self.stats = ParserStats()

    @property
    def holding(self) -> int:
        """Bytes held: a partial frame (or a lone 0xA5) waiting for the rest."""
        return len(self._buffer)

    def reset(self) -> None:
        """Forget any partial frame (e.g. after reconnecting); statistics are kept."""
        self._buffer.clear()
        self._last_byte_s = None
        self._in_error = False

    def feed(self, data: bytes, now_s: float | None = None, *, expire: bool = True) -> list[Frame]:
        """Frames completed by ``data``, which arrived at ``now_s``.

        With a time, a held partial frame whose last byte is ``inter_byte_timeout_s`` or more
        older is dropped first (``expire=False`` skips that: for a receiver whose read time is
        not the bytes' arrival time, see ``expire``). Without a time there is no timeout.
        """
        return list(self.iter_feed(data, now_s, expire=expire))

    def iter_feed(
        self, data: bytes, now_s: float | None = None, *, expire: bool = True
    ) -> Iterator[Frame]:
        """``feed`` as a generator: ``stats`` at each frame counts exactly the errors before it
        in the stream (a board flags them before it answers that frame). Consume it fully."""
        if expire and now_s is not None:
            yield from self._expire(now_s)
        if data:
            if now_s is not None:
                self._last_byte_s = now_s
            self._buffer.extend(data)
            yield from self._scan(0)

    def expire(self, now_s: float) -> list[Frame]:
        """Apply the inter-byte timeout at ``now_s``: drop a stale partial frame, resume the
        search at the byte after its 0xA5, and return any frames found behind it.

        A host that polls its port calls this only after a read returned nothing: bytes it read
        together may have arrived far apart, but nothing arriving since its last read is a real
        silence of at least ``now_s`` − that read's time.
        """
        return list(self._expire(now_s))

    def _expire(self, now_s: float) -> Iterator[Frame]:
        last = self._last_byte_s
        # 1 µs of slack: times summed from float ticks land a hair short of the timeout.
        while self._buffer and last is not None and now_s - last >= self._timeout_s - 1e-6:
            if len(self._buffer) >= 2:  # a partial frame (the buffer starts at its sync)
                self.stats.timeouts += 1
                self._in_error = True
                yield from self._scan(1)
            else:  # a lone 0xA5 that was never followed by 0x5A
                self._skipped(1)
                self._buffer.clear()

    def _skipped(self, n: int) -> None:
        if n <= 0:
            return
        self.stats.discarded_bytes += n
        if not self._in_error:
            self.stats.skipped_runs += 1
            self._in_error = True

    def _scan(self, start: int) -> Iterator[Frame]:
        buf = self._buffer
        stats = self.stats
        while True:
            idx = buf.find(SYNC, start)
            if idx < 0:
                # Keep a trailing 0xA5: it may be the first half of the next sync.
                keep = 1 if len(buf) > start and buf[-1] == SYNC[0] else 0
                self._skipped(len(buf) - start - keep)
                del buf[: len(buf) - keep]
                break
            self._skipped(idx - start)
            if len(buf) - idx < HEADER_SIZE:
                del buf[:idx]
                break
            version, length = buf[idx + 2], buf[idx + 3]
            if version != PROTOCOL_VERSION or length > MAX_PAYLOAD:
                stats.bad_headers += 1
                self._in_error = True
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
                self._in_error = True
                start = idx + 1
                continue
            stats.frames += 1
            self._in_error = False
            start = end
            yield Frame(body[2], body[3], body[4:])
        if len(buf) > self._max_buffer:  # unreachable with MAX_PAYLOAD, kept as a guard
            self._skipped(len(buf))
            buf.clear()
