"""``omni-base-sim``: run the paper's scenarios, or any goal, in the in-process simulator.

Usage::

    omni-base-sim list
    omni-base-sim run sim-5.1 [--plant ideal|realistic|dynamic] [--rate HZ] [--duration S]
                              [--law pi|saturated] [--csv FILE] [--plot FILE.png]
    omni-base-sim goal X Y THETA [--start X Y THETA] [same options]
    omni-base-sim urdf [--params FILE] [--node NAME] [--frame-prefix P] > base.urdf
    omni-base-sim report RUN.csv [--compare OTHER.csv] [--plot FILE.png]
    omni-base-sim calibrate --samples FILE.csv | --tape SPIN_ODOM SPIN_MEAS X_ODOM X_MEAS
                            Y_ODOM Y_MEAS | --simulate  [--params FILE]
    omni-base-sim sweep exp-6.3 --kp 1:10:19 --ki 0:1:11 [--plant realistic|dynamic|ideal]
                              [--seeds K] [--metric NAME] [--plot heat.png]
    omni-base-sim montecarlo exp-6.3 --perturb 5% --runs 1000 [--plant ...] [--plot hist.png]
    omni-base-sim compare [--rate HZ] [--plot FILE.png]

Everything is SI (metres, radians, seconds). Bad arguments end with one line on stderr and exit
code 2.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import signal
import sys
import threading
from collections.abc import Sequence
from dataclasses import replace
from typing import NoReturn

import numpy as np

from omni_base.control import LAWS, ControllerConfig
from omni_base.kinematics import BaseGeometry, Pose2D
from omni_base.sim.batch import PERTURBED
from omni_base.sim.batch_studies import (
    COMPARISON_PLANTS,
    SWEEP_METRICS,
    ProgressBar,
    compare_plants,
    comparison_plant,
    comparison_table,
    montecarlo,
    sweep,
)
from omni_base.sim.closed_loop import CaseResult, run_case, run_scenario
from omni_base.sim.scenarios import PAPER_BASE_RADIUS_M, SCENARIOS, Scenario
from omni_base.sim.simulation import PLANT_KINDS
from omni_base.tools.run_report import (  # noqa: F401
    CSV_HEADER,
    RunFileError,
    format_summary,
    write_run_csv,
)

EXIT_USAGE = 2
# CSV_HEADER (imported above) is re-exported: the format belongs to run_report.


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        # One line, not argparse's usage block: scripts read the last line.
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def _finite(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return value


def _positive(text: str) -> float:
    value = _finite(text)
    if value <= 0.0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="omni-base-sim", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    sub.add_parser("list", help="name the paper's scenarios")
    run = sub.add_parser("run", help="run one of the paper's scenarios")
    run.add_argument("scenario", help="a name from `omni-base-sim list`")
    goal = sub.add_parser("goal", help="drive from --start to the pose X Y THETA (m, m, rad)")
    goal.add_argument("x", type=_finite)
    goal.add_argument("y", type=_finite)
    goal.add_argument("theta", type=_finite)
    goal.add_argument(
        "--start",
        nargs=3,
        type=_finite,
        default=(0.0, 0.0, 0.0),
        metavar=("X", "Y", "THETA"),
        help="start pose (default 0 0 0)",
    )
    urdf = sub.add_parser("urdf", help="print the robot description (URDF) of the parameters")
    urdf.add_argument("--params", metavar="FILE", help="params YAML (default: built-in defaults)")
    urdf.add_argument(
        "--node", default="sim_driver", help="node section for wheel_joint_names (sim_driver)"
    )
    urdf.add_argument("--frame-prefix", default="", help="prefix for every link name")
    report = sub.add_parser("report", help="metrics and figure of a run CSV (live or simulated)")
    report.add_argument("csv_file", metavar="RUN.csv", help="a run CSV (run --csv, record_run)")
    report.add_argument("--compare", metavar="OTHER.csv", help="a second run, side by side")
    report.add_argument("--plot", metavar="FILE.png", help="draw both runs to a PNG")
    cal = sub.add_parser("calibrate", help="estimate R, L and reversed wheels; print a snippet")
    source = cal.add_mutually_exclusive_group(required=True)
    source.add_argument(
        "--samples",
        metavar="FILE.csv",
        help="ground truth and wheel angles (t,x,y,theta,phi_1..): least-squares fit",
    )
    source.add_argument(
        "--tape",
        nargs=6,
        type=_positive,
        metavar=("SPIN_ODOM", "SPIN_MEAS", "X_ODOM", "X_MEAS", "Y_ODOM", "Y_MEAS"),
        help="the guided routine: turns by odometry and measured, then m along x and y",
    )
    source.add_argument(
        "--simulate",
        action="store_true",
        help="check the method: a plant built to --true-radius/--true-base-radius, "
        "configured as --params, calibrated, exp-6.3 before and after",
    )
    cal.add_argument("--params", metavar="FILE", help="the configured geometry (default: built-in)")
    cal.add_argument("--window", type=_positive, default=0.2, help="fit interval (s)")
    cal.add_argument("--true-radius", type=_positive, default=0.0515, help="--simulate: R (m)")
    cal.add_argument("--true-base-radius", type=_positive, default=0.236, help="--simulate: L (m)")
    cal.add_argument(
        "--slip", type=_finite, default=0.0, help="--simulate: the plant's slip_std (default 0)"
    )
    for p in (run, goal):
        p.add_argument("--plant", choices=PLANT_KINDS, default="ideal")
        p.add_argument(
            "--plant-params",
            metavar="FILE",
            help="--plant dynamic: your robot's physical parameters (YAML, the keys of "
            "config/dynamic_plant.yaml, SI units), as the firmware twin takes them",
        )
        p.add_argument(
            "--plant-param",
            action="append",
            default=[],
            metavar="KEY=VALUE",
            help="--plant dynamic: one parameter, after the file (repeatable)",
        )
        p.add_argument("--rate", type=_positive, default=1000.0, help="control rate in Hz")
        p.add_argument("--duration", type=_positive, help="seconds per case (default: paper's)")
        p.add_argument("--law", choices=LAWS, default="pi", help="point-stabilization law")
        p.add_argument("--csv", metavar="FILE", help="write one row per control step")
        p.add_argument("--plot", metavar="FILE.png", help="draw paths and errors to a PNG")
    _add_batch_commands(sub)
    return parser


# --- sweep and montecarlo: many runs at once (omni_base.sim.batch)
# ------------------------------------
def _grid(text: str) -> np.ndarray:
    """``START:STOP:COUNT`` (COUNT values, both ends included) or one number."""
    parts = text.split(":")
    if len(parts) == 1:
        return np.array([_finite(text)])
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"expected START:STOP:COUNT or a number, got {text!r}")
    start, stop = _finite(parts[0]), _finite(parts[1])
    try:
        count = int(parts[2])
    except ValueError:
        raise argparse.ArgumentTypeError(f"COUNT must be an integer, got {parts[2]!r}") from None
    if not 1 <= count <= 1000:
        raise argparse.ArgumentTypeError(f"COUNT must be in [1, 1000], got {count}")
    return np.linspace(start, stop, count)


def _fraction(text: str) -> float:
    """``5%`` or ``0.05``."""
    value = _finite(text[:-1]) / 100.0 if text.endswith("%") else _finite(text)
    if not 0.0 <= value < 1.0:
        raise argparse.ArgumentTypeError(f"must be in [0, 100) %, got {text!r}")
    return value


def _count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text!r}")
    return value


def _add_batch_commands(sub: argparse._SubParsersAction) -> None:
    sweep = sub.add_parser("sweep", help="a K_p x K_I grid on one scenario, all runs at once")
    sweep.add_argument("scenario", help="a name from `omni-base-sim list`")
    sweep.add_argument("--kp", type=_grid, default=_grid("1:10:19"), help="START:STOP:COUNT")
    sweep.add_argument("--ki", type=_grid, default=_grid("0:1:11"), help="START:STOP:COUNT")
    sweep.add_argument(
        "--seeds", type=_count, default=1, help="noise draws per pair (realistic plant)"
    )
    sweep.add_argument(
        "--metric",
        choices=SWEEP_METRICS,
        help="what 'best' minimizes (default: tracking RMS, final error for point goals)",
    )
    sweep.add_argument("--plot", metavar="FILE.png", help="heat maps of the metrics")
    mc = sub.add_parser("montecarlo", help="perturbed plant parameters: final error distribution")
    mc.add_argument("scenario", help="a name from `omni-base-sim list`")
    mc.add_argument("--perturb", type=_fraction, default=0.05, help="e.g. 5%% (uniform ±)")
    mc.add_argument("--runs", type=_count, default=1000)
    mc.add_argument("--plot", metavar="FILE.png", help="histograms of the final errors")
    compare = sub.add_parser(
        "compare", help="every scenario on the ideal, realistic and dynamic plants (a table)"
    )
    compare.add_argument("--rate", type=_positive, default=1000.0, help="control rate in Hz")
    compare.add_argument(
        "--plot", metavar="FILE.png", help="also draw exp-6.1, exp-6.3 and sim-5.2 on each plant"
    )
    for p in (sweep, mc):
        p.add_argument("--plant", choices=PLANT_KINDS, default="realistic")
        p.add_argument("--rate", type=_positive, default=1000.0, help="control rate in Hz")
        p.add_argument("--duration", type=_positive, help="seconds per case (default: paper's)")
        p.add_argument("--law", choices=LAWS, default="pi", help="point-stabilization law")
        p.add_argument("--seed", type=int, default=0, help="seed of noise and perturbations")


def _run_sweep(args: argparse.Namespace, scenario: Scenario, geometry: BaseGeometry) -> int:
    if np.any(args.kp <= 0.0) or np.any(args.ki < 0.0):
        raise ValueError("--kp values must be > 0 and --ki values >= 0")
    metric = args.metric or (
        "tracking_rms_m" if scenario.trajectory is not None else "final_position_error_m"
    )
    runs = len(args.kp) * len(args.ki) * scenario.n_cases * args.seeds
    result = sweep(
        scenario,
        geometry,
        ControllerConfig(law=args.law),
        args.kp,
        args.ki,
        seeds=args.seeds,
        plant=args.plant,
        seed=args.seed,
        rate_hz=args.rate,
        duration_s=args.duration,
        progress=ProgressBar(sys.stderr, f"{runs} runs"),
    )
    kp, ki, (i, j) = result.best(metric)
    print(
        f"{scenario.name}: {len(args.kp)} K_p x {len(args.ki)} K_I, {scenario.n_cases} case(s), "
        f"{args.seeds} seed(s) = {result.runs} runs ({args.plant} plant, {args.rate:g} Hz)"
    )
    print(f"best by {SWEEP_METRICS[metric]}: K_p = {kp:g}, K_I = {ki:g}")
    for name, label in SWEEP_METRICS.items():
        print(f"  {label:>30}: {result.metrics[name][i, j]:.4g}")
    if args.plot:
        from omni_base.tools.plotting import plot_sweep

        plot_sweep(args.plot, scenario, result, metric)
        print(f"wrote {args.plot}")
    return 0


def _run_montecarlo(args: argparse.Namespace, scenario: Scenario, geometry: BaseGeometry) -> int:
    result = montecarlo(
        scenario,
        geometry,
        ControllerConfig(law=args.law),
        runs=args.runs,
        perturb=args.perturb,
        plant=args.plant,
        seed=args.seed,
        rate_hz=args.rate,
        duration_s=args.duration,
        progress=ProgressBar(sys.stderr, f"{args.runs} runs"),
    )
    print(
        f"{scenario.name}: {result.runs} runs, {args.plant} plant parameters ±"
        f"{100 * args.perturb:g} % ({', '.join(PERTURBED[args.plant])}), {args.rate:g} Hz"
    )
    rows = [
        ("final pos err [m]", result.final_position_error_m),
        ("final head err [deg]", np.degrees(result.final_heading_error_rad)),
        ("odom drift [m]", result.odometry_drift_m),
    ]
    if scenario.trajectory is not None:
        rows.append(("track RMS [m]", result.tracking_rms_m))
    print(f"{'':>20}  {'mean':>9}  {'std':>9}  {'p50':>9}  {'p95':>9}  {'p99':>9}  {'max':>9}")
    for label, values in rows:
        p50, p95, p99 = np.percentile(values, [50, 95, 99])
        print(
            f"{label:>20}  {values.mean():9.3g}  {values.std():9.3g}  {p50:9.3g}  {p95:9.3g}  "
            f"{p99:9.3g}  {values.max():9.3g}"
        )
    never = int(np.isnan(result.time_to_band_s).sum())
    print(f"runs that never stay in the 1 % band: {never} of {result.runs}")
    if args.plot:
        from omni_base.tools.plotting import plot_montecarlo

        plot_montecarlo(args.plot, scenario, result, args.perturb)
        print(f"wrote {args.plot}")
    return 0


def _run_compare(args: argparse.Namespace) -> int:
    geometry = BaseGeometry(base_radius_m=PAPER_BASE_RADIUS_M)

    def report(label: str) -> None:
        print(f"  {label}", file=sys.stderr, flush=True)

    rows = compare_plants(geometry, list(SCENARIOS.values()), rate_hz=args.rate, progress=report)
    print(
        f"Worst case of each scenario, paper gains, {args.rate:g} Hz: final position error, "
        "then tracking RMS or time into the 1 % band, then (dynamic) PWM saturation"
    )
    print(comparison_table(rows))
    if args.plot:
        from omni_base.tools.plotting import plot_plant_comparison

        panels = []
        for name, case in (("exp-6.1", 0), ("exp-6.3", 0), ("sim-5.2", 0)):
            scenario = SCENARIOS[name]
            goal = scenario.goals[case] if scenario.goals else None
            results = {}
            for plant in COMPARISON_PLANTS:
                report(f"figure: {name} {plant}")
                kind, plant_config = comparison_plant(plant, geometry)
                results[plant] = run_case(
                    geometry,
                    ControllerConfig(),
                    scenario.start,
                    goal=goal,
                    trajectory=scenario.trajectory,
                    plant=kind,
                    plant_config=plant_config,
                    rate_hz=args.rate,
                    duration_s=scenario.duration_s,
                )
            panels.append((scenario, results))
        plot_plant_comparison(args.plot, panels, args.rate)
        print(f"wrote {args.plot}")
    return 0


def run_batch_command(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    """``sweep``, ``montecarlo``, ``compare``: bad values end as one line and exit 2."""
    if args.command == "compare":
        return _run_compare(args)
    scenario = SCENARIOS.get(args.scenario)
    if scenario is None:
        parser.error(f"unknown scenario {args.scenario!r}; choose from {', '.join(SCENARIOS)}")
    geometry = BaseGeometry(base_radius_m=PAPER_BASE_RADIUS_M)
    command = _run_sweep if args.command == "sweep" else _run_montecarlo
    try:
        return command(args, scenario, geometry)
    except ValueError as exc:
        parser.error(str(exc))


def write_csv(path: str, results: Sequence[CaseResult]) -> None:
    """One row per control step, SI units, header ``CSV_HEADER``."""
    write_run_csv(path, results)


def _print_urdf(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from omni_base.tools.description import description_from_params_file

    try:
        text = description_from_params_file(args.params, args.node, args.frame_prefix)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        parser.error(f"urdf: {exc}")
    except ImportError as exc:  # --params needs PyYAML
        parser.error(f"urdf: {exc}; install PyYAML (python3-yaml)")
    sys.stdout.write(text)
    return 0


def _report(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from omni_base.tools.run_report import comparison_lines, format_run, plot_report, read_run_csv

    try:
        runs = [read_run_csv(args.csv_file)]
        if args.compare:
            runs.append(read_run_csv(args.compare))
    except (OSError, RunFileError) as exc:
        parser.error(f"report: {exc}")
    for run in runs:
        print(format_run(run))
    if len(runs) == 2:
        print("\n".join(comparison_lines(*runs)))
    if args.plot:
        plot_report(args.plot, runs)
        print(f"wrote {args.plot}")
    return 0


def _calibrate(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from omni_base.sim.simulation import PlantConfig
    from omni_base.tools import calibration as cal

    try:
        configured = cal.configured_geometry(args.params)
        if args.simulate:
            if not 0.0 <= args.slip <= 1.0:
                parser.error(f"--slip must be in [0, 1], got {args.slip}")
            true = replace(
                configured, wheel_radius_m=args.true_radius, base_radius_m=args.true_base_radius
            )
            study = cal.simulated_study(true, configured, PlantConfig(slip_std=args.slip))
            print("\n".join(study.lines()))
            result = study.fit
        elif args.samples:
            samples = cal.read_samples_csv(args.samples)
            result = cal.fit_geometry(samples, configured, args.window)
        else:
            spin_odom, spin_meas, x_odom, x_meas, y_odom, y_meas = args.tape
            tape = cal.TapeMeasurements(
                2 * math.pi * spin_odom, 2 * math.pi * spin_meas, x_odom, x_meas, y_odom, y_meas
            )
            result = cal.estimate_from_tape(configured, tape)
    except (OSError, ValueError) as exc:  # CalibrationError and GeometryError are ValueErrors
        parser.error(f"calibrate: {exc}")
    except ImportError as exc:
        parser.error(f"calibrate: {exc}; --params needs PyYAML (python3-yaml)")
    print(cal.params_snippet(result, configured), end="")
    return 0


def _stop_now(signum: int, _frame: object) -> NoReturn:
    """Ctrl-C or SIGTERM: one line and 128 + signal, at once. An exception raised from here
    could land where Python swallows it (an import lock's callback: seen under load, and the run
    went on); omni-base-sim holds nothing that needs closing (its files are written at the end)."""
    word = "interrupted" if signum == signal.SIGINT else "terminated"
    with contextlib.suppress(Exception):  # a handler may interrupt a write to stdout itself
        sys.stdout.flush()
    os.write(2, f"omni-base-sim: {word}\n".encode())
    os._exit(128 + signum)


def main(argv: Sequence[str] | None = None) -> int:
    """``omni-base-sim``: exit 0, 2 on bad input, 130 on Ctrl-C and 143 on SIGTERM (128 + signal,
    as a shell reports a program stopped by it), each stop with one line, no traceback. A SIGINT
    the shell started it with ignored (a background job) stays ignored."""
    previous: dict[int, object] = {}
    if threading.current_thread() is threading.main_thread():
        wanted = [signal.SIGTERM]
        if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
            wanted.append(signal.SIGINT)
        previous = {s: signal.signal(s, _stop_now) for s in wanted}
    try:
        return _run_command(argv)
    finally:  # a caller in the same process (a test) gets its own handlers back
        for s, handler in previous.items():
            signal.signal(s, handler)


def _run_command(argv: Sequence[str] | None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command == "list":
        for s in SCENARIOS.values():
            print(f"{s.name:8}  {s.n_cases:>2} case(s), {s.duration_s:>4.0f} s  {s.title}")
        return 0
    if args.command == "urdf":
        return _print_urdf(parser, args)
    if args.command == "calibrate":
        return _calibrate(parser, args)
    if args.plot:
        try:
            import matplotlib  # noqa: F401
        except ImportError:
            parser.error("--plot needs matplotlib: pip install 'omni_base[plot]'")
    if args.command == "report":
        return _report(parser, args)
    if args.command in ("sweep", "montecarlo", "compare"):
        return run_batch_command(args, parser)
    geometry = BaseGeometry(base_radius_m=PAPER_BASE_RADIUS_M)
    # With the realistic or dynamic plant, run_case gives the controller the motors' limit.
    config = ControllerConfig(law=args.law)
    common = dict(plant=args.plant, rate_hz=args.rate)
    if args.plant_params or args.plant_param:
        if args.plant != "dynamic":
            parser.error("--plant-params/--plant-param need --plant dynamic")
        from omni_base.sim.plant_params import PlantParameterError, load_plant_config

        try:
            common["plant_config"] = load_plant_config(args.plant_params, args.plant_param)
        except PlantParameterError as exc:
            parser.error(f"plant parameters: {exc}")
    if args.command == "run":
        scenario = SCENARIOS.get(args.scenario)
        if scenario is None:
            parser.error(f"unknown scenario {args.scenario!r}; choose from {', '.join(SCENARIOS)}")
        results = run_scenario(scenario, geometry, config, duration_s=args.duration, **common)
    else:
        goal = Pose2D(args.x, args.y, args.theta)
        scenario = Scenario(
            "goal",
            f"goal {tuple(goal)} from {tuple(args.start)}",
            Pose2D(*args.start),
            args.duration or 10.0,
            goals=(goal,),
        )
        results = [
            run_case(
                geometry,
                config,
                scenario.start,
                goal=goal,
                duration_s=scenario.duration_s,
                **common,
            )
        ]
    is_trajectory = scenario.trajectory is not None
    summaries = [r.summary(is_trajectory) for r in results]
    print(
        format_summary(
            f"{scenario.name}: {scenario.title} ({args.plant} plant, "
            f"{args.rate:g} Hz, law {'18' if is_trajectory else args.law})",
            summaries,
        )
    )
    if args.csv:
        write_csv(args.csv, results)
        print(f"wrote {args.csv}")
    if args.plot:
        from omni_base.tools.plotting import plot_results

        plot_results(args.plot, scenario, results)
        print(f"wrote {args.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
