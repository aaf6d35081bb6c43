"""send_goal X Y THETA: publish one goal_pose; ``--wait`` blocks until it is reached.

Heading in degrees by default (``--rad`` for radians). The frame defaults to the odom frame of
the tool's namespace (``robot1/odom`` under ``--ros-args -r __ns:=/robot1``), as bringup.launch.py
prefixes it. The tool reads the controller's ``~/goal_status`` answer to its own goal (matched by
stamp and frame), so a rejection and its reason show within a second. Exit codes, one meaning
each: 0 accepted (with ``--wait``: reached), 1 not reached before ``--timeout``, no answer, or
interrupted, 2 bad arguments (argparse, before anything is published), 3 nobody subscribes to
goal_pose (no controller), 4 rejected (the reason is printed), 5 accepted, then cancelled,
replaced by another target or aborted (e-stop, odometry lost). Ctrl-C or SIGTERM during
``--wait`` cancels the goal if it is still the controller's active target, as an interrupted
action client does (``--detach``: leave it running).

The argument handling is plain Python (tested without ROS); rclpy is imported in ``run``.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from omni_base.kinematics import Pose2D
from omni_base.nodes.plumbing import topics
from omni_base.nodes.plumbing.one_shot import (
    DEFAULTS,
    DETACH_HELP,
    EXIT_NO_CONTROLLER,
    EXIT_NOT_DONE,
    ROS_ARGS_EPILOG,
    StatusWaiter,
    await_outcome,
    cancel_publisher,
    default_frame,
    run_tool,
    subscribe_status,
    tool_main,
    wait_for_clock,
    wait_for_controller,
)


@dataclass(frozen=True)
class GoalRequest:
    pose: Pose2D  # SI: m, m, rad
    frame_id: str | None  # None: the odom frame of the tool's namespace
    wait: bool
    timeout_s: float
    controller: str  # node name of the controller, for its ~/goal_reached
    detach: bool = False  # on Ctrl-C during --wait, leave the goal running


def parse_args(argv: Sequence[str]) -> GoalRequest:
    parser = argparse.ArgumentParser(
        prog="send_goal",
        description=__doc__.split("\n")[0],
        formatter_class=DEFAULTS,
        epilog=ROS_ARGS_EPILOG,
    )
    parser.add_argument("x", type=float, help="goal x (m)")
    parser.add_argument("y", type=float, help="goal y (m)")
    parser.add_argument("theta", type=float, help="goal heading (deg, or rad with --rad)")
    parser.add_argument("--rad", action="store_true", help="THETA is in radians")
    parser.add_argument(
        "--frame", default=None, help="frame of the goal (default: the namespace's odom)"
    )
    parser.add_argument("--wait", action="store_true", help="block until goal_reached")
    parser.add_argument("--detach", action="store_true", help=DETACH_HELP)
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
        Pose2D(args.x, args.y, theta),
        args.frame,
        args.wait,
        args.timeout,
        args.controller,
        args.detach,
    )


def run(request: GoalRequest, ros_args: Sequence[str] | None) -> int:
    return run_tool("send_goal", ros_args, lambda executor, node: _send(request, executor, node))


def _send(request: GoalRequest, executor: Any, node: Any) -> int:
    from geometry_msgs.msg import PoseStamped

    from omni_base.nodes.plumbing.conversions import build_pose_stamped, target_tag_from_header
    from omni_base.nodes.plumbing.qos import profile
    from omni_base.nodes.plumbing.ros_messages import rclpy_kit

    frame = request.frame_id or default_frame(node.get_namespace())
    publisher = node.create_publisher(PoseStamped, topics.GOAL_POSE, profile(topics.TARGET_QOS))
    canceller = cancel_publisher(node, request.controller)
    waiter = StatusWaiter(None, request.wait)
    subscribe_status(node, request.controller, waiter)
    if not wait_for_controller(executor, node, publisher):
        return EXIT_NO_CONTROLLER
    now_s = wait_for_clock(executor, node)
    if now_s is None:
        return EXIT_NOT_DONE
    msg = build_pose_stamped(rclpy_kit(), now_s, frame, request.pose)
    waiter.tag = target_tag_from_header("goal", msg.header)  # the status echoes it exactly
    publisher.publish(msg)
    p = request.pose
    node.get_logger().info(
        f"goal x={p.x:.4g} m y={p.y:.4g} m θ={math.degrees(p.theta):.1f}° in '{frame}' sent"
    )
    own = None if request.detach or not request.wait else (canceller, msg.header)
    return await_outcome(executor, node, waiter, request.timeout_s, own)


def main(args: list[str] | None = None) -> None:
    tool_main(parse_args, run, args)


if __name__ == "__main__":
    main()
