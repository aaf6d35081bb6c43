"""Message conversions against real ROS 2 Jazzy message definitions (rosbags typestore, CDR)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from jazzy_types import byte_value, kit, nav2_types
from jazzy_types import over_dds as round_trip

from omni_base.action_goals import NO_VALID_CONTROL, FollowProgress, NavigateProgress, Outcome
from omni_base.kinematics import Pose2D, Velocity2D
from omni_base.nodes.plumbing import conversions as cv
from omni_base.supervision import ACCEPTED, REJECTED, TargetStatus, TargetTag

NS_PER_S = 1_000_000_000
POS_TOL_M = 1e-12
ANG_TOL_RAD = 1e-12


def quaternion(x=0.0, y=0.0, z=0.0, w=1.0):
    return kit().new("geometry_msgs/msg/Quaternion", x=x, y=y, z=z, w=w)


def pose_stamped(frame="odom", x=1.0, y=2.0, q=None, sec=0, nanosec=0):
    header = kit().new(
        "std_msgs/msg/Header",
        stamp=kit().new("builtin_interfaces/msg/Time", sec=sec, nanosec=nanosec),
        frame_id=frame,
    )
    pose = kit().new(
        "geometry_msgs/msg/Pose",
        position=kit().new("geometry_msgs/msg/Point", x=x, y=y, z=0.0),
        orientation=q if q is not None else quaternion(),
    )
    return kit().new("geometry_msgs/msg/PoseStamped", header=header, pose=pose)


# --- time -----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("t_s", "sec", "nanosec"),
    [(0.0, 0, 0), (1.5, 1, 500_000_000), (-0.25, -1, 750_000_000), (2.9999999999, 3, 0)],
)
def test_seconds_to_stamp_splits_and_carries(t_s, sec, nanosec):
    assert cv.seconds_to_sec_nanosec(t_s) == (sec, nanosec)


def test_stamp_round_trip_at_epoch_scale_is_within_a_microsecond():
    t_s = 1_735_000_000.123456
    stamp = round_trip(cv.build_header(kit(), t_s, "odom")).stamp
    assert abs(cv.stamp_to_seconds(stamp) - t_s) < 1e-6


def test_non_finite_time_rejected():
    with pytest.raises(ValueError, match="finite"):
        cv.seconds_to_sec_nanosec(math.nan)


# --- quaternions ----------------------------------------------------------------------------
@pytest.mark.parametrize("yaw", [0.0, 0.3, -2.0, math.pi, 3.0 * math.pi / 2.0])
def test_yaw_quaternion_round_trip_wraps(yaw):
    q = round_trip(cv.build_quaternion(kit(), yaw))
    back = cv.orientation_to_yaw(q)
    assert abs(math.remainder(back - yaw, 2.0 * math.pi)) < ANG_TOL_RAD
    assert -math.pi < back <= math.pi


def test_slightly_unnormalized_quaternion_accepted():
    # 4 decimal digits, as typed on a command line: |q| = 0.99999
    assert abs(cv.quaternion_to_yaw(0.0, 0.0, 0.7071, 0.7071) - math.pi / 2) < 1e-9


@pytest.mark.parametrize(
    ("q", "match"),
    [
        ((0.0, 0.0, 0.0, 0.0), "all zeros"),
        ((0.0, 0.0, 0.0, 2.0), "not normalized"),
        ((0.0, 0.0, 0.71, 0.71), "not normalized"),
        ((0.0, 0.0, math.nan, 1.0), "non-finite"),
        ((math.inf, 0.0, 0.0, 1.0), "non-finite"),
    ],
)
def test_bad_quaternions_rejected(q, match):
    with pytest.raises(ValueError, match=match):
        cv.quaternion_to_yaw(*q)


# --- goals ----------------------------------------------------------------------------------
def test_goal_from_pose_stamped_after_cdr():
    q = cv.build_quaternion(kit(), math.radians(90.0))
    goal = cv.goal_from_pose_stamped(round_trip(pose_stamped(x=1.0, y=-0.5, q=q)))
    assert abs(goal.x - 1.0) < POS_TOL_M and abs(goal.y + 0.5) < POS_TOL_M
    assert abs(goal.theta - math.pi / 2) < 1e-12


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"frame": ""}, "empty"),
        ({"frame": "map"}, "'map' is not 'odom'"),
        ({"x": math.nan}, "not finite"),
        ({"y": math.inf}, "not finite"),
        ({"q": (0.0, 0.0, 0.0, 0.0)}, "all zeros"),
        ({"q": (0.0, 0.0, 0.5, 0.5)}, "not normalized"),
    ],
)
def test_bad_goals_rejected(kwargs, match):
    if "q" in kwargs:  # messages are built in the test, so a machine without rosbags skips it
        kwargs = {**kwargs, "q": quaternion(*kwargs["q"])}
    with pytest.raises(ValueError, match=match):
        cv.goal_from_pose_stamped(round_trip(pose_stamped(**kwargs)))


def test_goal_frame_is_configurable():
    goal = cv.goal_from_pose_stamped(pose_stamped(frame="robot1/odom"), frame_id="robot1/odom")
    assert goal == Pose2D(1.0, 2.0, 0.0)


# --- odometry -------------------------------------------------------------------------------
def test_odometry_builds_reads_back_and_round_trips():
    cov = cv.OdometryCovariance((1.0, 2.0, 3.0, 4.0, 5.0, 6.0), (0.1, 0.2, 0.3, 0.4, 0.5, 0.6))
    frames = cv.FrameIds("odom", "base_link")
    pose, twist = Pose2D(0.5, -1.25, 2.5), Velocity2D(0.2, -0.1, 0.7)
    msg = round_trip(cv.build_odometry(kit(), 12.25, pose, twist, frames, cov))
    assert msg.header.frame_id == "odom" and msg.child_frame_id == "base_link"
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 250_000_000)
    np.testing.assert_allclose(
        np.asarray(msg.pose.covariance).reshape(6, 6), np.diag([1.0, 2, 3, 4, 5, 6]), atol=0
    )
    np.testing.assert_allclose(
        np.diag(np.asarray(msg.twist.covariance).reshape(6, 6)),
        [0.1, 0.2, 0.3, 0.4, 0.5, 0.6],
        atol=0,
    )
    sample = cv.odometry_from_msg(msg)
    assert sample.t_s == 12.25 and sample.stamp_ns == 12_250_000_000
    np.testing.assert_allclose(sample.pose, pose, atol=1e-12)
    np.testing.assert_allclose(sample.body_twist, twist, atol=1e-12)


def test_odometry_wrong_frame_and_nan_rejected():
    msg = cv.build_odometry(kit(), 1.0, Pose2D(0, 0, 0), Velocity2D(0, 0, 0), cv.FrameIds("map"))
    with pytest.raises(ValueError, match="'map' is not 'odom'"):
        cv.odometry_from_msg(msg)
    assert cv.odometry_from_msg(msg, frame_id=None).t_s == 1.0
    msg = cv.build_odometry(kit(), 1.0, Pose2D(math.nan, 0, 0), Velocity2D(0, 0, 0))
    with pytest.raises(ValueError, match="not finite"):
        cv.odometry_from_msg(msg)
    msg = cv.build_odometry(kit(), 1.0, Pose2D(0, 0, 0), Velocity2D(0, math.inf, 0))
    with pytest.raises(ValueError, match="twist"):
        cv.odometry_from_msg(msg)


def test_bad_covariance_rejected():
    with pytest.raises(ValueError, match="6 finite"):
        cv.OdometryCovariance(pose_diagonal=(1.0, 2.0))
    with pytest.raises(ValueError, match="6 finite"):
        cv.OdometryCovariance(twist_diagonal=(1.0, 1.0, 1.0, 1.0, 1.0, -1.0))


def test_transform_and_joint_state_round_trip():
    tf = round_trip(cv.build_transform(kit(), 3.0, Pose2D(1.0, 2.0, -1.0), cv.FrameIds()))
    assert (tf.header.frame_id, tf.child_frame_id) == ("odom", "base_footprint")
    assert (tf.transform.translation.x, tf.transform.translation.y) == (1.0, 2.0)
    assert abs(cv.orientation_to_yaw(tf.transform.rotation) + 1.0) < 1e-12
    names = ["wheel_1_joint", "wheel_2_joint", "wheel_3_joint"]
    js = round_trip(cv.build_joint_state(kit(), 3.0, names, (0.1, 0.2, 0.3), (1.0, -2.0, 3.0)))
    assert list(js.name) == names
    np.testing.assert_allclose(js.position, [0.1, 0.2, 0.3], atol=0)
    np.testing.assert_allclose(js.velocity, [1.0, -2.0, 3.0], atol=0)
    assert len(js.effort) == 0
    with pytest.raises(ValueError, match="joint names"):
        cv.build_joint_state(kit(), 3.0, names[:2], (0.1, 0.2, 0.3), (1.0, 2.0, 3.0))


def test_battery_state_carries_the_board_supply_in_the_jazzy_shape():
    msg = round_trip(cv.build_battery_state(kit(), 5.5, 11.87, False, "base_footprint"))
    assert msg.header.frame_id == "base_footprint"
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (5, 500_000_000)
    assert msg.voltage == pytest.approx(11.87, abs=1e-5)  # float32 on the wire
    assert msg.present
    jazzy = type(msg)  # the constants as the Jazzy definition has them
    assert msg.power_supply_health == cv.BATTERY_HEALTH_GOOD == jazzy.POWER_SUPPLY_HEALTH_GOOD
    assert msg.power_supply_status == jazzy.POWER_SUPPLY_STATUS_UNKNOWN
    for unknown in ("current", "charge", "capacity", "design_capacity", "percentage"):
        assert math.isnan(getattr(msg, unknown)), unknown
    assert len(msg.cell_voltage) == 0 and msg.location == "motor board supply"
    low = round_trip(cv.build_battery_state(kit(), 5.5, 9.2, True))
    assert low.power_supply_health == cv.BATTERY_HEALTH_DEAD == jazzy.POWER_SUPPLY_HEALTH_DEAD
    none = round_trip(cv.build_battery_state(kit(), 5.5, None, False))
    assert not none.present and math.isnan(none.voltage)
    assert (
        none.power_supply_health == jazzy.POWER_SUPPLY_HEALTH_UNKNOWN == cv.BATTERY_HEALTH_UNKNOWN
    )


# --- paths ----------------------------------------------------------------------------------
def path_msg(stamps_s, poses, frame="odom", pose_frame=""):
    header = cv.build_header(kit(), 0.0, frame)
    stamped = [cv.build_pose_stamped(kit(), t, pose_frame, p) for t, p in zip(stamps_s, poses)]
    return kit().new("nav_msgs/msg/Path", header=header, poses=stamped)


def test_stamped_path_keeps_its_stamps_and_unwraps_heading():
    poses = [Pose2D(0, 0, 3.0), Pose2D(1, 0, -3.0), Pose2D(2, 0, -2.9)]
    path = cv.sampled_path_from_path(round_trip(path_msg([10.0, 11.0, 12.0], poses)), 0.0, 0.5)
    assert path.times_s == (10.0, 11.0, 12.0)
    # 3.0 → −3.0 is +0.283 rad through π, not −6 rad back through 0.
    assert abs(path.poses[1].theta - (2.0 * math.pi - 3.0)) < 1e-12
    mid = path.sample(10.5)
    assert abs(mid.pose.x - 0.5) < 1e-12 and abs(mid.velocity.x_dot - 1.0) < 1e-12


def test_zero_stamped_path_is_timed_by_arc_length_from_receive_time():
    poses = [Pose2D(0, 0, 0), Pose2D(1, 0, 0), Pose2D(1, 2, 0)]
    path = cv.sampled_path_from_path(path_msg([0.0] * 3, poses), 100.0, 0.5)
    np.testing.assert_allclose(path.times_s, [100.0, 102.0, 106.0], atol=1e-9)


def test_path_built_with_build_path_round_trips():
    poses = [Pose2D(0, 0, 0), Pose2D(0.1, 0.0, 0.1)]
    msg = round_trip(cv.build_path(kit(), 5.0, "odom", [5.0, 6.0], poses))
    assert all(ps.header.frame_id == "odom" for ps in msg.poses)
    path = cv.sampled_path_from_path(msg, 0.0, 1.0)
    assert path.times_s == (5.0, 6.0)


@pytest.mark.parametrize(
    ("stamps", "kwargs", "match"),
    [
        ([1.0, 3.0, 2.0], {}, "decrease at pose 2"),
        ([1.0, 1.0, 2.0], {}, "increase strictly"),
        ([1.0, 2.0, 3.0], {"frame": ""}, "empty"),
        ([1.0, 2.0, 3.0], {"frame": "map"}, "not 'odom'"),
        ([1.0, 2.0, 3.0], {"pose_frame": "map"}, "pose 0 is in frame 'map'"),
    ],
)
def test_bad_paths_rejected(stamps, kwargs, match):
    poses = [Pose2D(0, 0, 0), Pose2D(1, 0, 0), Pose2D(2, 0, 0)]
    with pytest.raises(ValueError, match=match):
        cv.sampled_path_from_path(round_trip(path_msg(stamps, poses, **kwargs)), 0.0, 0.5)


def test_path_with_nan_pose_or_no_poses_rejected():
    poses = [Pose2D(0, 0, 0), Pose2D(math.nan, 0, 0)]
    with pytest.raises(ValueError, match="path pose 1: position"):
        cv.sampled_path_from_path(path_msg([1.0, 2.0], poses), 0.0, 0.5)
    with pytest.raises(ValueError, match="no poses"):
        cv.sampled_path_from_path(path_msg([], []), 0.0, 0.5)


# --- commands -------------------------------------------------------------------------------
def test_wheel_commands_round_trip_and_validate():
    msg = round_trip(cv.build_wheel_commands(kit(), (1.0, -2.0, 3.5)))
    assert cv.wheel_speeds_from_command(msg.data, 3) == (1.0, -2.0, 3.5)
    with pytest.raises(ValueError, match="2 values, expected 3"):
        cv.wheel_speeds_from_command([1.0, 2.0], 3)
    with pytest.raises(ValueError, match="not finite"):
        cv.wheel_speeds_from_command([1.0, math.nan, 2.0], 3)


def twist_stamped(frame, vx=0.1, vy=0.2, wz=0.3):
    twist = kit().new(
        "geometry_msgs/msg/Twist",
        linear=cv.build_vector3(kit(), vx, vy, 9.0),
        angular=cv.build_vector3(kit(), 9.0, 9.0, wz),
    )
    return kit().new(
        "geometry_msgs/msg/TwistStamped", header=cv.build_header(kit(), 0.0, frame), twist=twist
    )


def test_cmd_vel_reads_planar_components_and_checks_frame():
    assert cv.body_twist_from_twist_stamped(round_trip(twist_stamped(""))) == (0.1, 0.2, 0.3)
    assert cv.body_twist_from_twist_stamped(twist_stamped("base_footprint")) == (0.1, 0.2, 0.3)
    with pytest.raises(ValueError, match="'odom' is not 'base_footprint'"):
        cv.body_twist_from_twist_stamped(twist_stamped("odom"))
    with pytest.raises(ValueError, match="not finite"):
        cv.body_twist_from_twist(twist_stamped("", vx=math.nan).twist)


def test_tracking_error_message():
    msg = round_trip(cv.build_tracking_error(kit(), 1.0, "odom", Pose2D(0.1, -0.2, 0.05)))
    assert (msg.vector.x, msg.vector.y, msg.vector.z) == (0.1, -0.2, 0.05)
    assert msg.header.frame_id == "odom"


# --- target status ------------------------------------------------------------------------------
def test_target_status_echoes_the_goal_header_and_round_trips():
    tag = TargetTag("goal", 1_765_000_000 * NS_PER_S + 123, "map")
    status = TargetStatus(tag, REJECTED, "goal frame 'map' is not 'odom'")
    msg = round_trip(cv.build_target_status(kit(), status, "/robot1/controller"))
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1_765_000_000, 123)
    assert msg.header.frame_id == "map"
    (entry,) = msg.status
    assert byte_value(entry.level) == 2 and entry.name == "/robot1/controller: goal"
    assert entry.message == "rejected: goal frame 'map' is not 'odom'"
    assert cv.target_status_from_msg(msg) == status
    ok = round_trip(cv.build_target_status(kit(), TargetStatus(tag, ACCEPTED), "/controller"))
    assert byte_value(ok.status[0].level) == 0 and ok.status[0].message == "accepted"
    header = pose_stamped(sec=7, nanosec=9).header
    assert cv.target_tag_from_header("goal", header) == TargetTag("goal", 7 * NS_PER_S + 9, "odom")


def test_an_unprefixed_frame_on_a_namespaced_base_is_rejected_with_the_frame_to_use():
    """`frame_id: odom` on /robot2/goal_pose was rejected without saying why."""
    with pytest.raises(ValueError) as raised:
        cv.goal_from_pose_stamped(pose_stamped(frame="odom"), "robot2/odom")
    text = str(raised.value)
    assert "'odom' is not 'robot2/odom'" in text
    assert "prefixed 'robot2/': use frame_id 'robot2/odom'" in text
    with pytest.raises(ValueError) as raised:  # an unrelated frame gets no such hint
        cv.goal_from_pose_stamped(pose_stamped(frame="map"), "robot2/odom")
    assert "prefixed" not in str(raised.value)


# --- actions (nav2_msgs NavigateToPose, FollowPath) ------------------------------------------
def test_action_goal_tag_is_the_header_and_the_goal_id_in_hex():
    msg = pose_stamped(sec=3, nanosec=5)
    tag = cv.action_goal_tag("goal", msg.header, list(range(16)))
    assert tag == TargetTag("goal", 3 * NS_PER_S + 5, "odom", bytes(range(16)).hex())
    assert tag.goal_id == "000102030405060708090a0b0c0d0e0f"


def test_navigate_feedback_carries_pose_distance_and_times_through_dds():
    progress = NavigateProgress(1.25, navigation_time_s=2.5, estimated_time_remaining_s=1.75)
    msg = cv.build_navigate_feedback(
        kit(),
        nav2_types()["NavigateToPose_Feedback"],
        12.5,
        "odom",
        Pose2D(0.5, -0.25, math.radians(30)),
        progress,
    )
    back = round_trip(msg)
    assert back.current_pose.header.frame_id == "odom"
    assert cv.stamp_to_seconds(back.current_pose.header.stamp) == 12.5
    assert back.current_pose.pose.position.x == 0.5 and back.current_pose.pose.position.y == -0.25
    assert cv.orientation_to_yaw(back.current_pose.pose.orientation) == pytest.approx(
        math.radians(30), abs=ANG_TOL_RAD
    )
    assert (back.navigation_time.sec, back.navigation_time.nanosec) == (2, 500_000_000)
    assert (back.estimated_time_remaining.sec, back.estimated_time_remaining.nanosec) == (
        1,
        750_000_000,
    )
    assert back.number_of_recoveries == 0
    assert back.distance_remaining == pytest.approx(1.25, abs=1e-6)  # float32


@pytest.mark.parametrize("seconds", [math.inf, -1.0, math.nan])
def test_an_unknown_duration_is_sent_as_zero(seconds: float):
    d = cv.build_duration(kit(), seconds)
    assert (d.sec, d.nanosec) == (0, 0)


def test_follow_feedback_and_both_results_fit_the_jazzy_definitions():
    types = nav2_types()
    feedback = round_trip(
        cv.build_follow_feedback(types["FollowPath_Feedback"], FollowProgress(2.0, 0.3))
    )
    assert feedback.distance_to_goal == 2.0 and feedback.speed == pytest.approx(0.3, abs=1e-7)
    fields = cv.action_result_fields(Outcome("aborted", NO_VALID_CONTROL, "e-stop engaged"))
    navigate = round_trip(types["NavigateToPose_Result"](**fields))
    assert (navigate.error_code, navigate.error_msg) == (106, "e-stop engaged")
    follow_type = types["FollowPath_Result"]
    extra = (
        {}
        if hasattr(follow_type, "get_fields_and_field_types")
        else {"result": kit().new("std_msgs/msg/Empty")}
    )
    follow = round_trip(follow_type(**fields, **extra))
    assert (follow.error_code, follow.error_msg) == (106, "e-stop engaged")
