"""The substep of the model with slip for one run, in Python floats.

The same equations as ``omni_base.sim.traction.slip_substep`` (T1, T2 and the stick rules of
D8), solved by blocks: the body's 3×3 operator M_b + ½h·C is inverted in closed form (M_b is
diag(m, m, I_z), C the Coriolis skew), each wheel's row is a division, and the n contact slips
are found by the same damped Newton iteration on an n×n system. A 3-wheel substep is a few
hundred float operations, where numpy's fixed cost per call on arrays this small is most of
the batch substep's time: the coupled twin and the scalar plant (one run) spend their time in
physics otherwise. The batch substep stays the reference; a test holds the two together.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from omni_base.sim.stiction import MAX_STICK_ITERATIONS, stick_events_one
from omni_base.sim.traction import (
    _BACKTRACKS,
    _HELD_SLIP,
    _NEWTON_ITERATIONS,
    _SLIP_TOLERANCE_M_S,
)


def _dot3(a: list[float] | tuple[float, ...], b: list[float] | tuple[float, ...]) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _sign(x: float) -> float:
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


def _solve(matrix: list[list[float]], rhs: list[float]) -> list[float]:
    """x with matrix·x = rhs: Gaussian elimination with partial pivoting (n small)."""
    n = len(rhs)
    a = [[*row, b] for row, b in zip(matrix, rhs)]
    for col in range(n):
        pivot = max(range(col, n), key=lambda r: abs(a[r][col]))
        if a[pivot][col] == 0.0:
            raise np.linalg.LinAlgError("singular contact Jacobian")
        a[col], a[pivot] = a[pivot], a[col]
        top = a[col]
        inv = 1.0 / top[col]
        for r in range(col + 1, n):
            row = a[r]
            f = row[col] * inv
            if f:
                for c in range(col, n + 1):
                    row[c] -= f * top[c]
    x = [0.0] * n
    for r in range(n - 1, -1, -1):
        row = a[r]
        total = row[n]
        for c in range(r + 1, n):
            total -= row[c] * x[c]
        x[r] = total / row[r]
    return x


def solve_slip_one(
    free_slip: list[float],
    mobility: list[list[float]],
    limit_n: list[float],
    slip_speed_m_s: float,
    guess: list[float],
) -> list[float]:
    """``traction.solve_slip`` for one run: s = s_free − Mo·F(s), from a guess."""
    n = len(free_slip)
    rng = range(n)

    def residual(x: list[float]) -> list[float]:
        force = [limit * math.tanh(v / slip_speed_m_s) for limit, v in zip(limit_n, x)]
        out = []
        for v, free, row in zip(x, free_slip, mobility):
            total = v - free
            for mo, f in zip(row, force):
                total += mo * f
            out.append(total)
        return out

    s = list(guess)
    g = residual(s)
    norm = sum(v * v for v in g)
    for _ in range(_NEWTON_ITERATIONS):
        if max(abs(v) for v in g) < _SLIP_TOLERANCE_M_S:
            break
        k = []
        for j in rng:
            t = math.tanh(s[j] / slip_speed_m_s)
            k.append(limit_n[j] / slip_speed_m_s * (1.0 - t * t))
        jacobian = [[(1.0 if i == j else 0.0) + mobility[i][j] * k[j] for j in rng] for i in rng]
        step = _solve(jacobian, g)
        alpha = 1.0
        for _ in range(_BACKTRACKS):
            trial = [s[i] - alpha * step[i] for i in rng]
            g_trial = residual(trial)
            norm_trial = sum(v * v for v in g_trial)
            if not norm_trial > norm * (1.0 - 1e-4 * alpha) + 1e-300:
                break
            alpha *= 0.5
        s, g, norm = trial, g_trial, norm_trial
    return s


class ScalarSlipSubstep:
    """The run's constants as floats, and ``step(core, h)``: one substep of run 0 of a
    one-run ``DynamicsCore`` with slip, its state read and written back as the batch's."""

    def __init__(self, core: Any) -> None:
        if core.runs != 1:
            raise ValueError(f"the scalar substep is for one run, got {core.runs}")
        contact = core.slip
        self.n = core.n
        self.mass = float(core.mass[0])
        self.yaw_inertia = float(core.body_mass[0, 2, 2])
        self.rows = contact.contact_rows[0].tolist()  # R·G, n×3
        self.radius = contact.radius_m[0].tolist()
        self.limit = contact.limit_n[0].tolist()
        self.slip_speed = float(contact.slip_speed_m_s)
        self.inertia = core.wheel_inertia[0].tolist()
        self.damping_on = core.wheel_damping_on[0].tolist()
        self.damping_off = core.wheel_damping_off[0].tolist()
        self.coulomb = core.coulomb[0].tolist()
        self.static = core.static[0].tolist()

    def step(self, core: Any, h: float) -> None:
        """One substep (``traction.slip_substep``'s equations, by blocks)."""
        contact = core.slip
        n, rng = self.n, range(self.n)
        rows, radius = self.rows, self.radius
        vx, vy, wz = core.twist[0].tolist()
        w = core.wheel_speeds[0].tolist()
        locked = core.locked[0].tolist()
        stuck = [bool(a or b) for a, b in zip(core.stuck[0].tolist(), locked)]
        enabled = bool(core.enabled[0])
        half = 0.5 * h
        if enabled:
            damping = self.damping_on
            full = core.torque_per_duty[0].tolist()
            torque = [t * d for t, d in zip(full, core.duty[0].tolist())]
        else:
            damping, torque = self.damping_off, [0.0] * n
        # Body: (M_b + ½h·C)⁻¹ in closed form, C = m·ω_z·[[0, −1, 0], [1, 0, 0], [0, 0, 0]].
        m, iz = self.mass, self.yaw_inertia
        a = half * m * wz
        det = m * m + a * a

        def body_solve(x: float, y: float, z: float) -> tuple[float, float, float]:
            return (m * x + a * y) / det, (m * y - a * x) / det, z / iz

        v_free = body_solve(m * vx + a * vy, m * vy - a * vx, iz * wz)
        per_force = [body_solve(h * r[0], h * r[1], h * r[2]) for r in rows]  # ∂v'/∂F_j
        body_mobility = [[_dot3(r, f) for f in per_force] for r in rows]
        wheel_lhs = [self.inertia[i] + half * damping[i] for i in rng]
        wheel_known = [(self.inertia[i] - half * damping[i]) * w[i] for i in rng]
        contact_free = [_dot3(r, v_free) for r in rows]
        friction_sign = [_sign(x) for x in w]
        guess = contact.slip_m_s[0].tolist()
        for _ in range(MAX_STICK_ITERATIONS):
            wheel_rhs = [
                wheel_known[i]
                + h * (torque[i] - (0.0 if stuck[i] else self.coulomb[i] * friction_sign[i]))
                for i in rng
            ]
            turning = [0.0 if stuck[i] else radius[i] / wheel_lhs[i] for i in rng]
            mobility = [row[:] for row in body_mobility]
            for i in rng:
                mobility[i][i] += h * radius[i] * turning[i]
            free_slip = [turning[i] * wheel_rhs[i] - contact_free[i] for i in rng]
            s = solve_slip_one(free_slip, mobility, self.limit, self.slip_speed, guess)
            force = [self.limit[i] * math.tanh(s[i] / self.slip_speed) for i in rng]
            wheel_net = [wheel_rhs[i] - h * radius[i] * force[i] for i in rng]
            v_new = list(v_free)
            for f, push in zip(force, per_force):
                v_new[0] += push[0] * f
                v_new[1] += push[1] * f
                v_new[2] += push[2] * f
            w_new = [0.0 if stuck[i] else wheel_net[i] / wheel_lhs[i] for i in rng]
            holding = [wheel_net[i] / h if stuck[i] else 0.0 for i in rng]
            if not stick_events_one(stuck, holding, w_new, friction_sign, self.static, locked):
                break
        w_new = [0.0 if stuck[i] else w_new[i] for i in rng]
        s = [radius[i] * w_new[i] - _dot3(rows[i], v_new) for i in rng]
        if all(stuck) and max(abs(x) for x in s) < _HELD_SLIP * self.slip_speed:
            v_new, s = [0.0, 0.0, 0.0], [0.0] * n
        mean = [0.5 * (p + q) for p, q in zip((vx, vy, wz), v_new)]
        core.stuck = np.array([stuck])
        core.wheel_angles += np.array([[half * (p + q) for p, q in zip(w, w_new)]])
        contact.contact_travel_m += np.array([[h * _dot3(r, mean) for r in rows]])
        contact.slip_m_s = np.array([s])
        advance_pose_one(core.pose, mean[0] * h, mean[1] * h, mean[2] * h)
        core.twist, core.wheel_speeds = np.array([v_new]), np.array([w_new])


def advance_pose_one(pose: np.ndarray, dx_b: float, dy_b: float, dtheta: float) -> None:
    """``dynamics._advance_poses`` for a one-run pose array (1×3), in place: the exact arc."""
    x, y, theta = pose[0].tolist()
    half = 0.5 * dtheta
    scale = 1.0 - half * half / 6.0 if abs(half) < 1e-4 else math.sin(half) / half
    heading = theta + half
    c, s = math.cos(heading), math.sin(heading)
    pose[0] = (x + (c * dx_b - s * dy_b) * scale, y + (s * dx_b + c * dy_b) * scale, theta + dtheta)
