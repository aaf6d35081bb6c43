"""Wheel odometry: encoder counts → wheel angles → dead-reckoned pose and windowed velocity (§6).

The experimental base has 300 pulses-per-revolution encoders on its motors (paper §6); whether the
counter decodes quadrature and the motor-to-wheel gear ratio are hardware parameters (errata 9), so
they live in ``EncoderConfig``.

Sign convention, shared with ``omni_base.sim.simulation``: a *wheel angle* here is the wheel shaft
angle seen with the motor's mounting sign, i.e. the motor angle divided by the gear ratio. Its time
derivative is exactly the signed wheel speed ω_i that ``BaseGeometry`` uses (the wheel signs
are already inside ``body_twist_from_wheels``), so a plant's encoder counts fed to
``WheelOdometry`` give back the plant's motion.

Counting convention: a counter reads ``floor(wheel_angle · counts_per_wheel_rev / 2π)`` counts from
its origin (edges at fixed shaft positions), reported modulo ``2**counter_bits``.
"""

from __future__ import annotations

import math
import numbers
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

from omni_base.angles import wrap_angle
from omni_base.kinematics import BaseGeometry, Pose2D, Velocity2D, integrate_body_twist

SUPPORTED_DECODING_FACTORS: tuple[int, ...] = (1, 2, 4)
SUPPORTED_COUNTER_BITS: tuple[int, ...] = (16, 24, 32, 64)

# Timestamps such as ROS wall time (~1.7e9 s) carry ~0.2 µs of float resolution; a window edge this
# close counts as inside so that a 0.1 s window at 50 Hz really spans 5 intervals, not 4. The same
# one tick of a board clock counting µs, for latch times.
_WINDOW_TOLERANCE_S = 1e-6
_US_PER_S = 1_000_000

_ORIGIN = Pose2D(0.0, 0.0, 0.0)


def _validate_counter_bits(bits: object) -> int:
    if isinstance(bits, bool) or not isinstance(bits, numbers.Integral):
        raise ValueError(f"counter_bits must be one of {SUPPORTED_COUNTER_BITS}, got {bits!r}")
    if int(bits) not in SUPPORTED_COUNTER_BITS:
        raise ValueError(f"counter_bits must be one of {SUPPORTED_COUNTER_BITS}, got {bits!r}")
    return int(bits)


@dataclass(frozen=True)
class EncoderConfig:
    """Incremental encoder on each motor shaft (paper §6, errata 9).

    ppr: pulses per motor revolution (the paper's 300).
    decoding_factor: counts per pulse: 1, 2 or 4 (×4 = full quadrature decoding).
    gear_ratio: motor revolutions per wheel revolution (the encoder sits on the motor).
    counter_bits: width of the hardware counter; raw readings wrap modulo ``2**counter_bits``.
    """

    ppr: int = 300
    decoding_factor: int = 4
    gear_ratio: float = 1.0
    counter_bits: int = 32

    def __post_init__(self) -> None:
        ppr = self.ppr
        if isinstance(ppr, bool) or not isinstance(ppr, numbers.Integral) or ppr <= 0:
            raise ValueError(f"ppr must be a positive integer, got {ppr!r}")
        factor = self.decoding_factor
        if (
            isinstance(factor, bool)
            or not isinstance(factor, numbers.Integral)
            or int(factor) not in SUPPORTED_DECODING_FACTORS
        ):
            raise ValueError(
                f"decoding_factor must be one of {SUPPORTED_DECODING_FACTORS}, got {factor!r}"
            )
        gear = self.gear_ratio
        if (
            isinstance(gear, bool)
            or not isinstance(gear, numbers.Real)
            or not math.isfinite(gear)
            or gear <= 0.0
        ):
            raise ValueError(f"gear_ratio must be a finite positive number, got {gear!r}")
        object.__setattr__(self, "ppr", int(ppr))
        object.__setattr__(self, "decoding_factor", int(factor))
        object.__setattr__(self, "gear_ratio", float(gear))
        object.__setattr__(self, "counter_bits", _validate_counter_bits(self.counter_bits))

    @property
    def counts_per_wheel_rev(self) -> float:
        """Counts per wheel revolution: ppr × decoding_factor × gear_ratio."""
        return self.ppr * self.decoding_factor * self.gear_ratio

    @property
    def radians_per_count(self) -> float:
        """Wheel angle of one count (rad)."""
        return 2.0 * math.pi / self.counts_per_wheel_rev

    def counts_from_wheel_angle(self, wheel_angle_rad: float) -> int:
        """Unwrapped count a counter zeroed at angle 0 shows at this wheel angle (floor)."""
        return math.floor(wheel_angle_rad * (self.counts_per_wheel_rev / (2.0 * math.pi)))

    def wheel_angle_from_counts(self, counts: int) -> float:
        """Wheel angle (rad) of an unwrapped count."""
        return counts * self.radians_per_count

    def wrap_count(self, counts: int) -> int:
        """The raw (unsigned) hardware reading of an unwrapped count: counts mod 2**counter_bits."""
        return counts % (1 << self.counter_bits)


