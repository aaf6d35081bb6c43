"""Firmware budgets, measured on the ELF a user flashes, run in simavr (figures only, no pass/fail).

1. Size (avr-size): flash = text + data against 32 KiB, RAM = data + bss against 2 KiB (of the
   ATmega2560's 8 KiB).
2. All three wheels commanded at 30 rad/s (full speed: ~5.7 kHz of encoder edges per wheel at
   x4) for 10 s of simulated time, by the real host stack (BaseDriver + SerialBackend over the
   pty, 5 ms ticks, in lock-step), then STOP and 1 s to stand still:
   - encoder edges lost: the firmware's counters against the edges the harness's encoder model
     made (exact, cycle-timed edges), and the firmware's own impossible-transition count;
   - control-tick overruns and dropped reports: the firmware's omni_diag counters, and the
     reports the host received against 100 Hz x the run time;
   - CPU load: cycles not spent in SLEEP, worst 4 ms window and mean (simavr counts cycles at
     16 MHz); a firmware that never sleeps reads 100 %; plus the firmware's longest loop pass
     and the functions the awake cycles went to (the harness's --profile);
   - simulated / real time of the harness alone (its `run` commands), and of the whole loop.
3. The same with encoders of twice the resolution (600 ppr: the firmware built with
   -DENCODER_PPR=600, the harness run with --encoder-ppr 600), i.e. twice the edge rate: the
   headroom for finer encoders.
4. The coupled twin: the 300 ppr run with the firmware driving the dynamic base model
   (``SimavrBoard(plant="dynamic")``, the model stepped every 4 ms and at each duty change):
   its real-time factor, simulated / real time of the harness with the Python model answering
   its steps (what ``python -m omni_base.drivers.simavr_board --plant dynamic`` needs >= 1 for),
   the whole loop's, the model's share, and simulated time per CPU second of harness + model
   (what one free core gives, whatever else the machine runs).

Run: python bench/bench_firmware.py   (needs avr-gcc and simavr: .ci/run installs them)
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from omni_base.drivers.backend import LinkState
from omni_base.drivers.base_driver import BaseDriver, DriverConfig
from omni_base.drivers.firmware_files import (
    SimavrUnavailableError,
    locate_firmware,
    locate_firmware_variant,
    profile_by_function,
)
from omni_base.drivers.serial_backend import SerialBackend
from omni_base.drivers.serial_config import SerialConfig
from omni_base.drivers.simavr_harness import SimavrBoard
from omni_base.drivers.twin_plant import DEFAULT_PLANT_STEP_US, TwinPlant
from omni_base.kinematics import BaseGeometry
from omni_base.odometry import EncoderConfig

FLASH_BUDGET_B = 32 * 1024
RAM_BUDGET_B = 2 * 1024
RAM_TOTAL_B = 8 * 1024
SPEED_RAD_S = 30.0
RUN_S = 10.0
SETTLE_S = 1.0
DT_S = 0.005
REPORT_RATE_HZ = 100.0
TARGET_WORST_LOAD = 0.60  # the target: the worst 4 ms window at the 300 ppr edge rate


def avr_size(elf: Path) -> tuple[int, int, int]:
    """(text, data, bss) in bytes, from avr-size's Berkeley format."""
    tool = shutil.which("avr-size")
    if tool is None:
        raise SimavrUnavailableError("avr-size (binutils-avr) is not installed")
    out = subprocess.run([tool, "-B", str(elf)], capture_output=True, text=True, check=True)
    text, data, bss = (int(v) for v in out.stdout.splitlines()[1].split()[:3])
    return text, data, bss


class TimedBoard(SimavrBoard):
    """Adds up the wall time the harness spends simulating (its `run` commands)."""

    sim_wall_s = 0.0

    def _command(self, line: str) -> str:
        if not line.startswith("run "):
            return super()._command(line)
        start = time.perf_counter()
        try:
            return super()._command(line)
        finally:
            self.sim_wall_s += time.perf_counter() - start


class TimedTwin(TwinPlant):
    """Adds up the wall and CPU time the Python model spends answering the harness's steps."""

    model_wall_s = 0.0
    model_cpu_s = 0.0

    def answer(self, line: str) -> str:
        start, cpu = time.perf_counter(), time.process_time()
        try:
            return super().answer(line)
        finally:
            self.model_wall_s += time.perf_counter() - start
            self.model_cpu_s += time.process_time() - cpu


