"""The dynamic plant (omni_base.sim.dynamics): conservation, friction, stiction, steady state, eq.
(6).

Equation numbers (D1)–(D9) are those of docs/design.md, "Dynamic plant".
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from omni_base.kinematics import BaseGeometry, Pose2D
from omni_base.sim.dynamics import DynamicPlant, DynamicPlantConfig
from omni_base.sim.simulation import IdealPlant, make_plant
from omni_base.velocity_loop import VelocityLoopGains

GEOMETRY = BaseGeometry(wheel_radius_m=0.05, base_radius_m=0.23)
# The identities of the rigid contact (D1): the model with slip has its own, test_traction.py.
FRICTIONLESS = DynamicPlantConfig(
    viscous_friction_nm_s_per_rad=0.0,
    coulomb_friction_nm=0.0,
    static_friction_nm=0.0,
    floor_friction_coefficient=math.inf,
)


def _launch(plant: DynamicPlant, twist: tuple[float, float, float]) -> None:
    """Give the base an initial body twist (m/s, m/s, rad/s), wheels rolling with it."""
    core = plant.core
    core.twist[0] = twist
    core.wheel_speeds[0] = core.G[0] @ core.twist[0]
    core.stuck[:] = False


def _world_momentum(plant: DynamicPlant) -> np.ndarray:
    vx, vy, wz = plant.body_twist
    c, s = math.cos(plant.pose.theta), math.sin(plant.pose.theta)
    m, j = plant.config.mass_kg, plant.config.yaw_inertia_kg_m2
    return np.array([m * (c * vx - s * vy), m * (s * vx + c * vy), j * wz])


def test_no_input_no_friction_massless_wheels_conserve_momentum_and_energy() -> None:
    """Without wheel inertia the ground forces vanish: a free rigid body (D6 with J_w = 0)."""
    config = replace(FRICTIONLESS, rotor_inertia_kg_m2=0.0, wheel_inertia_kg_m2=0.0)
    plant = DynamicPlant(GEOMETRY, config, Pose2D(0.5, -0.2, 0.3))
    plant.set_driver_enabled(False)  # H-bridge off: no current, no torque
    _launch(plant, (0.4, -0.1, 1.5))
    p0, e0 = _world_momentum(plant), plant.kinetic_energy_j
    for _ in range(2000):
        plant.step((0.0, 0.0, 0.0), 0.001)
    # The Coriolis step is a Cayley rotation: its phase error is (h·ωz)³/12 per substep.
    assert np.abs(_world_momentum(plant) - p0).max() < 1e-6 * np.abs(p0).max()
    assert plant.kinetic_energy_j == pytest.approx(e0, rel=1e-12)


def test_no_input_no_friction_with_wheel_inertia_conserves_energy_and_spin() -> None:
    plant = DynamicPlant(GEOMETRY, FRICTIONLESS)
    plant.set_driver_enabled(False)
    _launch(plant, (0.3, 0.1, 1.0))
    e0 = plant.kinetic_energy_j
    for _ in range(2000):
        plant.step((0.0, 0.0, 0.0), 0.001)
    assert plant.kinetic_energy_j == pytest.approx(e0, rel=1e-12)
    assert plant.body_twist.theta_dot == pytest.approx(1.0, rel=1e-12)
    # Pure translation: world momentum (body plus reflected wheel mass) is conserved too.
    plant = DynamicPlant(GEOMETRY, FRICTIONLESS, Pose2D(0.0, 0.0, 0.7))
    plant.set_driver_enabled(False)
    _launch(plant, (0.2, -0.3, 0.0))
    p0 = _world_momentum(plant)
    for _ in range(1000):
        plant.step((0.0, 0.0, 0.0), 0.001)
    assert np.abs(_world_momentum(plant) - p0).max() < 1e-12


@pytest.mark.parametrize("enabled", [False, True])
def test_with_friction_kinetic_energy_never_rises_and_the_base_comes_to_rest(
    enabled: bool,
) -> None:
    # Default viscous, Coulomb and static friction; 10 ms substeps (the property holds for any).
    plant = DynamicPlant(GEOMETRY, DynamicPlantConfig(substep_s=0.01, loop_rate_hz=100.0))
    plant.set_driver_enabled(enabled)  # enabled at zero command: back-EMF braking as well
    _launch(plant, (0.5, 0.2, -2.0))
    energy = plant.kinetic_energy_j
    for _ in range(1000):  # 10 s
        plant.step((0.0, 0.0, 0.0), 0.01)
        now = plant.kinetic_energy_j
        assert now <= energy + 1e-15, (energy, now)
        energy = now
    assert energy == 0.0 and plant.stuck_wheels == (True, True, True)
    assert plant.wheel_speeds_rad_s == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("duties", [(0.05, 0.05, 0.05), (0.06, -0.03, 0.0), (0.0, 0.069, 0.0)])
def test_stiction_holds_the_base_still_under_a_small_push(duties) -> None:
    """Below breakaway (τ_s = 0.08 N·m = 7.0 % duty at 12 V) nothing moves, exactly (D5)."""
    plant = DynamicPlant(GEOMETRY, DynamicPlantConfig(substep_s=0.004), Pose2D(1.0, 2.0, 0.5))
    plant.set_duty_override(duties)
    counts = plant.encoder_counts
    for _ in range(500):  # 2 s
        plant.step((0.0, 0.0, 0.0), 0.004)
        assert plant.stuck_wheels == (True, True, True)
    assert plant.pose == Pose2D(1.0, 2.0, 0.5)
    assert plant.encoder_counts == counts and plant.kinetic_energy_j == 0.0
    # Above it the wheel breaks away.
    plant.set_duty_override((0.0, 0.08, 0.0))
    for _ in range(50):
        plant.step((0.0, 0.0, 0.0), 0.004)
    assert plant.wheel_speeds_rad_s[1] > 0.1


def test_small_wheel_command_stays_still_until_the_integral_breaks_away() -> None:
    """Through the board's loop: kff·0.5 + kp·0.5 = 2.7 % duty does not start a wheel at once."""
    plant = DynamicPlant(GEOMETRY)
    for _ in range(20):
        plant.step((0.5, 0.0, 0.0), 0.001)
    assert plant.pose == Pose2D(0.0, 0.0, 0.0) and plant.stuck_wheels[0]
    for _ in range(500):  # ki·0.5 rad/s adds 0.25 duty per second: breakaway after ~0.17 s
        plant.step((0.5, 0.0, 0.0), 0.001)
    assert not plant.stuck_wheels[0] and plant.wheel_speeds_rad_s[0] > 0.1