def _as_raw_count(raw_count: object) -> int:
    if isinstance(raw_count, bool):
        raise TypeError(f"raw counter value must be an integer, got {raw_count!r}")
    if isinstance(raw_count, numbers.Integral):
        return int(raw_count)
    # Some backends hand counts over as floats; accept them only when they are whole numbers.
    if isinstance(raw_count, numbers.Real) and float(raw_count).is_integer():
        return int(raw_count)
    raise TypeError(f"raw counter value must be an integer, got {raw_count!r}")


class CounterUnwrapper:
    """Turns a wrapping hardware counter into a continuous cumulative count.

    Raw readings may be unsigned ``[0, 2**bits)`` or signed two's complement
    ``[-2**(bits-1), 2**(bits-1))``: only the difference between consecutive readings is used, taken
    modulo ``2**bits`` into ``[-2**(bits-1), 2**(bits-1))``. So the counter may move by less than
    ``2**(bits-1)`` counts between two readings (a half-range step is read as negative).

    The first ``update`` establishes the origin and returns 0; the count is relative to it.
    """

    def __init__(self, bits: int = 32) -> None:
        self._bits = _validate_counter_bits(bits)
        self._modulus = 1 << self._bits
        self._half = 1 << (self._bits - 1)
        self._last_raw: int | None = None
        self._count = 0

    @property
    def bits(self) -> int:
        return self._bits

    @property
    def count(self) -> int:
        """Cumulative count since the first reading (0 before any reading)."""
        return self._count

    @property
    def has_origin(self) -> bool:
        """False until the first reading after construction or ``reset()``."""
        return self._last_raw is not None

    def check(self, raw_count: object) -> int:
        """Validate a raw reading without using it: the int value, else TypeError/ValueError."""
        raw = raw_count if type(raw_count) is int else _as_raw_count(raw_count)
        if not -self._half <= raw < self._modulus:
            raise ValueError(
                f"raw count {raw} is outside a {self._bits}-bit counter's range "
                f"[{-self._half}, {self._modulus})"
            )
        return raw

    def update(self, raw_count: int) -> int:
        """Feed one raw reading; returns the cumulative count (0 on the first reading)."""
        return self._advance(self.check(raw_count))

    def _advance(self, raw: int) -> int:
        if self._last_raw is not None:
            delta = (raw - self._last_raw) % self._modulus
            if delta >= self._half:
                delta -= self._modulus
            self._count += delta
        self._last_raw = raw
        return self._count

    def reset(self) -> None:
        """Board reboot: the next reading becomes the new origin.

        The cumulative count is kept, so it continues from its last value with no jump (the motion
        during the reboot itself is unobservable and is lost).
        """
        self._last_raw = None


class OdometryEstimate(NamedTuple):
    """One odometry output.

    pose: world frame, theta wrapped into (−π, π].
    body_twist: base_link (vx m/s, vy m/s, ωz rad/s) from the windowed wheel speeds.
    wheel_angles_rad: cumulative wheel angles (motor sign) since the origin.
    wheel_speeds_rad_s: windowed wheel speeds (wheel shaft, motor sign).
    """

    t_s: float
    pose: Pose2D
    body_twist: Velocity2D
    wheel_angles_rad: tuple[float, ...]
    wheel_speeds_rad_s: tuple[float, ...]


