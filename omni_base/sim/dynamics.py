"""Dynamic plant: a rigid base on three omni wheels, DC gear-motors, friction and the board's loop.

The paper's future work (§7): mass, motor torque, static friction and actuator saturation. The
derivation, its assumptions and the default parameters (each with its source) are in
``docs/design.md`` ("Dynamic plant"), equations (D1)–(D9); the short form:

- body twist v = [vx vy ωz] in base_link; wheel speeds ω = G·v with G = P(0)·diag(sign)/R
  (rigid traction: no slip along each drive direction, free rollers across it) (D1);
- motor i, inductance neglected: torque at the wheel shaft τ_i = N·k_t·(V_i − N·k_e·ω_i)/R_a,
  V_i = duty_i·V_supply with ``|duty_i| ≤ 1`` (the H-bridge's saturation) (D3, D4);
- wheel friction f_i = b·ω_i + τ_c·sign(ω_i) while turning; at rest the wheel sticks while the
  torque needed to hold it stays within the breakaway torque τ_s (D5);
- (M_b + J_w·GᵀG)·v̇ + M_b·c(v) = Gᵀ·(τ − f), M_b = diag(m, m, J), c = ωz·[−vy, vx, 0]; the
  wheel and rotor inertias J_w = N²·J_rotor + J_wheel reflect into the mass matrix (D6);
- integrated per substep with the trapezoidal rule on the linear terms and the Coriolis operator
  frozen at the start of the substep (skew: it does no work), stuck wheels as exact constraints
  ω_i = 0 solved with their holding torques (D7, D8); the pose moves along the exact arc.

Between the wheel commands and the voltages sits the motor board: every 1/``loop_rate_hz`` it
measures each wheel speed from encoder count differences over ``speed_window_ticks`` ticks and
runs the board's velocity loop, ``omni_base.velocity_loop`` (the one definition, mirrored by the
firmware's C), whose ``ArrayVelocityLoop`` is the same law on numpy arrays for the batch runner.

``DynamicsCore`` advances B bases at once as numpy arrays (per-run parameters); ``DynamicPlant`` is
one base (B = 1) behind the same ``Plant`` interface as the kinematic plants.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from omni_base.kinematics import BaseGeometry, Pose2D, Velocity2D
from omni_base.odometry import EncoderConfig
from omni_base.sim.battery import Battery
from omni_base.velocity_loop import CONTROL_RATE_HZ, VelocityLoopGains, WheelVelocityLoop

_ORIGIN = Pose2D(0.0, 0.0, 0.0)
_EPS_S = 1e-12  # time comparisons: a tick due within this is due now
_MAX_STICK_ITERATIONS = 5
WIRE_SPEED_STEP_RAD_S = 1e-3  # the board receives int32 mrad/s (docs/serial-protocol.md)

# Parameters that must be > 0 (the rest: >= 0); name → unit for the error message.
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
_NONNEGATIVE = (
    "armature_inductance_h",
    "rotor_inertia_kg_m2",
    "wheel_inertia_kg_m2",
    "viscous_friction_nm_s_per_rad",
    "coulomb_friction_nm",
    "static_friction_nm",
)
# The per-run physical parameters a batch may perturb (all of _POSITIVE/_NONNEGATIVE but the
# board's timing and limits, which are the firmware's).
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


def _real(value: object) -> bool:
    return not isinstance(value, bool) and isinstance(value, numbers.Real)


@dataclass(frozen=True)
class DynamicPlantConfig:
    """Parameters of the dynamic plant (SI); defaults: a 12 V gear-motor base of the paper's size.

    Sources (docs/design.md, "Default parameters"): L = 0.23 m and 300 ppr from the paper §6;
    the 12 V supply, 30 rad/s limit, 250 Hz loop, 4-tick speed window and loop gains from the
    board design (FIRMWARE-DESIGN, ``omni_base.velocity_loop``); everything else assumed, chosen so
    the wheel's no-load speed at 12 V is ≈ 29 rad/s (the board's kff = 1/30 duty per rad/s).
    """

    mass_kg: float = 10.0  # assumed: frame, two 12 V batteries, PC, three motors
    yaw_inertia_kg_m2: float = 0.4  # assumed: ≈ a 10 kg disc of radius 0.28 m
    supply_voltage_v: float = 12.0  # board design: 12 V H-bridges
    armature_resistance_ohm: float = 4.0  # assumed: 3 A stall at 12 V
    armature_inductance_h: float = 2.5e-3  # assumed; neglected (τ_e = 0.6 ms, see design.md)
    torque_constant_nm_per_a: float = 0.0127  # assumed; = k_e in SI for an ideal DC motor
    back_emf_v_s_per_rad: float = 0.0127  # assumed: 945 rad/s (9000 rpm) no-load motor at 12 V
    gear_ratio: float = 30.0  # assumed: motor turns per wheel turn
    rotor_inertia_kg_m2: float = 3e-6  # assumed: small can motor
    wheel_inertia_kg_m2: float = 3.75e-4  # assumed: 0.3 kg omni wheel of radius 0.05 m
    viscous_friction_nm_s_per_rad: float = 1e-3  # assumed, at the wheel shaft
    coulomb_friction_nm: float = 0.05  # assumed, at the wheel shaft (gearbox + rollers)
    static_friction_nm: float = 0.08  # assumed breakaway torque: 6.7 % duty at 12 V
    max_wheel_speed_rad_s: float = 30.0  # board: MAX_WHEEL_SPEED_MRAD_S, targets clamped to it
    velocity_gains: VelocityLoopGains = field(default_factory=VelocityLoopGains)
    loop_rate_hz: float = CONTROL_RATE_HZ  # board: CONTROL_RATE_HZ
    speed_window_ticks: int = 4  # board: measured speed over the last 4 ticks (16 ms)
    substep_s: float = 1e-3  # integrator substep (the physics, not the board)
    encoder: EncoderConfig = field(default_factory=EncoderConfig)  # board default: gear 1
    initial_encoder_count: int = 0

    def __post_init__(self) -> None:
        for name in _POSITIVE:
            value = getattr(self, name)
            if not (_real(value) and math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
            object.__setattr__(self, name, float(value))
        for name in _NONNEGATIVE:
            value = getattr(self, name)
            if not (_real(value) and math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
            object.__setattr__(self, name, float(value))
        if self.static_friction_nm < self.coulomb_friction_nm:
            raise ValueError(
                f"static_friction_nm ({self.static_friction_nm}) must be >= coulomb_friction_nm "
                f"({self.coulomb_friction_nm}): a wheel breaks away at the higher torque"
            )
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

    @property
    def wheel_shaft_inertia_kg_m2(self) -> float:
        """J_w = N²·J_rotor + J_wheel: what one wheel's drive train weighs at the wheel shaft."""
        return self.gear_ratio**2 * self.rotor_inertia_kg_m2 + self.wheel_inertia_kg_m2

    @property
    def electrical_time_constant_s(self) -> float:
        """τ_e = L_a / R_a, the lag the model neglects (design.md compares it with τ_m)."""
        return self.armature_inductance_h / self.armature_resistance_ohm

    @property
    def stall_torque_nm(self) -> float:
        """Wheel-shaft torque at full duty and standstill: N·k_t·V_supply/R_a."""
        return (
            self.gear_ratio
            * self.torque_constant_nm_per_a
            * self.supply_voltage_v
            / self.armature_resistance_ohm
        )

    @property
    def back_emf_damping_nm_s_per_rad(self) -> float:
        """N²·k_t·k_e/R_a: the motor's own speed damping at the wheel shaft (terminals driven)."""
        return (
            self.gear_ratio**2
            * self.torque_constant_nm_per_a
            * self.back_emf_v_s_per_rad
            / self.armature_resistance_ohm
        )

    def steady_wheel_speed_rad_s(self, voltage_v: float) -> float:
        """Speed of a wheel held at ``voltage_v`` against its own friction, no load (D9)."""
        drive = self.gear_ratio * self.torque_constant_nm_per_a / self.armature_resistance_ohm
        push = drive * abs(voltage_v)
        if push <= self.static_friction_nm:
            return 0.0  # below breakaway: it never starts
        damping = self.back_emf_damping_nm_s_per_rad + self.viscous_friction_nm_s_per_rad
        return math.copysign((push - self.coulomb_friction_nm) / damping, voltage_v)


