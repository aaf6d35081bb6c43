"""Board emulator command line: ``python -m omni_base.drivers.emulator`` runs one
:class:`~omni_base.drivers.emulator_board.BoardEmulator` on a pseudo-terminal from a shell,
until SIGTERM or SIGINT (docs/hardware.md).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import signal
import sys
import threading
import time
from collections.abc import Iterator, Sequence

from omni_base.drivers.emulator_board import BoardEmulator
from omni_base.drivers.emulator_config import EMULATOR_MINOR, ByteFaults, EmulatorConfig
from omni_base.kinematics import BaseGeometry
from omni_base.odometry import EncoderConfig
from omni_base.sim.simulation import PlantConfig


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m omni_base.drivers.emulator",
        description="Emulate the omni_base motor board (protocol v1.1) on a pseudo-terminal.",
    )
    parser.add_argument("--link", help="also create this symlink to the pty (stable across vanish)")
    parser.add_argument("--counter-bits", type=int, default=32, choices=(16, 32))
    parser.add_argument("--ppr", type=int, default=300, help="encoder pulses per revolution")
    parser.add_argument("--decoding-factor", type=int, default=4, choices=(1, 2, 4))
    parser.add_argument("--gear-ratio", type=float, default=1.0)
    parser.add_argument("--wheel-radius", type=float, default=0.05, help="m")
    parser.add_argument("--base-radius", type=float, default=0.23, help="m")
    parser.add_argument("--time-constant", type=float, default=0.05, help="motor lag, s")
    parser.add_argument("--max-wheel-speed", type=float, default=30.0, help="rad/s")
    parser.add_argument("--noise", type=float, default=0.02, help="wheel speed ripple std, rad/s")
    parser.add_argument("--slip", type=float, default=0.01, help="slip std (fraction)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--drop", type=float, default=0.0, help="probability a sent byte is lost")
    parser.add_argument("--garble", type=float, default=0.0, help="probability a byte is garbled")
    parser.add_argument("--stall-wheel", type=int, choices=(0, 1, 2), help="block this wheel")
    parser.add_argument(
        "--reversed-motor",
        type=int,
        action="append",
        default=[],
        choices=(0, 1, 2),
        help="wiring fault: this wheel's motor turns backwards, its encoder following (repeatable)",
    )
    parser.add_argument(
        "--swapped-encoder",
        type=int,
        action="append",
        default=[],
        choices=(0, 1, 2),
        help="wiring fault: this wheel's encoder A/B swapped, counting against its motor "
        "(repeatable)",
    )
    parser.add_argument(
        "--baudrate", type=int, help="play a UART board at this baud rate (default: USB CDC)"
    )
    parser.add_argument(
        "--minor-version",
        type=int,
        default=EMULATOR_MINOR,
        choices=(0, 1),
        help="protocol minor version the board speaks (0: a v1.0 board)",
    )
    parser.add_argument(
        "--reboot-every", type=float, default=0.0, help="reboot period, s (0: never)"
    )
    parser.add_argument(
        "--vanish-every", type=float, default=0.0, help="unplug period, s (0: never)"
    )
    parser.add_argument("--vanish-for", type=float, default=1.0, help="how long unplugged, s")
    return parser


def config_from_args(args: argparse.Namespace) -> EmulatorConfig:
    encoder = EncoderConfig(args.ppr, args.decoding_factor, args.gear_ratio, args.counter_bits)
    plant = PlantConfig(
        motor_time_constant_s=args.time_constant,
        max_wheel_speed_rad_s=args.max_wheel_speed,
        encoder=encoder,
        wheel_speed_noise_std=args.noise,
        slip_std=args.slip,
        seed=args.seed,
    )
    geometry = BaseGeometry(wheel_radius_m=args.wheel_radius, base_radius_m=args.base_radius)
    return EmulatorConfig(
        geometry,
        plant,
        args.max_wheel_speed,
        seed=args.seed,
        baudrate=args.baudrate,
        minor_version=args.minor_version,
        reversed_motors=tuple(sorted(set(args.reversed_motor))),
        swapped_encoders=tuple(sorted(set(args.swapped_encoder))),
    )


@contextlib.contextmanager
def _stop_requests() -> Iterator[threading.Event]:
    """An event set by SIGTERM (what a supervisor sends) and by SIGINT (Ctrl-C). The handlers
    only set it, so a signal can never land inside the board's I/O; the loop ends and closes the
    board, which removes its link. A SIGINT that the shell started us with ignored (a background
    job) stays ignored, as POSIX programs do. Outside the main thread nothing is installed."""
    stop = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return
    wanted = [signal.SIGTERM]
    if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
        wanted.append(signal.SIGINT)
    previous = {s: signal.signal(s, lambda _signum, _frame: stop.set()) for s in wanted}
    try:
        yield stop
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def run(args: argparse.Namespace, out=sys.stdout, duration_s: float = math.inf) -> None:
    """Run until SIGINT or SIGTERM (or ``duration_s``), applying the scheduled faults."""
    with _stop_requests() as stop:
        _run(args, out, duration_s, stop)


def _run(args: argparse.Namespace, out, duration_s: float, stop: threading.Event) -> None:
    emulator = BoardEmulator(config_from_args(args), link_path=args.link)
    emulator.faults = ByteFaults(drop_tx=args.drop, garble_tx=args.garble)
    if args.stall_wheel is not None:
        emulator.stall_wheel(args.stall_wheel)
    print(emulator.pty_path, file=out, flush=True)
    if args.link:
        print(f"link: {args.link} -> {emulator.pty_path}", file=out, flush=True)
    start = time.monotonic()
    next_reboot = start + args.reboot_every if args.reboot_every > 0 else math.inf
    next_vanish = start + args.vanish_every if args.vanish_every > 0 else math.inf
    back_at = math.inf
    emulator.start()
    try:
        while (now := time.monotonic()) - start < duration_s and not stop.is_set():
            if now >= next_reboot:
                emulator.reboot()
                print(f"rebooted (boot id 0x{emulator.boot_id:08x})", file=out, flush=True)
                next_reboot += args.reboot_every
            if now >= next_vanish:
                emulator.vanish()
                print("vanished", file=out, flush=True)
                back_at, next_vanish = now + args.vanish_for, next_vanish + args.vanish_every
            if now >= back_at:
                emulator.come_back()
                print(f"back on {emulator.pty_path}", file=out, flush=True)
                back_at = math.inf
            stop.wait(0.01)
    finally:
        emulator.close()


def main(argv: Sequence[str] | None = None) -> int:
    run(build_parser().parse_args(argv))
    return 0


if __name__ == "__main__":
    sys.exit(main())
