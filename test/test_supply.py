"""Supply sensing and compensation end to end: the firmware ELF in simavr with the supply fed
through the modelled divider into its ADC (firmware/sim/sim_inputs.c), the coupled twin with a
battery (omni_base/sim/battery.py), and the host in lock-step over a real pty.
"""

from __future__ import annotations

import math
from pathlib import Path
from statistics import fmean

import pytest
from jazzy_types import kit
from test_serial_driver import _OPEN_LOOPS, GEOMETRY, Loop, _close_loops, make_loop  # noqa: F401

from omni_base.drivers import protocol as p
from omni_base.drivers.base_driver import WARN, BaseDriver
from omni_base.drivers.firmware_files import SimavrUnavailableError, locate_firmware_variant
from omni_base.drivers.serial_backend import SerialBackend
from omni_base.drivers.serial_config import SerialConfig
from omni_base.drivers.simavr_harness import SimavrBoard
from omni_base.nodes.plumbing import conversions as cv
from omni_base.sim.battery import Battery, BatteryConfig
from omni_base.sim.dynamics import DynamicPlantConfig
from omni_base.velocity_loop import VelocityLoopGains

COMMAND = (10.0, 10.0, 10.0)


def twin_loop(
    tmp_path: Path,
    plant_config: DynamicPlantConfig | None = None,
    battery: BatteryConfig | None = None,
    gains: VelocityLoopGains | None = None,
    firmware: Path | None = None,
) -> Loop:
    try:
        board = SimavrBoard(
            str(tmp_path / "board"),
            GEOMETRY,
            firmware=firmware,
            plant="dynamic",
            plant_config=plant_config,
            battery=battery,
        )
    except SimavrUnavailableError as exc:
        pytest.skip(f"firmware board unavailable: {exc}")
    backend = SerialBackend(SerialConfig(port=board.port_path, velocity_gains=gains))
    loop = Loop(board, backend, BaseDriver(backend, GEOMETRY), kind="firmware")
    _OPEN_LOOPS.append(loop)
    return loop


def test_battery_state_follows_the_twins_battery_within_two_percent(tmp_path: Path) -> None:
    """BatteryState's voltage (the board's reading: filtered over 32 ms, carried by STATUS at
    least every 100 ms) against the twin's battery, wherever the load has been steady for that
    long; in between the twin's voltage sags and recovers by more than that."""
    # a pack that sags visibly: 0.4 ohm, and small, so the charge drawn shows too
    battery = BatteryConfig(internal_resistance_ohm=0.4, capacity_ah=0.05, initial_charge=0.9)
    lp = twin_loop(tmp_path, battery=battery)
    lp.connect()
    steady: list[tuple[float, float]] = []
    twin: list[float] = []

    def record(into: list[tuple[float, float]] | None):
        def compare(loop: Loop) -> None:
            twin.append(loop.board.supply_v)
            measured = loop.driver.supply_v
            if into is not None and measured is not None:
                msg = cv.build_battery_state(kit(), loop.t_s, measured, loop.driver.undervoltage)
                into.append((msg.voltage, loop.board.supply_v))

        return compare

    lp.run(0.2, None, record(None))
    lp.run(0.3, None, record(steady))  # standing: the open-circuit voltage
    for command in (COMMAND, (25.0, -25.0, 0.0)):
        lp.run(1.2, command, record(None))  # the start: a sag, an overshoot
        lp.run(0.6, command, record(steady))  # driving steadily
    assert len(steady) > 150
    worst = max(abs(m - t) / t for m, t in steady)
    assert worst < 0.02, worst
    assert max(twin) - min(twin) > 0.3  # the supply did sag: not a constant
    assert lp.board.plant.battery.charge_left < 0.9  # and charge was drawn


def test_undervoltage_stops_the_motors_and_the_driver_shows_it(tmp_path: Path) -> None:
    lp = make_loop(tmp_path, "firmware")
    lp.connect()
    lp.run(0.3, COMMAND)
    assert lp.board.targets_rad_s == COMMAND
    assert lp.driver.supply_v == pytest.approx(12.0, abs=0.04)
    lp.board.set_supply_voltage(9.4)  # below 9.9 V
    lp.run(0.4, COMMAND)
    assert lp.board.fault_flags & p.Fault.UNDERVOLTAGE
    assert lp.board.targets_rad_s == (0.0, 0.0, 0.0)
    assert not any(lp.board.model.enabled)
    diag = lp.driver.diagnostics(lp.t_s)
    assert diag.level == WARN and "UNDERVOLTAGE" in diag.message
    assert float(diag.values["supply_v"]) == pytest.approx(9.4, abs=0.04)
    msg = cv.build_battery_state(kit(), lp.t_s, lp.driver.supply_v, lp.driver.undervoltage)
    assert msg.power_supply_health == type(msg).POWER_SUPPLY_HEALTH_DEAD
    lp.board.set_supply_voltage(10.2)  # above the threshold, inside the 0.5 V hysteresis
    lp.run(0.4, COMMAND)
    assert lp.board.fault_flags & p.Fault.UNDERVOLTAGE
    lp.board.set_supply_voltage(10.6)
    lp.run(0.4, COMMAND)
    assert not lp.board.fault_flags & p.Fault.UNDERVOLTAGE
    assert lp.board.targets_rad_s == COMMAND  # the host's commands drive again
    assert any(lp.board.model.enabled)


