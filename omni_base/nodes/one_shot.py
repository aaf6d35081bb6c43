"""What the one-shot command-line tools (send_goal, send_trajectory) share.

Exit codes with one meaning each, waiting for a controller to subscribe, and ``main``. rclpy is
imported inside the functions, so the tools' argument parsing stays testable without ROS.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import Any, NoReturn

EXIT_OK = 0
EXIT_NOT_DONE = 1  # send_goal: not reached before --timeout; either tool: interrupted
EXIT_USAGE = 2  # bad arguments (argparse), before anything is published
EXIT_NO_CONTROLLER = 3  # nobody subscribes to the topic


def wait_for_controller(node: Any, publisher: Any, timeout_s: float = 5.0) -> bool:
    """Spin until ``publisher`` has a subscriber; log why not and return False on timeout."""
    import rclpy

    deadline = time.monotonic() + timeout_s
    while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    if publisher.get_subscription_count() == 0:
        node.get_logger().error(
            f"nobody subscribes to {publisher.topic_name}: is the controller running?"
        )
        return False
    return True


def tool_main(
    parse_args: Callable[[list[str]], Any],
    run: Callable[[Any, list[str]], int],
    args: list[str] | None = None,
) -> NoReturn:
    """Parse the non-ROS arguments, run the tool with the full argv (for --ros-args), exit."""
    from rclpy.utilities import remove_ros_args

    argv = sys.argv if args is None else args
    request = parse_args(remove_ros_args(argv)[1:])
    sys.exit(run(request, argv))
