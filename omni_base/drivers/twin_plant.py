"""The model's end of the harness's ``--external-plant`` channel: the coupled twin's plant.

The harness reads the firmware's PWM duty, DIR and enable pins and asks for the model's wheel
angles at each step; ``TwinPlant`` steps ``TerminalDrivenBase`` (``omni_base.sim.dynamics``
driven at its motor terminals) with them, on a clock of whole nanoseconds that is the harness's
own (docs/firmware-sim.md, "The coupled twin").
"""

from __future__ import annotations

from decimal import Decimal, InvalidOperation

from omni_base.sim.dynamics import wheel_index
from omni_base.sim.terminal_driven import TerminalDrivenBase

PLANTS = ("first-order", "dynamic")
# The model's longest step: one control tick. New duties cut it short at once (within the
# harness's 100 us sample), so a longer step only spares line round trips (4x fewer than 1 ms:
# the scheduling waits of a busy machine) and the edges spread on a straight line inside it
# stay within 0.2 mrad of the model's curve (a·h²/8 at 70 rad/s²).
DEFAULT_PLANT_STEP_US = 4000
HARNESS_CLOCK_HZ = 16_000_000  # the simulated ATmega2560's clock: the harness counts its cycles


def harness_us_to_ns(text: str) -> int:
    """A time of the harness's channel (decimal microseconds, exact: its cycles are 1/16 us and
    its plant requests whole microseconds) as whole nanoseconds, exactly; refuses anything else."""
    try:
        value = Decimal(text) * 1000
    except InvalidOperation:
        raise ValueError(f"not a time in microseconds: {text!r}") from None
    if not value.is_finite() or value != value.to_integral_value():
        raise ValueError(f"time {text} us is not a whole number of nanoseconds")
    return int(value)


def harness_cycles_to_ns(cycles: int) -> int:
    """The harness's simulated time (CPU cycles) in nanoseconds, rounded down (a cycle is
    62.5 ns; the model's steps themselves always start and end on whole microseconds)."""
    return cycles * 1_000_000_000 // HARNESS_CLOCK_HZ


def _ns_text(t_ns: int) -> str:
    """Whole nanoseconds as exact decimal seconds (for messages)."""
    sign = "-" if t_ns < 0 else ""
    whole, fraction = divmod(abs(t_ns), 1_000_000_000)
    return f"{sign}{whole}.{fraction:09d}"


