"""driver node: the real base (serial board or DA card) behind the same topics as sim_driver.

wheel_commands in → ``BaseDriver`` (host watchdog, speed limit, e-stop) → backend; encoder samples
→ ``WheelOdometry`` → ``OdometryOutput`` (odom, /tf, joint_states, exactly as sim_driver). A
board that sends IMU samples (the protocol's IMU message) feeds ``GyroOdometry`` (``imu`` topic,
and the heading with ``odometry_heading_source: gyro``); without them the output is the wheels'
as before.
``/diagnostics`` at 1 Hz: connection, loop rate, frame error rate, last board fault, supply;
``battery_state`` (sensor_msgs/BatteryState) with it: the board's supply voltage (serial).

Services: ``~/estop`` (std_srvs/SetBool: true latches zero output, false releases it and
clears a latched wired e-stop of the board once its loop is closed; ``estop_state`` is true
while either holds the base),
``~/reset_odometry`` (std_srvs/Trigger: pose to the origin); topic ``~/set_pose``
(geometry_msgs/PoseStamped in the odom frame) sets the odometry pose.

The timer callback only polls (non-blocking reads and writes); nothing in a callback waits.
The timers run on a steady clock and intervals (command age, link timeouts, encoder sample times)
are measured on ``time.monotonic()``, so a step of the ROS clock neither stalls the loop, holds a
stale command nor drops the link; odometry is stamped on the node clock.
While the link is down no odometry is published, so the controller's odom timeout stops it.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import BatteryState
from std_msgs.msg import Float64MultiArray

from omni_base.drivers.base_driver import ERROR, OK, WARN, BaseDriver
from omni_base.drivers.daq_backend import DaqBackend, DaqDeviceError
from omni_base.drivers.serial_backend import SerialBackend
from omni_base.nodes.plumbing import conversions as cv
from omni_base.nodes.plumbing import topics
from omni_base.nodes.plumbing.driver_parameters import (
    DRIVER_NODE_PARAMS,
    backend_from_values,
    check_backend_values,
    daq_config_from_values,
    driver_config_from_values,
    serial_config_from_values,
)
from omni_base.nodes.plumbing.heading_parameters import heading_config_from_values
from omni_base.nodes.plumbing.odometry_output import OdometryOutput
from omni_base.nodes.plumbing.parameter_spec import (
    encoder_from_values,
    frames_from_values,
    geometry_from_values,
)
from omni_base.nodes.plumbing.parameters import LiveParameters
from omni_base.nodes.plumbing.qos import overridable, profile
from omni_base.nodes.plumbing.ros_messages import rclpy_kit
from omni_base.nodes.plumbing.runtime import (
    CONFIG_ERRORS,
    fail_safe,
    naming_config_errors,
    spin_node,
)
from omni_base.nodes.plumbing.safety_endpoints import SafetyEndpoints
from omni_base.nodes.plumbing.usage import node_usage

DIAGNOSTICS = topics.DIAGNOSTICS
_LEVELS = {OK: DiagnosticStatus.OK, WARN: DiagnosticStatus.WARN, ERROR: DiagnosticStatus.ERROR}


def validate_driver_values(values: Mapping[str, Any]) -> None:
    geometry = geometry_from_values(values)
    encoder_from_values(values)
    driver_config_from_values(values)
    heading_config_from_values(values)
    OdometryOutput.validate(values, geometry.n_wheels)
    check_backend_values(values)  # backend config and cross-field rules, also on live sets


class DriverNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("driver", **kwargs)
        self._params = LiveParameters(
            self, DRIVER_NODE_PARAMS, validate_driver_values, self._apply_parameters
        )
        values = self._params.values
        geometry = geometry_from_values(values)
        self._n = geometry.n_wheels
        self._frames = frames_from_values(values)
        log = self.get_logger()
        if backend_from_values(values) == "serial":
            backend = SerialBackend(serial_config_from_values(values), log=self._log_link_event)
            hardware_id = str(values["serial.port"])
        else:
            daq = DaqBackend(daq_config_from_values(values))
            with naming_config_errors(self, (DaqDeviceError,)):
                daq.open()  # raises DaqDeviceError naming the parameter: the node does not start
            backend = daq
            hardware_id = str(values["daq.port_device"])
        self._hardware_id = hardware_id
        self._driver = BaseDriver(
            backend,
            geometry,
            encoder_from_values(values),
            driver_config_from_values(values),
            heading=heading_config_from_values(values),
        )
        self._output = OdometryOutput(self, values, self._n)
        self.create_subscription(
            Float64MultiArray,
            topics.WHEEL_COMMANDS,
            self._on_wheel_commands,
            profile(topics.COMMAND_QOS),
            qos_overriding_options=overridable(),
        )
        self._diag_pub = self.create_publisher(
            DiagnosticArray, DIAGNOSTICS, profile(topics.STATE_QOS)
        )
        self._battery_pub = self.create_publisher(
            BatteryState, topics.BATTERY_STATE, profile(topics.STATE_QOS)
        )
        self._safety = SafetyEndpoints(
            self,
            self._frames.odom,
            self._driver.set_estop,
            self._driver.reset_odometry,
            estop_engaged=lambda: self._driver.estop_engaged,
        )
        # Timers on a steady clock: node-clock timers (rclpy's default) stall after the system
        # clock steps back, and then nothing polls the backend or expires a stale command (the
        # DA card would hold its output). rcl only re-arms timers on /clock jumps, not on these.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0 / float(values["rate_hz"]), self._on_timer, clock=steady)
        self.create_timer(float(values["diagnostics_period_s"]), self._on_diagnostics, clock=steady)
        log.info(
            f"driver ready: {backend.name} backend on {hardware_id} at {values['rate_hz']:.0f} Hz, "
            f"command timeout {values['command_timeout_s']:.2f} s"
        )

    def _now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    # --- callbacks -----------------------------------------------------------------------------
    @fail_safe
    def _on_wheel_commands(self, msg: Float64MultiArray) -> None:
        now_s, mono_s = self._now_s(), time.monotonic()
        try:
            speeds = cv.wheel_speeds_from_command(msg.data, self._n)
        except ValueError as exc:
            self._driver.set_wheel_command((0.0,) * self._n, now_s, mono_s)
            self.get_logger().warning(
                f"wheel_commands rejected: {exc}; wheels stopped", throttle_duration_sec=1.0
            )
            return
        reason = self._driver.set_wheel_command(speeds, now_s, mono_s)
        if reason is not None:
            self.get_logger().warning(reason, throttle_duration_sec=1.0)

    @fail_safe
    def _on_timer(self) -> None:
        estimate = self._driver.update(self._now_s(), time.monotonic())
        silent, self._driver.last_warning = self._driver.last_warning, None
        if silent is not None:  # the host watchdog: an idle controller is silent by design
            self.get_logger().info(silent)
        tripped, self._driver.estop_event = self._driver.estop_event, None
        if tripped is not None:  # the board's wired e-stop: a fault
            self.get_logger().warning(tripped)
        # estop_state follows the wired e-stop too (the controller drops its target on true).
        self._safety.publish_state(self._driver.estop_engaged)
        for reading in self._driver.take_imu_readings():
            self._output.publish_imu(reading, reading.t_s)
        for episode in self._driver.take_slip_episodes():
            self.get_logger().info(episode.describe(), throttle_duration_sec=1.0)
        if estimate is not None:
            # Without IMU samples (or with the wheels as heading source) this is the wheels'
            # estimate and None: odom with the parameters' covariance, as before the gyro.
            published, aided = self._driver.odometry_output()
            self._output.publish(published, aided)

    @fail_safe
    def _on_diagnostics(self) -> None:
        diag = self._driver.diagnostics(self._now_s(), time.monotonic())
        status = DiagnosticStatus(
            level=_LEVELS[diag.level],
            # Fully qualified: namespaced bases (/robot1/driver, /robot2/driver) share /diagnostics.
            name=f"{self.get_fully_qualified_name()}: {diag.values['backend']} motor link",
            message=diag.message,
            hardware_id=self._hardware_id,
            values=[KeyValue(key=k, value=v) for k, v in diag.values.items()],
        )
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(msg)
        if self._driver.backend.name == "serial":  # the board's supply (protocol v1.2)
            battery = cv.build_battery_state(
                rclpy_kit(),
                self._now_s(),
                self._driver.supply_v,
                self._driver.undervoltage,
                self._frames.base,
            )
            self._battery_pub.publish(battery)

    def _log_link_event(self, text: str) -> None:
        # The backend reports link events as text: a (re)connection or output flowing again is
        # the normal case; everything else it reports (cannot open, link lost, handshake
        # refused, a reboot, output not draining) is a fault.
        if (
            text.startswith(("connected on", "serial output to")) and text.endswith(("again", ")"))
        ) or text.startswith(("connected on", "board velocity-loop gains set")):
            self.get_logger().info(text)
        else:
            self.get_logger().warning(text)

    def _fail_safe(self) -> None:
        """After an unexpected error: zero written to the motors now, held until fresh commands."""
        self._driver.stop_now(self._now_s(), time.monotonic())

    def _apply_parameters(self, values: Mapping[str, Any], changed: frozenset[str]) -> None:
        """command_timeout_s, max_wheel_speed_rad_s, the odometry output and
        odometry_heading_source apply live."""
        self._driver.set_command_timeout(float(values["command_timeout_s"]))
        self._driver.set_max_wheel_speed(float(values["max_wheel_speed_rad_s"]))
        self._output.configure(values)
        if "odometry_heading_source" in changed:
            self._driver.heading.set_heading_source(str(values["odometry_heading_source"]))

    def destroy_node(self) -> None:
        try:
            self._driver.close()  # zero output, STOP to the board, release the device
        finally:
            super().destroy_node()  # also when the DA card's closing write fails


def main(args: list[str] | None = None) -> None:
    # A configuration problem found at start-up: one line naming the parameter, exit code 1.
    spin_node(
        DriverNode,
        args,
        config_errors=(*CONFIG_ERRORS, DaqDeviceError),  # a missing /dev/port, named
        usage=lambda: node_usage("driver", __doc__, DRIVER_NODE_PARAMS),
    )


if __name__ == "__main__":
    main()
