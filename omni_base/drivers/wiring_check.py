"""Bring-up check of a motor board's wiring: jog each wheel slowly, read its encoder, diagnose.

What a jog of +ω on wheel i shows the host is the **encoder**: which counter moved, which way, and
how fast. Whether the **rim** turned the expected way it cannot see; only a person watching can
(asked through ``RimObserver``). So, per wheel:

* the counter that moved must be counter i (else the channels are crossed);
* the encoder must count **up** for a positive command: the protocol defines the motor's positive
  direction as the one its encoder counts up in (docs/serial-protocol.md §5), and a board closing a
  velocity loop on a counter that counts against its drive runs away. Counting down means the motor
  leads *or* the encoder A/B pair are swapped: the encoder alone cannot tell which;
* which way the rim turned (forward = the way that turns the base counter-clockwise seen from above,
  the direction D_i of the paper) decides which of the two to fix, and ``wheel_signs[i]``;
* counts per wheel revolution: the steady count rate over the commanded speed, × 2π, against
  ``encoder_ppr × decoding_factor × gear_ratio``. A board whose velocity loop is closed on its own
  compiled counts per revolution regulates exactly that rate, so this checks the board's constants
  against the host's parameters; whether they match the *mechanics* shows only by watching a wheel
  turn: ``turn_test`` turns it by one revolution of counts and asks.

Pure logic over a ``SerialBackend`` and a clock (no rclpy): ``omni_base/drivers/board_check.py`` is
the command line, ``omni_base/nodes/board_check.py`` the ROS node.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from omni_base.drivers import protocol as p
from omni_base.drivers.backend import EncoderSample, LinkState
from omni_base.drivers.serial_backend import SerialBackend
from omni_base.odometry import CounterUnwrapper, EncoderConfig


class Rim(enum.Enum):
    """Which way a person saw the rim turn during a positive jog."""

    FORWARD = 1  # the way that turns the base counter-clockwise seen from above
    BACKWARD = -1
    UNKNOWN = 0  # not watched, or could not tell

    @classmethod
    def parse(cls, text: str) -> Rim:
        """``f``/``forward``/``y``, ``b``/``backward``/``n``, anything else unknown."""
        word = text.strip().lower()
        if word in ("f", "forward", "y", "yes", "+", "+1", "1"):
            return cls.FORWARD
        if word in ("b", "backward", "backwards", "n", "no", "-", "-1"):
            return cls.BACKWARD
        return cls.UNKNOWN


LIMITS = (
    "about this check: the encoders show which counter moved, which way and how fast; which way "
    "a rim turned only a person watching can say (forward = turning the base counter-clockwise "
    "seen from above); counts per revolution are measured against the commanded speed, so on a "
    "board regulating with its own constants they check those against the parameters, and only "
    "the one-turn test (--interactive --turn-test) checks the mechanics"
)

# (wheel index, question) → answer; the CLI asks a person, tests ask the emulator's plant.
RimObserver = Callable[[int, str], Rim]
# (wheel index, question) → True/False/None for "did it make exactly one revolution?".
TurnObserver = Callable[[int, str], bool | None]


@dataclass(frozen=True)
class CheckConfig:
    """How the wheels are jogged. Slow and short: the base may be on the floor."""

    speed_rad_s: float = 1.0  # wheel-shaft speed of a jog
    hold_s: float = 1.0  # jog length
    settle_s: float = 0.3  # from the start of a jog to the start of the rate measurement
    coast_s: float = 0.5  # after a jog, before the next one
    period_s: float = 0.01  # command / poll period
    connect_timeout_s: float = 3.0
    min_fraction: float = 0.2  # less than this share of the expected counts: "did not move"
    runaway_factor: float = 3.0  # faster than this × the command: stop the jog at once
    tolerance: float = 0.05  # counts per revolution within ±5 %

    @classmethod
    def for_jog(cls, speed_rad_s: float, hold_s: float, coast_s: float = 0.5) -> CheckConfig:
        """A jog of ``hold_s``, measuring after min(0.3 s, half of it)."""
        return cls(speed_rad_s, hold_s, min(0.3, 0.5 * hold_s), coast_s)

    def __post_init__(self) -> None:
        for name in ("speed_rad_s", "hold_s", "period_s", "connect_timeout_s", "runaway_factor"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be > 0, got {value!r}")
        if not 0.0 <= self.settle_s < self.hold_s:
            raise ValueError("settle_s must be in [0, hold_s)")


@dataclass
class WheelFinding:
    """What one wheel's jog showed, and what to set."""

    wheel: int  # 0-based
    deltas: tuple[int, ...] = ()  # counts of every counter over the jog and coast
    moved_channel: int | None = None  # the counter that moved most (None: none moved)
    encoder_sign: int = 0  # +1 counts up for a positive command, -1 down, 0 did not move
    counts_per_rev: float | None = None  # measured, from the steady rate
    runaway: bool = False
    rim: Rim = Rim.UNKNOWN
    wheel_sign: int | None = None  # the wheel_signs entry to set (None: cannot know)
    one_turn_ok: bool | None = None  # the person's answer to the turn test
    problems: list[str] = field(default_factory=list)
    advice: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems


