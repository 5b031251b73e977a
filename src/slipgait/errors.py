"""Exceptions of the package.

Two families, matching the CLI's exit statuses (see ``slipgait --help``):

* :class:`ConfigError` (exit 2): the user's input is wrong.  The message is one line naming the
  field and the reason.
* :class:`SimulationFailure` (exit 3): the input was valid but the hybrid simulation could not
  complete (a singular decoupling matrix, a diverging zero dynamics, no takeoff or no touchdown
  within the time limit, ...).  It carries the time and state where it happened.
"""

from __future__ import annotations

import numpy as np

__all__ = ["SlipgaitError", "ConfigError", "SimulationFailure"]


class SlipgaitError(Exception):
    """Base class of the package's errors."""


class ConfigError(SlipgaitError, ValueError):
    """Invalid user input: ``field`` names the offending entry, ``reason`` says why."""

    def __init__(self, field: str, reason: str) -> None:
        self.field = field
        self.reason = reason
        super().__init__(f"{field}: {reason}")


class SimulationFailure(SlipgaitError, RuntimeError):
    """The simulation stopped before completing a hop.

    Attributes
    ----------
    kind : str
        Machine-readable cause: ``singular_decoupling``, ``zero_dynamics_diverged``,
        ``no_takeoff``, ``no_touchdown``, ``body_hits_ground``, ``foot_does_not_lift``,
        ``no_flight``, ``integration_failed``.
    phase : str
        ``stance`` or ``flight``.
    time : float
        s, time of the failure since the start of the hop.
    state : ndarray or None
        The state vector of that phase at ``time`` (layout documented by the phase).
    """

    def __init__(
        self,
        kind: str,
        phase: str,
        time: float,
        message: str,
        state: np.ndarray | None = None,
    ) -> None:
        self.kind = kind
        self.phase = phase
        self.time = float(time)
        self.state = None if state is None else np.asarray(state, dtype=float)
        self.message = message
        where = f"{phase} at t = {self.time:.6g} s"
        if self.state is not None:
            where += " with state " + np.array2string(self.state, precision=6, max_line_width=10**6)
        super().__init__(f"{kind}: {message} ({where})")
