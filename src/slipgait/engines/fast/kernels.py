r"""Compiled kernels of the fast path: chain dynamics, synchronization controller, flight solve.

Two sets of kernels, checked against each other and against the reference in
``tests/test_fast.py``:

* **The reference functions themselves, compiled.**  :func:`compile_same` hands numba the code
  object of a module-level kernel of :mod:`slipgait.models.chain` or :mod:`slipgait.geometry`
  (``mass_matrix``, ``bias``, ``com``, ``com_jacobian``, ``com_drift``, ``flight_mass_matrix``,
  ``flight_bias``, ``polar_outputs``, ``polar_maps``), with the kernels it calls bound to their
  compiled versions: one formula, no copy.  The SLIP's stance acceleration is
  :func:`slipgait.slip.model.polar_acceleration` compiled as it is (as the SLIP toolkit does),
  with :func:`slipgait.slip.model.linear_spring_force` for the spring.
* **Scalar kernels of the hot path** (:func:`stance_control`, :func:`flight_solve`, the
  right-hand sides and the guards).  The numpy-style reference kernels compile, but each call
  allocates its small temporaries (``np.cos`` of a 3 x 3 outer difference, ``np.vstack``, LAPACK
  for a 3 x 3 and a 2 x 2 solve): measured on the machine of the README, one closed-loop stance
  right-hand side built from them takes 3.6 us, the scalar kernel 0.15 us (0.14 us once its
  divisions became multiplications by reciprocals), and the right-hand side is evaluated some
  2800 times per hop (``benchmarks/bench_speed.py --kernels``).  So the hot path spells the same
  equations out for the three-link chain (the synchronization controller needs exactly three
  links): ``cos(q_i - q_j) = c_i c_j + s_i s_j`` and ``sin(q_i - q_j) = s_i c_j - c_i s_j`` from
  one sine and cosine per angle, ``D^-1`` by an LDL^T factorisation (D is symmetric positive
  definite), the flight system of eqs. 8-10 by eliminating the two torques (the sum of the three
  angle rows) and the foot accelerations (the foot rows).  They agree with the reference kernels
  to round-off (tests: within 1e-12 relative; 5e-14 observed).

The parameter vector ``p`` and the state vectors follow the named layouts of
:mod:`slipgait.models.layout` (``P_*``, ``S_*``, ``F_*`` offsets; :func:`pack_parameters` is the
one packer), and the guards the table of :mod:`slipgait.hybrid.guards` (``guard_value`` evaluates
guard code ``GUARD_CODES[set, i]``; directions and counts come from the same table).
"""

from __future__ import annotations

import math
import types

import numpy as np

from slipgait.hybrid.guards import (
    FOOT_MIN_OFFSET,
    G_FLIGHT_BODY,
    G_FLIGHT_FOOT_MIN,
    G_FLIGHT_RATE,
    G_FLIGHT_TOUCHDOWN,
    G_STANCE_BODY,
    G_STANCE_RATE,
    G_STANCE_SINGULAR,
    G_STANCE_TAKEOFF,
    GS_PLAN_END,
    GS_STANCE,
    GS_TOUCHDOWN,
    GUARD_CODES,
    GUARD_COUNT,
    GUARD_DIRECTIONS,
)
from slipgait.models import chain as _chain
from slipgait.models import geometry
from slipgait.models.layout import (
    F_DQTOP,
    F_QTOP,
    F_VX,
    F_VY,
    F_X,
    F_Y,
    P_CMAT,
    P_EARLY,
    P_G,
    P_GROUND,
    P_HOLD,
    P_KD,
    P_KP,
    P_LATE,
    P_LEN,
    P_MAX_RATE,
    P_MTOT,
    P_PLAN,
    P_PLAN_DEGREE,
    P_PLAN_DURATION,
    P_PROFILE_KIND,
    P_R0,
    P_R0_SCALE,
    P_SING_TOL,
    P_SIZE,
    P_STIFF,
    P_TF_OFFSET,
    P_W,
    P_WINDOW,
    P_WINDOW_START,
    PLAN_COEFFS,
    S_DPHI,
    S_DQ,
    S_DR,
    S_PHI,
    S_Q,
    S_R,
)
from slipgait.runtime import jit
from slipgait.slip.model import linear_spring_force, polar_acceleration, stiffness_from

