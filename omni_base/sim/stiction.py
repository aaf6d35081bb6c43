"""The stuck set's events of (D8), after each solve of a substep (the rigid and the slip
substeps, batch and one run): a stuck wheel whose holding torque exceeds its breakaway torque
starts to turn that way (unless it is stalled); a turning wheel that reaches or crosses zero in
the substep stops and is checked for sticking in the next solve."""

from __future__ import annotations

import numpy as np

# Stick/slip passes per substep: each solve re-run with the stuck set its events changed.
MAX_STICK_ITERATIONS = 5


def stick_events(
    stuck: np.ndarray,
    holding_nm: np.ndarray,
    w_new: np.ndarray,
    friction_sign: np.ndarray,
    static_nm: np.ndarray,
    locked: np.ndarray,
) -> tuple[bool, np.ndarray, np.ndarray]:
    """(changed, friction signs, stuck set) after a solve (B×n arrays)."""
    breakaway = stuck & (np.abs(holding_nm) > static_nm) & ~locked
    arrives = ~stuck & (w_new * friction_sign <= 0.0)
    if not (breakaway.any() or arrives.any()):
        return False, friction_sign, stuck
    return (
        True,
        np.where(breakaway, np.sign(holding_nm), friction_sign),
        (stuck & ~breakaway) | arrives,
    )


def stick_events_one(
    stuck: list[bool],
    holding_nm: list[float],
    w_new: list[float],
    friction_sign: list[float],
    static_nm: list[float],
    locked: list[bool],
) -> bool:
    """``stick_events`` for one run's lists, updated in place; whether anything changed."""
    changed = False
    for i, was_stuck in enumerate(stuck):
        if was_stuck:
            torque = holding_nm[i]
            if abs(torque) > static_nm[i] and not locked[i]:
                friction_sign[i] = 1.0 if torque > 0.0 else -1.0
                stuck[i], changed = False, True
        elif w_new[i] * friction_sign[i] <= 0.0:
            stuck[i], changed = True, True
    return changed
