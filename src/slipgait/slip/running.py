r"""Forward SLIP running and hopping: flight, touchdown by a leg policy, stance, takeoff, apex.

The SLIP of :mod:`slipgait.slip.model` (the same stance dynamics that the biped's
synchronization controller tracks) run as a gait in the plane::

              apex                          apex
          .  o  .                       .  o  .
        .    |    .    flight         .         .
      .      v      o  touchdown    o  takeoff    .
                   / \                \
                  /   \  stance        \
    -------------o-----o----------------o---------------  ground (y = 0), running toward +x
               foot (ahead of the mass at touchdown)

Phases and events, in order:

* **flight** (closed form): ballistic, ``x = x0 + vx t``, ``y = y0 + vy0 t - g t^2 / 2``;
  **apex** where ``vy = 0``.
* **touchdown**: after takeoff the leg is swung to the angle that the leg policy commands; the
  foot is at ``l0`` from the mass along that leg and touches the ground when its height
  ``y - l0 sin(alpha)`` crosses zero *downward*.  Only a downward crossing starts a stance: a
  takeoff below the touchdown height (the foot, swung forward, is below the ground) rises
  through the touchdown height with the foot coming up out of the ground and lands after the
  apex; if the apex itself is below the touchdown height, the gait fails with ``no_touchdown``
  instead of starting a phantom stance (a known bug of a published SLIP notebook, which starts
  a stance with the leg already compressed and loses energy).
* **stance**: the spring-mass dynamics of eqs. 14-15 about the foothold (any
  :class:`~slipgait.slip.model.SpringLaw`), integrated numerically.
* **takeoff**: the spring back at rest length moving outward (``r = r0``, ``r' > 0``); the
  next apex follows in closed form.

Angle conventions.  The user-facing **attack angle** ``alpha`` is measured from the ground
(horizontal), as in the SLIP running literature (alpha0 ~ 68 deg for human running): the angle
between the leg and the ground behind the foot, so that alpha < 90 deg puts the foot *ahead* of
the mass when running toward +x.  The package's SLIP angle ``phi`` (NOTES.md sec. 2) is from the
vertical, positive forward, with the mass at ``(r sin phi, r cos phi)`` from the foot; so::

    phi = alpha - pi/2        (touchdown: phi_td = -(90 deg - alpha) < 0, mass behind the foot)
    foot_x = x_mass + l0 cos(alpha),   touchdown height y_td = l0 sin(alpha)

Leg policies (:class:`FixedAngle`, :class:`SwingRetraction`, :class:`RaibertPlacement`) give the
attack angle as a function of the time since the last apex and the forward speed.

Failures, each named in the result (:data:`FAILURES`): ``no_touchdown``, ``body_hits_ground``,
``velocity_reversed``, ``no_takeoff``, ``no_apex``, ``no_stance``, ``leg_angle_out_of_range``,
``integration_failed``.

Two implementations of the stance integration, which the tests check against each other:

* ``method="compiled"``: a Dormand-Prince 5(4) integrator compiled with numba, on
  :func:`slipgait.slip.model.polar_acceleration` compiled as it is (one formula).  Supports the
  :class:`~slipgait.slip.model.LinearSpring` and the
  :class:`~slipgait.slip.model.PolynomialSpring`.
* ``method="reference"``: scipy's ``solve_ivp`` (DOP853, rtol = atol = 1e-12) on
  :meth:`Slip.rhs <slipgait.slip.model.Slip.rhs>` for any spring law, with the flight phase
  integrated too (an independent check of the closed-form flight).

``method="auto"`` (the default) uses the compiled path when the spring law supports it.

Why a hand-written integrator: no compiled ODE integrator with event location installs from
PyPI without a C toolchain (numbalsoda wraps LSODA without events; numbakit-ode has no event
location), and one SLIP stance is a smooth 4-state ODE over half a leg-spring period, for which
an adaptive explicit Runge-Kutta pair is the textbook choice.  Events are located to round-off:
after an accepted step ``y(t) -> y(t + h)`` in which a guard changed sign, the root of
``tau -> guard(step(y(t), tau))`` on ``[0, h]`` is found by the Illinois method, where
``step(y, tau)`` is one Runge-Kutta step of size ``tau`` from the accepted state (a 5th-order
accurate state at every trial ``tau``, so event location adds no interpolation error).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar, Protocol, runtime_checkable

import numba
import numpy as np

from slipgait.errors import ConfigError
from slipgait.slip.model import (
    LinearSpring,
    PolynomialSpring,
    Slip,
    linear_spring_force,
    polar_acceleration,
    polynomial_spring_force,
)

__all__ = [
    "LegPolicy",
    "FixedAngle",
    "SwingRetraction",
    "RaibertPlacement",
    "FlightState",
    "GaitEvent",
    "GaitFailure",
    "StanceRecord",
    "StanceResult",
    "integrate_stance",
    "GaitResult",
    "ApexStep",
    "FAILURES",
    "simulate",
    "apex_to_apex",
    "apex_to_apex_batch",
    "flight_energy",
    "stance_time_scale",
    "compiled_supported",
    "warm_up",
    "apex_guard",
    "touchdown_guard",
    "takeoff_guard",
    "ground_guard",
    "reversal_guard",
    "DEFAULT_RTOL",
    "DEFAULT_ATOL",
]

#: Default tolerances of the compiled stance integrator (relative; absolute in m, rad, m/s,
#: rad/s).  With them one apex-to-apex evaluation conserves energy to ~1e-12 relative.
DEFAULT_RTOL = 1e-11
DEFAULT_ATOL = 1e-12
#: Tolerances of the scipy reference path.
REFERENCE_RTOL = 1e-12
REFERENCE_ATOL = 1e-12

# Status codes of the compiled kernels, and the failure names they stand for.
OK = 0
_NO_TOUCHDOWN = 1
_BODY_HITS_GROUND = 2
_VELOCITY_REVERSED = 3
_NO_TAKEOFF = 4
_LEG_ANGLE = 5
_NO_STANCE = 6
_INTEGRATION_FAILED = 7
_NO_APEX = 8

#: Failure name -> what it means.  ``GaitFailure.kind`` is one of these keys.
FAILURES: dict[str, str] = {
    "no_touchdown": "the leg at its touchdown angle stays below the ground: the apex (or the "
    "start of the descent) is below the touchdown height l0 sin(alpha)",
    "body_hits_ground": "the mass reaches the ground (y = r cos phi = 0) during stance",
    "velocity_reversed": "the forward velocity reverses (vx < 0) during stance: the mass falls "
    "back",
    "no_takeoff": "the spring does not return to its rest length within the stance time limit",
    "no_apex": "takeoff with a non-positive vertical velocity: no flight apex follows",
    "no_stance": "the leg lengthens at touchdown (r' >= 0): the spring would not compress",
    "leg_angle_out_of_range": "the leg policy commands an attack angle outside (0, 180) deg",
    "integration_failed": "the stance integrator exceeded its step budget or its step underflowed",
}
_STATUS_NAMES = {
    _NO_TOUCHDOWN: "no_touchdown",
    _BODY_HITS_GROUND: "body_hits_ground",
    _VELOCITY_REVERSED: "velocity_reversed",
    _NO_TAKEOFF: "no_takeoff",
    _LEG_ANGLE: "leg_angle_out_of_range",
    _NO_STANCE: "no_stance",
    _INTEGRATION_FAILED: "integration_failed",
    _NO_APEX: "no_apex",
}


def status_name(code: int) -> str:
    """Name of a kernel status code: ``"ok"`` or a key of :data:`FAILURES`."""
    return "ok" if code == OK else _STATUS_NAMES[int(code)]


# =============================================================================================
# Event functions (guards).  Pure scalar functions: the reference path calls them as they are,
# the compiled path compiles these same functions.  Each is zero at its event.
# =============================================================================================


def apex_guard(vy: float) -> float:
    """Apex: vertical velocity of the mass, m/s; zero crossing downward."""
    return vy


def touchdown_guard(y: float, attack_angle: float, rest_length: float) -> float:
    """Touchdown: height of the foot, m, ``y - l0 sin(alpha)``; zero crossing downward."""
    return y - rest_length * math.sin(attack_angle)


def takeoff_guard(r: float, rest_length: float) -> float:
    """Takeoff: spring length minus rest length, m, ``r - r0``; zero crossing upward."""
    return r - rest_length


def ground_guard(r: float, phi: float) -> float:
    """Body reaches the ground: height of the mass in stance, m, ``r cos phi``; downward."""
    return r * math.cos(phi)


def reversal_guard(r: float, phi: float, dr: float, dphi: float) -> float:
    """Velocity reverses: forward velocity in stance, m/s, ``r' sin phi + r phi' cos phi``."""
    return dr * math.sin(phi) + r * dphi * math.cos(phi)


# =============================================================================================
# Leg policies
# =============================================================================================


def _check_finite(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value)):
        raise ConfigError(name, f"must be a finite number, got {value!r}")


def _check_attack_angle(name: str, value: float) -> None:
    _check_finite(name, value)
    if not 0.0 < value < math.pi:
        raise ConfigError(
            name, f"must be in (0, pi) rad, i.e. (0, 180) deg from the ground; got {value!r}"
        )


@runtime_checkable
class LegPolicy(Protocol):
    """Where the leg is during flight: the attack angle (rad, from the ground).

    ``attack_angle_at(time_since_apex, speed, rest_length)`` is the commanded angle at
    ``time_since_apex`` s after the apex (negative before it) at forward speed ``speed`` m/s.
    ``code`` and ``parameters()`` describe the policy to the compiled kernel.
    """

    code: ClassVar[int]

    def attack_angle_at(
        self, time_since_apex: float, speed: float, rest_length: float
    ) -> float: ...

    def parameters(self) -> tuple[float, float, float]: ...


@dataclass(frozen=True)
class FixedAngle:
    """Fixed angle of attack: the leg waits at ``attack_angle`` through the whole flight.

    Attributes
    ----------
    attack_angle : float
        alpha0, rad, from the ground (horizontal), in (0, pi); 68 deg = 1.187 rad is human-like.
    """

    attack_angle: float
    code: ClassVar[int] = 0

    def __post_init__(self) -> None:
        _check_attack_angle("attack_angle", self.attack_angle)

    @classmethod
    def from_degrees(cls, attack_angle_deg: float) -> FixedAngle:
        """From an angle in degrees from the ground."""
        _check_finite("attack_angle_deg", attack_angle_deg)
        return cls(math.radians(attack_angle_deg))

    def attack_angle_at(self, time_since_apex: float, speed: float, rest_length: float) -> float:
        return self.attack_angle

    def parameters(self) -> tuple[float, float, float]:
        return (self.attack_angle, 0.0, 0.0)


@dataclass(frozen=True)
class SwingRetraction:
    """Swing-leg retraction (Seyfarth, Geyer and Herr 2003, J Exp Biol 206:2547).

    The leg is held at ``attack_angle`` until the apex, then rotates backward (steeper) at a
    constant angular speed: ``alpha(t) = alpha_R + omega_R (t - t_apex)`` for t >= t_apex.

    Attributes
    ----------
    attack_angle : float
        alpha_R, rad from the ground, the angle at the apex, in (0, pi).
    rate : float
        omega_R, rad/s; positive rotates the leg backward (retraction, alpha grows), negative
        forward (protraction); 0 is :class:`FixedAngle`.
    """

    attack_angle: float
    rate: float
    code: ClassVar[int] = 1

    def __post_init__(self) -> None:
        _check_attack_angle("attack_angle", self.attack_angle)
        _check_finite("rate", self.rate)

    @classmethod
    def from_degrees(cls, attack_angle_deg: float, rate_deg_s: float) -> SwingRetraction:
        """From the angle at the apex in degrees and the rate in deg/s."""
        _check_finite("attack_angle_deg", attack_angle_deg)
        _check_finite("retraction_rate_deg_s", rate_deg_s)
        return cls(math.radians(attack_angle_deg), math.radians(rate_deg_s))

    def attack_angle_at(self, time_since_apex: float, speed: float, rest_length: float) -> float:
        return self.attack_angle + self.rate * max(time_since_apex, 0.0)

    def parameters(self) -> tuple[float, float, float]:
        return (self.attack_angle, self.rate, 0.0)


@dataclass(frozen=True)
class RaibertPlacement:
    """Raibert-style foot placement on forward speed (Raibert 1986, "Legged robots that balance").

    The foot lands ahead of the mass by ``d = v T_s / 2 + k_v (v - v*)`` (the neutral point plus
    a speed correction), so ``alpha = arccos(d / l0)``, held through the flight; v is the
    forward speed in flight (constant there).  ``|d| >= l0`` fails with
    ``leg_angle_out_of_range``.

    Attributes
    ----------
    target_speed : float
        v*, m/s.
    gain : float
        k_v, s (m of foot offset per m/s of speed error), >= 0 for the corrective sign.
    stance_time : float
        T_s, s, > 0: the expected stance duration (e.g. :func:`stance_time_scale`).
    """

    target_speed: float
    gain: float
    stance_time: float
    code: ClassVar[int] = 2

    def __post_init__(self) -> None:
        _check_finite("target_speed", self.target_speed)
        _check_finite("gain", self.gain)
        _check_finite("stance_time", self.stance_time)
        if self.stance_time <= 0:
            raise ConfigError("stance_time", f"must be positive, got {self.stance_time!r}")

    def attack_angle_at(self, time_since_apex: float, speed: float, rest_length: float) -> float:
        d = speed * self.stance_time / 2 + self.gain * (speed - self.target_speed)
        c = d / rest_length
        return math.acos(c) if -1.0 < c < 1.0 else math.nan

    def parameters(self) -> tuple[float, float, float]:
        return (self.target_speed, self.gain, self.stance_time)


# =============================================================================================
# States, events, results
# =============================================================================================


@dataclass(frozen=True)
class FlightState:
    """State of the mass in flight: position (m) and velocity (m/s), ground at y = 0.

    ``FlightState.apex(height, speed)`` builds an apex state (vy = 0).
    """

    y: float
    vx: float
    vy: float = 0.0
    x: float = 0.0

    def __post_init__(self) -> None:
        for name in ("y", "vx", "vy", "x"):
            _check_finite(name, getattr(self, name))
        if self.y <= 0:
            raise ConfigError("y", f"the mass must be above the ground, got {self.y!r} m")
        if self.vx < 0:
            raise ConfigError("vx", f"must be >= 0 (running toward +x), got {self.vx!r} m/s")

    @classmethod
    def apex(cls, height: float, speed: float, x: float = 0.0) -> FlightState:
        """Apex at ``height`` m above the ground with forward speed ``speed`` m/s."""
        _check_finite("apex_height", height)
        _check_finite("apex_speed", speed)
        if height <= 0:
            raise ConfigError("apex_height", f"must be positive, got {height!r} m")
        if speed < 0:
            raise ConfigError("apex_speed", f"must be >= 0, got {speed!r} m/s")
        return cls(float(height), float(speed), 0.0, float(x))

    def as_array(self) -> np.ndarray:
        """(x, y, vx, vy)."""
        return np.array([self.x, self.y, self.vx, self.vy])


@dataclass(frozen=True)
class GaitEvent:
    """One event of a gait.

    Attributes
    ----------
    name : str
        ``apex``, ``touchdown``, ``takeoff`` or a failure name (:data:`FAILURES`).
    time : float
        s since the start of the simulation.
    state : ndarray, shape (4,)
        (x, y, vx, vy) of the mass, m and m/s.
    polar : ndarray, shape (4,), or None
        (r, phi, r', phi') about the foothold for events in or at the edges of stance.
    foot_x : float or None
        m, the foothold (touchdown, takeoff, stance failures).
    attack_angle : float or None
        rad from the ground: the leg angle at touchdown (and at a flight failure).
    guard : float
        The value of this event's event function at the reported state (0 to tolerance for
        apex, touchdown, takeoff, body_hits_ground and velocity_reversed; nan for the others).
    """

    name: str
    time: float
    state: np.ndarray
    polar: np.ndarray | None = None
    foot_x: float | None = None
    attack_angle: float | None = None
    guard: float = math.nan


@dataclass(frozen=True)
class GaitFailure:
    """Why a gait stopped: ``kind`` (a key of :data:`FAILURES`), a message, time (s), state."""

    kind: str
    message: str
    time: float
    state: np.ndarray


@dataclass(frozen=True)
class StanceRecord:
    """Raw output of one stance integration.

    Attributes
    ----------
    t : ndarray, shape (n,)
        s since touchdown, at the integrator's accepted steps and the final event.
    states : ndarray, shape (n, 4)
        (r, phi, r', phi') about the foothold (m, rad, m/s, rad/s).
    touchdown_time : float
        s since the start of the simulation.
    foot_x : float
        m.
    method : str
        ``compiled`` or ``reference``.
    n_steps : int
        Accepted integrator steps.
    nfev : int
        Right-hand-side evaluations (including event location).
    solution : object
        The raw ``scipy.integrate.OdeResult`` (reference path) or None.
    """

    t: np.ndarray
    states: np.ndarray
    touchdown_time: float
    foot_x: float
    method: str
    n_steps: int
    nfev: int
    solution: Any = None


@dataclass(frozen=True)
class GaitResult:
    """Result of :func:`simulate`: events in time order, the stances' raw data, any failure.

    Attributes
    ----------
    slip, policy, start
        The inputs.
    method : str
        ``compiled`` or ``reference``.
    events : tuple of GaitEvent
    stances : tuple of StanceRecord
    failure : GaitFailure or None
        None when every requested step completed (ending at an apex).
    """

    slip: Slip
    policy: LegPolicy
    start: FlightState
    method: str
    events: tuple[GaitEvent, ...]
    stances: tuple[StanceRecord, ...]
    failure: GaitFailure | None = None

    @property
    def succeeded(self) -> bool:
        return self.failure is None

    def events_named(self, name: str) -> list[GaitEvent]:
        return [e for e in self.events if e.name == name]

    @property
    def apex_heights(self) -> np.ndarray:
        """m, the heights of the apexes in order (the start too if it is an apex)."""
        return np.array([e.state[1] for e in self.events_named("apex")])

    @property
    def apex_speeds(self) -> np.ndarray:
        """m/s, the forward speeds at the apexes."""
        return np.array([e.state[2] for e in self.events_named("apex")])

    def energies(self) -> np.ndarray:
        """J, total energy at each event (flight: m g y + m v^2 / 2; stance: plus the spring)."""
        out = []
        for e in self.events:
            if e.polar is not None:
                out.append(self.slip.energy(e.polar))
            else:
                out.append(flight_energy(self.slip, e.state[1], e.state[2], e.state[3]))
        return np.array(out)

    @property
    def energy_error(self) -> float:
        """Largest |E - E_start| / E_start over the events and the recorded stance states."""
        e0 = flight_energy(self.slip, self.start.y, self.start.vx, self.start.vy)
        worst = float(np.max(np.abs(self.energies() - e0))) if self.events else 0.0
        for s in self.stances:
            if len(s.states):
                e = np.array([self.slip.energy(row) for row in s.states])
                worst = max(worst, float(np.max(np.abs(e - e0))))
        return worst / abs(e0)


@dataclass(frozen=True)
class ApexStep:
    """One evaluation of the apex-to-apex map (:func:`apex_to_apex`).

    ``status`` is ``"ok"`` or a key of :data:`FAILURES`; ``height`` (m) and ``speed`` (m/s) are
    the next apex (nan on failure); ``energy_error`` is |E_next - E| / E (nan on failure).
    """

    status: str
    height: float
    speed: float
    energy_error: float

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def flight_energy(slip: Slip, y: float, vx: float, vy: float) -> float:
    """J: m g y + m (vx^2 + vy^2) / 2 (ground at y = 0, spring at rest)."""
    return slip.mass * (slip.gravity * y + 0.5 * (vx * vx + vy * vy))


def stance_time_scale(slip: Slip) -> float:
    """s: pi sqrt(m / k), the half period of the leg spring (k = -dF/dr at r0)."""
    r0 = slip.rest_length
    if isinstance(slip.spring, LinearSpring):
        k = slip.spring.stiffness
    else:
        h = 1e-6 * r0
        k = (slip.spring.force(r0 - h) - slip.spring.force(r0 + h)) / (2 * h)
    if not (math.isfinite(k) and k > 0):
        return 0.2
    return math.pi * math.sqrt(slip.mass / k)


# =============================================================================================
# Compiled kernels
# =============================================================================================
# Cache note: numba's cache checks only the source file of each compiled function.  The
# kernels below inline model.polar_acceleration and the spring forces; after an edit to
# model.py, delete src/slipgait/slip/__pycache__/*.nbi/*.nbc (the test comparing the compiled
# and the reference paths would catch a stale kernel).

_jit = numba.njit(cache=True, nogil=True)
_accel = _jit(polar_acceleration)
_linear_force = _jit(linear_spring_force)
_polynomial_force = _jit(polynomial_spring_force)
_takeoff_guard = _jit(takeoff_guard)
_ground_guard = _jit(ground_guard)
_reversal_guard = _jit(reversal_guard)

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
    if which == 0:
        return _takeoff_guard(s[0], r0)
    if which == 1:
        return _ground_guard(s[0], s[1])
    return _reversal_guard(s[0], s[1], s[2], s[3])


@_jit
def _crossed(which, g0, g1):
    # takeoff (0): upward and strictly from below (at touchdown r = r0 with r' < 0, so the
    # guard starts at exactly 0 and must not fire); ground (1), reversal (2): downward
    if which == 0:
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
                if best_w == 0:
                    status = OK
                elif best_w == 1:
                    status = _BODY_HITS_GROUND
                else:
                    status = _VELOCITY_REVERSED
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
                return _NO_TAKEOFF, -1, t, y.copy(), steps, nfev, nrec
            fac = 10.0 if err == 0.0 else min(10.0, 0.9 * err**-0.2)
            if rejected_last:
                fac = min(fac, 1.0)
            rejected_last = False
            h = min(h * fac, h_max)
        else:
            h *= max(0.2, 0.9 * err**-0.2)
            rejected_last = True
        if h < 1e-14 * max(t, 1e-3) or steps >= max_steps:
            return _INTEGRATION_FAILED, -1, t, y.copy(), steps, nfev, nrec


@_jit
def _policy_angle(code, p0, p1, p2, time_since_apex, vx, l0):
    if code == 0:
        return p0
    if code == 1:
        return p0 + p1 * max(time_since_apex, 0.0)
    c = (vx * p2 / 2.0 + p1 * (vx - p0)) / l0
    if -1.0 < c < 1.0:
        return math.acos(c)
    return math.nan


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
        return _LEG_ANGLE, tau_apex, s, a_s
    if h_s <= 0.0:
        return _NO_TOUCHDOWN, tau_apex, s, a_s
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
        return _LEG_ANGLE, tau_apex, hi, a_hi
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
        return _LEG_ANGLE, tau_apex, tau, a_td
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
        out[0] = _NO_STANCE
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
        return _NO_APEX, math.nan, math.nan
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
# Python drivers
# =============================================================================================


@dataclass(frozen=True)
class _Kernel:
    """The numbers that the compiled kernels take for a (slip, policy) pair."""

    g: float
    m: float
    spring_code: int
    sp: np.ndarray
    r0: float
    code: int
    pp: np.ndarray
    h_max: float
    t_max: float
    max_steps: int
    rtol: float
    atol: float
    args: tuple = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(
            self,
            "args",
            (self.g, self.m, self.spring_code, self.sp, self.r0, self.code, self.pp),
        )


def compiled_supported(slip: Slip) -> bool:
    """Whether the compiled path handles this SLIP's spring law (linear or polynomial)."""
    return isinstance(slip.spring, (LinearSpring, PolynomialSpring))


