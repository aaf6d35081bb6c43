"""Wheel–floor traction with slip (omni_base.sim.traction, docs/dynamics.md "Slip"): the curve,
the implicit solve, the rigid limit, slip on a low-grip floor and a stalled wheel dragged, and
the paper's scenarios at the default grip as on the rigid contact."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from omni_base.control import ControllerConfig
from omni_base.kinematics import BaseGeometry
from omni_base.sim.batch import scenario_batch
from omni_base.sim.dynamics import DynamicPlant, DynamicPlantConfig, tuned_velocity_gains
from omni_base.sim.scenarios import PAPER_BASE_RADIUS_M, SCENARIOS
from omni_base.sim.terminal_driven import TerminalDrivenBase
from omni_base.sim.traction import (
    GRAVITY_M_S2,
    solve_slip,
    traction_force_n,
    traction_stiffness_n_s_per_m,
)
from omni_base.sim.traction_scalar import solve_slip_one

GEOMETRY = BaseGeometry(wheel_radius_m=0.05, base_radius_m=PAPER_BASE_RADIUS_M)
RIGID = DynamicPlantConfig(floor_friction_coefficient=math.inf)
DEFAULT = DynamicPlantConfig()
LIMIT_N = DEFAULT.floor_friction_coefficient * DEFAULT.mass_kg * GRAVITY_M_S2 / 3

slips = st.floats(-10.0, 10.0, allow_nan=False)


@given(slips, st.floats(0.1, 100.0), st.floats(1e-4, 0.1))
def test_the_traction_force_never_exceeds_mu_n_and_opposes_the_slip(slip, limit, width) -> None:
    force = float(traction_force_n(np.array(slip), np.array(limit), width))
    assert abs(force) <= limit
    assert force * slip >= 0.0  # the floor pushes the rim back: the contact only dissipates
    assert float(traction_force_n(np.array(-slip), np.array(limit), width)) == -force
    assert float(traction_stiffness_n_s_per_m(np.array(slip), np.array(limit), width)) >= 0.0


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(-2.0, 2.0), min_size=3, max_size=3),
    st.lists(st.floats(-1.0, 1.0), min_size=9, max_size=9),
    st.floats(1e-5, 1e-1),
    st.floats(1e-4, 1e-2),
)
def test_the_implicit_slip_solve_meets_its_equation_within_the_force_limit(
    free, entries, scale, width
) -> None:
    """s = s_free − Mo·F(s) (T2) for any positive definite mobility, stiff or soft; the
    one-run solve in floats (traction_scalar) gives the same slips within 1e-9 relative."""
    a = np.array(entries).reshape(3, 3)
    mobility = scale * (a @ a.T + 0.1 * np.eye(3))[None]
    free_slip = np.array([free])
    limit = np.full((1, 3), LIMIT_N)
    s = solve_slip(free_slip, mobility, limit, width, np.zeros((1, 3)))
    force = traction_force_n(s, limit, width)
    residual = s - free_slip + np.einsum("bij,bj->bi", mobility, force)
    assert np.abs(residual).max() < 1e-9
    assert np.all(np.abs(force) <= limit)
    one = solve_slip_one(free, mobility[0].tolist(), limit[0].tolist(), width, [0.0] * 3)
    assert one == pytest.approx(s[0].tolist(), rel=1e-9, abs=1e-12)


def _drive(config: DynamicPlantConfig, body_twist, seconds: float) -> DynamicPlant:
    plant = DynamicPlant(GEOMETRY, config)
    command = GEOMETRY.wheel_speeds_from_body(*body_twist)
    for _ in range(round(seconds / 0.01)):
        plant.step(command, 0.01)
    return plant


def test_the_rigid_limit_reproduces_the_model_without_slip() -> None:
    """μ → ∞ (10⁴ here) on the slip model gives the rigid contact's run (D1): 1.5 s of a hard
    start, diagonal with a turn, within 0.05 mm and 0.01 mrad (the creep left at μ = 10⁴)."""
    twist = (0.3, -0.2, 0.8)
    rigid = _drive(RIGID, twist, 1.5)
    grippy = _drive(replace(DEFAULT, floor_friction_coefficient=1e4), twist, 1.5)
    assert rigid.core.slip is None and grippy.core.slip is not None
    a, b = rigid.pose, grippy.pose
    assert math.hypot(a.x - b.x, a.y - b.y) < 5e-5
    assert abs(a.theta - b.theta) < 1e-5
    assert np.allclose(rigid.wheel_angles_rad, grippy.wheel_angles_rad, atol=1e-3)
    assert rigid.encoder_counts == pytest.approx(grippy.encoder_counts, abs=1)


def test_on_a_low_grip_floor_a_hard_start_spins_the_wheels() -> None:
    """μ = 0.1 (a wet or dusty floor): full duty from rest asks ~3× the grip; each driven
    wheel's encoder turns more than its contact point travels, and the base falls behind."""
    floor = replace(DEFAULT, floor_friction_coefficient=0.1)
    twist = (0.4, 0.0, 0.0)  # wheels 2 and 3 drive, wheel 1 is across the motion
    plant = _drive(floor, twist, 0.5)
    rigid = _drive(RIGID, twist, 0.5)
    rim = np.array(plant.wheel_angles_rad) * GEOMETRY.wheel_radius_m
    travel = plant.core.slip.contact_travel_m[0]
    for i in (1, 2):
        assert abs(rim[i]) > abs(travel[i]) + 0.01  # more than 1 cm of spin in 0.5 s
        assert rim[i] * travel[i] > 0.0
    assert plant.pose.x < rigid.pose.x - 0.01
    force = plant.core.slip.force_n()
    limit = 0.1 * floor.mass_kg * GRAVITY_M_S2 / 3
    assert np.all(np.abs(force) <= limit)
    # The same start at the default grip does not slip: rim and contact agree to 0.2 mm.
    grippy = _drive(DEFAULT, twist, 0.5)
    rim = np.array(grippy.wheel_angles_rad) * GEOMETRY.wheel_radius_m
    assert np.abs(rim - grippy.core.slip.contact_travel_m[0]).max() < 2e-4


