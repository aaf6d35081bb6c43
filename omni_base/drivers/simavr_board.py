"""The real firmware as a board on a serial port, in real time: the ELF a user flashes, in simavr.

From the command line, for a driver (``driver:=hardware``) or a terminal.

The harness (``firmware/sim/omni_base_sim``, C on libsimavr) runs the ATmega2560 at 16 MHz with
USART0 on a pseudo-terminal and three modelled motors + encoders on the firmware's pins. With
``--plant dynamic`` it is the coupled twin: the same firmware driving the dynamic base model of
``omni-base-sim --plant dynamic`` (``omni_base.sim.dynamics``, the one model) instead of the
harness's first-order motors; the harness reads the firmware's PWM duty, DIR and enable pins,
``omni_base.drivers.twin_plant`` steps ``TerminalDrivenBase`` with them and hands the wheel
angles back, which the harness turns into encoder edges (docs/firmware-sim.md, "The coupled
twin")::

    python -m omni_base.drivers.simavr_board --plant dynamic --link /tmp/omni_base_board \
        [--plant-params robot.yaml] [--plant-param mass_kg=20 ...] [--plant-step-us 4000]

Without ``--plant dynamic`` the harness keeps its built-in first-order motors, the default. For
simulated time, in lock-step from Python (tests and scripts), use
``omni_base.drivers.simavr_harness.SimavrBoard``::

    board = SimavrBoard(link, plant="dynamic", plant_config=load_plant_config("robot.yaml"))
    board.step(t_s)                  # firmware + model up to t_s (simulated)
    board.pose, board.wheel_speeds_rad_s, board.plant   # the model's truth
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterable
from pathlib import Path

from omni_base.drivers.firmware_files import (
    SimavrUnavailableError,
    locate_firmware,
    locate_harness,
)
from omni_base.drivers.twin_plant import (
    DEFAULT_PLANT_STEP_US,
    PLANTS,
    TwinPlant,
)
from omni_base.kinematics import BaseGeometry
from omni_base.sim.battery import Battery, BatteryConfig, battery_config_from_options
from omni_base.sim.dynamics import DynamicPlantConfig
from omni_base.sim.plant_params import PlantParameterError, load_plant_config
from omni_base.sim.terminal_driven import TerminalDrivenBase


def _twin_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m omni_base.drivers.simavr_board",
        description=__doc__.strip().splitlines()[0]
        + " Other options go to the harness (omni_base_sim --help, below).",
        add_help=False,
    )
    parser.add_argument("-h", "--help", action="store_true")
    parser.add_argument(
        "--plant",
        choices=PLANTS,
        default="first-order",
        help="first-order: the harness's own motor model (default); dynamic: the coupled twin, "
        "the firmware driving omni_base.sim.dynamics (the plant of omni-base-sim --plant dynamic)",
    )
    parser.add_argument(
        "--plant-params",
        metavar="FILE",
        help="YAML file of plant parameters (keys of config/dynamic_plant.yaml, SI units)",
    )
    parser.add_argument(
        "--plant-param",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="one plant parameter, after the file (repeatable), e.g. mass_kg=20",
    )
    parser.add_argument(
        "--battery",
        action="store_true",
        help="with --plant dynamic: the supply is a battery (3S lithium, 12.6 V full, 80 mOhm) "
        "whose voltage sags under the motors and falls with the charge drawn; the board's ADC "
        "measures it",
    )
    parser.add_argument(
        "--battery-param",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a battery parameter (repeatable): full_v, empty_v, capacity_ah, "
        "internal_resistance_ohm, initial_charge, idle_current_a",
    )
    parser.add_argument(
        "--plant-step-us",
        type=int,
        default=DEFAULT_PLANT_STEP_US,
        help="the model's step in us (a multiple of 100; default %(default)s)",
    )
    parser.add_argument(
        "--stall-wheel",
        type=int,
        action="append",
        default=[],
        metavar="I",
        help="wheel I (0..2) stalled from the start (repeatable); with --plant dynamic the model "
        "holds it at rest whatever its motor does, else the harness's motor stands still",
    )
    return parser


INPUT_COMMANDS = ("estop", "driver-fault", "supply")  # the harness's input commands


def _pass_input_commands(source, harness_stdin, lock: threading.Lock) -> None:
    """Lines typed on the twin's stdin (``estop open``, ``estop closed``, ``driver-fault 1``,
    ``supply 11.1``) to the harness, which takes them before its next model answer. Anything
    else is refused here: on that channel it would be read as the model's answer."""
    while True:
        try:
            line = source.readline()
        except OSError:  # a background job reading its terminal (SIGTTIN ignored): wait
            time.sleep(0.2)
            continue
        if not line:
            return  # the end of the input: no more commands
        words = line.split()
        if not words:
            continue
        if words[0] not in INPUT_COMMANDS:
            print(
                f"twin: not an input command: {line.strip()!r} (try: estop open, estop "
                "closed, driver-fault 1, supply 11.1)",
                file=sys.stderr,
                flush=True,
            )
            continue
        try:
            with lock:
                harness_stdin.write(" ".join(words) + "\n")
                harness_stdin.flush()
        except (BrokenPipeError, ValueError, OSError):
            return
        print(f"twin: {' '.join(words)}", file=sys.stderr, flush=True)


