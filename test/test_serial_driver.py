"""Closed loop: BaseDriver + SerialBackend (host) ↔ a board, over a real pty and pyserial.

Two boards, one set of tests (the ``board_kind`` parameter): ``emulator`` is the Python
BoardEmulator; ``firmware`` is the real firmware ELF in simavr under firmware/sim/omni_base_sim
(SimavrBoard), with modelled motors and encoders on its pins. The firmware parameter skips, with
the reason, where avr-gcc or simavr is missing. Host and board run in lock-step on one fake clock
(5 ms ticks), so a second of robot time costs milliseconds (emulator) or tens of milliseconds
(firmware) and the results are deterministic; only the bytes travel through the kernel's pty.
"""

from __future__ import annotations

import bisect
import contextlib
import itertools
import math
import os
import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from omni_base.drivers import protocol as p
from omni_base.drivers.backend import LinkState
from omni_base.drivers.base_driver import ERROR, OK, WARN, BaseDriver, DriverConfig
from omni_base.drivers.emulator_board import BoardEmulator
from omni_base.drivers.emulator_config import ByteFaults, EmulatorConfig
from omni_base.drivers.firmware_files import SimavrUnavailableError, locate_firmware, locate_harness
from omni_base.drivers.serial_backend import SerialBackend
from omni_base.drivers.serial_config import SerialConfig
from omni_base.drivers.simavr_harness import SimavrBoard
from omni_base.kinematics import BaseGeometry, Pose2D
from omni_base.odometry import EncoderConfig
from omni_base.sim.simulation import PlantConfig
from omni_base.velocity_loop import VelocityLoopGains

DT_S = 0.005
COUNTS_PER_RAD = 1200 / (2 * math.pi)  # 300 ppr × 4 (quadrature), gear ratio 1
GEOMETRY = BaseGeometry()
BOARDS = ["emulator", "firmware"]
# Heading the odometry may lose across a reboot while turning at 0.87 rad/s: one report period
# (10 ms); the firmware also takes 4.5 ms to boot and its new clock mapping starts coarse.
REBOOT_HEADING_DEG = {"emulator": 1.0, "firmware": 1.5}
# Age of the host's newest sample: a report period plus a tick; the firmware's reports also take
# 2.4 ms on the line and are handed on by the kernel a tick later now and then on a busy machine.
SAMPLE_AGE_S = {"emulator": 0.02, "firmware": 0.03}
# How closely the odometry's wheel speeds follow a settled command: the emulator's plant follows
# it exactly; the firmware's PI loop measures speed over 16 ms, where one count is 0.33 rad/s,
# so its wheel dithers around the target by up to ~0.06 rad/s.
SPEED_TOLERANCE_RAD_S = {"emulator": 0.05, "firmware": 0.1}


@dataclass
class Loop:
    board: BoardEmulator | SimavrBoard
    backend: SerialBackend
    driver: BaseDriver
    t_s: float = 0.0
    host_clock_offset_s: float = 0.0  # a step of the host's node clock (the board's runs on)
    monotonic: bool = False  # also give the driver a monotonic clock (t_s), as the node does
    kind: str = "emulator"
    history: list[tuple[float, Pose2D]] = field(default_factory=list)  # (t_s, true pose)

    @property
    def emulator(self) -> BoardEmulator | SimavrBoard:
        """The board's name from when the emulator was the only one (emulator-only tests)."""
        return self.board

    @property
    def host_t_s(self) -> float:
        return self.t_s + self.host_clock_offset_s

    @property
    def mono_s(self) -> float | None:
        return self.t_s if self.monotonic else None

    def run(self, duration_s: float, command=None, check=None) -> None:
        """Advance both sides; ``command`` (if any) is re-sent every tick like a controller."""
        for _ in range(round(duration_s / DT_S)):
            self.t_s += DT_S
            if command is not None:
                self.driver.set_wheel_command(command, self.host_t_s, self.mono_s)
            self.board.step(self.t_s)
            self.history.append((self.t_s, self.board.pose))
            self.driver.update(self.host_t_s, self.mono_s)
            if check is not None:
                check(self)

    def run_board_only(self, duration_s: float) -> None:
        """The host is frozen (no update calls): only the board's clock moves."""
        for _ in range(round(duration_s / DT_S)):
            self.t_s += DT_S
            self.board.step(self.t_s)

    def close(self) -> None:
        self.driver.close()
        self.board.close()

    def true_pose_at(self, t_s: float) -> Pose2D:
        """The board's true pose at loop time ``t_s``, linear between the recorded steps."""
        history = self.history
        k = bisect.bisect_left(history, t_s, key=lambda item: item[0])
        if k == 0 or k >= len(history):
            return history[min(k, len(history) - 1)][1] if history else self.board.pose
        (t0, a), (t1, b) = history[k - 1], history[k]
        f = (t_s - t0) / (t1 - t0)
        d_theta = math.remainder(b.theta - a.theta, 2 * math.pi)
        return Pose2D(a.x + f * (b.x - a.x), a.y + f * (b.y - a.y), a.theta + f * d_theta)

    def odometry_error(self) -> tuple[float, float]:
        """Distance and heading between the odometry and where the base was at the instant of
        its newest sample. The host dates a sample by the board clock plus the smallest transport
        delay it saw, which for the firmware includes the report's time on the 115200 Bd line
        (2.4 ms, the board knows it); the emulator's bytes appear in the pty at once."""
        estimate = self.driver.estimate
        latched_s = estimate.t_s - self.host_clock_offset_s - self.board.report_line_time_s
        return pose_error(estimate.pose, self.true_pose_at(latched_s))

    def connect(self) -> None:
        self.run(0.1)
        assert self.backend.state is LinkState.CONNECTED, self.backend.status().message


_OPEN_LOOPS: list[Loop] = []


@pytest.fixture(autouse=True)
def _close_loops():
    """Every loop a test made is closed after it, pass or fail: no leaked ports or ptys."""
    yield
    while _OPEN_LOOPS:
        _OPEN_LOOPS.pop().close()