# Feed-forward and proportional only: without an integrator the steady speed shows whether the
# duty follows the supply (with one, any supply reaches the target in the end).
P_ONLY = VelocityLoopGains(kff=0.0318, kp=0.05, ki=0.0)
SPEED_TOLERANCE = 0.015  # of the 12 V steady speed


def steady_speed(tmp_path: Path, supply_v: float, firmware: Path | None) -> float:
    directory = tmp_path / f"{supply_v}-{'plain' if firmware else 'compensated'}"
    directory.mkdir()
    lp = twin_loop(
        directory,
        DynamicPlantConfig(supply_voltage_v=supply_v),
        gains=P_ONLY,
        firmware=firmware,
    )
    lp.connect()
    assert lp.backend.gains_confirmed
    lp.run(1.5, COMMAND)  # settle
    speeds = []
    lp.run(0.5, COMMAND, lambda loop: speeds.append(fmean(loop.board.wheel_speeds_rad_s)))
    lp.close()
    _OPEN_LOOPS.remove(lp)
    return fmean(speeds)


@pytest.mark.slow
def test_duty_compensation_holds_the_steady_speed_from_11_to_13_volts(tmp_path: Path) -> None:
    (tmp_path / "c").mkdir()
    nominal = steady_speed(tmp_path / "c", 12.0, None)
    assert nominal == pytest.approx(10.0, rel=0.25)  # P only: below the target, but near
    for supply_v in (11.0, 13.0):
        w = steady_speed(tmp_path / "c", supply_v, None)
        assert abs(w - nominal) < SPEED_TOLERANCE * nominal, (supply_v, w, nominal)
    # The same firmware built without the supply measurement: the speed follows the supply.
    try:
        plain = locate_firmware_variant("nosupply", "-DSUPPLY_SENSE=0")
    except SimavrUnavailableError as exc:
        pytest.skip(f"no firmware variant: {exc}")
    (tmp_path / "u").mkdir()
    low, high = (steady_speed(tmp_path / "u", v, plain) for v in (11.0, 13.0))
    # 8.99 and 9.71 rad/s measured (7.6 % apart; the P term takes back half of the 17 %
    # the supply alone would make), where the compensated firmware holds 9.36-9.38
    assert high - low > 0.05 * nominal


# The wheel loop's plant gain as tune fits it and places the gains on: wheel speed per loop duty.
# Feed-forward only (tune's open-loop setting), so the loop duty is exactly kff x the target.
OPEN_LOOP = VelocityLoopGains(kff=0.05, kp=0.0, ki=0.0)
LOOP_GAIN_TOLERANCE = 0.01  # of the gain on a 12 V battery


def loop_gain(tmp_path: Path, open_circuit_v: float, firmware: Path | None) -> tuple[float, float]:
    """(steady wheel speed per loop duty, the lowest terminal voltage while driving) on a battery
    at ``open_circuit_v`` with the model's 80 mOhm: the supply sags under the start and the load."""
    directory = tmp_path / f"{open_circuit_v}-{'plain' if firmware else 'compensated'}"
    directory.mkdir()
    battery = BatteryConfig(full_v=open_circuit_v, empty_v=open_circuit_v - 3.0)
    lp = twin_loop(directory, battery=battery, gains=OPEN_LOOP, firmware=firmware)
    lp.connect()
    assert lp.backend.gains_confirmed
    supply: list[float] = []
    lp.run(1.2, COMMAND, lambda loop: supply.append(loop.board.supply_v))  # the start and settling
    speeds: list[float] = []
    lp.run(0.4, COMMAND, lambda loop: speeds.append(fmean(loop.board.wheel_speeds_rad_s)))
    assert lp.board.fault_flags == 0  # no UNDERVOLTAGE
    lp.close()
    _OPEN_LOOPS.remove(lp)
    return fmean(speeds) / (OPEN_LOOP.kff * COMMAND[0]), min(supply)


