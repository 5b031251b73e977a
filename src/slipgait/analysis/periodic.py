r"""Periodic hopping: fixed points of the touchdown-to-touchdown map (paper sec. 2, eq. 11).

Unknowns and conditions
-----------------------
A gait is the touchdown state ``x = (q_1..q_3, q_1'..q_3')`` (foot at rest on the ground) and the
flight time ``T_f`` of the cubic shank/thigh profiles: 7 numbers.  The flight plan ends at the
touchdown state itself, so at ``tau = T_f`` the shank and thigh angles and rates match by
construction, and eq. 11 asks for the rest::

    q_3(T_f) = q_3(0),  q_3'(T_f) = q_3'(0),  y_f(T_f) = 0,  y_f'(T_f) = 0,  x_f'(T_f) = 0

Two of these five conditions are implied by the others when tracking is exact:

* ``q_3'``: the angular momentum about the CoM is conserved over the whole hop (method.md sec. 3)
  and is linear in the rates, so once the angles and the other two rates match, so does q_3';
* ``y_f``: the SLIP conserves energy over the stance and the CoM is ballistic in flight; with the
  CoM velocity back to its touchdown value (``x_f' = y_f' = 0`` with the posture matched), the
  CoM is back at its touchdown height, so the foot is on the ground.

That leaves 3 independent conditions on 7 unknowns: periodic gaits form a 4-parameter family.
The user holds some variables and frees the others (:data:`DEFAULT_FREE`: the torso angle, the
three rates and the flight time, with the shank and thigh angles of Table 2 held); with more
free variables than independent conditions, the damped Levenberg-Marquardt steps of
``least_squares`` move little, and the solver converges to a periodic gait near the guess.  The
residual is evaluated at ``tau = T_f`` (a smooth function of the unknowns) rather than at the
touchdown event: a foot that lands at rest touches the ground tangentially, where the event time
is not a differentiable function of the state.  After convergence the gait is re-simulated with
the physical touchdown guard to check that the foot does not reach the ground early.
"""

from __future__ import annotations

import math
import time
from concurrent.futures import Executor
from dataclasses import dataclass, field, replace
from functools import partial

import numpy as np
from scipy.optimize import OptimizeResult, brentq, least_squares

from slipgait.engines import get_engine
from slipgait.errors import ConfigError, SimulationFailure
from slipgait.hybrid.engine import problem_at, with_offsets
from slipgait.models.layout import FLIGHT, stance_layout
from slipgait.simulation.hop import (
    HopProblem,
    TouchdownState,
    simulate_hop,
)
from slipgait.slip.model import Slip
from slipgait.slip.running import integrate_stance

__all__ = [
    "GAIT_VARIABLES",
    "OFFSETS",
    "gait_vector",
    "with_profile",
    "DEFAULT_FREE",
    "PeriodicGait",
    "GaitSolveFailure",
    "plan_end_residual",
    "solve_equations",
    "forward_difference_jacobian",
    "return_map",
    "floquet_multipliers",
    "find_periodic_gait",
]

GAIT_VARIABLES = (
    "theta1",
    "theta2",
    "theta3",
    "dtheta1",
    "dtheta2",
    "dtheta3",
    "flight_time",
    "early1",
    "early2",
    "late1",
    "late2",
)
"""Names of the gait unknowns: touchdown angles (rad), rates (rad/s), flight time (s), and the
quintic flight profile's offsets of shank and thigh at a quarter and three quarters of the
flight (rad; zero and held for the paper's cubic)."""
GAIT_UNITS = ("rad",) * 3 + ("rad/s",) * 3 + ("s",) + ("rad",) * 4
"""The unit of each of :data:`GAIT_VARIABLES`."""
GAIT_LABELS = tuple(zip(GAIT_VARIABLES, GAIT_UNITS, strict=True))
"""(name, unit) of each gait variable, for messages."""
OFFSETS = GAIT_VARIABLES[7:]
"""The profile's shape variables."""

