"""``PoseController.step`` vectorised over the runs of a batch (``omni_base.sim.batch``): per-run
gains and goals, laws (15), (16) and (18), the same numbers as the scalar controller."""

from __future__ import annotations

import math

import numpy as np

from omni_base.angles import wrap_angles
from omni_base.control import ControllerConfig
from omni_base.kinematics import BaseGeometry
from omni_base.sim.dynamics import motor_matrix
from omni_base.trajectory import Trajectory

_PI = math.pi


def wrap_like_the_controller(a: np.ndarray) -> np.ndarray:
    """Wrap into (−π, π] as ``PoseController`` does: values already inside are left as they are."""
    outside = (a > _PI) | (a <= -_PI)
    if outside.any():
        return np.where(outside, wrap_angles(a), a)
    return a


class BatchController:
    """``PoseController.step`` for many runs: per-run gains and goals, one trajectory or none.

    Per-axis quantities are 3×runs arrays and wheel speeds n×runs, so each step is a few dozen
    numpy operations whatever the number of runs; they write into buffers allocated once (a
    fresh temporary costs several times the arithmetic on arrays of a few thousand floats).
    """

    def __init__(
        self,
        geometry: BaseGeometry,
        config: ControllerConfig,
        kp: np.ndarray,
        ki: np.ndarray,
        goals: np.ndarray | None,
        trajectory: Trajectory | None,
    ) -> None:
        runs, n = kp.shape[0], geometry.n_wheels
        self.rows = motor_matrix(geometry)  # n×3: (vx, vy, ωz) → ω
        self.kp, self.ki = kp.T.copy(), ki.T.copy()
        self.limits = np.array(config.integral_limit)[:, None]
        self.saturation = np.array(config.saturation)[:, None]
        self.max_speed = config.max_wheel_speed_rad_s
        self.saturated_law = config.law == "saturated" and trajectory is None
        self.goals = None if goals is None else goals.T.copy()
        self.trajectory = trajectory
        self.integral = np.zeros((3, runs))
        self.last_error = np.zeros((3, runs))
        self.limited = np.zeros(runs, dtype=bool)
        self.last_t: float | None = None
        self._error = np.zeros((3, runs))
        self._spare = np.zeros((3, runs))
        self._u = np.zeros((3, runs))
        self._tmp = np.zeros((3, runs))
        self._body = np.zeros((3, runs))
        self._speeds_out = np.zeros((n, runs))
        self._abs = np.zeros((n, runs))
        self._peak = np.zeros(runs)
        self._heading = np.zeros(runs)
        self._c = np.zeros(runs)
        self._s = np.zeros(runs)
        self._t1 = np.zeros(runs)
        self._mask = np.zeros(runs, dtype=bool)
        self._ff = np.zeros((3, 1))

    def _speeds(self, heading: np.ndarray, u: np.ndarray, out: np.ndarray) -> np.ndarray:
        c, s, t1, body = self._c, self._s, self._t1, self._body
        np.cos(heading, out=c)
        np.sin(heading, out=s)
        np.multiply(c, u[0], out=body[0])
        np.multiply(s, u[1], out=t1)
        body[0] += t1
        np.multiply(c, u[1], out=body[1])
        np.multiply(s, u[0], out=t1)
        body[1] -= t1
        body[2] = u[2]
        return np.matmul(self.rows, body, out=out)

    def step(
        self, x: np.ndarray, y: np.ndarray, theta: np.ndarray, t_s: float, hold_s: float
    ) -> tuple[np.ndarray, tuple]:
        """Wheel speeds (n×runs, a buffer reused next step) and the reference (xd, yd, θd)."""
        if self.trajectory is not None:
            reference, feed_forward = self.trajectory.sample(t_s)
            xd, yd, thd = reference
            ff = self._ff
            ff[:, 0] = feed_forward
        else:
            xd, yd, thd = self.goals
            ff = 0.0
        dt = 0.0 if self.last_t is None else t_s - self.last_t
        self.last_t = t_s
        error = self._error
        np.subtract(x, xd, out=error[0])
        np.subtract(y, yd, out=error[1])
        np.subtract(theta, thd, out=error[2])
        outside = (error[2] > _PI) | (error[2] <= -_PI)
        if outside.any():
            error[2] = np.where(outside, wrap_angles(error[2]), error[2])
        if dt > 0.0 and not self.saturated_law:
            updated = self._spare
            np.add(self.last_error, error, out=updated)
            updated *= 0.5 * dt
            updated += self.integral
            np.maximum(updated, -self.limits, out=updated)
            np.minimum(updated, self.limits, out=updated)
            if self.limited.any():
                np.copyto(updated, self.integral, where=self.limited)
            self._spare, self.integral = self.integral, updated
        # The error becomes last_error; the old last_error's buffer takes the next error.
        self._error, self.last_error = self.last_error, error
        u, tmp = self._u, self._tmp
        if self.saturated_law:
            np.maximum(error, -self.saturation, out=tmp)
            np.minimum(tmp, self.saturation, out=tmp)
            np.multiply(self.kp, tmp, out=u)
            np.negative(u, out=u)
        else:
            np.multiply(self.kp, error, out=u)
            np.subtract(ff, u, out=u)
            np.multiply(self.ki, self.integral, out=tmp)
            u -= tmp
        half_hold = 0.5 * hold_s
        heading = self._heading
        np.multiply(u[2], half_hold, out=heading)
        heading += theta
        speeds = self._speeds(heading, u, self._speeds_out)
        max_speed = self.max_speed
        if max_speed != math.inf:
            peak = np.abs(speeds, out=self._abs).max(axis=0, out=self._peak)
            over = np.greater(peak, max_speed, out=self._mask)
            if over.any():
                factor = np.where(over, max_speed / np.where(over, peak, 1.0), 1.0)
                again = self._speeds(theta + factor * u[2] * half_hold, u, np.empty_like(speeds))
                peak2 = np.abs(again).max(axis=0)
                scale = np.where(over & (peak2 > max_speed), max_speed / peak2, 1.0)
                np.copyto(speeds, again * scale, where=over)
                self.limited = scale < 1.0
            elif self.limited.any():
                self.limited = np.zeros_like(over)
        return speeds, (xd, yd, thd)
