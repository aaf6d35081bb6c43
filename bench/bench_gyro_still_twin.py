"""A base standing still on the coupled twin, its heading from the board's gyro (figures only).

The twin is the firmware ELF in simavr with the LSM6DSO modelled on its SPI pins
(``SimavrBoard(plant="dynamic", imu=True)``: the part's zero-rate offset 0.5 °/s walking by
3·10⁻⁴ °/s/√s, its noise density, quantisation and range, firmware/sim/sim_imu.c), driving the
dynamic base. The real host stack reads it over its pty in lock-step: ``SerialBackend`` and
``BaseDriver`` with the gyro as heading source (the driver's default: offset learnt while the
wheels stand, heading held while still), updated every 20 ms as the driver node's timer does.
Two more estimators take the very same board samples: without the offset estimate, and with it
but without the hold. The wheels get zero commands for ``--minutes`` (default 10).

Printed: how far each estimate turned against the model's true heading, the offset learnt
against the part's, and the wheels-only heading for reference. Takes ~10 min of wall time on a
free core (the twin runs about 1.2× real time).

Run: python bench/bench_gyro_still_twin.py [--minutes 10]
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

from omni_base.drivers.base_driver import BaseDriver
from omni_base.drivers.firmware_files import SimavrUnavailableError
from omni_base.drivers.serial_backend import SerialBackend
from omni_base.drivers.serial_config import SerialConfig
from omni_base.drivers.simavr_harness import SimavrBoard
from omni_base.gyro_odometry import GYRO, GyroOdometry, GyroOdometryConfig
from omni_base.kinematics import BaseGeometry
from omni_base.odometry import EncoderConfig
from omni_base.sim.dynamics import DynamicPlantConfig, tuned_velocity_gains

DT_S = 0.02  # the driver node's timer (50 Hz)
CHUNK_S = 0.005  # the board runs 5 ms, then the host polls


def still(minutes: float) -> None:
    geometry = BaseGeometry()
    gains = tuned_velocity_gains(geometry, DynamicPlantConfig())
    with tempfile.TemporaryDirectory(prefix="omni_still_") as tmp:
        board = SimavrBoard(str(Path(tmp) / "board"), geometry, plant="dynamic", imu=True)
        backend = SerialBackend(SerialConfig(port=board.port_path, velocity_gains=gains))
        driver = BaseDriver(
            backend, geometry, EncoderConfig(), heading=GyroOdometryConfig(heading_source=GYRO)
        )
        variants = {
            "no offset estimate": GyroOdometryConfig(
                heading_source=GYRO, estimate_offset=False, hold_heading_when_still=False
            ),
            "offset estimate, no hold": GyroOdometryConfig(
                heading_source=GYRO, hold_heading_when_still=False
            ),
        }
        extras = {n: GyroOdometry(geometry, EncoderConfig(), c) for n, c in variants.items()}
        to_driver = driver.add_imu_sample

        def tee(sample):  # the same board samples to every estimator
            for estimator in extras.values():
                estimator.add_imu(sample)
            return to_driver(sample)

        driver.add_imu_sample = tee
        wall0, t, k = time.monotonic(), 0.0, 0
        end_s = minutes * 60.0
        per_tick = round(DT_S / CHUNK_S)
        yaw0 = None
        try:
            while t < end_s:
                k += 1
                t = k * CHUNK_S
                if k % per_tick == 0:
                    driver.set_wheel_command((0.0, 0.0, 0.0), t)
                board.step(t)
                estimate = driver.update(t)
                if estimate is not None:
                    for estimator in extras.values():
                        estimator.update(estimate)
                    if yaw0 is None:
                        yaw0 = board.model.imu_true_yaw_rad
            model = board.model
        finally:
            driver.close()
            board.close()
    wall_s = time.monotonic() - wall0
    truth = model.imu_true_yaw_rad
    print(
        f"standing still {minutes:g} min on the twin (board gyro, lock-step, {wall_s:.0f} s wall); "
        f"the base's true heading turned {math.degrees(truth - (yaw0 or 0.0)):.5f}°"
    )
    print(f"  wheels only: {math.degrees(driver.estimate.pose.theta - truth):.4f}°")
    rows = {"offset estimate + hold (the driver's default)": driver.heading, **extras}
    for name, estimator in rows.items():
        aided, theta = estimator.estimate, estimator.pose_unwrapped.theta
        print(
            f"  {name:<46} turn {math.degrees(theta - truth):>10.4f}°   offset "
            f"{math.degrees(aided.gyro_offset_rad_s):.5f} ± "
            f"{math.degrees(aided.gyro_offset_std_rad_s):.5f} °/s"
        )
    print(f"  the part's offset at the end: {math.degrees(model.imu_offset_rad_s):.5f} °/s")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    args = parser.parse_args()
    try:
        still(args.minutes)
    except SimavrUnavailableError as exc:
        print(f"skipped: {exc}", file=sys.stderr)
        return 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
