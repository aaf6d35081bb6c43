"""Parameters of the gyro (heading source, IMU frame and mounting, the part) and of the simulated
part, and how their values become core configs (no rclpy).

``HEADING_PARAMS`` are declared by both drivers (``sim_driver``, ``driver``), right after the
odometry output's; ``SIM_IMU_PARAMS`` by ``sim_driver`` only. The part's figures (noise density,
offset random walk, range) are what the estimator assumes and, in ``sim_driver``, also what the
simulated part has; its own offset and scale error are separate, so a run can get them wrong.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import replace
from typing import Any

from omni_base.gyro import IMU_FRAME_ID, GyroSpec, ImuMounting
from omni_base.gyro_odometry import (
    DEFAULT_ACCEL_BRIDGE,
    HEADING_SOURCES,
    WHEELS,
    GyroOdometryConfig,
)
from omni_base.nodes.plumbing.parameter_types import ParamSpec
from omni_base.sim.imu_model import SimulatedImuConfig

_PART = GyroSpec()
_MOUNTING = ImuMounting()

HEADING_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "odometry_heading_source",
        WHEELS,
        "Heading of the odometry: wheels (as without a gyro) or gyro (the wheels' translation "
        "turned by the gyro's heading; the wheels fill in where there is no IMU sample).",
        constraints=" or ".join(HEADING_SOURCES),
    ),
    ParamSpec(
        "odometry_accel_bridge_max_s",
        DEFAULT_ACCEL_BRIDGE.max_bridge_s,
        "Heading source gyro: while the wheels' translation disagrees with what the "
        "accelerometer predicts (a slip), the odometry takes the prediction, for at most this "
        "long (s); 0 turns it off. Needs a level floor and a few still seconds after start "
        "(sim_driver: on the dynamic plant only).",
        0.0,
        10.0,
        read_only=True,
    ),
    ParamSpec(
        "imu_frame_id",
        IMU_FRAME_ID,
        "Frame of the imu topic (frame_prefix is prepended), a URDF link fixed on base_link.",
        read_only=True,
    ),
    ParamSpec(
        "imu_xyz_m",
        _MOUNTING.xyz_m,
        "Position of imu_frame_id in base_link (m), for the URDF and the accelerometer's "
        "lever arm; the board lies flat.",
        read_only=True,
        constraints="3 finite values",
    ),
    ParamSpec(
        "imu_yaw_deg",
        math.degrees(_MOUNTING.yaw_rad),
        "Mounting yaw of the IMU about base_link's z (deg).",
        -360.0,
        360.0,
        read_only=True,
    ),
    ParamSpec(
        "gyro_noise_density_deg_s_rt_hz",
        round(math.degrees(_PART.noise_density_rad_s_rt_hz), 9),
        "The gyro's rate noise density (°/s/√Hz, datasheet); typical MEMS 0.004-0.01.",
        1e-6,
        1.0,
        read_only=True,
    ),
    ParamSpec(
        "gyro_bias_random_walk_deg_s_rt_s",
        round(math.degrees(_PART.bias_random_walk_rad_s_rt_s), 12),
        "Random walk of the gyro's zero-rate offset (°/s/√s): sets how fast the offset "
        "estimate forgets (time constant (N/√2)/K, 12 s by default).",
        0.0,
        1.0,
        read_only=True,
    ),
    ParamSpec(
        "gyro_range_deg_s",
        round(math.degrees(_PART.range_rad_s), 9),
        "Full scale of the gyro (°/s): readings at it are saturated and the wheels' heading "
        "is used for that interval.",
        10.0,
        10000.0,
        read_only=True,
    ),
    ParamSpec(
        "gyro_scale_correction",
        1.0,
        "The gyro's rate is multiplied by this: 1/(1 + its scale error), from turning the base "
        "a known number of turns.",
        0.5,
        2.0,
        read_only=True,
    ),
)

SIM_IMU_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "sim_gyro_offset_deg_s",
        round(math.degrees(SimulatedImuConfig().offset_rad_s), 9),
        "Zero-rate offset of the simulated gyro at start (°/s); it then walks by "
        "gyro_bias_random_walk_deg_s_rt_s.",
        -100.0,
        100.0,
        read_only=True,
    ),
    ParamSpec(
        "sim_gyro_scale_error",
        0.0,
        "Scale error of the simulated gyro (fraction: 0.01 reads 1 % fast).",
        -0.5,
        0.5,
        read_only=True,
    ),
)


def gyro_spec_from_values(values: Mapping[str, Any]) -> GyroSpec:
    return GyroSpec(
        noise_density_rad_s_rt_hz=math.radians(float(values["gyro_noise_density_deg_s_rt_hz"])),
        bias_random_walk_rad_s_rt_s=math.radians(float(values["gyro_bias_random_walk_deg_s_rt_s"])),
        range_rad_s=math.radians(float(values["gyro_range_deg_s"])),
    )


def heading_config_from_values(values: Mapping[str, Any]) -> GyroOdometryConfig:
    """The gyro-aided odometry's config (ValueError naming the parameter)."""
    source = str(values["odometry_heading_source"])
    if source not in HEADING_SOURCES:
        raise ValueError(
            f"parameter 'odometry_heading_source' must be one of {HEADING_SOURCES}, got {source!r}"
        )
    scale = float(values["gyro_scale_correction"])
    if not (math.isfinite(scale) and scale > 0.0):
        raise ValueError(f"parameter 'gyro_scale_correction' must be > 0, got {scale!r}")
    bridge_s = float(values["odometry_accel_bridge_max_s"])
    if not (math.isfinite(bridge_s) and bridge_s >= 0.0):
        raise ValueError(f"parameter 'odometry_accel_bridge_max_s' must be >= 0, got {bridge_s!r}")
    bridge = replace(
        DEFAULT_ACCEL_BRIDGE, max_bridge_s=bridge_s, mounting=imu_mounting_from_values(values)
    )
    return GyroOdometryConfig(
        heading_source=source,
        gyro=gyro_spec_from_values(values),
        scale_correction=scale,
        accel_bridge=bridge,
    )