def _check_policy(policy: LegPolicy) -> None:
    if not isinstance(policy, (FixedAngle, SwingRetraction, RaibertPlacement)):
        if not (hasattr(policy, "attack_angle_at") and hasattr(policy, "parameters")):
            raise ConfigError("policy", f"not a leg policy: {policy!r}")


def _kernel(
    slip: Slip,
    policy: LegPolicy,
    rtol: float,
    atol: float,
    max_stance_time: float | None,
    max_steps: int,
    *,
    require_gravity: bool = True,
) -> _Kernel:
    if isinstance(slip.spring, LinearSpring):
        spring_code = _SPRING_LINEAR
        sp = np.array([slip.spring.stiffness, slip.spring.rest_length])
    elif isinstance(slip.spring, PolynomialSpring):
        spring_code = _SPRING_POLYNOMIAL
        sp = np.array([slip.spring.rest_length, *slip.spring.coefficients])
    else:
        raise ConfigError(
            "method",
            f"the compiled path supports LinearSpring and PolynomialSpring, not "
            f"{type(slip.spring).__name__}; use method='reference' (or 'auto')",
        )
    if require_gravity and slip.gravity <= 0:
        raise ConfigError("gravity", "a running gait needs gravity > 0 (flight is ballistic)")
    scale = stance_time_scale(slip)
    return _Kernel(
        g=float(slip.gravity),
        m=float(slip.mass),
        spring_code=spring_code,
        sp=sp,
        r0=float(slip.rest_length),
        code=int(policy.code),
        pp=np.array(policy.parameters(), dtype=float),
        h_max=scale / 16.0,
        t_max=float(max_stance_time) if max_stance_time is not None else 10.0 * scale,
        max_steps=int(max_steps),
        rtol=float(rtol),
        atol=float(atol),
    )