def tuned_velocity_gains(
    geometry: BaseGeometry,
    config: DynamicPlantConfig,
    bandwidth_rad_s: float = 12.0,
    damping: float = 0.7,
) -> VelocityLoopGains:
    """Board loop gains placed on the dynamic model (the dynamics-aware variant, design.md D10).

    Per wheel, with the heaviest wheel-space inertia J (largest eigenvalue of G⁻ᵀ·M·G⁻¹), the
    torque per unit duty g = N·k_t·V/R_a and the damping D = N²·k_t·k_e/R_a + b, the PI loop
    gives J·s² + (D + g·kp)·s + g·ki: kp = (2ζω_n·J − D)/g, ki = ω_n²·J/g; kff = N·k_e/V (the
    duty that holds a frictionless wheel at its target). Rounded to the wire's 1e-4 (SET_GAINS).
    """
    if not (math.isfinite(bandwidth_rad_s) and bandwidth_rad_s > 0.0):
        raise ValueError(f"bandwidth_rad_s must be > 0, got {bandwidth_rad_s!r}")
    if not (math.isfinite(damping) and damping > 0.0):
        raise ValueError(f"damping must be > 0, got {damping!r}")
    core = DynamicsCore(geometry, config, np.zeros((1, 3)), lambda t, m: np.zeros_like(t))
    g_inverse = np.linalg.pinv(core.G[0])
    inertia = float(np.linalg.eigvalsh(g_inverse.T @ core.M[0] @ g_inverse).max())
    gain = config.stall_torque_nm
    damping_nm = config.back_emf_damping_nm_s_per_rad + config.viscous_friction_nm_s_per_rad
    kp = max((2.0 * damping * bandwidth_rad_s * inertia - damping_nm) / gain, 0.0)
    ki = bandwidth_rad_s**2 * inertia / gain
    kff = config.gear_ratio * config.back_emf_v_s_per_rad / config.supply_voltage_v
    return VelocityLoopGains.from_wire(*VelocityLoopGains(kff=kff, kp=kp, ki=ki).to_wire())


