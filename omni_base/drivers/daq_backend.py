"""DA-card backend: the paper's PIO-DA9 analog outputs and 8255 encoder counters (§6).

Register level through a port-I/O file (``/dev/port``: byte offset = I/O port address):

* **DAC** (servo drivers' speed inputs): speed → volts ``offset_v + gain·ω`` (exactly ``offset_v``
  inside the deadband), clamped to ±``output_limit_v`` (what the servo drivers may be given), →
  offset-binary code ``2**(bits-1) + round(V / LSB)`` with ``LSB = 2·full_scale_v / 2**bits``
  (``full_scale_v``: the card's jumpered output range, ±5 or ±10 V), clamped to
  ``[0, 2**bits − 1]`` (12-bit ±10 V: 0 V = 0x800, −10 V = 0x000, +10 V − 1 LSB = 0xFFF). The two
  are separate on purpose: a ±5 V clamp on a ±10 V card must not halve the LSB (doubling every
  output). Each channel is
  written as two bytes, low byte at ``dac_base_address + offset``, then the high byte at ``+1`` —
  low first because such cards update the output when the high byte is written.
* **Counters** (external quadrature counters on 8255 ports): each wheel's count is assembled from
  bytes read at configured port offsets, least significant first, ``counter_bits = 8 × n_bytes``;
  wrap-around is left to the odometry's counter unwrapping. The 8255 control words are written at
  start-up, and an optional latch port is pulsed around a read so the bytes belong together.
  Without a latch a count can change between byte reads (a carry from 0x12FF to 0x1300 read as
  0x13FF or 0x1200), so the upper bytes are read, then the low byte, then the upper bytes again,
  and the read is retried while they differ (``torn_reads`` counts the retries).

Errors name the parameter to fix (``daq.port_device`` etc.).

**Safety: the DA card has no watchdog.** Its outputs hold the last value written for as long as
the card is powered, whatever happens to this process (crash, hang, ``kill -9``, a kernel stall).
The host watchdog (``command_timeout_s``, which must be > 0 with this backend) and the node's
fail-safe only act while the process runs. A DA-card base therefore **requires an external
hardware watchdog or enable relay** that cuts the servo drivers' enable (or their power) unless
the host keeps re-triggering it, and an emergency-stop circuit that does not depend on software.
"""

from __future__ import annotations

import errno
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass

from omni_base.drivers.backend import BackendStatus, EncoderSample, LinkState

PARAMETER_PREFIX = "daq."
_TEAR_ATTEMPTS = 4  # unlatched counter reads per wheel before the sample is skipped


class DaqConfigError(ValueError):
    """A DA-card parameter is invalid; the message names it."""


class DaqDeviceError(OSError):
    """The port-I/O device cannot be opened or accessed; the message names the parameter."""


def _param(name: str) -> str:
    return f"'{PARAMETER_PREFIX}{name}'"


def _triple(name: str, values: Sequence[float] | float, n: int) -> tuple[float, ...]:
    if isinstance(values, (int, float)):
        values = (float(values),) * n
    out = tuple(float(v) for v in values)
    if len(out) != n or not all(math.isfinite(v) for v in out):
        raise DaqConfigError(f"parameter {_param(name)} needs {n} finite values, got {values!r}")
    return out