@dataclass
class CheckReport:
    """The outcome: board identity, one finding per wheel, and the settings to use."""

    connected: bool
    message: str
    board: p.HelloAck | None = None
    expected_counts_per_rev: float = 0.0
    findings: list[WheelFinding] = field(default_factory=list)
    configured_wheel_signs: tuple[int, ...] = (1, 1, 1)
    notes: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.connected and all(f.ok for f in self.findings) and not self.notes

    @property
    def wheel_signs(self) -> tuple[int, ...] | None:
        """The wheel_signs to set, if every wheel's rim direction is known."""
        signs = tuple(f.wheel_sign for f in self.findings)
        if len(signs) != p.N_WHEELS or any(s is None for s in signs):
            return None
        return signs  # type: ignore[return-value]

    def lines(self) -> list[str]:
        """The report for a person, one line each."""
        out = [self.message]
        if self.board is not None:
            b = self.board
            out.append(
                f"board: protocol 1.{b.minor_version or 0}, firmware {b.firmware_major}."
                f"{b.firmware_minor}, {b.counter_bits}-bit counters, {b.encoder_ppr} ppr"
                + (
                    f", decoding ×{b.decoding_factor}, gear {(b.gear_ratio_milli or 0) / 1000:g}, "
                    f"limit {(b.max_wheel_speed_mrad_s or 0) / 1000:g} rad/s"
                    if b.extended
                    else " (v1.0: decoding factor and gear ratio not reported)"
                )
            )
        out.extend(f"note: {n}" for n in self.notes)
        for f in self.findings:
            status = "OK" if f.ok else "PROBLEM"
            cpr = f"{f.counts_per_rev:.0f}" if f.counts_per_rev is not None else "-"
            out.append(
                f"wheel {f.wheel + 1}: {status}; counts {list(f.deltas)}, encoder "
                f"{_sign_word(f.encoder_sign)}, rim {f.rim.name.lower()}, counts/rev {cpr} "
                f"(expected {self.expected_counts_per_rev:.0f})"
            )
            out.extend(f"  problem: {m}" for m in f.problems)
            out.extend(f"  set: {m}" for m in f.advice)
        signs = self.wheel_signs
        if signs is not None:
            same = signs == tuple(self.configured_wheel_signs)
            out.append(
                f"wheel_signs: {list(signs)}"
                + (
                    " (as configured)"
                    if same
                    else f" (configured: {list(self.configured_wheel_signs)})"
                )
            )
        elif self.findings:
            out.append(
                "wheel_signs: unknown until the rim directions are known "
                "(watch the wheels: --interactive, or --rim f,b,…)"
            )
        if self.findings:
            out.append(LIMITS)
        return out


def _sign_word(sign: int) -> str:
    return {1: "counts up", -1: "counts DOWN", 0: "still"}[sign]


