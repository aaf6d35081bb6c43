"""Issue 15's figures on the coupled twin (the firmware ELF in simavr driving the dynamic model).

    python bench/bench_tune.py [--robot reference|heavy|both] [--plot docs/figures/tune-step.png]

For each robot (the reference base, and a heavier one given by plant parameters only: mass × 2,
friction × 2):

1. the firmware's present default gains (the driver sends none): the goal (1.0 m, 0.5 m, 90°)
   through the real firmware at the driver's 50 Hz, the limit cycle's amplitude printed;
2. ``tune`` on the twin (on the floor, lock-step): the fitted K and τ against the model's true
   values (K = N·k_t·V/R_a over the wheel's damping, τ = the translation inertia over it);
3. with the tuned gains sent by the driver: the same goal (time into 2 mm / 0.2° and staying,
   peak-to-peak over 5-10 s and over the 5 s after entering) and exp-6.3 (ground-truth
   tracking RMS, second half);
4. (reference robot) the same with nothing configured: the driver's default gains (item 5).

Everything runs in lock-step simulated time (the whole bench took 4 minutes here). The pose loop
is the package's own: ``PoseController`` on ``BaseDriver`` odometry over ``SerialBackend``, as
the ROS nodes run it, with the paper's gains (K_p 5, K_I 0.2).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass

import numpy as np

from omni_base.angles import wrap_angles
from omni_base.control import ControllerConfig, PoseController
from omni_base.drivers import tune
from omni_base.drivers.base_driver import BaseDriver, DriverConfig
from omni_base.drivers.serial_backend import SerialBackend, SerialConfig
from omni_base.drivers.simavr_board import SimavrBoard
from omni_base.kinematics import BaseGeometry, Pose2D
from omni_base.nodes.plumbing.driver_parameters import VELOCITY_LOOP_DEFAULTS
from omni_base.odometry import EncoderConfig
from omni_base.sim.dynamics import DynamicPlantConfig, DynamicsCore
from omni_base.sim.plant_params import load_plant_config
from omni_base.sim.scenarios import SCENARIOS
from omni_base.velocity_loop import VelocityLoopGains
from omni_base.wheel_plant import speeds_from_angles

GEOMETRY = BaseGeometry(base_radius_m=0.23)
GOAL = Pose2D(1.0, 0.5, math.radians(90.0))
ROBOTS = {
    "reference": (),
    "heavy": (
        "mass_kg=20",
        "viscous_friction_nm_s_per_rad=0.002",
        "coulomb_friction_nm=0.1",
        "static_friction_nm=0.16",
    ),
}
DT_S = 0.005  # lock-step chunk: the board runs 5 ms, then the host polls
RATE_HZ = 50.0  # the driver's (and so the controller's) rate


def true_plant(config: DynamicPlantConfig) -> tuple[float, float]:
    """(K rad/s per duty, τ s) of a wheel stepped along its drive direction on the floor."""
    core = DynamicsCore(GEOMETRY, config, np.zeros((1, 3)), lambda t, m: np.zeros_like(t))
    g_inv = np.linalg.pinv(core.G[0])
    inertia = float(np.linalg.eigvalsh(g_inv.T @ core.M[0] @ g_inv).max())
    damping = config.back_emf_damping_nm_s_per_rad + config.viscous_friction_nm_s_per_rad
    return config.stall_torque_nm / damping, inertia / damping


class Twin:
    """A fresh twin board with the host's driver, in lock-step."""

    def __init__(self, config: DynamicPlantConfig, gains: VelocityLoopGains | None) -> None:
        self.board = SimavrBoard(
            f"/tmp/bench_tune_{id(self)}", GEOMETRY, plant="dynamic", plant_config=config
        )
        self.backend = SerialBackend(SerialConfig(port=self.board.port_path, velocity_gains=gains))
        self.driver = BaseDriver(self.backend, GEOMETRY, EncoderConfig(), DriverConfig())
        self.t_s = 0.0

    def clock(self) -> float:
        return self.t_s

    def sleep(self, dt_s: float) -> None:
        self.t_s += dt_s
        self.board.step(self.t_s)

    def close(self) -> None:
        self.driver.close()
        self.board.close()


