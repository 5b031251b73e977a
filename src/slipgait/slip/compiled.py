r"""The fast engine of SLIP running: a Dormand-Prince 5(4) stance integrator with event location,
the flight to touchdown and the apex return, compiled with numba.

Kernels, in the order they call each other::

    _apex_return_batch -> _apex_return -> _cycle -> _touchdown (flight, closed form / Newton)
                                                 -> _stance -> _dp5_step -> _deriv
                                                            -> _err_norm, _guard, _crossed
                                                            -> _locate (Illinois on the step size)

One formula each, compiled as it is rather than copied: the stance dynamics
(:func:`slipgait.slip.model.polar_acceleration`, eqs. 14-15, and the spring forces), the guards
(:mod:`slipgait.slip.hybrid`) and the leg policies' angles (:mod:`slipgait.slip.policies`).
:class:`FastEngine` is the Python side: it packs a (SLIP, policy, options) triple into the
kernels' arguments once and unpacks their output into :class:`~slipgait.slip.results.Cycle` and
:class:`~slipgait.slip.results.StanceRecord`.

Why a hand-written integrator: no compiled ODE integrator with event location installs from
PyPI without a C toolchain (numbalsoda wraps LSODA without events; numbakit-ode has no event
location), and one SLIP stance is a smooth 4-state ODE over half a leg-spring period, for which
an adaptive explicit Runge-Kutta pair is the textbook choice.  Events are located to round-off:
after an accepted step ``y(t) -> y(t + h)`` in which a guard changed sign, the root of
``tau -> guard(step(y(t), tau))`` on ``[0, h]`` is found by the Illinois method, where
``step(y, tau)`` is one Runge-Kutta step of size ``tau`` from the accepted state (a 5th-order
accurate state at every trial ``tau``, so event location adds no interpolation error).

The numba cache.  The kernels use ``cache=True``, but numba checks only the source file of each
compiled function, while these kernels inline functions of ``slip/model.py``,
``slip/hybrid.py`` and ``slip/policies.py`` and compile in constants of ``slip/results.py``.  So
on import the cached kernels of this module are dropped when any of those files (or numba) has
changed since they were cached (:func:`_refresh_cache`, as :mod:`slipgait.fast` does for the
hop's kernels).
"""

from __future__ import annotations

import math
from pathlib import Path

import numba
import numpy as np

from slipgait.errors import ConfigError
from slipgait.runtime import jit, refresh_kernel_cache
from slipgait.slip.hybrid import (
    STANCE_GUARDS,
    ground_guard,
    reversal_guard,
    stance_time_scale,
    takeoff_guard,
)
from slipgait.slip.model import (
    LinearSpring,
    PolynomialSpring,
    Slip,
    linear_spring_force,
    polar_acceleration,
    polynomial_spring_force,
)
from slipgait.slip.options import SlipToolkitOptions
from slipgait.slip.policies import LegPolicy, raibert_angle, retraction_angle
from slipgait.slip.results import (
    BODY_HITS_GROUND,
    INTEGRATION_FAILED,
    LEG_ANGLE_OUT_OF_RANGE,
    NO_APEX,
    NO_STANCE,
    NO_TAKEOFF,
    NO_TOUCHDOWN,
    OK,
    VELOCITY_REVERSED,
    Cycle,
    StanceRecord,
    status_code,
)

__all__ = ["FastEngine"]

_HERE = Path(__file__).resolve().parent
#: The files whose code or constants the kernels below compile in.
_SOURCES = (
    _HERE / "compiled.py",
    _HERE / "model.py",
    _HERE / "hybrid.py",
    _HERE / "policies.py",
    _HERE / "results.py",
)


def _refresh_cache() -> None:
    """Delete this module's numba cache files if a source they depend on has changed."""
    refresh_kernel_cache(
        _SOURCES, _HERE / "__pycache__", "slip-kernels.stamp", ("compiled",), numba.__version__
    )


_refresh_cache()

_jit = jit(nogil=True)
_accel = _jit(polar_acceleration)
_linear_force = _jit(linear_spring_force)
_polynomial_force = _jit(polynomial_spring_force)
_takeoff_guard = _jit(takeoff_guard)
_ground_guard = _jit(ground_guard)
_reversal_guard = _jit(reversal_guard)
_retraction_angle = _jit(retraction_angle)
_raibert_angle = _jit(raibert_angle)

