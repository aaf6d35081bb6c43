"""The controller's navigate_to_pose and follow_path actions on a real ROS 2 graph.

Each test skips where rclpy or nav2_msgs is missing (run by ``colcon test`` on Jazzy). A probe
node feeds odometry, sends action goals with rclpy's ActionClient and records the wheel
commands; every wait is bounded and waits for the condition it then asserts.
"""

from __future__ import annotations

import math
from typing import Any

import pytest
from rclpy_support import spin_until

from omni_base import action_goals as ag
from omni_base.kinematics import Pose2D, Velocity2D

WAIT_S = 20.0  # generous: a loaded 2-core machine


def _nav2(rclpy: Any) -> Any:
    return pytest.importorskip("nav2_msgs.action", reason="nav2_msgs is not installed")


class ActionProbe:
    """One ControllerNode and a probe node on one single-threaded executor (as the node runs)."""

    def __init__(self, rclpy: Any, nav2: Any, **controller_kwargs: Any) -> None:
        from geometry_msgs.msg import PoseStamped
        from nav_msgs.msg import Odometry
        from rclpy.action import ActionClient
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import DurabilityPolicy, QoSProfile
        from std_msgs.msg import Bool, Float64MultiArray

        from omni_base.nodes.controller import ControllerNode
        from omni_base.nodes.plumbing import conversions as cv
        from omni_base.nodes.plumbing.ros_messages import rclpy_kit

        self.cv, self.kit, self.nav2 = cv, rclpy_kit(), nav2
        self.controller = ControllerNode(**controller_kwargs)
        self.node = rclpy.create_node("action_probe")
        self.wheels: list[tuple[float, ...]] = []
        self.feedback: list[Any] = []
        self.node.create_subscription(
            Float64MultiArray, "wheel_commands", lambda m: self.wheels.append(tuple(m.data)), 10
        )
        self.odom_pub = self.node.create_publisher(Odometry, "odom", 10)
        self.goal_pub = self.node.create_publisher(PoseStamped, "goal_pose", 1)
        self.estop_pub = self.node.create_publisher(
            Bool, "estop_state", QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        )
        self.navigate = ActionClient(self.node, nav2.NavigateToPose, ag.NAVIGATE_TO_POSE)
        self.follow = ActionClient(self.node, nav2.FollowPath, ag.FOLLOW_PATH)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.controller)
        self.executor.add_node(self.node)
        self.pose = Pose2D(0.0, 0.0, 0.0)
        assert self.spin_until(
            lambda: (
                self.navigate.server_is_ready()
                and self.follow.server_is_ready()
                and self.odom_pub.get_subscription_count() > 0
                and self.goal_pub.get_subscription_count() > 0
            )
        )

    def spin_until(self, condition: Any, timeout_s: float = WAIT_S, each: Any = None) -> bool:
        if each is None:
            return spin_until(self.executor, condition, timeout_s)

        def fed() -> bool:
            each()
            return condition()

        return spin_until(self.executor, fed, timeout_s)

    def now_s(self) -> float:
        return self.node.get_clock().now().nanoseconds * 1e-9

    def publish_odometry(self) -> None:
        self.odom_pub.publish(
            self.cv.build_odometry(self.kit, self.now_s(), self.pose, Velocity2D(0, 0, 0))
        )

    def pose_goal(self, x: float, y: float, theta: float, frame: str = "odom") -> Any:
        goal = self.nav2.NavigateToPose.Goal()
        goal.pose = self.cv.build_pose_stamped(self.kit, 0.0, frame, Pose2D(x, y, theta))
        return goal

    def send(self, client: Any, goal: Any) -> Any:
        future = client.send_goal_async(goal, feedback_callback=self.feedback.append)
        assert self.spin_until(future.done, each=self.publish_odometry)
        handle = future.result()
        assert handle.accepted
        return handle

    def result(self, handle: Any) -> Any:
        future = handle.get_result_async()
        assert self.spin_until(future.done, each=self.publish_odometry)
        return future.result()

    def result_without_odometry(self, handle: Any) -> Any:
        future = handle.get_result_async()
        assert self.spin_until(future.done)
        return future.result()

    def close(self) -> None:
        self.executor.shutdown()
        self.navigate.destroy()
        self.follow.destroy()
        self.controller.destroy_node()
        self.node.destroy_node()


