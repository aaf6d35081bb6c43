"""The paper's simulation (§5) and experiment (§6) scenarios, in SI units.

Section 5 is read as metres, radians and seconds (errata 4); section 6 is converted from
centimetres and degrees. Every scenario uses L = 0.23 m and the paper's gains 5 and 0.2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from omni_base.kinematics import Pose2D
from omni_base.trajectory import CircleTrajectory, EllipseTrajectory, LineTrajectory, Trajectory

PAPER_BASE_RADIUS_M = 0.23
CM = 0.01


@dataclass(frozen=True)
class Scenario:
    """A start pose and either point goals (one case each, from the start) or one trajectory."""

    name: str
    title: str
    start: Pose2D
    duration_s: float
    goals: tuple[Pose2D, ...] = ()
    trajectory: Trajectory | None = None

    @property
    def n_cases(self) -> int:
        return len(self.goals) if self.goals else 1


def _scenarios() -> dict[str, Scenario]:
    origin = Pose2D(0.0, 0.0, 0.0)
    items = [
        Scenario(
            "sim-5.1",
            "§5.1 point stabilization: 16 goals on a circle of radius 10, θd = 1.5",
            origin,
            10.0,
            goals=tuple(
                Pose2D(10.0 * math.cos(n * math.pi / 8), 10.0 * math.sin(n * math.pi / 8), 1.5)
                for n in range(16)
            ),
        ),
        Scenario(
            "sim-5.2",
            "§5.2 straight line at v = 2 along π/4, θd = π/4",
            Pose2D(2.0, 7.0, 0.0),
            10.0,
            trajectory=LineTrajectory.from_speed(0.0, 0.0, 2.0, math.pi / 4, math.pi / 4),
        ),
        Scenario(
            "sim-5.3",
            "§5.3 circle r = 2, ω_o = π/2, ω_r = 0.2, θd follows the phase",
            Pose2D(0.5, 0.5, 0.0),
            40.0,
            trajectory=CircleTrajectory(0.0, 0.0, 2.0, math.pi / 2, 0.2),
        ),
        Scenario(
            "sim-5.4",
            "§5.4 ellipse r1 = 2, r2 = 4, ω_o = 1, ω_r = 0.2, θd follows the phase",
            origin,
            40.0,
            trajectory=EllipseTrajectory(0.0, 0.0, 2.0, 4.0, 1.0, 0.2),
        ),
        Scenario(
            "exp-6.1",
            "§6.1 point stabilization: 8 goals at 100 cm every 45°, θd = 90°",
            origin,
            10.0,
            goals=tuple(
                Pose2D(
                    100 * CM * math.cos(math.radians(a)),
                    100 * CM * math.sin(math.radians(a)),
                    math.radians(90.0),
                )
                for a in range(0, 360, 45)
            ),
        ),
        Scenario(
            "exp-6.2",
            "§6.2 straight line V_x = V_y = 3 cm/s from (30 cm, 0), θd = 90°",
            Pose2D(30 * CM, 0.0, 0.0),
            20.0,
            trajectory=LineTrajectory(0.0, 0.0, 3 * CM, 3 * CM, math.radians(90.0)),
        ),
        Scenario(
            "exp-6.3",
            "§6.3 circle r = 20 cm, ω_o = 0, ω_r = 0.3, θd = 90°",
            origin,
            40.0,
            trajectory=CircleTrajectory(0.0, 0.0, 20 * CM, 0.0, 0.3, heading_rad=math.pi / 2),
        ),
        Scenario(
            "exp-6.4",
            "§6.4 ellipse r1 = 20 cm, r2 = 30 cm, ω_o = 0, ω_r = 0.3, θd = 90°",
            origin,
            40.0,
            trajectory=EllipseTrajectory(
                0.0, 0.0, 20 * CM, 30 * CM, 0.0, 0.3, heading_rad=math.pi / 2
            ),
        ),
    ]
    return {s.name: s for s in items}


SCENARIOS: dict[str, Scenario] = _scenarios()
