"""Exceptions of the package.

Two families, matching the CLI's exit statuses (see ``slipgait --help``):

* :class:`ConfigError` (exit 2): the user's input is wrong.  The message is one line naming the
  field and the reason.
* :class:`SimulationFailure` (exit 3): the input was valid but the hybrid simulation could not
  complete (a singular decoupling matrix, a diverging zero dynamics, no takeoff or no touchdown
  within the time limit, ...).  It carries the time and state where it happened.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "SlipgaitError",
    "ConfigError",
    "SimulationFailure",
    "format_state",
    "one_line",
    "TIMED_PHASES",
]


class SlipgaitError(Exception):
    """Base class of the package's errors."""


MAX_REASON = 500
"""Characters of a ConfigError's reason in its message (the rest is cut: a value quoted in it
may be a megabyte of text)."""


def one_line(text, limit: int) -> str:
    """``text`` on one line (control characters escaped) and at most ``limit`` characters."""
    text = str(text)
    if any(ord(c) < 32 or ord(c) == 127 for c in text):
        text = "".join(c if 32 <= ord(c) != 127 else repr(c)[1:-1] for c in text)
    return text if len(text) <= limit else text[: limit - 3] + "..."


class ConfigError(SlipgaitError, ValueError):
    """Invalid user input: ``field`` names the offending entry, ``reason`` says why."""

    def __init__(self, field: str, reason: str) -> None:
        self.field = field
        self.reason = reason
        super().__init__(f"{one_line(field, 200)}: {one_line(reason, MAX_REASON)}")


TIMED_PHASES = ("stance", "flight", "touchdown", "takeoff")
"""The phases of a hop: a failure there happened at a time since the start of the hop.  A
solver, a study or a comparison has no such time, and its message gives none."""


def format_state(state, labels=None) -> str:
    """``theta1=0.314725 rad, theta2=-0.524763 rad, ...``: each entry of ``state`` with its
    name and unit from ``labels`` (``(name, unit)`` pairs; entries without a label are
    ``x[i]``)."""
    labels = tuple(labels or ())
    parts = []
    for i, v in enumerate(np.asarray(state, dtype=float).ravel()):
        name, unit = labels[i] if i < len(labels) else (f"x[{i}]", "")
        parts.append(f"{name}={v:.6g}" + (f" {unit}" if unit and unit != "1" else ""))
    return ", ".join(parts)


class SimulationFailure(SlipgaitError, RuntimeError):
    """The simulation stopped before completing a hop.

    Attributes
    ----------
    kind : str
        Machine-readable cause: ``singular_decoupling``, ``zero_dynamics_diverged``,
        ``joint_rate_at_touchdown``, ``no_takeoff``, ``no_touchdown``, ``body_hits_ground``,
        ``foot_does_not_lift``, ``no_flight``, ``no_landing``, ``invalid_touchdown``,
        ``integration_failed``, ``no_periodic_gait``, ... (README, "Errors and exit statuses").
    phase : str
        ``stance``, ``flight`` or ``touchdown`` (:data:`TIMED_PHASES`), or what else failed
        (``solver``, ``study``, ``compare``).
    time : float
        s, time of the failure since the start of the hop; NaN where there is none (given as
        None, or a phase outside :data:`TIMED_PHASES`).
    state : ndarray or None
        The state vector of that phase at ``time`` (layout documented by the phase).
    labels : tuple of (name, unit) or None
        The name and unit of each entry of ``state`` (``("theta1", "rad")``, ...), from the
        phase's layout (:func:`slipgait.models.layout.state_labels`); the message names every
        entry with them.
    """

    def __init__(
        self,
        kind: str,
        phase: str,
        time: float | None,
        message: str,
        state: np.ndarray | None = None,
        labels=None,
    ) -> None:
        self.kind = kind
        self.phase = phase
        timed = time is not None and phase in TIMED_PHASES
        self.time = float(time) if timed else math.nan
        self.state = None if state is None else np.asarray(state, dtype=float)
        self.labels = None if labels is None else tuple((str(n), str(u)) for n, u in labels)
        self.message = message
        where = f"{phase} at t = {self.time:.6g} s" if timed else phase
        if self.state is not None:
            where += "; " + format_state(self.state, self.labels)
        super().__init__(f"{kind}: {message} ({where})")

    def record(self) -> dict:
        """The failure as summary.json keeps it: kind, phase, hop (set on the exception by a
        run of hops; None otherwise), time (s) and message."""
        return {
            "kind": self.kind,
            "phase": self.phase,
            "hop": getattr(self, "hop", None),
            "time_s": self.time,
            "message": self.message,
        }
