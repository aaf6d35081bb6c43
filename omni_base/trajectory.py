"""Desired trajectories: pose and feed-forward velocity at any time (paper §4.2, §5, §6).

Every trajectory offers ``sample(t_s) -> Reference`` and ``duration_s``. The analytic ones use the
paper's parameter names (X_do, Y_do, v, r, r1, r2, ω_o, ω_r); their time starts at 0. A
``SampledPath`` holds time-stamped poses on any time origin (a ROS Path uses ROS time).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple, Protocol

from omni_base.angles import angle_difference
from omni_base.kinematics import Pose2D, Velocity2D

_ZERO_VELOCITY = Velocity2D(0.0, 0.0, 0.0)
# sample() runs every control step; tuple.__new__ skips NamedTuple's Python-level __new__.
_new = tuple.__new__


class Reference(NamedTuple):
    """Desired world-frame pose [x_d y_d θ_d] and its time derivative (the eq. 18 feed-forward)."""

    pose: Pose2D
    velocity: Velocity2D


class Trajectory(Protocol):
    duration_s: float

    def sample(self, t_s: float) -> Reference: ...


def _require_finite(**values: float) -> None:
    for name, value in values.items():
        if not math.isfinite(value):
            raise ValueError(f"trajectory parameter {name} must be finite, got {value!r}")


@dataclass(frozen=True)
class LineTrajectory:
    """Straight line (X_do + V_x·t, Y_do + V_y·t, θ_d) with a fixed heading (§5.2, §6.2)."""

    x_do: float
    y_do: float
    v_x: float
    v_y: float
    theta_d: float
    duration_s: float = math.inf

    def __post_init__(self) -> None:
        _require_finite(
            x_do=self.x_do, y_do=self.y_do, v_x=self.v_x, v_y=self.v_y, theta_d=self.theta_d
        )

    @classmethod
    def from_speed(
        cls, x_do: float, y_do: float, v: float, direction_rad: float, theta_d: float
    ) -> LineTrajectory:
        """§5.2 form: speed v along ``direction_rad`` (errata 5: the line's direction)."""
        return cls(x_do, y_do, v * math.cos(direction_rad), v * math.sin(direction_rad), theta_d)

    def sample(self, t_s: float) -> Reference:
        pose = _new(Pose2D, (self.x_do + self.v_x * t_s, self.y_do + self.v_y * t_s, self.theta_d))
        return _new(Reference, (pose, _new(Velocity2D, (self.v_x, self.v_y, 0.0))))


@dataclass(frozen=True)
class EllipseTrajectory:
    """(X_do + r1·cos φ, Y_do + r2·sin φ) with φ = ω_o + ω_r·t (§5.4, §6.4).

    ``heading_rad=None`` makes θ_d follow the phase φ (section 5); a number fixes it (section 6).
    """

    x_do: float
    y_do: float
    r1: float
    r2: float
    omega_o: float
    omega_r: float
    heading_rad: float | None = None
    duration_s: float = math.inf

    def __post_init__(self) -> None:
        _require_finite(
            x_do=self.x_do,
            y_do=self.y_do,
            r1=self.r1,
            r2=self.r2,
            omega_o=self.omega_o,
            omega_r=self.omega_r,
        )
        if self.heading_rad is not None:
            _require_finite(heading_rad=self.heading_rad)

    def sample(self, t_s: float) -> Reference:
        phase = self.omega_o + self.omega_r * t_s
        c, s = math.cos(phase), math.sin(phase)
        if self.heading_rad is None:
            theta_d, theta_dot = phase, self.omega_r
        else:
            theta_d, theta_dot = self.heading_rad, 0.0
        r1, r2, omega_r = self.r1, self.r2, self.omega_r
        pose = _new(Pose2D, (self.x_do + r1 * c, self.y_do + r2 * s, theta_d))
        velocity = _new(Velocity2D, (-r1 * omega_r * s, r2 * omega_r * c, theta_dot))
        return _new(Reference, (pose, velocity))


def CircleTrajectory(  # noqa: N802 - reads as the class it builds
    x_do: float,
    y_do: float,
    r: float,
    omega_o: float,
    omega_r: float,
    heading_rad: float | None = None,
    duration_s: float = math.inf,
) -> EllipseTrajectory:
    """Circle of radius r (§5.3, §6.3): an ellipse with r1 = r2 = r."""
    return EllipseTrajectory(x_do, y_do, r, r, omega_o, omega_r, heading_rad, duration_s)


class SampledPath:
    """Time-stamped poses, linearly interpolated; heading interpolated the short way round.

    Velocity is the slope of the segment holding t (the feed-forward of eq. 18). Before the first
    stamp the path holds its first pose, after the last it holds the last pose, both with zero
    velocity, so a finished path becomes a point goal.
    """

    def __init__(self, times_s: Sequence[float], poses: Sequence[Pose2D]) -> None:
        if len(times_s) != len(poses):
            raise ValueError(f"{len(times_s)} stamps for {len(poses)} poses")
        if len(poses) == 0:
            raise ValueError("a path needs at least one pose")
        times = [float(t) for t in times_s]
        for i, t in enumerate(times):
            if not math.isfinite(t):
                raise ValueError(f"path stamp {i} is not finite: {t!r}")
            if i and t <= times[i - 1]:
                raise ValueError(
                    f"path stamps must increase strictly: stamp {i} ({t:.6f} s) <= "
                    f"stamp {i - 1} ({times[i - 1]:.6f} s)"
                )
        unwrapped: list[Pose2D] = []
        for i, p in enumerate(poses):
            if not all(math.isfinite(v) for v in p):
                raise ValueError(f"path pose {i} is not finite: {tuple(p)}")
            # Unwrap so interpolation between 179° and −179° goes through 180°, not through 0°.
            theta = (
                p.theta
                if i == 0
                else unwrapped[-1].theta + angle_difference(p.theta, unwrapped[-1].theta)
            )
            unwrapped.append(Pose2D(float(p.x), float(p.y), theta))
        self.times_s: tuple[float, ...] = tuple(times)
        self.poses: tuple[Pose2D, ...] = tuple(unwrapped)
        self.duration_s: float = times[-1] - times[0]

    @classmethod
    def timed_by_arc_length(
        cls,
        poses: Sequence[Pose2D],
        speed_m_s: float,
        start_s: float = 0.0,
        angular_speed_rad_s: float | None = None,
    ) -> SampledPath:
        """Stamp an untimed path (a planner's) at constant speed along its length.

        Each segment takes the longer of its length / ``speed_m_s`` and its turn /
        ``angular_speed_rad_s`` (``None``: the same number as ``speed_m_s``, in rad/s), so a leg
        with a turn is neither rushed nor slowed to the turn's pace; repeated identical poses
        are dropped.
        """
        turn_rate = speed_m_s if angular_speed_rad_s is None else angular_speed_rad_s
        for name, value in (("path speed", speed_m_s), ("path angular speed", turn_rate)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a finite positive number, got {value!r}")
        times = [float(start_s)]
        kept = [poses[0]] if poses else []
        for p in poses[1:]:
            prev = kept[-1]
            distance = math.hypot(p.x - prev.x, p.y - prev.y)
            turn = abs(angle_difference(p.theta, prev.theta))
            if max(distance, turn) <= 1e-12:
                continue
            times.append(times[-1] + max(distance / speed_m_s, turn / turn_rate))
            kept.append(p)
        return cls(times[: len(kept)], kept)

    def sample(self, t_s: float) -> Reference:
        times = self.times_s
        if t_s <= times[0]:
            return Reference(self.poses[0], _ZERO_VELOCITY)
        if t_s >= times[-1]:
            return Reference(self.poses[-1], _ZERO_VELOCITY)
        i = bisect.bisect_right(times, t_s) - 1
        t0, t1 = times[i], times[i + 1]
        p0, p1 = self.poses[i], self.poses[i + 1]
        span = t1 - t0
        a = (t_s - t0) / span
        vel = Velocity2D((p1.x - p0.x) / span, (p1.y - p0.y) / span, (p1.theta - p0.theta) / span)
        return Reference(
            Pose2D(
                p0.x + a * (p1.x - p0.x),
                p0.y + a * (p1.y - p0.y),
                p0.theta + a * (p1.theta - p0.theta),
            ),
            vel,
        )


DISPLAY_RATE_HZ = 10.0
DISPLAY_MAX_POSES = 500


def sample_poses(
    trajectory: Trajectory,
    start_s: float,
    rate_hz: float = DISPLAY_RATE_HZ,
    max_poses: int = DISPLAY_MAX_POSES,
) -> tuple[list[float], list[Pose2D]]:
    """The trajectory from ``start_s`` at ``rate_hz``, at most ``max_poses`` (for RViz and records).

    A long trajectory gets a coarser step instead of a longer message; the end is always a sample.
    An endless (analytic) trajectory is shown for ``max_poses / rate_hz`` seconds.
    """
    if not (math.isfinite(rate_hz) and rate_hz > 0.0):
        raise ValueError(f"rate_hz must be a finite number > 0, got {rate_hz!r}")
    if max_poses < 2:
        raise ValueError(f"max_poses must be at least 2, got {max_poses}")
    duration = trajectory.duration_s
    if not math.isfinite(duration):
        duration = max_poses / rate_hz
    n = min(max_poses, max(2, math.floor(duration * rate_hz) + 1))
    if duration <= 0.0:
        n = 1
    times = [start_s + duration * k / max(n - 1, 1) for k in range(n)]
    return times, [trajectory.sample(t).pose for t in times]
