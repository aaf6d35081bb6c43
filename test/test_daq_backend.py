"""DA-card backend at register level: an ordinary file stands in for /dev/port.

The only test double in the driver tests: a PIO-DA9 and an 8255 cannot exist here. Every assertion
is on exact bytes at exact I/O port offsets of that file.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from omni_base.drivers.backend import LinkState
from omni_base.drivers.base_driver import BaseDriver
from omni_base.drivers.daq_backend import (
    DaqBackend,
    DaqConfig,
    DaqConfigError,
    DaqDeviceError,
    speed_to_volts,
    volts_to_code,
)
from omni_base.kinematics import BaseGeometry
from omni_base.odometry import CounterUnwrapper, EncoderConfig

PORT_SPACE = 0x10000  # the x86 I/O port space is 64 KiB


@pytest.fixture
def port_file(tmp_path: Path) -> Path:
    path = tmp_path / "port"
    path.write_bytes(bytes(PORT_SPACE))
    return path


def peek(path: Path, address: int, n: int) -> bytes:
    with path.open("rb") as f:
        f.seek(address)
        return f.read(n)


def poke(path: Path, address: int, data: bytes) -> None:
    with path.open("r+b") as f:
        f.seek(address)
        f.write(data)


def test_open_writes_8255_control_words_and_zero_volts(port_file: Path) -> None:
    backend = DaqBackend(DaqConfig(port_device=str(port_file)))
    backend.open()
    assert peek(port_file, 0xD103, 1) == b"\x9b"
    assert peek(port_file, 0xD107, 1) == b"\x9b"
    # 12-bit offset binary: 0 V is code 0x800 on every channel, low byte first.
    assert peek(port_file, 0xD000, 6) == bytes.fromhex("0008 0008 0008")
    assert backend.status().state is LinkState.CONNECTED
    backend.close()


def test_speeds_become_exact_12_bit_codes_at_the_channel_offsets(port_file: Path) -> None:
    backend = DaqBackend(DaqConfig(port_device=str(port_file), volts_per_rad_s=0.5))
    backend.open()
    # 0.5 V per rad/s; LSB = 20 V / 4096 = 4.8828 mV.
    backend.write_wheel_speeds((2.0, -4.0, 0.01), now_s=0.0)
    # +1 V → 0x800 + 205 = 0x8CD; −2 V → 0x800 − 410 = 0x666; 0.01 rad/s is in the deadband → 0 V.
    assert peek(port_file, 0xD000, 6) == bytes.fromhex("cd08 6606 0008")
    backend.write_wheel_speeds((30.0, -30.0, float("nan")), now_s=0.0)
    # ±15 V clamps to the ±10 V range: 0xFFF (full scale − 1 LSB) and 0x000; NaN → 0 V.
    assert peek(port_file, 0xD000, 6) == bytes.fromhex("ff0f 0000 0008")
    backend.close()
    assert peek(port_file, 0xD000, 6) == bytes.fromhex("0008 0008 0008")  # close leaves 0 V


def test_14_bit_codes_gain_offset_and_custom_offsets(port_file: Path) -> None:
    cfg = DaqConfig(
        port_device=str(port_file),
        dac_base_address=0x300,
        dac_bits=14,
        dac_channel_offsets=(8, 4, 0),
        volts_per_rad_s=(1.0, 0.25, 2.0),
        offset_v=(0.1, 0.0, -0.05),
        deadband_rad_s=0.0,
    )
    backend = DaqBackend(cfg)
    backend.open()
    backend.write_wheel_speeds((0.9, -8.0, 1.0), now_s=0.0)
    # LSB = 20/16384 V. 1.0 V → 8192 + 819 = 0x2333; −2.0 V → 8192 − 1638 = 0x199A;
    # 1.95 V → 8192 + round(1597.44) = 9789 = 0x263D.
    assert peek(port_file, 0x308, 2) == bytes.fromhex("3323")
    assert peek(port_file, 0x304, 2) == bytes.fromhex("9a19")
    assert peek(port_file, 0x300, 2) == bytes.fromhex("3d26")
    backend.close()


def test_output_limit_clamps_without_changing_the_dac_step(port_file: Path) -> None:
    # A ±10 V card whose servo drivers take ±5 V: the step stays 20 V / 4096, the clamp is 5 V.
    cfg = DaqConfig(
        port_device=str(port_file), volts_per_rad_s=0.5, full_scale_v=10.0, output_limit_v=5.0
    )
    backend = DaqBackend(cfg)
    backend.open()
    backend.write_wheel_speeds((2.0, 15.0, -15.0), now_s=0.0)
    # +1 V → 0x8CD as without a clamp; ±7.5 V → ±5 V = ±1024 LSB: 0xC00 and 0x400.
    assert peek(port_file, 0xD000, 6) == bytes.fromhex("cd08 000c 0004")
    backend.close()


def test_a_5_volt_card_has_half_the_step(port_file: Path) -> None:
    cfg = DaqConfig(
        port_device=str(port_file), volts_per_rad_s=0.5, full_scale_v=5.0, output_limit_v=5.0
    )
    backend = DaqBackend(cfg)
    backend.open()
    backend.write_wheel_speeds((2.0, 5.0, -20.0), now_s=0.0)
    # LSB = 10 V / 4096: +1 V → 0x800 + 410 = 0x99A; +2.5 V → 0xC00; −10 V clamps to −5 V → 0x000.
    assert peek(port_file, 0xD000, 6) == bytes.fromhex("9a09 000c 0000")
    backend.close()


def test_scaling_functions() -> None:
    assert speed_to_volts(0.04, 0.5, 0.2, 0.05, 10.0) == pytest.approx(0.2, abs=1e-12)
    assert speed_to_volts(-0.06, 0.5, 0.2, 0.05, 10.0) == pytest.approx(0.17, abs=1e-12)
    assert volts_to_code(-10.0, 12, 10.0) == 0
    assert volts_to_code(10.0, 14, 10.0) == 0x3FFF
    assert volts_to_code(0.0, 14, 10.0) == 0x2000


def test_counters_are_read_lsb_first_from_the_8255_ports(port_file: Path) -> None:
    backend = DaqBackend(DaqConfig(port_device=str(port_file)))
    backend.open()
    # Default map: wheel 1 = ports A,B of 8255 #1; wheel 2 = C of #1 + A of #2; wheel 3 = B,C of #2.
    poke(port_file, 0xD100, b"\x34\x12\xcd")
    poke(port_file, 0xD104, b"\xab\xff\xff")
    samples = backend.poll(now_s=1.25)
    assert len(samples) == 1
    assert samples[0].t_s == 1.25
    assert samples[0].raw_counts == (0x1234, 0xABCD, 0xFFFF)
    assert backend.counter_bits == 16
    backend.close()


@pytest.mark.parametrize(
    ("before", "after"), [(0x12FF, 0x1300), (0x00FF_FFFF, 0x0100_0000), (0x1_FFFF, 0x2_0000)]
)
def test_a_carry_between_unlatched_byte_reads_is_not_torn(
    tmp_path: Path, before: int, after: int
) -> None:
    port_file = tmp_path / "port"
    port_file.write_bytes(bytes(PORT_SPACE))
    wide = after > 0xFFFF or before > 0xFFFF
    offsets = ((0, 1, 2, 4), (5, 6, 8, 9), (10, 12, 13, 14)) if wide else ((0, 1), (2, 4), (5, 6))
    backend = DaqBackend(
        DaqConfig(port_device=str(port_file), counter_byte_offsets=offsets, latch_offset=-1)
    )
    backend.open()
    width = len(offsets[0])

    def set_wheel1(value: int) -> None:
        for o, b in zip(offsets[0], value.to_bytes(width, "little")):
            poke(port_file, 0xD100 + o, bytes([b]))

    set_wheel1(before)
    real_read = backend._read
    reads = []

    def counter_ticks_after_the_first_low_byte_read(address: int, parameter: str) -> int:
        value = real_read(address, parameter)
        reads.append(address)
        if address == 0xD100 and reads.count(0xD100) == 1:
            set_wheel1(after)  # the encoder moves one count between two byte reads
        return value

    backend._read = counter_ticks_after_the_first_low_byte_read
    counts = backend.poll(0.0)[0].raw_counts
    assert counts[0] == after  # not 0x13FF / 0x1200 (±256 counts: a jump in the odometry)
    assert backend.status().details["torn_reads"] == "1"
    backend._read = real_read
    assert backend.poll(0.01)[0].raw_counts[0] == after
    backend.close()


def test_32_bit_counters_with_latch_and_wraparound(port_file: Path) -> None:
    cfg = DaqConfig(
        port_device=str(port_file),
        counter_byte_offsets=((0, 1, 2, 4), (5, 6, 8, 9), (10, 12, 13, 14)),
        dio_control_offsets=(3, 7, 11, 15),
        dio_control_word=0x92,
        latch_offset=16,
        latch_value=0x00,
        release_value=0x01,
    )
    backend = DaqBackend(cfg)
    backend.open()
    assert [peek(port_file, 0xD100 + o, 1) for o in (3, 7, 11, 15)] == [b"\x92"] * 4
    unwrap = CounterUnwrapper(32)

    def set_wheel1(value: int) -> None:
        b = value.to_bytes(4, "little")
        poke(port_file, 0xD100, b[:3])
        poke(port_file, 0xD104, b[3:])

    set_wheel1(0xFFFF_FFF0)
    assert unwrap.update(backend.poll(0.0)[0].raw_counts[0]) == 0
    set_wheel1(0x0000_0010)  # wrapped forwards by 32 counts
    assert backend.poll(0.01)[0].raw_counts[0] == 0x10
    assert unwrap.update(0x10) == 32
    assert peek(port_file, 0xD100 + 16, 1) == b"\x01"  # latch released after the read
    backend.close()


def test_missing_device_names_the_parameter(tmp_path: Path) -> None:
    backend = DaqBackend(DaqConfig(port_device=str(tmp_path / "no-such-port")))
    with pytest.raises(DaqDeviceError, match=r"no such file; set parameter 'daq.port_device'"):
        backend.open()
    assert backend.status().state is LinkState.DISCONNECTED
    assert backend.poll(0.0) == []


def test_unopenable_device_names_the_parameter(tmp_path: Path) -> None:
    # A directory cannot be opened read-write even by root (permissions would not stop root).
    with pytest.raises(DaqDeviceError, match=r"Is a directory; set parameter 'daq.port_device'"):
        DaqBackend(DaqConfig(port_device=str(tmp_path))).open()


def test_port_beyond_the_device_is_a_clear_error(tmp_path: Path) -> None:
    short = tmp_path / "port"
    short.write_bytes(bytes(0xD100 + 4))  # DIO ports A,B,C,ctrl of #1 exist, #2 does not
    backend = DaqBackend(DaqConfig(port_device=str(short)))
    backend.open()  # writes past the end only extend a plain file
    short.write_bytes(bytes(0xD100 + 4))
    assert backend.poll(0.0) == []
    status = backend.status()
    assert status.state is LinkState.DISCONNECTED
    assert "'daq.counter_byte_offsets'" in status.message
    backend.close()


@pytest.mark.parametrize(
    ("kwargs", "parameter"),
    [
        ({"dac_bits": 10}, "daq.dac_bits"),
        ({"volts_per_rad_s": (1.0, 2.0)}, "daq.volts_per_rad_s"),
        ({"counter_byte_offsets": ((0, 1), (2, 3))}, "daq.counter_byte_offsets"),
        ({"counter_byte_offsets": ((0,), (1,), (2,))}, "daq.counter_byte_offsets"),
        ({"full_scale_v": 0.0}, "daq.full_scale_v"),
        ({"output_limit_v": -1.0}, "daq.output_limit_v"),
        ({"full_scale_v": 5.0, "output_limit_v": 10.0}, "daq.output_limit_v"),
    ],
)
def test_bad_configuration_names_the_parameter(kwargs: dict, parameter: str) -> None:
    with pytest.raises(DaqConfigError, match=parameter):
        DaqConfig(**kwargs)


def test_fail_safe_stop_writes_zero_volts_at_once(port_file: Path) -> None:
    """The node's _fail_safe: the DA card has no watchdog, so zero goes out now, not next tick."""
    backend = DaqBackend(DaqConfig(port_device=str(port_file), volts_per_rad_s=0.5))
    backend.open()
    driver = BaseDriver(backend, BaseGeometry(), EncoderConfig(counter_bits=16))
    try:
        driver.set_wheel_command((2.0, -4.0, 2.0), 0.0)
        driver.update(0.02)
        assert peek(port_file, 0xD000, 6) == bytes.fromhex("cd08 6606 cd08")
        driver.stop_now(0.03)
        assert peek(port_file, 0xD000, 6) == bytes.fromhex("0008 0008 0008")
        assert driver.output_wheel_speeds == (0.0, 0.0, 0.0)
        driver.update(0.04)  # and held: the old command does not come back
        assert peek(port_file, 0xD000, 6) == bytes.fromhex("0008 0008 0008")
    finally:
        driver.close()
