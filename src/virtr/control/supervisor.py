"""Safety supervisor: a latched stop when the repeat can no longer be trusted.

The repeat loop calls :meth:`SafetySupervisor.update` every control tick with the time, the
localization chain's state, the tracker's lateral error and whether the MPC solved, then sends
``filter(command)`` to the robot. The robot stops for good (until :meth:`reset`) when

- localization has been ``"lost"`` for longer than ``max_lost_s`` without interruption;
- it has gone without ``"localized"`` (dead reckoning or lost) for longer than
  ``max_dead_reckoning_s``, or over more than ``max_dead_reckoning_m`` of odometry;
- |lateral error| leaves the corridor (or is not finite);
- the MPC failed ``max_consecutive_solver_failures`` times in a row (VT&R3: a failed solve
  stops the robot, so 1).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from virtr.core.errors import ConfigError, InputError

LOCALIZATION_STATES = ("localized", "dead_reckoning", "lost")


@dataclass(frozen=True)
class SupervisorConfig:
    """Stop conditions of the safety supervisor."""

    max_lost_s: float = 1.0
    """Longest tolerated continuous 'lost' localization, seconds."""
    max_dead_reckoning_s: float = 5.0
    """Longest tolerated time without 'localized' (dead reckoning or lost), seconds."""
    max_dead_reckoning_m: float | None = None
    """Longest tolerated odometry distance without 'localized', metres (None = no limit; needs
    ``odometry_m`` in :meth:`SafetySupervisor.update`)."""
    corridor_m: float = 0.5
    """Largest tolerated |lateral error|, metres (the MPC's hard corridor)."""
    max_consecutive_solver_failures: int = 1
    """Stop after this many failed MPC solves in a row."""

    def __post_init__(self) -> None:
        for f in ("max_lost_s", "max_dead_reckoning_s", "corridor_m"):
            v = getattr(self, f)
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"SupervisorConfig.{f} must be finite and > 0, got {v!r}")
        m = self.max_dead_reckoning_m
        if m is not None and not (np.isfinite(m) and m > 0):
            raise ConfigError(
                f"SupervisorConfig.max_dead_reckoning_m must be None or > 0, got {m!r}"
            )
        n = self.max_consecutive_solver_failures
        if not (isinstance(n, int) and n >= 1):
            raise ConfigError(
                f"SupervisorConfig.max_consecutive_solver_failures must be an int >= 1, got {n!r}"
            )


@dataclass(frozen=True)
class SafetyDecision:
    """The supervisor's verdict this tick.

    Attributes:
        stop: the robot must stop (latched: stays True until reset).
        reason: why it stopped (the first cause, kept while latched), or ``"ok"``.
    """

    stop: bool
    reason: str


class SafetySupervisor:
    """Latched stop on lost localization, long dead reckoning, corridor exit or solver failure.

    Example:
        >>> sup = SafetySupervisor(SupervisorConfig())
        >>> sup.update(0.0, "localized", 0.05, True)
        SafetyDecision(stop=False, reason='ok')
        >>> sup.update(0.1, "lost", 0.05, True).stop
        False
        >>> sup.update(1.3, "lost", 0.05, True)
        SafetyDecision(stop=True, reason='localization lost for 1.20 s > 1.0 s')
        >>> sup.filter((1.0, 0.2))
        (0.0, 0.0)
    """

    def __init__(self, config: SupervisorConfig | None = None) -> None:
        self.config = config or SupervisorConfig()
        self.reset()

    def reset(self) -> None:
        """Clear the latch and all timers (e.g. after an operator restarts the repeat)."""
        self._decision = SafetyDecision(False, "ok")
        self._last_t: float | None = None
        self._lost_since: float | None = None
        self._unlocalized_since: float | None = None
        self._unlocalized_odom0: float | None = None
        self._failures = 0

    @property
    def stopped(self) -> bool:
        """True once a stop has latched."""
        return self._decision.stop

    def update(
        self,
        t_s: float,
        localization_state: str,
        lateral_error_m: float,
        solver_ok: bool,
        odometry_m: float | None = None,
    ) -> SafetyDecision:
        """Check the stop conditions at time ``t_s``.

        Args:
            t_s: time in seconds (non-decreasing between calls).
            localization_state: ``"localized"``, ``"dead_reckoning"`` or ``"lost"``.
            lateral_error_m: signed cross-track error, metres.
            solver_ok: whether this tick's MPC solve succeeded.
            odometry_m: cumulative odometry distance in metres, for ``max_dead_reckoning_m``.

        Raises:
            InputError: an unknown localization state, or time going backwards.
        """
        if localization_state not in LOCALIZATION_STATES:
            raise InputError(
                f"localization_state must be one of {LOCALIZATION_STATES}, got "
                f"{localization_state!r}"
            )
        t = float(t_s)
        if not np.isfinite(t) or (self._last_t is not None and t < self._last_t):
            raise InputError(
                f"t_s must be finite and non-decreasing, got {t_s!r} after {self._last_t!r}"
            )
        self._last_t = t
        if self._decision.stop:
            return self._decision
        # Timers of the localization state.
        if localization_state == "localized":
            self._unlocalized_since = self._unlocalized_odom0 = None
        elif self._unlocalized_since is None:
            self._unlocalized_since, self._unlocalized_odom0 = t, odometry_m
        if localization_state == "lost":
            if self._lost_since is None:
                self._lost_since = t
        else:
            self._lost_since = None
        self._failures = 0 if solver_ok else self._failures + 1
        reason = self._check(t, float(lateral_error_m), odometry_m)
        if reason is not None:
            self._decision = SafetyDecision(True, reason)
        return self._decision

    def _check(self, t: float, lateral_m: float, odometry_m: float | None) -> str | None:
        """The first violated stop condition, as a message, or None."""
        c = self.config
        if self._lost_since is not None and t - self._lost_since > c.max_lost_s:
            return f"localization lost for {t - self._lost_since:.2f} s > {c.max_lost_s} s"
        if self._unlocalized_since is not None:
            dt = t - self._unlocalized_since
            if dt > c.max_dead_reckoning_s:
                return f"dead reckoning (not localized) for {dt:.2f} s > {c.max_dead_reckoning_s} s"
            if (
                c.max_dead_reckoning_m is not None
                and odometry_m is not None
                and self._unlocalized_odom0 is not None
            ):
                dist = odometry_m - self._unlocalized_odom0
                if dist > c.max_dead_reckoning_m:
                    return (
                        f"dead reckoning (not localized) over {dist:.2f} m > "
                        f"{c.max_dead_reckoning_m} m"
                    )
        if not np.isfinite(lateral_m):
            return f"lateral error is not finite ({lateral_m})"
        if abs(lateral_m) > c.corridor_m:
            return f"lateral error {lateral_m:+.3f} m outside the corridor of +-{c.corridor_m} m"
        if self._failures >= c.max_consecutive_solver_failures:
            return (
                f"MPC solve failed {self._failures} time(s) in a row (limit "
                f"{c.max_consecutive_solver_failures})"
            )
        return None

    def filter(self, command: Any) -> tuple[float, float]:
        """(v [m/s], omega [rad/s]) to send: the command, or zeros once stopped.

        ``command`` is a ``(v, omega)`` pair or an object with ``v_mps`` and ``omega_radps``
        (e.g. a :class:`virtr.control.tracker.TrackerCommand`).
        """
        if self._decision.stop:
            return 0.0, 0.0
        if hasattr(command, "v_mps"):
            return float(command.v_mps), float(command.omega_radps)
        v, w = command
        return float(v), float(w)
