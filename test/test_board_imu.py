"""The board's IMU (protocol v1.3): the message, the host's decoding, and the firmware's LSM6DSO
driver in simavr against the harness's model of the part on the SPI pins (firmware/sim/sim_imu.c),
through the real host stack (SerialBackend + BaseDriver on the pty). A board without the part
says so in HELLO_ACK and sends no IMU_REPORT."""

from __future__ import annotations

import math
import signal
import subprocess
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from omni_base.drivers import protocol as p
from omni_base.drivers import protocol_link as link
from omni_base.drivers.board_imu import BoardImu

GYRO_LSB_NRAD_S = 305433  # 17.50 mdps
ACK = p.HelloAck(
    1, 1, 3, 3, 32, 1, 200, 10, 300, 0x12345678, 3, 4, 1000, 30000, 12000, 9900,
    int(p.ImuPart.LSM6DSO), 0, 10, GYRO_LSB_NRAD_S, 1196, 4000,
)  # fmt: skip


def test_hello_ack_v1_3_and_imu_report_round_trip() -> None:
    raw = ACK.pack()
    assert len(raw) == 42
    assert p.HelloAck.unpack(raw) == ACK and ACK.has_imu
    none = p.HelloAck.unpack(raw[:28] + bytes(14))
    assert none.imu_part == 0 and not none.has_imu
    report = p.ImuReport(0x12345678, 1_000_000, -5, 65535, (1, -2, 3), (4, 5, 8196), 2)
    frame = p.encode_message(report, 7)
    assert len(frame) == link.IMU_REPORT_FRAME_BYTES == 36
    (decoded,) = p.FrameParser().feed(frame)
    assert p.decode_message(decoded, to_board=False) == report


def test_the_link_budget_with_imu_reports() -> None:
    # 115200 Bd: 3 ms without the IMU, 5 ms with its 36-byte reports every 10 ms (firmware/config.h)
    assert link.min_report_period_ms(115200) == 3
    assert link.min_report_period_ms(115200, imu=True) == 5


@given(
    start=st.integers(-(2**31), 2**31 - 1),
    steps=st.lists(st.integers(-30000 * 40, 30000 * 40), min_size=1, max_size=30),
)
def test_the_yaw_is_the_sum_of_the_steps_across_any_wrap(start: int, steps: list[int]) -> None:
    """However the u32 sum wraps, the host's yaw is the sum of the board's steps × LSB × tick."""
    imu = BoardImu(ACK)
    wrap = lambda v: ((v + 2**31) % 2**32) - 2**31  # noqa: E731
    total, ticks = start, 0
    imu.sample(p.ImuReport(1, 0, wrap(total), 0, (0, 0, 0), (0, 0, 0)), 0.0, 0, 0)
    for k, step in enumerate(steps, 1):
        total += step
        ticks += 3
        s = imu.sample(p.ImuReport(1, k, wrap(total), ticks, (0, 0, 0), (0, 0, 0)), k, k, 0)
        assert s is not None
    expected = (total - start) * GYRO_LSB_NRAD_S * 1e-9 * 4000e-6
    got = s.yaw_rad - (start * GYRO_LSB_NRAD_S * 1e-9 * 4000e-6)
    assert abs(math.remainder(got - expected, 2 * math.pi)) < 1e-9
    assert s.yaw_rate_rad_s == pytest.approx(steps[-1] / 3 * GYRO_LSB_NRAD_S * 1e-9)


def _simavr_or_skip() -> None:
    from omni_base.drivers.firmware_files import SimavrUnavailableError, locate_firmware

    try:
        locate_firmware()
    except SimavrUnavailableError as exc:
        pytest.skip(str(exc))


def _drive(tmp_path: Path, imu: bool, spin_rad_s: float, seconds: float, offset_rad_s: float):
    """The firmware in simavr with (or without) the part; the host spins the base in place."""
    from omni_base.drivers.base_driver import BaseDriver
    from omni_base.drivers.serial_backend import SerialBackend
    from omni_base.drivers.serial_config import SerialConfig
    from omni_base.drivers.simavr_harness import SimavrBoard
    from omni_base.kinematics import BaseGeometry

    geometry = BaseGeometry()
    link = str(tmp_path / "board")
    board = SimavrBoard(link, geometry, imu=imu)
    if imu:
        board.set_imu_errors(offset_rad_s)
    backend = SerialBackend(SerialConfig(port=link))
    driver = BaseDriver(backend, geometry)
    wheel = spin_rad_s * geometry.base_radius_m / geometry.wheel_radius_m
    samples = []
    dt, t = 0.005, 0.0
    try:
        for k in range(1, round(seconds / dt) + 1):
            t = k * dt
            if driver.connected:
                driver.set_wheel_command((wheel, wheel, wheel), t)
            board.step(t)
            samples += backend.poll_imu(t)  # BaseDriver.update polls it itself: both
            driver.update(t)
        state = board.model
        info = backend.board_info
        diag = board.diag()
    finally:
        driver.close()
        board.close()
    return samples, state, info, diag


