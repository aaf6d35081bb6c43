"""The board's IMU as the host receives it (protocol v1.3, IMU_REPORT): reports → ``ImuSample``.

The board sums its z-rate readings, one per integration tick, into a wrapping u32 (``yaw_sum``),
so the yaw between any two reports is their difference × LSB × tick whatever was lost between
them. This module unwraps that sum and the tick count, scales with what the HELLO_ACK said
(LSB sizes, tick), and gives ``BaseDriver`` one ``ImuSample`` per report: ``yaw_rad`` the board's
integrated yaw (any origin, wrapped to ±π), ``yaw_rate_rad_s`` the mean rate since the previous
report (Δyaw_sum / Δticks · LSB, exact over any gap), the accelerometer's specific force in m/s²
(the mean of the board's readings since the previous report).
"""

from __future__ import annotations

import math

from omni_base.angles import wrap_angle
from omni_base.drivers import protocol as p
from omni_base.gyro import ImuSample

_U32 = 1 << 32
_U16 = 1 << 16


def _signed_step(now: int, before: int, modulus: int) -> int:
    """``now − before`` modulo ``modulus`` as the signed step nearest zero."""
    half = modulus // 2
    return ((now - before + half) % modulus) - half


class BoardImu:
    """One boot's IMU reports → samples. ``restart`` on a new boot or handshake."""

    def __init__(self, ack: p.HelloAck) -> None:
        if not ack.has_imu:
            raise ValueError("the board's HELLO_ACK reports no IMU")
        self.gyro_lsb_rad_s = (ack.gyro_lsb_nrad_s or 0) * 1e-9
        self.accel_lsb_m_s2 = (ack.accel_lsb_um_s2 or 0) * 1e-6
        self.tick_s = (ack.imu_tick_us or 0) * 1e-6
        if not (self.gyro_lsb_rad_s > 0.0 and self.tick_s > 0.0):
            raise ValueError(
                f"the board's IMU scale is unusable: gyro LSB {ack.gyro_lsb_nrad_s} nrad/s, "
                f"tick {ack.imu_tick_us} us"
            )
        self.rejected = 0  # reports without data yet
        self.read_errors = 0  # reports whose flags say a tick integrated a stale reading
        self.saturated = 0  # reports whose flags say the z rate hit full scale
        self._last: p.ImuReport | None = None
        self._yaw_lsb = 0  # unwrapped sum since the first report of this boot

    def restart(self) -> None:
        """The board restarted (or the link did): the next report is a new reference."""
        self._last = None
        self._yaw_lsb = 0

    @property
    def yaw_per_lsb_rad(self) -> float:
        return self.gyro_lsb_rad_s * self.tick_s

    def sample(
        self, report: p.ImuReport, t_s: float, board_time_us: int, epoch: int
    ) -> ImuSample | None:
        """The sample of ``report``, received at host time ``t_s`` (its board time unwrapped:
        ``board_time_us``); None for a report without data."""
        if report.flags & p.ImuFlag.NO_DATA:
            self.rejected += 1
            return None
        if report.flags & p.ImuFlag.READ_ERROR:
            self.read_errors += 1
        if report.flags & p.ImuFlag.GYRO_SATURATED:
            self.saturated += 1
        last = self._last
        rate: float | None = None
        if last is None:
            self._yaw_lsb = report.yaw_sum
        else:
            d_sum = _signed_step(report.yaw_sum, last.yaw_sum, _U32)
            d_ticks = (report.ticks - last.ticks) % _U16
            self._yaw_lsb += d_sum
            if d_ticks:
                rate = d_sum / d_ticks * self.gyro_lsb_rad_s
        self._last = report
        if rate is None:  # the first report (or no tick since): the latest reading
            rate = report.gyro_raw[2] * self.gyro_lsb_rad_s
        accel = tuple(v * self.accel_lsb_m_s2 for v in report.accel_raw)
        return ImuSample(
            t_s=t_s,
            yaw_rate_rad_s=rate,
            yaw_rad=wrap_angle(math.fmod(self._yaw_lsb * self.yaw_per_lsb_rad, 2.0 * math.pi)),
            board_time_us=board_time_us,
            linear_acceleration_m_s2=accel if self.accel_lsb_m_s2 > 0.0 else None,  # type: ignore[arg-type]
            epoch=epoch,
        )
