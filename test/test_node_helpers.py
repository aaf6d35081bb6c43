"""The nodes' pure helpers: keyed log throttling and the cmd_vel type check."""

from __future__ import annotations

from omni_base.nodes.graph_check import TWIST, TWIST_STAMPED, CmdVelTypeCheck
from omni_base.nodes.log_throttle import KeyedThrottle


def test_throttle_lets_one_line_per_key_per_period_and_counts_the_rest():
    t = KeyedThrottle(period_s=1.0)
    assert t.admit("cmd_vel rejected", "bad frame", 0.0) == "bad frame"
    # 33 warnings in 3.3 s from one sender (issue 7.8) → one line a second.
    logged = [t.admit("cmd_vel rejected", "bad frame", 0.1 * k) for k in range(1, 33)]
    lines = [line for line in logged if line is not None]
    assert len(lines) == 3 and lines[0] == "bad frame (+9 more like it in the last 1.0 s)"
    assert t.admit("goal rejected", "far away", 3.25) == "far away"  # another key: shown
    assert t.admit(None, "never throttled", 3.25) == "never throttled"
    assert t.admit(None, "never throttled", 3.25) == "never throttled"


def test_cmd_vel_check_warns_once_per_mismatched_publisher_with_the_fix():
    check = CmdVelTypeCheck("/cmd_vel", stamped=True)
    assert check.check([("/nav", TWIST_STAMPED)]) == []
    first = check.check([("/teleop_twist_keyboard", TWIST), ("/nav", TWIST_STAMPED)])
    assert len(first) == 1
    assert "/teleop_twist_keyboard publishes geometry_msgs/msg/Twist" in first[0]
    assert "cmd_vel_stamped: false" in first[0] and "stamped:=true" in first[0]
    assert check.check([("/teleop_twist_keyboard", TWIST)]) == []  # once
    plain = CmdVelTypeCheck("/robot1/cmd_vel", stamped=False)
    (warning,) = plain.check([("/robot1/controller_server", TWIST_STAMPED)])
    assert "cmd_vel_stamped: true" in warning and "/robot1/cmd_vel" in warning
