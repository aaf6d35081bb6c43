"""The dynamic plant with per-wheel motor and drive-train parameters (a worn wheel).

- a wheel with twice the Coulomb and static friction of the others breaks away at twice the
  duty and needs τ_c/g more duty in steady motion; the other wheels do exactly as on the
  default base (numbers from D5 and the steady balance of D6);
- one number and a list of three equal numbers are the same plant, bit for bit, on the scalar
  and the array path (property test);
- a per-wheel config in the batch runner (Monte Carlo) and the board-gain placement;
- the checks name the key and the wheel, in the config, the YAML file and the options.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from omni_base.control import ControllerConfig
from omni_base.kinematics import BaseGeometry
from omni_base.sim.batch import perturbation_values, scenario_batch
from omni_base.sim.dynamics import (
    PER_WHEEL_PARAMETERS,
    DynamicPlant,
    DynamicPlantConfig,
    DynamicsCore,
    tuned_velocity_gains,
)
from omni_base.sim.plant_params import PlantParameterError, load_plant_config
from omni_base.sim.scenarios import SCENARIOS
from omni_base.sim.terminal_driven import TerminalDrivenBase

GEOMETRY = BaseGeometry()
DEFAULT = DynamicPlantConfig()
WORN = DynamicPlantConfig(
    coulomb_friction_nm=(0.05, 0.05, 0.1), static_friction_nm=(0.08, 0.08, 0.16)
)
G = DEFAULT.stall_torque_nm  # N·m per unit duty at standstill (1.143)


def _turns(config: DynamicPlantConfig, wheel: int, duty: float) -> bool:
    """Whether one wheel driven at ``duty`` from rest, the others at 0 (their brakes on),
    turns within 1 ms. With three wheels any one can turn alone (G is invertible), so at rest
    each wheel holds exactly its own motor's torque (D5) and breaks away above its own τ_s."""
    base = TerminalDrivenBase(GEOMETRY, config)
    duties = [0.0, 0.0, 0.0]
    duties[wheel] = duty
    base.drive(duties, True, 0.001)
    return base.wheel_speeds_rad_s[wheel] != 0.0


def _breakaway_duty(config: DynamicPlantConfig, wheel: int) -> float:
    """The smallest duty that turns the wheel, by bisection to 1e-6."""
    low, high = 0.0, 1.0
    while high - low > 1e-6:
        middle = 0.5 * (low + high)
        low, high = (low, middle) if _turns(config, wheel, middle) else (middle, high)
    return high


def test_a_wheel_with_twice_the_friction_breaks_away_at_twice_the_duty_the_others_do_not() -> None:
    for wheel, static in enumerate(WORN.static_friction_nm):
        worn, default = _breakaway_duty(WORN, wheel), _breakaway_duty(DEFAULT, wheel)
        assert worn == pytest.approx(static / G, abs=2e-6), wheel  # 0.0700, 0.0700, 0.1400
        if wheel < 2:
            assert worn == default
        else:
            assert worn == pytest.approx(2 * default, abs=4e-6)


def _steady_duties(config: DynamicPlantConfig) -> tuple[np.ndarray, np.ndarray]:
    """A turn on the spot at 5 rad/s per wheel under the board's loop (the tuned gains), the
    mean duty and speed of each wheel over its last second."""
    gains = tuned_velocity_gains(GEOMETRY, DEFAULT)  # a wheel loop faster than the base
    plant = DynamicPlant(GEOMETRY, replace(config, velocity_gains=gains))
    duties, speeds = [], []
    for k in range(500):  # 2 s in 4 ms steps
        plant.step((5.0, 5.0, 5.0), 0.004)
        if k >= 250:
            duties.append(plant.duty)
            speeds.append(plant.wheel_speeds_rad_s)
    return np.mean(duties, axis=0), np.mean(speeds, axis=0)


def test_in_steady_motion_only_the_worn_wheel_needs_more_duty() -> None:
    """At constant wheel speeds without translation the body is in balance, Gᵀ(τ − f) = 0 with
    G invertible: each motor carries exactly its own wheel's friction (D5, D6), so the worn
    wheel's duty is higher by Δτ_c/g = 0.05/1.143 = 0.0437 and the others' are unchanged."""
    worn_duty, worn_speed = _steady_duties(WORN)
    default_duty, default_speed = _steady_duties(DEFAULT)
    assert worn_speed == pytest.approx(5.0, abs=0.02) and default_speed == pytest.approx(
        5.0, abs=0.02
    )
    difference = worn_duty - default_duty
    assert difference[2] == pytest.approx(0.05 / G, abs=0.002)  # 0.0437
    assert np.abs(difference[:2]).max() < 0.002


def _config(value: float | tuple[float, ...], name: str) -> DynamicPlantConfig:
    return DynamicPlantConfig(**{name: value})


