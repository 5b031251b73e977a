r"""Flight phase: joint profiles (eq. 7 and a quintic) and the dynamics of the free links
(eqs. 8-10).

In flight the chain has n + 2 degrees of freedom p = (q_1..q_n, x_f, y_f).  The lower n - 1
angles (shank and thigh for the paper's biped) follow polynomials in the time since takeoff,
matching the takeoff angle and rate at tau = 0 and the desired touchdown angle and rate at
tau = T_f.  The paper's profile is the cubic (eq. 7)::

    q_j(tau) = a0 + a1 tau + a2 tau^2 + a3 tau^3,   tau in [0, T_f]

It has no shape freedom: between the two postures a fast gait's foot swings through the ground.
The quintic profile (:class:`FlightProfile` ``kind = "quintic"``) adds to each cubic a
correction that leaves both ends (value and rate) alone::

    q_j(tau) = cubic_j(tau) + s^2 (1 - s)^2 (alpha_j + beta_j s),   s = tau / T_f

with ``alpha_j, beta_j`` set by two offsets from the cubic, ``early_j`` at s = 1/4 and
``late_j`` at s = 3/4 (rad): flexing the knee mid-swing lifts the foot.

The n - 1 joint torques are exactly the inputs that enforce these n - 1 constraints; the top
link (torso) and the foot then follow the dynamics of eq. 8 with no ground force.
Eliminating the unknowns (eqs. 9-10) is one linear solve per instant for
``z = (q_n'', a_f, u)``::

    [ M[:, free]  -B ] z = -h - M[:, prescribed] q_prescribed''

with ``B = [Mt; 0]`` the actuation of the free chain.

Flight duration (documented choice of this project): the ballistic time for the CoM to come
back, from its takeoff height and vertical speed, to the height it has above the foot in the
desired touchdown posture (:func:`ballistic_flight_time`).

Past T_f the paper's cubic is extended as the same polynomial, so that a touchdown slightly
later than planned is still found (``[flight] hold_time = 0``, the default).  A hopper under
hop-to-hop feedback (``[control] hold_time``) lands where its plan ends, and a foot that has
not landed by then (a ground lower than planned, a disturbed flight) should stop reaching: with
``hold_time = h > 0`` the prescribed joints *hold* the touchdown posture, their rates decaying
with the time constant h::

    q_j(T_f + s) = q_j(T_f) + q_j'(T_f) h (1 - e^{-s/h}),   s > 0

so that the leg stops moving and the foot falls with the body (the continued polynomial keeps
cancelling the body's fall: a foot 5 mm above the ground is reached only after ~0.2 s).
Before T_f nothing changes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np

from slipgait.errors import ConfigError
from slipgait.models.chain import PlanarChain, flight_bias, flight_mass_matrix
from slipgait.models.layout import FLIGHT
from slipgait.runtime import jit
from slipgait.schema import one_of, option, validate, within

__all__ = [
    "PROFILE_KINDS",
    "DEFAULT_HOLD_TIME",
    "FlightProfile",
    "PolynomialProfile",
    "CubicProfile",
    "hermite_coefficients",
    "quintic_coefficients",
    "ballistic_flight_time",
    "plan_flight",
    "landing_window_plan",
    "FlightDynamics",
]

PROFILE_KINDS = ("auto", "cubic", "quintic")
"""Flight profiles: the paper's cubic (eq. 7), the quintic with shape freedom, or ``auto``
(the cubic, except where a gait at a requested speed is solved for: the quintic)."""

DEFAULT_HOLD_TIME = 0.01
"""s: the time constant with which the joints of a stabilized hopper stop after the plan's
end (module docstring; ``[control] hold_time``): against a 1 m/s fall of the body a foot 5 mm
short of the ground reaches it in ~10 ms."""


def _two_angles(value) -> str | None:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        return f"expected two angles (shank, thigh), got {value!r}"
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        return f"expected numbers, got {value!r}"
    if not all(math.isfinite(v) and abs(v) <= math.pi for v in value):
        return f"must be finite angles within [-pi, pi], got {list(value)}"
    return None


@dataclass(frozen=True)
class FlightProfile:
    """The shape of the flight plan (TOML section ``[flight]``).

    ``kind``: ``"cubic"`` (the paper's, eq. 7), ``"quintic"`` (the cubic plus a correction set
    by ``early`` and ``late``, the offsets from the cubic at a quarter and three quarters of
    the flight of the shank and the thigh, rad), or ``"auto"`` (module docstring).
    """

    SECTION: ClassVar[str] = "flight"

    kind: str = option(
        "auto",
        unit="-",
        doc='"cubic" (eq. 7), "quintic" (shape freedom), or "auto" (quintic at a requested '
        "speed, otherwise cubic)",
        check=one_of(*PROFILE_KINDS),
        key="profile",
    )
    early: tuple[float, float] = option(
        (0.0, 0.0),
        unit="rad",
        doc="quintic: offsets of shank and thigh from the cubic at a quarter of the flight",
        kind=list,
        check=_two_angles,
        key="early_offset",
    )
    late: tuple[float, float] = option(
        (0.0, 0.0),
        unit="rad",
        doc="quintic: offsets of shank and thigh from the cubic at three quarters of the flight",
        kind=list,
        check=_two_angles,
        key="late_offset",
    )
    hold_time: float = option(
        0.0,
        unit="s",
        doc="past the plan's end the prescribed joints stop with this time constant (the "
        "leg holds its touchdown posture); 0: the polynomials continue",
        check=within(0.0, 1.0),
    )

    landing_window: float = 0.0
    """m: with a planned landing (and only there), the swing brings the foot this far above
    its touchdown point at the start of a landing window and lowers it steadily from there
    (:func:`landing_window_plan`); 0: no window.  Set by ``[control] landing_window``, not a
    ``[flight]`` key."""
    window_overrun: float = 0.0
    """m: how far below the planned ground the window's descent is continued past the plan's
    end (a lower ground than planned)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "early", tuple(float(v) for v in self.early))
        object.__setattr__(self, "late", tuple(float(v) for v in self.late))
        validate(self)

    @property
    def resolved(self) -> str:
        """The profile simulated: ``auto`` is the cubic."""
        return "cubic" if self.kind == "auto" else self.kind

    def plan(self, q0, dq0, q1, dq1, duration: float) -> PolynomialProfile:
        """The plan from (q0, q0') at takeoff to (q1, q1') at tau = ``duration``."""
        if self.resolved == "cubic":
            plan = PolynomialProfile.hermite(q0, dq0, q1, dq1, duration)
        else:
            plan = PolynomialProfile.quintic(q0, dq0, q1, dq1, duration, self.early, self.late)
        return replace(plan, hold=float(self.hold_time)) if self.hold_time else plan


