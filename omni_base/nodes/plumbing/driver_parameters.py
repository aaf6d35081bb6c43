"""Parameters of the hardware ``driver`` node and how their values become driver configs (no rclpy).

Built on the shared table (``omni_base.nodes.plumbing.parameter_spec``): the driver declares
``SHARED_PARAMS + ODOMETRY_OUTPUT_PARAMS + HEADING_PARAMS + DRIVER_PARAMS``. Backend parameters
are namespaced (``serial.port``, ``daq.port_device``; nested under ``serial:``/``daq:`` in
YAML), and the backends' error messages name them.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from omni_base.drivers.base_driver import DriverConfig
from omni_base.drivers.daq_backend import DaqConfig, DaqConfigError
from omni_base.drivers.serial_config import SerialConfig
from omni_base.nodes.plumbing.heading_parameters import HEADING_PARAMS
from omni_base.nodes.plumbing.parameter_spec import (
    ODOMETRY_OUTPUT_PARAMS,
    SHARED_PARAMS,
    ParamSpec,
    encoder_from_values,
)
from omni_base.velocity_loop import GAIN_WIRE_SCALE, VelocityLoopGains

BACKENDS = ("serial", "daq")
# What the driver sends with nothing configured: D10 placed on the reference base (the dynamic
# model's 10 kg base, ω_n 12 rad/s, ζ 0.7; = omni_base.sim.dynamics.tuned_velocity_gains, tested),
# not the firmware's compiled-in gains, which suit an unloaded bench motor and leave that base in
# a limit cycle (docs/calibration-and-tuning.md, "Defaults").
VELOCITY_LOOP_DEFAULTS = VelocityLoopGains(kff=0.0318, kp=0.2575, ki=2.4871)
MAX_WIRE_GAIN = 65535 / GAIN_WIRE_SCALE

DRIVER_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "backend",
        "serial",
        "Motor hardware: serial (board, protocol v1) or daq (PIO-DA9 + 8255).",
        read_only=True,
        constraints="serial or daq",
    ),
    ParamSpec("rate_hz", 50.0, "Control/odometry timer rate (Hz).", 1.0, 1000.0, read_only=True),
    ParamSpec(
        "command_timeout_s",
        0.5,
        "Host watchdog: zero output when wheel_commands are older than this (s); 0 disables "
        "(serial only: the DA card has no watchdog of its own, so backend daq needs > 0).",
        0.0,
        10.0,
    ),
    ParamSpec(
        "max_wheel_speed_rad_s",
        30.0,
        "Wheel-speed limit (rad/s); all wheels scale by one factor (errata 8). Keep it equal to "
        "the controller's and within what the wheels reach (`tune --save` writes both).",
        0.01,
        1000.0,
    ),
    ParamSpec(
        "diagnostics_period_s", 1.0, "Period of /diagnostics (s).", 0.1, 60.0, read_only=True
    ),
    # --- serial backend
    ParamSpec("serial.port", "/dev/ttyUSB0", "Serial port or pyserial URL.", read_only=True),
    ParamSpec("serial.baudrate", 115200, "Baud rate (8N1).", 1200, 4_000_000, read_only=True),
    ParamSpec(
        "serial.board_watchdog_s",
        0.2,
        "Board watchdog asked for in HELLO: motors stop after this long without a command (s); "
        "at least 3 timer periods (3 / rate_hz).",
        0.02,
        2.0,
        read_only=True,
    ),
    ParamSpec(
        "serial.report_period_s",
        0.01,
        "Encoder report period asked for in HELLO (s).",
        0.002,
        0.1,
        read_only=True,
    ),
    ParamSpec(
        "serial.link_timeout_s",
        0.5,
        "No valid frame for this long → link lost, reconnect (s); at least 5 report periods.",
        0.05,
        10.0,
        read_only=True,
    ),
    ParamSpec(
        "serial.reconnect_max_s",
        0.5,
        "Longest back-off between reconnect attempts (s).",
        0.05,
        60.0,
        read_only=True,
    ),
    # --- the board's velocity loop (protocol v1.1 SET_GAINS; `ros2 run omni_base tune` fits them)
    ParamSpec(
        "serial.velocity_loop.set_gains",
        True,
        "Send the gains below to the board after every handshake (SET_GAINS, v1.1) and check "
        "its GAINS reply; false leaves the board's compiled-in gains.",
        read_only=True,
    ),
    ParamSpec(
        "serial.velocity_loop.kff",
        VELOCITY_LOOP_DEFAULTS.kff,
        "Board velocity loop: feed-forward, PWM duty per wheel rad/s (1/K of the wheel's plant).",
        0.0,
        MAX_WIRE_GAIN,
        read_only=True,
    ),
    ParamSpec(
        "serial.velocity_loop.kp",
        VELOCITY_LOOP_DEFAULTS.kp,
        "Board velocity loop: proportional gain, duty per rad/s of speed error.",
        0.0,
        MAX_WIRE_GAIN,
        read_only=True,
    ),
    ParamSpec(
        "serial.velocity_loop.ki",
        VELOCITY_LOOP_DEFAULTS.ki,
        "Board velocity loop: integral gain, duty per rad of accumulated speed error.",
        0.0,
        MAX_WIRE_GAIN,
        read_only=True,
    ),
    # --- DA-card backend
    ParamSpec("daq.port_device", "/dev/port", "Port-I/O device file.", read_only=True),
    ParamSpec(
        "daq.dac_base_address",
        0xD000,
        "I/O base address of the PIO-DA9.",
        0,
        0xFFFF,
        read_only=True,
    ),
    ParamSpec(
        "daq.dac_bits", 12, "DAC resolution.", 12, 14, read_only=True, constraints="12 or 14"
    ),
    ParamSpec(
        "daq.dac_channel_offsets",
        (0, 2, 4),
        "Register offset of each wheel's DAC channel (low byte; high byte at +1).",
        read_only=True,
        constraints="one per wheel",
    ),
    ParamSpec(
        "daq.volts_per_rad_s",
        (0.3, 0.3, 0.3),
        "Servo-driver gain per wheel (V per rad/s); gain × max_wheel_speed_rad_s + abs(offset) "
        "must stay within daq.output_limit_v.",
        read_only=True,
        constraints="one per wheel",
    ),
    ParamSpec(
        "daq.offset_v",
        (0.0, 0.0, 0.0),
        "Voltage at which each driver stands still (V).",
        read_only=True,
        constraints="one per wheel",
    ),
    ParamSpec(
        "daq.deadband_rad_s",
        0.05,
        "Speeds below this output the offset voltage (rad/s).",
        0.0,
        10.0,
        read_only=True,
    ),
    ParamSpec(
        "daq.full_scale_v",
        10.0,
        "The card's output range ±V (its jumper setting); sets the DAC step.",
        0.1,
        20.0,
        read_only=True,
    ),
    ParamSpec(
        "daq.output_limit_v",
        10.0,
        "Clamp ±V on every output (at most daq.full_scale_v).",
        0.1,
        20.0,
        read_only=True,
    ),
    ParamSpec(
        "daq.dio_base_address",
        0xD100,
        "I/O base address of the 8255 card.",
        0,
        0xFFFF,
        read_only=True,
    ),
    ParamSpec(
        "daq.counter_byte_offsets",
        (0, 1, 2, 4, 5, 6),
        "8255 port offsets of the counter bytes, wheel by wheel, least significant first "
        "(encoder_counter_bits/8 per wheel).",
        read_only=True,
        constraints="n_wheels × counter_bits/8 offsets",
    ),
    ParamSpec(
        "daq.dio_control_offsets",
        (3, 7),
        "8255 control registers written at start-up.",
        read_only=True,
    ),
    ParamSpec(
        "daq.dio_control_word",
        0x9B,
        "8255 control word (0x9B: mode 0, all ports input).",
        0,
        255,
        read_only=True,
    ),
    ParamSpec(
        "daq.latch_offset",
        -1,
        "Port that freezes the counters while read; -1: none.",
        -1,
        0xFFFF,
        read_only=True,
    ),
    ParamSpec("daq.latch_value", 0, "Value written to latch.", 0, 255, read_only=True),
    ParamSpec("daq.release_value", 255, "Value written to release.", 0, 255, read_only=True),
)

DRIVER_NODE_PARAMS: tuple[ParamSpec, ...] = (
    SHARED_PARAMS + ODOMETRY_OUTPUT_PARAMS + HEADING_PARAMS + DRIVER_PARAMS
)


def check_backend_values(values: Mapping[str, Any]) -> None:
    """The backend's config and the rules across parameters (ValueError naming them).

    Runs at start-up and on every live change (with the merged values), so e.g. raising
    ``max_wheel_speed_rad_s`` past what the DA card's output limit can express is refused.
    """
    backend = backend_from_values(values)
    driver = driver_config_from_values(values)
    period_s = 1.0 / float(values["rate_hz"])
    if backend == "serial":
        cfg = serial_config_from_values(values)
        if cfg.board_watchdog_s < 3.0 * period_s - 1e-9:
            raise ValueError(
                f"parameter 'serial.board_watchdog_s' ({cfg.board_watchdog_s} s) must be at least "
                f"3 timer periods (3 / rate_hz = {3.0 * period_s:.3f} s), or the board stops the "
                "motors between commands"
            )
        return
    cfg = daq_config_from_values(values)
    if driver.command_timeout_s <= 0.0:
        raise ValueError(
            "parameter 'command_timeout_s' must be > 0 with backend daq: the DA card has no "
            "watchdog of its own, the host watchdog is all that zeroes a stale output"
        )
    for i, (gain, offset) in enumerate(zip(cfg.volts_per_rad_s, cfg.offset_v)):
        volts = abs(gain) * driver.max_wheel_speed_rad_s + abs(offset)
        if volts > cfg.output_limit_v + 1e-9:
            raise ValueError(
                f"wheel {i + 1} at max_wheel_speed_rad_s={driver.max_wheel_speed_rad_s} needs "
                f"{volts:.3f} V (parameters 'daq.volts_per_rad_s' × 'max_wheel_speed_rad_s' + "
                f"|'daq.offset_v'|) but 'daq.output_limit_v' is {cfg.output_limit_v} V: lower the "
                "speed limit or check the gain"
            )


def backend_from_values(values: Mapping[str, Any]) -> str:
    backend = str(values["backend"])
    if backend not in BACKENDS:
        raise ValueError(f"parameter 'backend' must be one of {BACKENDS}, got {backend!r}")
    return backend


def driver_config_from_values(values: Mapping[str, Any]) -> DriverConfig:
    return DriverConfig(
        command_timeout_s=float(values["command_timeout_s"]),
        max_wheel_speed_rad_s=float(values["max_wheel_speed_rad_s"]),
        velocity_window_s=float(values["velocity_window_s"]),
    )


def serial_config_from_values(values: Mapping[str, Any]) -> SerialConfig:
    return SerialConfig(
        port=str(values["serial.port"]),
        baudrate=int(values["serial.baudrate"]),
        counter_bits=encoder_from_values(values).counter_bits,
        encoder_ppr=int(values["encoder_ppr"]),
        # Checked against a v1.1 board's HELLO_ACK (docs/serial-protocol.md §9).
        decoding_factor=encoder_from_values(values).decoding_factor,
        gear_ratio=encoder_from_values(values).gear_ratio,
        max_wheel_speed_rad_s=float(values["max_wheel_speed_rad_s"]),
        board_watchdog_s=float(values["serial.board_watchdog_s"]),
        report_period_s=float(values["serial.report_period_s"]),
        link_timeout_s=float(values["serial.link_timeout_s"]),
        reconnect_max_s=float(values["serial.reconnect_max_s"]),
        velocity_gains=velocity_gains_from_values(values),
    )


def velocity_gains_from_values(values: Mapping[str, Any]) -> VelocityLoopGains | None:
    """The board loop gains the driver sends, or None (``serial.velocity_loop.set_gains`` off)."""
    if not bool(values["serial.velocity_loop.set_gains"]):
        return None
    return VelocityLoopGains(
        kff=float(values["serial.velocity_loop.kff"]),
        kp=float(values["serial.velocity_loop.kp"]),
        ki=float(values["serial.velocity_loop.ki"]),
    )


def daq_config_from_values(values: Mapping[str, Any]) -> DaqConfig:
    bits = encoder_from_values(values).counter_bits
    if bits not in (16, 32):
        raise DaqConfigError(
            "the daq backend reads 16- or 32-bit counters: set encoder_counter_bits"
        )
    per_wheel = bits // 8
    offsets = tuple(int(v) for v in values["daq.counter_byte_offsets"])
    n = len(values["daq.dac_channel_offsets"])
    if len(offsets) != n * per_wheel:
        raise DaqConfigError(
            f"parameter 'daq.counter_byte_offsets' needs {n} wheels × {per_wheel} bytes "
            f"({bits}-bit counters) = {n * per_wheel} offsets, got {len(offsets)}"
        )
    return DaqConfig(
        port_device=str(values["daq.port_device"]),
        dac_base_address=int(values["daq.dac_base_address"]),
        dac_bits=int(values["daq.dac_bits"]),
        dac_channel_offsets=tuple(int(v) for v in values["daq.dac_channel_offsets"]),
        volts_per_rad_s=tuple(float(v) for v in values["daq.volts_per_rad_s"]),
        offset_v=tuple(float(v) for v in values["daq.offset_v"]),
        deadband_rad_s=float(values["daq.deadband_rad_s"]),
        full_scale_v=float(values["daq.full_scale_v"]),
        output_limit_v=float(values["daq.output_limit_v"]),
        dio_base_address=int(values["daq.dio_base_address"]),
        counter_byte_offsets=tuple(offsets[i * per_wheel : (i + 1) * per_wheel] for i in range(n)),
        dio_control_offsets=tuple(int(v) for v in values["daq.dio_control_offsets"]),
        dio_control_word=int(values["daq.dio_control_word"]),
        latch_offset=int(values["daq.latch_offset"]),
        latch_value=int(values["daq.latch_value"]),
        release_value=int(values["daq.release_value"]),
    )
