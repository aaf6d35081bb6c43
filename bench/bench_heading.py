"""Gyro-aided against wheels-only odometry on the dynamic plant, with a synthetic gyro and
wheel slip (no pass/fail here: figures).

The plant is ``omni_base.sim.dynamics.DynamicPlant`` (the board's velocity loop tuned to the
model, D10), closed through ``PoseController`` at 50 Hz, the rate of the nodes. By default the
slip is the model's own: the floor's friction coefficient is ``LOW_GRIP`` (0.2, a dusty floor),
the wheels spin and slide where the contact cannot carry what the motors ask (hard starts,
reversals), and the encoders count the wheels' turn (omni_base.sim.traction). With
``--injected`` the traction is rigid and slip is injected at the measurement instead: each
wheel's encoder counts what that wheel turned plus what a slipping wheel would have turned on
top, while the body moves as the plant says:

* creep: wheel i's encoder reads (1 + c_i) × its true turn, c = 0.4, 0.8, 1.2 % (a wheel
  that turns a little more than its contact point travels, as the realistic plant's slip_std);
* spin bursts: while a wheel is driven (|ω| > 0.5 rad/s), bursts come at 0.2 per second and
  wheel (Poisson), last 0.2–0.5 s and add 30 % of the wheel's speed to its encoder.

The gyro is ``omni_base.sim.imu_model.SimulatedImu`` with ``GyroSpec``'s part: 0.005 °/s/√Hz,
offset 0.5 °/s at start walking by 3·10⁻⁴ °/s/√s, scale error 0.3 % (uncorrected), 16-bit
output on ±500 °/s. Both estimators see the same samples in every run; the controller is fed
one of them (the column's), so the base's true end point differs between the columns too.

Every moving run starts with the base standing for 5 s (as after power-up): without a still
period the offset is never learnt and the gyro's heading drifts by offset × time (0.5 °/s × 40 s
= 20° on the circle), worse than the wheels'.

Runs: the exp-6.3 circle (r = 20 cm, θd = 90°) at twice the paper's speed (ω_r = 0.6 rad/s,
40 s), a 1 m square driven ten times (0.2 m/s, turning 90° at 1 rad/s at each corner, 263 s),
and 10 min standing still (zero commands), where the turn the gyro alone would report is
printed with and without the offset estimate (and with the heading held while still).

A third estimator, the same gyro with its scale error calibrated out (``gyro_scale_correction``
= 1/1.003), is printed beside them (the controller is never fed it). Printed per run and
estimator: heading error (estimate − truth) at the end and its largest
|value|, position error |estimate − truth| at the end and its rms over the run, and where the
base really ended against the reference's end, and the ratios wheels/gyro of the heading and
position errors. The gyro estimators bridge translation slips with the accelerometer
(``omni_base.accel_bridge``); the part has a zero-g offset, learnt while the base stands. The
moving runs cost ~0.35 s of CPU per simulated s with ``--injected`` (the rigid plant) and ~0.25
s with the model's slip (the one-run substep); standing still runs on the rigid plant (nothing
slips).

Run: python bench/bench_heading.py [--quick] [--injected]    (--quick: 1 square lap, 1 min still)
     python bench/bench_heading.py --spread N    (the square's calibrated heading over N more
                                                 draws of the part: ~1 min of CPU each)
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, replace

import numpy as np

from omni_base.angles import wrap_angle
from omni_base.control import ControllerConfig, PoseController
from omni_base.gyro_odometry import GYRO, WHEELS, GyroOdometry, GyroOdometryConfig
from omni_base.kinematics import BaseGeometry, Pose2D
from omni_base.odometry import WheelOdometry
from omni_base.sim.dynamics import DynamicPlant, DynamicPlantConfig, tuned_velocity_gains
from omni_base.sim.imu_model import SimulatedImu, SimulatedImuConfig
from omni_base.sim.scenarios import PAPER_BASE_RADIUS_M
from omni_base.slip import SKID, SPIN
from omni_base.trajectory import CircleTrajectory, SampledPath, Trajectory

GEOMETRY = BaseGeometry(base_radius_m=PAPER_BASE_RADIUS_M)
RATE_HZ = 50.0
CREEP = (0.004, 0.008, 0.012)
BURST_RATE_PER_S = 0.2
BURST_EXTRA = 0.3
IMU = SimulatedImuConfig(scale_error=0.003, seed=7)
CALIBRATED = "gyro, scale calibrated"
SETTLE_S = 5.0  # the base stands after power-up before it moves: the offset is learnt then
LOW_GRIP = 0.2  # the floor's friction coefficient of the model-made slip runs (a dusty floor)


class SlippingEncoders:
    """The plant's wheel angles as slipping encoders would count them (module docstring)."""

    def __init__(self, plant: DynamicPlant, seed: int) -> None:
        self._plant = plant
        self._rng = np.random.default_rng(seed)
        self._last = plant.wheel_angles_rad
        self._extra = [0.0] * 3
        self._burst_until = [-1.0] * 3
        self.burst_s = 0.0
        self.bursts = 0
        self.extra_rad = 0.0
        counts = plant.config.encoder.counts_per_wheel_rev
        self._counts_per_rad = counts / (2.0 * math.pi)

    def counts(self, t_s: float, dt_s: float) -> tuple[int, ...]:
        angles = self._plant.wheel_angles_rad
        speeds = self._plant.wheel_speeds_rad_s
        for i in range(3):
            turn = angles[i] - self._last[i]
            extra = CREEP[i] * turn
            driven = abs(speeds[i]) > 0.5
            starts = self._rng.random() < BURST_RATE_PER_S * dt_s
            if driven and t_s >= self._burst_until[i] and starts:
                self._burst_until[i] = t_s + self._rng.uniform(0.2, 0.5)
                self.bursts += 1
            if t_s < self._burst_until[i] and driven:
                extra += BURST_EXTRA * turn
                self.burst_s += dt_s
            self._extra[i] += extra
            self.extra_rad += abs(extra)
        self._last = angles
        k = self._counts_per_rad
        return tuple(math.floor((a + e) * k) for a, e in zip(angles, self._extra))