@dataclass
class Run:
    t_s: np.ndarray
    pose: np.ndarray  # true, N×3
    reference: np.ndarray  # N×3

    @property
    def position_error_m(self) -> np.ndarray:
        return np.hypot(*(self.pose[:, :2] - self.reference[:, :2]).T)

    @property
    def heading_error_rad(self) -> np.ndarray:
        return np.abs(wrap_angles(self.pose[:, 2] - self.reference[:, 2]))


def pose_loop(
    config: DynamicPlantConfig,
    gains: VelocityLoopGains | None,
    duration_s: float,
    goal: Pose2D | None = None,
    scenario: str | None = None,
) -> Run:
    twin = Twin(config, gains)
    try:
        while twin.driver.estimate is None or (
            gains is not None and not twin.backend.gains_confirmed
        ):
            twin.sleep(DT_S)
            twin.driver.update(twin.t_s)
            if twin.t_s > 3.0:
                raise RuntimeError(f"no link to the twin: {twin.backend.status().details}")
        controller = PoseController(GEOMETRY, ControllerConfig(max_wheel_speed_rad_s=30.0))
        if goal is not None:
            controller.set_goal(goal)
        else:
            controller.set_trajectory(SCENARIOS[scenario].trajectory)
        start = twin.t_s
        per_tick = round(1.0 / RATE_HZ / DT_S)
        rows_t, rows_pose, rows_ref = [], [], []
        k = 0
        while twin.t_s - start < duration_s:
            if k % per_tick == 0:
                estimate = twin.driver.estimate
                out = controller.step(estimate.pose, twin.t_s - start, 1.0 / RATE_HZ)
                twin.driver.set_wheel_command(out.wheel_speeds_rad_s, twin.t_s)
                rows_t.append(twin.t_s - start)
                rows_pose.append(tuple(twin.board.pose))
                rows_ref.append(tuple(out.reference))
            twin.sleep(DT_S)
            twin.driver.update(twin.t_s)
            k += 1
    finally:
        twin.close()
    return Run(np.array(rows_t), np.array(rows_pose), np.array(rows_ref))


def goal_figures(run: Run) -> str:
    """Into 2 mm / 0.2° (and staying) when, and the motion over the 5 s after the 5 s mark."""
    pos, head = run.position_error_m, run.heading_error_rad
    inside = (pos <= 0.002) & (head <= math.radians(0.2))
    outside = np.nonzero(~inside)[0]
    if outside.size == 0:
        t_in = 0.0
    elif outside[-1] == len(pos) - 1:
        t_in = math.inf
    else:
        t_in = float(run.t_s[outside[-1] + 1])

    def p2p_mm(t0: float, t1: float) -> float:
        window = (run.t_s >= t0) & (run.t_s <= t1)
        return float(np.hypot(*np.ptp(run.pose[window, :2], axis=0))) * 1000

    into = f"{t_in:.2f} s" if math.isfinite(t_in) else "never"
    text = (
        f"final {pos[-1] * 1000:.2f} mm / {math.degrees(head[-1]):.3f}°; into 2 mm / 0.2° and "
        f"staying: {into}; peak-to-peak 5-10 s {p2p_mm(5.0, 10.0):.2f} mm"
    )
    if math.isfinite(t_in):
        text += f" (over the 5 s after entering: {p2p_mm(t_in, t_in + 5.0):.2f} mm)"
    return text


