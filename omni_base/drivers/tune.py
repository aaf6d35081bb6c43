"""tune: identify each wheel through protocol v1.1, place the board's loop gains, verify, save.

    python -m omni_base.drivers.tune --port /dev/ttyACM0 [--save my.yaml] [--lifted] [--check]

The procedure (docs/calibration-and-tuning.md), through the protocol alone:

1. handshake (a v1.1 board: v1.0 cannot take gains) and note the gains in effect;
2. open loop: SET_GAINS kff = ``open_loop_kff``, kp = ki = 0, so the board applies
   duty = kff · target, the target being the speed command (whole mrad/s on the wire);
3. per wheel: a slow duty ramp until the wheel moves (the breakaway duty), then steps from rest
   at a few amplitudes, each way (so the base comes back), each held until the speed levels off.
   **On the floor** (the default) a step is a translation of the base that leaves the wheel
   before it at rest: wheel i at duty u, wheel i−1 at 0 and the third at the duty of the same
   translation (−u on the paper's base), so the step sees the base's mass (the inertia D10 places
   the gains on) and the base travels up to ~1 m each way: give it room. ``--lifted`` (base on
   blocks) steps one wheel alone;
4. fit each wheel's plant (``omni_base.wheel_plant``: K, τ, Coulomb and breakaway friction) and
   refuse with the reason when the data cannot determine it (no motion, saturation, an encoder
   that disagrees, time constants that disagree, a driven wheel that did not turn: stalled);
5. compare the wheels (``omni_base.wheel_limits``): each one's top speed at this supply
   (K·(u_max − u_c) at full PWM, ``supply_reading``), the weak wheel and what sets it apart, and
   the safe speed limit (``SPEED_MARGIN`` of the slowest top speed); warn where
   ``max_wheel_speed_rad_s`` is above it;
6. place the gains (D10, kp and ki on the slowest wheel, kff on the mean gain: one set serves
   all three) so that every wheel's loop carries the controller's K_p (the cascade rule; ω_n
   raised if needed, or said that it cannot), apply them, verify with a closed-loop speed step
   per wheel (rise time, overshoot, settling printed), and print the params snippet; ``--save
   FILE`` merges it into FILE's ``driver:`` (the gains, the speed limit) and ``controller:``
   (``wheel_loop_bandwidth_rad_s`` of the slowest wheel's loop, the speed limit) sections.

``--check`` measures the loop in effect instead: the same identification, then the gains the
board had, restored and stepped; it says whether the controller's K_p (``--kp``) is safe on it
(at most a third of the wheel loop's bandwidth) and changes nothing.

Exit status: 0 done (or --check: safe), 1 refused (or --check: unsafe), 2 no v1.1 board, 130 on
Ctrl-C (after the STOP). ``ros2 run omni_base tune`` is the same reading the driver's parameters.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

from omni_base.drivers import protocol as p
from omni_base.drivers.backend import LinkState
from omni_base.drivers.serial_backend import SerialBackend
from omni_base.drivers.serial_config import SerialConfig
from omni_base.drivers.tune_params import (
    DEFAULT_CONTROLLER_KP,
    DEFAULT_MAX_WHEEL_SPEED_RAD_S,
    DRIVER_SECTION,
    SPEED_KEY,
    params_snippet,
    read_settings,
    save_params,
    speed_limit_to_save,
)
from omni_base.drivers.tune_steps import (
    Link,
    TuneConfig,
    WheelResult,
    closed_loop_step,
    excitation,
    identify,
)
from omni_base.kinematics import BaseGeometry
from omni_base.odometry import EncoderConfig
from omni_base.velocity_loop import VelocityLoopGains
from omni_base.wheel_limits import (
    WheelComparison,
    compare_wheels,
    full_pwm_duty,
    place_on_wheels,
    placement_lines,
    speed_limit_warnings,
)
from omni_base.wheel_plant import (
    DEFAULT_BANDWIDTH_RAD_S,
    DEFAULT_DAMPING,
    IdentificationError,
    cascade_limit_kp,
    closed_loop_bandwidth,
    loop_poles,
)

EXIT_OK, EXIT_REFUSED, EXIT_NO_BOARD = 0, 1, 2
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports a program Ctrl-C stopped


@dataclass
class TuneReport:
    connected: bool = False
    refused: str = ""  # why the data cannot determine the model (or the board cannot take gains)
    board_gains: VelocityLoopGains | None = None  # in effect before
    gains: VelocityLoopGains | None = None  # placed (tune) or in effect (check)
    bandwidth_rad_s: float = 0.0  # the slowest wheel's loop's, with ``gains``
    wheels: list[WheelResult] = field(default_factory=list)
    comparison: WheelComparison | None = None  # top speeds, the weak wheel, the safe limit
    meets_cascade: bool = True  # every wheel's loop carries the controller's K_p
    natural_frequency_rad_s: float = 0.0  # the ω_n placed at (tune; raised for the rule)
    warnings: list[str] = field(default_factory=list)  # done, but the user must act
    supply_v: float | None = None  # the board's supply reading after the steps (v1.2)
    lines: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.connected and not self.refused and self.gains is not None

    @property
    def safe_max_wheel_speed_rad_s(self) -> float | None:
        """The speed limit the wheels carry with the loop's headroom (None: not identified)."""
        return None if self.comparison is None else self.comparison.safe_max_wheel_speed_rad_s


