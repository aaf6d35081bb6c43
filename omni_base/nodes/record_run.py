"""record_run --duration S --output DIR: record a live run and write its report.

Subscribes (names relative, so a namespace applies) to ``odom``, the ground truth (default
``sim_driver/ground_truth``, nav_msgs/Odometry; ``--ground-truth-type pose`` for a tracker's
geometry_msgs/PoseStamped), ``controller/reference``, ``wheel_commands`` and ``joint_states``.
After ``--duration`` seconds (or Ctrl-C) it writes to DIR, through ``omni_base.tools.recording``:
run.csv (the format of ``omni-base-sim run --csv``), summary.txt (the simulator's metrics, also
printed), run.png (path vs reference, errors, wheel speeds; needs matplotlib, else it says so
and how to draw it later) and, when ground truth and joint_states arrived,
calibration_samples.csv for ``omni-base-sim calibrate --samples``.

Exit codes: 0 report written, 1 nothing to report (no reference or no pose), 2 bad arguments.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from omni_base.nodes.plumbing import shutdown, topics
from omni_base.nodes.plumbing.one_shot import (
    DEFAULTS,
    EXIT_NOT_DONE,
    EXIT_OK,
    ROS_ARGS_EPILOG,
    run_tool,
    tool_main,
)
from omni_base.nodes.plumbing.shutdown import spin_once

GROUND_TRUTH_TYPES = ("odometry", "pose")
DEFAULT_GROUND_TRUTH = f"{topics.SIM_DRIVER}/ground_truth"
# Deep queues: a recorder must not lose samples to a slow callback (depth does not affect matching).
RECORDER_DEPTH = 200


@dataclass(frozen=True)
class RecordRequest:
    duration_s: float
    output: Path
    ground_truth_topic: str  # "" = none
    ground_truth_type: str
    controller: str
    n_wheels: int
    label: str


def parse_args(argv: Sequence[str]) -> RecordRequest:
    parser = argparse.ArgumentParser(
        prog="record_run",
        description=__doc__.split("\n")[0],
        formatter_class=DEFAULTS,
        epilog=ROS_ARGS_EPILOG,
    )
    parser.add_argument("--duration", type=float, default=40.0, help="seconds to record")
    parser.add_argument("--output", required=True, help="directory for the report files")
    parser.add_argument(
        "--ground-truth",
        default=DEFAULT_GROUND_TRUTH,
        help=f"ground-truth topic ({DEFAULT_GROUND_TRUTH}); '' for none",
    )
    parser.add_argument(
        "--ground-truth-type",
        choices=GROUND_TRUTH_TYPES,
        default="odometry",
        help="nav_msgs/Odometry (the sim driver's) or geometry_msgs/PoseStamped (a tracker)",
    )
    parser.add_argument("--controller", default=topics.CONTROLLER, help="controller node name")
    parser.add_argument("--wheels", type=int, default=3, help="number of wheels (3)")
    parser.add_argument("--label", default="run", help="file name of the CSV and figure (run)")
    args = parser.parse_args(list(argv))
    if not (math.isfinite(args.duration) and args.duration > 0.0):
        parser.error(f"--duration must be > 0, got {args.duration}")
    if args.wheels < 3:
        parser.error(f"--wheels must be at least 3, got {args.wheels}")
    if not args.label or "/" in args.label:
        parser.error(f"--label must be a plain file name, got {args.label!r}")
    return RecordRequest(
        args.duration,
        Path(args.output),
        args.ground_truth,
        args.ground_truth_type,
        args.controller,
        args.wheels,
        args.label,
    )


def run(request: RecordRequest, ros_args: Sequence[str] | None) -> int:
    return run_tool("record_run", ros_args, lambda ex, node: _record(request, ex, node))


def _record(request: RecordRequest, executor: Any, node: Any) -> int:
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry
    from rclpy.executors import ExternalShutdownException
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from omni_base.nodes.plumbing import conversions as cv
    from omni_base.nodes.plumbing.qos import profile
    from omni_base.tools.recording import RecordingError, RunRecorder, write_report

    log = node.get_logger()
    recorder = RunRecorder(request.n_wheels)

    def now_s() -> float:
        return node.get_clock().now().nanoseconds * 1e-9

    def guarded(handler):
        """A malformed message is counted and dropped, never the end of the recording."""

        def callback(msg) -> None:
            try:
                handler(msg)
            except ValueError as exc:
                recorder.rejected += 1
                log.warning(f"message dropped: {exc}", throttle_duration_sec=1.0)

        return callback

    def on_odometry(target):
        def handler(msg: Odometry) -> None:
            sample = cv.odometry_from_msg(msg, frame_id=None)
            target(sample.t_s, sample.pose)

        return guarded(handler)

    def on_pose(target):
        def handler(msg: PoseStamped) -> None:
            target(*cv.stamped_pose_from_msg(msg))

        return guarded(handler)

    def qos(spec):
        return profile(replace(spec, depth=RECORDER_DEPTH))

    node.create_subscription(
        Odometry, topics.ODOM, on_odometry(recorder.on_odometry), qos(topics.ODOMETRY_QOS)
    )
    node.create_subscription(
        PoseStamped,
        f"{request.controller}/reference",
        on_pose(recorder.on_reference),
        qos(topics.STATE_QOS),
    )
    node.create_subscription(
        Float64MultiArray,
        topics.WHEEL_COMMANDS,
        guarded(lambda msg: recorder.on_wheel_commands(now_s(), list(msg.data))),
        qos(topics.COMMAND_QOS),
    )
    node.create_subscription(
        JointState,
        topics.JOINT_STATES,
        guarded(
            lambda msg: recorder.on_joint_state(
                cv.stamp_to_seconds(msg.header.stamp), list(msg.position)
            )
        ),
        qos(topics.STATE_QOS),
    )
    if request.ground_truth_topic:
        if request.ground_truth_type == "odometry":
            msg_type, callback = Odometry, on_odometry(recorder.on_ground_truth)
        else:
            msg_type, callback = PoseStamped, on_pose(recorder.on_ground_truth)
        node.create_subscription(
            msg_type, request.ground_truth_topic, callback, qos(topics.STATE_QOS)
        )
    log.info(f"recording for {request.duration_s:.1f} s (Ctrl-C ends early)")
    deadline = time.monotonic() + request.duration_s
    try:
        while time.monotonic() < deadline:
            spin_once(executor, 0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        log.info("interrupted: writing what was recorded")
    # Interrupted by Ctrl-C (or SIGTERM): the files are still written, then 130 (143).
    try:
        files = write_report(recorder, request.output, request.label)
    except RecordingError as exc:
        log.error(f"nothing to report: {exc}; messages: {recorder.counts()}")
        return shutdown.exit_code(EXIT_NOT_DONE)
    print(files.summary.read_text(encoding="utf-8"), end="")
    for path in (files.csv, files.summary, files.figure, files.calibration_samples):
        if path is not None:
            print(f"wrote {path}")
    for what in files.not_written:
        print(f"not written: {what}")
    return shutdown.exit_code(EXIT_OK)


def main(args: list[str] | None = None) -> None:
    tool_main(parse_args, run, args)


if __name__ == "__main__":
    main()
