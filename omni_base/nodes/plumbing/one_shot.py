"""What the one-shot command-line tools (send_goal, send_trajectory, record_run, calibrate, tune,
board_check) share.

Exit codes with one meaning each, the default frame of a namespace, waiting for a controller to
subscribe, reading the controller's ``~/goal_status`` answer to the message just sent, cancelling
it when the tool is interrupted (``~/cancel_target``), ``--help`` with defaults, and ``main``.
rclpy is imported inside the functions, so the tools' logic stays testable without ROS.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any, NoReturn

from omni_base.nodes.plumbing import shutdown, topics
from omni_base.nodes.plumbing.shutdown import ShutdownRequested, spin_once
from omni_base.supervision import (
    ABORTED,
    ACCEPTED,
    CANCELLED,
    REACHED,
    REJECTED,
    TargetStatus,
    TargetTag,
)

EXIT_OK = 0
EXIT_NOT_DONE = 1  # not reached before --timeout (or no answer at all)
EXIT_USAGE = 2  # bad arguments (argparse), before anything is published
EXIT_NO_CONTROLLER = 3  # nobody subscribes to the topic
EXIT_REJECTED = 4  # the controller refused the goal/path (the reason is printed)
EXIT_ABORTED = 5  # accepted, then cancelled, replaced, or aborted (e-stop, odometry lost)
# Ctrl-C, after the tool's clean-up: 128 + SIGINT, as a shell reports it (SIGTERM: 143).
EXIT_INTERRUPTED = 130

ACK_TIMEOUT_S = 2.0  # how long to wait for "accepted" / "rejected" after publishing


class DefaultsHelpFormatter(argparse.RawDescriptionHelpFormatter):
    """--help shows each option's default (issue 16.3), unless it is unset or already said."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if (
            not action.option_strings
            or action.default in (None, False, argparse.SUPPRESS)
            or "default" in text
        ):
            return text
        return f"{text} (default: %(default)s)"


DEFAULTS = DefaultsHelpFormatter
ROS_ARGS_EPILOG = (
    "ROS arguments go after --ros-args, e.g. --ros-args -r __ns:=/robot1 (a namespaced base) "
    "or -p use_sim_time:=true."
)
DETACH_HELP = "with --wait: on Ctrl-C/SIGTERM leave the target running (default: cancel it)"
CANCEL_TIMEOUT_S = 2.0  # how long an interrupted tool waits for its cancel to be confirmed


def default_frame(namespace: str, frame: str = "odom") -> str:
    """The odom frame of a base in ``namespace``, as bringup.launch.py prefixes it (robot1/odom)."""
    ns = namespace.strip("/")
    return f"{ns}/{frame}" if ns else frame


class StatusWaiter:
    """Follows ~/goal_status for one sent message (matched by kind, stamp and frame)."""

    def __init__(self, tag: TargetTag | None, wait_until_done: bool) -> None:
        self.tag = tag
        self.wait_until_done = wait_until_done
        self.accepted = False
        self.last: TargetStatus | None = None

    def on_status(self, status: TargetStatus | None) -> None:
        if status is None or self.tag is None or status.tag != self.tag:
            return  # another sender's, or an earlier goal's latched status
        self.last = status
        if status.state == ACCEPTED:
            self.accepted = True

    @property
    def exit_code(self) -> int | None:
        """The tool's exit code once the outcome is known, None while it is still pending."""
        state = None if self.last is None else self.last.state
        if state == REJECTED:
            return EXIT_REJECTED
        if state in (ABORTED, CANCELLED):
            return EXIT_ABORTED
        if state == REACHED:
            return EXIT_OK
        if state == ACCEPTED and not self.wait_until_done:
            return EXIT_OK
        return None


def subscribe_status(node: Any, controller: str, waiter: StatusWaiter) -> None:
    """Subscribe to <namespace>/<controller>/goal_status, the controller's ~/goal_status."""
    from diagnostic_msgs.msg import DiagnosticArray

    from omni_base.nodes.plumbing.conversions import target_status_from_msg
    from omni_base.nodes.plumbing.qos import profile

    node.create_subscription(
        DiagnosticArray,
        f"{controller}/{topics.GOAL_STATUS.removeprefix('~/')}",
        lambda msg: waiter.on_status(target_status_from_msg(msg)),
        profile(topics.STATUS_READER_QOS),
    )


def cancel_publisher(node: Any, controller: str) -> Any:
    """The publisher of <namespace>/<controller>/cancel_target (a sender cancels its own)."""
    from std_msgs.msg import Header

    from omni_base.nodes.plumbing.qos import profile

    return node.create_publisher(
        Header,
        f"{controller}/{topics.CANCEL_TARGET.removeprefix('~/')}",
        profile(topics.TARGET_QOS),
    )


