"""board_check node: the bring-up check (drivers/wiring_check.py) with the driver's parameters.

    ros2 run omni_base board_check --port /dev/ttyACM0 --rim f,b,f
    ros2 run omni_base board_check --ros-args -p serial.port:=/dev/ttyACM0
    ros2 run omni_base board_check --ros-args -r __node:=driver --params-file my.yaml \
        -p board_check.interactive:=true

Declares the driver's parameters (so a params file's ``driver:`` section applies under the remap
above) plus ``board_check.*``; the options ``--port``, ``--speed``, ``--hold``, ``--interactive``,
``--rim`` and ``--turn-test`` of the no-ROS tool set the same parameters. Runs the check once,
logs the report and exits: 0 all good, 1 problems found, 2 no handshake or bad parameters, 130
on Ctrl-C (the wheels stopped first). The same check without ROS:
``python -m omni_base.drivers.board_check``.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Mapping
from typing import Any

import rclpy.logging

from omni_base.drivers.board_check import (
    check_serial_config,
    node_options,
    parse_rim_answers,
    run_and_report,
)
from omni_base.drivers.serial_backend import SerialBackend
from omni_base.drivers.wiring_check import CheckConfig
from omni_base.nodes.plumbing import shutdown
from omni_base.nodes.plumbing.driver_parameters import DRIVER_NODE_PARAMS
from omni_base.nodes.plumbing.one_shot import run_tool
from omni_base.nodes.plumbing.parameter_spec import (
    ParamSpec,
    encoder_from_values,
    geometry_from_values,
)
from omni_base.nodes.plumbing.parameters import declare
from omni_base.nodes.plumbing.runtime import CONFIG_ERRORS
from omni_base.nodes.plumbing.usage import non_ros_args, parameters_text

BOARD_CHECK_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "board_check.speed_rad_s", 1.0, "Jog speed (wheel rad/s).", 0.1, 10.0, read_only=True
    ),
    ParamSpec("board_check.hold_s", 1.0, "Jog length (s).", 0.3, 10.0, read_only=True),
    ParamSpec(
        "board_check.interactive",
        False,
        "Ask on the terminal which way each rim turned.",
        read_only=True,
    ),
    ParamSpec(
        "board_check.rim",
        "",
        "Rim directions seen, one per wheel: f, b or ? (e.g. 'f,b,f'); empty: not given.",
        read_only=True,
    ),
    ParamSpec(
        "board_check.turn_test",
        False,
        "With interactive: turn each wheel one revolution by its counts and ask.",
        read_only=True,
    ),
)
NODE_PARAMS = DRIVER_NODE_PARAMS + BOARD_CHECK_PARAMS

EXIT_OK, EXIT_PROBLEMS, EXIT_NO_BOARD = 0, 1, 2


def run_from_values(values: Mapping[str, Any], emit: Callable[[str], Any]) -> int:
    """The check with these parameter values; its exit code."""
    try:
        encoder = encoder_from_values(values)
        signs = geometry_from_values(values).wheel_signs
        rim_text = str(values["board_check.rim"]).strip()
        rim = parse_rim_answers(rim_text) if rim_text else None
        config = CheckConfig.for_jog(
            float(values["board_check.speed_rad_s"]), float(values["board_check.hold_s"])
        )
        serial = check_serial_config(
            str(values["serial.port"]), int(values["serial.baudrate"]), encoder.counter_bits
        )
    except ValueError as exc:
        emit(f"board_check: {exc}")
        return EXIT_NO_BOARD
    interactive = bool(values["board_check.interactive"])
    report = run_and_report(
        SerialBackend(serial),
        encoder,
        config,
        signs,
        interactive,
        rim,
        interactive and bool(values["board_check.turn_test"]),
        emit,
    )
    if not report.connected:
        return EXIT_NO_BOARD
    return EXIT_OK if report.ok else EXIT_PROBLEMS


def main(args: list[str] | None = None) -> None:
    argv = sys.argv if args is None else args
    # The options are read (and --help answered) before rclpy starts; each given one wins over
    # its parameter, so the check's advice ("--interactive, or --rim f,b,…") works here too.
    options = node_options(non_ros_args(argv), epilog=_parameters_epilog())

    def body(_executor: Any, node: Any) -> int:
        try:
            values = {**declare(node, NODE_PARAMS), **options}
        except CONFIG_ERRORS as exc:  # a parameter out of its range in the params file
            rclpy.logging.get_logger("board_check").fatal(str(exc))
            return EXIT_NO_BOARD
        # The check is serial I/O, sleeps and prompts, no rclpy call but logging: Ctrl-C may end
        # it with KeyboardInterrupt, which stops the wheels on its way out (run_tool: exit 130).
        with shutdown.interruptible():
            return run_from_values(values, node.get_logger().info)

    # The tools' session: rclpy without its signal handlers, Ctrl-C recorded (shutdown.py).
    sys.exit(run_tool("board_check", argv, body))


def _parameters_epilog() -> str:
    return "Parameters (after --ros-args, -p NAME:=VALUE):\n" + parameters_text(NODE_PARAMS)


if __name__ == "__main__":
    main()
