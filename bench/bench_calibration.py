"""Calibration figures, printed; the pass/fail versions are in test/test_calibration.py.

A simulated base built with R = 0.0515 m and L = 0.236 m runs with controller and odometry
configured 0.05 / 0.23. The calibration routine (2 turns in place, 1 m along x, 1 m along y) is
driven open loop, as ``ros2 run omni_base calibrate`` drives it through cmd_vel; R and L are
estimated from the ground truth (least squares) and from what a tape measure would read; then
exp-6.3 runs before and after, and its ground-truth tracking RMS is compared (the baseline is the
run with the configured geometry, measured here). Target: R and L within 0.5 %, RMS ≥ 2× better.

Twice: the realistic plant without slip (R is then the built radius), and with the default slip
(the ground loses ~0.8 % of the wheel travel, so the R to find is the rolling radius
R·(1 − E[slip])).

Run: python bench/bench_calibration.py
"""

from __future__ import annotations

import time

from omni_base.kinematics import BaseGeometry
from omni_base.sim.simulation import PlantConfig
from omni_base.tools.calibration import simulated_study

TRUE = BaseGeometry(wheel_radius_m=0.0515, base_radius_m=0.236)
CONFIGURED = BaseGeometry(wheel_radius_m=0.05, base_radius_m=0.23)


def main() -> None:
    for label, config in (
        ("realistic plant, slip_std 0", PlantConfig(slip_std=0.0)),
        ("realistic plant, default slip_std 0.01", PlantConfig()),
    ):
        start = time.perf_counter()
        study = simulated_study(TRUE, CONFIGURED, config, rate_hz=50.0)
        elapsed = time.perf_counter() - start
        print(f"--- {label} (50 Hz, {elapsed:.2f} s)")
        for line in study.lines():
            print(line)


if __name__ == "__main__":
    main()
