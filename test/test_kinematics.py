"""Kinematic model, eq. (6) and (12): identities for all headings, errata 1, general N wheels."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from omni_base.angles import angle_difference, wrap_angle, wrap_angles
from omni_base.kinematics import BaseGeometry, GeometryError, Pose2D, integrate_body_twist

angles = st.floats(-20.0, 20.0, allow_nan=False)
speeds = st.floats(-5.0, 5.0, allow_nan=False)
PAPER = BaseGeometry(wheel_radius_m=0.05, base_radius_m=0.23)


def paper_matrix(theta: float, L: float) -> np.ndarray:
    """P(θ) exactly as printed in eq. (6) (with errata 1's minus sign in row 3)."""
    return np.array(
        [
            [-math.sin(theta), math.cos(theta), L],
            [-math.sin(math.pi / 3 - theta), -math.cos(math.pi / 3 - theta), L],
            [math.sin(math.pi / 3 + theta), -math.cos(math.pi / 3 + theta), L],
        ]
    )


@given(angles)
def test_rim_matrix_is_eq6(theta):
    np.testing.assert_allclose(PAPER.rim_matrix(theta), paper_matrix(theta, 0.23), atol=1e-12)


@given(angles)
def test_closed_form_inverse_is_the_inverse(theta):
    product = PAPER.rim_matrix(theta) @ PAPER.inverse_rim_matrix(theta)
    np.testing.assert_allclose(product, np.eye(3), atol=1e-12)
    product = PAPER.inverse_rim_matrix(theta) @ PAPER.rim_matrix(theta)
    np.testing.assert_allclose(product, np.eye(3), atol=1e-12)


def test_errata_1_sign_of_v3():
    """The scalar line's +cos(π/3+θ) for V3 is a typo: the matrix's −cos is right."""
    theta, y_dot = 0.4, 1.0
    v3 = PAPER.rim_matrix(theta)[2] @ [0.0, y_dot, 0.0]
    assert v3 == pytest.approx(-math.cos(math.pi / 3 + theta) * y_dot, abs=1e-15)
    # Wheel 3 sits at 240° and drives along D3 = ½[√3, −1] at θ = 0.
    np.testing.assert_allclose(PAPER.rim_matrix(0.0)[2, :2], [math.sqrt(3) / 2, -0.5], atol=1e-15)
    typo = paper_matrix(theta, 0.23)
    typo[2, 1] = math.cos(math.pi / 3 + theta)
    assert np.abs(typo @ PAPER.inverse_rim_matrix(theta) - np.eye(3)).max() > 0.1


@given(angles, speeds, speeds, speeds)
def test_world_and_body_maps_agree(theta, x_dot, y_dot, theta_dot):
    world = PAPER.wheel_speeds_from_world(theta, x_dot, y_dot, theta_dot)
    np.testing.assert_allclose(
        np.array(world) * PAPER.wheel_radius_m,
        PAPER.rim_matrix(theta) @ [x_dot, y_dot, theta_dot],
        atol=1e-12,
    )
    c, s = math.cos(theta), math.sin(theta)
    body = PAPER.wheel_speeds_from_body(c * x_dot + s * y_dot, -s * x_dot + c * y_dot, theta_dot)
    np.testing.assert_allclose(world, body, atol=1e-12)
    back = PAPER.world_velocity_from_wheels(theta, world)
    np.testing.assert_allclose(back, [x_dot, y_dot, theta_dot], atol=1e-12)


@given(angles, speeds, speeds, speeds)
def test_reversed_motor_sign_flips_only_that_wheel(theta, vx, vy, wz):
    flipped = BaseGeometry(wheel_signs=(1, -1, 1))
    a = PAPER.wheel_speeds_from_world(theta, vx, vy, wz)
    b = flipped.wheel_speeds_from_world(theta, vx, vy, wz)
    np.testing.assert_allclose([b[0], -b[1], b[2]], a, atol=1e-12)
    np.testing.assert_allclose(
        flipped.world_velocity_from_wheels(theta, b), (vx, vy, wz), atol=1e-12
    )


@given(
    st.lists(st.floats(0.0, 2 * math.pi), min_size=4, max_size=6, unique=True),
    angles,
    speeds,
    speeds,
    speeds,
)
def test_n_wheels_least_squares_inverse(wheel_angles, theta, x_dot, y_dot, theta_dot):
    try:
        g = BaseGeometry(wheel_angles_rad=tuple(wheel_angles))
    except GeometryError:
        return  # all wheels (nearly) parallel: covered by the next test
    omega = g.wheel_speeds_from_world(theta, x_dot, y_dot, theta_dot)
    np.testing.assert_allclose(
        g.world_velocity_from_wheels(theta, omega), [x_dot, y_dot, theta_dot], atol=1e-6
    )
    np.testing.assert_allclose(
        g.inverse_rim_matrix(theta) @ g.rim_matrix(theta), np.eye(3), atol=1e-6
    )


def test_geometry_that_cannot_move_in_the_plane_is_rejected():
    with pytest.raises(GeometryError, match="cannot move the base in the plane"):
        BaseGeometry(wheel_angles_rad=(0.0, math.pi, 2 * math.pi))
    with pytest.raises(GeometryError, match="at least 3 wheels"):
        BaseGeometry(wheel_angles_rad=(0.0, 1.0), wheel_signs=(1, 1))
    with pytest.raises(GeometryError, match="wheel_radius_m"):
        BaseGeometry(wheel_radius_m=float("nan"))
    with pytest.raises(GeometryError, match="base_radius_m"):
        BaseGeometry(base_radius_m=0.0)
    with pytest.raises(GeometryError, match="wheel_signs"):
        BaseGeometry(wheel_signs=(1, 2, 1))


def test_omega_is_rim_speed_over_radius():
    g = BaseGeometry(wheel_radius_m=0.1, base_radius_m=0.2)
    # Pure rotation: every rim moves at L·θ̇.
    assert g.wheel_speeds_from_body(0.0, 0.0, 1.0) == pytest.approx((2.0, 2.0, 2.0), abs=1e-12)
    # Pure +y motion: wheel 1 (at 0°) drives along +y at full speed.
    assert g.wheel_speeds_from_body(0.0, 1.0, 0.0)[0] == pytest.approx(10.0, abs=1e-12)


@given(speeds, speeds, st.floats(-3, 3).filter(lambda w: abs(w) > 1e-3), st.floats(0.001, 2.0))
def test_arc_integration_is_the_closed_form_arc(vx, vy, wz, dt):
    """Holding a body twist: world velocity R(θ0+ωt)·[vx vy], integrated in closed form."""
    theta0 = 0.3
    exact = integrate_body_twist(Pose2D(1.0, -2.0, theta0), vx, vy, wz, dt)
    theta1 = theta0 + wz * dt
    ds, dc = math.sin(theta1) - math.sin(theta0), math.cos(theta1) - math.cos(theta0)
    expected = (1.0 + (vx * ds + vy * dc) / wz, -2.0 + (-vx * dc + vy * ds) / wz, theta1)
    np.testing.assert_allclose(exact, expected, atol=1e-9)


def test_arc_integration_without_rotation_is_a_straight_line():
    pose = integrate_body_twist(Pose2D(0.0, 0.0, math.pi / 2), 1.0, 0.0, 0.0, 2.0)
    np.testing.assert_allclose(pose, (0.0, 2.0, math.pi / 2), atol=1e-12)


@given(st.floats(-1e4, 1e4, allow_nan=False))
def test_wrap_angle_range_and_identity(a):
    w = wrap_angle(a)
    assert -math.pi < w <= math.pi
    assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-9)
    assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-9)


def test_wrap_angle_at_pi():
    assert wrap_angle(math.pi) == pytest.approx(math.pi)
    assert wrap_angle(-math.pi) == pytest.approx(math.pi)
    assert angle_difference(math.radians(179), math.radians(-179)) == pytest.approx(
        math.radians(-2), abs=1e-12
    )


@given(st.lists(st.floats(-1e4, 1e4, allow_nan=False), min_size=1, max_size=20))
def test_wrap_angles_is_wrap_angle_elementwise(values):
    wrapped = wrap_angles(np.array(values))
    assert all(-math.pi < w <= math.pi for w in wrapped)
    np.testing.assert_allclose(wrapped, [wrap_angle(v) for v in values], atol=1e-9)
