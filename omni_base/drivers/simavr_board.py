"""The real firmware as a board: the ELF a user flashes, run by simavr under our harness.

``firmware/sim/omni_base_sim`` (C on libsimavr) runs the ATmega2560 at 16 MHz with USART0 on a
pseudo-terminal and three modelled motors + encoders on the firmware's pins. ``SimavrBoard`` starts
it in lock-step mode and offers the surface the serial-driver tests use on ``BoardEmulator``:
``step(now_s)`` runs the chip up to that time, and the firmware's own state (targets, counters,
fault flags) is read from its RAM by symbol name, the motors' from the model.

For hardware in the loop from a shell run the harness itself in real time (README, "Hardware in
the loop with the real firmware"); this module is for tests and scripts that want simulated time.

The coupled twin (issue 15): the same firmware driving the dynamic base model of
``omni-base-sim --plant dynamic`` (``omni_base.sim.dynamics``, the one model) instead of the
harness's first-order motors. The harness reads the firmware's PWM duty, DIR and enable pins, this
module steps ``TerminalDrivenBase`` with them and hands the wheel angles back, which the harness
turns into encoder edges (docs/firmware-sim.md, "The coupled twin"). Start it

- from Python, in lock-step::

      from omni_base.drivers.simavr_board import SimavrBoard
      from omni_base.sim.plant_params import load_plant_config
      board = SimavrBoard(link, plant="dynamic", plant_config=load_plant_config("robot.yaml"))
      board.step(t_s)                  # firmware + model up to t_s (simulated)
      board.pose, board.wheel_speeds_rad_s, board.plant   # the model's truth

- from the command line, in real time (a serial port for ``driver:=hardware``)::

      python -m omni_base.drivers.simavr_board --plant dynamic --link /tmp/omni_base_board \
          [--plant-params robot.yaml] [--plant-param mass_kg=20 ...] [--plant-step-us 4000]

Without ``--plant dynamic`` (``plant="first-order"``) the harness keeps its built-in first-order
motors, the default.
"""

from __future__ import annotations

import argparse
import bisect
import contextlib
import os
import shutil
import signal
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Iterable
from dataclasses import dataclass
from decimal import Decimal, InvalidOperation
from pathlib import Path

from omni_base.drivers import protocol as p
from omni_base.drivers.emulator import ByteFaults
from omni_base.kinematics import BaseGeometry, Pose2D
from omni_base.sim.battery import Battery, BatteryConfig, battery_config_from_options
from omni_base.sim.dynamics import DynamicPlantConfig, wheel_index
from omni_base.sim.plant_params import PlantParameterError, load_plant_config
from omni_base.sim.simulation import IdealPlant
from omni_base.sim.terminal_driven import TerminalDrivenBase

REPO_ROOT = Path(__file__).resolve().parents[2]
HARNESS_ENV = "OMNI_BASE_SIM"  # path of the omni_base_sim binary
FIRMWARE_ENV = "OMNI_BASE_FIRMWARE"  # path of the firmware ELF
DEFAULT_HARNESS = REPO_ROOT / "firmware" / "sim" / "build" / "omni_base_sim"
DEFAULT_FIRMWARE = REPO_ROOT / "firmware" / "build" / "omni_base.elf"
FIRMWARE_16_BIT = REPO_ROOT / "firmware" / "build" / "counter16" / "omni_base.elf"
AVR_DATA_OFFSET = 0x800000  # avr-ld puts SRAM addresses at 0x800000 + address
AVR_EEPROM_OFFSET = 0x810000
US_PER_S = 1_000_000
# An ENCODER_REPORT frame (28 bytes) on USART0 at UBRR0 = 16 with U2X0: 10 bit periods (8N1) of
# 8 * (16 + 1) cycles per byte, as on silicon (the harness corrects simavr's 11, see
# docs/firmware-sim.md).
REPORT_LINE_TIME_S = 28 * 10 * 8 * (16 + 1) / 16e6

# The firmware's diagnostics global (firmware/src/avr/hal.h, FIRMWARE-DESIGN.md): field name and
# struct code, in order; AVR structs have no padding (81 bytes). The size is checked, so an ELF
# with another layout is refused with a clear message instead of being misread.
DIAG_SYMBOL = "omni_diag"
DIAG_MAGIC = 0x4F4D4E49
DIAG_FIELDS = (
    ("magic", "I"),
    ("control_ticks", "I"),
    ("tick_overruns", "I"),
    ("encoder_errors", "3I"),
    ("reports_sent", "I"),
    ("reports_dropped", "I"),
    ("status_sent", "I"),
    ("frames_dropped", "I"),
    ("rx_overflows", "I"),
    ("rx_errors", "I"),
    ("max_loop_us", "H"),
    ("reset_flags", "B"),
    ("state", "B"),
    ("boot_id", "I"),
    ("reset_counter", "I"),
    ("max_tick_us", "H"),
    ("max_poll_us", "H"),
    ("target_mrad_s", "3i"),
    ("faults", "H"),
    ("configured", "B"),
    ("supply_mv", "H"),
)
DIAG_FORMAT = "<" + "".join(code for _, code in DIAG_FIELDS)
COUNTS_SYMBOL = "counts"  # encoders.c: the live counters, u32 x 3 in the 32-bit build


def decode_diag(raw: bytes) -> dict[str, int | tuple[int, ...]]:
    """``omni_diag``'s bytes as a field -> value map (arrays as tuples)."""
    values = list(struct.unpack(DIAG_FORMAT, raw))
    out: dict[str, int | tuple[int, ...]] = {}
    for name, code in DIAG_FIELDS:
        n = int(code[:-1]) if len(code) > 1 else 1
        taken, values = values[:n], values[n:]
        out[name] = tuple(taken) if n > 1 else taken[0]
    return out


class SimavrUnavailableError(RuntimeError):
    """The harness or the firmware cannot be found or built here (the message says why)."""


@dataclass(frozen=True)
class Symbol:
    address: int  # data-space address (SRAM)
    size: int


