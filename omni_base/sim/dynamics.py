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
one base (B = 1) behind the same ``Plant`` interface as the kinematic plants;
``omni_base.sim.terminal_driven.TerminalDrivenBase`` is one base driven at its motor terminals
(the coupled twin's model).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from omni_base.kinematics import BaseGeometry, Pose2D, Velocity2D
from omni_base.sim.dynamic_config import (  # (its users may import the config from here too)
    NONNEGATIVE_PARAMETERS,
    PER_WHEEL_PARAMETERS,
    PHYSICAL_PARAMETERS,
    DynamicPlantConfig,
    wheel_label,
)
from omni_base.sim.stiction import MAX_STICK_ITERATIONS, stick_events
from omni_base.sim.traction import SlipContact, slip_substep
from omni_base.sim.traction_scalar import ScalarSlipSubstep
from omni_base.velocity_loop import VelocityLoopGains, WheelVelocityLoop

_ORIGIN = Pose2D(0.0, 0.0, 0.0)
NS_PER_S = 1_000_000_000
WIRE_SPEED_STEP_RAD_S = 1e-3  # the board receives int32 mrad/s (docs/serial-protocol.md)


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
    Wheels with their own motor parameters get the one set the board runs placed on the wheel
    with the weakest drive (the smallest g: it needs the largest gains for the same poles).
    """
    if not (math.isfinite(bandwidth_rad_s) and bandwidth_rad_s > 0.0):
        raise ValueError(f"bandwidth_rad_s must be > 0, got {bandwidth_rad_s!r}")
    if not (math.isfinite(damping) and damping > 0.0):
        raise ValueError(f"damping must be > 0, got {damping!r}")
    core = DynamicsCore(geometry, config, np.zeros((1, 3)), lambda t, m: np.zeros_like(t))
    g_inverse = np.linalg.pinv(core.G[0])
    inertia = float(np.linalg.eigvalsh(g_inverse.T @ core.M[0] @ g_inverse).max())
    wheels = [config.for_wheel(i) for i in range(geometry.n_wheels)] if config.per_wheel else []
    wheel = min(wheels, key=lambda c: c.stall_torque_nm) if wheels else config
    gain = wheel.stall_torque_nm
    damping_nm = wheel.back_emf_damping_nm_s_per_rad + wheel.viscous_friction_nm_s_per_rad
    kp = max((2.0 * damping * bandwidth_rad_s * inertia - damping_nm) / gain, 0.0)
    ki = bandwidth_rad_s**2 * inertia / gain
    kff = wheel.gear_ratio * wheel.back_emf_v_s_per_rad / wheel.supply_voltage_v  # type: ignore[operator]
    return VelocityLoopGains.from_wire(*VelocityLoopGains(kff=kff, kp=kp, ki=ki).to_wire())


VelocityLaw = Callable[[np.ndarray, np.ndarray], np.ndarray]


def motor_matrix(geometry: BaseGeometry) -> np.ndarray:
    """G of (D1), n×3: wheel speeds (rad/s, motor sign) = G · body twist (eq. 6 at θ = 0)."""
    return np.array([geometry.wheel_speeds_from_body(*unit) for unit in np.eye(3)]).T


def body_matrix(geometry: BaseGeometry) -> np.ndarray:
    """3×n: body twist = this · wheel speeds (eq. 12 in the body frame, least squares)."""
    n = geometry.n_wheels
    return np.array([geometry.body_twist_from_wheels(unit) for unit in np.eye(n)]).T


def seconds_to_ns(t_s: float) -> int:
    """A duration in s as the model's clock counts it: whole nanoseconds (rounded)."""
    if not math.isfinite(t_s):
        raise ValueError(f"time must be finite, got {t_s!r}")
    return round(t_s * NS_PER_S)


def _per_run(value: object, runs: int, name: str) -> np.ndarray:
    array = np.broadcast_to(np.asarray(value, dtype=float), (runs,)).copy()
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite")
    return array


def _per_wheel(value: object, runs: int, n: int, name: str, per_run: bool) -> np.ndarray:
    """A per-wheel parameter as runs×n: a config's number or tuple (one per wheel), or a
    ``parameters`` override (one number, one per run, or runs×n)."""
    array = np.asarray(value, dtype=float)
    if per_run and array.ndim == 1:
        array = array[:, None]  # one value per run, for all its wheels
    elif not per_run and array.ndim == 1 and array.shape[0] != n:
        raise ValueError(f"{name} has {array.shape[0]} values, one per wheel, but the base has {n}")
    try:
        array = np.broadcast_to(array, (runs, n)).copy()
    except ValueError:
        raise ValueError(f"{name}: expected runs×wheels values, got shape {array.shape}") from None
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite")
    return array


def _wheel_space(g: np.ndarray, per_wheel: np.ndarray) -> np.ndarray:
    """Gᵀ·diag(x)·G per run: a per-wheel quantity (inertia, damping) seen by the body."""
    return np.einsum("bki,bk,bkj->bij", g, per_wheel, g)


class DynamicsCore:
    """B dynamic bases advanced together (numpy arrays; per-run physical parameters).

    ``parameters`` may override any name of ``PHYSICAL_PARAMETERS`` with one value per run (a
    per-wheel one, ``PER_WHEEL_PARAMETERS``, also with a B×n array: per run and wheel);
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
        overrides = dict(parameters or {})
        unknown = set(overrides) - set(PHYSICAL_PARAMETERS)
        if unknown:
            raise ValueError(f"unknown dynamic parameter {sorted(unknown)[0]!r}")
        p: dict[str, np.ndarray] = {}
        for name in PHYSICAL_PARAMETERS:
            per_run = name in overrides
            value = overrides[name] if per_run else getattr(config, name)
            if name in PER_WHEEL_PARAMETERS:
                p[name] = _per_wheel(value, runs, n, name, per_run)
            else:
                p[name] = _per_run(value, runs, name)
            low = 0.0 if name in NONNEGATIVE_PARAMETERS else np.finfo(float).tiny
            bad = np.argwhere(p[name] < low)
            if bad.size:
                where = wheel_label(name, int(bad[0][1])) if p[name].ndim == 2 else name
                run = int(bad[0][0])
                raise ValueError(f"{where} out of range in run {run}: {p[name][tuple(bad[0])]!r}")
        below = np.argwhere(p["static_friction_nm"] < p["coulomb_friction_nm"])
        if below.size:
            wheel = wheel_label("static_friction_nm", int(below[0][1]))
            raise ValueError(f"{wheel} must be >= coulomb_friction_nm in every run")
        if motor_rows is None:
            motor_rows = np.broadcast_to(motor_matrix(geometry), (runs, n, 3))
        self.G = np.array(motor_rows, dtype=float)
        self.GT = np.transpose(self.G, (0, 2, 1))
        # Per run and wheel (B×n): each drive train's inertia, torque and damping (D3-D6).
        jw = p["gear_ratio"] ** 2 * p["rotor_inertia_kg_m2"] + p["wheel_inertia_kg_m2"]
        self.mass = p["mass_kg"]
        mb = np.zeros((runs, 3, 3))
        mb[:, 0, 0] = mb[:, 1, 1] = p["mass_kg"]
        mb[:, 2, 2] = p["yaw_inertia_kg_m2"]
        self.M = mb + _wheel_space(self.G, jw)  # (D6): reflected wheel inertias
        self.body_mass, self.wheel_inertia = mb, jw  # the model with slip keeps them apart
        drive = p["gear_ratio"] * p["torque_constant_nm_per_a"] / p["armature_resistance_ohm"]
        emf_damping = drive * p["gear_ratio"] * p["back_emf_v_s_per_rad"]
        viscous = p["viscous_friction_nm_s_per_rad"]
        # Gᵀ·diag(D)·G of (D7) with the drivers on (back-EMF damping + viscous) and off (open
        # terminals: viscous only), and the torque per unit duty N·k_t·V/R_a.
        self._damping_on = _wheel_space(self.G, emf_damping + viscous)
        self._damping_off = _wheel_space(self.G, viscous)
        self.wheel_damping_on, self.wheel_damping_off = emf_damping + viscous, viscous
        self._drive_nm_per_v = drive
        self._supply_v = p["supply_voltage_v"]
        self._torque_per_duty = drive * self._supply_v[:, None]
        self.coulomb = self._coulomb = p["coulomb_friction_nm"]
        self.static = self._static = p["static_friction_nm"]
        # Traction: rigid (D1) at μ = ∞, else the contact with slip (omni_base.sim.traction).
        self.slip: SlipContact | None = None
        if math.isfinite(config.floor_friction_coefficient):
            if not np.all(jw > 0.0):
                raise ValueError(
                    "a wheel without inertia needs the rigid contact "
                    "(floor_friction_coefficient = inf): with slip its rotation is a state"
                )
            self.slip = SlipContact(
                runs,
                n,
                config.floor_friction_coefficient,
                config.traction_slip_speed_m_s,
                p["mass_kg"],
                self.G,
            )
        # One run (the twin, the scalar plant): the same substep in floats, several times faster.
        self._scalar_slip = ScalarSlipSubstep(self) if self.slip and runs == 1 else None
        # State.
        self.pose = poses.copy()
        self.twist = np.zeros((runs, 3))
        self.wheel_speeds = np.zeros((runs, n))
        self.wheel_angles = np.zeros((runs, n))
        self.stuck = np.ones((runs, n), dtype=bool)  # at rest at power-up
        # Stalled wheels (a jammed gearbox, an obstacle): held at rest whatever the torque, the
        # others and the base moving on under that constraint (``stall_wheel``).
        self.locked = np.zeros((runs, n), dtype=bool)
        self.enabled = np.ones(runs, dtype=bool)
        self.duty = np.zeros((runs, n))
        self.duty_override: np.ndarray | None = None
        self.targets = np.zeros((runs, n))
        self.saturated_ticks = np.zeros(runs, dtype=int)  # board ticks with any wheel at ±1 duty
        self.ticks = 0
        # The clock counts whole nanoseconds (a Python int: exact for any run length, where a
        # float sum of steps drifts; the twin compares it with the harness's time exactly).
        self.t_ns = 0
        self._tick = 0
        self._tick_ns = seconds_to_ns(1.0 / config.loop_rate_hz)
        self._substep_ns = seconds_to_ns(config.substep_s)
        if self._substep_ns < 1 or self._tick_ns < 1:
            raise ValueError("substep_s and 1/loop_rate_hz must be at least 1 ns")
        self._counts_per_rad = config.encoder.counts_per_wheel_rev / (2.0 * math.pi)
        self._offset = config.initial_encoder_count
        window = config.speed_window_ticks
        self._window = window
        self._history = np.repeat(self.counts()[:, :, None], window, axis=2)
        self._history_index = 0
        self._speed_per_count = 1.0 / (self._counts_per_rad * window * (1.0 / config.loop_rate_hz))

    def set_supply_voltage(self, volts: float) -> None:
        """The H-bridges' supply from now on, every run (a battery's sagging voltage)."""
        self._supply_v = np.full(self.runs, float(volts))
        self._torque_per_duty = self._drive_nm_per_v * self._supply_v[:, None]

    @property
    def supply_voltage_v(self) -> np.ndarray:
        return self._supply_v

    @property
    def torque_per_duty(self) -> np.ndarray:
        """N·k_t·V_supply/R_a per run and wheel: the wheel-shaft torque at full duty."""
        return self._torque_per_duty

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
    @property
    def t_s(self) -> float:
        """Simulated time, s (from the exact ``t_ns``)."""
        return self.t_ns / NS_PER_S

    def advance(self, dt_s: float) -> None:
        """Advance every run by dt_s (to the ns): board ticks at their times, substeps between."""
        self.advance_ns(seconds_to_ns(dt_s))

    def advance_ns(self, dt_ns: int) -> None:
        """``advance`` by a whole number of nanoseconds: the clock ends exactly dt_ns later."""
        end = self.t_ns + dt_ns
        substep, tick = self._substep_ns, self._tick_ns
        while self.t_ns < end:
            next_tick = self._tick * tick
            if self.t_ns >= next_tick:
                self._board_tick()
                self._tick += 1
                next_tick += tick
            h = min(substep, next_tick - self.t_ns, end - self.t_ns)
            self._physics(h / NS_PER_S)
            self.t_ns += h

    def advance_physics(self, dt_s: float) -> None:
        """Advance by dt_s (to the ns) with ``duty`` and ``enabled`` held as they are: no board
        tick. The entry point for a motor board outside the model (the firmware in simavr, the
        coupled twin of docs/firmware-sim.md): it sets the duties from its pins, this turns them
        into terminal voltages duty·V_supply (D4) and runs the same substeps as ``advance``.
        """
        self.advance_physics_ns(seconds_to_ns(dt_s))

    def advance_physics_ns(self, dt_ns: int) -> None:
        """``advance_physics`` by a whole number of nanoseconds (exactly)."""
        end = self.t_ns + dt_ns
        substep = self._substep_ns
        while self.t_ns < end:
            h = min(substep, end - self.t_ns)
            self._physics(h / NS_PER_S)
            self.t_ns += h

    def save_state(self) -> tuple[np.ndarray | int, ...]:
        """Pose, twist, wheels, stiction, inputs, time (ns) and stalls, for ``restore_state``."""
        arrays = (self.pose, self.twist, self.wheel_speeds, self.wheel_angles, self.stuck)
        inputs = (self.enabled.copy(), self.duty.copy())
        traction = () if self.slip is None else (self.slip.slip_m_s.copy(),)
        return (*(a.copy() for a in arrays), *inputs, self.t_ns, self.locked.copy(), *traction)

    def restore_state(self, state: tuple[np.ndarray | int, ...]) -> None:
        """Back to a ``save_state`` snapshot (the board-loop state is not part of it)."""
        pose, twist, speeds, angles, stuck, enabled, duty, t_ns, locked, *traction = state
        if self.slip is not None and traction:
            self.slip.slip_m_s = np.array(traction[0])
        self.pose, self.twist = np.array(pose), np.array(twist)
        self.wheel_speeds, self.wheel_angles = np.array(speeds), np.array(angles)
        self.stuck, self.enabled, self.duty = np.array(stuck), np.array(enabled), np.array(duty)
        self.t_ns = int(t_ns)  # type: ignore[call-overload]
        self.locked = np.array(locked)

    def stall_wheel(self, run: int, index: int, stalled: bool = True) -> None:
        """Stall wheel ``index`` (0 = wheel 1) of run ``run`` from now on, or release it. A
        stalled wheel is held at ω = 0 by a constraint whose torque has no limit, the others
        and the body moving on under it (D7: always in the stuck set S); a turning wheel stops
        within the next substep, with the impulse that takes. Released, it is a wheel at rest:
        static friction holds it until its torque breaks it away (D8)."""
        if not (0 <= run < self.runs and 0 <= index < self.n):
            raise IndexError(f"no wheel {index} in run {run} ({self.runs} runs of {self.n} wheels)")
        self.locked[run, index] = bool(stalled)

    def _physics(self, h: float) -> None:
        """One substep of (D6)–(D8): trapezoidal linear terms, exact stick constraints."""
        if self._scalar_slip is not None:
            self._scalar_slip.step(self, h)
            return
        if self.slip is not None:
            slip_substep(self, h)
            return
        runs, n = self.runs, self.n
        v, w = self.twist, self.wheel_speeds
        locked = self.locked
        stuck = self.stuck | locked
        enabled = self.enabled
        if enabled.all():
            damping, torque = self._damping_on, self._torque_per_duty * self.duty
        elif not enabled.any():
            damping, torque = self._damping_off, np.zeros((runs, n))
        else:
            damping = np.where(enabled[:, None, None], self._damping_on, self._damping_off)
            torque = np.where(enabled[:, None], self._torque_per_duty, 0.0) * self.duty
        coriolis = np.zeros((runs, 3, 3))
        mw = self.mass * v[:, 2]
        coriolis[:, 0, 1] = -mw
        coriolis[:, 1, 0] = mw
        k = 0.5 * h * (coriolis + damping)
        lhs = self.M + k
        base_rhs = np.einsum("bij,bj->bi", self.M - k, v)
        kkt = np.zeros((runs, 3 + n, 3 + n))
        kkt[:, :3, :3] = lhs
        eye = np.eye(n, dtype=bool)
        friction_sign = np.sign(w)
        rhs = np.zeros((runs, 3 + n))
        for _ in range(MAX_STICK_ITERATIONS):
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
            changed, friction_sign, stuck = stick_events(
                stuck, holding, w_new, friction_sign, self._static, locked
            )
            if not changed:
                break
        w_new = np.where(stuck, 0.0, w_new)
        v_new = np.where(stuck.all(axis=1)[:, None], 0.0, v_new)
        self.stuck = stuck
        self.wheel_angles += 0.5 * h * (w + w_new)
        mean = 0.5 * (v + v_new)
        _advance_poses(self.pose, mean * h)
        self.twist, self.wheel_speeds = v_new, w_new

    def advance_poses(self, displacement: np.ndarray) -> None:
        """Move the poses along the exact arc of body displacements (B×3)."""
        _advance_poses(self.pose, displacement)

    def kinetic_energy_j(self) -> np.ndarray:
        """½·vᵀ·M·v per run: body plus reflected wheel and rotor inertias (J); with slip the
        wheels' own ½·J·ω²."""
        if self.slip is not None:
            body = 0.5 * np.einsum("bi,bij,bj->b", self.twist, self.body_mass, self.twist)
            return body + 0.5 * np.sum(self.wheel_inertia * self.wheel_speeds**2, axis=1)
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


def wheel_index(index: int, n: int) -> int:
    """A wheel index (0 = wheel 1) checked against n wheels."""
    if isinstance(index, bool) or not isinstance(index, int):
        raise TypeError(f"wheel index must be an integer, got {index!r}")
    if not 0 <= index < n:
        raise IndexError(f"wheel index {index} out of range for {n} wheels")
    return index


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
    def t_ns(self) -> int:
        """Simulated time in whole nanoseconds (exact: the steps are rounded to the ns)."""
        return self._core.t_ns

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

    def stall_wheel(self, index: int, stalled: bool = True) -> None:
        """Fault hook: hold wheel ``index`` (0 = wheel 1) at rest, whatever its motor does, or
        release it (``DynamicsCore.stall_wheel``)."""
        self._core.stall_wheel(0, wheel_index(index, self._n), stalled)

    @property
    def stalled_wheels(self) -> tuple[bool, ...]:
        return tuple(bool(s) for s in self._core.locked[0])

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
