"""send_goal / send_trajectory without ROS: arguments, the goals' content, the exit code and line
for every way an action goal ends, and the progress line (their rclpy part: test_action_clients)."""

from __future__ import annotations

import io
import itertools
import math
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from omni_base import action_goals as ag
from omni_base.nodes import send_goal, send_trajectory
from omni_base.nodes.plumbing import action_client, one_shot
from omni_base.nodes.plumbing import action_report as ar

ROOT = Path(__file__).resolve().parent.parent


def test_send_goal_degrees_by_default_and_rad_flag():
    r = send_goal.parse_args(["1.0", "-2", "90"])
    assert r.pose == pytest.approx((1.0, -2.0, math.pi / 2), abs=1e-15)
    assert (r.frame_id, r.wait, r.timeout_s, r.detach) == (None, True, 60.0, False)
    r = send_goal.parse_args(["0", "0", "1.5", "--rad", "--wait", "--timeout", "5"])
    assert r.pose.theta == 1.5 and r.wait and r.timeout_s == 5.0


def test_wait_is_the_default_no_wait_turns_it_off_and_wait_is_still_accepted():
    assert send_goal.parse_args(["0", "0", "0"]).options == action_client.FollowOptions()
    assert send_goal.parse_args(["0", "0", "0", "--wait"]).wait is True
    assert send_goal.parse_args(["0", "0", "0", "--no-wait"]).wait is False
    r = send_goal.parse_args(["0", "0", "0", "--detach", "--controller", "ctl"])
    assert r.options == action_client.FollowOptions(True, 60.0, True, "ctl")
    assert send_trajectory.parse_args(["circle"]).wait is True
    assert send_trajectory.parse_args(["line", "--wait"]).wait is True
    assert send_trajectory.parse_args(["line", "--no-wait"]).options.wait is False


@pytest.mark.parametrize(
    "argv",
    [["nan", "0", "0"], ["0", "inf", "0"], ["0", "0", "0", "--timeout", "0"], ["0", "0"]],
)
def test_send_goal_rejects_bad_arguments_with_exit_code_2(argv):
    with pytest.raises(SystemExit) as exc:
        send_goal.parse_args(argv)
    assert exc.value.code == ar.EXIT_USAGE == 2  # argparse's usage error


def test_tools_default_to_the_odom_frame_of_their_namespace():
    assert one_shot.default_frame("/") == "odom"
    assert one_shot.default_frame("/robot1") == "robot1/odom"
    assert one_shot.default_frame("/fleet/robot1/") == "fleet/robot1/odom"
    assert send_goal.parse_args(["0", "0", "0"]).frame_id is None
    assert send_goal.parse_args(["0", "0", "0", "--frame", "map"]).frame_id == "map"
    r = send_trajectory.parse_args(["circle", "--wait"])
    assert r.frame_id is None and r.wait and r.timeout_s == pytest.approx(r.duration_s + 31.0)


def test_the_pose_goal_is_the_pose_stamped_now_in_the_namespaces_odom():
    r = send_goal.parse_args(["1.0", "0.5", "90"])
    goal = send_goal.pose_goal(r, 12.25, "/robot1")
    assert goal == send_goal.PoseGoal(12.25, "robot1/odom", r.pose)
    assert goal.pose == pytest.approx((1.0, 0.5, math.pi / 2), abs=1e-15)
    assert send_goal.pose_goal(r, 12.25, "/").frame_id == "odom"
    framed = send_goal.parse_args(["1.0", "0.5", "90", "--frame", "map"])
    assert send_goal.pose_goal(framed, 0.5, "/robot1").frame_id == "map"
    assert send_goal.sent_line(goal, "/robot1/navigate_to_pose") == (
        "goal x=1 m y=0.5 m θ=90.0° in 'robot1/odom' sent to /robot1/navigate_to_pose"
    )


def test_the_path_goal_starts_start_delay_after_now_one_stamp_per_sample():
    r = send_trajectory.parse_args(
        ["line", "--v-x", "0.1", "--v-y", "0", "--theta-d", "0", "--duration", "2"]
    )
    goal = send_trajectory.path_goal(r, 100.0, "/robot2")
    assert goal.frame_id == "robot2/odom"
    assert goal.stamp_s == pytest.approx(101.0, abs=1e-12)  # --start-delay 1 s
    assert len(goal.times_s) == len(goal.poses) == 41  # 2 s every 0.05 s, both ends
    assert goal.times_s[0] == pytest.approx(101.0, abs=1e-12)
    assert goal.times_s[-1] == pytest.approx(103.0, abs=1e-12)
    assert all(b - a == pytest.approx(0.05, abs=1e-9) for a, b in itertools.pairwise(goal.times_s))
    assert goal.poses[0] == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    assert goal.poses[-1] == pytest.approx((0.2, 0.0, 0.0), abs=1e-12)
    assert send_trajectory.sent_line(goal, "/robot2/follow_path") == (
        "trajectory of 41 poses over 2.0 s in 'robot2/odom' sent to /robot2/follow_path"
    )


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
    with pytest.raises(SystemExit) as exc:
        send_trajectory.parse_args(argv)
    assert exc.value.code == 2