DEFAULT_FREE = ("theta3", "dtheta1", "dtheta2", "dtheta3", "flight_time")
"""Free by default: everything but the shank and thigh angles (held at their guess)."""

EQ11_LABELS = ("theta3", "dtheta3", "foot_y", "foot_vy", "foot_vx")
_EQ11_SCALE = np.array([1.0, 0.1, 10.0, 1.0, 1.0])
"""Weights of the eq. 11 components in the solver (1/rad, s/rad, 1/m, s/m, s/m): each about
one for a 0.1 rad, 1 rad/s, 1 cm, 1 m/s mismatch on this 0.3 m biped.  The reported residual
is the unweighted 2-norm."""


class GaitSolveFailure(SimulationFailure):
    """The fixed-point solver did not reach its tolerance (exit status 3 in the CLI)."""

    def __init__(
        self, message: str, best: np.ndarray, residual: float, nfev: int, labels=None
    ) -> None:
        self.best = best
        self.residual = residual
        self.nfev = nfev
        best = np.asarray(best, dtype=float)
        if labels is None and best.size in (7, len(GAIT_LABELS)):  # a gait vector
            if best.size > 7 and not np.any(best[7:]):  # the cubic's offsets: zero, held
                best = best[:7]
            labels = GAIT_LABELS[: best.size]
        super().__init__("no_periodic_gait", "solver", None, message, best, labels)


def _split(x: np.ndarray) -> tuple[TouchdownState, float]:
    return TouchdownState(tuple(x[:3]), tuple(x[3:6])), float(x[6])


def _full(td: TouchdownState, tf: float, base: HopProblem | None = None) -> np.ndarray:
    prof = (0.0,) * 4 if base is None else base.profile.early + base.profile.late
    return np.array(list(td.theta) + list(td.dtheta) + [tf] + list(prof))


def gait_vector(problem: HopProblem) -> np.ndarray:
    """The gait of ``problem`` (touchdown state, flight time, profile offsets) in the order of
    :data:`GAIT_VARIABLES`."""
    return _full(problem.touchdown, problem.flight_time, problem)


def with_profile(base: HopProblem, x: np.ndarray) -> HopProblem:
    """``base`` with the profile offsets of the gait vector ``x`` (unchanged when they are)."""
    off = tuple(float(v) for v in x[7:11])
    if off == base.profile.early + base.profile.late:
        return base
    return with_offsets(base, off)


def plan_end_residual(base: HopProblem, td: TouchdownState, flight_time: float):
    """Eq. 11 evaluated at the end of the flight plan, on ``base``'s engine.

    Returns ``(residual, info)``: the 5-vector (theta3 - theta3(0), dtheta3 - dtheta3(0),
    y_f, y_f', x_f') at tau = T_f (rad, rad/s, m, m/s, m/s), and a mapping with the states
    (:meth:`slipgait.hybrid.engine.Engine.plan_end_residual`).  Raises SimulationFailure when
    the hop fails on the way.
    """
    return get_engine(base.options.engine).plan_end_residual(base, td, flight_time)


@dataclass(frozen=True)
class PeriodicGait:
    """A periodic hop: the solver's result.

    Attributes
    ----------
    problem : HopProblem
        The hop with ``touchdown`` the periodic state and ``flight_time`` T_f.
    residual : float
        Unweighted 2-norm of eq. 11 at tau = T_f.
    residual_vector : tuple of float
        Its components, :data:`EQ11_LABELS`.
    free : tuple of str
        The variables the solver moved.
    iterations, map_evaluations : int
        Solver iterations (Jacobian evaluations) and hop evaluations (all of them).
    wall_time_s : float
    raw : OptimizeResult
        The raw solver output (``scipy.optimize.least_squares``, or SLSQP's for a gait on
        request).
    seed : str
        Which seed the solver converged from ("guess", or one derived from it).
    metrics : dict or None
        The hop's numbers (``models.layout.METRICS``) for a gait on request.
    request : object or None
        The :class:`~slipgait.analysis.gaits.GaitRequest` it was solved for.
    binding : tuple of str
        The inequality constraints active at the gait (foot clearance, friction, ...).
    """

    problem: HopProblem
    residual: float
    residual_vector: tuple[float, ...]
    free: tuple[str, ...]
    iterations: int
    map_evaluations: int
    wall_time_s: float
    raw: OptimizeResult = field(repr=False)
    seed: str = "guess"
    metrics: dict | None = field(default=None, repr=False)
    request: object = None
    binding: tuple[str, ...] = ()

    @property
    def touchdown(self) -> TouchdownState:
        return self.problem.touchdown

    @property
    def flight_time(self) -> float:
        return float(self.problem.flight_time)


