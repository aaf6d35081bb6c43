"""Calibration of R and L: recovered from simulated runs with a mis-configured base."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from omni_base.kinematics import BaseGeometry
from omni_base.nodes.plumbing import parameter_spec as ps
from omni_base.sim.simulation import PlantConfig
from omni_base.tools import calibration as cal

ROOT = Path(__file__).resolve().parents[1]
TRUE = BaseGeometry(0.0515, 0.236)
CONFIGURED = BaseGeometry(0.05, 0.23)
NO_SLIP = PlantConfig(slip_std=0.0)  # lag, saturation, 300 ppr encoders and ripple stay
RECOVERY_TOL = 0.005  # the 0.5 %
FOUR = tuple(math.radians(a) for a in (45.0, 135.0, 225.0, 315.0))


def relative_error(value: float, true: float) -> float:
    return abs(value - true) / true


@pytest.fixture(scope="module")
def routine_run():
    return cal.simulate_routine(cal.Routine(), TRUE, CONFIGURED, plant_config=NO_SLIP)


def test_ground_truth_fit_recovers_r_and_l_within_half_a_percent(routine_run):
    fit = cal.fit_geometry(routine_run.samples, CONFIGURED)
    assert relative_error(fit.wheel_radius_m, TRUE.wheel_radius_m) < RECOVERY_TOL
    assert relative_error(fit.base_radius_m, TRUE.base_radius_m) < RECOVERY_TOL
    assert fit.wheel_signs == (1, 1, 1) and fit.reversed_wheels == ()
    for r, b in zip(fit.per_wheel_radius_m, fit.per_wheel_base_radius_m):
        assert relative_error(r, TRUE.wheel_radius_m) < RECOVERY_TOL
        assert relative_error(b, TRUE.base_radius_m) < RECOVERY_TOL
    # Encoder steps (2π/1200 rad) dominate the residual: a few mrad per interval.
    assert fit.residual_rms_rad < 0.01


def test_the_tape_measure_routine_recovers_r_and_l_within_half_a_percent(routine_run):
    tape = cal.estimate_from_tape(CONFIGURED, routine_run.tape)
    assert relative_error(tape.wheel_radius_m, TRUE.wheel_radius_m) < RECOVERY_TOL
    assert relative_error(tape.base_radius_m, TRUE.base_radius_m) < RECOVERY_TOL
    # The routine spun two turns by the configured geometry; the real base turned less.
    assert routine_run.tape.spin_odometry_rad == pytest.approx(4 * math.pi, rel=0.01)


def test_tape_algebra_is_exact_on_the_ideal_plant():
    """Distances scale with R, turns with R/L: on eq. (6) itself the estimate is exact up to
    the encoder step."""
    run = cal.simulate_routine(cal.Routine(), TRUE, CONFIGURED, plant="ideal")
    tape = cal.estimate_from_tape(CONFIGURED, run.tape)
    assert relative_error(tape.wheel_radius_m, TRUE.wheel_radius_m) < 2e-4
    assert relative_error(tape.base_radius_m, TRUE.base_radius_m) < 2e-4


def test_with_slip_r_is_the_effective_rolling_radius_and_l_is_unaffected():
    config = PlantConfig()  # slip_std 0.01: the ground loses 0.8 % of the wheel travel
    run = cal.simulate_routine(cal.Routine(), TRUE, CONFIGURED, plant_config=config)
    fit = cal.fit_geometry(run.samples, CONFIGURED)
    effective = TRUE.wheel_radius_m * (1.0 - cal.mean_slip(config))
    assert relative_error(fit.wheel_radius_m, effective) < RECOVERY_TOL
    assert relative_error(fit.base_radius_m, TRUE.base_radius_m) < RECOVERY_TOL


def test_a_reversed_wheel_is_flagged_and_its_sign_fitted():
    true = BaseGeometry(0.0515, 0.236, wheel_signs=(1, -1, 1))
    run = cal.simulate_routine(cal.Routine(), true, CONFIGURED, plant_config=NO_SLIP)
    fit = cal.fit_geometry(run.samples, CONFIGURED)
    assert fit.reversed_wheels == (1,)
    assert fit.wheel_signs == (1, -1, 1)
    assert relative_error(fit.wheel_radius_m, true.wheel_radius_m) < RECOVERY_TOL
    assert relative_error(fit.base_radius_m, true.base_radius_m) < RECOVERY_TOL
    snippet = cal.params_snippet(fit, CONFIGURED)
    assert "WHEEL 2 IS REVERSED" in snippet and "wheel_signs: [1, -1, 1]" in snippet


def test_four_wheel_layout():
    true = BaseGeometry(0.0515, 0.236, FOUR, (1, 1, 1, 1))
    configured = BaseGeometry(0.05, 0.23, FOUR, (1, 1, 1, 1))
    run = cal.simulate_routine(cal.Routine(), true, configured, plant_config=NO_SLIP)
    fit = cal.fit_geometry(run.samples, configured)
    assert relative_error(fit.wheel_radius_m, true.wheel_radius_m) < RECOVERY_TOL
    assert relative_error(fit.base_radius_m, true.base_radius_m) < RECOVERY_TOL


def test_recalibration_makes_exp_6_3_track_at_least_twice_as_well():
    """The issue's check: plant 0.0515/0.236, controller and odometry 0.05/0.23, calibrate,
    re-run exp-6.3; ground-truth tracking RMS at least 2× better (with and without slip)."""
    for config in (NO_SLIP, PlantConfig()):
        study = cal.simulated_study(TRUE, CONFIGURED, config)
        assert study.rms_ratio >= 2.0, study.lines()
        assert relative_error(study.fit.base_radius_m, TRUE.base_radius_m) < RECOVERY_TOL
        assert relative_error(study.fit.wheel_radius_m, study.effective_radius_m) < RECOVERY_TOL


def cut(samples: cal.CalibrationSamples, start: int, stop: int) -> cal.CalibrationSamples:
    return cal.CalibrationSamples(
        samples.t_s[start:stop], samples.pose[start:stop], samples.wheel_angles_rad[start:stop]
    )


def test_a_run_without_rotation_or_translation_is_refused(routine_run):
    samples = routine_run.samples
    spin_end = int((1.0 + 4 * math.pi + 1.0) * 50)  # pause, two turns at 1 rad/s, pause
    with pytest.raises(cal.CalibrationError, match="translated"):
        cal.fit_geometry(cut(samples, 0, spin_end), CONFIGURED)
    with pytest.raises(cal.CalibrationError, match="spin in place"):
        cal.fit_geometry(cut(samples, spin_end, len(samples.t_s)), CONFIGURED)


def test_a_dead_encoder_is_named(routine_run):
    samples = routine_run.samples
    angles = samples.wheel_angles_rad.copy()
    angles[:, 2] = 0.0
    with pytest.raises(cal.CalibrationError, match="wheel 3 never turned"):
        cal.fit_geometry(cal.CalibrationSamples(samples.t_s, samples.pose, angles), CONFIGURED)


def test_samples_csv_round_trip_and_refusals(routine_run, tmp_path):
    path = tmp_path / "samples.csv"
    cal.write_samples_csv(path, routine_run.samples)
    back = cal.read_samples_csv(path)
    np.testing.assert_allclose(back.pose, routine_run.samples.pose, rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(back.wheel_angles_rad, routine_run.samples.wheel_angles_rad)
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x,y,theta,phi_1,phi_2\n0,0,0,0,0,0\n1,0,0,0,0,0\n")
    with pytest.raises(cal.CalibrationError, match="header"):
        cal.read_samples_csv(bad)
    bad.write_text("t,x,y,theta,phi_1,phi_2,phi_3\n0,0,0,0,0,0,0\n")
    with pytest.raises(cal.CalibrationError, match="fewer than two"):
        cal.read_samples_csv(bad)
    bad.write_text("t,x,y,theta,phi_1,phi_2,phi_3\n1,0,0,0,0,0,0\n0,0,0,0,0,0,0\n")
    with pytest.raises(cal.CalibrationError, match="decrease"):
        cal.read_samples_csv(bad)


def test_tape_measurements_must_be_positive():
    tape = cal.TapeMeasurements(4 * math.pi, 4 * math.pi, 1.0, 0.0, 1.0, 1.0)
    with pytest.raises(cal.CalibrationError, match="x_measured_m"):
        cal.estimate_from_tape(CONFIGURED, tape)


def test_the_snippet_is_a_params_file_the_nodes_accept(routine_run, tmp_path):
    yaml = pytest.importorskip("yaml")
    fit = cal.fit_geometry(routine_run.samples, CONFIGURED)
    document = yaml.safe_load(cal.params_snippet(fit, CONFIGURED))
    values = {**ps.defaults(ps.SHARED_PARAMS), **document["/**"]["ros__parameters"]}
    ps.check_scalar_ranges(ps.SHARED_PARAMS, values)
    geometry = ps.geometry_from_values(values)
    assert geometry.wheel_radius_m == pytest.approx(fit.wheel_radius_m, rel=1e-5)
    assert geometry.base_radius_m == pytest.approx(fit.base_radius_m, rel=1e-5)


def sim(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "omni_base.tools.sim_cli", *args],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )


def test_cli_simulate_prints_both_estimates_and_the_ratio():
    out = sim("calibrate", "--simulate")
    assert out.returncode == 0, out.stderr
    ratio_line = next(line for line in out.stdout.splitlines() if "x better" in line)
    assert float(ratio_line.split(":")[-1].split("x")[0]) >= 2.0
    assert "ground-truth fit: R = 0.051" in out.stdout and "tape measure:" in out.stdout
    assert "wheel_radius_m: 0.051" in out.stdout


def test_cli_fits_a_samples_file_and_computes_a_tape_estimate(routine_run, tmp_path):
    path = tmp_path / "samples.csv"
    cal.write_samples_csv(path, routine_run.samples)
    out = sim("calibrate", "--samples", str(path))
    assert out.returncode == 0, out.stderr
    radius = float(out.stdout.split("wheel_radius_m:")[1].split()[0])
    assert relative_error(radius, TRUE.wheel_radius_m) < RECOVERY_TOL
    # 2 turns by odometry, 1.9 measured; 1 m by odometry, 1.03 m measured on both drives.
    out = sim("calibrate", "--tape", "2", "1.9", "1", "1.03", "1", "1.03")
    assert out.returncode == 0, out.stderr
    assert float(out.stdout.split("wheel_radius_m:")[1].split()[0]) == pytest.approx(0.0515)
    base = float(out.stdout.split("base_radius_m:")[1].split()[0])
    assert base == pytest.approx(0.23 * 1.03 * 2 / 1.9, rel=1e-5)


@pytest.mark.parametrize(
    "args",
    [
        ("calibrate",),
        ("calibrate", "--samples", "/nonexistent.csv"),
        ("calibrate", "--tape", "2", "0", "1", "1", "1", "1"),
        ("calibrate", "--simulate", "--slip", "2"),
    ],
)
def test_cli_bad_calibrate_arguments_give_one_line_and_exit_2(args):
    out = sim(*args)
    assert out.returncode == 2, out.stdout
    assert len(out.stderr.strip().splitlines()) == 1, out.stderr


@given(
    radius=st.floats(0.01, 0.2),
    base=st.floats(0.1, 1.0),
    signs=st.lists(st.sampled_from((1, -1)), min_size=3, max_size=3),
    offset_deg=st.floats(-180.0, 180.0),
)
@settings(max_examples=25)
def test_exact_samples_give_exact_geometry(radius, base, signs, offset_deg):
    """Wheel angles made by eq. (6) itself from a spin and two drives: the fit is exact."""
    angles = tuple(math.radians(offset_deg + a) for a in (0.0, 120.0, 240.0))
    true = BaseGeometry(radius, base, angles, tuple(signs))
    configured = BaseGeometry(0.05, 0.23, angles, (1, 1, 1))
    t = np.linspace(0.0, 30.0, 1501)
    # Spin 2 turns in 10 s, then 1 m along x and 1 m along y (world frame), heading held.
    theta = np.clip(t / 10.0, 0.0, 1.0) * 4 * math.pi + 0.3
    x = np.clip((t - 10.0) / 10.0, 0.0, 1.0)
    y = np.clip((t - 20.0) / 10.0, 0.0, 1.0)
    pose = np.column_stack((x, y, theta))
    wheels = np.zeros((len(t), 3))
    for k in range(1, len(t)):
        dq = pose[k] - pose[k - 1]
        mid = pose[k - 1, 2] + 0.5 * dq[2]
        rim = true.rim_matrix(mid) @ dq  # exact here: θ moves only while x, y stand still
        wheels[k] = wheels[k - 1] + np.array(signs) * rim / radius
    fit = cal.fit_geometry(cal.CalibrationSamples(t, pose, wheels), configured, window_s=0.0)
    assert fit.wheel_radius_m == pytest.approx(radius, rel=1e-9)
    assert fit.base_radius_m == pytest.approx(base, rel=1e-9)
    assert fit.wheel_signs == tuple(signs)
    assert fit.reversed_wheels == tuple(i for i, s in enumerate(signs) if s == -1)
