"""send_goal / send_trajectory argument handling and sampling (their rclpy part runs on Jazzy)."""

from __future__ import annotations

import itertools
import math

import pytest

from omni_base.nodes import send_goal, send_trajectory


def test_send_goal_degrees_by_default_and_rad_flag():
    r = send_goal.parse_args(["1.0", "-2", "90"])
    assert r.pose == pytest.approx((1.0, -2.0, math.pi / 2), abs=1e-15)
    assert (r.frame_id, r.wait) == ("odom", False)
    r = send_goal.parse_args(["0", "0", "1.5", "--rad", "--wait", "--timeout", "5"])
    assert r.pose.theta == 1.5 and r.wait and r.timeout_s == 5.0


@pytest.mark.parametrize(
    "argv", [["nan", "0", "0"], ["0", "inf", "0"], ["0", "0", "0", "--timeout", "0"]]
)
def test_send_goal_rejects_non_finite(argv):
    with pytest.raises(SystemExit) as exc:
        send_goal.parse_args(argv)
    assert exc.value.code == 2  # argparse's usage error


def test_reached_watcher_ignores_a_stale_true():
    w = send_goal.ReachedWatcher()
    w.on_value(True)  # left over from an earlier goal
    assert not w.reached
    w.on_value(False)  # the controller accepted our goal
    w.on_value(True)
    assert w.reached


def test_send_trajectory_circle_defaults_are_the_papers_experiment():
    r = send_trajectory.parse_args(["circle"])
    assert r.duration_s == pytest.approx(2 * math.pi / 0.3, abs=1e-12)
    ref = r.trajectory.sample(0.0)
    assert ref.pose == pytest.approx((0.2, 0.0, math.pi / 2), abs=1e-12)
    times, poses = send_trajectory.sample(r.trajectory, r.duration_s, r.dt_s)
    assert times[0] == 0.0 and times[-1] == pytest.approx(r.duration_s, abs=1e-12)
    assert all(b > a for a, b in itertools.pairwise(times))
    # One full turn ends where it started.
    assert math.hypot(poses[-1].x - 0.2, poses[-1].y) < 1e-9


def test_send_trajectory_line_and_ellipse_parameters():
    r = send_trajectory.parse_args(
        ["line", "--v-x", "0.1", "--v-y", "0", "--theta-d", "0.5", "--rad", "--duration", "2"]
    )
    _times, poses = send_trajectory.sample(r.trajectory, r.duration_s, r.dt_s)
    assert len(poses) == 41 and poses[-1] == pytest.approx((0.2, 0.0, 0.5), abs=1e-12)
    r = send_trajectory.parse_args(["ellipse", "--r1", "0.5", "--r2", "0.25", "--follow-phase"])
    assert r.trajectory.sample(0.0).pose == pytest.approx((0.5, 0.0, 0.0), abs=1e-12)


@pytest.mark.parametrize(
    "argv", [["line", "--dt", "0"], ["circle", "--duration", "-1"], ["ellipse", "--r1", "nan"]]
)
def test_send_trajectory_rejects_bad_arguments(argv):
    with pytest.raises(SystemExit):
        send_trajectory.parse_args(argv)
