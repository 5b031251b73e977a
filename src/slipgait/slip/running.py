r"""Forward SLIP running and hopping: flight, touchdown by a leg policy, stance, takeoff, apex.

The SLIP of :mod:`slipgait.slip.model` (the same stance dynamics that the biped's
synchronization controller tracks) run as a gait in the plane::

              apex                          apex
          .  o  .                       .  o  .
        .    |    .    flight         .         .
      .      v      o  touchdown    o  takeoff    .
                   / \                \
                  /   \  stance        \
    -------------o-----o----------------o---------------  ground (y = 0), running toward +x
               foot (ahead of the mass at touchdown)

Phases and events, in order (:data:`PHASES`; guards and resets in :mod:`slipgait.slip.hybrid`):

* **flight** (closed form): ballistic, ``x = x0 + vx t``, ``y = y0 + vy0 t - g t^2 / 2``;
  **apex** where ``vy = 0``.
* **touchdown**: after takeoff the leg is swung to the angle that the leg policy commands; the
  foot is at ``l0`` from the mass along that leg and touches the ground when its height
  ``y - l0 sin(alpha)`` crosses zero *downward*.  Only a downward crossing starts a stance: a
  takeoff below the touchdown height (the foot, swung forward, is below the ground) rises
  through the touchdown height with the foot coming up out of the ground and lands after the
  apex; if the apex itself is below the touchdown height, the gait fails with ``no_touchdown``
  instead of starting a phantom stance (a known bug of a published SLIP notebook, which starts
  a stance with the leg already compressed and loses energy).
* **stance**: the spring-mass dynamics of eqs. 14-15 about the foothold (any
  :class:`~slipgait.slip.model.SpringLaw`), integrated numerically.
* **takeoff**: the spring back at rest length moving outward (``r = r0``, ``r' > 0``); the
  next apex follows in closed form.

Angle conventions.  The user-facing **attack angle** ``alpha`` is measured from the ground
(horizontal), as in the SLIP running literature (alpha0 ~ 68 deg for human running): the angle
between the leg and the ground behind the foot, so that alpha < 90 deg puts the foot *ahead* of
the mass when running toward +x.  The package's SLIP angle ``phi`` (method.md sec. 2) is from the
vertical, positive forward, with the mass at ``(r sin phi, r cos phi)`` from the foot; so::

    phi = alpha - pi/2        (touchdown: phi_td = -(90 deg - alpha) < 0, mass behind the foot)
    foot_x = x_mass + l0 cos(alpha),   touchdown height y_td = l0 sin(alpha)

Leg policies (:mod:`slipgait.slip.policies`: :class:`FixedAngle`, :class:`SwingRetraction`,
:class:`RaibertPlacement`) give the attack angle as a function of the time since the last apex
and the forward speed.

Failures (:mod:`slipgait.slip.results`): one type, :class:`GaitFailure`, whose ``kind`` is a
key of :data:`FAILURES`: ``no_touchdown``, ``body_hits_ground``, ``velocity_reversed``,
``no_takeoff``, ``no_apex``, ``no_stance``, ``leg_angle_out_of_range``, ``integration_failed``.

Two engines, as the hop names them (``engine=``, or
:class:`~slipgait.slip.options.SlipToolkitOptions`), which the tests check against each other
(:data:`ENGINES`, each a :class:`SlipEngine`; the entry points below choose one once per call
and never branch on its name):

* ``"fast"`` (:mod:`slipgait.slip.compiled`): a Dormand-Prince 5(4) integrator compiled with
  numba, on :func:`slipgait.slip.model.polar_acceleration` compiled as it is (one formula), with
  events located to round-off; the flight in closed form.  Linear and polynomial springs.
* ``"reference"`` (:mod:`slipgait.slip.reference`): scipy's ``solve_ivp`` (DOP853,
  rtol = atol = 1e-12) on :meth:`Slip.rhs <slipgait.slip.model.Slip.rhs>` for any spring law,
  with the flight integrated too (an independent check of the closed-form flight).

Unset (the default), the engine is ``"fast"`` where the spring law compiles, else
``"reference"``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import ClassVar, Protocol

import numpy as np

from slipgait.errors import ConfigError
from slipgait.slip.compiled import FastEngine
from slipgait.slip.hybrid import (
    apex_guard,
    flight_energy,
    ground_guard,
    reversal_guard,
    stance_guard_value,
    stance_time_scale,
    takeoff_guard,
    touchdown_guard,
    touchdown_polar,
)
from slipgait.slip.model import LinearSpring, Slip, polar_to_cartesian
from slipgait.slip.options import SlipToolkitOptions
from slipgait.slip.policies import (
    FixedAngle,
    LegPolicy,
    RaibertPlacement,
    SwingRetraction,
    check_policy,
)
from slipgait.slip.reference import ReferenceEngine
from slipgait.slip.results import (
    FAILURES,
    OK,
    ApexStep,
    Cycle,
    FlightState,
    GaitEvent,
    GaitFailure,
    GaitResult,
    StanceRecord,
    StanceResult,
    failure_phase,
    status_name,
)

__all__ = [
    # entry points
    "simulate",
    "apex_to_apex",
    "apex_to_apex_batch",
    "integrate_stance",
    "warm_up",
    "SlipEngine",
    "ENGINES",
    "PHASES",
    # re-exported from policies, results, hybrid and options, where they are defined
    "LegPolicy",
    "FixedAngle",
    "SwingRetraction",
    "RaibertPlacement",
    "FlightState",
    "GaitEvent",
    "GaitFailure",
    "StanceRecord",
    "StanceResult",
    "GaitResult",
    "ApexStep",
    "FAILURES",
    "OK",
    "status_name",
    "SlipToolkitOptions",
    "flight_energy",
    "stance_time_scale",
    "apex_guard",
    "touchdown_guard",
    "takeoff_guard",
    "ground_guard",
    "reversal_guard",
]


class SlipEngine(Protocol):
    """What an engine of the toolkit provides, for one (SLIP, leg policy, options).

    ``supports(slip)`` says whether it handles the SLIP's spring law; the constructor raises
    ConfigError where it cannot.  ``cycle`` runs one flight -> touchdown -> stance -> takeoff
    from a flight state; ``stance`` one stance from a polar state; ``apex_step`` and
    ``apex_batch`` the apex return map (status codes of :mod:`slipgait.slip.results`).
    A new engine implements these and is added to :data:`ENGINES`.
    """

    name: ClassVar[str]

    @staticmethod
    def supports(slip: Slip) -> bool: ...

    def cycle(self, y0: float, vx0: float, vy0: float, record: bool) -> Cycle: ...

    def stance(self, s0: np.ndarray) -> tuple[int, float, np.ndarray, StanceRecord]: ...

    def apex_step(self, height: float, speed: float) -> tuple[int, float, float]: ...

    def apex_batch(
        self, heights: np.ndarray, speeds: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...


#: Engine name -> engine class (the names of ``SlipToolkitOptions.engine``).
ENGINES: dict[str, type] = {"fast": FastEngine, "reference": ReferenceEngine}


_DEFAULT_OPTIONS = SlipToolkitOptions()


def _engine(
    slip: Slip,
    policy: LegPolicy | None,
    engine: str | None,
    options: SlipToolkitOptions | None,
    *,
    require_gravity: bool = True,
) -> SlipEngine:
    """The engine for this call: ``engine`` if given, else ``options.engine``, else fast where
    the spring law compiles."""
    if options is None:
        options = _DEFAULT_OPTIONS
    elif not isinstance(options, SlipToolkitOptions):
        raise ConfigError("options", f"must be a SlipToolkitOptions, got {type(options).__name__}")
    if engine is not None:
        options = replace(options, engine=engine)  # validated there
    name = options.engine
    if name is None:
        name = "fast" if FastEngine.supports(slip) else "reference"
    return ENGINES[name](slip, policy, options, require_gravity=require_gravity)


# =============================================================================================
# simulate: one loop over the phases of each step
# =============================================================================================


@dataclass
class _Gait:
    """A gait as its phases build it: the events and stances so far, and the flight state
    (x, y, vx, vy) and time t at which the next step starts."""

    slip: Slip
    engine: SlipEngine
    record_stance: bool
    t: float
    x: float
    y: float
    vx: float
    vy: float
    events: list[GaitEvent] = field(default_factory=list)
    stances: list[StanceRecord] = field(default_factory=list)

    def fail(self, kind: str, time: float, state: np.ndarray, **kw) -> GaitFailure:
        """Append the failure's event (kw: its polar, foot_x, attack_angle, guard)."""
        self.events.append(GaitEvent(kind, time, state, guard=kw.pop("guard", math.nan), **kw))
        return GaitFailure.of(kind, time, state)


