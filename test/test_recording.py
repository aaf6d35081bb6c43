"""The run recorder (record_run's pure part): a recorded sim run gives the simulator's CSV,
figure and metrics, and calibration samples that calibrate from."""

from __future__ import annotations

import math

import numpy as np
import pytest

from omni_base.kinematics import BaseGeometry, Pose2D
from omni_base.sim.closed_loop import run_scenario
from omni_base.sim.scenarios import SCENARIOS
from omni_base.sim.simulation import PlantConfig
from omni_base.tools import calibration as cal
from omni_base.tools.recording import RecordingError, RunRecorder, write_report
from omni_base.tools.run_report import read_run_csv

RATE_HZ = 50.0
LATENCY_S = 0.002  # a wheel command arrives this long after the odometry it answers
T0_S = 1_700_000_000.0  # ROS time of the first sample: the recording starts its own t at 0


@pytest.fixture(scope="module")
def circle():
    """exp-6.3 on the realistic plant, as the sim_driver runs it (50 Hz, odometry in the loop)."""
    return run_scenario(SCENARIOS["exp-6.3"], plant="realistic", rate_hz=RATE_HZ)[0]


def record(case, ground_truth: bool = True) -> RunRecorder:
    """Replay a simulated run as the topics carry it: reference, odom and ground truth stamped
    with the step's time, wheel commands on arrival a little later."""
    recorder = RunRecorder(3)
    for t, pose, measured, ref, wheels in zip(
        case.t_s, case.pose, case.measured, case.reference, case.wheel_speeds_rad_s
    ):
        stamp = T0_S + t
        recorder.on_odometry(stamp, Pose2D(*measured))
        if ground_truth:
            recorder.on_ground_truth(stamp, Pose2D(*pose))
        recorder.on_reference(stamp, Pose2D(*ref))
        recorder.on_wheel_commands(stamp + LATENCY_S, wheels)
    return recorder


def test_the_recorded_case_is_the_simulated_case(circle):
    case = record(circle).case()
    np.testing.assert_allclose(case.t_s, circle.t_s, atol=1e-6)
    np.testing.assert_allclose(case.pose, circle.pose, atol=1e-9)
    np.testing.assert_allclose(case.measured, circle.measured, atol=1e-9)
    np.testing.assert_allclose(case.reference, circle.reference, atol=1e-9)
    np.testing.assert_allclose(case.wheel_speeds_rad_s, circle.wheel_speeds_rad_s)
    recorded, simulated = case.summary(True), circle.summary(True)
    for name in ("tracking_rms_m", "final_position_error_m", "odometry_drift_m"):
        assert getattr(recorded, name) == pytest.approx(getattr(simulated, name), rel=1e-6)


def test_the_report_files_carry_the_simulator_metrics(circle, tmp_path):
    pytest.importorskip("matplotlib")
    files = write_report(record(circle), tmp_path / "out")
    run = read_run_csv(files.csv)
    assert len(run.cases) == 1 and run.is_trajectory
    rms = run.summaries()[0].tracking_rms_m
    assert rms == pytest.approx(circle.summary(True).tracking_rms_m, rel=1e-6)
    assert files.figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    summary = files.summary.read_text()
    assert "track RMS" in summary and "pose from ground truth" in summary
    assert f"{rms:.3g}" in summary
    assert files.calibration_samples is None  # no joint_states were recorded


def test_without_ground_truth_the_pose_is_the_odometry_and_drift_unknown(circle, tmp_path):
    recorder = record(circle, ground_truth=False)
    case = recorder.case()
    np.testing.assert_allclose(case.pose, circle.measured, atol=1e-9)
    assert math.isnan(case.summary(True).odometry_drift_m)
    files = write_report(recorder, tmp_path)
    assert "odometry (no ground truth)" in files.summary.read_text()


