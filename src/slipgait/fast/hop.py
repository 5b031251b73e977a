r"""The hybrid hop on the compiled path: same phases, guards, resets and results as the reference.

:func:`simulate_stance_fast` and :func:`simulate_flight_fast` are
:func:`slipgait.simulation.hop.simulate_stance` and :func:`~slipgait.simulation.hop.simulate_flight`
with the integration, the controller and the flight solve compiled (:mod:`slipgait.fast.kernels`,
:mod:`slipgait.fast.integrate`): the same events (explicit directions, terminal), the same
grazing-touchdown logic of ``_integrate_flight`` (foot-minimum guard, ``contact_tolerance``,
restarts), the same failures (``SimulationFailure`` with the same kind, phase, time and message)
and the same result objects: a :class:`~slipgait.simulation.hop.PhaseResult` whose ``raw``
(:class:`CompiledOdeResult`) has solve_ivp's fields and a dense ``sol``, and whose ``model`` is
the reference :class:`~slipgait.control.sync.SynchronizationController` or
:class:`~slipgait.control.flight.FlightDynamics` with ``control`` / ``solve`` on the compiled
kernels (:class:`CompiledSynchronizationController`, :class:`CompiledFlightDynamics`), so that
sampling a trajectory row by row is cheaper too.
With ``SimulationOptions(engine="fast")`` the reference entry points dispatch here, so
``simulate_hop``, ``simulate_hops``, the return map and the gait solver all run on it.

:func:`plan_end_residual_fast` is :func:`slipgait.analysis.periodic.plan_end_residual` in one
compiled call (stance, flight plan, flight to its end, eq. 11), the hop evaluation of the
periodic-gait solver; its ``info`` is built on first access.  :func:`plan_end_residuals` runs
many of them over threads (the kernels release the GIL).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace

import numba
import numpy as np

from slipgait.control.flight import CubicProfile, FlightDynamics
from slipgait.control.sync import StanceControl, SynchronizationController
from slipgait.errors import ConfigError, SimulationFailure
from slipgait.fast.integrate import STATUS_FAILED, brentq_guard, dense_eval, dense_eval_many, dop853
from slipgait.fast.kernels import (
    FLIGHT,
    GUARDS_PLAN_END,
    GUARDS_STANCE,
    GUARDS_TOUCHDOWN,
    P_CMAT,
    P_G,
    P_KD,
    P_KP,
    P_LEN,
    P_MTOT,
    P_PLAN,
    P_R0,
    P_SING_TOL,
    P_SIZE,
    P_STIFF,
    P_W,
    STANCE,
    _chain_terms,
    flight_solve,
    pack_parameters,
    stance_conditioning,
    stance_control,
    touchdown_polar,
)
from slipgait.simulation.hop import (
    HopProblem,
    HopResult,
    PhaseResult,
    TouchdownState,
    _raise_from,
    check_takeoff,
    check_touchdown_conditioning,
    flight_to_touchdown,
    no_flight,
    simulate_hop,
)
from slipgait.slip.model import LinearSpring, Slip

__all__ = [
    "CompiledSynchronizationController",
    "CompiledFlightDynamics",
    "CompiledOdeResult",
    "DenseSolution",
    "simulate_stance_fast",
    "simulate_flight_fast",
    "simulate_hop_fast",
    "plan_end_residual_fast",
    "plan_end_residuals",
    "warm_up",
]

_jit = numba.njit(cache=True, nogil=True, error_model="numpy")

_STANCE_NAMES = ("takeoff", "singular_decoupling", "zero_dynamics_diverged", "body_hits_ground")
_TOUCHDOWN_NAMES = ("touchdown", "foot_minimum", "zero_dynamics_diverged", "body_hits_ground")
_PLAN_END_NAMES = ("zero_dynamics_diverged", "body_hits_ground")
_MESSAGES = {
    0: "The solver successfully reached the end of the integration interval.",
    1: "A termination event occurred.",
    STATUS_FAILED: "Required step size is less than spacing between numbers.",
}


# =============================================================================================
# Results
# =============================================================================================
class DenseSolution:
    """The piecewise DOP853 interpolant of a phase, called like scipy's ``OdeSolution``.

    ``sol(t)`` is ``(n,)`` for a scalar ``t`` and ``(n, m)`` for ``m`` times; ``ts`` are the
    breakpoints (a time on a breakpoint takes the interpolant of the step that ends there,
    as OdeSolution does); beyond the ends the first or last interpolant is extrapolated.
    """

    def __init__(self, ts, t_old, h, y_old, F) -> None:
        self.ts = np.ascontiguousarray(ts, dtype=float)
        self.t_old, self.h, self.y_old, self.F = t_old, h, y_old, F
        self.n_segments = t_old.shape[0]
        self.t_min, self.t_max = float(self.ts[0]), float(self.ts[-1])

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        if t.ndim == 0:
            out = np.empty(self.y_old.shape[1])
            dense_eval(self.ts, self.t_old, self.h, self.y_old, self.F, float(t), out)
            return out
        return dense_eval_many(
            self.ts, self.t_old, self.h, self.y_old, self.F, np.ascontiguousarray(t.ravel())
        )

    @classmethod
    def join(cls, ts, parts) -> DenseSolution:
        """One solution from consecutive ones (``parts``) with breakpoints ``ts``."""
        return cls(
            ts,
            np.concatenate([s.t_old for s in parts]),
            np.concatenate([s.h for s in parts]),
            np.concatenate([s.y_old for s in parts]),
            np.concatenate([s.F for s in parts]),
        )


@dataclass
class CompiledOdeResult:
    """solve_ivp's result fields for one compiled integration (or a flight of several).

    ``t`` (m,), ``y`` (n, m): the start, every accepted step, the event instant last;
    ``sol``: :class:`DenseSolution` in the phase's local time; ``t_events``, ``y_events``: per
    guard; ``status``: 0 end of interval, 1 terminal event, -1 failed; ``nfev``, ``nsteps``;
    ``segments``: the integrations of a flight with restarts.
    """

    t: np.ndarray
    y: np.ndarray
    sol: DenseSolution | None
    t_events: list
    y_events: list
    nfev: int
    nsteps: int
    status: int
    message: str
    segments: list = field(default_factory=list)

    @property
    def success(self) -> bool:
        return self.status >= 0


def _model_parameters(chain, gains=None, slip=None, plan_coeffs=None) -> np.ndarray:
    p = np.zeros(P_SIZE)
    p[P_CMAT : P_CMAT + 9] = chain.cmat.ravel()
    p[P_W : P_W + 3] = chain.w
    p[P_MTOT] = chain.total_mass
    p[P_G] = chain.gravity
    p[P_LEN : P_LEN + 3] = chain.length
    if gains is not None:
        p[P_KP], p[P_KD] = gains.kp, gains.kd
    if slip is not None:
        p[P_STIFF] = slip.spring.stiffness
        p[P_R0] = slip.rest_length
    if plan_coeffs is not None:
        p[P_PLAN : P_PLAN + 8] = np.asarray(plan_coeffs, dtype=float).ravel()
    return p


class CompiledSynchronizationController(SynchronizationController):
    """The synchronization controller with :meth:`control` on the compiled scalar kernel
    (:func:`slipgait.fast.kernels.stance_control`: the same equations, round-off apart).

    The stance phase of the fast path carries it as its ``model``, so that sampling a
    trajectory (``control`` at every row) is cheap too; everything else is the reference's.
    Needs the linear spring and one gravity for the chain and the SLIP (as ``simulate_stance``
    builds them); otherwise :meth:`control` is the reference method.
    """

    def __post_init__(self) -> None:
        super().__post_init__()
        ok = isinstance(self.slip.spring, LinearSpring) and self.slip.gravity == self.chain.gravity
        p = _model_parameters(self.chain, self.gains, self.slip) if ok else None
        object.__setattr__(self, "_p", p)

    def control(self, q, dq, s) -> StanceControl:
        if self._p is None:
            return super().control(q, dq, s)
        ddq, u, a, sacc, outs = stance_control(
            self._p, q[0], q[1], q[2], dq[0], dq[1], dq[2], s[0], s[1], s[2], s[3]
        )
        return StanceControl(np.array(ddq), np.array(u), np.reshape(a, (2, 2)), sacc, outs)


class CompiledFlightDynamics(FlightDynamics):
    """Flight dynamics with :meth:`solve` on the compiled kernel
    (:func:`slipgait.fast.kernels.flight_solve`); the fast path's flight ``model``."""

    def __post_init__(self) -> None:
        super().__post_init__()
        p = _model_parameters(self.chain, plan_coeffs=self.profile.coeffs)
        object.__setattr__(self, "_p", p)

    def solve(self, tau: float, y: np.ndarray):
        q, dq, ddq, af, u = flight_solve(self._p, float(tau), y[0], y[1])
        return np.array(q), np.array(dq), np.array(ddq), np.array(af), np.array(u)


