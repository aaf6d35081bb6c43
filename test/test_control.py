"""Controllers of §4: laws (15), (16), (18), heading wrap, wheel limit, anti-windup, latch."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from omni_base.control import ControllerConfig, PoseController, limit_wheel_speeds
from omni_base.kinematics import BaseGeometry, Pose2D
from omni_base.trajectory import CircleTrajectory, LineTrajectory

GEOMETRY = BaseGeometry(wheel_radius_m=0.05, base_radius_m=0.23)
finite = st.floats(-50.0, 50.0, allow_nan=False)


@given(st.tuples(finite, finite, finite), st.floats(0.1, 20.0))
def test_wheel_limit_keeps_direction(speeds, limit):
    limited, scale = limit_wheel_speeds(speeds, limit)
    assert max(abs(w) for w in limited) <= limit * (1 + 1e-12)
    assert 0.0 < scale <= 1.0
    np.testing.assert_allclose(np.array(limited), np.array(speeds) * scale, atol=1e-12)
    # Same body twist direction: the limited twist is the original one times the scale.
    np.testing.assert_allclose(
        GEOMETRY.body_twist_from_wheels(limited),
        np.array(GEOMETRY.body_twist_from_wheels(speeds)) * scale,
        atol=1e-9,
    )


def test_wheel_limit_rejects_garbage():
    with pytest.raises(ValueError, match="finite"):
        limit_wheel_speeds((1.0, math.nan, 0.0), 1.0)
    with pytest.raises(ValueError, match="max_rad_s"):
        limit_wheel_speeds((1.0, 0.0, 0.0), 0.0)


def world_command(out, theta=0.0):
    return GEOMETRY.world_velocity_from_wheels(theta, out.wheel_speeds_rad_s)


def test_pi_law_first_step_is_minus_kp_error():
    c = PoseController(GEOMETRY)
    c.set_goal(Pose2D(1.0, -2.0, 0.5))
    out = c.step(Pose2D(0.0, 0.0, 0.0), 0.0)
    # u = −K_p·e with e = q − q_d, ∫e = 0 on the first step (eq. 15).
    np.testing.assert_allclose(world_command(out), (5.0, -10.0, 2.5), atol=1e-12)
    np.testing.assert_allclose(out.error, (-1.0, 2.0, -0.5), atol=1e-15)


def test_heading_error_is_wrapped_across_pi():
    c = PoseController(GEOMETRY)
    c.set_goal(Pose2D(0.0, 0.0, math.radians(179.0)))
    theta = math.radians(-179.0)
    out = c.step(Pose2D(0.0, 0.0, theta), 0.0)
    # e = θ − θ_d = −358°, wrapped to +2° (errata 7).
    assert out.error.theta == pytest.approx(math.radians(2.0), abs=1e-12)
    # Turn 2° the short way (negative θ̇ through ±180°), not 358° the long way.
    theta_dot = world_command(out, theta).theta_dot
    assert theta_dot == pytest.approx(-5 * math.radians(2.0), abs=1e-12)


def test_integral_accumulates_trapezoidal_and_resets_on_new_goal():
    c = PoseController(GEOMETRY, ControllerConfig(kp=(1, 1, 1), ki=(1, 1, 1)))
    c.set_goal(Pose2D(0.0, 0.0, 0.0))
    c.step(Pose2D(1.0, 0.0, 0.0), 0.0, 0.0)
    out = c.step(Pose2D(3.0, 0.0, 0.0), 1.0, 0.0)
    # ∫e = (1 + 3)/2 · 1 s = 2  →  u_x = −1·3 − 1·2 = −5
    assert world_command(out).x_dot == pytest.approx(-5.0, abs=1e-12)
    c.set_goal(Pose2D(0.0, 0.0, 0.0))
    out = c.step(Pose2D(3.0, 0.0, 0.0), 2.0, 0.0)
    assert world_command(out).x_dot == pytest.approx(-3.0, abs=1e-12)


def test_integral_is_clamped_and_frozen_while_wheels_are_limited():
    cfg = ControllerConfig(integral_limit=(0.5, 0.5, 0.5))
    c = PoseController(GEOMETRY, cfg)
    c.set_goal(Pose2D(0.0, 0.0, 0.0))
    for k in range(100):
        c.step(Pose2D(1.0, 0.0, 0.0), k * 0.1, 0.0)
    assert c._integral[0] == pytest.approx(0.5)
    limited = PoseController(GEOMETRY, ControllerConfig(max_wheel_speed_rad_s=1.0))
    limited.set_goal(Pose2D(0.0, 0.0, 0.0))
    for k in range(100):
        out = limited.step(Pose2D(10.0, 0.0, 0.0), k * 0.1, 0.0)
    assert out.scale < 1.0
    assert max(abs(w) for w in out.wheel_speeds_rad_s) == pytest.approx(1.0)
    assert limited._integral == [0.0, 0.0, 0.0]  # never integrated while saturated


def test_saturated_law_bounds_the_command():
    sat = (0.2, 0.2, 0.4)
    c = PoseController(GEOMETRY, ControllerConfig(law="saturated", saturation=sat))
    c.set_goal(Pose2D(10.0, -10.0, 3.0))
    out = c.step(Pose2D(0.0, 0.0, 0.0), 0.0)
    # u = −K_p·sat(e) (eq. 16): each axis at most K_p·sat.
    np.testing.assert_allclose(world_command(out), (1.0, -1.0, 2.0), atol=1e-12)
    out = c.step(Pose2D(9.9, -10.0, 3.0), 1.0, 0.0)
    np.testing.assert_allclose(world_command(out, 3.0), (0.5, 0.0, 0.0), atol=1e-12)


def test_tracking_on_the_path_commands_the_feed_forward():
    traj = CircleTrajectory(0.0, 0.0, 2.0, math.pi / 2, 0.2)
    c = PoseController(GEOMETRY)
    c.set_trajectory(traj)
    ref = traj.sample(3.0)
    out = c.step(ref.pose, 3.0, 0.0)
    # e = 0, ∫e = 0  →  V = P(θ)·q̇_d (eq. 18)
    np.testing.assert_allclose(world_command(out, ref.pose.theta), ref.velocity, atol=1e-12)
    assert not out.reached  # "reached" is a goal notion only


def test_midpoint_heading_compensates_the_hold():
    c = PoseController(GEOMETRY)
    c.set_goal(Pose2D(1.0, 0.0, 1.0))
    out = c.step(Pose2D(0.0, 0.0, 0.0), 0.0, 0.01)
    # P is evaluated at θ + θ̇·hold/2 so the held wheel speeds drive along u on average.
    u_theta = 5.0
    mid = 0.5 * u_theta * 0.01
    np.testing.assert_allclose(world_command(out, mid), (5.0, 0.0, 5.0), atol=1e-12)


def test_reached_latches_until_a_new_goal():
    c = PoseController(GEOMETRY)
    c.set_goal(Pose2D(1.0, 0.0, 0.0))
    assert not c.step(Pose2D(0.0, 0.0, 0.0), 0.0).reached
    assert c.step(Pose2D(0.995, 0.0, math.radians(0.5)), 1.0).reached
    assert c.step(Pose2D(0.9, 0.0, 0.0), 2.0).reached
    c.set_goal(Pose2D(2.0, 0.0, 0.0))
    assert not c.step(Pose2D(0.995, 0.0, 0.0), 3.0).reached


def test_idle_clear_and_time_checks():
    c = PoseController(GEOMETRY)
    assert c.mode == "idle"
    assert c.step(Pose2D(1.0, 2.0, 3.0), 0.0).wheel_speeds_rad_s == (0.0, 0.0, 0.0)
    c.set_trajectory(LineTrajectory(0, 0, 1, 0, 0))
    assert c.mode == "trajectory"
    c.step(Pose2D(0.0, 0.0, 0.0), 1.0)
    with pytest.raises(ValueError, match="backwards"):
        c.step(Pose2D(0.0, 0.0, 0.0), 0.5)
    c.clear()
    assert c.step(Pose2D(0.0, 0.0, 0.0), 0.0).wheel_speeds_rad_s == (0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="finite"):
        c.set_goal(Pose2D(math.nan, 0.0, 0.0))


def test_config_validation():
    with pytest.raises(ValueError, match="kp"):
        ControllerConfig(kp=(5.0, 0.0, 5.0))
    with pytest.raises(ValueError, match="ki"):
        ControllerConfig(ki=(0.2, -0.1, 0.2))
    with pytest.raises(ValueError, match="law"):
        ControllerConfig(law="pid")
    with pytest.raises(ValueError, match="max_wheel_speed_rad_s"):
        ControllerConfig(max_wheel_speed_rad_s=math.nan)
    assert ControllerConfig(ki=(0, 0, 0)).ki == (0.0, 0.0, 0.0)


def test_n_wheel_controller_matches_three_wheel_motion():
    four = BaseGeometry(
        wheel_angles_rad=(0.0, math.pi / 2, math.pi, 3 * math.pi / 2), wheel_signs=(1, 1, 1, 1)
    )
    c = PoseController(four, ControllerConfig(max_wheel_speed_rad_s=5.0))
    c.set_goal(Pose2D(1.0, 1.0, 0.0))
    out = c.step(Pose2D(0.0, 0.0, 0.0), 0.0)
    assert len(out.wheel_speeds_rad_s) == 4
    twist = four.world_velocity_from_wheels(0.0, out.wheel_speeds_rad_s)
    assert twist.x_dot == pytest.approx(twist.y_dot)  # direction (1, 1) kept under the limit
    assert max(abs(w) for w in out.wheel_speeds_rad_s) == pytest.approx(5.0)


def test_saturated_law_does_not_wind_up_the_integral():
    c = PoseController(GEOMETRY, ControllerConfig(law="saturated"))
    c.set_goal(Pose2D(10.0, 0.0, 0.0))
    for k in range(50):
        c.step(Pose2D(0.0, 0.0, 0.0), 0.1 * k, 0.0)
    assert c._integral == [0.0, 0.0, 0.0]
    c.set_config(ControllerConfig(law="pi"))
    out = c.step(Pose2D(0.0, 0.0, 0.0), 5.0, 0.0)
    # Right after the switch: ∫e = (−10 − 10)/2 · 0.1 s = −1 only, no wound-up −5.
    assert world_command(out).x_dot == pytest.approx(50.0 + 0.2 * 1.0, abs=1e-9)