def test_a_stalled_wheel_is_dragged_by_the_others() -> None:
    """Wheel 3 stalled, wheels 1 and 2 at full duty: the floor under wheel 3 slides (its
    contact travels while the wheel stands, the force on it at μN) where the rigid contact
    would hold it with whatever force it takes."""
    floor = replace(DEFAULT, floor_friction_coefficient=0.3)
    base = TerminalDrivenBase(GEOMETRY, floor)
    base.stall_wheel(2)
    base.drive((1.0, 1.0, 0.0), True, 1.0)
    contact = base.core.slip
    assert base.wheel_angles_rad[2] == 0.0 and base.wheel_speeds_rad_s[2] == 0.0
    # The others turn the base about it (its rigid motion) and drag it: 1.1 cm in 1 s here.
    assert abs(contact.contact_travel_m[0, 2]) > 0.005
    limit = 0.3 * floor.mass_kg * GRAVITY_M_S2 / 3
    assert abs(contact.force_n()[0, 2]) == pytest.approx(limit, rel=1e-3)
    rigid = TerminalDrivenBase(GEOMETRY, RIGID)
    rigid.stall_wheel(2)
    rigid.drive((1.0, 1.0, 0.0), True, 1.0)
    g = rigid.core.G[0]
    assert abs(g[2] @ rigid.core.twist[0]) < 1e-9  # held: its contact does not move


@pytest.mark.parametrize("enabled", [False, True])
def test_with_slip_the_energy_never_rises_and_the_base_comes_to_rest(enabled) -> None:
    """The contact only takes energy out (F·s ≥ 0); a sliding base with spinning wheels on a
    low-grip floor comes to rest, exactly, its wheels stuck."""
    plant = DynamicPlant(GEOMETRY, replace(DEFAULT, floor_friction_coefficient=0.2))
    plant.set_driver_enabled(enabled)
    core = plant.core
    core.twist[0] = (0.5, 0.2, -2.0)
    core.wheel_speeds[0] = (5.0, -3.0, 8.0)  # not rolling with the body: slipping
    core.stuck[:] = False
    energy = plant.kinetic_energy_j
    for _ in range(1000):
        plant.step((0.0, 0.0, 0.0), 0.01)
        now = plant.kinetic_energy_j
        assert now <= energy + 1e-12, (energy, now)
        energy = now
    assert energy == 0.0 and plant.stuck_wheels == (True, True, True)


def test_a_wheel_without_inertia_needs_the_rigid_contact() -> None:
    config = replace(DEFAULT, rotor_inertia_kg_m2=0.0, wheel_inertia_kg_m2=0.0)
    with pytest.raises(ValueError, match="rigid contact"):
        DynamicPlant(GEOMETRY, config)
    DynamicPlant(GEOMETRY, replace(config, floor_friction_coefficient=math.inf))
    with pytest.raises(ValueError, match="floor_friction_coefficient"):
        DynamicPlantConfig(floor_friction_coefficient=0.0)
    with pytest.raises(ValueError, match="traction_slip_speed_m_s"):
        DynamicPlantConfig(traction_slip_speed_m_s=-1.0)


SCENARIO_S = 3.0  # the starts: where the paper's scenarios ask the most of the contact


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_at_the_default_grip_the_papers_scenarios_run_as_on_the_rigid_contact(name) -> None:
    """The first 3 s (the full-duty starts and reversals, μ ≈ 1.2 needed at most) of every case,
    the tuned board loop, 100 Hz: every end pose within 1.5 mm and 0.1° of the rigid contact's,
    the worst final error within 0.5 mm (the creep of the tanh at 1 mm/s; the full runs are
    the table of docs/dynamics.md)."""
    scenario = SCENARIOS[name]
    runs = scenario.n_cases
    gains = tuned_velocity_gains(GEOMETRY, DEFAULT)
    out = []
    for config in (RIGID, DEFAULT):
        out.append(
            scenario_batch(
                scenario,
                GEOMETRY,
                ControllerConfig(),
                np.full((runs, 3), 5.0),
                np.full((runs, 3), 0.2),
                plant="dynamic",
                plant_config=replace(config, velocity_gains=gains),
                duration_s=SCENARIO_S,
                rate_hz=100.0,
            )
        )
    rigid, grip = out
    apart = np.hypot(*(rigid.final_pose[:, :2] - grip.final_pose[:, :2]).T)
    assert apart.max() < 1.5e-3
    assert np.abs(rigid.final_pose[:, 2] - grip.final_pose[:, 2]).max() < math.radians(0.1)
    worst = rigid.final_position_error_m.max() - grip.final_position_error_m.max()
    assert abs(worst) < 5e-4
