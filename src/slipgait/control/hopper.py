r"""The hopping controller as a robot would run it: measured state in, joint torques out.

One object, :class:`HoppingController`, runs the paper's two phase controllers and the
hop-to-hop feedback step by step on a *measured* state (link angles and rates, the foot's
position and velocity, a contact flag), whatever produces that state (MuJoCo in
:mod:`slipgait.validation.closed_loop`).  It holds no trajectory of our own simulation: its
only model state is the SLIP it integrates itself from each sensed touchdown, and the flight
plan it computes at each takeoff.  The equations are those of the simulation, called, not
copied:

* **Touchdown**: the contact flag rises after the foot has left the ground, or the flight plan
  ends (its polynomials reach the target posture), whichever comes first.  A foot that the
  plan lands at rest (eq. 11) meets the ground tangentially: it kisses it without loading it
  (a soft contact gives it no force to sense, a stiff one micronewtons), so the end of the
  plan is the controller's own touchdown, as it is the section on which the hop-to-hop
  feedback is designed; the SLIP, started there unloaded, loads the foot onto the ground as it
  compresses.  (``landing_tolerance`` restricts that to a foot within so many metres of the
  ground it last touched; default: any height.)  The measured state ``(q, q'^-)`` with the
  foot's measured velocity ``v_f`` is brought to the post-impact rates ``q'^+`` by the plastic
  impact of our model (:meth:`PlanarChain.foot_impact`) when the foot arrives moving down
  (identity for a foot at rest; ``impact_estimate=False`` uses the measured rates as they are;
  ``impact_model="leg"``: :func:`leg_impact` to the gait's angular momentum instead, the
  touchdown of a stance that regulates it, the straight landing's loop).
  The hop-to-hop feedback (:class:`~slipgait.control.stabilizer.HopFeedback`) maps
  ``x = (q, q'^+)`` to the coming hop's command (the flight's target posture and flight-time
  offset, the stance's k/m factor and rest-length preload).  The SLIP is re-initialised from
  the measured CoM in polar form about the foot (eqs. 16-19,
  :func:`~slipgait.control.sync.slip_initial_state`: rest length ``r0 = rho`` times the
  command's preload, so that without one the spring is unloaded and the tracking error zero).
* **Stance.**  The controller's SLIP (eqs. 14-15, :class:`~slipgait.slip.model.Slip`) is
  integrated once, at the touchdown, from its initial state to its own takeoff (``r = r0``
  moving outward) by ``scipy.integrate.solve_ivp`` (DOP853, rtol 1e-10, atol 1e-12, dense
  output): the SLIP does not depend on the biped, so integrating it alongside step by step
  would give the same function of time at more cost.  At each control instant the
  synchronization torques (eqs. 20-33, :meth:`SynchronizationController.control`) are computed
  from the *measured* ``(q, q')`` and the SLIP's state at the time since the touchdown.
* **Stance on a moving foot, angular momentum** (options of :class:`HopperGains`, off by
  default: the paper's stance above, bit for bit).  On a soft contact the foot sinks and
  creeps, so the ground force ``m (c'' + g)`` with ``c = f + p`` (``p`` the CoM about the
  foot, which eqs. 18-19 control) carries ``m f''``: it is off the leg and has a moment about
  the CoM, which changes the centroidal angular momentum ``L`` our model's central SLIP force
  keeps.  ``foot_motion="frame"``: the foot's acceleration ``a_f`` (finite difference of its
  measured velocity between control instants) enters the joint rows of the free chain's
  dynamics (eq. 8; the contact force acts on the foot's coordinates only),
  ``D q'' + N + M J_c^T a_f = Mt u``, and the SLIP, integrated alongside in the foot's frame
  (``p'' = F/m e_r - g e_y - a_f``), so that the ground force is the spring's, along the leg.
  ``momentum_gain = K_L > 0``: a tangential acceleration ``a_t = K_L (L_td - L) / (m r)`` of
  the reference (the SLIP integrated alongside) gives the ground force the moment ``m r a_t``
  about the CoM, ``L' = K_L (L_td - L)``, ``L_td`` the momentum of the touchdown state the
  feedback saw (what our model's stance keeps).
* **Takeoff**: when the controller's SLIP reaches its takeoff (the spring back at rest
  length: the SLIP's ground force, and so the tracked one, is zero there), or earlier when the
  contact has been lost after at least ``min_stance_fraction`` of the SLIP's stance.  The
  flight plan is computed from the measured takeoff state
  (:func:`~slipgait.control.flight.plan_flight`: the profile's polynomials toward the
  command's target).  Its duration is the rule of our simulation (the ballistic time for the
  CoM to come back to its height above the ground in the target posture, plus the command's
  offset) applied to the *measured* CoM: its height above the ground the foot last touched
  (the foot's height when the contact was first sensed in the stance) and its world velocity
  (the joints' contribution plus the foot's own: a soft contact that is still unloading at
  takeoff launches the foot).  In our simulation the foot is at rest on the ground at takeoff
  and the rule is the same.  A feedback that plans its landings (a command with a
  ``landing_speed``) needs a ``landing`` planner: ``landing(q, q', h_f, v_f, target, offset,
  (vx, speed), profile, flight_time) -> (target, flight time)`` (``h_f`` the foot's height
  above the ground it last touched), the model-based correction that makes the foot meet the
  ground at the plan's end at that velocity
  (:func:`slipgait.validation.closed_loop.landing_planner`); a planner may return the
  flight profile too, ``(target, flight time, profile)``, when it reshapes the plan.
* **Approach** (``landing_clearance = h_c > 0``, planned landings only; off by default).  With
  the plan's end as the touchdown, the foot's velocity at the contact is the plan's at the
  instant the ground is met, and the gaits at speed swing the foot in fast and stop it just at
  the ground: at 1.0 m/s MuJoCo's foot decelerates horizontally at ~350 m/s^2 over the last
  ms (3.3 m/s 12 ms before the plan's end, measured 2026-12-15), so a contact a step early or
  late lands it tenths of m/s off the commanded velocity.  With the approach the landing
  planner aims the foot at ``h_c`` above the ground at the plan's end, moving at the commanded
  landing velocity ``v_land = (vx, -speed)``; from there to the sensed contact (no plan-end
  touchdown) the torques give the free chain's foot ``a_f = K_v (v_land - v_f)`` (eq. 8 with
  the foot's acceleration given, the angles' accelerations and the torques unknown), a
  straight line at the landing velocity (downward at least :data:`APPROACH_MIN_SPEED`), so the
  contact's timing does not change the foot's velocity at it.  The approach ends at the sensed
  contact.
* **Flight.**  The plan's computed torques for the measured torso and foot state
  (:meth:`FlightDynamics.solve`, eqs. 8-10) plus a PD on the prescribed joints' tracking error,
  applied through the same flight dynamics at the measured posture (computed torque)::

      v = Kp (q_p^plan - q_p) + Kd (q_p'^plan - q_p')          (rad/s^2, prescribed joints)
      [ M[:, free]  -B ] dz = -M[:, prescribed] v,    tau = u_plan + du

  so that, in our model, the tracking error obeys ``e'' + Kd e' + Kp e = 0`` whatever the
  links' inertias (the gains are in 1/s^2 and 1/s; :class:`HopperGains`).  Another engine's
  state never follows the plan exactly (the torque is held over a control period, the takeoff
  state is the measured one): the PD removes what the feed-forward leaves.  Past the end of
  the plan the polynomials are extended (as in our simulation) until the contact is sensed.

The contact flag comes from the engine's contact force through :class:`ContactSensor` (a
Schmitt trigger with a hold time), never from a clock or a planned phase.

Gait switching (a speed schedule): ``gaits`` may be a function of the hop index; hop ``k``'s
stance uses gait ``k``'s k/m and feedback, and its flight aims at the command's target moved by
the difference between gait ``k + 1``'s and gait ``k``'s nominal targets (the flight lands on
the next hop's gait).

Units: SI, radians; angles absolute from the vertical (README, "Conventions").
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

from slipgait.control.flight import (
    FlightDynamics,
    FlightProfile,
    ballistic_flight_time,
    plan_flight,
)
from slipgait.control.stabilizer import HopFeedback
from slipgait.control.sync import SyncGains, SynchronizationController, slip_initial_state
from slipgait.errors import ConfigError, SimulationFailure
from slipgait.models.chain import PlanarChain, flight_bias, flight_mass_matrix
from slipgait.models.geometry import polar_maps
from slipgait.models.layout import FLIGHT, state_labels, touchdown_layout
from slipgait.slip.model import Slip

__all__ = [
    "FOOT_MOTIONS",
    "IMPACT_MODELS",
    "leg_impact",
    "approach_dynamics",
    "RECOMMENDED_STANCE_GAINS",
    "HopperGains",
    "NominalGait",
    "ContactSensor",
    "HoppingController",
]

FOOT_MOTIONS = ("pinned", "frame")
"""How the stance treats the foot (:attr:`HopperGains.foot_motion`)."""

IMPACT_MODELS = ("plastic", "leg")
"""How the controller brings a measured touchdown to the post-impact state
(:attr:`HopperGains.impact_model`, :func:`leg_impact`)."""


def leg_impact(
    chain: PlanarChain, q, dq, foot_velocity, momentum: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    r"""The touchdown of a stance that regulates its angular momentum: ``(q'+, P)``.

    The plastic impact (:meth:`PlanarChain.foot_impact`) stops the foot with the impulse
    ``P0``; of it, the part along the leg ``e = c / |c|`` (``c`` the CoM about the foot) has no
    moment about the CoM, the part across it changes ``L``.  A stance whose momentum
    regulation (:attr:`HopperGains.momentum_gain`) holds ``L`` at ``L*`` takes that part back
    and gives ``L*`` instead: this impact keeps ``P0``'s component along the leg and replaces
    the one across it by the impulse along ``e_phi = (cos phi, -sin phi)`` whose moment
    ``|c| P_phi`` brings ``L`` from its value before the touchdown to ``L*`` (``momentum``;
    None: ``L`` unchanged).  The state after it has the foot at rest, the CoM velocity
    ``v_f + J_c q'^- + P / m`` and the angular momentum ``L*``::

        [ J_c ]            [ v_f + J_c q'^- + P / m ]
        [ J_L ] q'^+   =   [ L*                     ],    P = (P0 . e) e + P_phi e_phi

    (``J_L`` the row with ``L = J_L q'``, linear in the rates).  Returns ``q'^+`` (rad/s) and
    ``P`` (N s).  With a foot at rest and ``L* = L`` it is the identity.
    """
    q = np.asarray(q, dtype=float)
    dq = np.asarray(dq, dtype=float)
    v = np.asarray(foot_velocity, dtype=float)
    _, p0 = chain.foot_impact(q, dq, v)
    c = chain.com(q)
    r = float(np.hypot(*c))
    e = c / r
    e_phi = np.array([e[1], -e[0]])
    l_pre = chain.angular_momentum_about_com(q, dq)
    l_star = l_pre if momentum is None else float(momentum)
    impulse = float(p0 @ e) * e + (l_star - l_pre) / r * e_phi
    jc = chain.com_jacobian(q)
    v_com = v + jc @ dq + impulse / chain.total_mass
    j_l = np.array([chain.angular_momentum_about_com(q, row) for row in np.eye(chain.n)])
    dq_plus = np.linalg.solve(np.vstack((jc, j_l)), np.append(v_com, l_star))
    return dq_plus, impulse


RECOMMENDED_STANCE_GAINS = SyncGains(kp=2500.0, kd=100.0)
"""Error poles of the synchronization at -50 1/s (double): an error decays by e^-3.4 within
the default gait's 68 ms stance, where the paper's Kp = 8, Kd = 6 (poles -2, -4) remove 13 %
of it.  The default of :class:`HopperGains` for a controller on another engine's state, where
the errors do not start at zero (soft contact, held torques)."""


APPROACH_MIN_SPEED = 0.02
"""m/s: the straight approach (:attr:`HopperGains.landing_clearance`) moves the foot down at
least this fast (a feedback may command a landing at rest, which would never reach the
ground)."""


def approach_dynamics(
    chain: PlanarChain, q, dq, foot_acceleration
) -> tuple[np.ndarray, np.ndarray]:
    r"""The free chain in flight with its foot's acceleration ``a_f`` given (the straight
    approach of :attr:`HopperGains.landing_clearance`): eq. 8 with the angles' accelerations
    and the two joint torques unknown::

        [ M[:, angles]  -B ] (q'', u) = -h - M[:, foot] a_f

    Returns ``(q'', u)`` (rad/s^2, N m)."""
    n = chain.n
    q = np.asarray(q, dtype=float)
    mm = flight_mass_matrix(chain.cmat, chain.w, chain.total_mass, q)
    h = flight_bias(chain.cmat, chain.w, chain.total_mass, chain.gravity, q, dq)
    k = np.zeros((n + 2, 2 * n - 1))
    k[:, :n] = mm[:, :n]
    k[:n, n:] = -chain.actuation
    z = np.linalg.solve(k, -h - mm[:, n:] @ np.asarray(foot_acceleration, dtype=float))
    return z[:n], z[n:]


def _check_gain(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
        raise ConfigError(name, f"must be a finite number >= 0, got {value!r}")


def _along_leg(ax: float, ay: float, phi: float) -> tuple[float, float]:
    """The components ``(a . e_r, a . e_phi)`` of ``a = (ax, ay)`` along the SLIP's leg at
    angle ``phi``: ``e_r = (sin phi, cos phi)``, ``e_phi = (cos phi, -sin phi)``."""
    sp, cp = math.sin(phi), math.cos(phi)
    return ax * sp + ay * cp, ax * cp - ay * sp


@dataclass(frozen=True)
class HopperGains:
    """Gains of the closed-loop hopper.

    Attributes
    ----------
    stance : SyncGains
        Kp (1/s^2), Kd (1/s) of the synchronization's error dynamics (eq. 24); default
        :data:`RECOMMENDED_STANCE_GAINS`.
    flight_kp : float
        1/s^2, PD on the prescribed joints' tracking error in flight (computed torque).
    flight_kd : float
        1/s.  Default poles at -100 1/s (double): the flight plan is tracked within a few ms
        of a disturbance, well inside the ~0.1 s flight.
    impact_estimate : bool
        Bring the measured touchdown rates to the post-impact rates of our plastic impact
        model before the feedback and the SLIP see them.
    foot_motion : str
        How the stance treats the foot (:data:`FOOT_MOTIONS`; module docstring, "Stance on a
        moving foot"): ``"pinned"`` (the paper's: the foot fixed, the SLIP integrated once at
        the touchdown) or ``"frame"`` (the foot's measured acceleration in the feedback
        linearization and in the SLIP, integrated alongside in the foot's frame).
    momentum_gain : float
        1/s; > 0: the stance regulates the centroidal angular momentum ``L`` (measured from
        ``(q, q')``) to its value at the touchdown (the value our model's central SLIP force
        keeps, and the feedback's design assumes) with a tangential acceleration of the
        reference, ``a_t = K_L (L_td - L) / (m r)`` along ``e_phi``: the ground force then has
        the moment ``m r a_t`` about the CoM, ``L' = K_L (L_td - L)``.  The SLIP is then
        integrated alongside (as with ``"frame"``) so that the tracking PD does not cancel it.
        0 (default): off.
    landing_clearance : float
        m; > 0 (planned landings only): the landing planner aims the foot at this height
        above the ground at the plan's end, moving at the commanded landing velocity, and from
        the plan's end to the sensed contact the foot is driven at that velocity (a straight
        approach, module docstring, "Approach"), instead of the plan's end being the
        touchdown.  0 (default): off.
    approach_gain : float
        1/s, the approach's velocity loop ``a_f = K_v (v_land - v_f)``.
    impact_model : str
        :data:`IMPACT_MODELS`: ``"plastic"`` (default: our model's impact,
        :meth:`PlanarChain.foot_impact`) or ``"leg"`` (:func:`leg_impact` to the angular
        momentum of the gait's nominal touchdown state: the touchdown as a stance with the
        momentum regulation sees it; the loop of
        :func:`slipgait.analysis.stabilize.controlled_leg_impact` is designed on it; with
        ``momentum_gain > 0``).
    """

    stance: SyncGains = RECOMMENDED_STANCE_GAINS
    flight_kp: float = 1.0e4
    flight_kd: float = 200.0
    impact_estimate: bool = True
    foot_motion: str = "pinned"
    momentum_gain: float = 0.0
    landing_clearance: float = 0.0
    approach_gain: float = 200.0
    impact_model: str = "plastic"

    def __post_init__(self) -> None:
        _check_gain("controller.landing_clearance", self.landing_clearance)
        _check_gain("controller.approach_gain", self.approach_gain)
        if self.landing_clearance > 0.01:
            raise ConfigError(
                "controller.landing_clearance",
                f"must be at most 0.01 m, got {self.landing_clearance!r}",
            )
        _check_gain("controller.flight_kp", self.flight_kp)
        _check_gain("controller.flight_kd", self.flight_kd)
        _check_gain("controller.momentum_gain", self.momentum_gain)
        if self.impact_model not in IMPACT_MODELS:
            raise ConfigError(
                "controller.impact_model",
                f"expected one of {', '.join(IMPACT_MODELS)}, got {self.impact_model!r}",
            )
        if self.foot_motion not in FOOT_MOTIONS:
            raise ConfigError(
                "controller.foot_motion",
                f"expected one of {', '.join(FOOT_MOTIONS)}, got {self.foot_motion!r}",
            )


@dataclass(frozen=True)
class NominalGait:
    """What the controller knows of the gait it follows: numbers, no trajectory.

    Attributes
    ----------
    touchdown : ndarray (2 n,)
        x*: the gait's touchdown state (theta rad, dtheta rad/s): the flight's nominal target
        when there is no feedback.
    stiffness_per_mass : float
        k/m of the SLIP, N/(kg m).
    profile : FlightProfile
        The shape of the flight plan (the gait's: the quintic with its offsets for gaits at a
        requested speed).
    flight_time : float or None
        s; None: the ballistic rule from the measured takeoff (as our multi-hop runs).
    feedback : HopFeedback or None
        The hop-to-hop feedback designed for this gait; None: the nominal target every hop.
    speed : float
        m/s, the gait's forward speed (for the records).
    """

    touchdown: np.ndarray
    stiffness_per_mass: float
    profile: FlightProfile = FlightProfile()
    flight_time: float | None = None
    feedback: HopFeedback | None = None
    speed: float = math.nan

    def __post_init__(self) -> None:
        x = np.asarray(self.touchdown, dtype=float)
        if x.ndim != 1 or x.size % 2 or not np.all(np.isfinite(x)):
            raise ConfigError("gait.touchdown", "expected 2 n finite numbers (theta, dtheta)")
        object.__setattr__(self, "touchdown", x)
        k = self.stiffness_per_mass
        if not (math.isfinite(k) and k > 0):
            raise ConfigError("slip.stiffness_per_mass", f"must be positive, got {k!r}")

    @property
    def target(self) -> np.ndarray:
        """The flight's nominal target (theta, dtheta): the feedback's (a transversal
        touchdown aims at other rates than the state it repeats) or the touchdown state."""
        fb = self.feedback
        t = None if fb is None else getattr(fb, "target", None)
        return self.touchdown if t is None else np.asarray(t, dtype=float)


class ContactSensor:
    """Foot contact from a measured normal force, with hysteresis.

    The flag rises when the force reaches ``on`` (N) and falls when it has stayed at or below
    ``off`` (N) for ``hold`` (s): a landing's first micro-bounce or the chatter of a soft
    contact at lift-off does not toggle it.  ``update(t, force)`` returns the flag.
    """

    def __init__(self, on: float = 0.1, off: float = 0.02, hold: float = 1e-3) -> None:
        for name, v in (("on", on), ("off", off), ("hold", hold)):
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"contact_sensor.{name}", f"must be >= 0, got {v!r}")
        if off > on:
            raise ConfigError("contact_sensor.off", f"must not exceed on = {on} N, got {off}")
        self.on, self.off, self.hold = float(on), float(off), float(hold)
        self.state = False
        self._below_since: float | None = None

    def reset(self, state: bool) -> None:
        self.state = bool(state)
        self._below_since = None

    def update(self, t: float, force: float) -> bool:
        if not self.state:
            if force >= self.on:
                self.state = True
                self._below_since = None
        elif force <= self.off:
            if self._below_since is None:
                self._below_since = t
            if t - self._below_since >= self.hold:
                self.state = False
                self._below_since = None
        else:
            self._below_since = None
        return self.state


@dataclass
class _Stance:
    t0: float
    slip: Slip
    sync: SynchronizationController
    sol: object  # scipy OdeSolution of the SLIP, time since t0
    duration: float  # s, the SLIP's stance (inf: no takeoff within max_stance_time)
    end_state: np.ndarray
    last_t: float = math.nan
    last_state: np.ndarray | None = None
    nominal_duration: float = math.nan  # s, the pinned SLIP's stance (lost-contact rule)
    live: np.ndarray | None = None  # "frame": the SLIP integrated alongside, at live_t
    live_t: float = math.nan
    foot_acceleration: np.ndarray = field(default_factory=lambda: np.zeros(2))
    tangential: float = 0.0  # m/s^2, the momentum regulation's a_t (held between instants)
    momentum_target: float = 0.0  # kg m^2/s, L at the touchdown (q, q'^+)


@dataclass
class _Flight:
    t0: float
    plan: object  # PolynomialProfile
    dynamics: FlightDynamics


@dataclass
class _Hop:
    """The controller's record of the hop in progress (the runner reads it)."""

    index: int
    gait: NominalGait
    touchdown_time: float
    touchdown_state: np.ndarray  # (q, q'^+) as the feedback saw it
    touchdown_state_measured: np.ndarray  # (q, q'^-) as measured
    touchdown_foot: np.ndarray  # the foot's position at the sensed touchdown
    target: np.ndarray
    flight_time_offset: float
    stiffness_scale: float
    rest_length_scale: float = 1.0
    landing: tuple[float, float] | None = None  # planned landing: foot (vx, speed down), m/s
    profile: FlightProfile | None = None  # the flight plan's shape (the command's or the gait's)
    adjustments: dict = field(default_factory=dict)
    takeoff_time: float = math.nan
    takeoff_state: np.ndarray | None = None
    takeoff_cause: str = ""
    planned_flight_time: float = math.nan


class HoppingController:
    """The paper's controller with the hop-to-hop feedback, on a measured state (module
    docstring).

    Parameters
    ----------
    chain : PlanarChain
        The robot model (3 links: 2 joint torques for the 2 synchronized outputs).
    gaits : NominalGait or callable
        The gait followed, or ``k -> NominalGait`` for hop ``k`` (a speed schedule).
    gains : HopperGains
    min_stance_fraction : float
        A lost contact ends the stance only after this fraction of the SLIP's stance.
    max_stance_time : float
        s, the longest SLIP stance integrated (a SLIP that does not take off by then keeps
        the controller in stance; the runner reports it).

    Use: :meth:`reset` with the first touchdown's measurement, then :meth:`torques` at every
    control instant.  ``phase`` is ``"stance"`` or ``"flight"``, ``hop`` the index of the
    hop in progress, ``events`` the touchdowns and takeoffs so far (dicts).
    """

    def __init__(
        self,
        chain: PlanarChain,
        gaits: NominalGait | Callable[[int], NominalGait],
        gains: HopperGains | None = None,
        min_stance_fraction: float = 0.5,
        max_stance_time: float = 0.5,
        landing_tolerance: float = math.inf,
        landing: Callable | None = None,
    ) -> None:
        if chain.n != 3:
            raise ConfigError("links", f"the hopping controller needs 3 links, got {chain.n}")
        self.chain = chain
        self._gaits = gaits if callable(gaits) else (lambda k, g=gaits: g)
        self.gains = HopperGains() if gains is None else gains
        if not (0.0 <= min_stance_fraction < 1.0):
            raise ConfigError("min_stance_fraction", "must lie in [0, 1)")
        self.min_stance_fraction = float(min_stance_fraction)
        self.max_stance_time = float(max_stance_time)
        self.landing_tolerance = float(landing_tolerance)
        self.landing = landing
        self.phase = "idle"
        self.hop = -1
        self.events: list[dict] = []
        self.history: list[_Hop] = []
        self.current: _Hop | None = None
        self._stance: _Stance | None = None
        self._flight: _Flight | None = None
        self._left_ground = False
        self._ground_seen = False
        self._foot_prev: tuple[float, np.ndarray] | None = None  # (t, foot velocity) measured
        self.ground = 0.0
        """m, the height of the foot where it last touched the ground (the flight's reference:
        the ballistic time brings the CoM back to its height above that ground)."""

    @property
    def left_ground(self) -> bool:
        """In flight: whether the contact flag has fallen since the takeoff (a touchdown is
        a rising flag after that)."""
        return self.phase == "flight" and self._left_ground

    # ------------------------------------------------------------------ gaits
    def gait(self, k: int) -> NominalGait:
        """The nominal gait of hop ``k``."""
        return self._gaits(k)

    # ---------------------------------------------------------------- events
    def reset(self, t: float, q, dq, foot=(0.0, 0.0), foot_velocity=(0.0, 0.0)) -> None:
        """Start at a touchdown measurement (hop 0's stance)."""
        self.hop = -1
        self.events = []
        self.history = []
        self._touchdown(
            t, np.asarray(q, float), np.asarray(dq, float), foot, foot_velocity, "reset"
        )

    def _touchdown(
        self, t: float, q: np.ndarray, dq: np.ndarray, foot, foot_velocity, cause: str
    ) -> None:
        ch = self.chain
        v = np.asarray(foot_velocity, dtype=float)
        # the plastic impact of a foot that arrives moving down (one that is still rising at
        # the plan's end is not stopped by the ground: its rates are taken as measured)
        k = self.hop + 1
        gait = self.gait(k)
        if self.gains.impact_estimate and self.gains.impact_model == "leg":
            n = ch.n
            l_star = ch.angular_momentum_about_com(gait.touchdown[:n], gait.touchdown[n:])
            dq_plus = leg_impact(ch, q, dq, v, l_star)[0]
        else:
            impact = self.gains.impact_estimate and v[1] < 0.0
            dq_plus = ch.foot_impact(q, dq, v)[0] if impact else dq.copy()
        x = np.concatenate((q, dq_plus))
        self.hop = k
        fb = gait.feedback
        if fb is not None:
            cmd = fb.command(x)
            target = np.concatenate((cmd.target_q, cmd.target_dq))
            tf_offset, scale, adj = cmd.flight_time_offset, cmd.stiffness_scale, cmd.adjustments
            preload = float(getattr(cmd, "rest_length_scale", 1.0))
            profile = getattr(cmd, "profile", None) or gait.profile
            landing = getattr(cmd, "landing_speed", None)
            landing = None if landing is None else (float(cmd.landing_vx), float(landing))
            if landing is not None and self.landing is None:
                raise ConfigError(
                    "feedback",
                    "the feedback plans its landings (landing_speed): the controller needs a "
                    "landing planner",
                )
        else:
            target, tf_offset, scale, adj, preload = gait.target.copy(), 0.0, 1.0, {}, 1.0
            landing, profile = None, gait.profile
        target = target + (self.gait(k + 1).target - gait.target)  # land on the next gait
        s0 = slip_initial_state(ch, q, dq_plus)
        slip = Slip.linear(
            ch.total_mass, float(s0[0]) * preload, gait.stiffness_per_mass * scale, ch.gravity
        )
        r0 = slip.rest_length

        def takeoff(_t, s):
            return s[0] - r0

        takeoff.terminal = True
        takeoff.direction = 1.0
        raw = solve_ivp(
            slip.rhs,
            (0.0, self.max_stance_time),
            s0,
            method="DOP853",
            rtol=1e-10,
            atol=1e-12,
            dense_output=True,
            events=takeoff,
        )
        duration = float(raw.t_events[0][0]) if len(raw.t_events[0]) else math.inf
        self._stance = _Stance(
            t0=t,
            slip=slip,
            sync=SynchronizationController(ch, slip, self.gains.stance),
            sol=raw.sol,
            duration=duration,
            end_state=raw.y[:, -1].copy(),
            nominal_duration=duration,
        )
        if self.gains.foot_motion == "frame" or self.gains.momentum_gain > 0:
            # the SLIP integrated alongside (its inputs: the foot's measured acceleration, the
            # momentum regulation) from the touchdown state the feedback saw; its takeoff is
            # found as it is integrated
            st = self._stance
            st.live = np.array(s0, dtype=float)
            st.live_t = t
            st.duration = math.inf
            st.momentum_target = ch.angular_momentum_about_com(q, dq_plus)
        self._flight = None
        self.phase = "stance"
        self._ground_seen = cause in ("contact", "reset")
        if self._ground_seen:
            self.ground = float(np.asarray(foot, dtype=float)[1])
        self.current = _Hop(
            index=k,
            gait=gait,
            touchdown_time=t,
            touchdown_state=x,
            touchdown_state_measured=np.concatenate((q, dq)),
            touchdown_foot=np.asarray(foot, dtype=float).copy(),
            target=target,
            flight_time_offset=float(tf_offset),
            stiffness_scale=float(scale),
            rest_length_scale=preload,
            landing=landing,
            profile=profile,
            adjustments=dict(adj),
        )
        self.history.append(self.current)
        self.events.append(
            {
                "kind": "touchdown",
                "hop": k,
                "time_s": t,
                "state": x,
                "slip_stance_time_s": duration,
                "foot_velocity_m_s": v.tolist(),
                "cause": cause,
            }
        )

    def _takeoff(
        self, t: float, q: np.ndarray, dq: np.ndarray, foot, foot_velocity, cause: str
    ) -> None:
        hop = self.current
        gait = hop.gait
        ch = self.chain
        n = ch.n
        tf = gait.flight_time
        target = hop.target
        if hop.landing is not None:
            # a planned landing: the planner corrects the target rates and the flight time so
            # that the foot meets the ground at the plan's end at the commanded velocity
            # the foot above the ground it touched (less the approach's clearance: the plan
            # then ends that high above the ground)
            height = float(foot[1]) - self.ground - self.gains.landing_clearance
            planned = self.landing(
                q, dq, height, np.asarray(foot_velocity, float), target, hop.flight_time_offset,
                hop.landing, hop.profile, gait.flight_time,
            )  # fmt: skip
            target, tf = planned[0], planned[1]
            if len(planned) > 2:  # the planner reshaped the profile too
                hop.profile = planned[2]
            hop.target = np.asarray(target, float)
            plan = plan_flight(ch, q, dq, target[:n], target[n:], hop.profile, tf, 0.0)
        elif tf is None:
            # the ballistic rule of plan_flight on the measured CoM: its height above the
            # ground the foot touched (the foot's height at the sensed touchdown) and its
            # world velocity (a foot that is still moving at takeoff, e.g. a soft contact
            # unloading, carries the CoM with it)
            height = float(foot[1]) - self.ground + ch.com(q)[1]
            vy = float(foot_velocity[1]) + ch.com_velocity(q, dq)[1]
            tf = ballistic_flight_time(height, vy, ch.com(hop.target[:n])[1], ch.gravity)
            if not math.isfinite(tf):
                tf = -1.0  # no ballistic flight: plan_flight returns None
        if hop.landing is None:
            plan = plan_flight(
                ch, q, dq, target[:n], target[n:], hop.profile, tf, hop.flight_time_offset
            )
        if plan is None:
            raise SimulationFailure(
                "no_flight",
                "flight",
                t,
                "the measured takeoff state has no ballistic flight back to the touchdown height",
                np.concatenate((q, dq)),
                state_labels(touchdown_layout(len(q))),
            )
        self._flight = _Flight(t0=t, plan=plan, dynamics=FlightDynamics(self.chain, plan))
        self._stance = None
        self._left_ground = False
        self.phase = "flight"
        hop.takeoff_time = t
        hop.takeoff_state = np.concatenate((q, dq))
        hop.takeoff_cause = cause
        hop.planned_flight_time = float(plan.duration)
        self.events.append(
            {
                "kind": "takeoff",
                "hop": hop.index,
                "time_s": t,
                "state": hop.takeoff_state,
                "cause": cause,
                "planned_flight_time_s": float(plan.duration),
                # a planned landing's commanded foot velocity at the plan's end (vx, vy), m/s
                "landing_velocity_m_s": None
                if hop.landing is None
                else [hop.landing[0], -hop.landing[1]],
            }
        )

    # ------------------------------------------------------------- control law
    def slip_state(self, t: float) -> np.ndarray | None:
        """The controller's SLIP state (r, phi, r', phi') at time ``t`` of the stance in
        progress (None in flight)."""
        st = self._stance
        if st is None:
            return None
        if st.last_t == t:  # the controller and its reader ask for the same instant
            return st.last_state
        if st.live is not None:
            # between control instants: the SLIP carried on with the last foot acceleration
            s = self._advance(st, t - st.live_t, st.foot_acceleration, st.tangential)
            st.last_t, st.last_state = t, s
            return s
        tau = t - st.t0
        if tau >= st.duration or tau > self.max_stance_time:
            s = st.end_state.copy() if math.isinf(st.duration) else st.sol(st.duration)
        else:
            s = st.sol(max(tau, 0.0))
        st.last_t, st.last_state = t, s
        return s

    def slip_force(self, t: float) -> np.ndarray | None:
        """The controller's SLIP leg force on the ground contact (x, vertical), N."""
        s = self.slip_state(t)
        return None if s is None else self._stance.slip.leg_force(s)

    def plan_state(self, t: float):
        """The flight plan's prescribed angles and rates at ``t`` (None in stance)."""
        fl = self._flight
        if fl is None:
            return None
        q, dq, _ = fl.plan.evaluate(t - fl.t0)
        return q, dq

    def torques(
        self,
        t: float,
        q,
        dq,
        foot=(0.0, 0.0),
        foot_velocity=(0.0, 0.0),
        contact: bool = True,
    ) -> np.ndarray:
        """Joint torques (tau_knee, tau_hip), N m, from the measured state at time ``t``.

        ``q, dq``: absolute link angles and rates; ``foot, foot_velocity``: the foot's
        position and velocity (m, m/s; x and vertical); ``contact``: the sensed contact flag.
        Phase changes (touchdown, takeoff) happen here, from the measurement.
        """
        q = np.asarray(q, dtype=float)
        dq = np.asarray(dq, dtype=float)
        if self.phase == "idle":
            raise ConfigError("controller", "reset() with a touchdown measurement first")
        if self.phase == "stance":
            st = self._stance
            tau = t - st.t0
            if contact and not self._ground_seen:  # the ground: where the foot first touched
                self.ground = float(foot[1])
                self._ground_seen = True
            if self.gains.foot_motion != "pinned":
                self._measure_foot(t, foot_velocity)
            if st.live is not None:
                self._commit(st, t)
            lost = (not contact) and tau >= self.min_stance_fraction * st.nominal_duration
            if tau >= st.duration or lost:
                cause = "slip" if tau >= st.duration else "contact_lost"
                self._takeoff(t, q, dq, foot, foot_velocity, cause)
            else:
                return self._stance_torque(st, t, q, dq)
        fl = self._flight
        tau = t - fl.t0
        if not contact:
            self._left_ground = True
        approach = self.gains.landing_clearance > 0 and self.current.landing is not None
        height = float(foot[1]) - self.ground
        if (contact and self._left_ground) or (
            not approach and tau >= fl.plan.duration and height <= self.landing_tolerance
        ):
            cause = "contact" if contact else "plan_end"
            self._touchdown(t, q, dq, foot, foot_velocity, cause)
            if self.gains.foot_motion != "pinned":
                self._measure_foot(t, foot_velocity)
            return self._stance_torque(self._stance, t, q, dq)
        if self.gains.foot_motion != "pinned":
            self._measure_foot(t, foot_velocity)
        if approach and tau >= fl.plan.duration:
            return self._approach_torque(q, dq, foot_velocity)
        y = FLIGHT.empty()
        y[FLIGHT.q_top], y[FLIGHT.dq_top] = q[-1], dq[-1]
        y[FLIGHT.foot], y[FLIGHT.foot_v] = foot, foot_velocity
        _, _, _, _, u = fl.dynamics.solve(tau, y)
        return u + self._flight_correction(q, dq, fl.plan, tau)

    # ------------------------------------------------------- stance on a moving foot
    def _measure_foot(self, t: float, foot_velocity) -> None:
        """The foot's acceleration: the finite difference of its measured velocity between
        two control instants (the mean acceleration over that interval), kept in the stance
        in progress."""
        v = np.array(foot_velocity, dtype=float)
        prev = self._foot_prev
        self._foot_prev = (t, v)
        st = self._stance
        if prev is None or st is None or not t > prev[0]:
            return
        st.foot_acceleration = (v - prev[1]) / (t - prev[0])

    def _advance(self, st: _Stance, h: float, a_f: np.ndarray, a_t: float) -> np.ndarray:
        """The SLIP in the foot's frame over ``h`` s with the foot's acceleration ``a_f`` and
        the momentum regulation's tangential acceleration ``a_t`` held: the mass relative to a
        foot accelerating at ``a_f`` feels ``-a_f``::

            r''   = (eq. 14) - a_f . e_r,      phi'' = (eq. 15) + (a_t - a_f . e_phi) / r,
            e_r = (sin phi, cos phi),  e_phi = (cos phi, -sin phi)

        One classical RK4 step (hand-written: the input changes at every control instant, and
        ``solve_ivp``'s set-up per 0.5 ms step costs more than the controller's budget; the
        step is ~0.02 of the SLIP's period, its error ~1e-9 of the state)."""
        s0 = st.live
        if not h > 0:
            return s0.copy()
        ax, ay = float(a_f[0]), float(a_f[1])

        def rhs(s):
            d = st.slip.rhs(0.0, s)
            a_r, a_phi = _along_leg(ax, ay, s[1])
            d[2] -= a_r
            d[3] += (a_t - a_phi) / s[0]
            return d

        k1 = rhs(s0)
        k2 = rhs(s0 + 0.5 * h * k1)
        k3 = rhs(s0 + 0.5 * h * k2)
        k4 = rhs(s0 + h * k3)
        return s0 + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    def _commit(self, st: _Stance, t: float) -> None:
        """Advance the foot-frame SLIP to the control instant ``t`` with the foot's
        acceleration just measured; its takeoff (``r`` back at rest length, moving out) ends
        the stance at ``t``."""
        s = self._advance(st, t - st.live_t, st.foot_acceleration, st.tangential)
        st.live, st.live_t = s, t
        st.last_t, st.last_state = t, s
        if s[0] >= st.slip.rest_length and s[2] > 0.0:
            st.duration = t - st.t0
            st.end_state = s.copy()

    def _stance_torque(self, st: _Stance, t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """The synchronization torques (eq. 32); on a moving foot (``foot_motion``) with the
        foot's measured acceleration ``a_f`` in the joint rows of the free chain's dynamics
        (eq. 8: the contact force acts on the foot's coordinates only)::

            D q'' + N + M J_c^T a_f = Mt u      =>   f -> f - Lam J_c D^-1 M J_c^T a_f

        and, with ``"frame"``, the SLIP's acceleration in the foot's frame (:meth:`_advance`):
        ``u = A^-1 (v - f)`` with both terms added, ``A`` the decoupling matrix of eq. 31."""
        s = self.slip_state(t)
        out = st.sync.control(q, dq, s)
        gains = self.gains
        if gains.foot_motion == "pinned" and gains.momentum_gain == 0:
            return out.torque
        ch = self.chain
        mtot = ch.total_mass
        dv = np.zeros(2)
        if gains.momentum_gain > 0:
            big_l = ch.angular_momentum_about_com(q, dq)
            st.tangential = gains.momentum_gain * (st.momentum_target - big_l) / (mtot * s[0])
            dv[1] += st.tangential / s[0]
        a_f = st.foot_acceleration if gains.foot_motion != "pinned" else np.zeros(2)
        if np.any(a_f):
            jc = ch.com_jacobian(q)
            lam, *_ = polar_maps(ch.com(q), jc @ dq)
            dv += (lam @ jc) @ np.linalg.solve(ch.mass_matrix(q), mtot * (jc.T @ a_f))
            if gains.foot_motion == "frame":
                a_r, a_phi = _along_leg(float(a_f[0]), float(a_f[1]), s[1])
                dv -= np.array([a_r, a_phi / s[0]])
        if not np.any(dv):
            return out.torque
        return out.torque + np.linalg.solve(out.decoupling, dv)

    def _approach_torque(self, q: np.ndarray, dq: np.ndarray, foot_velocity) -> np.ndarray:
        """The straight approach (:attr:`HopperGains.landing_clearance`): the torques that give
        the free chain's foot the acceleration ``a_f = K_v (v_land - v_f)``, ``v_land`` the
        hop's commanded landing velocity ``(vx, -speed)`` (:func:`approach_dynamics`)."""
        vx, speed = self.current.landing
        v = np.asarray(foot_velocity, dtype=float)
        speed = max(speed, APPROACH_MIN_SPEED)  # a commanded landing at rest would never land
        a_f = self.gains.approach_gain * (np.array([vx, -speed]) - v)
        return approach_dynamics(self.chain, q, dq, a_f)[1]

    def _flight_correction(self, q: np.ndarray, dq: np.ndarray, plan, tau: float) -> np.ndarray:
        """du of the module docstring: the torques that add ``v`` to the prescribed joints'
        accelerations at the measured posture (the free coordinates respond)."""
        ch = self.chain
        n = ch.n
        qp, dqp, _ = plan.evaluate(tau)
        v = self.gains.flight_kp * (qp - q[: n - 1]) + self.gains.flight_kd * (dqp - dq[: n - 1])
        if not np.any(v):
            return np.zeros(n - 1)
        mm = flight_mass_matrix(ch.cmat, ch.w, ch.total_mass, q)
        k = np.empty((n + 2, n + 2))
        k[:, :3] = mm[:, n - 1 :]
        k[:, 3:] = -self._actuation_flight()
        dz = np.linalg.solve(k, -mm[:, : n - 1] @ v)
        return dz[3:]

    def _actuation_flight(self) -> np.ndarray:
        b = getattr(self, "_b_flight", None)
        if b is None:
            n = self.chain.n
            b = np.zeros((n + 2, n - 1))
            b[:n] = self.chain.actuation
            self._b_flight = b
        return b