@dataclass
class _Step:
    """One step in the making: the engine's cycle and what the phases derive from it."""

    cycle: Cycle
    t_td: float = math.nan
    flight_end: np.ndarray | None = None
    foot_x: float = math.nan
    s_td: np.ndarray | None = None
    t_end: float = math.nan
    takeoff: np.ndarray | None = None


def _flight(gait: _Gait, step: _Step, failed: bool) -> GaitFailure | None:
    """Apex (if the step starts before it), then the flight to touchdown (closed form)."""
    c, g = step.cycle, gait.slip.gravity
    x, y, vx, vy = gait.x, gait.y, gait.vx, gait.vy
    if c.tau_apex > 0.0:
        ya = y + 0.5 * vy * vy / g
        state = np.array([x + vx * c.tau_apex, ya, vx, 0.0])
        guard = apex_guard(vy - g * c.tau_apex)
        gait.events.append(GaitEvent("apex", gait.t + c.tau_apex, state, guard=guard))
    tau_td = c.tau_td
    y_td = y + vy * tau_td - 0.5 * g * tau_td * tau_td
    step.flight_end = np.array([x + vx * tau_td, y_td, vx, c.vy_td])
    step.t_td = gait.t + tau_td
    if failed:
        name = status_name(c.status)
        return gait.fail(name, step.t_td, step.flight_end, attack_angle=c.alpha_td)
    return None