def make_board(
    tmp_path: Path, board_kind: str, counter_bits: int = 32, initial_count: int = 0
) -> BoardEmulator | SimavrBoard:
    link = str(tmp_path / "board")
    if board_kind == "firmware":
        try:  # the 16-bit build is made on demand (firmware/build/counter16/)
            firmware = locate_firmware(counter_bits=counter_bits)
            board = SimavrBoard(link, GEOMETRY, firmware=firmware)
        except SimavrUnavailableError as exc:
            pytest.skip(f"firmware board unavailable: {exc}")
        if initial_count:
            board.set_encoder_counts((initial_count,) * 3)
        return board
    plant = PlantConfig(
        encoder=EncoderConfig(counter_bits=counter_bits),
        wheel_speed_noise_std=0.0,
        slip_std=0.0,
        initial_encoder_count=initial_count,
    )
    return BoardEmulator(EmulatorConfig(GEOMETRY, plant), link_path=link)


def make_loop(
    tmp_path: Path,
    board_kind: str = "emulator",
    counter_bits: int = 32,
    initial_count: int = 0,
    driver_config: DriverConfig | None = None,
    host_bits: int | None = None,
    velocity_gains: VelocityLoopGains | None = None,
    log=None,
) -> Loop:
    board = make_board(tmp_path, board_kind, counter_bits, initial_count)
    bits = counter_bits if host_bits is None else host_bits
    backend = SerialBackend(
        SerialConfig(port=board.port_path, counter_bits=bits, velocity_gains=velocity_gains),
        log=log,
    )
    driver = BaseDriver(
        backend,
        GEOMETRY,
        EncoderConfig(counter_bits=bits),
        driver_config or DriverConfig(max_wheel_speed_rad_s=20.0),
    )
    lp = Loop(board, backend, driver, kind=board_kind)
    _OPEN_LOOPS.append(lp)
    return lp


@pytest.fixture(params=BOARDS)
def board_kind(request) -> str:
    return request.param


@pytest.fixture
def loop(tmp_path: Path, board_kind: str):
    return make_loop(tmp_path, board_kind)


@pytest.fixture
def emulator_loop(tmp_path: Path):
    """For host checks against a deliberately misbehaving board: only the emulator can be
    told to misbehave that way."""
    return make_loop(tmp_path, "emulator")


def wrapped(count_delta: int) -> int:
    """A 32-bit counter difference as a signed number."""
    return (count_delta + 2**31) % 2**32 - 2**31


def pose_error(a: Pose2D, b: Pose2D) -> tuple[float, float]:
    d_theta = math.remainder(a.theta - b.theta, 2 * math.pi)
    return math.hypot(a.x - b.x, a.y - b.y), abs(d_theta)


def test_commands_produce_the_expected_encoder_counts_and_odometry(loop: Loop) -> None:
    loop.connect()
    start_counts, start_edges = loop.board.encoder_counts, loop.board.model_edges
    command = (4.0, -2.0, 1.0)
    loop.run(1.0, command)
    # Mid-run the odometry's windowed wheel speeds match the command (lag τ = 50 ms has settled).
    speeds = loop.driver.estimate.wheel_speeds_rad_s
    assert speeds == pytest.approx(command, abs=SPEED_TOLERANCE_RAD_S[loop.kind])
    loop.run(0.5, (0.0, 0.0, 0.0))  # stop and let the motors settle
    # The board held each command for exactly 1.0 s. The emulator's motor is a first-order lag
    # of the target, which conserves the area: every wheel turned c·1.0 rad, counts = c·1200/2π
    # ±1 for the floor of the counter edges. The firmware's PI loop drives its motor ahead of
    # that lag, and the motor coasts τ·c after the zero (duty 0 is no drive): about +6 %.
    area_rel = {"emulator": 0.0, "firmware": 0.08}[loop.kind]
    edges = loop.board.model_edges
    for i, (c, before, after) in enumerate(zip(command, start_counts, loop.board.encoder_counts)):
        delta = wrapped(after - before)
        assert delta == wrapped(edges[i] - start_edges[i])  # every edge made was counted
        assert delta == pytest.approx(c * 1.0 * COUNTS_PER_RAD, rel=area_rel, abs=1.0)
    # Odometry from those counts is where the (slip-free) plant really is.
    distance_err, heading_err = loop.odometry_error()
    assert distance_err < 1e-3
    assert heading_err < math.radians(0.2)
    assert loop.driver.estimate.wheel_speeds_rad_s == pytest.approx((0, 0, 0), abs=1e-9)


def test_host_watchdog_zeroes_the_output_and_the_wheels_stop(loop: Loop) -> None:
    loop.connect()
    loop.driver.set_wheel_command((5.0, 5.0, 5.0), loop.t_s)  # once, never refreshed
    loop.run(0.45)
    assert loop.driver.output_wheel_speeds == (5.0, 5.0, 5.0)
    loop.run(0.1)  # past command_timeout_s = 0.5
    assert loop.driver.output_wheel_speeds == (0.0, 0.0, 0.0)
    assert loop.driver.diagnostics(loop.t_s).values["command_timed_out"] == "true"
    loop.run(0.4)
    assert loop.board.targets_rad_s == (0.0, 0.0, 0.0)
    assert max(map(abs, loop.board.wheel_speeds_rad_s)) < 1e-3


@pytest.mark.parametrize("step_s", [10.0, -10.0])
def test_node_clock_steps_neither_stall_the_stamps_nor_disturb_link_or_odometry(
    loop: Loop, step_s: float
) -> None:
    """Intervals run on the monotonic clock; only the published stamps follow the node clock."""
    loop.monotonic = True
    loop.connect()
    command = (4.0, -2.0, 1.0)
    loop.run(0.5, command)
    stale_before = loop.driver.diagnostics(loop.host_t_s, loop.mono_s).values["stale_samples"]
    loop.host_clock_offset_s = step_s  # NTP steps the ROS clock

    def follows_the_node_clock(lp: Loop) -> None:
        # The newest sample is at most a report period plus a tick old, on the new clock at once
        # (without the monotonic mapping: 10 s in the past for hours, or refused as stale).
        assert lp.host_t_s - SAMPLE_AGE_S[lp.kind] < lp.driver.estimate.t_s <= lp.host_t_s
        assert lp.backend.state is LinkState.CONNECTED
        assert lp.board.targets_rad_s == command  # a command re-sent every tick stays fresh

    loop.run(1.0, command, check=follows_the_node_clock)
    diag = loop.driver.diagnostics(loop.host_t_s, loop.mono_s)
    assert diag.values["stale_samples"] == stale_before
    assert diag.values["command_timed_out"] == "false"
    assert float(diag.values["loop_rate_hz"]) == pytest.approx(200.0, rel=0.01)
    assert loop.backend.status().reboots == 0 and loop.backend.status().reconnects == 0
    assert loop.driver.estimate.wheel_speeds_rad_s == pytest.approx(
        command, abs=SPEED_TOLERANCE_RAD_S[loop.kind]
    )
    distance_err, heading_err = loop.odometry_error()
    assert distance_err < 1e-3 and heading_err < math.radians(0.2)


