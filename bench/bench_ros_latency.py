"""odom in → wheel_commands out: the controller node against a bare rclpy relay, same run.

Jazzy only (prints a message and exits 0 where rclpy is missing). One process, one executor:
a probe node publishes an Odometry message, waits until both the controller's wheel_commands
and the relay's answer arrived, and repeats; so both see the same middleware and scheduling, and
the difference is the controller's own cost (conversion, supervision, control law, message build).

    python3 bench/bench_ros_latency.py [--samples 500]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--samples", type=int, default=500)
    args = parser.parse_args()
    try:
        import rclpy
        from geometry_msgs.msg import PoseStamped
        from nav_msgs.msg import Odometry
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from std_msgs.msg import Float64MultiArray
    except ImportError:
        print("bench_ros_latency: rclpy not available (needs a sourced ROS 2 Jazzy); skipped.")
        return 0

    from omni_base.nodes.controller import ControllerNode

    rclpy.init()
    controller = ControllerNode()
    relay = Node("relay")
    probe = Node("probe")
    relay_pub = relay.create_publisher(Float64MultiArray, "relay/wheel_commands", 1)
    relay.create_subscription(
        Odometry, "odom", lambda _msg: relay_pub.publish(Float64MultiArray(data=[0.0] * 3)), 10
    )
    arrived: dict[str, float] = {}
    probe.create_subscription(
        Float64MultiArray,
        "wheel_commands",
        lambda _m: arrived.setdefault("controller", time.perf_counter()),
        1,
    )
    probe.create_subscription(
        Float64MultiArray,
        "relay/wheel_commands",
        lambda _m: arrived.setdefault("relay", time.perf_counter()),
        1,
    )
    odom_pub = probe.create_publisher(Odometry, "odom", 10)
    goal_pub = probe.create_publisher(PoseStamped, "goal_pose", 1)
    executor = SingleThreadedExecutor()
    for node in (controller, relay, probe):
        executor.add_node(node)

    def spin_for(seconds: float) -> None:
        end = time.perf_counter() + seconds
        while time.perf_counter() < end:
            executor.spin_once(timeout_sec=0.01)

    spin_for(1.0)  # discovery
    goal = PoseStamped()
    goal.header.frame_id = "odom"
    goal.pose.position.x = 100.0  # far away: the controller commands on every odometry
    goal_pub.publish(goal)
    spin_for(0.5)

    latencies: dict[str, list[float]] = {"controller": [], "relay": []}
    msg = Odometry()
    msg.header.frame_id, msg.child_frame_id = "odom", "base_link"
    try:
        for k in range(args.samples + 20):
            msg.header.stamp = probe.get_clock().now().to_msg()
            arrived.clear()
            sent = time.perf_counter()
            odom_pub.publish(msg)
            deadline = sent + 1.0
            while len(arrived) < 2 and time.perf_counter() < deadline:
                executor.spin_once(timeout_sec=0.01)
            if k >= 20 and len(arrived) == 2:  # the first 20 warm up caches and discovery
                for name, t in arrived.items():
                    latencies[name].append((t - sent) * 1e6)
    finally:
        for node in (controller, relay, probe):
            node.destroy_node()
        rclpy.try_shutdown()

    print(f"odom → wheel_commands latency, {len(latencies['relay'])} samples, one executor")
    for name, values in latencies.items():
        if not values:
            print(f"  {name:10s}: no samples (did the controller get the goal?)")
            continue
        print(
            f"  {name:10s}: median {statistics.median(values):8.1f} µs   "
            f"p99 {percentile(values, 0.99):8.1f} µs"
        )
    if latencies["controller"] and latencies["relay"]:
        extra = statistics.median(latencies["controller"]) - statistics.median(latencies["relay"])
        print(f"  controller cost over the relay (median): {extra:.1f} µs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
