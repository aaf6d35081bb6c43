"""The driver's twist is timed by the board's clock, on a host that reads late at random.

A real-time board (the emulator's thread) reports every 10 ms over a real pty; the host waits for
its bytes, as a driver thread blocked in read does, and is then late by a random (seeded) amount,
in spells: calm (under 0.2 ms) and loaded (4 to 16 ms, for over a second). The host's mapping of
board time (the fastest report's offset, allowed to creep up with the clock drift allowance)
rises through a loaded spell and drops at the first calm read: a twist divided by differences of
mapped times would spike there by ω·drop/window. Timed by the board's latch instants it stays in
its quantization band at a constant wheel speed, which is what this asserts, for every sample.

The band: over a span T between two latches a counter moves within one count of ω·T, so a
wheel speed is within ``radians_per_count / T`` of ω; the board stamps each latch to the nearest
µs, so T is known to ±1 µs, which adds ``|ω| · 1 µs / T``. Here ppr 300 × 4 (quadrature) × gear
1 = 1200 counts per wheel revolution (5.236 mrad per count) and T = the 0.1 s window (ten report
periods): 0.0524 rad/s plus 0.25 mrad/s at 25 rad/s. The body twist's band follows through the
geometry's inverse (eq. 12), |Δv| ≤ Σ |column_j| · band_j.
"""

from __future__ import annotations

import itertools
import random
import select
import time
from pathlib import Path

import pytest

from omni_base.drivers import protocol as p
from omni_base.drivers.backend import LinkState
from omni_base.drivers.base_driver import BaseDriver, DriverConfig
from omni_base.drivers.board_clock import BoardClock
from omni_base.drivers.emulator_board import BoardEmulator
from omni_base.drivers.emulator_config import EmulatorConfig
from omni_base.drivers.serial_backend import SerialBackend
from omni_base.drivers.serial_config import SerialConfig
from omni_base.kinematics import BaseGeometry
from omni_base.odometry import EncoderConfig, OdometryEstimate, WheelOdometry
from omni_base.sim.simulation import PlantConfig

GEOMETRY = BaseGeometry()
ENCODER = EncoderConfig(ppr=300, decoding_factor=4, gear_ratio=1.0)
WINDOW_S = 0.1
REPORT_PERIOD_S = 0.01
STAMP_ERROR_S = 1e-6  # a span's two latch stamps, each rounded to the board's µs
# Whole mrad/s (what SET_WHEEL_VELOCITIES carries), under the 30 rad/s limit, all different.
WHEEL_SPEEDS_RAD_S = (25.0, -20.0, 15.0)
SEED = 20240613
# Late-read spells (s): calm, then loaded, alternating; each lasts a random time in its range.
CALM_DELAY_S, CALM_SPELL_S = (0.0, 0.0002), (0.4, 0.8)
LOADED_DELAY_S, LOADED_SPELL_S = (0.004, 0.016), (1.2, 2.0)
SPELLS = 5  # calm, loaded, calm, loaded, calm: two drops of the mapping's offset at least
SETTLE_S = 3 * WINDOW_S  # from the board's first STATUS at the commanded speeds
CONNECT_WITHIN_S = 20.0  # generous: a busy 2-core machine


def wheel_band_rad_s(omega_rad_s: float) -> float:
    """How far a windowed wheel speed may be from a constant ω (see the module docstring)."""
    span_s = WINDOW_S - STAMP_ERROR_S
    return (ENCODER.radians_per_count + abs(omega_rad_s) * STAMP_ERROR_S) / span_s


def twist_band() -> tuple[float, float, float]:
    bands = [wheel_band_rad_s(w) for w in WHEEL_SPEEDS_RAD_S]
    units = [[1.0 if i == j else 0.0 for i in range(3)] for j in range(3)]
    columns = [GEOMETRY.body_twist_from_wheels(u) for u in units]
    return tuple(sum(abs(c[axis]) * b for c, b in zip(columns, bands)) for axis in range(3))


def spell_plan(rng: random.Random) -> list[tuple[float, tuple[float, float]]]:
    """(duration_s, delay range) per spell, calm first."""
    plan = []
    for k in range(SPELLS):
        delays, lengths = (
            (CALM_DELAY_S, CALM_SPELL_S) if k % 2 == 0 else (LOADED_DELAY_S, LOADED_SPELL_S)
        )
        plan.append((rng.uniform(*lengths), delays))
    return plan


class LateReader:
    """The host: wait for the board's bytes, be late by a random delay, then run the driver."""

    def __init__(self, backend: SerialBackend, driver: BaseDriver, rng: random.Random) -> None:
        self.backend, self.driver, self.rng = backend, driver, rng
        self.delay_s: tuple[float, float] = CALM_DELAY_S
        self.samples: list[tuple[float, tuple[int, ...], int | None]] = []  # t_s, counts, µs
        self.estimates: list[OdometryEstimate] = []
        self.watchdog_seen = False
        # Every estimate the odometry makes, not only the last of each poll; and every sample.
        odometry_update = driver.odometry.update

        def update(t_s, raw_counts, latch_us=None):
            estimate = odometry_update(t_s, raw_counts, latch_us)
            self.samples.append((t_s, tuple(raw_counts), latch_us))
            self.estimates.append(estimate)
            return estimate

        driver.odometry.update = update  # type: ignore[method-assign]

    def step(self) -> None:
        port = self.backend._port  # the fd a driver thread would block on
        if port is not None:
            select.select([port.fileno()], [], [], 0.05)
        else:
            time.sleep(0.001)
        time.sleep(self.rng.uniform(*self.delay_s))
        now = time.monotonic()
        self.driver.set_wheel_command(WHEEL_SPEEDS_RAD_S, now)
        self.driver.update(now)
        status = self.backend.last_status
        if status is not None and status.fault_flags & p.Fault.WATCHDOG:
            self.watchdog_seen = True

    def run_until(self, condition, within_s: float, what: str) -> None:
        deadline = time.monotonic() + within_s
        while not condition():
            assert time.monotonic() < deadline, f"{what} not within {within_s} s"
            self.step()

    def run_for(self, duration_s: float) -> None:
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            self.step()


