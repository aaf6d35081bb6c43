"""Tests for omni_base.sim.simulation: the ideal plant (eq. 6) and the realistic plant."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from omni_base.angles import angle_difference
from omni_base.kinematics import BaseGeometry, Pose2D, integrate_body_twist
from omni_base.odometry import EncoderConfig, WheelOdometry
from omni_base.sim.simulation import (
    PLANT_KINDS,
    IdealPlant,
    PlantConfig,
    RealisticPlant,
    make_plant,
)

GEOMETRY = BaseGeometry(wheel_radius_m=0.05, base_radius_m=0.23)
DETERMINISTIC = settings(derandomize=True, max_examples=40, deadline=None)
# No ripple and no slip: what is left is lag, saturation and quantization.
CLEAN = PlantConfig(wheel_speed_noise_std=0.0, slip_std=0.0)


# --- IdealPlant: eq. (6) exactly ----------------------------------------------------------------
@DETERMINISTIC
@given(
    theta0=st.floats(-4.0, 4.0),
    x_dot=st.floats(-1.0, 1.0),
    y_dot=st.floats(-1.0, 1.0),
)
def test_ideal_constant_world_velocity_without_rotation_is_a_straight_line(
    theta0: float, x_dot: float, y_dot: float
) -> None:
    start = Pose2D(0.3, -0.4, theta0)
    plant = IdealPlant(GEOMETRY, start)
    # θ̇ = 0 keeps θ = θ0, so the wheel speeds of eq. (6) stay constant.
    command = GEOMETRY.wheel_speeds_from_world(theta0, x_dot, y_dot, 0.0)
    dt_s, steps = 0.01, 500
    for k in range(1, steps + 1):
        plant.step(command, dt_s)
        pose = plant.pose
        t = k * dt_s
        tol = 1e-12  # metres; accumulated rounding over 500 steps is ~1e-14
        assert abs(pose.x - (start.x + x_dot * t)) < tol
        assert abs(pose.y - (start.y + y_dot * t)) < tol
        assert abs(pose.theta - theta0) < tol
    assert plant.t_s == pytest.approx(steps * dt_s, abs=1e-12)
    assert plant.wheel_speeds_rad_s == pytest.approx(command, abs=0.0)


def test_ideal_rotation_in_place() -> None:
    plant = IdealPlant(GEOMETRY, Pose2D(1.0, 2.0, 0.5))
    command = GEOMETRY.wheel_speeds_from_body(0.0, 0.0, 1.3)
    for _ in range(1000):
        plant.step(command, 0.005)
    pose = plant.pose
    assert abs(pose.x - 1.0) < 1e-12 and abs(pose.y - 2.0) < 1e-12, pose
    # Heading is unwrapped: 0.5 + 1.3·5 s = 7.0 rad, more than a turn.
    assert pose.theta == pytest.approx(0.5 + 1.3 * 5.0, abs=1e-12)
    assert plant.body_twist == pytest.approx((0.0, 0.0, 1.3), abs=1e-12)


@DETERMINISTIC
@given(
    vx=st.floats(-1.0, 1.0),
    vy=st.floats(-1.0, 1.0),
    wz=st.floats(-2.0, 2.0),
    dt_s=st.floats(0.001, 0.05),
)
def test_ideal_arc_matches_exact_integration(vx: float, vy: float, wz: float, dt_s: float) -> None:
    start = Pose2D(-1.0, 0.5, 2.0)
    plant = IdealPlant(GEOMETRY, start)
    command = GEOMETRY.wheel_speeds_from_body(vx, vy, wz)
    chained = start
    steps = 200
    for _ in range(steps):
        plant.step(command, dt_s)
        chained = integrate_body_twist(chained, vx, vy, wz, dt_s)
    once = integrate_body_twist(start, vx, vy, wz, steps * dt_s)
    pose = plant.pose
    # The step inlines integrate_body_twist; the constant-twist arcs compose into one arc.
    assert pose == pytest.approx(chained, abs=1e-12)
    assert pose == pytest.approx(once, abs=1e-12)
    assert plant.wheel_angles_rad == pytest.approx([w * steps * dt_s for w in command], abs=1e-12)


def test_ideal_arc_stays_on_its_circle() -> None:
    # vx = 0.5 m/s, ωz = 0.5 rad/s: a circle of radius 1 m centred 1 m to the left of the start.
    plant = IdealPlant(GEOMETRY)
    command = GEOMETRY.wheel_speeds_from_body(0.5, 0.0, 0.5)
    for _ in range(2000):
        plant.step(command, 0.01)
        assert abs(math.dist(plant.pose[:2], (0.0, 1.0)) - 1.0) < 1e-12


def test_ideal_four_wheel_layout_uses_the_general_path() -> None:
    geometry = BaseGeometry(
        wheel_angles_rad=(0.0, math.pi / 2, math.pi, 3 * math.pi / 2), wheel_signs=(1, 1, -1, 1)
    )
    plant = IdealPlant(geometry)
    command = geometry.wheel_speeds_from_body(0.2, -0.3, 0.4)
    for _ in range(100):
        plant.step(command, 0.01)
    expected = integrate_body_twist(Pose2D(0, 0, 0), 0.2, -0.3, 0.4, 1.0)
    assert plant.pose == pytest.approx(expected, abs=1e-12)
    with pytest.raises(ValueError):
        plant.step((1.0, 2.0, 3.0), 0.01)


@pytest.mark.parametrize("kind", ["ideal", "realistic"])
def test_bad_input_is_rejected_and_leaves_the_plant_as_it_was(kind: str) -> None:
    plant = make_plant(kind, GEOMETRY, Pose2D(0.1, 0.2, 0.3))
    plant.step((1.0, -2.0, 3.0), 0.01)
    before = (
        plant.pose,
        plant.t_s,
        plant.wheel_angles_rad,
        plant.wheel_speeds_rad_s,
        plant.encoder_counts,
    )
    for bad_dt in (-0.01, math.nan, math.inf):
        with pytest.raises(ValueError):
            plant.step((1.0, 1.0, 1.0), bad_dt)
    for bad in ((1.0, math.nan, 1.0), (math.inf, 0.0, 0.0), (1.0, 1.0)):
        with pytest.raises(ValueError):
            plant.step(bad, 0.01)
    after = (
        plant.pose,
        plant.t_s,
        plant.wheel_angles_rad,
        plant.wheel_speeds_rad_s,
        plant.encoder_counts,
    )
    assert after == before


def test_ideal_encoder_counts_give_back_the_motion() -> None:
    enc = EncoderConfig(counter_bits=16)
    plant = IdealPlant(GEOMETRY, encoder=enc)
    odom = WheelOdometry(GEOMETRY, enc)
    command = GEOMETRY.wheel_speeds_from_body(0.3, -0.2, 0.6)
    odom.update(0.0, plant.encoder_counts)
    for k in range(1, 501):
        plant.step(command, 0.01)
        if k % 2 == 0:
            estimate = odom.update(plant.t_s, plant.encoder_counts)
    # Only quantization separates them: 1 count = 0.26 mm of rim.
    assert math.dist(estimate.pose[:2], plant.pose[:2]) < 1e-3
    assert abs(angle_difference(estimate.pose.theta, plant.pose.theta)) < 2e-3


# --- RealisticPlant ----------------------------------------------------------------------------
@pytest.mark.parametrize("dt_s", [0.001, 0.01])
def test_lag_reaches_63_percent_at_one_time_constant(dt_s: float) -> None:
    tau, target = 0.05, 10.0
    plant = RealisticPlant(
        GEOMETRY, PlantConfig(motor_time_constant_s=tau, wheel_speed_noise_std=0.0, slip_std=0.0)
    )
    for _ in range(round(tau / dt_s)):
        plant.step((target, target, target), dt_s)
    # Exact discretization: the same 1 − e⁻¹ = 63.2 % at any step size, to rounding.
    expected_speed = target * (1.0 - math.exp(-1.0))
    assert plant.wheel_speeds_rad_s == pytest.approx((expected_speed,) * 3, abs=1e-9)
    # The wheel turns by the exact integral of the lag response: c·(t − τ(1 − e^{−t/τ})).
    expected_angle = target * (tau - tau * (1.0 - math.exp(-1.0)))
    assert plant.wheel_angles_rad == pytest.approx((expected_angle,) * 3, abs=1e-9)


def test_saturation_is_per_wheel() -> None:
    config = PlantConfig(
        motor_time_constant_s=0.0,
        max_wheel_speed_rad_s=30.0,
        wheel_speed_noise_std=0.0,
        slip_std=0.0,
    )
    plant = RealisticPlant(GEOMETRY, config)
    plant.step((100.0, 5.0, -100.0), 0.01)
    # Each motor clips on its own (errata 8): the unsaturated wheel keeps its 5 rad/s.
    assert plant.wheel_speeds_rad_s == (30.0, 5.0, -30.0)
    assert plant.wheel_angles_rad == pytest.approx((0.3, 0.05, -0.3), abs=1e-15)


def test_saturation_holds_with_ripple() -> None:
    config = PlantConfig(max_wheel_speed_rad_s=20.0, wheel_speed_noise_std=0.5)
    plant = RealisticPlant(GEOMETRY, config)
    for _ in range(2000):
        plant.step((50.0, -50.0, 19.9), 0.001)
        assert all(abs(w) <= 20.0 for w in plant.wheel_speeds_rad_s)


@pytest.mark.parametrize("gear_ratio", [1.0, 3.5])
def test_encoder_quantization_is_floor_of_angle(gear_ratio: float) -> None:
    enc = EncoderConfig(ppr=300, decoding_factor=4, gear_ratio=gear_ratio)
    config = PlantConfig(encoder=enc, wheel_speed_noise_std=0.0, slip_std=0.0)
    plant = RealisticPlant(GEOMETRY, config)
    counts_per_rev = 300 * 4 * gear_ratio
    for k in range(300):
        plant.step((7.3, -2.1, 0.37), 0.003)
        if k % 37 == 0:
            expected = tuple(
                math.floor(a * counts_per_rev / (2 * math.pi)) % (1 << 32)
                for a in plant.wheel_angles_rad
            )
            assert plant.encoder_counts == expected
    assert plant.encoder_counts[1] > (1 << 31)  # negative motion reads as an unsigned wrap


def test_encoder_counter_wraps_at_16_bits() -> None:
    enc = EncoderConfig(counter_bits=16)
    config = PlantConfig(
        encoder=enc,
        wheel_speed_noise_std=0.0,
        slip_std=0.0,
        initial_encoder_count=65530,
        motor_time_constant_s=0.0,
    )
    plant = RealisticPlant(GEOMETRY, config)
    assert plant.encoder_counts == (65530, 65530, 65530)
    plant.step((1.0, 0.0, -1.0), 0.01)  # 0.01 rad ≈ 1.9 counts each way
    assert plant.encoder_counts == (65531, 65530, 65528)
    plant.step((10.0, 0.0, -10.0), 0.01)  # +0.1 rad ≈ 19 more counts: wheel 0 wraps past 0
    assert plant.encoder_counts[0] < 100 and plant.encoder_counts[2] > 65500


def test_same_seed_reproduces_and_other_seed_differs() -> None:
    def run(seed: int) -> tuple:
        plant = RealisticPlant(GEOMETRY, PlantConfig(seed=seed))
        for k in range(3000):  # crosses noise blocks
            plant.step((3.0 + math.sin(k * 0.01), -2.0, 1.0), 0.002)
        return plant.pose, plant.encoder_counts, plant.wheel_speeds_rad_s

    assert run(7) == run(7)
    assert run(7) != run(8)


def test_clean_realistic_plant_odometry_matches_with_gear_and_reversed_motor() -> None:
    geometry = BaseGeometry(wheel_signs=(-1, 1, -1))
    enc = EncoderConfig(gear_ratio=12.0)
    plant = RealisticPlant(
        geometry, PlantConfig(encoder=enc, wheel_speed_noise_std=0.0, slip_std=0.0)
    )
    odom = WheelOdometry(geometry, enc)
    command = geometry.wheel_speeds_from_body(0.25, 0.15, -0.4)
    odom.update(0.0, plant.encoder_counts)
    for k in range(1, 5001):
        plant.step(command, 0.001)
        if k % 20 == 0:
            estimate = odom.update(plant.t_s, plant.encoder_counts)
    # Lag changes the motion, not the agreement: without slip only quantization is left.
    assert math.dist(estimate.pose[:2], plant.pose[:2]) < 1e-4, (estimate.pose, plant.pose)
    assert abs(angle_difference(estimate.pose.theta, plant.pose.theta)) < 1e-3


def test_realistic_odometry_drift_over_10_s_is_bounded() -> None:
    config = PlantConfig()  # defaults: τ 50 ms, 30 rad/s, 300 ppr ×4, ripple 0.02, slip 0.01
    plant = RealisticPlant(GEOMETRY, config)
    odom = WheelOdometry(GEOMETRY, config.encoder)
    command = GEOMETRY.wheel_speeds_from_body(0.3, 0.1, 0.2)
    odom.update(0.0, plant.encoder_counts)
    path_m = 0.0
    for k in range(1, 10001):  # 10 s at 1 kHz, odometry at 50 Hz
        before = plant.pose
        plant.step(command, 0.001)
        path_m += math.dist(before[:2], plant.pose[:2])
        if k % 20 == 0:
            estimate = odom.update(plant.t_s, plant.encoder_counts)
    drift_m = math.dist(estimate.pose[:2], plant.pose[:2])
    heading_drift_rad = abs(angle_difference(estimate.pose.theta, plant.pose.theta))
    report = (
        f"drift after 10 s: {drift_m * 100:.2f} cm over {path_m:.2f} m "
        f"({100 * drift_m / path_m:.2f} %), heading {math.degrees(heading_drift_rad):.2f}°"
    )
    print(report)
    # Half-normal slip of scale 1 % loses ≈ 0.8 % of the motion (measured: ~2.4 cm over
    # 3.1 m, ~0.9°). Bound at 2 % of the path and 3°; it must also be really there.
    assert drift_m < 0.02 * path_m, report
    assert heading_drift_rad < math.radians(3.0), report
    assert drift_m > 0.002 * path_m, report


def _odometry_change_over(plant: RealisticPlant, seconds: float) -> tuple[float, float, float]:
    """Zero commands at 1 kHz, odometry at 50 Hz: (odometry m, true pose m, worst of both deg)."""
    odom = WheelOdometry(GEOMETRY, plant.config.encoder, pose=plant.pose)
    odom_start = odom.update(plant.t_s, plant.encoder_counts).pose
    true_start = plant.pose
    t0 = plant.t_s
    for k in range(1, round(seconds * 1000) + 1):
        plant.step((0.0, 0.0, 0.0), 0.001)
        if k % 20 == 0:
            estimate = odom.update(t0 + k * 0.001, plant.encoder_counts)
    end, truth = estimate.pose, plant.pose
    heading_deg = max(
        abs(math.degrees(angle_difference(end.theta, odom_start.theta))),
        abs(math.degrees(angle_difference(truth.theta, true_start.theta))),
    )
    return math.dist(end[:2], odom_start[:2]), math.dist(truth[:2], true_start[:2]), heading_deg


def test_a_still_base_with_zero_commands_does_not_creep() -> None:
    """Ripple is the drive's; a motor commanded 0 and at rest stays at rest."""
    plant = RealisticPlant(GEOMETRY, PlantConfig(seed=5))  # default ripple and slip
    odom_m, true_m, heading_deg = _odometry_change_over(plant, 10.0)
    assert odom_m < 1e-4 and true_m < 1e-4 and heading_deg < 0.01, (odom_m, true_m, heading_deg)
    assert plant.wheel_speeds_rad_s == (0.0, 0.0, 0.0)


