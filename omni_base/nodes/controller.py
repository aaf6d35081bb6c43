"""controller node: goal / trajectory / cmd_vel in, wheel_commands out (paper laws 15, 16, 18).

A thin adapter: messages are converted and validated by ``conversions``, every decision is taken
by ``omni_base.supervision.ControllerSupervisor`` around the core ``PoseController``. The law runs
in the odometry callback, so a command follows its pose by one callback; the timer is only the
watchdog. Every callback catches its own errors: bad input → one log line and no motion from it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from geometry_msgs.msg import PoseStamped, Twist, TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry, Path
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import Bool, Float64MultiArray
from std_srvs.srv import Trigger

from omni_base.control import PoseController
from omni_base.kinematics import Pose2D
from omni_base.nodes import conversions as cv
from omni_base.nodes import topics
from omni_base.nodes.parameter_spec import (
    CONTROLLER_NODE_PARAMS,
    controller_config_from_values,
    frames_from_values,
    geometry_from_values,
)
from omni_base.nodes.parameters import LiveParameters
from omni_base.nodes.qos import overridable, profile
from omni_base.nodes.ros_messages import rclpy_kit
from omni_base.nodes.runtime import fail_safe, spin_node
from omni_base.supervision import ControllerSupervisor, Decision, SupervisorConfig
from omni_base.trajectory import sample_poses


def supervisor_config_from_values(values: Mapping[str, Any]) -> SupervisorConfig:
    return SupervisorConfig(
        odom_timeout_s=float(values["odom_timeout_s"]),
        cmd_vel_timeout_s=float(values["cmd_vel_timeout_s"]),
    )


def validate_controller_values(values: Mapping[str, Any]) -> None:
    """Everything the node builds from its parameters; raises ValueError with the reason."""
    geometry_from_values(values)
    controller_config_from_values(values)
    frames_from_values(values)
    supervisor_config_from_values(values)
    if not (math.isfinite(values["path_speed_m_s"]) and values["path_speed_m_s"] > 0.0):
        raise ValueError(f"path_speed_m_s must be > 0, got {values['path_speed_m_s']!r}")


class ControllerNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("controller", **kwargs)
        self._params = LiveParameters(
            self, CONTROLLER_NODE_PARAMS, validate_controller_values, self._apply_parameters
        )
        values = self._params.values
        self._geometry = geometry_from_values(values)  # read-only: fixed for the node's life
        self._frames = frames_from_values(values)
        self._path_speed_m_s = float(values["path_speed_m_s"])
        self._supervisor = ControllerSupervisor(
            PoseController(self._geometry, controller_config_from_values(values)),
            supervisor_config_from_values(values),
        )
        self._kit = rclpy_kit()

        self._wheel_pub = self.create_publisher(
            Float64MultiArray,
            topics.WHEEL_COMMANDS,
            profile(topics.COMMAND_QOS),
            qos_overriding_options=overridable(),
        )
        self._reached_pub = self.create_publisher(
            Bool, topics.GOAL_REACHED, profile(topics.LATCHED_QOS)
        )
        self._error_pub = self.create_publisher(
            Vector3Stamped, topics.TRACKING_ERROR, profile(topics.STATE_QOS)
        )
        # The active target for RViz and record_run: latched path, q_d(t) every control step.
        self._reference_path_pub = self.create_publisher(
            Path, topics.REFERENCE_PATH, profile(topics.LATCHED_QOS)
        )
        self._reference_pub = self.create_publisher(
            PoseStamped, topics.REFERENCE, profile(topics.STATE_QOS)
        )
        self.create_subscription(
            Odometry,
            topics.ODOM,
            self._on_odometry,
            profile(topics.ODOMETRY_QOS),
            qos_overriding_options=overridable(),
        )
        self.create_subscription(
            PoseStamped, topics.GOAL_POSE, self._on_goal, profile(topics.TARGET_QOS)
        )
        self.create_subscription(
            Path, topics.TRAJECTORY, self._on_trajectory, profile(topics.TARGET_QOS)
        )
        stamped = bool(values["cmd_vel_stamped"])
        self.create_subscription(
            TwistStamped if stamped else Twist,
            topics.CMD_VEL,
            self._on_cmd_vel_stamped if stamped else self._on_cmd_vel,
            profile(topics.COMMAND_QOS),
            qos_overriding_options=overridable(),
        )
        self.create_service(Trigger, topics.CANCEL, self._on_cancel)
        self.create_subscription(
            Bool, topics.ESTOP_STATE, self._on_estop_state, profile(topics.LATCHED_QOS)
        )
        # A steady clock keeps the watchdog ticking when the system clock steps back (a ROS-clock
        # timer would wait for the clock to catch up); the ages it checks use the node clock.
        self.create_timer(
            float(values["watchdog_period_s"]),
            self._on_watchdog,
            clock=Clock(clock_type=ClockType.STEADY_TIME),
        )
        # Publish the latched state once so `send_goal --wait` never waits on an empty topic.
        self._reached_pub.publish(Bool(data=False))
        self.get_logger().info(
            f"controller ready: law {values['law']}, K_p {tuple(values['kp'])}, "
            f"K_I {tuple(values['ki'])}, frame '{self._frames.odom}'"
        )

    # --- time --------------------------------------------------------------------------------
    def _now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    # --- callbacks: convert, decide, publish; never raise --------------------------------------
    @fail_safe
    def _on_odometry(self, msg: Odometry) -> None:
        try:
            sample = cv.odometry_from_msg(msg, self._frames.odom)
        except ValueError as exc:
            # Odometry arrives at the driver's rate: one line per second, not fifty.
            self.get_logger().warning(f"odometry rejected: {exc}", throttle_duration_sec=1.0)
            return
        self._publish(
            self._supervisor.on_odometry(sample.stamp_ns, sample.pose, self._now_s()), msg
        )

    @fail_safe
    def _on_goal(self, msg: PoseStamped) -> None:
        try:
            goal = cv.goal_from_pose_stamped(msg, self._frames.odom)
        except ValueError as exc:
            self._warn(f"goal rejected: {exc}")
            return
        self.get_logger().info(
            f"new goal x={goal.x:.3f} m y={goal.y:.3f} m θ={math.degrees(goal.theta):.1f}°"
        )
        now_s = self._now_s()
        self._publish(self._supervisor.on_goal(goal, now_s))
        self._publish_reference_path(now_s, [now_s], [goal])

    @fail_safe
    def _on_trajectory(self, msg: Path) -> None:
        now_s = self._now_s()
        try:
            path = cv.sampled_path_from_path(msg, now_s, self._path_speed_m_s, self._frames.odom)
        except ValueError as exc:
            self._warn(f"trajectory rejected: {exc}")
            return
        self.get_logger().info(
            f"new trajectory: {len(path.poses)} poses over {path.duration_s:.2f} s, "
            f"starting {path.times_s[0] - now_s:+.2f} s from now"
        )
        self._publish(self._supervisor.on_trajectory(path, now_s))
        self._publish_reference_path(now_s, *sample_poses(path, path.times_s[0]))

    @fail_safe
    def _on_cmd_vel_stamped(self, msg: TwistStamped) -> None:
        try:
            twist = cv.body_twist_from_twist_stamped(msg, self._frames.base)
        except ValueError as exc:
            self._warn(f"cmd_vel rejected: {exc}")
            return
        self._publish(self._supervisor.on_cmd_vel(twist, self._now_s()))

    @fail_safe
    def _on_cmd_vel(self, msg: Twist) -> None:
        try:
            twist = cv.body_twist_from_twist(msg)
        except ValueError as exc:
            self._warn(f"cmd_vel rejected: {exc}")
            return
        self._publish(self._supervisor.on_cmd_vel(twist, self._now_s()))

    @fail_safe
    def _on_cancel(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        previous = self._supervisor.mode.value
        self._publish(self._supervisor.on_cancel(self._now_s()))
        response.success = True
        response.message = f"stopped ({previous} cancelled); holding still"
        self.get_logger().info(response.message)
        return response

    @fail_safe
    def _on_estop_state(self, msg: Bool) -> None:
        self._publish(self._supervisor.on_estop(bool(msg.data), self._now_s()))

    @fail_safe
    def _on_watchdog(self) -> None:
        self._publish(self._supervisor.on_watchdog(self._now_s()))

    def _publish(self, decision: Decision, odom: Odometry | None = None) -> None:
        kit = self._kit
        if decision.warning is not None:
            self._warn(decision.warning)
        if decision.wheel_speeds_rad_s is not None:
            self._wheel_pub.publish(cv.build_wheel_commands(kit, decision.wheel_speeds_rad_s))
        if decision.goal_reached is not None:
            self._reached_pub.publish(Bool(data=decision.goal_reached))
            if decision.goal_reached:
                self.get_logger().info("goal reached")
        if decision.error is not None and odom is not None:
            t_s = cv.stamp_to_seconds(odom.header.stamp)
            self._error_pub.publish(
                cv.build_tracking_error(kit, t_s, self._frames.odom, decision.error)
            )
        if decision.reference is not None and odom is not None:
            t_s = cv.stamp_to_seconds(odom.header.stamp)
            self._reference_pub.publish(
                cv.build_pose_stamped(kit, t_s, self._frames.odom, decision.reference)
            )

    def _publish_reference_path(
        self, now_s: float, times_s: Sequence[float], poses: Sequence[Pose2D]
    ) -> None:
        self._reference_path_pub.publish(
            cv.build_path(self._kit, now_s, self._frames.odom, times_s, poses)
        )

    def _fail_safe(self) -> None:
        """After an unexpected error: zero wheel commands and drop the target."""
        self._wheel_pub.publish(
            cv.build_wheel_commands(self._kit, (0.0,) * self._geometry.n_wheels)
        )
        self._supervisor.on_cancel(self._now_s())

    def _warn(self, text: str) -> None:
        self.get_logger().warning(text)

    # --- parameters ----------------------------------------------------------------------------
    def _apply_parameters(self, values: Mapping[str, Any], changed: frozenset[str]) -> None:
        """Gains, limits, tolerances, timeouts and path speed apply live (validated already)."""
        self._supervisor.controller.set_config(controller_config_from_values(values))
        self._supervisor.set_config(supervisor_config_from_values(values))
        self._path_speed_m_s = float(values["path_speed_m_s"])


def main(args: list[str] | None = None) -> None:
    spin_node(ControllerNode, args)


if __name__ == "__main__":
    main()