__all__ = [
    "compile_same",
    "pack_parameters",
    "pack_plan",
    "stance_control",
    "stance_conditioning",
    "flight_solve",
    "touchdown_polar",
    "rhs",
    "RHS_PAPER",
    "RHS_GENERAL",
    "guards",
    "guard_value",
    "guard_value_paper",
    "guards_paper",
    "n_guards",
    "guard_direction",
    "STANCE",
    "FLIGHT",
    "FLIGHT_CUBIC",
    "flight_kind",
    "flight_kind_of",
    "GUARDS_STANCE",
    "GUARDS_TOUCHDOWN",
    "GUARDS_PLAN_END",
    "FOOT_MIN_OFFSET",
]

_jit_like_reference = jit(nogil=True)
"""How the SLIP toolkit compiles the shared SLIP functions (numba's cache is per function, so
the same options keep one cache entry valid for both users)."""
_jit = jit(nogil=True, error_model="numpy")
"""The hot path: IEEE division (inf/NaN, as numpy) instead of Python's ZeroDivisionError."""


def compile_same(fn, variant: str = "", compiler=None, **resolved):
    """Compile the function ``fn`` itself with numba (``runtime.jit(nogil=True)``: cached).

    A copy of the function object shares ``fn``'s code; only the global names in ``resolved``
    (other kernels that ``fn`` calls) are bound to their compiled versions, so numba compiles
    exactly the reference formula.  ``variant`` names one of several copies of ``fn`` bound
    to different kernels (``fn.__qualname__ + "__" + variant``: numba keys its cache by the
    name, so each copy has its own); ``compiler`` replaces the jit decorator.  The cache lives
    beside ``fn``'s source file and is invalidated when that file changes.
    """
    glb = dict(fn.__globals__)
    glb.update(resolved)
    clone = types.FunctionType(fn.__code__, glb, fn.__name__, fn.__defaults__, fn.__closure__)
    clone.__qualname__ = fn.__qualname__ + (f"__{variant}" if variant else "")
    clone.__module__ = fn.__module__
    clone.__doc__ = fn.__doc__
    return (compiler or _jit_like_reference)(clone)


# ----------------------------------------------------------- the reference kernels, compiled
polar_outputs = compile_same(geometry.polar_outputs)
polar_maps = compile_same(geometry.polar_maps, polar_outputs=polar_outputs)
mass_matrix = compile_same(_chain.mass_matrix)
bias = compile_same(_chain.bias)
com = compile_same(_chain.com)
com_jacobian = compile_same(_chain.com_jacobian)
com_drift = compile_same(_chain.com_drift)
flight_mass_matrix = compile_same(
    _chain.flight_mass_matrix, mass_matrix=mass_matrix, com_jacobian=com_jacobian
)
flight_bias = compile_same(_chain.flight_bias, bias=bias, com_drift=com_drift)
slip_acceleration = _jit_like_reference(polar_acceleration)
spring_force = _jit_like_reference(linear_spring_force)

# ------------------------------------------------------------------- phases, guard sets
STANCE = 0
FLIGHT = 1
FLIGHT_CUBIC = 2
GUARDS_STANCE = GS_STANCE
GUARDS_TOUCHDOWN = GS_TOUCHDOWN
GUARDS_PLAN_END = GS_PLAN_END


_LAST_PACKED: tuple = (None, None)
"""(problem, its parameter vector without SLIP and plan): a hop packs the same problem four
times (SLIP start, stance, flight plan, flight), so the last one is kept (one tuple, replaced
whole, so that threads see either the old or the new pair)."""


def pack_parameters(problem, slip=None, plan=None) -> np.ndarray:
    """The parameter vector (layout ``slipgait.models.layout.PARAMS``) of ``problem`` (a
    HopProblem), with the SLIP's stiffness and rest length when ``slip`` is given (otherwise
    the stiffness of ``problem.stiffness_per_mass`` and rest length 0), and the flight
    profile's coefficients when ``plan`` (a CubicProfile) is given."""
    global _LAST_PACKED
    last_problem, last_p = _LAST_PACKED
    if last_problem is problem:  # frozen: the same object packs the same numbers
        p = last_p.copy()
    else:
        p = _pack_problem(problem)
        _LAST_PACKED = (problem, p.copy())
    if slip is not None:
        p[P_STIFF] = slip.spring.stiffness
        p[P_R0] = slip.rest_length
    if plan is not None:
        pack_plan(p, plan.coeffs, plan.duration)
        p[P_HOLD] = plan.hold
        pack_window(p, plan.window_start, plan.window_coeffs)
    return p


