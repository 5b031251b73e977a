r"""A compiled Dormand-Prince 8(5,3) integrator with dense output and terminal events.

This is scipy's ``solve_ivp(method="DOP853", dense_output=True, events=...)`` (scipy 1.11-1.17,
``scipy/integrate/_ivp/rk.py`` and ``ivp.py``) step for step, compiled with numba on the
right-hand sides of :mod:`slipgait.engines.fast.kernels`:

* the same Butcher tableau, error estimator and dense-output coefficients (taken from
  ``scipy.integrate._ivp.dop853_coefficients``, so the numbers are scipy's own);
* the same initial step (Hairer, Norsett and Wanner, sec. II.4), the same step-size control
  (safety 0.9, factors within [0.2, 10], no growth right after a rejection, ``max_step``
  bounding every step so that no pair of crossings is stepped over, the last step clipped to
  ``t_bound``) and the same minimum step;
* the same event semantics: every guard evaluated at the end of each accepted step, a guard
  active when it goes from ``<= 0`` to ``>= 0`` (direction +1) or from ``>= 0`` to ``<= 0``
  (direction -1), its root located on the step's 7th-order interpolant by Brent's method to
  4 eps (scipy's ``brentq`` with ``xtol = rtol = 4 eps``, ported below), the earliest root of
  the step ending the integration (every guard of the hop is terminal) with the state taken
  from the interpolant there.

So the fast and the reference paths take the same steps, and their trajectories differ by
round-off in the right-hand side (the scalar kernels against numpy's), not by tolerance.

Why a hand-written integrator: no package installable here offers numba-compiled integration
with event location: ``numbalsoda`` wraps LSODA and DOP853 without events, ``numbakit-ode``
(``nbkode``) has no event location, and neither would reproduce scipy's steps.

Outputs are plain arrays (:func:`dop853`); :func:`dense_eval` evaluates the stored
interpolants with the segment rule of scipy's ``OdeSolution``.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate._ivp import dop853_coefficients as _dop

from slipgait.engines.fast.kernels import (
    FLIGHT,
    RHS_GENERAL,
    RHS_PAPER,
    compile_same,
    guard_direction,
    guard_value,
    guard_value_paper,
    guards,
    guards_paper,
    n_guards,
)
from slipgait.runtime import jit

__all__ = [
    "dop853",
    "dop853_paper",
    "dop853_general",
    "dense_eval",
    "dense_eval_many",
    "brentq_guard",
    "STATUS_FAILED",
]

_jit = jit(nogil=True, error_model="numpy")

rhs = None
"""The phase's right-hand side ``(t, y, p, out)``: bound in each compiled copy of the
functions below (:func:`_integrator`); they are never called as they stand."""

_NS = _dop.N_STAGES  # 12
_NSE = _dop.N_STAGES_EXTENDED  # 16
_NI = _dop.INTERPOLATOR_POWER  # 7
_A = np.ascontiguousarray(_dop.A, dtype=np.float64)
_B = np.ascontiguousarray(_dop.B, dtype=np.float64)
_C = np.ascontiguousarray(_dop.C, dtype=np.float64)
_E3 = np.ascontiguousarray(_dop.E3, dtype=np.float64)
_E5 = np.ascontiguousarray(_dop.E5, dtype=np.float64)
_D = np.ascontiguousarray(_dop.D, dtype=np.float64)

_SAFETY = 0.9
_MIN_FACTOR = 0.2
_MAX_FACTOR = 10.0
_ERROR_EXPONENT = -1.0 / 8.0  # error estimator of order 7
_EPS = float(np.finfo(float).eps)

STATUS_FAILED = -1
"""The step size fell below 10 ulp of t (scipy: 'Required step size is less than spacing
between numbers.')."""


@_jit
def _rms(v):
    acc = 0.0
    for i in range(v.shape[0]):
        acc += v[i] * v[i]
    return math.sqrt(acc) / math.sqrt(v.shape[0])


def _initial_step(kind, p, t0, y0, f0, t_bound, max_step, rtol, atol, work, f1):
    """scipy.integrate._ivp.common.select_initial_step for an error estimator of order 7."""
    n = y0.shape[0]
    interval = abs(t_bound - t0)
    if interval == 0.0:
        return 0.0
    for i in range(n):
        work[i] = y0[i] / (atol + abs(y0[i]) * rtol)
    d0 = _rms(work)
    for i in range(n):
        work[i] = f0[i] / (atol + abs(y0[i]) * rtol)
    d1 = _rms(work)
    if d0 < 1e-5 or d1 < 1e-5:
        h0 = 1e-6
    else:
        h0 = 0.01 * d0 / d1
    h0 = min(h0, interval)
    for i in range(n):
        work[i] = y0[i] + h0 * f0[i]
    rhs(kind, t0 + h0, work, p, f1)
    for i in range(n):
        work[i] = (f1[i] - f0[i]) / (atol + abs(y0[i]) * rtol)
    d2 = _rms(work) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / 8.0)
    return min(100.0 * h0, h1, interval, max_step)