@pytest.mark.parametrize("timeout_s", [0.5, 0.0])
def test_a_backward_clock_step_expires_the_command_instead_of_holding_it(
    tmp_path: Path, board_kind: str, timeout_s: float
) -> None:
    loop = make_loop(tmp_path, board_kind, driver_config=DriverConfig(command_timeout_s=timeout_s))
    loop.connect()
    loop.driver.set_wheel_command((5.0, 5.0, 5.0), loop.host_t_s)  # once, never refreshed
    loop.run(0.1)
    assert loop.board.targets_rad_s == (5.0, 5.0, 5.0)
    loop.host_clock_offset_s = -10.0  # the host clock jumps 10 s back (NTP, RTC fix)
    loop.run(DT_S)
    assert loop.driver.output_wheel_speeds == (0.0, 0.0, 0.0)
    assert "clock stepped back" in loop.driver.last_warning
    loop.run(2.0)  # without the fix: held (and the board watchdog fed) for the next 10 s
    assert loop.board.targets_rad_s == (0.0, 0.0, 0.0)
    assert loop.driver.diagnostics(loop.host_t_s).values["command_timed_out"] == "true"
    loop.run(0.1, (1.0, 1.0, 1.0))  # fresh commands on the new clock drive again
    assert loop.board.targets_rad_s == (1.0, 1.0, 1.0)


def test_zero_command_timeout_disables_the_host_watchdog(tmp_path: Path, board_kind: str) -> None:
    lp = make_loop(tmp_path, board_kind, driver_config=DriverConfig(command_timeout_s=0.0))
    lp.connect()
    lp.driver.set_wheel_command((2.0, 0.0, -2.0), lp.t_s)
    lp.run(2.0)
    assert lp.driver.output_wheel_speeds == (2.0, 0.0, -2.0)
    assert lp.board.targets_rad_s == (2.0, 0.0, -2.0)


def test_board_watchdog_stops_the_wheels_when_the_host_falls_silent(loop: Loop) -> None:
    loop.connect()
    loop.run(0.5, (6.0, -6.0, 3.0))
    assert loop.board.targets_rad_s == (6.0, -6.0, 3.0)
    loop.run_board_only(0.19)  # watchdog 200 ms (asked for in HELLO)
    assert loop.board.targets_rad_s == (6.0, -6.0, 3.0)
    loop.run_board_only(0.02)
    assert loop.board.targets_rad_s == (0.0, 0.0, 0.0)
    assert loop.board.fault_flags & p.Fault.WATCHDOG
    loop.run_board_only(0.5)
    assert max(map(abs, loop.board.wheel_speeds_rad_s)) < 1e-3
    # The host wakes up: it sees the WATCHDOG fault, and its next command clears it.
    loop.run(0.05, (1.0, 1.0, 1.0))
    assert "WATCHDOG" in loop.driver.diagnostics(loop.t_s).values["last_board_fault"]
    assert not loop.board.fault_flags & p.Fault.WATCHDOG
    assert loop.board.targets_rad_s == (1.0, 1.0, 1.0)


def test_unplug_and_replug_recovers_within_1_s_with_zero_output_meanwhile(loop: Loop) -> None:
    loop.connect()
    command = (5.0, -3.0, 2.0)
    loop.run(0.5, command)
    loop.board.vanish()
    unplugged_at = loop.t_s
    pose_at_unplug = loop.driver.estimate.pose

    def zero_meanwhile(lp: Loop) -> None:
        assert lp.backend.state is not LinkState.CONNECTED
        twist = lp.driver.estimate.body_twist
        assert twist == (0.0, 0.0, 0.0)  # motors considered stopped
        assert lp.driver.estimate.pose == pose_at_unplug  # no reports, no motion, no jump
        if lp.t_s - unplugged_at > 0.2 + DT_S:  # the board watchdog has cut the motors
            assert lp.board.targets_rad_s == (0.0, 0.0, 0.0)

    loop.run(0.6, command, check=zero_meanwhile)
    diag = loop.driver.diagnostics(loop.t_s)
    assert diag.level == ERROR and diag.message.startswith("disconnected: cannot open")
    assert diag.values["board_state"] == "unknown"
    assert max(map(abs, loop.board.wheel_speeds_rad_s)) < 0.01  # 8 τ after the cut

    loop.board.come_back()
    replugged_at = loop.t_s
    while loop.backend.state is not LinkState.CONNECTED:
        loop.run(DT_S, command)
        assert loop.t_s - replugged_at < 1.0, loop.backend.status().message
    assert loop.t_s - replugged_at <= 0.5 + 2 * DT_S  # back-off is capped at 0.5 s
    assert loop.backend.status().reconnects == 1
    # The board kept counting while unplugged (it coasted to a stop under its watchdog), so the
    # first report after the handshake brings the pose up to the truth in one step, no jump back.
    loop.run(0.02, command)
    distance_err, heading_err = loop.odometry_error()
    assert distance_err < 2e-3 and heading_err < math.radians(0.3)
    loop.run(0.3, command)
    assert loop.board.targets_rad_s == command  # driving again after the handshake
    distance_err, heading_err = loop.odometry_error()
    assert distance_err < 3e-3 and heading_err < math.radians(0.5)


def test_garbage_crc_errors_and_partial_frames_cause_no_motion_and_no_jump(loop: Loop) -> None:
    loop.connect()
    loop.run(0.2, (0.0, 0.0, 0.0))
    pose0 = loop.driver.estimate.pose
    bad_report = bytearray(p.encode_message(p.EncoderReport(loop.board.boot_id, 0, (9999,) * 3), 1))
    bad_report[10] ^= 0xFF  # CRC no longer matches
    wrong_boot = p.encode_message(p.EncoderReport(1, 0, (5000, 5000, 5000)), 2)
    injections = [
        b"\x00\xff\xa5\x5a\xa5\x13\x37 line noise \xa5",
        bytes(bad_report),
        p.encode_message(p.EncoderReport(loop.board.boot_id, 0, (777,) * 3), 3)[:15],
        b"\xa5\x5a\x01\x40",  # a header promising 64 bytes that never come complete
        wrong_boot[:-1] + bytes([wrong_boot[-1] ^ 1]),
    ]

    def still(lp: Loop) -> None:
        assert lp.board.targets_rad_s == (0.0, 0.0, 0.0)
        assert lp.driver.estimate.pose == pose0

    for junk in injections:
        loop.board.inject(junk)
        loop.run(0.05, (0.0, 0.0, 0.0), check=still)
    status = loop.backend.status()
    assert status.state is LinkState.CONNECTED
    assert status.frame_errors >= 4
    assert status.reboots == 0  # the CRC-failing wrong-boot report never got through
    assert float(loop.driver.diagnostics(loop.t_s).values["frame_error_rate"]) > 0.0