def _elf_symbols(elf_path: str | os.PathLike[str]):
    """(name, value, size, type) of every symbol in an ELF32 little-endian file."""
    data = Path(elf_path).read_bytes()
    if data[:4] != b"\x7fELF" or data[4] != 1 or data[5] != 1:
        raise ValueError(f"{elf_path}: not a little-endian ELF32 file")
    shoff = struct.unpack_from("<I", data, 0x20)[0]
    shentsize, shnum = struct.unpack_from("<HH", data, 0x2E)
    sections = [struct.unpack_from("<10I", data, shoff + i * shentsize) for i in range(shnum)]
    for sh in sections:
        if sh[1] != 2:  # SHT_SYMTAB
            continue
        offset, size, link, entsize = sh[4], sh[5], sh[6], sh[9]
        strtab_offset = sections[link][4]
        for k in range(size // entsize):
            name_off, value, sym_size, info, _other, _shndx = struct.unpack_from(
                "<IIIBBH", data, offset + k * entsize
            )
            end = data.index(b"\0", strtab_offset + name_off)
            yield data[strtab_offset + name_off : end].decode(), value, sym_size, info & 0xF


def read_data_symbols(elf_path: str | os.PathLike[str]) -> dict[str, Symbol]:
    """Data objects of an AVR ELF by name, at their data-space (SRAM) address."""
    return {
        name: Symbol(value - AVR_DATA_OFFSET, size)
        for name, value, size, kind in _elf_symbols(elf_path)
        # STT_OBJECT in SRAM only (EEPROM variables sit at 0x810000)
        if kind == 1 and AVR_DATA_OFFSET <= value < AVR_EEPROM_OFFSET
    }


def read_code_symbols(elf_path: str | os.PathLike[str]) -> dict[str, Symbol]:
    """Functions of an AVR ELF by name, at their flash byte address."""
    return {
        name: Symbol(value, size)
        for name, value, size, kind in _elf_symbols(elf_path)
        if kind == 2 and value < AVR_DATA_OFFSET  # STT_FUNC
    }


def profile_by_function(
    profile_path: str | os.PathLike[str], elf_path: str | os.PathLike[str]
) -> list[tuple[str, int]]:
    """A harness --profile file summed per function, most cycles first. Aliases (one address,
    several names, e.g. ISR_ALIASOF) are reported as one, their names joined with " / "."""
    by_address: dict[int, tuple[int, list[str]]] = {}
    for name, sym in read_code_symbols(elf_path).items():
        size, names = by_address.setdefault(sym.address, (sym.size, []))
        names.append(name)
        by_address[sym.address] = (max(size, sym.size), names)
    functions = sorted(
        (address, size, " / ".join(sorted(names))) for address, (size, names) in by_address.items()
    )
    starts = [f[0] for f in functions]
    totals: dict[str, int] = {}
    for line in Path(profile_path).read_text().splitlines():
        address_hex, cycles = line.split()
        address = int(address_hex, 16)
        k = bisect.bisect_right(starts, address) - 1
        name = "?"
        if k >= 0 and address < functions[k][0] + max(functions[k][1], 2):
            name = functions[k][2]
        totals[name] = totals.get(name, 0) + int(cycles)
    return sorted(totals.items(), key=lambda item: -item[1])


def _tool(env: str, default: Path, what: str, make_args: tuple[str, ...] = ()) -> Path:
    path = Path((env and os.environ.get(env)) or default)
    if not path.is_file():
        directory = REPO_ROOT / "firmware" / ("sim" if "harness" in what else "")
        why = _MADE.get((directory.resolve(), make_args))
        raise SimavrUnavailableError(f"no {what} at {path} ({why or f'build it, or set {env}'})")
    return path


def locate_harness(build: bool = True) -> Path:
    """The omni_base_sim binary, (re)built once per process with ``make -C firmware/sim``."""
    if build and not os.environ.get(HARNESS_ENV):
        _make(REPO_ROOT / "firmware" / "sim", ("cc", "avr-gcc"), "/usr/include/simavr/sim_avr.h")
    return _tool(HARNESS_ENV, DEFAULT_HARNESS, "simavr harness")


def locate_firmware_variant(name: str, defines: str, build: bool = True) -> Path:
    """A firmware ELF built with other compile-time options (``make DEFINES=...``) into
    firmware/build/NAME/, e.g. ``("ppr600", "-DENCODER_PPR=600")`` for a finer encoder."""
    make_args = (f"BUILD=build/{name}", f"DEFINES={defines}")
    if build:
        _make(REPO_ROOT / "firmware", ("avr-gcc",), None, make_args)
    path = REPO_ROOT / "firmware" / "build" / name / "omni_base.elf"
    return _tool("", path, f"firmware ELF ({defines})", make_args)


def locate_firmware(build: bool = True, counter_bits: int = 32) -> Path:
    """The firmware ELF, (re)built once per process with ``make -C firmware``. The 16-bit-counter
    variant (``COUNTER_BITS=16``) is built beside it, in firmware/build/counter16/; the
    environment's OMNI_BASE_FIRMWARE names the default (32-bit) build only."""
    if counter_bits == 16:
        make_args = ("BUILD=build/counter16", "DEFINES=-DCOUNTER_BITS=16")
        if build:
            _make(REPO_ROOT / "firmware", ("avr-gcc",), None, make_args)
        return _tool("", FIRMWARE_16_BIT, "16-bit-counter firmware ELF", make_args)
    if counter_bits != 32:
        raise ValueError(f"the firmware has 16- or 32-bit counters, not {counter_bits}")
    if build and not os.environ.get(FIRMWARE_ENV):
        _make(REPO_ROOT / "firmware", ("avr-gcc",), None)
    return _tool(FIRMWARE_ENV, DEFAULT_FIRMWARE, "firmware ELF")


# (directory, make arguments) -> None (built) or why it could not be
_MADE: dict[tuple[Path, tuple[str, ...]], str | None] = {}


def _make(
    directory: Path, tools: Iterable[str], header: str | None, make_args: tuple[str, ...] = ()
) -> None:
    """make (a no-op when up to date) when the tools are here; a missing tool is not an error
    as long as an earlier build exists (``_tool`` then finds it)."""
    key = (directory, make_args)
    if key not in _MADE:
        missing = [t for t in ("make", *tools) if shutil.which(t) is None]
        if header is not None and not Path(header).is_file():
            missing.append(header)
        if not (directory / "Makefile").is_file():
            missing.append(f"{directory}/Makefile")
        if missing:
            _MADE[key] = f"cannot build {directory}: missing {', '.join(missing)}"
        else:
            result = subprocess.run(
                ["make", "-s", "-C", str(directory), *make_args],
                capture_output=True,
                text=True,
                check=False,
            )
            failed = f"make -C {directory} {' '.join(make_args)} failed:\n{result.stderr[-2000:]}"
            _MADE[key] = None if result.returncode == 0 else failed
    reason = _MADE[key]
    if reason is not None and reason.startswith("make "):
        raise SimavrUnavailableError(reason)


@dataclass
class ModelState:
    """One ``state`` line of the harness: the motors, the encoders and the CPU's accounting."""

    t_us: float
    cycles: int
    slept_cycles: int
    speeds_rad_s: tuple[float, ...]
    angles_rad: tuple[float, ...]
    edges: tuple[int, ...]
    duty: tuple[float, ...]
    direction: tuple[int, ...]
    enabled: tuple[int, ...]
    load_worst: float
    load_mean: float
    tx_bytes: int
    rx_bytes: int
    tx_dropped: int
    # the board's other inputs (firmware/sim/sim_inputs.c)
    estop_open: bool = False
    driver_fault: bool = False
    estop_cut_us: float | None = None  # last opening edge -> drive off; None: none measured
    supply_v: float = 12.0
    adc_conversions: int = 0
    # the IMU breakout (firmware/sim/sim_imu.c): its samples, the bursts read, the true yaw
    imu: bool = False
    imu_samples: int = 0
    imu_reads: int = 0
    imu_true_yaw_rad: float = 0.0
    imu_offset_rad_s: float = 0.0

    @classmethod
    def parse(cls, line: str) -> ModelState:
        fields = dict(item.split("=", 1) for item in line.split()[1:])

        def floats(key: str) -> tuple[float, ...]:
            return tuple(float(v) for v in fields[key].split(","))

        def ints(key: str) -> tuple[int, ...]:
            return tuple(int(v) for v in fields[key].split(","))

        return cls(
            t_us=float(fields["t_us"]),
            cycles=int(fields["cycles"]),
            slept_cycles=int(fields["slept"]),
            speeds_rad_s=floats("speed"),
            angles_rad=floats("angle"),
            edges=ints("edges"),
            duty=floats("duty"),
            direction=ints("dir"),
            enabled=ints("enabled"),
            load_worst=float(fields["load_worst"]),
            load_mean=float(fields["load_mean"]),
            tx_bytes=int(fields["tx_bytes"]),
            rx_bytes=int(fields["rx_bytes"]),
            tx_dropped=int(fields["tx_dropped"]),
            estop_open=fields.get("estop_open", "0") == "1",
            driver_fault=fields.get("driver_fault", "0") == "1",
            estop_cut_us=(
                None
                if float(fields.get("estop_cut_us", "-1")) < 0.0
                else float(fields["estop_cut_us"])
            ),
            supply_v=float(fields.get("supply_v", "12")),
            adc_conversions=int(fields.get("adc_conversions", "0")),
            imu=fields.get("imu", "0") == "1",
            imu_samples=int(fields.get("imu_samples", "0")),
            imu_reads=int(fields.get("imu_reads", "0")),
            imu_true_yaw_rad=float(fields.get("imu_true_yaw", "0")),
            imu_offset_rad_s=float(fields.get("imu_offset", "0")),
        )


PLANTS = ("first-order", "dynamic")
# The model's longest step: one control tick. New duties cut it short at once (within the
# harness's 100 us sample), so a longer step only spares line round trips (4x fewer than 1 ms:
# the scheduling waits of a busy machine) and the edges spread on a straight line inside it
# stay within 0.2 mrad of the model's curve (a·h²/8 at 70 rad/s²).
DEFAULT_PLANT_STEP_US = 4000
HARNESS_CLOCK_HZ = 16_000_000  # the simulated ATmega2560's clock: the harness counts its cycles


def harness_us_to_ns(text: str) -> int:
    """A time of the harness's channel (decimal microseconds, exact: its cycles are 1/16 us and
    its plant requests whole microseconds) as whole nanoseconds, exactly; refuses anything else."""
    try:
        value = Decimal(text) * 1000
    except InvalidOperation:
        raise ValueError(f"not a time in microseconds: {text!r}") from None
    if not value.is_finite() or value != value.to_integral_value():
        raise ValueError(f"time {text} us is not a whole number of nanoseconds")
    return int(value)


def harness_cycles_to_ns(cycles: int) -> int:
    """The harness's simulated time (CPU cycles) in nanoseconds, rounded down (a cycle is
    62.5 ns; the model's steps themselves always start and end on whole microseconds)."""
    return cycles * 1_000_000_000 // HARNESS_CLOCK_HZ


def _ns_text(t_ns: int) -> str:
    """Whole nanoseconds as exact decimal seconds (for messages)."""
    sign = "-" if t_ns < 0 else ""
    whole, fraction = divmod(abs(t_ns), 1_000_000_000)
    return f"{sign}{whole}.{fraction:09d}"


class TwinPlant:
    """The model's end of the harness's ``--external-plant`` channel (docs/firmware-sim.md).

    Answers each ``plant T_US H_US U1 U2 U3 EN`` line by stepping ``base`` (a
    ``TerminalDrivenBase``: ``omni_base.sim.dynamics`` driven at its motor terminals) and returns
    the ``angles`` line: the wheel angles at both ends of the step, then the wheel speeds. A
    request inside the current step (the firmware changed its duties there) takes that step back
    to its start and replays it up to the request with its own inputs first.

    Time is kept exactly, in whole nanoseconds (the harness's requests and step lengths are
    whole microseconds, the model's clock counts integer ns): a request meets the model's time
    to the nanosecond however long the twin runs, with no tolerance.

    ``stall_wheel`` stalls (or releases) a wheel of the model from the next request on: the
    model has already answered the current step, and the harness asks again at the latest at
    its end (one ``--plant-step-us``, 4 ms), sooner at the firmware's next duty change.

    ``body``: each answer is preceded by the body's motion over the step (``imu-body``: yaw and
    yaw rate, body-frame velocity at both ends) for the harness's IMU model (``--imu``), so the
    modelled gyro sees the model's true motion, slip included.
    """

    def __init__(self, base: TerminalDrivenBase, body: bool = False) -> None:
        self.base = base
        self.body = body
        self._stalls: dict[int, bool] = {}  # wheel index -> stalled, from the next request on
        self._snapshot: tuple | None = None
        self._step_start_ns = 0
        self._step_end_ns = 0
        self.requests = 0
        self.cuts = 0
        self._step_supply_v = base.supply_v
        self._supply_sent_v: float | None = None  # the supply the harness's ADC was last given

    def stall_wheel(self, index: int, stalled: bool = True) -> None:
        """Stall wheel ``index`` (0 = wheel 1) of the model, or release it, from the next
        request on (the time the model then is at; see the class)."""
        wheel_index(index, self.base.core.n)
        self._stalls[index] = bool(stalled)

    @property
    def step_snapshot(self) -> tuple:
        """The model as it was at the start of the current step (for views in between)."""
        if self._snapshot is None:
            raise ValueError("no step yet")
        return self._snapshot

    @property
    def step_start_ns(self) -> int:
        """Simulated time the current step began (its request), ns."""
        return self._step_start_ns

    @property
    def step_start_s(self) -> float:
        """Simulated time the current step began (its request), s."""
        return self._step_start_ns / 1e9

    def answer(self, line: str) -> str:
        """The answer line (no newline) to one request line."""
        fields = line.split()
        if len(fields) != 7 or fields[0] != "plant":
            raise ValueError(f"not a plant request: {line!r}")
        t_ns = harness_us_to_ns(fields[1])
        step_ns = harness_us_to_ns(fields[2])
        if step_ns <= 0:
            raise ValueError(f"plant request with a step of {fields[2]} us: expected > 0")
        duty = [float(v) for v in fields[3:6]]
        enabled = fields[6] != "0"
        base = self.base
        self.requests += 1
        if t_ns < self._step_start_ns:
            raise ValueError(
                f"plant request at {_ns_text(t_ns)} s, before the current step's start "
                f"{_ns_text(self._step_start_ns)} s"
            )
        if self._snapshot is not None and t_ns < self._step_end_ns:
            self.cuts += 1
            base.restore(self._snapshot)
            base.hold_ns(t_ns - self._step_start_ns)
        elif t_ns < base.t_ns:
            raise ValueError(
                f"plant request at {_ns_text(t_ns)} s, before the model's {_ns_text(base.t_ns)} s"
            )
        else:
            base.hold_ns(t_ns - base.t_ns)  # up to the request with the inputs as they were
        for index, stalled in self._stalls.items():  # from this request's time on
            base.stall_wheel(index, stalled)
        self._stalls.clear()
        core = base.core
        start = core.wheel_angles[0].tolist() + core.wheel_speeds[0].tolist()  # (fast floats)
        body0 = (float(core.pose[0][2]), *core.twist[0].tolist()) if self.body else None
        base.drive(duty, enabled, 0.0)
        self._step_supply_v = base.supply_v
        self._snapshot = base.save()
        self._step_start_ns, self._step_end_ns = t_ns, t_ns + step_ns
        base.hold_ns(step_ns)
        end = core.wheel_angles[0].tolist() + core.wheel_speeds[0].tolist()
        # angles at both ends, then speeds at both ends (the harness's cubic between them)
        values = start[:3] + end[:3] + start[3:] + end[3:]
        answer = "angles " + " ".join(map(repr, values))
        if body0 is not None:
            yaw1, (vx1, vy1, wz1) = float(core.pose[0][2]), core.twist[0].tolist()
            yaw0, vx0, vy0, wz0 = body0
            body = (yaw0, yaw1, wz0, wz1, vx0, vy0, vx1, vy1)
            answer = "imu-body " + " ".join(map(repr, body)) + "\n" + answer
        # The model's supply (a battery's terminal voltage over this step) for the board's ADC,
        # as an input command before the answer, whenever it moved by a millivolt.
        supply_v = self._step_supply_v
        if self._supply_sent_v is None or abs(supply_v - self._supply_sent_v) >= 1e-3:
            self._supply_sent_v = supply_v
            return f"supply {supply_v:.4f}\n{answer}"
        return answer


class SimavrBoard:
    """The firmware in simavr, in lock-step with the caller's clock (see the module docstring).

    ``plant="dynamic"`` couples it to ``omni_base.sim.dynamics`` (the twin), with
    ``plant_config`` (default: ``DynamicPlantConfig()``) and the model stepped every
    ``plant_step_us``; ``plant`` then is the ``TerminalDrivenBase``, and the pose, wheel speeds
    and angles are the model's.
    """

    def __init__(
        self,
        link_path: str | None = None,
        geometry: BaseGeometry | None = None,
        harness: str | os.PathLike[str] | None = None,
        firmware: str | os.PathLike[str] | None = None,
        reversed_motors: Iterable[int] = (),
        swapped_encoders: Iterable[int] = (),
        profile_path: str | os.PathLike[str] | None = None,
        reset_on_open: bool = False,
        eeprom_path: str | os.PathLike[str] | None = None,
        encoder_ppr: int | None = None,
        plant: str = "first-order",
        plant_config: DynamicPlantConfig | None = None,
        plant_step_us: int = DEFAULT_PLANT_STEP_US,
        battery: BatteryConfig | None = None,
        imu: bool = False,
    ) -> None:
        """``imu``: the board carries the IMU breakout (the harness's LSM6DSO model on the SPI
        pins, fed from the wheels' motion through ``geometry``); False: no part answers.

        ``battery`` (with ``plant="dynamic"``): the twin's supply is this battery (its
        voltage sags under the motors' current and falls with the charge drawn), and the board's
        ADC measures it; None: the model's fixed ``supply_voltage_v``.

        ``eeprom_path``: the file the chip's EEPROM is kept in across harness runs (None: the
        harness's default, ``link_path + ".eeprom"`` when linked; ``"-"``: none, a blank chip).
        ``encoder_ppr``: the modelled encoders' pulses per revolution (None: the harness's 300);
        the firmware must be built with the same ``ENCODER_PPR``. ``plant``: see the class."""
        if plant not in PLANTS:
            raise ValueError(f"plant must be one of {', '.join(PLANTS)}, got {plant!r}")
        if plant_config is not None and plant != "dynamic":
            raise ValueError("plant_config is for plant='dynamic'")
        if battery is not None and plant != "dynamic":
            raise ValueError("battery is for plant='dynamic' (the twin)")
        self.battery_config = battery
        harness = harness or locate_harness()
        firmware = firmware or locate_firmware()
        self.harness = Path(harness)
        self.firmware = Path(firmware)
        self.link_path = link_path
        self.geometry = geometry or BaseGeometry()
        self.reversed_motors = tuple(reversed_motors)
        self.swapped_encoders = tuple(swapped_encoders)
        self._symbols = read_data_symbols(self.firmware)
        expected = {DIAG_SYMBOL: (struct.calcsize(DIAG_FORMAT),), COUNTS_SYMBOL: (6, 12)}
        for name, sizes in expected.items():
            found = self._symbols.get(name)
            if found is None or found.size not in sizes:
                have = "missing" if found is None else f"{found.size} bytes"
                raise SimavrUnavailableError(
                    f"{self.firmware}: symbol {name!r} is {have}, this board reads "
                    f"{' or '.join(map(str, sizes))} bytes (layout in FIRMWARE-DESIGN.md)"
                )
        # The counters' width is the firmware's COUNTER_BITS (6 bytes: three u16).
        self.counter_bits = 16 if self._symbols[COUNTS_SYMBOL].size == 6 else 32
        self._counts_format = "<3H" if self.counter_bits == 16 else "<3I"
        args = [str(self.harness), "--lockstep"]
        if link_path:
            args += ["--link", link_path]
        for i in self.reversed_motors:
            args += ["--reverse-motor", str(i + 1)]
        for i in self.swapped_encoders:
            args += ["--swap-encoder", str(i + 1)]
        if profile_path is not None:
            args += ["--profile", str(profile_path)]
        if reset_on_open:  # an Arduino Mega's DTR auto-reset
            args.append("--reset-on-open")
        if eeprom_path is not None:
            args += ["--eeprom", str(eeprom_path)]
        if encoder_ppr is not None:
            args += ["--encoder-ppr", str(encoder_ppr)]
        if imu:
            args += [
                "--imu",
                "--wheel-radius-m",
                repr(float(self.geometry.wheel_radius_m)),
                "--base-radius-m",
                repr(float(self.geometry.base_radius_m)),
            ]
        self.encoder_ppr = encoder_ppr
        self.reset_on_open = reset_on_open
        self.eeprom_path = eeprom_path
        self.plant_kind = plant
        self.plant_step_us = plant_step_us
        self.plant: TerminalDrivenBase | None = None
        self._twin: TwinPlant | None = None
        if plant == "dynamic":
            self.plant = TerminalDrivenBase(
                self.geometry, plant_config, battery=None if battery is None else Battery(battery)
            )
            self._twin = TwinPlant(self.plant, body=imu)
            args += ["--external-plant", "--plant-step-us", str(int(plant_step_us))]
        args.append(str(self.firmware))
        self._proc = subprocess.Popen(
            args, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, bufsize=1
        )
        assert self._proc.stdout is not None
        self._slave_name = self._proc.stdout.readline().strip()
        if not self._slave_name:
            self._proc.wait(timeout=5)
            raise SimavrUnavailableError(f"{self.harness} exited with {self._proc.returncode}")
        self._faults = ByteFaults()
        self._t0_s: float | None = None
        self._sim_us = 0.0
        self._connected = True
        self.reboots = 0
        # The bodies' pose, integrated from the modelled wheel angles step by step (slip-free).
        self._body = IdealPlant(self.geometry)
        self._last_angles: tuple[float, ...] = (0.0, 0.0, 0.0)
        self.model = self._state()

    # --- harness channel -----------------------------------------------------------------------
    def _command(self, line: str) -> str:
        proc = self._proc
        if proc.poll() is not None:
            raise RuntimeError(f"omni_base_sim exited with {proc.returncode}")
        assert proc.stdin is not None and proc.stdout is not None
        proc.stdin.write(line + "\n")
        proc.stdin.flush()
        answer = proc.stdout.readline().strip()
        while self._twin is not None and answer.startswith("plant "):
            # the twin's model steps come before the command's own answer
            proc.stdin.write(self._twin.answer(answer) + "\n")
            proc.stdin.flush()
            answer = proc.stdout.readline().strip()
        if not answer or answer.startswith("error"):
            raise RuntimeError(f"omni_base_sim: {line!r} -> {answer or 'no answer'}")
        return answer

    def _state(self) -> ModelState:
        return ModelState.parse(self._command("state"))

    def peek(self, name: str) -> bytes:
        """The raw bytes of a firmware variable, by symbol name."""
        sym = self._symbols[name]
        return bytes.fromhex(self._command(f"peek {sym.address:x} {sym.size}").split()[1])

    def poke(self, name: str, raw: bytes) -> None:
        sym = self._symbols[name]
        if len(raw) != sym.size:
            raise ValueError(f"{name} is {sym.size} bytes, got {len(raw)}")
        self._command(f"poke {sym.address:x} {raw.hex()}")

    def diag(self) -> dict[str, int | tuple[int, ...]]:
        """The firmware's ``omni_diag`` now (as of its last main-loop pass)."""
        return decode_diag(self.peek(DIAG_SYMBOL))

    # --- the board surface the tests share with BoardEmulator ----------------------------------
    @property
    def port_path(self) -> str:
        return self.link_path or self._slave_name

    @property
    def pty_path(self) -> str:
        return self._slave_name

    @property
    def connected(self) -> bool:
        return self._connected

    @property
    def targets_rad_s(self) -> tuple[float, ...]:
        return tuple(v / p.MRAD_PER_RAD for v in self.diag()["target_mrad_s"])  # type: ignore[union-attr]

    @property
    def encoder_counts(self) -> tuple[int, ...]:
        return struct.unpack(self._counts_format, self.peek(COUNTS_SYMBOL))

    @property
    def fault_flags(self) -> p.Fault:
        return p.Fault(self.diag()["faults"])

    @property
    def configured(self) -> bool:
        return bool(self.diag()["configured"])

    @property
    def rx_errors(self) -> int:
        return int(self.diag()["rx_errors"])  # type: ignore[arg-type]

    @property
    def boot_id(self) -> int:
        return int(self.diag()["boot_id"])  # type: ignore[arg-type]

    @property
    def report_line_time_s(self) -> float:
        """How long an ENCODER_REPORT spends on the serial line after its counters were latched
        (the part of the transport delay a host cannot tell from the board clock)."""
        return REPORT_LINE_TIME_S

    @property
    def wheel_speeds_rad_s(self) -> tuple[float, ...]:
        """The modelled motors' speeds at the last step."""
        if self.plant is not None:
            return self._plant_now().wheel_speeds_rad_s
        return self.model.speeds_rad_s

    @property
    def wheel_angles_rad(self) -> tuple[float, ...]:
        """The modelled wheels' angles since power-up (continuous, not counted)."""
        if self.plant is not None:
            return self._plant_now().wheel_angles_rad
        return self.model.angles_rad

    @property
    def twin_step_start_s(self) -> float:
        """When the twin's model began its current step, on the clock of ``step``: the last
        change of the firmware's drive (duty, direction, enable) or step boundary."""
        if self._twin is None:
            raise ValueError("twin_step_start_s: not a twin (plant='dynamic')")
        return self._twin.step_start_s + (self._t0_s or 0.0)

    def _plant_now(self) -> TerminalDrivenBase:
        """The twin's model brought to the board's time (it may have stepped ahead of it: the
        harness asks for a whole step at once), on a copy so the twin itself is untouched."""
        assert self.plant is not None
        now_ns = harness_cycles_to_ns(self.model.cycles)
        if now_ns >= self.plant.t_ns:
            return self.plant
        view = TerminalDrivenBase(
            self.geometry,
            self.plant.config,
            battery=None if self.plant.battery is None else Battery(self.plant.battery.config),
        )
        assert self._twin is not None
        view.restore(self._twin.step_snapshot)
        view.hold_ns(now_ns - view.t_ns)
        return view

    @property
    def supply_v(self) -> float:
        """The supply the board's ADC sees now: the twin's (battery) voltage, or the harness's
        (``set_supply_voltage``, 12 V by default)."""
        if self.plant is not None:
            return self._plant_now().supply_v
        return self._state().supply_v

    @property
    def model_edges(self) -> tuple[int, ...]:
        """Edges the modelled encoders produced (what a lossless counter shows), unwrapped."""
        return self.model.edges

    @property
    def pose(self) -> Pose2D:
        """Where the base is: the twin's model, or (first-order motors) the slip-free body
        integrated from the modelled wheel angles."""
        if self.plant is not None:
            return self._plant_now().pose
        return self._body.pose

    def set_encoder_counts(self, counts: Iterable[int]) -> None:
        """Preset the firmware's counters (before any motion: the counter-wrap tests)."""
        mask = (1 << self.counter_bits) - 1
        self.poke(COUNTS_SYMBOL, struct.pack(self._counts_format, *(c & mask for c in counts)))

    def step(self, now_s: float) -> None:
        """Run the firmware and its motors up to ``now_s`` (the first call is its time 0)."""
        if self._t0_s is None:
            self._t0_s = now_s
        target_us = (now_s - self._t0_s) * US_PER_S
        if target_us > self._sim_us:
            self._command(f"run {target_us:.3f}")
            self._sim_us = target_us
        self._update_model()

    def _update_model(self) -> None:
        previous_us = self.model.t_us
        self.model = state = self._state()
        if self.plant is not None:
            return  # the twin's model has the true pose
        dt_s = (state.t_us - previous_us) / US_PER_S
        if dt_s > 0.0:
            speeds = [(a - b) / dt_s for a, b in zip(state.angles_rad, self._last_angles)]
            self._body.step(speeds, dt_s)
        self._last_angles = state.angles_rad

    def stall_wheel(self, index: int, stalled: bool = True) -> None:
        """Stall wheel ``index`` (0 = wheel 1), or release it: the harness's motor stands still,
        or on the twin the model holds that wheel at rest whatever its motor does, from the
        model's next step on (within one plant step, 4 ms; ``TwinPlant.stall_wheel``)."""
        if self._twin is not None:
            self._twin.stall_wheel(index, stalled)
            return
        wheel_index(index, 3)
        self._command(f"stall {index + 1} {int(stalled)}")

    # --- the board's other inputs (docs/firmware-sim.md, "E-stop, driver fault and supply") ---
    def open_estop_loop(self) -> None:
        """Open the wired e-stop loop (D10 goes high) now, at the board's present cycle."""
        self._command("estop open")
        self.model = self._state()

    def close_estop_loop(self) -> None:
        """Close the wired e-stop loop again (D10 to GND). The firmware stays stopped until the
        host clears it (a HELLO with the loop closed)."""
        self._command("estop closed")
        self.model = self._state()

    @property
    def estop_cut_latency_s(self) -> float | None:
        """Board time from the last opening of the loop to the drive going off (enable low or
        every duty zero, as the harness reads the pins), to the microsecond; None while the drive
        is still on (or no opening yet)."""
        us = self._state().estop_cut_us
        return None if us is None else us / US_PER_S

    def set_driver_fault(self, active: bool = True) -> None:
        """Pull the drivers' wired-OR fault output (D11) low (``active``) or release it."""
        self._command(f"driver-fault {int(active)}")

    def set_supply_voltage(self, volts: float) -> None:
        """The supply the board's divider measures (A0), from the next ADC conversion on."""
        self._command(f"supply {float(volts):.6f}")

    def set_imu_errors(
        self,
        offset_rad_s: float,
        scale_error: float = 0.0,
        walk_rad_s_rt_s: float = 0.0,
        noise_rad_s_rt_hz: float = 0.0,
        seed: int = 1,
    ) -> None:
        """The IMU model's zero-rate offset, scale error, offset random walk, rate noise density
        and noise seed (with ``imu=True``), from its next sample on."""
        self._command(
            f"imu-errors {offset_rad_s!r} {scale_error!r} {walk_rad_s_rt_s!r} "
            f"{noise_rad_s_rt_hz!r} {int(seed)}"
        )

    @property
    def faults(self) -> ByteFaults:
        """Byte faults on the line, per byte and direction (as ``BoardEmulator.faults``)."""
        return self._faults

    @faults.setter
    def faults(self, value: ByteFaults) -> None:
        self._command(f"faults {value.drop_tx} {value.garble_tx} {value.drop_rx} {value.garble_rx}")
        self._faults = value

    def reboot(self) -> None:
        """Reset the chip: the firmware starts again (counters and board time from 0)."""
        self._command("reset")
        self.reboots += 1

    def reboot_keeping_boot_id(self) -> None:
        """A reset with the EEPROM as it was before the current boot, as if the firmware's
        boot-counter write had been lost: it derives the previous boot id again."""
        self._command("reset same-boot")
        self.reboots += 1

    def vanish(self) -> None:
        """Pull the USB cable: the pty closes, the board keeps running."""
        self._command("unplug")
        self._connected = False

    def come_back(self) -> None:
        self._slave_name = self._command("replug").split()[1]
        self._connected = True

    def inject(self, data: bytes) -> None:
        """Raw bytes to the host (garbage, partial frames), as if the line had produced them."""
        if data:
            self._command(f"inject {data.hex()}")

    def feed(self, data: bytes) -> None:
        """Raw bytes to the firmware's UART, as if the host had sent them."""
        if data:
            self._command(f"feed {data.hex()}")

    def write_profile(self, path: str | os.PathLike[str]) -> None:
        """The awake cycles per instruction so far (needs ``profile_path``), see
        ``profile_by_function``."""
        self._command(f"profile {path}")

    def reset_load_figures(self) -> None:
        """Start the CPU-load figures (``model.load_worst``/``load_mean``) afresh from now."""
        self._command("load-reset")

    def stop_reading(self) -> None:
        """The board stops reading its input (the host's queue towards it fills up)."""
        self._command("deaf 1")

    def power_cycled(self) -> SimavrBoard:
        """Switch off and on a board that keeps nothing: a new, blank chip (RAM, EEPROM and
        counters as at the first power-up, hence the same boot id as that boot: a firmware whose
        boot-counter write was lost) on the same link; this one is closed."""
        return self._restart("-")

    def restarted(self) -> SimavrBoard:
        """Switch off and on the same board: the harness runs again with this chip's EEPROM
        (its reset counter goes on, so the boot id is a new one); this one is closed."""
        return self._restart(self.eeprom_path)

    def _restart(self, eeprom_path: str | os.PathLike[str] | None) -> SimavrBoard:
        self.close()
        return SimavrBoard(
            self.link_path,
            self.geometry,
            self.harness,
            self.firmware,
            self.reversed_motors,
            self.swapped_encoders,
            reset_on_open=self.reset_on_open,
            eeprom_path=eeprom_path,
            encoder_ppr=self.encoder_ppr,
            plant=self.plant_kind,
            plant_config=None if self.plant is None else self.plant.config,
            plant_step_us=self.plant_step_us,
            battery=self.battery_config,
        )

    def close(self) -> None:
        proc = self._proc
        if proc.poll() is None:
            try:
                self._command("quit")
                proc.wait(timeout=5)
            except (RuntimeError, OSError, subprocess.TimeoutExpired):
                proc.kill()
                proc.wait()
        for stream in (proc.stdin, proc.stdout):
            if stream is not None:
                stream.close()
        self._connected = False

    def __enter__(self) -> SimavrBoard:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()


def _twin_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m omni_base.drivers.simavr_board",
        description=__doc__.strip().splitlines()[0]
        + " Other options go to the harness (omni_base_sim --help, below).",
        add_help=False,
    )
    parser.add_argument("-h", "--help", action="store_true")
    parser.add_argument(
        "--plant",
        choices=PLANTS,
        default="first-order",
        help="first-order: the harness's own motor model (default); dynamic: the coupled twin, "
        "the firmware driving omni_base.sim.dynamics (the plant of omni-base-sim --plant dynamic)",
    )
    parser.add_argument(
        "--plant-params",
        metavar="FILE",
        help="YAML file of plant parameters (keys of config/dynamic_plant.yaml, SI units)",
    )
    parser.add_argument(
        "--plant-param",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="one plant parameter, after the file (repeatable), e.g. mass_kg=20",
    )
    parser.add_argument(
        "--battery",
        action="store_true",
        help="with --plant dynamic: the supply is a battery (3S lithium, 12.6 V full, 80 mOhm) "
        "whose voltage sags under the motors and falls with the charge drawn; the board's ADC "
        "measures it",
    )
    parser.add_argument(
        "--battery-param",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a battery parameter (repeatable): full_v, empty_v, capacity_ah, "
        "internal_resistance_ohm, initial_charge, idle_current_a",
    )
    parser.add_argument(
        "--plant-step-us",
        type=int,
        default=DEFAULT_PLANT_STEP_US,
        help="the model's step in us (a multiple of 100; default %(default)s)",
    )
    parser.add_argument(
        "--stall-wheel",
        type=int,
        action="append",
        default=[],
        metavar="I",
        help="wheel I (0..2) stalled from the start (repeatable); with --plant dynamic the model "
        "holds it at rest whatever its motor does, else the harness's motor stands still",
    )
    return parser