@pytest.mark.slow
def test_compensation_holds_the_wheel_loop_gain_on_a_sagging_battery_from_11_to_13_volts(
    tmp_path: Path,
) -> None:
    """The gains tune places at 12 V stay right when the battery is at 11 or 13 V: the loop's
    plant gain (speed per loop duty) is the 12 V one within 1 %; without the measurement it
    follows the supply (about 10 % lower at 11 V)."""
    (tmp_path / "c").mkdir()
    nominal, _ = loop_gain(tmp_path / "c", 12.0, None)
    for open_circuit_v in (11.0, 13.0):
        gain, lowest_v = loop_gain(tmp_path / "c", open_circuit_v, None)
        assert lowest_v < open_circuit_v - 0.1  # the battery did sag
        assert abs(gain / nominal - 1.0) < LOOP_GAIN_TOLERANCE, (open_circuit_v, gain, nominal)
    try:
        plain = locate_firmware_variant("nosupply", "-DSUPPLY_SENSE=0")
    except SimavrUnavailableError as exc:
        pytest.skip(f"no firmware variant: {exc}")
    (tmp_path / "u").mkdir()
    gain, _ = loop_gain(tmp_path / "u", 11.0, plain)
    assert gain / nominal - 1.0 < -0.05, (gain, nominal)


def _frames_until(lp: Loop, port, frames: p.FrameParser, duration_s: float) -> list[p.Frame]:
    got = []
    for _ in range(round(duration_s / 0.005)):
        lp.t_s += 0.005
        lp.board.step(lp.t_s)
        got += frames.feed(port.read(4096))
    return got


@pytest.mark.parametrize("minor", [None, 1, 2])
def test_v1_0_and_v1_1_hosts_see_the_layouts_they_know(tmp_path: Path, minor: int | None) -> None:
    """A host of each minor, written from its own version of the document: the 16/24/28-byte
    HELLO_ACK and the 26/26/28-byte STATUS, and motion either way."""
    serial = pytest.importorskip("serial")
    lp = make_loop(tmp_path, "firmware")
    port = serial.Serial(lp.board.port_path, 115200, timeout=0)
    try:
        frames = p.FrameParser()
        port.write(p.encode_message(p.Hello(1, 200, 10, minor), 0))
        got = _frames_until(lp, port, frames, 0.05)
        port.write(p.encode_message(p.SetWheelVelocities.from_rad_s(COMMAND), 1))
        port.write(p.encode_message(p.Heartbeat(0), 2))
        got += _frames_until(lp, port, frames, 0.15)
    finally:
        port.close()
    acks = [f for f in got if f.msg_type == p.MessageType.HELLO_ACK]
    statuses = [f for f in got if f.msg_type == p.MessageType.STATUS]
    assert [len(f.payload) for f in acks] == [{None: 16, 1: 24, 2: 28}[minor]]
    after_ack = [f for f in statuses if got.index(f) > got.index(acks[0])]
    assert after_ack and {len(f.payload) for f in after_ack} == {28 if minor == 2 else 26}
    last = p.decode_message(after_ack[-1])
    assert last.applied_speeds_mrad_s == (10000, 10000, 10000)
    if minor == 2:
        assert last.supply_v == pytest.approx(12.0, abs=0.04)
        ack = p.decode_message(acks[0])
        assert (ack.supply_nominal_mv, ack.undervoltage_mv) == (12000, 9900)


@pytest.mark.parametrize("protocol_minor", [0, 1])
def test_older_hosts_drive_the_v1_2_board_unchanged(tmp_path: Path, protocol_minor: int) -> None:
    lp = make_loop(tmp_path, "firmware")
    lp.backend = backend = SerialBackend(
        SerialConfig(port=lp.board.port_path, protocol_minor=protocol_minor)
    )
    lp.driver = BaseDriver(backend, GEOMETRY)
    lp.connect()
    assert backend.board_info.minor_version == (None if protocol_minor == 0 else 1)
    lp.run(0.3, COMMAND)
    assert lp.board.targets_rad_s == COMMAND
    assert lp.driver.supply_v is None  # not carried below v1.2
    assert math.isclose(fmean(lp.board.wheel_speeds_rad_s), 10.0, rel_tol=0.05)


def test_the_battery_sags_under_load_and_recovers(tmp_path: Path) -> None:
    """The model alone: terminal voltage = OCV − R·I, and the charge drawn lowers the OCV."""
    battery = Battery(BatteryConfig(internal_resistance_ohm=0.1, capacity_ah=1.0))
    assert battery.terminal_v((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 4.0, True) == 12.6
    v = battery.terminal_v((1.0, 1.0, 1.0), (0.0, 0.0, 0.0), 4.0, True)  # three stalled motors
    assert v == pytest.approx(12.6 / (1 + 0.1 * 3 / 4.0))  # 9 A less the sag
    assert battery.current_a == pytest.approx(3 * v / 4.0)
    battery.draw(1800.0)  # half an hour at that current: 5.9 Ah of 1 Ah, empty
    assert battery.charge_left == 0.0 and battery.open_circuit_v == 9.6
    free = Battery(BatteryConfig(internal_resistance_ohm=0.1))
    # running at the no-load speed the back EMF nearly cancels the drive: hardly any sag
    assert free.terminal_v((1.0,), (12.5,), 4.0, True) == pytest.approx(12.6, abs=0.01)
