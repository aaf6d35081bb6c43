"""Kinematic model of an omnidirectional base with N >= 3 omni wheels (paper eq. 2-6, 12).

Wheel i sits at body angle α_i at distance L from the centre and drives along the direction 90°
counter-clockwise from its radius (errata 2). Its rim speed is

    V_i = R·ω_i = −sin(θ+α_i)·ẋ + cos(θ+α_i)·ẏ + L·θ̇            (eq. 6, one row of P(θ))

which for the paper's layout α = (0°, 120°, 240°) is exactly the matrix P(θ) of eq. (6), with the
minus sign of errata 1 in row 3. The world-frame inverse is eq. (12); for the paper's layout it is
the printed closed form P⁻¹(θ), otherwise the least-squares (pseudo-) inverse.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

PAPER_WHEEL_ANGLES_RAD: tuple[float, float, float] = (0.0, 2.0 * math.pi / 3.0, 4.0 * math.pi / 3.0)


class Pose2D(NamedTuple):
    """Planar pose in a world frame: metres and radians."""

    x: float
    y: float
    theta: float


class Velocity2D(NamedTuple):
    """Planar velocity [ẋ ẏ θ̇]: m/s and rad/s, in whichever frame the caller states."""

    x_dot: float
    y_dot: float
    theta_dot: float


class GeometryError(ValueError):
    """The wheel layout cannot move the base in the plane, or a dimension is invalid."""


def _is_paper_layout(angles: Sequence[float]) -> bool:
    return len(angles) == 3 and all(
        math.isclose(a, b, abs_tol=1e-12) for a, b in zip(angles, PAPER_WHEEL_ANGLES_RAD)
    )


@dataclass(frozen=True)
class BaseGeometry:
    """Wheel radius R, centre-to-wheel distance L, wheel angles α_i and motor mounting signs.

    ``wheel_signs[i] = -1`` marks a motor mounted reversed: positive motor speed then drives the
    rim backwards along D_i. Wheel speeds here are wheel-shaft rad/s in each motor's sign,
    ω_i = sign_i·V_i/R (a gear ratio only matters at the encoder, see ``EncoderConfig``).
    """

    wheel_radius_m: float = 0.05
    base_radius_m: float = 0.23
    wheel_angles_rad: tuple[float, ...] = PAPER_WHEEL_ANGLES_RAD
    wheel_signs: tuple[int, ...] = (1, 1, 1)
    _body_matrix: np.ndarray = field(init=False, repr=False, compare=False)
    _body_inverse: np.ndarray = field(init=False, repr=False, compare=False)
    _paper_layout: bool = field(init=False, repr=False, compare=False)
    _motor_rows: tuple[tuple[float, float, float], ...] = field(
        init=False, repr=False, compare=False
    )
    _twist_rows: tuple[tuple[float, ...], ...] = field(init=False, repr=False, compare=False)
    _world_to_wheels: Callable[[float, float, float, float], tuple[float, ...]] = field(
        init=False, repr=False, compare=False
    )

    def __post_init__(self) -> None:
        for name in ("wheel_radius_m", "base_radius_m"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
                raise GeometryError(f"{name} must be a finite positive number, got {value!r}")
        angles = tuple(float(a) for a in self.wheel_angles_rad)
        signs = tuple(int(s) for s in self.wheel_signs)
        if len(angles) < 3:
            raise GeometryError(f"need at least 3 wheels, got {len(angles)} wheel angles")
        if not all(math.isfinite(a) for a in angles):
            raise GeometryError(f"wheel_angles_rad must be finite, got {angles}")
        if len(signs) != len(angles):
            raise GeometryError(
                f"wheel_signs has {len(signs)} entries but there are {len(angles)} wheels"
            )
        if any(s not in (1, -1) for s in signs):
            raise GeometryError(f"wheel_signs entries must be +1 or -1, got {signs}")
        object.__setattr__(self, "wheel_angles_rad", angles)
        object.__setattr__(self, "wheel_signs", signs)
        body = _rim_matrix(0.0, angles, float(self.base_radius_m))
        if np.linalg.matrix_rank(body, tol=1e-9) < 3:
            raise GeometryError(
                f"wheel angles {angles} cannot move the base in the plane: P(θ) has rank "
                f"{np.linalg.matrix_rank(body, tol=1e-9)} < 3 (wheels must not all be parallel)"
            )
        body_inverse = np.linalg.pinv(body)
        object.__setattr__(self, "_body_matrix", body)
        object.__setattr__(self, "_body_inverse", body_inverse)
        object.__setattr__(self, "_paper_layout", _is_paper_layout(angles))
        # Per-wheel coefficients folded with sign/R once, so the hot path is plain float math.
        r, L = float(self.wheel_radius_m), float(self.base_radius_m)
        motor_rows = tuple(
            (-math.sin(a) * sg / r, math.cos(a) * sg / r, L * sg / r)
            for a, sg in zip(angles, signs)
        )
        inverse = body_inverse * (np.array(signs, dtype=float) * r)
        object.__setattr__(self, "_motor_rows", motor_rows)
        object.__setattr__(self, "_world_to_wheels", _wheel_speeds_function(motor_rows))
        object.__setattr__(self, "_twist_rows", tuple(tuple(map(float, row)) for row in inverse))

    @property
    def n_wheels(self) -> int:
        return len(self.wheel_angles_rad)

    # --- world frame, eq. (6) and (12) -------------------------------------------------------
    def rim_matrix(self, theta_rad: float) -> np.ndarray:
        """P(θ) of eq. (6): rim speeds V = P(θ)·[ẋ ẏ θ̇] (world-frame velocity)."""
        return _rim_matrix(theta_rad, self.wheel_angles_rad, self.base_radius_m)

    def inverse_rim_matrix(self, theta_rad: float) -> np.ndarray:
        """P⁻¹(θ) of eq. (12); closed form for the paper's layout, least squares otherwise."""
        if self._paper_layout:
            L = self.base_radius_m
            s0, c0 = math.sin(theta_rad), math.cos(theta_rad)
            sm, cm = math.sin(math.pi / 3 - theta_rad), math.cos(math.pi / 3 - theta_rad)
            sp, cp = math.sin(math.pi / 3 + theta_rad), math.cos(math.pi / 3 + theta_rad)
            k = 2.0 / 3.0
            return np.array(
                [
                    [-k * s0, -k * sm, k * sp],
                    [k * c0, -k * cm, -k * cp],
                    [1 / (3 * L), 1 / (3 * L), 1 / (3 * L)],
                ]
            )
        c, s = math.cos(theta_rad), math.sin(theta_rad)
        rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return rotation @ self._body_inverse

    def wheel_speeds_from_world(
        self, theta_rad: float, x_dot: float, y_dot: float, theta_dot: float
    ) -> tuple[float, ...]:
        """Motor speeds ω_i = sign_i·V_i/R (rad/s) for a world-frame velocity, eq. (6)."""
        return self._world_to_wheels(theta_rad, x_dot, y_dot, theta_dot)

    def wheel_speeds_function(self) -> Callable[[float, float, float, float], tuple[float, ...]]:
        """``wheel_speeds_from_world`` as a plain function, for loops that call it every step."""
        return self._world_to_wheels

    def world_velocity_from_wheels(
        self, theta_rad: float, wheel_speeds_rad_s: Sequence[float]
    ) -> Velocity2D:
        """World-frame [ẋ ẏ θ̇] from motor speeds, eq. (12)."""
        vx, vy, wz = self.body_twist_from_wheels(wheel_speeds_rad_s)
        c, s = math.cos(theta_rad), math.sin(theta_rad)
        return Velocity2D(c * vx - s * vy, s * vx + c * vy, wz)

    # --- body frame (REP-103 base_link: x forward, y left, z up) ---------------------------
    def wheel_speeds_from_body(self, vx: float, vy: float, wz: float) -> tuple[float, ...]:
        """Motor speeds (rad/s) for a body twist (m/s, m/s, rad/s): P(0)·[vx vy ωz] / R."""
        return tuple(a * vx + b * vy + c * wz for a, b, c in self._motor_rows)

    def body_twist_from_wheels(self, wheel_speeds_rad_s: Sequence[float]) -> Velocity2D:
        """Body twist (vx, vy, ωz) from motor speeds: least-squares inverse of P(0)."""
        if len(wheel_speeds_rad_s) != self.n_wheels:
            raise ValueError(
                f"expected {self.n_wheels} wheel speeds, got {len(wheel_speeds_rad_s)}"
            )
        rx, ry, rw = self._twist_rows
        w = [float(v) for v in wheel_speeds_rad_s]
        return Velocity2D(
            sum(c * v for c, v in zip(rx, w)),
            sum(c * v for c, v in zip(ry, w)),
            sum(c * v for c, v in zip(rw, w)),
        )