def _rk_step(kind, p, t, y, h, K, work, y_new):
    """One DOP853 step of size h from (t, y) with K[0] = f(t, y); K[12] = f(t + h, y_new)."""
    n = y.shape[0]
    for s in range(1, _NS):
        for i in range(n):
            acc = 0.0
            for j in range(s):
                acc += K[j, i] * _A[s, j]
            work[i] = y[i] + acc * h
        rhs(kind, t + _C[s] * h, work, p, K[s])
    for i in range(n):
        acc = 0.0
        for j in range(_NS):
            acc += K[j, i] * _B[j]
        y_new[i] = y[i] + h * acc
    rhs(kind, t + h, y_new, p, K[_NS])


@_jit
def _error_norm(K, h, y, y_new, rtol, atol):
    n = y.shape[0]
    e5 = 0.0
    e3 = 0.0
    for i in range(n):
        scale = atol + max(abs(y[i]), abs(y_new[i])) * rtol
        a5 = 0.0
        a3 = 0.0
        for j in range(_NS + 1):
            a5 += K[j, i] * _E5[j]
            a3 += K[j, i] * _E3[j]
        a5 /= scale
        a3 /= scale
        e5 += a5 * a5
        e3 += a3 * a3
    # as np.linalg.norm(...)**2
    e5 = math.sqrt(e5) ** 2
    e3 = math.sqrt(e3) ** 2
    if e5 == 0.0 and e3 == 0.0:
        return 0.0
    return abs(h) * e5 / math.sqrt((e5 + 0.01 * e3) * n)


def _dense_coefficients(kind, p, t_old, h, y_old, y, f, K, work, F):
    """The 7 interpolant rows of the step (t_old, t_old + h) into F (Dop853DenseOutput)."""
    n = y.shape[0]
    for s in range(_NS + 1, _NSE):
        for i in range(n):
            acc = 0.0
            for j in range(s):
                acc += K[j, i] * _A[s, j]
            work[i] = y_old[i] + acc * h
        rhs(kind, t_old + _C[s] * h, work, p, K[s])
    for i in range(n):
        delta = y[i] - y_old[i]
        F[0, i] = delta
        F[1, i] = h * K[0, i] - delta
        F[2, i] = 2.0 * delta - h * (f[i] + K[0, i])
        for r in range(4):
            acc = 0.0
            for j in range(_NSE):
                acc += _D[r, j] * K[j, i]
            F[3 + r, i] = h * acc
    return 3


@_jit
def _interp(t_old, h, y_old, F, t, out):
    """Dop853DenseOutput._call_impl at a scalar t."""
    n = y_old.shape[0]
    x = (t - t_old) / h
    for i in range(n):
        v = 0.0
        for k in range(_NI):
            v += F[_NI - 1 - k, i]
            if k % 2 == 0:
                v *= x
            else:
                v *= 1.0 - x
        out[i] = v + y_old[i]


@_jit
def _grow(a, rows):
    shape = (rows,) + a.shape[1:]
    b = np.empty(shape, dtype=a.dtype)
    b[: a.shape[0]] = a
    return b