class _Link:
    """The backend with a clock: send a command each period, keep the counters unwrapped."""

    def __init__(
        self,
        backend: SerialBackend,
        counter_bits: int,
        clock: Callable[[], float],
        sleep: Callable[[float], None],
        period_s: float,
    ) -> None:
        self.backend = backend
        self._clock, self._sleep, self._period = clock, sleep, period_s
        self._bits = counter_bits
        self._unwrap = [CounterUnwrapper(counter_bits) for _ in range(p.N_WHEELS)]
        self._epoch: int | None = None
        # (host t_s, unwrapped counts, latch time for rates: the board's clock where it has one)
        self.samples: list[tuple[float, tuple[int, ...], float]] = []
        self.rebooted = False

    def tick(self, command: Sequence[float] | None) -> None:
        now = self._clock()
        for sample in self.backend.poll(now):
            self._take(sample)
        if command is not None:
            self.backend.write_wheel_speeds(command, now)
        self._sleep(self._period)

    def _take(self, sample: EncoderSample) -> None:
        if self._epoch is not None and sample.epoch != self._epoch:
            self.rebooted = True
        self._epoch = sample.epoch
        counts = tuple(u.update(c) for u, c in zip(self._unwrap, sample.raw_counts))
        rate_t_s = sample.t_s if sample.board_time_s is None else sample.board_time_s
        self.samples.append((sample.t_s, counts, rate_t_s))

    def now(self) -> float:
        return self._clock()

    @property
    def latest(self) -> tuple[int, ...] | None:
        return self.samples[-1][1] if self.samples else None


def run_check(
    backend: SerialBackend,
    encoder: EncoderConfig,
    clock: Callable[[], float],
    sleep: Callable[[float], None],
    config: CheckConfig | None = None,
    rim_observer: RimObserver | None = None,
    turn_observer: TurnObserver | None = None,
    configured_wheel_signs: Sequence[int] = (1, 1, 1),
    wheels: Sequence[int] = (0, 1, 2),
) -> CheckReport:
    """Handshake, jog ``wheels`` one after the other, and diagnose (see the module docstring).

    ``backend`` must not check the encoder chain itself (``encoder_ppr``, ``decoding_factor`` and
    ``gear_ratio`` 0 in its config): a mismatch is a finding here, not a refused handshake.
    ``sleep(dt)`` lets the board run for ``dt`` (real time, or a simulator's step).
    """
    cfg = CheckConfig() if config is None else config
    link = _Link(backend, encoder.counter_bits, clock, sleep, cfg.period_s)
    expected_cpr = encoder.counts_per_wheel_rev
    report = CheckReport(
        connected=False,
        message="",
        expected_counts_per_rev=expected_cpr,
        configured_wheel_signs=tuple(int(s) for s in configured_wheel_signs),
    )
    start = link.now()
    while backend.state is not LinkState.CONNECTED and link.now() - start < cfg.connect_timeout_s:
        link.tick(None)
    if backend.state is not LinkState.CONNECTED:
        report.message = f"no handshake with the board: {backend.status().message}"
        return report
    report.connected = True
    report.board = backend.board_info
    report.message = backend.status().message
    _compare_board(report, encoder)
    try:
        for wheel in wheels:
            finding = _jog(link, wheel, cfg, expected_cpr)
            if link.rebooted:
                report.notes.append(
                    f"the board rebooted during the jog of wheel {wheel + 1} (power dip when the "
                    "motor started?): the findings are incomplete"
                )
                report.findings.append(finding)
                break
            if rim_observer is not None and finding.moved_channel is not None:
                finding.rim = rim_observer(
                    wheel,
                    f"Wheel {wheel + 1} was just jogged at +{cfg.speed_rad_s:g} rad/s. Did its "
                    "rim turn FORWARD (the way that would turn the base counter-clockwise, seen "
                    "from above) or BACKWARD? [f/b/?]",
                )
            _diagnose(finding, cfg, expected_cpr)
            # The turn test needs a wheel that moves on its own counter, counting up, and no
            # runaway; a counts-per-revolution mismatch is exactly what it is for.
            if (
                turn_observer is not None
                and finding.moved_channel == wheel
                and finding.encoder_sign > 0
                and not finding.runaway
            ):
                _turn_test(link, finding, cfg, expected_cpr, turn_observer)
            report.findings.append(finding)
    finally:
        for _ in range(3):
            link.tick((0.0, 0.0, 0.0))
        backend.stop(link.now())
    return report


