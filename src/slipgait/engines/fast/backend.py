r"""The compiled engine: the hop's primitives on numba kernels and a compiled DOP853.

:class:`CompiledEngine` declares only the primitives of :class:`slipgait.hybrid.engine.Engine`
(the phases, the touchdown logic, the hop, the eq. 11 residual and the failures are the shared
ones): the closed-loop models are the reference classes with ``control`` / ``solve`` /
``conditioning`` on the compiled kernels (:class:`CompiledSynchronizationController`,
:class:`CompiledFlightDynamics`, each carrying its packed parameter vector), a phase is one call
of :func:`~slipgait.engines.fast.integrate.dop853` with the phase's guard set, and a phase result
(:class:`CompiledOdeResult`) has solve_ivp's fields and a dense ``sol``.

Two methods are overridden for speed: :meth:`CompiledEngine.plan_end_residual`, the hop
evaluation of the periodic-gait solver, is one compiled call (stance, flight plan, flight to its
end, eq. 11: :func:`_plan_end_kernel`, about 0.2 ms faster than the same steps from Python,
which is most of the solver's budget) whose ``info`` is built on first access by the shared
phase-wise path; :meth:`CompiledEngine.plan_end_residuals` runs many of them over threads (the
kernels release the GIL).  The fused kernel repeats the sequence of
``Engine.plan_end_residual`` in compiled code from the same compiled pieces (the flight-time
rule and the cubics are ``control.flight``'s own functions, compiled); the tests check that the
two agree (tests/test_fast.py).
"""

from __future__ import annotations

import functools
import math
import os
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from slipgait.control import flight as _flight
from slipgait.control.flight import CubicProfile, FlightDynamics
from slipgait.control.sync import StanceControl, SynchronizationController
from slipgait.engines.fast.integrate import (
    STATUS_FAILED,
    brentq_guard,
    dense_eval,
    dense_eval_many,
    dop853,
    dop853_general,
    dop853_paper,
)
from slipgait.engines.fast.kernels import (
    FLIGHT,
    FLIGHT_CUBIC,
    GUARDS_PLAN_END,
    GUARDS_STANCE,
    GUARDS_TOUCHDOWN,
    STANCE,
    _chain_terms,
    compile_same,
    flight_kind,
    flight_kind_of,
    flight_solve,
    lowest_joint,
    pack_parameters,
    stance_conditioning,
    stance_control,
    touchdown_polar,
)
from slipgait.errors import ConfigError, SimulationFailure
from slipgait.hybrid.engine import Engine, no_flight
from slipgait.hybrid.guards import GUARD_SETS
from slipgait.hybrid.problem import HopProblem, TouchdownState
from slipgait.models.layout import (
    F_DQTOP,
    F_QTOP,
    F_VX,
    F_VY,
    F_X,
    F_Y,
    M_SIZE,
    METRICS,
    P_EARLY,
    P_G,
    P_HOLD,
    P_LATE,
    P_LEN,
    P_MTOT,
    P_PLAN,
    P_PLAN_DEGREE,
    P_PLAN_DURATION,
    P_PROFILE_KIND,
    P_R0,
    P_R0_SCALE,
    P_SING_TOL,
    P_TF_OFFSET,
    PLAN_COEFFS,
    S_DPHI,
    S_DQ,
    S_DR,
    S_PHI,
    S_Q,
    S_R,
    S_SIZE,
)
from slipgait.runtime import jit
from slipgait.slip.model import LinearSpring

__all__ = [
    "CompiledEngine",
    "CompiledSynchronizationController",
    "CompiledFlightDynamics",
    "CompiledOdeResult",
    "DenseSolution",
]

M_SPEED = METRICS.offset("speed")
M_STEP = METRICS.offset("step_length")
M_STANCE_TIME = METRICS.offset("stance_time")
M_CYCLE_TIME = METRICS.offset("cycle_time")
M_APEX = METRICS.offset("apex_rise")
M_TAKEOFF_VX = METRICS.offset("takeoff_vx")
M_TAKEOFF_VY = METRICS.offset("takeoff_vy")
M_PEAK_KNEE = METRICS.offset("peak_tau_knee")
M_PEAK_HIP = METRICS.offset("peak_tau_hip")
M_SMOOTH_PEAK = METRICS.offset("smooth_peak_tau")
M_EFFORT = METRICS.offset("effort")
M_WORK = METRICS.offset("positive_work")
M_FRICTION = METRICS.offset("friction")
M_MIN_GRF_Y = METRICS.offset("min_grf_y")
M_MIN_CLEARANCE = METRICS.offset("min_clearance")
M_CLEARANCE_MARGIN = METRICS.offset("clearance_margin")
M_MID_CLEARANCE = METRICS.offset("mid_clearance")
M_MIN_BODY = METRICS.offset("min_body_height")
"""Offsets of the metrics vector (slipgait.models.layout.METRICS), for the kernels."""