def _dop853(kind, gset, p, t0, y0, t_bound, rtol, atol, max_step, dense):
    """Integrate phase ``kind`` from (t0, y0) toward ``t_bound`` until a guard of ``gset`` fires.

    Returns ``(status, event, ts, ys, t_old, h, y_old, F, nfev, nsteps)``:

    * ``status``: 0 reached ``t_bound``, 1 a terminal event, -1 step size underflow;
    * ``event``: index of the guard that fired (-1 none);
    * ``ts`` (m,), ``ys`` (m, n): the start, the end of each accepted step, and the event
      instant last (state from the interpolant), as solve_ivp's ``t`` and ``y.T``;
    * ``t_old``, ``h``, ``y_old`` (k, n), ``F`` (k, 7, n): the interpolant of each step (every
      step with ``dense``, otherwise none), as Dop853DenseOutput;
    * ``nfev`` right-hand side evaluations, ``nsteps`` accepted steps.
    """
    n = y0.shape[0]
    ng = n_guards(gset)
    K = np.empty((_NSE, n))
    work = np.empty(n)
    y = y0.copy()
    y_new = np.empty(n)
    f = np.empty(n)
    rhs(kind, t0, y, p, f)
    nfev = 1
    h_abs = _initial_step(kind, p, t0, y, f, t_bound, max_step, rtol, atol, work, y_new)
    nfev += 1
    g = np.empty(ng)
    g_new = np.empty(ng)
    guards(gset, t0, y, p, g)

    cap = int(min(max((t_bound - t0) / max_step, 1.0) * 1.5, 100000.0)) + 16
    ts = np.empty(cap)
    ys = np.empty((cap, n))
    ts[0] = t0
    ys[0] = y
    m = 1
    dcap = cap if dense else 1
    d_t = np.empty(dcap)
    d_h = np.empty(dcap)
    d_y = np.empty((dcap, n))
    d_F = np.empty((dcap, _NI, n))
    k = 0
    # the current step's interpolant, as a one-segment dense solution
    s_bp = np.empty(2)
    s_t = np.empty(1)
    s_h = np.empty(1)
    s_y = np.empty((1, n))
    s_F = np.empty((1, _NI, n))
    F_step = s_F[0]
    y_ev = np.empty(n)

    t = t0
    status = 2  # running
    event = -1
    nsteps = 0
    while status == 2:
        # ---- one accepted step (RungeKutta._step_impl)
        min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
        if h_abs > max_step:
            h_abs = max_step
        elif h_abs < min_step:
            h_abs = min_step
        rejected = False
        failed = False
        h = 0.0
        t_new = t
        while True:
            if h_abs < min_step:
                failed = True
                break
            t_new = t + h_abs
            if t_new - t_bound > 0.0:
                t_new = t_bound
            h = t_new - t
            h_abs = abs(h)
            for i in range(n):
                K[0, i] = f[i]
            _rk_step(kind, p, t, y, h, K, work, y_new)
            nfev += _NS
            err = _error_norm(K, h, y, y_new, rtol, atol)
            if err < 1.0:
                if err == 0.0:
                    factor = _MAX_FACTOR
                else:
                    factor = min(_MAX_FACTOR, _SAFETY * err**_ERROR_EXPONENT)
                if rejected:
                    factor = min(1.0, factor)
                h_abs *= factor
                break
            factor = _SAFETY * err**_ERROR_EXPONENT
            if not factor > _MIN_FACTOR:  # also a NaN error: shrink (Python's max(0.2, nan))
                factor = _MIN_FACTOR
            h_abs *= factor
            rejected = True
        if failed:
            status = STATUS_FAILED
            break
        nsteps += 1
        t_old = t
        y_old = y.copy()
        t = t_new
        for i in range(n):
            y[i] = y_new[i]
            f[i] = K[_NS, i]
        if t - t_bound >= 0.0:
            status = 0
        # ---- dense output of this step
        have_F = False
        if dense:
            nfev += _dense_coefficients(kind, p, t_old, h, y_old, y, f, K, work, F_step)
            have_F = True
        # ---- events (find_active_events, handle_events: every guard terminal)
        guards(gset, t, y, p, g_new)
        t_end = t
        for e in range(ng):
            d = guard_direction(gset, e)
            up = g[e] <= 0.0 and g_new[e] >= 0.0
            down = g[e] >= 0.0 and g_new[e] <= 0.0
            if (up and d > 0) or (down and d < 0):
                if not have_F:
                    nfev += _dense_coefficients(kind, p, t_old, h, y_old, y, f, K, work, F_step)
                    have_F = True
                s_bp[0] = t_old
                s_bp[1] = t
                s_t[0] = t_old
                s_h[0] = h
                s_y[0] = y_old
                root, _ = brentq_guard(
                    gset, e, p, s_bp, s_t, s_h, s_y, s_F, t_old, t, 4.0 * _EPS, 4.0 * _EPS
                )
                if event < 0 or root < t_end:
                    event = e
                    t_end = root
        if event >= 0:
            status = 1
            _interp(t_old, h, y_old, F_step, t_end, y_ev)
        for e in range(ng):
            g[e] = g_new[e]
        # ---- store (solve_ivp: an end equal to the last stored time replaces nothing)
        if m >= ts.shape[0]:
            ts = _grow(ts, 2 * ts.shape[0])
            ys = _grow(ys, 2 * ys.shape[0])
        if dense and k >= d_t.shape[0]:
            d_t = _grow(d_t, 2 * d_t.shape[0])
            d_h = _grow(d_h, 2 * d_h.shape[0])
            d_y = _grow(d_y, 2 * d_y.shape[0])
            d_F = _grow(d_F, 2 * d_F.shape[0])
        if m > 1 and ts[m - 1] == t_end:
            pass  # solve_ivp drops a repeated time and its interpolant
        else:
            ts[m] = t_end
            if event >= 0:
                ys[m] = y_ev
            else:
                ys[m] = y
            m += 1
            if dense:
                d_t[k] = t_old
                d_h[k] = h
                d_y[k] = y_old
                d_F[k] = F_step
                k += 1
    return status, event, ts[:m], ys[:m], d_t[:k], d_h[:k], d_y[:k], d_F[:k], nfev, nsteps


