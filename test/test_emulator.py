"""The board emulator against the spec (docs/serial-protocol.md §5), driven by raw pyserial."""

from __future__ import annotations

import itertools
import math
import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import serial

from omni_base.drivers import protocol as p
from omni_base.drivers import protocol_link as link
from omni_base.drivers.emulator_board import BoardEmulator
from omni_base.drivers.emulator_config import EmulatorConfig
from omni_base.odometry import EncoderConfig
from omni_base.sim.simulation import PlantConfig

DT_S = 0.005


class Host:
    """A minimal raw host: pyserial on the pty, a parser, a fake clock shared with the board."""

    def __init__(self, emulator: BoardEmulator) -> None:
        self.emulator = emulator
        self.port = serial.Serial(port=emulator.port_path, timeout=0, write_timeout=0)
        self.parser = p.FrameParser()
        self.seq = 0
        self.t_s = 0.0
        self.received: list[p.Message] = []
        self.rx_bytes = 0

    def read_all(self) -> bytes:
        """Every byte the board has written so far (waits, bounded, for the kernel to move them:
        a single read right after a step can come up short on a busy machine)."""
        chunks = []
        deadline = time.monotonic() + 10.0
        while self.rx_bytes < self.emulator.tx_bytes:
            assert time.monotonic() < deadline, "the board's bytes never arrived"
            select.select([self.port.fileno()], [], [], 0.1)
            chunk = self.port.read(4096)
            self.rx_bytes += len(chunk)
            chunks.append(chunk)
        return b"".join(chunks)

    def send(self, message: p.Message) -> None:
        self.port.write(p.encode_message(message, self.seq))
        self.seq = (self.seq + 1) & 0xFF

    def run(self, duration_s: float, every_tick: p.Message | None = None) -> list[p.Message]:
        got = []
        for _ in range(round(duration_s / DT_S)):
            self.t_s += DT_S
            if every_tick is not None:
                self.send(every_tick)
            self.emulator.step(self.t_s)
            for frame in self.parser.feed(self.read_all()):
                got.append(p.decode_message(frame))
        self.received.extend(got)
        return got

    def of(self, kind: type, messages: list[p.Message]) -> list:
        return [m for m in messages if isinstance(m, kind)]


@pytest.fixture
def board(tmp_path: Path):
    plant = PlantConfig(wheel_speed_noise_std=0.0, slip_std=0.0)
    emulator = BoardEmulator(EmulatorConfig(plant=plant), link_path=str(tmp_path / "board"))
    host = Host(emulator)
    yield host
    host.port.close()
    emulator.close()


def test_reports_start_at_power_up_and_motion_needs_a_handshake(board: Host) -> None:
    got = board.run(0.3, p.SetWheelVelocities((3000, 3000, 3000)))
    reports = board.of(p.EncoderReport, got)
    assert len(reports) == pytest.approx(30, abs=1)  # default 10 ms
    statuses = board.of(p.Status, got)
    assert statuses and all(s.state == p.BoardState.BOOTED for s in statuses)
    assert all(s.faults & p.Fault.NOT_CONFIGURED for s in statuses)
    assert board.emulator.targets_rad_s == (0.0, 0.0, 0.0)
    assert all(r.counts == (0, 0, 0) for r in reports)


def test_hello_applies_and_clamps_the_settings(board: Host) -> None:
    board.send(p.Hello(1, 5, 500))  # 5 ms watchdog → 20 ms; 500 ms reports → 100 ms
    acks = board.of(p.HelloAck, board.run(0.01))
    assert len(acks) == 1
    ack = acks[0]
    assert (ack.accepted, ack.watchdog_ms, ack.report_period_ms) == (1, 20, 100)
    assert (ack.n_wheels, ack.counter_bits, ack.encoder_ppr) == (3, 32, 300)
    assert ack.boot_id == board.emulator.boot_id != 0
    board.send(p.Hello(2, 0, 0))
    refused = board.of(p.HelloAck, board.run(0.01))[0]
    assert (refused.accepted, refused.protocol_version) == (0, 1)


