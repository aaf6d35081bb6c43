"""The hardware driver's gyro path: BaseDriver + SerialBackend over a real pty to the board
emulator, in lock-step on a fake clock (as test_serial_driver.py). Without IMU samples the
driver's output is exactly the wheels' odometry whatever the heading source; with them (handed
in per sample, or polled from a backend that has ``poll_imu``) the heading is the gyro's."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from omni_base.angles import wrap_angle
from omni_base.drivers.backend import ImuSource
from omni_base.drivers.base_driver import BaseDriver, DriverConfig
from omni_base.drivers.emulator_board import BoardEmulator
from omni_base.drivers.emulator_config import EmulatorConfig
from omni_base.drivers.serial_backend import SerialBackend
from omni_base.drivers.serial_config import SerialConfig
from omni_base.gyro import ImuSample
from omni_base.gyro_odometry import GYRO, WHEELS, GyroOdometryConfig
from omni_base.kinematics import BaseGeometry
from omni_base.sim.simulation import PlantConfig

DT_S = 0.005
GEOMETRY = BaseGeometry()
TURNING = (3.0, 3.0, 3.0)  # on the spot, 0.65 rad/s


class GyroBackend(SerialBackend):
    """The serial backend with the IMU samples a gyro board would send, queued by the test."""

    def __init__(self, config: SerialConfig) -> None:
        super().__init__(config)
        self.queue: list[ImuSample] = []

    def poll_imu(self, now_s: float) -> list[ImuSample]:
        out, self.queue = self.queue, []
        return out


class Rig:
    def __init__(self, tmp_path: Path, heading, slip_std=0.0, backend_type=SerialBackend):
        plant = PlantConfig(wheel_speed_noise_std=0.0, slip_std=slip_std, seed=4)
        self.board = BoardEmulator(EmulatorConfig(GEOMETRY, plant), link_path=str(tmp_path / "b"))
        self.backend = backend_type(SerialConfig(port=self.board.port_path))
        self.driver = BaseDriver(
            self.backend, GEOMETRY, config=DriverConfig(max_wheel_speed_rad_s=20.0), heading=heading
        )
        self.t_s = 0.0
        self._last_theta = self.board.pose.theta

    def step(self, command, imu: str | None = None) -> None:
        """One 5 ms tick; imu: "direct" (add_imu_sample), "polled" (the backend's queue)."""
        self.t_s += DT_S
        self.driver.set_wheel_command(command, self.t_s)
        self.board.step(self.t_s)
        theta = self.board.pose.theta
        if imu is not None:  # a perfect gyro on the board: its true mean yaw rate
            sample = ImuSample(self.t_s, yaw_rate_rad_s=(theta - self._last_theta) / DT_S)
            if imu == "direct":
                self.driver.add_imu_sample(sample)
            else:
                self.backend.queue.append(sample)
        self._last_theta = theta
        self.driver.update(self.t_s)

    def close(self) -> None:
        self.driver.close()
        self.board.close()


@pytest.fixture
def rigs():
    made: list[Rig] = []
    yield made
    for rig in made:
        rig.close()


@pytest.mark.parametrize("source", [WHEELS, GYRO])
def test_without_a_gyro_the_driver_publishes_exactly_the_wheels_odometry(tmp_path, rigs, source):
    rig = Rig(tmp_path, GyroOdometryConfig(heading_source=source))
    rigs.append(rig)
    published = 0
    for k in range(400):  # 2 s: connect, turn, stop
        rig.step(TURNING if 40 <= k < 300 else (0.0, 0.0, 0.0))
        out = rig.driver.odometry_output()
        if out is not None:
            assert out == (rig.driver.estimate, None)  # the estimate as before, parameters' cov
            published += 1
    assert published > 300
    assert abs(rig.driver.estimate.pose.theta) > 0.5  # it did turn (0.65 rad/s for 1.3 s)
    assert not rig.driver.heading.has_gyro
    assert "heading_source" not in rig.driver.diagnostics(rig.t_s).values
    assert rig.driver.take_imu_readings() == []


@pytest.mark.parametrize("feed", ["direct", "polled"])
def test_board_imu_samples_give_the_gyro_heading_through_wheel_slip(tmp_path, rigs, feed):
    """The emulator's wheels lose |N(0, 5 %)| of their motion to slip: the wheels' heading
    over-turns, the gyro's follows the base."""
    backend = GyroBackend if feed == "polled" else SerialBackend
    gyro = Rig(tmp_path, GyroOdometryConfig(heading_source=GYRO), 0.05, backend)
    rigs.append(gyro)
    if feed == "polled":
        assert isinstance(gyro.backend, ImuSource)
    for k in range(600):  # 3 s
        gyro.step(TURNING if 100 <= k < 500 else (0.0, 0.0, 0.0), imu=feed)
    estimate, aided = gyro.driver.odometry_output()
    assert aided is not None and aided.heading_source == GYRO
    truth = gyro.board.pose.theta
    wheels_error = abs(wrap_angle(gyro.driver.estimate.pose.theta - truth))
    gyro_error = abs(wrap_angle(estimate.pose.theta - truth))
    assert wheels_error > math.radians(2.0)  # 2.9°: 4 % of the 1.25 rad it turned
    assert gyro_error < math.radians(0.01)  # a perfect gyro, sampled as the encoders are
    readings = gyro.driver.take_imu_readings()
    assert len(readings) == 600 and readings[-1].t_s == pytest.approx(gyro.t_s)
    values = gyro.driver.diagnostics(gyro.t_s).values
    assert values["heading_source"] == GYRO and values["rejected_imu_samples"] == "0"
    assert gyro.driver.add_imu_sample(ImuSample(0.0, yaw_rate_rad_s=0.0)) is None  # too old
    assert gyro.driver.diagnostics(gyro.t_s).values["rejected_imu_samples"] == "1"