def _resolve_method(slip: Slip, method: str) -> str:
    if method == "auto":
        return "compiled" if compiled_supported(slip) and slip.gravity > 0 else "reference"
    if method not in ("compiled", "reference"):
        raise ConfigError("method", f"must be 'auto', 'compiled' or 'reference', got {method!r}")
    return method


def _polar_to_cartesian(s: np.ndarray) -> tuple[float, float, float, float]:
    r, phi, dr, dphi = s
    sp, cp = math.sin(phi), math.cos(phi)
    return r * sp, r * cp, dr * sp + r * cp * dphi, dr * cp - r * sp * dphi


def _cycle_compiled(kern: _Kernel, y0, vx0, vy0, record: bool):
    rec = np.empty((kern.max_steps + 2 if record else 0, 5))
    out = np.zeros(14)
    _cycle(
        y0,
        vx0,
        vy0,
        *kern.args,
        kern.rtol,
        kern.atol,
        kern.h_max,
        kern.t_max,
        kern.max_steps,
        rec,
        out,
    )
    nrec = int(out[12])
    stance = None
    if int(out[0]) in (OK, _BODY_HITS_GROUND, _VELOCITY_REVERSED, _NO_TAKEOFF, _INTEGRATION_FAILED):
        rows = rec[:nrec]
        stance = (rows[:, 0].copy(), rows[:, 1:].copy(), int(out[10]), int(out[11]), None)
    return {
        "status": int(out[0]),
        "tau_apex": out[1],
        "tau_td": out[2],
        "alpha_td": out[3],
        "vy_td": out[4],
        "t_stance": out[5],
        "polar_end": out[6:10].copy(),
        "stance": stance,
    }