def _compare_board(report: CheckReport, encoder: EncoderConfig) -> None:
    board = report.board
    if board is None:
        return
    if board.encoder_ppr != encoder.ppr:
        report.notes.append(
            f"the board has {board.encoder_ppr} ppr encoders but parameter 'encoder_ppr' is "
            f"{encoder.ppr}"
        )
    if not board.extended:
        return
    if board.decoding_factor != encoder.decoding_factor:
        report.notes.append(
            f"the board decodes ×{board.decoding_factor} but parameter 'encoder_decoding_factor' "
            f"is {encoder.decoding_factor}"
        )
    if board.gear_ratio_milli != round(encoder.gear_ratio * 1000):
        report.notes.append(
            f"the board's gear ratio is {(board.gear_ratio_milli or 0) / 1000:g} but parameter "
            f"'encoder_gear_ratio' is {encoder.gear_ratio:g}"
        )


def _jog(link: _Link, wheel: int, cfg: CheckConfig, expected_cpr: float) -> WheelFinding:
    finding = WheelFinding(wheel)
    for _ in range(max(1, round(0.05 / cfg.period_s))):  # a fresh sample before the jog
        link.tick((0.0, 0.0, 0.0))
    before = link.latest
    command = [0.0, 0.0, 0.0]
    command[wheel] = cfg.speed_rad_s
    expected_rate = cfg.speed_rad_s * expected_cpr / (2.0 * math.pi)
    t0 = link.now()
    first_sample = len(link.samples)
    while link.now() - t0 < cfg.hold_s:
        link.tick(command)
        rate = _rate(link.samples[first_sample:], t0 + cfg.settle_s, wheel)
        if rate is not None and abs(rate) > cfg.runaway_factor * expected_rate:
            finding.runaway = True  # a loop closed on a reversed counter: stop at once
            break
    measured = _rate(link.samples[first_sample:], t0 + cfg.settle_s, wheel)
    link.backend.stop(link.now())
    t_stop = link.now()
    while link.now() - t_stop < cfg.coast_s:
        link.tick((0.0, 0.0, 0.0))
    after = link.latest
    if before is None or after is None:
        finding.problems.append("no encoder reports from the board during the jog")
        return finding
    finding.deltas = tuple(a - b for a, b in zip(after, before))
    biggest = max(range(p.N_WHEELS), key=lambda j: abs(finding.deltas[j]))
    expected_counts = cfg.speed_rad_s * cfg.hold_s * expected_cpr / (2.0 * math.pi)
    if abs(finding.deltas[biggest]) >= max(2.0, cfg.min_fraction * expected_counts):
        finding.moved_channel = biggest
        finding.encoder_sign = 1 if finding.deltas[biggest] > 0 else -1
        if biggest != wheel:
            measured = _rate(link.samples[first_sample:], t0 + cfg.settle_s, biggest)
        if measured is not None and not finding.runaway:
            finding.counts_per_rev = abs(measured) * 2.0 * math.pi / cfg.speed_rad_s
    return finding


def _rate(
    samples: list[tuple[float, tuple[int, ...], float]], from_s: float, channel: int
) -> float | None:
    """Counts/s of ``channel`` from the first sample received at or after host time ``from_s``
    to the last, timed by the latch clock (a loaded host delays reports, the board does not)."""
    window = [s for s in samples if s[0] >= from_s]
    if len(window) < 2 or window[-1][2] - window[0][2] <= 0.0:
        return None
    (_, c_a, t_a), (_, c_b, t_b) = window[0], window[-1]
    return (c_b[channel] - c_a[channel]) / (t_b - t_a)