def moving(speeds: tuple[float, ...]) -> bool:
    return max(map(abs, speeds)) > 1e-9


@pytest.fixture
def probe(rclpy: Any) -> Any:
    p = ActionProbe(rclpy, _nav2(rclpy))
    try:
        yield p
    finally:
        p.close()


def test_navigate_to_pose_succeeds_once_settled_with_feedback(probe: Any) -> None:
    from action_msgs.msg import GoalStatus

    handle = probe.send(probe.navigate, probe.pose_goal(0.5, 0.0, 0.0))
    assert probe.spin_until(lambda: probe.feedback, each=probe.publish_odometry)
    first = probe.feedback[0].feedback
    assert first.distance_remaining == pytest.approx(0.5, abs=1e-6)
    assert first.current_pose.header.frame_id == "odom"
    estimated = first.estimated_time_remaining.sec + first.estimated_time_remaining.nanosec * 1e-9
    assert estimated > 0.5  # ln(0.5 / 7 mm) / 5 = 0.85 s, plus the dwell
    probe.pose = Pose2D(0.5, 0.0, 0.0)  # the base is there and still: it settles
    wrapped = probe.result(handle)
    assert wrapped.status == GoalStatus.STATUS_SUCCEEDED
    assert (wrapped.result.error_code, wrapped.result.error_msg) == (ag.NONE, "")


def test_a_cancel_stops_the_wheels_before_it_is_answered(probe: Any) -> None:
    from action_msgs.msg import GoalStatus

    handle = probe.send(probe.navigate, probe.pose_goal(2.0, 0.0, 0.0))
    assert probe.spin_until(
        lambda: probe.wheels and moving(probe.wheels[-1]), each=probe.publish_odometry
    )
    cancel = handle.cancel_goal_async()
    assert probe.spin_until(cancel.done)
    assert len(cancel.result().goals_canceling) == 1
    # The zero command was published in the cancel callback, before the answer: it is here.
    assert probe.spin_until(lambda: not moving(probe.wheels[-1]), timeout_s=1.0)
    n = len(probe.wheels)
    wrapped = probe.result(handle)
    assert wrapped.status == GoalStatus.STATUS_CANCELED
    assert not any(moving(w) for w in probe.wheels[n:])  # odometry went on: nothing moves


def test_a_topic_goal_preempts_an_action_goal(probe: Any) -> None:
    from action_msgs.msg import GoalStatus

    handle = probe.send(probe.navigate, probe.pose_goal(2.0, 0.0, 0.0))
    probe.goal_pub.publish(probe.cv.build_pose_stamped(probe.kit, 1.0, "odom", Pose2D(0, 1, 0)))
    wrapped = probe.result(handle)
    assert wrapped.status == GoalStatus.STATUS_ABORTED
    assert wrapped.result.error_code == ag.UNKNOWN
    assert "replaced" in wrapped.result.error_msg


def test_an_action_goal_preempts_the_previous_one_with_the_same_header(probe: Any) -> None:
    from action_msgs.msg import GoalStatus

    first = probe.send(probe.navigate, probe.pose_goal(2.0, 0.0, 0.0))
    second = probe.send(probe.navigate, probe.pose_goal(0.0, 0.0, 0.0))
    assert probe.result(first).status == GoalStatus.STATUS_ABORTED
    probe.pose = Pose2D(0.0, 0.0, 0.0)
    assert probe.result(second).status == GoalStatus.STATUS_SUCCEEDED