def _touchdown(gait: _Gait, step: _Step, failed: bool) -> GaitFailure | None:
    """The touchdown event and reset to the polar stance state; ``no_stance`` if the leg would
    lengthen."""
    c, l0 = step.cycle, gait.slip.rest_length
    a_td = c.alpha_td
    end = step.flight_end
    step.foot_x = end[0] + l0 * math.cos(a_td)
    step.s_td = touchdown_polar(gait.vx, c.vy_td, a_td, l0)
    gait.events.append(
        GaitEvent(
            "touchdown",
            step.t_td,
            end,
            polar=step.s_td,
            foot_x=step.foot_x,
            attack_angle=a_td,
            guard=touchdown_guard(end[1], a_td, l0),
        )
    )
    if failed:
        return gait.fail(status_name(c.status), step.t_td, end, polar=step.s_td, foot_x=step.foot_x)
    return None


def _stance(gait: _Gait, step: _Step, failed: bool) -> GaitFailure | None:
    """The stance's record, and its end: takeoff, or a stance failure."""
    c, l0 = step.cycle, gait.slip.rest_length
    if c.stance is not None:
        t, states, n_steps, nfev, solution = c.stance
        if not gait.record_stance:  # keep the two ends only
            t, states = np.array([0.0, c.t_stance]), np.array([step.s_td, c.polar_end])
        engine = gait.engine.name
        rec = StanceRecord(t, states, step.t_td, step.foot_x, engine, n_steps, nfev, solution)
        gait.stances.append(rec)
    xr, yr, vxr, vyr = polar_to_cartesian(c.polar_end)
    step.t_end = step.t_td + c.t_stance
    step.takeoff = np.array([step.foot_x + xr, yr, vxr, vyr])
    if failed:
        name = status_name(c.status)
        return gait.fail(
            name,
            step.t_end,
            step.takeoff,
            polar=c.polar_end,
            foot_x=step.foot_x,
            guard=stance_guard_value(name, c.polar_end, l0),
        )
    return None


