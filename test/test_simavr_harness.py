"""The simavr harness (firmware/sim/omni_base_sim) on its own AVR test program.

firmware/sim/test_board.c decodes the encoders on the firmware's pins and sets PWM/DIR/EN from
4-byte commands on USART0, so the harness's model and wiring are checked without the firmware:
counts equal the model's edges, the motor is the reference first-order one, the wiring faults
turn or count the way they should, and the real-time mode links its pty and stops on SIGTERM.
Each test skips (with the reason) where simavr or avr-gcc is missing.
"""

from __future__ import annotations

import contextlib
import math
import os
import signal
import struct
import subprocess
import time
import tty
from pathlib import Path

import pytest

from omni_base.drivers.firmware_files import (
    REPO_ROOT,
    SimavrUnavailableError,
    locate_harness,
    profile_by_function,
    read_data_symbols,
)
from omni_base.drivers.simavr_harness import ModelState, SimavrBoard

TEST_PROGRAM = REPO_ROOT / "firmware" / "sim" / "build" / "test_board.elf"
EDGES_PER_RAD = 1200 / (2 * math.pi)
# USART0 as the firmware sets it: UBRR0 = 16 with U2X0 is 16 MHz / (8 * 17) = 117 647 Bd, and an
# 8N1 byte is 10 bit periods on the wire.
LINK_BAUD = 16e6 / (8 * (16 + 1))
LINK_BYTES_PER_S = LINK_BAUD / 10


def harness_or_skip() -> Path:
    try:
        harness = locate_harness()
    except SimavrUnavailableError as exc:
        pytest.skip(str(exc))
    if not TEST_PROGRAM.is_file():
        pytest.skip(f"no {TEST_PROGRAM} (make -C firmware/sim needs avr-gcc)")
    return harness