#: Per guard index ``which`` (the order of hybrid.STANCE_GUARDS): its direction, and the
#: status that its crossing ends the stance with.
_DIRECTION = tuple(g.direction for g in STANCE_GUARDS)
_GUARD_STATUS = tuple(OK if g.name == "takeoff" else status_code(g.name) for g in STANCE_GUARDS)

_SPRING_LINEAR = 0
_SPRING_POLYNOMIAL = 1

# Dormand-Prince 5(4) (Hairer, Norsett, Wanner, Solving ODEs I, table 5.2)
_C2, _C3, _C4, _C5 = 1 / 5, 3 / 10, 4 / 5, 8 / 9
_A21 = 1 / 5
_A31, _A32 = 3 / 40, 9 / 40
_A41, _A42, _A43 = 44 / 45, -56 / 15, 32 / 9
_A51, _A52, _A53, _A54 = 19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729
_A61, _A62, _A63, _A64, _A65 = 9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656
_B1, _B3, _B4, _B5, _B6 = 35 / 384, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84
_E1, _E3, _E4, _E5, _E6, _E7 = (
    71 / 57600,
    -71 / 16695,
    71 / 1920,
    -17253 / 339200,
    22 / 525,
    -1 / 40,
)


@_jit
def _deriv(s, g, m, spring_code, sp, out):
    r = s[0]
    if spring_code == _SPRING_LINEAR:
        f = _linear_force(r, sp[0], sp[1])
    else:
        f = _polynomial_force(r, sp[0], sp[1:])
    ddr, ddphi = _accel(r, s[1], s[2], s[3], g, f / m)
    out[0] = s[2]
    out[1] = s[3]
    out[2] = ddr
    out[3] = ddphi


@_jit
def _dp5_step(y, h, K, tmp, ynew, g, m, spring_code, sp):
    """One DP5 step of size h from y with K[0] = f(y); fills K[1..6] (K[6] = f(ynew))."""
    for i in range(4):
        tmp[i] = y[i] + h * _A21 * K[0, i]
    _deriv(tmp, g, m, spring_code, sp, K[1])
    for i in range(4):
        tmp[i] = y[i] + h * (_A31 * K[0, i] + _A32 * K[1, i])
    _deriv(tmp, g, m, spring_code, sp, K[2])
    for i in range(4):
        tmp[i] = y[i] + h * (_A41 * K[0, i] + _A42 * K[1, i] + _A43 * K[2, i])
    _deriv(tmp, g, m, spring_code, sp, K[3])
    for i in range(4):
        tmp[i] = y[i] + h * (_A51 * K[0, i] + _A52 * K[1, i] + _A53 * K[2, i] + _A54 * K[3, i])
    _deriv(tmp, g, m, spring_code, sp, K[4])
    for i in range(4):
        tmp[i] = y[i] + h * (
            _A61 * K[0, i] + _A62 * K[1, i] + _A63 * K[2, i] + _A64 * K[3, i] + _A65 * K[4, i]
        )
    _deriv(tmp, g, m, spring_code, sp, K[5])
    for i in range(4):
        ynew[i] = y[i] + h * (
            _B1 * K[0, i] + _B3 * K[2, i] + _B4 * K[3, i] + _B5 * K[4, i] + _B6 * K[5, i]
        )
    _deriv(ynew, g, m, spring_code, sp, K[6])


@_jit
def _err_norm(y, ynew, h, K, rtol, atol):
    acc = 0.0
    for i in range(4):
        e = h * (
            _E1 * K[0, i]
            + _E3 * K[2, i]
            + _E4 * K[3, i]
            + _E5 * K[4, i]
            + _E6 * K[5, i]
            + _E7 * K[6, i]
        )
        sc = atol + rtol * max(abs(y[i]), abs(ynew[i]))
        acc += (e / sc) ** 2
    return math.sqrt(acc / 4.0)


@_jit
def _guard(which, s, r0):
    """Guard ``which`` (0 takeoff, 1 body_hits_ground, 2 velocity_reversed: the order of
    hybrid.STANCE_GUARDS) at the polar state s."""
    if which == 0:
        return _takeoff_guard(s[0], r0)
    if which == 1:
        return _ground_guard(s[0], s[1])
    return _reversal_guard(s[0], s[1], s[2], s[3])


