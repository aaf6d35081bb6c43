"""The board's wheel velocity loop (omni_base.velocity_loop) and its shared vector file."""

import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from omni_base.velocity_loop import (
    CONTROL_RATE_HZ,
    ArrayVelocityLoop,
    VelocityLoopGains,
    WheelVelocityLoop,
)

ROOT = Path(__file__).resolve().parents[1]
VECTORS = ROOT / "test" / "vectors" / "velocity_loop.json"
speeds = st.floats(-60.0, 60.0, allow_nan=False)
gain = st.floats(0.0, 6.5535, allow_nan=False)


def _generator():
    spec = importlib.util.spec_from_file_location(
        "gen_velocity_vectors", ROOT / "firmware" / "tools" / "gen_velocity_vectors.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_defaults_are_the_designed_gains():
    gains = VelocityLoopGains()
    assert gains.to_wire() == (333, 200, 5000)
    assert CONTROL_RATE_HZ == 250.0
    assert WheelVelocityLoop().dt_s == pytest.approx(0.004, abs=1e-15)


def test_wire_round_trip_and_range():
    assert VelocityLoopGains.from_wire(333, 200, 5000) == VelocityLoopGains(0.0333, 0.02, 0.5)
    assert VelocityLoopGains.from_wire(65535, 0, 1).to_wire() == (65535, 0, 1)
    with pytest.raises(ValueError, match="u16"):
        VelocityLoopGains(kp=6.6).to_wire()
    with pytest.raises(ValueError, match="kp_e4"):
        VelocityLoopGains.from_wire(0, 65536, 0)
    with pytest.raises(ValueError, match="ki"):
        VelocityLoopGains(ki=-0.1)
    with pytest.raises(ValueError, match="kff"):
        VelocityLoopGains(kff=math.nan)
    with pytest.raises(ValueError, match="dt_s"):
        WheelVelocityLoop(dt_s=0.0)


def test_first_step_is_feed_forward_plus_pi():
    loop = WheelVelocityLoop()
    duty, saturated = loop.step(10.0, 4.0)
    # 0.0333·10 + 0.02·6 + 0.5·6·0.004
    assert duty == pytest.approx(0.333 + 0.12 + 0.012, abs=1e-12)
    assert not saturated
    assert loop.integral == pytest.approx(0.012, abs=1e-12)


def test_zero_target_is_no_output_and_resets_the_integral():
    loop = WheelVelocityLoop()
    for _ in range(10):
        loop.step(5.0, 0.0)
    assert loop.integral > 0.0
    assert loop.step(0.0, 7.0) == (0.0, False)
    assert loop.integral == 0.0


def test_saturation_freezes_the_integral():
    loop = WheelVelocityLoop()
    loop.step(10.0, 9.0)
    frozen = loop.integral
    for _ in range(100):
        duty, saturated = loop.step(40.0, 0.0)  # beyond the motor: always saturated
        assert (duty, saturated) == (1.0, True)
    assert loop.integral == frozen
    duty, saturated = loop.step(-40.0, 0.0)
    assert (duty, saturated) == (-1.0, True)


def test_set_gains_keeps_the_integral():
    loop = WheelVelocityLoop()
    loop.step(10.0, 0.0)
    before = loop.integral
    loop.set_gains(VelocityLoopGains(kff=0.0, kp=0.0, ki=0.0))
    duty, _ = loop.step(10.0, 0.0)
    assert duty == pytest.approx(before, abs=1e-15)
    assert loop.integral == pytest.approx(before, abs=1e-15)


@given(
    st.lists(st.tuples(speeds, speeds), min_size=1, max_size=60),
    st.tuples(gain, gain, gain),
)
def test_duty_and_integral_stay_bounded(pairs, gains):
    loop = WheelVelocityLoop(VelocityLoopGains(*gains))
    for target, measured in pairs:
        duty, saturated = loop.step(target, measured)
        assert -1.0 <= duty <= 1.0
        assert -1.0 <= loop.integral <= 1.0
        if saturated:
            assert abs(duty) == 1.0
        if target == 0.0:
            assert (duty, saturated, loop.integral) == (0.0, False, 0.0)


def test_vector_file_is_current():
    """The committed vectors are exactly what the generator makes from this module."""
    assert VECTORS.read_text() == _generator().render()


def test_vectors_replay():
    vectors = json.loads(VECTORS.read_text())
    assert vectors["dt_s"] == pytest.approx(1.0 / CONTROL_RATE_HZ, abs=1e-15)
    names = set()
    for case in vectors["cases"]:
        names.add(case["name"])
        loop = WheelVelocityLoop(VelocityLoopGains.from_wire(*case["gains_e4"]))
        for step in case["steps"]:
            if "gains_e4" in step:
                loop.set_gains(VelocityLoopGains.from_wire(*step["gains_e4"]))
            duty, saturated = loop.step(step["target_rad_s"], step["measured_rad_s"])
            assert duty == pytest.approx(step["duty"], abs=1e-12)
            assert saturated == step["saturated"]
            assert loop.integral == pytest.approx(step["integral"], abs=1e-12)
    # The edge cases the C mirror must see are all in the file.
    all_steps = [s for c in vectors["cases"] for s in c["steps"]]
    assert any(s["saturated"] for s in all_steps)
    assert any(s["target_rad_s"] == 0.0 for s in all_steps)
    assert any(abs(s["integral"]) == 1.0 for s in all_steps)
    assert any(s["target_rad_s"] < 0.0 for s in all_steps)
    assert any("gains_e4" in s for s in all_steps)
    assert "sign_changes" in names


def test_array_loop_replays_the_firmware_vectors() -> None:
    vectors = json.loads(VECTORS.read_text())
    for case in vectors["cases"]:
        loop = ArrayVelocityLoop(
            (1,), VelocityLoopGains.from_wire(*case["gains_e4"]), vectors["dt_s"]
        )
        for step in case["steps"]:
            if "gains_e4" in step:
                loop.set_gains(VelocityLoopGains.from_wire(*step["gains_e4"]))
            duty, saturated = loop.step(
                np.array([step["target_rad_s"]]), np.array([step["measured_rad_s"]])
            )
            assert duty[0] == pytest.approx(step["duty"], abs=1e-12), case["name"]
            assert bool(saturated[0]) == step["saturated"]
            assert loop.integral[0] == pytest.approx(step["integral"], abs=1e-12)


@settings(derandomize=True, max_examples=30, deadline=None)
@given(
    st.lists(
        st.tuples(st.sampled_from([0.0, 0.5, -3.0, 12.0, 40.0]), st.floats(-50.0, 50.0)),
        min_size=1,
        max_size=40,
    )
)
def test_array_loop_equals_the_scalar_loop(pairs) -> None:
    gains = VelocityLoopGains(kff=0.05, kp=0.03, ki=2.0)
    scalar = [WheelVelocityLoop(gains) for _ in range(2)]
    array = ArrayVelocityLoop((2,), gains)
    for target, measured in pairs:
        targets, measures = np.array([target, -target]), np.array([measured, 0.5 * measured])
        duty, saturated = array.step(targets, measures)
        for i in range(2):
            d, s = scalar[i].step(float(targets[i]), float(measures[i]))
            assert duty[i] == d and bool(saturated[i]) == s
            assert array.integral[i] == scalar[i].integral
