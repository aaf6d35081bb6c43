"""The coupled twin for hours of simulated time, in lock-step (figures only, no pass/fail).

The firmware ELF in simavr driving the dynamic base model (``SimavrBoard(plant="dynamic")``),
the real host stack on its pty (``BaseDriver`` + ``SerialBackend``, updated every 20 ms as the
ROS driver's timer does, the driver's default gains sent with SET_GAINS), and a 15 s cycle of
wheel commands repeated for ``--hours`` (default 2): starts, a turn on the spot, a reversal
through zero, full speed, slow creeping against stiction, and stops long enough for the base to
coast to rest (the firmware's drivers open, EN low). A soak of the real-time twin once stopped
after 519 s on the model's float time; this is that, longer, faster than real time.

Printed every ``--progress-s`` of simulated time and at the end: simulated and wall time, the
real-time factor, the model's steps (and those cut short by a duty change), and the errors, each
of which should stay 0:

- the run stopping early (any exception: the twin refusing a plant request, the harness dying);
- encoder edges lost at rest (the firmware's counters against the model's edges, every cycle);
- the firmware's impossible encoder transitions, control-tick overruns, dropped reports, rx
  errors, and any fault flag its STATUS frames carried after the handshake but PWM_SATURATED
  (the full-speed part asks for it: 30 rad/s is above the motors' 29 rad/s at 12 V);
- the host's frame errors and lost frames, reconnects and board reboots it saw.

Run: nice python bench/bench_twin_soak.py [--hours 2] [--progress-s 600]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from omni_base.drivers import protocol as p
from omni_base.drivers.backend import LinkState
from omni_base.drivers.base_driver import BaseDriver
from omni_base.drivers.firmware_files import US_PER_S, SimavrUnavailableError
from omni_base.drivers.serial_backend import SerialBackend
from omni_base.drivers.serial_config import SerialConfig
from omni_base.drivers.simavr_harness import SimavrBoard
from omni_base.kinematics import BaseGeometry
from omni_base.sim.dynamics import DynamicPlantConfig, tuned_velocity_gains

DT_S = 0.02  # the driver node's timer (50 Hz)
# (seconds, wheel targets rad/s): one cycle, 15 s, ending at rest
CYCLE: tuple[tuple[float, tuple[float, float, float]], ...] = (
    (2.0, (5.0, -5.0, 0.0)),
    (2.0, (8.0, 8.0, 8.0)),
    (1.5, (-10.0, 4.0, 6.0)),
    (1.0, (30.0, -30.0, 30.0)),
    (2.5, (0.0, 0.0, 0.0)),
    (3.0, (0.4, -0.2, 0.1)),  # slow: stick and slip
    (3.0, (0.0, 0.0, 0.0)),
)
CYCLE_S = sum(d for d, _ in CYCLE)


def command_at(t_s: float) -> tuple[float, float, float]:
    phase = t_s % CYCLE_S
    for duration, targets in CYCLE:
        if phase < duration:
            return targets
        phase -= duration
    return CYCLE[-1][1]


def soak(hours: float, progress_s: float) -> int:
    geometry = BaseGeometry()
    gains = tuned_velocity_gains(geometry, DynamicPlantConfig())
    errors: dict[str, int] = {}
    stopped: str | None = None
    rest_checks = 0
    faults_seen = p.Fault.NONE
    first_seen: dict[str, float] = {}  # fault name -> when the host first saw it
    with tempfile.TemporaryDirectory() as tmp:
        link = str(Path(tmp) / "board")
        board = SimavrBoard(link, geometry, plant="dynamic")
        backend = SerialBackend(SerialConfig(port=link, velocity_gains=gains))
        driver = BaseDriver(backend, geometry)
        t_s = 0.0
        wall0, cpu0 = time.perf_counter(), time.process_time()
        next_progress = progress_s
        end_s = hours * 3600.0
        steps = round(end_s / DT_S)
        start_diag = None

        def report(final: bool = False) -> None:
            wall = time.perf_counter() - wall0
            twin = board._twin
            unexpected = faults_seen & ~p.Fault.PWM_SATURATED
            errors["fault flags seen"] = bin(unexpected).count("1")
            total = sum(errors.values()) + (stopped is not None)
            listed = ", ".join(f"{k} {v}" for k, v in sorted(errors.items()) if v) or "none"
            print(
                f"{'end' if final else 'at'} {t_s:8.1f} s simulated ({t_s / 3600:.2f} h) in "
                f"{wall:7.1f} s wall: {t_s / wall:.2f}x real time; model steps "
                f"{twin.requests if twin else 0} ({twin.cuts if twin else 0} cut); "
                f"rest checks {rest_checks}; errors {total} ({listed}); faults seen (first at): "
                + (", ".join(f"{k} {v:.2f} s" for k, v in first_seen.items()) or "none"),
                flush=True,
            )

        try:
            for k in range(1, steps + 1):
                t_s = k * DT_S
                if backend.state is LinkState.CONNECTED:
                    driver.set_wheel_command(command_at(t_s), t_s)
                board.step(t_s)
                driver.update(t_s)
                if start_diag is None and backend.state is LinkState.CONNECTED:
                    start_diag = board.diag()
                if start_diag is not None and backend.last_status is not None:
                    # (from the handshake on: a STATUS read before the board took the HELLO
                    # carries NOT_CONFIGURED, as it should)
                    flags = p.Fault(backend.last_status.fault_flags)
                    for fault in flags & ~faults_seen:
                        first_seen[fault.name or str(fault)] = t_s
                    faults_seen |= flags
                phase = t_s % CYCLE_S
                if start_diag is not None and abs(phase) < DT_S / 2 and t_s > CYCLE_S / 2:
                    # the end of a cycle: at rest, the counters hold every edge the model made
                    if not any(board.plant.wheel_speeds_rad_s):
                        rest_checks += 1
                        counts, edges = board.encoder_counts, board.model_edges
                        lost = sum(c != e % 2**32 for c, e in zip(counts, edges))
                        errors["edges lost at rest"] = errors.get("edges lost at rest", 0) + lost
                    else:
                        errors["not at rest"] = errors.get("not at rest", 0) + 1
                    _firmware_errors(board, start_diag, errors)
                    _host_errors(backend, errors)
                if t_s >= next_progress:
                    report()
                    next_progress += progress_s
        except (RuntimeError, ValueError, OSError) as exc:
            stopped = f"stopped at {t_s:.3f} s: {exc}"
        finally:
            wall_s = time.perf_counter() - wall0
            cpu_s = time.process_time() - cpu0
            if start_diag is not None and stopped is None:
                _firmware_errors(board, start_diag, errors)
                _host_errors(backend, errors)
            harness_us = board.model.t_us
            model_s = board.plant.t_s if board.plant is not None else float("nan")
            driver.close()
            board.close()
    report(final=True)
    if stopped:
        print(f"the run {stopped}")
    print(
        f"wall {wall_s:.0f} s, this process's CPU {cpu_s:.0f} s; the harness at "
        f"{harness_us / US_PER_S:.6f} s, the model at {model_s:.6f} s (its step ahead)"
    )
    return 1 if stopped or any(errors.values()) else 0


def _firmware_errors(board: SimavrBoard, start: dict, errors: dict[str, int]) -> None:
    now = board.diag()
    for key in ("tick_overruns", "reports_dropped", "rx_errors", "rx_overflows"):
        errors[key] = int(now[key]) - int(start[key])
    errors["encoder_errors"] = sum(now["encoder_errors"]) - sum(start["encoder_errors"])


def _host_errors(backend: SerialBackend, errors: dict[str, int]) -> None:
    status = backend.status()
    errors["frame_errors"] = status.frame_errors
    errors["frames_lost"] = status.frames_lost
    errors["reconnects"] = status.reconnects
    errors["reboots"] = status.reboots


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hours", type=float, default=2.0, help="simulated time (default 2)")
    parser.add_argument(
        "--progress-s", type=float, default=600.0, help="a progress line every this much"
    )
    args = parser.parse_args()
    print(
        f"coupled twin, lock-step, {args.hours:g} h simulated: the driver at {1 / DT_S:.0f} Hz, "
        f"a {CYCLE_S:.0f} s cycle of wheel commands"
    )
    try:
        return soak(args.hours, args.progress_s)
    except SimavrUnavailableError as exc:
        print(f"cannot run: {exc}")
        return 1


if __name__ == "__main__":
    sys.exit(main())