def forward_difference_jacobian(
    fun, z: np.ndarray, f0: np.ndarray, rel_step: float = 1e-7, executor: Executor | None = None
):
    """Forward-difference Jacobian of ``fun`` at ``z`` (``f0 = fun(z)``).

    Steps ``h_k = rel_step * max(1, |z_k|)``: for a map evaluated to ~1e-13 (rtol 1e-11 with
    bounded steps), h ~ 1e-7 balances truncation (~h |f''|) against round-off (~1e-13 / h).
    The columns are independent evaluations; with an ``executor`` they run through
    ``executor.map`` (``fun`` must then be picklable for a process pool).
    """
    steps = rel_step * np.maximum(1.0, np.abs(z))
    points = [z + steps[k] * np.eye(z.size)[k] for k in range(z.size)]
    values = list(executor.map(fun, points)) if executor is not None else [fun(p) for p in points]
    return np.column_stack([(v - f0) / h for v, h in zip(values, steps, strict=True)])


class _Guarded:
    """``fun`` with SimulationFailure mapped to a constant large residual (picklable)."""

    def __init__(self, fun, size: int, failed_value: float) -> None:
        self.fun, self.size, self.failed_value = fun, size, failed_value

    def __call__(self, z):
        try:
            return np.asarray(self.fun(z), dtype=float)
        except SimulationFailure:
            return np.full(self.size, self.failed_value)


def solve_equations(
    fun,
    x0: np.ndarray,
    max_iterations: int = 50,
    failed_value: float = 1e3,
    executor: Executor | None = None,
    size: int | None = None,
):
    """Solve ``fun(x) = 0`` (possibly dependent equations) by Levenberg-Marquardt.

    ``scipy.optimize.least_squares(method="lm")`` with a forward-difference Jacobian
    (:func:`forward_difference_jacobian`, its columns through ``executor`` when given); a point
    where ``fun`` raises SimulationFailure gets the residual ``failed_value`` in every
    component, so the step is rejected and the trust region shrinks away from it.  ``size``:
    the number of equations (default: from a first evaluation).  With more unknowns than
    independent equations the damped steps stay small, and the solution is one near ``x0``
    (not necessarily the nearest).  Returns the raw OptimizeResult.
    """
    x0 = np.asarray(x0, dtype=float)
    if size is None:
        size = np.asarray(fun(x0), dtype=float).size
    safe = _Guarded(fun, size, failed_value)
    pad = max(0, x0.size - size)  # lm needs m >= n: zero rows do not change the solution
    last: dict[bytes, np.ndarray] = {}

    def value(z):
        key = z.tobytes()
        if key not in last:
            last.clear()
            last[key] = np.concatenate((safe(z), np.zeros(pad)))
        return last[key]

    def jac(z):
        jmat = forward_difference_jacobian(safe, z, value(z)[:size], executor=executor)
        return np.vstack((jmat, np.zeros((pad, z.size))))

    return least_squares(
        value,
        x0,
        jac=jac,
        method="lm",
        xtol=1e-15,
        ftol=1e-15,
        gtol=1e-15,
        max_nfev=max_iterations * (x0.size + 2),
    )


GAIT_CONSTRAINTS = {
    "flight-time": "s, flight time T_f",
    "forward-speed": "m/s, step length / cycle time",
    "hop-height": "m, rise of the CoM in flight above its takeoff height",
}
"""Gait quantities a family can be parametrized by (added as one more equation)."""