@_jit
def _crossed(which, g0, g1):
    # upward (takeoff) strictly from below: at touchdown r = r0 with r' < 0, so the takeoff
    # guard starts at exactly 0 and must not fire; downward (ground, reversal) strictly below 0
    if _DIRECTION[which] > 0.0:
        return g0 < 0.0 and g1 >= 0.0
    return g0 >= 0.0 and g1 < 0.0


@_jit
def _locate(which, y, h, g0, g1, K, tmp, ynew, g, m, spring_code, sp, r0):
    """Root tau in [0, h] of guard(step(y, tau)) by the Illinois method; leaves the event
    state in ynew and returns (tau, number of steps taken)."""
    a, b = 0.0, h
    fa, fb = g0, g1
    side = 0
    tau = b
    n = 0
    for _ in range(100):
        if fb == fa:
            break
        tau = (a * fb - b * fa) / (fb - fa)
        if not (a < tau < b):
            tau = 0.5 * (a + b)
        _dp5_step(y, tau, K, tmp, ynew, g, m, spring_code, sp)
        n += 1
        ft = _guard(which, ynew, r0)
        if ft == 0.0:
            return tau, n
        if (ft > 0.0) == (fb > 0.0):
            b, fb = tau, ft
            if side == 1:
                fa *= 0.5
            side = 1
        else:
            a, fa = tau, ft
            if side == -1:
                fb *= 0.5
            side = -1
        if b - a <= 4e-16 * h or abs(ft) < 1e-15:
            return tau, n  # ynew holds step(y, tau)
    _dp5_step(y, tau, K, tmp, ynew, g, m, spring_code, sp)
    return tau, n + 1


@_jit
def _stance(y0, g, m, spring_code, sp, r0, rtol, atol, h_max, t_max, max_steps, rec):
    """Integrate a stance from y0 (polar) to the first event.

    Returns (status, which guard (0 takeoff, 1 ground, 2 reversal, -1 none), t_end, y_end,
    accepted steps, function evaluations, recorded rows).  ``rec`` (rows t, r, phi, r', phi')
    receives the start, each accepted step and the end, as far as it has rows.
    """
    K = np.empty((7, 4))
    tmp = np.empty(4)
    ynew = np.empty(4)
    y = y0.copy()
    _deriv(y, g, m, spring_code, sp, K[0])
    nfev = 1
    nrec = 0
    if rec.shape[0] > 0:
        rec[0, 0] = 0.0
        rec[0, 1:] = y
        nrec = 1
    gvals = np.empty(3)
    for w in range(3):
        gvals[w] = _guard(w, y, r0)
    t = 0.0
    h = 0.01 * h_max
    steps = 0
    rejected_last = False
    while True:
        if t + h > t_max:
            h = t_max - t
        _dp5_step(y, h, K, tmp, ynew, g, m, spring_code, sp)
        nfev += 6
        err = _err_norm(y, ynew, h, K, rtol, atol)
        if err <= 1.0:
            # accepted: did a guard change sign on this step?
            best_w = -1
            best_tau = h
            for w in range(3):
                g1 = _guard(w, ynew, r0)
                if _crossed(w, gvals[w], g1):
                    # locate each crossing from the accepted start y (K[0] = f(y) unchanged)
                    tau, n = _locate(w, y, h, gvals[w], g1, K, tmp, ynew, g, m, spring_code, sp, r0)
                    nfev += 6 * n
                    if best_w < 0 or tau < best_tau:
                        best_w = w
                        best_tau = tau
                    # restore ynew for the next guard check
                    _dp5_step(y, h, K, tmp, ynew, g, m, spring_code, sp)
                    nfev += 6
            if best_w >= 0:
                _dp5_step(y, best_tau, K, tmp, ynew, g, m, spring_code, sp)
                nfev += 6
                if nrec < rec.shape[0]:
                    rec[nrec, 0] = t + best_tau
                    rec[nrec, 1:] = ynew
                    nrec += 1
                status = _GUARD_STATUS[best_w]
                return status, best_w, t + best_tau, ynew.copy(), steps + 1, nfev, nrec
            t += h
            for i in range(4):
                y[i] = ynew[i]
                K[0, i] = K[6, i]
            for w in range(3):
                gvals[w] = _guard(w, y, r0)
            steps += 1
            if nrec < rec.shape[0]:
                rec[nrec, 0] = t
                rec[nrec, 1:] = y
                nrec += 1
            if t >= t_max:
                return NO_TAKEOFF, -1, t, y.copy(), steps, nfev, nrec
            fac = 10.0 if err == 0.0 else min(10.0, 0.9 * err**-0.2)
            if rejected_last:
                fac = min(fac, 1.0)
            rejected_last = False
            h = min(h * fac, h_max)
        else:
            h *= max(0.2, 0.9 * err**-0.2)
            rejected_last = True
        if h < 1e-14 * max(t, 1e-3) or steps >= max_steps:
            return INTEGRATION_FAILED, -1, t, y.copy(), steps, nfev, nrec