def test_corrupt_input_to_the_board_is_counted_and_it_resyncs_on_the_next_frame(
    loop: Loop,
) -> None:
    """Host → board corruption, written straight into the board's input (a second handle on the
    pty): a garbage run, a header promising 64 bytes, a CRC-failing command, then a good one."""
    loop.connect()
    loop.run(0.1, (1.0, 1.0, 1.0))
    errors_before = loop.board.rx_errors
    good = p.encode_message(p.SetWheelVelocities.from_rad_s((2.0, -2.0, 0.5)), 200)
    bad = bytearray(p.encode_message(p.SetWheelVelocities.from_rad_s((9.0, 9.0, 9.0)), 201))
    bad[8] ^= 0xFF  # the CRC no longer matches: never applied
    fd = os.open(loop.board.pty_path, os.O_WRONLY | os.O_NONBLOCK | os.O_NOCTTY)
    try:
        os.write(fd, b"\x00\xff line noise " + b"\xa5\x5a\x01\x40" + bytes(bad) + good)
    finally:
        os.close(fd)
    applied = []
    # Only the board runs, 50 ms in 1 ms steps: the bytes take 6 ms at 115200 Bd, and the
    # 64-byte header holds what follows until 20 ms without a byte drop it (inter-byte timeout).
    for k in range(1, 51):
        loop.board.step(loop.t_s + 0.001 * k)
        applied.append(loop.board.targets_rad_s)
    loop.t_s += 0.05
    assert (9.0, 9.0, 9.0) not in applied
    assert applied[-1] == (2.0, -2.0, 0.5)
    assert loop.board.rx_errors >= errors_before + 2  # the garbage run and the bad frame at least
    loop.run(0.1, (1.0, 1.0, 1.0))  # the host's own commands go on being applied
    assert loop.board.targets_rad_s == (1.0, 1.0, 1.0)
    assert loop.backend.state is LinkState.CONNECTED


def test_noisy_link_both_ways_leaves_no_unintended_motion(loop: Loop) -> None:
    loop.connect()
    loop.board.faults = ByteFaults(drop_tx=0.003, garble_tx=0.003, drop_rx=0.003, garble_rx=0.003)
    command = (3.0, 3.0, -1.5)
    allowed = {(0.0, 0.0, 0.0), command}

    def only_commanded(lp: Loop) -> None:
        # A garbled command never reaches the motors: the board applies exactly what was sent.
        assert lp.board.targets_rad_s in allowed

    loop.run(2.0, command, check=only_commanded)
    status = loop.backend.status()
    assert status.frame_errors + status.frames_lost > 0
    assert loop.board.rx_errors > 0
    assert loop.backend.state is LinkState.CONNECTED
    distance_err, heading_err = loop.odometry_error()
    assert distance_err < 3e-3 and heading_err < math.radians(0.5)  # lost reports, no jumps


def test_a_board_that_resets_when_its_port_opens_reconnects_through_a_reboot(
    tmp_path: Path,
) -> None:
    """The real firmware on an Arduino Mega, whose USB chip resets the AVR when the host opens
    the port (DTR): the first connection meets a fresh boot, a reconnect is a reboot that the
    host detects, and odometry goes on from where it was without a jump. What the wheels turned
    while unplugged is lost with the board's counters: the reset comes before any report."""
    try:
        board = SimavrBoard(str(tmp_path / "board"), GEOMETRY, reset_on_open=True)
    except SimavrUnavailableError as exc:
        pytest.skip(f"firmware board unavailable: {exc}")
    backend = SerialBackend(SerialConfig(port=board.port_path))
    loop = Loop(board, backend, BaseDriver(backend, GEOMETRY), kind="firmware")
    _OPEN_LOOPS.append(loop)
    command = (3.0, 3.0, 3.0)  # turning on the spot
    loop.connect()
    assert backend.status().reboots == 0  # the reset at the first open is before any handshake
    loop.run(0.5, command)
    heading_at_unplug = loop.driver.estimate.pose.theta
    board.vanish()
    loop.run(0.3, command)  # the board's watchdog stops the wheels
    board.come_back()
    while backend.state is not LinkState.CONNECTED:
        loop.run(DT_S, command)
        assert loop.t_s < 3.0, backend.status().message
    estimate_0, truth_0 = loop.driver.estimate.pose.theta, board.pose.theta
    assert estimate_0 == pytest.approx(heading_at_unplug, abs=math.radians(0.5))  # no jump
    assert truth_0 - estimate_0 > 0.1  # the turn made while unplugged is not counted
    loop.run(0.3, command)
    status = backend.status()
    assert status.reboots == 1 and status.reconnects == 1
    assert board.targets_rad_s == command
    turned = loop.driver.estimate.pose.theta - estimate_0
    assert turned > 0.15
    assert turned == pytest.approx(board.pose.theta - truth_0, abs=math.radians(1.0))


def test_board_reboot_is_detected_and_odometry_continues_without_a_jump(loop: Loop) -> None:
    loop.connect()
    command = (4.0, 4.0, 4.0)  # pure rotation, ≈ 0.87 rad/s
    loop.run(0.6, command)
    counts_before = loop.board.encoder_counts
    loop.board.reboot()
    assert max(counts_before) > 400  # without detection the odometry would jump back by this

    def no_jump(lp: Loop) -> None:
        # At most one report's worth of motion (10 ms) goes unseen across the reboot, plus the
        # real firmware's boot (4.5 ms until its first report: ADC entropy, EEPROM counter).
        d, h = lp.odometry_error()
        assert d < 1e-3 and h < math.radians(REBOOT_HEADING_DEG[lp.kind])

    def unconfigured_board_stays_still(lp: Loop) -> None:
        no_jump(lp)
        if not lp.board.configured:  # commands sent before the host noticed are ignored
            assert lp.board.targets_rad_s == (0.0, 0.0, 0.0)

    loop.run(DT_S, command, check=unconfigured_board_stays_still)
    assert not loop.board.configured
    assert max(loop.board.encoder_counts) < 50  # counting from 0 again (the wheels coast)
    loop.run(0.3, command, check=unconfigured_board_stays_still)
    status = loop.backend.status()
    assert status.reboots == 1
    assert loop.backend.state is LinkState.CONNECTED
    assert loop.board.targets_rad_s == command