def _cycle_reference(slip: Slip, policy: LegPolicy, y0, vx0, vy0, max_stance_time, h_max):
    """Flight -> touchdown -> stance -> takeoff with scipy's solve_ivp throughout."""
    from scipy.integrate import solve_ivp

    g, l0 = slip.gravity, slip.rest_length
    tau_apex = vy0 / g
    s = max(tau_apex, 0.0)
    res: dict[str, Any] = {"tau_apex": tau_apex, "stance": None, "t_stance": 0.0}

    def alpha(t: float) -> float:
        return policy.attack_angle_at(t - tau_apex, vx0, l0)

    y_s = y0 + vy0 * s - 0.5 * g * s * s
    a_s = alpha(s)
    res["alpha_td"] = a_s
    if not (0.0 < a_s < math.pi):
        res.update(status=_LEG_ANGLE, tau_td=s, vy_td=vy0 - g * s)
        return res
    if touchdown_guard(y_s, a_s, l0) <= 0.0:
        res.update(status=_NO_TOUCHDOWN, tau_td=s, vy_td=vy0 - g * s)
        return res

    def flight_rhs(t, q):
        return np.array([q[1], -g])

    def td_event(t, q):
        return touchdown_guard(q[0], alpha(t), l0)

    td_event.terminal = True
    td_event.direction = -1.0

    def ground_event(t, q):
        return q[0]

    ground_event.terminal = True
    ground_event.direction = -1.0
    t_ground = tau_apex + math.sqrt(2.0 * (y0 + 0.5 * vy0 * vy0 / g) / g)
    # integrate from the start of the descent (the foot height rises before the apex)
    fl = solve_ivp(
        flight_rhs,
        (s, t_ground + 1.0),
        np.array([y_s, vy0 - g * s]),
        method="DOP853",
        rtol=REFERENCE_RTOL,
        atol=REFERENCE_ATOL,
        events=(td_event, ground_event),
    )
    if len(fl.t_events[0]) == 0:
        res.update(status=_LEG_ANGLE, tau_td=fl.t[-1], vy_td=fl.y[1, -1])
        return res
    tau_td = float(fl.t_events[0][0])
    vy_td = float(fl.y_events[0][0][1])
    a_td = alpha(tau_td)
    res.update(tau_td=tau_td, vy_td=vy_td, alpha_td=a_td, flight_solution=fl)
    if not (0.0 < a_td < math.pi):
        res["status"] = _LEG_ANGLE
        return res
    phi = a_td - 0.5 * math.pi
    s0 = np.array(
        [
            l0,
            phi,
            vx0 * math.sin(phi) + vy_td * math.cos(phi),
            (vx0 * math.cos(phi) - vy_td * math.sin(phi)) / l0,
        ]
    )
    if s0[2] >= 0.0:
        res.update(status=_NO_STANCE, polar_end=s0)
        return res
    status, t_end, s_end, stance = _stance_reference(slip, s0, max_stance_time, h_max)
    res.update(status=status, t_stance=t_end, polar_end=s_end, stance=stance)
    return res


