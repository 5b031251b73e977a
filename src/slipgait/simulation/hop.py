r"""Hybrid simulation of one hop: stance -> takeoff -> flight -> touchdown (paper secs. 2-5).

Phases, guards and resets::

    stance  y = (q, q', r, phi, r', phi')           foot pinned at (x_foot, 0)
      guard takeoff:   r - r0 = 0, direction +1      (spring back at rest length, moving out)
      reset:           foot released with zero velocity; flight plan from the takeoff state
    flight  y = (q_n, q_n', x_f, y_f, x_f', y_f')   lower n-1 angles prescribed (eq. 7)
      guard touchdown: y_f = 0, direction -1         (foot reaches the ground)

Failure guards in both phases (terminal, each reported with time and state through
:class:`~slipgait.errors.SimulationFailure`): reciprocal condition number of the decoupling
matrix below ``singular_tolerance`` (eq. 33), a joint rate above ``max_joint_rate`` (diverging zero
dynamics), a joint below the ground; running out of ``max_stance_time`` / ``max_flight_time``.

Events are located by scipy's root finder on the dense output to solver tolerance; each guard
has an explicit direction, so the takeoff guard, which starts at zero, does not fire at t = 0;
``max_step`` bounds the step so two crossings cannot be jumped over.  Results keep the raw
``solve_ivp`` output of each phase.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.integrate import OdeSolution, solve_ivp
from scipy.optimize import OptimizeResult, brentq

from slipgait.control.flight import CubicProfile, FlightDynamics, ballistic_flight_time
from slipgait.control.sync import (
    SyncGains,
    SynchronizationController,
    slip_initial_state,
)
from slipgait.errors import ConfigError, SimulationFailure
from slipgait.models.chain import PlanarChain
from slipgait.slip.model import Slip

__all__ = [
    "TouchdownState",
    "SimulationOptions",
    "HopProblem",
    "PhaseResult",
    "HopResult",
    "simulate_hop",
    "simulate_hops",
    "simulate_hops_until_failure",
    "validate_touchdown",
]


def _finite_vector(name: str, values, n: int) -> tuple[float, ...]:
    arr = np.asarray(values, dtype=float)
    if arr.shape != (n,):
        raise ConfigError(name, f"expected {n} values, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(name, "values must be finite (no NaN or infinity)")
    return tuple(float(v) for v in arr)


@dataclass(frozen=True)
class TouchdownState:
    """Biped state at touchdown: foot on the ground at rest (no impact).

    Attributes
    ----------
    theta : tuple of float
        Absolute link angles q, rad (from the vertical, + tilts forward).
    dtheta : tuple of float
        Angular rates q', rad/s.
    """

    theta: tuple[float, ...]
    dtheta: tuple[float, ...]

    @property
    def q(self) -> np.ndarray:
        return np.array(self.theta)

    @property
    def dq(self) -> np.ndarray:
        return np.array(self.dtheta)

    @classmethod
    def table2(cls) -> TouchdownState:
        """Table 2 as printed with the signs NOTES.md suggests: (pi/10, -pi/6, pi/8) rad,
        (16.7, -13.7, 0) rad/s.  Its stance ends in a singular zero dynamics (see README)."""
        return cls((math.pi / 10, -math.pi / 6, math.pi / 8), (16.7, -13.7, 0.0))


@dataclass(frozen=True)
class SimulationOptions:
    """Numerical settings of the hybrid simulation.

    Attributes
    ----------
    rtol, atol : float
        Relative and absolute tolerances of the integrator (DOP853).
    max_step : float
        s, upper bound on a step, so that no event is stepped over.
    max_stance_time, max_flight_time : float
        s, time limits of the phases.
    singular_tolerance : float
        Stop when sigma_min/sigma_max of the decoupling matrix falls below this.
    max_joint_rate : float
        rad/s, stop when any |q_i'| exceeds this (diverging zero dynamics).
    contact_tolerance : float
        m. A foot whose lowest point in flight comes within this height of the ground lands
        there (a tangential touchdown, the no-impact landing of eq. 11).  The method's foot
        arrives at rest at the bottom of a smooth minimum of its height, so without such a
        tolerance an arbitrarily small perturbation decides between landing and flying on.
    engine : str
        ``"fast"``: the compiled path (:mod:`slipgait.fast`: numba kernels and a compiled DOP853
        taking the same steps as scipy's); ``"reference"``: numpy kernels with scipy's
        ``solve_ivp``.  The two agree to 1e-8 on every trajectory column (tests/test_fast.py).
    """

    rtol: float = 1e-11
    atol: float = 1e-12
    max_step: float = 1e-3
    max_stance_time: float = 0.5
    max_flight_time: float = 1.0
    singular_tolerance: float = 1e-3
    max_joint_rate: float = 300.0
    contact_tolerance: float = 1e-4
    method: str = "DOP853"
    engine: str = "fast"

    def __post_init__(self) -> None:
        if self.engine not in ("reference", "fast"):
            raise ConfigError(
                "simulation.engine", f'expected "fast" or "reference", got {self.engine!r}'
            )
        for key in (
            "rtol",
            "atol",
            "max_step",
            "max_stance_time",
            "max_flight_time",
            "singular_tolerance",
            "max_joint_rate",
            "contact_tolerance",
        ):
            v = getattr(self, key)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(
                    f"simulation.{key}", f"must be a positive finite number, got {v!r}"
                )


@dataclass(frozen=True)
class HopProblem:
    """Everything that defines one hop.

    Attributes
    ----------
    chain : PlanarChain
    stiffness_per_mass : float
        k/m of the SLIP, N/(kg m) (Table 1: 3000).
    gains : SyncGains
    touchdown : TouchdownState
        Initial state of the hop.
    target : TouchdownState or None
        Desired next-touchdown state for the flight cubics; ``None`` means ``touchdown``
        (a periodic hop).
    flight_time : float or None
        s; ``None`` derives it from the ballistic CoM (:func:`ballistic_flight_time`).
    options : SimulationOptions
    """

    chain: PlanarChain
    stiffness_per_mass: float = 3000.0
    gains: SyncGains = SyncGains()
    touchdown: TouchdownState = field(default_factory=TouchdownState.table2)
    target: TouchdownState | None = None
    flight_time: float | None = None
    options: SimulationOptions = SimulationOptions()

    def __post_init__(self) -> None:
        k = self.stiffness_per_mass
        if not (isinstance(k, (int, float)) and math.isfinite(k) and k > 0):
            raise ConfigError(
                "slip.stiffness_per_mass",
                f"must be a positive finite number, got {k!r}",
            )
        if self.flight_time is not None and not (
            math.isfinite(self.flight_time) and self.flight_time > 0
        ):
            raise ConfigError("flight.duration", f"must be positive, got {self.flight_time!r}")
        validate_touchdown(self.chain, self.touchdown, "touchdown")
        if self.target is not None:
            validate_touchdown(self.chain, self.target, "target", need_compression=False)

    @property
    def flight_target(self) -> TouchdownState:
        return self.touchdown if self.target is None else self.target


def validate_touchdown(
    chain: PlanarChain,
    td: TouchdownState,
    name: str = "touchdown",
    need_compression: bool = True,
) -> None:
    """Raise ConfigError if ``td`` is not a possible touchdown of ``chain``.

    Checks: finite values of the right length; every joint above the ground (foot at y = 0);
    and, for the start of a stance, the CoM moving toward the foot (rho' < 0) so that the SLIP
    spring compresses.
    """
    n = chain.n
    q = np.array(_finite_vector(f"{name}.theta", td.theta, n))
    dq = np.array(_finite_vector(f"{name}.dtheta", td.dtheta, n))
    heights = chain.joint_positions(q)[1:, 1]
    if np.any(heights <= 0):
        i = int(np.argmax(heights <= 0))
        raise ConfigError(
            f"{name}.theta",
            f"the body is below the ground (joint {i + 1} at height {heights[i]:.4g} m)",
        )
    if need_compression:
        _, _, drho, _ = chain.polar(q, dq)
        if not drho < 0:
            raise ConfigError(
                f"{name}.dtheta",
                f"the CoM moves away from the foot (rho' = {drho:.4g} m/s >= 0): no stance",
            )


@dataclass(frozen=True)
class PhaseResult:
    """One phase of the hop.

    Attributes
    ----------
    phase : str
        ``stance`` or ``flight``.
    t0, t1 : float
        s, absolute start and end times.
    raw : scipy OdeResult
        The solver output (dense ``sol`` in the phase's local time, events, nfev).
    model : object
        The closed-loop model whose ``rhs`` was integrated (SynchronizationController or
        FlightDynamics).
    foot_x : float
        m, stance foothold (stance) or 0 (flight states carry the foot).
    """

    phase: str
    t0: float
    t1: float
    raw: object
    model: object
    foot_x: float = 0.0

    @property
    def duration(self) -> float:
        return self.t1 - self.t0

    def state(self, t: float) -> np.ndarray:
        """Phase state at absolute time ``t`` from the dense output."""
        return self.raw.sol(t - self.t0)

    @property
    def final_state(self) -> np.ndarray:
        return self.raw.y[:, -1]


@dataclass(frozen=True)
class HopResult:
    """A completed hop.

    Attributes
    ----------
    problem : HopProblem
    stance, flight : PhaseResult
    slip : Slip
        The master model, initialised from the touchdown state.
    plan : CubicProfile
        The flight cubics.
    takeoff : dict
        Biped state at takeoff: ``theta``, ``dtheta``, CoM position/velocity.
    next_touchdown : dict
        ``theta``, ``dtheta``, ``foot_position``, ``foot_velocity`` at touchdown.
    residual : dict
        Periodicity conditions of eq. 11 and the full touchdown mismatch.
    """

    problem: HopProblem
    stance: PhaseResult
    flight: PhaseResult
    slip: Slip
    plan: CubicProfile
    takeoff: dict
    next_touchdown: dict
    residual: dict

    @property
    def cycle_time(self) -> float:
        return self.flight.t1 - self.stance.t0


def _ivp(opt: SimulationOptions, rhs, t_span, y0, events):
    """solve_ivp with the options' method and tolerances, bounded steps and dense output."""
    return solve_ivp(
        rhs, t_span, y0, method=opt.method, rtol=opt.rtol, atol=opt.atol, max_step=opt.max_step,
        events=events, dense_output=True,
    )  # fmt: skip


def _event(fun, direction: float):
    fun.terminal = True
    fun.direction = direction
    return fun


def _raise_from(raw, names, phase, t0, state_fn, limit_msg):
    """Translate a terminal failure event (or a timeout) of ``raw`` into SimulationFailure."""
    for name, times, states in zip(names, raw.t_events, raw.y_events, strict=True):
        if name in ("takeoff", "touchdown", "foot_minimum") or len(times) == 0:
            continue
        t = t0 + times[0]
        messages = {
            "singular_decoupling": "the decoupling matrix of eq. 31 is near-singular (eq. 33)",
            "zero_dynamics_diverged": "joint rate above max_joint_rate: the zero dynamics diverges",
            "body_hits_ground": "a joint of the body reached the ground",
        }
        raise SimulationFailure(name, phase, t, messages[name], state_fn(states[0]))
    if raw.status == -1:
        raise SimulationFailure(
            "integration_failed", phase, t0 + raw.t[-1], raw.message, raw.y[:, -1]
        )
    raise SimulationFailure(limit_msg[0], phase, t0 + raw.t[-1], limit_msg[1], raw.y[:, -1])


def check_touchdown_conditioning(rc0: float, opt: SimulationOptions, t0: float, state) -> None:
    """Raise singular_decoupling when the stance starts on the singular set of eq. 33 (the
    guard, which watches for a downward crossing, cannot see a start below its threshold)."""
    if rc0 < opt.singular_tolerance:
        raise SimulationFailure(
            "singular_decoupling",
            "stance",
            t0,
            f"the decoupling matrix of eq. 31 is near-singular at touchdown "
            f"(sigma_min/sigma_max = {rc0:.3g} < {opt.singular_tolerance:.3g})",
            state,
        )


def check_takeoff(raw, names, opt: SimulationOptions, t0: float) -> None:
    """Raise the stance's failure (a guard, or no takeoff within max_stance_time) unless
    ``raw`` (solve_ivp-like) ended on the takeoff guard."""
    if raw.status != 1 or len(raw.t_events[0]) == 0:
        _raise_from(
            raw,
            names,
            "stance",
            t0,
            lambda y: y,
            (
                "no_takeoff",
                f"the spring did not return to rest length within "
                f"max_stance_time = {opt.max_stance_time} s",
            ),
        )


def simulate_stance(problem: HopProblem, t0: float = 0.0, foot_x: float = 0.0):
    """Integrate the synchronized stance from ``problem.touchdown`` until takeoff.

    Returns ``(PhaseResult, Slip)``; raises SimulationFailure.
    """
    if problem.options.engine == "fast":
        from slipgait.fast.hop import simulate_stance_fast

        return simulate_stance_fast(problem, t0, foot_x)
    ch, opt = problem.chain, problem.options
    n = ch.n
    q0, dq0 = problem.touchdown.q, problem.touchdown.dq
    s0 = slip_initial_state(ch, q0, dq0)
    slip = Slip.linear(ch.total_mass, float(s0[0]), problem.stiffness_per_mass, ch.gravity)
    ctl = SynchronizationController(ch, slip, problem.gains)
    r0 = slip.rest_length
    rc0 = ctl.conditioning(q0)
    check_touchdown_conditioning(rc0, opt, t0, np.concatenate((q0, dq0, s0)))

    events = [
        _event(lambda t, y: y[2 * n] - r0, 1.0),
        _event(lambda t, y: ctl.conditioning(y[:n]) - opt.singular_tolerance, -1.0),
        _event(lambda t, y: opt.max_joint_rate - np.max(np.abs(y[n : 2 * n])), -1.0),
        _event(
            lambda t, y: np.min(ch.joint_positions(y[:n])[1:, 1]),
            -1.0,
        ),
    ]
    names = (
        "takeoff",
        "singular_decoupling",
        "zero_dynamics_diverged",
        "body_hits_ground",
    )
    y0 = np.concatenate((q0, dq0, s0))
    raw = _ivp(opt, ctl.rhs, (0.0, opt.max_stance_time), y0, events)
    check_takeoff(raw, names, opt, t0)
    return PhaseResult("stance", t0, t0 + raw.t[-1], raw, ctl, foot_x), slip


def no_flight(t0: float, q, dq) -> SimulationFailure:
    """The failure of a takeoff after which the ballistic CoM never comes back down to its
    height in the touchdown posture (no ballistic flight time)."""
    return SimulationFailure(
        "no_flight",
        "flight",
        t0,
        "the ballistic CoM never comes down to its height in the touchdown posture",
        np.concatenate((q, dq)),
    )


def simulate_flight(
    problem: HopProblem,
    q: np.ndarray,
    dq: np.ndarray,
    t0: float,
    foot_x: float,
    until: str = "touchdown",
) -> tuple[PhaseResult, CubicProfile]:
    """Integrate the flight from the takeoff state (q, q') with the foot at (foot_x, 0) at rest.

    ``until="touchdown"`` stops when the foot reaches the ground (the physical hop);
    ``until="plan_end"`` integrates to the end of the flight plan, tau = T_f, without a
    touchdown guard: the state there is what eq. 11 tests, and it depends smoothly on the
    touchdown state (the periodic-gait solver uses it).
    """
    if problem.options.engine == "fast":
        from slipgait.fast.hop import simulate_flight_fast

        return simulate_flight_fast(problem, q, dq, t0, foot_x, until)
    ch, opt = problem.chain, problem.options
    n = ch.n
    target = problem.flight_target
    c = ch.com(q)
    vc = ch.com_velocity(q, dq)
    if problem.flight_time is not None:
        tf = problem.flight_time
    else:
        tf = ballistic_flight_time(c[1], vc[1], ch.com(target.q)[1], ch.gravity)
        if not math.isfinite(tf):
            raise no_flight(t0, q, dq)
    plan = CubicProfile.hermite(q[: n - 1], dq[: n - 1], target.q[: n - 1], target.dq[: n - 1], tf)
    dyn = FlightDynamics(ch, plan)
    y0 = np.array([q[-1], dq[-1], foot_x, 0.0, 0.0, 0.0])
    _, _, _, af0, _ = dyn.solve(0.0, y0)
    if not af0[1] > 0:
        raise SimulationFailure(
            "foot_does_not_lift",
            "flight",
            t0,
            f"the flight plan accelerates the foot into the ground (y_f'' = {af0[1]:.4g} m/s^2)",
            y0,
        )

    def joint_heights(tau, y):
        qf, _, _ = dyn.full_state(tau, y)
        return y[3] + ch.joint_positions(qf)[1:, 1]

    def rates(tau, y):
        _, dqf, _ = dyn.full_state(tau, y)
        return opt.max_joint_rate - np.max(np.abs(dqf))

    if until == "plan_end":
        events = [_event(rates, -1.0), _event(lambda t, y: np.min(joint_heights(t, y)), -1.0)]
        names = ("zero_dynamics_diverged", "body_hits_ground")
        raw = _ivp(opt, dyn.rhs, (0.0, plan.duration), y0, events)
        if raw.status != 0:
            _raise_from(raw, names, "flight", t0, lambda y: y, ("integration_failed", ""))
        return PhaseResult("flight", t0, t0 + raw.t[-1], raw, dyn, 0.0), plan
    if until != "touchdown":
        raise ValueError(f"until: expected 'touchdown' or 'plan_end', got {until!r}")
    events = [
        _event(lambda t, y: y[3], -1.0),
        _event(lambda t, y: y[5] + _FOOT_MIN_OFFSET, 1.0),
        _event(rates, -1.0),
        _event(lambda t, y: np.min(joint_heights(t, y)), -1.0),
    ]
    names = ("touchdown", "foot_minimum", "zero_dynamics_diverged", "body_hits_ground")
    raw = _integrate_flight(dyn.rhs, y0, opt, events, names, t0)
    return PhaseResult("flight", t0, t0 + raw.t[-1], raw, dyn, 0.0), plan


_FOOT_MIN_OFFSET = 1e-12
"""m/s. The foot-minimum guard is y_f' + this: positive at takeoff, where y_f' = 0 exactly, so
that the guard does not fire at the start (scipy counts a guard that starts at 0 as crossing)."""
_PENETRATION_ROUNDOFF = 1e-12
"""m. A foot-height minimum this little below zero is round-off of a tangential landing."""
_RESTART_DELAY = 1e-9
"""s. After a minimum above the ground, integration restarts this much later (state from the
dense output) so that the guard starts strictly positive."""


def _foot_height(t: float, sol) -> float:
    return sol(t)[3]


def _integrate_flight(rhs, y0, opt: SimulationOptions, events, names, t0: float):
    """Integrate the flight with scipy's solve_ivp until touchdown (:func:`flight_to_touchdown`).

    Returns an OptimizeResult with the fields of solve_ivp's (``t``, ``y``, ``sol``,
    ``t_events``, ``y_events``, ``nfev``, ``status``, ``message``) over the whole flight, cut at
    the touchdown, and ``segments``, the raw results of every restart.
    """

    def integrate(t_start, y_start):
        return _ivp(opt, rhs, (t_start, opt.max_flight_time), y_start, events)

    def first_root(raw, t_a, t_b):
        return brentq(_foot_height, t_a, t_b, args=(raw.sol,), xtol=1e-15)

    def join(ts, segments):
        return OdeSolution(ts, [f for seg in segments for f in seg.sol.interpolants])

    def result(segments, **fields):
        last = segments[-1]
        return OptimizeResult(
            **fields, nfev=sum(seg.nfev for seg in segments), status=last.status,
            message=last.message, segments=segments,
        )  # fmt: skip

    return flight_to_touchdown(integrate, first_root, join, result, y0, opt, names, t0)


def flight_to_touchdown(integrate, first_root, join, result, y0, opt, names, t0: float):
    """The flight's touchdown logic, robust to grazing contact, on any integrator.

    A foot that lands (nearly) at rest touches the ground tangentially, so ``y_f`` may dip
    below zero and come back within one step, and a sign-change guard alone would miss it.  A
    second terminal guard (``names[1]``) stops at every minimum of the foot height (``y_f' = 0``,
    direction +1, offset by ``_FOOT_MIN_OFFSET``); a minimum below the ground means the foot
    went through it between two steps: the touchdown is the first root of ``y_f`` before it; a
    minimum above the ground but within ``contact_tolerance`` is a tangential touchdown at the
    minimum; a minimum higher up restarts the integration just after it.

    ``integrate(t_start, y_start)`` returns a solve_ivp-like result (``status``, ``t``, ``y``,
    ``t_events``, ``y_events``, dense ``sol`` with ``ts``); ``first_root(raw, t_a, t_b)`` the
    root of the foot height on raw's dense output; ``join(ts, segments)`` one dense solution over
    all segments; ``result(segments, t=, y=, sol=, t_events=, y_events=)`` the result object.
    The reference path (scipy) and the compiled path (:mod:`slipgait.fast.hop`) both use it.
    """
    contact_tolerance = opt.contact_tolerance
    t_start, y_start = 0.0, y0
    segments = []
    t_td = None
    while True:
        raw = integrate(t_start, y_start)
        segments.append(raw)
        if raw.status != 1:
            break
        if len(raw.t_events[0]):
            t_td = raw.t_events[0][0]
            break
        if len(raw.t_events[1]) == 0:
            break  # another (failure) guard
        t_min = raw.t_events[1][0]
        y_min = raw.y_events[1][0]
        if y_min[3] <= contact_tolerance:
            t_td = t_min  # tangential contact: the foot lands (nearly) at rest
            if y_min[3] < -_PENETRATION_ROUNDOFF:  # went through the ground: first root
                t_td = first_root(raw, float(raw.t[-2]), float(t_min))
            break
        t_start = t_min + _RESTART_DELAY
        y_start = raw.sol(t_start)
    ts = np.concatenate([seg.sol.ts[:-1] for seg in segments] + [segments[-1].sol.ts[-1:]])
    sol = join(ts, segments)
    t_all = np.concatenate([seg.t for seg in segments])
    y_all = np.concatenate([seg.y for seg in segments], axis=1)
    t_events = [np.concatenate([seg.t_events[i] for seg in segments]) for i in range(len(names))]
    y_events = [
        np.concatenate([seg.y_events[i].reshape(-1, y0.size) for seg in segments])
        for i in range(len(names))
    ]
    out = result(segments, t=t_all, y=y_all, sol=sol, t_events=t_events, y_events=y_events)
    if t_td is None:  # the last segment ended on a failure guard or at max_flight_time
        _raise_from(
            segments[-1],
            names,
            "flight",
            t0,
            lambda y: y,
            (
                "no_touchdown",
                f"the foot did not reach the ground within "
                f"max_flight_time = {opt.max_flight_time} s",
            ),
        )
    y_td = sol(t_td)
    keep = t_all < t_td
    out.t = np.append(t_all[keep], t_td)
    out.y = np.column_stack((y_all[:, keep], y_td))
    out.t_events[0] = np.array([t_td])
    out.y_events[0] = y_td[None, :]
    return out


def simulate_hop(problem: HopProblem, t0: float = 0.0, foot_x: float = 0.0) -> HopResult:
    """Simulate one hop from ``problem.touchdown`` to the next touchdown.

    Parameters
    ----------
    problem : HopProblem
    t0 : float
        s, time at touchdown.
    foot_x : float
        m, position of the foothold.

    Raises
    ------
    SimulationFailure
        With the kind, phase, time and state of the failure.
    """
    ch = problem.chain
    n = ch.n
    stance, slip = simulate_stance(problem, t0, foot_x)
    yto = stance.final_state
    q_to, dq_to = yto[:n], yto[n : 2 * n]
    flight, plan = simulate_flight(problem, q_to, dq_to, stance.t1, foot_x)
    dyn = flight.model
    tau_td = flight.t1 - flight.t0
    ytd = flight.final_state
    q_td, dq_td, _ = dyn.full_state(tau_td, ytd)
    target = problem.flight_target
    foot_vel = ytd[4:6]
    eq11 = np.array(
        [
            q_td[-1] - target.q[-1],
            dq_td[-1] - target.dq[-1],
            ytd[3],
            foot_vel[1],
            foot_vel[0],
        ]
    )
    full = np.concatenate((q_td - target.q, dq_td - target.dq, foot_vel))
    residual = {
        "eq11": eq11.tolist(),
        "eq11_labels": ["theta_top", "dtheta_top", "foot_y", "foot_vy", "foot_vx"],
        "eq11_norm": float(np.linalg.norm(eq11)),
        "full": full.tolist(),
        "full_norm": float(np.linalg.norm(full)),
        "touchdown_time_minus_plan_s": float(tau_td - plan.duration),
    }
    return HopResult(
        problem=problem,
        stance=stance,
        flight=flight,
        slip=slip,
        plan=plan,
        takeoff={
            "time_s": stance.t1,
            "theta": q_to.tolist(),
            "dtheta": dq_to.tolist(),
            "com_position": (ch.com(q_to) + [foot_x, 0.0]).tolist(),
            "com_velocity": ch.com_velocity(q_to, dq_to).tolist(),
        },
        next_touchdown={
            "time_s": flight.t1,
            "theta": q_td.tolist(),
            "dtheta": dq_td.tolist(),
            "foot_position": ytd[2:4].tolist(),
            "foot_velocity": foot_vel.tolist(),
        },
        residual=residual,
    )


def simulate_hops(
    problem: HopProblem, hops: int, target: TouchdownState | None = None
) -> list[HopResult]:
    """Simulate ``hops`` consecutive hops from ``problem.touchdown``.

    Each next touchdown state starts the next stance (the SLIP is re-initialised from it,
    eqs. 16-19).  A foot that lands moving is stopped by a plastic impact
    (:meth:`PlanarChain.foot_impact`), whose impulse is recorded in ``next_touchdown``.  Every
    flight is re-planned from its actual takeoff state toward ``target`` (default: the
    problem's flight target) with the problem's flight-time rule.

    Raises SimulationFailure for the first hop that fails; ``exc.hop`` is its index.
    """
    results, failure = simulate_hops_until_failure(problem, hops, target)
    if failure is not None:
        raise failure
    return results


def simulate_hops_until_failure(
    problem: HopProblem, hops: int, target: TouchdownState | None = None
) -> tuple[list[HopResult], SimulationFailure | None]:
    """As :func:`simulate_hops`, but return the hops completed and the failure (or None)."""
    if hops < 1:
        raise ConfigError("--hops", f"must be at least 1, got {hops}")
    chain = problem.chain
    target = problem.flight_target if target is None else target
    results: list[HopResult] = []
    touchdown, t0, foot_x = problem.touchdown, 0.0, 0.0
    for k in range(hops):
        try:
            hop = simulate_hop(replace(problem, touchdown=touchdown, target=target), t0, foot_x)
        except SimulationFailure as exc:
            exc.hop = k
            exc.args = (f"hop {k}: {exc.args[0]}",)
            return results, exc
        except ConfigError as exc:  # the state reached is no valid touchdown (CoM moving away)
            failure = SimulationFailure(
                "invalid_touchdown",
                "touchdown",
                t0,
                exc.reason,
                np.concatenate((touchdown.theta, touchdown.dtheta)),
            )
            failure.hop = k
            return results, failure
        td = hop.next_touchdown
        dq_plus, impulse = chain.foot_impact(
            np.array(td["theta"]), np.array(td["dtheta"]), np.array(td["foot_velocity"])
        )
        td["dtheta_after_impact"] = dq_plus.tolist()
        td["impact_impulse"] = impulse.tolist()
        results.append(hop)
        touchdown = TouchdownState(tuple(td["theta"]), tuple(float(v) for v in dq_plus))
        t0, foot_x = hop.flight.t1, td["foot_position"][0]
    return results, None
