"""A driver's command hold: the last wheel command until it is too old, on two clocks.

Shared by sim_driver and the hardware driver (``BaseDriver``), so both stop on the same rules.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from omni_base.input_age import Arrival
from omni_base.supervision import Log


class CommandWatchdog:
    """A driver's command hold: the last wheel command until it is ``timeout_s`` old.

    ``timeout_s = 0`` disables the timeout (the last command is held forever, as a bench test may
    want); the default in the nodes is 0.5 s. The age is checked on the node clock and on a steady
    clock (``steady_s``; None: the node clock is steady, as in lock-step tests), and the command
    expires when either says so. A node clock that stepped back behind the last command expires
    it whatever the timeout: its age is unknown, so it is not held (nor, on hardware, the board's
    watchdog fed with it) until a new command arrives. Shared by sim_driver and the hardware
    driver (``BaseDriver``), so both stop on the same rules.
    """

    def __init__(self, n_wheels: int, timeout_s: float = 0.5) -> None:
        self._zeros = (0.0,) * n_wheels
        self._command = self._zeros
        self._received = Arrival()
        self._timed_out = True
        self.set_timeout(timeout_s)

    @property
    def timed_out(self) -> bool:
        """True before any command, and while the last one is expired (as of ``command()``)."""
        return self._timed_out

    def set_timeout(self, timeout_s: float) -> None:
        if not (math.isfinite(timeout_s) and timeout_s >= 0.0):
            raise ValueError(f"command timeout must be finite and >= 0, got {timeout_s!r}")
        self.timeout_s = timeout_s

    def on_command(
        self, wheel_speeds_rad_s: Sequence[float], now_s: float, steady_s: float | None = None
    ) -> None:
        if len(wheel_speeds_rad_s) != len(self._zeros):
            raise ValueError(
                f"wheel command has {len(wheel_speeds_rad_s)} values, expected {len(self._zeros)}"
            )
        self._command = tuple(float(v) for v in wheel_speeds_rad_s)
        self._received.mark(now_s, steady_s)
        self._timed_out = False

    def drop_command(self) -> None:
        """Hold zero from now on without changing the command's age (an e-stop: its release must
        not resume the old command)."""
        self._command = self._zeros

    def command(
        self, now_s: float, steady_s: float | None = None
    ) -> tuple[tuple[float, ...], Log | None]:
        """The speeds to apply now, and a log line the first time the command has expired.

        Silence is the normal end of a motion (an idle controller publishes nothing): INFO. A
        clock that stepped back is a fault: WARNING.
        """
        received = self._received
        if received.never:
            return self._zeros, None
        stepped_back = now_s < received.now_s
        if stepped_back or (
            self.timeout_s > 0.0 and received.expired(now_s, steady_s, self.timeout_s)
        ):
            log = None
            if not self._timed_out:
                log = (
                    Log(
                        "warning",
                        f"clock stepped back {received.now_s - now_s:.2f} s since the last "
                        "wheel_commands: stopping the wheels until a new command",
                    )
                    if stepped_back
                    else Log(
                        "info",
                        f"wheel_commands silent for {received.age_s(steady_s, now_s):.2f} s > "
                        f"command_timeout_s={self.timeout_s:.2f}: stopping the wheels",
                    )
                )
            self._timed_out = True
            return self._zeros, log
        self._timed_out = False
        return self._command, None
