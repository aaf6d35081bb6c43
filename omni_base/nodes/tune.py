"""tune node: identify the wheels, place the board's loop gains, verify, save (drivers/tune.py).

    ros2 run omni_base tune --save my.yaml --ros-args -r __node:=driver --params-file my.yaml
    ros2 run omni_base tune --check --kp 5 --ros-args -p serial.port:=/dev/ttyACM0

Declares the driver's parameters (so a params file's ``driver:`` section applies under the remap
above: port, baud rate, encoder chain, geometry), takes the tool's own options (``--save FILE``,
``--check``, ``--kp``, ``--lifted``, ``--amplitudes``, ``--bandwidth``, ``--damping``) before
``--ros-args``, judges the driver's ``max_wheel_speed_rad_s`` (and the --save file's) against
what the wheels reach, runs once and exits: 0 done (or --check: safe), 1 refused (or unsafe),
2 no v1.1 board or bad parameters, 130 on Ctrl-C (the wheels stopped first). Without ROS:
``python -m omni_base.drivers.tune --port …``.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Callable, Mapping
from typing import Any

from omni_base.drivers import tune
from omni_base.drivers.serial_backend import SerialBackend
from omni_base.nodes.plumbing.driver_parameters import DRIVER_NODE_PARAMS, serial_config_from_values
from omni_base.nodes.plumbing.one_shot import tool_main
from omni_base.nodes.plumbing.parameter_spec import encoder_from_values, geometry_from_values


def build_parser() -> argparse.ArgumentParser:
    """The tool's options: drivers/tune.py's, minus what the driver's parameters give."""
    ap = argparse.ArgumentParser(
        prog="ros2 run omni_base tune",
        description="Identify each wheel, place the board's velocity-loop gains, verify, save "
        "(port, encoder and geometry from the driver's parameters: --ros-args -r __node:=driver "
        "--params-file FILE).",
    )
    tune.add_tool_options(ap)
    return ap


def run_from_values(
    values: Mapping[str, Any], options: argparse.Namespace, emit: Callable[[str], Any]
) -> int:
    """The procedure with these driver parameter values and tool options; its exit code."""
    try:
        encoder = encoder_from_values(values)
        geometry = geometry_from_values(values)
        # tune sets the gains itself: the driver's own are not sent at the handshake.
        serial = dataclasses.replace(serial_config_from_values(values), velocity_gains=None)
        config = tune.config_from_args(options)
        # What runs now (this parameter) and what the --save file's two sections will run with.
        limits = tune.speed_limits_in_effect(options.save, float(values["max_wheel_speed_rad_s"]))
    except ValueError as exc:
        emit(f"tune: {exc}")
        return tune.EXIT_NO_BOARD
    return tune.run_and_report(
        SerialBackend(serial),
        geometry,
        encoder,
        config,
        emit,
        save=options.save,
        check_kp=config.cascade_kp if options.check else None,
        speed_limits=limits,
    )


def _run(options: argparse.Namespace, argv: list[str]) -> int:
    # rclpy only here: run_from_values (the procedure with parameter values) needs none.
    import rclpy.logging

    from omni_base.nodes.plumbing import shutdown
    from omni_base.nodes.plumbing.one_shot import run_tool
    from omni_base.nodes.plumbing.parameters import declare
    from omni_base.nodes.plumbing.runtime import CONFIG_ERRORS

    def body(_executor: Any, node: Any) -> int:
        try:
            values = declare(node, DRIVER_NODE_PARAMS)
        except CONFIG_ERRORS as exc:  # a parameter out of its range in the params file
            rclpy.logging.get_logger("tune").fatal(str(exc))
            return tune.EXIT_NO_BOARD
        # The procedure is serial I/O and sleeps, no rclpy call: Ctrl-C may end it with
        # KeyboardInterrupt, which stops the wheels on its way out (run_tool: exit 130).
        with shutdown.interruptible():
            return run_from_values(values, options, node.get_logger().info)

    return run_tool("tune", argv, body)


def main(args: list[str] | None = None) -> None:
    tool_main(build_parser().parse_args, _run, args)


if __name__ == "__main__":
    main()