INPUT_COMMANDS = ("estop", "driver-fault", "supply")  # the harness's input commands


def _pass_input_commands(source, harness_stdin, lock: threading.Lock) -> None:
    """Lines typed on the twin's stdin (``estop open``, ``estop closed``, ``driver-fault 1``,
    ``supply 11.1``) to the harness, which takes them before its next model answer. Anything
    else is refused here: on that channel it would be read as the model's answer."""
    while True:
        try:
            line = source.readline()
        except OSError:  # a background job reading its terminal (SIGTTIN ignored): wait
            time.sleep(0.2)
            continue
        if not line:
            return  # the end of the input: no more commands
        words = line.split()
        if not words:
            continue
        if words[0] not in INPUT_COMMANDS:
            print(
                f"twin: not an input command: {line.strip()!r} (try: estop open, estop "
                "closed, driver-fault 1, supply 11.1)",
                file=sys.stderr,
                flush=True,
            )
            continue
        try:
            with lock:
                harness_stdin.write(" ".join(words) + "\n")
                harness_stdin.flush()
        except (BrokenPipeError, ValueError, OSError):
            return
        print(f"twin: {' '.join(words)}", file=sys.stderr, flush=True)


def run_twin_real_time(
    harness: Path,
    firmware: Path,
    harness_args: list[str],
    config: DynamicPlantConfig,
    step_us: int = DEFAULT_PLANT_STEP_US,
    geometry: BaseGeometry | None = None,
    stalled: Iterable[int] = (),
    battery: BatteryConfig | None = None,
) -> int:
    """The coupled twin in real time: the harness paces the firmware against the wall clock and
    this process answers its model steps until it exits (SIGINT/SIGTERM are passed on to it).
    ``stalled``: wheel indices (0 = wheel 1) the model holds at rest from the start."""
    base = TerminalDrivenBase(
        geometry or BaseGeometry(), config, battery=None if battery is None else Battery(battery)
    )
    for index in stalled:
        base.stall_wheel(index)
    twin = TwinPlant(base, body="--imu" in harness_args)
    args = [str(harness), *harness_args, "--external-plant", "--plant-step-us", str(step_us)]
    proc = subprocess.Popen(
        [*args, str(firmware)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, bufsize=1
    )
    assert proc.stdin is not None and proc.stdout is not None
    to_harness = threading.Lock()  # the model's answers and the typed commands share its stdin
    # In the background of a shell a read of the terminal would stop this process (SIGTTIN)
    # and with it the model the harness waits for: ignored, the read fails instead.
    if hasattr(signal, "SIGTTIN"):
        signal.signal(signal.SIGTTIN, signal.SIG_IGN)
    if sys.stdin is not None:
        threading.Thread(
            target=_pass_input_commands, args=(sys.stdin, proc.stdin, to_harness), daemon=True
        ).start()

    def pass_on(signum: int, _frame: object) -> None:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)

    # (a SIGINT the shell started us with ignored, a background job, stays ignored)
    wanted = [signal.SIGTERM]
    if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
        wanted.append(signal.SIGINT)
    previous = {sig: signal.signal(sig, pass_on) for sig in wanted}
    wall0 = time.monotonic()
    failed = False
    try:
        pty_line = proc.stdout.readline()
        if pty_line:
            print(pty_line.strip(), flush=True)
        for line in proc.stdout:
            if not line.startswith("plant "):
                print(line.rstrip("\n"), flush=True)
                continue
            try:
                answer = twin.answer(line)
            except ValueError as exc:  # a request the model cannot answer: stop, say why
                print(f"twin: {exc}", file=sys.stderr)
                failed = True
                break
            try:
                with to_harness:
                    proc.stdin.write(answer + "\n")
                    proc.stdin.flush()
            except (BrokenPipeError, ValueError):
                break
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        for stream in (proc.stdin, proc.stdout):
            with contextlib.suppress(BrokenPipeError):
                stream.close()
        rc = proc.wait()
    wall_s = time.monotonic() - wall0
    if failed:
        rc = rc or 1
    print(
        f"twin: {base.t_s:.1f} s simulated in {wall_s:.1f} s, {twin.requests} model steps "
        f"({twin.cuts} cut short by a duty change)",
        file=sys.stderr,
    )
    return rc