def _wrap(out, names, dense: bool) -> CompiledOdeResult:
    status, event, ts, ys, d_t, d_h, d_y, d_F, nfev, nsteps = out
    n = ys.shape[1]
    t_events = [np.empty(0) for _ in names]
    y_events = [np.empty((0, n)) for _ in names]
    if status == 1:
        t_events[event] = ts[-1:].copy()
        y_events[event] = ys[-1:].copy()
    sol = DenseSolution(ts, d_t, d_h, d_y, d_F) if dense else None
    return CompiledOdeResult(
        ts, ys.T, sol, t_events, y_events, int(nfev), int(nsteps), int(status), _MESSAGES[status]
    )


def _check_supported(problem: HopProblem) -> None:
    if problem.chain.n != 3:
        raise ConfigError(
            "simulation.engine", f"the fast engine needs a 3-link chain, got {problem.chain.n}"
        )
    if problem.options.method != "DOP853":
        raise ConfigError(
            "simulation.engine",
            f"the fast engine integrates with DOP853, got method {problem.options.method!r}; "
            'use engine = "reference"',
        )


# =============================================================================================
# Compiled pieces shared by the phase-wise and the fused paths
# =============================================================================================
@_jit
def _touchdown_check(p, q0, q1, q2, dq0, dq1, dq2):
    """0 when (q, q') can start a stance (validate_touchdown): every joint above the ground and
    the CoM moving toward the foot; 1 otherwise."""
    h1 = p[P_LEN] * math.cos(q0)
    h2 = h1 + p[P_LEN + 1] * math.cos(q1)
    h3 = h2 + p[P_LEN + 2] * math.cos(q2)
    if not (h1 > 0.0 and h2 > 0.0 and h3 > 0.0):
        return 1
    _, _, drho, _ = touchdown_polar(p, q0, q1, q2, dq0, dq1, dq2)
    if not drho < 0.0:
        return 1
    return 0


