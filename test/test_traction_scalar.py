"""The one-run substep in floats (omni_base.sim.traction_scalar) against the batch substep it
stands in for: the same state after one substep from any state, and the same closed loop (the
slip solve alone: test_traction.py)."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from omni_base.kinematics import BaseGeometry
from omni_base.sim.dynamics import DynamicPlant, DynamicPlantConfig, DynamicsCore
from omni_base.sim.traction import slip_substep
from omni_base.sim.traction_scalar import ScalarSlipSubstep

GEOMETRY = BaseGeometry()
STATE = ("pose", "twist", "wheel_speeds", "wheel_angles", "stuck")


def _core(mu: float, coulomb: tuple[float, float, float]) -> DynamicsCore:
    config = DynamicPlantConfig(
        floor_friction_coefficient=mu,
        coulomb_friction_nm=coulomb,
        static_friction_nm=tuple(1.5 * c for c in coulomb),
    )
    law = lambda targets, measured: np.zeros_like(targets)  # noqa: E731 - duties set by hand
    return DynamicsCore(GEOMETRY, config, np.zeros((1, 3)), law)


speeds = st.floats(-30.0, 30.0, allow_nan=False)
body = st.floats(-1.5, 1.5, allow_nan=False)


@settings(max_examples=150, deadline=None)
@given(
    mu=st.sampled_from([0.05, 0.2, 0.7, 1.5]),
    coulomb=st.tuples(*[st.floats(0.0, 0.2)] * 3),
    twist=st.tuples(body, body, st.floats(-6.0, 6.0)),
    wheels=st.tuples(speeds, speeds, speeds),
    stuck=st.tuples(*[st.booleans()] * 3),
    locked=st.tuples(*[st.booleans()] * 3),
    duty=st.tuples(*[st.floats(-1.0, 1.0)] * 3),
    enabled=st.booleans(),
    guess=st.tuples(*[st.floats(-0.5, 0.5)] * 3),
    h=st.sampled_from([1e-3, 2.5e-4, 3.7e-5]),
)
def test_one_substep_in_floats_is_the_batch_substep(
    mu, coulomb, twist, wheels, stuck, locked, duty, enabled, guess, h
) -> None:
    """From any state (moving, stuck, stalled, driven or not, any grip) one substep of each
    gives the same state: within 1e-9 relative (rounding of a different order of operations);
    the stuck set exactly."""
    batch = _core(mu, coulomb)
    batch.twist = np.array([twist])
    batch.wheel_speeds = np.array([[0.0 if s else w for s, w in zip(stuck, wheels)]])
    batch.stuck = np.array([stuck])
    batch.locked = np.array([locked])
    batch.duty = np.array([duty])
    batch.enabled[:] = enabled
    batch.slip.slip_m_s = np.array([guess])
    scalar = copy.deepcopy(batch)
    slip_substep(batch, h)
    ScalarSlipSubstep(scalar).step(scalar, h)
    assert np.array_equal(batch.stuck, scalar.stuck)
    for name in STATE[:-1]:
        a, b = getattr(batch, name), getattr(scalar, name)
        assert np.allclose(a, b, rtol=1e-9, atol=1e-12), (name, a, b)
    assert np.allclose(batch.slip.slip_m_s, scalar.slip.slip_m_s, rtol=1e-9, atol=1e-12)
    assert np.allclose(batch.slip.contact_travel_m, scalar.slip.contact_travel_m, atol=1e-15)


@pytest.mark.parametrize("mu", [0.2, 1.5])
def test_a_closed_loop_in_floats_is_the_batch_closed_loop(mu: float) -> None:
    """2 s of the board's loop: a hard start, a reversal, a stop (slip on the low-grip floor);
    the pose within 1 µm and 1 µrad of the batch substep's."""
    plants = [DynamicPlant(GEOMETRY, DynamicPlantConfig(floor_friction_coefficient=mu))]
    plants.append(copy.deepcopy(plants[0]))
    plants[1].core._scalar_slip = None  # the batch substep
    assert plants[0].core._scalar_slip is not None
    for plant in plants:
        for k in range(100):
            command = (12.0, -6.0, 3.0) if k < 40 else ((-8.0, 8.0, 0.0) if k < 70 else (0,) * 3)
            plant.step(command, 0.02)
    a, b = (tuple(p.pose) for p in plants)
    assert a[:2] == pytest.approx(b[:2], abs=1e-6) and a[2] == pytest.approx(b[2], abs=1e-6)
    assert math.dist(a[:2], (0.0, 0.0)) > 0.05  # it went somewhere
