"""Goals that behave like goals, on a real ROS 2 graph (Jazzy; each test skips
without rclpy).

- Ctrl-C (SIGINT) or SIGTERM on ``send_goal`` (an action client of navigate_to_pose) cancels the
  tool's own goal, says so and exits 130; ``--detach`` leaves it running; a goal that another
  sender replaced ends aborted (UNKNOWN), exit 1, and the newer goal is not touched.
- ``goal_status`` gives a late subscriber the latest status only, and an early one every status
  of a burst.
- ``reached`` with kp [1, 1, 1] comes only once the base has settled.

controller + sim_driver spin in a background thread (test_controller_node.Bringup); the tools
run as processes. Every wait is bounded and waits for the condition it asserts.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from rclpy_support import spin_until
from test_controller_node import ROOT, Bringup, Probe

from omni_base.kinematics import Pose2D


def _tool(module: str, log: Path, *args: str) -> subprocess.Popen:
    path = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    return subprocess.Popen(
        [sys.executable, "-m", module, *args],
        stdout=log.open("w"),
        stderr=subprocess.STDOUT,
        stdin=subprocess.DEVNULL,
        env=dict(os.environ, PYTHONPATH=path, PYTHONFAULTHANDLER="1", PYTHONUNBUFFERED="1"),
    )


def _wait(condition, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)
    return True


def _moving_to_goal(base: Bringup) -> bool:
    from omni_base.supervision import Mode

    return base.controller._supervisor.mode is Mode.GOAL and base.sim._plant.pose.x > 0.05


def _interrupt_send_goal(base: Bringup, tmp_path: Path, signum: int, *extra: str) -> str:
    log = tmp_path / "send_goal.log"
    proc = _tool("omni_base.nodes.send_goal", log, "40", "0", "0", *extra)
    try:
        assert _wait(lambda: _moving_to_goal(base), 30.0), log.read_text()
        proc.send_signal(signum)
        proc.wait(timeout=20.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    out = log.read_text()
    assert proc.returncode == 128 + signum, out  # interrupted: 130 (Ctrl-C), 143 (SIGTERM)
    assert "Traceback" not in out, out
    return out


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_interrupting_send_goal_wait_cancels_its_goal_and_the_base_stops(
    rclpy: Any, tmp_path: Path, signum: int
) -> None:
    from omni_base.supervision import Mode

    base = Bringup(rclpy)
    try:
        out = _interrupt_send_goal(base, tmp_path, signum)
        assert "interrupted: goal cancelled, the base stops" in out, out
        assert base.controller._supervisor.mode is Mode.IDLE
        x_then = base.sim._plant.pose.x
        time.sleep(1.0)  # the motor lag (5τ ≈ 0.25 s) has passed: it stays where it stopped
        assert abs(base.sim._plant.pose.x - x_then) < 0.05, (x_then, base.sim._plant.pose.x)
    finally:
        base.close()


def test_send_goal_wait_detach_leaves_its_goal_running(rclpy: Any, tmp_path: Path) -> None:
    from omni_base.supervision import Mode

    base = Bringup(rclpy)
    try:
        out = _interrupt_send_goal(base, tmp_path, signal.SIGINT, "--detach")
        assert "interrupted: the goal is left running (--detach)" in out, out
        x_then = base.sim._plant.pose.x
        assert _wait(lambda: base.sim._plant.pose.x > x_then + 0.1, 10.0), "the base stopped"
        assert base.controller._supervisor.mode is Mode.GOAL
    finally:
        base.close()


def test_a_sender_whose_goal_was_replaced_exits_1_and_leaves_the_new_goal_alone(
    rclpy: Any, tmp_path: Path
) -> None:
    from omni_base.supervision import Mode

    base = Bringup(rclpy)
    try:
        log = tmp_path / "send_goal.log"
        proc = _tool("omni_base.nodes.send_goal", log, "40", "0", "0")
        try:
            assert _wait(lambda: _moving_to_goal(base), 30.0), log.read_text()
            # Another sender's goal replaces it (--no-wait: exits once it is accepted).
            other = subprocess.run(
                [sys.executable, "-m", "omni_base.nodes.send_goal", "0", "3", "0", "--no-wait"],
                capture_output=True,
                text=True,
                timeout=60,
                env=dict(
                    os.environ,
                    PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
                ),
            )
            assert other.returncode == 0, other.stdout + other.stderr
            proc.wait(timeout=20.0)  # its goal aborted: it ends by itself
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        out = log.read_text()
        assert proc.returncode == 1, out
        assert "goal aborted: UNKNOWN (100): replaced by a new" in out, out
        assert "cancelled" not in out, out
        assert base.controller._supervisor.mode is Mode.GOAL  # the other sender's goal goes on
        goal = base.controller._supervisor.controller._goal
        assert goal is not None and goal.y == pytest.approx(3.0)
    finally:
        base.close()


def test_a_late_subscriber_gets_the_latest_status_only_an_early_one_every_status(
    rclpy: Any,
) -> None:
    """16.6: transient-local depth 10 replayed old goals' statuses to a late `topic echo`."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import DurabilityPolicy, QoSProfile

    probe = Probe(rclpy)
    late: list[Any] = []
    try:
        assert spin_until(probe.executor, probe.connected, 10.0)
        probe.publish_odometry()
        headers = []
        for k in range(4):  # each replaces the one before: aborted + accepted in one burst
            goal = probe.cv.build_pose_stamped(
                probe.kit, probe.now_s(), "odom", Pose2D(0.1 * (k + 1), 0, 0)
            )
            headers.append(goal.header)
            probe.goal_pub.publish(goal)
            assert spin_until(
                probe.executor,
                lambda n=k + 1: probe.status_of("goal").count("accepted") == n,
                5.0,
            )
        # Without more odometry the last goal is dropped after odom_timeout_s: its final status.
        expected_states = ["accepted", "aborted"] * 4
        assert spin_until(
            probe.executor, lambda: probe.status_of("goal") == expected_states, 5.0
        ), probe.status_of("goal")
        echo = rclpy.create_node("late_echo")
        echo.create_subscription(
            DiagnosticArray,
            "controller/goal_status",
            lambda m: late.append(probe.cv.target_status_from_msg(m)),
            QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL),
        )
        probe.executor.add_node(echo)
        assert spin_until(probe.executor, lambda: len(late) >= 1, 5.0)
        deadline = time.monotonic() + 1.0  # anything more of the history would come at once
        while time.monotonic() < deadline:
            probe.executor.spin_once(timeout_sec=0.05)
        assert len(late) == 1, late
        last = probe.cv.target_tag_from_header("goal", headers[-1])
        assert late[0].tag == last and late[0].state == "aborted"
    finally:
        probe.close()