_REFERENCE_CODES = (OK, _BODY_HITS_GROUND, _VELOCITY_REVERSED)  # takeoff, ground, reversal


def _stance_reference(slip: Slip, s0: np.ndarray, max_time: float, h_max: float):
    """One stance with solve_ivp (DOP853, rtol = atol = 1e-12) on Slip.rhs, any spring law.

    Returns (status code, duration, final polar state, (t, states, steps, nfev, OdeResult)).
    """
    from scipy.integrate import solve_ivp

    l0 = slip.rest_length

    def ev_takeoff(t, q):
        return takeoff_guard(q[0], l0)

    ev_takeoff.terminal = True
    ev_takeoff.direction = 1.0

    def ev_ground(t, q):
        return ground_guard(q[0], q[1])

    ev_ground.terminal = True
    ev_ground.direction = -1.0

    def ev_reversal(t, q):
        # an exactly zero forward velocity (hopping in place) is not a reversal: solve_ivp
        # counts a guard that stays at 0 as crossing downward at every step
        v = reversal_guard(q[0], q[1], q[2], q[3])
        return v if v != 0.0 else 1e-300

    ev_reversal.terminal = True
    ev_reversal.direction = -1.0

    st = solve_ivp(
        slip.rhs,
        (0.0, max_time),
        np.asarray(s0, dtype=float),
        method="DOP853",
        rtol=REFERENCE_RTOL,
        atol=REFERENCE_ATOL,
        max_step=h_max,
        events=(ev_takeoff, ev_ground, ev_reversal),
    )
    status = _INTEGRATION_FAILED if not st.success else _NO_TAKEOFF
    if st.status == 1:  # a terminal event: the earliest one ends the stance
        fired = [
            (te[0], code) for te, code in zip(st.t_events, _REFERENCE_CODES, strict=True) if len(te)
        ]
        status = min(fired)[1]
    stance = (st.t.copy(), st.y.T.copy(), int(st.t.size - 1), int(st.nfev), st)
    return status, float(st.t[-1]), st.y[:, -1].copy(), stance


