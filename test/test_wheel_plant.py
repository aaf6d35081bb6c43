"""The wheel-plant fit and the gain placement on synthetic data with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from omni_base.kinematics import BaseGeometry
from omni_base.sim.dynamics import DynamicPlantConfig, tuned_velocity_gains
from omni_base.velocity_loop import VelocityLoopGains
from omni_base.wheel_plant import (
    IdentificationError,
    WheelPlant,
    cascade_warning,
    closed_loop_bandwidth,
    fit_plant,
    fit_step,
    loop_poles,
    place_gains,
    speeds_from_angles,
    step_metrics,
)

CPR = 1200.0  # counts per wheel revolution (300 ppr × 4)


def synthetic_step(
    plant: WheelPlant,
    duty: float,
    duration_s: float = 2.0,
    dead_time_s: float = 0.006,
    period_s: float = 0.01,
    jitter_counts: int = 0,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Quantized wheel angles of τω̇ + ω = K·u − ω_c·sign(ω) after a step at t = 0 (the exact
    solution from rest: the wheel breaks away at once or never), sampled every ``period_s``."""
    rng = np.random.default_rng(seed)
    samples = np.arange(-0.05, duration_s, period_s)
    s = np.maximum(samples - dead_time_s, 0.0)
    tau = plant.time_constant_s
    angle_at = plant.steady_speed_rad_s(duty) * (s - tau * (-np.expm1(-s / tau)))
    counts = np.floor(angle_at * CPR / (2 * math.pi))
    if jitter_counts:
        counts += rng.integers(-jitter_counts, jitter_counts + 1, counts.size)
    return samples, counts * 2 * math.pi / CPR


REFERENCE = WheelPlant(30.6, 0.53, 0.044, 0.07)  # the dynamic model's 10 kg base, on the floor


def test_fit_recovers_a_known_step() -> None:
    t, theta = synthetic_step(REFERENCE, 0.3, duration_s=2.5)
    fit = fit_step(t, theta, 0.3)
    expected = REFERENCE.steady_speed_rad_s(0.3)
    assert fit.steady_speed_rad_s == pytest.approx(expected, rel=0.01)
    assert fit.time_constant_s == pytest.approx(0.53, rel=0.02)
    assert fit.dead_time_s == pytest.approx(0.006, abs=0.006)


@settings(max_examples=15, deadline=None)
@given(
    gain=st.floats(20.0, 60.0),
    tau=st.floats(0.05, 1.2),
    coulomb=st.floats(0.0, 0.08),
    seed=st.integers(0, 1000),
)
def test_fit_plant_within_five_percent(gain: float, tau: float, coulomb: float, seed: int) -> None:
    """K and τ come back within 5 % (the done-when bound is 10 %) from 300 ppr counts every
    10 ms with ±1 count of jitter, whatever the plant."""
    truth = WheelPlant(gain, tau, coulomb, coulomb * 1.3)
    steps = []
    for i, duty in enumerate((0.2, -0.2, 0.3, -0.3, 0.4)):
        t, theta = synthetic_step(truth, duty, 2.5 * tau + 0.5, jitter_counts=1, seed=seed + i)
        steps.append(fit_step(t, theta, duty))
    plant = fit_plant(steps)
    assert plant.gain_rad_s_per_duty == pytest.approx(gain, rel=0.05)
    assert plant.time_constant_s == pytest.approx(tau, rel=0.05)
    assert plant.coulomb_duty == pytest.approx(coulomb, abs=0.01)


def test_fit_refuses_no_motion_wrong_sign_and_saturation() -> None:
    still = WheelPlant(30.0, 0.1, 0.0, 0.5)  # breakaway above every step
    steps = [fit_step(*synthetic_step(still, d, 1.0), d) for d in (0.2, 0.3)]
    with pytest.raises(IdentificationError, match="did not turn"):
        fit_plant(steps, wheel="wheel 2")
    fine = [fit_step(*synthetic_step(REFERENCE, d, 2.0), d) for d in (0.2, 0.3)]
    against = [
        s.__class__(
            s.duty,
            -s.steady_speed_rad_s,
            s.time_constant_s,
            s.dead_time_s,
            s.residual_rad,
            -s.travel_rad,
        )
        for s in fine
    ]
    with pytest.raises(IdentificationError, match="counts against its drive"):
        fit_plant(against)
    # Saturation: the same speed at every duty.
    flat = [s.__class__(d, 8.0, 0.5, 0.0, 0.0, 10.0) for d, s in zip((0.2, 0.3, 0.4), fine + fine)]
    with pytest.raises(IdentificationError, match="does not grow"):
        fit_plant(flat)
    with pytest.raises(IdentificationError, match="two or more"):
        fit_plant(fine[:1])


def test_placement_matches_d10_on_the_dynamic_model() -> None:
    """Fitted-form placement equals tuned_velocity_gains given the model's own K and τ."""
    config = DynamicPlantConfig()
    d10 = tuned_velocity_gains(BaseGeometry(), config)
    damping = config.back_emf_damping_nm_s_per_rad + config.viscous_friction_nm_s_per_rad
    gain = config.stall_torque_nm / damping
    # The inertia D10 places on: from its own ki = ω_n²·J/g.
    inertia = d10.ki * config.stall_torque_nm / 12.0**2
    placed = place_gains(WheelPlant(gain, inertia / damping), 12.0, 0.7)
    assert placed.kp == pytest.approx(d10.kp, abs=2e-4)
    assert placed.ki == pytest.approx(d10.ki, abs=2e-4)
    # kff: 1/K includes the viscous friction D10's N·k_e/V leaves out (3 % here).
    assert placed.kff == pytest.approx(d10.kff, rel=0.04)
    wn, zeta = loop_poles(WheelPlant(gain, inertia / damping), placed)
    assert wn == pytest.approx(12.0, rel=1e-3)
    assert zeta == pytest.approx(0.7, rel=1e-3)


def test_bandwidth_and_cascade_rule() -> None:
    """The firmware's default gains on the 10 kg base leave K_p = 5 unsafe; D10 carries it."""
    default = closed_loop_bandwidth(REFERENCE, VelocityLoopGains())
    tuned = closed_loop_bandwidth(REFERENCE, place_gains(REFERENCE))
    assert 6.0 < default < 12.0
    assert 20.0 < tuned < 30.0  # about 2 ω_n with the feed-forward's zero
    assert cascade_warning((5.0, 5.0, 5.0), default) is not None
    assert cascade_warning((5.0, 5.0, 5.0), tuned) is None
    assert cascade_warning((5.0, 5.0, 5.0), 0.0) is None  # not told: no check
    assert "lower kp" in cascade_warning((5.0,), 9.0)


def test_step_metrics_of_a_first_order_step() -> None:
    t = np.arange(0.0, 1.0, 0.001)
    y = 2.0 * (1.0 - np.exp(-t / 0.1))
    m = step_metrics(t, y, 2.0, band=0.05)
    assert m.rise_time_s == pytest.approx(0.1 * math.log(9.0), abs=0.002)
    assert m.overshoot == 0.0
    assert m.settling_time_s == pytest.approx(0.1 * math.log(20.0), abs=0.002)
    speeds = speeds_from_angles(t, 2.0 * t)
    assert np.allclose(speeds[30:-30], 2.0)