def test_a_board_without_the_part_says_so_and_sends_no_imu(tmp_path: Path) -> None:
    _simavr_or_skip()
    samples, state, info, _ = _drive(tmp_path, False, 1.0, 0.5, 0.0)
    assert info is not None and info.minor_version == 3 and info.imu_part == 0
    assert not info.has_imu and info.report_period_ms == 10
    assert samples == [] and not state.imu


def test_the_firmware_reads_the_modelled_part_and_integrates_the_yaw(tmp_path: Path) -> None:
    """Spinning at 1 rad/s for 2 s, no noise, a 0.01 rad/s zero-rate offset: the board's yaw
    (summed over its 4 ms ticks from the part's 416 Hz samples) follows the model's true yaw
    plus offset × time within a few LSB·tick per second, and the rate is the mean rate."""
    _simavr_or_skip()
    offset = 0.01
    samples, state, info, _ = _drive(tmp_path, True, 1.0, 2.0, offset)
    assert info is not None and info.has_imu and info.imu_part == p.ImuPart.LSM6DSO
    assert info.gyro_lsb_nrad_s == GYRO_LSB_NRAD_S and info.imu_tick_us == 4000
    assert state.imu and state.imu_reads > 300  # one burst per control tick once found
    assert len(samples) > 100
    first, last = samples[0], samples[-1]
    span_s = (last.board_time_us - first.board_time_us) * 1e-6
    board_yaw = math.remainder(last.yaw_rad - first.yaw_rad, 2 * math.pi)
    # the true yaw over the same span: the model's rate is steady by then (τ = 50 ms)
    assert 1.5 < span_s < 2.0
    mean_rate = last.yaw_rate_rad_s
    assert mean_rate == pytest.approx(1.0 + offset, abs=0.01)
    assert board_yaw == pytest.approx(
        math.remainder(1.0 * span_s + offset * span_s, 2 * math.pi), abs=0.06
    )
    # the accelerometer: gravity on z, the centripetal term small at the centre
    assert last.linear_acceleration_m_s2[2] == pytest.approx(9.80665, abs=0.01)