@dataclass
class Result:
    heading_end_deg: float
    heading_max_deg: float
    position_end_m: float
    position_rms_m: float
    true_end_vs_reference_m: float


def run(
    trajectory: Trajectory,
    duration_s: float,
    control_on: str,
    seed: int = 1,
    injected=False,
    imu_seed: int = IMU.seed,
) -> dict:
    """One closed loop, the controller fed ``control_on``'s pose; both estimators' errors.
    ``injected``: rigid traction, slip injected at the encoders; else the model's own slip on a
    floor of friction coefficient ``LOW_GRIP``, the encoders counting the wheels' turn."""
    config = DynamicPlantConfig(floor_friction_coefficient=math.inf if injected else LOW_GRIP)
    config = replace(config, velocity_gains=tuned_velocity_gains(GEOMETRY, config))
    plant = DynamicPlant(GEOMETRY, config)
    encoders = SlippingEncoders(plant, seed) if injected else None
    imu = SimulatedImu(replace(IMU, seed=imu_seed))
    controller = PoseController(
        GEOMETRY, ControllerConfig(max_wheel_speed_rad_s=config.max_wheel_speed_rad_s)
    )
    controller.set_trajectory(trajectory)
    wheels = WheelOdometry(GEOMETRY, config.encoder)
    aided = GyroOdometry(GEOMETRY, config.encoder, GyroOdometryConfig(heading_source=GYRO))
    # The same gyro with its scale error calibrated out (gyro_scale_correction).
    calibrated = GyroOdometry(
        GEOMETRY,
        config.encoder,
        GyroOdometryConfig(heading_source=GYRO, scale_correction=1.0 / (1.0 + IMU.scale_error)),
    )
    dt = 1.0 / RATE_HZ
    imu.sample(0.0, plant.pose)
    worst = {WHEELS: 0.0, GYRO: 0.0, CALIBRATED: 0.0}
    squares = {WHEELS: 0.0, GYRO: 0.0, CALIBRATED: 0.0}
    kinds = {SPIN: 0, SKID: 0}
    command = (0.0, 0.0, 0.0)
    for k in range(round((SETTLE_S + duration_s) * RATE_HZ) + 1):
        t = k * dt
        if k:
            plant.step(command, dt)
            sample = imu.sample(t, plant.pose, plant.body_twist)
            aided.add_imu(sample)
            calibrated.add_imu(sample)
        counts = plant.encoder_counts if encoders is None else encoders.counts(t, dt)
        estimate = wheels.update(t, counts)
        commanded = any(c != 0.0 for c in command)
        fused = aided.update(estimate, commanded)
        for episode in fused.ended:
            kinds[episode.kind] += 1
        poses = {
            WHEELS: estimate.pose,
            GYRO: fused.odometry.pose,
            CALIBRATED: calibrated.update(estimate, commanded).odometry.pose,
        }
        truth = plant.pose
        for name, pose in poses.items():
            worst[name] = max(worst[name], abs(wrap_angle(pose.theta - truth.theta)))
            squares[name] += (pose.x - truth.x) ** 2 + (pose.y - truth.y) ** 2
        if t >= SETTLE_S - 1e-9:  # the path's clock starts when the base has stood SETTLE_S
            out = controller.step(poses[control_on], t - SETTLE_S, dt)
            command = tuple(out.wheel_speeds_rad_s)
    truth = plant.pose
    reference = trajectory.sample(duration_s).pose
    out = {}
    steps = round((SETTLE_S + duration_s) * RATE_HZ) + 1
    for name, pose in poses.items():
        out[name] = Result(
            math.degrees(wrap_angle(pose.theta - truth.theta)),
            math.degrees(worst[name]),
            math.hypot(pose.x - truth.x, pose.y - truth.y),
            math.sqrt(squares[name] / steps),
            math.hypot(truth.x - reference.x, truth.y - reference.y),
        )
    out["bursts_s"] = 0.0 if encoders is None else encoders.burst_s
    out["bursts"] = 0 if encoders is None else encoders.bursts
    out["kinds"] = kinds
    if encoders is None:  # what the wheels turned beyond their contacts' travel (all wheels)
        rim = np.array(plant.wheel_angles_rad) * GEOMETRY.wheel_radius_m
        out["spin_m"] = float(np.abs(rim - plant.core.slip.contact_travel_m[0]).sum())
    return out


