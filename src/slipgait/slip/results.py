r"""What SLIP running returns: states, events, failures, stance records, results.

Failures are one type, :class:`GaitFailure` (a :class:`~slipgait.errors.SimulationFailure`, with
the hop's attributes ``kind``, ``phase``, ``time``, ``message``, ``state``): recorded in
:attr:`GaitResult.failure` by :func:`~slipgait.slip.running.simulate`, raised where the toolkit
raises (:func:`~slipgait.slip.apex.fixed_point_2d`).  Its ``kind`` is a key of :data:`FAILURES`;
the kinds shared with the hop have the hop's names (``no_touchdown``, ``body_hits_ground``,
``no_takeoff``, ``integration_failed``).  The compiled kernels report the same kinds as integer
status codes (:data:`FAILURE_KINDS` declares code, name, phase and meaning once;
:func:`status_name` and :func:`status_code` convert).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from slipgait.errors import ConfigError, SimulationFailure
from slipgait.slip.hybrid import flight_energy
from slipgait.slip.model import Slip
from slipgait.slip.policies import LegPolicy, _check_finite

__all__ = [
    "OK",
    "FailureKind",
    "FAILURE_KINDS",
    "FAILURES",
    "status_name",
    "status_code",
    "failure_phase",
    "FlightState",
    "GaitEvent",
    "GaitFailure",
    "StanceRecord",
    "StanceResult",
    "GaitResult",
    "ApexStep",
    "Cycle",
]

# Status codes of the compiled kernels (module constants, so that numba compiles them in).
OK = 0
NO_TOUCHDOWN = 1
BODY_HITS_GROUND = 2
VELOCITY_REVERSED = 3
NO_TAKEOFF = 4
LEG_ANGLE_OUT_OF_RANGE = 5
NO_STANCE = 6
INTEGRATION_FAILED = 7
NO_APEX = 8


@dataclass(frozen=True)
class FailureKind:
    """One way a gait fails: kernel status ``code``, ``name`` (``GaitFailure.kind``), the
    ``phase`` that detects it (``flight``, ``touchdown``, ``stance``, ``takeoff``) and its
    meaning."""

    code: int
    name: str
    phase: str
    message: str


#: Every failure of the gait, declared once.
FAILURE_KINDS: tuple[FailureKind, ...] = (
    FailureKind(
        NO_TOUCHDOWN,
        "no_touchdown",
        "flight",
        "the leg at its touchdown angle stays below the ground: the apex (or the start of the "
        "descent) is below the touchdown height l0 sin(alpha)",
    ),
    FailureKind(
        BODY_HITS_GROUND,
        "body_hits_ground",
        "stance",
        "the mass reaches the ground (y = r cos phi = 0) during stance",
    ),
    FailureKind(
        VELOCITY_REVERSED,
        "velocity_reversed",
        "stance",
        "the forward velocity reverses (vx < 0) during stance: the mass falls back",
    ),
    FailureKind(
        NO_TAKEOFF,
        "no_takeoff",
        "stance",
        "the spring does not return to its rest length within the stance time limit",
    ),
    FailureKind(
        NO_APEX,
        "no_apex",
        "takeoff",
        "takeoff with a non-positive vertical velocity: no flight apex follows",
    ),
    FailureKind(
        NO_STANCE,
        "no_stance",
        "touchdown",
        "the leg lengthens at touchdown (r' >= 0): the spring would not compress",
    ),
    FailureKind(
        LEG_ANGLE_OUT_OF_RANGE,
        "leg_angle_out_of_range",
        "flight",
        "the leg policy commands an attack angle outside (0, 180) deg",
    ),
    FailureKind(
        INTEGRATION_FAILED,
        "integration_failed",
        "stance",
        "the stance integrator exceeded its step budget or its step underflowed",
    ),
)

#: Failure name -> what it means.  ``GaitFailure.kind`` is one of these keys.
FAILURES: dict[str, str] = {k.name: k.message for k in FAILURE_KINDS}
_BY_CODE = {k.code: k for k in FAILURE_KINDS}
_BY_NAME = {k.name: k for k in FAILURE_KINDS}


def status_name(code: int) -> str:
    """Name of a kernel status code: ``"ok"`` or a key of :data:`FAILURES`."""
    return "ok" if code == OK else _BY_CODE[int(code)].name


def status_code(name: str) -> int:
    """Kernel status code of ``"ok"`` or a key of :data:`FAILURES`."""
    return OK if name == "ok" else _BY_NAME[name].code


def failure_phase(code: int) -> str | None:
    """The phase that detects the failure ``code`` (None for OK)."""
    return None if code == OK else _BY_CODE[int(code)].phase


class GaitFailure(SimulationFailure):
    """Why a gait stopped (a :class:`~slipgait.errors.SimulationFailure`: exit status 3 when
    raised to the CLI).

    Attributes
    ----------
    kind : str
        A key of :data:`FAILURES`.
    phase : str
        Where it was detected: ``flight``, ``touchdown``, ``stance`` or ``takeoff`` (from
        :data:`FAILURE_KINDS`); ``apex_map`` for a failure of the apex return map raised by a
        fixed-point search, whose ``state`` is then (apex height m, apex speed m/s).
    time : float
        s since the start of the simulation (0 for ``apex_map``).
    message : str
        What it means (:data:`FAILURES`, or more specific where raised).
    state : ndarray, shape (4,)
        (x, y, vx, vy) of the mass, m and m/s, at ``time``.
    """

    @classmethod
    def of(cls, kind: str, time: float, state: np.ndarray) -> GaitFailure:
        """The failure ``kind`` at ``time`` and ``state``, with its phase and message."""
        k = _BY_NAME[kind]
        return cls(k.name, k.phase, time, k.message, state)

    def __init__(self, kind, phase, time, message, state=None, labels=None) -> None:
        if labels is None and state is not None:
            labels = _APEX_LABELS if phase == "apex_map" else _MASS_LABELS
        super().__init__(kind, phase, time, message, state, labels)

    def __reduce__(self):  # picklable (e.g. out of a process pool) with its attributes
        return (type(self), (self.kind, self.phase, self.time, self.message, self.state))


_MASS_LABELS = (("x", "m"), ("y", "m"), ("vx", "m/s"), ("vy", "m/s"))
_APEX_LABELS = (("apex_height", "m"), ("apex_speed", "m/s"))


@dataclass(frozen=True)
class FlightState:
    """State of the mass in flight: position (m) and velocity (m/s), ground at y = 0.

    ``FlightState.apex(height, speed)`` builds an apex state (vy = 0).
    """

    y: float
    vx: float
    vy: float = 0.0
    x: float = 0.0

    def __post_init__(self) -> None:
        for name in ("y", "vx", "vy", "x"):
            _check_finite(name, getattr(self, name))
        if self.y <= 0:
            raise ConfigError("y", f"the mass must be above the ground, got {self.y!r} m")
        if self.vx < 0:
            raise ConfigError("vx", f"must be >= 0 (running toward +x), got {self.vx!r} m/s")

    @classmethod
    def apex(cls, height: float, speed: float, x: float = 0.0) -> FlightState:
        """Apex at ``height`` m above the ground with forward speed ``speed`` m/s."""
        _check_finite("apex_height", height)
        _check_finite("apex_speed", speed)
        if height <= 0:
            raise ConfigError("apex_height", f"must be positive, got {height!r} m")
        if speed < 0:
            raise ConfigError("apex_speed", f"must be >= 0, got {speed!r} m/s")
        return cls(float(height), float(speed), 0.0, float(x))

    def as_array(self) -> np.ndarray:
        """(x, y, vx, vy)."""
        return np.array([self.x, self.y, self.vx, self.vy])


@dataclass(frozen=True)
class GaitEvent:
    """One event of a gait.

    Attributes
    ----------
    name : str
        ``apex``, ``touchdown``, ``takeoff`` or a failure name (:data:`FAILURES`).
    time : float
        s since the start of the simulation.
    state : ndarray, shape (4,)
        (x, y, vx, vy) of the mass, m and m/s.
    polar : ndarray, shape (4,), or None
        (r, phi, r', phi') about the foothold for events in or at the edges of stance.
    foot_x : float or None
        m, the foothold (touchdown, takeoff, stance failures).
    attack_angle : float or None
        rad from the ground: the leg angle at touchdown (and at a flight failure).
    guard : float
        The value of this event's event function at the reported state (0 to tolerance for
        apex, touchdown, takeoff, body_hits_ground and velocity_reversed; nan for the others).
    """

    name: str
    time: float
    state: np.ndarray
    polar: np.ndarray | None = None
    foot_x: float | None = None
    attack_angle: float | None = None
    guard: float = math.nan


@dataclass(frozen=True)
class StanceRecord:
    """Raw output of one stance integration.

    Attributes
    ----------
    t : ndarray, shape (n,)
        s since touchdown, at the integrator's accepted steps and the final event.
    states : ndarray, shape (n, 4)
        (r, phi, r', phi') about the foothold (m, rad, m/s, rad/s).
    touchdown_time : float
        s since the start of the simulation.
    foot_x : float
        m.
    engine : str
        ``fast`` or ``reference``.
    n_steps : int
        Accepted integrator steps.
    nfev : int
        Right-hand-side evaluations (including event location).
    solution : object
        The raw ``scipy.integrate.OdeResult`` (reference engine) or None.
    """

    t: np.ndarray
    states: np.ndarray
    touchdown_time: float
    foot_x: float
    engine: str
    n_steps: int
    nfev: int
    solution: Any = None


@dataclass(frozen=True)
class StanceResult:
    """Result of :func:`~slipgait.slip.running.integrate_stance`.

    ``status`` is ``takeoff`` or a stance failure (``body_hits_ground``, ``velocity_reversed``,
    ``no_takeoff``, ``integration_failed``); ``final`` the polar state at the end (m, rad, m/s,
    rad/s); ``guard`` the value of the ending event's function there (nan without an event);
    ``record`` the raw integrator output.
    """

    status: str
    duration: float
    final: np.ndarray
    guard: float
    record: StanceRecord


class Cycle(NamedTuple):
    """What an engine returns for one flight -> touchdown -> stance -> takeoff (a named tuple:
    one is made per step, and a tuple is the cheapest immutable record).

    Attributes
    ----------
    status : int
        OK (took off) or the failure's status code.
    tau_apex, tau_td : float
        s from the cycle's start to the apex (negative: the start is past it) and to touchdown
        (or to where the flight failed).
    alpha_td : float
        rad from the ground, the leg angle at touchdown (or where the flight failed).
    vy_td : float
        m/s, vertical velocity at touchdown.
    t_stance : float
        s, stance duration (0 without a stance).
    polar_end : ndarray, shape (4,), or None
        Polar state at the end of the stance (at touchdown for ``no_stance``).
    stance : tuple or None
        The stance's raw output, ``(t, states, n_steps, nfev, solution)`` as in
        :class:`StanceRecord`, or None when no stance was integrated.
    """

    status: int
    tau_apex: float
    tau_td: float
    alpha_td: float
    vy_td: float
    t_stance: float = 0.0
    polar_end: np.ndarray | None = None
    stance: tuple | None = None


@dataclass(frozen=True)
class GaitResult:
    """Result of :func:`~slipgait.slip.running.simulate`: events in time order, the stances'
    raw data, any failure.

    Attributes
    ----------
    slip, policy, start
        The inputs.
    engine : str
        ``fast`` or ``reference``.
    events : tuple of GaitEvent
    stances : tuple of StanceRecord
    failure : GaitFailure or None
        None when every requested step completed (ending at an apex).
    """

    slip: Slip
    policy: LegPolicy
    start: FlightState
    engine: str
    events: tuple[GaitEvent, ...]
    stances: tuple[StanceRecord, ...]
    failure: GaitFailure | None = None

    @property
    def succeeded(self) -> bool:
        return self.failure is None

    def events_named(self, name: str) -> list[GaitEvent]:
        return [e for e in self.events if e.name == name]

    @property
    def apex_heights(self) -> np.ndarray:
        """m, the heights of the apexes in order (the start too if it is an apex)."""
        return np.array([e.state[1] for e in self.events_named("apex")])

    @property
    def apex_speeds(self) -> np.ndarray:
        """m/s, the forward speeds at the apexes."""
        return np.array([e.state[2] for e in self.events_named("apex")])

    def energies(self) -> np.ndarray:
        """J, total energy at each event (flight: m g y + m v^2 / 2; stance: plus the spring)."""
        out = []
        for e in self.events:
            if e.polar is not None:
                out.append(self.slip.energy(e.polar))
            else:
                out.append(flight_energy(self.slip, e.state[1], e.state[2], e.state[3]))
        return np.array(out)

    @property
    def energy_error(self) -> float:
        """Largest |E - E_start| / E_start over the events and the recorded stance states."""
        e0 = flight_energy(self.slip, self.start.y, self.start.vx, self.start.vy)
        worst = float(np.max(np.abs(self.energies() - e0))) if self.events else 0.0
        for s in self.stances:
            if len(s.states):
                e = np.array([self.slip.energy(row) for row in s.states])
                worst = max(worst, float(np.max(np.abs(e - e0))))
        return worst / abs(e0)


@dataclass(frozen=True)
class ApexStep:
    """One evaluation of the apex-to-apex map (:func:`~slipgait.slip.running.apex_to_apex`).

    ``status`` is ``"ok"`` or a key of :data:`FAILURES`; ``height`` (m) and ``speed`` (m/s) are
    the next apex (nan on failure); ``energy_error`` is |E_next - E| / E (nan on failure).
    """

    status: str
    height: float
    speed: float
    energy_error: float

    @property
    def ok(self) -> bool:
        return self.status == "ok"