@dataclass(frozen=True)
class StanceResult:
    """Result of :func:`integrate_stance`.

    ``status`` is ``takeoff`` or a stance failure (``body_hits_ground``, ``velocity_reversed``,
    ``no_takeoff``, ``integration_failed``); ``final`` the polar state at the end (m, rad, m/s,
    rad/s); ``guard`` the value of the ending event's function there (nan without an event);
    ``record`` the raw integrator output.
    """

    status: str
    duration: float
    final: np.ndarray
    guard: float
    record: StanceRecord


def integrate_stance(
    slip: Slip,
    state: np.ndarray,
    *,
    method: str = "auto",
    rtol: float = DEFAULT_RTOL,
    atol: float = DEFAULT_ATOL,
    max_time: float | None = None,
    max_steps: int = 20000,
) -> StanceResult:
    """Integrate one SLIP stance from the polar state (r, phi, r', phi') to its first event.

    Events: takeoff (r = r0 moving outward), body reaches the ground (r cos phi = 0), forward
    velocity reverses (r' sin phi + r phi' cos phi = 0, downward).  Gravity may be 0 here (a
    gravity-free stance is a central-force problem; radially, a harmonic oscillator).
    """
    s0 = np.asarray(state, dtype=float).ravel()
    if s0.shape != (4,) or not np.all(np.isfinite(s0)) or s0[0] <= 0:
        raise ConfigError("state", "must be a finite (r, phi, r', phi') with r > 0")
    method = "compiled" if method == "auto" and compiled_supported(slip) else method
    if method not in ("compiled", "reference", "auto"):
        raise ConfigError("method", f"must be 'auto', 'compiled' or 'reference', got {method!r}")
    scale = stance_time_scale(slip)
    t_max = float(max_time) if max_time is not None else 10.0 * scale
    r0 = slip.rest_length
    if method == "compiled":
        k = _kernel(slip, FixedAngle(1.0), rtol, atol, t_max, max_steps, require_gravity=False)
        rec = np.empty((max_steps + 2, 5))
        status, which, t_end, s_end, n_acc, nfev, nrec = _stance(
            s0,
            k.g,
            k.m,
            k.spring_code,
            k.sp,
            k.r0,
            k.rtol,
            k.atol,
            k.h_max,
            k.t_max,
            k.max_steps,
            rec,
        )
        record = StanceRecord(
            rec[:nrec, 0].copy(), rec[:nrec, 1:].copy(), 0.0, 0.0, "compiled", n_acc, nfev
        )
    else:
        method = "reference"
        status, t_end, s_end, (ts, states, n_acc, nfev, sol) = _stance_reference(
            slip, s0, t_max, scale / 16.0
        )
        record = StanceRecord(ts, states, 0.0, 0.0, "reference", n_acc, nfev, sol)
    name = "takeoff" if status == OK else status_name(status)
    return StanceResult(
        name, float(t_end), np.asarray(s_end), _stance_guard(name, s_end, r0), record
    )


