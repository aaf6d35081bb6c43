"""The paper's scenarios in closed loop: the error dynamics of eq. (15)/(19) and convergence."""

import math

import numpy as np
import pytest

from omni_base.angles import wrap_angle
from omni_base.control import ControllerConfig
from omni_base.kinematics import BaseGeometry, Pose2D
from omni_base.sim.closed_loop import run_case, run_scenario
from omni_base.sim.scenarios import SCENARIOS
from omni_base.sim.simulation import PlantConfig

GEOMETRY = BaseGeometry(base_radius_m=0.23)
KP, KI = 5.0, 0.2


def closed_form_error(e0: float, t: np.ndarray) -> np.ndarray:
    """e(t) of ė = −K_p·e − K_I·∫e, e(0) = e0, ∫e(0) = 0: roots of s² + K_p·s + K_I."""
    d = math.sqrt(KP * KP - 4 * KI)
    r1, r2 = (-KP + d) / 2, (-KP - d) / 2
    return e0 / (r1 - r2) * (r1 * np.exp(r1 * t) - r2 * np.exp(r2 * t))


GOALS = [
    *((SCENARIOS["sim-5.1"].start, g) for g in SCENARIOS["sim-5.1"].goals),
    *((SCENARIOS["exp-6.1"].start, g) for g in SCENARIOS["exp-6.1"].goals),
    (Pose2D(1.0, -2.0, math.radians(170.0)), Pose2D(-3.0, 0.5, math.radians(-150.0))),
]


@pytest.mark.parametrize(("start", "goal"), GOALS)
def test_ideal_plant_follows_the_closed_loop_error_dynamics(start, goal):
    """Each axis obeys ė = −K_p·e − K_I·∫e to 1e-3 of the initial error, over the whole run.

    The residual is the sample-and-hold of a continuous law at 1 kHz: at most
    K_p·dt/(2e) ≈ 9.2e-4 of the initial error (the Euler factor (1 − K_p·dt)^k against e^(−K_p·t)).
    """
    r = run_case(GEOMETRY, ControllerConfig(), start, goal=goal, rate_hz=1000.0, duration_s=10.0)
    e0 = (start.x - goal.x, start.y - goal.y, wrap_angle(start.theta - goal.theta))
    errors = np.column_stack(
        [
            r.pose[:, 0] - goal.x,
            r.pose[:, 1] - goal.y,
            [wrap_angle(a - goal.theta) for a in r.pose[:, 2]],
        ]
    )
    scale_position = math.hypot(e0[0], e0[1])
    for axis in range(3):
        scale = scale_position if axis < 2 else abs(e0[2])
        deviation = np.abs(errors[:, axis] - closed_form_error(e0[axis], r.t_s)).max()
        assert deviation <= 1e-3 * scale, f"axis {axis}: {deviation / scale:.2e} of e0"


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_every_scenario_converges_with_the_ideal_plant(name):
    scenario = SCENARIOS[name]
    results = run_scenario(scenario, GEOMETRY, rate_hz=1000.0)
    assert len(results) == scenario.n_cases
    for r in results:
        s = r.summary(scenario.trajectory is not None)
        # The slow PI mode (errata 6, τ ≈ 25 s) leaves < 1 % of the initial error at the end.
        assert s.final_position_error_m <= 0.01 * s.initial_position_error_m, s
        assert s.final_heading_error_rad <= 0.01, s
        assert s.time_to_band_s <= 1.0, s  # inside the 1 % band within a second, and stays
        pos = r.position_error_m
        half = len(pos) // 2
        assert np.all(np.diff(pos[half:]) <= 1e-12), "error must keep shrinking"


