"""The gyro's parameters: defaults build the core configs, bad values are refused naming the
parameter, and the sim_driver's gyro path on its defaults (the node's steps without rclpy:
simulated part → GyroOdometry → imu and odom messages through CDR)."""

from __future__ import annotations

import math

import pytest
from jazzy_types import kit, over_dds

from omni_base.angles import wrap_angle
from omni_base.gyro import GyroSpec
from omni_base.gyro_odometry import GYRO, WHEELS, GyroOdometry
from omni_base.kinematics import Pose2D
from omni_base.nodes.plumbing import conversions as cv
from omni_base.nodes.plumbing import driver_parameters as dp
from omni_base.nodes.plumbing import heading_parameters as hp
from omni_base.nodes.plumbing import imu_conversions as ic
from omni_base.nodes.plumbing import parameter_spec as ps
from omni_base.odometry import WheelOdometry
from omni_base.sim.imu_model import SimulatedImu
from omni_base.sim.simulation import make_plant


def test_both_drivers_declare_the_gyro_parameters_and_their_defaults_are_the_cores():
    for table in (ps.SIM_DRIVER_NODE_PARAMS, dp.DRIVER_NODE_PARAMS):
        names = set(ps.specs_by_name(table))
        assert {s.name for s in hp.HEADING_PARAMS} <= names
    assert {s.name for s in hp.SIM_IMU_PARAMS} <= set(ps.specs_by_name(ps.SIM_DRIVER_NODE_PARAMS))
    values = ps.defaults(ps.SIM_DRIVER_NODE_PARAMS)
    config = hp.heading_config_from_values(values)
    assert config.heading_source == WHEELS  # as without a gyro
    assert config.gyro.noise_density_rad_s_rt_hz == pytest.approx(
        GyroSpec().noise_density_rad_s_rt_hz
    )
    assert config.gyro.bias_random_walk_rad_s_rt_s == pytest.approx(
        GyroSpec().bias_random_walk_rad_s_rt_s
    )
    part = hp.sim_imu_config_from_values(values)
    assert part.offset_rad_s == pytest.approx(math.radians(0.5)) and part.scale_error == 0.0
    assert part.seed == values["seed"] + 1  # its own stream, not the plant's
    assert hp.imu_frame_from_values({**values, "frame_prefix": "robot1/"}) == "robot1/imu_link"


def test_the_accel_bridge_parameters_reach_the_core_and_sim_driver_keeps_it_to_the_dynamic_plant():
    values = {
        **ps.defaults(ps.SIM_DRIVER_NODE_PARAMS),
        "odometry_accel_bridge_max_s": 0.75,
        "imu_xyz_m": [0.1, -0.05, 0.03],
        "imu_yaw_deg": 90.0,
    }
    bridge = hp.heading_config_from_values(values).accel_bridge
    assert bridge.max_bridge_s == 0.75
    assert bridge.mounting.xyz_m == (0.1, -0.05, 0.03)
    assert bridge.mounting.yaw_rad == pytest.approx(math.pi / 2)
    # The ideal and realistic plants step their velocity: no bridge on them.
    for plant, expected in (("ideal", 0.0), ("realistic", 0.0), ("dynamic", 0.75)):
        config = hp.sim_heading_config_from_values({**values, "plant": plant})
        assert config.accel_bridge.max_bridge_s == expected


@pytest.mark.parametrize(
    ("name", "value", "build"),
    [
        ("odometry_heading_source", "compass", hp.heading_config_from_values),
        ("odometry_accel_bridge_max_s", -1.0, hp.heading_config_from_values),
        ("gyro_scale_correction", 0.0, hp.heading_config_from_values),
        ("imu_xyz_m", [0.0, 0.0], hp.imu_mounting_from_values),
        ("imu_frame_id", "imu link", hp.imu_frame_from_values),
    ],
)
def test_bad_values_name_the_parameter(name, value, build):
    values = {**ps.defaults(ps.SIM_DRIVER_NODE_PARAMS), name: value}
    with pytest.raises(ValueError, match=name):
        build(values)


def test_the_sim_drivers_gyro_path_on_its_defaults_through_cdr():
    """sim_driver's _step with odometry_heading_source: gyro, the realistic plant's default
    slip (1 %): 3 s standing, then 10 s turning at 1 rad/s while driving."""
    values = {**ps.defaults(ps.SIM_DRIVER_NODE_PARAMS), "odometry_heading_source": GYRO}
    geometry = ps.geometry_from_values(values)
    encoder = ps.encoder_from_values(values)
    plant = make_plant(
        values["plant"], geometry, Pose2D(0, 0, 0), ps.plant_config_from_values(values)
    )
    wheels = WheelOdometry(geometry, encoder, values["velocity_window_s"])
    heading = GyroOdometry(geometry, encoder, hp.heading_config_from_values(values))
    imu = SimulatedImu(hp.sim_imu_config_from_values(values))
    covariance = ps.covariance_from_values(values)
    frame = hp.imu_frame_from_values(values)
    dt = 1.0 / values["rate_hz"]
    imu.sample(0.0, plant.pose)
    for k in range(round(13.0 / dt) + 1):
        t = k * dt
        speeds = (0.0,) * 3 if t < 3.0 else geometry.wheel_speeds_from_body(0.1, 0.0, 1.0)
        if k:
            plant.step(speeds, dt)
            reading = heading.add_imu(imu.sample(t, plant.pose))
            msg = over_dds(ic.build_imu(kit(), t, frame, reading, 3.8e-4))
        estimate = wheels.update(t, plant.encoder_counts)
        aided = heading.update(estimate, commanded=any(speeds))
    odom = over_dds(
        cv.build_odometry(
            kit(),
            t,
            aided.odometry.pose,
            aided.odometry.body_twist,
            cv.FrameIds(),
            ic.aided_covariance(aided, covariance),
        )
    )
    truth = plant.pose.theta
    gyro_error = abs(wrap_angle(cv.odometry_from_msg(odom).pose.theta - truth))
    wheels_error = abs(wrap_angle(estimate.pose.theta - truth))
    assert wheels_error > math.radians(3.0)  # 1 % slip of 10 rad: ~5°
    assert gyro_error < math.radians(0.3)
    assert msg.header.frame_id == "imu_link"
    assert ic.imu_sample_from_msg(msg).yaw_rate_rad_s == pytest.approx(1.0, abs=0.05)
    assert odom.pose.covariance[35] == pytest.approx(aided.pose_variance[2])
    assert odom.twist.covariance[35] < 1e-4  # the gyro's rate, not the wheels' 1e-2
