"""send_goal X Y THETA: publish one goal_pose in odom; ``--wait`` blocks until goal_reached.

Heading in degrees by default (``--rad`` for radians). Exit codes, one meaning each: 0 published
(with ``--wait``: reached), 1 not reached before ``--timeout`` (or interrupted), 2 bad arguments
(argparse, before anything is published), 3 nobody subscribes to goal_pose (no controller).
``--wait`` trusts a ``goal_reached: true`` only after the controller's ``false`` for this goal,
so a latched true left over from an earlier goal is not mistaken for success.

The argument handling is plain Python (tested without ROS); rclpy is imported in ``run``.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace

from omni_base.kinematics import Pose2D
from omni_base.nodes import topics
from omni_base.nodes.one_shot import (
    EXIT_NO_CONTROLLER,
    EXIT_NOT_DONE,
    EXIT_OK,
    tool_main,
    wait_for_controller,
)


@dataclass(frozen=True)
class GoalRequest:
    pose: Pose2D  # SI: m, m, rad
    frame_id: str
    wait: bool
    timeout_s: float
    controller: str  # node name of the controller, for its ~/goal_reached


def parse_args(argv: Sequence[str]) -> GoalRequest:
    parser = argparse.ArgumentParser(prog="send_goal", description=__doc__.split("\n")[0])
    parser.add_argument("x", type=float, help="goal x (m)")
    parser.add_argument("y", type=float, help="goal y (m)")
    parser.add_argument("theta", type=float, help="goal heading (deg, or rad with --rad)")
    parser.add_argument("--rad", action="store_true", help="THETA is in radians")
    parser.add_argument("--frame", default="odom", help="frame of the goal (default: odom)")
    parser.add_argument("--wait", action="store_true", help="block until goal_reached")
    parser.add_argument("--timeout", type=float, default=60.0, help="--wait limit (s)")
    parser.add_argument("--controller", default=topics.CONTROLLER, help="controller node name")
    args = parser.parse_args(list(argv))
    theta = args.theta if args.rad else math.radians(args.theta)
    for name, value in (("x", args.x), ("y", args.y), ("theta", theta)):
        if not math.isfinite(value):
            parser.error(f"{name} must be finite, got {value}")
    if not (math.isfinite(args.timeout) and args.timeout > 0):
        parser.error(f"--timeout must be > 0, got {args.timeout}")
    return GoalRequest(
        Pose2D(args.x, args.y, theta), args.frame, args.wait, args.timeout, args.controller
    )


class ReachedWatcher:
    """goal_reached values after publishing: true counts only after this goal's false."""

    def __init__(self) -> None:
        self.acknowledged = False
        self.reached = False

    def on_value(self, value: bool) -> None:
        if not value:
            self.acknowledged = True
        elif self.acknowledged:
            self.reached = True


def run(request: GoalRequest, ros_args: Sequence[str] | None) -> int:
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from rclpy.executors import ExternalShutdownException
    from std_msgs.msg import Bool

    from omni_base.nodes.conversions import build_pose_stamped
    from omni_base.nodes.qos import profile
    from omni_base.nodes.ros_messages import rclpy_kit

    rclpy.init(args=ros_args)
    node = rclpy.create_node("send_goal")
    log = node.get_logger()
    watcher = ReachedWatcher()
    try:
        publisher = node.create_publisher(PoseStamped, topics.GOAL_POSE, profile(topics.TARGET_QOS))
        if request.wait:
            # Relative name: <namespace>/<controller>/goal_reached, the controller's ~/goal_reached.
            node.create_subscription(
                Bool,
                f"{request.controller}/goal_reached",
                lambda msg: watcher.on_value(bool(msg.data)),
                # Depth 10: the controller's "false" (goal accepted) and a "true" right after it
                # (goal already satisfied) must both arrive, not collapse into the last one.
                profile(replace(topics.LATCHED_QOS, depth=10)),
            )
        if not wait_for_controller(node, publisher):
            return EXIT_NO_CONTROLLER
        if request.wait:  # let the latched value of an earlier goal arrive before ours
            end = time.monotonic() + 0.3
            while time.monotonic() < end:
                rclpy.spin_once(node, timeout_sec=0.05)
            watcher.acknowledged = False
        stamp_s = node.get_clock().now().nanoseconds * 1e-9
        publisher.publish(build_pose_stamped(rclpy_kit(), stamp_s, request.frame_id, request.pose))
        p = request.pose
        log.info(f"goal x={p.x:.3f} m y={p.y:.3f} m θ={math.degrees(p.theta):.1f}° sent")
        if not request.wait:
            rclpy.spin_once(node, timeout_sec=0.2)  # give the middleware a moment to deliver
            return EXIT_OK
        deadline = time.monotonic() + request.timeout_s
        while not watcher.reached and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
        if watcher.reached:
            log.info("goal reached")
            return EXIT_OK
        log.error(
            f"goal not reached within {request.timeout_s:.1f} s"
            + ("" if watcher.acknowledged else " (the controller never acknowledged it)")
        )
        return EXIT_NOT_DONE
    except (KeyboardInterrupt, ExternalShutdownException):
        return EXIT_NOT_DONE
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def main(args: list[str] | None = None) -> None:
    tool_main(parse_args, run, args)


if __name__ == "__main__":
    main()