def _stance_guard(name: str, polar: np.ndarray, r0: float) -> float:
    if name == "takeoff":
        return takeoff_guard(polar[0], r0)
    if name == "body_hits_ground":
        return ground_guard(polar[0], polar[1])
    if name == "velocity_reversed":
        return reversal_guard(*polar)
    return math.nan


def simulate(
    slip: Slip,
    policy: LegPolicy,
    start: FlightState,
    n_steps: int = 1,
    *,
    method: str = "auto",
    record_stance: bool = True,
    rtol: float = DEFAULT_RTOL,
    atol: float = DEFAULT_ATOL,
    max_stance_time: float | None = None,
    max_integrator_steps: int = 20000,
) -> GaitResult:
    """Run the SLIP gait from a flight state for ``n_steps`` stances, each up to the next apex.

    Parameters
    ----------
    slip : Slip
        Mass, spring law (rest length = leg length l0), gravity (> 0).
    policy : LegPolicy
        Where the leg is during flight (:class:`FixedAngle`, :class:`SwingRetraction`,
        :class:`RaibertPlacement`).
    start : FlightState
        The initial flight state; ``FlightState.apex(height, speed)`` for an apex.  A start
        that is not an apex may be below the touchdown height while rising (a takeoff).
    n_steps : int
        Number of stances; the run ends at the apex after the last one.
    method : {"auto", "compiled", "reference"}
        Stance integrator (see the module docstring).
    record_stance : bool
        Keep every accepted integrator step of each stance in ``result.stances`` (else only
        the touchdown and takeoff states).
    rtol, atol : float
        Tolerances of the compiled integrator (the reference path uses 1e-12 for both).
    max_stance_time : float, optional
        s; a stance longer than this fails with ``no_takeoff`` (default 10 pi sqrt(m/k)).
    max_integrator_steps : int
        Step budget of one compiled stance (``integration_failed`` beyond it).

    Returns
    -------
    GaitResult
        Events (apex, touchdown, takeoff, and the failure if any) with their states, the
        stances' raw integrator output, and the failure.

    Examples
    --------
    >>> from slipgait.slip.model import LinearSpring, Slip
    >>> slip = Slip(80.0, LinearSpring(20000.0, 1.0))
    >>> res = simulate(slip, FixedAngle.from_degrees(68.0), FlightState.apex(1.0, 5.0), 3)
    >>> res.succeeded, len(res.events_named("touchdown"))
    (True, 3)
    """
    _check_policy(policy)
    if not isinstance(start, FlightState):
        raise ConfigError("start", f"must be a FlightState, got {type(start).__name__}")
    if n_steps < 1:
        raise ConfigError("n_steps", f"must be >= 1, got {n_steps!r}")
    method = _resolve_method(slip, method)
    kern = None
    if method == "compiled":
        kern = _kernel(slip, policy, rtol, atol, max_stance_time, max_integrator_steps)
    if slip.gravity <= 0:
        raise ConfigError("gravity", "a running gait needs gravity > 0 (flight is ballistic)")
    scale = stance_time_scale(slip)
    t_max_ref = float(max_stance_time) if max_stance_time is not None else 10.0 * scale
    g, l0 = slip.gravity, slip.rest_length

    events: list[GaitEvent] = []
    stances: list[StanceRecord] = []
    failure: GaitFailure | None = None
    t = 0.0
    x, y, vx, vy = start.x, start.y, start.vx, start.vy
    if vy == 0.0:
        events.append(GaitEvent("apex", 0.0, start.as_array(), guard=apex_guard(0.0)))

    def fail(kind: str, time: float, state: np.ndarray, **kw) -> GaitFailure:
        events.append(GaitEvent(kind, time, state, guard=kw.pop("guard", math.nan), **kw))
        return GaitFailure(kind, FAILURES[kind], time, state)

    for _ in range(n_steps):
        if kern is not None:
            c = _cycle_compiled(kern, y, vx, vy, record_stance)
        else:
            c = _cycle_reference(slip, policy, y, vx, vy, t_max_ref, scale / 16.0)
        status = c["status"]
        tau_apex = c["tau_apex"]
        if tau_apex > 0.0:
            ya = y + 0.5 * vy * vy / g
            events.append(
                GaitEvent(
                    "apex",
                    t + tau_apex,
                    np.array([x + vx * tau_apex, ya, vx, 0.0]),
                    guard=apex_guard(vy - g * tau_apex),
                )
            )
        tau_td = c["tau_td"]
        y_td = y + vy * tau_td - 0.5 * g * tau_td * tau_td
        flight_end = np.array([x + vx * tau_td, y_td, vx, c["vy_td"]])
        if status in (_NO_TOUCHDOWN, _LEG_ANGLE):
            failure = fail(status_name(status), t + tau_td, flight_end, attack_angle=c["alpha_td"])
            break
        a_td = c["alpha_td"]
        foot_x = flight_end[0] + l0 * math.cos(a_td)
        phi_td = a_td - 0.5 * math.pi
        s_td = np.array(
            [
                l0,
                phi_td,
                vx * math.sin(phi_td) + c["vy_td"] * math.cos(phi_td),
                (vx * math.cos(phi_td) - c["vy_td"] * math.sin(phi_td)) / l0,
            ]
        )
        events.append(
            GaitEvent(
                "touchdown",
                t + tau_td,
                flight_end,
                polar=s_td,
                foot_x=foot_x,
                attack_angle=a_td,
                guard=touchdown_guard(y_td, a_td, l0),
            )
        )
        t_td = t + tau_td
        if status == _NO_STANCE:
            failure = fail("no_stance", t_td, flight_end, polar=s_td, foot_x=foot_x)
            break
        if c["stance"] is not None:
            ts, states, n_acc, nfev, sol = c["stance"]
            if not record_stance:  # keep the two ends only
                ts = np.array([0.0, c["t_stance"]])
                states = np.array([s_td, c["polar_end"]])
            stances.append(StanceRecord(ts, states, t_td, foot_x, method, n_acc, nfev, sol))
        s_end = c["polar_end"]
        xr, yr, vxr, vyr = _polar_to_cartesian(s_end)
        t_end = t_td + c["t_stance"]
        cart = np.array([foot_x + xr, yr, vxr, vyr])
        if status != OK:
            name = status_name(status)
            failure = fail(
                name, t_end, cart, polar=s_end, foot_x=foot_x, guard=_stance_guard(name, s_end, l0)
            )
            break
        events.append(
            GaitEvent(
                "takeoff",
                t_end,
                cart,
                polar=s_end,
                foot_x=foot_x,
                guard=_stance_guard("takeoff", s_end, l0),
            )
        )
        if vyr <= 0.0:
            failure = fail("no_apex", t_end, cart, polar=s_end, foot_x=foot_x)
            break
        # closed-form flight to the next apex; the next cycle starts there
        tau = vyr / g
        x, y, vx, vy = cart[0] + vxr * tau, yr + 0.5 * vyr * vyr / g, vxr, 0.0
        t = t_end + tau
        events.append(GaitEvent("apex", t, np.array([x, y, vx, vy]), guard=apex_guard(0.0)))
    return GaitResult(slip, policy, start, method, tuple(events), tuple(stances), failure)