def test_velocity_watchdog_stop_and_heartbeat(board: Host) -> None:
    board.send(p.Hello(1, 100, 10))
    board.run(0.01)
    board.run(0.2, p.SetWheelVelocities((2000, -1000, 500)))
    assert board.emulator.targets_rad_s == (2.0, -1.0, 0.5)
    # Heartbeats alone do not keep the motors running: the watchdog trips after 100 ms.
    got = board.run(0.095, p.Heartbeat(0))
    assert board.emulator.targets_rad_s == (2.0, -1.0, 0.5)
    assert len(board.of(p.Status, got)) >= 19  # every heartbeat is answered
    got = board.run(0.01, p.Heartbeat(0))
    assert board.emulator.targets_rad_s == (0.0, 0.0, 0.0)
    last = board.of(p.Status, got)[-1]
    assert last.faults & p.Fault.WATCHDOG and last.state == p.BoardState.IDLE
    board.run(0.05, p.SetWheelVelocities((1000, 1000, 1000)))
    board.send(p.Stop())
    got = board.run(0.005)
    assert board.emulator.targets_rad_s == (0.0, 0.0, 0.0)
    status = board.of(p.Status, got)[-1]
    assert status.last_command_seq == (board.seq - 1) & 0xFF
    assert status.applied_speeds_mrad_s == (0, 0, 0)


def test_encoder_counts_follow_the_motors_at_300_ppr(board: Host) -> None:
    board.send(p.Hello(1, 200, 10))
    board.run(0.01)
    board.run(1.0, p.SetWheelVelocities((2 * 3142, 0, -3142)))  # ≈ 2π, 0, −π rad/s for 1 s
    board.run(0.5, p.SetWheelVelocities((0, 0, 0)))
    report = board.of(p.EncoderReport, board.received)[-1]
    # 1200 counts per turn (300 ppr × 4): 6.284 rad → 1200.2 counts, −3.142 rad → −600.1.
    assert report.counts[0] == pytest.approx(6.284 / (2 * math.pi) * 1200, abs=1)
    assert report.counts[1] == 0
    assert report.counts[2] == pytest.approx(2**32 - 3.142 / (2 * math.pi) * 1200, abs=1)


def test_speed_clamp_and_stall_faults(board: Host) -> None:
    board.send(p.Hello(1, 200, 10))
    board.run(0.01)
    board.emulator.stall_wheel(2)
    got = board.run(0.4, p.SetWheelVelocities((50_000, 1000, 2000)))
    assert board.emulator.targets_rad_s == (30.0, 1.0, 2.0)  # the board's own 30 rad/s limit
    flags = board.of(p.Status, got)[-1].faults
    assert flags & p.Fault.SPEED_CLAMPED and flags & p.Fault.STALL
    assert board.emulator.plant.wheel_speeds_rad_s[2] == 0.0


def test_reboot_resets_counters_boot_id_and_configuration(board: Host) -> None:
    board.send(p.Hello(1, 200, 10))
    board.run(0.01)
    board.run(0.3, p.SetWheelVelocities((5000, 5000, 5000)))
    old_boot = board.emulator.boot_id
    board.emulator.reboot()
    got = board.run(0.05, p.SetWheelVelocities((5000, 5000, 5000)))
    reports = board.of(p.EncoderReport, got)
    assert reports[0].boot_id != old_boot and reports[0].board_time_us < 10_000
    assert reports[0].counts == (0, 0, 0)  # counters restarted; the wheels coast on
    assert board.emulator.targets_rad_s == (0.0, 0.0, 0.0)
    assert not board.emulator.configured


def test_boot_ids_do_not_come_from_the_seed(tmp_path: Path) -> None:
    config = EmulatorConfig(seed=0)
    ids = set()
    for i in range(3):
        with BoardEmulator(config, link_path=str(tmp_path / f"b{i}")) as emulator:
            ids.add(emulator.boot_id)
            for _ in range(3):
                before = emulator.boot_id
                emulator.reboot()
                assert emulator.boot_id not in (0, before)
                ids.add(emulator.boot_id)
    assert len(ids) == 12  # same seed, twelve boots, twelve ids (2**-32 odds of a clash)


def test_rx_corruption_is_counted_and_never_applied(board: Host) -> None:
    board.send(p.Hello(1, 200, 10))
    board.run(0.01)
    frame = bytearray(p.encode_message(p.SetWheelVelocities((9000, 9000, 9000)), 0))
    frame[7] ^= 0x01
    board.port.write(bytes(frame) + b"\xa5\x5a\x07junk")
    got = board.run(0.2)
    assert board.emulator.targets_rad_s == (0.0, 0.0, 0.0)
    assert board.emulator.rx_errors == 2
    assert any(s.faults & p.Fault.RX_ERRORS for s in board.of(p.Status, got))


