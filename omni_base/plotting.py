"""PNG figures (needs matplotlib): closed-loop runs in the manner of the paper's figures 4–7, gain
sweep heat maps and Monte Carlo histograms."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from omni_base.batch import SWEEP_METRICS, BatchResult, SweepResult
from omni_base.closed_loop import CaseResult
from omni_base.scenarios import Scenario

HEADING_MARKS = 12  # heading arrows drawn along each path


def plot_results(path: str, scenario: Scenario, results: Sequence[CaseResult]) -> None:
    """Paths (desired dashed, actual solid, heading arrows) and errors against time."""
    import matplotlib

    matplotlib.use("Agg")  # files only; no display is needed or wanted
    import matplotlib.pyplot as plt

    fig, (ax_path, ax_err) = plt.subplots(1, 2, figsize=(13, 5.5))
    span = max(np.ptp(np.concatenate([r.pose[:, :2] for r in results]), axis=0).max(), 1e-3)
    arrow = 0.04 * span
    for r in results:
        line = ax_path.plot(r.pose[:, 0], r.pose[:, 1], lw=1.2)[0]
        color = line.get_color()
        ax_path.plot(r.reference[:, 0], r.reference[:, 1], "--", color=color, lw=0.8, alpha=0.7)
        if scenario.goals:
            ax_path.plot(r.reference[-1, 0], r.reference[-1, 1], "x", color=color)
        idx = np.linspace(0, len(r.t_s) - 1, HEADING_MARKS).astype(int)
        ax_path.quiver(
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
        ax_err.semilogy(r.t_s, np.maximum(r.position_error_m, 1e-12), color=color, lw=1.0)
        ax_err.semilogy(
            r.t_s, np.maximum(np.abs(r.heading_error_rad), 1e-12), ":", color=color, lw=1.0
        )
    ax_path.set_title(f"{scenario.name}: paths (solid actual, dashed desired)")
    ax_path.set_xlabel("x [m]")
    ax_path.set_ylabel("y [m]")
    ax_path.set_aspect("equal", adjustable="datalim")
    ax_path.grid(True, alpha=0.3)
    ax_err.set_title("error: position [m] solid, heading [rad] dotted")
    ax_err.set_xlabel("t [s]")
    ax_err.grid(True, which="both", alpha=0.3)
    fig.suptitle(scenario.title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")  # files only; no display is needed or wanted
    import matplotlib.pyplot as plt

    return plt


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
