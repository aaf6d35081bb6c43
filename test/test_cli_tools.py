"""send_goal / send_trajectory argument handling and sampling (their rclpy part runs on Jazzy)."""

from __future__ import annotations

import itertools
import math

import pytest

from omni_base.nodes import send_goal, send_trajectory
from omni_base.nodes.plumbing import one_shot
from omni_base.supervision import (
    ABORTED,
    ACCEPTED,
    CANCELLED,
    REACHED,
    REJECTED,
    TargetStatus,
    TargetTag,
)


def test_send_goal_degrees_by_default_and_rad_flag():
    r = send_goal.parse_args(["1.0", "-2", "90"])
    assert r.pose == pytest.approx((1.0, -2.0, math.pi / 2), abs=1e-15)
    assert (r.frame_id, r.wait) == (None, False)
    r = send_goal.parse_args(["0", "0", "1.5", "--rad", "--wait", "--timeout", "5"])
    assert r.pose.theta == 1.5 and r.wait and r.timeout_s == 5.0


@pytest.mark.parametrize(
    "argv", [["nan", "0", "0"], ["0", "inf", "0"], ["0", "0", "0", "--timeout", "0"]]
)
def test_send_goal_rejects_non_finite(argv):
    with pytest.raises(SystemExit) as exc:
        send_goal.parse_args(argv)
    assert exc.value.code == 2  # argparse's usage error


def test_status_waiter_follows_only_its_own_goal_and_maps_outcomes_to_exit_codes():
    tag = TargetTag("goal", 17, "robot1/odom")
    w = one_shot.StatusWaiter(tag, wait_until_done=True)
    w.on_status(TargetStatus(TargetTag("goal", 16, "robot1/odom"), REACHED))  # an earlier goal's
    w.on_status(None)  # not a status of ours
    assert w.exit_code is None and not w.accepted
    w.on_status(TargetStatus(tag, ACCEPTED))
    assert w.accepted and w.exit_code is None  # --wait: accepted is not done
    w.on_status(TargetStatus(tag, REACHED))
    assert w.exit_code == one_shot.EXIT_OK
    no_wait = one_shot.StatusWaiter(tag, wait_until_done=False)
    no_wait.on_status(TargetStatus(tag, ACCEPTED))
    assert no_wait.exit_code == one_shot.EXIT_OK
    for state, code in (
        (REJECTED, one_shot.EXIT_REJECTED),
        (ABORTED, one_shot.EXIT_ABORTED),
        (CANCELLED, one_shot.EXIT_ABORTED),
    ):
        waiter = one_shot.StatusWaiter(tag, wait_until_done=True)
        waiter.on_status(TargetStatus(tag, state, "why"))
        assert waiter.exit_code == code
    assert len({0, 1, 2, 3, one_shot.EXIT_REJECTED, one_shot.EXIT_ABORTED}) == 6


def test_tools_default_to_the_odom_frame_of_their_namespace():
    assert one_shot.default_frame("/") == "odom"
    assert one_shot.default_frame("/robot1") == "robot1/odom"
    assert one_shot.default_frame("/fleet/robot1/") == "fleet/robot1/odom"
    assert send_goal.parse_args(["0", "0", "0"]).frame_id is None
    assert send_goal.parse_args(["0", "0", "0", "--frame", "map"]).frame_id == "map"
    r = send_trajectory.parse_args(["circle", "--wait"])
    assert r.frame_id is None and r.wait and r.timeout_s == pytest.approx(r.duration_s + 30.5)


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