def test_a_stopped_base_coasts_to_rest_then_holds() -> None:
    plant = RealisticPlant(GEOMETRY, PlantConfig(seed=2))
    for _ in range(500):
        plant.step(GEOMETRY.wheel_speeds_from_body(0.2, -0.1, 0.5), 0.001)
    for _ in range(1000):  # the lag (τ = 50 ms) brings the wheels below the rest speed
        plant.step((0.0, 0.0, 0.0), 0.001)
    assert plant.wheel_speeds_rad_s == (0.0, 0.0, 0.0)
    odom_m, true_m, heading_deg = _odometry_change_over(plant, 10.0)
    assert odom_m < 1e-4 and true_m < 1e-4 and heading_deg < 0.01, (odom_m, true_m, heading_deg)
    # A non-zero command still carries the ripple.
    plant.step((1.0, 1.0, 1.0), 0.001)
    assert plant.wheel_speeds_rad_s != pytest.approx((1.0 * (1 - math.exp(-0.02)),) * 3, abs=1e-9)


def test_stall_hook_blocks_one_wheel() -> None:
    plant = RealisticPlant(GEOMETRY, CLEAN)
    plant.step((5.0, 5.0, 5.0), 0.01)
    plant.stall_wheel(1)
    assert plant.wheel_speeds_rad_s[1] == 0.0
    assert plant.stalled_wheels == (False, True, False)
    angle1, counts1 = plant.wheel_angles_rad[1], plant.encoder_counts[1]
    for _ in range(100):
        plant.step((5.0, 5.0, 5.0), 0.01)
        assert plant.wheel_speeds_rad_s[1] == 0.0
    assert plant.wheel_angles_rad[1] == angle1 and plant.encoder_counts[1] == counts1
    assert plant.wheel_speeds_rad_s[0] == pytest.approx(5.0, rel=1e-6)
    # The base moves as the two free wheels drive it (the stalled one contributes nothing).
    assert plant.body_twist == pytest.approx(
        GEOMETRY.body_twist_from_wheels((5.0, 0.0, 5.0)), rel=1e-6
    )
    plant.stall_wheel(1, stalled=False)
    plant.step((5.0, 5.0, 5.0), 0.01)
    # Released, it starts again from rest through the lag: 5·(1 − e^{−0.2}) after 10 ms.
    assert plant.wheel_speeds_rad_s[1] == pytest.approx(5.0 * (1 - math.exp(-0.2)), rel=1e-9)
    with pytest.raises(IndexError):
        plant.stall_wheel(3)