@dataclass(frozen=True)
class PolynomialProfile:
    r"""Polynomials ``q(tau) = sum_k coeffs[:, k] tau^k`` of the prescribed joints.

    Attributes
    ----------
    coeffs : ndarray (m, d + 1)
        Rows per joint; column k in rad/s^k (d = 3 for the paper's cubic, 5 for the quintic).
    duration : float
        T_f, s.
    hold : float
        s: past T_f the joints stop with this time constant (module docstring); 0: the
        polynomials continue.
    """

    coeffs: np.ndarray
    duration: float
    hold: float = 0.0
    window_start: float = 0.0
    """s: where a landing window begins (:func:`landing_window_plan`); 0: none.  From there
    on the joints follow :attr:`window_coeffs`, polynomials in ``tau - window_start``
    (continued past T_f, no hold)."""
    window_coeffs: np.ndarray | None = None

    @property
    def degree(self) -> int:
        return self.coeffs.shape[1] - 1

    @classmethod
    def hermite(
        cls,
        q0: np.ndarray,
        dq0: np.ndarray,
        q1: np.ndarray,
        dq1: np.ndarray,
        duration: float,
    ) -> CubicProfile:
        """The unique cubic with q(0) = q0, q'(0) = dq0, q(T) = q1, q'(T) = dq1.

        Coefficients from :func:`hermite_coefficients` per joint.
        """
        q0, dq0, q1, dq1 = (np.asarray(v, dtype=float) for v in (q0, dq0, q1, dq1))
        if not (math.isfinite(duration) and duration > 0):
            raise ConfigError("duration", f"must be positive and finite, got {duration!r}")
        t = float(duration)
        coeffs = np.array(
            [hermite_coefficients(*(float(v[j]) for v in (q0, dq0, q1, dq1)), t) for j in
             range(q0.size)]
        ).reshape(q0.size, 4)  # fmt: skip
        coeffs.setflags(write=False)
        return cls(coeffs, t)

    @classmethod
    def quintic(cls, q0, dq0, q1, dq1, duration: float, early, late) -> PolynomialProfile:
        """The cubic of :meth:`hermite` plus the correction of the module docstring, per joint
        (:func:`quintic_coefficients`)."""
        q0, dq0, q1, dq1 = (np.asarray(v, dtype=float) for v in (q0, dq0, q1, dq1))
        if not (math.isfinite(duration) and duration > 0):
            raise ConfigError("duration", f"must be positive and finite, got {duration!r}")
        t = float(duration)
        coeffs = np.array(
            [
                quintic_coefficients(
                    float(q0[j]), float(dq0[j]), float(q1[j]), float(dq1[j]), t,
                    float(early[j]), float(late[j]),
                )
                for j in range(q0.size)
            ]
        ).reshape(q0.size, 6)  # fmt: skip
        coeffs.setflags(write=False)
        return cls(coeffs, t)

    def evaluate(self, tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, q', q'') at time ``tau`` since takeoff (past T_f: the hold, module docstring)."""
        if self.window_start > 0.0 and tau >= self.window_start:
            return _horner(self.window_coeffs, tau - self.window_start)
        if self.hold > 0.0 and tau > self.duration:
            q1, dq1, _ = self._polynomial(self.duration)
            decay = math.exp(-(tau - self.duration) / self.hold)
            return q1 + dq1 * self.hold * (1.0 - decay), dq1 * decay, -dq1 * (decay / self.hold)
        return self._polynomial(tau)

    def _polynomial(self, tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        a = self.coeffs
        if a.shape[1] == 4:  # the cubic, in the arithmetic of the compiled kernel
            # per joint in Python floats (the same IEEE operations in the same order as numpy
            # would do them on the columns, at a fraction of the cost for two joints)
            t = float(tau)
            q, dq, ddq = [], [], []
            for a0, a1, a2, a3 in a.tolist():
                q.append(a0 + t * (a1 + t * (a2 + t * a3)))
                dq.append(a1 + t * (2.0 * a2 + 3.0 * t * a3))
                ddq.append(2.0 * a2 + 6.0 * t * a3)
            return np.array(q), np.array(dq), np.array(ddq)
        return _horner(a, tau)


_jit = jit(nogil=True)


@_jit
def _horner(a: np.ndarray, tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q, q', q'') of the polynomials with power-basis coefficients ``a`` (rows per joint).
    Compiled (numba; the same operations in the same order, no fused multiply-adds): the
    landing window's plan evaluates its segments here a few thousand times a second."""
    q = np.zeros(a.shape[0])
    dq = np.zeros(a.shape[0])
    ddq = np.zeros(a.shape[0])
    for k in range(a.shape[1] - 1, -1, -1):  # Horner for the value and both derivatives
        ddq = ddq * tau + 2.0 * dq
        dq = dq * tau + q
        q = q * tau + a[:, k]
    return q, dq, ddq


CubicProfile = PolynomialProfile
"""The paper's name for the plan (eq. 7); the plan class serves every degree."""


def hermite_coefficients(
    q0: float, dq0: float, q1: float, dq1: float, duration: float
) -> tuple[float, float, float, float]:
    """(a0, a1, a2, a3) of the cubic with q(0) = q0, q'(0) = dq0, q(T) = q1, q'(T) = dq1.

    Closed form (written out rather than built through scipy's CubicHermiteSpline, because the
    coefficients are what the flight plan stores and the right-hand side evaluates; the
    compiled engine compiles this very function)::

        a2 = (3 (q1 - q0) / T - 2 dq0 - dq1) / T
        a3 = (2 (q0 - q1) / T + dq0 + dq1) / T^2
    """
    t = duration
    a2 = (3.0 * (q1 - q0) / t - 2.0 * dq0 - dq1) / t
    a3 = (2.0 * (q0 - q1) / t + dq0 + dq1) / (t * t)
    return q0, dq0, a2, a3


def quintic_coefficients(
    q0: float, dq0: float, q1: float, dq1: float, duration: float, early: float, late: float
) -> tuple[float, float, float, float, float, float]:
    """(a0..a5) of the quintic profile: the Hermite cubic plus
    ``s^2 (1 - s)^2 (alpha + beta s)``, ``s = tau / T``, equal to ``early`` at s = 1/4 and
    ``late`` at s = 3/4 (there ``s^2 (1 - s)^2 = 9/256``), so
    ``alpha + beta / 4 = 256 early / 9`` and ``alpha + 3 beta / 4 = 256 late / 9``.
    In powers of s the correction is ``alpha s^2 + (beta - 2 alpha) s^3 + (alpha - 2 beta) s^4
    + beta s^5``; the compiled engine compiles this very function."""
    a0, a1, a2, a3 = hermite_coefficients(q0, dq0, q1, dq1, duration)
    k = 256.0 / 9.0
    beta = 2.0 * k * (late - early)
    alpha = k * early - 0.25 * beta
    t = duration
    t2 = t * t
    t3 = t2 * t
    return (
        a0,
        a1,
        a2 + alpha / t2,
        a3 + (beta - 2.0 * alpha) / t3,
        (alpha - 2.0 * beta) / (t3 * t),
        beta / (t3 * t2),
    )


def ballistic_flight_time(
    com_height: float,
    com_vertical_speed: float,
    touchdown_com_height: float,
    gravity: float,
) -> float:
    """Time for a ballistic CoM to come down to ``touchdown_com_height``, s.

    Solves ``y0 + v0 t - g t^2 / 2 = h`` for its larger root::

        t = (v0 + sqrt(v0^2 + 2 g (y0 - h))) / g

    Returns NaN when the CoM never reaches that height on the way down from above
    (v0^2 + 2 g (y0 - h) < 0) or the root is not positive.
    """
    disc = com_vertical_speed**2 + 2.0 * gravity * (com_height - touchdown_com_height)
    if disc < 0:
        return math.nan
    t = (com_vertical_speed + math.sqrt(disc)) / gravity
    return t if t > 0 else math.nan


def plan_flight(
    chain: PlanarChain,
    q: np.ndarray,
    dq: np.ndarray,
    target_q: np.ndarray,
    target_dq: np.ndarray,
    profile: FlightProfile,
    flight_time: float | None = None,
    flight_time_offset: float = 0.0,
) -> PolynomialProfile | None:
    """The flight plan from the takeoff state (q, q') to the target posture (eq. 7): the
    profile's polynomials for the lower n - 1 joints.

    Duration: ``flight_time``, or (None) the ballistic time for the CoM to come back, from its
    takeoff height and vertical speed, to its height in the target posture
    (:func:`ballistic_flight_time`), plus ``flight_time_offset`` (s; a hop-to-hop feedback's
    adjustment).  Returns None when there is no such time (no ballistic flight).  The
    simulation and a controller running on another engine's state both plan with this.
    """
    n = chain.n
    if flight_time is not None:
        tf = flight_time
    else:
        c = chain.com(q)
        vc = chain.com_velocity(q, dq)
        tf = ballistic_flight_time(c[1], vc[1], chain.com(target_q)[1], chain.gravity)
    tf = tf + flight_time_offset
    if not (math.isfinite(tf) and tf > 0):
        return None
    return profile.plan(q[: n - 1], dq[: n - 1], target_q[: n - 1], target_dq[: n - 1], tf)


WINDOW_STEPS = 6
"""RK4 steps of the landing window's foot path over the window (past the plan's end in
proportion); the path only shapes the plan (the planned landing makes its end exact): with 6
steps the default gait's window path moves by < 1e-6 rad against 24 steps."""
WINDOW_EARLIEST = 0.4
"""The landing window starts no earlier than this fraction of the flight."""


def _window_rates(chain: PlanarChain, q, com_velocity, foot_velocity, momentum) -> np.ndarray:
    """The joint rates q' with which the foot moves at ``foot_velocity`` while the CoM moves at
    ``com_velocity`` (ground frame) and the angular momentum about the CoM is ``momentum``:
    ``J_c(q) q' = v_c - v_f`` (the CoM relative to the foot) and ``A(q) q' = L``, one 3 x 3
    solve (:func:`_window_rates_kernel`)."""
    return _window_rates_kernel(
        chain.length, chain.d, chain.m, chain.inertia, np.asarray(q, dtype=float),
        float(com_velocity[0]) - float(foot_velocity[0]),
        float(com_velocity[1]) - float(foot_velocity[1]), float(momentum),
    )  # fmt: skip


@_jit
def _window_matrix(length, d, mass, inertia, q):
    """The rows ``[J_c; A]`` (3 x n) of the chain at posture ``q``: the CoM's velocity relative
    to the foot ``J_c q'`` and the angular momentum about the CoM ``A q'``.  With the link
    CoMs' Jacobians ``J_i[:, j] = G_ij (cos q_j, -sin q_j)`` (lever ``G_ij`` = l_j below link
    i, d_i on it, 0 above; the angles from the vertical, the link CoMs at ``sum_j G_ij (sin
    q_j, cos q_j)`` from the foot), ``J_c = sum_i m_i J_i / M`` and ``A_j = sum_i m_i (p_i x
    (J_i - J_c)[:, j]) - I_j`` (p_i about the CoM): the ``angular_momentum_about_com`` of the
    chain, written as its matrix.  Compiled (numba) because the planned landing integrates
    the window's path ~5 times per hop, ~60 solves each: in numpy it was 89 % of a windowed
    hop's time (measured 2026-12-15)."""
    n = q.size
    c = np.cos(q)
    s = np.sin(q)
    mtot = 0.0
    for i in range(n):
        mtot += mass[i]
    lever = np.zeros((n, n))
    for i in range(n):
        for j in range(i):
            lever[i, j] = length[j]
        lever[i, i] = d[i]
    px = np.zeros(n)
    py = np.zeros(n)
    for i in range(n):
        for j in range(n):
            px[i] += lever[i, j] * s[j]
            py[i] += lever[i, j] * c[j]
    cx = 0.0
    cy = 0.0
    for i in range(n):
        cx += mass[i] * px[i] / mtot
        cy += mass[i] * py[i] / mtot
    jcx = np.zeros(n)
    jcy = np.zeros(n)
    for j in range(n):
        for i in range(n):
            jcx[j] += mass[i] * lever[i, j] * c[j] / mtot
            jcy[j] -= mass[i] * lever[i, j] * s[j] / mtot
    m = np.zeros((3, n))
    for j in range(n):
        m[0, j] = jcx[j]
        m[1, j] = jcy[j]
        a = -inertia[j]
        for i in range(n):
            jx = lever[i, j] * c[j] - jcx[j]
            jy = -lever[i, j] * s[j] - jcy[j]
            a += mass[i] * ((px[i] - cx) * jy - (py[i] - cy) * jx)
        m[2, j] = a
    return m


@_jit
def _window_rates_kernel(length, d, mass, inertia, q, vx, vy, momentum):
    """:func:`_window_rates` on the chain's arrays (``v = v_c - v_f``): the 3 x 3 solve of
    :func:`_window_matrix`."""
    m = _window_matrix(length, d, mass, inertia, q)
    if q.size != 3:
        b = np.empty(3)
        b[0] = vx
        b[1] = vy
        b[2] = momentum
        return np.linalg.solve(m, b)
    # three links (the synchronization controller's): Cramer's rule, a quarter of the cost
    # of the LAPACK call from numba; the matrix is well conditioned away from the singular
    # postures the stance already refuses (tested against the chain's kinematics to 1e-12)
    c00 = m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1]
    c01 = m[1, 2] * m[2, 0] - m[1, 0] * m[2, 2]
    c02 = m[1, 0] * m[2, 1] - m[1, 1] * m[2, 0]
    det = m[0, 0] * c00 + m[0, 1] * c01 + m[0, 2] * c02
    out = np.empty(3)
    out[0] = (
        vx * c00
        + m[0, 1] * (m[1, 2] * momentum - vy * m[2, 2])
        + m[0, 2] * (vy * m[2, 1] - m[1, 1] * momentum)
    ) / det
    out[1] = (
        m[0, 0] * (vy * m[2, 2] - m[1, 2] * momentum)
        + vx * c01
        + m[0, 2] * (m[1, 0] * momentum - vy * m[2, 0])
    ) / det
    out[2] = (
        m[0, 0] * (m[1, 1] * momentum - vy * m[2, 1])
        + m[0, 1] * (vy * m[2, 0] - m[1, 0] * momentum)
        + vx * c02
    ) / det
    return out


@_jit
def _window_path_kernel(length, d, mass, inertia, q0, t0, t_end, steps, vc0, g, vf, momentum):
    """The window's posture path (:func:`landing_window_plan`) from ``q0`` at ``t0`` to
    ``t_end`` (s from takeoff; either direction): ``steps`` classic RK4 steps of
    :func:`_window_rates_kernel` with the ballistic CoM ``v_c(tau) = v_c(0) - g tau e_y`` and
    the foot at ``vf``.  Returns the posture and its rates at ``t_end``."""
    h = (t_end - t0) / steps
    qq = q0.copy()
    tau = t0
    for _ in range(steps):
        k1 = _window_rates_kernel(
            length, d, mass, inertia, qq, vc0[0] - vf[0], vc0[1] - g * tau - vf[1], momentum
        )
        k2 = _window_rates_kernel(
            length, d, mass, inertia, qq + 0.5 * h * k1, vc0[0] - vf[0],
            vc0[1] - g * (tau + 0.5 * h) - vf[1], momentum,
        )  # fmt: skip
        k3 = _window_rates_kernel(
            length, d, mass, inertia, qq + 0.5 * h * k2, vc0[0] - vf[0],
            vc0[1] - g * (tau + 0.5 * h) - vf[1], momentum,
        )  # fmt: skip
        k4 = _window_rates_kernel(
            length, d, mass, inertia, qq + h * k3, vc0[0] - vf[0],
            vc0[1] - g * (tau + h) - vf[1], momentum,
        )  # fmt: skip
        qq = qq + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        tau += h
    rates = _window_rates_kernel(
        length, d, mass, inertia, qq, vc0[0] - vf[0], vc0[1] - g * tau - vf[1], momentum
    )
    return qq, rates


def landing_window_plan(
    chain: PlanarChain,
    q: np.ndarray,
    dq: np.ndarray,
    plan: PolynomialProfile,
    torso_angle: float,
    foot_velocity,
    height: float,
    overrun: float,
) -> PolynomialProfile | None:
    r"""``plan`` (from the takeoff state (q, q') to its target at T_f) in two segments, the
    second a landing window.

    The window's foot path: the foot at ``height`` (m) above its touchdown point at
    ``T_w = T_f - height / v`` (``v = -foot_velocity[1]``, m/s, downward), moving at
    ``foot_velocity`` (ground frame) until the plan's end, where it reaches the ground in the
    plan's target posture, and on past it for ``overrun`` (m) more.  In flight the CoM is
    ballistic, ``v_c(tau) = v_c(0) - g tau e_y``, and the angular momentum about it, L, is that
    of the takeoff, so the posture along that path solves (the foot moving at ``v_f``)::

        J_c(q) q' = v_c(tau) - v_f,      A(q) q' = L                (3 equations, 3 rates)

    integrated (RK4, :data:`WINDOW_STEPS`) from the target posture (the plan's shank and thigh
    at T_f, the torso at ``torso_angle``) back to T_w and on to ``T_e = T_f + overrun / v``.

    * Before T_w: ``plan``'s own rule over the shorter time T_w, toward the path's angle and
      rate at T_w (the quintic's offsets keep its swing's shape), plus
      ``c s^3 (1 - s)^2 + c_0 s^2 (1 - s)^3`` (s = tau / T_w; nothing changes at either end
      but the accelerations: ``c`` sets the one at T_w to the path's, so that the joints'
      motion is C^2 there, ``c_0`` keeps the plan's at takeoff, so that the foot lifts off
      as planned).
    * From T_w: a quintic in ``tau - T_w`` with the path's angle, rate and acceleration at
      T_w, the plan's target angle and rate at T_f (what the planned landing solves for) and
      the path's angle at T_e: the foot follows the path to the interpolation error, and
      past T_e the quintic goes on (no hold).

    ``plan_rule(q0, dq0, q1, dq1, duration)`` is not taken here: the first segment is the
    Hermite cubic plus the same quintic shape as ``plan`` has (its coefficients beyond the
    cubic, rescaled to T_w).  Returns None when the window would start before
    :data:`WINDOW_EARLIEST` of the flight, or ``v <= 0``."""
    m = plan.coeffs.shape[0]
    tf = plan.duration
    vf = np.asarray(foot_velocity, dtype=float)
    v = -float(vf[1])
    if not (v > 0.0 and height > 0.0):
        return None
    tw = tf - height / v
    te = tf + max(overrun, 0.0) / v
    if tw < WINDOW_EARLIEST * tf:
        return None
    q = np.asarray(q, dtype=float)
    dq = np.asarray(dq, dtype=float)
    # the CoM's velocity relative to the foot at rest (ground frame) and the angular momentum
    # about the CoM at takeoff: the window's matrix times q' (chain.com_velocity and
    # chain.angular_momentum_about_com, a tenth of their cost; tested against them)
    vc0x, vc0y, mom = _window_matrix(chain.length, chain.d, chain.m, chain.inertia, q) @ dq
    vc0 = np.array([vc0x, vc0y])
    g = chain.gravity

    def rates(tau, qq):
        return _window_rates(chain, qq, vc0 + np.array([0.0, -g * tau]), vf, mom)

    q_end, dq_end, _ = plan._polynomial(tf)
    q_top = np.append(q_end, torso_angle)

    def path(t_end):
        steps = max(2, math.ceil(WINDOW_STEPS * abs(t_end - tf) / (tf - tw)))
        return _window_path_kernel(
            chain.length, chain.d, chain.m, chain.inertia, q_top, tf, t_end, steps,
            vc0, float(g), vf, float(mom),
        )  # fmt: skip

    qw, dqw = path(tw)
    eps = 1e-4 * (tf - tw)  # the path's acceleration at T_w: a central difference along it
    ddqw = (rates(tw + eps, qw + eps * dqw) - rates(tw - eps, qw - eps * dqw)) / (2.0 * eps)
    qe, _ = path(te)
    qw, dqw, ddqw, qe = qw[:m], dqw[:m], ddqw[:m], qe[:m]

    # first segment: the cubic to (qw, dqw) at T_w, the plan's shape beyond the cubic
    def hermite(q1, dq1, duration):
        return np.array(
            [hermite_coefficients(q[j], dq[j], q1[j], dq1[j], duration) for j in range(m)]
        )

    first = np.zeros((m, 8))
    first[:, :4] = hermite(qw, dqw, tw)
    if plan.coeffs.shape[1] > 4:  # the quintic's correction s^2 (1-s)^2 (alpha + beta s)
        cubic = hermite(q_end, dq_end, tf)
        shape = plan.coeffs.copy()
        shape[:, :4] -= cubic
        k = np.arange(shape.shape[1], dtype=float)
        first[:, : shape.shape[1]] += shape * (tf / tw) ** k  # the same shape in s = tau / T_w
    _, _, ddq_first = _horner(first, tw)
    # + c s^3 (1 - s)^2 = c (s^3 - 2 s^4 + s^5): acceleration 2 c / T_w^2 at s = 1
    c = 0.5 * (ddqw - ddq_first) * tw * tw
    for power, factor in ((3, 1.0), (4, -2.0), (5, 1.0)):
        first[:, power] += factor * c / tw**power
    # + c0 s^2 (1 - s)^3 = c0 (s^2 - 3 s^3 + 3 s^4 - s^5): acceleration 2 c0 / T_w^2 at s = 0,
    # none at s = 1: the takeoff's acceleration stays the plan's (the foot lifts as planned)
    c0 = 0.5 * (plan._polynomial(0.0)[2] - 2.0 * first[:, 2]) * tw * tw  # q''(0) = 2 a_2
    for power, factor in ((2, 1.0), (3, -3.0), (4, 3.0), (5, -1.0)):
        first[:, power] += factor * c0 / tw**power
    # the window: a quintic in sigma = tau - T_w
    d1, d2 = tf - tw, te - tw
    rows = np.array(
        [
            [1, 0, 0, 0, 0, 0],
            [0, 1, 0, 0, 0, 0],
            [0, 0, 2, 0, 0, 0],
            [1, d1, d1**2, d1**3, d1**4, d1**5],
            [0, 1, 2 * d1, 3 * d1**2, 4 * d1**3, 5 * d1**4],
            [1, d2, d2**2, d2**3, d2**4, d2**5],
        ]
    )
    window = np.linalg.solve(rows, np.array([qw, dqw, ddqw, q_end, dq_end, qe])).T.copy()
    first.setflags(write=False)
    window.setflags(write=False)
    return PolynomialProfile(first, tf, 0.0, tw, window)


@dataclass(frozen=True)
class FlightDynamics:
    """Closed-loop flight of the chain: lower n - 1 angles prescribed by ``profile``.

    State layout ``y = (q_n, q_n', x_f, y_f, x_f', y_f')`` (rad, rad/s, m, m, m/s, m/s); time is
    measured from takeoff.
    """

    chain: PlanarChain
    profile: PolynomialProfile

    def __post_init__(self) -> None:
        n = self.chain.n
        if self.profile.coeffs.shape[0] != n - 1:
            raise ConfigError(
                "profile",
                f"expected {n - 1} prescribed joints, got {self.profile.coeffs.shape[0]}",
            )
        b = np.zeros((n + 2, n - 1))
        b[:n] = self.chain.actuation
        object.__setattr__(self, "_b", b)

    def full_state(self, tau: float, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, q', q_prescribed'') of all n angles at ``tau``."""
        qp, dqp, ddqp = self.profile.evaluate(tau)
        q = np.empty(qp.size + 1)
        q[:-1] = qp
        q[-1] = y[FLIGHT.q_top]
        dq = np.empty(qp.size + 1)
        dq[:-1] = dqp
        dq[-1] = y[FLIGHT.dq_top]
        return q, dq, ddqp

    def solve(self, tau: float, y: np.ndarray):
        """Accelerations and torques: returns (q, q', q'', a_f, u)."""
        ch = self.chain
        n = ch.n
        q, dq, ddqp = self.full_state(tau, y)
        mm = flight_mass_matrix(ch.cmat, ch.w, ch.total_mass, q)
        h = flight_bias(ch.cmat, ch.w, ch.total_mass, ch.gravity, q, dq)
        k = np.empty((n + 2, n + 2))
        k[:, :3] = mm[:, n - 1 :]
        k[:, 3:] = -self._b
        z = np.linalg.solve(k, -h - mm[:, : n - 1] @ ddqp)
        ddq = np.append(ddqp, z[0])
        return q, dq, ddq, z[1:3], z[3:]

    def rhs(self, tau: float, y: np.ndarray) -> np.ndarray:
        """Right-hand side in the layout (q_n, q_n', x_f, y_f, x_f', y_f')."""
        _, _, ddq, af, _ = self.solve(tau, y)
        out = np.empty(FLIGHT.size)
        out[FLIGHT.q_top], out[FLIGHT.dq_top] = y[FLIGHT.dq_top], ddq[-1]
        out[FLIGHT.foot], out[FLIGHT.foot_v] = y[FLIGHT.foot_v], af
        return out