@dataclass(frozen=True)
class DaqConfig:
    """Register map and analog scaling (SI; addresses are I/O port numbers)."""

    port_device: str = "/dev/port"
    dac_base_address: int = 0xD000
    dac_bits: int = 12
    dac_channel_offsets: tuple[int, ...] = (0, 2, 4)
    volts_per_rad_s: tuple[float, ...] | float = 0.3  # 9 V at 30 rad/s
    offset_v: tuple[float, ...] | float = 0.0
    deadband_rad_s: float = 0.05
    full_scale_v: float = 10.0  # the card's output range ±V: sets the LSB
    output_limit_v: float = 10.0  # clamp ±V on every output, <= full_scale_v
    dio_base_address: int = 0xD100
    # Two 8255s (A, B, C, control at +0..+3 and +4..+7): six 8-bit ports = three 16-bit counts.
    counter_byte_offsets: tuple[tuple[int, ...], ...] = ((0, 1), (2, 4), (5, 6))
    dio_control_offsets: tuple[int, ...] = (3, 7)
    dio_control_word: int = 0x9B  # mode 0, ports A, B, C all inputs
    latch_offset: int = -1  # -1: no latch; else the port whose value freezes the counters
    latch_value: int = 0x00
    release_value: int = 0xFF

    def __post_init__(self) -> None:
        if self.dac_bits not in (12, 14):
            raise DaqConfigError(
                f"parameter {_param('dac_bits')} must be 12 or 14, got {self.dac_bits!r}"
            )
        n = len(self.dac_channel_offsets)
        if n == 0:
            raise DaqConfigError(f"parameter {_param('dac_channel_offsets')} is empty")
        for name in ("volts_per_rad_s", "offset_v"):
            object.__setattr__(self, name, _triple(name, getattr(self, name), n))
        if not (math.isfinite(self.full_scale_v) and self.full_scale_v > 0):
            raise DaqConfigError(
                f"parameter {_param('full_scale_v')} must be > 0, got {self.full_scale_v!r}"
            )
        if not (math.isfinite(self.output_limit_v) and self.output_limit_v > 0):
            raise DaqConfigError(
                f"parameter {_param('output_limit_v')} must be > 0, got {self.output_limit_v!r}"
            )
        if self.output_limit_v > self.full_scale_v:
            raise DaqConfigError(
                f"parameter {_param('output_limit_v')} ({self.output_limit_v} V) exceeds the "
                f"card's range {_param('full_scale_v')} ({self.full_scale_v} V)"
            )
        if not (math.isfinite(self.deadband_rad_s) and self.deadband_rad_s >= 0):
            raise DaqConfigError(
                f"parameter {_param('deadband_rad_s')} must be >= 0, got {self.deadband_rad_s!r}"
            )
        counters = tuple(tuple(int(o) for o in wheel) for wheel in self.counter_byte_offsets)
        if len(counters) != n:
            raise DaqConfigError(
                f"parameter {_param('counter_byte_offsets')} lists {len(counters)} wheels but "
                f"{_param('dac_channel_offsets')} lists {n}"
            )
        widths = {len(wheel) for wheel in counters}
        if len(widths) != 1 or 8 * widths.pop() not in (16, 32):
            raise DaqConfigError(
                f"parameter {_param('counter_byte_offsets')} must give 2 (16-bit) or 4 (32-bit) "
                f"byte offsets per wheel, got {self.counter_byte_offsets!r}"
            )
        object.__setattr__(self, "counter_byte_offsets", counters)
        for name in ("dio_control_word", "latch_value", "release_value"):
            if not 0 <= getattr(self, name) <= 0xFF:
                raise DaqConfigError(f"parameter {_param(name)} must be a byte (0..255)")

    @property
    def counter_bits(self) -> int:
        return 8 * len(self.counter_byte_offsets[0])

    @property
    def n_wheels(self) -> int:
        return len(self.dac_channel_offsets)


def speed_to_volts(
    speed_rad_s: float, gain: float, offset_v: float, deadband: float, limit_v: float
) -> float:
    """Analog command (V) for a wheel speed: deadband → offset only; clamped to ±limit_v."""
    if not math.isfinite(speed_rad_s):
        speed_rad_s = 0.0  # never drive a motor from a NaN
    volts = offset_v if abs(speed_rad_s) < deadband else offset_v + gain * speed_rad_s
    return max(-limit_v, min(limit_v, volts))


def volts_to_code(volts: float, bits: int, full_scale_v: float) -> int:
    """Offset-binary DAC code for a bipolar ±full_scale_v card."""
    full = 1 << bits
    lsb = 2.0 * full_scale_v / full
    return max(0, min(full - 1, (full >> 1) + round(volts / lsb)))