def test_zero_commands_on_a_still_base_move_nothing() -> None:
    """Issue 8 for the dynamic plant: zero target = zero duty, friction holds, no creep."""
    plant = DynamicPlant(GEOMETRY, DynamicPlantConfig(substep_s=0.004), Pose2D(0.1, 0.2, 0.3))
    counts = plant.encoder_counts
    for _ in range(10):
        plant.step((0.0, 0.0, 0.0), 1.0)
    assert plant.pose == Pose2D(0.1, 0.2, 0.3) and plant.encoder_counts == counts


@pytest.mark.parametrize(
    ("duties", "config"),
    [
        ((0.0, 0.5, -0.5), DynamicPlantConfig()),  # pure translation along x
        ((0.4, 0.4, 0.4), DynamicPlantConfig()),  # pure rotation
        (
            (0.0, 0.9, -0.9),
            DynamicPlantConfig(mass_kg=4.0, coulomb_friction_nm=0.1, static_friction_nm=0.1),
        ),
    ],
)
def test_steady_wheel_speed_at_constant_voltage_is_the_analytic_value(duties, config) -> None:
    """ω = (N·k_t·V/R_a − τ_c) / (N²·k_t·k_e/R_a + b) for each driven wheel (D9)."""
    # Substeps of 40 ms (the trapezoidal rule has the exact equilibrium at any step size) and a
    # slow board tick, which bounds the substep and does nothing under a duty override.
    plant = DynamicPlant(GEOMETRY, replace(config, substep_s=0.04, loop_rate_hz=25.0))
    plant.set_duty_override(duties)
    for _ in range(20):
        plant.step((0.0, 0.0, 0.0), 1.0)
    expected = [config.steady_wheel_speed_rad_s(d * config.supply_voltage_v) for d in duties]
    assert plant.wheel_speeds_rad_s == pytest.approx(expected, abs=1e-6)