def test_with_kp_1_reached_comes_only_once_the_base_has_settled(rclpy: Any) -> None:
    """16.5: with kp [1,1,1] reached came while moving through the goal (overshoot 120 mm)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from omni_base.nodes.plumbing import conversions as cv
    from omni_base.nodes.plumbing.ros_messages import rclpy_kit

    base = Bringup(rclpy)
    node = rclpy.create_node("settle_probe")
    statuses: list[Any] = []
    try:
        base.controller.set_parameters([Parameter("kp", value=[1.0, 1.0, 1.0])])
        node.create_subscription(
            DiagnosticArray,
            "controller/goal_status",
            lambda m: statuses.append(cv.target_status_from_msg(m)),
            10,
        )
        pub = node.create_publisher(PoseStamped, "goal_pose", 1)

        executor = SingleThreadedExecutor()
        executor.add_node(node)
        assert spin_until(executor, lambda: pub.get_subscription_count() > 0, 10.0)
        now_s = node.get_clock().now().nanoseconds * 1e-9
        pub.publish(cv.build_pose_stamped(rclpy_kit(), now_s, "odom", Pose2D(0.3, 0.0, 0.0)))
        assert spin_until(
            executor, lambda: any(s and s.state == "reached" for s in statuses), 60.0
        ), statuses
        plant = base.sim._plant
        x_at_reached = plant.pose.x
        assert abs(x_at_reached - 0.3) <= 0.01 + 1e-3, x_at_reached
        # Settled: over the next second it stays inside the tolerance (no pass-through).
        deadline = time.monotonic() + 1.0
        worst = 0.0
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.02)
            worst = max(worst, abs(plant.pose.x - 0.3))
        assert worst <= 0.01, worst
        executor.shutdown()
    finally:
        node.destroy_node()
        base.close()