VelocityLaw = Callable[[np.ndarray, np.ndarray], np.ndarray]


def motor_matrix(geometry: BaseGeometry) -> np.ndarray:
    """G of (D1), n×3: wheel speeds (rad/s, motor sign) = G · body twist (eq. 6 at θ = 0)."""
    return np.array([geometry.wheel_speeds_from_body(*unit) for unit in np.eye(3)]).T


def body_matrix(geometry: BaseGeometry) -> np.ndarray:
    """3×n: body twist = this · wheel speeds (eq. 12 in the body frame, least squares)."""
    n = geometry.n_wheels
    return np.array([geometry.body_twist_from_wheels(unit) for unit in np.eye(n)]).T


def _per_run(value: object, runs: int, name: str) -> np.ndarray:
    array = np.broadcast_to(np.asarray(value, dtype=float), (runs,)).copy()
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite")
    return array


class DynamicsCore:
    """B dynamic bases advanced together (numpy arrays; per-run physical parameters).

    ``parameters`` may override any name of ``PHYSICAL_PARAMETERS`` with one value per run;
    ``motor_rows`` (B×n×3) may give each run its own wheel geometry G (default: ``geometry``'s).
    ``law(targets, measured) -> duty`` is the board's velocity loop for all B×n wheels.
    """

    def __init__(
        self,
        geometry: BaseGeometry,
        config: DynamicPlantConfig,
        poses: np.ndarray,
        law: VelocityLaw,
        parameters: dict[str, np.ndarray] | None = None,
        motor_rows: np.ndarray | None = None,
    ) -> None:
        poses = np.array(poses, dtype=float, ndmin=2)
        if poses.shape[1:] != (3,) or not np.all(np.isfinite(poses)):
            raise ValueError(f"poses must be finite B×3, got shape {poses.shape}")
        runs, n = poses.shape[0], geometry.n_wheels
        self.runs, self.n = runs, n
        self.config = config
        self._law = law
        values = {name: getattr(config, name) for name in PHYSICAL_PARAMETERS}
        for name, value in (parameters or {}).items():
            if name not in values:
                raise ValueError(f"unknown dynamic parameter {name!r}")
            values[name] = value
        p = {name: _per_run(v, runs, name) for name, v in values.items()}
        for name in PHYSICAL_PARAMETERS:
            low = 0.0 if name in _NONNEGATIVE else np.finfo(float).tiny
            if np.any(p[name] < low):
                raise ValueError(f"{name} out of range in a run: {p[name].min()!r}")
        if np.any(p["static_friction_nm"] < p["coulomb_friction_nm"]):
            raise ValueError("static_friction_nm must be >= coulomb_friction_nm in every run")
        if motor_rows is None:
            motor_rows = np.broadcast_to(motor_matrix(geometry), (runs, n, 3))
        self.G = np.array(motor_rows, dtype=float)
        self.GT = np.transpose(self.G, (0, 2, 1))
        gtg = self.GT @ self.G
        self._GtG = gtg
        jw = p["gear_ratio"] ** 2 * p["rotor_inertia_kg_m2"] + p["wheel_inertia_kg_m2"]
        self.mass = p["mass_kg"]
        mb = np.zeros((runs, 3, 3))
        mb[:, 0, 0] = mb[:, 1, 1] = p["mass_kg"]
        mb[:, 2, 2] = p["yaw_inertia_kg_m2"]
        self.M = mb + jw[:, None, None] * gtg  # (D6): reflected wheel inertias
        drive = p["gear_ratio"] * p["torque_constant_nm_per_a"] / p["armature_resistance_ohm"]
        self._drive_nm_per_v = drive
        self._emf_damping = drive * p["gear_ratio"] * p["back_emf_v_s_per_rad"]
        self._viscous = p["viscous_friction_nm_s_per_rad"]
        self._coulomb = p["coulomb_friction_nm"][:, None]
        self._static = p["static_friction_nm"][:, None]
        self._supply_v = p["supply_voltage_v"]
        # State.
        self.pose = poses.copy()
        self.twist = np.zeros((runs, 3))
        self.wheel_speeds = np.zeros((runs, n))
        self.wheel_angles = np.zeros((runs, n))
        self.stuck = np.ones((runs, n), dtype=bool)  # at rest at power-up
        self.enabled = np.ones(runs, dtype=bool)
        self.duty = np.zeros((runs, n))
        self.duty_override: np.ndarray | None = None
        self.targets = np.zeros((runs, n))
        self.saturated_ticks = np.zeros(runs, dtype=int)  # board ticks with any wheel at ±1 duty
        self.ticks = 0
        self.t_s = 0.0
        self._tick = 0
        self._tick_s = 1.0 / config.loop_rate_hz
        self._counts_per_rad = config.encoder.counts_per_wheel_rev / (2.0 * math.pi)
        self._offset = config.initial_encoder_count
        window = config.speed_window_ticks
        self._window = window
        self._history = np.repeat(self.counts()[:, :, None], window, axis=2)
        self._history_index = 0
        self._speed_per_count = 1.0 / (self._counts_per_rad * window * self._tick_s)

    def set_supply_voltage(self, volts: float) -> None:
        """The H-bridges' supply from now on, every run (a battery's sagging voltage)."""
        self._supply_v = np.full(self.runs, float(volts))

    @property
    def supply_voltage_v(self) -> np.ndarray:
        return self._supply_v

    # --- encoder and board ---------------------------------------------------------------------
    def counts(self) -> np.ndarray:
        """Unwrapped encoder counts (B×n, float holding integers): floor(angle·k) + offset."""
        return np.floor(self.wheel_angles * self._counts_per_rad) + self._offset

    def set_targets(self, targets: np.ndarray) -> None:
        """Wheel speed commands as the board receives them: clamped, in whole mrad/s."""
        limit = self.config.max_wheel_speed_rad_s
        clipped = np.clip(targets, -limit, limit)
        self.targets = np.round(clipped / WIRE_SPEED_STEP_RAD_S) * WIRE_SPEED_STEP_RAD_S

    def _board_tick(self) -> None:
        counts = self.counts()
        window = self._window
        # The ring holds the last `window` readings: the slot written now held the one from
        # `window` ticks ago, the start of the measuring window.
        self._history_index = (self._history_index + 1) % window
        oldest = self._history[:, :, self._history_index].copy()
        self._history[:, :, self._history_index] = counts
        measured = (counts - oldest) * self._speed_per_count
        duty = self._law(self.targets, measured)
        self.duty = duty if self.duty_override is None else self.duty_override
        self.saturated_ticks += (np.abs(self.duty) >= 1.0).any(axis=1)
        self.ticks += 1

    # --- time ----------------------------------------------------------------------------------
    def advance(self, dt_s: float) -> None:
        """Advance every run by dt_s: board ticks at their times, physics in substeps between."""
        end = self.t_s + dt_s
        substep = self.config.substep_s
        while self.t_s < end - _EPS_S:
            next_tick = self._tick * self._tick_s
            if self.t_s >= next_tick - _EPS_S:
                self._board_tick()
                self._tick += 1
                next_tick = self._tick * self._tick_s
            h = min(substep, next_tick - self.t_s, end - self.t_s)
            self._physics(h)
            self.t_s = end if end - self.t_s - h <= _EPS_S else self.t_s + h

    def advance_physics(self, dt_s: float) -> None:
        """Advance by dt_s with ``duty`` and ``enabled`` held as they are: no board tick.

        The entry point for a motor board outside the model (the firmware in simavr, the
        coupled twin of docs/firmware-sim.md): it sets the duties from its pins, this turns them
        into terminal voltages duty·V_supply (D4) and runs the same substeps as ``advance``.
        """
        end = self.t_s + dt_s
        substep = self.config.substep_s
        while self.t_s < end - _EPS_S:
            h = min(substep, end - self.t_s)
            self._physics(h)
            self.t_s = end if end - self.t_s - h <= _EPS_S else self.t_s + h

    def save_state(self) -> tuple[np.ndarray | float, ...]:
        """Pose, twist, wheels, stiction, inputs and time, for ``restore_state``."""
        arrays = (self.pose, self.twist, self.wheel_speeds, self.wheel_angles, self.stuck)
        return (*(a.copy() for a in arrays), self.enabled.copy(), self.duty.copy(), self.t_s)

    def restore_state(self, state: tuple[np.ndarray | float, ...]) -> None:
        """Back to a ``save_state`` snapshot (the board-loop state is not part of it)."""
        pose, twist, speeds, angles, stuck, enabled, duty, t_s = state
        self.pose, self.twist = np.array(pose), np.array(twist)
        self.wheel_speeds, self.wheel_angles = np.array(speeds), np.array(angles)
        self.stuck, self.enabled, self.duty = np.array(stuck), np.array(enabled), np.array(duty)
        self.t_s = float(t_s)  # type: ignore[arg-type]

    def _physics(self, h: float) -> None:
        """One substep of (D6)–(D8): trapezoidal linear terms, exact stick constraints."""
        runs, n = self.runs, self.n
        v, w, stuck = self.twist, self.wheel_speeds, self.stuck.copy()
        enabled = self.enabled
        damping = np.where(enabled, self._emf_damping, 0.0) + self._viscous  # (B,)
        torque = np.where(enabled, self._drive_nm_per_v * self._supply_v, 0.0)[:, None] * self.duty
        coriolis = np.zeros((runs, 3, 3))
        mw = self.mass * v[:, 2]
        coriolis[:, 0, 1] = -mw
        coriolis[:, 1, 0] = mw
        k = 0.5 * h * (coriolis + damping[:, None, None] * self._GtG)
        lhs = self.M + k
        base_rhs = np.einsum("bij,bj->bi", self.M - k, v)
        kkt = np.zeros((runs, 3 + n, 3 + n))
        kkt[:, :3, :3] = lhs
        eye = np.eye(n, dtype=bool)
        friction_sign = np.sign(w)
        rhs = np.zeros((runs, 3 + n))
        for _ in range(_MAX_STICK_ITERATIONS):
            free = ~stuck
            coulomb = np.where(free, self._coulomb * friction_sign, 0.0)
            rhs[:, :3] = base_rhs + h * np.einsum("bij,bj->bi", self.GT, torque - coulomb)
            kkt[:, :3, 3:] = h * self.GT * stuck[:, None, :]
            kkt[:, 3:, :3] = self.G * stuck[:, :, None]
            kkt[:, 3:, 3:] = eye & free[:, :, None]
            x = np.linalg.solve(kkt, rhs[:, :, None])[:, :, 0]
            v_new = x[:, :3]
            holding = x[:, 3:]
            w_new = np.einsum("bij,bj->bi", self.G, v_new)
            # Stuck wheels whose holding torque exceeds breakaway start to turn that way; moving
            # wheels that reach or cross zero in the substep stop and are checked for sticking.
            breakaway = stuck & (np.abs(holding) > self._static)
            arrives = free & (w_new * friction_sign <= 0.0)
            if not (breakaway.any() or arrives.any()):
                break
            friction_sign = np.where(breakaway, np.sign(holding), friction_sign)
            stuck = (stuck & ~breakaway) | arrives
        w_new = np.where(stuck, 0.0, w_new)
        v_new = np.where(stuck.all(axis=1)[:, None], 0.0, v_new)
        self.stuck = stuck
        self.wheel_angles += 0.5 * h * (w + w_new)
        mean = 0.5 * (v + v_new)
        _advance_poses(self.pose, mean * h)
        self.twist, self.wheel_speeds = v_new, w_new

    def kinetic_energy_j(self) -> np.ndarray:
        """½·vᵀ·M·v per run: body plus reflected wheel and rotor inertias (J)."""
        return 0.5 * np.einsum("bi,bij,bj->b", self.twist, self.M, self.twist)