def main(argv: list[str] | None = None) -> int:
    """``python -m omni_base.drivers.simavr_board [--plant dynamic ...] [harness options]``: build
    what is missing, then run the harness on the firmware in real time (with the first-order
    plant it replaces this process; with the dynamic one this process is the model)."""
    parser = _twin_parser()
    options, rest = parser.parse_known_args(sys.argv[1:] if argv is None else argv)
    if options.help:
        print(parser.format_help())
    if options.plant == "dynamic" and "--lockstep" in rest:
        print(
            "--lockstep: from a shell the twin runs in real time; for lock-step use "
            "SimavrBoard(plant='dynamic') (this module's docstring)",
            file=sys.stderr,
        )
        return 2
    try:
        config = load_plant_config(options.plant_params, options.plant_param)
    except PlantParameterError as exc:
        print(f"plant parameters: {exc}", file=sys.stderr)
        return 2
    if options.plant != "dynamic" and (options.plant_params or options.plant_param):
        print("--plant-params/--plant-param need --plant dynamic", file=sys.stderr)
        return 2
    battery = None
    if options.battery or options.battery_param:
        if options.plant != "dynamic":
            print("--battery/--battery-param need --plant dynamic", file=sys.stderr)
            return 2
        try:
            battery = battery_config_from_options(options.battery_param)
        except ValueError as exc:
            print(f"battery: {exc}", file=sys.stderr)
            return 2
    if options.plant_step_us < 100 or options.plant_step_us % 100:
        print("--plant-step-us must be a multiple of 100 (us)", file=sys.stderr)
        return 2
    if any(not 0 <= i <= 2 for i in options.stall_wheel):
        print(f"--stall-wheel: a wheel index 0..2, got {options.stall_wheel}", file=sys.stderr)
        return 2
    if options.plant != "dynamic":  # the harness's own motors stall themselves
        rest += [arg for i in options.stall_wheel for arg in ("--stall-wheel", str(i))]
    try:
        harness, firmware = locate_harness(), locate_firmware()
    except SimavrUnavailableError as exc:
        print(f"cannot run the firmware board: {exc}", file=sys.stderr)
        return 2
    if options.help:
        return subprocess.call([str(harness), "--help"])
    if options.plant == "dynamic":
        return run_twin_real_time(
            harness,
            firmware,
            rest,
            config,
            options.plant_step_us,
            stalled=options.stall_wheel,
            battery=battery,
        )
    os.execv(harness, [str(harness), *rest, str(firmware)])
    return 0  # not reached


if __name__ == "__main__":
    sys.exit(main())
