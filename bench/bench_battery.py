"""The goal and exp-6.3 on the twin's battery at 13.0 V and 11.0 V, with gains tuned at 12 V.

    python bench/bench_battery.py [--robot reference|NAME,NAME] [--no-plain]

For each robot (bench_tune.py's list): ``tune`` on the twin at a fixed 12 V supply and what
``--save`` writes (gains, ``max_wheel_speed_rad_s``); then, with those saved params, the goal
(1.0 m, 0.5 m, 90°: time into 2 mm / 0.2° and staying, peak-to-peak over 5-10 s) and exp-6.3
(ground-truth tracking RMS, second half) with the supply a battery at 13.0 V and at 11.0 V
open-circuit (the model's 80 mΩ internal resistance: the voltage sags under the motors' current;
5 Ah, so the charge drawn hardly moves it), printing the lowest and highest terminal voltage of
each run. Then the same with the firmware built without its supply measurement
(``-DSUPPLY_SENSE=0``: the duty is not scaled by 12 V / measured), to show that the compensation
is what holds the figures (``--no-plain`` leaves it out).

Everything runs in lock-step simulated time (``omni_base.tools.twin_runs``).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from bench_tune import REPO, ROBOTS, saved, tune_and_save

from omni_base.drivers.firmware_files import locate_firmware_variant
from omni_base.sim.battery import BatteryConfig
from omni_base.sim.plant_params import load_plant_config
from omni_base.sim.scenarios import SCENARIOS
from omni_base.tools.twin_runs import GOAL, goal_figures, pose_loop, tracking_rms_m

OPEN_CIRCUIT_V = (13.0, 11.0)


def battery_at(open_circuit_v: float) -> BatteryConfig:
    """A pack at this open-circuit voltage (full; 3 V from full to empty) with the model's
    internal resistance."""
    return BatteryConfig(full_v=open_circuit_v, empty_v=open_circuit_v - 3.0)


def supply_range(run) -> str:
    return f"supply {run.supply_v.min():.2f}-{run.supply_v.max():.2f} V"


def bench_robot(name: str, options: tuple[str, ...], workdir: Path, plain: Path | None) -> None:
    config = load_plant_config(options=options)
    print(f"== {name} robot: {', '.join(options) or 'the defaults'}", flush=True)
    path = workdir / f"{name}.yaml"
    path.write_text((REPO / "config" / "omni_base.yaml").read_text(encoding="utf-8"))
    tune_and_save(config, path)
    gains, limit = saved(path)
    print(
        f"tuned at 12 V: kff {gains.kff:.4f}, kp {gains.kp:.4f}, ki {gains.ki:.4f}; "
        f"max_wheel_speed_rad_s {limit:g}",
        flush=True,
    )
    duration = SCENARIOS["exp-6.3"].duration_s
    firmwares = [("compensated", None)] + ([("no compensation", plain)] if plain else [])
    for label, firmware in firmwares:
        for volts in OPEN_CIRCUIT_V:
            battery = battery_at(volts)
            kwargs = dict(max_wheel_speed_rad_s=limit, battery=battery, firmware=firmware)
            run = pose_loop(config, gains, 10.0, goal=GOAL, **kwargs)
            print(
                f"{label}, battery {volts:.1f} V open-circuit, goal: {goal_figures(run).line()}"
                f" ({supply_range(run)})",
                flush=True,
            )
            run = pose_loop(config, gains, duration, scenario="exp-6.3", **kwargs)
            print(
                f"{label}, battery {volts:.1f} V open-circuit, exp-6.3: ground-truth RMS "
                f"{tracking_rms_m(run) * 1000:.3f} mm ({supply_range(run)})",
                flush=True,
            )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="reference", help=f"{', '.join(ROBOTS)} or a comma list")
    ap.add_argument("--no-plain", action="store_true", help="leave out the uncompensated runs")
    args = ap.parse_args(argv)
    robots = list(ROBOTS) if args.robot == "all" else args.robot.split(",")
    unknown = [r for r in robots if r not in ROBOTS]
    if unknown:
        ap.error(f"unknown robot {', '.join(unknown)}; the robots: {', '.join(ROBOTS)}")
    plain = None if args.no_plain else locate_firmware_variant("nosupply", "-DSUPPLY_SENSE=0")
    wall = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="bench_battery_") as workdir:
        for name in robots:
            try:
                bench_robot(name, ROBOTS[name], Path(workdir), plain)
            except RuntimeError as exc:
                print(f"{name}: {exc}")
                return 1
    print(f"wall time {time.monotonic() - wall:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