class WheelOdometry:
    """Dead reckoning from wheel angles (eq. 12 applied to increments) and windowed wheel speeds.

    Each update turns the wheel angle increments into a body displacement with the geometry's
    inverse (``body_twist_from_wheels`` on increments, i.e. a twist held for 1 s) and integrates it
    as an exact arc. Over an interval in which the base holds a constant twist this is exact.

    Velocity: a 300 ppr count is coarse at 50 Hz (1200 counts/rev at ×4 is ≈ 0.26 rad/s of
    resolution per 20 ms), so wheel speeds are the angle difference across the longest stretch of
    history not older than ``velocity_window_s`` (but at least the last interval), divided by its
    duration. ``velocity_window_s=0`` gives the last-interval difference. The estimate lags by about
    half the window. At a constant wheel speed ω the count difference is within one count of the
    true one, so a speed over a span T is within ``radians_per_count / T`` of ω.

    Where the hardware latches its counters on its own clock, ``update`` takes that instant too
    (``latch_us``, integer µs, unwrapped): the window and its duration are then measured on it,
    exactly, and ``t_s`` (the host's time for the sample, whose mapping may shift by the
    transport's jitter) only dates the estimate.

    Timestamps must strictly increase: an update with ``t_s`` not after the previous one raises
    ValueError and leaves the state untouched. The first update only sets the reference (pose
    unchanged, zero speeds). Use either ``update`` (raw counts) or ``update_wheel_angles`` on one
    instance, not both: they define the wheel angle origin differently.

    The internal heading is unwrapped (continuous); estimates report it wrapped into (−π, π].
    """

    def __init__(
        self,
        geometry: BaseGeometry,
        encoder: EncoderConfig | None = None,
        velocity_window_s: float = 0.1,
        pose: Pose2D = _ORIGIN,
    ) -> None:
        encoder = EncoderConfig() if encoder is None else encoder
        if not isinstance(encoder, EncoderConfig):
            raise TypeError(f"encoder must be an EncoderConfig, got {encoder!r}")
        if not (math.isfinite(velocity_window_s) and velocity_window_s >= 0.0):
            raise ValueError(
                f"velocity_window_s must be finite and >= 0, got {velocity_window_s!r}"
            )
        self._geometry = geometry
        self._encoder = encoder
        self._window_s = float(velocity_window_s)
        self._n = geometry.n_wheels
        self._radians_per_count = encoder.radians_per_count
        # Column j: the body twist of 1 rad/s on wheel j alone (the inverse of eq. 6, body frame).
        units = [[1.0 if i == j else 0.0 for i in range(self._n)] for j in range(self._n)]
        self._columns = tuple(tuple(geometry.body_twist_from_wheels(u)) for u in units)
        self._unwrappers = [CounterUnwrapper(encoder.counter_bits) for _ in range(self._n)]
        self._pose = _checked_pose(pose)
        # (t_s, wheel angles, latch_us or None): the velocity window's samples.
        self._history: deque[tuple[float, tuple[float, ...], int | None]] = deque()
        self._estimate: OdometryEstimate | None = None

    @property
    def geometry(self) -> BaseGeometry:
        return self._geometry

    @property
    def encoder(self) -> EncoderConfig:
        return self._encoder

    @property
    def velocity_window_s(self) -> float:
        return self._window_s

    @property
    def pose(self) -> Pose2D:
        """Current pose, theta wrapped into (−π, π]."""
        return Pose2D(self._pose.x, self._pose.y, wrap_angle(self._pose.theta))

    @property
    def pose_unwrapped(self) -> Pose2D:
        """Current pose with the continuous (unwrapped) heading."""
        return self._pose

    @property
    def estimate(self) -> OdometryEstimate | None:
        """The last estimate, None before the first update."""
        return self._estimate

    def update(
        self, t_s: float, raw_counts: Sequence[int], latch_us: int | None = None
    ) -> OdometryEstimate:
        """Feed raw (wrapping) counter readings, one per wheel, taken at time ``t_s``.

        ``latch_us``: when the hardware latched them on its own clock (integer µs, unwrapped, any
        origin; strictly increasing), the time base of the wheel speeds; None: ``t_s`` is.
        """
        self._check_time(t_s)
        latch_us = self._checked_latch(latch_us)
        if len(raw_counts) != self._n:
            raise ValueError(f"expected {self._n} raw counts, got {len(raw_counts)}")
        # Validate every reading before touching any unwrapper, so a bad one corrupts nothing.
        unwrappers = self._unwrappers
        checked = [u.check(r) for u, r in zip(unwrappers, raw_counts)]
        k = self._radians_per_count
        angles = tuple([u._advance(r) * k for u, r in zip(unwrappers, checked)])
        return self._integrate(float(t_s), angles, latch_us)

    def update_wheel_angles(
        self, t_s: float, wheel_angles_rad: Sequence[float]
    ) -> OdometryEstimate:
        """Feed wheel angles (rad, motor sign, any common origin) measured at time ``t_s``."""
        self._check_time(t_s)
        if len(wheel_angles_rad) != self._n:
            raise ValueError(f"expected {self._n} wheel angles, got {len(wheel_angles_rad)}")
        angles = tuple(float(a) for a in wheel_angles_rad)
        if not all(math.isfinite(a) for a in angles):
            raise ValueError(f"wheel angles must be finite, got {angles}")
        return self._integrate(float(t_s), angles, None)

    def reset(self, pose: Pose2D = _ORIGIN) -> None:
        """Set the pose; counter origins, time and velocity history are kept."""
        self._pose = _checked_pose(pose)
        if self._estimate is not None:
            self._estimate = self._estimate._replace(pose=self.pose)

    def restart_timeline(self, t_s: float) -> None:
        """The clock restarted behind the last update (a simulation reset, a bag played again).

        The next update continues from the same pose and wheel angles, as if the last sample had
        been taken at ``t_s``; the velocity history starts anew.
        """
        if not math.isfinite(t_s):
            raise ValueError(f"t_s must be finite, got {t_s!r}")
        if self._history:
            angles = self._history[-1][1]
            self._history.clear()
            self._history.append((float(t_s), angles, None))

    def rebase_counters(self) -> None:
        """After a board reboot (counters restarted): the next raw counts are the new origin.

        The wheel angles continue without a jump; motion during the reboot is lost. The board's
        clock restarted with its counters, so the latch times seen so far are forgotten: speeds
        are timed on ``t_s`` until the window holds only samples of the new clock.
        """
        for unwrapper in self._unwrappers:
            unwrapper.reset()
        self._history = deque((t, a, None) for t, a, _ in self._history)

    def _check_time(self, t_s: float) -> None:
        if not math.isfinite(t_s):
            raise ValueError(f"t_s must be finite, got {t_s!r}")
        if self._history and t_s <= self._history[-1][0]:
            raise ValueError(
                f"odometry timestamps must strictly increase: t_s={t_s!r} is not after the "
                f"previous update at {self._history[-1][0]!r}; the update was ignored"
            )

    def _checked_latch(self, latch_us: object) -> int | None:
        if latch_us is None:
            return None
        if isinstance(latch_us, bool) or not isinstance(latch_us, numbers.Integral):
            raise TypeError(f"latch_us must be an integer (µs) or None, got {latch_us!r}")
        latch_us = int(latch_us)
        last = self._history[-1][2] if self._history else None
        if last is not None and latch_us <= last:
            raise ValueError(
                f"latch times must strictly increase: latch_us={latch_us} is not after the "
                f"previous sample's {last}; the update was ignored"
            )
        return latch_us

    def _body_twist(self, wheel_values: Sequence[float]) -> Velocity2D:
        # Same sums, in the same order, as geometry.body_twist_from_wheels, without its overhead.
        vx = vy = wz = 0.0
        for (cx, cy, cw), w in zip(self._columns, wheel_values):
            vx += cx * w
            vy += cy * w
            wz += cw * w
        return Velocity2D(vx, vy, wz)

    def _integrate(
        self, t_s: float, angles: tuple[float, ...], latch_us: int | None
    ) -> OdometryEstimate:
        # Runs once per control step in closed-loop simulation, so it is flat float arithmetic.
        history = self._history
        pose = self._pose
        if history:
            dx = dy = dtheta = 0.0
            for (cx, cy, cw), a, p in zip(self._columns, angles, history[-1][1]):
                d = a - p
                dx += cx * d
                dy += cy * d
                dtheta += cw * d
            # A displacement is a twist held for 1 s: exact arc, not a chord.
            pose = self._pose = integrate_body_twist(pose, dx, dy, dtheta, 1.0)
        history.append((t_s, angles, latch_us))
        edge = t_s - self._window_s - _WINDOW_TOLERANCE_S
        if latch_us is None:
            while len(history) > 2 and history[0][0] < edge:
                history.popleft()
        else:
            # On the latch clock; a sample from before it began (a reboot) goes by t_s.
            edge_us = latch_us - (self._window_s + _WINDOW_TOLERANCE_S) * _US_PER_S
            while len(history) > 2:
                t_head, _, latch_head = history[0]
                if (t_head if latch_head is None else latch_head) >= (
                    edge if latch_head is None else edge_us
                ):
                    break
                history.popleft()
        if len(history) >= 2:
            t_old, old, latch_old = history[0]
            if latch_us is not None and latch_old is not None:
                span = (latch_us - latch_old) / _US_PER_S  # exact integers, one rounding
            else:
                span = t_s - t_old
            speeds = tuple([(a - o) / span for a, o in zip(angles, old)])
        else:
            speeds = (0.0,) * self._n
        estimate = OdometryEstimate(
            t_s,
            Pose2D(pose.x, pose.y, wrap_angle(pose.theta)),
            self._body_twist(speeds),
            angles,
            speeds,
        )
        self._estimate = estimate
        return estimate


def _checked_pose(pose: Pose2D) -> Pose2D:
    x, y, theta = (float(v) for v in pose)
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(theta)):
        raise ValueError(f"pose must be finite, got {pose!r}")
    return Pose2D(x, y, theta)