def _stiff(mass_kg: float) -> DynamicPlantConfig:
    """No friction, light body, pure feed-forward kff = N·k_e/V: the motor speed is the target."""
    base = FRICTIONLESS
    kff = base.gear_ratio * base.back_emf_v_s_per_rad / base.supply_voltage_v
    return replace(
        base,
        mass_kg=mass_kg,
        yaw_inertia_kg_m2=mass_kg * 0.04,
        rotor_inertia_kg_m2=0.0,
        wheel_inertia_kg_m2=0.0,
        velocity_gains=VelocityLoopGains(kff=kff, kp=0.0, ki=0.0),
        loop_rate_hz=2000.0,
        substep_s=5e-4,
        max_wheel_speed_rad_s=1000.0,
    )


def test_stiff_motors_without_friction_converge_to_eq_6() -> None:
    """As the mechanical time constant → 0 the dynamic plant becomes the kinematic model."""
    commands = [
        GEOMETRY.wheel_speeds_from_body(0.3, -0.2, 0.8 * math.sin(k * 0.01)) for k in range(500)
    ]

    def deviation(mass_kg: float) -> float:
        dynamic = DynamicPlant(GEOMETRY, _stiff(mass_kg))
        ideal = IdealPlant(GEOMETRY)
        worst = 0.0
        for command in commands:
            dynamic.step(command, 0.002)
            ideal.step(command, 0.002)
            worst = max(worst, math.dist(dynamic.pose[:2], ideal.pose[:2]))
        return worst

    coarse, fine = deviation(1.0), deviation(0.1)
    # The lag τ_m is ∝ mass here, and so is the largest position error (measured: 17 → 1.7 mm).
    assert fine < 2.5e-3 and fine < 0.2 * coarse, (coarse, fine)


def test_board_clamps_and_rounds_targets() -> None:
    plant = DynamicPlant(GEOMETRY)
    plant.step((100.0, -0.00049, 1.23456), 0.0)
    assert plant.core.targets[0].tolist() == [30.0, -0.0, 1.235]


def test_config_validation_and_factory() -> None:
    for bad in (
        {"mass_kg": 0.0},
        {"supply_voltage_v": math.nan},
        {"coulomb_friction_nm": -1.0},
        {"static_friction_nm": 0.01},  # below Coulomb
        {"speed_window_ticks": 0},
        {"encoder": 1200},
    ):
        with pytest.raises(ValueError):
            DynamicPlantConfig(**bad)
    config = DynamicPlantConfig()
    assert config.electrical_time_constant_s < 1e-3  # why L_a is neglected (design.md)
    assert 28.0 < config.steady_wheel_speed_rad_s(12.0) < 30.0
    plant = make_plant("dynamic", GEOMETRY, Pose2D(1.0, 0.0, 0.0))
    assert isinstance(plant, DynamicPlant) and plant.pose == Pose2D(1.0, 0.0, 0.0)
    with pytest.raises(TypeError):
        DynamicPlant(GEOMETRY, object())
    with pytest.raises(ValueError):
        plant.step((math.nan, 0.0, 0.0), 0.01)


def test_sim_driver_builds_the_dynamic_plant_from_its_parameters() -> None:
    """sim_driver's `plant: dynamic`: shared encoder and speed limit, other values the defaults."""
    from omni_base.nodes.plumbing import parameter_spec as ps

    values = dict(ps.defaults(ps.SIM_DRIVER_NODE_PARAMS))
    values.update(plant="dynamic", plant_max_wheel_speed_rad_s=20.0, encoder_gear_ratio=2.0)
    config = ps.plant_config_from_values(values)
    assert isinstance(config, DynamicPlantConfig)
    assert config.encoder == ps.encoder_from_values(values)
    assert config.max_wheel_speed_rad_s == 20.0
    assert config.mass_kg == DynamicPlantConfig().mass_kg
    plant = make_plant(values["plant"], ps.geometry_from_values(values), config=config)
    plant.step((0.0, 0.0, 0.0), 0.02)
    assert plant.encoder_counts == (0, 0, 0)


