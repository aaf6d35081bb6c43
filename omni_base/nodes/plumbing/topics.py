"""Every topic and service of the omni_base nodes with its type and QoS, in one table (no rclpy).

Nodes create their endpoints from these specs (``omni_base.nodes.plumbing.qos.profile``), and the
README's
table is generated from them, so names, types and QoS cannot drift apart. Names are relative (or
``~/`` private) so ``--ros-args -r __ns:=/robot1`` moves a whole base; only /tf is absolute.

QoS on purpose: commands and odometry reliable with small depth (the newest one matters, a stale
queue does not); goal_reached and goal_status transient-local depth 1, so a late subscriber sees
the latest state and only that. Subscriptions are volatile (they match both kinds of publisher).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class QosSpec:
    reliable: bool = True
    transient_local: bool = False
    depth: int = 10

    def describe(self) -> str:
        return (
            f"{'reliable' if self.reliable else 'best effort'}, "
            f"{'transient local' if self.transient_local else 'volatile'}, depth {self.depth}"
        )


COMMAND_QOS = QosSpec(depth=1)
ODOMETRY_QOS = QosSpec(depth=10)
STATE_QOS = QosSpec(depth=10)
LATCHED_QOS = QosSpec(transient_local=True, depth=1)
TARGET_QOS = QosSpec(depth=1)
# Latched, depth 1: a late joiner (``ros2 topic echo``) gets the latest status only, not old
# goals' statuses as if new. A sender that follows its own message subscribes before it sends,
# with a queue of its own for a burst (the replaced target's "aborted", then "accepted").
STATUS_QOS = QosSpec(transient_local=True, depth=1)


@dataclass(frozen=True)
class TopicSpec:
    node: str  # which executable owns the endpoint
    role: str  # "sub", "pub", "srv" or "action" (an action server)
    name: str
    msg_type: str  # pkg/msg/Name, pkg/srv/Name or pkg/action/Name
    qos: QosSpec | None
    description: str


CONTROLLER = "controller"
SIM_DRIVER = "sim_driver"
ODOMETRY_PUBLISHERS = (SIM_DRIVER, "driver")

ODOM = "odom"
GOAL_POSE = "goal_pose"
TRAJECTORY = "trajectory"
CMD_VEL = "cmd_vel"
WHEEL_COMMANDS = "wheel_commands"
GOAL_REACHED = "~/goal_reached"
GOAL_STATUS = "~/goal_status"
TRACKING_ERROR = "~/tracking_error"
REFERENCE_PATH = "~/reference_path"
REFERENCE = "~/reference"
CANCEL = "~/cancel"
CANCEL_TARGET = "~/cancel_target"
JOINT_STATES = "joint_states"
IMU = "imu"  # relative, like odom: a namespaced base has its own
TF = "/tf"
GROUND_TRUTH = "~/ground_truth"
DRIVER = "driver"
# Absolute like /tf: diagnostic aggregators listen on /diagnostics whatever the namespace.
DIAGNOSTICS = "/diagnostics"
ESTOP = "~/estop"
BATTERY_STATE = "battery_state"
# Relative, so the controller in the same namespace hears its driver's e-stop and drops its target.
ESTOP_STATE = "estop_state"
RESET_ODOMETRY = "~/reset_odometry"
SET_POSE = "~/set_pose"
# Relative, as Nav2 names them: /navigate_to_pose, or /robot1/navigate_to_pose in a namespace.
NAVIGATE_TO_POSE = "navigate_to_pose"
FOLLOW_PATH = "follow_path"


def _odometry_outputs(
    node: str, odom_description: str, imu_description: str
) -> tuple[TopicSpec, ...]:
    """The topics every driver publishes through OdometryOutput, identical for all drivers."""
    return (
        TopicSpec(node, "pub", ODOM, "nav_msgs/msg/Odometry", ODOMETRY_QOS, odom_description),
        TopicSpec(
            node,
            "pub",
            JOINT_STATES,
            "sensor_msgs/msg/JointState",
            STATE_QOS,
            "Wheel angles (rad) and speeds (rad/s).",
        ),
        TopicSpec(
            node,
            "pub",
            TF,
            "tf2_msgs/msg/TFMessage",
            QosSpec(depth=100),
            "odom → base_footprint (when `enable_odom_tf`).",
        ),
        TopicSpec(
            node,
            "pub",
            IMU,
            "sensor_msgs/msg/Imu",
            ODOMETRY_QOS,
            imu_description,
        ),
    )


def _safety_endpoints(node: str) -> tuple[TopicSpec, ...]:
    """E-stop and odometry pose endpoints, identical on every driver (SafetyEndpoints)."""
    return (
        TopicSpec(
            node,
            "sub",
            SET_POSE,
            "geometry_msgs/msg/PoseStamped",
            TARGET_QOS,
            "Set the odometry pose (in `odom`).",
        ),
        TopicSpec(
            node,
            "srv",
            ESTOP,
            "std_srvs/srv/SetBool",
            None,
            "true latches zero motor output until false releases it"
            + (
                "; false also clears the board's wired e-stop once its loop is closed "
                "(success false while it is open)."
                if node == DRIVER
                else "."
            ),
        ),
        TopicSpec(
            node,
            "pub",
            ESTOP_STATE,
            "std_msgs/msg/Bool",
            LATCHED_QOS,
            "Whether the e-stop is engaged (latched)"
            + (
                "; also true while the board's wired e-stop holds the base."
                if node == DRIVER
                else "."
            ),
        ),
        TopicSpec(
            node,
            "srv",
            RESET_ODOMETRY,
            "std_srvs/srv/Trigger",
            None,
            "Odometry pose back to the origin.",
        ),
    )


TOPICS: tuple[TopicSpec, ...] = (
    TopicSpec(
        CONTROLLER,
        "sub",
        ODOM,
        "nav_msgs/msg/Odometry",
        ODOMETRY_QOS,
        "Pose of the base; each message runs the control law once.",
    ),
    TopicSpec(
        CONTROLLER,
        "sub",
        GOAL_POSE,
        "geometry_msgs/msg/PoseStamped",
        TARGET_QOS,
        "Point goal in `odom` (RViz 2D Goal Pose): law (15) or (16).",
    ),
    TopicSpec(
        CONTROLLER,
        "sub",
        TRAJECTORY,
        "nav_msgs/msg/Path",
        TARGET_QOS,
        "Time-stamped path in `odom`, tracked with law (18); all-zero stamps: timed at "
        "`path_speed_m_s` / `path_angular_speed_rad_s`.",
    ),
    TopicSpec(
        CONTROLLER,
        "sub",
        CMD_VEL,
        "geometry_msgs/msg/TwistStamped",
        COMMAND_QOS,
        "Body velocity (Twist when `cmd_vel_stamped` is false); needs no odometry.",
    ),
    TopicSpec(
        CONTROLLER,
        "pub",
        WHEEL_COMMANDS,
        "std_msgs/msg/Float64MultiArray",
        COMMAND_QOS,
        "Motor speeds (rad/s), wheel 1..3 in the paper's order.",
    ),
    TopicSpec(
        CONTROLLER,
        "pub",
        GOAL_REACHED,
        "std_msgs/msg/Bool",
        LATCHED_QOS,
        "True once the goal is inside both tolerances; false on a new target.",
    ),
    TopicSpec(
        CONTROLLER,
        "pub",
        TRACKING_ERROR,
        "geometry_msgs/msg/Vector3Stamped",
        STATE_QOS,
        "Error q − q_d in `odom`: x, y (m) and z = heading error (rad).",
    ),
    TopicSpec(
        CONTROLLER,
        "pub",
        REFERENCE_PATH,
        "nav_msgs/msg/Path",
        LATCHED_QOS,
        "The active target when it starts, for RViz: the trajectory sampled at 10 Hz "
        "(at most 500 poses), or the goal as one pose.",
    ),
    TopicSpec(
        CONTROLLER,
        "pub",
        REFERENCE,
        "geometry_msgs/msg/PoseStamped",
        STATE_QOS,
        "q_d(t) of each control step, stamped with the odometry it was computed for.",
    ),
    TopicSpec(
        CONTROLLER,
        "srv",
        CANCEL,
        "std_srvs/srv/Trigger",
        None,
        "Drop the goal/trajectory/cmd_vel and hold still.",
    ),
    TopicSpec(
        CONTROLLER,
        "sub",
        CANCEL_TARGET,
        "std_msgs/msg/Header",
        TARGET_QOS,
        "A topic sender's cancel of its own goal/trajectory (the header it sent): stops only "
        "while that one is still the active target.",
    ),
    TopicSpec(
        CONTROLLER,
        "action",
        NAVIGATE_TO_POSE,
        "nav2_msgs/action/NavigateToPose",
        None,
        "Go to the pose (law 15 or 16); feedback: pose, distance, elapsed and estimated time; "
        "succeeds when reached (settled). Preempts and is preempted by any other target.",
    ),
    TopicSpec(
        CONTROLLER,
        "action",
        FOLLOW_PATH,
        "nav2_msgs/action/FollowPath",
        None,
        "Track the path with law (18), stamped or timed as on `trajectory`; feedback: distance "
        "to the end, speed. Error codes: [Goals as actions](#goals-as-actions).",
    ),
    TopicSpec(
        CONTROLLER,
        "sub",
        ESTOP_STATE,
        "std_msgs/msg/Bool",
        LATCHED_QOS,
        "The driver's e-stop: true drops the target and rejects new ones until false.",
    ),
    TopicSpec(
        CONTROLLER,
        "pub",
        GOAL_STATUS,
        "diagnostic_msgs/msg/DiagnosticArray",
        STATUS_QOS,
        "What became of each goal/trajectory: header = its header (stamp, frame); one status "
        "with message `accepted`, `rejected: reason`, `reached`, `cancelled` or "
        "`aborted: reason`. Latched: a late subscriber gets the latest status only.",
    ),
    TopicSpec(
        SIM_DRIVER,
        "sub",
        WHEEL_COMMANDS,
        "std_msgs/msg/Float64MultiArray",
        COMMAND_QOS,
        "Motor speeds (rad/s); older than `command_timeout_s` → wheels stop.",
    ),
    *_odometry_outputs(
        SIM_DRIVER,
        "Odometry: pose, twist, covariance; the heading from `odometry_heading_source` "
        "(wheels: the parameters' covariance; gyro: the model's, [Gyro](#gyro-aided-heading)).",
        "The simulated gyro (the plant's true yaw rate, offset, noise, walk) after the offset "
        "correction, in `imu_frame_id`; REP-145 units.",
    ),
    TopicSpec(
        SIM_DRIVER,
        "pub",
        GROUND_TRUTH,
        "nav_msgs/msg/Odometry",
        STATE_QOS,
        "True pose and twist of the simulated base, for evaluation.",
    ),
    *_safety_endpoints(SIM_DRIVER),
    TopicSpec(
        DRIVER,
        "sub",
        WHEEL_COMMANDS,
        "std_msgs/msg/Float64MultiArray",
        COMMAND_QOS,
        "Motor speeds (rad/s); clamped to `max_wheel_speed_rad_s` by one factor; older than "
        "`command_timeout_s` → zero output.",
    ),
    *_odometry_outputs(
        DRIVER,
        "Odometry as sim_driver publishes it (none while the link is down).",
        "The board's gyro after the offset correction (only where the board sends IMU "
        "samples: the serial protocol's IMU message).",
    ),
    TopicSpec(
        DRIVER,
        "pub",
        DIAGNOSTICS,
        "diagnostic_msgs/msg/DiagnosticArray",
        STATE_QOS,
        "1 Hz: connection, loop rate, frame error rate, last board fault, supply voltage, "
        "wired e-stop.",
    ),
    TopicSpec(
        DRIVER,
        "pub",
        BATTERY_STATE,
        "sensor_msgs/msg/BatteryState",
        STATE_QOS,
        "With /diagnostics: the motor board's supply voltage (protocol v1.2; NaN and "
        "`present` false while unknown); health DEAD under UNDERVOLTAGE. Only the voltage "
        "is measured.",
    ),
    *_safety_endpoints(DRIVER),
)


def markdown_table(topics: tuple[TopicSpec, ...] = TOPICS) -> str:
    """The topic table the README shows (generated: a test compares it with the file)."""
    roles = {"sub": "subscribes", "pub": "publishes", "srv": "service", "action": "action"}
    rows = ["| node | role | name | type | QoS | description |", "|---|---|---|---|---|---|"]
    for t in topics:
        qos = t.qos.describe() if t.qos else ""
        rows.append(
            f"| {t.node} | {roles[t.role]} | `{t.name}` | `{t.msg_type}` | {qos} | "
            f"{t.description} |"
        )
    return "\n".join(rows)
