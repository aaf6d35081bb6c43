"""Endpoints that can never match ours: a cmd_vel publisher of the other Twist type.

On Jazzy, teleop_twist_keyboard, teleop_twist_joy and Nav2 publish geometry_msgs/Twist by
default, while the controller (like ros2_controllers) takes TwistStamped. DDS never connects the
two and nothing is logged, so the base silently does not move (issue 12). The controller polls the
graph on a slow timer and warns once per such publisher, naming the fix.
"""

from __future__ import annotations

from collections.abc import Iterable

TWIST = "geometry_msgs/msg/Twist"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"


class CmdVelTypeCheck:
    """Warns once per publisher whose type differs from the one the controller subscribes."""

    def __init__(self, topic: str, stamped: bool) -> None:
        self.topic = topic
        self.expected = TWIST_STAMPED if stamped else TWIST
        self._warned: set[tuple[str, str]] = set()

    def check(self, publishers: Iterable[tuple[str, str]]) -> list[str]:
        """Warnings for new mismatched publishers, given (node name, type) of each publisher."""
        warnings = []
        for node, msg_type in publishers:
            if msg_type == self.expected or (node, msg_type) in self._warned:
                continue
            self._warned.add((node, msg_type))
            warnings.append(self._advice(node, msg_type))
        return warnings

    def _advice(self, node: str, msg_type: str) -> str:
        head = (
            f"{node} publishes {msg_type} on {self.topic}, but the controller subscribes "
            f"{self.expected}: the two never connect and the base does not move. "
        )
        if self.expected == TWIST_STAMPED and msg_type == TWIST:
            return head + (
                "Fix: set the controller's cmd_vel_stamped: false (launch: "
                "cmd_vel_stamped:=false), "
                "or make the publisher stamped (teleop_twist_keyboard / teleop_twist_joy: "
                "-p stamped:=true)."
            )
        if self.expected == TWIST and msg_type == TWIST_STAMPED:
            return head + (
                "Fix: set the controller's cmd_vel_stamped: true (launch: cmd_vel_stamped:=true), "
                "or make the publisher send plain Twist."
            )
        return head + "Publish geometry_msgs/msg/TwistStamped or Twist on it."
