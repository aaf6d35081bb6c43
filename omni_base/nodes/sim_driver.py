"""sim_driver node: the core's plant behind the same topics as the hardware driver.

wheel_commands in; at ``rate_hz`` the plant (``plant``: ideal, realistic or dynamic) steps, its
encoder counts go through the core's ``WheelOdometry`` and ``OdometryOutput`` publishes odom, /tf
and joint_states (exactly what the hardware driver publishes). A simulated gyro
(``omni_base.sim.imu_model``: the plant's true yaw rate with the part's offset, walk, noise and
16-bit output) feeds the core's ``GyroOdometry`` and the ``imu`` topic, so
``odometry_heading_source: gyro`` works here as on a board with a gyro. ``~/ground_truth``
carries the plant's true pose for evaluation.
Commands older than ``command_timeout_s`` (on the node clock or on a steady one) stop the wheels
(``CommandWatchdog``). The hardware driver's safety endpoints exist here too (``~/estop``,
``estop_state``, ``~/reset_odometry``, ``~/set_pose``), so the whole flow can be rehearsed.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray

from omni_base.angles import wrap_angle
from omni_base.command_watchdog import CommandWatchdog
from omni_base.gyro_odometry import GYRO, GyroOdometry
from omni_base.kinematics import Pose2D
from omni_base.nodes.plumbing import conversions as cv
from omni_base.nodes.plumbing import topics
from omni_base.nodes.plumbing.heading_parameters import (
    sim_heading_config_from_values,
    sim_imu_config_from_values,
)
from omni_base.nodes.plumbing.odometry_output import OdometryOutput
from omni_base.nodes.plumbing.parameter_spec import (
    SIM_DRIVER_NODE_PARAMS,
    encoder_from_values,
    frames_from_values,
    geometry_from_values,
    initial_pose_from_values,
    plant_config_from_values,
)
from omni_base.nodes.plumbing.parameters import LiveParameters
from omni_base.nodes.plumbing.qos import overridable, profile
from omni_base.nodes.plumbing.ros_messages import rclpy_kit
from omni_base.nodes.plumbing.runtime import fail_safe, spin_node
from omni_base.nodes.plumbing.safety_endpoints import SafetyEndpoints
from omni_base.nodes.plumbing.usage import node_usage
from omni_base.odometry import WheelOdometry
from omni_base.sim.imu_model import SimulatedImu
from omni_base.sim.simulation import make_plant

CLOCK_CHECK_S = 2.0  # how long use_sim_time may wait for a /clock before the driver says so


def validate_sim_driver_values(values: Mapping[str, Any]) -> None:
    geometry = geometry_from_values(values)
    encoder_from_values(values)
    plant_config_from_values(values)
    initial_pose_from_values(values)
    sim_heading_config_from_values(values)
    sim_imu_config_from_values(values)
    OdometryOutput.validate(values, geometry.n_wheels)


class SimDriverNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("sim_driver", **kwargs)
        self._params = LiveParameters(
            self, SIM_DRIVER_NODE_PARAMS, validate_sim_driver_values, self._apply_parameters
        )
        values = self._params.values
        geometry = geometry_from_values(values)
        self._n = geometry.n_wheels
        pose = initial_pose_from_values(values)
        self._plant = make_plant(
            str(values["plant"]), geometry, pose, plant_config_from_values(values)
        )
        # Odometry starts at the plant's initial pose, as a real base's odometry starts where
        # it was switched on.
        self._odometry = WheelOdometry(
            geometry, encoder_from_values(values), float(values["velocity_window_s"]), pose
        )
        self._heading = GyroOdometry(
            geometry, encoder_from_values(values), sim_heading_config_from_values(values), pose
        )
        self._imu = SimulatedImu(sim_imu_config_from_values(values))
        self._watchdog = CommandWatchdog(self._n, float(values["command_timeout_s"]))
        self._output = OdometryOutput(self, values, self._n)
        self._frames = frames_from_values(values)
        self._kit = rclpy_kit()
        self._period_s = 1.0 / float(values["rate_hz"])
        self._last_step_s: float | None = None

        self.create_subscription(
            Float64MultiArray,
            topics.WHEEL_COMMANDS,
            self._on_wheel_commands,
            profile(topics.COMMAND_QOS),
            qos_overriding_options=overridable(),
        )
        self._truth_pub = self.create_publisher(
            Odometry, topics.GROUND_TRUTH, profile(topics.STATE_QOS)
        )
        self._safety = SafetyEndpoints(self, self._frames.odom, self._set_estop, self._set_pose)
        self.create_timer(self._period_s, self._on_timer)
        # With use_sim_time the plant steps on /clock; say so when none arrives (steady timer:
        # the ROS clock is the one standing still).
        self._clock_check = self.create_timer(
            CLOCK_CHECK_S, self._on_clock_check, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )
        self.get_logger().info(
            f"sim_driver ready: {values['plant']} plant at {values['rate_hz']:.0f} Hz, "
            f"command timeout {values['command_timeout_s']:.2f} s"
        )

    def _now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    @fail_safe
    def _on_wheel_commands(self, msg: Float64MultiArray) -> None:
        try:
            speeds = cv.wheel_speeds_from_command(msg.data, self._n)
        except ValueError as exc:
            # Garbage is no reason to keep the previous command: stop, as the hardware does.
            self._watchdog.on_command((0.0,) * self._n, self._now_s(), time.monotonic())
            self.get_logger().warning(
                f"wheel_commands rejected: {exc}; wheels stopped", throttle_duration_sec=1.0
            )
            return
        if self._safety.engaged:
            return  # the e-stop latches zero until released, whatever the commands say
        self._watchdog.on_command(speeds, self._now_s(), time.monotonic())

    def _set_estop(self, engaged: bool) -> None:
        if engaged:
            self._watchdog.drop_command()

    def _set_pose(self, pose: Pose2D) -> None:
        self._odometry.reset(pose)
        self._heading.reset(pose)

    @fail_safe
    def _on_timer(self) -> None:
        self._step(self._now_s())

    @fail_safe
    def _on_clock_check(self) -> None:
        if self._now_s() > 0.0:
            self._clock_check.cancel()
            return
        self.get_logger().warning(
            "use_sim_time is true but no /clock has arrived: the simulation waits for it and "
            "publishes no odometry (start the clock, or use_sim_time:=false)",
            throttle_duration_sec=30.0,
        )

    def _fail_safe(self) -> None:
        """After an unexpected error: the simulated motors get a zero command."""
        self._watchdog.on_command((0.0,) * self._n, self._now_s(), time.monotonic())

    def _step(self, now_s: float) -> None:
        last = self._last_step_s
        if last is not None and now_s < last - self._period_s:
            # The clock went back (a simulation or bag reset): go on from here on the new
            # timeline (the controller sees its odometry stamps jump back and drops its target)
            # instead of waiting, silent, until the clock passes its old maximum.
            self.get_logger().warning(
                f"clock went back from {last:.3f} s to {now_s:.3f} s: odometry continues from "
                "the same pose on the new timeline"
            )
            self._odometry.restart_timeline(now_s)
            self._heading.restart_timeline(now_s)
            self._imu.restart(now_s, self._plant.pose)
            self._last_step_s = now_s
            return
        if last is not None and now_s <= last:
            return  # the clock did not advance (e.g. paused sim time): nothing to integrate
        self._last_step_s = now_s
        speeds, log = self._watchdog.command(now_s, time.monotonic())
        if log is not None and log.level == "info":
            self.get_logger().info(log.text)
        elif log is not None:
            self.get_logger().warning(log.text)
        if last is not None:
            # A late timer integrates the real elapsed time, capped so a long stall is no jump.
            self._plant.step(speeds, min(now_s - last, 5.0 * self._period_s))
        sample = self._imu.sample(now_s, self._plant.pose, self._plant.body_twist)
        if sample is not None:
            self._output.publish_imu(self._heading.add_imu(sample), now_s)
        estimate = self._odometry.update(now_s, self._plant.encoder_counts)
        aided = self._heading.update(estimate, commanded=any(v != 0.0 for v in speeds))
        for episode in aided.ended:
            self.get_logger().info(episode.describe(), throttle_duration_sec=1.0)
        if self._heading.heading_source == GYRO:
            self._output.publish(aided.odometry, aided)
        else:
            self._output.publish(estimate)
        truth = self._plant.pose
        self._truth_pub.publish(
            cv.build_odometry(
                self._kit,
                now_s,
                Pose2D(truth.x, truth.y, wrap_angle(truth.theta)),
                self._plant.body_twist,
                self._frames,
                cv.OdometryCovariance((0.0,) * 6, (0.0,) * 6),
            )
        )

    def _apply_parameters(self, values: Mapping[str, Any], changed: frozenset[str]) -> None:
        """command_timeout_s, the odometry output (covariance, joint names, tf) and
        odometry_heading_source apply live."""
        self._watchdog.set_timeout(float(values["command_timeout_s"]))
        self._output.configure(values)
        if "odometry_heading_source" in changed:
            self._heading.set_heading_source(str(values["odometry_heading_source"]))


def main(args: list[str] | None = None) -> None:
    spin_node(
        SimDriverNode, args, usage=lambda: node_usage("sim_driver", __doc__, SIM_DRIVER_NODE_PARAMS)
    )


if __name__ == "__main__":
    main()
