"""The yaw gyro as the host sees it: one sample, the part's noise model, the zero-rate offset.

A MEMS gyro's z rate is the base's yaw rate plus a zero-rate offset b (a few tenths of a °/s to
a few °/s at power-up, wandering slowly) plus white noise. Wheel odometry cannot see slip; the
gyro cannot see translation. ``omni_base.gyro_odometry`` combines the two; this module holds the
gyro side only.

Noise model (the datasheet's convention: the rms noise over a bandwidth B is N·√B, N the rate
noise density in rad/s/√Hz, i.e. N² is the one-sided power spectral density):

* a rate averaged over T seconds has variance N²/(2T) (its noise bandwidth is 1/(2T)), plus the
  quantization of one LSB, LSB²/12;
* integrated, the white noise is an angle random walk: the angle's variance grows by N²/2 per
  second;
* the offset is a random walk of K rad/s/√s (variance K² per second), the "bias instability"
  a datasheet or an Allan plot gives as its flat floor (K·√τ ≈ that floor after τ ≈ 100 s).

The offset estimate is a scalar Kalman filter fed only while the wheels stand still (then the
true rate is 0 and each sample measures b). Right after power-up its prior variance is large,
so its gain is 1/k for the k-th sample: a running mean of the still samples. Later the random
walk K keeps the gain from falling below its steady state, which makes it a first-order low-pass
of time constant τ = (N/√2)/K (≈ 12 s for the defaults): old still periods are forgotten as fast
as the offset can move.
"""

from __future__ import annotations

import bisect
import math
import numbers
from dataclasses import dataclass
from typing import NamedTuple

from omni_base.angles import wrap_angle as _wrap

IMU_FRAME_ID = "imu_link"
GRAVITY_M_S2 = 9.80665  # standard gravity: a level accelerometer at rest reads +g on z (REP-145)
# A consumer MEMS accelerometer's noise density, 400 µg/√Hz: published as its variance.
ACCEL_NOISE_DENSITY_M_S2_RT_HZ = 400e-6 * GRAVITY_M_S2


