"""Numerical settings of the SLIP toolkit: which engine integrates the stance, and how finely.

One frozen dataclass, :class:`SlipToolkitOptions`, taken by every entry point of
:mod:`slipgait.slip.running` (and so by :mod:`slipgait.slip.apex` and :mod:`slipgait.slip.maps`)
as ``options=``, and by ``slipgait slip`` as ``--engine``, ``--rtol`` and ``--atol``.  Each field
carries ``metadata={"unit": ..., "doc": ...}`` so that a configuration schema can be generated
from it; invalid values raise :class:`~slipgait.errors.ConfigError` naming the field as
``slip_toolkit.<field>``.

Fields left at ``None`` take a default that depends on the engine or on the SLIP:

======================  ==========================  ============================
field                   ``engine="fast"``            ``engine="reference"``
======================  ==========================  ============================
``rtol``                :data:`FAST_RTOL` (1e-11)   :data:`REFERENCE_RTOL` (1e-12)
``atol``                :data:`FAST_ATOL` (1e-12)   :data:`REFERENCE_ATOL` (1e-12)
``max_stance_time``     10 pi sqrt(m/k)             10 pi sqrt(m/k)
``h_max``               pi sqrt(m/k) / 16           pi sqrt(m/k) / 16
======================  ==========================  ============================

(``pi sqrt(m/k)`` is the half period of the leg spring,
:func:`~slipgait.slip.hybrid.stance_time_scale`.)
With the fast defaults one apex-to-apex evaluation keeps the energy to ~1e-11 relative; the
reference defaults to ~1e-14.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any

from slipgait.errors import ConfigError

__all__ = [
    "SlipToolkitOptions",
    "ENGINE_NAMES",
    "FAST_RTOL",
    "FAST_ATOL",
    "REFERENCE_RTOL",
    "REFERENCE_ATOL",
]

#: The stance integrators, as the hop names its engines (``SimulationOptions.engine``).
ENGINE_NAMES = ("fast", "reference")

#: Default tolerances of the fast engine's Dormand-Prince 5(4) stance integrator.
FAST_RTOL = 1e-11
FAST_ATOL = 1e-12
#: Default tolerances of the reference engine (scipy's DOP853, flight and stance).
REFERENCE_RTOL = 1e-12
REFERENCE_ATOL = 1e-12

_PREFIX = "slip_toolkit"


@dataclass(frozen=True)
class SlipToolkitOptions:
    """How the SLIP toolkit integrates a gait.

    Attributes
    ----------
    engine : {"fast", "reference"} or None
        ``"fast"``: the compiled Dormand-Prince 5(4) stance of :mod:`slipgait.slip.compiled`
        (linear and polynomial springs); ``"reference"``: scipy's ``solve_ivp`` (DOP853) on
        ``Slip.rhs`` for any spring law, flight included (:mod:`slipgait.slip.reference`).
        None: ``"fast"`` where the spring law compiles, else ``"reference"``.
    rtol : float or None
        Relative tolerance of the stance integrator (dimensionless), in (0, 1).  None: 1e-11
        (fast), 1e-12 (reference).
    atol : float or None
        Absolute tolerance, > 0, in the units of each state component (m, rad, m/s, rad/s of
        (r, phi, r', phi')).  None: 1e-12.
    max_stance_time : float or None
        s, > 0: a stance longer than this fails with ``no_takeoff``.  None: 10 pi sqrt(m/k).
    h_max : float or None
        s, > 0: the largest integrator step in stance (bounds the step so that no event is
        stepped over).  None: pi sqrt(m/k) / 16.
    max_steps : int
        Step budget of one stance of the fast engine (``integration_failed`` beyond it; also
        the number of rows a recorded stance can hold), at most :data:`MAX_STEPS`; the
        reference engine (scipy, no budget) refuses an ``h_max`` that allows more steps than
        this in ``max_stance_time``.
    """

    engine: str | None = field(
        default=None,
        metadata={
            "unit": "",
            "doc": '"fast" (compiled DP5(4)) or "reference" (scipy DOP853); unset: fast where '
            "the spring law compiles",
        },
    )
    rtol: float | None = field(
        default=None,
        metadata={
            "unit": "1",
            "doc": "relative tolerance of the stance integrator (unset: 1e-11 fast, 1e-12 "
            "reference)",
        },
    )
    atol: float | None = field(
        default=None,
        metadata={
            "unit": "m, rad, m/s, rad/s",
            "doc": "absolute tolerance per component of (r, phi, r', phi') (unset: 1e-12)",
        },
    )
    max_stance_time: float | None = field(
        default=None,
        metadata={
            "unit": "s",
            "doc": "a longer stance fails with no_takeoff (unset: 10 pi sqrt(m/k))",
        },
    )
    h_max: float | None = field(
        default=None,
        metadata={
            "unit": "s",
            "doc": "largest stance step, so that no event is stepped over (unset: "
            "pi sqrt(m/k) / 16)",
        },
    )
    max_steps: int = field(
        default=20000,
        metadata={
            "unit": "",
            "doc": "step budget of one stance of the fast engine (integration_failed beyond it; "
            "at most 1000000)",
        },
    )

    def __post_init__(self) -> None:
        if self.engine is not None and self.engine not in ENGINE_NAMES:
            raise ConfigError(
                f"{_PREFIX}.engine", f'expected "fast" or "reference", got {self.engine!r}'
            )
        if self.rtol is not None:
            _positive("rtol", self.rtol)
            if not self.rtol < 1.0:
                raise ConfigError(f"{_PREFIX}.rtol", f"must be below 1, got {self.rtol!r}")
        for name in ("atol", "max_stance_time", "h_max"):
            if getattr(self, name) is not None:
                _positive(name, getattr(self, name))
        if not (isinstance(self.max_steps, int) and not isinstance(self.max_steps, bool)):
            raise ConfigError(
                f"{_PREFIX}.max_steps", f"must be a whole number, got {self.max_steps!r}"
            )
        if not 1 <= self.max_steps <= MAX_STEPS:
            shown = self.max_steps if abs(self.max_steps) < 10**20 else "an integer over 1e20"
            raise ConfigError(
                f"{_PREFIX}.max_steps", f"must be an integer within [1, {MAX_STEPS}], got {shown}"
            )

    def tolerances(self, engine: str) -> tuple[float, float]:
        """(rtol, atol) for ``engine``: the given ones, else that engine's defaults."""
        fast = engine == "fast"
        rtol = self.rtol if self.rtol is not None else (FAST_RTOL if fast else REFERENCE_RTOL)
        atol = self.atol if self.atol is not None else (FAST_ATOL if fast else REFERENCE_ATOL)
        return float(rtol), float(atol)

    def to_dict(self) -> dict[str, Any]:
        """The fields as a JSON-ready dict (None for the defaults left unset)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


MAX_STEPS = 1_000_000
"""Largest ``max_steps``: a recorded stance holds max_steps + 2 rows of 5 numbers, allocated
up front (40 MB here; 1e9 asked for 40 GB).  The default is 20,000."""


def _positive(name: str, value: Any) -> None:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    if not (ok and math.isfinite(value) and value > 0):
        raise ConfigError(f"{_PREFIX}.{name}", f"must be a positive finite number, got {value!r}")