def await_outcome(
    executor: Any,
    node: Any,
    waiter: StatusWaiter,
    timeout_s: float,
    cancel: tuple[Any, Any] | None = None,
) -> int:
    """Spin until the waiter knows the outcome; log it and return the exit code.

    ``cancel`` (the cancel_target publisher and the header that was sent): on Ctrl-C or SIGTERM
    while the target is still pending, the tool cancels it, as an interrupted action client
    does, and says what became of it (issue 16.4). None (``--detach``): it is left running.
    """
    log = node.get_logger()
    start = time.monotonic()
    ack_deadline = start + ACK_TIMEOUT_S
    deadline = start + timeout_s if waiter.wait_until_done else ack_deadline
    try:
        while waiter.exit_code is None:
            now = time.monotonic()
            if now >= deadline or (waiter.last is None and now >= ack_deadline):
                break  # the outcome's time is up, or the controller never answered at all
            spin_once(executor, 0.05)
    except ShutdownRequested:
        return _interrupted(executor, node, waiter, cancel)
    code, last, kind = waiter.exit_code, waiter.last, waiter.tag.kind
    if code == EXIT_OK:
        log.info(f"{kind} {last.state}")
        return code
    if code is not None:
        log.error(f"{kind} {last.describe()}")
        return code
    if waiter.last is None:
        log.error(f"no answer from the controller on goal_status within {ACK_TIMEOUT_S:.1f} s")
    else:
        log.error(f"{kind} not reached within {timeout_s:.1f} s")
    return EXIT_NOT_DONE


def interrupted_exit_code() -> int:
    """The exit code of a tool that was interrupted: 130 (Ctrl-C) or 143 (SIGTERM); EXIT_NOT_DONE
    when no signal came (the ROS context was shut down from elsewhere)."""
    return shutdown.exit_code(EXIT_NOT_DONE)


def _interrupted(
    executor: Any, node: Any, waiter: StatusWaiter, cancel: tuple[Any, Any] | None
) -> int:
    """Ctrl-C during the wait: cancel the target if it is still ours, say what became of it."""
    log = node.get_logger()
    kind = waiter.tag.kind
    if waiter.exit_code is not None and waiter.exit_code != EXIT_OK:
        log.warning(f"interrupted; the {kind} was already {waiter.last.describe()}")
        return interrupted_exit_code()
    if waiter.last is not None and waiter.last.state == REACHED:
        log.warning(f"interrupted; the {kind} was already reached")
        return interrupted_exit_code()
    if cancel is None:
        log.warning(f"interrupted: the {kind} is left running")
        return interrupted_exit_code()
    publisher, header = cancel
    # Signals go on being absorbed; these spins are bounded and do not check for them.
    deadline = time.monotonic() + CANCEL_TIMEOUT_S
    while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    publisher.publish(header)
    while waiter.exit_code in (None, EXIT_OK) and time.monotonic() < deadline:
        if waiter.last is not None and waiter.last.state == REACHED:
            break
        executor.spin_once(timeout_sec=0.05)
    last = waiter.last
    if last is not None and last.state == CANCELLED:
        log.warning(f"interrupted: {kind} cancelled, the base stops")
    elif last is not None and last.state != ACCEPTED:
        log.warning(f"interrupted; the {kind} was {last.describe()} (not cancelled)")
    else:
        log.error(
            f"interrupted: no answer to the cancel within {CANCEL_TIMEOUT_S:.1f} s; "
            "stop the base with the controller's ~/cancel service"
        )
    return interrupted_exit_code()


def wait_for_clock(executor: Any, node: Any, timeout_s: float = 5.0) -> float | None:
    """The node's time (s) once its clock runs: at once, or with use_sim_time when the first
    /clock has arrived; None (and one error line) if none arrives within ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while (now_ns := node.get_clock().now().nanoseconds) == 0 and time.monotonic() < deadline:
        spin_once(executor, 0.05)
    if now_ns == 0:
        node.get_logger().error(f"use_sim_time is set but no /clock arrived within {timeout_s} s")
        return None
    return now_ns * 1e-9


def wait_for_controller(executor: Any, node: Any, publisher: Any, timeout_s: float = 5.0) -> bool:
    """Spin until ``publisher`` has a subscriber; log why not and return False on timeout."""
    deadline = time.monotonic() + timeout_s
    while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
        spin_once(executor, 0.1)
    if publisher.get_subscription_count() == 0:
        node.get_logger().error(
            f"nobody subscribes to {publisher.topic_name}: is the controller running?"
        )
        return False
    return True


def run_tool(node_name: str, ros_args: Sequence[str] | None, body: Callable[..., int]) -> int:
    """init, one node and its executor, ``body(executor, node)``, clean shutdown; the exit code.

    The session (runtime.ros_session) is the nodes' own: Ctrl-C or SIGTERM is recorded, the
    tool's wait loops (``shutdown.spin_once``) raise ShutdownRequested between two spins, and it
    or a shutdown race ends, after the body's clean-up, with ``interrupted_exit_code()`` (130 on
    Ctrl-C) and no traceback.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException

    from omni_base.nodes.plumbing.runtime import ros_session

    with ros_session(ros_args) as executor:
        try:
            node = rclpy.create_node(node_name)
            executor.add_node(node)
            return body(executor, node)
        except (KeyboardInterrupt, ExternalShutdownException):
            return interrupted_exit_code()
        except Exception:
            if rclpy.ok():
                raise
            return interrupted_exit_code()


def tool_main(
    parse_args: Callable[[list[str]], Any],
    run: Callable[[Any, list[str]], int],
    args: list[str] | None = None,
) -> NoReturn:
    """Parse the non-ROS arguments, run the tool with the full argv (for --ros-args), exit."""
    from omni_base.nodes.plumbing.usage import non_ros_args

    argv = sys.argv if args is None else args
    request = parse_args(non_ros_args(argv))  # --help answers here, before rclpy starts
    sys.exit(run(request, argv))
