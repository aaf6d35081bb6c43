"""Core speed figures, measured against baselines in the same run (no pass/fail here).

1. Controller step (pose, reference → three wheel speeds) against a naive numpy step, the way a
   first implementation straight from the paper looks: P(θ) built with np.array and
   np.linalg.inv(P) taken every tick, errors and integral as small arrays. Target: ≥ 10× faster.
2. Closed-loop simulation: all eight paper scenarios, ideal plant, 1 kHz, in steps per second.
   Target: the whole sweep in under 2.5 s on the reference machine (2 cores).

Run: python bench/bench_core.py
"""

from __future__ import annotations

import time
import timeit

import numpy as np

from omni_base.control import ControllerConfig, PoseController
from omni_base.kinematics import BaseGeometry, Pose2D
from omni_base.sim.closed_loop import run_scenario
from omni_base.sim.scenarios import SCENARIOS

GEOMETRY = BaseGeometry(wheel_radius_m=0.05, base_radius_m=0.23)
REPEATS = 7


class NaiveNumpyController:
    """Law (15) written the obvious way with numpy, as the baseline."""

    def __init__(self, goal: Pose2D, kp: float = 5.0, ki: float = 0.2) -> None:
        self.goal = np.array(goal, dtype=float)
        self.kp, self.ki = np.eye(3) * kp, np.eye(3) * ki
        self.integral = np.zeros(3)
        self.last_error = np.zeros(3)
        self.last_t: float | None = None

    def step(self, pose: Pose2D, t_s: float, hold_s: float) -> np.ndarray:
        q = np.array(pose, dtype=float)
        e = q - self.goal
        e[2] = np.arctan2(np.sin(e[2]), np.cos(e[2]))
        if self.last_t is not None:
            self.integral = np.clip(
                self.integral + 0.5 * (self.last_error + e) * (t_s - self.last_t), -5.0, 5.0
            )
        self.last_t, self.last_error = t_s, e
        u = -self.kp @ e - self.ki @ self.integral
        th, L = q[2] + 0.5 * u[2] * hold_s, GEOMETRY.base_radius_m
        P = np.array(
            [
                [-np.sin(th), np.cos(th), L],
                [-np.sin(np.pi / 3 - th), -np.cos(np.pi / 3 - th), L],
                [np.sin(np.pi / 3 + th), -np.cos(np.pi / 3 + th), L],
            ]
        )
        P_inv = np.linalg.inv(P)
        omega = P @ u / GEOMETRY.wheel_radius_m
        # The naive way to check the command: map it back through P⁻¹ (eq. 12).
        self.world_velocity = P_inv @ (omega * GEOMETRY.wheel_radius_m)
        return omega


def per_call_us(step, n: int) -> float:
    clock = [0.0]
    pose = Pose2D(0.3, -0.2, 0.4)

    def call() -> None:
        clock[0] += 1e-3
        step(pose, clock[0], 1e-3)

    return min(timeit.repeat(call, number=n, repeat=REPEATS)) / n * 1e6


def main() -> None:
    goal = Pose2D(1.0, 2.0, 0.5)
    fast = PoseController(GEOMETRY, ControllerConfig())
    fast.set_goal(goal)
    naive = NaiveNumpyController(goal)
    # Same inputs, same outputs: the comparison is only fair if both compute the same thing.
    a = fast.step(Pose2D(0.3, -0.2, 0.4), 0.0, 1e-3).wheel_speeds_rad_s
    b = naive.step(Pose2D(0.3, -0.2, 0.4), 0.0, 1e-3)
    assert np.allclose(a, b, atol=1e-9), (a, b)

    t_fast = per_call_us(fast.step, 100_000)
    t_naive = per_call_us(naive.step, 20_000)
    print("controller step (pose → 3 wheel speeds), best of", REPEATS)
    print(f"  omni_base PoseController.step : {t_fast:8.2f} µs")
    print(f"  naive numpy step (np.linalg.inv each tick) : {t_naive:8.2f} µs")
    print(f"  speed-up : {t_naive / t_fast:6.1f}×   (target ≥ 10×)")

    print("closed loop, ideal plant, 1 kHz, all eight scenarios")
    total_steps, start = 0, time.perf_counter()
    for scenario in SCENARIOS.values():
        t0 = time.perf_counter()
        results = run_scenario(scenario, GEOMETRY, rate_hz=1000.0)
        steps = sum(len(r.t_s) for r in results)
        total_steps += steps
        dt = time.perf_counter() - t0
        print(f"  {scenario.name}: {steps:7d} steps in {dt:6.3f} s  ({steps / dt:9.0f} steps/s)")
    elapsed = time.perf_counter() - start
    print(
        f"  all: {total_steps} steps in {elapsed:.3f} s ({total_steps / elapsed:.0f} steps/s;"
        " target < 2.5 s)"
    )


if __name__ == "__main__":
    main()