def test_vanish_closes_the_port_and_come_back_relinks(board: Host) -> None:
    link = board.emulator.port_path
    board.emulator.vanish()
    assert not os.path.lexists(link)
    with pytest.raises(serial.SerialException):
        board.port.read(1)
    board.emulator.come_back()
    assert os.readlink(link) == board.emulator.pty_path
    board.port.close()
    board.port = serial.Serial(port=link, timeout=0)
    assert board.of(p.EncoderReport, board.run(0.05))  # the board talks on the new pty


def test_counter_bits_16_wrap_in_the_reports(tmp_path: Path) -> None:
    plant = PlantConfig(
        encoder=EncoderConfig(counter_bits=16),
        wheel_speed_noise_std=0.0,
        slip_std=0.0,
        initial_encoder_count=65_500,
    )
    with BoardEmulator(EmulatorConfig(plant=plant), link_path=str(tmp_path / "b")) as emulator:
        host = Host(emulator)
        try:
            host.send(p.Hello(1, 200, 10))
            host.run(0.01)
            host.run(0.5, p.SetWheelVelocities((3000, 0, 0)))
            counts = [r.counts[0] for r in host.of(p.EncoderReport, host.received)]
            assert max(counts) <= 0xFFFF and counts[0] == 65_500
            assert counts[-1] < 1000  # wrapped through 65535 → 0
        finally:
            host.port.close()


def _readline(stream, timeout_s: float) -> str:
    """One line from a child's pipe, or AssertionError after ``timeout_s`` (never a hang)."""
    ready, _, _ = select.select([stream], [], [], timeout_s)
    assert ready, f"no output within {timeout_s} s"
    return stream.readline()


def _signals_at_default(*signums: signal.Signals):
    """A preexec_fn giving the child the default disposition of the signals a test sends: a
    suite started as a background job (SIGINT ignored, inherited) must test what a terminal
    would do, not what the job's parent happened to set."""

    def reset() -> None:
        for signum in signums:
            signal.signal(signum, signal.SIG_DFL)

    return reset


def start_emulator_command(link: Path, *args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "omni_base.drivers.emulator", "--link", str(link), *args],
        stdout=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        text=True,
        cwd=Path(__file__).resolve().parents[1],
        preexec_fn=_signals_at_default(signal.SIGINT, signal.SIGTERM),
    )


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_command_line_prints_the_pty_and_stops_on_a_signal(tmp_path: Path, signum) -> None:
    link = tmp_path / "board"
    proc = start_emulator_command(link, "--counter-bits", "16")
    port = None
    try:
        pty_path = _readline(proc.stdout, 10.0).strip()
        assert pty_path.startswith("/dev/pts/")
        assert os.readlink(link) == pty_path
        port = serial.Serial(port=str(link), timeout=0.05)
        port.write(p.encode_message(p.Hello(), 0))
        parser = p.FrameParser()
        deadline = time.monotonic() + 5.0
        ack = None
        while ack is None and time.monotonic() < deadline:
            for frame in parser.feed(port.read(256)):
                if frame.msg_type == p.MessageType.HELLO_ACK:
                    ack = p.decode_message(frame)
        assert ack is not None and ack.counter_bits == 16
        port.close()
        proc.send_signal(signum)
        assert proc.wait(timeout=10) == 0
        assert not os.path.lexists(link)  # the link goes with the board
    finally:
        if port is not None:
            port.close()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()


def test_a_supervisor_stops_an_emulator_started_with_sigint_ignored(tmp_path: Path) -> None:
    """A background job inherits SIGINT ignored and keeps it so (as POSIX programs do); SIGTERM,
    what a supervisor sends, still stops it cleanly."""
    link = tmp_path / "board"
    proc = subprocess.Popen(
        [sys.executable, "-m", "omni_base.drivers.emulator", "--link", str(link)],
        stdout=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        text=True,
        cwd=Path(__file__).resolve().parents[1],
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),
    )
    try:
        assert _readline(proc.stdout, 10.0).startswith("/dev/pts/")
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0
        assert not os.path.lexists(link)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()


