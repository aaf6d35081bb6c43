"""``SimavrBoard``: the firmware in simavr, in lock-step with the caller's clock.

``firmware/sim/omni_base_sim`` (C on libsimavr) runs the ATmega2560 at 16 MHz with USART0 on a
pseudo-terminal and three modelled motors + encoders on the firmware's pins. ``SimavrBoard``
starts it in lock-step mode and offers the surface the serial-driver tests use on
``BoardEmulator``: ``step(now_s)`` runs the chip up to that time, and the firmware's own state
(targets, counters, fault flags) is read from its RAM by symbol name, the motors' from the model
(``ModelState``, one ``state`` line of the harness). With ``plant="dynamic"`` the model is the
coupled twin's (``omni_base.drivers.twin_plant``).
"""

from __future__ import annotations

import os
import struct
import subprocess
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from omni_base.drivers import protocol as p
from omni_base.drivers.emulator_config import ByteFaults
from omni_base.drivers.firmware_files import (
    COUNTS_SYMBOL,
    DIAG_FORMAT,
    DIAG_SYMBOL,
    REPORT_LINE_TIME_S,
    US_PER_S,
    SimavrUnavailableError,
    decode_diag,
    locate_firmware,
    locate_harness,
    read_data_symbols,
)
from omni_base.drivers.twin_plant import (
    DEFAULT_PLANT_STEP_US,
    PLANTS,
    TwinPlant,
    harness_cycles_to_ns,
)
from omni_base.kinematics import BaseGeometry, Pose2D
from omni_base.sim.battery import Battery, BatteryConfig
from omni_base.sim.dynamics import DynamicPlantConfig, wheel_index
from omni_base.sim.simulation import IdealPlant
from omni_base.sim.terminal_driven import TerminalDrivenBase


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