@_jit
def _segment(bp, nseg, t):
    # OdeSolution: ind = searchsorted(ts, t, side="left"); segment = min(max(ind - 1, 0), n - 1)
    ind = np.searchsorted(bp, t)
    seg = ind - 1
    if seg < 0:
        seg = 0
    if seg > nseg - 1:
        seg = nseg - 1
    return seg


@_jit
def dense_eval(bp, d_t, d_h, d_y, d_F, t, out):
    """The dense solution at scalar ``t``: breakpoints ``bp`` (k + 1,) and k interpolants."""
    s = _segment(bp, d_t.shape[0], t)
    _interp(d_t[s], d_h[s], d_y[s], d_F[s], t, out)


@_jit
def dense_eval_many(bp, d_t, d_h, d_y, d_F, t):
    """The dense solution at each time of ``t`` (m,); returns (n, m)."""
    n = d_y.shape[1]
    out = np.empty((n, t.shape[0]))
    tmp = np.empty(n)
    for j in range(t.shape[0]):
        dense_eval(bp, d_t, d_h, d_y, d_F, t[j], tmp)
        out[:, j] = tmp
    return out


@_jit
def _guard_on_dense(gset, which, p, bp, d_t, d_h, d_y, d_F, t, work):
    dense_eval(bp, d_t, d_h, d_y, d_F, t, work)
    return guard_value(gset, which, t, work, p)


