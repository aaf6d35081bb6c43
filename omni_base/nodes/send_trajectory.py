"""send_trajectory line|circle|ellipse [the paper's parameters]: follow a time-stamped Path.

The core trajectory is sampled every ``--dt`` seconds for ``--duration`` seconds and stamped on the
ROS clock, starting ``--start-delay`` seconds from now (so the first stamp is not already in the
past when the controller receives it). Lengths in metres, angles in degrees (``--rad`` for
radians), rates in rad/s. Defaults are the paper's experiments (§6.2-6.4) in SI units.

The Path goes as the goal of the controller's ``follow_path`` action (nav2_msgs/action/FollowPath,
relative to the tool's namespace), in the odom frame of that namespace by default (``robot1/odom``).
As send_goal, it waits until the path's end is reached within the controller's tolerances
(``--no-wait``: until it is accepted), printing the distance to the end and the speed as one
progress line. Exit codes as send_goal's: 0 reached (``--no-wait``: accepted), 1 aborted or
rejected (the error code's name and message are printed) or no action server within 5 s, 2 bad
arguments, 124 ``--timeout`` (default: duration + start delay + 30 s) expired and the path was
cancelled, 130 Ctrl-C or SIGTERM (the path was cancelled, unless ``--detach``).

The argument handling, sampling, the goal's content and every line printed are plain Python
(tested without ROS); rclpy is imported in ``run``.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from omni_base.action_goals import FOLLOW_PATH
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
from omni_base.trajectory import CircleTrajectory, EllipseTrajectory, LineTrajectory, Trajectory


@dataclass(frozen=True)
class TrajectoryRequest:
    trajectory: Trajectory
    duration_s: float
    dt_s: float
    start_delay_s: float
    frame_id: str | None  # None: the odom frame of the tool's namespace
    wait: bool = True
    timeout_s: float = 60.0  # from sending the path; then it is cancelled
    controller: str = topics.CONTROLLER  # node name, for its ~/cancel service
    detach: bool = False  # on Ctrl-C, leave the path running

    @property
    def options(self) -> FollowOptions:
        return FollowOptions(self.wait, self.timeout_s, self.detach, self.controller)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="send_trajectory",
        description=__doc__.split("\n")[0],
        formatter_class=DEFAULTS,
        epilog=ROS_ARGS_EPILOG,
    )
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--x-do", type=float, default=0.0, help="X_do, centre/start x (m)")
    common.add_argument("--y-do", type=float, default=0.0, help="Y_do, centre/start y (m)")
    common.add_argument("--duration", type=float, default=None, help="length of the path (s)")
    common.add_argument("--dt", type=float, default=0.05, help="sample spacing (s)")
    common.add_argument(
        "--start-delay",
        type=float,
        default=1.0,
        help="first stamp from now (s); it covers the goal's way to the controller, which "
        "refuses a path starting more than max_path_lag_s in the past",
    )
    common.add_argument("--rad", action="store_true", help="angles in radians, not degrees")
    common.add_argument(
        "--frame", default=None, help="frame of the path (default: the namespace's odom)"
    )
    common.add_argument(
        "--wait", action=argparse.BooleanOptionalAction, default=True, help=WAIT_HELP
    )
    common.add_argument("--detach", action="store_true", help=DETACH_HELP)
    common.add_argument(
        "--timeout",
        type=float,
        default=None,
        help="cancel the path after this long (s; default: duration + start delay + 30)",
    )
    common.add_argument(
        "--controller", default=topics.CONTROLLER, help="controller node name (its ~/cancel)"
    )
    sub = parser.add_subparsers(dest="kind", required=True)
    line = sub.add_parser(
        "line", parents=[common], formatter_class=DEFAULTS, help="X_do + V_x·t, Y_do + V_y·t, θ_d"
    )
    line.add_argument("--v-x", type=float, default=0.03, help="V_x (m/s)")
    line.add_argument("--v-y", type=float, default=0.03, help="V_y (m/s)")
    line.add_argument("--theta-d", type=float, default=90.0, help="θ_d, fixed heading")
    for kind, help_text in (("circle", "radius r"), ("ellipse", "radii r1, r2")):
        p = sub.add_parser(
            kind, parents=[common], formatter_class=DEFAULTS, help=f"φ = ω_o + ω_r·t, {help_text}"
        )
        if kind == "circle":
            p.add_argument("--r", type=float, default=0.20, help="r (m)")
        else:
            p.add_argument("--r1", type=float, default=0.20, help="r1 (m)")
            p.add_argument("--r2", type=float, default=0.30, help="r2 (m)")
        p.add_argument("--omega-o", type=float, default=0.0, help="ω_o, initial phase (angle)")
        p.add_argument("--omega-r", type=float, default=0.3, help="ω_r (rad/s)")
        p.add_argument(
            "--heading",
            type=float,
            default=90.0,
            help="fixed θ_d (angle; paper §6: 90°); see --follow-phase",
        )
        p.add_argument("--follow-phase", action="store_true", help="θ_d = φ instead (paper §5)")
    parser.epilog = "\n\n".join((_defaults_epilog(sub.choices), EXIT_CODES_EPILOG, ROS_ARGS_EPILOG))
    return parser


def _defaults_epilog(kinds: dict[str, argparse.ArgumentParser]) -> str:
    """The defaults of every kind's options, for the top-level --help (``KIND --help`` has all)."""
    lines = ["defaults (KIND --help for every option):"]
    for kind, parser in kinds.items():
        shown = [
            f"{a.option_strings[-1]} {a.default:g}"
            for a in parser._actions
            if a.option_strings and isinstance(a.default, float)
        ]
        lines.append(f"  {kind}: {', '.join(shown)}")
    lines.append(
        "  --duration: line 20 s, circle/ellipse one turn (2π/ω_r); "
        "--timeout: duration + start delay + 30 s"
    )
    return "\n".join(lines)