# --- the procedure -----------------------------------------------------------------------------
def _connect(link: Link, report: TuneReport, cfg: TuneConfig, emit: Callable[[str], None]) -> bool:
    backend = link.backend
    start = link.now()
    while backend.state is not LinkState.CONNECTED and link.now() - start < cfg.connect_timeout_s:
        link.tick()
    if backend.state is not LinkState.CONNECTED:
        report.refused = f"no handshake with the board: {backend.status().message}"
        return False
    report.connected = True
    info = backend.board_info
    if info is None or not info.extended or not info.minor_version:
        report.refused = (
            "the board speaks protocol v1.0: it cannot take gains (SET_GAINS is v1.1); update "
            "its firmware"
        )
        return False
    while backend.board_gains is None and link.now() - start < cfg.connect_timeout_s + 1.0:
        link.tick()
    if backend.board_gains is not None:
        report.board_gains = VelocityLoopGains(*backend.board_gains.gains)
        g = report.board_gains
        emit(f"gains in effect: kff {g.kff:.4f}, kp {g.kp:.4f}, ki {g.ki:.4f}")
    return True


def supply_reading(backend: SerialBackend) -> tuple[float, str]:
    """The loop duty at full PWM (``full_pwm_duty``) from the board's supply reading and the
    nominal it scales its duty to (protocol v1.2), and the line tune prints about it."""
    info = backend.board_info
    nominal_mv = None if info is None else info.supply_nominal_mv
    supply_v = backend.supply_v
    if not nominal_mv:
        return 1.0, (
            "supply: the board does not scale its duty to a measured supply, so the top speeds "
            "below are at the supply the steps ran at (a lower battery lowers them in proportion)"
        )
    nominal_v = nominal_mv / 1000.0
    if not supply_v:
        return 1.0, f"supply: not measured yet; top speeds as at the nominal {nominal_v:.2f} V"
    max_duty = full_pwm_duty(supply_v, nominal_v)
    if max_duty < 1.0:
        return max_duty, (
            f"supply {supply_v:.2f} V, below the {nominal_v:.2f} V the board scales its duty to: "
            f"full PWM at a loop duty of {max_duty:.3f}, so the top speeds below are at "
            f"{supply_v:.2f} V (a charged battery reaches up to those at {nominal_v:.2f} V)"
        )
    return 1.0, (
        f"supply {supply_v:.2f} V, the board scales its duty to {nominal_v:.2f} V: its loop "
        f"saturates before the PWM, so the top speeds below are those at {nominal_v:.2f} V"
    )


