"""What the one-shot command-line tools (send_goal, send_trajectory, record_run, calibrate, tune,
board_check) share.

Exit codes, the default frame of a namespace, waiting for a controller to subscribe and for the
clock to run, ``--help`` with defaults, one node in its own session (``run_tool``) and ``main``.
send_goal and send_trajectory follow their action goal with action_client. rclpy is imported
inside the functions, so the tools' logic stays testable without ROS.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any, NoReturn

from omni_base.nodes.plumbing import shutdown
from omni_base.nodes.plumbing.shutdown import spin_once

EXIT_OK = 0
EXIT_NOT_DONE = 1  # not done (no clock, no answer)
EXIT_USAGE = 2  # bad arguments (argparse), before anything is published
EXIT_NO_CONTROLLER = 3  # nobody subscribes to the topic
# Ctrl-C, after the tool's clean-up: 128 + SIGINT, as a shell reports it (SIGTERM: 143).
EXIT_INTERRUPTED = 130


class DefaultsHelpFormatter(argparse.RawDescriptionHelpFormatter):
    """--help shows each option's default, unless it is unset or already said."""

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


def default_frame(namespace: str, frame: str = "odom") -> str:
    """The odom frame of a base in ``namespace``, as bringup.launch.py prefixes it (robot1/odom)."""
    ns = namespace.strip("/")
    return f"{ns}/{frame}" if ns else frame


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


def interrupted_exit_code() -> int:
    """The exit code of a tool that was interrupted: 130 (Ctrl-C) or 143 (SIGTERM); EXIT_NOT_DONE
    when no signal came (the ROS context was shut down from elsewhere)."""
    return shutdown.exit_code(EXIT_NOT_DONE)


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