def test_counter_reset_hook_and_odometry_rebase() -> None:
    plant = RealisticPlant(GEOMETRY, CLEAN)
    odom = WheelOdometry(GEOMETRY, CLEAN.encoder)
    command = GEOMETRY.wheel_speeds_from_body(0.2, 0.0, 0.3)
    odom.update(0.0, plant.encoder_counts)
    for k in range(1, 101):
        plant.step(command, 0.01)
        if k % 2 == 0:
            odom.update(plant.t_s, plant.encoder_counts)
    angles_at_reset = plant.wheel_angles_rad
    plant.reset_encoder_counters()
    assert plant.encoder_counts == (0, 0, 0)
    odom.rebase_counters()
    # The driver reads the counters as soon as the board reports its reboot (1 µs later here), so
    # no motion falls between the reboot and the new origin.
    odom.update(plant.t_s + 1e-6, plant.encoder_counts)
    for k in range(1, 101):
        plant.step(command, 0.01)
        if k % 2 == 0:
            estimate = odom.update(plant.t_s, plant.encoder_counts)
    enc = CLEAN.encoder
    assert plant.encoder_counts == tuple(
        enc.wrap_count(enc.counts_from_wheel_angle(a) - enc.counts_from_wheel_angle(a0))
        for a, a0 in zip(plant.wheel_angles_rad, angles_at_reset)
    )
    # Without slip only quantization separates them (1 count = 0.26 mm of rim): no jump.
    assert math.dist(estimate.pose[:2], plant.pose[:2]) < 1e-3


