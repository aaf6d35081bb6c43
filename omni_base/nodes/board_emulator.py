"""board_emulator node: the emulated motor board (omni_base.drivers.emulator) under ROS.

Creates the pty and the symlink ``link_path`` (point the driver's ``serial.port`` at it), runs the
board in real time in its own thread, and exposes the fault switches: parameters
``drop_probability``, ``garble_probability``, ``stalled_wheel`` (live) and services ``~/reboot``
(std_srvs/Trigger) and ``~/unplug`` (std_srvs/SetBool: true = cable out, false = back in).
Without ROS: ``python -m omni_base.drivers.emulator``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from rclpy.node import Node
from std_srvs.srv import SetBool, Trigger

from omni_base.drivers.emulator_board import BoardEmulator
from omni_base.drivers.emulator_config import ByteFaults, EmulatorConfig
from omni_base.nodes.plumbing.parameter_spec import (
    SHARED_PARAMS,
    ParamSpec,
    encoder_from_values,
    geometry_from_values,
)
from omni_base.nodes.plumbing.parameters import LiveParameters
from omni_base.nodes.plumbing.runtime import fail_safe, spin_node
from omni_base.nodes.plumbing.usage import node_usage
from omni_base.sim.simulation import PlantConfig

BOARD_EMULATOR_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "link_path",
        "/tmp/omni_base_board",
        "Symlink to the pty (the driver's serial.port).",
        read_only=True,
    ),
    ParamSpec("motor_time_constant_s", 0.05, "Motor lag τ (s).", 0.0, 5.0, read_only=True),
    ParamSpec(
        "max_wheel_speed_rad_s", 30.0, "Board speed limit (rad/s).", 0.01, 1000.0, read_only=True
    ),
    ParamSpec("wheel_speed_noise_std", 0.02, "Ripple std (rad/s).", 0.0, 10.0, read_only=True),
    ParamSpec("slip_std", 0.01, "Slip scale.", 0.0, 1.0, read_only=True),
    ParamSpec("seed", 0, "Noise and fault seed.", 0, 2**31 - 1, read_only=True),
    ParamSpec("drop_probability", 0.0, "Probability a sent byte is lost.", 0.0, 1.0),
    ParamSpec("garble_probability", 0.0, "Probability a sent byte is garbled.", 0.0, 1.0),
    ParamSpec("stalled_wheel", -1, "Index of a blocked wheel; -1: none.", -1, 2),
    ParamSpec(
        "reversed_motor_mask",
        0,
        "Wiring fault, bit i = wheel i+1: its motor turns backwards, its encoder following.",
        0,
        7,
        read_only=True,
    ),
    ParamSpec(
        "swapped_encoder_mask",
        0,
        "Wiring fault, bit i = wheel i+1: its encoder counts against its motor (A/B swapped).",
        0,
        7,
        read_only=True,
    ),
)
NODE_PARAMS = SHARED_PARAMS + BOARD_EMULATOR_PARAMS


def emulator_config_from_values(values: Mapping[str, Any]) -> EmulatorConfig:
    plant = PlantConfig(
        motor_time_constant_s=float(values["motor_time_constant_s"]),
        max_wheel_speed_rad_s=float(values["max_wheel_speed_rad_s"]),
        encoder=encoder_from_values(values),
        wheel_speed_noise_std=float(values["wheel_speed_noise_std"]),
        slip_std=float(values["slip_std"]),
        seed=int(values["seed"]),
    )
    return EmulatorConfig(
        geometry_from_values(values),
        plant,
        float(values["max_wheel_speed_rad_s"]),
        seed=int(values["seed"]),
        reversed_motors=_wheels(int(values["reversed_motor_mask"])),
        swapped_encoders=_wheels(int(values["swapped_encoder_mask"])),
    )


def _wheels(mask: int) -> tuple[int, ...]:
    return tuple(i for i in range(3) if mask & (1 << i))


def _validate(values: Mapping[str, Any]) -> None:
    config = emulator_config_from_values(values)
    if config.counter_bits not in (16, 32):
        raise ValueError("the board has 16- or 32-bit counters: set encoder_counter_bits")


class BoardEmulatorNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("board_emulator", **kwargs)
        self._params = LiveParameters(self, NODE_PARAMS, _validate, self._apply)
        values = self._params.values
        self._emulator = BoardEmulator(
            emulator_config_from_values(values), link_path=str(values["link_path"])
        )
        self._apply(values, frozenset())
        self._emulator.start()
        self.create_service(Trigger, "~/reboot", self._on_reboot)
        self.create_service(SetBool, "~/unplug", self._on_unplug)
        self.get_logger().info(
            f"board emulator on {self._emulator.pty_path} (link {values['link_path']})"
        )

    def _apply(self, values: Mapping[str, Any], changed: frozenset[str]) -> None:
        self._emulator.faults = ByteFaults(
            drop_tx=float(values["drop_probability"]),
            garble_tx=float(values["garble_probability"]),
        )
        stalled = int(values["stalled_wheel"])
        for i in range(3):
            self._emulator.stall_wheel(i, i == stalled)

    @fail_safe
    def _on_reboot(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self._emulator.reboot()
        response.success = True
        response.message = f"rebooted, boot id 0x{self._emulator.boot_id:08x}"
        return response

    @fail_safe
    def _on_unplug(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        if request.data:
            self._emulator.vanish()
            response.message = "cable out"
        else:
            self._emulator.come_back()
            response.message = f"back on {self._emulator.pty_path}"
        response.success = True
        return response

    def _fail_safe(self) -> None:
        """Nothing to stop: the emulated board keeps its own watchdog."""

    def destroy_node(self) -> None:
        self._emulator.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    spin_node(
        BoardEmulatorNode, args, usage=lambda: node_usage("board_emulator", __doc__, NODE_PARAMS)
    )


if __name__ == "__main__":
    main()