def _pack_problem(problem) -> np.ndarray:
    ch, opt = problem.chain, problem.options
    p = np.zeros(P_SIZE)
    p[P_CMAT : P_CMAT + 9] = ch.cmat.ravel()
    p[P_W : P_W + 3] = ch.w
    p[P_MTOT] = ch.total_mass
    p[P_G] = ch.gravity
    p[P_KP] = problem.gains.kp
    p[P_KD] = problem.gains.kd
    p[P_STIFF] = stiffness_from(problem.stiffness_per_mass, ch.total_mass)
    p[P_LEN : P_LEN + 3] = ch.length
    p[P_MAX_RATE] = opt.max_joint_rate
    p[P_SING_TOL] = opt.singular_tolerance
    p[P_PLAN_DEGREE] = 3.0
    prof = problem.profile
    p[P_PROFILE_KIND] = 0.0 if prof.resolved == "cubic" else 1.0
    p[P_EARLY : P_EARLY + 2] = prof.early
    p[P_LATE : P_LATE + 2] = prof.late
    p[P_TF_OFFSET] = problem.flight_time_offset
    p[P_GROUND] = problem.ground_height
    p[P_R0_SCALE] = problem.rest_length_scale
    p[P_HOLD] = prof.hold_time
    return p


def pack_plan(p: np.ndarray, coeffs: np.ndarray, duration: float) -> None:
    """Write the profile's power-basis coefficients (2, degree + 1) and its duration T_f (s)
    into ``p``."""
    coeffs = np.asarray(coeffs, dtype=float)
    degree = coeffs.shape[1] - 1
    if coeffs.shape[0] != 2 or degree > PLAN_COEFFS - 1:
        raise ValueError(f"expected (2, <= {PLAN_COEFFS}) plan coefficients, got {coeffs.shape}")
    block = np.zeros((2, PLAN_COEFFS))
    block[:, : degree + 1] = coeffs
    p[P_PLAN : P_PLAN + 2 * PLAN_COEFFS] = block.ravel()
    p[P_PLAN_DEGREE] = float(degree)
    p[P_PLAN_DURATION] = float(duration)


def pack_window(p: np.ndarray, start: float, coeffs) -> None:
    """Write a landing window's start (s; 0: none) and its polynomials in ``tau - start``
    (2, <= 8 coefficients) into ``p`` (:func:`slipgait.control.flight.landing_window_plan`)."""
    block = np.zeros((2, PLAN_COEFFS))
    if start > 0.0:
        coeffs = np.asarray(coeffs, dtype=float)
        block[:, : coeffs.shape[1]] = coeffs
    p[P_WINDOW_START] = float(start)
    p[P_WINDOW : P_WINDOW + 2 * PLAN_COEFFS] = block.ravel()


# ------------------------------------------------------------------------ scalar kernels
@_jit
def _ldl3(d00, d01, d02, d11, d12, d22):
    """LDL^T of the symmetric 3 x 3 matrix: (l10, l20, l21, 1/e0, 1/e1, 1/e2)."""
    e0 = d00
    l10 = d01 / e0
    l20 = d02 / e0
    e1 = d11 - l10 * d01
    l21 = (d12 - l20 * d01) / e1
    e2 = d22 - l20 * d02 - l21 * l21 * e1
    return l10, l20, l21, 1.0 / e0, 1.0 / e1, 1.0 / e2


@_jit
def _ldl3_solve(f, b0, b1, b2):
    l10, l20, l21, ie0, ie1, ie2 = f
    z0 = b0
    z1 = b1 - l10 * z0
    z2 = b2 - l20 * z0 - l21 * z1
    x2 = z2 * ie2
    x1 = z1 * ie1 - l21 * x2
    x0 = z0 * ie0 - l10 * x1 - l20 * x2
    return x0, x1, x2


@_jit
def _solve2(a00, a01, a10, a11, b0, b1):
    """2 x 2 solve with partial pivoting (as LAPACK's getrf/getrs)."""
    if abs(a00) >= abs(a10):
        m = a10 / a00
        u1 = (b1 - m * b0) / (a11 - m * a01)
        u0 = (b0 - a01 * u1) / a00
    else:
        m = a00 / a10
        u1 = (b0 - m * b1) / (a01 - m * a11)
        u0 = (b1 - a11 * u1) / a10
    return u0, u1


