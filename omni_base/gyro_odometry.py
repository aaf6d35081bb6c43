"""Gyro-aided odometry: the wheels' translation, turned by the gyro's heading.

On a kiwi base any three wheel speeds are a consistent body twist (eq. 12 has no redundancy),
so a wheel that slips puts its error straight into the pose, and into the heading first. A yaw
gyro measures the heading rate independently of the wheels. Per wheel update (the wheel
increments of ``WheelOdometry``, the same columns in the same order):

    (dx, dy, dθ_w) = eq. 12 applied to the wheel-angle increments (base_link)
    dθ = θ_a + G(t) − G(t_a) − θ              heading source "gyro": the gyro's heading
    dθ = dθ_w                                  heading source "wheels" (or no usable gyro)
    pose ← integrate_body_twist(pose, dx, dy, dθ, 1 s)    the exact arc (kinematics)

G is the offset-corrected integrated gyro angle, θ_a and G(t_a) an anchor set when the gyro
takes over (start, after a gap, a saturated sample, ``reset``): the heading is always the anchor
plus the gyro's angle since, so an extrapolated gyro value at one update is corrected at the
next instead of accumulating. While the wheels stand still (every wheel speed below
``still_wheel_speed_rad_s`` for ``still_window_s``) and the gyro agrees that nothing turns
(within its noise and offset uncertainty), the heading is held and each sample updates the
zero-rate offset (``omni_base.gyro.OffsetFilter``): a standing base does not rotate. Stillness is
known only ``still_window_s`` after the wheels stopped, so what the gyro turned in that window is
taken back then, if it was within the same noise bound. A base
turning so slowly that no wheel reaches ``still_wheel_speed_rad_s`` (0.03 rad/s: 0.37 °/s of yaw
on the paper's base) looks still to the wheels; a driver passes ``commanded`` so that a
commanded motion never does, and once the offset is known the gyro's own gate (4σ of its noise
and of the offset, ≈ 0.1 °/s at 50 Hz) tells a real slow turn from the offset.

Slip: the wheels' yaw rate and the gyro's, both averaged over the same ``rate_window_s``, are
compared by ``omni_base.slip.SlipDetector`` (its docstring has the noise model). While an
episode lasts the twist covariance grows by (L·Δω)² on vx, vy (a spinning rim
misreports the translation by about as much) and by Δω² on ωz when the heading comes from the
wheels; the pose's x, y variance by the squared slip distance L·∫|Δω|dt.

Covariance model (diagonal; the numbers are defaults of ``GyroOdometryConfig``):

* heading from the gyro: the offset filter's angle variance (angle random walk N²/2 per second,
  plus the offset's uncertainty integrated) and (σ_scale·turned angle)² for the sensitivity;
* heading from the wheels: 0.0025 rad² per rad turned (σ ≈ 2 % of a full turn) and
  1.6·10⁻⁴ rad² per metre travelled (0.7° after 1 m): from ~1 % wheel slip, as the realistic
  plant's default ``slip_std`` 0.01 loses 0.8 % of every wheel's motion on average, plus a
  calibration residual of R and L of the same size; a 1 % slip of one wheel over 1 m of travel
  turns a paper-size base by 0.7°;
* x, y: 4·10⁻⁴ m² per metre travelled (2 cm after 1 m, the same 2 %) in both modes: the gyro
  does not see translation slip.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from omni_base.accel_bridge import AccelBridge, AccelBridgeConfig
from omni_base.angles import wrap_angle
from omni_base.gyro import GyroIntegrator, GyroReading, GyroSpec, ImuSample
from omni_base.kinematics import BaseGeometry, Pose2D, Velocity2D, integrate_body_twist
from omni_base.odometry import EncoderConfig, OdometryEstimate
from omni_base.slip import SlipDetector, SlipEpisode

WHEELS, GYRO = "wheels", "gyro"
HEADING_SOURCES = (WHEELS, GYRO)
DEFAULT_GYRO = GyroSpec()
DEFAULT_ACCEL_BRIDGE = AccelBridgeConfig()
_ORIGIN = Pose2D(0.0, 0.0, 0.0)
_TOLERANCE_S = 1e-9


@dataclass(frozen=True)
class GyroOdometryConfig:
    """How the gyro and the wheels are combined (module docstring for the model)."""

    heading_source: str = WHEELS
    gyro: GyroSpec = DEFAULT_GYRO
    scale_correction: float = 1.0  # the gyro's rate is multiplied by this (1/(1 + scale error))
    estimate_offset: bool = True
    hold_heading_when_still: bool = True
    still_wheel_speed_rad_s: float = 0.03  # below one count per 0.1 s window at 1200 counts/rev
    still_window_s: float = 0.25
    rate_window_s: float = 0.1
    slip_min_duration_s: float = 0.1
    slip_sigmas: float = 4.0
    slip_relative_tolerance: float = 0.05
    max_gyro_gap_s: float = 0.1  # samples further apart: the interval is the wheels'
    max_gyro_age_s: float = 0.05  # how far past its last sample the gyro is extrapolated
    wheel_turn_variance_rad2_per_rad: float = 0.0025
    wheel_travel_heading_variance_rad2_per_m: float = 1.6e-4
    travel_variance_m2_per_m: float = 4e-4
    accel_bridge: AccelBridgeConfig = DEFAULT_ACCEL_BRIDGE

    def __post_init__(self) -> None:
        if self.heading_source not in HEADING_SOURCES:
            raise ValueError(
                f"heading_source must be one of {HEADING_SOURCES}, got {self.heading_source!r}"
            )
        if not isinstance(self.gyro, GyroSpec):
            raise TypeError(f"gyro must be a GyroSpec, got {self.gyro!r}")
        if not isinstance(self.accel_bridge, AccelBridgeConfig):
            raise TypeError(f"accel_bridge must be an AccelBridgeConfig, got {self.accel_bridge!r}")
        positive = ("scale_correction", "still_window_s", "rate_window_s", "slip_sigmas")
        for name in (*positive, "max_gyro_gap_s"):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {value!r}")
        for name in (
            "still_wheel_speed_rad_s",
            "slip_min_duration_s",
            "slip_relative_tolerance",
            "max_gyro_age_s",
            "wheel_turn_variance_rad2_per_rad",
            "wheel_travel_heading_variance_rad2_per_m",
            "travel_variance_m2_per_m",
        ):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0, got {value!r}")


class AidedEstimate(NamedTuple):
    """One output of ``GyroOdometry.update``.

    odometry
        pose (heading from ``heading_source``), twist (ωz from the gyro when it gave the
        heading; vx, vy from the accelerometer bridge where it bridged), the wheels' angles and
        speeds: an ``OdometryEstimate`` like the wheels' own.
    heading_source
        where this update's heading came from: ``gyro``, or ``wheels`` (by choice, or because
        the gyro was absent, stale or saturated over the interval).
    pose_variance
        the model's x, y (m²) and yaw (rad²) variance since the start or reset.
    yaw_rate_variance
        the gyro's ωz variance when ωz came from it, else None.
    slip_twist_variance
        what an ongoing slip episode adds to vx, vy (m²/s²) and ωz (rad²/s²).
    slip, ended
        the episode going on (None if none); the episodes this update ended.
    bridged
        this update's x, y came from the accelerometer bridge (``omni_base.accel_bridge``).
    """

    odometry: OdometryEstimate
    heading_source: str
    pose_variance: tuple[float, float, float]
    yaw_rate_variance: float | None
    slip_twist_variance: tuple[float, float, float]
    gyro_offset_rad_s: float
    gyro_offset_std_rad_s: float
    still: bool
    slip: SlipEpisode | None
    ended: tuple[SlipEpisode, ...]
    bridged: bool = False


class GyroOdometry:
    """Wheel odometry with the heading from a yaw gyro (module docstring).

    ``add_imu`` for each IMU sample and ``update`` for each wheel estimate, both in time order
    on one clock (the IMU samples up to a wheel update's instant first). Timestamps that do not
    increase raise ValueError and change nothing. Without any IMU sample the pose is the
    wheels' own, bit for bit, in either mode.
    """

    def __init__(
        self,
        geometry: BaseGeometry,
        encoder: EncoderConfig | None = None,
        config: GyroOdometryConfig | None = None,
        pose: Pose2D = _ORIGIN,
    ) -> None:
        cfg = self._config = GyroOdometryConfig() if config is None else config
        encoder = EncoderConfig() if encoder is None else encoder
        self._geometry = geometry
        n = geometry.n_wheels
        # The columns WheelOdometry builds, so the wheels' increments are the same numbers.
        units = [[1.0 if i == j else 0.0 for i in range(n)] for j in range(n)]
        self._columns = tuple(tuple(geometry.body_twist_from_wheels(u)) for u in units)
        yaw_per_count = sum(abs(c[2]) for c in self._columns) * encoder.radians_per_count
        # A wheel angle difference is off by up to a count at either end: count²/6 per wheel.
        quantization = 0.5 * sum(c[0] ** 2 + c[1] ** 2 for c in self._columns)
        self.bridge = AccelBridge(
            cfg.accel_bridge, quantization * encoder.radians_per_count**2 / 6.0
        )
        self.gyro = GyroIntegrator(
            cfg.gyro,
            scale_correction=cfg.scale_correction,
            estimate_offset=cfg.estimate_offset,
            hold_when_still=cfg.hold_heading_when_still,
            gate_sigmas=cfg.slip_sigmas,
            max_gap_s=cfg.max_gyro_gap_s,
            max_age_s=cfg.max_gyro_age_s,
        )
        self.slip = SlipDetector(
            cfg.gyro,
            yaw_per_count,
            sigmas=cfg.slip_sigmas,
            relative_tolerance=cfg.slip_relative_tolerance,
            min_duration_s=cfg.slip_min_duration_s,
        )
        self._source = cfg.heading_source
        self._pose = _checked_pose(pose)
        self._last_t: float | None = None
        self._last_angles: tuple[float, ...] = ()
        self._still_since: float | None = None
        self._still = False
        self._heading_var = self._xy_var = self._slip_distance = self._turned = 0.0
        self._heading_var_still = 0.0  # the heading's variance when the wheels stopped
        self._anchor: tuple[float, float] | None = None  # (heading, held gyro angle)
        self._wheel_yaw = 0.0
        # (t, wheels' heading, free gyro angle or None) over the last rate_window_s.
        self._window: list[tuple[float, float, float | None]] = []
        self._estimate: AidedEstimate | None = None

    # --- state ---------------------------------------------------------------------------------
    @property
    def config(self) -> GyroOdometryConfig:
        return self._config

    @property
    def heading_source(self) -> str:
        return self._source

    @property
    def has_gyro(self) -> bool:
        """True once an IMU sample was accepted."""
        return self.gyro.has_samples

    @property
    def still(self) -> bool:
        """The wheels have stood still for ``still_window_s`` (as of the last update)."""
        return self._still

    @property
    def estimate(self) -> AidedEstimate | None:
        return self._estimate

    @property
    def pose_unwrapped(self) -> Pose2D:
        return self._pose

    def set_heading_source(self, source: str) -> None:
        """Switch between ``wheels`` and ``gyro`` (a live parameter); the pose is kept."""
        if source not in HEADING_SOURCES:
            raise ValueError(f"heading source must be one of {HEADING_SOURCES}, got {source!r}")
        self._source = source
        self._anchor = None

    def reset(self, pose: Pose2D = _ORIGIN) -> None:
        """Set the pose (its variance restarts at 0); the offset estimate is kept."""
        self._pose = _checked_pose(pose)
        self._anchor = None
        self._heading_var = self._xy_var = self._slip_distance = self._turned = 0.0
        self._heading_var_still = 0.0
        self.bridge.restart()  # its velocity was in the old odom frame
        if self._estimate is not None:
            odometry = self._estimate.odometry._replace(
                pose=Pose2D(self._pose.x, self._pose.y, wrap_angle(self._pose.theta))
            )
            self._estimate = self._estimate._replace(
                odometry=odometry, pose_variance=(0.0, 0.0, 0.0)
            )

    def restart_timeline(self, t_s: float) -> None:
        """The clock restarted behind the last update: pose and offset are kept, histories
        dropped (the next IMU sample is a new reference; wheels go on from ``t_s``)."""
        if not math.isfinite(t_s):
            raise ValueError(f"t_s must be finite, got {t_s!r}")
        if self._last_t is not None:
            self._last_t = float(t_s)
            self._window = [(float(t_s), self._wheel_yaw, None)]
        self.gyro.restart()
        self.bridge.restart()
        self.slip.end()
        self._anchor = None
        self._still_since = None
        self._still = False

    # --- inputs --------------------------------------------------------------------------------
    def add_imu(self, sample: ImuSample) -> GyroReading:
        """Take one IMU sample: the call a driver makes per board IMU sample (ValueError on a
        bad one, see ``GyroIntegrator.add``)."""
        reading = self.gyro.add(sample, self._still)
        self.bridge.add(reading, self._still)
        return reading

    def update(self, estimate: OdometryEstimate, commanded: bool = False) -> AidedEstimate:
        """Take one wheel-odometry estimate (``WheelOdometry.update``'s output).

        ``commanded``: the wheels are being commanded to move (a driver knows): the base does
        not count as still then, however slowly its wheels turn.
        """
        t = float(estimate.t_s)
        angles = tuple(float(a) for a in estimate.wheel_angles_rad)
        if not math.isfinite(t):
            raise ValueError(f"t_s must be finite, got {estimate.t_s!r}")
        if len(angles) != len(self._columns):
            raise ValueError(f"expected {len(self._columns)} wheel angles, got {len(angles)}")
        last_t = self._last_t
        if last_t is not None and t <= last_t:
            raise ValueError(
                f"odometry timestamps must strictly increase: t_s={t!r} is not after the "
                f"previous update at {last_t!r}; the update was ignored"
            )
        cfg = self._config
        source = WHEELS
        dtheta_w = dt = 0.0
        bridged = False
        if last_t is not None:
            dx = dy = 0.0
            for (cx, cy, cw), a, p in zip(self._columns, angles, self._last_angles):
                d = a - p
                dx += cx * d
                dy += cy * d
                dtheta_w += cw * d
            distance = math.hypot(dx, dy)
            dt = t - last_t
            dtheta = self._gyro_heading_step(last_t, t) if self._source == GYRO else None
            if dtheta is None:
                dtheta = dtheta_w
                self._anchor = None
                self._heading_var += (
                    cfg.wheel_turn_variance_rad2_per_rad * abs(dtheta_w)
                    + cfg.wheel_travel_heading_variance_rad2_per_m * distance
                )
            else:
                source = GYRO
            # A displacement is a twist held for 1 s: the exact arc, as WheelOdometry does.
            start = self._pose
            self._pose = integrate_body_twist(start, dx, dy, dtheta, 1.0)
            wdx, wdy = self._pose.x - start.x, self._pose.y - start.y
            if source == GYRO:
                step = self.bridge.step(last_t, t, start.theta, dtheta, wdx, wdy, self._still)
                if step.bridged:
                    bridged = True
                    self._pose = self._pose._replace(x=start.x + step.dx_m, y=start.y + step.dy_m)
                    self._slip_distance += step.std_m
            else:
                self.bridge.follow_wheels(t, wdx / dt, wdy / dt, self._still)
            self._xy_var += cfg.travel_variance_m2_per_m * distance
        self._last_t, self._last_angles = t, angles
        self._wheel_yaw += dtheta_w
        self._track_stillness(t, estimate.wheel_speeds_rad_s, source, commanded)
        now = self.gyro.at(t)
        window = self._window
        window.append((t, self._wheel_yaw, None if now is None else now.free))
        edge = t - cfg.rate_window_s - _TOLERANCE_S
        while len(window) > 2 and window[0][0] < edge:
            del window[0]
        t_k, yaw_k, free_k = window[0]
        span = t - t_k
        covered = (
            span > 0.0 and now is not None and free_k is not None and self.gyro.covered(t_k, t)
        )
        twist, rate_var = estimate.body_twist, None
        if bridged:  # the body's velocity from the bridge, turned into base_link
            vx, vy = self.bridge.velocity_m_s
            c, s = math.cos(self._pose.theta), math.sin(self._pose.theta)
            twist = Velocity2D(c * vx + s * vy, -s * vx + c * vy, twist.theta_dot)
        if source == GYRO and covered:
            old = self.gyro.at(t_k)
            if old is not None:
                wz = (now.held - old.held) / span
                twist = Velocity2D(twist.x_dot, twist.y_dot, wz)
                spec = cfg.gyro
                rate_var = (
                    spec.rate_variance(span)
                    + self.gyro.filter.offset_variance
                    + (spec.scale_std * wz) ** 2
                )
        ended: tuple[SlipEpisode, ...] = ()
        slip_twist = (0.0, 0.0, 0.0)
        if covered:
            wz_w = (self._wheel_yaw - yaw_k) / span
            wz_g = (now.free - free_k) / span
            ended = self.slip.step(
                t,
                span,
                wz_w,
                wz_g,
                self.gyro.filter.offset_variance,
                self._wheel_yaw,
                now.free,
            )
            if self.slip.active:
                difference = wz_w - wz_g
                lever = self._geometry.base_radius_m * difference
                slip_twist = (lever**2, lever**2, 0.0 if source == GYRO else difference**2)
                if not bridged:
                    self._slip_distance += abs(lever) * dt
        else:
            ended = self.slip.end()
        xy = self._xy_var + self._slip_distance**2
        pose = self._pose
        filt = self.gyro.filter
        out = AidedEstimate(
            OdometryEstimate(
                t,
                Pose2D(pose.x, pose.y, wrap_angle(pose.theta)),
                twist,
                angles,
                tuple(estimate.wheel_speeds_rad_s),
            ),
            source,
            (xy, xy, self._heading_var),
            rate_var,
            slip_twist,
            filt.offset_rad_s,
            filt.offset_std_rad_s,
            self._still,
            self.slip.current(now.free, self._wheel_yaw) if covered else None,
            ended,
            bridged,
        )
        self._estimate = out
        return out

    def _track_stillness(
        self, t: float, speeds: tuple[float, ...], source: str, commanded: bool
    ) -> None:
        cfg = self._config
        if not commanded and all(abs(s) < cfg.still_wheel_speed_rad_s for s in speeds):
            if self._still_since is None:
                self._still_since = t
                self._heading_var_still = self._heading_var
        else:
            self._still_since = None
        was_still = self._still
        since = self._still_since
        self._still = since is not None and t - since >= cfg.still_window_s - _TOLERANCE_S
        if self._still and not was_still and source == GYRO and cfg.hold_heading_when_still:
            self._hold_back(since, t)

    def _hold_back(self, since: float, t: float) -> None:
        """Stillness is known only ``still_window_s`` after the wheels stopped: take back
        what the gyro turned meanwhile if that was within its noise and offset uncertainty
        (the offset integrated before it is known: 0.13° in 0.25 s at 0.5 °/s)."""
        since = max(since, self.gyro.first_sample_s)  # the gyro may have started later
        start, end = self.gyro.at(since), self.gyro.at(t)
        if start is None or end is None or not self.gyro.covered(since, t):
            return
        span = t - since
        turned = end.held - start.held
        if abs(turned) > self.gyro.filter.gate_rad_s(span, self._config.slip_sigmas) * span:
            return  # it really turned: a skid, not the offset
        self._pose = self._pose._replace(theta=self._pose.theta - turned)
        self._anchor = (self._pose.theta, end.held)
        self._heading_var = min(self._heading_var, self._heading_var_still)

    def _gyro_heading_step(self, t_a: float, t_b: float) -> float | None:
        """The heading increment the gyro gives over (t_a, t_b], None where it cannot."""
        start, end = self.gyro.at(t_a), self.gyro.at(t_b)
        if start is None or end is None or not self.gyro.covered(t_a, t_b):
            return None
        if self._anchor is None:
            self._anchor = (self._pose.theta, start.held)
        heading_a, g_a = self._anchor
        dtheta = heading_a + (end.held - g_a) - self._pose.theta
        scale_std = self._config.gyro.scale_std
        turned = self._turned + abs(dtheta)
        self._heading_var += max(end.variance - start.variance, 0.0) + scale_std**2 * (
            turned * turned - self._turned * self._turned
        )
        self._turned = turned
        return dtheta


def _checked_pose(pose: Pose2D) -> Pose2D:
    x, y, theta = (float(v) for v in pose)
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(theta)):
        raise ValueError(f"pose must be finite, got {pose!r}")
    return Pose2D(x, y, theta)