def test_the_progress_lines_read_the_feedback_in_si_units():
    assert send_goal.progress_line(0.41234, 3.21, 2.06) == (
        "goal: 0.412 m to go, 3.2 s elapsed, ETA 2.1 s"
    )
    assert send_goal.progress_line(math.nan, 0.0, math.inf) == (
        "goal: ? m to go, 0.0 s elapsed, ETA ? s"
    )
    assert send_trajectory.progress_line(0.8425, 0.0304) == (
        "trajectory: 0.843 m to the end, 0.030 m/s"
    )


def test_error_codes_are_named_as_nav2_names_them():
    assert ar.error_name(ag.INVALID_PATH) == "INVALID_PATH (103)"
    assert ar.error_name(ag.NO_VALID_CONTROL) == "NO_VALID_CONTROL (106)"
    assert ar.error_name(ag.CONTROLLER_TIMED_OUT) == "CONTROLLER_TIMED_OUT (107)"
    assert ar.error_name(ag.UNKNOWN) == "UNKNOWN (100)"
    assert ar.error_name(104) == "PATIENCE_EXCEEDED (104)"
    assert ar.error_name(42) == "error code 42"
    assert sorted(ar.ERROR_NAMES) == [0, *range(100, 108)]


@pytest.mark.parametrize(
    "ending,exit_code,level,text",
    [
        (ar.Ending(ar.STATUS_SUCCEEDED), 0, "info", "goal reached"),
        (
            ar.Ending(ar.STATUS_ABORTED, ag.INVALID_PATH, "rejected: frame 'map' is not 'odom'"),
            1,
            "error",
            "goal aborted: INVALID_PATH (103): rejected: frame 'map' is not 'odom'",
        ),
        (
            ar.Ending(ar.STATUS_ABORTED, ag.UNKNOWN, "replaced by a new goal"),
            1,
            "error",
            "goal aborted: UNKNOWN (100): replaced by a new goal",
        ),
        (
            ar.Ending(ar.STATUS_ABORTED, ag.CONTROLLER_TIMED_OUT, ""),
            1,
            "error",
            "goal aborted: CONTROLLER_TIMED_OUT (107): no reason given",
        ),
        (
            ar.Ending(ar.STATUS_CANCELED, ag.NONE, "cancelled"),
            1,
            "error",
            "goal cancelled by another client (cancelled)",
        ),
        (ar.Ending(ar.STATUS_UNKNOWN), 1, "error", "goal ended with status UNKNOWN"),
    ],
)
def test_how_a_goal_ended_on_its_own_is_one_exit_code_and_one_line(ending, exit_code, level, text):
    assert ar.result_report("goal", ending) == ar.Report(exit_code, level, text)


def test_a_cancel_listed_for_another_goal_or_none_is_a_refusal():
    assert ar.cancel_code(ar.CANCEL_ERROR_NONE, ours_listed=True) == ar.CANCEL_ERROR_NONE
    assert ar.cancel_code(ar.CANCEL_ERROR_NONE, ours_listed=False) == ar.CANCEL_ERROR_REJECTED
    assert ar.cancel_code(ar.CANCEL_ERROR_GOAL_TERMINATED, False) == (
        ar.CANCEL_ERROR_GOAL_TERMINATED
    )


SERVICE = "/robot1/controller/cancel"


def _cancelled(why, answer, ending):
    return ar.cancel_report(
        "goal", why, answer, ending, timeout_s=60.0, waited_s=3.0, cancel_service=SERVICE
    )


def test_a_confirmed_cancel_exits_124_on_timeout_and_130_on_interrupt():
    canceled = ar.Ending(ar.STATUS_CANCELED, ag.NONE, "cancelled")
    assert _cancelled(ar.TIMED_OUT, ar.CANCEL_ERROR_NONE, canceled) == ar.Report(
        124, "warning", "--timeout 60 s expired: goal cancelled, the base stops"
    )
    assert _cancelled(ar.INTERRUPTED, ar.CANCEL_ERROR_NONE, canceled) == ar.Report(
        130, "warning", "interrupted: goal cancelled, the base stops"
    )
    # The cancel accepted (the controller stops the wheels then) but no result yet: confirmed.
    accepted = _cancelled(ar.TIMED_OUT, ar.CANCEL_ERROR_NONE, None)
    assert accepted.exit_code == 124 and accepted.level == "warning"
    assert accepted.text == (
        "--timeout 60 s expired: cancel accepted, the base stops (no result within 3 s)"
    )


