"""The dynamic plant's parameters (``DynamicPlantConfig``): one base, SI units, checked.

The model itself is ``omni_base.sim.dynamics`` (which re-exports this class); the derivation
and the sources of the defaults are in docs/design.md ("Dynamic plant"). Each motor's and drive
train's parameter (``PER_WHEEL_PARAMETERS``) is one number, meaning every wheel, or one number
per wheel (a tuple in wheel order, wheel 1 first): a worn gearbox, a motor of another batch. The
base's own (mass, yaw inertia, the one supply) and the board's settings are single numbers.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from omni_base.odometry import EncoderConfig
from omni_base.velocity_loop import CONTROL_RATE_HZ, VelocityLoopGains

# Parameters that must be > 0 (the rest: >= 0).
_POSITIVE = (
    "mass_kg",
    "yaw_inertia_kg_m2",
    "supply_voltage_v",
    "armature_resistance_ohm",
    "torque_constant_nm_per_a",
    "back_emf_v_s_per_rad",
    "gear_ratio",
    "max_wheel_speed_rad_s",
    "loop_rate_hz",
    "substep_s",
)
NONNEGATIVE_PARAMETERS = (
    "armature_inductance_h",
    "rotor_inertia_kg_m2",
    "wheel_inertia_kg_m2",
    "viscous_friction_nm_s_per_rad",
    "coulomb_friction_nm",
    "static_friction_nm",
)
# The per-run physical parameters a batch may perturb (all of the above but the board's timing
# and limits, which are the firmware's).
PHYSICAL_PARAMETERS: tuple[str, ...] = (
    "mass_kg",
    "yaw_inertia_kg_m2",
    "supply_voltage_v",
    "armature_resistance_ohm",
    "torque_constant_nm_per_a",
    "back_emf_v_s_per_rad",
    "gear_ratio",
    "rotor_inertia_kg_m2",
    "wheel_inertia_kg_m2",
    "viscous_friction_nm_s_per_rad",
    "coulomb_friction_nm",
    "static_friction_nm",
)
PER_WHEEL_PARAMETERS: tuple[str, ...] = (
    "armature_resistance_ohm",
    "armature_inductance_h",
    "torque_constant_nm_per_a",
    "back_emf_v_s_per_rad",
    "gear_ratio",
    "rotor_inertia_kg_m2",
    "wheel_inertia_kg_m2",
    "viscous_friction_nm_s_per_rad",
    "coulomb_friction_nm",
    "static_friction_nm",
)
"""The motor's and drive train's parameters: one value for every wheel, or one per wheel."""

WheelValue = float | tuple[float, ...]
"""A per-wheel parameter: one number (every wheel) or a tuple of one per wheel."""


def _real(value: object) -> bool:
    return not isinstance(value, bool) and isinstance(value, numbers.Real)


def _checked(label: str, value: object, positive: bool) -> float:
    ok = _real(value) and math.isfinite(value) and (value > 0.0 if positive else value >= 0.0)  # type: ignore[operator, arg-type]
    if not ok:
        bound = "> 0" if positive else ">= 0"
        raise ValueError(f"{label} must be a finite number {bound}, got {value!r}")
    return float(value)  # type: ignore[arg-type]


def _is_list(value: object) -> bool:
    return isinstance(value, np.ndarray) or (
        isinstance(value, Sequence) and not isinstance(value, str | bytes)
    )


def wheel_label(name: str, index: int) -> str:
    """``name[wheel k]`` with k in the package's numbering (1 first) for messages."""
    return f"{name}[wheel {index + 1}]"


