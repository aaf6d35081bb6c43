"""The motor-board firmware's portable C modules, built with the host gcc and run on the shared
vectors (firmware/test, ``make -C firmware host-test``); and the AVR build against its budgets
where avr-gcc is installed.

Each test skips (with the reason) when its compiler is missing; a failing C check fails here with
the C test's own output.
"""

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FIRMWARE = ROOT / "firmware"
FLASH_BUDGET_BYTES = 32 * 1024
RAM_BUDGET_BYTES = 2 * 1024


def _make(build_dir: Path, *targets: str, timeout_s: float = 300.0) -> subprocess.CompletedProcess:
    env = dict(os.environ, ASAN_OPTIONS="detect_leaks=0", UBSAN_OPTIONS="print_stacktrace=1")
    return subprocess.run(
        ["make", "-C", str(FIRMWARE), f"BUILD={build_dir}", f"PYTHON={sys.executable}", *targets],
        capture_output=True,
        text=True,
        env=env,
        timeout=timeout_s,
        check=False,
    )


def _need(*tools: str) -> None:
    missing = [tool for tool in tools if shutil.which(tool) is None]
    if missing:
        pytest.skip(f"needs {', '.join(missing)} (not installed)")


# The default build, and one with every base-dependent option changed (the tests that compare
# with the example frames then check field by field).
OTHER_BASE = (
    "-DCOUNTER_BITS=16 -DGEAR_RATIO_MILLI=19200 -DENCODER_PPR=500 "
    "-DMAX_WHEEL_SPEED_MRAD_S=12000 -DDEFAULT_WATCHDOG_MS=500 -DDEFAULT_REPORT_PERIOD_MS=20"
)


@pytest.mark.parametrize("defines", ["", OTHER_BASE], ids=["default", "other-base"])
def test_portable_modules_pass_their_c_unit_tests(tmp_path, defines):
    _need("make", "gcc")
    result = _make(tmp_path, "host-test", f"DEFINES={defines}")
    report = f"--- stdout\n{result.stdout}\n--- stderr\n{result.stderr}"
    assert result.returncode == 0, f"firmware host tests failed\n{report}"
    summary = re.search(
        r"(\d+) tests, (\d+) checks, (\d+) failed checks, (\d+) failed tests", result.stdout
    )
    assert summary, f"no summary line from the C tests\n{report}"
    tests, checks, failed_checks, failed_tests = map(int, summary.groups())
    assert (failed_checks, failed_tests) == (0, 0), report
    assert tests >= 33 and checks > 10_000, report
    # Every test ran checks (the runner prints "ok <name> (<n> checks)").
    assert "no checks ran" not in result.stderr, report
    assert len(re.findall(r"^ok test_", result.stdout, re.MULTILINE)) == tests, report


def test_avr_build_fits_the_budgets(tmp_path):
    _need("make", "avr-gcc", "avr-size", "avr-objcopy")
    result = _make(tmp_path, "all")
    assert result.returncode == 0, f"AVR build failed\n{result.stdout}\n{result.stderr}"
    elf = tmp_path / "omni_base.elf"
    assert (tmp_path / "omni_base.hex").stat().st_size > 0
    sizes = (
        subprocess.run(
            ["avr-size", "--format=berkeley", str(elf)],
            capture_output=True,
            text=True,
            check=True,
        )
        .stdout.splitlines()[1]
        .split()
    )
    text, data, bss = (int(v) for v in sizes[:3])
    flash, ram = text + data, data + bss
    print(f"firmware: flash {flash} B of {FLASH_BUDGET_BYTES}, RAM {ram} B of {RAM_BUDGET_BYTES}")
    assert flash <= FLASH_BUDGET_BYTES, f"flash {flash} B over the {FLASH_BUDGET_BYTES} B budget"
    assert ram <= RAM_BUDGET_BYTES, f"RAM (data + bss) {ram} B over the {RAM_BUDGET_BYTES} B budget"


def test_arduino_sketch_is_the_same_firmware_flattened(tmp_path):
    """``make arduino-sketch`` makes a folder the Arduino IDE can build: one level, every
    include resolvable next to its file. Built here with avr-gcc as the IDE would (gnu11, LTO)."""
    _need("make", "avr-gcc")
    result = _make(tmp_path, "arduino-sketch")
    assert result.returncode == 0, f"{result.stdout}\n{result.stderr}"
    sketch = tmp_path / "omni_base_fw"
    assert (sketch / "omni_base_fw.ino").is_file()
    sources = sorted(str(p) for p in sketch.glob("*.c"))
    assert any(p.endswith("main.c") for p in sources)
    build = subprocess.run(
        [
            "avr-gcc",
            "-mmcu=atmega2560",
            "-DF_CPU=16000000L",
            "-Os",
            "-std=gnu11",
            "-flto",
            "-Wall",
            "-Werror",
            *sources,
            "-o",
            str(tmp_path / "sketch.elf"),
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert build.returncode == 0, build.stderr


@pytest.mark.parametrize(
    "defines",
    [
        "-DCOUNTER_BITS=16",
        "-DGEAR_RATIO_MILLI=19200 -DENCODER_INVERT_MASK=0x5 -DMOTOR_INVERT_MASK=0x2",
        "-DMAX_WHEEL_SPEED_MRAD_S=12000 -DDEFAULT_WATCHDOG_MS=500 -DDEFAULT_REPORT_PERIOD_MS=20",
        "-DDEBUG_HANG_TYPE=0x7E",
    ],
)
def test_avr_build_with_compile_time_options(tmp_path, defines):
    """The README's compile-time options build warning-free (-Werror) for the AVR."""
    _need("make", "avr-gcc", "avr-objcopy")
    result = _make(tmp_path, "all", f"DEFINES={defines}")
    assert result.returncode == 0, f"{defines}\n{result.stdout}\n{result.stderr}"


def test_no_circle_between_the_firmware_s_translation_units(tmp_path):
    """``make unit-cycles``: each unit compiled alone, its symbols read with avr-nm; a circle (two
    units using each other, directly or round a loop) fails with the symbols that tie it."""
    _need("make", "avr-gcc", "avr-nm")
    result = _make(tmp_path, "unit-cycles")
    report = f"{result.stdout}\n{result.stderr}"
    assert result.returncode == 0, report
    match = re.search(r"unit cycles: (\d+) \((\d+) units\)", result.stdout)
    assert match, report
    # 14 units: 7 portable, 7 in src/avr (the idle test moved inline into hal.h).
    assert int(match.group(1)) == 0 and int(match.group(2)) >= 14, report