def gait_quantity(name: str, info: dict) -> float:
    """Value of a :data:`GAIT_CONSTRAINTS` quantity from a :func:`plan_end_residual` info."""
    plan, stance, flight = info["plan"], info["stance"], info["flight"]
    if name == "flight-time":
        return plan.duration
    if name == "forward-speed":
        return flight.final_state[FLIGHT.foot][0] / (stance.duration + plan.duration)
    if name == "hop-height":
        problem = info["problem"]
        st = stance_layout(problem.chain.n)
        y = stance.final_state
        vy = problem.chain.com_velocity(y[st.q], y[st.dq])[1]
        return vy * vy / (2.0 * problem.chain.gravity)
    raise ConfigError(
        "parameter", f"unknown gait quantity {name!r} (known: {list(GAIT_CONSTRAINTS)})"
    )


_CONSTRAINT_SCALE = {"flight-time": 10.0, "forward-speed": 10.0, "hop-height": 100.0}


def gait_residual(base: HopProblem, x_full: np.ndarray, constraint=None) -> np.ndarray:
    """Weighted eq. 11 residual at ``x_full`` (GAIT_VARIABLES order), plus an optional
    ``constraint = (name, value)`` row ``scale * (gait_quantity(name) - value)``."""
    td, tf = _split(x_full)
    res, info = plan_end_residual(with_profile(base, x_full), td, tf)
    out = res * _EQ11_SCALE
    if constraint is None:
        return out
    name, target = constraint
    return np.append(out, _CONSTRAINT_SCALE[name] * (gait_quantity(name, info) - target))


class _Reduced:
    """z (free variables) -> gait_residual, picklable for process pools."""

    def __init__(self, base, x_full0, idx, constraint) -> None:
        self.base, self.x_full0, self.idx, self.constraint = base, x_full0, idx, constraint

    def full(self, z):
        x = self.x_full0.copy()
        x[self.idx] = z
        return x

    def __call__(self, z):
        return gait_residual(self.base, self.full(z), self.constraint)


def _early_touchdown(base: HopProblem, td: TouchdownState, tf: float) -> tuple[str, str] | None:
    """Check a solved gait with the physical touchdown guard: the foot must not reach the
    ground before the planned touchdown (eq. 11 is evaluated at tau = T_f and cannot see a foot
    that dips through the ground earlier).  Returns (why, detail): ``early`` or ``fails``, or
    None when it lands as planned.
    """
    try:
        hop = simulate_hop(problem_at(base, td, None, tf))
    except SimulationFailure as exc:
        return "fails", f"its hop with the touchdown guard fails: {exc.kind} in {exc.phase}"
    early = tf - (hop.flight.t1 - hop.flight.t0)
    if early > 1e-6:  # s; a landing at rest is located to ~1e-9 s
        return "early", f"it reaches the ground {early:.3g} s before the planned touchdown"
    return None


def _ballistic_guess(base: HopProblem, td: TouchdownState) -> float:
    """Flight time of the ballistic rule after the stance from ``td`` (raises on failure)."""
    problem = problem_at(base, td, None, None)
    _, _, _, plan = get_engine(problem.options.engine).to_plan_end(problem)
    return plan.duration


SEED_SCALES = (0.8, 0.6, 0.4)
"""Rate scalings tried last when the guess itself does not hop (see find_periodic_gait)."""


def _slip_asymmetry(chain, stiffness_per_mass: float, q, dq) -> float:
    """phi_takeoff + phi_touchdown of the SLIP started from the biped's CoM state (rad); NaN
    when the spring does not compress or the stance does not end in a takeoff."""
    rho, psi, drho, dpsi = chain.polar(q, dq)
    if not drho < 0:
        return math.nan
    slip = Slip.linear(chain.total_mass, rho, stiffness_per_mass, chain.gravity)
    res = integrate_stance(slip, np.array([rho, psi, drho, dpsi]))
    return float(res.final[1] + psi) if res.status == "takeoff" else math.nan


