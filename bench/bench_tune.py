"""tune's figures on the coupled twin (the firmware ELF in simavr driving the dynamic model).

    python bench/bench_tune.py [--robot reference|heavy|geared|NAME,NAME|all]
                               [--plot docs/figures/tune-step.png]

For each robot (the reference base; a heavier one given by plant parameters only: mass × 2,
friction × 2; a 16 kg base on 50:1 gearboxes, whose wheels top out at 12.5 rad/s; the reference
base with a worn wheel 3, twice the Coulomb and static friction, per-wheel plant values; three
robots tune was not developed on: 8 kg, 25 kg on 70:1 gearboxes and other motors, wheel 1 at
1.5× the viscous friction):

1. the firmware's present default gains (the driver sends none) and the speed limit at its
   default 30 rad/s: the goal (1.0 m, 0.5 m, 90°) through the real firmware at the driver's 50 Hz;
2. ``tune`` on the twin (on the floor, lock-step): the fitted K, τ and top speed against the
   model's true values (K = N·k_t·V/R_a over the wheel's damping, τ = the translation inertia over
   it, the top speed at 12 V against friction), the weak wheel, the safe speed limit, and what
   ``--save`` writes (into a copy of config/omni_base.yaml);
3. with the saved params (the tuned gains sent by the driver, the saved ``max_wheel_speed_rad_s``
   in the driver and the controller): the goal (time into 2 mm / 0.2° and staying, peak-to-peak
   over 5-10 s and over the 5 s after entering) and exp-6.3 (ground-truth tracking RMS, second
   half, at both phases of the pose loop against the board's 10 ms reports: twin_runs); and the
   goal with the tuned gains but the limit left at 30 rad/s, for comparison;
4. (reference robot) the same with nothing configured: the driver's default gains (item 5).

Everything runs in lock-step simulated time. The pose loop is the package's own
(``omni_base.tools.twin_runs``: ``PoseController`` on ``BaseDriver`` odometry over
``SerialBackend``, as the ROS nodes run it), with the paper's gains (K_p 5, K_I 0.2).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

from omni_base.drivers import tune, tune_params
from omni_base.kinematics import BaseGeometry
from omni_base.nodes.plumbing.driver_parameters import VELOCITY_LOOP_DEFAULTS
from omni_base.odometry import EncoderConfig
from omni_base.sim.dynamics import DynamicPlantConfig, DynamicsCore
from omni_base.sim.plant_params import load_plant_config
from omni_base.sim.scenarios import SCENARIOS
from omni_base.tools.twin_runs import (
    DT_S,
    GOAL,
    Twin,
    goal_figures,
    pose_loop,
    tracking_rms_m,
)
from omni_base.velocity_loop import VelocityLoopGains
from omni_base.wheel_plant import speeds_from_angles

REPO = Path(__file__).resolve().parents[1]
GEARED = (
    "mass_kg=16",
    "gear_ratio=50",
    "torque_constant_nm_per_a=0.019",
    "back_emf_v_s_per_rad=0.019",
    "armature_resistance_ohm=2.5",
)
ROBOTS = {
    "reference": (),
    "heavy": (
        "mass_kg=20",
        "viscous_friction_nm_s_per_rad=0.002",
        "coulomb_friction_nm=0.1",
        "static_friction_nm=0.16",
    ),
    "geared": GEARED,
    # the reference base with a worn wheel 3: twice the Coulomb and static friction
    "worn": ("coulomb_friction_nm=0.05,0.05,0.1", "static_friction_nm=0.08,0.08,0.16"),
    # robots tune was not developed on: a light base, a heavy one on other motors and 70:1
    # gearboxes (top speed about 10 rad/s), a base whose wheel 1 has 1.5x the viscous friction
    "light": ("mass_kg=8",),
    "big": (
        "mass_kg=25",
        "gear_ratio=70",
        "torque_constant_nm_per_a=0.015",
        "back_emf_v_s_per_rad=0.015",
        "armature_resistance_ohm=3",
    ),
    "viscous": ("viscous_friction_nm_s_per_rad=0.0015,0.001,0.001",),
}


def true_plant(config: DynamicPlantConfig) -> tuple[float, float]:
    """(K rad/s per duty, τ s) of a wheel stepped along its drive direction on the floor."""
    core = DynamicsCore(BaseGeometry(), config, np.zeros((1, 3)), lambda t, m: np.zeros_like(t))
    g_inv = np.linalg.pinv(core.G[0])
    inertia = float(np.linalg.eigvalsh(g_inv.T @ core.M[0] @ g_inv).max())
    damping = config.back_emf_damping_nm_s_per_rad + config.viscous_friction_nm_s_per_rad
    return config.stall_torque_nm / damping, inertia / damping


def tune_and_save(config: DynamicPlantConfig, path: Path) -> tuple[tune.TuneReport, list[str]]:
    """tune on a fresh twin, then what ``--save path`` does (warnings and all); its lines."""
    twin = Twin(config, None)
    try:
        report = tune.run_tune(
            twin.backend,
            twin.geometry,
            EncoderConfig(),
            twin.clock,
            twin.sleep,
            tune.TuneConfig(),
            lambda _line: None,
        )
    finally:
        twin.close()
    lines: list[str] = []
    limits = tune.speed_limits_in_effect(str(path))
    status = tune.finish(report, lines.append, str(path), None, limits)
    if status != tune.EXIT_OK:
        raise RuntimeError(f"tune: {report.refused or lines}")
    return report, lines


def saved(path: Path) -> tuple[VelocityLoopGains, float]:
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    driver = data["driver"]["ros__parameters"]
    gains = VelocityLoopGains(*(driver[k] for k in tune_params.GAIN_KEYS))
    limit = driver["max_wheel_speed_rad_s"]
    assert data["controller"]["ros__parameters"]["max_wheel_speed_rad_s"] == limit
    return gains, float(limit)


def wheel_step(config: DynamicPlantConfig, gains: VelocityLoopGains | None, speed: float):
    """One wheel's closed-loop speed step on the floor (along its drive direction): t, ω."""
    twin = Twin(config, gains)
    try:
        twin.wait_ready()
        pattern = tune.excitation(twin.geometry, 0, lifted=False)
        start = twin.t_s
        times, angles = [], []
        while twin.t_s - start < 1.5:
            twin.driver.set_wheel_command(tuple(speed * pattern), twin.t_s)
            twin.sleep(DT_S)
            twin.driver.update(twin.t_s)
            times.append(twin.t_s - start)
            angles.append(twin.board.wheel_angles_rad[0])
    finally:
        twin.close()
    t = np.array(times)
    return t, speeds_from_angles(t, np.array(angles), 0.01)


