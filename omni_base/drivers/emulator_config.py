"""The board emulator's configuration: the emulated board (``EmulatorConfig``) and the byte faults
of its link (``ByteFaults``); the board itself is :mod:`omni_base.drivers.emulator_board`."""

from __future__ import annotations

from dataclasses import dataclass, field

from omni_base.drivers import protocol as p
from omni_base.drivers import protocol_link
from omni_base.kinematics import BaseGeometry
from omni_base.sim.simulation import PlantConfig

DEFAULT_GAINS_E4 = (333, 200, 5000)  # kff 0.0333, kp 0.02, ki 0.5 (the reference firmware's)
# The emulator speaks v1.1: it measures no supply (v1.2), so a v1.2 host gets min(2, 1) = 1.
EMULATOR_MINOR = 1


@dataclass(frozen=True)
class EmulatorConfig:
    """The emulated board. ``plant`` holds the motors and encoders (ppr, counter bits).

    ``baudrate`` None is a USB CDC-ACM board (any report period down to 2 ms); a UART board clamps
    the report period to ``protocol_link.min_report_period_ms(baudrate)``. ``minor_version`` 0
    plays a v1.0 board (a 6-byte HELLO and SET_GAINS are then rx errors). ``reversed_motors`` and
    ``swapped_encoders`` list wheel indices (0-based) wired wrongly, see the docstring of
    :mod:`omni_base.drivers.emulator_board`;
    ``geometry.wheel_signs`` models motors *mounted* reversed (a correct wiring the host's
    ``wheel_signs`` parameter describes).
    """

    geometry: BaseGeometry = field(default_factory=BaseGeometry)
    plant: PlantConfig = field(default_factory=PlantConfig)
    max_wheel_speed_rad_s: float = 30.0
    physics_dt_s: float = 0.002
    seed: int = 0
    baudrate: int | None = None
    minor_version: int = EMULATOR_MINOR
    gains_e4: tuple[int, int, int] = DEFAULT_GAINS_E4
    reversed_motors: tuple[int, ...] = ()
    swapped_encoders: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        for name in ("reversed_motors", "swapped_encoders"):
            wheels = tuple(int(i) for i in getattr(self, name))
            if any(not 0 <= i < p.N_WHEELS for i in wheels):
                raise ValueError(f"{name} must list wheel indices 0 … {p.N_WHEELS - 1}: {wheels}")
            object.__setattr__(self, name, wheels)
        if not 0 <= self.minor_version <= EMULATOR_MINOR:
            raise ValueError(f"minor_version must be 0 … {EMULATOR_MINOR}")

    @property
    def counter_bits(self) -> int:
        return self.plant.encoder.counter_bits

    @property
    def min_report_period_ms(self) -> int:
        return protocol_link.min_report_period_ms(self.baudrate)


@dataclass
class ByteFaults:
    """Probabilities per byte; applied independently to each direction."""

    drop_tx: float = 0.0  # board → host byte lost
    garble_tx: float = 0.0  # board → host byte replaced by a random one
    drop_rx: float = 0.0  # host → board
    garble_rx: float = 0.0
