r"""Kajita's running pattern generation (ICRA 2002), adapted to the planar N-link biped.

The comparison method of the paper's section 5 (Figs. 9-11, NOTES.md sec. 6): S. Kajita et al.,
"Running pattern generation for a humanoid robot", ICRA 2002.  The full text of that paper is
not available to this project; the method is reconstructed from the description in Meghdari et
al. 2008 and NOTES.md, and every modelling choice made here is listed below with its reason.

The pattern, one hop from a touchdown state ``(q, q')`` (foot at rest at the origin)
-----------------------------------------------------------------------------------
1. **CoM model.**  A point mass M (the biped's total mass) on a massless telescopic leg with no
   pivot torque: the ground force passes through the foot and the CoM, ``F_x / F_y = x / y``
   (CoM ``(x, y)`` relative to the foot).  Its touchdown position and velocity are the biped's
   (``chain.com``, ``chain.com_velocity`` of the touchdown state), so both methods start from
   the same state.

2. **Vertical ground force, prescribed** over a stance of duration T (choice: a half-sine, the
   smoothest profile that starts and ends at zero and peaks mid-stance; ``force_floor`` adds a
   constant ``eps`` so that the force jumps by ``eps * A`` at touchdown and takeoff)::

       F_y(t) = A [(1 - eps) sin(pi t / T) + eps],   0 <= t <= T

   The amplitude A reverses the vertical CoM velocity (choice: a vertically symmetric stance,
   the same rule as the SLIP's)::

       int_0^T (F_y / M - g) dt = -2 y'(0)  ->  A = M (g T - 2 y'(0)) / (T (2 (1 - eps) / pi + eps))

   ``y(t)`` and ``y'(t)`` are then closed-form; ``F_y`` is symmetric about T/2, so y(T) = y(0).

3. **Horizontal motion: a two-point boundary value problem** (scipy's ``solve_bvp``) for the
   inverted-pendulum equation with the prescribed force::

       x'' = F_y(t) x / (M y(t)),   x(0) = x_0,  x'(0) = x'_0,  x(T) = -x_0

   with the stance duration T an unknown parameter (choice).  Both touchdown values are fixed
   because the stance starts from the biped's touchdown state; the third condition asks for a
   stance symmetric about the foot (the CoM passes over the foot at mid-stance), which the
   time-symmetric force makes equivalent to ``x'(T) = x'(0)`` (the horizontal speed repeats).
   The same stance duration as the main method was the alternative; it would leave x'(0) free
   and break the common touchdown state.  Time is scaled to s = t / T in [0, 1].  The CoM
   acceleration used downstream is the right-hand side of this equation at the solved x(t), so
   the ground force is along the leg at every instant.

4. **Joint angles by inverse kinematics, upper body prescribed.**  The links above the thigh
   (the torso) follow a cubic in time over the stance from their touchdown angle and rate to a
   takeoff angle and rate (choice: matching the touchdown rate keeps the common touchdown state;
   a constant torso would make the joint rates jump at touchdown).  The two lower angles (shank,
   thigh) then follow from the two CoM coordinates in closed form: with
   ``p = M c - sum_{j>=3} w_j (sin q_j, cos q_j)`` (``w`` the first mass moments of
   :class:`~slipgait.models.chain.PlanarChain`)::

       cos(q_1 - q_2) = (|p|^2 - w_1^2 - w_2^2) / (2 w_1 w_2)
       q_1 = atan2(p_x, p_y) + atan2(w_2 sin d, w_1 + w_2 cos d),   q_2 = q_1 - d,  d = q_1 - q_2

   on the branch ``sign(q_1 - q_2)`` of the touchdown state (the knee stays bent the same way).
   Rates and accelerations come from differentiating the IK through the CoM Jacobian
   ``J = [J_12, J_up]``::

       J_12 q_12'  = c'  - J_up q_up'
       J_12 q_12'' = c'' - J' q' - J_up q_up''

5. **Joint torques by inverse dynamics** with the ankle torque this requires (choice: a motor
   torque ``tau_ankle`` between the ground and the shank; Kajita's robots have feet and an
   ankle actuator, the paper's Fig. 11 shows it)::

       T = D(q) q'' + H(q, q') q' + G(q),   T = (tau_ankle - tau_knee, tau_knee - tau_hip, tau_hip)

   so ``tau_hip = T_3``, ``tau_knee = T_2 + T_3``, ``tau_ankle = T_1 + T_2 + T_3`` (in general the
   torque of the joint below link i is ``sum_{k>=i} T_k``).  The ground force on the biped is
   ``M (c'' + g e_y)``: along the leg by construction; ``tau_ankle`` is the ground's moment on
   the foot, which a point-foot pendulum model leaves out (it is the rate of change of the
   angular momentum about the CoM, which a prescribed torso does not hold constant).

6. **Flight: the same cubic planning as the main method** (:func:`simulate_flight`: shank and
   thigh cubics from the takeoff state to the desired touchdown state, torso and foot from the
   dynamics, the ballistic flight-time rule) from Kajita's takeoff state.

7. **The torso's takeoff state** (choice: the periodicity requirement, which the paper names as
   "the core reason for similarities" of Figs. 4 and 10): the top link's takeoff angle and rate
   are solved so that at the end of the flight plan the torso is back at its touchdown angle
   and rate.  The angular momentum about the CoM is conserved in flight and affine in the top
   link's rate, so the rate follows from the angle (L at takeoff = L at the target touchdown),
   and the angle is one scalar equation, solved by the secant method
   (``scipy.optimize.root_scalar``).  The CoM leaves with the mirror image of its touchdown
   velocity, so at the end of the ballistic flight it is back at its touchdown height and
   velocity, the whole touchdown state repeats (eq. 11) and the foot lands at rest.  Links
   between the thigh and the top link (n > 3 only) return to their touchdown angle and rate at
   takeoff (a periodic choice; the paper's biped has none).

Coordinates are those of :mod:`slipgait.models.chain`: absolute angles from the vertical, CoM
relative to the foot, SI units.  The hop direction is free: a touchdown with the CoM ahead of
the foot moving backward gives the mirrored stance.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_bvp
from scipy.optimize import OptimizeResult, root_scalar

from slipgait.control.flight import CubicProfile
from slipgait.errors import ConfigError, SimulationFailure
from slipgait.models.chain import PlanarChain
from slipgait.simulation.hop import (
    HopProblem,
    PhaseResult,
    TouchdownState,
    simulate_flight,
)

__all__ = [
    "KajitaDesign",
    "VerticalForceProfile",
    "HorizontalMotion",
    "KajitaStance",
    "StanceSample",
    "KajitaHop",
    "solve_horizontal_bvp",
    "stance_inverse_kinematics",
    "stance_rates",
    "stance_accelerations",
    "joint_torques_from_generalized",
    "design_stance",
    "kajita_hop",
    "sample_kajita_hop",
    "kajita_columns",
]


@dataclass(frozen=True)
class KajitaDesign:
    """Design parameters of Kajita's pattern (module docstring, steps 2-7).

    Attributes
    ----------
    force_floor : float
        In [0, 1): the vertical force at touchdown and takeoff as a fraction of its peak
        (0: a half-sine, continuous; > 0: a jump of that size at both ends).
    bvp_tol : float
        ``tol`` of ``solve_bvp`` (relative collocation residual).
    bvp_nodes : int
        Initial mesh nodes of ``solve_bvp`` on s in [0, 1].
    torso_tol : float
        rad, rad/s: required norm of the torso periodicity residual (step 7).
    torso_takeoff : tuple of float or None
        (angle rad, rate rad/s) of the top link at takeoff; None solves for periodicity.
    """

    force_floor: float = 0.0
    bvp_tol: float = 1e-10
    bvp_nodes: int = 41
    torso_tol: float = 1e-10
    torso_takeoff: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        f = self.force_floor
        if not (isinstance(f, (int, float)) and math.isfinite(f) and 0.0 <= f < 1.0):
            raise ConfigError("kajita.force_floor", f"must lie in [0, 1), got {f!r}")
        for key in ("bvp_tol", "torso_tol"):
            v = getattr(self, key)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(f"kajita.{key}", f"must be positive and finite, got {v!r}")
        if not (isinstance(self.bvp_nodes, int) and self.bvp_nodes >= 5):
            raise ConfigError("kajita.bvp_nodes", f"must be an integer >= 5, got {self.bvp_nodes}")
        if self.torso_takeoff is not None:
            arr = np.asarray(self.torso_takeoff, float)
            if arr.shape != (2,) or not np.all(np.isfinite(arr)):
                raise ConfigError(
                    "kajita.torso_takeoff", f"expected (angle, rate), got {self.torso_takeoff!r}"
                )


# --------------------------------------------------------------------------------------------
# Step 2: the vertical force and the vertical CoM motion
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class VerticalForceProfile:
    r"""Prescribed vertical ground force over a stance of ``duration`` T, s (step 2).

    ``F_y(t) = A [(1 - eps) sin(pi t / T) + eps]`` with A reversing the vertical CoM velocity.

    Attributes
    ----------
    mass : float
        kg, the biped's total mass M.
    gravity : float
        m/s^2.
    height0, vspeed0 : float
        m, m/s: CoM height above the foot and vertical velocity at touchdown (vspeed0 < 0).
    duration : float
        s, T.
    floor : float
        eps in [0, 1).
    """

    mass: float
    gravity: float
    height0: float
    vspeed0: float
    duration: float
    floor: float = 0.0

    @property
    def amplitude(self) -> float:
        """A, N: ``M (g T - 2 y'(0)) / (T (2 (1 - eps) / pi + eps))``."""
        t, e = self.duration, self.floor
        return self.mass * (self.gravity * t - 2.0 * self.vspeed0) / (t * (2 * (1 - e) / np.pi + e))

    def force(self, t):
        """F_y(t), N (zero outside [0, T])."""
        t = np.asarray(t, float)
        f = self.amplitude * ((1 - self.floor) * np.sin(np.pi * t / self.duration) + self.floor)
        return np.where((t >= 0) & (t <= self.duration), f, 0.0)

    def acceleration(self, t):
        """y''(t) = F_y / M - g, m/s^2."""
        return self.force(t) / self.mass - self.gravity

    def velocity(self, t):
        """y'(t), m/s (closed form)."""
        t = np.asarray(t, float)
        big_t, e, a = self.duration, self.floor, self.amplitude / self.mass
        w = np.pi / big_t
        return self.vspeed0 - self.gravity * t + a * ((1 - e) * (1 - np.cos(w * t)) / w + e * t)

    def height(self, t):
        """y(t), m (closed form)."""
        t = np.asarray(t, float)
        big_t, e, a = self.duration, self.floor, self.amplitude / self.mass
        w = np.pi / big_t
        return (
            self.height0
            + self.vspeed0 * t
            - 0.5 * self.gravity * t * t
            + a * ((1 - e) * (t - np.sin(w * t) / w) / w + 0.5 * e * t * t)
        )


# --------------------------------------------------------------------------------------------
# Step 3: the horizontal boundary value problem
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class HorizontalMotion:
    """Solution of the horizontal BVP (step 3).

    Attributes
    ----------
    vertical : VerticalForceProfile
        At the solved stance duration.
    x0, v0 : float
        m, m/s: touchdown CoM position relative to the foot and horizontal velocity.
    raw : scipy ``solve_bvp`` result
        In the scaled time s = t / T, state (x, x'), parameter p = [T].
    wall_time_s : float
    """

    vertical: VerticalForceProfile
    x0: float
    v0: float
    raw: OptimizeResult = field(repr=False)
    wall_time_s: float = 0.0

    @property
    def duration(self) -> float:
        """T, s."""
        return self.vertical.duration

    def state(self, t) -> tuple[np.ndarray, np.ndarray]:
        """(x, x') at times t (s) from the collocation spline."""
        s = np.clip(np.asarray(t, float) / self.duration, 0.0, 1.0)
        y = self.raw.sol(s)
        return y[0], y[1]

    def acceleration(self, t, x=None) -> np.ndarray:
        """x'' = F_y x / (M y): the ODE's right-hand side (force along the leg)."""
        if x is None:
            x, _ = self.state(t)
        v = self.vertical
        return v.force(t) * x / (v.mass * v.height(t))

    def boundary_residual(self) -> np.ndarray:
        """(x(0) - x0, x'(0) - v0, x(T) + x0, x'(T) - v0): m, m/s, m, m/s."""
        x, v = self.state(np.array([0.0, self.duration]))
        return np.array([x[0] - self.x0, v[0] - self.v0, x[1] + self.x0, v[1] - self.v0])


def solve_horizontal_bvp(
    mass: float,
    gravity: float,
    com0: np.ndarray,
    dcom0: np.ndarray,
    floor: float = 0.0,
    duration_guess: float | None = None,
    tol: float = 1e-10,
    nodes: int = 41,
) -> HorizontalMotion:
    r"""Solve the inverted-pendulum BVP for the horizontal CoM motion and the stance duration.

    ``x'' = F_y(t; T) x / (M y(t; T))`` on ``[0, T]`` with ``x(0) = x_0``, ``x'(0) = x'_0`` and
    ``x(T) = -x_0`` (module docstring, step 3); ``solve_bvp`` on s = t / T with the unknown
    parameter T.

    Parameters
    ----------
    mass : float
        kg.
    gravity : float
        m/s^2.
    com0, dcom0 : array (2,)
        m, m/s: touchdown CoM position relative to the foot and velocity.
    floor : float
        eps of :class:`VerticalForceProfile`.
    duration_guess : float, optional
        s; default ``2 |x_0| / |x'_0|`` (the CoM crossing at constant speed).
    tol : float
        ``solve_bvp``'s tolerance on the relative collocation residual.
    nodes : int
        Initial mesh size.

    Raises
    ------
    ConfigError
        The touchdown CoM cannot start such a stance (it does not move toward the point above
        the foot, or moves up).
    SimulationFailure
        ``bvp_failed``: ``solve_bvp`` did not converge.
    """
    t_start = time.perf_counter()
    x0, y0 = float(com0[0]), float(com0[1])
    v0, vy0 = float(dcom0[0]), float(dcom0[1])
    if not x0 * v0 < 0:
        raise ConfigError(
            "touchdown",
            f"Kajita's symmetric stance needs the CoM moving toward the point above the foot "
            f"(x0 = {x0:.4g} m, x0' = {v0:.4g} m/s)",
        )
    if not vy0 < 0:
        raise ConfigError("touchdown", f"the CoM must move down at touchdown (y' = {vy0:.4g} m/s)")
    t_guess = 2.0 * abs(x0) / abs(v0) if duration_guess is None else float(duration_guess)

    def profile(t_stance: float) -> VerticalForceProfile:
        return VerticalForceProfile(mass, gravity, y0, vy0, t_stance, floor)

    def fun(s, y, p):
        prof = profile(p[0])
        t = s * p[0]
        a = prof.force(t) / (mass * prof.height(t))
        return np.vstack((p[0] * y[1], p[0] * a * y[0]))

    def bc(ya, yb, p):
        return np.array([ya[0] - x0, ya[1] - v0, yb[0] + x0])

    s = np.linspace(0.0, 1.0, nodes)
    guess = np.vstack((x0 * (1.0 - 2.0 * s), np.full_like(s, v0)))
    raw = solve_bvp(fun, bc, s, guess, p=[t_guess], tol=tol, max_nodes=100_000, bc_tol=tol)
    if raw.status != 0 or not raw.p[0] > 0:
        raise SimulationFailure(
            "bvp_failed",
            "stance",
            0.0,
            f"solve_bvp did not converge: {raw.message} (T = {raw.p[0]:.4g} s)",
            np.array([x0, v0, y0, vy0]),
        )
    prof = profile(float(raw.p[0]))
    if np.min(prof.height(np.linspace(0.0, prof.duration, 201))) <= 0:
        raise SimulationFailure(
            "body_hits_ground", "stance", 0.0, "the designed CoM height reaches the ground"
        )
    return HorizontalMotion(prof, x0, v0, raw, time.perf_counter() - t_start)


# --------------------------------------------------------------------------------------------
# Steps 4-5: inverse kinematics and inverse dynamics
# --------------------------------------------------------------------------------------------


def _as_rows(a, width: int) -> np.ndarray:
    a = np.asarray(a, float)
    return a.reshape(-1, width) if a.ndim < 2 else a


def stance_inverse_kinematics(
    chain: PlanarChain, com: np.ndarray, q_upper: np.ndarray, branch: float
) -> np.ndarray:
    """Link angles that put the CoM at ``com`` with links 3..n at ``q_upper`` (step 4).

    Parameters
    ----------
    chain : PlanarChain
        n >= 3 links.
    com : array (N, 2) or (2,)
        m, CoM relative to the foot.
    q_upper : array (N, n - 2) or (n - 2,)
        rad, the prescribed angles of links 3..n.
    branch : float
        Sign of q_1 - q_2 (the side the knee bends to).

    Returns
    -------
    ndarray (N, n)
        rad.

    Raises
    ------
    SimulationFailure
        ``ik_unreachable``: the CoM is out of the legs' reach (|cos(q_1 - q_2)| > 1).
    """
    n = chain.n
    if n < 3:
        raise ConfigError("chain", "Kajita's pattern needs a shank, a thigh and an upper body")
    c = _as_rows(com, 2)
    qu = _as_rows(q_upper, n - 2)
    w = chain.w
    mtot = chain.total_mass
    p = mtot * c - np.column_stack(
        (np.sin(qu) @ w[2:], np.cos(qu) @ w[2:]),
    )
    w1, w2 = w[0], w[1]
    cosd = (np.sum(p * p, axis=1) - w1 * w1 - w2 * w2) / (2.0 * w1 * w2)
    if np.any(np.abs(cosd) > 1.0):
        i = int(np.argmax(np.abs(cosd) > 1.0))
        raise SimulationFailure(
            "ik_unreachable",
            "stance",
            0.0,
            f"the CoM is out of reach of the legs (cos(q1 - q2) = {cosd[i]:.6g}, sample {i})",
            np.concatenate((c[i], qu[i])),
        )
    d = np.sign(branch) * np.arccos(cosd)
    q1 = np.arctan2(p[:, 0], p[:, 1]) + np.arctan2(w2 * np.sin(d), w1 + w2 * np.cos(d))
    return np.column_stack((q1, q1 - d, qu))


def _jacobians(chain: PlanarChain, q: np.ndarray) -> np.ndarray:
    """CoM Jacobians, shape (N, 2, n)."""
    w, mtot = chain.w, chain.total_mass
    return np.stack((w * np.cos(q), -w * np.sin(q)), axis=1) / mtot


def stance_rates(
    chain: PlanarChain, q: np.ndarray, dcom: np.ndarray, dq_upper: np.ndarray
) -> np.ndarray:
    """Link rates from ``J_12 q_12' = c' - J_up q_up'`` (step 4), shape (N, n), rad/s."""
    q = _as_rows(q, chain.n)
    jac = _jacobians(chain, q)
    dqu = _as_rows(dq_upper, chain.n - 2)
    rhs = _as_rows(dcom, 2) - np.einsum("nij,nj->ni", jac[:, :, 2:], dqu)
    return np.column_stack((np.linalg.solve(jac[:, :, :2], rhs[..., None])[..., 0], dqu))


def stance_accelerations(
    chain: PlanarChain,
    q: np.ndarray,
    dq: np.ndarray,
    ddcom: np.ndarray,
    ddq_upper: np.ndarray,
) -> np.ndarray:
    """Link accelerations from ``J_12 q_12'' = c'' - J' q' - J_up q_up''`` (step 4), rad/s^2."""
    n = chain.n
    q = _as_rows(q, n)
    dq = _as_rows(dq, n)
    jac = _jacobians(chain, q)
    w, mtot = chain.w, chain.total_mass
    dq2 = dq * dq
    drift = -np.column_stack(((np.sin(q) * dq2) @ w, (np.cos(q) * dq2) @ w)) / mtot
    ddqu = _as_rows(ddq_upper, n - 2)
    rhs = _as_rows(ddcom, 2) - drift - np.einsum("nij,nj->ni", jac[:, :, 2:], ddqu)
    return np.column_stack((np.linalg.solve(jac[:, :, :2], rhs[..., None])[..., 0], ddqu))


def joint_torques_from_generalized(gen: np.ndarray) -> np.ndarray:
    """Joint torques (ankle, knee, hip, ...) from the generalized forces T (step 5).

    ``T_i = tau_(joint below i) - tau_(joint above i)`` with no joint above the top link, so the
    torque of the joint below link i is ``sum_{k>=i} T_k``.  Shape (N, n), N m.
    """
    gen = np.asarray(gen, float)
    return np.flip(np.cumsum(np.flip(gen, axis=-1), axis=-1), axis=-1)


def _inverse_dynamics(chain: PlanarChain, q, dq, ddq) -> np.ndarray:
    """T = D(q) q'' + H(q, q') q' + G(q) row by row, shape (N, n), N m."""
    cm, w, g = chain.cmat, chain.w, chain.gravity
    diff = q[:, :, None] - q[:, None, :]
    dmat = cm * np.cos(diff)
    hmat = cm * np.sin(diff)
    return (
        np.einsum("nij,nj->ni", dmat, ddq)
        + np.einsum("nij,nj->ni", hmat, dq * dq)
        - g * w * np.sin(q)
    )


# --------------------------------------------------------------------------------------------
# The stance pattern
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class StanceSample:
    """Kajita's stance at N instants (arrays with N rows; SI units).

    Attributes
    ----------
    t : (N,) s.  com, dcom, ddcom : (N, 2) m, m/s, m/s^2 relative to the foot.
    q, dq, ddq : (N, n) rad, rad/s, rad/s^2.  generalized : (N, n) N m, T = D q'' + bias.
    torques : (N, n) N m, (ankle, knee, hip, ...).  grf : (N, 2) N, M (c'' + g e_y).
    """

    t: np.ndarray
    com: np.ndarray
    dcom: np.ndarray
    ddcom: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    generalized: np.ndarray
    torques: np.ndarray
    grf: np.ndarray


@dataclass(frozen=True)
class KajitaStance:
    """The designed stance (steps 1-5): CoM from the BVP, joints from IK and inverse dynamics.

    Attributes
    ----------
    chain : PlanarChain
    touchdown : TouchdownState
    horizontal : HorizontalMotion
        The BVP solution (and the vertical profile at its duration).
    upper : CubicProfile
        Links 3..n over the stance, time since touchdown.
    branch : float
        Sign of q_1 - q_2.
    """

    chain: PlanarChain
    touchdown: TouchdownState
    horizontal: HorizontalMotion
    upper: CubicProfile
    branch: float

    @property
    def duration(self) -> float:
        return self.horizontal.duration

    @property
    def vertical(self) -> VerticalForceProfile:
        return self.horizontal.vertical

    def upper_motion(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, q', q'') of links 3..n at times t, each (N, n - 2)."""
        t = np.atleast_1d(np.asarray(t, float))[:, None]
        a = self.upper.coeffs
        q = a[:, 0] + t * (a[:, 1] + t * (a[:, 2] + t * a[:, 3]))
        dq = a[:, 1] + t * (2.0 * a[:, 2] + 3.0 * t * a[:, 3])
        ddq = 2.0 * a[:, 2] + 6.0 * t * a[:, 3]
        return q, dq, ddq

    def com_motion(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Designed CoM position, velocity, acceleration relative to the foot, each (N, 2)."""
        t = np.atleast_1d(np.asarray(t, float))
        x, vx = self.horizontal.state(t)
        v = self.vertical
        ax = self.horizontal.acceleration(t, x)
        return (
            np.column_stack((x, v.height(t))),
            np.column_stack((vx, v.velocity(t))),
            np.column_stack((ax, v.acceleration(t))),
        )

    def evaluate(self, t) -> StanceSample:
        """Everything at times t (s since touchdown, within [0, T])."""
        t = np.atleast_1d(np.asarray(t, float))
        ch = self.chain
        c, dc, ddc = self.com_motion(t)
        qu, dqu, ddqu = self.upper_motion(t)
        q = stance_inverse_kinematics(ch, c, qu, self.branch)
        dq = stance_rates(ch, q, dc, dqu)
        ddq = stance_accelerations(ch, q, dq, ddc, ddqu)
        gen = _inverse_dynamics(ch, q, dq, ddq)
        grf = ch.total_mass * (ddc + np.array([0.0, ch.gravity]))
        return StanceSample(
            t, c, dc, ddc, q, dq, ddq, gen, joint_torques_from_generalized(gen), grf
        )


def design_stance(
    chain: PlanarChain,
    touchdown: TouchdownState,
    upper_takeoff: tuple[np.ndarray, np.ndarray] | None = None,
    design: KajitaDesign = KajitaDesign(),
    horizontal: HorizontalMotion | None = None,
) -> KajitaStance:
    """Kajita's stance from ``touchdown`` (steps 1-5 of the module docstring).

    Parameters
    ----------
    chain : PlanarChain
    touchdown : TouchdownState
        Foot at rest at the origin.
    upper_takeoff : (angles, rates) of links 3..n at takeoff, optional
        rad, rad/s; default: their touchdown angles and rates.
    design : KajitaDesign
    horizontal : HorizontalMotion, optional
        A BVP solution to reuse (it depends on the touchdown CoM state only).
    """
    q0, dq0 = touchdown.q, touchdown.dq
    if horizontal is None:
        horizontal = solve_horizontal_bvp(
            chain.total_mass,
            chain.gravity,
            chain.com(q0),
            chain.com_velocity(q0, dq0),
            design.force_floor,
            tol=design.bvp_tol,
            nodes=design.bvp_nodes,
        )
    branch = float(np.sign(q0[0] - q0[1]))
    if branch == 0.0:
        raise ConfigError("touchdown.theta", "the knee is straight (q1 = q2): no IK branch")
    if upper_takeoff is None:
        upper_takeoff = (q0[2:], dq0[2:])
    upper = CubicProfile.hermite(
        q0[2:], dq0[2:], upper_takeoff[0], upper_takeoff[1], horizontal.duration
    )
    return KajitaStance(chain, touchdown, horizontal, upper, branch)


# --------------------------------------------------------------------------------------------
# Steps 6-7: the flight and the whole hop
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class KajitaHop:
    """One hop of Kajita's pattern: designed stance, then the main method's flight.

    Attributes
    ----------
    problem : HopProblem
        Model, touchdown state, flight target and flight-time rule (as for :func:`simulate_hop`).
    design : KajitaDesign
    stance : KajitaStance
    flight : PhaseResult
        The flight from Kajita's takeoff (``raw``: solve_ivp output; ``model``: FlightDynamics).
    plan : CubicProfile
        The flight cubics.
    torso_solve : RootResults or None
        Raw ``scipy.optimize.root_scalar`` output of step 7, with ``residual`` (rad) added (None
        when ``torso_takeoff`` was given).
    takeoff, next_touchdown, residual : dict
        As in :class:`~slipgait.simulation.hop.HopResult`.
    timings : dict
        s: ``bvp``, ``torso``, ``flight``, ``total`` (wall times of this call).
    """

    problem: HopProblem
    design: KajitaDesign
    stance: KajitaStance
    flight: PhaseResult
    plan: CubicProfile
    torso_solve: object | None
    takeoff: dict
    next_touchdown: dict
    residual: dict
    timings: dict

    @property
    def cycle_time(self) -> float:
        return self.flight.t1


def _takeoff_state(stance: KajitaStance) -> tuple[np.ndarray, np.ndarray]:
    s = stance.evaluate(np.array([stance.duration]))
    return s.q[0], s.dq[0]


def _momentum_rate(stance_for, theta: float, target_momentum: float, chain: PlanarChain) -> float:
    """The top link's takeoff rate that gives the takeoff the angular momentum about the CoM
    ``target_momentum`` (it is affine in that rate: two evaluations give it exactly)."""
    moments = []
    for rate in (0.0, 1.0):
        q, dq = _takeoff_state(stance_for((theta, rate)))
        moments.append(chain.angular_momentum_about_com(q, dq))
    return (target_momentum - moments[0]) / (moments[1] - moments[0])


def _periodic_torso(problem: HopProblem, stance_for, t_stance: float, tol: float):
    """Step 7: the top link's takeoff (angle, rate) that brings it back to the target state.

    The angular momentum about the CoM is conserved in flight, and it is affine in the top
    link's rate, so for each takeoff angle the rate is fixed by L(takeoff) = L(target); the
    remaining condition, the top angle at the end of the flight plan, is one equation in one
    unknown, solved by the secant method (``scipy.optimize.root_scalar``).  The rate then
    matches too: with the other angles and rates at their targets, L fixes it.
    """
    ch = problem.chain
    target = problem.flight_target
    l_target = ch.angular_momentum_about_com(target.q, target.dq)

    def takeoff_of(theta):
        return np.array([theta, _momentum_rate(stance_for, theta, l_target, ch)])

    def angle_error(theta):
        z = takeoff_of(theta)
        q_to, dq_to = _takeoff_state(stance_for(z))
        fl, _ = simulate_flight(problem, q_to, dq_to, t_stance, 0.0, "plan_end")
        return fl.final_state[0] - target.q[-1]

    theta0 = float(target.q[-1])
    try:
        raw = root_scalar(angle_error, x0=theta0, x1=theta0 - 0.05, method="secant", xtol=1e-14)
    except SimulationFailure as exc:
        raise SimulationFailure(
            "no_periodic_torso",
            "stance",
            t_stance,
            f"the torso periodicity solve reached a failing flight ({exc.kind})",
        ) from exc
    raw.residual = float(abs(angle_error(raw.root)))
    raw.function_calls += 1
    if not (raw.converged and raw.residual <= tol):
        raise SimulationFailure(
            "no_periodic_torso",
            "stance",
            t_stance,
            f"no torso takeoff angle returns the torso to its touchdown angle to {tol:g} rad: "
            f"residual {raw.residual:.3e} ({raw.flag})",
            np.array([raw.root]),
        )
    return takeoff_of(raw.root), raw


def kajita_hop(problem: HopProblem, design: KajitaDesign = KajitaDesign()) -> KajitaHop:
    """Generate one hop of Kajita's pattern from ``problem.touchdown``.

    The stance is designed (BVP, IK, inverse dynamics), the torso's takeoff state solved for
    periodicity unless ``design.torso_takeoff`` is given, and the flight simulated with the main
    method's cubic planning toward ``problem.flight_target`` until the foot reaches the ground.

    Raises
    ------
    ConfigError
        The touchdown state cannot start Kajita's stance.
    SimulationFailure
        The BVP, the IK, the torso solve (``no_periodic_torso``) or the flight failed.
    """
    t_start = time.perf_counter()
    ch = problem.chain
    n = ch.n
    td = problem.touchdown
    target = problem.flight_target
    base = design_stance(ch, td, None, design)
    horizontal = base.horizontal
    t_bvp = time.perf_counter() - t_start
    q_mid_to, dq_mid_to = td.q[2 : n - 1], td.dq[2 : n - 1]
    t_stance = horizontal.duration

    def stance_for(z) -> KajitaStance:
        qa = np.append(q_mid_to, z[0])
        dqa = np.append(dq_mid_to, z[1])
        return design_stance(ch, td, (qa, dqa), design, horizontal)

    torso_raw = None
    t1 = time.perf_counter()
    if design.torso_takeoff is None:
        z, torso_raw = _periodic_torso(problem, stance_for, t_stance, design.torso_tol)
    else:
        z = np.asarray(design.torso_takeoff, float)
    stance = stance_for(z)
    t_torso = time.perf_counter() - t1
    t2 = time.perf_counter()
    q_to, dq_to = _takeoff_state(stance)
    flight, plan = simulate_flight(problem, q_to, dq_to, t_stance, 0.0, "touchdown")
    t_flight = time.perf_counter() - t2
    dyn = flight.model
    tau_td = flight.t1 - flight.t0
    ytd = flight.final_state
    q_td, dq_td, _ = dyn.full_state(tau_td, ytd)
    foot_vel = ytd[4:6]
    eq11 = np.array(
        [q_td[-1] - target.q[-1], dq_td[-1] - target.dq[-1], ytd[3], foot_vel[1], foot_vel[0]]
    )
    full = np.concatenate((q_td - target.q, dq_td - target.dq, foot_vel))
    return KajitaHop(
        problem=problem,
        design=design,
        stance=stance,
        flight=flight,
        plan=plan,
        torso_solve=torso_raw,
        takeoff={
            "time_s": t_stance,
            "theta": q_to.tolist(),
            "dtheta": dq_to.tolist(),
            "com_position": ch.com(q_to).tolist(),
            "com_velocity": ch.com_velocity(q_to, dq_to).tolist(),
        },
        next_touchdown={
            "time_s": flight.t1,
            "theta": q_td.tolist(),
            "dtheta": dq_td.tolist(),
            "foot_position": ytd[2:4].tolist(),
            "foot_velocity": foot_vel.tolist(),
        },
        residual={
            "eq11": eq11.tolist(),
            "eq11_labels": ["theta_top", "dtheta_top", "foot_y", "foot_vy", "foot_vx"],
            "eq11_norm": float(np.linalg.norm(eq11)),
            "full": full.tolist(),
            "full_norm": float(np.linalg.norm(full)),
            "touchdown_time_minus_plan_s": float(tau_td - plan.duration),
        },
        timings={
            "bvp": t_bvp,
            "torso": t_torso,
            "flight": t_flight,
            "total": time.perf_counter() - t_start,
        },
    )


# --------------------------------------------------------------------------------------------
# Sampling into the trajectory contract
# --------------------------------------------------------------------------------------------


def kajita_columns(chain: PlanarChain) -> list[str]:
    """Columns of ``kajita_trajectory.csv``: the main trajectory contract plus ``tau_ankle``."""
    from slipgait.analysis.trajectory import trajectory_columns

    return trajectory_columns(chain) + ["tau_ankle"]


def _grid(t0: float, t1: float, rate: float) -> np.ndarray:
    """Uniform grid from t0 at ``rate`` Hz, ending exactly at t1 (as in the main trajectory)."""
    n = int(np.floor((t1 - t0) * rate + 1e-9))
    ts = t0 + np.arange(n + 1) / rate
    ts = ts[ts < t1 - 1e-12]
    return np.append(ts, t1)


def sample_kajita_hop(hop: KajitaHop, sample_rate: float = 10_000.0) -> dict[str, np.ndarray]:
    """Sample the hop into the columns of :func:`kajita_columns` (hop 0; SI units, radians).

    Rows as in :func:`slipgait.analysis.trajectory.sample_hops`: a uniform grid plus every
    event, the takeoff instant twice (end of stance, start of flight).  There is no SLIP: the
    ``slip_*`` columns are NaN.  ``tau_ankle`` is zero in flight (the foot is free).
    """
    from slipgait.analysis.trajectory import FLIGHT, STANCE, torque_names

    ch = hop.problem.chain
    n = ch.n
    st = hop.stance
    s = st.evaluate(_grid(0.0, st.duration, sample_rate))
    ns = s.t.size
    fl = hop.flight
    dyn = fl.model
    tf = _grid(fl.t0, fl.t1, sample_rate)
    nf = tf.size
    qf = np.empty((nf, n))
    dqf = np.empty((nf, n))
    ddqf = np.empty((nf, n))
    uf = np.empty((nf, n - 1))
    yf = np.empty((nf, 6))
    aff = np.empty((nf, 2))
    for k, t in enumerate(tf):
        y = fl.state(t)
        qf[k], dqf[k], ddqf[k], aff[k], uf[k] = dyn.solve(t - fl.t0, y)
        yf[k] = y
    q = np.vstack((s.q, qf))
    dq = np.vstack((s.dq, dqf))
    ddq = np.vstack((s.ddq, ddqf))
    foot = np.vstack((np.zeros((ns, 2)), yf[:, 2:4]))
    vfoot = np.vstack((np.zeros((ns, 2)), yf[:, 4:6]))
    afoot = np.vstack((np.zeros((ns, 2)), aff))
    torques = np.vstack((s.torques, np.column_stack((np.zeros(nf), uf))))
    grf = np.vstack((s.grf, np.zeros((nf, 2))))
    rows = ns + nf
    out: dict[str, np.ndarray] = {
        "t": np.concatenate((s.t, tf)),
        "hop": np.zeros(rows, dtype=int),
        "phase": np.array([STANCE] * ns + [FLIGHT] * nf),
    }
    for i in range(n):
        out[f"theta{i + 1}"] = q[:, i]
    for i in range(n):
        out[f"dtheta{i + 1}"] = dq[:, i]
    for i in range(n):
        out[f"ddtheta{i + 1}"] = ddq[:, i]
    com = np.array([ch.com(qi) for qi in q]) + foot
    vcom = np.array([ch.com_velocity(qi, dqi) for qi, dqi in zip(q, dq, strict=True)]) + vfoot
    polar = np.array([ch.polar(qi, dqi) for qi, dqi in zip(q, dq, strict=True)])
    nan = np.full(rows, np.nan)
    out["foot_x"], out["foot_y"] = foot[:, 0], foot[:, 1]
    out["com_x"], out["com_y"] = com[:, 0], com[:, 1]
    out["com_vx"], out["com_vy"] = vcom[:, 0], vcom[:, 1]
    out["rho"], out["psi"] = polar[:, 0], polar[:, 1]
    out["slip_r"], out["slip_phi"] = nan, nan.copy()
    for j, name in enumerate(torque_names(ch)):
        out[f"tau_{name}"] = torques[:, j + 1]
    out["grf_x"], out["grf_y"] = grf[:, 0], grf[:, 1]
    out["slip_grf_x"], out["slip_grf_y"] = nan.copy(), nan.copy()
    out["foot_vx"], out["foot_vy"] = vfoot[:, 0], vfoot[:, 1]
    out["foot_ax"], out["foot_ay"] = afoot[:, 0], afoot[:, 1]
    out["rho_dot"], out["psi_dot"] = polar[:, 2], polar[:, 3]
    out["slip_dr"], out["slip_dphi"] = nan.copy(), nan.copy()
    out["angular_momentum"] = np.array(
        [ch.angular_momentum_about_com(qi, dqi) for qi, dqi in zip(q, dq, strict=True)]
    )
    out["kinetic_energy"] = np.array(
        [ch.kinetic_energy(qi, dqi, vi) for qi, dqi, vi in zip(q, dq, vfoot, strict=True)]
    )
    out["potential_energy"] = np.array(
        [ch.potential_energy(qi, fi[1]) for qi, fi in zip(q, foot, strict=True)]
    )
    out["tau_ankle"] = torques[:, 0]
    return out