def wheel_truth(config: DynamicPlantConfig, wheel: int) -> dict[str, float]:
    """One wheel's true K, τ, top speed, Coulomb and breakaway duties."""
    one = config.for_wheel(wheel)
    k, tau = true_plant(one)
    return {
        "k": k,
        "tau": tau,
        "top": one.steady_wheel_speed_rad_s(one.supply_voltage_v),
        "coulomb": one.coulomb_friction_nm / one.stall_torque_nm,
        "breakaway": one.static_friction_nm / one.stall_torque_nm,
    }


def bench_robot(name: str, options: tuple[str, ...], workdir: Path) -> VelocityLoopGains:
    config = load_plant_config(options=options)
    print(f"== {name} robot: {', '.join(options) or 'the defaults'}", flush=True)
    for i in range(3):
        true = wheel_truth(config, i)
        print(
            f"true wheel {i + 1}: K {true['k']:.2f} rad/s per duty, τ {true['tau'] * 1000:.0f} ms"
            f", Coulomb {true['coulomb']:.1%}, breakaway {true['breakaway']:.1%} duty, top speed "
            f"{true['top']:.2f} rad/s"
        )
    run = pose_loop(config, None, 15.0, goal=GOAL)
    print(f"firmware's default gains, goal {tuple(GOAL)}: {goal_figures(run).line()}", flush=True)

    path = workdir / f"{name}.yaml"
    path.write_text((REPO / "config" / "omni_base.yaml").read_text(encoding="utf-8"))
    report, lines = tune_and_save(config, path)
    for w in report.wheels:
        pl, true = w.plant, wheel_truth(config, w.wheel)
        print(
            f"tune wheel {w.wheel + 1}: K {pl.gain_rad_s_per_duty:.2f} "
            f"({pl.gain_rad_s_per_duty / true['k'] - 1:+.1%}), τ {pl.time_constant_s * 1000:.0f}"
            f" ms ({pl.time_constant_s / true['tau'] - 1:+.1%}), Coulomb {pl.coulomb_duty:.1%}"
            f" (true {true['coulomb']:.1%}), breakaway {pl.breakaway_duty:.1%} (true "
            f"{true['breakaway']:.1%}), top speed {pl.top_speed_rad_s():.2f} "
            f"({pl.top_speed_rad_s() / true['top'] - 1:+.1%}); step {w.verify.line()}",
            flush=True,
        )
    for line in report.comparison.lines():
        print(f"tune: {line}")
    for line in lines:
        if "warning" in line or line.startswith("saved"):
            print(line)
    gains, limit = saved(path)
    print(
        f"saved: kff {gains.kff:.4f}, kp {gains.kp:.4f}, ki {gains.ki:.4f}; bandwidth "
        f"{report.bandwidth_rad_s:.1f} rad/s; max_wheel_speed_rad_s {limit:g} (driver and "
        "controller)",
        flush=True,
    )
    run = pose_loop(config, gains, 10.0, goal=GOAL, max_wheel_speed_rad_s=limit)
    print(f"saved params, goal: {goal_figures(run).line()}", flush=True)
    duration = SCENARIOS["exp-6.3"].duration_s
    rms_mm = []
    for phase in (0, 1):
        run = pose_loop(
            config,
            gains,
            duration,
            scenario="exp-6.3",
            max_wheel_speed_rad_s=limit,
            report_phase=phase,
        )
        rms_mm.append(tracking_rms_m(run) * 1000)
    print(
        f"saved params, exp-6.3: ground-truth RMS {rms_mm[0]:.3f} mm ({rms_mm[1]:.3f} mm at the "
        "other report phase: each report used 5 ms sooner)",
        flush=True,
    )
    run = pose_loop(config, gains, 15.0, goal=GOAL)
    print(f"tuned gains, limit left at 30 rad/s, goal: {goal_figures(run).line()}", flush=True)
    if name == "reference":
        run = pose_loop(config, VELOCITY_LOOP_DEFAULTS, 10.0, goal=GOAL)
        print(f"driver defaults (nothing configured), goal: {goal_figures(run).line()}")
        run = pose_loop(config, VELOCITY_LOOP_DEFAULTS, duration, scenario="exp-6.3")
        print(f"driver defaults, exp-6.3: ground-truth RMS {tracking_rms_m(run) * 1000:.3f} mm")
    return gains


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="all", help=f"{', '.join(ROBOTS)}, a comma list or all")
    ap.add_argument("--plot", help="write the step before/after tuning figure here (PNG)")
    args = ap.parse_args(argv)
    robots = list(ROBOTS) if args.robot == "all" else args.robot.split(",")
    unknown = [r for r in robots if r not in ROBOTS]
    if unknown:
        ap.error(f"unknown robot {', '.join(unknown)}; the robots: {', '.join(ROBOTS)}")
    wall = time.monotonic()
    tuned_by_robot: dict[str, VelocityLoopGains] = {}
    with tempfile.TemporaryDirectory(prefix="bench_tune_") as workdir:
        for name in robots:
            try:
                tuned_by_robot[name] = bench_robot(name, ROBOTS[name], Path(workdir))
            except RuntimeError as exc:
                print(f"{name}: {exc}")
                return 1
    if args.plot:
        shown = ("reference", "heavy")
        plot_steps(args.plot, {k: v for k, v in tuned_by_robot.items() if k in shown})
    print(f"wall time {time.monotonic() - wall:.0f} s")
    return 0


def plot_steps(path: str, tuned: dict[str, VelocityLoopGains]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    speed = 5.0
    fig, axes = plt.subplots(1, len(tuned), figsize=(4.2 * len(tuned), 2.8), squeeze=False)
    firmware = VelocityLoopGains.from_wire(333, 200, 5000)
    for ax, (name, gains) in zip(axes[0], tuned.items()):
        config = load_plant_config(options=ROBOTS[name])
        for label, g in (("firmware defaults", firmware), ("after tune", gains)):
            t, w = wheel_step(config, g, speed)
            ax.plot(t, w, label=label)
        ax.axhline(speed, color="grey", lw=0.6, ls="--")
        ax.set_title(f"{name} robot: wheel 1, step to {speed:g} rad/s", fontsize=9)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("wheel speed (rad/s)")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    print(f"wrote {path}")


if __name__ == "__main__":
    sys.exit(main())