@_jit
def _chain_terms(p, q0, q1, q2, dq0, dq1, dq2):
    """Trigonometry, D(q), the bias H q' + G, the CoM and its Jacobian for three links.

    Returns (sin q, cos q, D entries, bias, c, J_c rows, J_c' q') as flat tuples.
    """
    s0, c0 = math.sin(q0), math.cos(q0)
    s1, c1 = math.sin(q1), math.cos(q1)
    s2, c2 = math.sin(q2), math.cos(q2)
    cos01 = c0 * c1 + s0 * s1
    sin01 = s0 * c1 - c0 * s1
    cos02 = c0 * c2 + s0 * s2
    sin02 = s0 * c2 - c0 * s2
    cos12 = c1 * c2 + s1 * s2
    sin12 = s1 * c2 - c1 * s2
    k00, k01, k02 = p[P_CMAT], p[P_CMAT + 1], p[P_CMAT + 2]
    k11, k12, k22 = p[P_CMAT + 4], p[P_CMAT + 5], p[P_CMAT + 8]
    w0, w1, w2 = p[P_W], p[P_W + 1], p[P_W + 2]
    mtot, g = p[P_MTOT], p[P_G]
    im = 1.0 / mtot
    # D_ij = c_ij cos(q_i - q_j)  (eq. 5)
    d01 = k01 * cos01
    d02 = k02 * cos02
    d12 = k12 * cos12
    # H q' + G: sum_j c_ij sin(q_i - q_j) q_j'^2 - g w_i sin q_i  (eq. 5)
    e0, e1, e2 = dq0 * dq0, dq1 * dq1, dq2 * dq2
    n0 = k01 * sin01 * e1 + k02 * sin02 * e2 - g * w0 * s0
    n1 = -k01 * sin01 * e0 + k12 * sin12 * e2 - g * w1 * s1
    n2 = -k02 * sin02 * e0 - k12 * sin12 * e1 - g * w2 * s2
    # CoM (eqs. 16-17), its Jacobian and J_c' q'
    cx = (w0 * s0 + w1 * s1 + w2 * s2) * im
    cy = (w0 * c0 + w1 * c1 + w2 * c2) * im
    jx0, jx1, jx2 = w0 * c0 * im, w1 * c1 * im, w2 * c2 * im
    jy0, jy1, jy2 = -w0 * s0 * im, -w1 * s1 * im, -w2 * s2 * im
    ax = -(w0 * s0 * e0 + w1 * s1 * e1 + w2 * s2 * e2) * im
    ay = -(w0 * c0 * e0 + w1 * c1 * e1 + w2 * c2 * e2) * im
    return (
        (s0, s1, s2, c0, c1, c2),
        (k00, d01, d02, k11, d12, k22),
        (n0, n1, n2),
        (cx, cy),
        (jx0, jx1, jx2, jy0, jy1, jy2),
        (ax, ay),
    )


@_jit
def _decoupling(fac, l00, l01, l10, l11, jc):
    """A = (d lambda/dq) D^-1 Mt (eq. 31), Mt = [[-1, 0], [1, -1], [0, 1]], from the LDL factor
    of D, Lam = d(rho, psi)/dc and J_c.  Returns ``(A as 4 entries, d rho/dq, d psi/dq,
    D^-1 Mt[:, 0], D^-1 Mt[:, 1])``; the controller and the conditioning guard share it."""
    jx0, jx1, jx2, jy0, jy1, jy2 = jc
    x0 = _ldl3_solve(fac, -1.0, 1.0, 0.0)
    x1 = _ldl3_solve(fac, 0.0, -1.0, 1.0)
    a0 = l00 * jx0 + l01 * jy0
    a1 = l00 * jx1 + l01 * jy1
    a2 = l00 * jx2 + l01 * jy2
    b0 = l10 * jx0 + l11 * jy0
    b1 = l10 * jx1 + l11 * jy1
    b2 = l10 * jx2 + l11 * jy2
    m00 = a0 * x0[0] + a1 * x0[1] + a2 * x0[2]
    m01 = a0 * x1[0] + a1 * x1[1] + a2 * x1[2]
    m10 = b0 * x0[0] + b1 * x0[1] + b2 * x0[2]
    m11 = b0 * x1[0] + b1 * x1[1] + b2 * x1[2]
    return (m00, m01, m10, m11), (a0, a1, a2), (b0, b1, b2), x0, x1


