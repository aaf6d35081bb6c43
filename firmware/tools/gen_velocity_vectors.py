"""Write test/vectors/velocity_loop.json from omni_base.velocity_loop (the loop's definition).

The file is the shared truth for the firmware's C mirror (firmware/test, within 1e-5) and for the
Python tests. Run from the repository root:

    python firmware/tools/gen_velocity_vectors.py          # rewrite the file
    python firmware/tools/gen_velocity_vectors.py --check  # exit 1 if the file is stale

Measurements come from the reference motor of FIRMWARE-DESIGN.md (first order, 30 rad/s at full
duty, 50 ms) driven by the loop itself, plus hand-made sequences for the edge cases. Every step's
unsaturated output is kept at least 1e-4 away from the saturation limit so that a float32 and a
float64 implementation take the same branch.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from omni_base.velocity_loop import (  # noqa: E402
    CONTROL_RATE_HZ,
    VelocityLoopGains,
    WheelVelocityLoop,
)

VECTOR_PATH = ROOT / "test" / "vectors" / "velocity_loop.json"
BRANCH_MARGIN = 1e-4
MOTOR_MAX_RAD_S = 30.0
MOTOR_TAU_S = 0.05
DEFAULT_WIRE = VelocityLoopGains().to_wire()


def _step(loop: WheelVelocityLoop, target: float, measured: float) -> dict:
    g = loop.gains
    error = target - measured
    u = g.kff * target + g.kp * error + loop.integral + g.ki * error * loop.dt_s
    if target != 0.0 and abs(abs(u) - 1.0) < BRANCH_MARGIN:
        raise ValueError(f"step too close to the saturation limit: u={u}")
    duty, saturated = loop.step(target, measured)
    return {
        "target_rad_s": target,
        "measured_rad_s": measured,
        "duty": duty,
        "saturated": saturated,
        "integral": loop.integral,
    }


def _closed_loop_case(
    name: str,
    targets: list[float],
    gains_e4: tuple[int, int, int] = DEFAULT_WIRE,
    load_rad_s: float = 0.0,
    gain_changes: dict[int, tuple[int, int, int]] | None = None,
) -> dict:
    """The loop driving the reference motor; ``load_rad_s`` is a constant speed loss (friction)."""
    gain_changes = gain_changes or {}
    loop = WheelVelocityLoop(VelocityLoopGains.from_wire(*gains_e4))
    dt = 1.0 / CONTROL_RATE_HZ
    speed = 0.0
    duty = 0.0
    steps = []
    for i, target in enumerate(targets):
        if i in gain_changes:
            loop.set_gains(VelocityLoopGains.from_wire(*gain_changes[i]))
        # Quantised like the board's 16 ms count window at 1200 counts/rev (0.327 rad/s).
        lsb = 2.0 * math.pi / 1200.0 / (4 * dt)
        measured = round(speed / lsb) * lsb
        entry = _step(loop, target, measured)
        if i in gain_changes:
            entry["gains_e4"] = list(gain_changes[i])
        steps.append(entry)
        duty = entry["duty"]
        drive = MOTOR_MAX_RAD_S * duty - math.copysign(load_rad_s, speed) * (speed != 0.0)
        speed += (drive - speed) * dt / MOTOR_TAU_S
    return {"name": name, "gains_e4": list(gains_e4), "steps": steps}


def _open_case(
    name: str, pairs: list[tuple[float, float]], gains_e4: tuple[int, int, int] = DEFAULT_WIRE
) -> dict:
    """Given (target, measured) pairs, no plant."""
    loop = WheelVelocityLoop(VelocityLoopGains.from_wire(*gains_e4))
    steps = [_step(loop, t, m) for t, m in pairs]
    return {"name": name, "gains_e4": list(gains_e4), "steps": steps}


def build_vectors() -> dict:
    """The whole vector file as a dict (deterministic)."""
    cases = [
        _closed_loop_case("step_10_rad_s", [10.0] * 150),
        _closed_loop_case("step_minus_7_then_zero", [-7.0] * 100 + [0.0] * 20 + [-7.0] * 30),
        _closed_loop_case(
            "sign_changes", [12.0] * 60 + [-12.0] * 60 + [5.5] * 40 + [-0.25] * 40, load_rad_s=0.8
        ),
        # Beyond the motor's 30 rad/s: saturates, the integral must stay frozen.
        _closed_loop_case("saturation_40_rad_s", [40.0] * 120 + [20.0] * 80),
        _closed_loop_case("saturation_negative", [-35.0] * 80 + [-10.0] * 80, load_rad_s=1.5),
        _closed_loop_case(
            "gains_change",
            [15.0] * 60 + [-15.0] * 90,
            gain_changes={40: (300, 800, 20000), 100: (0, 1000, 0), 120: (333, 200, 5000)},
        ),
        _closed_loop_case("high_ki", [8.0] * 100, gains_e4=(200, 100, 60000), load_rad_s=2.0),
        _open_case(
            "stalled_wheel_integral_clamp",
            [(20.0, 0.0)] * 5 + [(1.0, 0.0)] * 200 + [(1.0, 30.0)] * 5 + [(0.0, 5.0)],
            gains_e4=(0, 0, 65535),
        ),
        # The feed-forward holds u below 1 while the integral climbs past 1: the clamp acts.
        _open_case(
            "integral_clamp", [(-10.0, -20.0)] * 20 + [(10.0, 20.0)] * 30, gains_e4=(1000, 0, 65535)
        ),
        _open_case(
            "zero_target_is_no_output",
            [(5.0, 0.0), (5.0, 1.0), (0.0, 3.0), (0.0, -9.0), (-5.0, 0.0), (0.0, 0.0)],
        ),
        _open_case(
            "saturation_edges",
            [(30.0, 0.0), (30.0, 30.0), (-30.0, -29.0), (-31.0, 0.0), (1e-3, 0.0), (-1e-3, 40.0)],
        ),
    ]
    return {
        "description": (
            "Per-wheel velocity loop vectors generated by firmware/tools/gen_velocity_vectors.py "
            "from omni_base/velocity_loop.py. Each case starts from a reset loop with gains_e4 "
            "(kff, kp, ki x1e4); a step's gains_e4, when present, is applied before that step. "
            "duty, saturated and integral are the loop's output and state after the step."
        ),
        "control_rate_hz": CONTROL_RATE_HZ,
        "dt_s": 1.0 / CONTROL_RATE_HZ,
        "tolerance": 1e-5,
        "cases": cases,
    }


def render() -> str:
    """JSON with one line per step (diffable, a third of the indented size)."""
    vectors = build_vectors()
    cases = vectors.pop("cases")
    head = json.dumps(vectors, indent=1)[:-2]
    lines = [head + ',\n "cases": [']
    for k, case in enumerate(cases):
        steps = ",\n".join("   " + json.dumps(step) for step in case["steps"])
        sep = "," if k + 1 < len(cases) else ""
        lines.append(
            f'  {{"name": {json.dumps(case["name"])}, "gains_e4": {json.dumps(case["gains_e4"])},'
            f' "steps": [\n{steps}\n  ]}}{sep}'
        )
    lines.append(" ]\n}\n")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="fail if the file is not current")
    args = parser.parse_args(argv)
    text = render()
    if args.check:
        if not VECTOR_PATH.exists() or VECTOR_PATH.read_text() != text:
            print(f"{VECTOR_PATH} is stale: rerun {Path(__file__).name}", file=sys.stderr)
            return 1
        return 0
    VECTOR_PATH.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
