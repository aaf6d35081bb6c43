"""launch_testing on a ROS 2 Jazzy machine (``colcon test``): bringup drives the base to a goal.

Each case skips where rclpy / launch_testing are not installed. Behaviour, not existence:
1. a goal (1.0 m, 0.5 m, 90°) is reached: odometry within 1 cm and 1° in bounded time;
2. a NaN goal causes no motion;
3. wheel commands that stop arriving stop the wheels within the command timeout.
"""

import importlib.util
import math
import os
import time
import unittest

import pytest

from omni_base.nodes.plumbing.conversions import orientation_to_yaw

# launch_testing's plugin imports this module while collecting, on machines with and without ROS:
# it must import everywhere. Without ROS the test cases below skip one by one.
HAVE_LAUNCH_TESTING = all(
    importlib.util.find_spec(name) is not None for name in ("rclpy", "launch_testing", "launch")
)
NEEDS_ROS = unittest.skipUnless(HAVE_LAUNCH_TESTING, "needs ROS 2 Jazzy with launch_testing")

if HAVE_LAUNCH_TESTING:
    import launch
    import launch_testing.actions
    import launch_testing.asserts
    import rclpy
    from ament_index_python.packages import get_package_share_directory
    from geometry_msgs.msg import PoseStamped
    from launch.actions import IncludeLaunchDescription
    from launch.launch_description_sources import PythonLaunchDescriptionSource
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    from std_srvs.srv import Trigger

    post_shutdown_test = launch_testing.post_shutdown_test
else:

    def post_shutdown_test():
        return lambda cls: cls


GOAL = (1.0, 0.5, math.radians(90.0))
POSITION_TOL_M = 0.01
HEADING_TOL_RAD = math.radians(1.0)
GOAL_DEADLINE_S = 40.0
COMMAND_TIMEOUT_S = 0.5  # config/omni_base.yaml sim_driver.command_timeout_s
STOPPED_RAD_S = 0.15  # wheel speed ripple of the realistic plant is ~0.02 rad/s


def _have(package: str) -> str:
    from ament_index_python.packages import PackageNotFoundError

    try:
        get_package_share_directory(package)
    except PackageNotFoundError:
        return "false"
    return "true"


@pytest.mark.launch_test
def generate_test_description():
    bringup = os.path.join(get_package_share_directory("omni_base"), "launch", "bringup.launch.py")
    return launch.LaunchDescription(
        [
            IncludeLaunchDescription(
                PythonLaunchDescriptionSource(bringup),
                # robot_state_publisher is an exec_depend; a bare ROS build may lack it.
                launch_arguments={"robot_description": _have("robot_state_publisher")}.items(),
            ),
            launch_testing.actions.ReadyToTest(),
        ]
    )


@NEEDS_ROS
class TestBringup(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rclpy.init()
        cls.node = rclpy.create_node("test_bringup")
        cls.odom = None
        cls.joints = None
        cls.node.create_subscription(Odometry, "odom", lambda m: setattr(cls, "odom", m), 10)
        cls.node.create_subscription(
            JointState, "joint_states", lambda m: setattr(cls, "joints", m), 10
        )
        cls.goal_pub = cls.node.create_publisher(PoseStamped, "goal_pose", 1)
        cls.wheel_pub = cls.node.create_publisher(Float64MultiArray, "wheel_commands", 1)
        cls.cancel = cls.node.create_client(Trigger, "controller/cancel")

    @classmethod
    def tearDownClass(cls):
        cls.node.destroy_node()
        rclpy.shutdown()

    def spin_until(self, predicate, timeout_s):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            rclpy.spin_once(self.node, timeout_sec=0.05)
            if predicate():
                return True
        return False

    def pose(self):
        p = self.odom.pose.pose
        return p.position.x, p.position.y, orientation_to_yaw(p.orientation)

    def send_goal(self, x, y, theta):
        msg = PoseStamped()
        msg.header.frame_id = "odom"
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.pose.position.x, msg.pose.position.y = float(x), float(y)
        msg.pose.orientation.z, msg.pose.orientation.w = math.sin(theta / 2), math.cos(theta / 2)
        self.assertTrue(self.spin_until(lambda: self.goal_pub.get_subscription_count() > 0, 10.0))
        self.goal_pub.publish(msg)

    def cancel_controller(self):
        self.assertTrue(self.cancel.wait_for_service(timeout_sec=10.0))
        future = self.cancel.call_async(Trigger.Request())
        rclpy.spin_until_future_complete(self.node, future, timeout_sec=5.0)
        # spin_until_future_complete returns silently on timeout; result() is then None.
        self.assertTrue(future.done(), "controller/cancel did not answer within 5 s")
        self.assertTrue(future.result().success)

    def test_1_goal_is_reached_within_1cm_and_1deg(self):
        self.assertTrue(self.spin_until(lambda: self.odom is not None, 15.0), "no odometry")
        self.send_goal(*GOAL)

        def at_goal():
            x, y, th = self.pose()
            dth = math.remainder(th - GOAL[2], 2 * math.pi)
            return (
                math.hypot(x - GOAL[0], y - GOAL[1]) <= POSITION_TOL_M
                and abs(dth) <= HEADING_TOL_RAD
            )

        self.assertTrue(self.spin_until(at_goal, GOAL_DEADLINE_S), f"ended at {self.pose()}")

    def test_2_nan_goal_causes_no_motion(self):
        self.cancel_controller()
        self.spin_until(lambda: False, 1.0)  # let the base settle
        before = self.pose()
        self.send_goal(math.nan, 0.0, 0.0)
        self.spin_until(lambda: False, 2.0)
        after = self.pose()
        self.assertLess(math.hypot(after[0] - before[0], after[1] - before[1]), 0.005)

    def test_3_silence_stops_the_wheels(self):
        self.cancel_controller()
        msg = Float64MultiArray(data=[5.0, 5.0, 5.0])
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            self.wheel_pub.publish(msg)
            rclpy.spin_once(self.node, timeout_sec=0.05)
        self.assertGreater(max(abs(v) for v in self.joints.velocity), 4.0, "wheels never spun")
        silent_since = time.monotonic()

        def stopped():
            return self.joints is not None and max(abs(v) for v in self.joints.velocity) < (
                STOPPED_RAD_S
            )

        # timeout + motor lag (≈5τ = 0.25 s) + speed window (0.1 s) + margin
        self.assertTrue(self.spin_until(stopped, COMMAND_TIMEOUT_S + 1.0))
        self.assertGreater(time.monotonic() - silent_since, COMMAND_TIMEOUT_S * 0.8)


@post_shutdown_test()
@NEEDS_ROS
class TestShutdown(unittest.TestCase):
    def test_nodes_exit_cleanly(self, proc_info):
        launch_testing.asserts.assertExitCodes(proc_info)