def _takeoff(gait: _Gait, step: _Step, failed: bool) -> GaitFailure | None:
    """The takeoff event; ``no_apex`` if the mass leaves moving down, else the closed-form
    flight to the next apex, where the next step starts.  (The engines' cycle ends at takeoff:
    ``failed`` is never set here.)"""
    c, g, l0 = step.cycle, gait.slip.gravity, gait.slip.rest_length
    cart = step.takeoff
    gait.events.append(
        GaitEvent(
            "takeoff",
            step.t_end,
            cart,
            polar=c.polar_end,
            foot_x=step.foot_x,
            guard=stance_guard_value("takeoff", c.polar_end, l0),
        )
    )
    _, yr, vxr, vyr = cart
    if vyr <= 0.0:
        return gait.fail("no_apex", step.t_end, cart, polar=c.polar_end, foot_x=step.foot_x)
    tau = vyr / g
    gait.x, gait.y, gait.vx, gait.vy = cart[0] + vxr * tau, yr + 0.5 * vyr * vyr / g, vxr, 0.0
    gait.t = step.t_end + tau
    state = np.array([gait.x, gait.y, gait.vx, gait.vy])
    gait.events.append(GaitEvent("apex", gait.t, state, guard=apex_guard(0.0)))
    return None


#: The phases of one step, in order: ``phase(gait, step, failed)`` appends the phase's events
#: and returns its failure, or None.  ``failed`` is set for the phase that owns the engine's
#: failure status (the phase named by its ``FailureKind.phase`` in results.FAILURE_KINDS).
PHASES = (
    ("flight", _flight),
    ("touchdown", _touchdown),
    ("stance", _stance),
    ("takeoff", _takeoff),
)


def simulate(
    slip: Slip,
    policy: LegPolicy,
    start: FlightState,
    n_steps: int = 1,
    *,
    engine: str | None = None,
    options: SlipToolkitOptions | None = None,
    record_stance: bool = True,
) -> GaitResult:
    """Run the SLIP gait from a flight state for ``n_steps`` stances, each up to the next apex.

    Parameters
    ----------
    slip : Slip
        Mass, spring law (rest length = leg length l0), gravity (> 0).
    policy : LegPolicy
        Where the leg is during flight (:class:`FixedAngle`, :class:`SwingRetraction`,
        :class:`RaibertPlacement`).
    start : FlightState
        The initial flight state; ``FlightState.apex(height, speed)`` for an apex.  A start
        that is not an apex may be below the touchdown height while rising (a takeoff).
    n_steps : int
        Number of stances; the run ends at the apex after the last one.
    engine : {"fast", "reference"}, optional
        The stance integrator (see the module docstring); overrides ``options.engine``.
    options : SlipToolkitOptions, optional
        Tolerances, stance time limit (``no_takeoff`` beyond it), largest step, step budget.
    record_stance : bool
        Keep every accepted integrator step of each stance in ``result.stances`` (else only
        the touchdown and takeoff states).

    Returns
    -------
    GaitResult
        Events (apex, touchdown, takeoff, and the failure if any) with their states, the
        stances' raw integrator output, and the failure.

    Examples
    --------
    >>> from slipgait.slip.model import LinearSpring, Slip
    >>> slip = Slip(80.0, LinearSpring(20000.0, 1.0))
    >>> res = simulate(slip, FixedAngle.from_degrees(68.0), FlightState.apex(1.0, 5.0), 3)
    >>> res.succeeded, len(res.events_named("touchdown"))
    (True, 3)
    """
    check_policy(policy)
    if not isinstance(start, FlightState):
        raise ConfigError("start", f"must be a FlightState, got {type(start).__name__}")
    if n_steps < 1:
        raise ConfigError("n_steps", f"must be >= 1, got {n_steps!r}")
    backend = _engine(slip, policy, engine, options)
    gait = _Gait(slip, backend, record_stance, 0.0, start.x, start.y, start.vx, start.vy)
    if start.vy == 0.0:
        gait.events.append(GaitEvent("apex", 0.0, start.as_array(), guard=apex_guard(0.0)))
    failure = None
    for _ in range(n_steps):
        step = _Step(backend.cycle(gait.y, gait.vx, gait.vy, record_stance))
        owner = failure_phase(step.cycle.status)
        for name, phase in PHASES:
            failure = phase(gait, step, name == owner)
            if failure is not None:
                break
        if failure is not None:
            break
    return GaitResult(
        slip, policy, start, backend.name, tuple(gait.events), tuple(gait.stances), failure
    )


