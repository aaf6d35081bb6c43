"""The ``omni-base-sim`` command line, run as a real process."""

import csv
import math
import signal
import subprocess
import sys
import time

import pytest

from omni_base.tools.sim_cli import CSV_HEADER, build_parser


def sim(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "omni_base.tools.sim_cli", *args],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=cwd,
    )


def test_list_names_the_eight_scenarios():
    out = sim("list")
    assert out.returncode == 0, out.stderr
    names = [line.split()[0] for line in out.stdout.splitlines()]
    assert names == [
        "sim-5.1",
        "sim-5.2",
        "sim-5.3",
        "sim-5.4",
        "exp-6.1",
        "exp-6.2",
        "exp-6.3",
        "exp-6.4",
    ]


def test_run_writes_the_csv_and_a_summary(tmp_path):
    path = tmp_path / "run.csv"
    out = sim("run", "exp-6.1", "--rate", "100", "--duration", "5", "--csv", str(path))
    assert out.returncode == 0, out.stderr
    assert "final pos err" in out.stdout
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    assert ",".join(rows[0]) == (
        "case,t,x,y,theta,x_d,y_d,theta_d,omega_1,omega_2,omega_3,x_odom,y_odom,theta_odom"
    )
    assert tuple(rows[0]) == CSV_HEADER
    data = rows[1:]
    assert len(data) == 8 * 501  # 8 goals × (5 s · 100 Hz + the t = 0 row)
    assert sorted({int(r[0]) for r in data}) == list(range(8))
    last = [float(v) for v in data[500]]  # case 0 at t = 5 s: near (1 m, 0, 90°)
    assert last[1] == pytest.approx(5.0)
    assert math.hypot(last[2] - 1.0, last[3]) < 0.02
    assert last[4] == pytest.approx(math.pi / 2, abs=0.02)


def test_csv_headings_share_one_wrapped_convention(tmp_path):
    path = tmp_path / "circle.csv"
    out = sim("run", "sim-5.3", "--rate", "50", "--csv", str(path))
    assert out.returncode == 0, out.stderr
    with open(path, newline="") as f:
        rows = [[float(v) for v in r] for r in list(csv.reader(f))[1:]]
    for r in rows:  # θ_d = ω_o + ω_r·t grows to 9.6 rad over 40 s; both columns stay wrapped
        assert -math.pi < r[4] <= math.pi and -math.pi < r[7] <= math.pi, r
    # Tracking is good at the end, so theta − theta_d is small, not a multiple of 2π.
    assert abs(rows[-1][4] - rows[-1][7]) < 0.01


def test_goal_from_any_start():
    out = sim("goal", "1", "2", "3", "--start", "-1", "0", "-3", "--rate", "200")
    assert out.returncode == 0, out.stderr
    final = out.stdout.splitlines()[-1].split()
    assert float(final[1]) < 0.02  # final position error, m


def test_plot_writes_a_png(tmp_path):
    pytest.importorskip("matplotlib")
    path = tmp_path / "fig.png"
    out = sim("run", "sim-5.3", "--rate", "100", "--plot", str(path))
    assert out.returncode == 0, out.stderr
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    "args",
    [
        ("run", "sim-9.9"),
        ("run", "sim-5.1", "--rate", "-5"),
        ("run", "sim-5.1", "--rate", "nan"),
        ("run", "sim-5.1", "--duration", "inf"),
        ("goal", "nan", "0", "0"),
        ("goal", "1", "2"),
        ("run", "sim-5.1", "--plant", "wobbly"),
        ("sweep", "exp-6.3", "--kp", "0:2:3", "--duration", "0.1"),  # K_p = 0 is no controller
        (),
    ],
)
def test_bad_arguments_give_one_line_and_exit_2(args):
    out = sim(*args)
    assert out.returncode == 2
    assert len(out.stderr.strip().splitlines()) == 1, out.stderr
    assert "error" in out.stderr
    assert "Traceback" not in out.stderr