def parse_args(argv: Sequence[str]) -> TrajectoryRequest:
    parser = _parser()
    a = parser.parse_args(list(argv))
    angle = (lambda v: v) if a.rad else math.radians
    try:
        if a.kind == "line":
            trajectory: Trajectory = LineTrajectory(a.x_do, a.y_do, a.v_x, a.v_y, angle(a.theta_d))
            default_duration = 20.0
        else:
            heading = None if a.follow_phase else angle(a.heading)
            phase0 = angle(a.omega_o)
            if a.kind == "circle":
                trajectory = CircleTrajectory(a.x_do, a.y_do, a.r, phase0, a.omega_r, heading)
            else:
                trajectory = EllipseTrajectory(
                    a.x_do, a.y_do, a.r1, a.r2, phase0, a.omega_r, heading
                )
            # One full turn by default; a standing phase (ω_r = 0) gets the line's 20 s.
            default_duration = 2 * math.pi / abs(a.omega_r) if a.omega_r else 20.0
    except ValueError as exc:
        parser.error(str(exc))
    duration = default_duration if a.duration is None else a.duration
    for name, value in (("--duration", duration), ("--dt", a.dt)):
        if not (math.isfinite(value) and value > 0):
            parser.error(f"{name} must be > 0, got {value}")
    if not (math.isfinite(a.start_delay) and a.start_delay >= 0):
        parser.error(f"--start-delay must be >= 0, got {a.start_delay}")
    if duration / a.dt > 100_000:
        parser.error(f"{duration / a.dt:.0f} samples is too many: raise --dt")
    timeout = duration + a.start_delay + 30.0 if a.timeout is None else a.timeout
    if not (math.isfinite(timeout) and timeout > 0):
        parser.error(f"--timeout must be > 0, got {timeout}")
    return TrajectoryRequest(
        trajectory,
        duration,
        a.dt,
        a.start_delay,
        a.frame,
        a.wait,
        timeout,
        a.controller,
        a.detach,
    )


def sample(
    trajectory: Trajectory, duration_s: float, dt_s: float
) -> tuple[list[float], list[Pose2D]]:
    """Trajectory time (from 0) and pose every dt_s, both ends included."""
    n = max(1, math.ceil(duration_s / dt_s - 1e-9))
    times = [min(k * dt_s, duration_s) for k in range(n + 1)]
    return times, [trajectory.sample(t).pose for t in times]


@dataclass(frozen=True)
class PathGoal:
    """FollowPath's goal as core types: the path's header stamp, each pose's stamp (s, on the
    running clock) and pose, in one frame."""

    stamp_s: float
    frame_id: str
    times_s: list[float]
    poses: list[Pose2D]


def path_goal(request: TrajectoryRequest, now_s: float, namespace: str) -> PathGoal:
    """The path to send at ``now_s`` from a tool in ``namespace``: trajectory time 0 at
    ``now_s + start_delay_s``, the header stamped with that first pose's time."""
    times, poses = sample(request.trajectory, request.duration_s, request.dt_s)
    start_s = now_s + request.start_delay_s
    frame = request.frame_id or default_frame(namespace)
    return PathGoal(start_s, frame, [start_s + t for t in times], poses)


def sent_line(goal: PathGoal, where: str) -> str:
    duration_s = goal.times_s[-1] - goal.times_s[0]
    return (
        f"trajectory of {len(goal.poses)} poses over {duration_s:.1f} s in '{goal.frame_id}' "
        f"sent to {where}"
    )


def progress_line(distance_to_goal_m: float, speed_m_s: float) -> str:
    """FollowPath's feedback as one line: distance to the path's end, the base's speed."""
    return (
        f"trajectory: {number(distance_to_goal_m, '.3f')} m to the end, "
        f"{number(speed_m_s, '.3f')} m/s"
    )


def run(request: TrajectoryRequest, ros_args: Sequence[str] | None) -> int:
    return run_tool(
        "send_trajectory", ros_args, lambda executor, node: _send(request, executor, node)
    )


def _send(request: TrajectoryRequest, executor: Any, node: Any) -> int:
    try:
        from nav2_msgs.action import FollowPath
    except ImportError:
        node.get_logger().error(NO_NAV2_MSGS)
        return EXIT_FAILED

    from omni_base.nodes.plumbing.conversions import build_path
    from omni_base.nodes.plumbing.ros_messages import rclpy_kit

    namespace = node.get_namespace()

    def build(now_s: float) -> tuple[Any, str]:
        goal = path_goal(request, now_s, namespace)
        message = FollowPath.Goal()
        message.path = build_path(
            rclpy_kit(), goal.stamp_s, goal.frame_id, goal.times_s, goal.poses
        )
        return message, sent_line(goal, action_path(namespace, FOLLOW_PATH))

    def describe(feedback: Any) -> str:
        return progress_line(feedback.distance_to_goal, feedback.speed)

    goal = ActionGoal(FollowPath, FOLLOW_PATH, "trajectory", build, describe)
    return send_and_follow(executor, node, goal, request.options)


def main(args: list[str] | None = None) -> None:
    tool_main(parse_args, run, args)


if __name__ == "__main__":
    main()
