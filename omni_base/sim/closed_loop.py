"""Controller, reference and plant wired in-process: one closed-loop run per scenario case.

With the ideal plant the controller sees the true pose (the paper's assumption that the pose is
measured). With the realistic and dynamic plants it sees odometry computed by the core from the
plant's encoder counts, as the real base would, and the true pose is kept for evaluation.
"""

from __future__ import annotations

import math
from array import array
from dataclasses import dataclass, replace

import numpy as np

from omni_base.angles import wrap_angles
from omni_base.control import ControllerConfig, PoseController
from omni_base.kinematics import BaseGeometry, Pose2D
from omni_base.odometry import WheelOdometry
from omni_base.sim.dynamics import DynamicPlantConfig
from omni_base.sim.scenarios import Scenario
from omni_base.sim.simulation import Plant, PlantConfig, make_plant
from omni_base.trajectory import Trajectory

BAND_FRACTION = 0.01  # "time to enter the 1 % band" of the initial error ...
# ... but never a band tighter than the goal tolerances: 1 % of a zero initial heading error
# would be no band at all, and encoder noise alone stays outside a band of a few millimetres.
BAND_FLOOR_M = ControllerConfig().position_tolerance_m
BAND_FLOOR_RAD = ControllerConfig().heading_tolerance_rad


@dataclass(frozen=True)
class CaseResult:
    """Samples of one case, one row per control step (arrays of equal length)."""

    case: int
    t_s: np.ndarray
    pose: np.ndarray  # true pose, N×3
    measured: np.ndarray  # pose the controller saw, N×3
    reference: np.ndarray  # desired pose, N×3
    wheel_speeds_rad_s: np.ndarray  # commands, N×n_wheels

    @property
    def position_error_m(self) -> np.ndarray:
        return np.hypot(*(self.pose[:, :2] - self.reference[:, :2]).T)

    @property
    def heading_error_rad(self) -> np.ndarray:
        return wrap_angles(self.pose[:, 2] - self.reference[:, 2])

    def summary(self, is_trajectory: bool) -> CaseSummary:
        pos, head = self.position_error_m, np.abs(self.heading_error_rad)
        band_pos = max(BAND_FRACTION * pos[0], BAND_FLOOR_M)
        band_head = max(BAND_FRACTION * head[0], BAND_FLOOR_RAD)
        outside = np.nonzero((pos > band_pos) | (head > band_head))[0]
        if outside.size == 0:
            t_band = float(self.t_s[0])
        elif outside[-1] == len(pos) - 1:
            t_band = math.nan
        else:
            t_band = float(self.t_s[outside[-1] + 1])
        half = len(pos) // 2
        rms = float(np.sqrt(np.mean(pos[half:] ** 2))) if is_trajectory else math.nan
        drift = float(np.hypot(*(self.pose[-1, :2] - self.measured[-1, :2])))
        return CaseSummary(
            self.case, float(pos[-1]), float(head[-1]), float(pos[0]), t_band, rms, drift
        )


@dataclass(frozen=True)
class CaseSummary:
    case: int
    final_position_error_m: float
    final_heading_error_rad: float
    initial_position_error_m: float
    time_to_band_s: float  # NaN when the run never stays inside the 1 % band
    tracking_rms_m: float  # RMS position error over the second half (trajectories), else NaN
    odometry_drift_m: float  # |true − measured| position at the end (0 for the ideal plant)