def test_rows_follow_the_reference_and_poses_are_interpolated():
    recorder = RunRecorder(3)
    recorder.on_ground_truth(10.0, Pose2D(0.0, 0.0, math.pi - 0.1))
    recorder.on_ground_truth(10.2, Pose2D(0.2, 0.0, -math.pi + 0.1))  # crosses ±π
    recorder.on_reference(10.1, Pose2D(1.0, 1.0, 0.0))
    recorder.on_wheel_commands(10.105, (1.0, 2.0, 3.0))
    recorder.on_wheel_commands(10.15, (4.0, 5.0, 6.0))  # still before the next reference
    recorder.on_reference(10.2, Pose2D(1.0, 1.0, 0.0))
    recorder.on_wheel_commands(10.21, (7.0, 8.0, 9.0))
    case = recorder.case()
    np.testing.assert_allclose(case.t_s, [0.0, 0.1])
    np.testing.assert_allclose(case.pose[0, :2], [0.1, 0.0])
    assert abs(case.pose[0, 2]) == pytest.approx(math.pi, abs=1e-12)  # the short way round
    np.testing.assert_allclose(case.wheel_speeds_rad_s, [[4.0, 5.0, 6.0], [7.0, 8.0, 9.0]])


def test_bad_messages_are_counted_and_dropped():
    recorder = RunRecorder(3)
    recorder.on_reference(1.0, Pose2D(0.0, 0.0, 0.0))
    recorder.on_reference(1.0, Pose2D(0.0, 0.0, 0.0))  # duplicate stamp
    recorder.on_reference(0.5, Pose2D(0.0, 0.0, 0.0))  # backwards
    recorder.on_odometry(1.0, Pose2D(math.nan, 0.0, 0.0))
    recorder.on_wheel_commands(1.0, (1.0, 2.0))  # wrong size
    recorder.on_joint_state(1.0, (1.0, math.inf, 0.0))
    assert recorder.rejected == 5
    assert recorder.counts()["reference"] == 1
    with pytest.raises(RecordingError, match="no pose"):
        recorder.case()
    with pytest.raises(RecordingError, match="no reference"):
        RunRecorder(3).case()


def test_ground_truth_and_joint_states_give_calibration_samples(tmp_path):
    true, configured = BaseGeometry(0.0515, 0.236), BaseGeometry(0.05, 0.23)
    run = cal.simulate_routine(
        cal.Routine(), true, configured, plant_config=PlantConfig(slip_std=0.0)
    )
    recorder = RunRecorder(3)
    s = run.samples
    for t, pose, angles in zip(s.t_s, s.pose, s.wheel_angles_rad):
        # The tracker runs at a different phase than joint_states: interpolation matters.
        recorder.on_ground_truth(T0_S + t - 0.007, Pose2D(*pose))
        recorder.on_joint_state(T0_S + t, angles)
        recorder.on_odometry(T0_S + t, Pose2D(*pose))
        recorder.on_reference(T0_S + t, Pose2D(0.0, 0.0, 0.0))
    files = write_report(recorder, tmp_path)
    samples = cal.read_samples_csv(files.calibration_samples)
    fit = cal.fit_geometry(samples, configured)
    assert abs(fit.wheel_radius_m - 0.0515) / 0.0515 < 0.005
    assert abs(fit.base_radius_m - 0.236) / 0.236 < 0.005


def test_without_matplotlib_the_report_says_what_it_did_not_write(circle, tmp_path, monkeypatch):
    """record_run skipped run.png without a word when matplotlib was missing."""
    import sys

    monkeypatch.setitem(sys.modules, "matplotlib", None)  # `import matplotlib` → ImportError
    files = write_report(record(circle), tmp_path / "out", label="run1")
    assert files.figure is None and not (tmp_path / "out" / "run1.png").exists()
    (line,) = files.not_written
    assert line.startswith("run1.png") and "needs matplotlib" in line
    assert "python3-matplotlib" in line and "omni-base-sim report" in line
    assert files.csv.is_file() and files.summary.is_file()  # the rest is written
