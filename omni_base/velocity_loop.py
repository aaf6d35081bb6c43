"""The motor board's per-wheel velocity loop: PI with feed-forward and conditional-integration
anti-windup, one law shared with the firmware.

This module is the definition; ``firmware/src/velocity_loop.c`` mirrors it in 32-bit float and
both are checked equal (within 1e-5) on ``test/vectors/velocity_loop.json``, which
``firmware/tools/gen_velocity_vectors.py`` generates from this code. A dynamic plant model uses it
as the inner loop so the simulated base sees the board's own control law.

Per wheel, at ``CONTROL_RATE_HZ``, in wheel rad/s (duty is the signed PWM fraction, −1 … 1):

- a zero target is no output, always: duty 0, integral 0, not saturated;
- otherwise ``e = target − measured``, ``u = kff·target + kp·e + integral + ki·e·dt``;
  if ``|u| ≤ 1`` the integral takes the step and ``duty = u``; else ``duty = clamp(u, −1, 1)``,
  the wheel is *saturated* and the integral is frozen (so it cannot wind up while the motor is
  at its limit). The integral is kept in [−1, 1] in any case.

The board raises the PWM_SATURATED fault when any wheel stays saturated for 0.1 s; that timing is
the board's state machine, not this law.

``WheelVelocityLoop`` is one wheel in Python floats (the sim's ``DynamicPlant``, the firmware's
vectors); ``ArrayVelocityLoop`` is the same law on numpy arrays, for many wheels of many bases at
once (``omni_base.sim.batch``). Both live here so the law has one home; they are tested equal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

CONTROL_RATE_HZ = 250.0
"""Rate of the board's control tick (Timer1); dt = 4 ms."""

GAIN_WIRE_SCALE = 1e4
"""Gains travel as u16 = round(gain × 1e4) in SET_GAINS / GAINS (protocol v1.1)."""

_U16_MAX = 65535
_INTEGRAL_LIMIT = 1.0
_DUTY_LIMIT = 1.0


@dataclass(frozen=True)
class VelocityLoopGains:
    """Gains of the wheel velocity loop, in duty per wheel rad/s (kff, kp) and per rad (ki).

    The defaults suit the reference motor (12 V, 30 rad/s at full duty, 50 ms time constant):
    kff = 1/30 makes the feed-forward alone reach the target speed on an unloaded wheel.
    """

    kff: float = 0.0333
    kp: float = 0.02
    ki: float = 0.5

    def __post_init__(self) -> None:
        for name in ("kff", "kp", "ki"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"velocity loop gain {name} must be finite and >= 0, got {value}")

    def to_wire(self) -> tuple[int, int, int]:
        """``(kff_e4, kp_e4, ki_e4)`` as sent in SET_GAINS; a gain above 6.5535 is an error."""
        wire = []
        for name in ("kff", "kp", "ki"):
            scaled = round(getattr(self, name) * GAIN_WIRE_SCALE)
            if scaled > _U16_MAX:
                raise ValueError(
                    f"velocity loop gain {name}={getattr(self, name)} does not fit the wire's "
                    f"u16 x1e4 (max {_U16_MAX / GAIN_WIRE_SCALE})"
                )
            wire.append(scaled)
        return wire[0], wire[1], wire[2]

    @classmethod
    def from_wire(cls, kff_e4: int, kp_e4: int, ki_e4: int) -> VelocityLoopGains:
        """Gains from the u16 ×1e4 form of SET_GAINS / GAINS."""
        for name, value in (("kff_e4", kff_e4), ("kp_e4", kp_e4), ("ki_e4", ki_e4)):
            if not 0 <= value <= _U16_MAX:
                raise ValueError(f"{name} must be a u16, got {value}")
        return cls(
            kff=kff_e4 / GAIN_WIRE_SCALE, kp=kp_e4 / GAIN_WIRE_SCALE, ki=ki_e4 / GAIN_WIRE_SCALE
        )


class WheelVelocityLoop:
    """One wheel's loop; call :meth:`step` once per control tick."""

    def __init__(
        self, gains: VelocityLoopGains | None = None, dt_s: float = 1.0 / CONTROL_RATE_HZ
    ) -> None:
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f"dt_s must be finite and > 0, got {dt_s}")
        self.gains = gains if gains is not None else VelocityLoopGains()
        self.dt_s = dt_s
        self.integral = 0.0

    def reset(self) -> None:
        """Forget the integral (the board does this at boot and on every zero target)."""
        self.integral = 0.0

    def set_gains(self, gains: VelocityLoopGains) -> None:
        """New gains from the next step on; the integral is kept (as on the board)."""
        self.gains = gains

    def step(self, target_rad_s: float, measured_rad_s: float) -> tuple[float, bool]:
        """One tick: ``(duty, saturated)`` for a target and a measured wheel speed, rad/s."""
        if target_rad_s == 0.0:
            self.integral = 0.0
            return 0.0, False
        g = self.gains
        error = target_rad_s - measured_rad_s
        integral_step = g.ki * error * self.dt_s
        # Same operation order as the C mirror, so float32 and float64 stay within 1e-5.
        u = g.kff * target_rad_s + g.kp * error + self.integral + integral_step
        if abs(u) <= _DUTY_LIMIT:
            self.integral = _clamp(self.integral + integral_step, _INTEGRAL_LIMIT)
            return u, False
        self.integral = _clamp(self.integral, _INTEGRAL_LIMIT)
        return _clamp(u, _DUTY_LIMIT), True


class ArrayVelocityLoop:
    """:class:`WheelVelocityLoop` on numpy arrays: one loop per element (the batch's B×n wheels).

    The same law, step for step and in the same operation order (zero target: no output and
    integral reset; conditional integration; integral clamped to ±1), so each element equals the
    scalar loop bit for bit (tested); only the branches become masks.
    """

    def __init__(
        self, shape: tuple[int, ...], gains: VelocityLoopGains, dt_s: float = 1.0 / CONTROL_RATE_HZ
    ) -> None:
        WheelVelocityLoop(gains, dt_s)  # validates gains and dt exactly as the scalar loop
        self.kff, self.kp, self.ki = gains.kff, gains.kp, gains.ki
        self.dt_s = float(dt_s)
        self.integral = np.zeros(shape)

    def reset(self) -> None:
        """Forget every integral."""
        self.integral[...] = 0.0

    def set_gains(self, gains: VelocityLoopGains) -> None:
        """New gains from the next step on; the integrals are kept (as on the board)."""
        self.kff, self.kp, self.ki = gains.kff, gains.kp, gains.ki

    def step(self, targets: np.ndarray, measured: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One tick for every element: (duty, saturated)."""
        zero = targets == 0.0
        error = targets - measured
        integral_step = self.ki * error * self.dt_s
        u = self.kff * targets + self.kp * error + self.integral + integral_step
        inside = np.abs(u) <= _DUTY_LIMIT
        integral = np.where(inside, self.integral + integral_step, self.integral)
        np.clip(integral, -_INTEGRAL_LIMIT, _INTEGRAL_LIMIT, out=integral)
        integral[zero] = 0.0
        self.integral = integral
        duty = np.clip(u, -_DUTY_LIMIT, _DUTY_LIMIT)
        duty[zero] = 0.0
        return duty, ~inside & ~zero


def _clamp(value: float, limit: float) -> float:
    return max(-limit, min(limit, value))
