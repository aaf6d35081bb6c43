"""Trajectories of §5 and §6 and time-stamped paths: pose, feed-forward velocity, validation."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from omni_base.kinematics import Pose2D
from omni_base.trajectory import (
    DISPLAY_MAX_POSES,
    CircleTrajectory,
    EllipseTrajectory,
    LineTrajectory,
    SampledPath,
    sample_poses,
)

times = st.floats(0.0, 100.0)


def numeric_velocity(traj, t, h=1e-6):
    a, b = traj.sample(t - h).pose, traj.sample(t + h).pose
    return [(q - p) / (2 * h) for p, q in zip(a, b)]


@given(times)
def test_analytic_velocity_is_the_derivative_of_the_pose(t):
    for traj in (
        LineTrajectory.from_speed(0.0, 0.0, 2.0, math.pi / 4, math.pi / 4),
        CircleTrajectory(0.0, 0.0, 2.0, math.pi / 2, 0.2),
        EllipseTrajectory(1.0, -1.0, 2.0, 4.0, 1.0, 0.2),
        EllipseTrajectory(0.0, 0.0, 0.2, 0.3, 0.0, 0.3, heading_rad=math.pi / 2),
    ):
        np.testing.assert_allclose(traj.sample(t).velocity, numeric_velocity(traj, t), atol=1e-6)


def test_paper_forms():
    line = LineTrajectory.from_speed(0.0, 0.0, 2.0, math.pi / 4, math.pi / 4)
    np.testing.assert_allclose(line.sample(1.0).pose, (math.sqrt(2), math.sqrt(2), math.pi / 4))
    circle = CircleTrajectory(0.0, 0.0, 2.0, math.pi / 2, 0.2)
    np.testing.assert_allclose(circle.sample(0.0).pose, (0.0, 2.0, math.pi / 2), atol=1e-15)
    fixed = CircleTrajectory(0.0, 0.0, 0.2, 0.0, 0.3, heading_rad=math.pi / 2)
    assert fixed.sample(5.0).pose.theta == math.pi / 2
    assert fixed.sample(5.0).velocity.theta_dot == 0.0
    with pytest.raises(ValueError, match="finite"):
        CircleTrajectory(0.0, 0.0, math.nan, 0.0, 0.3)


def test_sampled_path_interpolates_pose_and_slope():
    path = SampledPath([10.0, 12.0, 13.0], [Pose2D(0, 0, 0), Pose2D(2, 0, 1), Pose2D(2, 1, 1)])
    ref = path.sample(11.0)
    np.testing.assert_allclose(ref.pose, (1.0, 0.0, 0.5))
    np.testing.assert_allclose(ref.velocity, (1.0, 0.0, 0.5))
    np.testing.assert_allclose(path.sample(12.5).velocity, (0.0, 1.0, 0.0))
    # Before and after: hold the end poses, zero velocity.
    assert path.sample(0.0) == (Pose2D(0, 0, 0), (0.0, 0.0, 0.0))
    assert path.sample(99.0) == (Pose2D(2, 1, 1), (0.0, 0.0, 0.0))
    assert path.duration_s == 3.0


def test_sampled_path_heading_goes_the_short_way_across_pi():
    a, b = math.radians(179.0), math.radians(-179.0)
    path = SampledPath([0.0, 1.0], [Pose2D(0, 0, a), Pose2D(0, 0, b)])
    mid = path.sample(0.5)
    assert math.cos(mid.pose.theta) == pytest.approx(-1.0, abs=1e-9)
    assert mid.velocity.theta_dot == pytest.approx(math.radians(2.0))


def test_sampled_path_rejects_bad_stamps_and_poses():
    with pytest.raises(ValueError, match="increase strictly"):
        SampledPath([0.0, 2.0, 1.0], [Pose2D(0, 0, 0)] * 3)
    with pytest.raises(ValueError, match="increase strictly"):
        SampledPath([1.0, 1.0], [Pose2D(0, 0, 0), Pose2D(1, 0, 0)])
    with pytest.raises(ValueError, match="not finite"):
        SampledPath([0.0, 1.0], [Pose2D(0, 0, 0), Pose2D(math.inf, 0, 0)])
    with pytest.raises(ValueError, match="at least one"):
        SampledPath([], [])
    with pytest.raises(ValueError, match="2 stamps for 1"):
        SampledPath([0.0, 1.0], [Pose2D(0, 0, 0)])


def test_path_timed_by_arc_length():
    poses = [Pose2D(0, 0, 0), Pose2D(3, 0, 0), Pose2D(3, 0, 0), Pose2D(3, 4, 0)]
    path = SampledPath.timed_by_arc_length(poses, 0.5, start_s=100.0)
    assert path.times_s == pytest.approx((100.0, 106.0, 114.0))  # duplicate pose dropped
    np.testing.assert_allclose(path.sample(103.0).velocity, (0.5, 0.0, 0.0))
    with pytest.raises(ValueError, match="speed"):
        SampledPath.timed_by_arc_length(poses, 0.0)


def test_zero_stamp_leg_with_a_turn_takes_the_slower_of_distance_and_turn_time():
    """0.5 m + 90° took 7.85 s at 0.2 (the turn timed as if rad were m)."""
    poses = [Pose2D(0, 0, 0), Pose2D(0.5, 0, math.pi / 2), Pose2D(0.5, 0, math.pi)]
    path = SampledPath.timed_by_arc_length(poses, 0.2, angular_speed_rad_s=1.0)
    # Leg: max(0.5 / 0.2, (π/2) / 1.0) = 2.5 s; pure turn: (π/2) / 1.0 s.
    assert path.times_s == pytest.approx((0.0, 2.5, 2.5 + math.pi / 2), abs=1e-12)
    with pytest.raises(ValueError, match="angular speed"):
        SampledPath.timed_by_arc_length(poses, 0.2, angular_speed_rad_s=0.0)


def test_sample_poses_for_display():
    path = SampledPath([10.0, 12.0, 13.0], [Pose2D(0, 0, 0), Pose2D(2, 0, 1), Pose2D(2, 1, 1)])
    times, poses = sample_poses(path, path.times_s[0])
    assert len(times) == 31 and times[0] == 10.0 and times[-1] == pytest.approx(13.0)
    assert poses[0] == Pose2D(0, 0, 0) and poses[-1] == Pose2D(2, 1, 1)
    assert np.allclose(np.diff(times), 0.1)
    long_path = SampledPath([0.0, 1000.0], [Pose2D(0, 0, 0), Pose2D(100, 0, 0)])
    times, poses = sample_poses(long_path, 0.0)
    assert len(times) == DISPLAY_MAX_POSES and times[-1] == pytest.approx(1000.0)
    endless = CircleTrajectory(0.0, 0.0, 0.2, 0.0, 0.3)
    times, _ = sample_poses(endless, 5.0)
    assert len(times) == DISPLAY_MAX_POSES and times[-1] == pytest.approx(5.0 + 50.0)
    single = SampledPath([3.0], [Pose2D(1, 2, 3)])
    assert sample_poses(single, 3.0) == ([3.0], [Pose2D(1, 2, 3)])
    with pytest.raises(ValueError, match="rate_hz"):
        sample_poses(path, 0.0, rate_hz=0.0)