def test_a_goal_that_ended_as_the_tool_gave_up_keeps_its_own_result_on_timeout():
    reached = ar.Ending(ar.STATUS_SUCCEEDED)
    aborted = ar.Ending(ar.STATUS_ABORTED, ag.NO_VALID_CONTROL, "e-stop engaged")
    assert _cancelled(ar.TIMED_OUT, ar.CANCEL_ERROR_GOAL_TERMINATED, reached) == ar.Report(
        0, "info", "--timeout 60 s expired; meanwhile the goal reached"
    )
    assert _cancelled(ar.TIMED_OUT, None, aborted) == ar.Report(
        1,
        "error",
        "--timeout 60 s expired; meanwhile the goal aborted: NO_VALID_CONTROL (106): "
        "e-stop engaged",
    )
    # Interrupted is 130 whatever became of the goal.
    assert _cancelled(ar.INTERRUPTED, None, reached).exit_code == 130
    assert _cancelled(ar.INTERRUPTED, None, aborted).exit_code == 130
    terminated = _cancelled(ar.INTERRUPTED, ar.CANCEL_ERROR_GOAL_TERMINATED, None)
    assert terminated == ar.Report(130, "warning", "interrupted; the goal had already ended")


@pytest.mark.parametrize(
    "answer,said",
    [
        (None, "no answer"),
        (ar.CANCEL_ERROR_REJECTED, "refused"),
        (ar.CANCEL_ERROR_UNKNOWN_GOAL_ID, "the server does not know the goal"),
        (9, "answer 9"),
    ],
)
def test_an_unconfirmed_cancel_is_said_loudly_with_the_service_to_call(answer, said):
    for why, code in ((ar.TIMED_OUT, 124), (ar.INTERRUPTED, 130)):
        report = _cancelled(why, answer, None)
        assert report.exit_code == code and report.level == "error"
        assert f"the cancel was NOT confirmed ({said} within 3 s)" in report.text
        assert f"`ros2 service call {SERVICE} std_srvs/srv/Trigger`" in report.text


def test_action_and_service_names_in_a_namespace():
    assert ar.action_path("/", ag.NAVIGATE_TO_POSE) == "/navigate_to_pose"
    assert ar.action_path("/robot1", ag.FOLLOW_PATH) == "/robot1/follow_path"
    assert ar.action_path("/fleet/robot1/", "follow_path") == "/fleet/robot1/follow_path"
    assert action_client.cancel_service("/", "controller") == "/controller/cancel"
    assert action_client.cancel_service("/robot1", "ctl") == "/robot1/ctl/cancel"


class Clock:
    def __init__(self) -> None:
        self.now_s = 0.0

    def __call__(self) -> float:
        return self.now_s


def test_on_a_terminal_the_progress_line_is_rewritten_in_place():
    out, clock = io.StringIO(), Clock()
    line = ar.ProgressLine(out, tty=True, clock=clock)
    assert line.show("goal: 0.400 m to go")
    clock.now_s = 0.05  # under 0.1 s later: not redrawn
    assert not line.show("goal: 0.390 m to go")
    clock.now_s = 0.2
    assert line.show("goal: 0 m")  # shorter: blanks the rest of the longer one
    line.end()
    line.end()  # once only
    assert out.getvalue() == "\rgoal: 0.400 m to go" + "\rgoal: 0 m" + " " * 10 + "\n"
    assert line.shown == 2


def test_into_a_pipe_the_progress_is_a_line_a_second_at_most():
    out, clock = io.StringIO(), Clock()
    line = ar.ProgressLine(out, tty=False, clock=clock)
    for t_s in (0.0, 0.5, 0.99, 1.0, 1.7, 2.1):
        clock.now_s = t_s
        line.show(f"at {t_s}")
    line.end()  # nothing to end
    assert out.getvalue() == "at 0.0\nat 1.0\nat 2.1\n"


@given(st.lists(st.floats(0.0, 5.0, allow_nan=False), min_size=1, max_size=60))
def test_the_progress_into_a_pipe_is_never_two_lines_within_a_second(steps):
    out, clock = io.StringIO(), Clock()
    line = ar.ProgressLine(out, tty=False, clock=clock)
    shown_at = []
    for step in steps:
        clock.now_s += step
        if line.show("x"):
            shown_at.append(clock.now_s)
    assert shown_at[0] == steps[0]  # the first feedback shows at once
    assert all(b - a >= 1.0 for a, b in itertools.pairwise(shown_at))
    assert out.getvalue().count("\n") == len(shown_at) == line.shown


def test_every_exit_code_is_documented_in_the_help_the_docstrings_and_the_guide():
    codes = {ar.EXIT_OK, ar.EXIT_FAILED, ar.EXIT_USAGE, ar.EXIT_TIMED_OUT, ar.EXIT_INTERRUPTED}
    assert codes == {0, 1, 2, 124, 130}
    guide = (ROOT / "docs" / "ros.md").read_text(encoding="utf-8")
    for code in codes:
        assert f"{code} " in ar.EXIT_CODES_EPILOG
        assert f"| {code} |" in guide
        for module in (send_goal, send_trajectory, ar):
            assert f"{code} " in module.__doc__, (module.__name__, code)
    assert "is the controller running?" in ar.EXIT_CODES_EPILOG