@_jit
def _flight_plan(p, q, dq, tq, tdq, tf_fixed):
    """Flight time (fixed, or ballistic_flight_time) and the Hermite cubics (CubicProfile
    .hermite) from the takeoff (q, q') to the target (tq, tdq), written into p[P_PLAN:].
    Returns the flight time (NaN when the ballistic CoM never comes down to its height in
    the touchdown posture)."""
    if tf_fixed > 0.0:
        tf = tf_fixed
    else:
        _, _, _, c, jc, _ = _chain_terms(p, q[0], q[1], q[2], dq[0], dq[1], dq[2])
        vy = jc[3] * dq[0] + jc[4] * dq[1] + jc[5] * dq[2]
        _, _, _, ct, _, _ = _chain_terms(p, tq[0], tq[1], tq[2], 0.0, 0.0, 0.0)
        g = p[P_G]
        disc = vy**2 + 2.0 * g * (c[1] - ct[1])
        if disc < 0.0:
            return math.nan
        tf = (vy + math.sqrt(disc)) / g
        if not tf > 0.0:
            return math.nan
    for j in range(2):
        a2 = (3.0 * (tq[j] - q[j]) / tf - 2.0 * dq[j] - tdq[j]) / tf
        a3 = (2.0 * (q[j] - tq[j]) / tf + dq[j] + tdq[j]) / (tf * tf)
        p[P_PLAN + 4 * j] = q[j]
        p[P_PLAN + 4 * j + 1] = dq[j]
        p[P_PLAN + 4 * j + 2] = a2
        p[P_PLAN + 4 * j + 3] = a3
    return tf


