"""Endpoints that can never connect to ours: another message type, or incompatible QoS.

On Jazzy, teleop_twist_keyboard, teleop_twist_joy and Nav2 publish geometry_msgs/Twist by
default, while the controller (like ros2_controllers) takes TwistStamped. DDS never connects the
two and nothing is logged, so the base silently does not move. A QoS mismatch (a
volatile publisher of the latched estop_state, a best-effort goal) is as silent.

The controller polls the graph on a slow timer and warns once per such remote endpoint, naming
the fix. This replaces rclpy's per-endpoint QoS event handlers, which the controller turns off:
each costs ~35 µs of executor time on every wake-up (bench/bench_ros_latency.py), and a slow
poll tells the user the same.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import NamedTuple

TWIST = "geometry_msgs/msg/Twist"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"


class Endpoint(NamedTuple):
    """One of ours: resolved topic, message type, and whether we publish or subscribe."""

    topic: str
    msg_type: str
    publishes: bool


class Remote(NamedTuple):
    """Another node's endpoint on the same topic (a publisher when we subscribe, and back)."""

    node: str
    msg_type: str
    qos_problem: str | None = None  # why the QoS can never match, None when it can


class GraphCheck:
    """Warns once per (topic, remote node, type, problem) that can never connect."""

    def __init__(self) -> None:
        self._warned: set[tuple[str, str, str, str | None]] = set()

    @property
    def warned(self) -> frozenset[tuple[str, str, str, str | None]]:
        return frozenset(self._warned)

    def check(self, ours: Endpoint, remotes: Iterable[Remote]) -> list[str]:
        warnings = []
        for remote in remotes:
            problem = remote.qos_problem if remote.msg_type == ours.msg_type else None
            if remote.msg_type == ours.msg_type and problem is None:
                continue
            key = (ours.topic, remote.node, remote.msg_type, problem)
            if key in self._warned:
                continue
            self._warned.add(key)
            warnings.append(
                _type_advice(ours, remote) if problem is None else _qos_advice(ours, remote)
            )
        return warnings


def _type_advice(ours: Endpoint, remote: Remote) -> str:
    role = "subscribes" if ours.publishes else "publishes"
    head = (
        f"{remote.node} {role} {remote.msg_type} on {ours.topic}, but this node "
        f"{'publishes' if ours.publishes else 'subscribes'} {ours.msg_type}: the two never "
        "connect"
    )
    if not ours.publishes and ours.msg_type == TWIST_STAMPED and remote.msg_type == TWIST:
        return head + (
            " and the base does not move. Fix: set the controller's cmd_vel_stamped: false "
            "(launch: cmd_vel_stamped:=false), or make the publisher stamped "
            "(teleop_twist_keyboard / teleop_twist_joy: -p stamped:=true)."
        )
    if not ours.publishes and ours.msg_type == TWIST and remote.msg_type == TWIST_STAMPED:
        return head + (
            " and the base does not move. Fix: set the controller's cmd_vel_stamped: true "
            "(launch: cmd_vel_stamped:=true), or make the publisher send plain Twist."
        )
    return head + "."


def _qos_advice(ours: Endpoint, remote: Remote) -> str:
    role = "subscription" if ours.publishes else "publisher"
    return (
        f"{remote.node}'s {role} on {ours.topic} has QoS incompatible with this node's "
        f"({remote.qos_problem}): no messages pass between them."
    )
