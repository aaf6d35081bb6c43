"""The firmware under load, in simavr and in lock-step: every reply the protocol promises is sent,
one per request, within the bound docs/firmware.md states.

The host side here is written from docs/serial-protocol.md alone: frames built with
``protocol.encode_frame``, fed to the firmware's UART at the line's byte rate (the harness's
``feed``: the bytes travel as a host's would, back to back), and the board's bytes read from the
pty and parsed with ``FrameParser``. Board time (in each STATUS / report) says when a frame was
made; the harness's simulated time says when it was read. Skips where avr-gcc or simavr is
missing.
"""

from __future__ import annotations

import contextlib
import itertools
import os
import statistics
import time
import tty
from pathlib import Path

import pytest

from omni_base.drivers import protocol as p
from omni_base.drivers.firmware_files import SimavrUnavailableError
from omni_base.drivers.simavr_harness import SimavrBoard

STEP_S = 0.002
# docs/firmware.md, "Replies first": a reply has left the board within REPLY_BOUND_S of its
# request's last byte, plus one STATUS time for each earlier reply still queued (34 B at 85 us).
REPLY_BOUND_S = 0.012
BYTE_S = 10 * 8 * 17 / 16e6  # UBRR0 = 16, U2X0: 85 us
STATUS_LINE_S = 34 * BYTE_S