def _wheel_speeds_function(
    motor_rows: tuple[tuple[float, float, float], ...],
) -> Callable[[float, float, float, float], tuple[float, ...]]:
    """``speeds_at(theta, x_dot, y_dot, theta_dot)``: motor speeds for a world velocity (eq. 6).

    A closure over the per-wheel coefficients, three wheels unrolled: a controller calls it every
    control step.
    """
    cos, sin = math.cos, math.sin  # closure cells: cheaper than math.cos looked up each call
    if len(motor_rows) == 3:
        (a1, b1, c1), (a2, b2, c2), (a3, b3, c3) = motor_rows

        def speeds_at(heading: float, ux: float, uy: float, ut: float) -> tuple[float, ...]:
            c = cos(heading)
            s = sin(heading)
            vx = c * ux + s * uy
            vy = c * uy - s * ux
            return (
                a1 * vx + b1 * vy + c1 * ut,
                a2 * vx + b2 * vy + c2 * ut,
                a3 * vx + b3 * vy + c3 * ut,
            )

        return speeds_at

    def speeds_at_n(heading: float, ux: float, uy: float, ut: float) -> tuple[float, ...]:
        c = cos(heading)
        s = sin(heading)
        vx = c * ux + s * uy
        vy = c * uy - s * ux
        return tuple([a * vx + b * vy + w * ut for a, b, w in motor_rows])

    return speeds_at_n


def _rim_matrix(theta_rad: float, angles: Sequence[float], base_radius_m: float) -> np.ndarray:
    return np.array(
        [[-math.sin(theta_rad + a), math.cos(theta_rad + a), base_radius_m] for a in angles]
    )


def integrate_body_twist(pose: Pose2D, vx: float, vy: float, wz: float, dt_s: float) -> Pose2D:
    """Exact pose after holding a body twist for dt (the path is an arc, not a chord).

    The heading is left unwrapped on purpose: callers that publish it wrap it, and an unwrapped
    heading keeps integrals and trajectories continuous across ±π.
    """
    dtheta = wz * dt_s
    half = 0.5 * dtheta
    # sinc(half) keeps the formula exact and finite as ωz → 0.
    scale = 1.0 - half * half / 6.0 if abs(half) < 1e-4 else math.sin(half) / half
    heading = pose.theta + half
    c, s = math.cos(heading), math.sin(heading)
    dx_b, dy_b = vx * dt_s * scale, vy * dt_s * scale
    return Pose2D(pose.x + c * dx_b - s * dy_b, pose.y + s * dx_b + c * dy_b, pose.theta + dtheta)