@_jit
def brentq_guard(gset, which, p, bp, d_t, d_h, d_y, d_F, xa, xb, xtol, rtol):
    """Root of guard ``which`` of ``gset`` along the dense solution on [xa, xb] by Brent's
    method: scipy's ``brentq`` (scipy/optimize/Zeros/brentq.c, at most 100 iterations) ported.

    solve_ivp locates events with ``xtol = rtol = 4 eps`` on the step's interpolant.  Returns
    ``(root, ok)``; ``ok`` is False when the guard has the same sign at both ends (scipy raises
    ValueError: here the guard's sign at the end of the interpolant differs by round-off from
    its sign at the step's end point, so the crossing is at ``xb``) or after 100 iterations.
    """
    work = np.empty(d_y.shape[1])
    xpre, xcur = xa, xb
    xblk = 0.0
    fblk = 0.0
    spre = 0.0
    scur = 0.0
    fpre = _guard_on_dense(gset, which, p, bp, d_t, d_h, d_y, d_F, xpre, work)
    fcur = _guard_on_dense(gset, which, p, bp, d_t, d_h, d_y, d_F, xcur, work)
    if fpre == 0.0:
        return xpre, True
    if fcur == 0.0:
        return xcur, True
    if (fpre < 0.0) == (fcur < 0.0):
        return xb, False
    for _ in range(100):
        if fpre != 0.0 and fcur != 0.0 and ((fpre < 0.0) != (fcur < 0.0)):
            xblk = xpre
            fblk = fpre
            spre = scur = xcur - xpre
        if abs(fblk) < abs(fcur):
            xpre = xcur
            xcur = xblk
            xblk = xpre
            fpre = fcur
            fcur = fblk
            fblk = fpre
        delta = (xtol + rtol * abs(xcur)) / 2.0
        sbis = (xblk - xcur) / 2.0
        if fcur == 0.0 or abs(sbis) < delta:
            return xcur, True
        if abs(spre) > delta and abs(fcur) < abs(fpre):
            if xpre == xblk:
                stry = -fcur * (xcur - xpre) / (fcur - fpre)  # secant
            else:  # inverse quadratic interpolation
                dpre = (fpre - fcur) / (xpre - xcur)
                dblk = (fblk - fcur) / (xblk - xcur)
                stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre))
            if 2.0 * abs(stry) < min(abs(spre), 3.0 * abs(sbis) - delta):
                spre = scur
                scur = stry
            else:
                spre = sbis
                scur = sbis
        else:
            spre = sbis
            scur = sbis
        xpre = xcur
        fpre = fcur
        if abs(scur) > delta:
            xcur += scur
        else:
            xcur += delta if sbis > 0 else -delta
        fcur = _guard_on_dense(gset, which, p, bp, d_t, d_h, d_y, d_F, xcur, work)
    return xcur, False


def _integrator(phase_rhs, name: str, guard_kernels=None):
    """:func:`_dop853` and its steps compiled on the right-hand side ``phase_rhs`` (and, given
    ``guard_kernels = (guard_value, guards)``, on those guard kernels)."""
    steps = {
        fn.__name__: compile_same(fn, name, _jit, rhs=phase_rhs)
        for fn in (_initial_step, _rk_step, _dense_coefficients)
    }
    if guard_kernels is not None:
        value, every = guard_kernels
        on_dense = compile_same(_guard_on_dense.py_func, name, _jit, guard_value=value)
        root = compile_same(brentq_guard.py_func, name, _jit, _guard_on_dense=on_dense)
        steps.update(guards=every, brentq_guard=root)
    return compile_same(_dop853, name, _jit, rhs=phase_rhs, **steps)


dop853_paper = _integrator(RHS_PAPER, "paper", (guard_value_paper, guards_paper))
"""The integrator of the stance and of the cubic flight without a hold (FLIGHT_CUBIC)."""
dop853_general = _integrator(RHS_GENERAL, "general")
"""The integrator of a flight on any profile (FLIGHT; and of the stance, unused)."""


def dop853(kind, gset, p, t0, y0, t_bound, rtol, atol, max_step, dense):
    """Integrate phase ``kind`` from (t0, y0) toward ``t_bound`` until a guard of ``gset``
    fires: ``kind`` STANCE or FLIGHT_CUBIC on :data:`dop853_paper`, FLIGHT on
    :data:`dop853_general` (compiled callers call those two directly).

    Returns ``(status, event, ts, ys, t_old, h, y_old, F, nfev, nsteps)``:

    * ``status``: 0 reached ``t_bound``, 1 a terminal event, -1 step size underflow;
    * ``event``: index of the guard that fired (-1 none);
    * ``ts`` (m,), ``ys`` (m, n): the start, the end of each accepted step, and the event
      instant last (state from the interpolant), as solve_ivp's ``t`` and ``y.T``;
    * ``t_old``, ``h``, ``y_old`` (k, n), ``F`` (k, 7, n): the interpolant of each step (every
      step with ``dense``, otherwise none), as Dop853DenseOutput;
    * ``nfev`` right-hand side evaluations, ``nsteps`` accepted steps.
    """
    integrator = dop853_general if kind == FLIGHT else dop853_paper
    return integrator(kind, gset, p, t0, y0, t_bound, rtol, atol, max_step, dense)