def test_a_restarted_board_with_an_unchanged_boot_id_is_detected_as_a_reboot(loop: Loop) -> None:
    """A firmware without an entropy source: every boot sends the same boot id."""
    loop.connect()
    loop.run(0.6, (4.0, 4.0, 4.0))
    old_boot_id, old_counts = loop.board.boot_id, loop.board.encoder_counts
    assert max(old_counts) > 400  # the new board counts from 0 again
    # Power cycle: the port goes away, the board is back with the same boot id.
    loop.board = loop.board.power_cycled()
    loop.run(0.05)  # the host notices the dead port
    assert loop.board.boot_id == old_boot_id
    pose = loop.driver.estimate.pose

    def no_jump(lp: Loop) -> None:
        assert lp.driver.estimate.pose == pose  # the new board stands still

    loop.run(1.0, (0.0, 0.0, 0.0), check=no_jump)
    status = loop.backend.status()
    assert loop.backend.state is LinkState.CONNECTED
    assert status.reboots == 1 and status.reconnects == 1
    assert status.details["boot_id"] == f"0x{old_boot_id:08x}"
    loop.run(0.5, (2.0, 2.0, 2.0))  # odometry goes on from there, rotating in place
    d, h = pose_error(loop.driver.estimate.pose, pose)
    turned = loop.board.pose.theta  # the new base started at the origin
    assert turned > 0.15
    assert d < 1e-3 and h == pytest.approx(turned, abs=0.01)


def test_a_reboot_with_an_unchanged_boot_id_is_caught_by_the_board_clock(loop: Loop) -> None:
    loop.connect()
    command = (4.0, 4.0, 4.0)
    loop.run(0.6, command)
    boot_id = loop.board.boot_id
    loop.board.reboot_keeping_boot_id()

    def no_jump(lp: Loop) -> None:
        d, h = lp.odometry_error()  # as in the test above
        assert d < 1e-3 and h < math.radians(REBOOT_HEADING_DEG[lp.kind])

    loop.run(0.3, command, check=no_jump)
    assert loop.board.boot_id == boot_id
    status = loop.backend.status()
    assert status.reboots == 1 and status.frames_lost == 0  # board seq restarted, not lost
    assert loop.backend.state is LinkState.CONNECTED
    assert loop.board.targets_rad_s == command  # handshaken again


def test_reboot_while_standing_still_keeps_the_pose_exactly(loop: Loop) -> None:
    loop.connect()
    loop.run(0.3, (2.0, -1.0, 0.5))
    loop.run(0.5, (0.0, 0.0, 0.0))
    pose = loop.driver.estimate.pose
    loop.board.reboot()
    loop.run(0.5, (0.0, 0.0, 0.0))
    assert loop.backend.status().reboots == 1
    assert loop.driver.estimate.pose == pose


@pytest.mark.parametrize("bits", [16, 32])
@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_counter_wraparound_is_continuous(
    tmp_path: Path, board_kind: str, bits: int, direction: float
) -> None:
    # Start 500 counts from the wrap point in the direction of travel; 8 rad/s crosses it in ~0.4 s.
    start = 2**bits - 500 if direction > 0 else 500
    lp = make_loop(tmp_path, board_kind, counter_bits=bits, initial_count=start)
    lp.connect()
    command = (8.0 * direction, -4.0 * direction, 4.0 * direction)
    lp.run(1.0, command)
    lp.run(0.3, (0.0, 0.0, 0.0))
    raw = lp.board.encoder_counts[0]
    assert (raw < start) if direction > 0 else (raw > start)  # the counter really wrapped
    # The host's unwrapped angle is the wheel's true one (±2.5 counts: floor and report lag);
    # for the emulator's first-order motor that is the command's area, 8 rad.
    angles = lp.driver.estimate.wheel_angles_rad
    assert angles[0] == pytest.approx(lp.board.wheel_angles_rad[0], abs=2.5 / COUNTS_PER_RAD)
    assert abs(angles[0]) == pytest.approx(
        8.0, rel={"emulator": 0.0, "firmware": 0.08}[lp.kind], abs=2.5 / COUNTS_PER_RAD
    )
    d, h = lp.odometry_error()
    assert d < 1e-3 and h < math.radians(0.2)


def test_speed_limit_keeps_the_direction(loop: Loop) -> None:
    loop.connect()
    loop.run(0.1, (40.0, 20.0, -10.0))
    assert loop.driver.output_wheel_speeds == pytest.approx((20.0, 10.0, -5.0), abs=1e-12)
    assert loop.board.targets_rad_s == (20.0, 10.0, -5.0)
    assert loop.driver.diagnostics(loop.t_s).values["speed_limit_scale"] == "0.500"


def test_estop_latches_zero_until_released(loop: Loop) -> None:
    loop.connect()
    loop.run(0.2, (3.0, 3.0, 3.0))
    loop.driver.set_estop(True)
    loop.run(0.3, (3.0, 3.0, 3.0))  # the controller keeps commanding
    assert loop.driver.output_wheel_speeds == (0.0, 0.0, 0.0)
    assert loop.board.targets_rad_s == (0.0, 0.0, 0.0)
    assert loop.driver.diagnostics(loop.t_s).level == WARN
    loop.driver.set_estop(False)
    loop.run(0.01)  # no fresh command after the release: still zero
    assert loop.driver.output_wheel_speeds == (0.0, 0.0, 0.0)
    loop.run(0.05, (1.0, 2.0, 3.0))
    assert loop.board.targets_rad_s == (1.0, 2.0, 3.0)


def test_bad_commands_are_rejected_with_zero_motion(loop: Loop) -> None:
    loop.connect()
    loop.run(0.1, (2.0, 2.0, 2.0))
    reason = loop.driver.set_wheel_command((1.0, float("nan"), 1.0), loop.t_s)
    assert reason is not None and "finite" in reason
    loop.run(0.05)
    assert loop.board.targets_rad_s == (0.0, 0.0, 0.0)
    reason = loop.driver.set_wheel_command((1.0, 2.0), loop.t_s)
    assert reason is not None and "expected 3" in reason
    assert loop.driver.diagnostics(loop.t_s).values["rejected_commands"] == "2"