def symmetric_slip_seeds(base: HopProblem, guess: TouchdownState, limit: int = 4):
    """Seeds with the guess's angles and torso rate whose SLIP stance is symmetric.

    A periodic gait's stance is a symmetric SLIP stance (phi_takeoff = -phi_touchdown): the CoM
    velocity must come back to its touchdown value after a ballistic flight.  For the guess's
    angles and torso rate this is one condition on the shank and thigh rates, a curve in their
    plane; it is traced on a 1 rad/s grid (the compiled SLIP stance, about 0.1 ms each) with
    brentq on each sign change.  Points are yielded nearest the guess's rates first, and only
    those whose biped stance and flight plan complete, at most ``limit``.
    """
    chain, kpm = base.chain, base.stiffness_per_mass
    q, d3 = guess.q, guess.dtheta[2]

    def asym(d1, d2):
        return _slip_asymmetry(chain, kpm, q, np.array([d1, d2, d3]))

    grid2 = np.arange(-30.0, 30.5, 1.0)
    points = []
    for d1 in np.arange(-20.0, 20.5, 1.0):
        vals = np.array([asym(d1, d2) for d2 in grid2])
        for k in range(grid2.size - 1):
            a, b = vals[k], vals[k + 1]
            if np.isfinite(a) and np.isfinite(b) and a * b < 0:
                d2 = brentq(lambda x, d1=d1: asym(d1, x), grid2[k], grid2[k + 1], xtol=1e-10)
                points.append((d1, d2))
    ref = np.array(guess.dtheta[:2])
    points.sort(key=lambda p: float(np.hypot(*(np.array(p) - ref))))
    found = 0
    for d1, d2 in points:
        seed = TouchdownState(guess.theta, (float(d1), float(d2), d3))
        try:
            _ballistic_guess(base, seed)
        except SimulationFailure:
            continue
        yield seed
        found += 1
        if found >= limit:
            return


def _seeds(base: HopProblem, guess: TouchdownState, seeding: bool):
    yield "guess", guess
    if not seeding:
        return
    for k, seed in enumerate(symmetric_slip_seeds(base, guess)):
        yield f"symmetric-SLIP seed {k} (rates {seed.dtheta[0]:.3g}, {seed.dtheta[1]:.3g})", seed
    for scale in SEED_SCALES:
        yield f"rates x{scale}", TouchdownState(guess.theta, tuple(scale * v for v in guess.dtheta))


_TRY = (
    "try another touchdown state ([touchdown] theta/dtheta; `slipgait config --default` has the "
    "paper's), other free variables ([gait] free), or a gait on request (--speed, --hop-height)"
)


def _solver_stop(raw) -> str:
    """Why least_squares stopped, in the user's terms (its ``status``, not its message)."""
    if raw.status == 0:
        return "ran out of iterations"
    return "stalled"


def _failure_message(best: tuple, tol: float, nfev: int) -> str:
    """The message of a failed solve: the reason first, then what to try (module docstring)."""
    norm, _, why, detail, label = best
    seed = "" if label == "guess" else f", from the {label}"
    if why == "early":
        return (
            f"no periodic gait: the solution the solver found (eq. 11 residual {norm:.2g}"
            f"{seed}) is not a hop, its foot dips through the ground mid-flight ({detail}); "
            f"{_TRY}; {nfev} hop evaluations"
        )
    if why == "nohop":
        return (
            f"no periodic gait: the starting touchdown state does not complete a hop ({detail}), "
            f"nor does any seed derived from it; {_TRY}; {nfev} hop evaluations"
        )
    if why == "fails":
        return (
            f"no periodic gait: the solver stopped on a touchdown state whose hop fails "
            f"({detail}{seed}); {_TRY}; {nfev} hop evaluations"
        )
    where = ", a local minimum, not a gait" if detail == "stalled" else ""
    return (
        f"no periodic gait near the guess: the solver {detail} at an eq. 11 residual of "
        f"{norm:.2g}{where} (tolerance {tol:g}{seed}); {_TRY}; {nfev} hop evaluations"
    )


