"""PNG figures (needs matplotlib): closed-loop runs in the manner of the paper's figures 4–7, gain
sweep heat maps and Monte Carlo histograms.

``plot_results`` draws a simulated scenario; ``plot_runs`` draws any runs (simulated or recorded
on a live base, see ``omni_base.tools.run_report``) one row each: path, errors and wheel speeds.
Both
use the same panel functions, so a live run and its simulation look alike.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from omni_base.sim.batch import BatchResult
from omni_base.sim.batch_studies import SWEEP_METRICS, SweepResult
from omni_base.sim.closed_loop import CaseResult
from omni_base.sim.scenarios import Scenario

HEADING_MARKS = 12  # heading arrows drawn along each path


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")  # files only; no display is needed or wanted
    import matplotlib.pyplot as plt

    return plt


def draw_paths(ax: Any, results: Sequence[CaseResult], goals: bool, title: str) -> None:
    """Actual paths solid, desired dashed, heading arrows along the actual path."""
    span = max(np.ptp(np.concatenate([r.pose[:, :2] for r in results]), axis=0).max(), 1e-3)
    arrow = 0.04 * span
    for r in results:
        line = ax.plot(r.pose[:, 0], r.pose[:, 1], lw=1.2)[0]
        color = line.get_color()
        ax.plot(r.reference[:, 0], r.reference[:, 1], "--", color=color, lw=0.8, alpha=0.7)
        if goals:
            ax.plot(r.reference[-1, 0], r.reference[-1, 1], "x", color=color)
        idx = np.linspace(0, len(r.t_s) - 1, HEADING_MARKS).astype(int)
        ax.quiver(
            r.pose[idx, 0],
            r.pose[idx, 1],
            np.cos(r.pose[idx, 2]) * arrow,
            np.sin(r.pose[idx, 2]) * arrow,
            color=color,
            angles="xy",
            scale_units="xy",
            scale=1.0,
            width=0.003,
        )
    ax.set_title(title)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)


def draw_errors(ax: Any, results: Sequence[CaseResult]) -> None:
    """Position error [m] solid and abs(heading error) [rad] dotted, log scale, against time."""
    for i, r in enumerate(results):
        color = f"C{i % 10}"
        ax.semilogy(r.t_s, np.maximum(r.position_error_m, 1e-12), color=color, lw=1.0)
        ax.semilogy(r.t_s, np.maximum(np.abs(r.heading_error_rad), 1e-12), ":", color=color, lw=1)
    ax.set_title("error: position [m] solid, heading [rad] dotted")
    ax.set_xlabel("t [s]")
    ax.grid(True, which="both", alpha=0.3)


def draw_wheel_speeds(ax: Any, results: Sequence[CaseResult]) -> None:
    """Commanded motor speeds of every wheel (rad/s) against time, one line style per case."""
    styles = ("-", "--", ":", "-.")
    for k, r in enumerate(results):
        for i in range(r.wheel_speeds_rad_s.shape[1]):
            ax.plot(
                r.t_s,
                r.wheel_speeds_rad_s[:, i],
                styles[k % len(styles)],
                color=f"C{i % 10}",
                lw=0.9,
                label=f"ω_{i + 1}" if k == 0 else None,
            )
    ax.set_title("wheel speed commands [rad/s]")
    ax.set_xlabel("t [s]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize="small")


def plot_results(path: str, scenario: Scenario, results: Sequence[CaseResult]) -> None:
    """Paths (desired dashed, actual solid, heading arrows) and errors against time."""
    plt = _pyplot()
    fig, (ax_path, ax_err) = plt.subplots(1, 2, figsize=(13, 5.5))
    draw_paths(
        ax_path,
        results,
        bool(scenario.goals),
        f"{scenario.name}: paths (solid actual, dashed desired)",
    )
    draw_errors(ax_err, results)
    fig.suptitle(scenario.title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_runs(
    path: str, runs: Sequence[tuple[str, Sequence[CaseResult], bool]], title: str = ""
) -> None:
    """One row per run (label, cases, goals?): path vs reference, errors, wheel speeds.

    The error and wheel-speed axes are shared between rows, so runs compare at a glance.
    """
    plt = _pyplot()
    n = len(runs)
    if n == 0:
        raise ValueError("no runs to plot")
    fig, axes = plt.subplots(n, 3, figsize=(17, 5.0 * n), squeeze=False)
    for row, (label, results, goals) in enumerate(runs):
        draw_paths(axes[row, 0], results, goals, f"{label}: path (solid), reference (dashed)")
        draw_errors(axes[row, 1], results)
        draw_wheel_speeds(axes[row, 2], results)
        if row:
            axes[row, 1].sharey(axes[0, 1])
            axes[row, 2].sharey(axes[0, 2])
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_sweep(path: str, scenario: Scenario, result: SweepResult, metric: str) -> None:
    """One heat map per metric over (K_I, K_p); the best pair by ``metric`` starred."""
    plt = _pyplot()
    names = [m for m in SWEEP_METRICS if not np.all(np.isnan(result.metrics[m]))]
    fig, axes = plt.subplots(1, len(names), figsize=(4.6 * len(names), 4.2), squeeze=False)
    kp, ki, _ = result.best(metric)
    for ax, name in zip(axes[0], names):
        grid = np.ma.masked_invalid(result.metrics[name])
        dk = np.diff(result.ki_values).mean() / 2 if len(result.ki_values) > 1 else 0.5
        dp = np.diff(result.kp_values).mean() / 2 if len(result.kp_values) > 1 else 0.5
        extent = (
            result.ki_values[0] - dk,
            result.ki_values[-1] + dk,
            result.kp_values[0] - dp,
            result.kp_values[-1] + dp,
        )
        image = ax.imshow(grid, origin="lower", aspect="auto", extent=extent, cmap="viridis_r")
        fig.colorbar(image, ax=ax)
        ax.plot(ki, kp, "*", color="red", ms=12, label=f"best by {metric}")
        ax.set_title(SWEEP_METRICS[name] + (" (white: never)" if name == "time_to_band_s" else ""))
        ax.set_xlabel("K_I [1/s²]")
        ax.set_ylabel("K_p [1/s]")
    axes[0][0].legend(loc="upper right", fontsize=8)
    fig.suptitle(f"{scenario.name}: {result.runs} runs; best K_p = {kp:g}, K_I = {ki:g}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_montecarlo(path: str, scenario: Scenario, result: BatchResult, perturb: float) -> None:
    """Histograms of the final position and heading errors (and tracking RMS) over the runs."""
    plt = _pyplot()
    series = [
        ("final position error [mm]", 1e3 * result.final_position_error_m),
        ("final heading error [deg]", np.degrees(result.final_heading_error_rad)),
    ]
    if not np.all(np.isnan(result.tracking_rms_m)):
        series.append(("tracking RMS [mm]", 1e3 * result.tracking_rms_m))
    fig, axes = plt.subplots(1, len(series), figsize=(4.6 * len(series), 3.8), squeeze=False)
    for ax, (label, values) in zip(axes[0], series):
        ax.hist(values, bins=40, color="tab:blue", alpha=0.8)
        ax.axvline(np.percentile(values, 95), color="tab:red", ls="--", label="95th percentile")
        ax.set_xlabel(label)
        ax.set_ylabel("runs")
        ax.grid(True, alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.suptitle(f"{scenario.name}: {result.runs} runs, plant parameters ±{100 * perturb:g} %")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_plant_comparison(
    path: str, panels: Sequence[tuple[Scenario, dict[str, CaseResult]]], rate_hz: float
) -> None:
    """Where the kinematic design holds and where it breaks: one panel per scenario case.

    Point goals and trajectories: position error against time (log); a trajectory whose error
    never falls below 1 cm (the infeasible sim-5.2): its paths against the reference instead.
    """
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(panels), figsize=(5.4 * len(panels), 4.4), squeeze=False)
    for ax, (scenario, results) in zip(axes[0], panels):
        infeasible = all(r.position_error_m[-1] > 0.01 for r in results.values())
        for name, r in results.items():
            if infeasible:
                ax.plot(r.pose[:, 0], r.pose[:, 1], lw=1.2, label=name)
            else:
                ax.semilogy(r.t_s, np.maximum(r.position_error_m, 1e-6), lw=1.0, label=name)
        if infeasible:
            ref = next(iter(results.values())).reference
            ax.plot(ref[:, 0], ref[:, 1], "k--", lw=0.8, label="reference")
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_xlabel("x [m]")
            ax.set_ylabel("y [m]")
            ax.set_title(f"{scenario.name}: paths (the motors cannot keep up)")
        else:
            ax.set_xlabel("t [s]")
            ax.set_ylabel("position error [m]")
            ax.set_title(f"{scenario.name}: position error")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"kinematic laws (15)/(18), paper gains, {rate_hz:g} Hz: ideal to dynamic plant")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