def test_set_and_reset_odometry(loop: Loop) -> None:
    loop.connect()
    loop.driver.reset_odometry(Pose2D(1.0, 2.0, 0.5))
    loop.run(0.3, (0.0, 0.0, 0.0))
    assert loop.driver.estimate.pose == pytest.approx((1.0, 2.0, 0.5), abs=1e-12)
    loop.run(0.3, (3.0, 3.0, 3.0))
    loop.driver.reset_odometry()
    loop.run(0.01, (0.0, 0.0, 0.0))
    x, y, _ = loop.driver.estimate.pose
    assert math.hypot(x, y) < 1e-3


def test_diagnostics_report_loop_rate_frame_errors_and_board_faults(loop: Loop) -> None:
    loop.driver.diagnostics(0.0)
    loop.connect()
    loop.run(0.9, (0.0, 0.0, 0.0))
    diag = loop.driver.diagnostics(loop.t_s)
    assert diag.level == OK
    assert float(diag.values["loop_rate_hz"]) == pytest.approx(200.0, rel=0.01)  # 5 ms ticks
    assert diag.values["connection"] == "connected"
    assert diag.values["counter_bits"] == "32"
    loop.board.stall_wheel(1)
    loop.run(0.5, (0.0, 5.0, 0.0))
    diag = loop.driver.diagnostics(loop.t_s)
    assert diag.level == WARN and "STALL" in diag.message
    # The firmware's PI loop also saturates against the stalled wheel: PWM_SATURATED (bit 7).
    assert "STALL" in diag.values["last_board_fault"].split()
    loop.board.stall_wheel(1, False)
    loop.run(0.3, (0.0, 5.0, 0.0))
    diag = loop.driver.diagnostics(loop.t_s)
    assert diag.values["board_faults_now"] == "none"
    kept = set(diag.values["last_board_fault"].split())  # kept for the operator
    saturated = {"PWM_SATURATED"}
    assert kept == {"STALL"} if loop.kind == "emulator" else kept and kept <= {"STALL", *saturated}


def test_counter_width_mismatch_is_refused_with_the_parameter_name(
    tmp_path: Path, board_kind: str
) -> None:
    lp = make_loop(tmp_path, board_kind, counter_bits=16, host_bits=32)
    lp.run(0.2)
    status = lp.backend.status()
    assert status.state is LinkState.DISCONNECTED
    assert "16-bit counters but parameter 'encoder_counter_bits' is 32" in status.message
    assert lp.board.targets_rad_s == (0.0, 0.0, 0.0)


def test_encoder_ppr_and_applied_watchdog_are_checked_at_handshake(emulator_loop: Loop) -> None:
    loop = emulator_loop
    cfg = loop.backend.config
    loop.backend.config = SerialConfig(port=cfg.port, encoder_ppr=500)
    loop.run(0.2)
    status = loop.backend.status()
    assert status.state is LinkState.DISCONNECTED
    assert "300 ppr encoders but parameter 'encoder_ppr' is 500" in status.message
    # A firmware that ignores the watchdog asked for (applies its 200 ms default to a 100 ms ask).
    loop.backend.config = SerialConfig(port=cfg.port, encoder_ppr=300, board_watchdog_s=0.1)
    on_hello = loop.board._on_hello
    loop.board._on_hello = lambda hello, now: on_hello(p.Hello(1, 0, 10), now)
    loop.run(1.0)
    status = loop.backend.status()
    assert status.state is LinkState.DISCONNECTED
    assert "200 ms watchdog but parameter 'serial.board_watchdog_s' asks for 100 ms" in (
        status.message
    )
    assert loop.board.targets_rad_s == (0.0, 0.0, 0.0)


def test_a_board_that_lost_its_configuration_is_greeted_again(emulator_loop: Loop) -> None:
    loop = emulator_loop
    loop.connect()
    loop.run(0.1, (1.0, 1.0, 1.0))
    with loop.board._lock:  # same boot id, same clock, but back to "waiting for HELLO"
        loop.board.configured = False
        loop.board.targets_rad_s = (0.0, 0.0, 0.0)
        loop.board._set_flag(p.Fault.NOT_CONFIGURED, True)
    loop.run(0.3, (1.0, 1.0, 1.0))
    assert loop.board.configured
    assert loop.board.targets_rad_s == (1.0, 1.0, 1.0)
    assert loop.backend.state is LinkState.CONNECTED
    assert loop.backend.status().reboots == 0


def test_close_stops_the_motors_before_releasing_the_port(loop: Loop) -> None:
    loop.connect()
    loop.run(0.2, (3.0, 3.0, 3.0))
    loop.driver.close()  # zero output and STOP, then unsent output is discarded and port closed
    # The kernel hands pty bytes on asynchronously: give the board up to 50 steps of 1 ms of its
    # time (well inside its 0.2 s watchdog, so only the STOP can zero it) and 2 ms of real time.
    for k in range(1, 51):
        loop.board.step(loop.t_s + 0.001 * k)
        if loop.board.targets_rad_s == (0.0, 0.0, 0.0):
            break
        time.sleep(0.002)
    assert loop.board.targets_rad_s == (0.0, 0.0, 0.0)
    assert loop.backend.state is LinkState.DISCONNECTED


def test_missing_port_is_retried_with_back_off(tmp_path: Path) -> None:
    port = str(tmp_path / "nothing-here")
    backend = SerialBackend(SerialConfig(port=port))
    attempts = []
    real_open = backend._open_port

    def counting_open(*args, **kwargs):
        attempts.append(now)
        return real_open(*args, **kwargs)

    backend._open_port = counting_open
    for i in range(300):  # 1.5 s
        now = i * DT_S
        assert backend.poll(now) == []
    assert backend.status().state is LinkState.DISCONNECTED
    assert "parameter 'serial.port'" in backend.status().message
    gaps = [round(b - a, 3) for a, b in itertools.pairwise(attempts)]
    # Doubling from 50 ms, capped at 0.5 s (± one 5 ms poll tick).
    expected = [0.05, 0.1, 0.2, 0.4] + [0.5] * (len(gaps) - 4)
    assert gaps == pytest.approx(expected, abs=DT_S + 1e-9)


