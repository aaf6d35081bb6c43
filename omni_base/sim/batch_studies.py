"""Studies made of batches (``omni_base.sim.batch``): K_p × K_I sweeps, Monte Carlo over plant
perturbations, the plant comparison table, and the progress bar they show on long runs."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from omni_base.control import ControllerConfig
from omni_base.kinematics import BaseGeometry
from omni_base.sim.batch import (
    BatchResult,
    perturbation_values,
    scenario_batch,
)
from omni_base.sim.dynamics import DynamicPlantConfig, tuned_velocity_gains
from omni_base.sim.scenarios import Scenario
from omni_base.sim.simulation import PLANT_KINDS, PlantConfig


class ProgressBar:
    """A one-line progress bar on a stream, shown only once a run has taken ``after_s``."""

    def __init__(self, stream, label: str, after_s: float = 2.0, width: int = 30) -> None:
        self.stream, self.label, self.after_s, self.width = stream, label, after_s, width
        self.start = time.perf_counter()
        self.shown = False

    def __call__(self, done: int, total: int) -> None:
        elapsed = time.perf_counter() - self.start
        if elapsed < self.after_s and done < total:
            return
        if not self.shown and done >= total:
            return  # finished before it was worth showing
        self.shown = True
        filled = round(self.width * done / total)
        eta = elapsed * (total - done) / max(done, 1)
        self.stream.write(
            f"\r{self.label} [{'#' * filled}{'.' * (self.width - filled)}] "
            f"{100 * done / total:5.1f} %  {elapsed:6.1f} s, {eta:5.1f} s left"
        )
        if done >= total:
            self.stream.write("\n")
        self.stream.flush()


SWEEP_METRICS: dict[str, str] = {
    "tracking_rms_m": "tracking RMS [m]",
    "final_position_error_m": "final position error [m]",
    "time_to_band_s": "time into the 1 % band [s]",
    "overshoot_fraction": "overshoot [fraction of |e0|]",
}


@dataclass(frozen=True)
class SweepResult:
    """A K_p × K_I grid (same gain on x, y and θ): each metric as a len(kp) × len(ki) array.

    Over the cases and seeds of one pair, ``time_to_band_s`` is the worst (NaN if any run never
    stays in the band) and the others are the mean.
    """

    kp_values: np.ndarray
    ki_values: np.ndarray
    metrics: dict[str, np.ndarray]
    runs: int

    def best(self, metric: str) -> tuple[float, float, tuple[int, int]]:
        """The pair with the smallest ``metric`` (a NaN cell never wins): (kp, ki, (i, j))."""
        grid = self.metrics[metric]
        if np.all(np.isnan(grid)):
            raise ValueError(f"{metric} is undefined for every pair (NaN)")
        i, j = np.unravel_index(np.nanargmin(grid), grid.shape)
        return float(self.kp_values[i]), float(self.ki_values[j]), (int(i), int(j))


def sweep(
    scenario: Scenario,
    geometry: BaseGeometry,
    controller_config: ControllerConfig,
    kp_values: Sequence[float],
    ki_values: Sequence[float],
    *,
    seeds: int = 1,
    **kwargs,
) -> SweepResult:
    """Every (kp, ki) pair × every case of ``scenario`` × ``seeds`` noise draws, as one batch."""
    kp_values, ki_values = np.asarray(kp_values, float), np.asarray(ki_values, float)
    if seeds < 1:
        raise ValueError(f"seeds must be >= 1, got {seeds!r}")
    cases = scenario.n_cases
    grid_kp, grid_ki = np.meshgrid(kp_values, ki_values, indexing="ij")
    pairs = np.column_stack([grid_kp.ravel(), grid_ki.ravel()])
    per_pair = cases * seeds
    repeated = np.repeat(pairs, per_pair, axis=0)
    case_index = np.tile(np.arange(cases), len(pairs) * seeds)
    result = scenario_batch(
        scenario,
        geometry,
        controller_config,
        np.repeat(repeated[:, :1], 3, axis=1),
        np.repeat(repeated[:, 1:], 3, axis=1),
        cases=case_index if scenario.goals else None,
        **kwargs,
    )
    shape = (len(kp_values), len(ki_values))
    metrics = {}
    for name in SWEEP_METRICS:
        values = getattr(result, name).reshape(len(pairs), per_pair)
        if name == "time_to_band_s":
            metrics[name] = np.where(
                np.isnan(values).any(axis=1), np.nan, np.nanmax(values, axis=1, initial=0.0)
            ).reshape(shape)
        else:
            metrics[name] = values.mean(axis=1).reshape(shape)
    return SweepResult(kp_values, ki_values, metrics, result.runs)


def montecarlo(
    scenario: Scenario,
    geometry: BaseGeometry,
    controller_config: ControllerConfig,
    *,
    runs: int,
    perturb: float,
    plant: str = "realistic",
    plant_config: PlantConfig | DynamicPlantConfig | None = None,
    seed: int = 0,
    **kwargs,
) -> BatchResult:
    """``runs`` runs of ``scenario`` (cases in turn) with the config's gains, the plant's
    parameters each × (1 + U(−perturb, perturb)) per run (``PERTURBED[plant]``) and, on the
    realistic plant, its own noise."""
    if runs < 1:
        raise ValueError(f"runs must be >= 1, got {runs!r}")
    if plant_config is None:
        plant_config = DynamicPlantConfig() if plant == "dynamic" else PlantConfig()
    rng = np.random.default_rng(seed)
    values = perturbation_values(plant, geometry, plant_config, runs, perturb, rng)
    return scenario_batch(
        scenario,
        geometry,
        controller_config,
        np.tile(controller_config.kp, (runs, 1)),
        np.tile(controller_config.ki, (runs, 1)),
        plant=plant,
        plant_config=plant_config,
        parameters=values,
        seed=seed + 1,
        **kwargs,
    )


@dataclass(frozen=True)
class ComparisonRow:
    """One scenario, law and plant: the worst case of the scenario's cases."""

    scenario: str
    law: str  # "15", "16" or "18"
    plant: str
    final_position_error_m: float
    final_heading_error_rad: float
    time_to_band_s: float  # NaN: some case never stays in the 1 % band
    tracking_rms_m: float  # NaN for point goals
    overshoot_fraction: float
    pwm_saturated_fraction: float  # NaN except on the dynamic plant