@_jit
def _plan_end_kernel(p, x, tf_fixed, rtol, atol, max_step, max_stance_time):
    """plan_end_residual in one call: returns (code, residual (5,)).

    ``x`` = (q (3), q' (3)) at touchdown, the flight aimed back at it.  Codes: 0 done;
    1 no valid touchdown; 2 the hop fails on the way (the caller re-runs the phase-wise path,
    which raises the SimulationFailure with its details).
    """
    res = np.full(5, np.nan)
    if _touchdown_check(p, x[0], x[1], x[2], x[3], x[4], x[5]) != 0:
        return 1, res
    rho, psi, drho, dpsi = touchdown_polar(p, x[0], x[1], x[2], x[3], x[4], x[5])
    p[P_R0] = rho
    if stance_conditioning(p, x[0], x[1], x[2]) < p[P_SING_TOL]:
        return 2, res
    y0 = np.empty(10)
    y0[:6] = x
    y0[6] = rho
    y0[7] = psi
    y0[8] = drho
    y0[9] = dpsi
    # typed (not literal) arguments: the same compiled dop853 as the Python callers use
    no_dense = np.bool_(False)
    st = dop853(
        np.int64(STANCE), np.int64(GUARDS_STANCE), p, 0.0, y0, max_stance_time, rtol, atol,
        max_step, no_dense,
    )  # fmt: skip
    if st[0] != 1 or st[1] != 0:
        return 2, res
    yto = st[3][-1]
    tf = _flight_plan(p, yto[:3], yto[3:6], x[:3], x[3:6], tf_fixed)
    if not tf > 0.0:
        return 2, res
    yf0 = np.zeros(6)
    yf0[0] = yto[2]
    yf0[1] = yto[5]
    _, _, _, af, _ = flight_solve(p, 0.0, yf0[0], yf0[1])
    if not af[1] > 0.0:
        return 2, res
    fl = dop853(
        np.int64(FLIGHT), np.int64(GUARDS_PLAN_END), p, 0.0, yf0, tf, rtol, atol, max_step,
        no_dense,
    )  # fmt: skip
    if fl[0] != 0:
        return 2, res
    y = fl[3][-1]
    res[0] = y[0] - x[2]
    res[1] = y[1] - x[5]
    res[2] = y[3]
    res[3] = y[5]
    res[4] = y[4]
    return 0, res


@_jit
def _plan_end_batch(p, xs, tfs, rtol, atol, max_step, max_stance_time):
    m = xs.shape[0]
    codes = np.empty(m, dtype=np.int64)
    out = np.empty((m, 5))
    q = p.copy()
    for i in range(m):
        q[:] = p
        c, r = _plan_end_kernel(q, xs[i], tfs[i], rtol, atol, max_step, max_stance_time)
        codes[i] = c
        out[i] = r
    return codes, out


# =============================================================================================
# The phases
# =============================================================================================
def simulate_stance_fast(problem: HopProblem, t0: float = 0.0, foot_x: float = 0.0):
    """:func:`slipgait.simulation.hop.simulate_stance` on the compiled path.

    Returns ``(PhaseResult, Slip)``; raises SimulationFailure as the reference does.
    """
    _check_supported(problem)
    ch, opt = problem.chain, problem.options
    q0, dq0 = problem.touchdown.q, problem.touchdown.dq
    p = pack_parameters(problem)
    s0 = np.array(touchdown_polar(p, *q0, *dq0))
    slip = Slip.linear(ch.total_mass, float(s0[0]), problem.stiffness_per_mass, ch.gravity)
    ctl = CompiledSynchronizationController(ch, slip, problem.gains)
    p[P_R0] = slip.rest_length
    rc0 = stance_conditioning(p, *q0)
    check_touchdown_conditioning(rc0, opt, t0, np.concatenate((q0, dq0, s0)))
    y0 = np.concatenate((q0, dq0, s0))
    out = dop853(
        STANCE, GUARDS_STANCE, p, 0.0, y0, opt.max_stance_time, opt.rtol, opt.atol,
        opt.max_step, True,
    )  # fmt: skip
    raw = _wrap(out, _STANCE_NAMES, True)
    check_takeoff(raw, _STANCE_NAMES, opt, t0)
    return PhaseResult("stance", t0, t0 + raw.t[-1], raw, ctl, foot_x), slip


def _plan(problem: HopProblem, p: np.ndarray, q, dq, t0: float) -> CubicProfile:
    target = problem.flight_target
    tf_fixed = -1.0 if problem.flight_time is None else float(problem.flight_time)
    tf = _flight_plan(p, q, dq, target.q, target.dq, tf_fixed)
    if not math.isfinite(tf):
        raise no_flight(t0, q, dq)
    coeffs = p[P_PLAN : P_PLAN + 8].reshape(2, 4).copy()
    coeffs.setflags(write=False)
    return CubicProfile(coeffs, float(tf))


