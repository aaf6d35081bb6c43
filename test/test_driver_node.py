"""driver node + board emulator on a Jazzy machine (skipped where rclpy is missing)."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")

from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from std_srvs.srv import SetBool  # noqa: E402

from omni_base.drivers.emulator import BoardEmulator  # noqa: E402
from omni_base.nodes.driver import DriverNode  # noqa: E402


def test_driver_node_drives_the_emulated_board(tmp_path: Path) -> None:
    link = str(tmp_path / "board")
    rclpy.init()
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
    try:
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline and emulator.targets_rad_s != (3.0, 3.0, 3.0):
            commands.publish(Float64MultiArray(data=[3.0, 3.0, 3.0]))
            executor.spin_once(timeout_sec=0.02)
        assert emulator.targets_rad_s == (3.0, 3.0, 3.0)
        assert odom, "no odometry published"
        future = estop.call_async(SetBool.Request(data=True))
        executor.spin_until_future_complete(future, timeout_sec=2.0)
        assert future.result().success
        for _ in range(20):
            commands.publish(Float64MultiArray(data=[3.0, 3.0, 3.0]))
            executor.spin_once(timeout_sec=0.02)
        assert emulator.targets_rad_s == (0.0, 0.0, 0.0)
    finally:
        executor.shutdown()
        node.destroy_node()
        probe.destroy_node()
        emulator.close()
        rclpy.try_shutdown()


def test_fail_safe_writes_zero_to_the_da_card_at_once(tmp_path: Path) -> None:
    port = tmp_path / "port"
    port.write_bytes(bytes(0x10000))
    rclpy.init()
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
        rclpy.try_shutdown()


def test_diagnostics_name_the_namespaced_node(tmp_path: Path) -> None:
    from diagnostic_msgs.msg import DiagnosticArray

    link = str(tmp_path / "board")
    rclpy.init()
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
        deadline = time.monotonic() + 3.0
        while not got and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert got and got[0].status[0].name == "/robot2/driver: serial motor link"
    finally:
        executor.shutdown()
        node.destroy_node()
        probe.destroy_node()
        emulator.close()
        rclpy.try_shutdown()