def _advance_poses(pose: np.ndarray, displacement: np.ndarray) -> None:
    """Exact arc for body displacements (B×3, a twist held for 1 s), in place; θ unwrapped."""
    dx_b, dy_b, dtheta = displacement[:, 0], displacement[:, 1], displacement[:, 2]
    half = 0.5 * dtheta
    small = np.abs(half) < 1e-4
    safe = np.where(small, 1.0, half)
    scale = np.where(small, 1.0 - half * half / 6.0, np.sin(safe) / safe)
    heading = pose[:, 2] + half
    c, s = np.cos(heading), np.sin(heading)
    pose[:, 0] += (c * dx_b - s * dy_b) * scale
    pose[:, 1] += (s * dx_b + c * dy_b) * scale
    pose[:, 2] += dtheta


def _scalar_law(loops: list[WheelVelocityLoop]) -> VelocityLaw:
    def law(targets: np.ndarray, measured: np.ndarray) -> np.ndarray:
        duty = [
            loop.step(float(t), float(m))[0] for loop, t, m in zip(loops, targets[0], measured[0])
        ]
        return np.array([duty])

    return law


class DynamicPlant:
    """One dynamic base (``Plant`` interface): wheel commands → board loop → motors → body.

    ``step(commands, dt)`` sends the commands to the simulated board (clamped to
    ``max_wheel_speed_rad_s``, whole mrad/s) and advances the physics by dt. The velocity loop is
    ``omni_base.velocity_loop.WheelVelocityLoop`` itself, one per wheel.
    """

    def __init__(
        self,
        geometry: BaseGeometry,
        config: DynamicPlantConfig | None = None,
        pose: Pose2D = _ORIGIN,
    ) -> None:
        config = DynamicPlantConfig() if config is None else config
        if not isinstance(config, DynamicPlantConfig):
            raise TypeError(f"config must be a DynamicPlantConfig, got {config!r}")
        self._geometry = geometry
        self._config = config
        self._n = geometry.n_wheels
        dt = 1.0 / config.loop_rate_hz
        self.velocity_loops = [
            WheelVelocityLoop(config.velocity_gains, dt) for _ in range(geometry.n_wheels)
        ]
        start = [float(v) for v in pose]
        if not all(math.isfinite(v) for v in start):
            raise ValueError(f"pose must be finite, got {pose!r}")
        self._core = DynamicsCore(
            geometry, config, np.array([start]), _scalar_law(self.velocity_loops)
        )
        self._modulus = 1 << config.encoder.counter_bits

    @property
    def config(self) -> DynamicPlantConfig:
        return self._config

    @property
    def geometry(self) -> BaseGeometry:
        return self._geometry

    @property
    def core(self) -> DynamicsCore:
        return self._core

    @property
    def pose(self) -> Pose2D:
        """True pose (world frame, heading unwrapped)."""
        return Pose2D(*(float(v) for v in self._core.pose[0]))

    @property
    def t_s(self) -> float:
        return self._core.t_s

    @property
    def wheel_angles_rad(self) -> tuple[float, ...]:
        return tuple(float(a) for a in self._core.wheel_angles[0])

    @property
    def wheel_speeds_rad_s(self) -> tuple[float, ...]:
        return tuple(float(w) for w in self._core.wheel_speeds[0])

    @property
    def body_twist(self) -> Velocity2D:
        return Velocity2D(*(float(v) for v in self._core.twist[0]))

    @property
    def encoder_counts(self) -> tuple[int, ...]:
        """Raw counter values (unsigned, wrapped to counter_bits), one per wheel."""
        return tuple(int(c) % self._modulus for c in self._core.counts()[0])

    @property
    def duty(self) -> tuple[float, ...]:
        """PWM duty the board applies now, per wheel (−1 … 1)."""
        return tuple(float(d) for d in self._core.duty[0])

    @property
    def stuck_wheels(self) -> tuple[bool, ...]:
        """Wheels held by static friction at the end of the last substep."""
        return tuple(bool(s) for s in self._core.stuck[0])

    @property
    def kinetic_energy_j(self) -> float:
        return float(self._core.kinetic_energy_j()[0])

    def set_driver_enabled(self, enabled: bool) -> None:
        """The H-bridge enable: disabled outputs are open, no current flows (the wheels coast)."""
        self._core.enabled[:] = bool(enabled)

    def set_duty_override(self, duty: Sequence[float] | None) -> None:
        """Open loop: hold these duties (clamped to ±1) instead of the board's loop; None: end."""
        if duty is None:
            self._core.duty_override = None
            return
        values = np.array([[float(d) for d in duty]])
        if values.shape != (1, self._n) or not np.all(np.isfinite(values)):
            raise ValueError(f"expected {self._n} finite duties, got {duty!r}")
        self._core.duty_override = np.clip(values, -1.0, 1.0)
        self._core.duty = self._core.duty_override

    def step(self, wheel_speed_commands_rad_s: Sequence[float], dt_s: float) -> None:
        """Send the wheel commands (rad/s) to the board and advance the physics by ``dt_s``."""
        if not 0.0 <= dt_s < math.inf:
            raise ValueError(f"dt_s must be finite and >= 0, got {dt_s!r}")
        commands = tuple(float(c) for c in wheel_speed_commands_rad_s)
        if len(commands) != self._n:
            raise ValueError(f"expected {self._n} wheel speed commands, got {len(commands)}")
        if not all(map(math.isfinite, commands)):
            raise ValueError(f"wheel speed commands must be finite, got {commands!r}")
        self._core.set_targets(np.array([commands]))
        if dt_s > 0.0:
            self._core.advance(dt_s)


