"""send_goal X Y THETA: drive to one pose through the controller's navigate_to_pose action.

An action client of ``navigate_to_pose`` (nav2_msgs/action/NavigateToPose, relative to the
tool's namespace: ``/robot1/navigate_to_pose`` under ``--ros-args -r __ns:=/robot1``), so it
works with Nav2's own navigator as well. Heading in degrees by default (``--rad`` for radians).
The frame defaults to the odom frame of the tool's namespace (``robot1/odom``), as
bringup.launch.py prefixes it; the goal is stamped on the clock the controller runs on.

It waits until the goal ends (``--no-wait``: until it is accepted; ``--wait`` is the default and
kept for old scripts), printing the distance remaining, the time elapsed and the estimated time
left as one progress line (rewritten in place on a terminal, once a second into a pipe). Exit
codes: 0 reached (``--no-wait``: accepted), 1 aborted or rejected (the error code's name and the
controller's message are printed) or no action server within 5 s (is the controller running?),
2 bad arguments, 124 ``--timeout`` expired (the goal was cancelled and the cancel confirmed),
130 Ctrl-C or SIGTERM (the goal was cancelled, unless ``--detach``). A cancel the controller does
not confirm is said loudly, with the ``~/cancel`` service to call; the code stays 124 or 130.

Argument handling, the goal's content and every line printed are plain Python (tested without
ROS); rclpy is imported in ``run``.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from omni_base.action_goals import NAVIGATE_TO_POSE
from omni_base.kinematics import Pose2D
from omni_base.nodes.plumbing import topics
from omni_base.nodes.plumbing.action_client import (
    DETACH_HELP,
    NO_NAV2_MSGS,
    WAIT_HELP,
    ActionGoal,
    FollowOptions,
    send_and_follow,
)
from omni_base.nodes.plumbing.action_report import (
    EXIT_CODES_EPILOG,
    EXIT_FAILED,
    action_path,
    number,
)
from omni_base.nodes.plumbing.one_shot import (
    DEFAULTS,
    ROS_ARGS_EPILOG,
    default_frame,
    run_tool,
    tool_main,
)


@dataclass(frozen=True)
class GoalRequest:
    pose: Pose2D  # SI: m, m, rad
    frame_id: str | None  # None: the odom frame of the tool's namespace
    wait: bool = True
    timeout_s: float = 60.0
    controller: str = topics.CONTROLLER  # node name, for its ~/cancel service
    detach: bool = False  # on Ctrl-C, leave the goal running

    @property
    def options(self) -> FollowOptions:
        return FollowOptions(self.wait, self.timeout_s, self.detach, self.controller)


def parse_args(argv: Sequence[str]) -> GoalRequest:
    parser = argparse.ArgumentParser(
        prog="send_goal",
        description=__doc__.split("\n")[0],
        formatter_class=DEFAULTS,
        epilog=EXIT_CODES_EPILOG + "\n\n" + ROS_ARGS_EPILOG,
    )
    parser.add_argument("x", type=float, help="goal x (m)")
    parser.add_argument("y", type=float, help="goal y (m)")
    parser.add_argument("theta", type=float, help="goal heading (deg, or rad with --rad)")
    parser.add_argument("--rad", action="store_true", help="THETA is in radians")
    parser.add_argument(
        "--frame", default=None, help="frame of the goal (default: the namespace's odom)"
    )
    parser.add_argument(
        "--wait", action=argparse.BooleanOptionalAction, default=True, help=WAIT_HELP
    )
    parser.add_argument("--detach", action="store_true", help=DETACH_HELP)
    parser.add_argument(
        "--timeout", type=float, default=60.0, help="cancel the goal after this long (s)"
    )
    parser.add_argument(
        "--controller", default=topics.CONTROLLER, help="controller node name (its ~/cancel)"
    )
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


@dataclass(frozen=True)
class PoseGoal:
    """NavigateToPose's goal as core types: its pose, stamped (s) in its frame."""

    stamp_s: float
    frame_id: str
    pose: Pose2D


def pose_goal(request: GoalRequest, now_s: float, namespace: str) -> PoseGoal:
    """The goal to send at ``now_s`` (the running clock) from a tool in ``namespace``."""
    return PoseGoal(now_s, request.frame_id or default_frame(namespace), request.pose)


def sent_line(goal: PoseGoal, where: str) -> str:
    p = goal.pose
    return (
        f"goal x={p.x:.4g} m y={p.y:.4g} m θ={math.degrees(p.theta):.1f}° in "
        f"'{goal.frame_id}' sent to {where}"
    )


def progress_line(distance_m: float, elapsed_s: float, eta_s: float) -> str:
    """NavigateToPose's feedback as one line: distance remaining, time elapsed, time left."""
    return (
        f"goal: {number(distance_m, '.3f')} m to go, {number(elapsed_s, '.1f')} s elapsed, "
        f"ETA {number(eta_s, '.1f')} s"
    )


def run(request: GoalRequest, ros_args: Sequence[str] | None) -> int:
    return run_tool("send_goal", ros_args, lambda executor, node: _send(request, executor, node))


def _send(request: GoalRequest, executor: Any, node: Any) -> int:
    try:
        from nav2_msgs.action import NavigateToPose
    except ImportError:
        node.get_logger().error(NO_NAV2_MSGS)
        return EXIT_FAILED

    from omni_base.nodes.plumbing.conversions import build_pose_stamped, stamp_to_seconds
    from omni_base.nodes.plumbing.ros_messages import rclpy_kit

    namespace = node.get_namespace()

    def build(now_s: float) -> tuple[Any, str]:
        goal = pose_goal(request, now_s, namespace)
        message = NavigateToPose.Goal()
        message.pose = build_pose_stamped(rclpy_kit(), goal.stamp_s, goal.frame_id, goal.pose)
        return message, sent_line(goal, action_path(namespace, NAVIGATE_TO_POSE))

    def describe(feedback: Any) -> str:
        return progress_line(
            feedback.distance_remaining,
            stamp_to_seconds(feedback.navigation_time),  # a Duration: sec, nanosec as a Time
            stamp_to_seconds(feedback.estimated_time_remaining),
        )

    goal = ActionGoal(NavigateToPose, NAVIGATE_TO_POSE, "goal", build, describe)
    return send_and_follow(executor, node, goal, request.options)


def main(args: list[str] | None = None) -> None:
    tool_main(parse_args, run, args)


if __name__ == "__main__":
    main()