def test_with_the_twin_the_gyro_follows_the_model_s_own_body(tmp_path: Path) -> None:
    """Coupled to the dynamic model, the modelled part is fed the model's body motion (its
    yaw and body-frame velocity per step, ``imu-body``): spinning in place, the board's yaw over
    1.5 s equals the model's heading change within 10 mrad (no noise, no offset; the model's
    heading is read when the host receives each sample, up to a 5 ms poll after it: 5 mrad at
    1 rad/s at each end)."""
    _simavr_or_skip()
    from omni_base.drivers.serial_backend import SerialBackend
    from omni_base.drivers.serial_config import SerialConfig
    from omni_base.drivers.simavr_harness import SimavrBoard
    from omni_base.kinematics import BaseGeometry

    geometry = BaseGeometry()
    link = str(tmp_path / "board")
    board = SimavrBoard(link, geometry, plant="dynamic", imu=True)
    board.set_imu_errors(0.0)
    backend = SerialBackend(SerialConfig(port=link))
    wheel = 1.0 * geometry.base_radius_m / geometry.wheel_radius_m
    samples, headings = [], {}
    try:
        for k in range(1, 401):
            t = k * 0.005
            board.step(t)
            backend.poll(t)
            if backend.board_info is not None:
                backend.write_wheel_speeds((wheel, wheel, wheel), t)
            got = backend.poll_imu(t)
            for s in got:
                headings[s.board_time_us] = board.pose.theta
            samples += got
    finally:
        backend.close()
        board.close()
    assert len(samples) > 100
    mid, last = samples[len(samples) // 4], samples[-1]
    board_yaw = math.remainder(last.yaw_rad - mid.yaw_rad, 2 * math.pi)
    model_yaw = headings[last.board_time_us] - headings[mid.board_time_us]
    assert model_yaw > 0.5
    # (seen: 1.4686 rad against 1.4675 over 1.48 s)
    assert board_yaw == pytest.approx(model_yaw, abs=0.01)


def test_the_driver_s_gyro_heading_comes_from_the_board_s_integrated_yaw(tmp_path: Path) -> None:
    """BaseDriver with the gyro as heading source on the firmware with the part: the heading it
    publishes is the board's yaw, not the wheels'. The part is given a 5 % scale error (no
    noise, no offset), so over a 1.5 s spin the gyro heading turns 5 % more than the wheels'
    (the harness's plant does not slip: the wheels are right here); the readings the driver
    node publishes as sensor_msgs/Imu are all taken (none rejected)."""
    _simavr_or_skip()
    from omni_base.drivers.base_driver import BaseDriver, DriverConfig
    from omni_base.drivers.serial_backend import SerialBackend
    from omni_base.drivers.serial_config import SerialConfig
    from omni_base.drivers.simavr_harness import SimavrBoard
    from omni_base.gyro_odometry import GYRO, GyroOdometryConfig
    from omni_base.kinematics import BaseGeometry

    geometry = BaseGeometry()
    link = str(tmp_path / "board")
    board = SimavrBoard(link, geometry, imu=True)
    board.set_imu_errors(0.0, scale_error=0.05)
    backend = SerialBackend(SerialConfig(port=link))
    driver = BaseDriver(
        backend,
        geometry,
        config=DriverConfig(max_wheel_speed_rad_s=20.0),
        heading=GyroOdometryConfig(heading_source=GYRO),
    )
    wheel = 1.0 * geometry.base_radius_m / geometry.wheel_radius_m
    readings = 0
    try:
        for k in range(1, 501):  # 2.5 s: connect and stand, spin 1.5 s, stop
            t = k * 0.005
            spin = 0.6 <= t < 2.1
            driver.set_wheel_command((wheel,) * 3 if spin else (0.0,) * 3, t)
            board.step(t)
            driver.update(t)
            readings += len(driver.take_imu_readings())
        output = driver.odometry_output()
        values = driver.diagnostics(t).values
        true_yaw = board.model.imu_true_yaw_rad
    finally:
        driver.close()
        board.close()
    assert output is not None
    estimate, aided = output
    assert aided is not None and aided.heading_source == GYRO
    wheels_theta = driver.estimate.pose.theta
    assert wheels_theta == pytest.approx(true_yaw, abs=0.01)  # no slip: the wheels are right
    assert estimate.pose.theta == pytest.approx(1.05 * wheels_theta, rel=0.01)
    assert readings > 200 and values["rejected_imu_samples"] == "0"


def test_the_hardware_driver_publishes_the_board_s_gyro_as_imu(rclpy: Any, tmp_path: Path) -> None:
    """The driver node on the firmware with the part, in the harness in real time: the board's
    IMU_REPORT becomes sensor_msgs/Imu on ``imu`` (frame imu_link, gravity on z, the standing
    base's rate near zero: the part's 0.5 °/s offset less what the driver has learnt of it)."""
    _simavr_or_skip()
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy_support import spin_until
    from sensor_msgs.msg import Imu

    from omni_base.drivers.firmware_files import locate_firmware, locate_harness
    from omni_base.nodes.driver import DriverNode

    link = tmp_path / "board"
    harness = [str(locate_harness()), "--imu", "--link", str(link), "--eeprom", "-"]
    proc = subprocess.Popen(
        [*harness, str(locate_firmware())],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    got: list[Imu] = []
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip()
        node = DriverNode(parameter_overrides=[Parameter("serial.port", value=str(link))])
        probe = rclpy.create_node("imu_probe")
        probe.create_subscription(Imu, "imu", got.append, 50)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.add_node(probe)
        try:
            assert spin_until(executor, lambda: len(got) >= 50, 60.0), f"{len(got)} imu messages"
        finally:
            executor.shutdown()
            node.destroy_node()
            probe.destroy_node()
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=20)
    last = got[-1]
    assert last.header.frame_id == "imu_link"
    assert last.linear_acceleration.z == pytest.approx(9.80665, abs=0.05)
    assert abs(last.angular_velocity.z) < 0.02