def _no_board_loop(targets: np.ndarray, measured: np.ndarray) -> np.ndarray:
    raise RuntimeError("a terminal-driven base has no board loop: its duties are set from outside")


class TerminalDrivenBase:
    """One dynamic base driven at its motor terminals: the board and its loop are outside.

    The plant of ``DynamicPlant`` (the same ``DynamicsCore`` physics, D1–D9) without the Python
    rendering of the board: whoever drives it, the firmware in simavr for the coupled twin,
    gives per wheel the signed PWM duty (duty × direction, so the terminal voltage is
    duty·V_supply, D4) and the driver enable (off: the terminals are open, the wheels coast), and
    reads the wheel angles back. ``save``/``restore`` let the driver take back part of a step
    when its inputs change inside it.
    """

    def __init__(
        self,
        geometry: BaseGeometry,
        config: DynamicPlantConfig | None = None,
        pose: Pose2D = _ORIGIN,
        battery: Battery | None = None,
    ) -> None:
        config = DynamicPlantConfig() if config is None else config
        if not isinstance(config, DynamicPlantConfig):
            raise TypeError(f"config must be a DynamicPlantConfig, got {config!r}")
        start = [float(v) for v in pose]
        if not all(math.isfinite(v) for v in start):
            raise ValueError(f"pose must be finite, got {pose!r}")
        self.geometry = geometry
        self.config = config
        self.core = DynamicsCore(geometry, config, np.array([start]), _no_board_loop)
        self.core.enabled[:] = False  # a board at power-up holds its drivers off
        # With a battery the supply is its terminal voltage, recomputed at each drive/hold from
        # the duties and the motors' back EMF and held over it (omni_base.sim.battery).
        self.battery = battery
        if battery is not None:
            self.core.set_supply_voltage(battery.open_circuit_v)

    @property
    def supply_v(self) -> float:
        """The H-bridges' supply now: the battery's terminal voltage, or the configured one."""
        return float(self.core.supply_voltage_v[0])

    def _update_supply(self) -> None:
        battery = self.battery
        if battery is None:
            return
        c = self.config
        emf = [c.back_emf_v_s_per_rad * c.gear_ratio * w for w in self.core.wheel_speeds[0]]
        self.core.set_supply_voltage(
            battery.terminal_v(
                self.core.duty[0].tolist(), emf, c.armature_resistance_ohm, self.enabled
            )
        )

    def _advance(self, dt_s: float) -> None:
        self._update_supply()
        self.core.advance_physics(dt_s)
        if self.battery is not None:
            self.battery.draw(dt_s)

    def drive(self, duty: Sequence[float], enabled: bool, dt_s: float) -> None:
        """Hold these signed duties (clamped to ±1) and the enable for ``dt_s`` seconds."""
        values = np.array([[float(d) for d in duty]])
        if values.shape != (1, self.core.n) or not np.all(np.isfinite(values)):
            raise ValueError(f"expected {self.core.n} finite duties, got {duty!r}")
        if not 0.0 <= dt_s < math.inf:
            raise ValueError(f"dt_s must be finite and >= 0, got {dt_s!r}")
        self.core.duty = np.clip(values, -1.0, 1.0)
        self.core.enabled[:] = bool(enabled)
        self._update_supply()
        if dt_s > 0.0:
            self._advance(dt_s)

    def hold(self, dt_s: float) -> None:
        """Advance ``dt_s`` with the inputs as they are."""
        if dt_s <= 0.0:
            return
        core = self.core
        if (
            core.stuck.all()
            and not core.twist.any()
            and not (core.enabled.any() and core.duty.any())
        ):
            # At rest and undriven: every substep would solve to zero holding torque, keep the
            # wheels stuck (D5) and move nothing, so only the time moves (exactly).
            core.t_s += dt_s
            if self.battery is not None:
                self._update_supply()
                self.battery.draw(dt_s)
            return
        self._advance(dt_s)

    def save(self) -> tuple[np.ndarray | float, ...]:
        state = self.core.save_state()
        if self.battery is None:
            return state
        return (*state, self.battery.drawn_c)  # the charge drawn is part of the state too

    def restore(self, state: tuple[np.ndarray | float, ...]) -> None:
        if self.battery is not None:
            *state, drawn = state  # type: ignore[assignment]
            self.battery.drawn_c = float(drawn)  # type: ignore[arg-type]
        self.core.restore_state(tuple(state))

    @property
    def duty(self) -> tuple[float, ...]:
        return tuple(float(d) for d in self.core.duty[0])

    @property
    def enabled(self) -> bool:
        return bool(self.core.enabled[0])

    @property
    def t_s(self) -> float:
        return self.core.t_s

    @property
    def pose(self) -> Pose2D:
        """True pose (world frame, heading unwrapped)."""
        return Pose2D(*(float(v) for v in self.core.pose[0]))

    @property
    def body_twist(self) -> Velocity2D:
        return Velocity2D(*(float(v) for v in self.core.twist[0]))

    @property
    def wheel_angles_rad(self) -> tuple[float, ...]:
        return tuple(float(a) for a in self.core.wheel_angles[0])

    @property
    def wheel_speeds_rad_s(self) -> tuple[float, ...]:
        return tuple(float(w) for w in self.core.wheel_speeds[0])
