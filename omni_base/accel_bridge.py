"""The accelerometer carries the translation across a slip the wheels misreport.

The gyro removes a slipping wheel's error from the heading, not from x, y: three wheel speeds
and a known yaw rate are still one residual short of telling which wheel slid. The
accelerometer measures the translation's change directly, well enough for the second or so a
slip lasts. Per IMU sample (interval h, ending at t)::

    a = R(ψ)·f_xy − (−α·r_y − ω²·r_x,  α·r_x − ω²·r_y) − b      base_link: the mounting yaw ψ
                                                                 turned out, the lever arm r's
                                                                 terms removed, the offset b
    v ← v + R(θ(t))·a·h,   d̂ ← d̂ + v·h                          odom frame

and per wheel update (interval Δt) the wheels' displacement d_w (eq. 12 on the wheel
increments, turned by the heading) is compared with the predicted d̂::

    |d_w − d̂|² < g²·(P·Δt² + σ_w²)   agree: the pose takes d_w; v is corrected by a scalar
                                     Kalman gain (P the velocity variance, growing by q per
                                     second of prediction; σ_w² the counts' quantization and
                                     a relative share of d_w)
    otherwise                        bridged: the pose takes d̂, until the wheels agree again
                                     for ``rejoin_s``.

The gate alone decides: a slip the gyro reports as a turn (a spin in place at a corner) often
leaves the translation right, and a translation made up by all wheels at once leaves no yaw
residual for the gyro to see.

b, the accelerometer's zero-g offset in base_link with the floor's tilt in it (gravity's
share), is the mean of the samples taken while the base stands (a first-order lag of
``offset_time_constant_s`` after the first ones), and v is 0 then. Until
``min_still_samples`` were taken the bridge stays off: a zero-g offset of 20 mg unmeasured is
0.2 m/s after a second. A bridge lasts at most ``max_bridge_s``; then the wheels are taken
again (v reset to theirs) and the disagreement going on opens no new bridge until the wheels and
the prediction agree again. ``max_bridge_s`` = 0 turns the bridge off.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from omni_base.gyro import ACCEL_NOISE_DENSITY_M_S2_RT_HZ, GyroReading, ImuMounting

_CENTRED = ImuMounting()


@dataclass(frozen=True)
class AccelBridgeConfig:
    """When the accelerometer's prediction replaces the wheels' translation (module docstring)."""

    max_bridge_s: float = 2.0  # 0: off, the translation is always the wheels'
    gate_sigmas: float = 4.0
    # How fast the predicted velocity's variance grows: the offset's change since it was
    # measured, vibration, a floor not quite level; (1 cm/s)² per second.
    velocity_walk_m2_s3: float = 1e-4
    accel_noise_density_m_s2_rt_hz: float = ACCEL_NOISE_DENSITY_M_S2_RT_HZ
    wheel_relative_std: float = 0.02  # the wheels' displacement, besides the counts
    rejoin_s: float = 0.1  # a bridge ends once the wheels agree again for this long
    min_still_samples: int = 25
    offset_time_constant_s: float = 10.0
    max_gap_s: float = 0.1  # IMU samples further apart: the interval has no prediction
    max_extrapolation_s: float = 0.05  # the newest acceleration held over a part not covered
    mounting: ImuMounting = _CENTRED

    def __post_init__(self) -> None:
        for name in (
            "max_bridge_s",
            "velocity_walk_m2_s3",
            "accel_noise_density_m_s2_rt_hz",
            "wheel_relative_std",
            "rejoin_s",
        ):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
        for name in ("gate_sigmas", "offset_time_constant_s", "max_gap_s", "max_extrapolation_s"):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {value!r}")
        count = self.min_still_samples
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            raise ValueError(f"min_still_samples must be an integer >= 1, got {count!r}")
        if not isinstance(self.mounting, ImuMounting):
            raise TypeError(f"mounting must be an ImuMounting, got {self.mounting!r}")


class BridgeStep(NamedTuple):
    """One wheel interval's translation (odom frame, m) and whether the bridge made it.

    std_m: the bridged displacement's standard deviation (0 when the wheels gave it)."""

    dx_m: float
    dy_m: float
    bridged: bool
    std_m: float