def find_periodic_gait(
    base: HopProblem,
    guess: TouchdownState | None = None,
    flight_time: float | None = None,
    free: tuple[str, ...] = DEFAULT_FREE,
    tol: float = 1e-10,
    max_iterations: int = 40,
    seeding: bool = True,
    constraint: tuple[str, float] | None = None,
    executor: Executor | None = None,
) -> PeriodicGait:
    """Solve eq. 11 for a periodic gait by a Levenberg-Marquardt iteration.

    Parameters
    ----------
    base : HopProblem
        Model, gains and numerical options; its touchdown state is the default guess.
    guess : TouchdownState, optional
    flight_time : float, optional
        s; default: the ballistic flight time after the guess's stance.
    free : tuple of str
        Names from :data:`GAIT_VARIABLES` that the solver moves; the others are held.
    tol : float
        Required unweighted 2-norm of eq. 11.
    max_iterations : int
        Per seed.
    seeding : bool
        When the guess itself does not lead to a gait (Table 2 as printed: its stance's zero
        dynamics diverges, so it cannot even start an iteration), try seeds derived from it, in
        turn: the guess's angles and torso rate with shank/thigh rates that make its SLIP stance
        symmetric (:func:`symmetric_slip_seeds`, nearest the guess's rates first), then the
        guess with its rates scaled by :data:`SEED_SCALES`.  ``PeriodicGait.seed`` says which
        seed converged.
    constraint : (name, value), optional
        One more equation: the gait quantity ``name`` (:data:`GAIT_CONSTRAINTS`) equals
        ``value``; used to follow a family of gaits along that quantity.
    executor : concurrent.futures.Executor, optional
        Runs the finite-difference columns of the Jacobian (independent hop evaluations).

    Raises
    ------
    GaitSolveFailure
        With the best residual and where it stopped.
    """
    t_start = time.perf_counter()
    bad = [name for name in free if name not in GAIT_VARIABLES]
    if bad or not free:
        raise ConfigError(
            "free", f"unknown or empty gait variables {bad} (known: {', '.join(GAIT_VARIABLES)})"
        )
    if base.profile.resolved != "quintic" and set(free) & set(OFFSETS):
        raise ConfigError(
            "free", "the profile offsets are gait variables of the quintic profile only"
        )
    guess = base.touchdown if guess is None else guess
    idx = np.array([GAIT_VARIABLES.index(name) for name in free])
    counter = {"n": 0}
    # (residual, gait vector, why: nohop | fails | stalled | early, detail, seed label)
    best: tuple[float, np.ndarray, str, str, str] = (
        math.inf,
        _full(guess, math.nan, base),
        "nohop",
        "no seed hopped",
        "guess",
    )

    for label, seed in _seeds(base, guess, seeding):
        tf0 = flight_time if label == "guess" else None
        if tf0 is None:
            counter["n"] += 1
            try:
                tf0 = _ballistic_guess(base, seed)
            except SimulationFailure as exc:
                if best[0] == math.inf and best[2] == "nohop" and best[3] == "no seed hopped":
                    where = exc.phase if math.isnan(exc.time) else f"{exc.phase} at t = "
                    where += "" if math.isnan(exc.time) else f"{exc.time:.4g} s"
                    best = (
                        math.inf,
                        _full(seed, math.nan, base),
                        "nohop",
                        f"{exc.kind} in {where}: {exc.message}",
                        label,
                    )
                continue
        x_full0 = _full(seed, tf0, base)
        fun = _Reduced(base, x_full0, idx, constraint)
        size = 5 if constraint is None else 6
        # a derived seed that has not converged in 15 iterations is abandoned for the next one
        iterations = max_iterations if label == "guess" else min(max_iterations, 15)
        raw = solve_equations(
            fun, x_full0[idx], max_iterations=iterations, executor=executor, size=size
        )
        counter["n"] += raw.nfev + (raw.njev or 0) * idx.size
        x_best = fun.full(raw.x)
        td, tf = _split(x_best)
        solved = with_profile(base, x_best)
        try:
            counter["n"] += 1
            res, info = plan_end_residual(solved, td, tf)
        except SimulationFailure as exc:
            if best[0] == math.inf:
                best = (math.inf, x_best, "fails", f"{exc.kind}: {exc.message}", label)
            continue
        norm = float(np.linalg.norm(res))
        if constraint is not None:  # the family's parameter must hold as well
            norm = max(norm, abs(gait_quantity(constraint[0], info) - constraint[1]))
        if norm < best[0]:
            best = (norm, x_best, "stalled", _solver_stop(raw), label)
        if norm <= tol:
            counter["n"] += 1
            early = _early_touchdown(solved, td, tf)
            if early is not None:  # periodic on paper, but the foot hits the ground mid-flight
                best = (norm, x_best, *early, label)
                continue
            return PeriodicGait(
                problem=replace(solved, touchdown=td, target=None, flight_time=tf),
                residual=norm,
                residual_vector=tuple(float(v) for v in res),
                free=tuple(free),
                iterations=int(raw.njev if raw.njev is not None else raw.nfev),
                map_evaluations=counter["n"],
                wall_time_s=time.perf_counter() - t_start,
                raw=raw,
                seed=label,
            )
    raise GaitSolveFailure(
        _failure_message(best, tol, counter["n"]), best[1], best[0], counter["n"]
    )


