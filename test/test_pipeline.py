"""The ROS data path without rclpy: sim_driver → odom → controller → wheel_commands → sim_driver.

Each stage is the code the nodes run (parameter defaults, conversions, supervision, core), and
every message crosses a CDR round trip of its real Jazzy type, as it would through DDS. This is
the launch test's scenario (test_launch_bringup.py) on a fake clock, so it runs here.
"""

from __future__ import annotations

import math

import pytest
from jazzy_types import kit, over_dds

from omni_base.command_watchdog import CommandWatchdog
from omni_base.control import PoseController
from omni_base.kinematics import Pose2D
from omni_base.nodes.plumbing import conversions as cv
from omni_base.nodes.plumbing import parameter_spec as ps
from omni_base.odometry import WheelOdometry
from omni_base.sim.simulation import make_plant
from omni_base.supervision import ControllerSupervisor, SupervisorConfig

NS = 1_000_000_000


class Bringup:
    """controller + sim_driver as bringup.launch.py starts them, with their default parameters."""

    def __init__(self) -> None:
        ctl = ps.defaults(ps.CONTROLLER_NODE_PARAMS)
        sim = ps.defaults(ps.SIM_DRIVER_NODE_PARAMS)
        geometry = ps.geometry_from_values(sim)
        assert geometry == ps.geometry_from_values(ctl)  # one geometry for both (the /** section)
        self.frames = ps.frames_from_values(sim)
        self.covariance = ps.covariance_from_values(sim)
        self.period_s = 1.0 / sim["rate_hz"]
        self.plant = make_plant(
            sim["plant"], geometry, Pose2D(0, 0, 0), ps.plant_config_from_values(sim)
        )
        self.odometry = WheelOdometry(
            geometry, ps.encoder_from_values(sim), sim["velocity_window_s"]
        )
        self.watchdog = CommandWatchdog(geometry.n_wheels, sim["command_timeout_s"])
        self.supervisor = ControllerSupervisor(
            PoseController(geometry, ps.controller_config_from_values(ctl)),
            SupervisorConfig(ctl["odom_timeout_s"], ctl["cmd_vel_timeout_s"]),
        )
        self.n = geometry.n_wheels
        self.t_s = 0.0
        self.last_odom = None

    def publish_wheel_commands(self, speeds) -> None:
        msg = over_dds(cv.build_wheel_commands(kit(), speeds))
        self.watchdog.on_command(cv.wheel_speeds_from_command(msg.data, self.n), self.t_s)

    def publish_goal(self, x: float, y: float, theta: float) -> None:
        msg = over_dds(cv.build_pose_stamped(kit(), self.t_s, "odom", Pose2D(x, y, theta)))
        d = self.supervisor.on_goal(cv.goal_from_pose_stamped(msg, self.frames.odom), self.t_s)
        if d.wheel_speeds_rad_s is not None:
            self.publish_wheel_commands(d.wheel_speeds_rad_s)

    def run(self, duration_s: float, controller_running: bool = True) -> None:
        """sim_driver's timer at rate_hz; the controller reacts to each odometry message."""
        for _ in range(round(duration_s / self.period_s)):
            speeds, _ = self.watchdog.command(self.t_s)
            self.plant.step(speeds, self.period_s)
            self.t_s += self.period_s
            estimate = self.odometry.update(self.t_s, self.plant.encoder_counts)
            odom = over_dds(
                cv.build_odometry(
                    kit(),
                    self.t_s,
                    estimate.pose,
                    estimate.body_twist,
                    self.frames,
                    self.covariance,
                )
            )
            self.last_odom = odom
            if not controller_running:
                continue
            sample = cv.odometry_from_msg(odom, self.frames.odom)
            d = self.supervisor.on_odometry(sample.stamp_ns, sample.pose, self.t_s)
            if d.wheel_speeds_rad_s is not None:
                self.publish_wheel_commands(d.wheel_speeds_rad_s)
            if round(self.t_s / self.period_s) % 2 == 0:  # the controller's watchdog timer
                w = self.supervisor.on_watchdog(self.t_s)
                if w.wheel_speeds_rad_s is not None:
                    self.publish_wheel_commands(w.wheel_speeds_rad_s)

    def odom_pose(self) -> tuple[float, float, float]:
        p = self.last_odom.pose.pose
        return p.position.x, p.position.y, cv.orientation_to_yaw(p.orientation)


def test_a_goal_from_the_cli_is_reached_within_1cm_and_1deg():
    base = Bringup()
    base.run(1.0)
    goal = (1.0, 0.5, math.radians(90.0))
    base.publish_goal(*goal)
    reached_at = None
    for _ in range(400):  # 40 s at most, checked every 0.1 s as the launch test polls
        base.run(0.1)
        x, y, th = base.odom_pose()
        if math.hypot(x - goal[0], y - goal[1]) <= 0.01 and abs(
            math.remainder(th - goal[2], 2 * math.pi)
        ) <= math.radians(1.0):
            reached_at = base.t_s
            break
    assert reached_at is not None, f"ended at {base.odom_pose()}"
    assert reached_at < 10.0, reached_at
    # The true pose (ground truth) agrees with odometry to within the encoder drift.
    truth = base.plant.pose
    assert math.hypot(truth.x - goal[0], truth.y - goal[1]) < 0.03


def test_a_nan_goal_is_rejected_and_causes_no_motion():
    base = Bringup()
    base.run(1.0)
    with pytest.raises(ValueError, match="finite"):
        base.publish_goal(math.nan, 0.0, 0.0)  # the controller logs this and publishes nothing
    before = base.plant.pose
    base.run(2.0)
    after = base.plant.pose
    # Zero commands on wheels at rest: no ripple, no creep.
    assert math.hypot(after.x - before.x, after.y - before.y) < 1e-4
    assert abs(after.theta - before.theta) < math.radians(0.01)
    assert base.supervisor.mode.value == "idle"


def test_an_idle_bringup_base_and_its_odometry_stay_still_for_10_s():
    """No target, zero wheel commands: odometry and true pose change < 0.1 mm, 0.01°."""
    base = Bringup()
    base.run(0.1)
    odom_before, true_before = base.odom_pose(), base.plant.pose
    base.run(10.0)
    odom_after, true_after = base.odom_pose(), base.plant.pose
    assert math.dist(odom_after[:2], odom_before[:2]) < 1e-4
    assert math.dist(true_after[:2], true_before[:2]) < 1e-4
    assert abs(math.remainder(odom_after[2] - odom_before[2], 2 * math.pi)) < math.radians(0.01)
    assert abs(true_after.theta - true_before.theta) < math.radians(0.01)


def test_silence_stops_the_wheels_within_the_command_timeout():
    base = Bringup()
    base.publish_wheel_commands((5.0, 5.0, 5.0))
    base.run(0.4, controller_running=False)
    assert min(base.plant.wheel_speeds_rad_s) > 4.0
    t_silent = base.t_s - 0.4
    base.run(1.0, controller_running=False)
    # command_timeout_s = 0.5 s, then the motor lag (τ = 50 ms) brings the wheels down.
    assert max(abs(w) for w in base.plant.wheel_speeds_rad_s) < 0.15
    assert base.t_s - t_silent >= 0.5
