"""Planar angle helpers: every heading comparison in omni_base goes through ``wrap_angle``."""

import math

import numpy as np

TWO_PI = 2.0 * math.pi


def wrap_angle(angle_rad: float) -> float:
    """Wrap an angle into (-π, π] (errata 7: heading errors must be wrapped)."""
    wrapped = math.fmod(angle_rad + math.pi, TWO_PI)
    if wrapped <= 0.0:
        wrapped += TWO_PI
    return wrapped - math.pi


def angle_difference(a_rad: float, b_rad: float) -> float:
    """Shortest signed rotation a − b, in (-π, π]."""
    return wrap_angle(a_rad - b_rad)


def wrap_angles(angles_rad: np.ndarray) -> np.ndarray:
    """``wrap_angle`` for an array: every element into (−π, π]."""
    wrapped = np.mod(angles_rad + np.pi, TWO_PI) - np.pi
    wrapped[wrapped == -np.pi] = np.pi
    return wrapped