@_jit
def _policy_angle(code, p0, p1, p2, time_since_apex, vx, l0):
    """Attack angle of the policy with ``code`` and parameters (p0, p1, p2) (its
    ``parameters()``): 0 FixedAngle, 1 SwingRetraction, 2 RaibertPlacement."""
    if code == 0:
        return p0
    if code == 1:
        return _retraction_angle(p0, p1, time_since_apex)
    return _raibert_angle(p0, p1, p2, vx, l0)


@_jit
def _foot_height(y0, vy0, g, tau, tau_apex, code, p0, p1, p2, vx, l0):
    a = _policy_angle(code, p0, p1, p2, tau - tau_apex, vx, l0)
    return y0 + vy0 * tau - 0.5 * g * tau * tau - l0 * math.sin(a), a


@_jit
def _touchdown(y0, vx, vy0, g, code, p0, p1, p2, l0):
    """Flight from (y0, vx, vy0) to touchdown.  Returns (status, tau_apex, tau_td, alpha_td)."""
    tau_apex = vy0 / g
    y_apex = y0 + 0.5 * vy0 * vy0 / g
    s = max(tau_apex, 0.0)
    h_s, a_s = _foot_height(y0, vy0, g, s, tau_apex, code, p0, p1, p2, vx, l0)
    if not (0.0 < a_s < math.pi):
        return LEG_ANGLE_OUT_OF_RANGE, tau_apex, s, a_s
    if h_s <= 0.0:
        return NO_TOUCHDOWN, tau_apex, s, a_s
    if code != 1 or p1 == 0.0:
        # constant angle: y_apex - g (tau - tau_apex)^2 / 2 = l0 sin(alpha)
        tau = tau_apex + math.sqrt(2.0 * (y_apex - l0 * math.sin(a_s)) / g)
        return OK, tau_apex, tau, a_s
    # retraction: first downward crossing of the foot height after the apex (scan, then refine)
    tau_ground = tau_apex + math.sqrt(2.0 * y_apex / g)
    n = 64
    lo = s
    hi = s
    found = False
    for i in range(1, n + 1):
        hi = s + (tau_ground - s) * i / n
        h_hi, a_hi = _foot_height(y0, vy0, g, hi, tau_apex, code, p0, p1, p2, vx, l0)
        if h_hi <= 0.0:
            found = True
            break
        lo = hi
    if not found:
        return LEG_ANGLE_OUT_OF_RANGE, tau_apex, hi, a_hi
    tau = hi
    for _ in range(200):
        # Newton on the foot height, bisection when it leaves the bracket
        h_t, a_t = _foot_height(y0, vy0, g, tau, tau_apex, code, p0, p1, p2, vx, l0)
        if h_t == 0.0:
            break
        if h_t > 0.0:
            lo = tau
        else:
            hi = tau
        dh = vy0 - g * tau - l0 * math.cos(a_t) * p1
        nxt = tau - h_t / dh if dh != 0.0 else 0.5 * (lo + hi)
        if not (lo < nxt < hi):
            nxt = 0.5 * (lo + hi)
        if abs(nxt - tau) <= 1e-16 * max(1.0, tau) or hi - lo <= 1e-16:
            tau = nxt
            break
        tau = nxt
    a_td = _policy_angle(code, p0, p1, p2, tau - tau_apex, vx, l0)
    if not (0.0 < a_td < math.pi):
        return LEG_ANGLE_OUT_OF_RANGE, tau_apex, tau, a_td
    return OK, tau_apex, tau, a_td


