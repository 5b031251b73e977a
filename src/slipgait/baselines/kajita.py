r"""Kajita et al.'s running pattern generation (ICRA 2002) on the paper's biped with a real foot.

The comparison method of the paper's section 5 (Figs. 9-11): S. Kajita, T. Nagasaki, K. Yokoi,
K. Kaneko, K. Tanie, "Running pattern generation for a humanoid robot", ICRA 2002.

What the sources available here say, and what is our choice
------------------------------------------------------------
The ICRA paper's full text is not available to this project, and searching the stored pages,
documentation and code did not find it.  What was found and used:

* the paper's abstract (a stored index page of the paper): "A method of running pattern
  generation for a humanoid robot using the dynamics of a simple inverted pendulum is proposed.
  The dynamic simulation using a model of an actual humanoid robot shows that the robot can run
  by applying a generated pattern with slight modifications";
* Meghdari et al. 2008, sec. 5-6 (``shared/paper``): both methods "utilize the CoM trajectory to
  design the joint profiles"; in Kajita's the vertical ground force is *discontinuous*, the
  ankle torque "not necessarily zero", the step longer (over 12 cm), and the method "requires
  solving differential equations with boundary conditions";
* method.md sec. 6 (the project's restatement of that description): an inverted pendulum, point
  mass on a massless telescopic leg with no pivot torque; a prescribed vertical-force profile
  over the stance; a two-point boundary value problem for the horizontal motion; joint angles by
  inverse kinematics;
* Kajita et al., "Resolved momentum control: humanoid motion planning based on the linear and
  angular momentum", IROS 2003 (title and venue from a stored bibliography): the same group's
  way of making a whole robot follow such a model, by resolving the joint motion from the
  reference linear and angular momentum.  Its content here is from our reading of that work,
  not from stored text.

Our reading, step by step ("source" = from the items above; "choice" = ours, with the reason)
--------------------------------------------------------------------------------------------
0. **The robot** (choice): the paper's three-link biped (Table 1) with a massless flat foot of
   length ``l`` (:class:`Foot`, default 4 cm, 40 % of the shank), the ankle at its middle and at
   ground level.  In stance the foot lies flat; the ground's moment on it is an ankle torque,
   bounded by the centre of pressure (CoP) ``p`` staying on the sole::

       tau_ankle = -p F_y,   |p| <= l / 2,   F_y >= 0     so   |tau_ankle| <= F_y l / 2

   (``tau_ankle`` positive in the +q sense, link 1's, like the knee and hip torques; a CoP ahead
   of the ankle pushes the shank back).  The ankle torque therefore vanishes wherever F_y does.
   In flight the foot is held level (massless, no torque).

1. **The model: a simple inverted pendulum** (source): a point mass M (the biped's 0.9 kg) on
   a massless telescopic leg pivoting at the CoP, with no torque about the pivot, so the ground
   force passes through the CoP and the CoM::

       F_x / F_y = (x - p) / y                       (CoM (x, y) relative to the ankle)

2. **Vertical: a prescribed ground-force profile** over the stance (source: a prescribed
   profile, discontinuous at its ends; the shape is our choice, as the source gives none)::

       F_y(t) = A [(1 - eps) sin(pi t / T) + eps],   0 <= t <= T

   ``eps`` (``force_floor``, default 0.2) is the jump at touchdown and takeoff as a fraction of
   the peak: Meghdari et al. report Kajita's force as discontinuous, and a half-sine (eps = 0)
   is the continuous limit.  A makes the impulse reverse the vertical CoM velocity, so the
   stance is vertically symmetric and the CoM leaves with the speed it landed with::

       int_0^T (F_y / M - g) dt = 2 v_y0  ->  A = M (g T + 2 v_y0) / (T (2 (1 - eps) / pi + eps))

   y(t), y'(t) are then closed-form (:class:`VerticalForceProfile`).

3. **Horizontal: a two-point boundary value problem** (source), solved with scipy's
   ``solve_bvp`` on s = t / T::

       x'' = F_y(t) (x - p(t)) / (M y(t)),   x(0) = -a,  x(T) = a,  2 a + x'(0) T_f = S

   The CoM crosses the foot symmetrically (choice), ``a`` is an unknown parameter, and the
   third condition makes the step ``S`` (stance excursion 2a plus the ballistic flight
   ``x'(0) T_f``; the symmetric stance gives ``x'(T) = x'(0)``) equal the design step.  With
   the CoP plan antisymmetric about T/2 the solution is symmetric, ``x(T - t) = -x(t)``.

4. **The CoP (ZMP) plan** (choice): ``p(t) = c_p (l / 2) (2 t / T - 1)``, from heel side to toe
   side; ``c_p`` (``cop_travel``, default 0: the pendulum pivots at the ankle, the support point
   of Kajita's linear-inverted-pendulum walking patterns) must lie in [0, 1], so the CoP never
   leaves the sole.

5. **Torso and angular momentum: resolved momentum** (source for the principle, choice for the
   reference): the point-mass model has no angular momentum about its CoM, so the ground force
   of step 1 exerts no moment about the CoM.  The whole biped follows the model when its
   angular momentum about the CoM, ``L = A(q) q'``, stays at a constant reference ``L_ref``
   while its CoM follows the pattern (``dL/dt = 0`` is what the model needs; the value of
   ``L_ref`` is step 8's).
   For three links that is three equations on three rates, so the torso is not prescribed: it
   is resolved with the legs::

       [ J_c(q) ] q'  = [ c'(t) ]        [ J_c ] q'' = [ c'' - J_c' q'     ]
       [ A(q)   ]       [ L_ref ]        [ A   ]       [ -(d/dt A) q'      ]

   with ``A(q) = -1^T D(q) - M (x J_y - y J_x)`` (the angular momentum about the foot minus
   that of the CoM; :func:`momentum_row`).  The shank and thigh follow from the CoM by closed
   inverse kinematics (:func:`stance_inverse_kinematics`), the torso angle by integrating its
   resolved rate (``solve_ivp``, DOP853).  Then ``dL/dt = 0``, the ground force passes through
   the CoM, and the CoP *is* the plan ``p(t)``: the foot bound holds by construction, and the
   tests check it on the inverse dynamics.  The alternative reading, an upper body on a
   prescribed posture (method.md sec. 6, and probably what Meghdari et al. ran, since their Fig.
   11 shows an ankle torque), makes ``dL/dt`` non-zero where F_y = 0: an ankle torque without a
   normal force, which no foot can apply (the previous reconstruction here needed -0.46 N m at
   touchdown with F_y = 0).

6. **Joint torques by inverse dynamics** (source): ``T = D(q) q'' + H(q, q') q' + G(q)`` with
   ``T = (tau_ankle - tau_knee, tau_knee - tau_hip, tau_hip)``, so the torque of the joint below
   link i is ``sum_{k>=i} T_k`` (:func:`joint_torques_from_generalized`); the ground force is
   ``M (c'' + g e_y)``, and ``p = -tau_ankle / F_y`` is reported as the CoP trajectory.

7. **Flight** (choice): the SLIP method's own flight planning (:func:`simulate_flight`), with
   the target gait's own flight profile (``target.problem.profile``: for a gait at a requested
   speed, ``find_gait``'s quintic with that gait's four offsets; for the default gait, the
   paper's cubic): shank and thigh on that profile from Kajita's takeoff to Kajita's touchdown
   state, torso and foot from the dynamics, ballistic flight time.  Both methods therefore plan
   their flights by the same rule, and the two differ only in their stance (and in the takeoff
   and touchdown states their stances produce, so the two flights are close, not identical).
   The source's flight (swing-leg planning of a two-legged robot) is not described in what was
   found.

8. **Periodicity and the design target** (choice): the pattern is designed to a
   :class:`GaitTarget`, measured on the SLIP method's periodic gait it is compared with: the
   same forward speed V, apex rise H (rise of the CoM in flight above its takeoff height), stance
   time T and so cycle time (``T_f = 2 sqrt(2 g H) / g``, ``S = V (T + T_f)``), and the same CoM
   height at touchdown.  The touchdown state follows from the pattern (CoM position and
   velocity, L_ref) and one free posture variable, the torso angle, which is solved (secant,
   ``scipy.optimize.root_scalar``) so that the torso is back at it at the end of the flight
   plan.  Then the whole touchdown state repeats (eq. 11): the rates by the conservation of L,
   the foot by the ballistic CoM.  The free variable: by default (``angular_momentum=None``)
   L_ref, with the torso angle at touchdown held at the target's; with ``angular_momentum``
   given, the torso angle.  L_ref = 0, the model's own value, has no sensible periodic
   pattern: at the default gait's target the torso drifts 5.6 mrad per hop, and only a torso
   leaning 0.67 rad forward (or 0.38 rad back, next to where the resolved rates turn
   singular) cancels it; the solved L_ref comes out 3 % below the SLIP gait's own.

Not reproduced: the source's robot is a humanoid with two legs and feet, ours a one-legged
hopper with the paper's three links; its "slight modifications" and the "five-component
controller" Meghdari et al. mention (a feedback stabilizer on the real robot) are not modelled:
this is the pattern, played open loop.

Coordinates are those of :mod:`slipgait.models.chain`: absolute angles from the vertical, CoM
relative to the foot (ankle), SI units.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.integrate import solve_bvp, solve_ivp
from scipy.optimize import OptimizeResult, root_scalar

from slipgait.analysis.trajectory import FLIGHT, STANCE, sample_grid, torque_names
from slipgait.analysis.trajectory import trajectory_columns as _main_columns
from slipgait.control.flight import FlightProfile, PolynomialProfile
from slipgait.errors import ConfigError, SimulationFailure
from slipgait.models.chain import PlanarChain, com_drift
from slipgait.simulation.hop import (
    HopProblem,
    PhaseResult,
    SimulationOptions,
    TouchdownState,
    simulate_flight,
)

__all__ = [
    "Foot",
    "KajitaDesign",
    "GaitTarget",
    "VerticalForceProfile",
    "CopPlan",
    "HorizontalMotion",
    "StanceSample",
    "KajitaStance",
    "KajitaHop",
    "solve_horizontal_bvp",
    "stance_inverse_kinematics",
    "momentum_row",
    "momentum_drift",
    "resolve_rates",
    "resolve_accelerations",
    "joint_torques_from_generalized",
    "design_stance",
    "kajita_pattern",
    "kajita_hop",
    "sample_kajita_hop",
    "kajita_columns",
    "ZERO_FORCE_FRACTION",
]


def _positive(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(name, f"must be a number, got {value!r}")
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(name, f"must be positive and finite, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class Foot:
    """A massless flat foot under the ankle (step 0).

    Attributes
    ----------
    length : float
        m, heel to toe; the ankle sits at its middle, at ground level.  Default 0.04 m (40 %
        of the 0.1 m shank).
    """

    length: float = 0.04

    def __post_init__(self) -> None:
        _positive("kajita.foot_length", self.length)

    @property
    def half_length(self) -> float:
        """m: the largest |CoP| the foot can carry."""
        return 0.5 * self.length


@dataclass(frozen=True)
class KajitaDesign:
    """Design parameters of Kajita's pattern (module docstring, steps 0-8).

    Attributes
    ----------
    foot : Foot
    force_floor : float
        eps in [0, 1): the vertical force at touchdown and takeoff as a fraction of its peak
        (step 2; default 0.2, a jump; 0 is the continuous half-sine).
    cop_travel : float
        c_p in [0, 1]: the CoP moves from -c_p l/2 at touchdown to +c_p l/2 at takeoff
        (step 4; default 0, the ankle).
    angular_momentum : float or None
        kg m^2/s, L_ref about the CoM (step 5); None (default): solved for periodicity with the
        torso angle at touchdown held at the target's; a value: the torso angle is solved.
    bvp_tol : float
        ``tol`` and ``bc_tol`` of ``solve_bvp``.
    bvp_nodes : int
        Initial mesh of ``solve_bvp`` on s in [0, 1].
    rtol, atol : float
        Tolerances of the torso-angle integration (DOP853).
    periodic_tol : float
        rad: required |torso angle at the end of the flight plan - at touchdown| (step 8).
    """

    foot: Foot = Foot()
    force_floor: float = 0.2
    cop_travel: float = 0.0
    angular_momentum: float | None = None
    bvp_tol: float = 1e-10
    bvp_nodes: int = 41
    rtol: float = 1e-11
    atol: float = 1e-12
    periodic_tol: float = 1e-10

    def __post_init__(self) -> None:
        if not isinstance(self.foot, Foot):
            raise ConfigError("kajita.foot", f"expected a Foot, got {self.foot!r}")
        f = self.force_floor
        if not (isinstance(f, (int, float)) and math.isfinite(f) and 0.0 <= f < 1.0):
            raise ConfigError("kajita.force_floor", f"must lie in [0, 1), got {f!r}")
        c = self.cop_travel
        if not (isinstance(c, (int, float)) and math.isfinite(c) and 0.0 <= c <= 1.0):
            raise ConfigError(
                "kajita.cop_travel", f"must lie in [0, 1] (a CoP on the foot), got {c!r}"
            )
        lref = self.angular_momentum
        if lref is not None and not (isinstance(lref, (int, float)) and math.isfinite(lref)):
            raise ConfigError("kajita.angular_momentum", f"must be finite or None, got {lref!r}")
        for key in ("bvp_tol", "rtol", "atol", "periodic_tol"):
            _positive(f"kajita.{key}", getattr(self, key))
        if not (isinstance(self.bvp_nodes, int) and self.bvp_nodes >= 5):
            raise ConfigError("kajita.bvp_nodes", f"must be an integer >= 5, got {self.bvp_nodes}")


@dataclass(frozen=True)
class GaitTarget:
    """What the pattern is designed to (step 8): numbers measured on the SLIP method's gait.

    Attributes
    ----------
    problem : HopProblem
        The SLIP method's periodic hop: the model, the numerical options, and (for
        ``angular_momentum=None`` and the knee branch) its touchdown state.
    speed : float
        m/s, step length / cycle time.
    apex_rise : float
        m, rise of the CoM in flight above its takeoff height, ``v_y^2 / (2 g)``.
    stance_time : float
        s.
    cycle_time : float
        s (stance + flight); the pattern's flight is ``2 sqrt(2 g H) / g``, equal to the
        target's ``cycle_time - stance_time`` for a ballistic flight.
    touchdown_com_height : float
        m, CoM height above the foot at touchdown.
    """

    problem: HopProblem
    speed: float
    apex_rise: float
    stance_time: float
    cycle_time: float
    touchdown_com_height: float

    def __post_init__(self) -> None:
        if not (isinstance(self.speed, (int, float)) and math.isfinite(self.speed)):
            raise ConfigError("target.speed", f"must be finite, got {self.speed!r}")
        for key in ("apex_rise", "stance_time", "cycle_time", "touchdown_com_height"):
            _positive(f"target.{key}", getattr(self, key))
        if not self.cycle_time > self.stance_time:
            raise ConfigError("target.cycle_time", "must exceed the stance time (a flight)")

    @property
    def flight_time(self) -> float:
        """s, the ballistic flight of the apex rise: 2 sqrt(2 g H) / g."""
        g = self.problem.chain.gravity
        return 2.0 * math.sqrt(2.0 * g * self.apex_rise) / g

    @property
    def step_length(self) -> float:
        """m, S = V (T + T_f)."""
        return self.speed * (self.stance_time + self.flight_time)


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


@dataclass(frozen=True)
class CopPlan:
    """The CoP (ZMP) over the stance (step 4): ``p(t) = h (2 t / T - 1)``, m from the ankle.

    Attributes
    ----------
    half_travel : float
        m, h = c_p l / 2 (the CoP is at -h at touchdown, +h at takeoff).
    duration : float
        s, T.
    """

    half_travel: float
    duration: float

    def position(self, t):
        """p(t), m."""
        return self.half_travel * (2.0 * np.asarray(t, float) / self.duration - 1.0)


# --------------------------------------------------------------------------------------------
# Step 3: the horizontal boundary value problem
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class HorizontalMotion:
    """Solution of the horizontal BVP (step 3).

    Attributes
    ----------
    vertical : VerticalForceProfile
    cop : CopPlan
    step_length : float
        m, S.
    flight_time : float
        s, T_f.
    raw : scipy ``solve_bvp`` result
        In the scaled time s = t / T, state (x, x'), parameter p = [a].
    wall_time_s : float
    """

    vertical: VerticalForceProfile
    cop: CopPlan
    step_length: float
    flight_time: float
    raw: OptimizeResult = field(repr=False)
    wall_time_s: float = 0.0

    @property
    def duration(self) -> float:
        """T, s."""
        return self.vertical.duration

    @property
    def half_excursion(self) -> float:
        """a, m: the CoM is at -a at touchdown and +a at takeoff."""
        return float(self.raw.p[0])

    def state(self, t) -> tuple[np.ndarray, np.ndarray]:
        """(x, x') at times t (s) from the collocation spline."""
        s = np.clip(np.asarray(t, float) / self.duration, 0.0, 1.0)
        y = self.raw.sol(s)
        return y[0], y[1]

    def acceleration(self, t, x=None) -> np.ndarray:
        """x'' = F_y (x - p) / (M y): the ODE's right-hand side (force through the CoP)."""
        if x is None:
            x, _ = self.state(t)
        v = self.vertical
        return v.force(t) * (x - self.cop.position(t)) / (v.mass * v.height(t))

    def boundary_residual(self) -> np.ndarray:
        """(x(0) + a, x(T) - a, 2a + x'(0) T_f - S, x'(T) - x'(0)): m, m, m, m/s."""
        x, v = self.state(np.array([0.0, self.duration]))
        a = self.half_excursion
        return np.array(
            [
                x[0] + a,
                x[1] - a,
                2 * a + v[0] * self.flight_time - self.step_length,
                v[1] - v[0],
            ]
        )


def solve_horizontal_bvp(
    vertical: VerticalForceProfile,
    cop: CopPlan,
    step_length: float,
    flight_time: float,
    tol: float = 1e-10,
    nodes: int = 41,
) -> HorizontalMotion:
    r"""Solve the inverted-pendulum BVP for the horizontal CoM motion (step 3).

    ``x'' = F_y (x - p) / (M y)`` on ``[0, T]`` with ``x(0) = -a``, ``x(T) = a`` and
    ``2 a + x'(0) T_f = S``, the half excursion ``a`` an unknown parameter; ``solve_bvp`` on
    s = t / T.

    Raises
    ------
    SimulationFailure
        ``bvp_failed`` (``solve_bvp`` did not converge) or ``body_hits_ground`` (the designed
        CoM height reaches the ground).
    """
    t_start = time.perf_counter()
    big_t = vertical.duration
    if np.min(vertical.height(np.linspace(0.0, big_t, 201))) <= 0:
        raise SimulationFailure(
            "body_hits_ground", "stance", 0.0, "the designed CoM height reaches the ground"
        )
    mass = vertical.mass

    def fun(s, y, p):
        t = s * big_t
        k = vertical.force(t) / (mass * vertical.height(t))
        return np.vstack((big_t * y[1], big_t * k * (y[0] - cop.position(t))))

    def bc(ya, yb, p):
        a = p[0]
        return np.array([ya[0] + a, yb[0] - a, 2 * a + ya[1] * flight_time - step_length])

    speed = step_length / (big_t + flight_time)
    a0 = 0.5 * speed * big_t
    s = np.linspace(0.0, 1.0, nodes)
    guess = np.vstack((a0 * (2.0 * s - 1.0), np.full_like(s, speed)))
    raw = solve_bvp(fun, bc, s, guess, p=[a0], tol=tol, max_nodes=100_000, bc_tol=tol)
    if raw.status != 0:
        raise SimulationFailure(
            "bvp_failed",
            "stance",
            0.0,
            f"solve_bvp did not converge: {raw.message} (a = {raw.p[0]:.4g} m)",
        )
    return HorizontalMotion(
        vertical, cop, step_length, flight_time, raw, time.perf_counter() - t_start
    )


# --------------------------------------------------------------------------------------------
# Step 5: inverse kinematics and resolved momentum
# --------------------------------------------------------------------------------------------


def _as_rows(a, width: int) -> np.ndarray:
    a = np.asarray(a, float)
    return a.reshape(-1, width) if a.ndim < 2 else a


def stance_inverse_kinematics(
    chain: PlanarChain, com: np.ndarray, q_upper: np.ndarray, branch: float
) -> np.ndarray:
    """Link angles that put the CoM at ``com`` with links 3..n at ``q_upper`` (step 5).

    A two-link problem with the first mass moments as link lengths: with
    ``P = M c - sum_{j>=3} w_j (sin q_j, cos q_j)``::

        cos(q_1 - q_2) = (|P|^2 - w_1^2 - w_2^2) / (2 w_1 w_2)
        q_1 = atan2(P_x, P_y) + atan2(w_2 sin d, w_1 + w_2 cos d),   q_2 = q_1 - d

    Parameters
    ----------
    chain : PlanarChain
        n >= 3 links.
    com : array (N, 2) or (2,)
        m, CoM relative to the foot.
    q_upper : array (N, n - 2) or (n - 2,)
        rad, the angles of links 3..n.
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
    p = mtot * c - np.column_stack((np.sin(qu) @ w[2:], np.cos(qu) @ w[2:]))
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
            (("com_x", "m"), ("com_y", "m"), *((f"theta{j + 3}", "rad") for j in range(n - 2))),
        )
    d = np.sign(branch) * np.arccos(cosd)
    q1 = np.arctan2(p[:, 0], p[:, 1]) + np.arctan2(w2 * np.sin(d), w1 + w2 * np.cos(d))
    return np.column_stack((q1, q1 - d, qu))


def momentum_row(chain: PlanarChain, q: np.ndarray) -> np.ndarray:
    """A(q), shape (n,): the angular momentum about the CoM is ``L = A(q) q'`` (step 5).

    ``A = -1^T D(q) - M (x J_y - y J_x)``: a rigid counter-clockwise turn of the pinned chain
    at rate w is ``q' = -w 1``, so ``-1^T D q'`` is the angular momentum about the foot; the
    CoM's own, ``M c x c'``, is taken off.  Tested against
    :meth:`~slipgait.models.chain.PlanarChain.angular_momentum_about_com`.
    """
    q = np.asarray(q, float)
    jac = chain.com_jacobian(q)
    c = chain.com(q)
    return -chain.mass_matrix(q).sum(axis=0) - chain.total_mass * (c[0] * jac[1] - c[1] * jac[0])


def momentum_drift(chain: PlanarChain, q: np.ndarray, dq: np.ndarray) -> float:
    """b(q, q'), kg m^2/s^2: ``dL/dt = A(q) q'' + b`` (step 5).

    ``b = -1^T D'(q, q') q' - M c x (J_c' q')``, with ``D'_ij = -c_ij sin(q_i - q_j)
    (q_i' - q_j')`` (``d/dt (M c x c') = M c x c''``, ``c'' = J_c q'' + J_c' q'``).
    """
    q = np.asarray(q, float)
    dq = np.asarray(dq, float)
    diff = q[:, None] - q[None, :]
    ddot = -chain.cmat * np.sin(diff) * (dq[:, None] - dq[None, :])
    c = chain.com(q)
    drift = com_drift(chain.w, chain.total_mass, q, dq)
    return float(-(ddot @ dq).sum() - chain.total_mass * (c[0] * drift[1] - c[1] * drift[0]))


def _resolve_matrix(chain: PlanarChain, q: np.ndarray) -> np.ndarray:
    mat = np.empty((3, 3))
    mat[:2] = chain.com_jacobian(q)
    mat[2] = momentum_row(chain, q)
    return mat


def resolve_rates(chain: PlanarChain, q: np.ndarray, dcom: np.ndarray, momentum: float):
    """q' from ``J_c q' = c'`` and ``A q' = L`` (step 5; three links), rad/s."""
    rhs = np.array([dcom[0], dcom[1], momentum])
    return np.linalg.solve(_resolve_matrix(chain, q), rhs)


def resolve_accelerations(
    chain: PlanarChain, q: np.ndarray, dq: np.ndarray, ddcom: np.ndarray, dmomentum: float = 0.0
):
    """q'' from ``J_c q'' = c'' - J_c' q'`` and ``A q'' = dL/dt - b`` (step 5), rad/s^2."""
    drift = com_drift(chain.w, chain.total_mass, np.asarray(q, float), np.asarray(dq, float))
    rhs = np.array(
        [
            ddcom[0] - drift[0],
            ddcom[1] - drift[1],
            dmomentum - momentum_drift(chain, q, dq),
        ]
    )
    return np.linalg.solve(_resolve_matrix(chain, q), rhs)


def joint_torques_from_generalized(gen: np.ndarray) -> np.ndarray:
    """Joint torques (ankle, knee, hip, ...) from the generalized forces T (step 6).

    ``T_i = tau_(joint below i) - tau_(joint above i)`` with no joint above the top link, so the
    torque of the joint below link i is ``sum_{k>=i} T_k``.  Shape (N, n), N m.
    """
    gen = np.asarray(gen, float)
    return np.flip(np.cumsum(np.flip(gen, axis=-1), axis=-1), axis=-1)


# --------------------------------------------------------------------------------------------
# The stance pattern
# --------------------------------------------------------------------------------------------

ZERO_FORCE_FRACTION = 1e-9
"""A vertical force below this fraction of the profile's amplitude counts as zero: the CoP
(0/0 there) is not reported, and the ankle torque must vanish."""


@dataclass(frozen=True)
class StanceSample:
    """Kajita's stance at N instants (arrays with N rows; SI units).

    Attributes
    ----------
    t : (N,) s.  com, dcom, ddcom : (N, 2) m, m/s, m/s^2 relative to the ankle.
    q, dq, ddq : (N, n) rad, rad/s, rad/s^2.  generalized : (N, n) N m, T = D q'' + bias.
    torques : (N, n) N m, (ankle, knee, hip).  grf : (N, 2) N, M (c'' + g e_y).
    cop : (N,) m, ``-tau_ankle / F_y`` from the ankle (NaN where F_y <=
    :data:`ZERO_FORCE_FRACTION` of the profile's amplitude, where it is 0/0).
    cop_plan : (N,) m, the planned p(t).
    momentum : (N,) kg m^2/s, L about the CoM from the angles and rates.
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
    cop: np.ndarray
    cop_plan: np.ndarray
    momentum: np.ndarray


@dataclass(frozen=True)
class KajitaStance:
    """The designed stance (steps 1-6).

    Attributes
    ----------
    chain : PlanarChain
    horizontal : HorizontalMotion
        The BVP solution, with the vertical profile and the CoP plan.
    momentum : float
        kg m^2/s, L_ref.
    branch : float
        Sign of q_1 - q_2.
    torso0 : float
        rad, the torso angle at touchdown.
    torso : scipy OdeResult
        The integration of the torso's resolved rate (dense ``sol``), time since touchdown.
    """

    chain: PlanarChain
    horizontal: HorizontalMotion
    momentum: float
    branch: float
    torso0: float
    torso: OptimizeResult = field(repr=False)

    @property
    def duration(self) -> float:
        return self.horizontal.duration

    @property
    def vertical(self) -> VerticalForceProfile:
        return self.horizontal.vertical

    def com_motion(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Designed CoM position, velocity, acceleration relative to the ankle, each (N, 2)."""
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
        q3 = self.torso.sol(np.clip(t, 0.0, self.duration))[0]
        q = stance_inverse_kinematics(ch, c, q3[:, None], self.branch)
        dq = np.array(
            [resolve_rates(ch, qi, di, self.momentum) for qi, di in zip(q, dc, strict=True)]
        )
        ddq = np.array(
            [resolve_accelerations(ch, a, b, e) for a, b, e in zip(q, dq, ddc, strict=True)]
        )
        gen = np.array(
            [ch.mass_matrix(a) @ e + ch.bias(a, b) for a, b, e in zip(q, dq, ddq, strict=True)]
        )
        torques = joint_torques_from_generalized(gen)
        grf = ch.total_mass * (ddc + np.array([0.0, ch.gravity]))
        loaded = grf[:, 1] > ZERO_FORCE_FRACTION * self.vertical.amplitude
        with np.errstate(divide="ignore", invalid="ignore"):
            cop = np.where(loaded, -torques[:, 0] / grf[:, 1], np.nan)
        mom = np.array([ch.angular_momentum_about_com(a, b) for a, b in zip(q, dq, strict=True)])
        return StanceSample(
            t,
            c,
            dc,
            ddc,
            q,
            dq,
            ddq,
            gen,
            torques,
            grf,
            cop,
            self.horizontal.cop.position(t),
            mom,
        )

    def touchdown_state(self) -> TouchdownState:
        s = self.evaluate(np.array([0.0]))
        return TouchdownState(tuple(s.q[0]), tuple(s.dq[0]))

    def takeoff_state(self) -> tuple[np.ndarray, np.ndarray]:
        s = self.evaluate(np.array([self.duration]))
        return s.q[0], s.dq[0]


def design_stance(
    chain: PlanarChain,
    horizontal: HorizontalMotion,
    torso0: float,
    momentum: float,
    branch: float,
    rtol: float = 1e-11,
    atol: float = 1e-12,
) -> KajitaStance:
    """Kajita's stance with the torso at ``torso0`` at touchdown (steps 5-6).

    The torso angle is integrated from its resolved rate (the third component of
    :func:`resolve_rates`, with shank and thigh from the inverse kinematics at each instant),
    so the CoM is on the pattern to round-off at every instant, not to the integrator's error.

    Raises
    ------
    ConfigError
        The chain is not the three-link biped.
    SimulationFailure
        ``ik_unreachable`` or ``torso_integration_failed``.
    """
    if chain.n != 3:
        raise ConfigError("chain", f"Kajita's pattern is built for three links, got {chain.n}")
    big_t = horizontal.duration
    vert = horizontal.vertical

    def rhs(t, z):
        x, vx = horizontal.state(t)
        c = np.array([float(x), float(vert.height(t))])
        dc = np.array([float(vx), float(vert.velocity(t))])
        q = stance_inverse_kinematics(chain, c, z, branch)[0]
        return resolve_rates(chain, q, dc, momentum)[2:]

    raw = solve_ivp(
        rhs, (0.0, big_t), [float(torso0)], method="DOP853", rtol=rtol, atol=atol, dense_output=True
    )
    if raw.status != 0:
        raise SimulationFailure(
            "torso_integration_failed", "stance", float(raw.t[-1]),
            "the torso's resolved rate could not be integrated (its step underflowed)",
            raw.y[:, -1], (("theta3", "rad"),),
        )  # fmt: skip
    return KajitaStance(chain, horizontal, float(momentum), float(branch), float(torso0), raw)


# --------------------------------------------------------------------------------------------
# Steps 7-8: the flight, periodicity and the whole hop
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class KajitaHop:
    """One hop of Kajita's pattern: designed stance, then the SLIP method's flight planning.

    Attributes
    ----------
    target : GaitTarget
    design : KajitaDesign
    problem : HopProblem
        The hop from Kajita's touchdown state (flight toward it, ballistic flight time).
    stance : KajitaStance
    flight : PhaseResult
        From Kajita's takeoff to the touchdown event (``raw``: solver output; ``model``:
        FlightDynamics).
    plan : PolynomialProfile
        The flight plan of shank and thigh, on the target gait's profile (step 7; the same
        ``FlightProfile`` as the SLIP method's hop: kind and offsets).
    solve : dict or None
        The periodicity solve of step 8: ``unknown`` (``torso_angle`` or ``angular_momentum``),
        ``value``, ``iterations``, ``function_calls``, ``residual_rad``, ``raw`` (scipy's
        RootResults); None when the pattern was generated from given values.
    takeoff, next_touchdown, residual : dict
        As in :class:`~slipgait.simulation.hop.HopResult`.
    timings : dict
        s: ``bvp``, ``solve``, ``stance``, ``flight``, ``total`` (wall times of this call).
    """

    target: GaitTarget
    design: KajitaDesign
    problem: HopProblem
    stance: KajitaStance
    flight: PhaseResult
    plan: PolynomialProfile
    solve: dict | None
    takeoff: dict
    next_touchdown: dict
    residual: dict
    timings: dict

    @property
    def cycle_time(self) -> float:
        return self.flight.t1

    @property
    def horizontal(self) -> HorizontalMotion:
        return self.stance.horizontal

    @property
    def flight_profile(self) -> FlightProfile:
        """The profile the flight was planned with: the target gait's (step 7)."""
        return self.problem.profile


def design_horizontal(target: GaitTarget, design: KajitaDesign) -> HorizontalMotion:
    """Steps 2-4 for ``target``: the vertical profile, the CoP plan and the BVP."""
    ch = target.problem.chain
    g = ch.gravity
    vy0 = math.sqrt(2.0 * g * target.apex_rise)
    vertical = VerticalForceProfile(
        ch.total_mass,
        g,
        target.touchdown_com_height,
        -vy0,
        target.stance_time,
        design.force_floor,
    )
    cop = CopPlan(design.cop_travel * design.foot.half_length, target.stance_time)
    return solve_horizontal_bvp(
        vertical,
        cop,
        target.step_length,
        target.flight_time,
        tol=design.bvp_tol,
        nodes=design.bvp_nodes,
    )


def _branch(target: GaitTarget) -> float:
    td = target.problem.touchdown
    branch = float(np.sign(td.theta[0] - td.theta[1]))
    if branch == 0.0:
        raise ConfigError("target.touchdown", "the knee is straight (q1 = q2): no IK branch")
    return branch


def _hop_problem(target: GaitTarget, stance: KajitaStance, options=None) -> HopProblem:
    td = stance.touchdown_state()
    try:
        return replace(
            target.problem,
            touchdown=td,
            target=None,
            flight_time=None,
            options=target.problem.options if options is None else options,
            profile=target.problem.profile,  # step 7: the gait's own flight profile
        )
    except ConfigError as exc:  # the designed touchdown is not one (CoM moving away, ...)
        raise SimulationFailure(
            "invalid_touchdown", "stance", 0.0, f"Kajita's touchdown state: {exc}"
        ) from None


def _plan_end_torso_error(target, design, horizontal, branch, torso0, momentum) -> float:
    """Torso angle at the end of the flight plan minus at touchdown (step 8), rad."""
    ch = target.problem.chain
    stance = design_stance(ch, horizontal, torso0, momentum, branch, design.rtol, design.atol)
    problem = _hop_problem(target, stance)
    q_to, dq_to = stance.takeoff_state()
    fl, _ = simulate_flight(problem, q_to, dq_to, stance.duration, 0.0, "plan_end")
    return float(fl.final_state[0] - torso0)


def kajita_pattern(
    target: GaitTarget,
    design: KajitaDesign,
    torso0: float,
    momentum: float,
    options: SimulationOptions | None = None,
    horizontal: HorizontalMotion | None = None,
) -> KajitaHop:
    """One hop of the pattern from given step-8 values (no periodicity solve).

    The BVP (unless ``horizontal`` is given), the stance with the torso at ``torso0`` (rad) and
    L_ref = ``momentum`` (kg m^2/s), then the flight from its takeoff to the touchdown event.
    ``options`` replaces the target's numerical options (e.g. the reference engine for timing).
    """
    t_start = time.perf_counter()
    ch = target.problem.chain
    branch = _branch(target)
    if horizontal is None:
        horizontal = design_horizontal(target, design)
    t_bvp = time.perf_counter() - t_start
    t1 = time.perf_counter()
    stance = design_stance(ch, horizontal, torso0, momentum, branch, design.rtol, design.atol)
    problem = _hop_problem(target, stance, options)
    q_to, dq_to = stance.takeoff_state()
    t_stance = time.perf_counter() - t1
    t2 = time.perf_counter()
    flight, plan = simulate_flight(problem, q_to, dq_to, stance.duration, 0.0, "touchdown")
    t_flight = time.perf_counter() - t2
    td = problem.touchdown
    dyn = flight.model
    ytd = flight.final_state
    q_td, dq_td, _ = dyn.full_state(flight.t1 - flight.t0, ytd)
    foot_vel = ytd[4:6]
    eq11 = np.array([q_td[-1] - td.q[-1], dq_td[-1] - td.dq[-1], ytd[3], foot_vel[1], foot_vel[0]])
    full = np.concatenate((q_td - td.q, dq_td - td.dq, foot_vel))
    return KajitaHop(
        target=target,
        design=design,
        problem=problem,
        stance=stance,
        flight=flight,
        plan=plan,
        solve=None,
        takeoff={
            "time_s": stance.duration,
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
            "touchdown_time_minus_plan_s": float(flight.t1 - flight.t0 - plan.duration),
        },
        timings={
            "bvp": t_bvp,
            "solve": 0.0,
            "stance": t_stance,
            "flight": t_flight,
            "total": time.perf_counter() - t_start,
        },
    )


def kajita_hop(target: GaitTarget, design: KajitaDesign = KajitaDesign()) -> KajitaHop:
    """Design Kajita's periodic pattern to ``target`` (steps 1-8) and generate its hop.

    Solves the BVP once, then the free step-8 variable (the torso angle at touchdown, or L_ref
    when ``design.angular_momentum`` is None) by the secant method so that the torso is back at
    its touchdown angle at the end of the flight plan; then the hop with the touchdown event.

    Raises
    ------
    ConfigError
        Bad design or target values.
    SimulationFailure
        The BVP, the IK, the flight, or the periodicity solve (``no_periodic_pattern``) failed.
    """
    t_start = time.perf_counter()
    horizontal = design_horizontal(target, design)
    t_bvp = time.perf_counter() - t_start
    branch = _branch(target)
    torso_target = float(target.problem.touchdown.theta[-1])
    if design.angular_momentum is None:
        unknown = "angular_momentum"

        def error(z):
            return _plan_end_torso_error(target, design, horizontal, branch, torso_target, z)

        x0, x1 = 0.0, 1e-3
    else:
        unknown = "torso_angle"
        lref = float(design.angular_momentum)

        def error(z):
            return _plan_end_torso_error(target, design, horizontal, branch, z, lref)

        x0, x1 = torso_target, torso_target - 0.02
    t1 = time.perf_counter()
    try:
        raw = root_scalar(error, x0=x0, x1=x1, method="secant", xtol=1e-14, maxiter=50)
        residual = abs(error(raw.root))
    except SimulationFailure as exc:
        raise SimulationFailure(
            "no_periodic_pattern",
            "flight",
            target.stance_time,
            f"the periodicity solve for the {unknown.replace('_', ' ')} reached a pattern that "
            f"fails ({exc.kind}: {exc.message})",
        ) from exc
    if not (raw.converged and residual <= design.periodic_tol):
        raise SimulationFailure(
            "no_periodic_pattern",
            "flight",
            target.stance_time,
            f"no {unknown.replace('_', ' ')} brings the torso back to its touchdown angle to "
            f"{design.periodic_tol:g} rad: residual {residual:.3e} ({raw.flag})",
        )
    t_solve = time.perf_counter() - t1
    if unknown == "torso_angle":
        torso0, lref = float(raw.root), float(design.angular_momentum)
    else:
        torso0, lref = torso_target, float(raw.root)
    hop = kajita_pattern(target, design, torso0, lref, horizontal=horizontal)
    timings = dict(hop.timings)
    timings.update(bvp=t_bvp, solve=t_solve, total=time.perf_counter() - t_start)
    solve = {
        "unknown": unknown,
        "value": float(raw.root),
        "iterations": int(raw.iterations),
        "function_calls": int(raw.function_calls) + 1,
        "residual_rad": float(residual),
        "raw": raw,
    }
    return replace(hop, solve=solve, timings=timings)


# --------------------------------------------------------------------------------------------
# Sampling into the trajectory contract
# --------------------------------------------------------------------------------------------


def kajita_columns(chain: PlanarChain) -> list[str]:
    """Columns of ``kajita_trajectory.csv``: the main trajectory contract plus ``tau_ankle``
    (N m) and ``cop_x`` (m, the CoP from the ankle in stance; empty in flight)."""
    return _main_columns(chain) + ["tau_ankle", "cop_x"]


def sample_kajita_hop(hop: KajitaHop, sample_rate: float = 4_000.0) -> dict[str, np.ndarray]:
    """Sample the hop into the columns of :func:`kajita_columns` (hop 0; SI units, radians).

    Rows as in :func:`slipgait.analysis.trajectory.sample_hops`: a uniform grid plus every
    event, the takeoff instant twice (end of stance, start of flight).  There is no SLIP: the
    ``slip_*`` columns are NaN.  ``tau_ankle`` is zero in flight (the foot is free) and
    ``cop_x`` NaN there.
    """
    ch = hop.problem.chain
    n = ch.n
    st = hop.stance
    s = st.evaluate(sample_grid(0.0, st.duration, sample_rate))
    ns = s.t.size
    fl = hop.flight
    dyn = fl.model
    tf = sample_grid(fl.t0, fl.t1, sample_rate)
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
    out["cop_x"] = np.concatenate((s.cop, np.full(nf, np.nan)))
    return out