# --- the answers of docs/serial-protocol.md §5, one by one -------------------------------------
def _configure(board: Host, hello: p.Hello | None = None) -> list[p.Message]:
    board.send(hello or p.Hello(1, 200, 10))
    return board.run(0.01)


def test_rx_errors_flag_is_in_the_reply_status_of_the_same_chunk(board: Host) -> None:
    """The issue-8 bug: garbage and a HEARTBEAT in one read; the reply must carry the flag."""
    _configure(board)
    board.run(0.2)  # a periodic STATUS has gone out: nothing pending
    board.port.write(b"\x00\x11\x22" + p.encode_message(p.Heartbeat(1), 50))
    reply = board.of(p.Status, board.run(DT_S))[0]
    assert reply.rx_error_count == 1  # one skipped run, not three bytes
    assert reply.faults & p.Fault.RX_ERRORS
    # Carried by one STATUS, then clear until the count rises again.
    later = board.of(p.Status, board.run(0.25))
    assert later and all(not s.faults & p.Fault.RX_ERRORS for s in later)
    assert all(s.rx_error_count == 1 for s in later)


def test_rx_errors_do_not_force_a_status_and_ride_on_the_next_periodic_one(board: Host) -> None:
    _configure(board)
    board.run(0.2)
    board.port.write(b"\x99\x98")
    got = board.run(DT_S)
    assert not board.of(p.Status, got)  # the flag alone sends nothing at once
    assert board.emulator.fault_flags & p.Fault.RX_ERRORS
    statuses = board.of(p.Status, board.run(0.1))
    assert statuses[0].faults & p.Fault.RX_ERRORS and statuses[0].rx_error_count == 1


def test_what_counts_as_an_rx_error(board: Host) -> None:
    _configure(board)
    before = board.emulator.rx_errors
    board.port.write(
        b"line noise"  # one skipped run
        + p.encode_frame(0x7F, 1, b"")  # unknown type
        + p.encode_frame(p.MessageType.SET_WHEEL_VELOCITIES, 2, bytes(11))  # wrong length
        + p.encode_message(p.Status(1, 0, 0, 0, 0, 0, (0, 0, 0)), 3)  # board → host type
    )
    board.run(DT_S)
    assert board.emulator.rx_errors - before == 4
    assert board.emulator.targets_rad_s == (0.0, 0.0, 0.0)


def test_set_gains_before_a_v1_1_handshake_is_ignored_and_counted(board: Host) -> None:
    board.send(p.SetGains(1, 2, 3))
    got = board.run(0.01)
    assert not board.of(p.Gains, got) and board.emulator.rx_errors == 1
    _configure(board)  # a v1.0 handshake does not enable it either
    board.send(p.SetGains(1, 2, 3))
    got = board.run(0.01)
    assert not board.of(p.Gains, got) and board.emulator.rx_errors == 2
    assert board.emulator.gains_e4 == board.emulator.config.gains_e4


def test_v1_1_handshake_reports_the_encoder_chain_limit_and_gains(tmp_path: Path) -> None:
    encoder = EncoderConfig(ppr=512, decoding_factor=2, gear_ratio=19.2)
    plant = PlantConfig(encoder=encoder, wheel_speed_noise_std=0.0, slip_std=0.0)
    config = EmulatorConfig(plant=plant, max_wheel_speed_rad_s=12.5)
    with BoardEmulator(config, link_path=str(tmp_path / "b")) as emulator:
        host = Host(emulator)
        try:
            got = _configure(host, p.Hello(1, 0, 0, minor_version=1))
            (ack,) = host.of(p.HelloAck, got)
            assert (ack.minor_version, ack.decoding_factor, ack.gear_ratio_milli) == (1, 2, 19200)
            assert (ack.max_wheel_speed_mrad_s, ack.encoder_ppr) == (12500, 512)
            assert (ack.watchdog_ms, ack.report_period_ms) == (200, 10)  # 0 → the defaults
            (gains,) = host.of(p.Gains, got)
            assert got.index(gains) == got.index(ack) + 1  # right after the HELLO_ACK
            assert (gains.kff_e4, gains.kp_e4, gains.ki_e4) == config.gains_e4
            host.send(p.SetGains(400, 300, 6000))
            (echo,) = host.of(p.Gains, host.run(0.01))
            assert (echo.kff_e4, echo.kp_e4, echo.ki_e4) == (400, 300, 6000)
            # A 5-byte HELLO still gets the 16-byte v1.0 answer, and no GAINS.
            got = _configure(host)
            assert not host.of(p.HelloAck, got)[0].extended and not host.of(p.Gains, got)
        finally:
            host.port.close()


