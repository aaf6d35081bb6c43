"""PNG figures of closed-loop runs, in the manner of the paper's figures 4–7 (needs matplotlib).

``plot_results`` draws a simulated scenario; ``plot_runs`` draws any runs (simulated or recorded
on a live base, see ``omni_base.run_report``) one row each: path, errors and wheel speeds. Both
use the same panel functions, so a live run and its simulation look alike.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from omni_base.closed_loop import CaseResult
from omni_base.scenarios import Scenario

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
    """Position error [m] solid and |heading error| [rad] dotted, log scale, against time."""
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