def host_timed_worst_error_rad_s(reader: LateReader, first: int) -> float:
    """The largest wheel-speed error the same samples give timed by their host stamps."""
    odometry = WheelOdometry(GEOMETRY, ENCODER, WINDOW_S)
    worst = 0.0
    for k, (t_s, counts, _latch_us) in enumerate(reader.samples):
        estimate = odometry.update(t_s, counts)
        if k >= first:
            errors = [abs(a - w) for a, w in zip(estimate.wheel_speeds_rad_s, WHEEL_SPEEDS_RAD_S)]
            worst = max(worst, *errors)
    return worst


@pytest.fixture
def board(tmp_path: Path):
    plant = PlantConfig(
        motor_time_constant_s=0.0,  # the wheels take a commanded speed at once and hold it
        encoder=ENCODER,
        wheel_speed_noise_std=0.0,
        slip_std=0.0,
    )
    with BoardEmulator(EmulatorConfig(GEOMETRY, plant), link_path=str(tmp_path / "board")) as em:
        em.start()
        yield em


def test_twist_at_a_constant_wheel_speed_stays_in_its_quantization_band_on_a_late_host(
    board: BoardEmulator,
) -> None:
    rng = random.Random(SEED)
    backend = SerialBackend(
        SerialConfig(
            port=board.port_path,
            report_period_s=REPORT_PERIOD_S,
            board_watchdog_s=2.0,  # a loaded spell must not stop the wheels
            link_timeout_s=5.0,
        )
    )
    driver = BaseDriver(
        backend,
        GEOMETRY,
        ENCODER,
        DriverConfig(command_timeout_s=0.0, max_wheel_speed_rad_s=30.0, velocity_window_s=WINDOW_S),
    )
    reader = LateReader(backend, driver, rng)
    applied = tuple(p.rad_s_to_mrad_s(w) for w in WHEEL_SPEEDS_RAD_S)
    try:
        reader.run_until(lambda: backend.state is LinkState.CONNECTED, CONNECT_WITHIN_S, "connect")
        reader.run_until(
            lambda: (
                backend.last_status is not None
                and tuple(backend.last_status.applied_speeds_mrad_s) == applied
            ),
            CONNECT_WITHIN_S,
            "the board applying the speeds",
        )
        reader.run_for(SETTLE_S)
        first = len(reader.estimates)
        for duration_s, delays in spell_plan(rng):
            reader.delay_s = delays
            reader.run_for(duration_s)
        status = backend.status()
    finally:
        driver.close()

    assert status.state is LinkState.CONNECTED and status.reboots == 0, status.message
    assert not reader.watchdog_seen, "the board's watchdog stopped the wheels: not constant"
    checked = reader.estimates[first:]
    span_s = reader.samples[-1][0] - reader.samples[first][0]
    assert len(checked) >= 0.9 * span_s / REPORT_PERIOD_S  # nearly every report was checked
    bands = [wheel_band_rad_s(w) for w in WHEEL_SPEEDS_RAD_S]
    worst = [
        max(abs(e.wheel_speeds_rad_s[j] - w) for e in checked)
        for j, w in enumerate(WHEEL_SPEEDS_RAD_S)
    ]
    assert all(x <= b for x, b in zip(worst, bands)), f"wheel speed errors {worst}, bands {bands}"
    true_twist = GEOMETRY.body_twist_from_wheels(WHEEL_SPEEDS_RAD_S)
    tband = twist_band()
    for e in checked:
        errors = [abs(a - b) for a, b in zip(e.body_twist, true_twist)]
        assert all(x <= b + 1e-12 for x, b in zip(errors, tband)), (e, errors, tband)

    # What the same samples give timed by their host stamps (the mapping's drops): printed, for
    # the report; the verdict above does not depend on how busy the machine was.
    print(
        f"{len(checked)} samples: worst wheel-speed error {max(worst):.4f} rad/s (band "
        f"{min(bands):.4f}); timed by host stamps {host_timed_worst_error_rad_s(reader, first):.4f}"
    )


def test_the_board_clock_gives_latch_times_as_integer_us_across_its_u32_wrap() -> None:
    """The board's µs counter wraps every 71.6 min; the latch times the twist is timed by run on
    as one integer timeline through it, and the host stamps follow by the fastest report."""
    clock = BoardClock(drift_allowance=5e-4)
    board_us = [2**32 - 15_000, 2**32 - 5_000, 5_000, 15_000, 25_000]
    delays_s = [0.004, 0.001, 0.003, 0.002, 0.001]
    stamps, latches = [], []
    for k, (raw, delay) in enumerate(zip(board_us, delays_s)):
        stamps.append(clock.host_time(raw, 100.0 + 0.01 * k + delay))
        latches.append(clock.last_board_us)
    assert [b - a for a, b in itertools.pairwise(latches)] == [10_000] * 4
    assert all(isinstance(t, int) for t in latches)
    assert stamps[-1] == pytest.approx(100.0 + 0.04 + 0.001, abs=1e-9)