class Host:
    """The firmware in the harness, and the host end of its pty (raw, non-blocking)."""

    def __init__(self, tmp_path: Path) -> None:
        try:
            self.board = SimavrBoard(str(tmp_path / "board"))
        except SimavrUnavailableError as exc:
            pytest.skip(str(exc))
        self.fd = os.open(self.board.port_path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        tty.setraw(self.fd)
        self.parser = p.FrameParser()
        self.t_s = 0.0
        self.seq = 0
        # (simulated time read, message)
        self.received: list[tuple[float, p.Message]] = []
        self.board.step(0.0)

    def close(self) -> None:
        os.close(self.fd)
        self.board.close()

    def send(self, *messages: p.Message, raw: bytes = b"") -> list[float]:
        """Messages back to back (after ``raw`` bytes), fed at the line's byte rate; returns the
        simulated time each one's last byte reaches the board (10 bit periods a byte)."""
        data = bytearray(raw)
        ends = []
        for m in messages:
            data += p.encode_message(m, self.seq)
            self.seq = (self.seq + 1) & 0xFF
            ends.append(self.t_s + len(data) * BYTE_S)
        self.board.feed(bytes(data))
        return ends

    def run(self, seconds: float) -> None:
        end = self.t_s + seconds
        while self.t_s < end - 1e-9:
            self.t_s = min(end, self.t_s + STEP_S)
            self.board.step(self.t_s)
            self._read()

    def _read(self) -> None:
        chunk = b""
        # The kernel hands pty bytes on asynchronously: read until the harness's count is in.
        deadline = time.monotonic() + 2.0
        want = self.board.model.tx_bytes - self.board.model.tx_dropped
        while True:
            with contextlib.suppress(BlockingIOError):
                chunk += os.read(self.fd, 65536)
            self._got = getattr(self, "_got", 0)
            if self._got + len(chunk) >= want or time.monotonic() > deadline:
                break
            time.sleep(0.0005)
        self._got += len(chunk)
        for frame in self.parser.feed(chunk):
            self.received.append((self.t_s, p.decode_message(frame)))

    def since(self, t_s: float, kind: type) -> list[tuple[float, p.Message]]:
        return [(t, m) for t, m in self.received if t > t_s and isinstance(m, kind)]

    def quiet(self) -> None:
        """A HEARTBEAT and its STATUS: the 100 ms STATUS period restarts (§5), so for the next
        80 ms every STATUS is a reply."""
        self.send(p.Heartbeat(0))
        self.run(0.02)

    def handshake(self, report_period_ms: int) -> p.HelloAck:
        sent = self.t_s
        self.send(p.Hello(1, 200, report_period_ms, 1))
        self.run(0.03)
        (ack,) = [m for _, m in self.since(sent, p.HelloAck)]
        assert ack.accepted == 1
        return ack


@pytest.fixture
def host(tmp_path: Path):
    h = Host(tmp_path)
    h.run(0.02)  # booted
    yield h
    h.close()


def check_replies(host: Host, ends: list[float], kind: type = p.Status, first: int = 0) -> None:
    """One reply of ``kind`` per request (their last bytes at ``ends``), in order, read from the
    first request's start on; reply k within the bound of its request (plus the earlier replies
    of the burst still queued before it). ``first``: index of the first request answered by
    ``kind`` when earlier requests of the burst are answered otherwise."""

    def bound(k: int) -> float:
        return REPLY_BOUND_S + (first + k) * STATUS_LINE_S + STEP_S

    start = ends[0] - 72 * BYTE_S
    deadline = ends[-1] + bound(len(ends) - 1)  # later frames answer nothing here
    replies = [(t, m) for t, m in host.since(start, kind) if t <= deadline]
    seen = [(round((t - ends[0]) * 1e3, 1), type(m).__name__) for t, m in host.since(start, object)]
    assert len(replies) == len(ends), seen
    for k, ((t, _), end) in enumerate(zip(replies, ends)):
        assert t - end <= bound(k), (k, t - end, seen)


def test_at_the_shortest_period_reports_keep_it_and_replies_come_first(host: Host) -> None:
    ack = host.handshake(1)
    assert ack.report_period_ms == 3  # the 115200-baud minimum of §1
    host.run(0.5)
    reports = [m for _, m in host.since(host.t_s - 0.45, p.EncoderReport)]
    steps = [b.board_time_us - a.board_time_us for a, b in itertools.pairwise(reports)]
    # The mean step, not the median: the 1 ms schedule spreads the steps over 2.2 … 4 ms in four
    # clusters of about equal size, whose median falls between two of them (2.8 or 3 ms).
    assert statistics.fmean(steps) == pytest.approx(3000, abs=30)
    assert max(steps) <= 4100 and min(steps) >= 1900
    assert len(reports) >= 0.95 * 0.45 / 0.003  # none dropped in steady state (STATUS too)
    for _ in range(3):
        # 5 HEARTBEATs back to back: 5 STATUS, each within the bound.
        host.quiet()
        ends = host.send(*[p.Heartbeat(k) for k in range(5)])
        host.run(0.06)
        check_replies(host, ends, p.Status)
        # A HELLO after them is acknowledged within the bound too.
        ends = host.send(p.Hello(1, 200, 1, 1))
        host.run(0.03)
        check_replies(host, ends, p.HelloAck)
        check_replies(host, ends, p.Gains, first=1)
    diag = host.board.diag()
    assert diag["frames_dropped"] == 0 and diag["rx_overflows"] == 0
    # Reports carry on at the period after the bursts (none are queued behind replies).
    start = host.t_s
    host.run(0.3)
    times = [m.board_time_us for _, m in host.since(start, p.EncoderReport)]
    assert statistics.fmean(b - a for a, b in itertools.pairwise(times)) == pytest.approx(
        3000, abs=30
    )


@pytest.mark.parametrize(
    "noise",
    [
        b"",
        b"\xa5\x5a\x01\x04\x04\x00garbage!",  # a frame with a bad CRC
        b"\xa5\x5a\x01\x40",  # a corrupted length (64): it holds 5 HEARTBEATs, then all at once
        bytes(range(40)),  # garbage
    ],
    ids=["clean", "bad-crc", "bad-length", "garbage"],
)
def test_every_heartbeat_is_answered_after_noise_at_the_default_period(
    host: Host, noise: bytes
) -> None:
    host.handshake(0)
    host.run(0.2)
    errors = host.board.rx_errors
    host.quiet()
    # A corrupt frame (or garbage) and then 7 HEARTBEATs back to back: 7 STATUS.
    ends = host.send(*[p.Heartbeat(k) for k in range(7)], raw=noise)
    host.run(0.08)
    check_replies(host, ends)
    statuses = [m for _, m in host.since(ends[0] - 0.01, p.Status)]
    if noise:
        assert host.board.rx_errors > errors
        assert statuses[0].faults & p.Fault.RX_ERRORS  # carried by the first reply
    assert all(not (s.faults & p.Fault.RX_ERRORS) for s in statuses[1:])


def test_a_burst_larger_than_the_transmit_queue_is_answered_in_full(host: Host) -> None:
    """20 HEARTBEATs (680 B of replies, the transmit queue holds 255) and a HELLO behind them:
    the firmware takes a request only when its replies fit, so none is merged or dropped."""
    host.handshake(3)
    host.run(0.1)
    errors = host.board.rx_errors
    host.quiet()
    ends = host.send(*[p.Heartbeat(k) for k in range(20)], p.Hello(1, 200, 3, 1))
    host.run(0.15)
    check_replies(host, ends[:20])
    check_replies(host, ends[20:], p.HelloAck, first=20)
    ((ack_t, _),) = host.since(ends[0], p.HelloAck)
    assert ack_t >= max(t for t, _ in host.since(ends[0] - 0.01, p.Status)[:20])  # in order
    assert host.board.rx_errors == errors
    assert host.board.diag()["frames_dropped"] == 0


def test_a_flood_beyond_the_receive_buffer_is_refused_visibly(host: Host) -> None:
    """100 HEARTBEATs back to back need 3.4 kB of replies, 2.8 times what their 1.2 kB take on
    the line: the receive buffer overflows. Every lost run is an rx error that the next STATUS
    carries (RX_ERRORS); what the board did take it answers, one STATUS per HEARTBEAT."""
    host.handshake(0)
    host.run(0.1)
    errors = host.board.rx_errors
    ends = host.send(*[p.Heartbeat(k) for k in range(100)])
    host.run(0.5)
    statuses = [m for _, m in host.since(ends[0] - 0.01, p.Status)]
    diag = host.board.diag()
    print(f"flood: {len(statuses)} STATUS, rx errors +{host.board.rx_errors - errors}, {diag}")
    assert 20 <= len(statuses) < 100
    assert diag["rx_overflows"] > 0 and diag["frames_dropped"] == 0
    assert host.board.rx_errors > errors
    assert any(m.faults & p.Fault.RX_ERRORS for m in statuses)


def _boot(board: SimavrBoard) -> tuple[int, int]:
    board.step(0.0)  # the board's time 0
    board.step(0.05)  # booted: the id is derived and the counter written
    diag = board.diag()
    return int(diag["boot_id"]), int(diag["reset_counter"])  # type: ignore[arg-type]


def test_a_restarted_harness_is_a_power_cycle_of_the_same_board(tmp_path: Path) -> None:
    """The EEPROM is kept beside the link (``--link PATH`` → ``PATH.eeprom``): a new run of the
    harness finds the reset counter where the last one left it, so every start is a new boot id
    (as on a Mega) and a reconnecting host sees the reboot by boot id."""
    try:
        board = SimavrBoard(str(tmp_path / "board"))
    except SimavrUnavailableError as exc:
        pytest.skip(str(exc))
    ids = []
    try:
        for expected_counter in (1, 2, 3):
            boot_id, counter = _boot(board)
            assert counter == expected_counter
            ids.append(boot_id)
            board = board.restarted()
    finally:
        board.close()
    assert len(set(ids)) == 3 and 0 not in ids
    assert (tmp_path / "board.eeprom").stat().st_size == 4096
    # An explicit file, without a link, does the same; "-" is a blank chip at every start.
    kept = tmp_path / "kept.eeprom"
    first = SimavrBoard(eeprom_path=kept)
    try:
        a = _boot(first)
        first = first.restarted()
        b = _boot(first)
        first = first.power_cycled()  # blank: the counter restarts, the first id comes back
        c = _boot(first)
    finally:
        first.close()
    assert (a[1], b[1], c[1]) == (1, 2, 1)
    assert a[0] != b[0] and c[0] == a[0]