_jit = jit(nogil=True, error_model="numpy")

_MESSAGES = {
    0: "The solver successfully reached the end of the integration interval.",
    1: "A termination event occurred.",
    STATUS_FAILED: "Required step size is less than spacing between numbers.",
}

_ballistic_flight_time = compile_same(_flight.ballistic_flight_time)
_hermite_coefficients = compile_same(_flight.hermite_coefficients)
_quintic_coefficients = compile_same(
    _flight.quintic_coefficients, hermite_coefficients=_hermite_coefficients
)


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


@functools.cache
def _no_events(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The (0,) and (0, n) event arrays of a guard that did not fire (empty, so shared)."""
    t, y = np.empty(0), np.empty((0, n))
    t.setflags(write=False)
    y.setflags(write=False)
    return t, y


def _wrap(out, guard_set: int, dense: bool) -> CompiledOdeResult:
    status, event, ts, ys, d_t, d_h, d_y, d_F, nfev, nsteps = out
    n = ys.shape[1]
    n_guards = len(GUARD_SETS[guard_set].guards)
    none_t, none_y = _no_events(n)
    t_events = [none_t] * n_guards
    y_events = [none_y] * n_guards
    if status == 1:
        t_events[event] = ts[-1:].copy()
        y_events[event] = ys[-1:].copy()
    sol = DenseSolution(ts, d_t, d_h, d_y, d_F) if dense else None
    return CompiledOdeResult(
        ts, ys.T, sol, t_events, y_events, int(nfev), int(nsteps), int(status), _MESSAGES[status]
    )


# =============================================================================================
# The closed-loop models on the compiled kernels
# =============================================================================================
@dataclass(frozen=True)
class CompiledSynchronizationController(SynchronizationController):
    """The synchronization controller with :meth:`control` and :meth:`conditioning` on the
    compiled scalar kernels (:func:`~slipgait.engines.fast.kernels.stance_control`,
    :func:`~slipgait.engines.fast.kernels.stance_conditioning`: the same equations, round-off
    apart).  ``params``: the packed parameter vector of the stance it integrates (default:
    packed from the chain, the gains and the SLIP with the default numerical options).
    Needs the linear spring and one gravity for the chain and the SLIP (as the engine builds
    them)."""

    params: np.ndarray | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.params is None:
            problem = HopProblem(self.chain, gains=self.gains)
            object.__setattr__(self, "params", pack_parameters(problem, slip=self.slip))

    def control(self, q, dq, s) -> StanceControl:
        ddq, u, a, sacc, outs = stance_control(
            self.params, q[0], q[1], q[2], dq[0], dq[1], dq[2], s[0], s[1], s[2], s[3]
        )
        return StanceControl(np.array(ddq), np.array(u), np.reshape(a, (2, 2)), sacc, outs)

    def conditioning(self, q) -> float:
        return float(stance_conditioning(self.params, q[0], q[1], q[2]))


@dataclass(frozen=True)
class CompiledFlightDynamics(FlightDynamics):
    """Flight dynamics with :meth:`solve` on the compiled kernel
    (:func:`~slipgait.engines.fast.kernels.flight_solve`); ``params`` as for the controller,
    with the profile's coefficients packed."""

    params: np.ndarray | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.params is None:
            problem = HopProblem(self.chain)
            object.__setattr__(self, "params", pack_parameters(problem, plan=self.profile))

    def solve(self, tau: float, y: np.ndarray):
        q, dq, ddq, af, u = flight_solve(self.params, float(tau), y[F_QTOP], y[F_DQTOP])
        return np.array(q), np.array(dq), np.array(ddq), np.array(af), np.array(u)


# =============================================================================================
# The fused plan-end evaluation
# =============================================================================================
@_jit
def _touchdown_check(p, q0, q1, q2, dq0, dq1, dq2):
    """0 when (q, q') can start a stance (as hybrid.problem.validate_touchdown): every joint
    above the ground and the CoM moving toward the foot; 1 otherwise."""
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
    """hybrid.engine.plan_flight in compiled code: the flight time (fixed, or the ballistic
    rule) and the Hermite cubics from the takeoff (q, q') to the target (tq, tdq), written into
    p[P_PLAN:].  Returns the flight time (NaN when there is no ballistic flight)."""
    if tf_fixed > 0.0:
        tf = tf_fixed
    else:
        _, _, _, c, jc, _ = _chain_terms(p, q[0], q[1], q[2], dq[0], dq[1], dq[2])
        vy = jc[3] * dq[0] + jc[4] * dq[1] + jc[5] * dq[2]
        _, _, _, ct, _, _ = _chain_terms(p, tq[0], tq[1], tq[2], 0.0, 0.0, 0.0)
        tf = _ballistic_flight_time(c[1], vy, ct[1], p[P_G])
    tf = tf + p[P_TF_OFFSET]  # the same order as control.flight.plan_flight
    if not tf > 0.0:
        return math.nan
    quintic = p[P_PROFILE_KIND] == 1.0
    for j in range(2):
        b = P_PLAN + PLAN_COEFFS * j
        for k in range(PLAN_COEFFS):
            p[b + k] = 0.0
        if quintic:
            c = _quintic_coefficients(q[j], dq[j], tq[j], tdq[j], tf, p[P_EARLY + j], p[P_LATE + j])
            for k in range(6):
                p[b + k] = c[k]
        else:
            a0, a1, a2, a3 = _hermite_coefficients(q[j], dq[j], tq[j], tdq[j], tf)
            p[b] = a0
            p[b + 1] = a1
            p[b + 2] = a2
            p[b + 3] = a3
    p[P_PLAN_DEGREE] = 5.0 if quintic else 3.0
    p[P_PLAN_DURATION] = tf
    return tf


_P_NORM = 20.0
"""Exponent of the smooth peak torque (a p-norm over the samples): smooth enough for a
gradient, within a few per cent of the true peak."""


@_jit
def _stance_metrics(p, st, n, m):
    """Torques, joint power, ground force and body height at ``n`` uniform samples of the
    stance (its dense output ``st``) into the accumulators of ``m`` (METRICS)."""
    ts, d_t, d_h, d_y, d_F = st[2], st[4], st[5], st[6], st[7]
    t_end = ts[-1]
    y = np.empty(S_SIZE)
    g = p[P_G]
    mtot = p[P_MTOT]
    fy_max = 0.0
    prev_t = 0.0
    prev_e = 0.0
    prev_w = 0.0
    fx = np.empty(n)
    fy = np.empty(n)
    for k in range(n):
        t = t_end * k / (n - 1)
        dense_eval(ts, d_t, d_h, d_y, d_F, t, y)
        ddq, u, _, _, _ = stance_control(
            p, y[S_Q], y[S_Q + 1], y[S_Q + 2], y[S_DQ], y[S_DQ + 1], y[S_DQ + 2], y[S_R],
            y[S_PHI], y[S_DR], y[S_DPHI],
        )  # fmt: skip
        _, _, _, _, jc, drift = _chain_terms(
            p, y[S_Q], y[S_Q + 1], y[S_Q + 2], y[S_DQ], y[S_DQ + 1], y[S_DQ + 2]
        )
        ax = jc[0] * ddq[0] + jc[1] * ddq[1] + jc[2] * ddq[2] + drift[0]
        ay = jc[3] * ddq[0] + jc[4] * ddq[1] + jc[5] * ddq[2] + drift[1]
        fx[k] = mtot * ax
        fy[k] = mtot * (ay + g)
        fy_max = max(fy_max, fy[k])
        if 0 < k < n - 1:  # F_y = k (r0 - r) vanishes at touchdown and takeoff by design
            m[M_MIN_GRF_Y] = min(m[M_MIN_GRF_Y], fy[k])
        m[M_MIN_BODY] = min(m[M_MIN_BODY], lowest_joint(p, y[S_Q], y[S_Q + 1], y[S_Q + 2]))
        e, w = _torque_terms(u, y[S_DQ], y[S_DQ + 1], y[S_DQ + 2], m)
        if k > 0:  # trapezoid rule
            m[M_EFFORT] += 0.5 * (e + prev_e) * (t - prev_t)
            m[M_WORK] += 0.5 * (w + prev_w) * (t - prev_t)
        prev_t, prev_e, prev_w = t, e, w
    for k in range(n):
        if fy[k] > 1e-6 * fy_max:
            m[M_FRICTION] = max(m[M_FRICTION], abs(fx[k] / fy[k]))


@_jit
def _torque_terms(u, dq0, dq1, dq2, m):
    """Peak and p-norm accumulators of the torques (knee, hip) into ``m``; returns the squared
    torques and the positive joint power at this sample."""
    m[M_PEAK_KNEE] = max(m[M_PEAK_KNEE], abs(u[0]))
    m[M_PEAK_HIP] = max(m[M_PEAK_HIP], abs(u[1]))
    m[M_SMOOTH_PEAK] += abs(u[0]) ** _P_NORM + abs(u[1]) ** _P_NORM
    # T = Mt u, so the joint powers are tau_knee (q2' - q1') and tau_hip (q3' - q2')
    w = max(u[0] * (dq1 - dq0), 0.0) + max(u[1] * (dq2 - dq1), 0.0)
    return u[0] * u[0] + u[1] * u[1], w


@_jit
def _flight_metrics(p, fl, tf, n, margin, m):
    """Torques, joint power, foot clearance and body height at ``n`` uniform samples of the
    flight plan (its dense output ``fl``) into ``m``."""
    ts, d_t, d_h, d_y, d_F = fl[2], fl[4], fl[5], fl[6], fl[7]
    y = np.empty(6)
    prev_t = 0.0
    prev_e = 0.0
    prev_w = 0.0
    for k in range(n):
        tau = tf * k / (n - 1)
        dense_eval(ts, d_t, d_h, d_y, d_F, tau, y)
        q, dq, _, _, u = flight_solve(p, tau, y[F_QTOP], y[F_DQTOP])
        e, w = _torque_terms(u, dq[0], dq[1], dq[2], m)
        if k > 0:
            m[M_EFFORT] += 0.5 * (e + prev_e) * (tau - prev_t)
            m[M_WORK] += 0.5 * (w + prev_w) * (tau - prev_t)
        prev_t, prev_e, prev_w = tau, e, w
        m[M_MIN_BODY] = min(m[M_MIN_BODY], y[F_Y] + lowest_joint(p, q[0], q[1], q[2]))
        if 0 < k < n - 1:
            s = tau / tf
            need = margin * 16.0 * s * s * (1.0 - s) * (1.0 - s)
            m[M_MIN_CLEARANCE] = min(m[M_MIN_CLEARANCE], y[F_Y])
            m[M_CLEARANCE_MARGIN] = min(m[M_CLEARANCE_MARGIN], y[F_Y] - need)
    dense_eval(ts, d_t, d_h, d_y, d_F, 0.5 * tf, y)
    m[M_MID_CLEARANCE] = y[F_Y]


@_jit
def _plan_end_core(p, x, tf_fixed, rtol, atol, max_step, max_stance_time, n, margin, m):
    """Engine.plan_end_residual in one call: returns (code, residual (5,)); with ``n`` > 1 also
    Engine.evaluate_gait's metrics (METRICS) into ``m`` from ``n`` samples per phase.

    ``x`` = (q (3), q' (3)) at touchdown, the flight aimed back at it.  Codes: 0 done;
    1 no valid touchdown; 2 the hop fails on the way (the caller re-runs the phase-wise path,
    which raises the SimulationFailure with its details).
    """
    res = np.full(5, np.nan)
    if _touchdown_check(p, x[0], x[1], x[2], x[3], x[4], x[5]) != 0:
        return 1, res
    rho, psi, drho, dpsi = touchdown_polar(p, x[0], x[1], x[2], x[3], x[4], x[5])
    p[P_R0] = rho * p[P_R0_SCALE]
    if stance_conditioning(p, x[0], x[1], x[2]) < p[P_SING_TOL]:
        return 2, res
    y0 = np.empty(S_SIZE)
    y0[S_Q : S_Q + 3] = x[:3]
    y0[S_DQ : S_DQ + 3] = x[3:6]
    y0[S_R] = rho
    y0[S_PHI] = psi
    y0[S_DR] = drho
    y0[S_DPHI] = dpsi
    # typed (not literal) arguments: the same compiled integrators as the Python callers use
    dense = np.bool_(n > 1)
    st = dop853_paper(
        np.int64(STANCE), np.int64(GUARDS_STANCE), p, 0.0, y0, max_stance_time, rtol, atol,
        max_step, dense,
    )  # fmt: skip
    if st[0] != 1 or st[1] != 0:  # not ended by the takeoff guard (index 0 of the stance set)
        return 2, res
    yto = st[3][-1]
    tf = _flight_plan(p, yto[S_Q : S_Q + 3], yto[S_DQ : S_DQ + 3], x[:3], x[3:6], tf_fixed)
    if not tf > 0.0:
        return 2, res
    yf0 = np.zeros(6)
    yf0[F_QTOP] = yto[S_Q + 2]
    yf0[F_DQTOP] = yto[S_DQ + 2]
    _, _, _, af, _ = flight_solve(p, 0.0, yf0[F_QTOP], yf0[F_DQTOP])
    if not af[1] > 0.0:
        return 2, res
    if flight_kind(p) == FLIGHT_CUBIC:
        fl = dop853_paper(
            np.int64(FLIGHT_CUBIC), np.int64(GUARDS_PLAN_END), p, 0.0, yf0, tf, rtol, atol,
            max_step, dense,
        )  # fmt: skip
    else:
        fl = dop853_general(
            np.int64(FLIGHT), np.int64(GUARDS_PLAN_END), p, 0.0, yf0, tf, rtol, atol,
            max_step, dense,
        )  # fmt: skip
    if fl[0] != 0:
        return 2, res
    y = fl[3][-1]
    # hybrid.engine.eq11_residual, in the order of EQ11_LABELS
    res[0] = y[F_QTOP] - x[2]
    res[1] = y[F_DQTOP] - x[5]
    res[2] = y[F_Y]
    res[3] = y[F_VY]
    res[4] = y[F_VX]
    if n > 1:
        t_st = st[2][-1]
        _, _, _, _, jc, _ = _chain_terms(
            p, yto[S_Q], yto[S_Q + 1], yto[S_Q + 2], yto[S_DQ], yto[S_DQ + 1], yto[S_DQ + 2]
        )
        vx = jc[0] * yto[S_DQ] + jc[1] * yto[S_DQ + 1] + jc[2] * yto[S_DQ + 2]
        vy = jc[3] * yto[S_DQ] + jc[4] * yto[S_DQ + 1] + jc[5] * yto[S_DQ + 2]
        m[:] = 0.0
        m[M_MIN_GRF_Y] = np.inf
        m[M_MIN_CLEARANCE] = np.inf
        m[M_CLEARANCE_MARGIN] = np.inf
        m[M_MIN_BODY] = np.inf
        m[M_STEP] = y[F_X]
        m[M_STANCE_TIME] = t_st
        m[M_CYCLE_TIME] = t_st + tf
        m[M_SPEED] = y[F_X] / (t_st + tf)
        m[M_TAKEOFF_VX] = vx
        m[M_TAKEOFF_VY] = vy
        m[M_APEX] = 0.5 * max(vy, 0.0) ** 2 / p[P_G]
        _stance_metrics(p, st, n, m)
        _flight_metrics(p, fl, tf, n, margin, m)
        m[M_SMOOTH_PEAK] = m[M_SMOOTH_PEAK] ** (1.0 / _P_NORM)
    return 0, res


@_jit
def _plan_end_kernel(p, x, tf_fixed, rtol, atol, max_step, max_stance_time):
    """The fused plan-end residual alone (no dense output, no metrics)."""
    return _plan_end_core(
        p, x, tf_fixed, rtol, atol, max_step, max_stance_time, 0, 0.0, np.empty(M_SIZE)
    )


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


@_jit
def _gait_batch(p, xs, tfs, offs, rtol, atol, max_step, max_stance_time, n, margin):
    m = xs.shape[0]
    codes = np.empty(m, dtype=np.int64)
    out = np.empty((m, 5))
    met = np.empty((m, M_SIZE))
    q = p.copy()
    for i in range(m):
        q[:] = p
        q[P_EARLY] = offs[i, 0]
        q[P_EARLY + 1] = offs[i, 1]
        q[P_LATE] = offs[i, 2]
        q[P_LATE + 1] = offs[i, 3]
        c, r = _plan_end_core(q, xs[i], tfs[i], rtol, atol, max_step, max_stance_time, n, margin,
                              met[i])  # fmt: skip
        codes[i] = c
        out[i] = r
    return codes, out, met


class _PlanEndInfo(Mapping):
    """plan_end_residual's ``info`` (stance, flight, plan, slip, problem), computed on first
    access by the shared phase-wise path (the same arithmetic as the fused kernel)."""

    _KEYS = ("stance", "flight", "plan", "slip", "problem")

    def __init__(self, engine, base: HopProblem, td: TouchdownState, flight_time: float) -> None:
        self._args = (engine, base, td, flight_time)
        self._data: Mapping | None = None

    def _load(self) -> Mapping:
        if self._data is None:
            engine, base, td, tf = self._args
            _, self._data = Engine.plan_end_residual(engine, base, td, tf)
        return self._data

    def __getitem__(self, key):
        if key not in self._KEYS:
            raise KeyError(key)
        return self._load()[key]

    def __iter__(self):
        return iter(self._KEYS)

    def __len__(self) -> int:
        return len(self._KEYS)


# =============================================================================================
# The engine
# =============================================================================================
class CompiledEngine(Engine):
    """The three-link biped on compiled kernels and a compiled DOP853 (the default engine)."""

    name = "fast"

    def check(self, problem: HopProblem) -> None:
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

    def slip_state(self, problem, q, dq):
        return np.array(touchdown_polar(pack_parameters(problem), *q, *dq))

    def stance_model(self, problem, slip):
        if not isinstance(slip.spring, LinearSpring) or slip.gravity != problem.chain.gravity:
            raise ConfigError("simulation.engine", "the fast engine needs the linear SLIP spring")
        params = pack_parameters(problem, slip=slip)
        return CompiledSynchronizationController(problem.chain, slip, problem.gains, params)

    def flight_model(self, problem, plan):
        return CompiledFlightDynamics(problem.chain, plan, pack_parameters(problem, plan=plan))

    def flight_plan(self, problem, q, dq, t0):
        """hybrid.engine.plan_flight on the compiled kernels (the CoM from the scalar chain
        kernel, as the fused map evaluates it, so that both take the same steps)."""
        target = problem.flight_target
        tf_fixed = -1.0 if problem.flight_time is None else float(problem.flight_time)
        p = pack_parameters(problem)
        tf = _flight_plan(p, q, dq, target.q, target.dq, tf_fixed)
        if not math.isfinite(tf):
            raise no_flight(t0, q, dq)
        width = int(p[P_PLAN_DEGREE]) + 1
        coeffs = p[P_PLAN : P_PLAN + 2 * PLAN_COEFFS].reshape(2, PLAN_COEFFS)[:, :width].copy()
        coeffs.setflags(write=False)
        return CubicProfile(coeffs, float(tf), float(p[P_HOLD]))

    def integrate(self, problem, model, guard_set, t_start, y0, t_bound):
        opt = problem.options
        if GUARD_SETS[guard_set].phase == "stance":
            kind = STANCE
        else:
            kind = flight_kind_of(model.params)
        out = dop853(
            kind, guard_set, model.params, float(t_start), np.ascontiguousarray(y0, dtype=float),
            float(t_bound), opt.rtol, opt.atol, opt.max_step, True,
        )  # fmt: skip
        return _wrap(out, guard_set, True)

    def foot_root(self, problem, model, raw, t_a, t_b):
        s = raw.sol
        touchdown = GUARD_SETS[GUARDS_TOUCHDOWN].index("touchdown")
        t, _ = brentq_guard(
            GUARDS_TOUCHDOWN, touchdown, model.params, s.ts, s.t_old, s.h, s.y_old, s.F, t_a,
            t_b, 1e-15, 4.0 * np.finfo(float).eps,
        )  # fmt: skip
        return t

    def join_dense(self, ts, raws):
        return DenseSolution.join(ts, [seg.sol for seg in raws])

    def join(self, raws, **fields):
        last = raws[-1]
        return CompiledOdeResult(
            **fields, nfev=sum(seg.nfev for seg in raws),
            nsteps=sum(seg.nsteps for seg in raws), status=last.status,
            message=last.message, segments=raws,
        )  # fmt: skip

    # ------------------------------------------------------------------ the fused map
    def plan_end_residual(self, base: HopProblem, td: TouchdownState, flight_time: float):
        """Engine.plan_end_residual in one compiled call (module docstring)."""
        self.check(base)
        vals = tuple(float(v) for v in td.theta) + tuple(float(v) for v in td.dtheta)
        tf = float(flight_time) if flight_time is not None else math.nan
        opt = base.options
        if (  # checked on the Python floats: a gait solve asks this ~70 times
            len(vals) != 6
            or not (all(map(math.isfinite, vals)) and math.isfinite(tf) and tf > 0)
            or max(map(abs, vals[3:])) > opt.max_joint_rate  # the start-of-stance check
        ):
            return super().plan_end_residual(base, td, flight_time)  # raises its failure
        x = np.array(vals)
        p = pack_parameters(base)
        code, res = _plan_end_kernel(
            p, x, tf, opt.rtol, opt.atol, opt.max_step, opt.max_stance_time
        )
        if code != 0:  # re-run phase by phase for the exception (or its result)
            return super().plan_end_residual(base, td, flight_time)
        return res, _PlanEndInfo(self, base, td, tf)

    def evaluate_gait(self, base, td, flight_time, samples=60, margin=0.005):
        """Engine.evaluate_gait in one compiled call (module docstring)."""
        res, met, ok = self.evaluate_gaits(
            base, np.array([tuple(td.theta) + tuple(td.dtheta)]), flight_time, None, samples,
            margin, workers=1,
        )  # fmt: skip
        if not ok[0]:  # re-run phase by phase for the exception
            return super().evaluate_gait(base, td, flight_time, samples, margin)
        return res[0], met[0]

    def evaluate_gaits(
        self, base, states, flight_times, offsets=None, samples=60, margin=0.005, workers=None
    ):
        """Many fused evaluations with metrics over ``workers`` threads (default: all CPUs)."""
        self.check(base)
        if samples < 2:
            raise ValueError("samples: at least 2 per phase")
        xs = np.ascontiguousarray(states, dtype=float).reshape(-1, 6)
        m = xs.shape[0]
        tfs = np.broadcast_to(np.asarray(flight_times, dtype=float), (m,)).copy()
        prof = base.profile
        default = np.array(prof.early + prof.late)
        offs = np.tile(default, (m, 1)) if offsets is None else np.asarray(offsets, float)
        offs = np.ascontiguousarray(offs.reshape(m, 4))
        if prof.resolved == "cubic" and np.any(offs != 0.0):
            raise ConfigError("flight.early_offset", "only the quintic profile has offsets")
        opt = base.options
        p = pack_parameters(base)
        args = (opt.rtol, opt.atol, opt.max_step, opt.max_stance_time, int(samples), margin)
        workers = workers or os.cpu_count() or 1
        if workers == 1 or m < 2:
            codes, res, met = _gait_batch(p, xs, tfs, offs, *args)
        else:
            chunks = np.array_split(np.arange(m), min(workers, m))
            with ThreadPoolExecutor(workers) as pool:
                parts = list(
                    pool.map(
                        lambda idx: _gait_batch(p, xs[idx], tfs[idx], offs[idx], *args), chunks
                    )
                )
            codes = np.concatenate([c for c, _, _ in parts])
            res = np.concatenate([r for _, r, _ in parts])
            met = np.concatenate([g for _, _, g in parts])
        ok = codes == 0
        res[~ok] = np.nan
        met[~ok] = np.nan
        return res, met, ok

    def plan_end_residuals(self, base, states, flight_times, workers=None):
        """Many fused evaluations over ``workers`` threads (default: all CPUs)."""
        self.check(base)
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
                parts = list(
                    pool.map(lambda idx: _plan_end_batch(p, xs[idx], tfs[idx], *args), chunks)
                )
            codes = np.concatenate([c for c, _ in parts])
            res = np.concatenate([r for _, r in parts])
        ok = codes == 0
        res[~ok] = np.nan
        return res, ok

    def warm_up(self) -> None:
        """Compile (or load from numba's cache) every kernel: one hop and one plan-end
        evaluation of the paper's biped."""
        from slipgait.models.chain import PlanarChain

        td = TouchdownState.default()
        problem = HopProblem(PlanarChain.paper(), touchdown=td)
        try:
            self.hop(problem)
        except SimulationFailure:  # pragma: no cover - the default state hops
            pass
        self.plan_end_residual(problem, td, 0.1147)
        self.plan_end_residuals(problem, np.array([td.theta + td.dtheta]), 0.1147, workers=1)
