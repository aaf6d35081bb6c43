"""Top speeds, the weak wheel, the safe speed limit and the gains for all wheels, on synthetic
plants with known answers (the dynamic model's own numbers where it has them)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from omni_base.sim.dynamics import DynamicPlantConfig
from omni_base.sim.plant_params import load_plant_config
from omni_base.wheel_limits import (
    LIMIT_STEP_RAD_S,
    SPEED_MARGIN,
    compare_wheels,
    place_on_wheels,
    placement_lines,
    safe_speed_limit,
    speed_limit_warnings,
)
from omni_base.wheel_plant import WheelPlant, cascade_limit_kp, loop_poles

NAMES = ("wheel 1", "wheel 2", "wheel 3")
GEARED = (
    "mass_kg=16",
    "gear_ratio=50",
    "torque_constant_nm_per_a=0.019",
    "back_emf_v_s_per_rad=0.019",
    "armature_resistance_ohm=2.5",
)


def model_plant(config: DynamicPlantConfig, coulomb_scale: float = 1.0) -> WheelPlant:
    """The fitted plant a perfect fit gives for the model's wheel (τ: any, it does not matter)."""
    damping = config.back_emf_damping_nm_s_per_rad + config.viscous_friction_nm_s_per_rad
    stall = config.stall_torque_nm
    return WheelPlant(
        stall / damping,
        0.095,
        coulomb_scale * config.coulomb_friction_nm / stall,
        coulomb_scale * config.static_friction_nm / stall,
    )


def test_the_top_speed_is_the_model_s_steady_speed_at_full_supply() -> None:
    """K·(1 − u_c) = (N·k_t·V/R_a − τ_c)/D: the 16 kg base on 50:1 gearboxes tops out at 12.46
    rad/s, so a limit of 30 rad/s asks for speeds it cannot make; 80 % of it is 9.9 rad/s."""
    config = load_plant_config(options=GEARED)
    plant = model_plant(config)
    assert plant.gain_rad_s_per_duty == pytest.approx(12.597, abs=1e-3)
    assert plant.top_speed_rad_s() == pytest.approx(
        config.steady_wheel_speed_rad_s(config.supply_voltage_v), rel=1e-12
    )
    assert plant.top_speed_rad_s() == pytest.approx(12.459, abs=1e-3)
    comparison = compare_wheels([plant] * 3, NAMES)
    assert comparison.safe_max_wheel_speed_rad_s == 9.9
    assert comparison.weak is None
    lines = comparison.lines()
    assert "the slowest, wheel 1, sets the speed limit: max_wheel_speed_rad_s 9.9" in lines[0]
    assert lines[1].startswith("the wheels agree")
    # The reference base: 29.31 rad/s at full duty, 23.4 with the headroom.
    reference = model_plant(DynamicPlantConfig())
    assert reference.top_speed_rad_s() == pytest.approx(29.31, abs=0.01)
    assert compare_wheels([reference] * 3, NAMES).safe_max_wheel_speed_rad_s == 23.4


def test_a_worn_wheel_is_named_with_what_sets_it_apart_and_sets_the_limit() -> None:
    """The reference base with wheel 3's Coulomb and static friction doubled: its top speed
    30.65·(1 − 8.75 %) = 27.97 rad/s is the lowest, the limit is 80 % of it."""
    config = DynamicPlantConfig()
    good, worn = model_plant(config), model_plant(config, coulomb_scale=2.0)
    comparison = compare_wheels([good, good, worn], NAMES)
    assert comparison.weak == 2 and comparison.slowest == 2
    assert comparison.top_speeds_rad_s[2] == pytest.approx(27.97, abs=0.01)
    assert comparison.safe_max_wheel_speed_rad_s == 22.3
    text = " ".join(comparison.lines())
    assert "wheel 3 is the weak one" in text
    assert "Coulomb friction 8.7% duty (the others 4.4%)" in text
    assert "breakaway 14.0% duty (the others 7.0%)" in text


