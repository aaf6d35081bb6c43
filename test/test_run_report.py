"""Run reports: a run CSV read back gives the simulator's own metrics, figure and comparison."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from omni_base.sim.closed_loop import run_scenario
from omni_base.sim.scenarios import SCENARIOS
from omni_base.tools.run_report import (
    CSV_HEADER,
    LEGACY_CSV_HEADER,
    RunFileError,
    comparison_lines,
    format_run,
    read_run_csv,
    write_run_csv,
)
from omni_base.tools.sim_cli import CSV_HEADER as SIM_CSV_HEADER

ROOT = Path(__file__).resolve().parents[1]
RATE_HZ = 50.0


def sim(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "omni_base.tools.sim_cli", *args],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )


@pytest.fixture(scope="module")
def circle():
    """exp-6.3 on the realistic plant at 50 Hz (the driver's rate), as the simulator runs it."""
    return run_scenario(SCENARIOS["exp-6.3"], plant="realistic", rate_hz=RATE_HZ)


def test_the_report_reads_the_simulator_csv_and_gives_its_metrics(circle, tmp_path):
    path = tmp_path / "run.csv"
    write_run_csv(path, circle)
    run = read_run_csv(path)
    assert run.is_trajectory and len(run.cases) == 1
    back, original = run.summaries()[0], circle[0].summary(True)
    # 9 significant digits in the file: metrics equal to 1e-8 relative.
    for name in ("final_position_error_m", "final_heading_error_rad", "tracking_rms_m"):
        assert getattr(back, name) == pytest.approx(getattr(original, name), rel=1e-6), name
    assert back.time_to_band_s == pytest.approx(original.time_to_band_s, abs=1e-6)
    # The odometry columns carry the drift `run` printed (report showed "-").
    assert back.odometry_drift_m == pytest.approx(original.odometry_drift_m, rel=1e-6)
    assert back.odometry_drift_m > 0.0  # the realistic plant's odometry does drift
    np.testing.assert_allclose(run.cases[0].wheel_speeds_rad_s, circle[0].wheel_speeds_rad_s)


def test_goal_runs_are_told_from_trajectories(tmp_path):
    cases = run_scenario(SCENARIOS["exp-6.1"], rate_hz=RATE_HZ, duration_s=2.0)
    path = tmp_path / "goals.csv"
    write_run_csv(path, cases)
    run = read_run_csv(path)
    assert not run.is_trajectory and len(run.cases) == 8
    assert all(math.isnan(s.tracking_rms_m) for s in run.summaries())
    assert "point goal" in format_run(run)


def test_the_cli_report_prints_the_same_table_as_run_and_compares(tmp_path):
    live, simulated = tmp_path / "realistic.csv", tmp_path / "ideal.csv"
    a = sim("run", "exp-6.3", "--plant", "realistic", "--rate", "50", "--csv", str(live))
    b = sim("run", "exp-6.3", "--rate", "50", "--csv", str(simulated))
    assert a.returncode == 0 and b.returncode == 0, a.stderr + b.stderr
    out = sim("report", str(live), "--compare", str(simulated))
    assert out.returncode == 0, out.stderr
    # The report's row is run's row, the odometry drift included.
    run_row = a.stdout.splitlines()[2].split()
    report_row = out.stdout.splitlines()[2].split()
    assert report_row == run_row and report_row[-1] != "-"
    ratio_line = next(line for line in out.stdout.splitlines() if "track RMS [m]:" in line)
    # The ratios are in the table's units: heading in degrees, as the table above them.
    heading_line = next(line for line in out.stdout.splitlines() if "head err [deg]:" in line)
    heading_live = float(heading_line.split(":")[1].split("/")[1].split("=")[0])
    assert heading_live == pytest.approx(float(run_row[2]), rel=0.01)
    rms_live = float(run_row[4])
    rms_ideal = float(b.stdout.splitlines()[2].split()[4])
    assert float(ratio_line.split("=")[-1]) == pytest.approx(rms_ideal / rms_live, rel=0.01)


def test_the_cli_report_draws_both_runs(circle, tmp_path):
    pytest.importorskip("matplotlib")
    path, png = tmp_path / "run.csv", tmp_path / "report.png"
    write_run_csv(path, circle)
    out = sim("report", str(path), "--compare", str(path), "--plot", str(png))
    assert out.returncode == 0, out.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_comparison_needs_one_case_each(circle, tmp_path):
    one, eight = tmp_path / "one.csv", tmp_path / "eight.csv"
    write_run_csv(one, circle)
    write_run_csv(eight, run_scenario(SCENARIOS["exp-6.1"], rate_hz=RATE_HZ, duration_s=1.0))
    assert "one case each" in comparison_lines(read_run_csv(one), read_run_csv(eight))[0]


def good_lines() -> list[str]:
    """A file of the older format (no odometry columns): still read."""
    return [",".join(LEGACY_CSV_HEADER), "0,0.0,0,0,0,1,0,0,0,0,0", "0,0.02,0,0,0,1,0,0,0,0,0"]


def test_the_older_format_is_read_with_the_drift_unknown(tmp_path):
    path = tmp_path / "old.csv"
    path.write_text("\n".join(good_lines()) + "\n")
    run = read_run_csv(path)
    assert math.isnan(run.summaries()[0].odometry_drift_m)
    assert format_run(run).splitlines()[2].split()[-1] == "-"


def test_odometry_may_be_nan_but_nothing_else(tmp_path):
    """A live run without ground truth has no separate odometry: nan, drift "-"."""
    rows = [",".join(CSV_HEADER), "0,0.0,0,0,0,1,0,0,0,0,0,nan,nan,nan"]
    path = tmp_path / "live.csv"
    path.write_text("\n".join(rows) + "\n")
    assert math.isnan(read_run_csv(path).summaries()[0].odometry_drift_m)
    path.write_text("\n".join([*rows, "0,0.1,0,0,0,1,0,0,0,0,0,inf,0,0"]) + "\n")
    with pytest.raises(RunFileError, match="non-finite"):
        read_run_csv(path)


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda ls: ["case,t,x", *ls[1:]], "header"),
        (lambda ls: ls[:1], "no samples"),
        (lambda ls: [*ls, "0,0.01,0,0,0,1,0,0,0,0,0"], "backwards"),
        (lambda ls: [*ls, "0,0.04,0,0,0,1,0,0,0,0"], "fields"),
        (lambda ls: [*ls, "0,0.04,0,nan,0,1,0,0,0,0,0"], "non-finite"),
        (lambda ls: [*ls, "0,0.04,0,x,0,1,0,0,0,0,0"], "not a number"),
    ],
)
def test_a_malformed_csv_is_refused_with_its_line(tmp_path, edit, match):
    path = tmp_path / "bad.csv"
    path.write_text("\n".join(edit(good_lines())) + "\n")
    with pytest.raises(RunFileError, match=match):
        read_run_csv(path)
    out = sim("report", str(path))
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1, out.stderr


def test_one_header_for_the_simulator_and_the_report():
    assert SIM_CSV_HEADER is CSV_HEADER
