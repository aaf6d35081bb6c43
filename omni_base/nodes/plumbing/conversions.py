"""Conversions between ROS 2 messages and the core's SI types, with validation; no rclpy import.

Readers take any object with the message's attributes (duck typing), so they work on rclpy
messages and on the ``rosbags`` Jazzy types the tests use. Builders take a ``MessageKit``: the
message classes of one binding plus how it wants a ``float64[]`` sequence. rclpy classes are
default-constructible and accept ``array.array('d')`` (not numpy) for sequences; rosbags
dataclasses have no defaults and need numpy arrays. Builders therefore always pass every field.

Every reader raises ``ValueError`` with a message fit for one log line; nodes catch it, log it and
command no motion.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from omni_base.action_goals import FollowProgress, NavigateProgress, Outcome
from omni_base.angles import wrap_angle
from omni_base.kinematics import Pose2D, Velocity2D
from omni_base.supervision import (
    ABORTED,
    ACCEPTED,
    CANCELLED,
    REACHED,
    REJECTED,
    TargetStatus,
    TargetTag,
)
from omni_base.trajectory import SampledPath

NS_PER_S = 1_000_000_000
# |q| may differ from 1 by this much (a hand-typed 0.7071 is fine, 0.71 is not); beyond it the
# sender made a mistake that we refuse to guess around.
QUATERNION_NORM_TOLERANCE = 1e-3
DEFAULT_ODOM_FRAME = "odom"
DEFAULT_BASE_FRAME = "base_footprint"  # the URDF root; base_link is its child


# --- message construction -------------------------------------------------------------------
def _numpy_float32(values: Sequence[float]) -> Any:
    return np.asarray(values, dtype=np.float32)


@dataclass(frozen=True)
class MessageKit:
    """Message classes of one ROS binding, keyed ``pkg/msg/Name``, and its float64[] and
    float32[] types (the latter numpy's unless the binding says otherwise)."""

    types: Mapping[str, Callable[..., Any]]
    float64_sequence: Callable[[Sequence[float]], Any]
    float32_sequence: Callable[[Sequence[float]], Any] = _numpy_float32

    def new(self, msgtype: str, **fields: Any) -> Any:
        return self.types[msgtype](**fields)


def _covariance(diagonal: Sequence[float]) -> np.ndarray:
    """Row-major 6×6 covariance (x, y, z, roll, pitch, yaw) with the given diagonal."""
    diag = [float(v) for v in diagonal]
    if len(diag) != 6 or not all(math.isfinite(v) and v >= 0.0 for v in diag):
        raise ValueError(f"covariance diagonal needs 6 finite values >= 0, got {diag}")
    # Both bindings take a float64 numpy array for a fixed float64[36] field.
    return np.diag(np.asarray(diag, dtype=np.float64)).reshape(36)


# --- time -----------------------------------------------------------------------------------
def stamp_to_nanoseconds(stamp: Any) -> int:
    """builtin_interfaces/Time → integer nanoseconds (exact, for ordering checks)."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def stamp_to_seconds(stamp: Any) -> float:
    return stamp_to_nanoseconds(stamp) / NS_PER_S


def seconds_to_sec_nanosec(t_s: float) -> tuple[int, int]:
    """Seconds → (sec, nanosec) with 0 <= nanosec < 1e9 (floor division, so negatives work)."""
    if not math.isfinite(t_s):
        raise ValueError(f"time must be finite, got {t_s!r}")
    # Split first: t·1e9 for an epoch-sized t would lose ~100 ns to float rounding.
    sec = math.floor(t_s)
    nanosec = round((t_s - sec) * NS_PER_S)
    if nanosec >= NS_PER_S:
        sec, nanosec = sec + 1, nanosec - NS_PER_S
    return int(sec), int(nanosec)


def build_time(kit: MessageKit, t_s: float) -> Any:
    sec, nanosec = seconds_to_sec_nanosec(t_s)
    return kit.new("builtin_interfaces/msg/Time", sec=sec, nanosec=nanosec)


def build_duration(kit: MessageKit, duration_s: float) -> Any:
    """builtin_interfaces/Duration; an unknown (infinite) or negative one is sent as 0."""
    sec, nanosec = seconds_to_sec_nanosec(duration_s if 0.0 <= duration_s < 2.0**31 else 0.0)
    return kit.new("builtin_interfaces/msg/Duration", sec=sec, nanosec=nanosec)


def build_header(kit: MessageKit, t_s: float, frame_id: str) -> Any:
    return kit.new("std_msgs/msg/Header", stamp=build_time(kit, t_s), frame_id=frame_id)


# --- orientation ----------------------------------------------------------------------------
def yaw_to_quaternion(yaw_rad: float) -> tuple[float, float, float, float]:
    """Planar heading → unit quaternion (x, y, z, w) about +z."""
    if not math.isfinite(yaw_rad):
        raise ValueError(f"yaw must be finite, got {yaw_rad!r}")
    half = 0.5 * yaw_rad
    return (0.0, 0.0, math.sin(half), math.cos(half))


def quaternion_to_yaw(
    x: float, y: float, z: float, w: float, tolerance: float = QUATERNION_NORM_TOLERANCE
) -> float:
    """Unit quaternion → heading in (−π, π]; zero, unnormalized or non-finite → ValueError."""
    q = (float(x), float(y), float(z), float(w))
    if not all(math.isfinite(v) for v in q):
        raise ValueError(f"quaternion has non-finite components {q}")
    norm = math.sqrt(sum(v * v for v in q))
    if norm == 0.0:
        raise ValueError("quaternion is all zeros (an unset orientation; use w: 1.0 for yaw 0)")
    if abs(norm - 1.0) > tolerance:
        raise ValueError(
            f"quaternion {q} is not normalized: |q| = {norm:.6f}, tolerance {tolerance}"
        )
    x, y, z, w = (v / norm for v in q)
    return wrap_angle(math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


def orientation_to_yaw(orientation: Any, tolerance: float = QUATERNION_NORM_TOLERANCE) -> float:
    """geometry_msgs/Quaternion → heading in (−π, π]."""
    return quaternion_to_yaw(orientation.x, orientation.y, orientation.z, orientation.w, tolerance)


def build_quaternion(kit: MessageKit, yaw_rad: float) -> Any:
    x, y, z, w = yaw_to_quaternion(yaw_rad)
    return kit.new("geometry_msgs/msg/Quaternion", x=x, y=y, z=z, w=w)


def _pose_from_msg(pose: Any, what: str) -> Pose2D:
    """geometry_msgs/Pose → Pose2D, every failure named after ``what``."""
    p = pose.position
    position = (float(p.x), float(p.y), float(p.z))
    if not all(math.isfinite(v) for v in position):
        raise ValueError(f"{what}: position {position} is not finite")
    try:
        theta = orientation_to_yaw(pose.orientation)
    except ValueError as exc:
        raise ValueError(f"{what}: {exc}") from None
    return Pose2D(position[0], position[1], theta)


def build_pose(kit: MessageKit, pose: Pose2D) -> Any:
    position = kit.new("geometry_msgs/msg/Point", x=float(pose.x), y=float(pose.y), z=0.0)
    return kit.new(
        "geometry_msgs/msg/Pose", position=position, orientation=build_quaternion(kit, pose.theta)
    )


def _check_frame(frame_id: str, expected: str, what: str) -> None:
    if frame_id == "":
        raise ValueError(f"{what}: header.frame_id is empty; expected '{expected}'")
    if frame_id != expected:
        hint = ""
        if expected.endswith("/" + frame_id):
            # A namespaced base's frames carry its prefix (`frame_id: odom` sent to
            # /robot2/goal_pose). Not taken as robot2/odom: in a shared TF tree 'odom' may be
            # another base's frame.
            prefix = expected[: -len(frame_id)]
            hint = f"; this base's frames are prefixed '{prefix}': use frame_id '{expected}'"
        raise ValueError(
            f"{what}: frame '{frame_id}' is not '{expected}' (no transforms here){hint}"
        )


# --- odometry in ----------------------------------------------------------------------------
class OdometrySample(NamedTuple):
    """nav_msgs/Odometry in core types: stamp, world pose, twist in the child (body) frame."""

    t_s: float
    stamp_ns: int
    pose: Pose2D
    body_twist: Velocity2D


def odometry_from_msg(msg: Any, frame_id: str | None = DEFAULT_ODOM_FRAME) -> OdometrySample:
    """nav_msgs/Odometry → OdometrySample; ``frame_id=None`` skips the frame check."""
    if frame_id is not None:
        _check_frame(msg.header.frame_id, frame_id, "odometry")
    pose = _pose_from_msg(msg.pose.pose, "odometry")
    lin, ang = msg.twist.twist.linear, msg.twist.twist.angular
    twist = Velocity2D(float(lin.x), float(lin.y), float(ang.z))
    if not all(math.isfinite(v) for v in twist):
        raise ValueError(f"odometry: twist {tuple(twist)} is not finite")
    stamp_ns = stamp_to_nanoseconds(msg.header.stamp)
    return OdometrySample(stamp_ns / NS_PER_S, stamp_ns, pose, twist)


# --- goals and paths in ---------------------------------------------------------------------
def goal_from_pose_stamped(msg: Any, frame_id: str = DEFAULT_ODOM_FRAME) -> Pose2D:
    """geometry_msgs/PoseStamped (RViz "2D Goal Pose") → goal pose in ``frame_id``."""
    _check_frame(msg.header.frame_id, frame_id, "goal")
    return _pose_from_msg(msg.pose, "goal")


def stamped_pose_from_msg(msg: Any, frame_id: str | None = None) -> tuple[float, Pose2D]:
    """geometry_msgs/PoseStamped → (stamp in s, pose); ``frame_id=None`` skips the frame check
    (a tracker's ground truth is in its own frame)."""
    if frame_id is not None:
        _check_frame(msg.header.frame_id, frame_id, "pose")
    return stamp_to_seconds(msg.header.stamp), _pose_from_msg(msg.pose, "pose")


def sampled_path_from_path(
    msg: Any,
    receive_time_s: float,
    path_speed_m_s: float,
    frame_id: str = DEFAULT_ODOM_FRAME,
    path_angular_speed_rad_s: float | None = None,
) -> SampledPath:
    """nav_msgs/Path → SampledPath on the ROS clock.

    Stamped poses keep their stamps (absolute ROS time). A Path whose stamps are all zero (as a
    planner publishes) is timed by arc length at ``path_speed_m_s`` (turns at
    ``path_angular_speed_rad_s``), starting at
    ``receive_time_s``. Stamps that decrease are rejected.
    """
    _check_frame(msg.header.frame_id, frame_id, "path")
    stamped = list(msg.poses)
    if not stamped:
        raise ValueError("path: no poses (call ~/cancel to stop instead)")
    poses: list[Pose2D] = []
    stamps_ns: list[int] = []
    for i, ps in enumerate(stamped):
        # Planners often leave per-pose frames empty; anything else must match the path's.
        if ps.header.frame_id not in ("", frame_id):
            raise ValueError(f"path: pose {i} is in frame '{ps.header.frame_id}', not '{frame_id}'")
        poses.append(_pose_from_msg(ps.pose, f"path pose {i}"))
        stamps_ns.append(stamp_to_nanoseconds(ps.header.stamp))
    if all(s == 0 for s in stamps_ns):
        return SampledPath.timed_by_arc_length(
            poses, path_speed_m_s, receive_time_s, path_angular_speed_rad_s
        )
    for i in range(1, len(stamps_ns)):
        if stamps_ns[i] < stamps_ns[i - 1]:
            raise ValueError(
                f"path: stamps decrease at pose {i} ({stamps_ns[i] / NS_PER_S:.9f} s < "
                f"{stamps_ns[i - 1] / NS_PER_S:.9f} s)"
            )
    return SampledPath([s / NS_PER_S for s in stamps_ns], poses)


def body_twist_from_twist(twist: Any) -> Velocity2D:
    """geometry_msgs/Twist → body (vx, vy, ωz); the out-of-plane components are ignored."""
    v = Velocity2D(float(twist.linear.x), float(twist.linear.y), float(twist.angular.z))
    if not all(math.isfinite(c) for c in v):
        raise ValueError(f"cmd_vel: twist {tuple(v)} is not finite")
    return v


def body_twist_from_twist_stamped(msg: Any, base_frame_id: str = DEFAULT_BASE_FRAME) -> Velocity2D:
    """geometry_msgs/TwistStamped in ``base_frame_id`` (or an empty frame) → body twist."""
    frame = msg.header.frame_id
    if frame not in ("", base_frame_id):
        raise ValueError(f"cmd_vel: frame '{frame}' is not '{base_frame_id}' (body frame expected)")
    return body_twist_from_twist(msg.twist)


def wheel_speeds_from_command(data: Sequence[float], n_wheels: int) -> tuple[float, ...]:
    """Float64MultiArray.data → motor speeds (rad/s); wrong length or non-finite → ValueError."""
    values = tuple(float(v) for v in data)
    if len(values) != n_wheels:
        raise ValueError(f"wheel command has {len(values)} values, expected {n_wheels}")
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"wheel command {values} is not finite")
    return values


# --- messages out ---------------------------------------------------------------------------
@dataclass(frozen=True)
class FrameIds:
    odom: str = DEFAULT_ODOM_FRAME
    base: str = DEFAULT_BASE_FRAME


@dataclass(frozen=True)
class OdometryCovariance:
    """Diagonals (x, y, z, roll, pitch, yaw); z/roll/pitch are not measured, hence large."""

    pose_diagonal: tuple[float, ...] = (1e-3, 1e-3, 1e6, 1e6, 1e6, 1e-2)
    twist_diagonal: tuple[float, ...] = (1e-3, 1e-3, 1e6, 1e6, 1e6, 1e-2)

    def __post_init__(self) -> None:
        _covariance(self.pose_diagonal)  # validate early: a bad parameter fails at start-up
        _covariance(self.twist_diagonal)


def build_vector3(kit: MessageKit, x: float, y: float, z: float) -> Any:
    return kit.new("geometry_msgs/msg/Vector3", x=float(x), y=float(y), z=float(z))


def build_odometry(
    kit: MessageKit,
    t_s: float,
    pose: Pose2D,
    body_twist: Velocity2D,
    frames: FrameIds = FrameIds(),
    covariance: OdometryCovariance = OdometryCovariance(),
) -> Any:
    """nav_msgs/Odometry: pose in ``frames.odom``, twist in ``frames.base`` (REP-105)."""
    twist = kit.new(
        "geometry_msgs/msg/Twist",
        linear=build_vector3(kit, body_twist.x_dot, body_twist.y_dot, 0.0),
        angular=build_vector3(kit, 0.0, 0.0, body_twist.theta_dot),
    )
    return kit.new(
        "nav_msgs/msg/Odometry",
        header=build_header(kit, t_s, frames.odom),
        child_frame_id=frames.base,
        pose=kit.new(
            "geometry_msgs/msg/PoseWithCovariance",
            pose=build_pose(kit, pose),
            covariance=_covariance(covariance.pose_diagonal),
        ),
        twist=kit.new(
            "geometry_msgs/msg/TwistWithCovariance",
            twist=twist,
            covariance=_covariance(covariance.twist_diagonal),
        ),
    )


def build_transform(
    kit: MessageKit, t_s: float, pose: Pose2D, frames: FrameIds = FrameIds()
) -> Any:
    """geometry_msgs/TransformStamped odom → base frame (base_footprint) for /tf."""
    transform = kit.new(
        "geometry_msgs/msg/Transform",
        translation=build_vector3(kit, pose.x, pose.y, 0.0),
        rotation=build_quaternion(kit, pose.theta),
    )
    return kit.new(
        "geometry_msgs/msg/TransformStamped",
        header=build_header(kit, t_s, frames.odom),
        child_frame_id=frames.base,
        transform=transform,
    )


def build_joint_state(
    kit: MessageKit,
    t_s: float,
    names: Sequence[str],
    angles_rad: Sequence[float],
    speeds_rad_s: Sequence[float],
) -> Any:
    """sensor_msgs/JointState for the wheel joints (angles rad, speeds rad/s, no effort)."""
    if not len(names) == len(angles_rad) == len(speeds_rad_s):
        raise ValueError(
            f"{len(names)} joint names for {len(angles_rad)} angles and {len(speeds_rad_s)} speeds"
        )
    return kit.new(
        "sensor_msgs/msg/JointState",
        header=build_header(kit, t_s, ""),
        name=list(names),
        position=kit.float64_sequence([float(a) for a in angles_rad]),
        velocity=kit.float64_sequence([float(v) for v in speeds_rad_s]),
        effort=kit.float64_sequence([]),
    )


# sensor_msgs/BatteryState constants (Jazzy): what the motor board can say of its supply.
BATTERY_HEALTH_UNKNOWN = 0
BATTERY_HEALTH_GOOD = 1
BATTERY_HEALTH_DEAD = 3
BATTERY_STATUS_UNKNOWN = 0
BATTERY_TECHNOLOGY_UNKNOWN = 0


def build_battery_state(
    kit: MessageKit,
    t_s: float,
    voltage_v: float | None,
    undervoltage: bool,
    frame_id: str = "",
    location: str = "motor board supply",
) -> Any:
    """sensor_msgs/BatteryState of the motor board's supply measurement (protocol v1.2).

    Only the voltage is measured: current, charge, capacity, percentage and temperature are NaN
    (the message's "unknown"); ``present`` is whether a voltage is known. Health is DEAD while
    the board reports UNDERVOLTAGE (its motors are off), GOOD otherwise, UNKNOWN without a
    reading.
    """
    nan = float("nan")
    known = voltage_v is not None and math.isfinite(voltage_v)
    if undervoltage:
        health = BATTERY_HEALTH_DEAD
    else:
        health = BATTERY_HEALTH_GOOD if known else BATTERY_HEALTH_UNKNOWN
    return kit.new(
        "sensor_msgs/msg/BatteryState",
        header=build_header(kit, t_s, frame_id),
        voltage=float(voltage_v) if known else nan,
        temperature=nan,
        current=nan,
        charge=nan,
        capacity=nan,
        design_capacity=nan,
        percentage=nan,
        power_supply_status=BATTERY_STATUS_UNKNOWN,
        power_supply_health=health,
        power_supply_technology=BATTERY_TECHNOLOGY_UNKNOWN,
        present=known,
        cell_voltage=kit.float32_sequence([]),
        cell_temperature=kit.float32_sequence([]),
        location=location,
        serial_number="",
    )


def build_wheel_commands(kit: MessageKit, speeds_rad_s: Sequence[float]) -> Any:
    """std_msgs/Float64MultiArray of motor speeds, wheel 1..n (a velocity-group controller's)."""
    layout = kit.new("std_msgs/msg/MultiArrayLayout", dim=[], data_offset=0)
    return kit.new(
        "std_msgs/msg/Float64MultiArray",
        layout=layout,
        data=kit.float64_sequence([float(v) for v in speeds_rad_s]),
    )


def build_pose_stamped(kit: MessageKit, t_s: float, frame_id: str, pose: Pose2D) -> Any:
    return kit.new(
        "geometry_msgs/msg/PoseStamped",
        header=build_header(kit, t_s, frame_id),
        pose=build_pose(kit, pose),
    )


def build_path(
    kit: MessageKit,
    t_s: float,
    frame_id: str,
    times_s: Sequence[float],
    poses: Sequence[Pose2D],
) -> Any:
    """nav_msgs/Path with one stamp per pose (absolute seconds on the receiver's clock)."""
    if len(times_s) != len(poses):
        raise ValueError(f"{len(times_s)} stamps for {len(poses)} poses")
    return kit.new(
        "nav_msgs/msg/Path",
        header=build_header(kit, t_s, frame_id),
        poses=[build_pose_stamped(kit, t, frame_id, p) for t, p in zip(times_s, poses)],
    )


def build_tracking_error(kit: MessageKit, t_s: float, frame_id: str, error: Pose2D) -> Any:
    """geometry_msgs/Vector3Stamped: x, y = position error (m), z = heading error (rad)."""
    return kit.new(
        "geometry_msgs/msg/Vector3Stamped",
        header=build_header(kit, t_s, frame_id),
        vector=build_vector3(kit, error.x, error.y, error.theta),
    )


# --- target status ------------------------------------------------------------------------------
def target_tag_from_header(kind: str, header: Any) -> TargetTag:
    """The goal's or path's header as its status echoes it (exact nanoseconds, raw frame)."""
    stamp = header.stamp
    return TargetTag(kind, int(stamp.sec) * NS_PER_S + int(stamp.nanosec), str(header.frame_id))


def build_target_status(kit: MessageKit, status: TargetStatus, node_name: str) -> Any:
    """diagnostic_msgs/DiagnosticArray for ``~/goal_status``.

    The header echoes the goal's or path's header (stamp and frame), so a sender finds the answer
    to its own message; the one status says what became of it: level OK (accepted, reached),
    WARN (cancelled) or ERROR (rejected, aborted), the message ``state`` or ``state: reason``, and
    the fields again as key/values (``state``, ``reason``, ``target``).
    """
    levels = kit.types["diagnostic_msgs/msg/DiagnosticStatus"]
    level = {
        ACCEPTED: levels.OK,
        REACHED: levels.OK,
        CANCELLED: levels.WARN,
        REJECTED: levels.ERROR,
        ABORTED: levels.ERROR,
    }[status.state]
    tag = status.tag
    sec, nanosec = divmod(tag.stamp_ns, NS_PER_S)
    header = kit.new(
        "std_msgs/msg/Header",
        stamp=kit.new("builtin_interfaces/msg/Time", sec=sec, nanosec=nanosec),
        frame_id=tag.frame_id,
    )
    values = [
        kit.new("diagnostic_msgs/msg/KeyValue", key=key, value=value)
        for key, value in (("state", status.state), ("reason", status.reason), ("target", tag.kind))
    ]
    entry = kit.new(
        "diagnostic_msgs/msg/DiagnosticStatus",
        level=level,
        name=f"{node_name}: {tag.kind}",
        message=status.describe(),
        hardware_id="",
        values=values,
    )
    return kit.new("diagnostic_msgs/msg/DiagnosticArray", header=header, status=[entry])


def target_status_from_msg(msg: Any) -> TargetStatus | None:
    """A ``~/goal_status`` message back as a TargetStatus (None if it is not one of ours)."""
    if len(msg.status) != 1:
        return None
    fields = {kv.key: kv.value for kv in msg.status[0].values}
    if fields.get("state") not in (ACCEPTED, REJECTED, REACHED, CANCELLED, ABORTED):
        return None
    tag = target_tag_from_header(fields.get("target", ""), msg.header)
    return TargetStatus(tag, fields["state"], fields.get("reason", ""))


# --- actions (nav2_msgs NavigateToPose, FollowPath) ------------------------------------------
def action_goal_tag(kind: str, header: Any, goal_uuid: Sequence[int]) -> TargetTag:
    """An action goal's tag: its pose's or path's header, and the goal id (16 bytes) as hex,
    which alone tells two goals with the same header apart (the CLI leaves stamps at 0)."""
    tag = target_tag_from_header(kind, header)
    return tag._replace(goal_id=bytes(bytearray(goal_uuid)).hex())


def build_navigate_feedback(
    kit: MessageKit,
    feedback_type: Callable[..., Any],
    t_s: float,
    frame_id: str,
    pose: Pose2D,
    progress: NavigateProgress,
) -> Any:
    """NavigateToPose feedback: the pose the progress was computed at, times and distance."""
    return feedback_type(
        current_pose=build_pose_stamped(kit, t_s, frame_id, pose),
        navigation_time=build_duration(kit, progress.navigation_time_s),
        estimated_time_remaining=build_duration(kit, progress.estimated_time_remaining_s),
        number_of_recoveries=0,
        distance_remaining=float(progress.distance_remaining_m),
    )


def build_follow_feedback(feedback_type: Callable[..., Any], progress: FollowProgress) -> Any:
    """FollowPath feedback: the path length left to drive (m) and the speed (m/s)."""
    return feedback_type(
        distance_to_goal=float(progress.distance_to_goal_m), speed=float(progress.speed_m_s)
    )


def action_result_fields(outcome: Outcome) -> dict[str, Any]:
    """The fields both actions' results share (error_code is a uint16, error_msg a string)."""
    return {"error_code": int(outcome.error_code), "error_msg": str(outcome.error_msg)}