class TwinPlant:
    """The model's end of the harness's ``--external-plant`` channel (docs/firmware-sim.md).

    Answers each ``plant T_US H_US U1 U2 U3 EN`` line by stepping ``base`` (a
    ``TerminalDrivenBase``: ``omni_base.sim.dynamics`` driven at its motor terminals) and returns
    the ``angles`` line: the wheel angles at both ends of the step, then the wheel speeds. A
    request inside the current step (the firmware changed its duties there) takes that step back
    to its start and replays it up to the request with its own inputs first.

    Time is kept exactly, in whole nanoseconds (the harness's requests and step lengths are
    whole microseconds, the model's clock counts integer ns): a request meets the model's time
    to the nanosecond however long the twin runs, with no tolerance.

    ``stall_wheel`` stalls (or releases) a wheel of the model from the next request on: the
    model has already answered the current step, and the harness asks again at the latest at
    its end (one ``--plant-step-us``, 4 ms), sooner at the firmware's next duty change.

    ``body``: each answer is preceded by the body's motion over the step (``imu-body``: yaw and
    yaw rate, body-frame velocity at both ends) for the harness's IMU model (``--imu``), so the
    modelled gyro sees the model's true motion, slip included.
    """

    def __init__(self, base: TerminalDrivenBase, body: bool = False) -> None:
        self.base = base
        self.body = body
        self._stalls: dict[int, bool] = {}  # wheel index -> stalled, from the next request on
        self._snapshot: tuple | None = None
        self._step_start_ns = 0
        self._step_end_ns = 0
        self.requests = 0
        self.cuts = 0
        self._step_supply_v = base.supply_v
        self._supply_sent_v: float | None = None  # the supply the harness's ADC was last given

    def stall_wheel(self, index: int, stalled: bool = True) -> None:
        """Stall wheel ``index`` (0 = wheel 1) of the model, or release it, from the next
        request on (the time the model then is at; see the class)."""
        wheel_index(index, self.base.core.n)
        self._stalls[index] = bool(stalled)

    @property
    def step_snapshot(self) -> tuple:
        """The model as it was at the start of the current step (for views in between)."""
        if self._snapshot is None:
            raise ValueError("no step yet")
        return self._snapshot

    @property
    def step_start_ns(self) -> int:
        """Simulated time the current step began (its request), ns."""
        return self._step_start_ns

    @property
    def step_start_s(self) -> float:
        """Simulated time the current step began (its request), s."""
        return self._step_start_ns / 1e9

    def answer(self, line: str) -> str:
        """The answer line (no newline) to one request line."""
        fields = line.split()
        if len(fields) != 7 or fields[0] != "plant":
            raise ValueError(f"not a plant request: {line!r}")
        t_ns = harness_us_to_ns(fields[1])
        step_ns = harness_us_to_ns(fields[2])
        if step_ns <= 0:
            raise ValueError(f"plant request with a step of {fields[2]} us: expected > 0")
        duty = [float(v) for v in fields[3:6]]
        enabled = fields[6] != "0"
        base = self.base
        self.requests += 1
        if t_ns < self._step_start_ns:
            raise ValueError(
                f"plant request at {_ns_text(t_ns)} s, before the current step's start "
                f"{_ns_text(self._step_start_ns)} s"
            )
        if self._snapshot is not None and t_ns < self._step_end_ns:
            self.cuts += 1
            base.restore(self._snapshot)
            base.hold_ns(t_ns - self._step_start_ns)
        elif t_ns < base.t_ns:
            raise ValueError(
                f"plant request at {_ns_text(t_ns)} s, before the model's {_ns_text(base.t_ns)} s"
            )
        else:
            base.hold_ns(t_ns - base.t_ns)  # up to the request with the inputs as they were
        for index, stalled in self._stalls.items():  # from this request's time on
            base.stall_wheel(index, stalled)
        self._stalls.clear()
        core = base.core
        start = core.wheel_angles[0].tolist() + core.wheel_speeds[0].tolist()  # (fast floats)
        body0 = (float(core.pose[0][2]), *core.twist[0].tolist()) if self.body else None
        base.drive(duty, enabled, 0.0)
        self._step_supply_v = base.supply_v
        self._snapshot = base.save()
        self._step_start_ns, self._step_end_ns = t_ns, t_ns + step_ns
        base.hold_ns(step_ns)
        end = core.wheel_angles[0].tolist() + core.wheel_speeds[0].tolist()
        # angles at both ends, then speeds at both ends (the harness's cubic between them)
        values = start[:3] + end[:3] + start[3:] + end[3:]
        answer = "angles " + " ".join(map(repr, values))
        if body0 is not None:
            yaw1, (vx1, vy1, wz1) = float(core.pose[0][2]), core.twist[0].tolist()
            yaw0, vx0, vy0, wz0 = body0
            body = (yaw0, yaw1, wz0, wz1, vx0, vy0, vx1, vy1)
            answer = "imu-body " + " ".join(map(repr, body)) + "\n" + answer
        # The model's supply (a battery's terminal voltage over this step) for the board's ADC,
        # as an input command before the answer, whenever it moved by a millivolt.
        supply_v = self._step_supply_v
        if self._supply_sent_v is None or abs(supply_v - self._supply_sent_v) >= 1e-3:
            self._supply_sent_v = supply_v
            return f"supply {supply_v:.4f}\n{answer}"
        return answer