def test_a_v1_0_board_ignores_the_6_byte_hello(tmp_path: Path) -> None:
    config = EmulatorConfig(minor_version=0)
    with BoardEmulator(config, link_path=str(tmp_path / "b")) as emulator:
        host = Host(emulator)
        try:
            assert not host.of(p.HelloAck, _configure(host, p.Hello(1, 200, 10, 1)))
            assert emulator.rx_errors == 1 and not emulator.configured
            (ack,) = host.of(p.HelloAck, _configure(host))
            assert ack.accepted and not ack.extended
        finally:
            host.port.close()


def test_inter_byte_timeout_frees_frames_behind_a_truncated_or_corrupted_frame(board: Host) -> None:
    _configure(board)
    heartbeat = p.encode_message(p.Heartbeat(7), 60)
    board.port.write(heartbeat[:7])  # truncated: the rest never comes
    board.run(0.025)
    board.port.write(p.encode_message(p.Heartbeat(8), 61))
    assert board.of(p.Status, board.run(DT_S))  # answered at once, not held
    corrupted = bytearray(p.encode_message(p.Heartbeat(9), 62))
    corrupted[3] = 64  # the false length wants 72 bytes
    board.port.write(bytes(corrupted) + p.encode_message(p.Heartbeat(10), 63))
    handled = board.emulator.frames_received
    board.run(0.02)  # the good HEARTBEAT behind it is held (bytes in at the first tick) ...
    assert board.emulator.frames_received == handled
    board.run(DT_S)  # ... until 20 ms without a byte drop the false frame
    assert board.emulator.frames_received == handled + 1
    assert board.emulator.rx_errors == 2  # one timeout each


def test_not_configured_from_power_up_and_the_reply_rate_limit(board: Host) -> None:
    got = board.run(1.0, p.SetWheelVelocities((1000, 1000, 1000)))
    statuses = board.of(p.Status, got)
    assert all(
        s.faults & p.Fault.NOT_CONFIGURED and s.state == p.BoardState.BOOTED for s in statuses
    )
    # A reply to an ignored command at most every 100 ms (counted on their own), and the
    # periodic timer restarts at every STATUS sent: 10 STATUS per second, none 100 ms late.
    assert 10 <= len(statuses) <= 11
    times = [s.board_time_us for s in statuses]
    assert max(b - a for a, b in itertools.pairwise(times)) <= 100_000 + round(DT_S * 1e6)


def test_stop_and_heartbeat_are_answered_before_the_handshake(board: Host) -> None:
    board.run(0.15)
    board.send(p.Heartbeat(1))
    status = board.of(p.Status, board.run(DT_S))[-1]
    assert status.board_time_us > 140_000  # a reply, not the periodic STATUS at 100 ms
    assert status.state == p.BoardState.BOOTED and status.last_command_seq == 0  # none yet
    board.send(p.Stop())
    status = board.of(p.Status, board.run(DT_S))[-1]
    assert status.last_command_seq == board.seq - 1  # STOP is a motion command in any state


def test_a_late_step_sends_the_reports_due_before_the_reply_it_stamps_later(board: Host) -> None:
    """A starved emulator thread must keep the board's time order on the wire: a STATUS reply
    stamped now, ahead of reports stamped before it, reads as the board clock going back."""
    board.send(p.Hello(1, 10, 10))
    board.run(0.05)
    board.send(p.Heartbeat(0))
    board.t_s += 0.2  # the thread slept through 20 report periods
    board.emulator.step(board.t_s)
    got = [p.decode_message(f) for f in board.parser.feed(board.read_all())]
    stamped = [m for m in got if isinstance(m, (p.EncoderReport, p.Status))]
    times = [m.board_time_us for m in stamped]
    assert len(board.of(p.EncoderReport, got)) >= 19 and board.of(p.Status, got)
    assert times == sorted(times)


