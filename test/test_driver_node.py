"""driver node + board emulator on a Jazzy machine (each test skips where rclpy is missing)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rclpy_support import spin_for, spin_until

from omni_base.drivers.emulator_board import BoardEmulator


def test_driver_node_drives_the_emulated_board(rclpy: Any, tmp_path: Path) -> None:
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64MultiArray
    from std_srvs.srv import SetBool

    from omni_base.nodes.driver import DriverNode

    link = str(tmp_path / "board")
    emulator = BoardEmulator(link_path=link)
    emulator.start()
    node = DriverNode(parameter_overrides=[Parameter("serial.port", value=link)])
    probe = rclpy.create_node("driver_probe")
    odom: list[Odometry] = []
    probe.create_subscription(Odometry, "odom", odom.append, 10)
    commands = probe.create_publisher(Float64MultiArray, "wheel_commands", 1)
    estop = probe.create_client(SetBool, "driver/estop")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    executor.add_node(probe)

    def command() -> None:
        commands.publish(Float64MultiArray(data=[3.0, 3.0, 3.0]))

    def commanded_and_odometry() -> bool:
        command()
        return emulator.targets_rad_s == (3.0, 3.0, 3.0) and len(odom) > 0

    try:
        # The board applies the command and odometry flows (both, not whichever comes first).
        assert spin_until(executor, commanded_and_odometry, 10.0), (
            f"targets {emulator.targets_rad_s}, {len(odom)} odometry messages"
        )
        assert estop.wait_for_service(timeout_sec=5.0)
        future = estop.call_async(SetBool.Request(data=True))
        assert spin_until(executor, future.done, 5.0), "driver/estop did not answer"
        assert future.result().success
        spin_for(executor, 0.2, command)  # commands keep coming: the e-stop must win
        assert spin_until(executor, lambda: emulator.targets_rad_s == (0.0, 0.0, 0.0), 2.0)
    finally:
        executor.shutdown()
        node.destroy_node()
        probe.destroy_node()
        emulator.close()


def test_fail_safe_writes_zero_to_the_da_card_at_once(rclpy: Any, tmp_path: Path) -> None:
    from rclpy.parameter import Parameter

    from omni_base.nodes.driver import DriverNode

    port = tmp_path / "port"
    port.write_bytes(bytes(0x10000))
    node = DriverNode(
        parameter_overrides=[
            Parameter("backend", value="daq"),
            Parameter("daq.port_device", value=str(port)),
            Parameter("encoder_counter_bits", value=16),
        ]
    )
    try:
        node._driver.set_wheel_command((2.0, 2.0, 2.0), 0.0)
        node._driver.update(0.01)
        with port.open("rb") as f:
            f.seek(0xD000)
            assert f.read(6) != bytes.fromhex("0008 0008 0008")
        node._fail_safe()  # what fail_safe calls after a callback raised
        with port.open("rb") as f:
            f.seek(0xD000)
            assert f.read(6) == bytes.fromhex("0008 0008 0008")
        result = node.set_parameters([Parameter("command_timeout_s", value=0.0)])[0]
        assert not result.successful and "'command_timeout_s' must be > 0" in result.reason
    finally:
        node.destroy_node()


def test_diagnostics_name_the_namespaced_node(rclpy: Any, tmp_path: Path) -> None:
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from omni_base.nodes.driver import DriverNode

    link = str(tmp_path / "board")
    emulator = BoardEmulator(link_path=link)
    node = DriverNode(
        namespace="robot2",
        parameter_overrides=[Parameter("serial.port", value=link)],
    )
    probe = rclpy.create_node("diag_probe")
    got: list[DiagnosticArray] = []
    probe.create_subscription(DiagnosticArray, "/diagnostics", got.append, 10)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    executor.add_node(probe)
    try:
        assert spin_until(executor, lambda: len(got) > 0, 5.0), "no /diagnostics"
        assert got[0].status[0].name == "/robot2/driver: serial motor link"
    finally:
        executor.shutdown()
        node.destroy_node()
        probe.destroy_node()
        emulator.close()
