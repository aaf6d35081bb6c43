"""The actions' state machine without rclpy: supervisor statuses → action outcomes, feedback."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from omni_base import action_goals as ag
from omni_base.control import ControllerConfig, PoseController
from omni_base.kinematics import BaseGeometry, Pose2D, Velocity2D
from omni_base.supervision import (
    ABORTED,
    ACCEPTED,
    CANCELLED,
    REACHED,
    ControllerSupervisor,
    SupervisorConfig,
    TargetTag,
)
from omni_base.trajectory import SampledPath

NS = 1_000_000_000
ZEROS = (0.0, 0.0, 0.0)


def supervisor(**config: float) -> ControllerSupervisor:
    geometry = BaseGeometry(wheel_radius_m=0.05, base_radius_m=0.2)
    return ControllerSupervisor(
        PoseController(geometry, ControllerConfig(max_wheel_speed_rad_s=30.0)),
        SupervisorConfig(**config),
    )


def action_tag(goal_id: str, kind: str = "goal") -> TargetTag:
    return TargetTag(kind, 0, "odom", goal_id)  # `ros2 action send_goal` leaves the stamp 0


def test_a_goal_reached_succeeds_with_no_error():
    sup, goals = supervisor(settle_time_s=0.0), ag.ActionGoals()
    tag = action_tag("a1")
    sup.on_odometry(1 * NS, Pose2D(0, 0, 0), now_s=1.0)
    goals.start(tag, "handle-a1")
    assert goals.finished(sup.on_goal(Pose2D(0.0, 0.0, 0.0), 1.0, tag=tag).statuses) == []
    d = sup.on_odometry(round(1.02 * NS), Pose2D(0, 0, 0), now_s=1.02, body_twist=None)
    assert goals.finished(d.statuses) == [("handle-a1", ag.Outcome(ag.SUCCEEDED, ag.NONE, ""))]
    assert len(goals) == 0


def test_two_action_goals_with_the_same_header_are_told_apart_by_their_ids():
    """The CLI leaves the stamp 0: the goal id alone tells a preempted goal from its successor."""
    sup, goals = supervisor(), ag.ActionGoals()
    sup.on_odometry(1 * NS, Pose2D(0, 0, 0), now_s=1.0)
    first, second = action_tag("a1"), action_tag("a2")
    goals.start(first, "first")
    sup.on_goal(Pose2D(1, 0, 0), 1.0, tag=first)
    goals.start(second, "second")
    ended = goals.finished(sup.on_goal(Pose2D(2, 0, 0), 1.01, tag=second).statuses)
    assert ended == [("first", ag.Outcome(ABORTED, ag.UNKNOWN, "replaced by a new goal"))]
    assert second in goals and first not in goals


def test_a_topic_goal_preempts_an_action_goal_and_an_action_goal_a_topic_path():
    sup, goals = supervisor(), ag.ActionGoals()
    sup.on_odometry(1 * NS, Pose2D(0, 0, 0), now_s=1.0)
    action = action_tag("a1")
    goals.start(action, "h")
    sup.on_goal(Pose2D(1, 0, 0), 1.0, tag=action)
    topic = TargetTag("goal", 5, "odom")
    ended = goals.finished(sup.on_goal(Pose2D(0, 1, 0), 1.1, tag=topic).statuses)
    assert [o.error_code for _, o in ended] == [ag.UNKNOWN]
    path = SampledPath([1.2, 2.2], [Pose2D(0, 0, 0), Pose2D(0.1, 0, 0)])
    follow = action_tag("a2", "trajectory")
    goals.start(follow, "h2")
    d = sup.on_trajectory(path, 1.2, tag=follow)
    assert d.statuses[0].tag == topic and d.statuses[0].cause == "replaced"
    assert goals.finished(d.statuses) == [] and follow in goals


def test_cancel_of_the_active_action_goal_stops_the_wheels_and_ends_it_canceled():
    sup, goals = supervisor(), ag.ActionGoals()
    sup.on_odometry(1 * NS, Pose2D(0, 0, 0), now_s=1.0)
    tag = action_tag("a1")
    goals.start(tag, "h")
    sup.on_goal(Pose2D(1, 0, 0), 1.0, tag=tag)
    assert max(
        map(abs, sup.on_odometry(round(1.02 * NS), Pose2D(0, 0, 0), 1.02).wheel_speeds_rad_s)
    )
    d = sup.on_cancel_target(tag, 1.05)
    assert d.wheel_speeds_rad_s == ZEROS
    assert goals.finished(d.statuses) == [
        ("h", ag.Outcome(ag.CANCELED, ag.NONE, d.statuses[0].reason))
    ]
    # Another goal with the same header but another id is not cancelled by it.
    other = action_tag("a2")
    goals.start(other, "h2")
    sup.on_goal(Pose2D(1, 0, 0), 1.1, tag=other)
    assert sup.on_cancel_target(tag, 1.2).statuses == ()


@pytest.mark.parametrize(
    ("event", "code"),
    [
        ("estop", ag.NO_VALID_CONTROL),
        ("odometry lost", ag.CONTROLLER_TIMED_OUT),
        ("frozen clock", ag.CONTROLLER_TIMED_OUT),
        ("simulator reset", ag.CONTROLLER_TIMED_OUT),
    ],
)
def test_faults_abort_the_action_with_its_code_and_zero_wheels(event: str, code: int):
    sup, goals = supervisor(odom_timeout_s=0.5), ag.ActionGoals()
    sup.on_odometry(3 * NS, Pose2D(0, 0, 0), now_s=1.0, steady_s=1.0)  # stamps on another clock
    tag = action_tag("a1")
    goals.start(tag, "h")
    sup.on_goal(Pose2D(1, 0, 0), 1.0, steady_s=1.0, tag=tag)
    if event == "estop":
        d = sup.on_estop(True, 1.1)
    elif event == "odometry lost":
        d = sup.on_watchdog(1.6, steady_s=1.6)
    elif event == "frozen clock":  # the ROS clock stands at 1.0 s while the steady one runs
        d = sup.on_watchdog(1.0, steady_s=1.6)
    else:
        d = sup.on_odometry(0, Pose2D(0, 0, 0), now_s=1.1, steady_s=1.1)
    assert d.wheel_speeds_rad_s == ZEROS
    [(handle, outcome)] = goals.finished(d.statuses)
    assert (handle, outcome.state, outcome.error_code) == ("h", ABORTED, code)
    assert outcome.error_msg


def test_refusals_end_the_action_aborted_with_the_reason():
    sup = supervisor(max_goal_distance_m=10.0)
    sup.on_odometry(1 * NS, Pose2D(0, 0, 0), now_s=1.0)
    far = sup.on_goal(Pose2D(40, 0, 0), 1.0, tag=action_tag("a1")).statuses[0]
    assert ag.outcome_of(far) == ag.Outcome(ABORTED, ag.INVALID_PATH, f"rejected: {far.reason}")
    sup.on_estop(True, 1.0)
    held = sup.on_goal(Pose2D(1, 0, 0), 1.0, tag=action_tag("a2")).statuses[0]
    assert ag.outcome_of(held).error_code == ag.NO_VALID_CONTROL
    assert "e-stop" in ag.outcome_of(held).error_msg
    frame = sup.reject(action_tag("a3"), "goal frame 'map' is not 'odom'").statuses[0]
    assert ag.outcome_of(frame).error_msg == "rejected: goal frame 'map' is not 'odom'"


def test_every_final_status_has_an_outcome_and_accepted_none():
    tag = action_tag("x")
    assert ag.outcome_of(ag.TargetStatus(tag, ACCEPTED)) is None
    for state in (REACHED, CANCELLED, ABORTED, "rejected"):
        assert ag.outcome_of(ag.TargetStatus(tag, state, "why", "replaced")) is not None


def test_start_needs_a_goal_id():
    with pytest.raises(ValueError, match="goal id"):
        ag.ActionGoals().start(TargetTag("goal"), "h")


def test_navigate_progress_distance_and_time():
    config = ControllerConfig()  # K_p 5, position tolerance 1 cm, heading 1°
    p = ag.navigate_progress(Pose2D(0, 0, 0), Pose2D(3, 4, 0), config, 2.5, settle_time_s=0.2)
    assert p.distance_remaining_m == pytest.approx(5.0, abs=1e-12)
    assert p.navigation_time_s == 2.5
    # x: ln(3 / (0.01/√2)) / 5, y: ln(4 / (0.01/√2)) / 5: the slower axis, plus the dwell.
    assert p.estimated_time_remaining_s == pytest.approx(
        math.log(4 / (0.01 / math.sqrt(2))) / 5 + 0.2, rel=1e-12
    )
    inside = ag.navigate_progress(Pose2D(0, 0, 0), Pose2D(0.001, 0, 0), config, 1.0, 0.2)
    assert inside.estimated_time_remaining_s == pytest.approx(0.2, abs=1e-12)


def test_saturated_law_time_runs_at_the_saturated_speed_first():
    # |e| = 1 m, s = 0.2 m, K_p = 5: 0.8 m at 1 m/s, then ln(0.2 / tol) / 5.
    t = ag.time_to_settle_s(1.0, 5.0, 0.2, 0.01)
    assert t == pytest.approx(0.8 + math.log(20) / 5, rel=1e-12)


@given(
    st.floats(-50, 50),
    st.floats(0.1, 20),
    st.floats(1e-3, 1.0),
    st.floats(1e-4, 0.1),
)
def test_time_to_settle_is_monotonic_in_the_error(
    error: float, gain: float, sat: float, tol: float
):
    t = ag.time_to_settle_s(error, gain, sat, tol)
    assert t >= 0.0
    assert ag.time_to_settle_s(error * 1.5, gain, sat, tol) >= t - 1e-12


def test_follow_progress_counts_the_path_left_and_the_offset_from_it():
    poses = [Pose2D(0, 0, 0), Pose2D(1, 0, 0), Pose2D(1, 1, 0)]
    path = SampledPath([0.0, 1.0, 2.0], poses)
    # At t = 0.5 s the reference is (0.5, 0); the base is 0.1 m beside it, moving at 0.3 m/s.
    p = ag.follow_progress(Pose2D(0.5, 0.1, 0), path, 0.5, Velocity2D(0.3, 0.0, 0.1))
    assert p.distance_to_goal_m == pytest.approx(0.1 + 0.5 + 1.0, abs=1e-12)
    assert p.speed_m_s == pytest.approx(0.3, abs=1e-12)
    end = ag.follow_progress(Pose2D(1, 1, 0), path, 5.0, None)
    assert end == ag.FollowProgress(0.0, 0.0)