def square(laps: int) -> SampledPath:
    poses = [Pose2D(0.0, 0.0, 0.0)]
    corners = ((1.0, 0.0), (1.0, 1.0), (0.0, 1.0), (0.0, 0.0))
    heading = 0.0
    for _ in range(laps):
        for x, y in corners:
            poses.append(Pose2D(x, y, heading))
            heading += math.pi / 2.0
            poses.append(Pose2D(x, y, heading))
    return SampledPath.timed_by_arc_length(poses, 0.2, 0.0, 1.0)


def print_run(title: str, trajectory: Trajectory, duration_s: float, injected: bool) -> None:
    print(f"\n{title} ({duration_s:.0f} s)")
    print(
        f"  {'controller on':<14} {'estimator':<22} {'heading end':>12} {'|heading| max':>14} "
        f"{'position end':>13} {'(rms)':>9} {'true end vs ref':>16}"
    )
    for control_on in (WHEELS, GYRO):
        start = time.process_time()
        out = run(trajectory, duration_s, control_on, injected=injected)
        for name in (WHEELS, GYRO, CALIBRATED):
            r = out[name]
            print(
                f"  {control_on:<14} {name:<22} {r.heading_end_deg:>10.2f} ° "
                f"{r.heading_max_deg:>12.2f} ° {100 * r.position_end_m:>10.1f} cm "
                f"{100 * r.position_rms_m:>6.1f} cm "
                f"{100 * r.true_end_vs_reference_m:>13.1f} cm"
            )
        made = (
            f"{out['bursts']} spin bursts injected, {out['bursts_s']:.1f} wheel-s"
            if injected
            else f"the wheels' rims turned {100 * out['spin_m']:.1f} cm more than their contacts"
        )
        w, gy = out[WHEELS], out[GYRO]
        print(
            f"  ({made}; episodes detected: {out['kinds'][SPIN]} spin, {out['kinds'][SKID]} "
            f"skid; gyro/wheels: heading error {_ratio(w.heading_end_deg, gy.heading_end_deg)}"
            f" smaller, position {_ratio(w.position_end_m, gy.position_end_m)} (rms "
            f"{_ratio(w.position_rms_m, gy.position_rms_m)}); "
            f"{time.process_time() - start:.0f} s CPU)"
        )


def _ratio(wheels: float, gyro: float) -> str:
    return f"{abs(wheels) / abs(gyro):.1f}×" if gyro else "∞×"