def run_tune(
    backend: SerialBackend,
    geometry: BaseGeometry,
    encoder: EncoderConfig,
    clock: Callable[[], float],
    sleep: Callable[[float], None],
    config: TuneConfig | None = None,
    emit: Callable[[str], None] = print,
    check_kp: float | None = None,
) -> TuneReport:
    """Identify, place, apply and verify (or, with ``check_kp``, measure the loop in effect).

    ``sleep(dt)`` lets the board run for dt (real time, or a simulator's step). The backend is
    left connected and open; the caller closes it.
    """
    cfg = TuneConfig() if config is None else config
    report = TuneReport()
    counts_per_rad = encoder.counts_per_wheel_rev / (2.0 * math.pi)
    link = Link(backend, encoder.counter_bits, counts_per_rad, clock, sleep, cfg.period_s)
    if not _connect(link, report, cfg, emit):
        return report
    base = "on blocks, one wheel at a time" if cfg.lifted else "on the floor, along each wheel"
    emit(f"identifying ({base}): open-loop steps at duty {', '.join(map(str, cfg.amplitudes))}")
    before = report.board_gains or VelocityLoopGains()
    try:
        if not link.set_gains(VelocityLoopGains(cfg.open_loop_kff, 0.0, 0.0), cfg.reply_timeout_s):
            report.refused = (
                f"the board did not confirm the open-loop gains ({backend.gains_state})"
            )
            return report
        report.wheels = identify(link, geometry, cfg, emit, cfg.wheels)
        plants = [w.plant for w in report.wheels if w.plant is not None]
        names = [f"wheel {w.wheel + 1}" for w in report.wheels]
        max_duty, supply_line = supply_reading(backend)
        emit(supply_line)
        report.supply_v = backend.supply_v
        report.comparison = compare_wheels(plants, names, cfg.speed_margin, max_duty)
        for line in report.comparison.lines():
            emit(line)
        if check_kp is not None:
            gains = before
            placement_text: list[str] = []
        else:
            try:
                placement = place_on_wheels(
                    plants, cfg.bandwidth_rad_s, cfg.damping, cfg.cascade_kp
                )
            except ValueError as exc:  # gains past what SET_GAINS carries
                raise IdentificationError(f"{exc}: lower --bandwidth") from exc
            gains = placement.gains
            report.meets_cascade = placement.meets_cascade
            report.natural_frequency_rad_s = placement.natural_frequency_rad_s
            placement_text = placement_lines(placement, names, cfg.bandwidth_rad_s)
            if not placement.meets_cascade:
                report.warnings += placement_text
        if not link.set_gains(gains, cfg.reply_timeout_s):
            report.refused = f"the board did not confirm the gains ({backend.gains_state})"
            return report
        report.gains = gains
        report.bandwidth_rad_s = min(closed_loop_bandwidth(pl, gains) for pl in plants)
        for result in report.wheels:
            assert result.plant is not None
            speed = cfg.verify_fraction * result.plant.gain_rad_s_per_duty
            pattern = excitation(geometry, result.wheel, cfg.lifted)
            result.verify = closed_loop_step(link, pattern, result.wheel, speed, cfg)
            closed_loop_step(link, pattern, result.wheel, -speed, cfg)  # and back
            wn, zeta = loop_poles(result.plant, gains)
            emit(
                f"wheel {result.wheel + 1}: closed loop ω_n {wn:.1f} rad/s, ζ {zeta:.2f}, "
                f"bandwidth {closed_loop_bandwidth(result.plant, gains):.1f} rad/s; step to "
                f"{speed:.1f} rad/s: {result.verify.line()}"
            )
    except IdentificationError as exc:
        report.refused = str(exc)
        link.stop_and_wait(cfg.stop_timeout_s)
        link.set_gains(before, cfg.reply_timeout_s)  # leave the board as it was
        return report
    finally:
        link.command = (0.0,) * p.N_WHEELS
        link.tick()
    g = report.gains
    assert g is not None
    limit = cascade_limit_kp(report.bandwidth_rad_s)
    if check_kp is None:
        emit(
            f"placed on the slowest wheel (ω_n {report.natural_frequency_rad_s:g} rad/s, ζ "
            f"{cfg.damping:g}): "
            f"kff {g.kff:.4f}, kp {g.kp:.4f}, ki {g.ki:.4f}; the slowest wheel loop's bandwidth "
            f"{report.bandwidth_rad_s:.1f} rad/s carries a pose loop K_p up to {limit:.1f} 1/s"
        )
        for line in placement_text:
            emit(line)
    else:
        verdict = "safe" if check_kp <= limit + 1e-9 else "NOT safe"
        emit(
            f"loop in effect (kff {g.kff:.4f}, kp {g.kp:.4f}, ki {g.ki:.4f}): bandwidth "
            f"{report.bandwidth_rad_s:.1f} rad/s; the controller's K_p {check_kp:g} is {verdict} "
            f"(at most {limit:.2f}: a third of it)"
            + ("" if verdict == "safe" else "; retune the board (tune) or lower kp")
        )
        if verdict != "safe":
            report.refused = f"K_p {check_kp:g} above {limit:.2f}"
    return report