@_jit
def stance_control(p, q0, q1, q2, dq0, dq1, dq2, r, phi, dr, dphi):
    """Synchronization controller (eqs. 20-32) at one instant, scalar form.

    Same equations as :meth:`SynchronizationController.control
    <slipgait.control.sync.SynchronizationController.control>`: with ``lambda = (rho, psi)``,
    ``A = (d lambda/dq) D^-1 Mt``, ``f = (d lambda/dq) D^-1 (-N) + Lam J_c' q' + kappa`` and
    ``u = A^-1 ([r'', phi''] - Kd e' - Kp e - f)``.  Returns ``(ddq (3), u (2), A (2 x 2),
    (r'', phi''), (rho, psi, rho', psi'))`` as tuples.
    """
    _, dmat, nvec, c, jc, drift = _chain_terms(p, q0, q1, q2, dq0, dq1, dq2)
    cx, cy = c
    jx0, jx1, jx2, jy0, jy1, jy2 = jc
    dcx = jx0 * dq0 + jx1 * dq1 + jx2 * dq2
    dcy = jy0 * dq0 + jy1 * dq1 + jy2 * dq2
    # polar outputs and their second-order map (geometry.polar_maps, eqs. 18-19)
    rho2 = cx * cx + cy * cy
    rho = math.sqrt(rho2)
    ir = 1.0 / rho
    ir2 = 1.0 / rho2
    psi = math.atan2(cx, cy)
    drho = (cx * dcx + cy * dcy) * ir
    dpsi = (cy * dcx - cx * dcy) * ir2
    l00, l01 = cx * ir, cy * ir
    l10, l11 = cy * ir2, -cx * ir2
    kap0 = (dcx * dcx + dcy * dcy - drho * drho) * ir
    kap1 = -2.0 * drho * dpsi * ir
    # D^-1 [Mt, N], Mt = [[-1, 0], [1, -1], [0, 1]]
    fac = _ldl3(dmat[0], dmat[1], dmat[2], dmat[3], dmat[4], dmat[5])
    y0, y1, y2 = _ldl3_solve(fac, nvec[0], nvec[1], nvec[2])
    (m00, m01, m10, m11), (a0, a1, a2), (b0, b1, b2), x0, x1 = _decoupling(
        fac, l00, l01, l10, l11, jc
    )
    x00, x01, x02 = x0
    x10, x11, x12 = x1
    f0 = -(a0 * y0 + a1 * y1 + a2 * y2) + (l00 * drift[0] + l01 * drift[1]) + kap0
    f1 = -(b0 * y0 + b1 * y1 + b2 * y2) + (l10 * drift[0] + l11 * drift[1]) + kap1
    mtot = p[P_MTOT]
    ddr, ddphi = slip_acceleration(
        r, phi, dr, dphi, p[P_G], spring_force(r, p[P_STIFF], p[P_R0]) / mtot
    )
    kp, kd = p[P_KP], p[P_KD]
    v0 = ddr - kd * (drho - dr) - kp * (rho - r)
    v1 = ddphi - kd * (dpsi - dphi) - kp * (psi - phi)
    u0, u1 = _solve2(m00, m01, m10, m11, v0 - f0, v1 - f1)
    ddq = (x00 * u0 + x10 * u1 - y0, x01 * u0 + x11 * u1 - y1, x02 * u0 + x12 * u1 - y2)
    return ddq, (u0, u1), (m00, m01, m10, m11), (ddr, ddphi), (rho, psi, drho, dpsi)


@_jit
def stance_conditioning(p, q0, q1, q2):
    """sigma_min / sigma_max of A = g(q) Mt (eq. 33), as ``SynchronizationController
    .conditioning``; the singular values of the 2 x 2 matrix in closed form: with
    P = |(a00 + a11, a01 - a10)| and Q = |(a00 - a11, a01 + a10)|, sigma_max = (P + Q) / 2 and
    sigma_min = |det A| / sigma_max."""
    _, dmat, _, c, jc, _ = _chain_terms(p, q0, q1, q2, 0.0, 0.0, 0.0)
    cx, cy = c
    rho = math.hypot(cx, cy)
    rho2 = rho * rho
    l00, l01 = cx / rho, cy / rho
    l10, l11 = cy / rho2, -cx / rho2
    fac = _ldl3(dmat[0], dmat[1], dmat[2], dmat[3], dmat[4], dmat[5])
    (m00, m01, m10, m11), _, _, _, _ = _decoupling(fac, l00, l01, l10, l11, jc)
    smax = 0.5 * (math.hypot(m00 + m11, m01 - m10) + math.hypot(m00 - m11, m01 + m10))
    if smax == 0.0:
        return 0.0
    return abs(m00 * m11 - m01 * m10) / (smax * smax)


