"""Where the firmware ELF and the simavr harness are (built on demand with make), and what the
ELF says: its data and code symbols, the firmware's diagnostics block, a profile by function.

``locate_firmware`` / ``locate_harness`` / ``locate_firmware_variant`` (re)build once per process
when the tools are here, and otherwise take an earlier build; ``SimavrUnavailableError`` says
what is missing. The environment's OMNI_BASE_FIRMWARE and OMNI_BASE_SIM name other builds.
"""

from __future__ import annotations

import bisect
import os
import shutil
import struct
import subprocess
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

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