def simulate_flight_fast(
    problem: HopProblem,
    q: np.ndarray,
    dq: np.ndarray,
    t0: float,
    foot_x: float,
    until: str = "touchdown",
) -> tuple[PhaseResult, CubicProfile]:
    """:func:`slipgait.simulation.hop.simulate_flight` on the compiled path (same arguments,
    results and failures), ``until="touchdown"`` with the grazing-contact logic of
    ``_integrate_flight``."""
    _check_supported(problem)
    ch, opt = problem.chain, problem.options
    q = np.ascontiguousarray(q, dtype=float)
    dq = np.ascontiguousarray(dq, dtype=float)
    p = pack_parameters(problem)
    plan = _plan(problem, p, q, dq, t0)
    dyn = CompiledFlightDynamics(ch, plan)
    y0 = np.array([q[-1], dq[-1], foot_x, 0.0, 0.0, 0.0])
    _, _, _, af0, _ = flight_solve(p, 0.0, y0[0], y0[1])
    if not af0[1] > 0:
        raise SimulationFailure(
            "foot_does_not_lift",
            "flight",
            t0,
            f"the flight plan accelerates the foot into the ground (y_f'' = {af0[1]:.4g} m/s^2)",
            y0,
        )
    if until == "plan_end":
        out = dop853(
            FLIGHT, GUARDS_PLAN_END, p, 0.0, y0, plan.duration, opt.rtol, opt.atol,
            opt.max_step, True,
        )  # fmt: skip
        raw = _wrap(out, _PLAN_END_NAMES, True)
        if raw.status != 0:
            _raise_from(raw, _PLAN_END_NAMES, "flight", t0, lambda y: y, ("integration_failed", ""))
        return PhaseResult("flight", t0, t0 + raw.t[-1], raw, dyn, 0.0), plan
    if until != "touchdown":
        raise ValueError(f"until: expected 'touchdown' or 'plan_end', got {until!r}")
    raw = _integrate_flight_fast(p, y0, opt, t0)
    return PhaseResult("flight", t0, t0 + raw.t[-1], raw, dyn, 0.0), plan


def _integrate_flight_fast(p, y0, opt, t0: float) -> CompiledOdeResult:
    """The reference's touchdown logic (:func:`slipgait.simulation.hop.flight_to_touchdown`)
    on compiled integrations."""
    names = _TOUCHDOWN_NAMES

    def integrate(t_start, y_start):
        out = dop853(
            FLIGHT, GUARDS_TOUCHDOWN, p, t_start, y_start, opt.max_flight_time, opt.rtol,
            opt.atol, opt.max_step, True,
        )  # fmt: skip
        return _wrap(out, names, True)

    def first_root(raw, t_a, t_b):
        s = raw.sol
        t, _ = brentq_guard(
            GUARDS_TOUCHDOWN, 0, p, s.ts, s.t_old, s.h, s.y_old, s.F, t_a, t_b, 1e-15,
            4.0 * np.finfo(float).eps,
        )  # fmt: skip
        return t

    def join(ts, segments):
        return DenseSolution.join(ts, [seg.sol for seg in segments])

    def result(segments, **fields):
        last = segments[-1]
        return CompiledOdeResult(
            **fields, nfev=sum(seg.nfev for seg in segments),
            nsteps=sum(seg.nsteps for seg in segments), status=last.status,
            message=last.message, segments=segments,
        )  # fmt: skip

    return flight_to_touchdown(integrate, first_root, join, result, y0, opt, names, t0)


def simulate_hop_fast(problem: HopProblem, t0: float = 0.0, foot_x: float = 0.0) -> HopResult:
    """One hop (:func:`slipgait.simulation.hop.simulate_hop`) on the compiled path."""
    if problem.options.engine != "fast":
        problem = replace(problem, options=replace(problem.options, engine="fast"))
    return simulate_hop(problem, t0, foot_x)


# =============================================================================================
# The periodic-gait map
# =============================================================================================
class _PlanEndInfo(Mapping):
    """plan_end_residual's ``info`` (stance, flight, plan, slip, problem), computed on first
    access by the phase-wise compiled path (the same arithmetic as the fused kernel)."""

    _KEYS = ("stance", "flight", "plan", "slip", "problem")

    def __init__(self, base: HopProblem, td: TouchdownState, flight_time: float) -> None:
        self._args = (base, td, flight_time)
        self._data: dict | None = None

    def _load(self) -> dict:
        if self._data is None:
            _, self._data = _plan_end_phasewise(*self._args)
        return self._data

    def __getitem__(self, key):
        if key not in self._KEYS:
            raise KeyError(key)
        return self._load()[key]

    def __iter__(self):
        return iter(self._KEYS)

    def __len__(self) -> int:
        return len(self._KEYS)


def _problem_at(base: HopProblem, td: TouchdownState, flight_time) -> HopProblem:
    # as slipgait.analysis.periodic._problem_at (target None)
    try:
        return replace(base, touchdown=td, target=None, flight_time=flight_time)
    except ConfigError as exc:
        raise SimulationFailure(
            "invalid_touchdown", "touchdown", 0.0, str(exc), np.concatenate((td.theta, td.dtheta))
        ) from None