def run_twin_real_time(
    harness: Path,
    firmware: Path,
    harness_args: list[str],
    config: DynamicPlantConfig,
    step_us: int = DEFAULT_PLANT_STEP_US,
    geometry: BaseGeometry | None = None,
    stalled: Iterable[int] = (),
    battery: BatteryConfig | None = None,
) -> int:
    """The coupled twin in real time: the harness paces the firmware against the wall clock and
    this process answers its model steps until it exits (SIGINT/SIGTERM are passed on to it).
    ``stalled``: wheel indices (0 = wheel 1) the model holds at rest from the start."""
    base = TerminalDrivenBase(
        geometry or BaseGeometry(), config, battery=None if battery is None else Battery(battery)
    )
    for index in stalled:
        base.stall_wheel(index)
    twin = TwinPlant(base, body="--imu" in harness_args)
    args = [str(harness), *harness_args, "--external-plant", "--plant-step-us", str(step_us)]
    proc = subprocess.Popen(
        [*args, str(firmware)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, bufsize=1
    )
    assert proc.stdin is not None and proc.stdout is not None
    to_harness = threading.Lock()  # the model's answers and the typed commands share its stdin
    # In the background of a shell a read of the terminal would stop this process (SIGTTIN)
    # and with it the model the harness waits for: ignored, the read fails instead.
    if hasattr(signal, "SIGTTIN"):
        signal.signal(signal.SIGTTIN, signal.SIG_IGN)
    if sys.stdin is not None:
        threading.Thread(
            target=_pass_input_commands, args=(sys.stdin, proc.stdin, to_harness), daemon=True
        ).start()

    def pass_on(signum: int, _frame: object) -> None:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)

    # (a SIGINT the shell started us with ignored, a background job, stays ignored)
    wanted = [signal.SIGTERM]
    if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
        wanted.append(signal.SIGINT)
    previous = {sig: signal.signal(sig, pass_on) for sig in wanted}
    wall0 = time.monotonic()
    failed = False
    try:
        pty_line = proc.stdout.readline()
        if pty_line:
            print(pty_line.strip(), flush=True)
        for line in proc.stdout:
            if not line.startswith("plant "):
                print(line.rstrip("\n"), flush=True)
                continue
            try:
                answer = twin.answer(line)
            except ValueError as exc:  # a request the model cannot answer: stop, say why
                print(f"twin: {exc}", file=sys.stderr)
                failed = True
                break
            try:
                with to_harness:
                    proc.stdin.write(answer + "\n")
                    proc.stdin.flush()
            except (BrokenPipeError, ValueError):
                break
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        for stream in (proc.stdin, proc.stdout):
            with contextlib.suppress(BrokenPipeError):
                stream.close()
        rc = proc.wait()
    wall_s = time.monotonic() - wall0
    if failed:
        rc = rc or 1
    print(
        f"twin: {base.t_s:.1f} s simulated in {wall_s:.1f} s, {twin.requests} model steps "
        f"({twin.cuts} cut short by a duty change)",
        file=sys.stderr,
    )
    return rc


def main(argv: list[str] | None = None) -> int:
    """``python -m omni_base.drivers.simavr_board [--plant dynamic ...] [harness options]``: build
    what is missing, then run the harness on the firmware in real time (with the first-order
    plant it replaces this process; with the dynamic one this process is the model)."""
    parser = _twin_parser()
    options, rest = parser.parse_known_args(sys.argv[1:] if argv is None else argv)
    if options.help:
        print(parser.format_help())
    if options.plant == "dynamic" and "--lockstep" in rest:
        print(
            "--lockstep: from a shell the twin runs in real time; for lock-step use "
            "SimavrBoard(plant='dynamic') (this module's docstring)",
            file=sys.stderr,
        )
        return 2
    try:
        config = load_plant_config(options.plant_params, options.plant_param)
    except PlantParameterError as exc:
        print(f"plant parameters: {exc}", file=sys.stderr)
        return 2
    if options.plant != "dynamic" and (options.plant_params or options.plant_param):
        print("--plant-params/--plant-param need --plant dynamic", file=sys.stderr)
        return 2
    battery = None
    if options.battery or options.battery_param:
        if options.plant != "dynamic":
            print("--battery/--battery-param need --plant dynamic", file=sys.stderr)
            return 2
        try:
            battery = battery_config_from_options(options.battery_param)
        except ValueError as exc:
            print(f"battery: {exc}", file=sys.stderr)
            return 2
    if options.plant_step_us < 100 or options.plant_step_us % 100:
        print("--plant-step-us must be a multiple of 100 (us)", file=sys.stderr)
        return 2
    if any(not 0 <= i <= 2 for i in options.stall_wheel):
        print(f"--stall-wheel: a wheel index 0..2, got {options.stall_wheel}", file=sys.stderr)
        return 2
    if options.plant != "dynamic":  # the harness's own motors stall themselves
        rest += [arg for i in options.stall_wheel for arg in ("--stall-wheel", str(i))]
    try:
        harness, firmware = locate_harness(), locate_firmware()
    except SimavrUnavailableError as exc:
        print(f"cannot run the firmware board: {exc}", file=sys.stderr)
        return 2
    if options.help:
        return subprocess.call([str(harness), "--help"])
    if options.plant == "dynamic":
        return run_twin_real_time(
            harness,
            firmware,
            rest,
            config,
            options.plant_step_us,
            stalled=options.stall_wheel,
            battery=battery,
        )
    os.execv(harness, [str(harness), *rest, str(firmware)])
    return 0  # not reached


if __name__ == "__main__":
    sys.exit(main())