@pytest.mark.parametrize("name", ["exp-6.1", "exp-6.2", "exp-6.3", "exp-6.4"])
def test_experiments_converge_on_the_realistic_plant_with_bounded_drift(name):
    """Lag, 300 ppr encoders, noise and slip: error and odometry drift stay within 2 cm."""
    scenario = SCENARIOS[name]
    config = ControllerConfig(max_wheel_speed_rad_s=PlantConfig().max_wheel_speed_rad_s)
    results = run_scenario(scenario, GEOMETRY, config, plant="realistic", rate_hz=100.0)
    for r in results:
        s = r.summary(scenario.trajectory is not None)
        assert s.final_position_error_m <= 0.02, s
        assert s.final_heading_error_rad <= math.radians(2.0), s
        assert s.odometry_drift_m <= 0.02, s
        if scenario.trajectory is not None:
            assert s.tracking_rms_m <= 0.015, s


@pytest.mark.parametrize(
    ("goal", "rate_hz", "tolerance_m"),
    [
        (Pose2D(10.0, 0.0, 3.0), 1000.0, 1e-5),
        (Pose2D(10.0, 0.0, 3.0), 100.0, 2e-4),
        (Pose2D(1.0, 0.0, math.radians(90.0)), 50.0, 2e-4),
        (Pose2D(1.0, 0.0, math.radians(-90.0)), 50.0, 2e-4),
    ],
)
def test_wheel_limit_keeps_a_turning_base_on_the_straight_line(goal, rate_hz, tolerance_m):
    """Errata 8 in closed loop on the 3-wheel path: scaled, not clipped, and no bend from the turn.

    Per-wheel clipping, or predicting the mid-hold heading at the unlimited turn rate, moves
    the base off the x axis by centimetres at these rates.
    """
    config = ControllerConfig(max_wheel_speed_rad_s=30.0)
    r = run_case(GEOMETRY, config, Pose2D(0, 0, 0), goal=goal, rate_hz=rate_hz, duration_s=4.0)
    assert np.abs(r.wheel_speeds_rad_s).max() <= 30.0 + 1e-9
    assert np.abs(r.wheel_speeds_rad_s).max() >= 30.0 - 1e-6  # the limit was active
    deviation = np.abs(r.pose[:, 1]).max()
    assert deviation <= tolerance_m, f"left the straight line by {deviation:.2e} m"


def test_saturated_law_converges_at_bounded_speed():
    config = ControllerConfig(law="saturated", saturation=(0.2, 0.2, 0.4))
    r = run_case(
        GEOMETRY,
        config,
        Pose2D(0, 0, 0),
        goal=Pose2D(3.0, 4.0, 1.0),
        rate_hz=200.0,
        duration_s=10.0,
    )
    speed = np.hypot(*np.diff(r.pose[:, :2], axis=0).T) / np.diff(r.t_s)
    assert speed.max() <= math.hypot(1.0, 1.0) + 1e-9  # K_p·sat per axis
    assert r.position_error_m[-1] <= 1e-3
    assert abs(r.heading_error_rad[-1]) <= 1e-3


def test_run_case_rejects_bad_arguments():
    with pytest.raises(ValueError, match="rate"):
        run_case(GEOMETRY, ControllerConfig(), Pose2D(0, 0, 0), goal=Pose2D(1, 0, 0), rate_hz=-1.0)
    with pytest.raises(ValueError, match="exactly one"):
        run_case(GEOMETRY, ControllerConfig(), Pose2D(0, 0, 0))


def test_band_time_exists_with_zero_initial_heading_error():
    """1 % of a zero heading error would be no band: the goal tolerance is the floor."""
    r = run_case(
        GEOMETRY,
        ControllerConfig(),
        Pose2D(0, 0, 0),
        goal=Pose2D(1.0, 0.0, 0.0),
        plant="realistic",
        rate_hz=100.0,
        duration_s=10.0,
    )
    s = r.summary(is_trajectory=False)
    assert math.isfinite(s.time_to_band_s) and s.time_to_band_s < 5.0, s


def test_realistic_plant_run_gets_the_motor_limit():
    r = run_case(
        GEOMETRY,
        ControllerConfig(),
        Pose2D(0, 0, 0),
        goal=Pose2D(10.0, 0.0, 1.5),
        plant="realistic",
        rate_hz=100.0,
        duration_s=1.0,
    )
    limit = PlantConfig().max_wheel_speed_rad_s
    assert np.abs(r.wheel_speeds_rad_s).max() == pytest.approx(limit, rel=1e-9)
