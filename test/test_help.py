"""Every entry point answers ``--help`` with its usage and exits 0, starting nothing.

The tools' help needs no ROS (their arguments are parsed before rclpy is imported); the nodes'
help is printed before rclpy is initialised, but their modules import rclpy, so those cases skip
per test where it is absent.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

from omni_base.nodes.plumbing.parameter_spec import CONTROLLER_NODE_PARAMS
from omni_base.nodes.plumbing.usage import node_usage, non_ros_args, wants_help

ROOT = Path(__file__).resolve().parent.parent


def _help(module: str, *args: str) -> subprocess.CompletedProcess:
    env = dict(
        os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    )
    return subprocess.run(
        [sys.executable, "-m", module, *args],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
        stdin=subprocess.DEVNULL,
    )


def test_help_is_found_outside_the_ros_arguments_only() -> None:
    assert wants_help(["prog", "--help"])
    assert wants_help(["prog", "-h", "--ros-args", "-p", "a:=1"])
    assert wants_help(["prog", "--ros-args", "-p", "a:=1", "--", "--help"])
    assert not wants_help(["prog", "--ros-args", "-p", "a:=1"])
    assert not wants_help(["prog"])
    assert non_ros_args(["prog", "1", "--ros-args", "-r", "__ns:=/r", "--", "2"]) == ["1", "2"]


def test_a_nodes_usage_lists_the_ros_arguments_parameters_and_topics() -> None:
    text = node_usage("controller", "controller node: goal in, wheels out.", CONTROLLER_NODE_PARAMS)
    assert text.startswith("usage: ros2 run omni_base controller")
    assert "--ros-args" in text and "__ns:=/robot1" in text and "--params-file" in text
    for spec in CONTROLLER_NODE_PARAMS:
        assert f"  {spec.name} (" in text
    assert "settle_time_s (double, default 0.2, [0, 10], live)" in text
    assert "subscribes goal_pose (geometry_msgs/msg/PoseStamped)" in text
    assert "publishes  ~/goal_status" in text


@pytest.mark.parametrize(
    "module,expected",
    [
        ("omni_base.nodes.send_goal", ["--timeout TIMEOUT", "(default: 60.0)", "--detach"]),
        (
            "omni_base.nodes.send_trajectory",
            ["circle: ", "--r 0.2", "--v-y 0.03", "--duration: line 20 s", "--ros-args"],
        ),
        ("omni_base.nodes.record_run", ["--duration", "(default: 40.0)"]),
        ("omni_base.nodes.calibrate", ["usage: calibrate", "--ros-args"]),
        ("omni_base.drivers.board_check", ["--port", "--rim"]),
    ],
)
def test_the_tools_help_shows_their_defaults_without_ros(module: str, expected: list[str]) -> None:
    run = _help(module, "--help")
    assert run.returncode == 0, run.stdout + run.stderr
    for text in expected:
        assert text in run.stdout, run.stdout


NODES = ["controller", "sim_driver", "driver", "board_emulator", "board_check"]


@pytest.mark.parametrize("executable", NODES)
def test_every_node_answers_help_and_starts_nothing(executable: str, tmp_path: Path) -> None:
    if importlib.util.find_spec("rclpy") is None:
        pytest.skip("the node modules import rclpy: needs ROS 2 Jazzy")
    link = tmp_path / "board"
    run = _help(f"omni_base.nodes.{executable}", "--help", "--ros-args", "-p", f"link_path:={link}")
    assert run.returncode == 0, run.stdout + run.stderr
    assert f"ros2 run omni_base {executable}" in run.stdout
    assert "ready" not in run.stdout + run.stderr  # no node came up
    assert not link.exists()  # the emulator made no pty link
    if executable == "board_check":
        assert "--rim" in run.stdout and "board_check.rim" in run.stdout
    else:
        assert "Parameters (" in run.stdout