def test_run_on_the_dynamic_plant():
    out = sim("run", "exp-6.2", "--plant", "dynamic", "--rate", "50", "--duration", "2")
    assert out.returncode == 0, out.stderr
    assert "dynamic plant" in out.stdout


@pytest.mark.parametrize(
    "args",
    [
        ("sweep", "exp-6.3", "--kp", "1:2"),
        ("sweep", "exp-6.3", "--ki", "0:1:x"),
        ("montecarlo", "exp-6.3", "--perturb", "150%"),
        ("montecarlo", "exp-6.3", "--runs", "0"),
        ("compare", "--rate", "0"),
    ],
)
def test_bad_batch_arguments_exit_2(args, capsys):
    with pytest.raises(SystemExit) as exit_info:
        build_parser().parse_args(list(args))
    assert exit_info.value.code == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_sweep_prints_the_best_pair():
    out = sim(
        "sweep", "exp-6.3", "--kp", "2:8:3", "--ki", "0:0.4:2", "--seeds", "2",
        "--rate", "50", "--duration", "4",
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert "3 K_p x 2 K_I, 1 case(s), 2 seed(s) = 12 runs" in out.stdout
    best = next(line for line in out.stdout.splitlines() if line.startswith("best by"))
    assert "tracking RMS" in best and "K_p = " in best


def test_montecarlo_prints_the_distribution():
    out = sim(
        "montecarlo", "exp-6.1", "--perturb", "5%", "--runs", "40", "--rate", "50",
        "--duration", "3",
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert "40 runs, realistic plant parameters ±5 %" in out.stdout
    row = next(line for line in out.stdout.splitlines() if "final pos err" in line).split()
    mean, std = float(row[4]), float(row[5])
    assert 0.0 < mean < 0.1 and std > 0.0


def test_sweep_and_montecarlo_figures(tmp_path):
    pytest.importorskip("matplotlib")
    from omni_base.control import ControllerConfig
    from omni_base.kinematics import BaseGeometry
    from omni_base.sim.batch_studies import montecarlo, sweep
    from omni_base.sim.scenarios import SCENARIOS
    from omni_base.tools.plotting import plot_montecarlo, plot_sweep

    scenario, geometry = SCENARIOS["exp-6.3"], BaseGeometry(base_radius_m=0.23)
    common = dict(rate_hz=20.0, duration_s=2.0)
    grid = sweep(scenario, geometry, ControllerConfig(), [2.0, 5.0], [0.0, 0.2], **common)
    plot_sweep(str(tmp_path / "heat.png"), scenario, grid, "tracking_rms_m")
    runs = montecarlo(scenario, geometry, ControllerConfig(), runs=20, perturb=0.05, **common)
    plot_montecarlo(str(tmp_path / "mc.png"), scenario, runs, 0.05)
    for name in ("heat.png", "mc.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _catches(pid: int, signum: int) -> bool:
    """Whether process ``pid`` has a handler installed for ``signum`` (Linux /proc)."""
    with open(f"/proc/{pid}/status") as status:
        for line in status:
            if line.startswith("SigCgt:"):
                return bool(int(line.split()[1], 16) >> (signum - 1) & 1)
    return False


@pytest.mark.parametrize(
    ("signum", "code", "word"),
    [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated")],
    ids=["SIGINT", "SIGTERM"],
)
def test_a_long_run_stops_on_a_signal_with_one_line(signum, code, word):
    """Ctrl-C or a supervisor's SIGTERM mid-run: one line and 128 + signal, no traceback."""

    def default_dispositions() -> None:
        for s in (signal.SIGINT, signal.SIGTERM):
            signal.signal(s, signal.SIG_DFL)

    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "omni_base.tools.sim_cli",
            "goal",
            "1",
            "1",
            "0",
            "--duration",
            "3000",  # long enough to be mid-run; 1e6 spends its first seconds allocating
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=default_dispositions,
    )
    try:
        deadline = time.monotonic() + 30.0
        while not _catches(proc.pid, signal.SIGTERM):  # main() has taken over the signals
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.01)
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == code, err
    assert err.strip() == f"omni-base-sim: {word}"
