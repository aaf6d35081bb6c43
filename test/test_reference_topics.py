"""The controller's reference topics: q_d(t) from the supervisor, the sampled target, messages."""

from __future__ import annotations

import math
import time

import jazzy_types
import pytest

from omni_base.control import ControllerConfig, PoseController
from omni_base.kinematics import BaseGeometry, Pose2D, Velocity2D
from omni_base.nodes.plumbing import conversions as cv
from omni_base.nodes.plumbing import topics
from omni_base.supervision import ControllerSupervisor
from omni_base.trajectory import LineTrajectory, SampledPath, sample_poses

NS = 1_000_000_000


def supervisor() -> ControllerSupervisor:
    return ControllerSupervisor(PoseController(BaseGeometry(), ControllerConfig()))


def test_each_control_step_carries_its_reference():
    sup = supervisor()
    line = LineTrajectory(0.0, 0.0, 0.1, 0.0, 0.5)
    sup.on_odometry(round(2.9 * NS), Pose2D(0.0, 0.0, 0.0), now_s=3.0)  # targets need odometry
    sup.on_trajectory(line, now_s=3.0)
    d = sup.on_odometry(3 * NS, Pose2D(0.0, 0.0, 0.0), now_s=3.1)
    assert d.reference == pytest.approx(line.sample(3.0).pose, abs=1e-12)  # at the stamp
    sup.on_odometry(round(3.9 * NS), Pose2D(0.0, 0.0, 0.0), now_s=3.9)
    sup.on_goal(Pose2D(1.0, 2.0, 0.3), now_s=3.9)
    d = sup.on_odometry(4 * NS, Pose2D(0.0, 0.0, 0.0), now_s=4.0)
    assert d.reference == (1.0, 2.0, 0.3)
    sup.on_cmd_vel(Velocity2D(0.1, 0.0, 0.0), now_s=5.0)
    assert sup.on_odometry(5 * NS, Pose2D(0.0, 0.0, 0.0), now_s=5.0).reference is None


def test_the_topic_table_declares_both_publishers():
    specs = {(t.node, t.role, t.name): t for t in topics.TOPICS}
    path = specs[(topics.CONTROLLER, "pub", "~/reference_path")]
    assert path.msg_type == "nav_msgs/msg/Path"
    assert path.qos.transient_local and path.qos.depth == 1 and path.qos.reliable
    ref = specs[(topics.CONTROLLER, "pub", "~/reference")]
    assert ref.msg_type == "geometry_msgs/msg/PoseStamped"
    assert ref.qos.reliable and not ref.qos.transient_local


def test_reference_messages_are_real_jazzy_types():
    kit = jazzy_types.kit()  # rclpy's classes on Jazzy, rosbags' without ROS
    over_dds = jazzy_types.over_dds

    t0 = 1_700_000_000.0
    path = SampledPath(
        [t0, t0 + 2.0, t0 + 3.0], [Pose2D(0, 0, 0), Pose2D(2, 0, 1), Pose2D(2, 1, 3.0)]
    )
    times, poses = sample_poses(path, path.times_s[0])
    msg = over_dds(cv.build_path(kit, t0 - 0.5, "odom", times, poses))
    assert msg.header.frame_id == "odom" and len(msg.poses) == len(times) == 31
    back = cv.sampled_path_from_path(msg, t0, 0.2, "odom")  # the controller reads it back
    assert back.times_s[0] == pytest.approx(t0, abs=1e-6)
    assert back.times_s[-1] == pytest.approx(t0 + 3.0, abs=1e-6)
    for p, q in zip(back.poses, poses):
        assert (p.x, p.y) == pytest.approx((q.x, q.y), abs=1e-12)
        assert math.remainder(p.theta - q.theta, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)

    reference = over_dds(cv.build_pose_stamped(kit, t0 + 0.25, "odom", Pose2D(0.1, 0.2, -3.0)))
    stamp, pose = cv.stamped_pose_from_msg(reference, "odom")
    assert stamp == pytest.approx(t0 + 0.25, abs=1e-6)
    assert pose == pytest.approx((0.1, 0.2, -3.0), abs=1e-12)
    assert cv.stamped_pose_from_msg(reference)[1] == pose  # no frame check
    with pytest.raises(ValueError, match="'odom' is not 'map'"):
        cv.stamped_pose_from_msg(reference, "map")


def test_controller_node_publishes_the_target_and_the_reference():
    """On Jazzy: a goal gives a latched one-pose reference_path; each odometry a reference."""
    rclpy = pytest.importorskip("rclpy")
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry, Path
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile

    from omni_base.nodes.controller import ControllerNode
    from omni_base.nodes.plumbing.ros_messages import rclpy_kit

    rclpy.init()
    node = ControllerNode()
    probe = rclpy.create_node("reference_probe")
    paths: list[Path] = []
    references: list[PoseStamped] = []
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    probe.create_subscription(Path, "controller/reference_path", paths.append, latched)
    probe.create_subscription(PoseStamped, "controller/reference", references.append, 10)
    goal_pub = probe.create_publisher(PoseStamped, "goal_pose", 1)
    odom_pub = probe.create_publisher(Odometry, "odom", 10)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    executor.add_node(probe)
    kit = rclpy_kit()
    try:
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and not (paths and references):
            now = probe.get_clock().now().nanoseconds * 1e-9
            if not paths:  # until discovery has matched the controller's subscription
                goal_pub.publish(cv.build_pose_stamped(kit, now, "odom", Pose2D(1.0, 0.5, 0.0)))
            odom_pub.publish(
                cv.build_odometry(kit, now, Pose2D(0.0, 0.0, 0.0), Velocity2D(0.0, 0.0, 0.0))
            )
            executor.spin_once(timeout_sec=0.02)
        assert paths and len(paths[-1].poses) == 1
        assert paths[-1].poses[0].pose.position.x == pytest.approx(1.0)
        assert references and references[-1].pose.position.y == pytest.approx(0.5)
        assert references[-1].header.frame_id == "odom"
    finally:
        executor.shutdown()
        node.destroy_node()
        probe.destroy_node()
        rclpy.try_shutdown()