def run_case(
    geometry: BaseGeometry,
    controller_config: ControllerConfig,
    start: Pose2D,
    *,
    goal: Pose2D | None = None,
    trajectory: Trajectory | None = None,
    plant: str = "ideal",
    plant_config: PlantConfig | DynamicPlantConfig | None = None,
    rate_hz: float = 1000.0,
    duration_s: float = 10.0,
    case: int = 0,
    plant_geometry: BaseGeometry | None = None,
) -> CaseResult:
    """Run one closed loop from ``start`` towards ``goal`` or along ``trajectory``.

    With a realistic or dynamic plant and no wheel limit in ``controller_config``, the controller
    is given the plant's motor limit: its common scale factor then acts before a motor clips one
    wheel alone, which would bend the path (errata 8) and wind up the integral.

    ``plant_geometry`` is the base as built when it differs from ``geometry``, the one the
    controller and the odometry are configured with (a mis-measured R or L, see calibration).
    """
    if (goal is None) == (trajectory is None):
        raise ValueError("give exactly one of goal or trajectory")
    if not (math.isfinite(rate_hz) and rate_hz > 0.0):
        raise ValueError(f"rate must be a positive number of Hz, got {rate_hz!r}")
    if not (math.isfinite(duration_s) and duration_s > 0.0):
        raise ValueError(f"duration must be a positive number of seconds, got {duration_s!r}")
    sim = make_plant(plant, plant_geometry or geometry, start, plant_config)
    if plant != "ideal" and math.isinf(controller_config.max_wheel_speed_rad_s):
        controller_config = replace(
            controller_config, max_wheel_speed_rad_s=sim.config.max_wheel_speed_rad_s
        )
    controller = PoseController(geometry, controller_config)
    if goal is not None:
        controller.set_goal(goal)
    else:
        controller.set_trajectory(trajectory)
    odometry = None
    if plant != "ideal":
        odometry = WheelOdometry(geometry, sim.config.encoder, pose=start)

    dt = 1.0 / rate_hz
    n_steps = round(duration_s * rate_hz) + 1
    samples = _simulate(controller, sim, odometry, n_steps, dt)
    flat = np.frombuffer(samples, dtype=float).reshape(n_steps, 9 + geometry.n_wheels)
    poses = flat[:, :9].copy()
    # Every heading column in one convention, (−π, π], so theta − theta_d means what it says.
    poses[:, 2::3] = wrap_angles(poses[:, 2::3])
    return CaseResult(
        case,
        np.arange(n_steps) * dt,
        poses[:, 0:3],
        poses[:, 3:6],
        poses[:, 6:9],
        flat[:, 9:].copy(),
    )


def _simulate(
    controller: PoseController,
    sim: Plant,
    odometry: WheelOdometry | None,
    n_steps: int,
    dt: float,
) -> array:
    """Per step: true pose, measured pose, reference pose, wheel commands, as one flat buffer.

    This is the 430k-step hot path of a full sweep, so each loop is one call per part, and the
    samples go straight into a float buffer (no per-step objects kept alive, nothing to convert).
    """
    step, plant_step = controller.step, sim.step
    samples = array("d")
    record = samples.extend
    if odometry is None:
        for k in range(n_steps):
            true_pose = sim.pose
            out = step(true_pose, k * dt, dt)
            wheels = out[0]
            plant_step(wheels, dt)
            record(true_pose)
            record(true_pose)
            record(out[2])
            record(wheels)
    else:
        odometry_update = odometry.update
        for k in range(n_steps):
            t = k * dt
            true_pose = sim.pose
            measured = odometry_update(t, sim.encoder_counts).pose
            out = step(measured, t, dt)
            wheels = out[0]
            plant_step(wheels, dt)
            record(true_pose)
            record(measured)
            record(out[2])
            record(wheels)
    return samples


def run_scenario(
    scenario: Scenario,
    geometry: BaseGeometry | None = None,
    controller_config: ControllerConfig | None = None,
    *,
    plant: str = "ideal",
    plant_config: PlantConfig | DynamicPlantConfig | None = None,
    rate_hz: float = 1000.0,
    duration_s: float | None = None,
    plant_geometry: BaseGeometry | None = None,
) -> list[CaseResult]:
    """Every case of ``scenario`` (one per goal, or the one trajectory)."""
    geometry = geometry or BaseGeometry(base_radius_m=0.23)
    controller_config = controller_config or ControllerConfig()
    duration = scenario.duration_s if duration_s is None else duration_s
    common = dict(
        plant=plant,
        plant_config=plant_config,
        rate_hz=rate_hz,
        duration_s=duration,
        plant_geometry=plant_geometry,
    )
    if scenario.goals:
        return [
            run_case(geometry, controller_config, scenario.start, goal=g, case=i, **common)
            for i, g in enumerate(scenario.goals)
        ]
    return [
        run_case(
            geometry, controller_config, scenario.start, trajectory=scenario.trajectory, **common
        )
    ]