@pytest.mark.parametrize(
    ("changed", "what"),
    [
        (dict(gain_rad_s_per_duty=27.0), "top speed 26.05 rad/s (the others 28.95)"),
        (dict(gain_rad_s_per_duty=27.0), "gain K 27.00 rad/s per duty (the others 30.00)"),
        (dict(time_constant_s=0.65), "time constant 650 ms (the others 530 ms)"),
    ],
)
def test_a_wheel_with_another_gain_or_time_constant_is_the_weak_one(changed, what) -> None:
    base = dict(gain_rad_s_per_duty=30.0, time_constant_s=0.53, coulomb_duty=0.035)
    odd = WheelPlant(**{**base, **changed})
    comparison = compare_wheels([WheelPlant(**base), odd, WheelPlant(**base)], NAMES)
    assert comparison.weak == 1
    assert what in comparison.differences


def test_small_differences_are_not_a_weak_wheel() -> None:
    plants = [
        WheelPlant(30.6, 0.53, 0.044, 0.080),
        WheelPlant(30.0, 0.56, 0.050, 0.085),
        WheelPlant(30.3, 0.50, 0.040, 0.075),
    ]
    comparison = compare_wheels(plants, NAMES)
    assert comparison.weak is None and comparison.slowest == 1


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(2.0, 100.0), st.floats(0.02, 2.0), st.floats(0.0, 0.3), st.floats(0.0, 0.3)
        ),
        min_size=1,
        max_size=4,
    ),
    st.floats(0.5, 1.0),
)
def test_the_safe_limit_leaves_the_margin_on_every_wheel(raw, margin) -> None:
    plants = [WheelPlant(k, tau, c, max(c, s)) for k, tau, c, s in raw]
    comparison = compare_wheels(plants, [f"wheel {i + 1}" for i in range(len(plants))], margin)
    safe = comparison.safe_max_wheel_speed_rad_s
    slowest_top = min(pl.top_speed_rad_s() for pl in plants)
    assert comparison.top_speeds_rad_s[comparison.slowest] == slowest_top
    if margin * slowest_top >= LIMIT_STEP_RAD_S:
        assert margin * slowest_top - LIMIT_STEP_RAD_S - 1e-9 < safe <= margin * slowest_top + 1e-9
    assert all(safe <= margin * pl.top_speed_rad_s() + 1e-9 for pl in plants) or safe == 0.1


def test_safe_speed_limit_rounds_down_and_refuses_a_bad_margin() -> None:
    assert safe_speed_limit(12.4586) == 9.9
    assert safe_speed_limit(12.5, margin=0.8) == 10.0  # exactly on a step: not rounded away
    assert safe_speed_limit(0.05) == LIMIT_STEP_RAD_S  # never 0: the parameters need > 0
    with pytest.raises(ValueError, match="margin"):
        safe_speed_limit(10.0, margin=1.5)
    assert SPEED_MARGIN == 0.8


def test_limits_above_the_safe_one_are_warned_about_each_by_name() -> None:
    config = load_plant_config(options=GEARED)
    comparison = compare_wheels([model_plant(config)] * 3, NAMES)
    settings_ = {"my.yaml driver: max_wheel_speed_rad_s": 30.0, "my.yaml controller: x": 9.9}
    warnings = speed_limit_warnings(comparison, settings_)
    assert len(warnings) == 1
    assert warnings[0].startswith("my.yaml driver: max_wheel_speed_rad_s = 30 rad/s is above")
    assert "wheel 1: 12.46 rad/s at full duty" in warnings[0]
    assert "20% headroom" in warnings[0] and "set it to 9.9" in warnings[0]
    assert speed_limit_warnings(comparison, {"x": 9.9, "y": 5.0}) == []


@settings(max_examples=60, deadline=None)
@given(
    # K and τ where D10's gains fit SET_GAINS (ki = ω_n²τ/K ≤ 6.5535)
    st.lists(st.tuples(st.floats(15.0, 60.0), st.floats(0.03, 0.6)), min_size=1, max_size=3),
    st.floats(4.0, 12.0),
    st.floats(0.5, 1.0),
)
def test_every_wheel_s_loop_is_at_least_as_fast_as_placed(raw, wn, damping) -> None:
    plants = [WheelPlant(k, tau) for k, tau in raw]
    placement = place_on_wheels(plants, wn, damping)
    for pl in plants:
        wn_j, _zeta = loop_poles(pl, placement.gains)
        # the wire's 1e-4 rounding of ki shifts ω_n by a little
        assert wn_j >= wn * (1.0 - 1e-3) - 0.5e-4 * pl.gain_rad_s_per_duty / pl.time_constant_s