def tracking_rms_mm(run: Run) -> float:
    pos = run.position_error_m
    return float(np.sqrt(np.mean(pos[len(pos) // 2 :] ** 2))) * 1000


def wheel_step(config: DynamicPlantConfig, gains: VelocityLoopGains | None, speed: float):
    """One wheel's closed-loop speed step on the floor (along its drive direction): t, ω."""
    twin = Twin(config, gains)
    try:
        while twin.driver.estimate is None or (
            gains is not None and not twin.backend.gains_confirmed
        ):
            twin.sleep(DT_S)
            twin.driver.update(twin.t_s)
        pattern = tune.excitation(GEOMETRY, 0, lifted=False)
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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", choices=(*ROBOTS, "both"), default="both")
    ap.add_argument("--plot", help="write the step before/after tuning figure here (PNG)")
    args = ap.parse_args(argv)
    robots = list(ROBOTS) if args.robot == "both" else [args.robot]
    wall = time.monotonic()
    tuned_by_robot: dict[str, VelocityLoopGains] = {}
    for name in robots:
        config = load_plant_config(options=ROBOTS[name])
        k_true, tau_true = true_plant(config)
        print(
            f"== {name} robot: mass {config.mass_kg:g} kg, Coulomb {config.coulomb_friction_nm:g}"
            f" N·m, breakaway {config.static_friction_nm:g} N·m; true K {k_true:.2f} rad/s per "
            f"duty, τ {tau_true * 1000:.0f} ms",
            flush=True,
        )
        run = pose_loop(config, None, 15.0, goal=GOAL)
        print(f"firmware's default gains, goal {tuple(GOAL)}: {goal_figures(run)}", flush=True)

        twin = Twin(config, None)
        try:
            report = tune.run_tune(
                twin.backend,
                GEOMETRY,
                EncoderConfig(),
                twin.clock,
                twin.sleep,
                tune.TuneConfig(),
                lambda _line: None,
            )
        finally:
            twin.close()
        if not report.ok:
            print(f"tune refused: {report.refused}")
            return 1
        breakaway_true = config.static_friction_nm / config.stall_torque_nm
        for w in report.wheels:
            pl = w.plant
            print(
                f"tune wheel {w.wheel + 1}: K {pl.gain_rad_s_per_duty:.2f} "
                f"({pl.gain_rad_s_per_duty / k_true - 1:+.1%}), τ {pl.time_constant_s * 1000:.0f}"
                f" ms ({pl.time_constant_s / tau_true - 1:+.1%}), Coulomb {pl.coulomb_duty:.1%}"
                f" (true {config.coulomb_friction_nm / config.stall_torque_nm:.1%}), breakaway "
                f"{pl.breakaway_duty:.1%} (true {breakaway_true:.1%})"
                f"; step {w.verify.line()}",
                flush=True,
            )
        gains = report.gains
        tuned_by_robot[name] = gains
        print(
            f"tuned gains: kff {gains.kff:.4f}, kp {gains.kp:.4f}, ki {gains.ki:.4f}; "
            f"bandwidth {report.bandwidth_rad_s:.1f} rad/s",
            flush=True,
        )
        run = pose_loop(config, gains, 10.0, goal=GOAL)
        print(f"tuned, goal: {goal_figures(run)}", flush=True)
        run = pose_loop(config, gains, SCENARIOS["exp-6.3"].duration_s, scenario="exp-6.3")
        print(f"tuned, exp-6.3: ground-truth RMS {tracking_rms_mm(run):.3f} mm", flush=True)
        if name == "reference":
            run = pose_loop(config, VELOCITY_LOOP_DEFAULTS, 10.0, goal=GOAL)
            print(f"driver defaults (nothing configured), goal: {goal_figures(run)}", flush=True)
            run = pose_loop(
                config, VELOCITY_LOOP_DEFAULTS, SCENARIOS["exp-6.3"].duration_s, scenario="exp-6.3"
            )
            print(
                f"driver defaults, exp-6.3: ground-truth RMS {tracking_rms_mm(run):.3f} mm",
                flush=True,
            )
    if args.plot:
        plot_steps(args.plot, tuned_by_robot)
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
