"""board_check: the first thing to run on a newly wired base (no ROS needed).

    python -m omni_base.drivers.board_check --port /dev/ttyACM0 [--interactive]

Jogs each wheel slowly in turn (1 rad/s for 1 s: lift the base or give it room), reads the
encoders, and prints what to fix and which ``wheel_signs`` to set; see
``omni_base/drivers/wiring_check.py`` for what it can and cannot know. ``--interactive`` asks you
which way each rim turned (the only way to tell a reversed motor from a reversed encoder, and to
get ``wheel_signs``) and offers a one-revolution test; ``--rim f,b,f`` gives those answers up front.
Exit status: 0 all good, 1 problems found, 2 no handshake, 130 on Ctrl-C (after the STOP).
``ros2 run omni_base board_check`` is the same check reading the driver's parameters.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

from omni_base.drivers.serial_backend import SerialBackend
from omni_base.drivers.serial_config import SerialConfig
from omni_base.drivers.wiring_check import CheckConfig, CheckReport, Rim, run_check
from omni_base.odometry import EncoderConfig

EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports a program Ctrl-C stopped


def check_serial_config(
    port: str, baudrate: int, counter_bits: int, port_source: str = "parameter 'serial.port'"
) -> SerialConfig:
    """The backend settings for a check: the encoder chain is the check's finding, not a reason
    to refuse the handshake, so ppr / decoding factor / gear ratio are not checked by it.
    ``port_source`` names the port as the user gave it (the node's parameter, or ``--port``)."""
    return SerialConfig(
        port=port, baudrate=baudrate, counter_bits=counter_bits, port_source=port_source
    )


# The options the ROS node takes as well (its advice says "--interactive, or --rim
# f,b,…"), each the same as one of its parameters; given, an option wins over the parameter.
NODE_OPTIONS = {
    "port": "serial.port",
    "speed": "board_check.speed_rad_s",
    "hold": "board_check.hold_s",
    "interactive": "board_check.interactive",
    "rim": "board_check.rim",
    "turn_test": "board_check.turn_test",
}


def add_check_options(ap: argparse.ArgumentParser, port_required: bool) -> None:
    """The options both forms share (the defaults are the parameters' defaults)."""
    ap.add_argument("--port", required=port_required, help="serial port, e.g. /dev/ttyACM0")
    ap.add_argument("--speed", type=float, default=None, help="jog speed, wheel rad/s (1.0)")
    ap.add_argument("--hold", type=float, default=None, help="jog length, s (1.0)")
    ap.add_argument("--interactive", action="store_true", help="ask which way each rim turned")
    ap.add_argument("--rim", help="the rim directions seen, one per wheel: f, b or ? (e.g. f,b,f)")
    ap.add_argument(
        "--turn-test", action="store_true", help="with --interactive: one-revolution test per wheel"
    )


def node_options(argv: Sequence[str], epilog: str = "") -> dict[str, Any]:
    """The ROS node's command-line options as parameter values (only those given)."""
    ap = argparse.ArgumentParser(
        prog="ros2 run omni_base board_check",
        description="The bring-up check with the driver's parameters; each option is the same "
        "as the parameter after it in --help's list (e.g. --rim = -p board_check.rim:=...).",
        epilog=epilog,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_check_options(ap, port_required=False)
    given = vars(ap.parse_args(list(argv)))
    return {NODE_OPTIONS[k]: v for k, v in given.items() if v is not None and v is not False}


def parse_rim_answers(text: str) -> tuple[Rim, ...]:
    """``"f,b,?"`` → one Rim per wheel."""
    answers = tuple(Rim.parse(word) for word in text.split(","))
    if len(answers) != 3:
        raise ValueError(f"--rim needs three answers (f, b or ?), got {text!r}")
    return answers


def ask(prompt_in: Callable[[str], str] = input, out=sys.stdout):
    """Observers that put the question to a person on the terminal."""

    def rim(_wheel: int, question: str) -> Rim:
        return Rim.parse(prompt_in(question + " "))

    def turn(_wheel: int, question: str) -> bool | None:
        answer = Rim.parse(prompt_in(question + " "))
        return None if answer is Rim.UNKNOWN else answer is Rim.FORWARD

    return rim, turn


def run_and_report(
    backend: SerialBackend,
    encoder: EncoderConfig,
    config: CheckConfig,
    configured_wheel_signs: Sequence[int],
    interactive: bool,
    rim_answers: Sequence[Rim] | None,
    turn_test: bool,
    emit: Callable[[str], None],
    prompt_in: Callable[[str], str] = input,
) -> CheckReport:
    """Run the check in real time and emit its report line by line (CLI and node share this)."""
    rim_observer = turn_observer = None
    if interactive:
        rim_observer, turn_observer = ask(prompt_in)
    if rim_answers is not None:
        answers = tuple(rim_answers)
        rim_observer = lambda wheel, _question: answers[wheel]  # noqa: E731
    if not turn_test:
        turn_observer = None
    emit("board_check: each wheel turns slowly in turn; keep hands clear")
    try:
        report = run_check(
            backend,
            encoder,
            time.monotonic,
            time.sleep,
            config,
            rim_observer=rim_observer,
            turn_observer=turn_observer,
            configured_wheel_signs=configured_wheel_signs,
        )
    finally:
        backend.close()
    for line in report.lines():
        emit(line)
    return report


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="python -m omni_base.drivers.board_check",
        description="Jog each wheel, read its encoder, and say what to set (bring-up check).",
    )
    add_check_options(ap, port_required=True)
    ap.add_argument("--baudrate", type=int, default=115200)
    ap.add_argument("--ppr", type=int, default=300, help="encoder_ppr")
    ap.add_argument("--decoding-factor", type=int, default=4, choices=(1, 2, 4))
    ap.add_argument("--gear-ratio", type=float, default=1.0, help="motor revs per wheel rev")
    ap.add_argument("--counter-bits", type=int, default=32, choices=(16, 32))
    ap.add_argument("--wheel-signs", default="1,1,1", help="the configured wheel_signs")
    ap.add_argument("--coast", type=float, default=0.5, help="pause after each jog, s")
    return ap


def main(
    argv: Sequence[str] | None = None,
    prompt_in: Callable[[str], str] = input,
    emit: Callable[[str], None] = print,
) -> int:
    args = build_parser().parse_args(argv)
    try:
        encoder = EncoderConfig(args.ppr, args.decoding_factor, args.gear_ratio, args.counter_bits)
        signs = tuple(int(s) for s in args.wheel_signs.split(","))
        rim = parse_rim_answers(args.rim) if args.rim else None
        speed = 1.0 if args.speed is None else args.speed
        hold = 1.0 if args.hold is None else args.hold
        config = CheckConfig.for_jog(speed, hold, args.coast)
        backend = SerialBackend(
            check_serial_config(args.port, args.baudrate, args.counter_bits, "--port")
        )
    except ValueError as exc:
        print(f"board_check: {exc}", file=sys.stderr)
        return 2
    try:
        report = run_and_report(
            backend,
            encoder,
            config,
            signs,
            args.interactive,
            rim,
            args.turn_test and args.interactive,
            emit,
            prompt_in,
        )
    except KeyboardInterrupt:  # Ctrl-C: run_and_report has closed the port, sending STOP
        emit("board_check: interrupted; the board was told to stop")
        return EXIT_INTERRUPTED
    if not report.connected:
        return 2
    return 0 if report.ok else 1


if __name__ == "__main__":
    sys.exit(main())