def test_the_placement_is_raised_until_the_slowest_wheel_carries_the_controller_s_kp() -> None:
    """At ω_n 6 rad/s the slowest loop's bandwidth (~12 rad/s) carries K_p ≈ 4 < 5: raised."""
    plants = [WheelPlant(30.0, 0.53), WheelPlant(30.5, 0.53), WheelPlant(24.0, 0.60)]
    low = place_on_wheels(plants, 6.0, 0.7)
    assert low.meets_cascade and low.natural_frequency_rad_s == 6.0  # kp 0: not checked
    placement = place_on_wheels(plants, 6.0, 0.7, cascade_kp=5.0)
    assert placement.meets_cascade and placement.natural_frequency_rad_s > 6.0
    assert all(cascade_limit_kp(b) >= 5.0 for b in placement.bandwidths_rad_s)
    smaller = place_on_wheels(plants, placement.natural_frequency_rad_s - 0.5, 0.7)
    assert cascade_limit_kp(smaller.bandwidth_rad_s) < 5.0  # the smallest step that does
    assert placement.slowest == 2
    lines = placement_lines(placement, NAMES, 6.0)
    assert "leaves wheel 3's loop too slow for the controller's K_p 5" in lines[0]
    assert lines[1].startswith("cascade rule on every wheel: the slowest loop (wheel 3")


def test_a_controller_too_fast_for_any_placement_is_said_so() -> None:
    plants = [WheelPlant(30.0, 0.53), WheelPlant(30.0, 0.53), WheelPlant(30.0, 0.53)]
    placement = place_on_wheels(plants, 12.0, 0.7, cascade_kp=50.0)
    assert not placement.meets_cascade
    assert placement.natural_frequency_rad_s == 12.0  # the asked one kept
    (line,) = placement_lines(placement, NAMES, 12.0)
    assert line.startswith("cannot meet the cascade rule: wheel 1's loop")
    limit = cascade_limit_kp(placement.bandwidth_rad_s)
    assert f"lower the controller's kp to {limit:.2f} or less" in line
    assert math.isclose(placement.bandwidth_rad_s, min(placement.bandwidths_rad_s))


def test_the_bandwidth_reported_is_the_slowest_wheel_s() -> None:
    plants = [WheelPlant(30.0, 0.53), WheelPlant(20.0, 0.53), WheelPlant(30.0, 0.40)]
    placement = place_on_wheels(plants, 12.0, 0.7, cascade_kp=5.0)
    assert placement.bandwidth_rad_s == min(placement.bandwidths_rad_s)
    assert placement.slowest == 1
    # kff on the mean gain; kp and ki on the lowest gain and the longest τ
    assert placement.gains.kff == pytest.approx(1.0 / (80.0 / 3.0), abs=1e-4)
    assert placement.gains.ki == pytest.approx(12.0**2 * 0.53 / 20.0, abs=1e-4)


def test_the_top_speed_follows_the_supply_a_compensating_board_measures() -> None:
    """A board scaling its duty to 12 V: at 11.4 V measured the PWM is full at a loop duty of
    0.95, so the top speed is K·(0.95 − u_c); at 12.6 V the loop saturates first (1); a board
    that does not measure (no nominal, no reading yet) gives 1."""
    from omni_base.wheel_limits import full_pwm_duty

    assert full_pwm_duty(11.4, 12.0) == pytest.approx(0.95)
    assert full_pwm_duty(12.6, 12.0) == 1.0
    assert full_pwm_duty(None, 12.0) == full_pwm_duty(11.0, None) == full_pwm_duty(11.0, 0.0) == 1.0
    plant = WheelPlant(30.0, 0.53, 0.04, 0.07)
    low = compare_wheels([plant] * 3, NAMES, max_duty=0.95)
    assert low.top_speeds_rad_s[0] == pytest.approx(30.0 * (0.95 - 0.04))
    assert low.safe_max_wheel_speed_rad_s == safe_speed_limit(30.0 * 0.91) == 21.8
    assert compare_wheels([plant] * 3, NAMES).safe_max_wheel_speed_rad_s == 23.0
    with pytest.raises(ValueError, match="max_duty"):
        compare_wheels([plant], NAMES[:1], max_duty=0.0)