def standing(duration_s: float) -> None:
    """Zero commands on the dynamic plant; three gyro-mode estimators on the same samples."""
    print(f"\nstanding still {duration_s / 60:.0f} min (zero commands), gyro offset 0.5 °/s")
    # Rigid traction: at rest nothing slips, and the rigid model is the faster one.
    plant = DynamicPlant(GEOMETRY, DynamicPlantConfig(floor_friction_coefficient=math.inf))
    imu = SimulatedImu(IMU)
    variants = {
        "no offset estimate": GyroOdometryConfig(
            heading_source=GYRO, estimate_offset=False, hold_heading_when_still=False
        ),
        "offset estimate": GyroOdometryConfig(heading_source=GYRO, hold_heading_when_still=False),
        "offset estimate + hold (default)": GyroOdometryConfig(heading_source=GYRO),
    }
    estimators = {
        name: GyroOdometry(GEOMETRY, plant.config.encoder, c) for name, c in variants.items()
    }
    wheels = WheelOdometry(GEOMETRY, plant.config.encoder)
    dt = 1.0 / RATE_HZ
    imu.sample(0.0, plant.pose)
    for k in range(round(duration_s * RATE_HZ) + 1):
        t = k * dt
        if k:
            plant.step((0.0, 0.0, 0.0), dt)
            sample = imu.sample(t, plant.pose)
            for estimator in estimators.values():
                estimator.add_imu(sample)
        estimate = wheels.update(t, plant.encoder_counts)
        for estimator in estimators.values():
            out = estimator.update(estimate)
    truth = plant.pose.theta
    print(f"  wheels only: {math.degrees(wrap_angle(estimate.pose.theta - truth)):.4f}°")
    for name, estimator in estimators.items():
        out = estimator.estimate
        turn = math.degrees(estimator.pose_unwrapped.theta - truth)
        print(
            f"  {name:<33} turn {turn:>9.4f}°   offset {math.degrees(out.gyro_offset_rad_s):.5f} "
            f"± {math.degrees(out.gyro_offset_std_rad_s):.5f} °/s (part now "
            f"{math.degrees(imu.offset_rad_s):.5f} °/s)"
        )


def heading_spread(seeds: int) -> None:
    """The square's calibrated heading error over other draws of the part's noise and offset
    walk (the plant, and so the wheels' error, the same each time)."""
    path = square(10)
    errors, wheels = [], 0.0
    for k in range(seeds):
        out = run(path, path.duration_s + 2.0, WHEELS, imu_seed=IMU.seed + 1 + k)
        errors.append(out[CALIBRATED].heading_end_deg)
        wheels = out[WHEELS].heading_end_deg
    spread = np.array(errors)
    ratios = np.abs(wheels) / np.abs(spread)
    rms = math.sqrt(float(np.mean(spread**2)))
    print(
        f"\nsquare, 10 laps, {seeds} more draws of the part (seeds {IMU.seed + 1}.."
        f"{IMU.seed + seeds}), gyro scale calibrated: heading error at the end "
        f"{', '.join(f'{e:.2f}' for e in errors)} °; rms {rms:.2f}°; wheels {wheels:.2f}° -> "
        f"ratio median {float(np.median(ratios)):.1f}×, ≥ 10× in {int(np.sum(ratios >= 10.0))} "
        f"of {seeds}"
    )


def main() -> None:
    if "--spread" in sys.argv[1:]:
        heading_spread(int(sys.argv[sys.argv.index("--spread") + 1]))
        return
    quick = "--quick" in sys.argv[1:]
    injected = "--injected" in sys.argv[1:]
    circle = CircleTrajectory(0.0, 0.0, 0.2, 0.0, 0.6, heading_rad=math.pi / 2)
    slip = (
        f"slip injected at the encoders (creep {', '.join(f'{100 * c:.1f}' for c in CREEP)} %, "
        f"bursts +{100 * BURST_EXTRA:.0f} % at {BURST_RATE_PER_S}/s per driven wheel)"
        if injected
        else f"slip made by the model on a low-grip floor (μ = {LOW_GRIP})"
    )
    print(
        "gyro-aided vs wheels-only odometry, dynamic plant (tuned board loop), 50 Hz; "
        f"{slip}; gyro "
        f"{math.degrees(IMU.spec.noise_density_rad_s_rt_hz):.3f} °/s/√Hz, offset "
        f"{math.degrees(IMU.offset_rad_s):.1f} °/s, scale error {100 * IMU.scale_error:.1f} %"
    )
    print_run("exp-6.3 circle at twice the paper's speed (ω_r = 0.6 rad/s)", circle, 40.0, injected)
    laps = 1 if quick else 10
    path = square(laps)
    title = f"1 m square, {laps} lap(s), turning at the corners"
    print_run(title, path, path.duration_s + 2.0, injected)
    standing(60.0 if quick else 600.0)


if __name__ == "__main__":
    main()