class _Accel(NamedTuple):
    t_s: float
    h_s: float
    ax: float  # base_link, lever arm removed, offset not yet
    ay: float


class AccelBridge:
    """The velocity predicted from the accelerometer, and the gate on the wheels' translation.

    ``add`` for each IMU reading, ``step`` for each wheel interval, on one clock, samples up to
    the interval's end first (``GyroOdometry`` calls both).
    """

    def __init__(self, config: AccelBridgeConfig, wheel_quantization_m2: float) -> None:
        self.config = config
        self._quantization_m2 = float(wheel_quantization_m2)
        self._samples: list[_Accel] = []
        self._newest: _Accel | None = None  # the newest sample already spent
        self._last: tuple[float, float] | None = None  # (t, corrected yaw rate)
        self._offset = (0.0, 0.0)
        self.still_samples = 0
        self._vx = self._vy = 0.0
        self._variance = math.inf  # v unknown until the wheels first give it
        self._since: float | None = None  # start of the bridge going on
        self._agreeing_s = 0.0  # how long the wheels have agreed within the bridge
        self._hold_off = False
        self.bridged_s = 0.0
        self.timeouts = 0

    @property
    def ready(self) -> bool:
        """The offset has been measured standing, and the bridge is not off."""
        cfg = self.config
        return cfg.max_bridge_s > 0.0 and self.still_samples >= cfg.min_still_samples

    @property
    def offset_m_s2(self) -> tuple[float, float]:
        """The accelerometer's offset estimate in base_link (m/s²)."""
        return self._offset

    @property
    def velocity_m_s(self) -> tuple[float, float]:
        """The bridge's velocity estimate (odom frame)."""
        return (self._vx, self._vy)

    def restart(self) -> None:
        """The clock restarted: the next sample is a new reference, v is taken from the wheels."""
        self._samples.clear()
        self._newest = None
        self._last = None
        self._variance = math.inf
        self._since = None
        self._agreeing_s = 0.0
        self._hold_off = False

    def add(self, reading: GyroReading, base_still: bool) -> None:
        """Take one corrected IMU reading (its acceleration, if it has one)."""
        t, rate = reading.t_s, reading.yaw_rate_rad_s
        last, self._last = self._last, (t, rate)
        accel = reading.linear_acceleration_m_s2
        if accel is None or last is None or not self.config.max_gap_s >= t - last[0] > 0.0:
            return
        h = t - last[0]
        mounting = self.config.mounting
        fx, fy = mounting.to_base(accel[0], accel[1])
        lx, ly = mounting.lever_arm_m_s2(rate, (rate - last[1]) / h)
        ax, ay = fx - lx, fy - ly
        if base_still:
            self.still_samples += 1
            gain = max(1.0 / self.still_samples, h / self.config.offset_time_constant_s)
            ox, oy = self._offset
            self._offset = (ox + gain * (ax - ox), oy + gain * (ay - oy))
        self._samples.append(_Accel(t, h, ax, ay))

    def step(
        self,
        t0_s: float,
        t1_s: float,
        heading0_rad: float,
        dtheta_rad: float,
        wheels_dx_m: float,
        wheels_dy_m: float,
        still: bool,
    ) -> BridgeStep:
        """The translation over (t0, t1]: the wheels' (``wheels_d*``, odom frame) or the
        prediction's (module docstring). ``still``: the base stood until t0 (v is 0)."""
        cfg = self.config
        dt = t1_s - t0_s
        wheels = BridgeStep(wheels_dx_m, wheels_dy_m, False, 0.0)
        if still:  # it stood until t0: the prediction starts from rest
            self._vx = self._vy = self._variance = 0.0
        predicted = self._predict(t0_s, t1_s, heading0_rad, dtheta_rad)
        r_w = self._quantization_m2 + (cfg.wheel_relative_std**2) * (
            wheels_dx_m * wheels_dx_m + wheels_dy_m * wheels_dy_m
        )
        wheels_v = (wheels_dx_m / dt, wheels_dy_m / dt, r_w / (dt * dt))  # as a velocity
        if predicted is None or not self.ready or not math.isfinite(self._variance):
            self._take_wheels(*wheels_v, still)
            return wheels
        dx, dy, vx, vy = predicted
        variance = (
            self._variance + (cfg.velocity_walk_m2_s3 + cfg.accel_noise_density_m_s2_rt_hz**2) * dt
        )
        ex, ey = wheels_dx_m - dx, wheels_dy_m - dy
        s = variance * dt * dt + r_w
        agree = ex * ex + ey * ey < cfg.gate_sigmas**2 * s
        if self._hold_off and not agree:
            self._take_wheels(*wheels_v, False)
            return wheels
        rejoin = self._since is None or self._agreeing_s + dt >= cfg.rejoin_s - 1e-9
        if agree and rejoin:
            self._hold_off = False
            self._agreeing_s = 0.0
            gain = variance * dt / s
            self._vx, self._vy = vx + gain * ex, vy + gain * ey
            self._variance = variance * (1.0 - gain * dt)
            self._since = None
            return wheels
        if self._since is None:
            self._since = t0_s
        self._agreeing_s = self._agreeing_s + dt if agree else 0.0
        if t1_s - self._since > cfg.max_bridge_s:
            self.timeouts += 1
            self._hold_off = True
            self._since = None
            self._take_wheels(*wheels_v, False)
            return wheels
        self._vx, self._vy, self._variance = vx, vy, variance
        self.bridged_s += dt
        return BridgeStep(dx, dy, True, math.sqrt(variance) * dt)

    def follow_wheels(self, t1_s: float, vx: float, vy: float, still: bool) -> None:
        """An interval whose heading was the wheels': the samples up to ``t1_s`` are spent and
        the next gyro interval starts from the wheels' velocity."""
        self._drop_until(t1_s)
        self._take_wheels(vx, vy, math.inf, still)

    def _drop_until(self, t_s: float) -> None:
        samples = self._samples
        while samples and samples[0].t_s <= t_s:
            self._newest = samples.pop(0)

    def _take_wheels(self, vx: float, vy: float, variance: float, still: bool) -> None:
        self._vx, self._vy = (0.0, 0.0) if still else (vx, vy)
        self._variance = 0.0 if still else variance
        self._since = None
        self._agreeing_s = 0.0

    def _predict(
        self, t0: float, t1: float, heading0: float, dtheta: float
    ) -> tuple[float, float, float, float] | None:
        """(d̂x, d̂y, vx, vy) over (t0, t1] from the samples that cover it; a part no sample
        covers yet (IMU reports may arrive after the wheels') takes the newest acceleration
        for up to ``max_extrapolation_s``, later ones hold v. None if less than half of the
        interval was covered so. Samples ending by t0 are dropped, later ones kept."""
        self._drop_until(t0)
        cfg = self.config
        ox, oy = self._offset
        rate = dtheta / (t1 - t0)
        state = [self._vx, self._vy, 0.0, 0.0]  # vx, vy, dx, dy
        t, covered = t0, 0.0
        newest = self._newest

        def advance(until: float, accel: _Accel | None) -> None:
            nonlocal t, covered
            h = until - t
            if accel is not None and until - accel.t_s <= cfg.max_extrapolation_s:
                theta = heading0 + rate * (0.5 * (t + until) - t0)
                c, s = math.cos(theta), math.sin(theta)
                ax, ay = accel.ax - ox, accel.ay - oy
                wx, wy = c * ax - s * ay, s * ax + c * ay
                covered += h
            else:
                wx = wy = 0.0  # nothing to go by: v held
            state[2] += state[0] * h + 0.5 * wx * h * h
            state[3] += state[1] * h + 0.5 * wy * h * h
            state[0] += wx * h
            state[1] += wy * h
            t = until

        for sample in self._samples:
            begin = sample.t_s - sample.h_s
            if begin > t:
                advance(min(begin, t1), newest)  # a gap before this sample
            if t < t1:
                advance(min(sample.t_s, t1), sample)
            newest = sample
            if sample.t_s >= t1:
                break
        if t < t1:
            advance(t1, newest)
        if covered < 0.5 * (t1 - t0):
            return None
        vx, vy, dx, dy = state
        return dx, dy, vx, vy
