"""Batch closed loops against the scalar loop, measured in the same run (no pass/fail here).

1000 runs of exp-6.3 (the §6.3 circle, 40 s) at 1 kHz on the realistic plant (noise on, one seed
per run) through ``omni_base.sim.batch``, against ``closed_loop.run_case`` on the same scenario,
plant
and rate. Target: the per-run cost of the batch at least 50× below the scalar loop's. Printed:
runs/s of both and the ratio, in CPU time of this process (steady on a shared machine, where
wall time swings with the other processes) and in wall time, and the batch's memory peak
(tracemalloc: numpy reports its buffers there) beside the process's peak RSS.

``--plant dynamic`` measures the dynamic plant instead (``DynamicsCore``'s array path against
``DynamicPlant``, no noise: every run is the same, so the check compares them), with the same
figures.

Run: python bench/bench_batch.py [RUNS] [--plant realistic|dynamic]
"""

from __future__ import annotations

import argparse
import resource
import time
import tracemalloc

import numpy as np

from omni_base.control import ControllerConfig
from omni_base.kinematics import BaseGeometry
from omni_base.sim.batch import scenario_batch
from omni_base.sim.closed_loop import run_case
from omni_base.sim.dynamics import DynamicPlantConfig
from omni_base.sim.scenarios import PAPER_BASE_RADIUS_M, SCENARIOS
from omni_base.sim.simulation import PlantConfig

GEOMETRY = BaseGeometry(base_radius_m=PAPER_BASE_RADIUS_M)
SCALAR_RUNS = 3  # (the dynamic plant: 1, its runs are all alike)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="?", type=int, default=1000)
    parser.add_argument("--plant", choices=("realistic", "dynamic"), default="realistic")
    args = parser.parse_args()
    runs, plant = args.runs, args.plant
    scenario = SCENARIOS["exp-6.3"]
    config = ControllerConfig()
    what = "ripple and slip on" if plant == "realistic" else "default robot, board's loop"
    print(f"exp-6.3, {scenario.duration_s:.0f} s at 1 kHz, {plant} plant ({what})")

    def plant_config(seed: int) -> PlantConfig | DynamicPlantConfig:
        return PlantConfig(seed=seed) if plant == "realistic" else DynamicPlantConfig()

    start, cpu = time.perf_counter(), time.process_time()
    scalar_rms = []
    scalar_runs = SCALAR_RUNS if plant == "realistic" else 1
    for seed in range(scalar_runs):
        case = run_case(
            GEOMETRY,
            config,
            scenario.start,
            trajectory=scenario.trajectory,
            plant=plant,
            plant_config=plant_config(seed),
            rate_hz=1000.0,
            duration_s=scenario.duration_s,
        )
        scalar_rms.append(case.summary(is_trajectory=True).tracking_rms_m)
    scalar_s = (time.perf_counter() - start) / scalar_runs
    scalar_cpu = (time.process_time() - cpu) / scalar_runs
    print(
        f"  scalar closed loop : {scalar_cpu:8.3f} s CPU per run ({1.0 / scalar_cpu:8.2f} runs/s); "
        f"wall {scalar_s:.3f} s"
    )

    def batch(duration_s: float):
        return scenario_batch(
            scenario,
            GEOMETRY,
            config,
            np.tile(config.kp, (runs, 1)),
            np.tile(config.ki, (runs, 1)),
            plant=plant,
            seed=0,
            rate_hz=1000.0,
            duration_s=duration_s,
        )

    start, cpu = time.perf_counter(), time.process_time()
    result = batch(scenario.duration_s)
    batch_s = time.perf_counter() - start
    batch_cpu = time.process_time() - cpu
    # tracemalloc slows every numpy allocation, so the memory peak has a run of its own; a short
    # one suffices, as a batch keeps no time series (its state does not grow with duration).
    tracemalloc.start()
    batch(2.0)
    _, peak_bytes = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    per_run, per_run_cpu = batch_s / runs, batch_cpu / runs
    print(
        f"  batch, {runs} runs  : {batch_cpu:8.3f} s CPU in all, {per_run_cpu * 1e3:.2f} ms per "
        f"run ({runs / batch_cpu:8.1f} runs/s); wall {batch_s:.3f} s"
    )
    print(
        f"  per-run speed-up   : {scalar_cpu / per_run_cpu:8.1f}× CPU, "
        f"{scalar_s / per_run:.1f}× wall   (target ≥ 50×)"
    )
    print(
        f"  memory peak        : {peak_bytes / 2**20:8.1f} MiB traced in the batch (2 s run); "
        f"process max RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB"
    )
    rms = result.tracking_rms_m
    print(
        f"  check              : tracking RMS over the runs {1e3 * rms.mean():.2f} ± "
        f"{1e3 * rms.std():.2f} mm; the scalar runs: "
        + ", ".join(f"{1e3 * v:.2f}" for v in scalar_rms)
        + " mm"
    )


if __name__ == "__main__":
    main()
