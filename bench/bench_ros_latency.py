"""odom in → wheel_commands out: the controller node against a bare rclpy relay, each alone.

Jazzy only (prints a message and exits 0 where rclpy is missing). The subject under test runs in
its own process: either the controller (with a far goal, so the law runs on every odometry) or a
bare rclpy relay (odom in, a fixed Float64MultiArray out). One probe process, the same for both,
publishes Odometry at ``--rate-hz`` and times each wheel_commands answer. Rounds alternate
relay, controller, relay, … so a drift of the machine's load hits both alike. Printed per
subject: latency median and p99 (probe send → probe receive) and the subject's CPU (user + system
time from /proc) as % of a core and per odometry message, then the controller/relay ratios.

    python3 bench/bench_ros_latency.py [--rounds 3] [--seconds 10] [--rate-hz 50]

Use a ROS_DOMAIN_ID of its own on a shared machine, so no other graph talks to the subject.
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
GOAL_X_M = 50.0  # far, inside max_goal_distance_m: the controller commands on every odometry


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process so far (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def serve_relay() -> None:
    """The baseline: the least an rclpy node can do between odom and wheel_commands."""
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from std_msgs.msg import Float64MultiArray

    rclpy.init()
    executor = SingleThreadedExecutor()
    node = rclpy.create_node("relay")
    executor.add_node(node)
    out = Float64MultiArray(data=[0.0, 0.0, 0.0])
    pub = node.create_publisher(Float64MultiArray, "wheel_commands", 1)
    node.create_subscription(Odometry, "odom", lambda _msg: pub.publish(out), 10)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()


def start_subject(kind: str) -> subprocess.Popen:
    path = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    argv = (
        [sys.executable, "-m", "omni_base.nodes.controller"]
        if kind == "controller"
        else [sys.executable, __file__, "--serve-relay"]
    )
    return subprocess.Popen(
        argv,
        env=dict(os.environ, PYTHONPATH=path),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


class Probe:
    def __init__(self, rate_hz: float) -> None:
        import rclpy
        from geometry_msgs.msg import PoseStamped
        from nav_msgs.msg import Odometry
        from rclpy.executors import SingleThreadedExecutor
        from std_msgs.msg import Float64MultiArray

        self.node = rclpy.create_node("latency_probe")
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.odom_pub = self.node.create_publisher(Odometry, "odom", 10)
        self.goal_pub = self.node.create_publisher(PoseStamped, "goal_pose", 1)
        self.node.create_subscription(Float64MultiArray, "wheel_commands", self._on_answer, 10)
        self.period_s = 1.0 / rate_hz
        self.msg = Odometry()
        self.msg.header.frame_id, self.msg.child_frame_id = "odom", "base_link"
        self.msg.pose.pose.orientation.w = 1.0
        self.sent_s: float | None = None
        self.latencies_us: list[float] = []
        self.answers = 0

    def _on_answer(self, _msg: object) -> None:
        self.answers += 1
        if self.sent_s is not None:
            self.latencies_us.append((time.perf_counter() - self.sent_s) * 1e6)
            self.sent_s = None  # one answer per odometry message is timed

    def spin_until(self, condition, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while not condition() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)
        return condition()

    def send_odometry(self) -> None:
        self.msg.header.stamp = self.node.get_clock().now().to_msg()
        self.sent_s = time.perf_counter()
        self.odom_pub.publish(self.msg)

    def send_goal(self) -> None:
        from geometry_msgs.msg import PoseStamped

        goal = PoseStamped()
        goal.header.frame_id = "odom"
        goal.header.stamp = self.node.get_clock().now().to_msg()
        goal.pose.position.x, goal.pose.orientation.w = GOAL_X_M, 1.0
        self.goal_pub.publish(goal)

    def run(self, seconds: float) -> int:
        """Publish odometry at the rate for ``seconds``; returns the number sent."""
        sent = 0
        next_s = time.perf_counter()
        end = next_s + seconds
        while next_s < end:
            self.send_odometry()
            sent += 1
            next_s += self.period_s
            while (now := time.perf_counter()) < next_s:
                self.executor.spin_once(timeout_sec=max(0.0, next_s - now))
        return sent


def round_of(probe: Probe, kind: str, seconds: float) -> dict[str, float] | None:
    proc = start_subject(kind)
    try:
        if not probe.spin_until(lambda: probe.odom_pub.get_subscription_count() > 0, 20.0):
            print(f"  {kind}: never subscribed to odom", file=sys.stderr)
            return None
        if kind == "controller":
            # The goal needs fresh odometry to be accepted; then the law runs on every message.
            probe.run(0.5)
            probe.spin_until(lambda: probe.goal_pub.get_subscription_count() > 0, 10.0)
            probe.send_goal()
        probe.answers = 0
        probe.run(1.0)  # warm-up: caches, discovery, the first messages
        if probe.answers == 0:
            print(f"  {kind}: no wheel_commands answered", file=sys.stderr)
            return None
        probe.latencies_us.clear()
        cpu0, t0 = cpu_seconds(proc.pid), time.perf_counter()
        sent = probe.run(seconds)
        cpu1, t1 = cpu_seconds(proc.pid), time.perf_counter()
        lat = list(probe.latencies_us)
        return {
            "sent": sent,
            "answered": len(lat),
            "median_us": statistics.median(lat),
            "p99_us": percentile(lat, 0.99),
            "cpu_pct": 100.0 * (cpu1 - cpu0) / (t1 - t0),
            "cpu_us_per_msg": 1e6 * (cpu1 - cpu0) / sent,
        }
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--rounds", type=int, default=3, help="rounds per subject")
    parser.add_argument("--seconds", type=float, default=10.0, help="measured time per round")
    parser.add_argument("--rate-hz", type=float, default=50.0, help="odometry rate")
    parser.add_argument("--serve-relay", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    try:
        import rclpy
    except ImportError:
        print("bench_ros_latency: rclpy not available (needs a sourced ROS 2 Jazzy); skipped.")
        return 0
    if args.serve_relay:
        serve_relay()
        return 0

    rclpy.init()
    probe = Probe(args.rate_hz)
    results: dict[str, list[dict[str, float]]] = {"relay": [], "controller": []}
    try:
        for k in range(args.rounds):
            for kind in ("relay", "controller"):
                r = round_of(probe, kind, args.seconds)
                if r is not None:
                    results[kind].append(r)
                    print(
                        f"round {k + 1} {kind:10s}: median {r['median_us']:7.1f} µs, p99 "
                        f"{r['p99_us']:7.1f} µs, CPU {r['cpu_pct']:5.2f} % "
                        f"({r['cpu_us_per_msg']:6.1f} µs/msg), {r['answered']}/{r['sent']} timed",
                        flush=True,
                    )
    finally:
        probe.executor.shutdown(timeout_sec=1.0)
        probe.node.destroy_node()
        rclpy.try_shutdown()

    if not (results["relay"] and results["controller"]):
        print("not enough rounds to compare")
        return 1
    summary = {
        kind: {key: statistics.median(r[key] for r in rs) for key in rs[0]}
        for kind, rs in results.items()
    }
    print(f"\nmedians over the rounds, odometry at {args.rate_hz:g} Hz, each subject alone:")
    for kind, s in summary.items():
        print(
            f"  {kind:10s}: latency median {s['median_us']:7.1f} µs, p99 {s['p99_us']:7.1f} µs; "
            f"CPU {s['cpu_pct']:5.2f} % of a core, {s['cpu_us_per_msg']:6.1f} µs per message"
        )
    c, r = summary["controller"], summary["relay"]
    print(
        f"  controller / relay: CPU {c['cpu_pct'] / r['cpu_pct']:.2f}x (target <= 1.3x), "
        f"latency median {c['median_us'] / r['median_us']:.2f}x (target <= 1.1x)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
