"""launch_testing on Jazzy (``colcon test``): the bringup's controller serves Nav2's actions.

Each case skips where rclpy, launch_testing or nav2_msgs is missing. Behaviour, not existence:
1. navigate_to_pose to (1.0 m, 0.5 m, 90°) succeeds with feedback, odometry within 1 cm / 1°;
2. a cancel from another client stops the wheels: after the first zero command that follows the
   accepted cancel no wheel command is non-zero, and the action ends CANCELED;
3. follow_path on a short path succeeds at its end;
4. the sim driver's e-stop aborts a running action with NO_VALID_CONTROL and zero wheels.
"""

import importlib.util
import math
import os
import time
import unittest

import pytest

from omni_base import action_goals as ag
from omni_base.nodes.plumbing.conversions import orientation_to_yaw

HAVE_ROS = all(
    importlib.util.find_spec(name) is not None
    for name in ("rclpy", "launch_testing", "launch", "nav2_msgs")
)
NEEDS_ROS = unittest.skipUnless(HAVE_ROS, "needs ROS 2 Jazzy with launch_testing and nav2_msgs")

if HAVE_ROS:
    import launch
    import launch_testing.actions
    import launch_testing.asserts
    import rclpy
    from action_msgs.msg import GoalStatus
    from ament_index_python.packages import get_package_share_directory
    from geometry_msgs.msg import PoseStamped
    from launch.actions import IncludeLaunchDescription
    from launch.launch_description_sources import PythonLaunchDescriptionSource
    from nav2_msgs.action import FollowPath, NavigateToPose
    from nav_msgs.msg import Odometry
    from rclpy.action import ActionClient
    from std_msgs.msg import Float64MultiArray
    from std_srvs.srv import SetBool

    post_shutdown_test = launch_testing.post_shutdown_test
else:

    def post_shutdown_test():
        return lambda cls: cls


GOAL = (1.0, 0.5, math.radians(90.0))
POSITION_TOL_M = 0.01
HEADING_TOL_RAD = math.radians(1.0)
DEADLINE_S = 40.0  # generous: a loaded 2-core machine
FIRST_ZERO_S = 0.5  # from the cancel request to the zero command (generous: a loaded host)


@pytest.mark.launch_test
def generate_test_description():
    bringup = os.path.join(get_package_share_directory("omni_base"), "launch", "bringup.launch.py")
    return launch.LaunchDescription(
        [
            IncludeLaunchDescription(
                PythonLaunchDescriptionSource(bringup),
                launch_arguments={"robot_description": "false"}.items(),
            ),
            launch_testing.actions.ReadyToTest(),
        ]
    )