# --- command line ------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="python -m omni_base.drivers.tune",
        description="Identify each wheel, place the board's velocity-loop gains, verify, save.",
    )
    ap.add_argument("--port", required=True, help="serial port, e.g. /dev/ttyACM0")
    ap.add_argument("--baudrate", type=int, default=115200)
    ap.add_argument("--ppr", type=int, default=300, help="encoder_ppr")
    ap.add_argument("--decoding-factor", type=int, default=4, choices=(1, 2, 4))
    ap.add_argument("--gear-ratio", type=float, default=1.0, help="motor revs per wheel rev")
    ap.add_argument("--counter-bits", type=int, default=32, choices=(16, 32))
    add_tool_options(ap)
    return ap


def add_tool_options(ap: argparse.ArgumentParser) -> None:
    """The options both entry points take (this module's and the ROS node's)."""
    ap.add_argument("--lifted", action="store_true", help="base on blocks: one wheel at a time")
    ap.add_argument("--amplitudes", default="0.2,0.3,0.4", help="open-loop step duties")
    ap.add_argument("--bandwidth", type=float, default=DEFAULT_BANDWIDTH_RAD_S, help="ω_n, rad/s")
    ap.add_argument("--damping", type=float, default=DEFAULT_DAMPING, help="ζ")
    ap.add_argument(
        "--save",
        metavar="FILE",
        help="merge the params snippet (gains, speed limit, bandwidth) into FILE",
    )
    ap.add_argument("--check", action="store_true", help="measure the loop in effect only")
    ap.add_argument(
        "--kp",
        type=float,
        default=None,
        help="the controller's largest K_p, which every wheel's loop must carry (cascade rule); "
        f"default: the --save file's controller kp, else {DEFAULT_CONTROLLER_KP:g}",
    )


def controller_kp(args: argparse.Namespace) -> float:
    """--kp, else the --save file's controller kp, else the controller's default."""
    if args.kp is not None:
        return float(args.kp)
    if args.save:
        kp = read_settings(args.save).controller_kp
        if kp is not None:
            return kp
    return DEFAULT_CONTROLLER_KP


def config_from_args(args: argparse.Namespace) -> TuneConfig:
    amplitudes = tuple(float(v) for v in str(args.amplitudes).split(","))
    return TuneConfig(
        amplitudes=amplitudes,
        lifted=bool(args.lifted),
        bandwidth_rad_s=float(args.bandwidth),
        damping=float(args.damping),
        cascade_kp=controller_kp(args),
    )


def speed_limits_in_effect(
    save: str | None, driver_parameter_rad_s: float | None = None
) -> dict[str, float]:
    """Where → ``max_wheel_speed_rad_s`` for the limits tune judges: the --save file's driver:
    and controller: sections (what the next launch runs with), the driver's parameter (the ROS
    node: what runs now) where it differs, else the parameters' default."""
    limits = dict(read_settings(save).speed_limits) if save else {}
    in_file = [v for where, v in limits.items() if where.startswith(f"{save} {DRIVER_SECTION}:")]
    if driver_parameter_rad_s is not None and [driver_parameter_rad_s] != in_file:
        limits[f"the driver's parameter {SPEED_KEY}"] = driver_parameter_rad_s
    if not limits:
        limits[f"{SPEED_KEY} (the driver's and controller's default)"] = (
            DEFAULT_MAX_WHEEL_SPEED_RAD_S
        )
    return limits


