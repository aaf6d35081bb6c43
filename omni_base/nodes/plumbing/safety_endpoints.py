"""The endpoints every driver offers for the safety flow: e-stop, its latched state, odometry pose.

``~/estop`` (SetBool), ``estop_state`` (latched Bool, which the controller follows),
``~/reset_odometry`` (Trigger) and ``~/set_pose`` (PoseStamped in odom) exist on the hardware
``driver`` and on ``sim_driver`` alike, so the whole flow can be rehearsed in simulation. The
node supplies what they act on.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from std_msgs.msg import Bool
from std_srvs.srv import SetBool, Trigger

from omni_base.kinematics import Pose2D
from omni_base.nodes.plumbing import conversions as cv
from omni_base.nodes.plumbing import topics
from omni_base.nodes.plumbing.qos import profile
from omni_base.nodes.plumbing.runtime import fail_safe

ORIGIN = Pose2D(0.0, 0.0, 0.0)


class SafetyEndpoints:
    """Creates the four endpoints on ``node``; ``set_estop`` and ``set_pose`` do the work."""

    def __init__(
        self,
        node: Node,
        odom_frame: str,
        set_estop: Callable[[bool], None],
        set_pose: Callable[[Pose2D], None],
    ) -> None:
        self._node = node
        self._odom_frame = odom_frame
        self._set_estop = set_estop
        self._set_pose = set_pose
        self.engaged = False
        # Latched, so a controller started later still learns the state (topics.ESTOP_STATE).
        self._state_pub = node.create_publisher(
            Bool, topics.ESTOP_STATE, profile(topics.LATCHED_QOS)
        )
        self._state_pub.publish(Bool(data=False))
        node.create_service(SetBool, topics.ESTOP, self._on_estop)
        node.create_service(Trigger, topics.RESET_ODOMETRY, self._on_reset_odometry)
        node.create_subscription(
            PoseStamped, topics.SET_POSE, self._on_set_pose, profile(topics.TARGET_QOS)
        )

    # The node's _fail_safe runs when one of these raises (fail_safe looks it up on `self`).
    def _fail_safe(self) -> None:
        self._node._fail_safe()

    def get_logger(self) -> Any:  # what fail_safe logs through
        return self._node.get_logger()

    @fail_safe
    def _on_estop(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        self.engaged = bool(request.data)
        self._set_estop(self.engaged)
        self._state_pub.publish(Bool(data=self.engaged))
        response.success = True
        response.message = (
            "e-stop engaged: output latched at zero"
            if self.engaged
            else "e-stop released: the wheels stay still until a new target"
        )
        self._node.get_logger().info(response.message)  # a requested stop, not a fault
        return response

    @fail_safe
    def _on_reset_odometry(
        self, request: Trigger.Request, response: Trigger.Response
    ) -> Trigger.Response:
        self._set_pose(ORIGIN)
        response.success = True
        response.message = "odometry reset to the origin"
        self._node.get_logger().info(response.message)
        return response

    @fail_safe
    def _on_set_pose(self, msg: PoseStamped) -> None:
        try:
            pose = cv.goal_from_pose_stamped(msg, self._odom_frame)
        except ValueError as exc:
            self._node.get_logger().warning(f"set_pose rejected: {exc}", throttle_duration_sec=1.0)
            return
        self._set_pose(pose)
        self._node.get_logger().info(f"odometry set to {pose}")