@settings(max_examples=10, deadline=None)
@given(
    name=st.sampled_from(PER_WHEEL_PARAMETERS),
    scale=st.floats(0.5, 2.0),
)
def test_one_number_and_three_equal_numbers_are_the_same_plant_bit_for_bit(name, scale) -> None:
    value = getattr(DEFAULT, name) * scale
    if name == "coulomb_friction_nm":
        value = min(value, DEFAULT.static_friction_nm)
    if name == "static_friction_nm":
        value = max(value, DEFAULT.coulomb_friction_nm)
    single, listed = _config(value, name), _config((value,) * 3, name)
    assert listed.per_wheel and not single.per_wheel
    plants = [DynamicPlant(GEOMETRY, c) for c in (single, listed)]
    for plant in plants:
        for _ in range(60):  # 0.24 s: a start, stiction, the loop
            plant.step((6.0, -3.0, 2.0), 0.004)
    a, b = plants
    assert a.wheel_angles_rad == b.wheel_angles_rad and a.wheel_speeds_rad_s == b.wheel_speeds_rad_s
    assert tuple(a.pose) == tuple(b.pose) and a.duty == b.duty
    assert single.stall_torque_nm == listed.stall_torque_nm  # equal values: one wheel's figure


def test_the_array_path_takes_per_run_and_per_wheel_values_alike() -> None:
    """DynamicsCore with 4 runs: a per-run override (one value per run) and the same as a
    runs×wheels array, and a per-wheel config, advance to the same states exactly."""
    coulomb = np.array([0.03, 0.05, 0.07, 0.08])
    law = lambda targets, measured: np.full_like(targets, 0.3)  # noqa: E731 - a fixed duty

    def run(parameters, config=DEFAULT) -> DynamicsCore:
        core = DynamicsCore(GEOMETRY, config, np.zeros((4, 3)), law, parameters)
        core.advance(0.5)
        return core

    per_run = run({"coulomb_friction_nm": coulomb})
    per_wheel = run({"coulomb_friction_nm": np.repeat(coulomb[:, None], 3, axis=1)})
    listed = run({"coulomb_friction_nm": coulomb}, _config((0.05,) * 3, "coulomb_friction_nm"))
    for core in (per_wheel, listed):
        assert np.array_equal(core.wheel_angles, per_run.wheel_angles)
        assert np.array_equal(core.pose, per_run.pose)
    # and one run with a worn wheel 3 is that run of a batch
    worn = run({"coulomb_friction_nm": [[0.05, 0.05, 0.1]] * 4}, WORN)
    single = DynamicsCore(GEOMETRY, WORN, np.zeros((1, 3)), law)
    single._scalar_slip = None  # the batch's substep (one run takes the float one by default)
    single.advance(0.5)
    assert np.array_equal(worn.wheel_angles[1], single.wheel_angles[0])


def test_monte_carlo_and_the_batch_take_a_per_wheel_config() -> None:
    rng = np.random.default_rng(3)
    values = perturbation_values("dynamic", GEOMETRY, WORN, 20, 0.1, rng)
    assert values["coulomb_friction_nm"].shape == (20, 3)
    ratio = values["coulomb_friction_nm"][:, 2] / values["coulomb_friction_nm"][:, 0]
    assert ratio == pytest.approx(np.full(20, 2.0))  # one factor per run for all its wheels
    assert np.all(values["static_friction_nm"] >= values["coulomb_friction_nm"])
    kp, ki = np.full((20, 3), 5.0), np.full((20, 3), 0.2)
    common = dict(plant="dynamic", plant_config=WORN, rate_hz=100.0, duration_s=0.5)
    result = scenario_batch(
        SCENARIOS["exp-6.1"], GEOMETRY, ControllerConfig(), kp, ki, parameters=values, **common
    )
    assert np.all(np.isfinite(result.final_position_error_m))


def test_the_board_gains_are_placed_on_the_weakest_wheel() -> None:
    weak = DynamicPlantConfig(armature_resistance_ohm=(4.0, 4.0, 5.0))
    weakest = DynamicPlantConfig(armature_resistance_ohm=5.0)
    assert tuned_velocity_gains(GEOMETRY, weak).ki > tuned_velocity_gains(GEOMETRY, DEFAULT).ki
    # the heaviest mode's inertia is the same (R_a does not weigh), so the gains are wheel 3's
    assert tuned_velocity_gains(GEOMETRY, weak) == tuned_velocity_gains(GEOMETRY, weakest)
    assert weak.for_wheel(2).stall_torque_nm == pytest.approx(weakest.stall_torque_nm)
    with pytest.raises(ValueError, match=r"armature_resistance_ohm differs between the wheels"):
        _ = weak.stall_torque_nm


