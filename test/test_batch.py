"""omni_base.sim.batch: closed loops as arrays equal the scalar loop run by run, and in
distribution."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest

from omni_base.control import ControllerConfig
from omni_base.kinematics import BaseGeometry, Pose2D
from omni_base.sim.batch import (
    PERTURBED,
    perturbation_values,
    run_batch,
    scenario_batch,
)
from omni_base.sim.batch_studies import ProgressBar
from omni_base.sim.closed_loop import run_case
from omni_base.sim.scenarios import SCENARIOS
from omni_base.sim.simulation import PlantConfig

GEOMETRY = BaseGeometry(base_radius_m=0.23)
CLEAN = PlantConfig(wheel_speed_noise_std=0.0, slip_std=0.0)
PAIRS = [(5.0, 0.2), (2.0, 0.0), (9.0, 1.5)]


def _gains(pairs):
    return np.array([[kp] * 3 for kp, _ in pairs]), np.array([[ki] * 3 for _, ki in pairs])


@pytest.mark.parametrize(
    ("name", "plant", "law", "rate_hz", "duration_s", "pairs"),
    [
        ("sim-5.1", "ideal", "pi", 200.0, 3.0, PAIRS),
        ("sim-5.1", "ideal", "saturated", 200.0, 3.0, PAIRS),
        ("sim-5.2", "realistic", "pi", 200.0, 3.0, PAIRS),  # the wheel limit is active
        ("exp-6.1", "realistic", "saturated", 100.0, 3.0, PAIRS),
        ("exp-6.3", "realistic", "pi", 100.0, 3.0, PAIRS),
        ("exp-6.3", "dynamic", "pi", 100.0, 1.0, PAIRS[:2]),
        ("exp-6.1", "dynamic", "pi", 100.0, 1.0, PAIRS[2:]),
    ],
)
def test_noise_off_batch_equals_the_scalar_loop_run_by_run(
    name, plant, law, rate_hz, duration_s, pairs
):
    scenario = SCENARIOS[name]
    limit = ControllerConfig(law=law, max_wheel_speed_rad_s=30.0)
    config = CLEAN if plant == "realistic" else None
    kp, ki = _gains(pairs)
    batch = scenario_batch(
        scenario,
        GEOMETRY,
        limit,
        kp,
        ki,
        plant=plant,
        plant_config=config,
        rate_hz=rate_hz,
        duration_s=duration_s,
    )
    for r, (p, i) in enumerate(pairs):
        goal = scenario.goals[r % len(scenario.goals)] if scenario.goals else None
        scalar = run_case(
            GEOMETRY,
            ControllerConfig(kp=(p,) * 3, ki=(i,) * 3, law=law, max_wheel_speed_rad_s=30.0),
            scenario.start,
            goal=goal,
            trajectory=scenario.trajectory,
            plant=plant,
            plant_config=config,
            rate_hz=rate_hz,
            duration_s=duration_s,
        )
        s = scalar.summary(scenario.trajectory is not None)
        assert batch.final_pose[r, :2] == pytest.approx(scalar_final_pose(scalar), abs=1e-9)
        for a, b in [
            (s.final_position_error_m, batch.final_position_error_m[r]),
            (s.final_heading_error_rad, batch.final_heading_error_rad[r]),
            (s.time_to_band_s, batch.time_to_band_s[r]),
            (s.tracking_rms_m, batch.tracking_rms_m[r]),
            (s.odometry_drift_m, batch.odometry_drift_m[r]),
            (s.initial_position_error_m, batch.initial_position_error_m[r]),
        ]:
            assert (math.isnan(a) and math.isnan(b)) or abs(a - b) <= 1e-9, (r, a, b)


def scalar_final_pose(result) -> tuple[float, float]:
    return tuple(result.pose[-1, :2])


def test_with_noise_the_batch_agrees_with_the_scalar_loop_in_distribution():
    """200 seeds of the realistic plant (ripple and slip), scalar vs batch.

    Means agree within 4 standard errors of their difference; standard deviations within
    ±30 % (the standard error of a sample std over 200 runs is ≈ 5 %, so that is 6 of them).
    """
    scenario, runs = SCENARIOS["exp-6.2"], 200
    scalar = np.array(
        [
            [s.final_position_error_m, s.odometry_drift_m]
            for seed in range(runs)
            for s in [
                run_case(
                    GEOMETRY,
                    ControllerConfig(),
                    scenario.start,
                    trajectory=scenario.trajectory,
                    plant="realistic",
                    plant_config=PlantConfig(seed=seed),
                    rate_hz=50.0,
                    duration_s=1.5,
                ).summary(True)
            ]
        ]
    )
    batch = scenario_batch(
        scenario,
        GEOMETRY,
        ControllerConfig(),
        np.full((runs, 3), 5.0),
        np.full((runs, 3), 0.2),
        plant="realistic",
        seed=12345,
        rate_hz=50.0,
        duration_s=1.5,
    )
    batched = np.column_stack([batch.final_position_error_m, batch.odometry_drift_m])
    for k in range(2):
        a, b = scalar[:, k], batched[:, k]
        se = math.sqrt(a.var(ddof=1) / runs + b.var(ddof=1) / runs)
        assert abs(a.mean() - b.mean()) <= 4.0 * se, (k, a.mean(), b.mean(), se)
        assert 0.7 <= b.std(ddof=1) / a.std(ddof=1) <= 1.3, (k, a.std(), b.std())
        assert a.std() > 0.0  # the noise really is there


def test_perturbations_are_bounded_and_change_the_runs():
    rng = np.random.default_rng(1)
    values = perturbation_values("realistic", GEOMETRY, PlantConfig(), 500, 0.05, rng)
    assert set(values) == set(PERTURBED["realistic"])
    radius = values["wheel_radius_m"]
    assert np.all(np.abs(radius / GEOMETRY.wheel_radius_m - 1.0) <= 0.05)
    assert radius.std() > 0.01 * GEOMETRY.wheel_radius_m
    scenario = SCENARIOS["exp-6.3"]
    kp, ki = np.full((500, 3), 5.0), np.full((500, 3), 0.2)
    common = dict(plant="realistic", plant_config=CLEAN, rate_hz=50.0, duration_s=4.0)
    nominal = scenario_batch(scenario, GEOMETRY, ControllerConfig(), kp, ki, **common)
    perturbed = scenario_batch(
        scenario, GEOMETRY, ControllerConfig(), kp, ki, parameters=values, **common
    )
    assert np.ptp(nominal.tracking_rms_m) == 0.0
    assert np.ptp(perturbed.tracking_rms_m) > 0.0
    # A wheel radius the software gets wrong is odometry drift (the base radius error is the
    # other part: measured correlation 0.43 over these 500 runs).
    drift = perturbed.odometry_drift_m
    assert np.corrcoef(np.abs(radius - GEOMETRY.wheel_radius_m), drift)[0, 1] > 0.3
    assert nominal.odometry_drift_m.max() < 1e-3 < drift.max()
    dynamic = perturbation_values("dynamic", GEOMETRY, DynamicPlantConfigDefaults(), 50, 0.2, rng)
    assert np.all(dynamic["static_friction_nm"] >= dynamic["coulomb_friction_nm"])


def DynamicPlantConfigDefaults():  # noqa: N802 - a factory read as the class it returns
    from omni_base.sim.dynamics import DynamicPlantConfig

    return DynamicPlantConfig()


def test_progress_bar_appears_only_on_long_runs():
    quiet = io.StringIO()
    bar = ProgressBar(quiet, "sweep", after_s=60.0)
    for k in range(1, 11):
        bar(k, 10)
    assert quiet.getvalue() == ""
    shown = io.StringIO()
    bar = ProgressBar(shown, "sweep", after_s=0.0)
    for k in range(1, 11):
        bar(k, 10)
    assert "100.0 %" in shown.getvalue() and shown.getvalue().endswith("\n")


def test_bad_batch_arguments_are_rejected():
    kp, ki = np.full((2, 3), 5.0), np.zeros((2, 3))
    start, goals = Pose2D(0, 0, 0), np.zeros((2, 3))
    with pytest.raises(ValueError, match="exactly one"):
        run_batch(GEOMETRY, ControllerConfig(), start, kp=kp, ki=ki)
    with pytest.raises(ValueError, match="kp must be"):
        run_batch(GEOMETRY, ControllerConfig(), start, kp=-kp, ki=ki, goals=goals)
    with pytest.raises(ValueError, match="unknown plant"):
        run_batch(GEOMETRY, ControllerConfig(), start, kp=kp, ki=ki, goals=goals, plant="x")
    with pytest.raises(ValueError, match="cannot vary"):
        run_batch(
            GEOMETRY,
            ControllerConfig(),
            start,
            kp=kp,
            ki=ki,
            goals=goals,
            parameters={"mass_kg": np.ones(2)},
        )
    with pytest.raises(ValueError):
        perturbation_values("ideal", GEOMETRY, PlantConfig(), 3, 1.5, np.random.default_rng())


def test_compare_plants_table_has_every_plant_and_the_variant():
    from omni_base.sim.batch_studies import COMPARISON_PLANTS, compare_plants, comparison_table
    from omni_base.sim.scenarios import Scenario

    short = [
        Scenario(
            "exp-6.1", "two goals", Pose2D(0, 0, 0), 0.5, goals=SCENARIOS["exp-6.1"].goals[:2]
        ),
        Scenario(
            "exp-6.3", "circle", Pose2D(0, 0, 0), 0.5, trajectory=SCENARIOS["exp-6.3"].trajectory
        ),
    ]
    rows = compare_plants(GEOMETRY, short, rate_hz=50.0)
    assert len(rows) == (2 + 1) * len(COMPARISON_PLANTS)  # laws 15, 16 and 18
    assert {r.plant for r in rows} == set(COMPARISON_PLANTS)
    dynamic = [r for r in rows if r.plant.startswith("dynamic")]
    assert all(0.0 <= r.pwm_saturated_fraction <= 1.0 for r in dynamic)
    table = comparison_table(rows).splitlines()
    assert table[0] == "| scenario | law | ideal | realistic | dynamic | dynamic+tuned |"
    assert [line.split("|")[2].strip() for line in table[2:]] == ["(15)", "(16)", "(18)"]
    assert "RMS" in table[-1] and "band" in table[2] and "PWM sat" in table[2]
