"""A synthetic IMU on a simulated base: the true motion in, what a MEMS part reports out.

Per sample (every ``sample`` call, at the simulation's rate) from the plant's true pose:

    ω̄ = Δθ_true / dt                                   the true mean yaw rate over the interval
    b ← b + K·√dt·n₁                                    the offset's random walk
    ω = (1 + scale_error)·ω̄ + b + N/√(2·dt)·n₂          white noise averaged over dt
    ω ← clip(round(ω / LSB)·LSB, ±range)                16-bit output on its range

(n₁, n₂ standard normal, N the rate noise density, K the offset random walk, b starting at
``offset_rad_s``). The board integrates the reported rate into ``yaw_rad``; its clock
(``board_time_us``) is the plant's. The accelerometer reports the specific force at the IMU's
mounting point in its frame: the base's mean acceleration over the interval (the change of
its true velocity when the caller passes the plant's twist, else the second difference of the
true position, which lags by half an interval) plus the lever-arm terms α×r + ω×(ω×r), plus +g
on z, plus the part's zero-g offset ``accel_offset_m_s2`` (fixed: a level floor puts no other
share of gravity on x, y), plus white noise of ``accel_noise_density_m_s2_rt_hz`` (400 µg/√Hz by
default, a consumer part's figure).

Defaults: the part of ``omni_base.gyro.GyroSpec`` with a 0.5 °/s power-up offset and no scale
error, and a zero-g offset of 15 mg and −10 mg on x and y (an assumption within the few tens of
mg consumer parts are trimmed to); a seed makes a run repeatable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from omni_base.angles import wrap_angle
from omni_base.gyro import (
    ACCEL_NOISE_DENSITY_M_S2_RT_HZ,
    GRAVITY_M_S2,
    GyroSpec,
    ImuMounting,
    ImuSample,
)
from omni_base.kinematics import Pose2D, Velocity2D

_NOISE_BLOCK = 4096


@dataclass(frozen=True)
class SimulatedImuConfig:
    """The simulated part: its datasheet figures (``spec``) and this part's own errors."""

    spec: GyroSpec = field(default_factory=GyroSpec)
    offset_rad_s: float = math.radians(0.5)
    scale_error: float = 0.0
    accel_noise_density_m_s2_rt_hz: float = ACCEL_NOISE_DENSITY_M_S2_RT_HZ
    accel_offset_m_s2: tuple[float, float, float] = (0.15 * 0.980665, -0.1 * 0.980665, 0.0)
    mounting: ImuMounting = field(default_factory=ImuMounting)
    noise: bool = (
        True  # False: a perfect gyro (no noise, walk, quantization), offset and scale kept
    )
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("offset_rad_s", "scale_error", "accel_noise_density_m_s2_rt_hz"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite, got {getattr(self, name)!r}")
        if self.scale_error <= -1.0:
            raise ValueError(f"scale_error must be > -1, got {self.scale_error!r}")
        if self.accel_noise_density_m_s2_rt_hz < 0.0:
            raise ValueError("accel_noise_density_m_s2_rt_hz must be >= 0")
        offset = tuple(float(v) for v in self.accel_offset_m_s2)
        if len(offset) != 3 or not all(math.isfinite(v) for v in offset):
            raise ValueError(f"accel_offset_m_s2 needs 3 finite values, got {offset!r}")
        object.__setattr__(self, "accel_offset_m_s2", offset)


class SimulatedImu:
    """Samples of the part on a base whose true pose the caller passes each step."""

    def __init__(self, config: SimulatedImuConfig | None = None) -> None:
        self.config = SimulatedImuConfig() if config is None else config
        self._rng = np.random.default_rng(self.config.seed)
        self._block = np.empty((0, 5))
        self._row = 0
        self.offset_rad_s = self.config.offset_rad_s
        self._yaw = 0.0
        self._last: tuple[float, Pose2D] | None = None
        self._velocity: tuple[float, float] | None = None  # world, mean over the last interval
        self._rate: float | None = None  # true mean yaw rate over the last interval

    def restart(self, t_s: float, pose: Pose2D) -> None:
        """The clock restarted: the next sample differences from (``t_s``, ``pose``)."""
        self._last = (t_s, pose)
        self._velocity = self._rate = None

    def _normals(self) -> np.ndarray:
        if self._row >= len(self._block):
            self._block = self._rng.standard_normal((_NOISE_BLOCK, 5))
            self._row = 0
        row = self._block[self._row]
        self._row += 1
        return row

    def sample(self, t_s: float, pose: Pose2D, twist: Velocity2D | None = None) -> ImuSample | None:
        """The sample at ``t_s`` for the true pose then (and the true body twist in base_link,
        if the plant has one); None for the first call (it only sets the reference) and for a
        time not after the last one."""
        last = self._last
        if last is None or t_s <= last[0]:
            if last is None:
                self._last = (t_s, pose)
                self._velocity = None if twist is None else _world(pose, twist)
            return None
        dt = t_s - last[0]
        prev = last[1]
        self._last = (t_s, pose)
        cfg, spec = self.config, self.config.spec
        n = self._normals() if cfg.noise else np.zeros(5)
        rate_true = wrap_angle(pose.theta - prev.theta) / dt
        if cfg.noise:
            self.offset_rad_s += spec.bias_random_walk_rad_s_rt_s * math.sqrt(dt) * n[0]
        rate = (1.0 + cfg.scale_error) * rate_true + self.offset_rad_s
        if cfg.noise:
            rate += spec.noise_density_rad_s_rt_hz / math.sqrt(2.0 * dt) * n[1]
            lsb = spec.resolution_rad_s
            rate = round(rate / lsb) * lsb
        rate = min(max(rate, -spec.range_rad_s), spec.range_rad_s)
        self._yaw = wrap_angle(self._yaw + rate * dt)
        accel = self._acceleration(dt, prev, pose, rate_true, twist, n[2:] if cfg.noise else None)
        return ImuSample(
            t_s=t_s,
            yaw_rate_rad_s=rate,
            yaw_rad=self._yaw,
            board_time_us=round(t_s * 1e6),
            linear_acceleration_m_s2=accel,
        )

    def _acceleration(
        self,
        dt: float,
        prev: Pose2D,
        pose: Pose2D,
        rate: float,
        twist: Velocity2D | None,
        normals: np.ndarray | None,
    ) -> tuple[float, float, float]:
        if twist is None:
            velocity = ((pose.x - prev.x) / dt, (pose.y - prev.y) / dt)
        else:
            velocity = _world(pose, twist)
        ax = ay = alpha = 0.0
        if self._velocity is not None:
            ax = (velocity[0] - self._velocity[0]) / dt
            ay = (velocity[1] - self._velocity[1]) / dt
        if self._rate is not None:
            alpha = (rate - self._rate) / dt
        self._velocity, self._rate = velocity, rate
        # Into base_link at the interval's middle: the part averages in its own turning frame.
        middle = prev.theta + 0.5 * wrap_angle(pose.theta - prev.theta)
        c, s = math.cos(middle), math.sin(middle)
        bx, by = c * ax + s * ay, -s * ax + c * ay
        mounting = self.config.mounting
        lx, ly = mounting.lever_arm_m_s2(rate, alpha)
        ix, iy = mounting.to_imu(bx + lx, by + ly)
        ox, oy, oz = self.config.accel_offset_m_s2
        out = [ix + ox, iy + oy, GRAVITY_M_S2 + oz]
        if normals is not None:
            sigma = self.config.accel_noise_density_m_s2_rt_hz / math.sqrt(2.0 * dt)
            out = [v + sigma * float(k) for v, k in zip(out, normals)]
        return (out[0], out[1], out[2])


def _world(pose: Pose2D, twist: Velocity2D) -> tuple[float, float]:
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    return (c * twist.x_dot - s * twist.y_dot, s * twist.x_dot + c * twist.y_dot)
