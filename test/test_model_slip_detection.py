"""Slip made by the dynamic model (omni_base.sim.traction) seen by the gyro-aided odometry's
detector (omni_base.slip): a wheel driven against a low-grip floor is reported within 0.2 s;
the paper's scenarios at the default grip raise no slip warning."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from omni_base.control import ControllerConfig, PoseController
from omni_base.gyro_odometry import GYRO, GyroOdometry, GyroOdometryConfig
from omni_base.kinematics import BaseGeometry, Pose2D
from omni_base.odometry import WheelOdometry
from omni_base.sim.dynamics import DynamicPlant, DynamicPlantConfig, tuned_velocity_gains
from omni_base.sim.imu_model import SimulatedImu, SimulatedImuConfig
from omni_base.sim.scenarios import PAPER_BASE_RADIUS_M, SCENARIOS
from omni_base.slip import SPIN

GEOMETRY = BaseGeometry(wheel_radius_m=0.05, base_radius_m=PAPER_BASE_RADIUS_M)
RATE_HZ = 50.0  # the nodes' rate
ORIGIN = Pose2D(0.0, 0.0, 0.0)
STAND_S = 2.0  # standing first, as after power-up: the gyro's offset is learnt then


class _Observer:
    """A plant, a simulated gyro (0.5 °/s offset, noise) and the gyro-aided odometry on it."""

    def __init__(self, plant: DynamicPlant, start: Pose2D = ORIGIN) -> None:
        self.plant = plant
        self.imu = SimulatedImu(SimulatedImuConfig(seed=3))
        encoder = plant.config.encoder
        self.wheels = WheelOdometry(GEOMETRY, encoder, pose=start)
        self.aided = GyroOdometry(GEOMETRY, encoder, GyroOdometryConfig(heading_source=GYRO))
        self.t_s = 0.0
        self.imu.sample(0.0, plant.pose)
        self.estimate = self.wheels.update(0.0, plant.encoder_counts)
        self.fused = self.aided.update(self.estimate, False)
        self.warnings: list[str] = []

    def step(self, command: tuple[float, ...], commanded: bool) -> None:
        dt = 1.0 / RATE_HZ
        self.plant.step(command, dt)
        self.t_s += dt
        self.aided.add_imu(self.imu.sample(self.t_s, self.plant.pose))
        self.estimate = self.wheels.update(self.t_s, self.plant.encoder_counts)
        self.fused = self.aided.update(self.estimate, commanded)
        if self.fused.slip is not None and not self.warnings:
            self.warnings.append(self.fused.slip.describe())


def test_a_wheel_driven_against_a_low_grip_floor_is_reported_within_0_2_s() -> None:
    """μ = 0.1: wheel 1 at full duty asks 7× the grip and spins (the others held by their
    motors' braking); the wheels say the base turns at up to 2 rad/s, the gyro sees a fraction:
    a spin episode within 0.2 s of the push."""
    plant = DynamicPlant(GEOMETRY, DynamicPlantConfig(floor_friction_coefficient=0.1))
    observer = _Observer(plant)
    for _ in range(round(STAND_S * RATE_HZ)):
        observer.step((0.0, 0.0, 0.0), False)
    assert observer.fused.slip is None
    plant.set_duty_override((1.0, 0.0, 0.0))
    pushed = observer.t_s
    while observer.fused.slip is None and observer.t_s < pushed + 1.0:
        observer.step((0.0, 0.0, 0.0), True)
    assert observer.fused.slip is not None, "no slip episode within 1 s"
    assert observer.fused.slip.kind == SPIN
    assert observer.t_s - pushed <= 0.2 + 1e-9
    # It is the model's slip: the rim of wheel 1 ran ahead of its contact.
    rim = plant.wheel_angles_rad[0] * GEOMETRY.wheel_radius_m
    assert rim > plant.core.slip.contact_travel_m[0, 0] + 0.01


SCENARIO_S = 3.0  # the starts, where the contact is asked the most


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_the_papers_scenarios_at_the_default_grip_raise_no_slip_warning(name) -> None:
    """The first 3 s of case 1 of each scenario after standing 2 s, the controller on the
    wheels' odometry (the tuned board loop, 50 Hz): no slip episode starts."""
    scenario = SCENARIOS[name]
    config = DynamicPlantConfig()
    config = replace(config, velocity_gains=tuned_velocity_gains(GEOMETRY, config))
    plant = DynamicPlant(GEOMETRY, config, scenario.start)
    observer = _Observer(plant, scenario.start)
    controller = PoseController(
        GEOMETRY, ControllerConfig(max_wheel_speed_rad_s=config.max_wheel_speed_rad_s)
    )
    if scenario.goals:
        controller.set_goal(scenario.goals[0])
    else:
        controller.set_trajectory(scenario.trajectory)
    for _ in range(round(STAND_S * RATE_HZ)):
        observer.step((0.0, 0.0, 0.0), False)
    dt = 1.0 / RATE_HZ
    for k in range(round(SCENARIO_S * RATE_HZ)):
        out = controller.step(observer.estimate.pose, k * dt, dt)
        observer.step(tuple(out.wheel_speeds_rad_s), True)
    assert observer.warnings == []
    assert observer.aided.slip.episodes == 0
    assert math.isfinite(observer.fused.odometry.pose.theta)