def _diagnose(f: WheelFinding, cfg: CheckConfig, expected_cpr: float) -> None:
    n = f.wheel + 1
    if f.moved_channel is None:
        if not f.problems:
            f.problems.append(
                f"no counter moved for wheel {n}: the motor did not turn (driver enable, supply, "
                "leads, a STALL?) or its encoder is not connected (power, A/B to the right pins)"
            )
        return
    if f.moved_channel != f.wheel:
        f.problems.append(
            f"commanding wheel {n} moved counter {f.moved_channel + 1}: motor or encoder channels "
            f"are crossed (wheel {n}'s motor must be on output {n} and its encoder on input {n})"
        )
        return
    if f.runaway:
        f.problems.append(
            f"wheel {n} ran away (faster than {cfg.runaway_factor:g}× the command): the board's "
            "velocity loop sees its encoder count against its drive; stopped at once"
        )
    if f.encoder_sign < 0:
        if f.rim is Rim.FORWARD:
            f.problems.append(
                f"wheel {n}'s encoder counts against its motor (the rim turned the right way)"
            )
            f.advice.append(
                f"swap wheel {n}'s encoder A and B wires, or set bit {f.wheel} of the "
                f"firmware's ENCODER_INVERT_MASK; then +1 in wheel_signs for wheel {n}"
            )
            f.wheel_sign = 1
        elif f.rim is Rim.BACKWARD:
            f.problems.append(
                f"wheel {n}'s motor turns backwards for a positive command (its encoder follows "
                "it, so both count down)"
            )
            f.advice.append(
                f"swap wheel {n}'s motor leads, or set bit {f.wheel} of the firmware's "
                f"MOTOR_INVERT_MASK; then +1 in wheel_signs for wheel {n} (or instead invert its "
                "encoder and put -1 there)"
            )
            f.wheel_sign = 1
        else:
            f.problems.append(
                f"wheel {n}'s encoder counts DOWN for a positive command: its motor leads or its "
                "encoder A/B are swapped, which one the encoder cannot tell"
            )
            f.advice.append(
                "watch the rim (--interactive): forward → swap the encoder A/B "
                "(ENCODER_INVERT_MASK), backward → swap the motor leads (MOTOR_INVERT_MASK)"
            )
    else:
        if f.rim is Rim.FORWARD:
            f.wheel_sign = 1
        elif f.rim is Rim.BACKWARD:
            f.wheel_sign = -1
            f.advice.append(
                "motor and encoder agree but the rim turns backwards (a motor mounted the other "
                f"way round, or both its leads and its encoder A/B swapped): -1 in wheel_signs "
                f"for wheel {n}"
            )
    if f.counts_per_rev is not None and expected_cpr > 0.0:
        ratio = f.counts_per_rev / expected_cpr
        if abs(ratio - 1.0) > cfg.tolerance:
            f.problems.append(
                f"wheel {n} counts {f.counts_per_rev:.0f} per wheel revolution, expected "
                f"{expected_cpr:.0f} (= encoder_ppr × encoder_decoding_factor × "
                f"encoder_gear_ratio): ratio {ratio:.3f}{_ratio_hint(ratio)}"
            )


def _ratio_hint(ratio: float) -> str:
    for factor, hint in ((2.0, "×2"), (4.0, "×4"), (0.5, "/2"), (0.25, "/4")):
        if abs(ratio / factor - 1.0) < 0.05:
            return f" ({hint}: check encoder_decoding_factor and encoder_gear_ratio)"
    return " (check encoder_ppr and encoder_gear_ratio)"


def _turn_test(
    link: _Link,
    f: WheelFinding,
    cfg: CheckConfig,
    expected_cpr: float,
    observer: TurnObserver,
) -> None:
    """Turn the wheel forward by one revolution of counts; the person says if it made one."""
    start = link.latest
    if start is None:
        return
    command = [0.0, 0.0, 0.0]
    command[f.wheel] = cfg.speed_rad_s
    target = expected_cpr
    deadline = link.now() + 3.0 * (2.0 * math.pi / cfg.speed_rad_s)
    while link.now() < deadline:
        latest = link.latest
        if latest is not None and abs(latest[f.wheel] - start[f.wheel]) >= target:
            break
        link.tick(command)
    link.backend.stop(link.now())
    t_stop = link.now()
    while link.now() - t_stop < cfg.coast_s:
        link.tick((0.0, 0.0, 0.0))
    f.one_turn_ok = observer(
        f.wheel,
        f"Wheel {f.wheel + 1} was just turned by {target:.0f} counts, one wheel revolution by "
        "the parameters. Did it make exactly one turn? [y/n/?]",
    )
    if f.one_turn_ok is False:
        f.problems.append(
            f"wheel {f.wheel + 1} did not make one turn in {target:.0f} counts: encoder_ppr, "
            "encoder_decoding_factor or encoder_gear_ratio is wrong for the mechanics"
        )
