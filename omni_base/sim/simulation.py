"""Plants for simulation: the paper's kinematic model (eq. 6) and a realistic motor/encoder model.

``IdealPlant`` is exactly eq. (6): the wheel speeds, held over a step, give the body twist through
the inverse (eq. 12 in the body frame) and the pose moves along the exact arc. ``RealisticPlant``
adds what a real base does between the command and the floor: a first-order motor lag, per-wheel
speed saturation (errata 8), speed ripple, quantized wrapping encoders (paper §6: 300 ppr, errata 9)
and wheel slip, so its true pose and the odometry of its encoder counts drift apart a little.

Both plants keep the heading unwrapped (continuous), as ``integrate_body_twist`` does. Wheel angles
and speeds use the sign convention of ``omni_base.odometry`` (wheel shaft, in each motor's sign), so
``WheelOdometry`` fed with ``plant.encoder_counts`` reproduces the plant's motion.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

import numpy as np

from omni_base.kinematics import BaseGeometry, Pose2D, Velocity2D
from omni_base.odometry import EncoderConfig

if TYPE_CHECKING:  # dynamics imports this module
    from omni_base.sim.dynamics import DynamicPlant, DynamicPlantConfig

PLANT_KINDS: tuple[str, ...] = ("ideal", "realistic", "dynamic")

# Noise is drawn this many steps at a time: one numpy call per block instead of per step.
_NOISE_BLOCK_STEPS = 1024
# A wheel with a zero command whose coasting speed falls below this is held by static friction:
# from then on it is exactly at rest (no ripple, no turn, no encoder count) until commanded again.
# At τ = 50 ms a 1 rad/s wheel gets there 0.35 s after its command went to zero, having turned
# at most τ·1e-3 = 5e-5 rad (0.01 count) more than the unclamped lag would.
REST_SPEED_RAD_S = 1e-3

_ORIGIN = Pose2D(0.0, 0.0, 0.0)
_sin = math.sin
_cos = math.cos
_new_tuple = tuple.__new__


class Plant(Protocol):
    """What a controller loop, the board emulator and the scenario runner need from a plant."""

    def step(self, wheel_speed_commands_rad_s: Sequence[float], dt_s: float) -> None: ...

    @property
    def pose(self) -> Pose2D: ...

    @property
    def t_s(self) -> float: ...

    @property
    def wheel_angles_rad(self) -> tuple[float, ...]: ...

    @property
    def wheel_speeds_rad_s(self) -> tuple[float, ...]: ...

    @property
    def encoder_counts(self) -> tuple[int, ...]: ...


def _inverse_columns(geometry: BaseGeometry) -> tuple[tuple[float, float, float], ...]:
    """Column j of the body inverse: the body twist produced by 1 rad/s on wheel j alone."""
    n = geometry.n_wheels
    columns = []
    for j in range(n):
        unit = [0.0] * n
        unit[j] = 1.0
        columns.append(tuple(float(v) for v in geometry.body_twist_from_wheels(unit)))
    return tuple(columns)


def _checked_pose(pose: Pose2D) -> tuple[float, float, float]:
    x, y, theta = (float(v) for v in pose)
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(theta)):
        raise ValueError(f"pose must be finite, got {pose!r}")
    return x, y, theta


def _bad_dt(dt_s: float) -> ValueError:
    return ValueError(f"dt_s must be finite and >= 0, got {dt_s!r}")


def _bad_commands(commands: Sequence[float]) -> ValueError:
    return ValueError(f"wheel speed commands must be finite, got {tuple(commands)!r}")


class _PlantState:
    """Shared plant state: geometry, true pose (unwrapped heading), time, wheel angles, speeds."""

    def __init__(self, geometry: BaseGeometry, pose: Pose2D) -> None:
        self._geometry = geometry
        self._n = geometry.n_wheels
        self._columns = _inverse_columns(geometry)
        self._x, self._y, self._theta = _checked_pose(pose)
        self._t = 0.0
        self._angles = [0.0] * self._n
        self._speeds: tuple[float, ...] = (0.0,) * self._n

    @property
    def geometry(self) -> BaseGeometry:
        return self._geometry

    @property
    def pose(self) -> Pose2D:
        """True pose (world frame, heading unwrapped); odometry of encoder counts drifts from it."""
        # Read every control step: tuple.__new__ skips NamedTuple's Python-level __new__.
        return _new_tuple(Pose2D, (self._x, self._y, self._theta))

    @property
    def t_s(self) -> float:
        return self._t

    @property
    def wheel_angles_rad(self) -> tuple[float, ...]:
        """Wheel shaft angles turned since construction (rad, motor sign), before any slip."""
        return tuple(self._angles)

    @property
    def wheel_speeds_rad_s(self) -> tuple[float, ...]:
        """Wheel speeds at the end of the last step (rad/s, wheel shaft, motor sign)."""
        return self._speeds


class IdealPlant(_PlantState):
    """The kinematic model of eq. (6): wheel speeds held over dt → body twist → exact arc.

    No lag, saturation, noise or slip. ``step`` is plain float arithmetic (no numpy) because the
    scenario runner calls it hundreds of thousands of times. ``encoder_counts`` are computed on
    demand from the wheel angles with ``encoder`` (no slip, so odometry matches within a count).
    """

    def __init__(
        self,
        geometry: BaseGeometry,
        pose: Pose2D = _ORIGIN,
        encoder: EncoderConfig | None = None,
    ) -> None:
        super().__init__(geometry, pose)
        self._encoder = EncoderConfig() if encoder is None else encoder
        columns = self._columns
        # Row-major flat copy for the unrolled three-wheel step.
        self._m3 = tuple(c[k] for k in range(3) for c in columns) if self._n == 3 else None

    @property
    def encoder(self) -> EncoderConfig:
        return self._encoder

    @property
    def body_twist(self) -> Velocity2D:
        """Body twist (vx, vy, ωz) during the last step."""
        vx = vy = wz = 0.0
        for (cx, cy, cw), w in zip(self._columns, self._speeds):
            vx += cx * w
            vy += cy * w
            wz += cw * w
        return Velocity2D(vx, vy, wz)

    @property
    def encoder_counts(self) -> tuple[int, ...]:
        """Raw counter values of ideal encoders zeroed at construction, wrapped to counter_bits."""
        enc = self._encoder
        return tuple(enc.wrap_count(enc.counts_from_wheel_angle(a)) for a in self._angles)

    def step(self, wheel_speed_commands_rad_s: Sequence[float], dt_s: float) -> None:
        """Hold the commanded wheel speeds (rad/s) for ``dt_s`` seconds (eq. 6 → exact arc)."""
        if not 0.0 <= dt_s < math.inf:
            raise _bad_dt(dt_s)
        m = self._m3
        if m is not None:
            w0, w1, w2 = wheel_speed_commands_rad_s
            a0, a1, a2, b0, b1, b2, c0, c1, c2 = m
            vx = a0 * w0 + a1 * w1 + a2 * w2
            vy = b0 * w0 + b1 * w1 + b2 * w2
            wz = c0 * w0 + c1 * w1 + c2 * w2
            check = vx + vy + wz
            if check - check != 0.0:  # NaN or ±inf: rejected before any state changes
                raise _bad_commands(wheel_speed_commands_rad_s)
            angles = self._angles
            angles[0] += w0 * dt_s
            angles[1] += w1 * dt_s
            angles[2] += w2 * dt_s
            self._speeds = (w0, w1, w2)
        else:
            speeds = tuple(wheel_speed_commands_rad_s)
            if len(speeds) != self._n:
                raise ValueError(f"expected {self._n} wheel speeds, got {len(speeds)}")
            vx = vy = wz = 0.0
            for (cx, cy, cw), w in zip(self._columns, speeds):
                vx += cx * w
                vy += cy * w
                wz += cw * w
            if not all(map(math.isfinite, speeds)):
                raise _bad_commands(wheel_speed_commands_rad_s)
            angles = self._angles
            for i, w in enumerate(speeds):
                angles[i] += w * dt_s
            self._speeds = speeds
        # Exact arc, the same arithmetic as kinematics.integrate_body_twist (inlined for speed).
        dtheta = wz * dt_s
        half = 0.5 * dtheta
        scale = 1.0 - half * half / 6.0 if -1e-4 < half < 1e-4 else _sin(half) / half
        heading = self._theta + half
        c, s = _cos(heading), _sin(heading)
        dx_b, dy_b = vx * dt_s * scale, vy * dt_s * scale
        self._x += c * dx_b - s * dy_b
        self._y += s * dx_b + c * dy_b
        self._theta += dtheta
        self._t += dt_s


def _finite_nonnegative(name: str, value: object) -> float:
    if (
        isinstance(value, bool)
        or not isinstance(value, numbers.Real)
        or not math.isfinite(value)
        or value < 0.0
    ):
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class PlantConfig:
    """Parameters of ``RealisticPlant`` (all SI).

    motor_time_constant_s: first-order lag τ (s) of each wheel speed to its command; 0 = none.
    max_wheel_speed_rad_s: per-wheel speed limit (rad/s at the wheel shaft); math.inf = none.
    encoder: the encoders on the motors (ppr, quadrature factor, gear ratio, counter width).
    wheel_speed_noise_std: std (rad/s) of a speed ripple drawn independently each step and wheel.
    slip_std: scale of the fraction of wheel motion lost to slip; each step and wheel loses
    ``|N(0, slip_std)|`` (half-normal, mean ≈ 0.8·slip_std, clipped to [0, 1]). Slip only ever
    loses motion, so odometry overestimates travel, as on a real floor.
    seed: seed of the numpy Generator; the same seed and commands reproduce a run exactly.
    initial_encoder_count: the raw counter value (counts) every wheel shows at power-up, e.g. near
    2**counter_bits to exercise wrap-around.
    """

    motor_time_constant_s: float = 0.05
    max_wheel_speed_rad_s: float = 30.0
    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    wheel_speed_noise_std: float = 0.02
    slip_std: float = 0.01
    seed: int | None = 0
    initial_encoder_count: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(
            self,
            "motor_time_constant_s",
            _finite_nonnegative("motor_time_constant_s", self.motor_time_constant_s),
        )
        max_speed = self.max_wheel_speed_rad_s
        if (
            isinstance(max_speed, bool)
            or not isinstance(max_speed, numbers.Real)
            or math.isnan(max_speed)
            or max_speed <= 0.0
        ):
            raise ValueError(
                f"max_wheel_speed_rad_s must be > 0 (math.inf for no limit), got {max_speed!r}"
            )
        object.__setattr__(self, "max_wheel_speed_rad_s", float(max_speed))
        if not isinstance(self.encoder, EncoderConfig):
            raise ValueError(f"encoder must be an EncoderConfig, got {self.encoder!r}")
        object.__setattr__(
            self,
            "wheel_speed_noise_std",
            _finite_nonnegative("wheel_speed_noise_std", self.wheel_speed_noise_std),
        )
        object.__setattr__(self, "slip_std", _finite_nonnegative("slip_std", self.slip_std))
        seed = self.seed
        if seed is not None and (
            isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0
        ):
            raise ValueError(f"seed must be a non-negative integer or None, got {seed!r}")
        count = self.initial_encoder_count
        if isinstance(count, bool) or not isinstance(count, numbers.Integral):
            raise ValueError(f"initial_encoder_count must be an integer, got {count!r}")
        object.__setattr__(self, "initial_encoder_count", int(count))


class RealisticPlant(_PlantState):
    """Eq. (6) behind motors with lag, per-wheel saturation, ripple, slip and wrapping encoders.

    Per step of ``dt_s`` and per wheel i:

    1. the command is clipped to ±max_wheel_speed_rad_s (each motor clips on its own, errata 8);
       a stalled wheel's command and speed are 0;
    2. the speed follows the clipped command through the exactly discretized lag
       ω ← c + (ω − c)·exp(−dt/τ); the wheel turns by the exact integral of that lag over the
       step, plus ripple·dt, the mean speed being clipped to the limit as well. The ripple comes
       from the drive, so a wheel commanded exactly 0 has none: it coasts down the lag and, once
       below ``REST_SPEED_RAD_S``, static friction holds it exactly at rest (a base with zero
       commands does not creep, as the board's zero command is no output);
    3. the ground sees the wheel turn × (1 − slip); the body displacement from those turns
       (eq. 12 in the body frame) moves the true pose along the exact arc;
    4. the encoder counts the full (unslipped) wheel turn: ``encoder_counts`` are
       floor(angle · counts_per_wheel_rev / 2π) + offset, modulo 2**counter_bits.

    ``wheel_speeds_rad_s`` are the end-of-step speeds including that step's ripple.
    """

    def __init__(
        self,
        geometry: BaseGeometry,
        config: PlantConfig | None = None,
        pose: Pose2D = _ORIGIN,
    ) -> None:
        config = PlantConfig() if config is None else config
        if not isinstance(config, PlantConfig):
            raise TypeError(f"config must be a PlantConfig, got {config!r}")
        super().__init__(geometry, pose)
        self._config = config
        self._max = config.max_wheel_speed_rad_s
        self._tau = config.motor_time_constant_s
        self._rng = np.random.default_rng(config.seed)
        self._noisy = config.wheel_speed_noise_std > 0.0 or config.slip_std > 0.0
        self._block: list[list[float]] = []
        self._block_index = 0
        self._cached_dt = math.nan
        self._decay = 0.0
        self._mean_factor = 0.0
        n = self._n
        self._lag = [0.0] * n
        self._stalled = [False] * n
        self._twist = (0.0, 0.0, 0.0)
        # Raw counter = floor(angle·k) + offset; a board reboot changes the offset only.
        self._count_offsets = [config.initial_encoder_count] * n
        self._counts_per_rad = config.encoder.counts_per_wheel_rev / (2.0 * math.pi)
        self._counter_modulus = 1 << config.encoder.counter_bits

    @property
    def config(self) -> PlantConfig:
        return self._config

    @property
    def body_twist(self) -> Velocity2D:
        """True body twist (vx, vy, ωz) over the last step, slip included."""
        return Velocity2D(*self._twist)

    @property
    def stalled_wheels(self) -> tuple[bool, ...]:
        return tuple(self._stalled)

    @property
    def encoder_counts(self) -> tuple[int, ...]:
        """Raw hardware counter values (unsigned, wrapped to counter_bits), one per wheel."""
        # Same arithmetic as EncoderConfig.counts_from_wheel_angle / wrap_count, read every step
        # by the closed loop.
        k, modulus, floor = self._counts_per_rad, self._counter_modulus, math.floor
        offsets = self._count_offsets
        return tuple([(floor(a * k) + off) % modulus for a, off in zip(self._angles, offsets)])

    def stall_wheel(self, index: int, stalled: bool = True) -> None:
        """Fault hook: block wheel ``index`` (speed forced to 0) or release it."""
        if isinstance(index, bool) or not isinstance(index, numbers.Integral):
            raise TypeError(f"wheel index must be an integer, got {index!r}")
        if not 0 <= index < self._n:
            raise IndexError(f"wheel index {index} out of range for {self._n} wheels")
        self._stalled[index] = bool(stalled)
        if stalled:
            self._lag[index] = 0.0
            speeds = list(self._speeds)
            speeds[index] = 0.0
            self._speeds = tuple(speeds)

    def reset_encoder_counters(self) -> None:
        """Fault hook: board reboot, every raw counter reads 0 from now on (wheels unaffected)."""
        enc = self._config.encoder
        self._count_offsets = [-enc.counts_from_wheel_angle(a) for a in self._angles]

    def _refill_noise(self) -> None:
        n = self._n
        cfg = self._config
        ripple = self._rng.standard_normal((_NOISE_BLOCK_STEPS, n)) * cfg.wheel_speed_noise_std
        slip = np.abs(self._rng.standard_normal((_NOISE_BLOCK_STEPS, n))) * cfg.slip_std
        # Rows of plain floats: indexing numpy per step would cost more than the physics.
        self._block = np.hstack((ripple, 1.0 - np.minimum(slip, 1.0))).tolist()
        self._block_index = 0

    def step(self, wheel_speed_commands_rad_s: Sequence[float], dt_s: float) -> None:
        """Apply the wheel speed commands (rad/s) for ``dt_s`` seconds."""
        if not 0.0 <= dt_s < math.inf:
            raise _bad_dt(dt_s)
        n = self._n
        commands = tuple(wheel_speed_commands_rad_s)
        if len(commands) != n:
            raise ValueError(f"expected {n} wheel speed commands, got {len(commands)}")
        # Checked before any state changes: a rejected command leaves the plant as it was.
        if not all(map(math.isfinite, commands)):
            raise _bad_commands(commands)
        if dt_s == 0.0:
            return
        if dt_s != self._cached_dt:
            tau = self._tau
            if tau > 0.0:
                decay = math.exp(-dt_s / tau)
                self._decay = decay
                # Mean of the lag response over the step, relative to its initial offset.
                self._mean_factor = tau * (1.0 - decay) / dt_s
            else:
                self._decay = self._mean_factor = 0.0
            self._cached_dt = dt_s
        decay, mean_factor, limit = self._decay, self._mean_factor, self._max
        if self._noisy:
            if self._block_index >= len(self._block):
                self._refill_noise()
            row = self._block[self._block_index]
            self._block_index += 1
        else:
            row = None
        lag, angles, stalled = self._lag, self._angles, self._stalled
        speeds = [0.0] * n
        vx = vy = wz = 0.0
        for i in range(n):
            if stalled[i]:
                continue  # blocked wheel: no speed, no turn, no ground motion
            c = commands[i]
            if c > limit:
                c = limit
            elif c < -limit:
                c = -limit
            offset = lag[i] - c
            mean = c + offset * mean_factor
            speed = c + offset * decay
            if c == 0.0:
                # No drive: no ripple; below the rest speed static friction holds the wheel.
                if -REST_SPEED_RAD_S < speed < REST_SPEED_RAD_S:
                    speed = 0.0
                    if offset == 0.0:
                        lag[i] = 0.0
                        continue  # at rest: no turn, no ground motion, nothing to count
                lag[i] = speed
                ground_fraction = 1.0 if row is None else row[n + i]
            else:
                lag[i] = speed
                if row is not None:
                    ripple = row[i]
                    mean += ripple
                    speed += ripple
                    ground_fraction = row[n + i]
                else:
                    ground_fraction = 1.0
            if mean > limit:
                mean = limit
            elif mean < -limit:
                mean = -limit
            if speed > limit:
                speed = limit
            elif speed < -limit:
                speed = -limit
            turn = mean * dt_s
            angles[i] += turn
            speeds[i] = speed
            ground = turn * ground_fraction
            cx, cy, cw = self._columns[i]
            vx += cx * ground
            vy += cy * ground
            wz += cw * ground
        self._speeds = tuple(speeds)
        # (vx, vy, wz) is a displacement here: the exact arc of that twist held for 1 s.
        half = 0.5 * wz
        scale = 1.0 - half * half / 6.0 if -1e-4 < half < 1e-4 else _sin(half) / half
        heading = self._theta + half
        c, s = _cos(heading), _sin(heading)
        dx_b, dy_b = vx * scale, vy * scale
        self._x += c * dx_b - s * dy_b
        self._y += s * dx_b + c * dy_b
        self._theta += wz
        self._t += dt_s
        self._twist = (vx / dt_s, vy / dt_s, wz / dt_s)


def make_plant(
    kind: str,
    geometry: BaseGeometry,
    pose: Pose2D = _ORIGIN,
    config: PlantConfig | DynamicPlantConfig | None = None,
) -> IdealPlant | RealisticPlant | DynamicPlant:
    """Build a plant by name: "ideal" (eq. 6 exactly), "realistic" or "dynamic".

    For "ideal" only ``config.encoder`` is used (for its ``encoder_counts``); the lag, limits and
    noise of a ``PlantConfig`` apply to "realistic" alone. "dynamic" (``omni_base.sim.dynamics``)
    takes
    a ``DynamicPlantConfig``, its defaults when None.
    """
    if kind == "ideal":
        return IdealPlant(geometry, pose, encoder=None if config is None else config.encoder)
    if kind == "realistic":
        return RealisticPlant(geometry, config, pose)
    if kind == "dynamic":
        from omni_base.sim.dynamics import DynamicPlant

        return DynamicPlant(geometry, config, pose)
    raise ValueError(f"unknown plant kind {kind!r}; allowed kinds: {', '.join(PLANT_KINDS)}")