@_jit
def touchdown_polar(p, q0, q1, q2, dq0, dq1, dq2):
    """(rho, psi, rho', psi') of the CoM about the foot (eqs. 16-19): the SLIP's initial state."""
    _, _, _, c, jc, _ = _chain_terms(p, q0, q1, q2, dq0, dq1, dq2)
    cx, cy = c
    dcx = jc[0] * dq0 + jc[1] * dq1 + jc[2] * dq2
    dcy = jc[3] * dq0 + jc[4] * dq1 + jc[5] * dq2
    rho = math.hypot(cx, cy)
    psi = math.atan2(cx, cy)
    drho = (cx * dcx + cy * dcy) / rho
    dpsi = (cy * dcx - cx * dcy) / (rho * rho)
    return rho, psi, drho, dpsi


@_jit
def _cubic(p, a, tau):
    """(q, q', q'') of one prescribed joint on the paper's cubic whose coefficients start at
    p[a], in the arithmetic of CubicProfile.evaluate."""
    q = p[a] + tau * (p[a + 1] + tau * (p[a + 2] + tau * p[a + 3]))
    dq = p[a + 1] + tau * (2.0 * p[a + 2] + 3.0 * tau * p[a + 3])
    ddq = 2.0 * p[a + 2] + 6.0 * tau * p[a + 3]
    return q, dq, ddq


@_jit
def _polynomial(p, a, degree, tau):
    """(q, q', q'') of one prescribed joint whose power-basis coefficients start at p[a]."""
    if degree <= 3:
        return _cubic(p, a, tau)
    q = 0.0
    dq = 0.0
    ddq = 0.0
    for k in range(degree, -1, -1):  # Horner for the value and both derivatives
        ddq = ddq * tau + 2.0 * dq
        dq = dq * tau + q
        q = q * tau + p[a + k]
    return q, dq, ddq


@_jit
def plan_profile(p, tau):
    """(q, q', q'') of the two prescribed joints at ``tau`` (the flight profile, eq. 7; past
    T_f the hold of :class:`~slipgait.control.flight.PolynomialProfile`; from a landing window's
    start its second segment)."""
    degree = int(p[P_PLAN_DEGREE])
    hold = p[P_HOLD]
    tf = p[P_PLAN_DURATION]
    start = p[P_WINDOW_START]
    if start > 0.0 and tau >= start:  # the landing window's segment, in tau - start
        q0, dq0, ddq0 = _polynomial(p, P_WINDOW, PLAN_COEFFS - 1, tau - start)
        q1, dq1, ddq1 = _polynomial(p, P_WINDOW + PLAN_COEFFS, PLAN_COEFFS - 1, tau - start)
        return q0, q1, dq0, dq1, ddq0, ddq1
    if hold > 0.0 and tau > tf:
        q0, dq0, _ = _polynomial(p, P_PLAN, degree, tf)
        q1, dq1, _ = _polynomial(p, P_PLAN + PLAN_COEFFS, degree, tf)
        decay = math.exp(-(tau - tf) / hold)
        rise = hold * (1.0 - decay)
        return (
            q0 + dq0 * rise, q1 + dq1 * rise, dq0 * decay, dq1 * decay,
            -dq0 * decay / hold, -dq1 * decay / hold,
        )  # fmt: skip
    q0, dq0, ddq0 = _polynomial(p, P_PLAN, degree, tau)
    q1, dq1, ddq1 = _polynomial(p, P_PLAN + PLAN_COEFFS, degree, tau)
    return q0, q1, dq0, dq1, ddq0, ddq1