def apex_to_apex(
    slip: Slip,
    policy: LegPolicy,
    height: float,
    speed: float,
    *,
    method: str = "auto",
    rtol: float = DEFAULT_RTOL,
    atol: float = DEFAULT_ATOL,
    max_stance_time: float | None = None,
) -> ApexStep:
    """One evaluation of the apex return map: apex (height m, speed m/s) -> next apex.

    The fast entry point (no events or stance data kept); :func:`simulate` with
    ``n_steps=1`` gives the same numbers with the full record.
    """
    _check_policy(policy)
    method = _resolve_method(slip, method)
    e0 = flight_energy(slip, height, speed, 0.0)
    if method == "compiled":
        k = _kernel(slip, policy, rtol, atol, max_stance_time, 20000)
        out = np.empty(14)
        status, y1, vx1 = _apex_return(
            height, speed, *k.args, k.rtol, k.atol, k.h_max, k.t_max, k.max_steps, _NO_REC, out
        )
        if status != OK:
            return ApexStep(status_name(status), math.nan, math.nan, math.nan)
    else:
        res = simulate(
            slip,
            policy,
            FlightState.apex(height, speed),
            1,
            method="reference",
            max_stance_time=max_stance_time,
        )
        if res.failure is not None:
            return ApexStep(res.failure.kind, math.nan, math.nan, math.nan)
        last = res.events[-1].state
        y1, vx1 = float(last[1]), float(last[2])
    e1 = flight_energy(slip, y1, vx1, 0.0)
    return ApexStep("ok", float(y1), float(vx1), abs(e1 - e0) / abs(e0))


_NO_REC = np.empty((0, 5))


def apex_to_apex_batch(
    slip: Slip,
    policy: LegPolicy,
    heights: np.ndarray,
    speeds: np.ndarray,
    *,
    method: str = "auto",
    rtol: float = DEFAULT_RTOL,
    atol: float = DEFAULT_ATOL,
    max_stance_time: float | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vectorized :func:`apex_to_apex`: returns (status codes, next heights, next speeds).

    Status codes: 0 ok, else see :func:`status_name`.  One compiled loop for the compiled
    path; a Python loop over the reference path otherwise.
    """
    heights = np.ascontiguousarray(heights, dtype=float).ravel()
    speeds = np.ascontiguousarray(speeds, dtype=float).ravel()
    if heights.shape != speeds.shape:
        raise ConfigError("speeds", "must have the shape of heights")
    method = _resolve_method(slip, method)
    n = heights.size
    status = np.zeros(n, dtype=np.int64)
    y1 = np.full(n, math.nan)
    v1 = np.full(n, math.nan)
    if method == "compiled":
        _check_policy(policy)
        k = _kernel(slip, policy, rtol, atol, max_stance_time, 20000)
        _apex_return_batch(
            heights, speeds, *k.args, k.rtol, k.atol, k.h_max, k.t_max, k.max_steps, status, y1, v1
        )
        return status, y1, v1
    codes = {v: k for k, v in _STATUS_NAMES.items()}
    for i in range(n):
        st = apex_to_apex(
            slip, policy, heights[i], speeds[i], method=method, max_stance_time=max_stance_time
        )
        status[i] = OK if st.ok else codes[st.status]
        y1[i], v1[i] = st.height, st.speed
    return status, y1, v1


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernels, e.g. before forking workers."""
    slip = Slip(80.0, LinearSpring(20000.0, 1.0))
    apex_to_apex(slip, FixedAngle(1.19), 1.0, 5.0)
    apex_to_apex(slip, SwingRetraction(1.19, 1.0), 1.0, 5.0)
    apex_to_apex_batch(slip, FixedAngle(1.19), np.array([1.0]), np.array([5.0]))
    simulate(slip, FixedAngle(1.19), FlightState.apex(1.0, 5.0), 1)