def run_and_report(
    backend: SerialBackend,
    geometry: BaseGeometry,
    encoder: EncoderConfig,
    config: TuneConfig,
    emit: Callable[[str], None],
    save: str | None = None,
    check_kp: float | None = None,
    speed_limits: Mapping[str, float] | None = None,
) -> int:
    """Run in real time, print the outcome and the snippet, save; the exit status.

    ``speed_limits`` (where → rad/s; default: ``speed_limits_in_effect(save)``) are judged
    against the safe limit the wheels carry, one warning each above it.
    """
    emit("tune: the wheels will turn" + ("" if config.lifted else "; give the base ~1 m of room"))
    try:
        limits = dict(speed_limits_in_effect(save) if speed_limits is None else speed_limits)
        report = run_tune(
            backend, geometry, encoder, time.monotonic, time.sleep, config, emit, check_kp
        )
    except ValueError as exc:  # a --save file that is not a params file
        emit(f"tune: {exc}")
        return EXIT_NO_BOARD
    finally:
        backend.close()
    return finish(report, emit, save, check_kp, limits)


def finish(
    report: TuneReport,
    emit: Callable[[str], None],
    save: str | None,
    check_kp: float | None,
    speed_limits: Mapping[str, float],
) -> int:
    """After the run: the warnings, the snippet, the save; the exit status."""
    if not report.connected:
        emit(f"tune: {report.refused}")
        return EXIT_NO_BOARD
    if report.refused and report.gains is None:
        emit(f"tune: refused: {report.refused}")
        return EXIT_NO_BOARD if "v1.0" in report.refused else EXIT_REFUSED
    assert report.comparison is not None and report.gains is not None
    warnings = list(report.warnings) + speed_limit_warnings(report.comparison, speed_limits)
    for line in warnings:
        emit(f"tune: warning: {line}")
    if check_kp is not None:
        return EXIT_OK if not report.refused else EXIT_REFUSED
    safe = report.comparison.safe_max_wheel_speed_rad_s
    try:
        speed = speed_limit_to_save(save, safe) if save else safe
    except ValueError as exc:
        emit(f"tune: not saved: {exc}")
        return EXIT_REFUSED
    emit("params (the next launch uses these):")
    for line in params_snippet(report.gains, report.bandwidth_rad_s, speed).splitlines():
        emit("  " + line)
    if save:
        try:
            save_params(save, report.gains, report.bandwidth_rad_s, speed)
        except (OSError, ValueError) as exc:
            emit(f"tune: not saved: {exc}")
            return EXIT_REFUSED
        kept = f" (the file's lower {speed:g} kept: it is safe too)" if speed < safe else ""
        emit(
            f"saved to {save}: driver: the gains and {SPEED_KEY} {speed:g}; controller: "
            f"wheel_loop_bandwidth_rad_s {report.bandwidth_rad_s:.1f} and {SPEED_KEY} "
            f"{speed:g}{kept}"
        )
    return EXIT_OK


def main(argv: Sequence[str] | None = None, emit: Callable[[str], None] = print) -> int:
    args = build_parser().parse_args(argv)
    try:
        encoder = EncoderConfig(args.ppr, args.decoding_factor, args.gear_ratio, args.counter_bits)
        config = config_from_args(args)
        backend = SerialBackend(
            SerialConfig(port=args.port, baudrate=args.baudrate, counter_bits=args.counter_bits)
        )
    except ValueError as exc:
        print(f"tune: {exc}", file=sys.stderr)
        return EXIT_NO_BOARD
    try:
        return run_and_report(
            backend,
            BaseGeometry(),
            encoder,
            config,
            emit,
            save=args.save,
            check_kp=config.cascade_kp if args.check else None,
        )
    except KeyboardInterrupt:  # Ctrl-C: the procedure zeroed the wheels, the port sent STOP
        emit("tune: interrupted; the board was told to stop, nothing saved")
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