@_jit
def _cycle(
    y0, vx0, vy0, g, m, spring_code, sp, r0, code, pp, rtol, atol, h_max, t_max, max_steps, rec, out
):
    """Flight from (y0, vx0, vy0) -> touchdown -> stance -> takeoff.  Fills ``out``:

    0 status, 1 tau_apex, 2 tau_td, 3 alpha_td, 4 vy_td, 5 stance duration,
    6..9 polar state at the end of stance, 10 accepted steps, 11 nfev, 12 recorded rows,
    13 guard value at the stance event.
    """
    status, tau_apex, tau_td, a_td = _touchdown(y0, vx0, vy0, g, code, pp[0], pp[1], pp[2], r0)
    out[0] = status
    out[1] = tau_apex
    out[2] = tau_td
    out[3] = a_td
    vy_td = vy0 - g * tau_td
    out[4] = vy_td
    if status != OK:
        return
    phi = a_td - 0.5 * math.pi
    sphi = math.sin(phi)
    cphi = math.cos(phi)
    s0 = np.empty(4)
    s0[0] = r0
    s0[1] = phi
    s0[2] = vx0 * sphi + vy_td * cphi
    s0[3] = (vx0 * cphi - vy_td * sphi) / r0
    if s0[2] >= 0.0:
        out[0] = NO_STANCE
        out[5] = 0.0
        out[6:10] = s0
        return
    status, which, t_end, s1, steps, nfev, nrec = _stance(
        s0, g, m, spring_code, sp, r0, rtol, atol, h_max, t_max, max_steps, rec
    )
    out[0] = status
    out[5] = t_end
    out[6:10] = s1
    out[10] = steps
    out[11] = nfev
    out[12] = nrec
    out[13] = _guard(which, s1, r0) if which >= 0 else math.nan


@_jit
def _apex_return(
    y, vx, g, m, spring_code, sp, r0, code, pp, rtol, atol, h_max, t_max, max_steps, rec, out
):
    """Apex (y, vx) -> next apex.  Returns (status, y_next, vx_next); ``out`` as _cycle."""
    _cycle(
        y,
        vx,
        0.0,
        g,
        m,
        spring_code,
        sp,
        r0,
        code,
        pp,
        rtol,
        atol,
        h_max,
        t_max,
        max_steps,
        rec,
        out,
    )
    status = int(out[0])
    if status != OK:
        return status, math.nan, math.nan
    r, phi, dr, dphi = out[6], out[7], out[8], out[9]
    vx1 = dr * math.sin(phi) + r * dphi * math.cos(phi)
    vy1 = dr * math.cos(phi) - r * dphi * math.sin(phi)
    y1 = r * math.cos(phi)
    if vy1 <= 0.0:
        return NO_APEX, math.nan, math.nan
    return OK, y1 + 0.5 * vy1 * vy1 / g, vx1


@_jit
def _apex_return_batch(
    heights,
    speeds,
    g,
    m,
    spring_code,
    sp,
    r0,
    code,
    pp,
    rtol,
    atol,
    h_max,
    t_max,
    max_steps,
    status,
    y_next,
    vx_next,
):
    rec = np.empty((0, 5))
    out = np.empty(14)
    for i in range(heights.shape[0]):
        s, a, b = _apex_return(
            heights[i],
            speeds[i],
            g,
            m,
            spring_code,
            sp,
            r0,
            code,
            pp,
            rtol,
            atol,
            h_max,
            t_max,
            max_steps,
            rec,
            out,
        )
        status[i] = s
        y_next[i] = a
        vx_next[i] = b


# =============================================================================================
# The engine: Python side
# =============================================================================================

_NO_REC = np.empty((0, 5))
_SPRINGS = (LinearSpring, PolynomialSpring)