@contextlib.contextmanager
def real_time_board(tmp_path: Path, board_kind: str):
    """A board on its own real clock, as a user runs it: the emulator's thread, or the harness
    process in real time (its command-line contract: --link, the pty on stdout, SIGTERM)."""
    link = str(tmp_path / "board")
    if board_kind == "emulator":
        with BoardEmulator(link_path=link) as emulator:
            emulator.start()
            yield link
        return
    try:
        harness, firmware = locate_harness(), locate_firmware()
    except SimavrUnavailableError as exc:
        pytest.skip(f"firmware board unavailable: {exc}")
    proc = subprocess.Popen(
        [str(harness), "--link", link, str(firmware)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == os.readlink(link)
        yield link
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=5) == 0
    assert not os.path.lexists(link)


def test_real_time_board_and_polling_host(tmp_path: Path, board_kind: str) -> None:
    """The way the node runs: board on its own clock, host polled from a timer, real clock."""
    with real_time_board(tmp_path, board_kind) as link:
        backend = SerialBackend(SerialConfig(port=link))
        driver = BaseDriver(backend, GEOMETRY)
        try:
            t0 = time.monotonic()
            worst_update_s = 0.0
            while time.monotonic() - t0 < 0.4:
                now = time.monotonic()
                driver.set_wheel_command((3.0, 3.0, 3.0), now)
                driver.update(now)
                worst_update_s = max(worst_update_s, time.monotonic() - now)
                time.sleep(0.01)
            assert backend.state is LinkState.CONNECTED
            assert driver.estimate.wheel_speeds_rad_s[0] == pytest.approx(3.0, abs=0.5)
            assert worst_update_s < 0.05  # never blocks the timer (bound loose for a busy CI)
        finally:
            driver.close()


class BlockedError(Exception):
    """Not an OSError, so no I/O library swallows it."""


@contextlib.contextmanager
def interrupted_after(seconds: float):
    """Raise BlockedError in the main thread if the block runs longer (a hang fails, not stalls)."""

    def expire(_signum, _frame):
        raise BlockedError(f"blocked for more than {seconds} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def test_a_board_that_stops_reading_never_blocks_the_timer_and_the_link_is_lost(
    loop: Loop,
) -> None:
    loop.connect()
    command = (2.0, 2.0, 2.0)
    loop.run(0.1, command)
    # The firmware stops reading its USB endpoint but keeps reporting; the kernel's queue towards
    # it fills up (here at once, with bytes written through a second handle on the same pty).
    loop.board.stop_reading()
    fd = os.open(loop.board.pty_path, os.O_WRONLY | os.O_NONBLOCK | os.O_NOCTTY)
    try:

        def fill() -> None:
            for chunk in (4096, 256, 16, 1):  # a pty takes small writes after refusing big ones
                with contextlib.suppress(BlockingIOError):
                    while True:
                        os.write(fd, bytes(chunk))

        # The kernel moves queued bytes on to the reader's side asynchronously, so one pass can
        # leave room that opens up a moment later: fill until the queue stays full, as a deaf
        # board's does.
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline:
            fill()
            time.sleep(0.01)
            try:
                os.write(fd, b"\0")
            except BlockingIOError:
                break
        blocked_at = loop.t_s
        lost_at = None
        for _ in range(round(1.0 / DT_S)):
            loop.t_s += DT_S
            loop.board.step(loop.t_s)
            fill()  # the board never drains it
            # The queue is never drained, so a write that waited for room would wait forever:
            # the alarm turns that into a failure. No wall-clock bound (a busy machine may take
            # any time over a call that does not block).
            with interrupted_after(1.0):
                loop.driver.set_wheel_command(command, loop.t_s)
                loop.driver.update(loop.t_s)
                loop.driver.diagnostics(loop.t_s)
            if lost_at is None and loop.backend.state is not LinkState.CONNECTED:
                lost_at = loop.t_s
                message = loop.backend.status().message
    finally:
        os.close(fd)
    assert lost_at is not None
    assert lost_at - blocked_at == pytest.approx(0.5, abs=2 * DT_S)  # serial.link_timeout_s
    assert "has not read its input" in message
    assert loop.backend.state is not LinkState.CONNECTED  # no handshake with a deaf board
    assert loop.driver.diagnostics(loop.t_s).level == ERROR
    assert int(loop.backend.status().details["tx_frames_dropped"]) > 0


# --- handshake: v1.1 first, v1.0 fallback, and what is checked ---------------------------------
def handshake_loop(
    tmp_path: Path, board: EmulatorConfig, **serial: object
) -> tuple[Loop, list[str]]:
    """A loop whose host logs into a list, for the handshake's messages."""
    log: list[str] = []
    emulator = BoardEmulator(board, link_path=str(tmp_path / "board"))
    backend = SerialBackend(SerialConfig(port=str(tmp_path / "board"), **serial), log=log.append)
    driver = BaseDriver(backend, GEOMETRY, board.plant.encoder, DriverConfig())
    lp = Loop(emulator, backend, driver)
    _OPEN_LOOPS.append(lp)
    return lp, log


def test_v1_1_handshake_reports_the_board_and_its_gains(tmp_path: Path) -> None:
    lp, log = handshake_loop(
        tmp_path, EmulatorConfig(), decoding_factor=4, gear_ratio=1.0, max_wheel_speed_rad_s=40.0
    )
    lp.connect()
    details = lp.backend.status().details
    assert details["protocol"] == "1.1" and details["decoding_factor"] == "4"
    assert details["gear_ratio"] == "1.000" and details["board_gains"] == "0.0333 0.0200 0.5000"
    assert any(
        "clamps wheel speeds to 30 rad/s, below parameter 'max_wheel_speed_rad_s'" in m for m in log
    )


def test_a_v1_0_board_is_driven_after_three_unanswered_v1_1_hellos(tmp_path: Path) -> None:
    lp, log = handshake_loop(tmp_path, EmulatorConfig(minor_version=0))
    lp.run(0.8)
    assert lp.backend.state is LinkState.CONNECTED, lp.backend.status().message
    assert lp.backend.status().details["protocol"] == "1.0"
    assert lp.emulator.rx_errors == 3  # the three 6-byte HELLOs it could not read
    assert any("trying v1.0" in m for m in log)
    lp.run(0.1, (1.0, 1.0, 1.0))
    assert lp.emulator.targets_rad_s == (1.0, 1.0, 1.0)


def test_a_v1_0_host_still_drives_a_v1_1_board(tmp_path: Path) -> None:
    lp, _ = handshake_loop(tmp_path, EmulatorConfig(), protocol_minor=0)
    lp.connect()
    assert lp.backend.status().details["protocol"] == "1.0"
    assert lp.emulator.rx_errors == 0 and lp.emulator.minor_in_effect == 0


@pytest.mark.parametrize(
    ("encoder", "serial", "message"),
    [
        (
            EncoderConfig(decoding_factor=2),
            {"decoding_factor": 4},
            "board decodes its encoders ×2 but parameter 'encoder_decoding_factor' is 4",
        ),
        (
            EncoderConfig(gear_ratio=19.2),
            {"gear_ratio": 1.0},
            "board has gear ratio 19.2 but parameter 'encoder_gear_ratio' is 1",
        ),
    ],
)
def test_v1_1_handshake_refuses_a_different_encoder_chain(
    tmp_path: Path, encoder: EncoderConfig, serial: dict, message: str
) -> None:
    board = EmulatorConfig(plant=PlantConfig(encoder=encoder))
    lp, _ = handshake_loop(tmp_path, board, **serial)
    lp.run(0.2)
    status = lp.backend.status()
    assert status.state is LinkState.DISCONNECTED
    assert message in status.message


def test_asking_the_board_default_watchdog_accepts_what_it_applies(tmp_path: Path) -> None:
    lp, _ = handshake_loop(tmp_path, EmulatorConfig(), board_watchdog_s=0.0)
    lp.connect()
    assert lp.backend.status().details["board_watchdog_ms"] == "200"
    assert lp.emulator.watchdog_s == 0.2


def test_a_clamped_report_period_is_logged_and_used(tmp_path: Path) -> None:
    lp, log = handshake_loop(tmp_path, EmulatorConfig(baudrate=115200), report_period_s=0.002)
    lp.connect()
    assert lp.backend.status().details["report_period_ms"] == "3"
    assert any("reports every 3 ms, not the 2 ms" in m for m in log)


def test_a_final_truncated_frame_is_dropped_after_the_inter_byte_timeout(loop: Loop) -> None:
    loop.connect()
    for _ in range(20):  # the firmware may be in the middle of a frame when a step ends
        if not loop.backend._parser.holding:
            break
        loop.run(DT_S)
    report = p.encode_message(p.EncoderReport(loop.emulator.boot_id, 0, (1, 2, 3)), 9)
    errors = loop.backend.status().frame_errors
    loop.emulator.inject(report[:10])
    for _ in range(3):  # only the host runs: 15 ms of silence, still held
        loop.t_s += DT_S
        loop.driver.update(loop.t_s)
    assert loop.backend._parser.holding == 10
    for _ in range(2):  # 25 ms: dropped, one error
        loop.t_s += DT_S
        loop.driver.update(loop.t_s)
    assert loop.backend._parser.holding == 0
    assert loop.backend.status().frame_errors == errors + 1


TUNED = VelocityLoopGains(kff=0.0318, kp=0.2575, ki=2.4871)  # not the board's compiled-in gains


def run_until(lp: Loop, condition, within_s: float, command=None) -> None:
    start = lp.t_s
    while not condition():
        lp.run(DT_S, command)
        assert lp.t_s - start < within_s, lp.backend.status().details


def test_gains_are_sent_after_every_handshake_read_back_and_shown(
    tmp_path: Path, board_kind: str
) -> None:
    """SET_GAINS after the first handshake, a reboot and a reconnect; each
    time the board's GAINS reply is checked, and /diagnostics shows the state."""
    logs: list[str] = []
    lp = make_loop(tmp_path, board_kind, velocity_gains=TUNED, log=logs.append)
    _OPEN_LOOPS.append(lp)
    lp.connect()
    run_until(lp, lambda: lp.backend.gains_confirmed, 0.5)
    values = lp.driver.diagnostics(lp.t_s).values
    assert values["gains"] == "confirmed"
    assert values["board_gains"] == values["requested_gains"] == "0.0318 0.2575 2.4871"

    lp.board.reboot()  # the board restarts with its compiled-in gains
    seen_defaults = []

    def note(lp: Loop) -> None:
        if lp.backend.board_gains is not None:
            seen_defaults.append(lp.backend.board_gains.gains == (0.0333, 0.02, 0.5))

    lp.run(0.05, check=note)
    run_until(lp, lambda: lp.backend.gains_confirmed and lp.backend.status().reboots == 1, 1.0)
    assert any(seen_defaults)  # the rebooted board's own GAINS came first, then our reply
    assert lp.driver.diagnostics(lp.t_s).values["gains"] == "confirmed"

    lp.board.vanish()
    lp.run(0.6)
    assert not lp.backend.gains_confirmed or lp.backend.state is not LinkState.CONNECTED
    lp.board.come_back()
    run_until(lp, lambda: lp.backend.state is LinkState.CONNECTED, 1.5)
    run_until(lp, lambda: lp.backend.gains_confirmed, 0.5)
    assert lp.backend.status().reconnects == 1
    assert sum("velocity-loop gains set" in line for line in logs) >= 1
    assert not any("mismatch" in line for line in logs)


def test_a_v1_0_board_gets_one_clear_warning_about_the_gains(tmp_path: Path) -> None:
    board = BoardEmulator(
        EmulatorConfig(GEOMETRY, PlantConfig(wheel_speed_noise_std=0.0), minor_version=0),
        link_path=str(tmp_path / "board"),
    )
    logs: list[str] = []
    backend = SerialBackend(
        SerialConfig(port=board.port_path, velocity_gains=TUNED), log=logs.append
    )
    lp = Loop(board, backend, BaseDriver(backend, GEOMETRY))
    _OPEN_LOOPS.append(lp)
    run_until(lp, lambda: backend.state is LinkState.CONNECTED, 2.0)
    board.reboot()
    lp.run(0.5)
    board.vanish()
    lp.run(0.6)
    board.come_back()
    run_until(lp, lambda: backend.state is LinkState.CONNECTED, 3.0)
    warnings = [line for line in logs if "cannot take the velocity-loop gains" in line]
    assert len(warnings) == 1 and "v1.0" in warnings[0]
    assert not backend.gains_confirmed
    assert lp.driver.diagnostics(lp.t_s).values["gains"].startswith("not settable")