COMPARISON_PLANTS: tuple[str, ...] = ("ideal", "realistic", "dynamic", "dynamic+tuned")
"""Plants of ``compare_plants``: "dynamic+tuned" is the dynamic plant with the board's loop gains
placed on its model (``tuned_velocity_gains``), the dynamics-aware variant."""


def comparison_plant(
    name: str, geometry: BaseGeometry
) -> tuple[str, PlantConfig | DynamicPlantConfig | None]:
    """(plant kind, plant config) of a ``COMPARISON_PLANTS`` name."""
    if name == "dynamic+tuned":
        config = DynamicPlantConfig()
        return "dynamic", replace(config, velocity_gains=tuned_velocity_gains(geometry, config))
    if name not in PLANT_KINDS:
        raise ValueError(f"unknown plant {name!r}; choose from {', '.join(COMPARISON_PLANTS)}")
    return name, None


def compare_plants(
    geometry: BaseGeometry,
    scenarios: Sequence[Scenario],
    plants: Sequence[str] = COMPARISON_PLANTS,
    *,
    rate_hz: float = 1000.0,
    progress: Callable[[str], None] | None = None,
) -> list[ComparisonRow]:
    """Every scenario on every plant with the paper's gains: law (15) and (16) for point goals,
    (18) for trajectories; all cases of a scenario in one batch, noise seed 0."""
    rows = []
    for scenario in scenarios:
        laws = ("pi", "saturated") if scenario.goals else ("pi",)
        for law in laws:
            config = ControllerConfig(law=law)
            runs = scenario.n_cases
            for name in plants:
                kind, plant_config = comparison_plant(name, geometry)
                if progress is not None:
                    progress(f"{scenario.name} law {law} {name}")
                r = scenario_batch(
                    scenario,
                    geometry,
                    config,
                    np.tile(config.kp, (runs, 1)),
                    np.tile(config.ki, (runs, 1)),
                    plant=kind,
                    plant_config=plant_config,
                    rate_hz=rate_hz,
                )
                band = r.time_to_band_s
                rows.append(
                    ComparisonRow(
                        scenario.name,
                        "18"
                        if scenario.trajectory is not None
                        else ("15" if law == "pi" else "16"),
                        name,
                        float(r.final_position_error_m.max()),
                        float(r.final_heading_error_rad.max()),
                        float("nan") if np.isnan(band).any() else float(band.max()),
                        float(r.tracking_rms_m.max()),
                        float(r.overshoot_fraction.max()),
                        float(r.pwm_saturated_fraction.max()) if kind == "dynamic" else math.nan,
                    )
                )
    return rows


def comparison_table(rows: Sequence[ComparisonRow]) -> str:
    """Markdown: one line per scenario and law, one column per plant.

    A cell is the worst case's final position error, then its tracking RMS (trajectories) or
    its time into the 1 % band (point goals; "never"), then on dynamic plants the share of board
    ticks with a wheel at full duty.
    """
    plants = list(dict.fromkeys(r.plant for r in rows))
    keys = list(dict.fromkeys((r.scenario, r.law) for r in rows))
    by_key = {(r.scenario, r.law, r.plant): r for r in rows}
    lines = [
        "| scenario | law | " + " | ".join(plants) + " |",
        "|---|---|" + "---|" * len(plants),
    ]
    for scenario, law in keys:
        cells = []
        for plant in plants:
            r = by_key[(scenario, law, plant)]
            if math.isnan(r.tracking_rms_m):
                band = "never" if math.isnan(r.time_to_band_s) else f"{r.time_to_band_s:.2g} s"
                second = f"band {band}"
            else:
                second = f"RMS {_mm(r.tracking_rms_m)}"
            cell = f"{_mm(r.final_position_error_m)}, {second}"
            if not math.isnan(r.pwm_saturated_fraction):
                cell += f", PWM sat {100 * r.pwm_saturated_fraction:.0f} %"
            cells.append(cell)
        lines.append(f"| {scenario} | ({law}) | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _mm(metres: float) -> str:
    mm = 1e3 * metres
    return f"{mm:.2g} mm" if mm < 1000 else f"{metres:.3g} m"