def sim_heading_config_from_values(values: Mapping[str, Any]) -> GyroOdometryConfig:
    """``sim_driver``'s config: the driver's, with the accelerometer bridge off unless the plant
    is ``dynamic``. The ideal and realistic plants change velocity in steps, which no
    accelerometer sample can describe (a base's velocity is continuous, the dynamic plant's too),
    so the bridge would take those steps for slips."""
    config = heading_config_from_values(values)
    if str(values["plant"]) != "dynamic":
        config = replace(config, accel_bridge=replace(config.accel_bridge, max_bridge_s=0.0))
    return config


def imu_mounting_from_values(values: Mapping[str, Any]) -> ImuMounting:
    xyz = tuple(float(v) for v in values["imu_xyz_m"])
    if len(xyz) != 3 or not all(math.isfinite(v) for v in xyz):
        raise ValueError(f"parameter 'imu_xyz_m' needs 3 finite values (m), got {xyz}")
    return ImuMounting(xyz, math.radians(float(values["imu_yaw_deg"])))


def imu_frame_from_values(values: Mapping[str, Any]) -> str:
    """``frame_prefix`` + ``imu_frame_id`` (the prefix is checked with the other frames)."""
    name = str(values["imu_frame_id"])
    if not name or any(c.isspace() for c in name) or name.startswith("/"):
        raise ValueError(f"parameter 'imu_frame_id' must be a frame name, got {name!r}")
    return str(values.get("frame_prefix", "")) + name


def sim_imu_config_from_values(values: Mapping[str, Any]) -> SimulatedImuConfig:
    """The simulated part: the gyro parameters' figures, its own offset and scale error, the
    mounting, the plant's seed (a different stream: seed + 1)."""
    return replace(
        SimulatedImuConfig(),
        spec=gyro_spec_from_values(values),
        offset_rad_s=math.radians(float(values["sim_gyro_offset_deg_s"])),
        scale_error=float(values["sim_gyro_scale_error"]),
        mounting=imu_mounting_from_values(values),
        seed=int(values["seed"]) + 1,
    )
