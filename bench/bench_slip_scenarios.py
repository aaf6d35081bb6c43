"""The paper's eight scenarios, every case at full length, on the dynamic plant at the default
grip: the slip episodes the gyro-aided odometry reports and the time its accelerometer bridge
took over (no pass/fail here: figures; the test suite runs the first 3 s of case 1 of each).

Per case: the base stands 2 s (the gyro's and the accelerometer's offsets are learnt), then the
controller (on the wheels' odometry, 50 Hz, the board's loop tuned to the model) drives the
case; the simulated part is the simulators' (0.5 °/s offset, noise, zero-g offset) fed the
plant's true motion. Printed per scenario: cases, simulated seconds, slip episodes (spin,
skid), seconds bridged, the largest rim-ahead-of-contact distance of any wheel (what the floor
did not carry), and the CPU time. ~0.3 s of CPU per simulated second (430 s in all).

Run: python bench/bench_slip_scenarios.py [NAME ...]
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace

import numpy as np

from omni_base.control import ControllerConfig, PoseController
from omni_base.gyro_odometry import GYRO, GyroOdometry, GyroOdometryConfig
from omni_base.kinematics import BaseGeometry
from omni_base.odometry import WheelOdometry
from omni_base.sim.dynamics import DynamicPlant, DynamicPlantConfig, tuned_velocity_gains
from omni_base.sim.imu_model import SimulatedImu, SimulatedImuConfig
from omni_base.sim.scenarios import PAPER_BASE_RADIUS_M, SCENARIOS, Scenario
from omni_base.slip import SKID, SPIN

GEOMETRY = BaseGeometry(wheel_radius_m=0.05, base_radius_m=PAPER_BASE_RADIUS_M)
RATE_HZ = 50.0
STAND_S = 2.0


def run_case(scenario: Scenario, case: int) -> dict:
    config = DynamicPlantConfig()
    config = replace(config, velocity_gains=tuned_velocity_gains(GEOMETRY, config))
    plant = DynamicPlant(GEOMETRY, config, scenario.start)
    imu = SimulatedImu(SimulatedImuConfig(seed=3 + case))
    wheels = WheelOdometry(GEOMETRY, config.encoder, pose=scenario.start)
    aided = GyroOdometry(GEOMETRY, config.encoder, GyroOdometryConfig(heading_source=GYRO))
    controller = PoseController(
        GEOMETRY, ControllerConfig(max_wheel_speed_rad_s=config.max_wheel_speed_rad_s)
    )
    if scenario.goals:
        controller.set_goal(scenario.goals[case])
    else:
        controller.set_trajectory(scenario.trajectory)
    dt = 1.0 / RATE_HZ
    imu.sample(0.0, plant.pose, plant.body_twist)
    estimate = wheels.update(0.0, plant.encoder_counts)
    aided.update(estimate, False)
    kinds = {SPIN: 0, SKID: 0}
    command = (0.0, 0.0, 0.0)
    ahead = 0.0
    slipping = False
    steps = round((STAND_S + scenario.duration_s) * RATE_HZ)
    for k in range(1, steps + 1):
        t = k * dt
        plant.step(command, dt)
        aided.add_imu(imu.sample(t, plant.pose, plant.body_twist))
        estimate = wheels.update(t, plant.encoder_counts)
        fused = aided.update(estimate, any(c != 0.0 for c in command))
        if fused.slip is not None and not slipping:  # counted as it starts (warned)
            kinds[fused.slip.kind] += 1
        slipping = fused.slip is not None
        rim = np.array(plant.wheel_angles_rad) * GEOMETRY.wheel_radius_m
        ahead = max(ahead, float(np.abs(rim - plant.core.slip.contact_travel_m[0]).max()))
        if t >= STAND_S - 1e-9:
            out = controller.step(estimate.pose, t - STAND_S, dt)
            command = tuple(out.wheel_speeds_rad_s)
    return {"kinds": kinds, "bridged_s": aided.bridge.bridged_s, "ahead_m": ahead}


def main() -> None:
    names = sys.argv[1:] or list(SCENARIOS)
    print(
        "the paper's scenarios, every case, full length, dynamic plant at the default grip "
        f"(μ = {DynamicPlantConfig().floor_friction_coefficient}), tuned loop, {RATE_HZ:.0f} Hz"
    )
    print(
        f"  {'scenario':<9} {'cases':>5} {'sim s':>6} {'spin':>5} {'skid':>5} "
        f"{'bridged s':>10} {'rim ahead':>10} {'CPU s':>6}"
    )
    cases = spins = skids = 0
    for name in names:
        scenario = SCENARIOS[name]
        start = time.process_time()
        spin = skid = 0
        bridged = ahead = 0.0
        for case in range(scenario.n_cases):
            out = run_case(scenario, case)
            spin += out["kinds"][SPIN]
            skid += out["kinds"][SKID]
            bridged += out["bridged_s"]
            ahead = max(ahead, out["ahead_m"])
        seconds = scenario.n_cases * scenario.duration_s
        print(
            f"  {name:<9} {scenario.n_cases:>5} {seconds:>6.0f} {spin:>5} {skid:>5} "
            f"{bridged:>10.2f} {1000 * ahead:>7.1f} mm {time.process_time() - start:>6.0f}"
        )
        cases, spins, skids = cases + scenario.n_cases, spins + spin, skids + skid
    print(f"  all: {cases} cases, {spins} spin and {skids} skid episodes")


if __name__ == "__main__":
    main()