@_jit
def plan_profile_cubic(p, tau):
    """:func:`plan_profile` for the paper's cubic without a hold, in the arithmetic of its
    cubic branch (the flight phase ``FLIGHT_CUBIC``; see :func:`flight_kind`)."""
    q0, dq0, ddq0 = _cubic(p, P_PLAN, tau)
    q1, dq1, ddq1 = _cubic(p, P_PLAN + PLAN_COEFFS, tau)
    return q0, q1, dq0, dq1, ddq0, ddq1


def flight_kind_of(p):
    """The flight phase of the plan packed in ``p``: ``FLIGHT_CUBIC`` for the paper's cubic
    without a hold, ``FLIGHT`` (any degree, the hold) otherwise.  The stance and the cubic
    flight share one compiled integrator, a FLIGHT has its own
    (:mod:`~slipgait.engines.fast.integrate`): the general profile, compiled into the one
    right-hand side of every phase, made the cubic's flight ~12 % slower and the stance ~5 %
    (measured 2026-12-15, compiled DOP853 of one default hop) where it was never taken."""
    if p[P_PLAN_DEGREE] == 3.0 and p[P_HOLD] == 0.0 and p[P_WINDOW_START] == 0.0:
        return FLIGHT_CUBIC
    return FLIGHT


flight_kind = _jit(flight_kind_of)
""":func:`flight_kind_of` compiled (for the fused kernels; Python calls the function itself,
one compiled function fewer to load at a cold start)."""


@_jit
def flight_solve(p, tau, q3, dq3):
    r"""Flight accelerations and torques (eqs. 8-10), as :meth:`FlightDynamics.solve
    <slipgait.control.flight.FlightDynamics.solve>`; the foot state does not enter.

    The five equations ``[M[:, (q3, x_f, y_f)]  -B] z = -h - M[:, (q1, q2)] q_p''`` are solved
    by elimination: the sum of the three angle rows is free of the torques (``Mt`` has zero
    column sums), the two foot rows give ``a_f = (rhs_f - B[:, 2] q3'') / M``; one scalar
    equation (a Schur complement of the positive definite mass matrix) is left for q3''.
    Returns ``(q (3), q' (3), q'' (3), a_f (2), u (2))`` as tuples.
    """
    qp0, qp1, dqp0, dqp1, ddqp0, ddqp1 = plan_profile(p, tau)
    _, dmat, nvec, _, jc, drift = _chain_terms(p, qp0, qp1, q3, dqp0, dqp1, dq3)
    d00, d01, d02, d11, d12, d22 = dmat
    mtot = p[P_MTOT]
    # B = M J_c (rows x, y) and the foot bias M (J_c' q' + g e_y)  (eq. 8)
    bx0, bx1, bx2 = mtot * jc[0], mtot * jc[1], mtot * jc[2]
    by0, by1, by2 = mtot * jc[3], mtot * jc[4], mtot * jc[5]
    hx = mtot * drift[0]
    hy = mtot * drift[1] + mtot * p[P_G]
    r0 = -nvec[0] - (d00 * ddqp0 + d01 * ddqp1)
    r1 = -nvec[1] - (d01 * ddqp0 + d11 * ddqp1)
    r2 = -nvec[2] - (d02 * ddqp0 + d12 * ddqp1)
    r3 = -hx - (bx0 * ddqp0 + bx1 * ddqp1)
    r4 = -hy - (by0 * ddqp0 + by1 * ddqp1)
    sd = d02 + d12 + d22
    sbx = bx0 + bx1 + bx2
    sby = by0 + by1 + by2
    im = 1.0 / mtot
    ddq3 = (r0 + r1 + r2 - (sbx * r3 + sby * r4) * im) / (sd - (sbx * bx2 + sby * by2) * im)
    afx = (r3 - bx2 * ddq3) * im
    afy = (r4 - by2 * ddq3) * im
    u0 = r0 - d02 * ddq3 - bx0 * afx - by0 * afy
    u1 = d22 * ddq3 + bx2 * afx + by2 * afy - r2
    return (qp0, qp1, q3), (dqp0, dqp1, dq3), (ddqp0, ddqp1, ddq3), (afx, afy), (u0, u1)


