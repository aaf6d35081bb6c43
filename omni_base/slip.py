"""Wheel slip seen as the wheels and the gyro disagreeing about the yaw rate.

Both rates are averaged over the same span T (the gyro's offset-corrected integrated angle and
the wheels' heading, eq. 12, differenced over T). Their difference Δω = ω_wheels − ω_gyro is
noise while

    |Δω| ≤ sigmas·√(N²/(2T) + LSB²/12 + σ_b²)       gyro noise over T and offset uncertainty
           + Σ|∂ωz/∂φ_i|·φ_count / T                one encoder count on every wheel over T
           + relative_tolerance·max(|ω_wheels|, |ω_gyro|)   gyro sensitivity, R and L errors

(N the gyro's rate noise density, σ_b its offset's standard deviation, φ_count one count of
wheel angle, ∂ωz/∂φ_i the ωz row of eq. 12). A difference beyond that for at least
``min_duration_s`` is a slip episode: ``spin`` when the wheels turn faster than the body (a
wheel spinning on the floor), ``skid`` when the body turns faster than the wheels say (the base
pushed, or sliding on locked wheels).

For the paper's base (R = 0.05 m, L = 0.23 m, 1200 counts per wheel turn) and T = 0.1 s the
count term is 0.011 rad/s (0.65 °/s) and the gyro term 4σ ≈ 0.001 rad/s once the offset is
known: the encoders' quantization sets the floor, 5 % of the rate the rest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from omni_base.gyro import GyroSpec

SPIN, SKID = "spin", "skid"
_TOLERANCE_S = 1e-9


class SlipEpisode(NamedTuple):
    """Wheels and gyro disagreeing about the yaw rate for at least the minimum duration.

    kind: ``spin`` (wheels faster than the body) or ``skid`` (body faster than the wheels).
    start_t_s: the first update that disagreed; duration_s: to the last one that did (so far,
    while ``ongoing``). peak_rate_error_rad_s: the largest |ω_wheels − ω_gyro|.
    heading_error_rad: what the wheels' heading gained on the gyro's over the episode.
    """

    kind: str
    start_t_s: float
    duration_s: float
    peak_rate_error_rad_s: float
    heading_error_rad: float
    ongoing: bool

    def describe(self) -> str:
        """One log line: ``slip (spin) for 0.32 s: the wheels turned 3.1° more than the base``."""
        error = math.degrees(self.heading_error_rad)
        what = "more" if self.kind == SPIN else "less"
        turn = "?" if math.isnan(error) else f"{abs(error):.1f}°"
        return (
            f"slip ({self.kind}) for {self.duration_s:.2f} s from t = {self.start_t_s:.2f} s: "
            f"the wheels turned {turn} {what} than the base (peak "
            f"{math.degrees(self.peak_rate_error_rad_s):.1f} °/s apart)"
        )


@dataclass
class _Running:
    kind: str
    start_t_s: float
    last_t_s: float
    peak: float
    wheels_start: float
    gyro_start: float
    active: bool = False


class SlipDetector:
    """The episode state machine over successive rate comparisons (module docstring)."""

    def __init__(
        self,
        spec: GyroSpec,
        yaw_per_count_rad: float,
        *,
        sigmas: float = 4.0,
        relative_tolerance: float = 0.05,
        min_duration_s: float = 0.1,
    ) -> None:
        self._spec = spec
        self._yaw_per_count = float(yaw_per_count_rad)
        self._sigmas = float(sigmas)
        self._relative = float(relative_tolerance)
        self._min_duration_s = float(min_duration_s)
        self._running: _Running | None = None
        self.episodes = 0

    @property
    def active(self) -> bool:
        """An episode has lasted the minimum duration and goes on."""
        return self._running is not None and self._running.active

    def threshold_rad_s(
        self, span_s: float, offset_variance: float, wheels_rad_s: float, gyro_rad_s: float
    ) -> float:
        """The largest |ω_wheels − ω_gyro| that is still noise (module docstring)."""
        noise = math.sqrt(self._spec.rate_variance(span_s) + offset_variance)
        return (
            self._sigmas * noise
            + self._yaw_per_count / span_s
            + self._relative * max(abs(wheels_rad_s), abs(gyro_rad_s))
        )

    def step(
        self,
        t_s: float,
        span_s: float,
        wheels_rad_s: float,
        gyro_rad_s: float,
        offset_variance: float,
        wheel_yaw_rad: float,
        gyro_yaw_rad: float,
    ) -> tuple[SlipEpisode, ...]:
        """One comparison of the two rates over ``span_s`` ending at ``t_s``; returns the
        episodes it ended (a change of kind ends one and starts the other)."""
        difference = wheels_rad_s - gyro_rad_s
        limit = self.threshold_rad_s(span_s, offset_variance, wheels_rad_s, gyro_rad_s)
        if abs(difference) <= limit:
            return self.end(gyro_yaw_rad, wheel_yaw_rad)
        kind = SPIN if abs(wheels_rad_s) > abs(gyro_rad_s) else SKID
        ended: tuple[SlipEpisode, ...] = ()
        running = self._running
        if running is not None and running.kind != kind:
            ended = self.end(gyro_yaw_rad, wheel_yaw_rad)
            running = None
        if running is None:
            running = self._running = _Running(
                kind, t_s, t_s, abs(difference), wheel_yaw_rad, gyro_yaw_rad
            )
        running.last_t_s = t_s
        running.peak = max(running.peak, abs(difference))
        if not running.active and t_s - running.start_t_s >= self._min_duration_s - _TOLERANCE_S:
            running.active = True
            self.episodes += 1
        return ended

    def current(self, gyro_yaw_rad: float, wheel_yaw_rad: float) -> SlipEpisode | None:
        """The episode going on, None if none (or not yet the minimum duration)."""
        running = self._running
        if running is None or not running.active:
            return None
        return _episode(running, gyro_yaw_rad, wheel_yaw_rad, ongoing=True)

    def end(
        self, gyro_yaw_rad: float | None = None, wheel_yaw_rad: float | None = None
    ) -> tuple[SlipEpisode, ...]:
        """Close what is running (an unknown angle where the gyro stopped: heading error NaN);
        reported only if it had lasted the minimum duration."""
        running, self._running = self._running, None
        if running is None or not running.active:
            return ()
        return (_episode(running, gyro_yaw_rad, wheel_yaw_rad, ongoing=False),)


def _episode(
    running: _Running, gyro_yaw_rad: float | None, wheel_yaw_rad: float | None, ongoing: bool
) -> SlipEpisode:
    error = math.nan
    if gyro_yaw_rad is not None and wheel_yaw_rad is not None:
        error = (wheel_yaw_rad - running.wheels_start) - (gyro_yaw_rad - running.gyro_start)
    return SlipEpisode(
        running.kind,
        running.start_t_s,
        running.last_t_s - running.start_t_s,
        running.peak,
        error,
        ongoing,
    )