# =============================================================================================
# The apex return map and the stance alone
# =============================================================================================


def apex_to_apex(
    slip: Slip,
    policy: LegPolicy,
    height: float,
    speed: float,
    *,
    engine: str | None = None,
    options: SlipToolkitOptions | None = None,
) -> ApexStep:
    """One evaluation of the apex return map: apex (height m, speed m/s) -> next apex.

    The fast entry point (no events or stance data kept); :func:`simulate` with
    ``n_steps=1`` gives the same numbers with the full record.
    """
    check_policy(policy)
    backend = _engine(slip, policy, engine, options)
    e0 = flight_energy(slip, height, speed, 0.0)
    status, y1, vx1 = backend.apex_step(height, speed)
    if status != OK:
        return ApexStep(status_name(status), math.nan, math.nan, math.nan)
    e1 = flight_energy(slip, y1, vx1, 0.0)
    return ApexStep("ok", float(y1), float(vx1), abs(e1 - e0) / abs(e0))


def apex_to_apex_batch(
    slip: Slip,
    policy: LegPolicy,
    heights: np.ndarray,
    speeds: np.ndarray,
    *,
    engine: str | None = None,
    options: SlipToolkitOptions | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vectorized :func:`apex_to_apex`: returns (status codes, next heights, next speeds).

    Status codes: 0 ok, else see :func:`status_name`.  One compiled loop on the fast engine; a
    Python loop on the reference engine.
    """
    heights = np.ascontiguousarray(heights, dtype=float).ravel()
    speeds = np.ascontiguousarray(speeds, dtype=float).ravel()
    if heights.shape != speeds.shape:
        raise ConfigError("speeds", "must have the shape of heights")
    check_policy(policy)
    return _engine(slip, policy, engine, options).apex_batch(heights, speeds)


def integrate_stance(
    slip: Slip,
    state: np.ndarray,
    *,
    engine: str | None = None,
    options: SlipToolkitOptions | None = None,
) -> StanceResult:
    """Integrate one SLIP stance from the polar state (r, phi, r', phi') to its first event.

    Events: takeoff (r = r0 moving outward), body reaches the ground (r cos phi = 0), forward
    velocity reverses (r' sin phi + r phi' cos phi = 0, downward).  Gravity may be 0 here (a
    gravity-free stance is a central-force problem; radially, a harmonic oscillator).
    ``options.max_stance_time`` (default 10 pi sqrt(m/k)) ends it with ``no_takeoff``.
    """
    s0 = np.asarray(state, dtype=float).ravel()
    if s0.shape != (4,) or not np.all(np.isfinite(s0)) or s0[0] <= 0:
        raise ConfigError("state", "must be a finite (r, phi, r', phi') with r > 0")
    backend = _engine(slip, None, engine, options, require_gravity=False)
    status, t_end, s_end, record = backend.stance(s0)
    name = "takeoff" if status == OK else status_name(status)
    guard = stance_guard_value(name, s_end, slip.rest_length)
    return StanceResult(name, float(t_end), np.asarray(s_end), guard, record)


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernels, e.g. before forking workers."""
    slip = Slip(80.0, LinearSpring(20000.0, 1.0))
    apex_to_apex(slip, FixedAngle(1.19), 1.0, 5.0)
    apex_to_apex(slip, SwingRetraction(1.19, 1.0), 1.0, 5.0)
    apex_to_apex_batch(slip, FixedAngle(1.19), np.array([1.0]), np.array([5.0]))
    simulate(slip, FixedAngle(1.19), FlightState.apex(1.0, 5.0), 1)