# --- configuration and factory ------------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs",
    [
        {"motor_time_constant_s": -0.01},
        {"motor_time_constant_s": math.nan},
        {"max_wheel_speed_rad_s": 0.0},
        {"max_wheel_speed_rad_s": math.nan},
        {"wheel_speed_noise_std": -1.0},
        {"slip_std": math.inf},
        {"seed": -1},
        {"seed": 1.5},
        {"encoder": 1200},
        {"initial_encoder_count": 0.5},
    ],
)
def test_plant_config_rejects_invalid(kwargs: dict) -> None:
    with pytest.raises(ValueError):
        PlantConfig(**kwargs)


def test_plant_config_allows_no_limit_and_no_lag() -> None:
    config = PlantConfig(max_wheel_speed_rad_s=math.inf, motor_time_constant_s=0.0)
    plant = RealisticPlant(GEOMETRY, config)
    plant.step((1000.0, 0.0, 0.0), 0.01)
    assert plant.wheel_speeds_rad_s[0] == pytest.approx(1000.0, abs=0.2)  # ripple 0.02 rad/s


def test_make_plant() -> None:
    assert PLANT_KINDS == ("ideal", "realistic", "dynamic")
    start = Pose2D(1.0, 2.0, 3.0)
    ideal = make_plant("ideal", GEOMETRY, start)
    assert isinstance(ideal, IdealPlant) and ideal.pose == start
    config = PlantConfig(encoder=EncoderConfig(counter_bits=16), seed=3)
    assert make_plant("ideal", GEOMETRY, start, config).encoder.counter_bits == 16
    realistic = make_plant("realistic", GEOMETRY, start, config)
    assert isinstance(realistic, RealisticPlant) and realistic.config is config
    assert realistic.pose == start
    with pytest.raises(ValueError, match=r"ideal.*realistic.*dynamic"):
        make_plant("gazebo", GEOMETRY, start)