def _positive(name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return value


def _non_negative(name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and value >= 0.0):
        raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
    return value


@dataclass(frozen=True)
class ImuMounting:
    """Where the IMU sits on the base: its origin in base_link (m) and its yaw about z (rad).

    The board lies flat (its z axis is the base's): the gyro's z rate is the base's yaw rate for
    any mounting yaw. Default: on the centre of the plate, 3 cm above base_link, axes aligned.
    """

    xyz_m: tuple[float, float, float] = (0.0, 0.0, 0.03)
    yaw_rad: float = 0.0

    def __post_init__(self) -> None:
        xyz = tuple(float(v) for v in self.xyz_m)
        if len(xyz) != 3 or not all(math.isfinite(v) for v in xyz):
            raise ValueError(f"IMU position needs 3 finite values (m), got {self.xyz_m!r}")
        if not math.isfinite(self.yaw_rad):
            raise ValueError(f"IMU mounting yaw must be finite, got {self.yaw_rad!r}")
        object.__setattr__(self, "xyz_m", xyz)
        object.__setattr__(self, "yaw_rad", float(self.yaw_rad))

    def lever_arm_m_s2(self, rate_rad_s: float, alpha_rad_s2: float) -> tuple[float, float]:
        """α×r + ω×(ω×r) in base_link, planar: what the IMU's offset r from base_link adds to
        the base's acceleration at the part, turning at ω with angular acceleration α."""
        rx, ry, _ = self.xyz_m
        w2 = rate_rad_s * rate_rad_s
        return (-alpha_rad_s2 * ry - w2 * rx, alpha_rad_s2 * rx - w2 * ry)

    def to_imu(self, x: float, y: float) -> tuple[float, float]:
        """A planar vector in base_link, in the IMU's frame (yawed by ``yaw_rad``)."""
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return (c * x + s * y, -s * x + c * y)

    def to_base(self, x: float, y: float) -> tuple[float, float]:
        """A planar vector in the IMU's frame, in base_link (``to_imu`` undone)."""
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return (c * x - s * y, s * x + c * y)


class ImuSample(NamedTuple):
    """One IMU sample as the driver hands it to ``GyroOdometry.add_imu``.

    t_s: host time of the sample, on the clock of the encoder samples (``EncoderSample.t_s``);
        it places the sample among the wheel updates.
    yaw_rate_rad_s: z rate (rad/s), the mean over the interval since the previous sample where
        the board averages, else its latest reading; None where only ``yaw_rad`` is sent.
    yaw_rad: the board's integrated z angle (rad, any origin, may wrap at ±π); None where the
        board sends none. Where both are given, increments come from ``yaw_rad``.
    board_time_us: the sample's instant on the board's clock (integer µs as the board counts
        them, unwrapped, any origin; it restarts with ``epoch``), as ``EncoderSample``'s: time
        differences are taken from it when given (exact, free of the host's receive jitter).
    linear_acceleration_m_s2: specific force (x, y, z) in the IMU frame (gravity included), or
        None; it is published, not used for the pose.
    epoch: changes when the board restarted (its integrated yaw and clock start anew): the next
        sample is a new reference, not a difference.
    """

    t_s: float
    yaw_rate_rad_s: float | None = None
    yaw_rad: float | None = None
    board_time_us: int | None = None
    linear_acceleration_m_s2: tuple[float, float, float] | None = None
    epoch: int = 0


@dataclass(frozen=True)
class GyroSpec:
    """The part's figures (datasheet) that the estimator assumes.

    Defaults are a typical consumer MEMS gyro on its ±500 °/s range with a 16-bit output: rate
    noise density 0.005 °/s/√Hz (datasheets of this class give 0.004–0.01), offset random walk
    3·10⁻⁴ °/s/√s (so the offset wanders by about a bias instability of ~10 °/h = 0.003 °/s
    within 100 s), a power-up offset prior of 2 °/s (1σ; trimmed parts are within a few °/s),
    sensitivity known to 1 % (the part's tolerance is a few %; calibrate with ``scale_correction``
    of the odometry config).
    """

    noise_density_rad_s_rt_hz: float = math.radians(0.005)
    bias_random_walk_rad_s_rt_s: float = math.radians(3e-4)
    initial_offset_std_rad_s: float = math.radians(2.0)
    range_rad_s: float = math.radians(500.0)
    output_bits: int = 16
    scale_std: float = 0.01

    def __post_init__(self) -> None:
        _positive("noise_density_rad_s_rt_hz", self.noise_density_rad_s_rt_hz)
        _non_negative("bias_random_walk_rad_s_rt_s", self.bias_random_walk_rad_s_rt_s)
        _positive("initial_offset_std_rad_s", self.initial_offset_std_rad_s)
        _positive("range_rad_s", self.range_rad_s)
        _non_negative("scale_std", self.scale_std)
        if isinstance(self.output_bits, bool) or not 8 <= int(self.output_bits) <= 32:
            raise ValueError(f"output_bits must be 8..32, got {self.output_bits!r}")

    @property
    def resolution_rad_s(self) -> float:
        """One LSB of the rate output: the range over half the signed code span."""
        return self.range_rad_s / float(1 << (int(self.output_bits) - 1))

    @property
    def angle_random_walk_rad2_per_s(self) -> float:
        """Growth of the integrated angle's variance from the white rate noise: N²/2."""
        return 0.5 * self.noise_density_rad_s_rt_hz**2

    def rate_variance(self, averaging_s: float) -> float:
        """Variance of a rate averaged over ``averaging_s``: N²/(2T) + LSB²/12."""
        return self.noise_density_rad_s_rt_hz**2 / (2.0 * averaging_s) + (
            self.resolution_rad_s**2 / 12.0
        )

    def is_saturated(self, rate_rad_s: float) -> bool:
        """A reading at (or within 1 % of) full scale: the true rate may be anything beyond."""
        return abs(rate_rad_s) >= 0.99 * self.range_rad_s

    @property
    def offset_time_constant_s(self) -> float:
        """Steady-state time constant of the offset estimate, (N/√2)/K; inf without a walk."""
        if self.bias_random_walk_rad_s_rt_s == 0.0:
            return math.inf
        return math.sqrt(self.angle_random_walk_rad2_per_s) / self.bias_random_walk_rad_s_rt_s


class OffsetFilter:
    """The zero-rate offset b and the error covariance of (integrated angle, offset).

    State error e = (e_angle, e_b) of the offset-corrected integrated angle and of b. While the
    corrected rate is integrated, e_angle' = −e_b + white noise, so over dt

        P ← F·P·Fᵀ + Q,   F = [[1, −dt], [0, 1]],   Q = diag(N²/2·dt, K²·dt)

    (the dt³ cross terms of the walk are dropped); while the angle is held (the base stands) only
    the offset's walk adds. A still sample z = rate measures b with variance R = N²/(2dt) +
    LSB²/12; the gain only touches b (the angle is not corrected backwards), so the update is
    the Joseph form with gain (0, k): P_aa stays, P_ab ← (1−k)·P_ab, P_bb ← (1−k)·P_bb.
    """

    def __init__(self, spec: GyroSpec, offset_rad_s: float = 0.0) -> None:
        self.spec = spec
        self.offset_rad_s = float(offset_rad_s)
        self.angle_variance = 0.0
        self.cross_covariance = 0.0
        self.offset_variance = spec.initial_offset_std_rad_s**2
        self.still_samples = 0

    @property
    def offset_std_rad_s(self) -> float:
        return math.sqrt(self.offset_variance)

    def predict(self, dt_s: float, integrating: bool) -> None:
        """Advance by ``dt_s``; ``integrating``: the corrected rate went into the angle."""
        q_b = self.spec.bias_random_walk_rad_s_rt_s**2 * dt_s
        if integrating:
            p_aa, p_ab, p_bb = self.angle_variance, self.cross_covariance, self.offset_variance
            self.angle_variance = (
                p_aa - 2.0 * dt_s * p_ab + dt_s * dt_s * p_bb
            ) + self.spec.angle_random_walk_rad2_per_s * dt_s
            self.cross_covariance = p_ab - dt_s * p_bb
        self.offset_variance += q_b

    def measure_still(self, rate_rad_s: float, dt_s: float) -> None:
        """One sample taken while the base stands still: it measures the offset."""
        r = self.spec.rate_variance(dt_s)
        k = self.offset_variance / (self.offset_variance + r)
        self.offset_rad_s += k * (rate_rad_s - self.offset_rad_s)
        self.offset_variance *= 1.0 - k
        self.cross_covariance *= 1.0 - k
        self.still_samples += 1

    def gate_rad_s(self, dt_s: float, sigmas: float) -> float:
        """How far a still sample may lie from the offset and still be noise (``sigmas`` σ)."""
        return sigmas * math.sqrt(self.spec.rate_variance(dt_s) + self.offset_variance)

    def reset_angle(self) -> None:
        """The integrated angle got a new reference: its error restarts at 0."""
        self.angle_variance = 0.0
        self.cross_covariance = 0.0


class GyroReading(NamedTuple):
    """One IMU sample after the host's correction (what the ``imu`` topic carries).

    yaw_rate_rad_s: the rate minus the offset estimate, times the scale correction.
    yaw_rad: the corrected rate integrated since the first sample (held while the base stands
    still), wrapped into (−π, π]: a fixed frame of the IMU's own. After a gap or a board
    restart it goes on from its last value (the turn during the gap is missing from it).
    """

    t_s: float
    yaw_rate_rad_s: float
    yaw_rate_variance: float
    yaw_rad: float
    yaw_variance: float
    linear_acceleration_m_s2: tuple[float, float, float] | None
    saturated: bool
    held: bool


class GyroAngle(NamedTuple):
    """The integrated gyro at one instant: ``held`` stops while the base stands still,
    ``free`` never does (for comparing rates), ``variance`` is var(held)."""

    held: float
    free: float
    variance: float


_KEEP_S = 2.0  # history kept for interpolation (s)
_TOLERANCE_S = 1e-9


class GyroIntegrator:
    """The offset-corrected integrated gyro angle over host time, from ``ImuSample`` s.

    Per sample: the mean rate over the interval since the previous one (from the board's
    integrated yaw where given, else the rate), the offset filter predicted, updated when
    ``base_still`` (the wheels' verdict) and the gyro agrees within ``gate_sigmas`` of its noise
    and offset uncertainty, and the corrected rate integrated, or held at its value while still
    (``hold_when_still``). The angle at any instant is linear between samples and extrapolated
    at most ``max_age_s`` past the last one. Intervals longer than ``max_gap_s``, across a
    board restart (``epoch``) or with a saturated reading are marked not covered: the odometry
    takes the wheels' heading there.
    """

    def __init__(
        self,
        spec: GyroSpec,
        *,
        scale_correction: float = 1.0,
        estimate_offset: bool = True,
        hold_when_still: bool = True,
        gate_sigmas: float = 4.0,
        max_gap_s: float = 0.1,
        max_age_s: float = 0.05,
    ) -> None:
        self.spec = spec
        self.filter = OffsetFilter(spec)
        self._scale = _positive("scale_correction", scale_correction)
        self._estimate_offset = bool(estimate_offset)
        self._hold = bool(hold_when_still)
        self._sigmas = _positive("gate_sigmas", gate_sigmas)
        self._max_gap_s = _positive("max_gap_s", max_gap_s)
        self._max_age_s = _non_negative("max_age_s", max_age_s)
        self._times: list[float] = []
        self._angles: list[GyroAngle] = []
        self._invalid: list[tuple[float, float]] = []
        self._last: ImuSample | None = None
        self._held = self._free = 0.0
        self._rate_held = self._rate_free = 0.0
        self._turned = 0.0
        self.samples = 0

    @property
    def has_samples(self) -> bool:
        return self.samples > 0

    @property
    def first_sample_s(self) -> float:
        """Host time of the oldest sample kept (inf before any)."""
        return self._times[0] if self._times else math.inf

    def restart(self) -> None:
        """Forget the history (a clock restart): the next sample is a new reference."""
        self._times, self._angles, self._invalid = [], [], []
        self._last = None

    def add(self, sample: ImuSample, base_still: bool) -> GyroReading:
        """Take one sample. ValueError on a sample without a rate or an angle, a non-finite
        value, or a time not after the last one (nothing changes then)."""
        spec, flt = self.spec, self.filter
        t, rate, accel = _checked_sample(sample)
        last = self._last
        if last is not None and t <= last.t_s:
            raise ValueError(
                f"IMU timestamps must strictly increase: {t!r} is not after {last.t_s!r}; "
                "the sample was ignored"
            )
        interval = self._interval_rate(sample, last, t)
        self._last = sample._replace(t_s=t)
        self.samples += 1
        if interval is None:
            # A first sample, a board restart or a gap: a new reference, no increment.
            if last is not None:
                self._invalid.append((last.t_s, t))
                flt.predict(t - last.t_s, integrating=False)
            corrected = 0.0 if rate is None else (rate - flt.offset_rad_s) * self._scale
            self._rate_held = self._rate_free = corrected
            self._append(t)
            saturated = rate is not None and spec.is_saturated(rate)
            return self._reading(t, corrected, self._max_gap_s, accel, saturated, False)
        mean_rate, dt = interval
        saturated = spec.is_saturated(mean_rate) or (rate is not None and spec.is_saturated(rate))
        offset = flt.offset_rad_s
        corrected = (mean_rate - offset) * self._scale
        quiet = abs(mean_rate - offset) <= flt.gate_rad_s(dt, self._sigmas)
        still = base_still and quiet and not saturated
        held = still and self._hold
        if saturated:
            self._invalid.append((last.t_s, t))
        flt.predict(dt, integrating=not held)
        if still and self._estimate_offset:
            flt.measure_still(mean_rate, dt)
        increment = 0.0 if held else corrected * dt
        self._held += increment
        self._free += corrected * dt
        self._turned += abs(increment)
        self._rate_held = 0.0 if held else corrected
        self._rate_free = corrected
        self._append(t)
        return self._reading(t, corrected, dt, accel, saturated, held)

    def at(self, t_s: float) -> GyroAngle | None:
        """The angles at host time ``t_s``; None before the first sample or too far past the
        last."""
        times = self._times
        if not times or t_s < times[0] - _TOLERANCE_S:
            return None
        if t_s >= times[-1]:
            age = t_s - times[-1]
            if age > self._max_age_s + _TOLERANCE_S:
                return None
            a = self._angles[-1]
            return GyroAngle(
                a.held + self._rate_held * age, a.free + self._rate_free * age, a.variance
            )
        k = bisect.bisect_right(times, t_s)
        if k == 0:
            return self._angles[0]
        f = (t_s - times[k - 1]) / (times[k] - times[k - 1])
        a, b = self._angles[k - 1], self._angles[k]
        return GyroAngle(
            a.held + f * (b.held - a.held),
            a.free + f * (b.free - a.free),
            a.variance + f * (b.variance - a.variance),
        )

    def covered(self, t_a: float, t_b: float) -> bool:
        """No gap, restart or saturated reading of the gyro overlaps (t_a, t_b]."""
        return not any(start < t_b and end > t_a for start, end in self._invalid)

    def _interval_rate(
        self, sample: ImuSample, last: ImuSample | None, t: float
    ) -> tuple[float, float] | None:
        """(mean rate, dt) over the interval since ``last``, or None for a new reference."""
        if last is None or sample.epoch != last.epoch:
            return None
        dt = t - last.t_s
        if dt > self._max_gap_s:
            return None
        if sample.board_time_us is not None and last.board_time_us is not None:
            board_dt_us = sample.board_time_us - last.board_time_us
            if board_dt_us > 0:
                dt = board_dt_us * 1e-6
        if sample.yaw_rad is not None and last.yaw_rad is not None:
            return _wrap(sample.yaw_rad - last.yaw_rad) / dt, dt
        if sample.yaw_rate_rad_s is not None:
            return float(sample.yaw_rate_rad_s), dt
        return None

    def _reading(
        self,
        t: float,
        corrected: float,
        dt: float,
        accel: tuple[float, float, float] | None,
        saturated: bool,
        held: bool,
    ) -> GyroReading:
        spec, flt = self.spec, self.filter
        rate_var = spec.rate_variance(dt) + flt.offset_variance + (spec.scale_std * corrected) ** 2
        yaw_var = flt.angle_variance + (spec.scale_std * self._turned) ** 2
        return GyroReading(
            t, corrected, rate_var, _wrap(self._held), yaw_var, accel, saturated, held
        )

    def _append(self, t: float) -> None:
        self._times.append(t)
        self._angles.append(GyroAngle(self._held, self._free, self.filter.angle_variance))
        if len(self._times) > 64 and self._times[0] < t - 2.0 * _KEEP_S:
            k = bisect.bisect_left(self._times, t - _KEEP_S)
            del self._times[:k]
            del self._angles[:k]
        if self._invalid and self._invalid[0][1] < t - _KEEP_S:
            self._invalid = [iv for iv in self._invalid if iv[1] >= t - _KEEP_S]


def _checked_sample(
    sample: ImuSample,
) -> tuple[float, float | None, tuple[float, float, float] | None]:
    t = float(sample.t_s)
    if not math.isfinite(t):
        raise ValueError(f"IMU sample time must be finite, got {sample.t_s!r}")
    rate, yaw = sample.yaw_rate_rad_s, sample.yaw_rad
    if rate is None and yaw is None:
        raise ValueError("IMU sample has neither a yaw rate nor a yaw angle")
    for name, value in (("yaw rate", rate), ("yaw", yaw)):
        if value is not None and not math.isfinite(value):
            raise ValueError(f"IMU sample {name} must be finite, got {value!r}")
    board = sample.board_time_us
    if board is not None and (isinstance(board, bool) or not isinstance(board, numbers.Integral)):
        raise ValueError(f"IMU sample board_time_us must be an integer (µs), got {board!r}")
    accel = sample.linear_acceleration_m_s2
    if accel is not None:
        accel = tuple(float(a) for a in accel)
        if len(accel) != 3 or not all(math.isfinite(a) for a in accel):
            raise ValueError(f"IMU acceleration needs 3 finite values, got {accel!r}")
    return t, None if rate is None else float(rate), accel