class DaqBackend:
    """PIO-DA9 + 8255 through a port-I/O file; ``open()`` errors name the parameter to fix."""

    name = "daq"

    def __init__(self, config: DaqConfig | None = None) -> None:
        self.config = DaqConfig() if config is None else config
        self.counter_bits = self.config.counter_bits
        self._fd: int | None = None
        self._message = "not opened"
        self._errors = 0
        self._last_codes: tuple[int, ...] = ()
        self._io_ok = False
        self._torn_reads = 0

    # --- lifecycle -----------------------------------------------------------------------------
    def open(self) -> None:
        path = self.config.port_device
        try:
            self._fd = os.open(path, os.O_RDWR)
        except OSError as exc:
            hint = {
                errno.ENOENT: "no such file",
                errno.EACCES: "permission denied (needs root or CAP_SYS_RAWIO)",
                errno.EPERM: "operation not permitted (needs root or CAP_SYS_RAWIO)",
            }.get(exc.errno, exc.strerror)
            self._message = (
                f"cannot open port-I/O device {path!r}: {hint}; "
                f"set parameter {_param('port_device')}"
            )
            raise DaqDeviceError(exc.errno, self._message) from exc
        cfg = self.config
        for offset in cfg.dio_control_offsets:
            self._write(
                cfg.dio_base_address + offset, bytes([cfg.dio_control_word]), "dio_base_address"
            )
        if cfg.latch_offset >= 0:
            self._write(
                cfg.dio_base_address + cfg.latch_offset, bytes([cfg.release_value]), "latch_offset"
            )
        self._write_speeds((0.0,) * cfg.n_wheels)
        self._io_ok = True
        self._message = f"{path} open"

    def close(self) -> None:
        if self._fd is None:
            return
        try:
            self._write_speeds((0.0,) * self.config.n_wheels)
        finally:
            os.close(self._fd)
            self._fd = None
            self._message = "closed"

    # --- I/O -----------------------------------------------------------------------------------
    def _write(self, address: int, data: bytes, parameter: str) -> None:
        if self._fd is None:
            raise DaqDeviceError(errno.EBADF, f"device {self.config.port_device!r} is not open")
        try:
            written = os.pwrite(self._fd, data, address)
        except OSError as exc:
            self._errors += 1
            raise DaqDeviceError(
                exc.errno,
                f"writing port 0x{address:x} failed: {exc.strerror}; check {_param(parameter)}",
            ) from exc
        if written != len(data):
            self._errors += 1
            raise DaqDeviceError(
                errno.EIO, f"short write at port 0x{address:x}; check {_param(parameter)}"
            )

    def _read(self, address: int, parameter: str) -> int:
        if self._fd is None:
            raise DaqDeviceError(errno.EBADF, f"device {self.config.port_device!r} is not open")
        try:
            data = os.pread(self._fd, 1, address)
        except OSError as exc:
            self._errors += 1
            raise DaqDeviceError(
                exc.errno,
                f"reading port 0x{address:x} failed: {exc.strerror}; check {_param(parameter)}",
            ) from exc
        if len(data) != 1:
            self._errors += 1
            raise DaqDeviceError(
                errno.EIO, f"nothing to read at port 0x{address:x}; check {_param(parameter)}"
            )
        return data[0]

    def dac_codes(self, wheel_speeds_rad_s: Sequence[float]) -> tuple[int, ...]:
        cfg = self.config
        if len(wheel_speeds_rad_s) != cfg.n_wheels:
            raise ValueError(f"expected {cfg.n_wheels} wheel speeds, got {len(wheel_speeds_rad_s)}")
        return tuple(
            volts_to_code(
                speed_to_volts(float(w), g, o, cfg.deadband_rad_s, cfg.output_limit_v),
                cfg.dac_bits,
                cfg.full_scale_v,
            )
            for w, g, o in zip(wheel_speeds_rad_s, cfg.volts_per_rad_s, cfg.offset_v)
        )

    def write_wheel_speeds(self, wheel_speeds_rad_s: Sequence[float], now_s: float) -> None:
        """Output the speeds; an I/O error is recorded (diagnostics ERROR), never raised."""
        if self._fd is None:
            return
        try:
            self._write_speeds(wheel_speeds_rad_s)
            self._io_ok = True
        except DaqDeviceError as exc:
            self._io_ok = False
            self._message = str(exc)

    def _write_speeds(self, wheel_speeds_rad_s: Sequence[float]) -> None:
        codes = self.dac_codes(wheel_speeds_rad_s)
        base = self.config.dac_base_address
        for code, offset in zip(codes, self.config.dac_channel_offsets):
            self._write(base + offset, bytes((code & 0xFF, code >> 8)), "dac_base_address")
        self._last_codes = codes

    def read_counts(self) -> tuple[int, ...] | None:
        """Raw counter values (unsigned, ``counter_bits`` wide), latched together if configured.

        None if, without a latch, a counter kept changing under every attempt to read it.
        """
        cfg = self.config
        base = cfg.dio_base_address
        if cfg.latch_offset < 0:
            counts = []
            for wheel in cfg.counter_byte_offsets:
                count = self._read_unlatched(base, wheel)
                if count is None:
                    return None
                counts.append(count)
            return tuple(counts)
        if cfg.latch_offset >= 0:
            self._write(base + cfg.latch_offset, bytes([cfg.latch_value]), "latch_offset")
        try:
            counts = tuple(
                sum(
                    self._read(base + o, "counter_byte_offsets") << (8 * i)
                    for i, o in enumerate(wheel)
                )
                for wheel in cfg.counter_byte_offsets
            )
        finally:
            if cfg.latch_offset >= 0:
                self._write(base + cfg.latch_offset, bytes([cfg.release_value]), "latch_offset")
        return counts

    def _read_unlatched(self, base: int, offsets: tuple[int, ...]) -> int | None:
        """High bytes, low byte, high bytes again: equal highs mean no carry tore the value."""

        def upper() -> int:
            value = 0
            for i in range(len(offsets) - 1, 0, -1):  # most significant first
                value |= self._read(base + offsets[i], "counter_byte_offsets") << (8 * i)
            return value

        for _ in range(_TEAR_ATTEMPTS):
            high = upper()
            low = self._read(base + offsets[0], "counter_byte_offsets")
            if upper() == high:
                return high | low
            self._torn_reads += 1
        return None

    # --- MotorBackend --------------------------------------------------------------------------
    def poll(self, now_s: float) -> list[EncoderSample]:
        if self._fd is None:
            return []
        try:
            counts = self.read_counts()
        except DaqDeviceError as exc:
            self._io_ok = False
            self._message = str(exc)
            return []
        self._io_ok = True
        if counts is None:  # counting too fast to read consistently: skip this sample
            return []
        return [EncoderSample(now_s, counts, 0)]

    def status(self) -> BackendStatus:
        healthy = self._fd is not None and self._io_ok
        state = LinkState.CONNECTED if healthy else LinkState.DISCONNECTED
        return BackendStatus(
            state,
            self._message,
            frame_errors=self._errors,
            details={
                "port_device": self.config.port_device,
                "dac_codes": " ".join(f"0x{c:04x}" for c in self._last_codes),
                "torn_reads": str(self._torn_reads),
            },
        )