def test_the_estop_aborts_the_action_and_refuses_the_next(probe: Any) -> None:
    from action_msgs.msg import GoalStatus
    from std_msgs.msg import Bool

    handle = probe.send(probe.navigate, probe.pose_goal(2.0, 0.0, 0.0))
    assert probe.spin_until(
        lambda: probe.wheels and moving(probe.wheels[-1]), each=probe.publish_odometry
    )
    probe.estop_pub.publish(Bool(data=True))
    wrapped = probe.result(handle)
    assert (wrapped.status, wrapped.result.error_code) == (
        GoalStatus.STATUS_ABORTED,
        ag.NO_VALID_CONTROL,
    )
    # The zero is published before the action ends; the probe may take the result first.
    assert probe.spin_until(lambda: not moving(probe.wheels[-1]), timeout_s=2.0)
    refused = probe.result(probe.send(probe.navigate, probe.pose_goal(1.0, 0.0, 0.0)))
    assert refused.result.error_code == ag.NO_VALID_CONTROL
    assert refused.result.error_msg.startswith("rejected:") and "e-stop" in refused.result.error_msg


def test_lost_odometry_aborts_the_action_with_zero_wheels(probe: Any) -> None:
    from action_msgs.msg import GoalStatus

    handle = probe.send(probe.navigate, probe.pose_goal(2.0, 0.0, 0.0))
    assert probe.spin_until(
        lambda: probe.wheels and moving(probe.wheels[-1]), each=probe.publish_odometry
    )
    wrapped = probe.result_without_odometry(handle)
    assert (wrapped.status, wrapped.result.error_code) == (
        GoalStatus.STATUS_ABORTED,
        ag.CONTROLLER_TIMED_OUT,
    )
    assert probe.spin_until(lambda: not moving(probe.wheels[-1]), timeout_s=2.0)


def test_follow_path_refuses_a_path_in_another_frame_and_tracks_one_in_odom(probe: Any) -> None:
    from action_msgs.msg import GoalStatus

    def path_goal(frame: str) -> Any:
        goal = probe.nav2.FollowPath.Goal()
        # All stamps zero: the controller times the path at path_speed_m_s from now.
        goal.path = probe.cv.build_path(
            probe.kit, 0.0, frame, [0.0, 0.0], [Pose2D(0, 0, 0), Pose2D(0.02, 0, 0)]
        )
        return goal

    refused = probe.result(probe.send(probe.follow, path_goal("map")))
    assert (refused.status, refused.result.error_code) == (
        GoalStatus.STATUS_ABORTED,
        ag.INVALID_PATH,
    )
    assert "map" in refused.result.error_msg
    handle = probe.send(probe.follow, path_goal("odom"))
    assert probe.spin_until(lambda: probe.feedback, each=probe.publish_odometry)
    assert probe.feedback[-1].feedback.distance_to_goal == pytest.approx(0.02, abs=0.02)
    probe.pose = Pose2D(0.02, 0.0, 0.0)
    wrapped = probe.result(handle)
    assert wrapped.status == GoalStatus.STATUS_SUCCEEDED
    assert math.isfinite(probe.feedback[-1].feedback.speed)


def test_a_frozen_clock_cannot_keep_an_action_running(rclpy: Any) -> None:
    """use_sim_time without /clock: the ROS clock stands at 0; the steady clock ends the goal."""
    from action_msgs.msg import GoalStatus
    from rclpy.parameter import Parameter

    probe = ActionProbe(
        rclpy, _nav2(rclpy), parameter_overrides=[Parameter("use_sim_time", value=True)]
    )
    try:
        handle = probe.send(probe.navigate, probe.pose_goal(2.0, 0.0, 0.0))
        assert probe.spin_until(
            lambda: probe.wheels and moving(probe.wheels[-1]), each=probe.publish_odometry
        )
        wrapped = probe.result_without_odometry(handle)
        assert (wrapped.status, wrapped.result.error_code) == (
            GoalStatus.STATUS_ABORTED,
            ag.CONTROLLER_TIMED_OUT,
        )
        assert not moving(probe.wheels[-1])
    finally:
        probe.close()