@NEEDS_ROS
class TestActions(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rclpy.init()
        cls.node = rclpy.create_node("test_actions")
        cls.odom = None
        cls.commands = []  # (monotonic arrival, speeds)
        cls.node.create_subscription(Odometry, "odom", lambda m: setattr(cls, "odom", m), 10)
        cls.node.create_subscription(
            Float64MultiArray,
            "wheel_commands",
            lambda m: cls.commands.append((time.monotonic(), tuple(m.data))),
            10,
        )
        cls.navigate = ActionClient(cls.node, NavigateToPose, ag.NAVIGATE_TO_POSE)
        cls.follow = ActionClient(cls.node, FollowPath, ag.FOLLOW_PATH)
        cls.estop = cls.node.create_client(SetBool, "sim_driver/estop")

    @classmethod
    def tearDownClass(cls):
        cls.navigate.destroy()
        cls.follow.destroy()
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

    def pose_goal(self, x, y, theta):
        goal = NavigateToPose.Goal()
        goal.pose = PoseStamped()
        goal.pose.header.frame_id = "odom"
        goal.pose.pose.position.x, goal.pose.pose.position.y = float(x), float(y)
        goal.pose.pose.orientation.z = math.sin(theta / 2)
        goal.pose.pose.orientation.w = math.cos(theta / 2)
        return goal

    def send(self, client, goal, feedback=None):
        self.assertTrue(self.spin_until(lambda: self.odom is not None, 15.0), "no odometry")
        self.assertTrue(client.wait_for_server(timeout_sec=15.0), "no action server")
        future = client.send_goal_async(goal, feedback_callback=feedback)
        self.assertTrue(self.spin_until(future.done, 10.0))
        handle = future.result()
        self.assertTrue(handle.accepted)
        return handle

    def result(self, handle, timeout_s=DEADLINE_S):
        future = handle.get_result_async()
        self.assertTrue(self.spin_until(future.done, timeout_s), "no result")
        return future.result()

    def moving(self):
        return self.commands and max(map(abs, self.commands[-1][1])) > 1e-9

    def test_1_navigate_to_pose_reaches_the_goal_with_feedback(self):
        feedback = []
        handle = self.send(self.navigate, self.pose_goal(*GOAL), feedback.append)
        wrapped = self.result(handle)
        self.assertEqual(wrapped.status, GoalStatus.STATUS_SUCCEEDED, wrapped.result.error_msg)
        self.assertGreater(len(feedback), 3)
        self.assertGreater(feedback[0].feedback.distance_remaining, 0.5)
        x, y, th = self.pose()
        self.assertLessEqual(math.hypot(x - GOAL[0], y - GOAL[1]), POSITION_TOL_M)
        self.assertLessEqual(abs(math.remainder(th - GOAL[2], 2 * math.pi)), HEADING_TOL_RAD)

    def test_2_a_cancel_stops_the_wheels(self):
        handle = self.send(self.navigate, self.pose_goal(-1.0, 0.0, 0.0))
        self.assertTrue(self.spin_until(self.moving, 10.0), "the base never moved")
        # The zero is published in the cancel callback, before the answer: it may arrive
        # first, so what follows is counted from the request.
        requested_at = time.monotonic()
        cancel = handle.cancel_goal_async()
        self.assertTrue(self.spin_until(cancel.done, 10.0))
        self.assertEqual(len(cancel.result().goals_canceling), 1)
        self.spin_until(lambda: False, 1.0)  # one second of what follows
        after = [(t, c) for t, c in self.commands if t >= requested_at]
        zeros = [i for i, (_, c) in enumerate(after) if max(map(abs, c)) == 0.0]
        self.assertTrue(zeros, "no zero command after the cancel")
        self.assertLess(after[zeros[0]][0] - requested_at, FIRST_ZERO_S)
        self.assertFalse([c for _, c in after[zeros[0] :] if max(map(abs, c)) != 0.0])
        self.assertEqual(self.result(handle, 10.0).status, GoalStatus.STATUS_CANCELED)

    def test_3_follow_path_succeeds_at_its_end(self):
        x0, y0, _ = self.pose()
        goal = FollowPath.Goal()
        goal.path.header.frame_id = "odom"
        for dx, dy in ((0.0, 0.0), (0.2, 0.0), (0.2, 0.2)):
            pose = PoseStamped()
            pose.header.frame_id = "odom"
            pose.pose.position.x, pose.pose.position.y = x0 + dx, y0 + dy
            pose.pose.orientation.w = 1.0
            goal.path.poses.append(pose)
        wrapped = self.result(self.send(self.follow, goal))
        self.assertEqual(wrapped.status, GoalStatus.STATUS_SUCCEEDED, wrapped.result.error_msg)
        x, y, _ = self.pose()
        self.assertLessEqual(math.hypot(x - x0 - 0.2, y - y0 - 0.2), POSITION_TOL_M)

    def test_4_the_estop_aborts_a_running_action(self):
        handle = self.send(self.navigate, self.pose_goal(0.0, 0.0, 0.0))
        self.assertTrue(self.estop.wait_for_service(timeout_sec=10.0))
        try:
            request = SetBool.Request(data=True)
            future = self.estop.call_async(request)
            self.assertTrue(self.spin_until(future.done, 10.0))
            wrapped = self.result(handle, 10.0)
            self.assertEqual(wrapped.status, GoalStatus.STATUS_ABORTED)
            self.assertEqual(wrapped.result.error_code, ag.NO_VALID_CONTROL)
            self.assertTrue(self.spin_until(lambda: not self.moving(), 2.0))
        finally:
            release = self.estop.call_async(SetBool.Request(data=False))
            self.spin_until(release.done, 10.0)


@post_shutdown_test()
@NEEDS_ROS
class TestShutdown(unittest.TestCase):
    def test_nodes_exit_cleanly(self, proc_info):
        launch_testing.asserts.assertExitCodes(proc_info)
