"""fail_safe and spin_node on a real rclpy node (Jazzy only; skipped without rclpy)."""

import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.node import Node  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from omni_base.nodes.runtime import fail_safe  # noqa: E402


class Exploding(Node):
    def __init__(self) -> None:
        super().__init__("exploding")
        self.stops = 0

    @fail_safe
    def on_message(self, msg: object) -> None:
        raise RuntimeError("boom")

    @fail_safe
    def on_service(self, request: Trigger.Request, response: Trigger.Response):
        raise RuntimeError("bang")

    def _fail_safe(self) -> None:
        self.stops += 1


def test_a_failing_callback_stops_and_does_not_raise():
    rclpy.init()
    try:
        node = Exploding()
        assert node.on_message(object()) is None
        response = node.on_service(Trigger.Request(), Trigger.Response())
        assert response.success is False and "bang" in response.message
        assert node.stops == 2
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