def rhs(kind, t, y, p, out):
    """Right-hand side of phase ``kind`` (STANCE or a flight) into ``out``.

    Compiled twice (:data:`RHS_PAPER`, :data:`RHS_GENERAL`), each copy carrying one flight
    profile, so that each integrator carries only the equations it integrates."""
    if kind == STANCE:
        ddq, _, _, sacc, _ = stance_control(
            p, y[S_Q], y[S_Q + 1], y[S_Q + 2], y[S_DQ], y[S_DQ + 1], y[S_DQ + 2], y[S_R],
            y[S_PHI], y[S_DR], y[S_DPHI],
        )  # fmt: skip
        for i in range(3):
            out[S_Q + i] = y[S_DQ + i]
            out[S_DQ + i] = ddq[i]
        out[S_R] = y[S_DR]
        out[S_PHI] = y[S_DPHI]
        out[S_DR] = sacc[0]
        out[S_DPHI] = sacc[1]
    else:
        _, _, ddq, af, _ = flight_solve(p, t, y[F_QTOP], y[F_DQTOP])
        out[F_QTOP] = y[F_DQTOP]
        out[F_DQTOP] = ddq[2]
        out[F_X] = y[F_VX]
        out[F_Y] = y[F_VY]
        out[F_VX] = af[0]
        out[F_VY] = af[1]


flight_solve_cubic = compile_same(
    flight_solve.py_func, "cubic", _jit, plan_profile=plan_profile_cubic
)
"""flight_solve on :func:`plan_profile_cubic`."""
RHS_PAPER = compile_same(rhs, "paper", _jit, flight_solve=flight_solve_cubic)
"""The right-hand side of the stance and of the FLIGHT_CUBIC flight."""
RHS_GENERAL = compile_same(rhs, "general", _jit)
"""The right-hand side of the stance and of the FLIGHT flight (any profile, the hold)."""


@_jit
def lowest_joint(p, q0, q1, q2):
    """Height of the lowest joint (knee, hip, top of the torso) above the foot, m."""
    h1 = p[P_LEN] * math.cos(q0)
    h2 = h1 + p[P_LEN + 1] * math.cos(q1)
    h3 = h2 + p[P_LEN + 2] * math.cos(q2)
    return min(h1, h2, h3)


@_jit
def n_guards(gset):
    return GUARD_COUNT[gset]


@_jit
def guard_direction(gset, i):
    """Direction of guard ``i`` of set ``gset`` (+1 upward, -1 downward crossings)."""
    return GUARD_DIRECTIONS[gset, i]


@_jit
def guard_value(gset, i, t, y, p):
    """Value of guard ``i`` of set ``gset`` at (t, y); zero at its event (slipgait.hybrid
    .guards describes each)."""
    code = GUARD_CODES[gset, i]
    if code == G_STANCE_TAKEOFF:  # the spring back at rest length
        return y[S_R] - p[P_R0]
    if code == G_STANCE_SINGULAR:  # singular decoupling matrix (eq. 33)
        return stance_conditioning(p, y[S_Q], y[S_Q + 1], y[S_Q + 2]) - p[P_SING_TOL]
    if code == G_STANCE_RATE:  # diverging zero dynamics
        return p[P_MAX_RATE] - max(abs(y[S_DQ]), abs(y[S_DQ + 1]), abs(y[S_DQ + 2]))
    if code == G_STANCE_BODY:
        return lowest_joint(p, y[S_Q], y[S_Q + 1], y[S_Q + 2])
    if code == G_FLIGHT_TOUCHDOWN:  # the foot reaches the ground
        return y[F_Y] - p[P_GROUND]
    if code == G_FLIGHT_FOOT_MIN:  # a minimum of the foot height
        return y[F_VY] + FOOT_MIN_OFFSET
    qp0, qp1, dqp0, dqp1, _, _ = plan_profile(p, t)
    if code == G_FLIGHT_RATE:
        return p[P_MAX_RATE] - max(abs(dqp0), abs(dqp1), abs(y[F_DQTOP]))
    if code == G_FLIGHT_BODY:
        return y[F_Y] + lowest_joint(p, qp0, qp1, y[F_QTOP])
    return math.nan


@_jit
def guards(gset, t, y, p, out):
    """All guards of set ``gset`` at (t, y) into ``out``."""
    for i in range(n_guards(gset)):
        out[i] = guard_value(gset, i, t, y, p)


guard_value_paper = compile_same(
    guard_value.py_func, "paper", _jit, plan_profile=plan_profile_cubic
)
"""guard_value for the stance and the FLIGHT_CUBIC flight (the cubic plan's profile)."""
guards_paper = compile_same(guards.py_func, "paper", _jit, guard_value=guard_value_paper)
"""guards on :data:`guard_value_paper`."""