def test_what_clears_watchdog_and_speed_clamped(board: Host) -> None:
    _configure(board, p.Hello(1, 50, 10))
    board.run(0.05, p.SetWheelVelocities((99_000, 0, 0)))
    assert board.emulator.fault_flags & p.Fault.SPEED_CLAMPED
    board.run(0.1)  # no commands: the watchdog trips
    assert board.emulator.fault_flags & p.Fault.WATCHDOG
    board.send(p.Stop())
    board.run(DT_S)
    assert board.emulator.fault_flags & p.Fault.WATCHDOG  # STOP does not clear it
    _configure(board, p.Hello(1, 50, 10))  # HELLO clears both
    assert not board.emulator.fault_flags & (p.Fault.WATCHDOG | p.Fault.SPEED_CLAMPED)
    board.run(0.1, p.SetWheelVelocities((1000, 0, 0)))
    board.run(0.1)
    assert board.emulator.fault_flags & p.Fault.WATCHDOG
    board.run(DT_S, p.SetWheelVelocities((1000, 0, 0)))  # the next velocity command clears it
    assert not board.emulator.fault_flags & p.Fault.WATCHDOG


def test_watchdog_trips_within_one_tick_of_its_period(board: Host) -> None:
    _configure(board, p.Hello(1, 100, 10))
    board.run(0.05, p.SetWheelVelocities((1000, 1000, 1000)))
    t_command = board.t_s
    while board.emulator.targets_rad_s != (0.0, 0.0, 0.0):
        board.run(DT_S)
    assert 0.100 < board.t_s - t_command <= 0.100 + DT_S + 1e-9  # +0 / +1 tick (here 5 ms)


def test_report_period_is_clamped_to_what_the_baud_rate_carries(tmp_path: Path) -> None:
    with BoardEmulator(EmulatorConfig(baudrate=115200), link_path=str(tmp_path / "b")) as em:
        host = Host(em)
        try:
            (ack,) = host.of(p.HelloAck, _configure(host, p.Hello(1, 200, 2)))
            assert ack.report_period_ms == 3 == link.min_report_period_ms(115200)
        finally:
            host.port.close()


@pytest.mark.parametrize(
    ("miswire", "counts_sign", "rim_sign"),
    [
        ({}, 1, 1),
        ({"reversed_motors": (1,)}, -1, -1),  # the wheel turns backwards, its encoder follows
        ({"swapped_encoders": (1,)}, -1, 1),  # the wheel turns forwards, counts go down
        ({"reversed_motors": (1,), "swapped_encoders": (1,)}, 1, -1),  # agree, but backwards
    ],
)
def test_miswire_options(tmp_path: Path, miswire: dict, counts_sign: int, rim_sign: int) -> None:
    plant = PlantConfig(wheel_speed_noise_std=0.0, slip_std=0.0)
    config = EmulatorConfig(plant=plant, **miswire)
    with BoardEmulator(config, link_path=str(tmp_path / "b")) as emulator:
        host = Host(emulator)
        try:
            _configure(host)
            host.run(0.5, p.SetWheelVelocities((0, 2000, 0)))
            count = emulator.encoder_counts[1]
            signed = count - 2**32 if count >= 2**31 else count
            assert signed * counts_sign > 150  # ≈ 0.9 rad × 1200/2π (lag)
            assert emulator.plant.wheel_angles_rad[1] * rim_sign > 0.8
            status = host.of(p.Status, host.run(0.1, p.SetWheelVelocities((0, 2000, 0))))[-1]
            assert status.applied_speeds_mrad_s == (0, 2000, 0)  # the board's own view
        finally:
            host.port.close()


def test_command_line_spells_the_miswire_and_link_options() -> None:
    from omni_base.drivers.emulator import build_parser, config_from_args

    argv = "--reversed-motor 2 --swapped-encoder 0 --swapped-encoder 1 --baudrate 57600"
    args = build_parser().parse_args([*argv.split(), "--minor-version", "0"])
    config = config_from_args(args)
    assert config.reversed_motors == (2,) and config.swapped_encoders == (0, 1)
    assert config.baudrate == 57600 and config.min_report_period_ms == 6
    assert config.minor_version == 0
    with pytest.raises(ValueError, match="wheel indices"):
        EmulatorConfig(reversed_motors=(3,))