def _plan_end_phasewise(base: HopProblem, td: TouchdownState, flight_time: float):
    problem = _problem_at(base, td, flight_time)
    problem = replace(problem, options=replace(problem.options, engine="fast"))
    n = problem.chain.n
    stance, slip = simulate_stance_fast(problem)
    y_to = stance.final_state
    flight, plan = simulate_flight_fast(
        problem, y_to[:n], y_to[n : 2 * n], stance.t1, 0.0, "plan_end"
    )
    y = flight.final_state
    q, dq, _ = flight.model.full_state(plan.duration, y)
    res = np.array([q[-1] - td.theta[-1], dq[-1] - td.dtheta[-1], y[3], y[5], y[4]])
    return res, {"stance": stance, "flight": flight, "plan": plan, "slip": slip, "problem": problem}


def plan_end_residual_fast(base: HopProblem, td: TouchdownState, flight_time: float):
    """:func:`slipgait.analysis.periodic.plan_end_residual` on the compiled path.

    Returns ``(residual, info)``: the 5-vector of eq. 11 at tau = T_f (theta3 - theta3(0),
    dtheta3 - dtheta3(0), y_f, y_f', x_f'; rad, rad/s, m, m/s, m/s) from one compiled call, and
    ``info`` (stance, flight, plan, slip, problem) computed when first read.  Raises
    SimulationFailure as the reference does.
    """
    _check_supported(base)
    x = np.array(tuple(td.theta) + tuple(td.dtheta), dtype=float)
    tf = float(flight_time) if flight_time is not None else math.nan
    if x.shape != (6,) or not (np.all(np.isfinite(x)) and math.isfinite(tf) and tf > 0):
        _problem_at(base, td, flight_time)  # raises the reference's invalid_touchdown
        return _plan_end_phasewise(base, td, flight_time)
    opt = base.options
    p = pack_parameters(base)
    code, res = _plan_end_kernel(p, x, tf, opt.rtol, opt.atol, opt.max_step, opt.max_stance_time)
    if code != 0:  # re-run phase by phase for the reference's exception (or its result)
        return _plan_end_phasewise(base, td, flight_time)
    return res, _PlanEndInfo(base, td, tf)


def plan_end_residuals(
    base: HopProblem, states: np.ndarray, flight_times, workers: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 11 at the plan end for many gaits at once (the batch path of sweeps and maps).

    ``states`` (m, 6): touchdown (theta, dtheta) rows; ``flight_times`` (m,) or a scalar, s.
    Runs the compiled evaluation over ``workers`` threads (default: all CPUs; the kernels
    release the GIL).  Returns ``(residuals (m, 5), ok (m,) bool)``; a row that fails (or
    cannot start a stance) is NaN with ``ok`` False.
    """
    _check_supported(base)
    xs = np.ascontiguousarray(states, dtype=float).reshape(-1, 6)
    tfs = np.broadcast_to(np.asarray(flight_times, dtype=float), (xs.shape[0],)).copy()
    opt = base.options
    p = pack_parameters(base)
    args = (opt.rtol, opt.atol, opt.max_step, opt.max_stance_time)
    workers = workers or os.cpu_count() or 1
    if workers == 1 or xs.shape[0] < 2:
        codes, res = _plan_end_batch(p, xs, tfs, *args)
    else:
        chunks = np.array_split(np.arange(xs.shape[0]), min(workers, xs.shape[0]))
        with ThreadPoolExecutor(workers) as pool:
            parts = list(pool.map(lambda idx: _plan_end_batch(p, xs[idx], tfs[idx], *args), chunks))
        codes = np.concatenate([c for c, _ in parts])
        res = np.concatenate([r for _, r in parts])
    ok = codes == 0
    res[~ok] = np.nan
    return res, ok


def warm_up() -> None:
    """Compile (or load from numba's cache) every kernel of the fast path: one hop and one
    plan-end evaluation of the paper's biped."""
    from slipgait.models.chain import PlanarChain

    td = TouchdownState((math.pi / 10, -math.pi / 6, 0.0314), (5.665, -11.642, 7.888))
    problem = HopProblem(PlanarChain.paper(), touchdown=td)
    simulate_hop_fast(problem)
    plan_end_residual_fast(problem, td, 0.1147)
    plan_end_residuals(problem, np.array([td.theta + td.dtheta]), 0.1147, workers=1)
