"""Serial protocol v1.x between the host and the motor board (spec: docs/serial-protocol.md).

Frame (all multi-byte fields little-endian)::

    0xA5 0x5A | version u8 | length u8 | type u8 | seq u8 | payload[length] | crc u16

The CRC is CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor), i.e.
``binascii.crc_hqx(frame[2:-2], 0xFFFF)``: it covers version, length, type, seq and payload.

The header version byte is 1 for every v1.x; the minor version (v1.0 … v1.3) is negotiated
in HELLO: its length says whether the host names one, its last byte which (§4).

This module is the protocol's public entry and holds the messages: dataclasses with
``pack()``/``unpack()``, their type byte, fault bits and board states, and the message codec.
The frame layer (CRC, :class:`FrameParser`) lives in :mod:`omni_base.drivers.protocol_framing`,
re-exported here; the link budget is :mod:`omni_base.drivers.protocol_link`.
"""

from __future__ import annotations

import enum
import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

from omni_base.drivers.protocol_framing import (
    CRC_INIT,
    CRC_SIZE,
    HEADER_SIZE,
    INTER_BYTE_TIMEOUT_S,
    MAX_PAYLOAD,
    PROTOCOL_VERSION,
    SYNC,
    Frame,
    FrameParser,
    ParserStats,
    ProtocolError,
    crc16,
    encode_frame,
)

__all__ = [  # noqa: RUF022 (grouped by home module)
    # frame layer (protocol_framing)
    "CRC_INIT",
    "CRC_SIZE",
    "HEADER_SIZE",
    "INTER_BYTE_TIMEOUT_S",
    "MAX_PAYLOAD",
    "PROTOCOL_VERSION",
    "SYNC",
    "Frame",
    "FrameParser",
    "ParserStats",
    "ProtocolError",
    "crc16",
    "encode_frame",
    # messages (this module)
    "GAIN_SCALE",
    "MESSAGE_CLASSES",
    "MRAD_PER_RAD",
    "N_WHEELS",
    "PROTOCOL_MINOR",
    "US_PER_S",
    "BoardState",
    "EncoderReport",
    "Fault",
    "Gains",
    "Heartbeat",
    "Hello",
    "HelloAck",
    "ImuFlag",
    "ImuPart",
    "ImuReport",
    "Message",
    "MessageType",
    "SetGains",
    "SetWheelVelocities",
    "Status",
    "Stop",
    "decode_message",
    "encode_message",
    "rad_s_to_mrad_s",
]

PROTOCOL_MINOR = 3  # the highest minor version this implementation speaks
N_WHEELS = 3
MRAD_PER_RAD = 1000.0
US_PER_S = 1_000_000

_INT32_MIN, _INT32_MAX = -(2**31), 2**31 - 1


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
