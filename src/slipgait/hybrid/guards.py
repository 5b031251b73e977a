r"""The guards of the hybrid hop, declared once for every engine.

A guard is a scalar function of (t, y) whose zero crossing in its direction is an event; every
guard of the hop is terminal (the integration stops there).  Each phase integrates with one
*guard set*: an ordered tuple of guards.  The reference engine builds solve_ivp events from the
sets below (``terminal`` and ``direction`` from the table), the compiled engine's kernels read
the same table as constant arrays (:data:`GUARD_CODES`, :data:`GUARD_DIRECTIONS`,
:data:`GUARD_COUNT`), and the failure a fired guard means (kind and message) comes from the table
for both.  What each guard evaluates::

    stance
      takeoff                 r - r0                       +1   spring back at rest length
      singular_decoupling     rcond(A) - singular_tolerance -1  eq. 33
      zero_dynamics_diverged  max_joint_rate - max |q_i'|   -1
      body_hits_ground        lowest joint height           -1
    flight (time since takeoff; the prescribed angles from the plan)
      touchdown               y_f                           -1   the foot reaches the ground
      foot_minimum            y_f' + FOOT_MIN_OFFSET        +1   a minimum of the foot height
      zero_dynamics_diverged  max_joint_rate - max |q_i'|   -1
      body_hits_ground        y_f + lowest joint height     -1

The takeoff guard starts at exactly zero after the touchdown reset; its direction (+1, crossing
from below) keeps it from firing at t = 0 (scipy counts a guard that starts at 0 as crossing only
in its direction).  The foot-minimum guard is offset so that it starts strictly positive at
takeoff, where y_f' = 0.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

__all__ = [
    "Guard",
    "GuardSet",
    "GUARD_SETS",
    "GS_STANCE",
    "GS_TOUCHDOWN",
    "GS_PLAN_END",
    "EVALUATIONS",
    "GUARD_CODES",
    "GUARD_DIRECTIONS",
    "GUARD_COUNT",
    "FOOT_MIN_OFFSET",
]

FOOT_MIN_OFFSET = 1e-12
"""m/s. The foot-minimum guard is y_f' + this: positive at takeoff, where y_f' = 0 exactly, so
that the guard does not fire at the start."""


@dataclass(frozen=True)
class Guard:
    """One guard: ``name`` (the failure kind when it is a failure), crossing ``direction``
    (+1 upward, -1 downward), whether its firing is a ``failure``, and the failure message."""

    name: str
    direction: float
    failure: bool
    message: str = ""
    terminal: bool = True


TAKEOFF = Guard("takeoff", +1.0, False)
SINGULAR = Guard(
    "singular_decoupling", -1.0, True, "the decoupling matrix of eq. 31 is near-singular (eq. 33)"
)
JOINT_RATE = Guard(
    "zero_dynamics_diverged",
    -1.0,
    True,
    "joint rate above max_joint_rate: the zero dynamics diverges",
)
BODY_HEIGHT = Guard("body_hits_ground", -1.0, True, "a joint of the body reached the ground")
TOUCHDOWN = Guard("touchdown", -1.0, False)
FOOT_MINIMUM = Guard("foot_minimum", +1.0, False)


@dataclass(frozen=True)
class GuardSet:
    """The guards of one integration: ``phase`` (stance or flight) and the ordered guards."""

    name: str
    phase: str
    guards: tuple[Guard, ...]

    @functools.cached_property  # a frozen set of guards: its names never change
    def names(self) -> tuple[str, ...]:
        return tuple(g.name for g in self.guards)

    def index(self, name: str) -> int:
        return self.names.index(name)


GUARD_SETS = (
    GuardSet("stance", "stance", (TAKEOFF, SINGULAR, JOINT_RATE, BODY_HEIGHT)),
    GuardSet("touchdown", "flight", (TOUCHDOWN, FOOT_MINIMUM, JOINT_RATE, BODY_HEIGHT)),
    GuardSet("plan_end", "flight", (JOINT_RATE, BODY_HEIGHT)),
)
"""Stance until takeoff; flight until touchdown; flight to the end of the plan (tau = T_f)."""
GS_STANCE, GS_TOUCHDOWN, GS_PLAN_END = range(len(GUARD_SETS))

EVALUATIONS = tuple(dict.fromkeys((gs.phase, g.name) for gs in GUARD_SETS for g in gs.guards))
"""The distinct guard functions: (phase, guard name); a guard's code is its index here."""

_MAX = max(len(gs.guards) for gs in GUARD_SETS)
GUARD_CODES = np.full((len(GUARD_SETS), _MAX), -1, dtype=np.int64)
GUARD_DIRECTIONS = np.zeros((len(GUARD_SETS), _MAX))
GUARD_COUNT = np.array([len(gs.guards) for gs in GUARD_SETS], dtype=np.int64)
for _s, _gs in enumerate(GUARD_SETS):
    for _i, _g in enumerate(_gs.guards):
        GUARD_CODES[_s, _i] = EVALUATIONS.index((_gs.phase, _g.name))
        GUARD_DIRECTIONS[_s, _i] = _g.direction
for _a in (GUARD_CODES, GUARD_DIRECTIONS, GUARD_COUNT):
    _a.setflags(write=False)

# guard codes for the compiled kernels (index into EVALUATIONS)
G_STANCE_TAKEOFF = EVALUATIONS.index(("stance", "takeoff"))
G_STANCE_SINGULAR = EVALUATIONS.index(("stance", "singular_decoupling"))
G_STANCE_RATE = EVALUATIONS.index(("stance", "zero_dynamics_diverged"))
G_STANCE_BODY = EVALUATIONS.index(("stance", "body_hits_ground"))
G_FLIGHT_TOUCHDOWN = EVALUATIONS.index(("flight", "touchdown"))
G_FLIGHT_FOOT_MIN = EVALUATIONS.index(("flight", "foot_minimum"))
G_FLIGHT_RATE = EVALUATIONS.index(("flight", "zero_dynamics_diverged"))
G_FLIGHT_BODY = EVALUATIONS.index(("flight", "body_hits_ground"))