def test_tuned_board_gains_place_the_model_poles_and_damp_the_wheel_step() -> None:
    """The dynamics-aware variant (D10): kp, ki from the heaviest wheel-space inertia."""
    from omni_base.sim.dynamics import tuned_velocity_gains

    config = DynamicPlantConfig()
    gains = tuned_velocity_gains(GEOMETRY, config, bandwidth_rad_s=12.0, damping=0.7)
    assert gains.to_wire() == VelocityLoopGains.from_wire(*gains.to_wire()).to_wire()
    g = config.stall_torque_nm
    d = config.back_emf_damping_nm_s_per_rad + config.viscous_friction_nm_s_per_rad
    # Heaviest mode of this base: pure translation, J = R²·m/1.5 + J_w (paper layout).
    inertia = GEOMETRY.wheel_radius_m**2 * config.mass_kg / 1.5 + config.wheel_shaft_inertia_kg_m2
    omega_n = math.sqrt(g * gains.ki / inertia)
    zeta = (d + g * gains.kp) / (2.0 * omega_n * inertia)
    assert omega_n == pytest.approx(12.0, rel=1e-3) and zeta == pytest.approx(0.7, rel=1e-3)

    def overshoot(velocity_gains: VelocityLoopGains) -> float:
        plant = DynamicPlant(GEOMETRY, replace(config, velocity_gains=velocity_gains))
        command = GEOMETRY.wheel_speeds_from_body(0.3, 0.0, 0.0)
        peak = 0.0
        for _ in range(300):
            plant.step(command, 0.005)
            peak = max(peak, plant.body_twist.x_dot)
        return peak / 0.3 - 1.0

    firmware, tuned = overshoot(VelocityLoopGains()), overshoot(gains)
    assert firmware > 0.3 and tuned < 0.15, (firmware, tuned)  # ζ ≈ 0.3 against 0.7


def test_sim_driver_board_velocity_loop_choice() -> None:
    from omni_base.nodes.plumbing import parameter_spec as ps
    from omni_base.sim.dynamics import tuned_velocity_gains

    values = dict(ps.defaults(ps.SIM_DRIVER_NODE_PARAMS), plant="dynamic")
    assert ps.plant_config_from_values(values).velocity_gains == VelocityLoopGains()
    values["board_velocity_loop"] = "tuned"
    config = ps.plant_config_from_values(values)
    assert config.velocity_gains == tuned_velocity_gains(ps.geometry_from_values(values), config)
    values["board_velocity_loop"] = "fast"
    with pytest.raises(ValueError, match="board_velocity_loop"):
        ps.plant_config_from_values(values)


def test_a_stalled_wheel_is_held_at_rest_and_the_base_moves_on_under_it() -> None:
    """DynamicsCore.stall_wheel: the wheel's speed is exactly 0 whatever its motor does, the
    body's twist stays consistent with the wheels (ω = G·v, D1) and moves in what the constraint
    leaves (with three wheels: the motion that turns the other two); released, the wheel is at
    rest and breaks away again when its torque exceeds the static friction. (The rigid contact:
    with slip, test_traction.py.)"""
    from omni_base.sim.terminal_driven import TerminalDrivenBase

    base = TerminalDrivenBase(GEOMETRY, DynamicPlantConfig(floor_friction_coefficient=math.inf))
    base.drive((0.6, -0.6, 0.3), True, 0.3)
    assert min(map(abs, base.wheel_speeds_rad_s)) > 1.0
    base.stall_wheel(2)
    angle = base.wheel_angles_rad[2]
    base.drive((0.6, -0.6, 1.0), True, 0.001)  # full push on the stalled wheel
    stopped_at = base.wheel_angles_rad[2]
    assert abs(stopped_at - angle) < 0.5 * 0.001 * 10.0  # half a substep of travel at most
    start = base.pose
    base.drive((0.6, -0.6, 1.0), True, 0.5)
    core = base.core
    assert base.wheel_speeds_rad_s[2] == 0.0 and base.wheel_angles_rad[2] == stopped_at
    assert np.allclose(core.G[0] @ core.twist[0], core.wheel_speeds[0], atol=1e-12)
    assert math.hypot(base.pose.x - start.x, base.pose.y - start.y) > 0.05
    assert min(abs(w) for w in base.wheel_speeds_rad_s[:2]) > 1.0 and base.stalled_wheels[2]
    copy = TerminalDrivenBase(GEOMETRY)
    copy.restore(base.save())  # the stall is part of the state
    assert copy.stalled_wheels == (False, False, True)
    base.stall_wheel(2, False)
    base.drive((0.6, -0.6, 1.0), True, 0.05)
    assert abs(base.wheel_speeds_rad_s[2]) > 0.1 and not base.stalled_wheels[2]
    with pytest.raises(IndexError, match="wheel index 3 out of range for 3 wheels"):
        base.stall_wheel(3)
    plant = DynamicPlant(GEOMETRY)
    plant.stall_wheel(0)
    for _ in range(100):
        plant.step((5.0, 5.0, 5.0), 0.004)
    assert plant.wheel_speeds_rad_s[0] == 0.0 and plant.duty[0] > 0.3  # the loop pushes on
