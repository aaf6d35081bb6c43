"""The nodes' pure helpers: keyed log throttling and the graph check (type and QoS mismatches)."""

from __future__ import annotations

from omni_base.nodes.plumbing.graph_check import TWIST, TWIST_STAMPED, Endpoint, GraphCheck, Remote
from omni_base.nodes.plumbing.log_throttle import KeyedThrottle


def test_throttle_lets_one_line_per_key_per_period_and_counts_the_rest():
    t = KeyedThrottle(period_s=1.0)
    assert t.admit("cmd_vel rejected", "bad frame", 0.0) == "bad frame"
    # 33 warnings in 3.3 s from one sender → one line a second.
    logged = [t.admit("cmd_vel rejected", "bad frame", 0.1 * k) for k in range(1, 33)]
    lines = [line for line in logged if line is not None]
    assert (
        len(lines) == 3 and lines[0] == "bad frame (+9 more 'cmd_vel rejected' in the last 1.0 s)"
    )
    assert t.admit("goal rejected", "far away", 3.25) == "far away"  # another key: shown
    assert t.admit(None, "never throttled", 3.25) == "never throttled"
    assert t.admit(None, "never throttled", 3.25) == "never throttled"


def test_a_twist_publisher_on_stamped_cmd_vel_is_reported_once_with_the_fix():
    check = GraphCheck()
    cmd_vel = Endpoint("/cmd_vel", TWIST_STAMPED, publishes=False)
    assert check.check(cmd_vel, [Remote("/nav", TWIST_STAMPED)]) == []
    first = check.check(cmd_vel, [Remote("/teleop_twist_keyboard", TWIST), Remote("/nav", TWIST)])
    assert len(first) == 2
    assert "/teleop_twist_keyboard publishes geometry_msgs/msg/Twist on /cmd_vel" in first[0]
    assert "cmd_vel_stamped: false" in first[0] and "stamped:=true" in first[0]
    assert check.check(cmd_vel, [Remote("/teleop_twist_keyboard", TWIST)]) == []  # once
    plain = Endpoint("/robot1/cmd_vel", TWIST, publishes=False)
    (warning,) = check.check(plain, [Remote("/robot1/controller_server", TWIST_STAMPED)])
    assert "cmd_vel_stamped: true" in warning and "/robot1/cmd_vel" in warning


def test_incompatible_qos_is_reported_once_for_subscriptions_and_publishers():
    check = GraphCheck()
    estop = Endpoint("/estop_state", "std_msgs/msg/Bool", publishes=False)
    why = "DURABILITY_QOS_POLICY"
    (warning,) = check.check(estop, [Remote("/cli", "std_msgs/msg/Bool", why)])
    assert "/cli's publisher on /estop_state has QoS incompatible" in warning and why in warning
    assert check.check(estop, [Remote("/cli", "std_msgs/msg/Bool", why)]) == []
    wheels = Endpoint("/wheel_commands", "std_msgs/msg/Float64MultiArray", publishes=True)
    (warning,) = check.check(wheels, [Remote("/logger", "std_msgs/msg/Float64MultiArray", "x")])
    assert "/logger's subscription on /wheel_commands" in warning
    assert len(check.warned) == 2
