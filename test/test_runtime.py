"""fail_safe and spin_node on a real rclpy node (Jazzy only; each test skips without rclpy)."""

from typing import Any


def test_a_failing_callback_stops_and_does_not_raise(rclpy: Any) -> None:
    from rclpy.node import Node
    from std_srvs.srv import Trigger

    from omni_base.nodes.plumbing.runtime import fail_safe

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

    node = Exploding()
    try:
        assert node.on_message(object()) is None
        response = node.on_service(Trigger.Request(), Trigger.Response())
        assert response.success is False and "bang" in response.message
        assert node.stops == 2
    finally:
        node.destroy_node()