# --- the checks ---------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (
            {"coulomb_friction_nm": (0.05, 0.05, -1.0)},
            r"coulomb_friction_nm\[wheel 3\] must be a finite number >= 0, got -1.0",
        ),
        (
            {"gear_ratio": (30.0, 0.0, 30.0)},
            r"gear_ratio\[wheel 2\] must be a finite number > 0, got 0.0",
        ),
        (
            {"viscous_friction_nm_s_per_rad": (1e-3, float("nan"), 1e-3)},
            r"\[wheel 2\] must be a finite",
        ),
        (
            {"static_friction_nm": (0.08, 0.08, 0.09), "coulomb_friction_nm": 0.1},
            r"static_friction_nm\[wheel 1\] \(0.08\) must be >= "
            r"coulomb_friction_nm\[wheel 1\] \(0.1\)",
        ),
        (
            {"gear_ratio": (30.0, 30.0), "coulomb_friction_nm": (0.05,) * 3},
            "different numbers of wheels: gear_ratio has 2, coulomb_friction_nm has 3",
        ),
        ({"gear_ratio": ()}, "gear_ratio: one number, or one per wheel; got none"),
        ({"mass_kg": (10.0, 10.0, 10.0)}, "mass_kg must be a finite number > 0"),
    ],
)
def test_a_bad_per_wheel_value_names_the_key_and_the_wheel(kwargs, message) -> None:
    with pytest.raises(ValueError, match=message):
        DynamicPlantConfig(**kwargs)


def test_a_list_for_another_number_of_wheels_is_refused_by_the_model() -> None:
    config = DynamicPlantConfig(gear_ratio=(30.0, 30.0, 30.0, 30.0))
    with pytest.raises(
        ValueError, match="gear_ratio has 4 values, one per wheel, but the base has 3"
    ):
        DynamicPlant(GEOMETRY, config)
    with pytest.raises(ValueError, match=r"coulomb_friction_nm\[wheel 2\] out of range in run 0"):
        DynamicsCore(
            GEOMETRY, DEFAULT, np.zeros((1, 3)), None, {"coulomb_friction_nm": [[0.1, -0.1, 0.1]]}
        )
    with pytest.raises(IndexError, match="wheel index 3 out of range for 3 wheels"):
        WORN.for_wheel(3)


def test_yaml_and_options_take_a_list_of_three(tmp_path) -> None:
    path = tmp_path / "worn.yaml"
    path.write_text("coulomb_friction_nm: [0.05, 0.05, 0.1]\nstatic_friction_nm: 0.16\n")
    config = load_plant_config(path, ["static_friction_nm=0.08, 0.08, 0.16"])
    assert config == WORN
    assert load_plant_config(options=["gear_ratio=[19, 19, 19.2]"]).gear_ratio == (19.0, 19.0, 19.2)
    assert load_plant_config(options=["gear_ratio=19"]).gear_ratio == 19.0


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "coulomb_friction_nm: [0.05, 0.05]\n",
            r"coulomb_friction_nm: one number \(every wheel\) or a list of 3 "
            r"\(wheels 1 to 3\), got 2 values",
        ),
        (
            "coulomb_friction_nm: [0.05, 0.05, -1]\n",
            r"coulomb_friction_nm\[wheel 3\] must be a finite number >= 0, got -1.0",
        ),
        ("gear_ratio: [30, many, 30]\n", r"gear_ratio\[wheel 2\]: expected a number"),
        ("mass_kg: [10, 10, 10]\n", "mass_kg: one number for the whole base"),
        (
            "static_friction_nm: [0.08, 0.04, 0.08]\n",
            r"static_friction_nm\[wheel 2\] \(0.04\) must be >= coulomb_friction_nm\[wheel 2\]",
        ),
    ],
)
def test_a_bad_list_in_a_file_is_refused_with_the_file_key_and_wheel(
    tmp_path, text, message
) -> None:
    path = tmp_path / "robot.yaml"
    path.write_text(text)
    with pytest.raises(PlantParameterError, match=message) as info:
        load_plant_config(path)
    assert str(path) in str(info.value)


def test_a_bad_list_option_is_refused_with_the_key_and_wheel() -> None:
    with pytest.raises(PlantParameterError, match=r"coulomb_friction_nm\[wheel 1\] must be"):
        load_plant_config(options=["coulomb_friction_nm=-0.1,0.05,0.05"])
    with pytest.raises(PlantParameterError, match="got 4 values: '1,2,3,4'"):
        load_plant_config(options=["gear_ratio=1,2,3,4"])
    with pytest.raises(
        PlantParameterError, match="yaw_inertia_kg_m2: one number for the whole base"
    ):
        load_plant_config(options=["yaw_inertia_kg_m2=1,2,3"])


def test_omni_base_sim_runs_a_worn_wheel_from_options(capsys) -> None:
    from omni_base.tools import sim_cli

    goal = ["goal", "0.5", "0", "0", "--duration", "1.0", "--plant", "dynamic"]
    assert sim_cli.main(goal) == 0
    default = capsys.readouterr().out
    worn = ("coulomb_friction_nm=0.05,0.05,0.1", "static_friction_nm=0.08,0.08,0.16")
    assert sim_cli.main([*goal, *(f"--plant-param={o}" for o in worn)]) == 0
    assert capsys.readouterr().out != default  # another robot, another run