class FastEngine:
    """The compiled engine for one (SLIP, leg policy, options): the kernels' arguments packed
    once, the kernels' output unpacked into the toolkit's result types.

    Parameters
    ----------
    slip : Slip
        With a :class:`~slipgait.slip.model.LinearSpring` or
        :class:`~slipgait.slip.model.PolynomialSpring` (else ConfigError
        ``slip_toolkit.engine``).
    policy : LegPolicy or None
        None for a stance alone (:meth:`stance`).
    options : SlipToolkitOptions
    require_gravity : bool
        ConfigError ``gravity`` unless g > 0 (a gait's flight is ballistic).
    """

    name = "fast"

    @staticmethod
    def supports(slip: Slip) -> bool:
        """Whether the kernels compile this SLIP's spring law (linear or polynomial)."""
        return isinstance(slip.spring, _SPRINGS)

    def __init__(
        self,
        slip: Slip,
        policy: LegPolicy | None,
        options: SlipToolkitOptions,
        *,
        require_gravity: bool = True,
    ) -> None:
        if isinstance(slip.spring, LinearSpring):
            spring_code = _SPRING_LINEAR
            sp = np.array([slip.spring.stiffness, slip.spring.rest_length])
        elif isinstance(slip.spring, PolynomialSpring):
            spring_code = _SPRING_POLYNOMIAL
            sp = np.array([slip.spring.rest_length, *slip.spring.coefficients])
        else:
            raise ConfigError(
                "slip_toolkit.engine",
                f"the fast engine supports LinearSpring and PolynomialSpring, not "
                f"{type(slip.spring).__name__}; use engine='reference' (or leave it unset)",
            )
        if require_gravity and slip.gravity <= 0:
            raise ConfigError("gravity", "a running gait needs gravity > 0 (flight is ballistic)")
        scale = stance_time_scale(slip)
        self.rtol, self.atol = options.tolerances("fast")
        self.h_max = float(options.h_max) if options.h_max is not None else scale / 16.0
        self.t_max = (
            float(options.max_stance_time) if options.max_stance_time is not None else 10.0 * scale
        )
        self.max_steps = int(options.max_steps)
        self.g = float(slip.gravity)
        self.r0 = float(slip.rest_length)
        #: (g, m, spring code, spring parameters, r0): the SLIP as the kernels take it
        self.slip_args = (self.g, float(slip.mass), spring_code, sp, self.r0)
        self.numerics = (self.rtol, self.atol, self.h_max, self.t_max, self.max_steps)
        self.policy_args = (
            None if policy is None else (int(policy.code), np.array(policy.parameters(), float))
        )

    def _gait_args(self) -> tuple:
        if self.policy_args is None:
            raise ConfigError("policy", "a gait needs a leg policy")
        return (*self.slip_args, *self.policy_args, *self.numerics)

    def stance(self, s0: np.ndarray) -> tuple[int, float, np.ndarray, StanceRecord]:
        """One stance from the polar state s0 to its first event: (status, duration s, final
        polar state, record)."""
        rec = np.empty((self.max_steps + 2, 5))
        status, _, t_end, s_end, n_acc, nfev, nrec = _stance(
            s0, *self.slip_args, *self.numerics, rec
        )
        record = StanceRecord(
            rec[:nrec, 0].copy(), rec[:nrec, 1:].copy(), 0.0, 0.0, self.name, n_acc, nfev
        )
        return status, t_end, s_end, record

    def cycle(self, y0: float, vx0: float, vy0: float, record: bool) -> Cycle:
        """Flight from (y0, vx0, vy0) -> touchdown -> stance -> takeoff; ``record`` keeps every
        accepted stance step."""
        rec = np.empty((self.max_steps + 2 if record else 0, 5))
        out = np.zeros(14)
        _cycle(y0, vx0, vy0, *self._gait_args(), rec, out)
        status = int(out[0])
        stance = None
        if status in (OK, BODY_HITS_GROUND, VELOCITY_REVERSED, NO_TAKEOFF, INTEGRATION_FAILED):
            rows = rec[: int(out[12])]
            stance = (rows[:, 0].copy(), rows[:, 1:].copy(), int(out[10]), int(out[11]), None)
        return Cycle(
            status=status,
            tau_apex=out[1],
            tau_td=out[2],
            alpha_td=out[3],
            vy_td=out[4],
            t_stance=out[5],
            polar_end=out[6:10].copy(),
            stance=stance,
        )

    def apex_step(self, height: float, speed: float) -> tuple[int, float, float]:
        """Apex (height m, speed m/s) -> (status, next apex height m, next speed m/s)."""
        status, y1, vx1 = _apex_return(height, speed, *self._gait_args(), _NO_REC, np.empty(14))
        return status, y1, vx1

    def apex_batch(
        self, heights: np.ndarray, speeds: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`apex_step` over arrays, in one compiled loop."""
        n = heights.size
        status = np.zeros(n, dtype=np.int64)
        y1 = np.full(n, math.nan)
        v1 = np.full(n, math.nan)
        _apex_return_batch(heights, speeds, *self._gait_args(), status, y1, v1)
        return status, y1, v1
