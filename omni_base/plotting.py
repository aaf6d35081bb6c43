"""PNG figures of closed-loop runs, in the manner of the paper's figures 4–7 (needs matplotlib)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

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