class LockStep:
    """The harness in --lockstep on the test program, with the host end of its pty."""

    def __init__(self, tmp_path: Path, *options: str) -> None:
        harness = harness_or_skip()
        self.link = tmp_path / "board"
        self.proc = subprocess.Popen(
            [str(harness), "--lockstep", "--link", str(self.link), *options, str(TEST_PROGRAM)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            bufsize=1,
        )
        self.pty = self.proc.stdout.readline().strip()
        self.fd = os.open(self.link, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        tty.setraw(self.fd)
        self.t_us = 0.0

    def command(self, line: str) -> str:
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()
        answer = self.proc.stdout.readline().strip()
        assert not answer.startswith("error"), answer
        return answer

    def run(self, seconds: float) -> None:
        self.t_us += seconds * 1e6
        self.command(f"run {self.t_us:.3f}")

    def state(self) -> ModelState:
        return ModelState.parse(self.command("state"))

    def send(self, data: bytes) -> None:
        os.write(self.fd, data)
        time.sleep(0.005)  # the kernel hands pty bytes on asynchronously

    def set_duty_percent(self, *duties: int) -> None:
        self.send(b"P" + struct.pack("3b", *duties))
        self.run(0.001)  # 4 bytes at 115200 Bd

    def counts(self) -> tuple[tuple[int, int, int], int]:
        self.send(b"Cxxx")
        reply = b""
        for _ in range(100):
            self.run(0.001)
            time.sleep(0.001)
            with contextlib.suppress(BlockingIOError):
                reply += os.read(self.fd, 64)
            if len(reply) >= 15:
                break
        assert reply[:1] == b"c", reply
        *counts, errors = struct.unpack("<3iH", reply[1:15])
        return tuple(counts), errors

    def close(self) -> None:
        os.close(self.fd)
        self.command("quit")
        self.proc.wait(timeout=5)


@pytest.fixture
def sim(tmp_path: Path):
    board = LockStep(tmp_path)
    yield board
    board.close()


def test_the_pty_is_linked_and_the_idle_chip_sleeps(sim: LockStep) -> None:
    assert os.readlink(sim.link) == sim.pty
    sim.run(0.1)
    state = sim.state()
    assert state.t_us == pytest.approx(100_000, abs=1)
    assert state.cycles == pytest.approx(1_600_000, abs=20)  # 16 MHz
    assert state.slept_cycles > 0.95 * state.cycles  # idle, in SLEEP
    assert state.enabled == (1, 1, 1) and state.duty == (0.0, 0.0, 0.0)


def test_the_motor_is_first_order_and_every_edge_is_counted(sim: LockStep) -> None:
    sim.set_duty_percent(50, 100, -30)
    start = sim.state()
    assert start.duty == (0.5, 1.0, 0.3) and start.direction == (1, 1, -1)
    sim.run(0.05)  # one time constant
    # The duties took effect within the last millisecond: each wheel is on the first-order step
    # response, 1 - exp(-t/τ) with t = 50 … 51 ms, τ = 50 ms.
    for w, w_ss in zip(sim.state().speeds_rad_s, (15.0, 30.0, -9.0)):
        assert 1 - math.exp(-1.0) <= w / w_ss <= 1 - math.exp(-51 / 50)
    sim.run(0.95)
    assert sim.state().speeds_rad_s == pytest.approx((15.0, 30.0, -9.0), abs=1e-6)
    sim.set_duty_percent(0, 0, 0)
    sim.run(1.0)  # 20 time constants: standing still
    state = sim.state()
    assert max(map(abs, state.speeds_rad_s)) < 1e-6
    counts, errors = sim.counts()
    assert errors == 0
    assert counts == state.edges  # no edge lost, none invented
    for angle, edges in zip(state.angles_rad, state.edges):
        assert edges == math.floor(angle * EDGES_PER_RAD + 0.5)  # cells start mid-edge
    # The area under a first-order response: w_ss · (t_on) after it settles and coasts out.
    assert state.angles_rad[1] == pytest.approx(30.0 * 1.001, abs=0.01)


def test_the_link_carries_the_configured_baud_rate_both_ways(sim: LockStep) -> None:
    """Bytes per second of simulated time on USART0, in lock-step, against the rate the UART's
    registers configure (within 2 %): simavr alone counts 11 bit periods per 8N1 byte and reads
    U2X0 only when UBRR0 is written; the harness gives the byte the silicon's 10."""
    # Board -> host: the program sends 3000 bytes back to back (255 ms of line).
    sim.send(b"S" + struct.pack("<H", 3000) + b"x")
    sim.run(0.01)
    first = sim.state()
    sim.run(0.1)
    second = sim.state()
    sent = second.tx_bytes - first.tx_bytes
    assert sent / 0.1 == pytest.approx(LINK_BYTES_PER_S, rel=0.02), sent
    sim.run(0.2)  # the stream ends
    # Host -> board: 3000 bytes queued at once reach the UART at the line's rate, whatever the
    # program does with them.
    sim.command("feed " + ("78" * 3000))
    sim.run(0.01)
    first = sim.state()
    sim.run(0.1)
    second = sim.state()
    received = second.rx_bytes - first.rx_bytes
    assert received / 0.1 == pytest.approx(LINK_BYTES_PER_S, rel=0.02), received


@pytest.mark.parametrize(
    "options",
    [
        ("--reverse-motor", "1", "--swap-encoder", "2"),  # wheel numbers, as documented
        ("--reversed-motor", "0", "--swapped-encoder", "1"),  # indices, the emulator's spelling
    ],
)
def test_wiring_faults_reverse_the_motor_or_the_count(tmp_path: Path, options) -> None:
    sim = LockStep(tmp_path, *options)
    try:
        sim.set_duty_percent(50, 50, 50)
        sim.run(0.5)
        sim.set_duty_percent(0, 0, 0)
        sim.run(1.0)
        state = sim.state()
        counts, errors = sim.counts()
        assert errors == 0
        assert state.speeds_rad_s[0] == pytest.approx(0.0, abs=1e-6)
        assert state.edges[0] < -1000 and counts[0] == state.edges[0]  # turns backwards
        assert state.edges[1] > 1000 and counts[1] == -state.edges[1]  # counts backwards
        assert state.edges[2] > 1000 and counts[2] == state.edges[2]
    finally:
        sim.close()


def test_a_stalled_wheel_stands_still_and_unplug_closes_the_link(sim: LockStep) -> None:
    sim.command("stall 3 1")
    sim.set_duty_percent(50, 50, 50)
    sim.run(0.2)
    state = sim.state()
    assert state.edges[2] == 0 and state.edges[0] > 100
    sim.command("unplug")
    assert not sim.link.exists()
    pty = sim.command("replug").split()[1]
    assert os.readlink(sim.link) == pty


def test_real_time_mode_links_the_pty_and_stops_on_sigterm(tmp_path: Path) -> None:
    """Also: never ahead of the wall clock. Wheel 1 at full duty for a wall-clock interval
    cannot have turned more than 30 rad/s times it (it even starts from rest); a harness running
    faster than real time would count more. (Lagging on a busy machine only counts less.)"""
    harness = harness_or_skip()
    link = tmp_path / "board"
    proc = subprocess.Popen(
        [str(harness), "--link", str(link), str(TEST_PROGRAM)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        pty = proc.stdout.readline().strip()
        assert os.readlink(link) == pty
        fd = os.open(link, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        tty.setraw(fd)
        try:
            os.write(fd, b"P" + struct.pack("3b", 100, 0, 0))
            started = time.monotonic()
            time.sleep(0.5)
            os.write(fd, b"Cxxx")
            reply = b""
            deadline = time.monotonic() + 5.0
            while len(reply) < 15 and time.monotonic() < deadline:
                time.sleep(0.01)
                with contextlib.suppress(BlockingIOError):
                    reply += os.read(fd, 64)
            elapsed_s = time.monotonic() - started
            assert reply[:1] == b"c" and len(reply) == 15
            count = struct.unpack("<i", reply[1:5])[0]
            assert 0 < count <= 30.0 * elapsed_s * EDGES_PER_RAD, (count, elapsed_s)
        finally:
            os.close(fd)
    finally:
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=5)
    assert proc.returncode == 0, err
    assert not link.exists()


def test_the_profile_attributes_awake_cycles_to_functions(tmp_path: Path) -> None:
    profile = tmp_path / "profile.txt"
    sim = LockStep(tmp_path, "--profile", str(profile))
    try:
        sim.set_duty_percent(100, 100, 100)
        sim.run(0.2)
        state = sim.state()
        sim.command(f"profile {profile}")
    finally:
        sim.close()
    by_function = dict(profile_by_function(profile, TEST_PROGRAM))
    awake = state.cycles - state.slept_cycles
    # Every awake cycle is attributed (the last instruction's can fall after the snapshot).
    assert sum(by_function.values()) == pytest.approx(awake, rel=1e-3)
    # The encoder ISRs (INT4 = __vector_5, INT0 = __vector_1, INT2 = __vector_3) did the work.
    for isr in ("__vector_5", "__vector_1", "__vector_3"):
        (cycles,) = [c for name, c in by_function.items() if isr in name.split(" / ")]
        assert cycles > 0.05 * awake


def test_a_watchdog_reset_keeps_the_motors_and_encoders_modelled(sim: LockStep) -> None:
    sim.set_duty_percent(50, 50, 50)
    sim.run(0.2)
    sim.send(b"Wxxx")  # the program hangs; its watchdog resets the chip 15 ms later
    sim.run(0.05)
    coasting = sim.state()
    assert coasting.duty == (0.0, 0.0, 0.0)  # the restarted program set no duty yet
    assert 0 < coasting.speeds_rad_s[0] < 15.0 * math.exp(-0.02 / 0.05)  # coasting down
    sim.set_duty_percent(100, 100, 100)  # the restarted program drives again
    sim.run(0.5)
    state = sim.state()
    assert state.speeds_rad_s == pytest.approx((30.0, 30.0, 30.0), rel=1e-3)
    counts, errors = sim.counts()
    assert errors == 0
    # The restarted program counts from 0: exactly the edges made since it started.
    assert counts[0] > 0.45 * 30.0 * EDGES_PER_RAD


def test_a_board_refuses_an_elf_without_the_firmware_s_diagnostics(tmp_path: Path) -> None:
    harness = harness_or_skip()
    with pytest.raises(SimavrUnavailableError, match="symbol 'omni_diag' is missing"):
        SimavrBoard(str(tmp_path / "board"), harness=harness, firmware=TEST_PROGRAM)
    symbols = read_data_symbols(TEST_PROGRAM)  # the test program's own variables, by name
    assert symbols["counts"].size == 12 and symbols["errors"].size == 2


def test_reset_on_open_resets_the_chip_whenever_a_host_opens_the_port(tmp_path: Path) -> None:
    """An Arduino Mega resets when the host opens its port (DTR): --reset-on-open plays that."""
    sim = LockStep(tmp_path, "--reset-on-open")  # opens the port: a reset at the next run
    try:
        sim.run(0.01)
        sim.set_duty_percent(100, 0, 0)
        sim.run(0.2)
        assert sim.state().duty[0] == 1.0  # the program runs and drives
        os.close(sim.fd)  # the host closes the port: nothing happens ...
        sim.run(0.05)
        assert sim.state().duty[0] == 1.0
        sim.fd = os.open(sim.link, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)  # ... it reopens:
        tty.setraw(sim.fd)
        sim.run(0.01)
        state = sim.state()
        assert state.duty[0] == 0.0  # the restarted program drives nothing yet
        assert 0.0 < state.speeds_rad_s[0] < 30.0  # the wheel coasts
        counts, _ = sim.counts()
        assert 0 <= counts[0] < state.edges[0] / 10  # counting from 0 again
    finally:
        sim.close()
