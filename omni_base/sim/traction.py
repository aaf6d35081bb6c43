"""Wheel–floor traction with slip: the contact force limited by friction (docs/dynamics.md).

Each wheel's contact pushes the base along the wheel's drive direction with

    F_i = μ·N_i·tanh(s_i / v_s),   s_i = R·ω_i − R·(G·v)_i                                 (T1)

s_i the slip speed (the wheel's rim speed minus the contact point's speed over the floor, both
along the drive direction, motor sign), N_i = m·g/n the wheel's share of the weight (the centre
of mass at the centre, no load transfer when accelerating), μ the floor's friction coefficient
and v_s the slip speed over which the contact goes from rolling to sliding. The tanh is smooth
(one curve for rolling, creep and sliding, no switch to chatter at 1 ms substeps) and never
exceeds μN. Across the drive direction the rollers roll freely: the only force there would be
their rolling resistance, which is part of the wheel's Coulomb friction already; a roller never
needs more than μN, so it never slides, and (T1) is the whole contact.

With the wheel's rotation ω_i its own state, the substep (trapezoidal on the linear terms, as
the rigid model's D7) is linear in x = [v', ω', λ] but for F(s'):

    A·x = b + h·B·F(s'),  s' = C·x,  B = −Cᵀ                                               (T2)

so s' = s_free − Mo·F(s'), Mo = h·C·A⁻¹·Cᵀ (the contacts' mobility over the substep, positive
definite): n equations per run, solved by Newton's method with a backtracking line search
(implicit in the stiff force, so stable at any μN/v_s; the line search keeps Newton from
overshooting the tanh's knee).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from omni_base.sim.stiction import MAX_STICK_ITERATIONS, stick_events

GRAVITY_M_S2 = 9.80665
_NEWTON_ITERATIONS = 40
_BACKTRACKS = 30
_SLIP_TOLERANCE_M_S = 1e-13  # the residual of (T2) at convergence, m/s
_HELD_SLIP = 1e-6  # × v_s: below this creep under wheels that all stick, the base is at rest


def traction_force_n(
    slip_m_s: np.ndarray, limit_n: np.ndarray, slip_speed_m_s: float
) -> np.ndarray:
    """(T1): the contact force (N, on the base along the drive direction) at a slip speed."""
    return limit_n * np.tanh(slip_m_s / slip_speed_m_s)


def traction_stiffness_n_s_per_m(
    slip_m_s: np.ndarray, limit_n: np.ndarray, slip_speed_m_s: float
) -> np.ndarray:
    """dF/ds of (T1), N·s/m (≥ 0)."""
    t = np.tanh(slip_m_s / slip_speed_m_s)
    return limit_n / slip_speed_m_s * (1.0 - t * t)


def solve_slip(
    free_slip_m_s: np.ndarray,
    mobility: np.ndarray,
    limit_n: np.ndarray,
    slip_speed_m_s: float,
    guess_m_s: np.ndarray,
) -> np.ndarray:
    """The slip speeds s (B×n) with s = s_free − Mo·F(s) (T2), from a guess (last substep's)."""
    s = guess_m_s.copy()
    eye = np.eye(s.shape[1])

    def residual(x: np.ndarray) -> np.ndarray:
        force = traction_force_n(x, limit_n, slip_speed_m_s)
        return x - free_slip_m_s + np.einsum("bij,bj->bi", mobility, force)

    g = residual(s)
    norm = np.einsum("bi,bi->b", g, g)
    for _ in range(_NEWTON_ITERATIONS):
        if np.max(np.abs(g)) < _SLIP_TOLERANCE_M_S:
            break
        k = traction_stiffness_n_s_per_m(s, limit_n, slip_speed_m_s)
        jacobian = eye + mobility * k[:, None, :]
        step = -np.linalg.solve(jacobian, g[:, :, None])[:, :, 0]
        alpha = np.ones(s.shape[0])
        for _ in range(_BACKTRACKS):
            trial = s + alpha[:, None] * step
            g_trial = residual(trial)
            norm_trial = np.einsum("bi,bi->b", g_trial, g_trial)
            worse = norm_trial > norm * (1.0 - 1e-4 * alpha) + 1e-300
            if not worse.any():
                break
            alpha = np.where(worse, 0.5 * alpha, alpha)
        s, g, norm = trial, g_trial, norm_trial
    return s


class SlipContact:
    """The traction state and the substep of the model with slip (``DynamicsCore`` owns one)."""

    def __init__(
        self,
        runs: int,
        n: int,
        friction_coefficient: float,
        slip_speed_m_s: float,
        mass_kg: np.ndarray,
        motor_rows: np.ndarray,
    ) -> None:
        self.limit_n = np.repeat((friction_coefficient * mass_kg * GRAVITY_M_S2 / n)[:, None], n, 1)
        self.slip_speed_m_s = slip_speed_m_s
        # G = P(0)·diag(sign)/R row by row, P's drive direction a unit vector: R per run and
        # wheel from G itself (a batch's runs may each have their own wheels).
        self.radius_m = 1.0 / np.linalg.norm(motor_rows[:, :, :2], axis=2)
        self.contact_rows = self.radius_m[:, :, None] * motor_rows  # contact speeds = this·v
        m = 3 + 2 * n
        self.c_mat = np.zeros((runs, n, m))  # s = C·x = R·ω' − R·G·v'
        self.c_mat[:, :, :3] = -self.contact_rows
        self.c_mat[:, :, 3 : 3 + n] = self.radius_m[:, :, None] * np.eye(n)
        self.c_transposed = np.ascontiguousarray(np.transpose(self.c_mat, (0, 2, 1)))
        self.slip_m_s = np.zeros((runs, n))
        self.contact_travel_m = np.zeros((runs, n))  # ∫ R·(G·v) dt: what the floor saw

    def force_n(self) -> np.ndarray:
        """The contact forces now (B×n, N), from the last substep's slip."""
        return traction_force_n(self.slip_m_s, self.limit_n, self.slip_speed_m_s)


def slip_substep(core: Any, h: float) -> None:  # a DynamicsCore (it imports this module)
    """One substep of the model with slip: body and wheels their own states, joined by (T1).

    Body:  (M_b + ½h·C)·v' = (M_b − ½h·C)·v + h·R·Gᵀ·F
    Wheel: (J + ½h·d)·ω' + h·λ = (J − ½h·d)·ω + h·(τ − f_c·sign ω) − h·R·F
    with λ the holding torque of a stuck (or stalled) wheel, ω' = 0, as in (D8).
    """
    contact: SlipContact = core.slip
    runs, n = core.runs, core.n
    m = 3 + 2 * n
    v, w = core.twist, core.wheel_speeds
    locked = core.locked
    stuck = core.stuck | locked
    enabled = core.enabled
    damping = np.where(enabled[:, None], core.wheel_damping_on, core.wheel_damping_off)
    torque = np.where(enabled[:, None], core.torque_per_duty, 0.0) * core.duty
    coriolis = np.zeros((runs, 3, 3))
    mw = core.mass * v[:, 2]
    coriolis[:, 0, 1] = -mw
    coriolis[:, 1, 0] = mw
    half = 0.5 * h
    radius, contact_rows, c_mat = contact.radius_m, contact.contact_rows, contact.c_mat
    rhs = np.empty((runs, m, 1 + n))
    rhs[:, :, 1:] = -h * contact.c_transposed  # h·B = −h·Cᵀ (T2)
    inertia = core.wheel_inertia
    a = np.zeros((runs, m, m))
    a[:, :3, :3] = core.body_mass + half * coriolis
    wheel = np.arange(n)
    a[:, 3 + wheel, 3 + wheel] = inertia + half * damping
    b = np.zeros((runs, m))
    b[:, :3] = np.einsum("bij,bj->bi", core.body_mass - half * coriolis, v)
    friction_sign = np.sign(w)
    for _ in range(MAX_STICK_ITERATIONS):
        free = ~stuck
        coulomb = np.where(free, core.coulomb * friction_sign, 0.0)
        b[:, 3 : 3 + n] = (inertia - half * damping) * w + h * (torque - coulomb)
        a[:, 3 + wheel, 3 + n + wheel] = h * stuck
        a[:, 3 + n + wheel, 3 + wheel] = stuck
        a[:, 3 + n + wheel, 3 + n + wheel] = free
        rhs[:, :, 0] = b
        z = np.linalg.solve(a, rhs)
        x0, y = z[:, :, 0], z[:, :, 1:]
        free_slip = np.einsum("bij,bj->bi", c_mat, x0)
        mobility = -np.einsum("bij,bjk->bik", c_mat, y)
        s = solve_slip(
            free_slip, mobility, contact.limit_n, contact.slip_speed_m_s, contact.slip_m_s
        )
        force = traction_force_n(s, contact.limit_n, contact.slip_speed_m_s)
        x = x0 + np.einsum("bij,bj->bi", y, force)
        v_new, w_new, holding = x[:, :3], x[:, 3 : 3 + n], x[:, 3 + n :]
        changed, friction_sign, stuck = stick_events(
            stuck, holding, w_new, friction_sign, core.static, locked
        )
        if not changed:
            break
    w_new = np.where(stuck, 0.0, w_new)
    # All wheels held and the floor's creep under them decayed to nothing: the floor holds the
    # base, exactly at rest (as the rigid model's, D8), so a base at rest stays bit-for-bit still.
    s = radius * w_new - np.einsum("bij,bj->bi", contact_rows, v_new)
    held = stuck.all(axis=1) & (np.abs(s).max(axis=1) < _HELD_SLIP * contact.slip_speed_m_s)
    v_new = np.where(held[:, None], 0.0, v_new)
    s = np.where(held[:, None], 0.0, s)
    core.stuck = stuck
    core.wheel_angles += half * (w + w_new)
    mean = 0.5 * (v + v_new)
    contact.contact_travel_m += h * np.einsum("bij,bj->bi", contact_rows, mean)
    contact.slip_m_s = s
    core.advance_poses(mean * h)
    core.twist, core.wheel_speeds = v_new, w_new