def return_map(gait: PeriodicGait, theta, dtheta) -> np.ndarray:
    """Touchdown-to-touchdown map of the closed loop around ``gait``, on the plan-end section.

    From the touchdown state (theta, dtheta), stance synchronized with a SLIP re-initialised from
    it, flight re-planned from the actual takeoff toward the gait's touchdown state (ballistic
    flight time), and the state at the end of that plan with the foot stopped by a plastic impact
    (:meth:`PlanarChain.foot_impact`).  Returns (theta, dtheta) of the next touchdown, shape (6,).

    The section is the planned touchdown time rather than the touchdown event: at a gait whose
    foot lands at rest the event is a grazing contact, where the event map is continuous but not
    differentiable (a perturbation that lifts the foot by d delays the contact by O(sqrt(d))).
    To first order the two agree whenever the foot lands with a non-zero vertical speed.
    """
    problem = problem_at(
        gait.problem, TouchdownState(tuple(theta), tuple(dtheta)), gait.touchdown, None
    )
    _, _, flight, plan = get_engine(problem.options.engine).to_plan_end(problem)
    y = flight.final_state
    q, dq, _ = flight.model.full_state(plan.duration, y)
    dq_plus, _ = problem.chain.foot_impact(q, dq, y[FLIGHT.foot_v])
    return np.concatenate((q, dq_plus))


def _return_map_flat(gait: PeriodicGait, x: np.ndarray) -> np.ndarray:
    return return_map(gait, x[:3], x[3:])


def floquet_multipliers(
    gait: PeriodicGait, step: float = 1e-6, executor: Executor | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues of the linearized hop-to-hop map at ``gait`` (Floquet multipliers).

    Central differences of :func:`return_map` with ``step`` (rad, rad/s) per coordinate:
    truncation error ~ step^2 (third derivative of P) and round-off ~ 1e-13 / step, both
    below 1e-7 here.
    The 12 evaluations are independent and run through ``executor`` when given.
    Returns ``(multipliers, jacobian)``, multipliers sorted by decreasing magnitude.
    """
    x0 = np.concatenate((gait.touchdown.theta, gait.touchdown.dtheta))
    steps = step * np.maximum(1.0, np.abs(x0))
    eye = np.eye(x0.size)
    points = [x0 + steps[k] * eye[k] for k in range(x0.size)]
    points += [x0 - steps[k] * eye[k] for k in range(x0.size)]
    fun = partial(_return_map_flat, gait)
    values = list(executor.map(fun, points)) if executor is not None else [fun(p) for p in points]
    n = x0.size
    jac = np.column_stack([(values[k] - values[n + k]) / (2 * steps[k]) for k in range(n)])
    mult = np.linalg.eigvals(jac)
    order = np.argsort(-np.abs(mult))
    return mult[order], jac