@dataclass(frozen=True)
class DynamicPlantConfig:
    """Parameters of the dynamic plant (SI); defaults: a 12 V gear-motor base of the paper's size.

    Sources (docs/design.md, "Default parameters"): L = 0.23 m and 300 ppr from the paper §6;
    the 12 V supply, 30 rad/s limit, 250 Hz loop, 4-tick speed window and loop gains from the
    board design (FIRMWARE-DESIGN, ``omni_base.velocity_loop``); everything else assumed, chosen so
    the wheel's no-load speed at 12 V is ≈ 29 rad/s (the board's kff = 1/30 duty per rad/s).

    A name of ``PER_WHEEL_PARAMETERS`` takes one number (every wheel) or a sequence of one per
    wheel, kept as a tuple; ``wheel_values`` reads either as one per wheel, ``for_wheel`` gives
    one wheel's config. The derived figures (``stall_torque_nm`` ...) are one wheel's: on a
    config whose wheels differ in what they depend on they ask for ``for_wheel``.
    """

    mass_kg: float = 10.0  # assumed: frame, two 12 V batteries, PC, three motors
    yaw_inertia_kg_m2: float = 0.4  # assumed: ≈ a 10 kg disc of radius 0.28 m
    supply_voltage_v: float = 12.0  # board design: 12 V H-bridges
    armature_resistance_ohm: WheelValue = 4.0  # assumed: 3 A stall at 12 V
    armature_inductance_h: WheelValue = 2.5e-3  # assumed; neglected (τ_e = 0.6 ms, design.md)
    torque_constant_nm_per_a: WheelValue = 0.0127  # assumed; = k_e in SI for an ideal DC motor
    back_emf_v_s_per_rad: WheelValue = 0.0127  # assumed: 945 rad/s (9000 rpm) no-load at 12 V
    gear_ratio: WheelValue = 30.0  # assumed: motor turns per wheel turn
    rotor_inertia_kg_m2: WheelValue = 3e-6  # assumed: small can motor
    wheel_inertia_kg_m2: WheelValue = 3.75e-4  # assumed: 0.3 kg omni wheel of radius 0.05 m
    viscous_friction_nm_s_per_rad: WheelValue = 1e-3  # assumed, at the wheel shaft
    coulomb_friction_nm: WheelValue = 0.05  # assumed, at the wheel shaft (gearbox + rollers)
    static_friction_nm: WheelValue = 0.08  # assumed breakaway torque: 6.7 % duty at 12 V
    max_wheel_speed_rad_s: float = 30.0  # board: MAX_WHEEL_SPEED_MRAD_S, targets clamped to it
    velocity_gains: VelocityLoopGains = field(default_factory=VelocityLoopGains)
    loop_rate_hz: float = CONTROL_RATE_HZ  # board: CONTROL_RATE_HZ
    speed_window_ticks: int = 4  # board: measured speed over the last 4 ticks (16 ms)
    substep_s: float = 1e-3  # integrator substep (the physics, not the board)
    encoder: EncoderConfig = field(default_factory=EncoderConfig)  # board default: gear 1
    initial_encoder_count: int = 0
    # Traction (omni_base.sim.traction, docs/dynamics.md "Slip"); math.inf: rigid, no slip (D1).
    # Assumed: soft rubber rollers on a clean, dry hard floor (upper end of rubber's 0.6-1.5):
    # grip enough for the paper's scenarios, whose full-duty starts and reversals need μ ≈ 1.2
    # with these motors (docs/dynamics.md "Slip"), so they run as on the rigid contact.
    floor_friction_coefficient: float = 1.5
    traction_slip_speed_m_s: float = 1e-3  # assumed: rolling to sliding within 1 mm/s of slip

    def __post_init__(self) -> None:
        lengths: dict[str, int] = {}
        for name in (*_POSITIVE, *NONNEGATIVE_PARAMETERS):
            value, positive = getattr(self, name), name in _POSITIVE
            if name in PER_WHEEL_PARAMETERS and _is_list(value):
                values = tuple(value)
                if not values:
                    raise ValueError(f"{name}: one number, or one per wheel; got none")
                checked = tuple(
                    _checked(wheel_label(name, i), v, positive) for i, v in enumerate(values)
                )
                lengths[name] = len(checked)
                object.__setattr__(self, name, checked)
            else:
                object.__setattr__(self, name, _checked(name, value, positive))
        if len(set(lengths.values())) > 1:
            counts = ", ".join(f"{name} has {count}" for name, count in lengths.items())
            raise ValueError(f"per-wheel values for different numbers of wheels: {counts}")
        n = max(lengths.values(), default=1)
        static, coulomb = (
            self.wheel_values(k, n) for k in ("static_friction_nm", "coulomb_friction_nm")
        )
        for i, (s, c) in enumerate(zip(static, coulomb)):
            if s < c:
                s_name, c_name = "static_friction_nm", "coulomb_friction_nm"
                if lengths:
                    s_name, c_name = wheel_label(s_name, i), wheel_label(c_name, i)
                raise ValueError(
                    f"{s_name} ({s}) must be >= {c_name} ({c}): a wheel breaks away at the "
                    "higher torque"
                )
        mu = self.floor_friction_coefficient
        if not (_real(mu) and mu > 0.0 and not math.isnan(mu)):  # type: ignore[operator]
            raise ValueError(f"floor_friction_coefficient must be > 0 (inf: rigid), got {mu!r}")
        object.__setattr__(self, "floor_friction_coefficient", float(mu))  # type: ignore[arg-type]
        _checked("traction_slip_speed_m_s", self.traction_slip_speed_m_s, True)
        ticks = self.speed_window_ticks
        if isinstance(ticks, bool) or not isinstance(ticks, numbers.Integral) or ticks < 1:
            raise ValueError(f"speed_window_ticks must be an integer >= 1, got {ticks!r}")
        if not isinstance(self.velocity_gains, VelocityLoopGains):
            raise ValueError(f"velocity_gains must be VelocityLoopGains, got {self.velocity_gains}")
        if not isinstance(self.encoder, EncoderConfig):
            raise ValueError(f"encoder must be an EncoderConfig, got {self.encoder!r}")
        count = self.initial_encoder_count
        if isinstance(count, bool) or not isinstance(count, numbers.Integral):
            raise ValueError(f"initial_encoder_count must be an integer, got {count!r}")

    # --- per wheel -----------------------------------------------------------------------------
    @property
    def per_wheel(self) -> bool:
        """Whether any parameter is given one per wheel (even if the values are equal)."""
        return any(isinstance(getattr(self, name), tuple) for name in PER_WHEEL_PARAMETERS)

    def wheel_values(self, name: str, n_wheels: int = 3) -> tuple[float, ...]:
        """A parameter as one value per wheel (a single number repeated)."""
        value = getattr(self, name)
        if not isinstance(value, tuple):
            return (value,) * n_wheels
        if len(value) != n_wheels:
            raise ValueError(
                f"{name} has {len(value)} values, one per wheel, but the base has {n_wheels} wheels"
            )
        return value

    def for_wheel(self, index: int) -> DynamicPlantConfig:
        """Wheel ``index``'s config (0 = wheel 1): its per-wheel values as single numbers."""
        changes = {}
        for name in PER_WHEEL_PARAMETERS:
            value = getattr(self, name)
            if isinstance(value, tuple):
                if not 0 <= index < len(value):
                    raise IndexError(f"wheel index {index} out of range for {len(value)} wheels")
                changes[name] = value[index]
        return replace(self, **changes)

    def _one(self, name: str) -> float:
        """A per-wheel parameter that must be one number for a one-wheel figure."""
        value = getattr(self, name)
        if not isinstance(value, tuple):
            return value
        if all(v == value[0] for v in value):
            return value[0]
        raise ValueError(
            f"{name} differs between the wheels {value}: take the figure of one wheel, "
            "config.for_wheel(index)"
        )

    # --- derived figures (one wheel's) ---------------------------------------------------------
    def _motor(self) -> tuple[float, float, float]:
        """N, k_t, R_a of the wheels (one set: see ``_one``)."""
        return (
            self._one("gear_ratio"),
            self._one("torque_constant_nm_per_a"),
            self._one("armature_resistance_ohm"),
        )

    @property
    def wheel_shaft_inertia_kg_m2(self) -> float:
        """J_w = N²·J_rotor + J_wheel: what one wheel's drive train weighs at the wheel shaft."""
        return self._one("gear_ratio") ** 2 * self._one("rotor_inertia_kg_m2") + self._one(
            "wheel_inertia_kg_m2"
        )

    @property
    def electrical_time_constant_s(self) -> float:
        """τ_e = L_a / R_a, the lag the model neglects (design.md compares it with τ_m)."""
        return self._one("armature_inductance_h") / self._one("armature_resistance_ohm")

    @property
    def drive_nm_per_v(self) -> float:
        """N·k_t/R_a: wheel-shaft torque per volt at standstill."""
        n, k_t, r_a = self._motor()
        return n * k_t / r_a

    @property
    def stall_torque_nm(self) -> float:
        """Wheel-shaft torque at full duty and standstill: N·k_t·V_supply/R_a."""
        n, k_t, r_a = self._motor()
        return n * k_t * self.supply_voltage_v / r_a

    @property
    def back_emf_damping_nm_s_per_rad(self) -> float:
        """N²·k_t·k_e/R_a: the motor's own speed damping at the wheel shaft (terminals driven)."""
        n, k_t, r_a = self._motor()
        return n**2 * k_t * self._one("back_emf_v_s_per_rad") / r_a

    def steady_wheel_speed_rad_s(self, voltage_v: float) -> float:
        """Speed of a wheel held at ``voltage_v`` against its own friction, no load (D9)."""
        push = self.drive_nm_per_v * abs(voltage_v)
        if push <= self._one("static_friction_nm"):
            return 0.0  # below breakaway: it never starts
        damping = self.back_emf_damping_nm_s_per_rad + self._one("viscous_friction_nm_s_per_rad")
        return math.copysign((push - self._one("coulomb_friction_nm")) / damping, voltage_v)
