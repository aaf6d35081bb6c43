"""Protocol v1 link budget (docs/serial-protocol.md §1): what fits on the line at a baud rate."""

from __future__ import annotations

import math

from omni_base.drivers.protocol_framing import CRC_SIZE, HEADER_SIZE, ProtocolError

# Link budget (§1): frame sizes on the wire, the STATUS rate a board sends (10/s periodic + 5/s
# in reply to the host's heartbeats) and the share of the line a direction may fill.
ENCODER_REPORT_FRAME_BYTES = HEADER_SIZE + 20 + CRC_SIZE
STATUS_FRAME_BYTES = HEADER_SIZE + 26 + CRC_SIZE
IMU_REPORT_FRAME_BYTES = HEADER_SIZE + 28 + CRC_SIZE
IMU_REPORTS_PER_S = 100  # v1.3: one IMU_REPORT every IMU_PERIOD_MS when the board has the part
IMU_PERIOD_MS = 10
SET_WHEEL_VELOCITIES_FRAME_BYTES = HEADER_SIZE + 12 + CRC_SIZE
HEARTBEAT_FRAME_BYTES = HEADER_SIZE + 4 + CRC_SIZE
BUDGET_STATUS_PER_S = 15
BUDGET_HEARTBEATS_PER_S = 5
LINK_UTILISATION = 0.9
BITS_PER_BYTE_8N1 = 10
MIN_REPORT_PERIOD_MS = 2


def link_bytes_per_s(baudrate: int) -> float:
    """Usable bytes/s of one direction at ``baudrate`` 8N1 (``LINK_UTILISATION`` of the line)."""
    return LINK_UTILISATION * baudrate / BITS_PER_BYTE_8N1


def min_report_period_ms(baudrate: int | None, imu: bool = False) -> int:
    """The shortest report period (whole ms) whose board → host traffic fits ``baudrate`` 8N1;
    None is a USB CDC-ACM board, limited only by ``MIN_REPORT_PERIOD_MS``. The board clamps
    the period asked for in HELLO to this; ``imu``: with the v1.3 IMU reports beside (a board
    with the part, minor 3 in effect)."""
    if baudrate is None:
        return MIN_REPORT_PERIOD_MS
    spare = link_bytes_per_s(baudrate) - BUDGET_STATUS_PER_S * STATUS_FRAME_BYTES
    if imu:
        spare -= IMU_REPORTS_PER_S * IMU_REPORT_FRAME_BYTES
    if spare <= ENCODER_REPORT_FRAME_BYTES * 1000 / 100:
        raise ProtocolError(f"{baudrate} baud cannot carry reports every 100 ms")
    return max(MIN_REPORT_PERIOD_MS, math.ceil(ENCODER_REPORT_FRAME_BYTES * 1000 / spare))


def max_command_rate_hz(baudrate: int) -> int:
    """The highest SET_WHEEL_VELOCITIES rate (whole Hz) that fits host → board at ``baudrate``
    8N1 next to the heartbeats."""
    spare = link_bytes_per_s(baudrate) - BUDGET_HEARTBEATS_PER_S * HEARTBEAT_FRAME_BYTES
    return math.floor(spare / SET_WHEEL_VELOCITIES_FRAME_BYTES)
