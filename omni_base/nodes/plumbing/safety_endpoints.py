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
    """Creates the four endpoints on ``node``; ``set_estop`` and ``set_pose`` do the work.

    ``set_estop`` may return why the base stays stopped after a release (the hardware driver's
    wired e-stop with its loop still open): the service then answers ``success = false`` with
    it. ``estop_engaged`` is the state to publish (default: the service's own latch); a node
    whose state can change without the service (the wired e-stop) calls ``publish_state``.
    """

    def __init__(
        self,
        node: Node,
        odom_frame: str,
        set_estop: Callable[[bool], str | None],
        set_pose: Callable[[Pose2D], None],
        estop_engaged: Callable[[], bool] | None = None,
    ) -> None:
        self._node = node
        self._odom_frame = odom_frame
        self._set_estop = set_estop
        self._set_pose = set_pose
        self._estop_engaged = estop_engaged or (lambda: self.engaged)
        self.engaged = False  # the service's latch
        self._published = False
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

    def publish_state(self, engaged: bool) -> None:
        """Publish ``estop_state`` when it differs from the last one published."""
        if engaged != self._published:
            self._published = engaged
            self._state_pub.publish(Bool(data=engaged))

    @fail_safe
    def _on_estop(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        self.engaged = bool(request.data)
        problem = self._set_estop(self.engaged)
        engaged = self._estop_engaged()
        self._published = not engaged  # publish this answer's state even if unchanged
        self.publish_state(engaged)
        response.success = problem is None
        if problem is not None:
            response.message = problem
            self._node.get_logger().warning(problem)
            return response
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