def process_cpu_s(pid: int) -> float:
    """User + system CPU seconds of a running process (Linux /proc), NaN elsewhere."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return float("nan")
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def full_speed_run(
    firmware: Path,
    ppr: int = 300,
    plant: str = "first-order",
    plant_step_us: int = DEFAULT_PLANT_STEP_US,
    imu: bool = False,
) -> dict[str, float]:
    geometry = BaseGeometry()
    with tempfile.TemporaryDirectory() as tmp:
        link = str(Path(tmp) / "board")
        profile = Path(tmp) / "profile.txt"
        # (the twin's run without --profile: what its real-time mode runs)
        profiled = plant == "first-order"
        board = TimedBoard(
            link,
            geometry,
            firmware=firmware,
            profile_path=profile if profiled else None,
            encoder_ppr=ppr,
            plant=plant,
            plant_step_us=plant_step_us,
            imu=imu,
        )
        if board.plant is not None:
            board._twin = TimedTwin(board.plant)
        backend = SerialBackend(SerialConfig(port=link, encoder_ppr=ppr))
        driver = BaseDriver(
            backend, geometry, EncoderConfig(ppr=ppr), DriverConfig(max_wheel_speed_rad_s=30.0)
        )
        reports = 0
        on_report = backend.poll

        def counting_poll(now_s, *args, **kwargs):
            nonlocal reports
            samples = on_report(now_s, *args, **kwargs)
            reports += len(samples)
            return samples

        backend.poll = counting_poll  # type: ignore[method-assign]
        imu_samples = 0
        on_imu = backend.poll_imu

        def counting_poll_imu(now_s):
            nonlocal imu_samples
            samples = on_imu(now_s)
            imu_samples += len(samples)
            return samples

        backend.poll_imu = counting_poll_imu  # type: ignore[method-assign]
        t_s = 0.0
        wall0 = time.perf_counter()
        try:
            while backend.state is not LinkState.CONNECTED and t_s < 1.0:
                t_s += DT_S
                board.step(t_s)
                driver.update(t_s)
            if backend.state is not LinkState.CONNECTED:
                raise RuntimeError(f"no handshake: {backend.status().message}")
            start_diag, reports, imu_samples = board.diag(), 0, 0
            board.reset_load_figures()
            command = (SPEED_RAD_S,) * 3
            for _ in range(round(RUN_S / DT_S)):
                t_s += DT_S
                driver.set_wheel_command(command, t_s)
                board.step(t_s)
                driver.update(t_s)
            moving = board.model
            end_diag, received, imu_received = board.diag(), reports, imu_samples
            hot = []
            if profiled:
                board.write_profile(profile)
                hot = profile_by_function(profile, firmware)
            for _ in range(round(SETTLE_S / DT_S)):
                t_s += DT_S
                driver.set_wheel_command((0.0, 0.0, 0.0), t_s)
                board.step(t_s)
                driver.update(t_s)
            wall_s = time.perf_counter() - wall0
            harness_cpu_s = process_cpu_s(board._proc.pid)
            counts, edges, state = board.encoder_counts, board.model_edges, board.model
            final_diag = board.diag()
            status = backend.status()
        finally:
            driver.close()
            board.close()
    lost = [abs(((e & 0xFFFFFFFF) - c + 2**31) % 2**32 - 2**31) for c, e in zip(counts, edges)]
    return {
        "wheel_speed_rad_s": min(moving.speeds_rad_s),
        "edge_rate_hz": min(moving.speeds_rad_s) * 4 * ppr / (2 * 3.141592653589793),
        "edges_per_wheel": min(abs(e) for e in edges),
        "edges_lost": max(lost),
        "encoder_errors": sum(final_diag["encoder_errors"]),  # type: ignore[arg-type]
        "tick_overruns": end_diag["tick_overruns"] - start_diag["tick_overruns"],  # type: ignore[operator]
        "control_ticks": end_diag["control_ticks"] - start_diag["control_ticks"],  # type: ignore[operator]
        "reports_dropped": end_diag["reports_dropped"] - start_diag["reports_dropped"],  # type: ignore[operator]
        "reports_received": received,
        "imu_received": imu_received,
        "frames_lost_host": status.frames_lost,
        "load_worst": moving.load_worst,
        "load_mean": moving.load_mean,
        "slept_fraction": state.slept_cycles / state.cycles if state.cycles else 0.0,
        "max_loop_us": final_diag["max_loop_us"],
        "harness_ratio": (state.cycles / 16e6) / board.sim_wall_s,
        "loop_ratio": (state.cycles / 16e6) / wall_s,
        "model_share": (
            board._twin.model_wall_s / wall_s if isinstance(board._twin, TimedTwin) else 0.0
        ),
        "model_steps": board._twin.requests if board._twin is not None else 0,
        "cpu_ratio": (state.cycles / 16e6)
        / (harness_cpu_s + (board._twin.model_cpu_s if isinstance(board._twin, TimedTwin) else 0)),
        "hot": hot,
        "awake_cycles": sum(c for _, c in hot),
        "run_cycles": moving.cycles,
    }


def main() -> int:
    try:
        firmware = locate_firmware()
        text, data, bss = avr_size(firmware)
    except SimavrUnavailableError as exc:
        print(f"cannot run: {exc}")
        return 1
    flash, ram = text + data, data + bss
    print(f"firmware: {firmware}")
    print(
        f"flash (text + data): {flash:6d} B = {flash / 1024:5.1f} KiB of a 32 KiB budget "
        f"({100 * flash / FLASH_BUDGET_B:4.1f} %)"
    )
    print(
        f"RAM (data + bss):    {ram:6d} B = {ram / 1024:5.2f} KiB of a 2 KiB budget "
        f"({100 * ram / RAM_BUDGET_B:4.1f} %; {100 * ram / RAM_TOTAL_B:4.1f} % of 8 KiB)"
    )
    try:
        r = full_speed_run(firmware)
    except SimavrUnavailableError as exc:
        print(f"simulation: cannot run: {exc}")
        return 1
    report(r, "300 ppr encoders (the paper's)", profile=True)
    met = r["load_worst"] <= TARGET_WORST_LOAD
    print(
        f"target, worst window <= {100 * TARGET_WORST_LOAD:.0f} % at this edge rate: "
        f"{'met' if met else 'NOT met'} ({100 * r['load_worst']:.1f} %)"
    )
    try:
        ri = full_speed_run(firmware, imu=True)
    except SimavrUnavailableError as exc:
        print(f"imu: cannot run: {exc}")
        return 1
    report(
        ri,
        "300 ppr with the IMU breakout (a burst read every tick, IMU_REPORT every 10 ms)",
        profile=True,
    )
    print(f"IMU samples received:      {ri['imu_received']} (100 Hz x {RUN_S:g} s expected)")
    try:
        fine = locate_firmware_variant("ppr600", "-DENCODER_PPR=600")
        r2 = full_speed_run(fine, ppr=600)
    except SimavrUnavailableError as exc:
        print(f"600 ppr: cannot run: {exc}")
        return 1
    report(r2, "600 ppr encoders (twice the edge rate)", profile=True)
    clean = r2["edges_lost"] == 0 and r2["tick_overruns"] == 0 and r2["encoder_errors"] == 0
    print(
        "target, 0 lost edges and 0 tick overruns at twice the edge rate: "
        f"{'met' if clean else 'NOT met'}"
    )
    try:
        t = full_speed_run(firmware, plant="dynamic")
    except SimavrUnavailableError as exc:
        print(f"twin: cannot run: {exc}")
        return 1
    print(
        f"\n== coupled twin (the firmware driving omni_base.sim.dynamics, --plant dynamic), the "
        f"300 ppr run: wheels at {t['wheel_speed_rad_s']:.2f} rad/s"
    )
    print(
        f"real-time factor:          {t['harness_ratio']:.2f}x (harness + model answering its "
        f"{t['model_steps']} steps), {t['loop_ratio']:.2f}x with the Python host in lock-step; "
        f"the model took {100 * t['model_share']:.0f} % of the wall time"
    )
    print(
        f"                           {t['cpu_ratio']:.2f}x per CPU second of harness + model "
        f"(what a free core gives; {r['cpu_ratio']:.2f}x for the first-order run, profiled)"
    )
    print(
        f"encoder edges lost:        {t['edges_lost']}; impossible transitions: "
        f"{t['encoder_errors']}; tick overruns: {t['tick_overruns']}"
    )
    return 0


def report(r: dict, title: str, profile: bool) -> None:
    expected_reports = round(RUN_S * REPORT_RATE_HZ)
    print(
        f"\n== {title}: {RUN_S:.0f} s simulated, all wheels commanded at {SPEED_RAD_S:.0f} rad/s "
        f"(reached {r['wheel_speed_rad_s']:.2f} rad/s: {r['edge_rate_hz']:.0f} edges/s per wheel)"
    )
    print(f"encoder edges lost:        {r['edges_lost']} (of {r['edges_per_wheel']} per wheel)")
    print(f"impossible transitions:    {r['encoder_errors']}")
    print(f"control-tick overruns:     {r['tick_overruns']} (of {r['control_ticks']} ticks)")
    print(
        f"reports dropped (board):   {r['reports_dropped']}; host received "
        f"{r['reports_received']} of {expected_reports} at 100 Hz, {r['frames_lost_host']} lost"
    )
    if r["slept_fraction"] == 0.0:
        print("CPU load:                  100 % (the firmware never executes SLEEP)")
    else:
        print(
            f"CPU load (ISR + loop):     worst {100 * r['load_worst']:.1f} % of a 4 ms window, "
            f"mean {100 * r['load_mean']:.1f} %"
        )
    print(f"longest main-loop pass:    {r['max_loop_us']} us (firmware's own measure)")
    if profile:
        print("where the awake cycles went (from power-up to the end of the run):")
        for name, cycles in r["hot"][:8]:
            print(f"  {100 * cycles / r['run_cycles']:5.1f} % of all cycles  {name}")
    print(
        f"simulated / real time:     {r['harness_ratio']:.2f}x for the harness alone, "
        f"{r['loop_ratio']:.2f}x with the Python host in lock-step"
    )


if __name__ == "__main__":
    sys.exit(main())
