r"""The spring-loaded inverted pendulum (SLIP), the master model of the method (paper sec. 3).

A point mass ``m`` on a massless spring leg pivoting about the foothold.  Stance state in polar
coordinates about the foot (docs/method.md sec. 2)::

    s = (r, phi, r', phi')      r: leg length (m), phi: leg angle from the vertical, + forward (rad)

          o  mass m at (r sin phi, r cos phi)
         /
        /  spring leg, force F(r) along it
       /phi|
    --o----+-----  foothold (origin)

Stance equations (eqs. 14-15, divided by m)::

    r''   = r phi'^2 - g cos phi + F(r) / m
    phi'' = (g sin phi - 2 r' phi') / r

with ``F(r) = k (r0 - r)`` for the linear spring of the paper (other laws: any
:class:`SpringLaw`, e.g. :class:`PolynomialSpring`).  Stance ends at takeoff, when the
spring is back at rest length moving outward (r = r0, r' > 0), where the ground force is zero.

This module is the only implementation of the SLIP dynamics in the package: the
synchronization controller and the SLIP toolkit both call it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from slipgait.errors import ConfigError
from slipgait.models.geometry import polar_outputs

__all__ = [
    "SpringLaw",
    "LinearSpring",
    "PolynomialSpring",
    "polynomial_spring_force",
    "Slip",
    "stance_acceleration",
    "polar_acceleration",
    "linear_spring_force",
    "stiffness_from",
    "polar_to_cartesian",
    "cartesian_to_polar",
]


@runtime_checkable
class SpringLaw(Protocol):
    """A leg spring: force along the leg (N, positive pushes the mass away from the foot)."""

    rest_length: float

    def force(self, r: float) -> float: ...

    def potential(self, r: float) -> float: ...


def linear_spring_force(r: float, stiffness: float, rest_length: float) -> float:
    """N: k (r0 - r), the linear leg spring as a pure scalar function (compiled by the toolkit).

    Positive (pushing the mass away from the foot) while the leg is compressed, r < r0.
    """
    return stiffness * (rest_length - r)


def stiffness_from(stiffness_per_mass: float, mass: float) -> float:
    """N/m: the SLIP's k from the paper's k/m (Table 1: 3000 N/(kg m)) and the mass it carries.
    The one place this product is formed (the SLIP, the compiled engine's parameters)."""
    return stiffness_per_mass * mass


@dataclass(frozen=True)
class LinearSpring:
    """Linear spring F(r) = k (r0 - r) (the paper's, Table 1).

    Attributes
    ----------
    stiffness : float
        k, N/m, > 0.
    rest_length : float
        r0, m, > 0.
    """

    stiffness: float
    rest_length: float

    def __post_init__(self) -> None:
        for key in ("stiffness", "rest_length"):
            v = getattr(self, key)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(key, f"must be a positive finite number, got {v!r}")

    def force(self, r: float) -> float:
        """N: k (r0 - r)."""
        return linear_spring_force(r, self.stiffness, self.rest_length)

    def potential(self, r: float) -> float:
        """J: k (r - r0)^2 / 2."""
        return 0.5 * self.stiffness * (r - self.rest_length) ** 2


def polynomial_spring_force(r: float, rest_length: float, coefficients) -> float:
    """N: sum_i c_i (r0 - r)^i for i = 1..n (Horner), ``coefficients = (c_1, ..., c_n)``.

    A pure scalar function (a tuple or a 1-D array of coefficients) compiled by the toolkit.
    """
    d = rest_length - r
    f = 0.0
    for i in range(len(coefficients) - 1, -1, -1):
        f = (f + coefficients[i]) * d
    return f


@dataclass(frozen=True)
class PolynomialSpring:
    """Nonlinear leg spring F(r) = sum_i c_i (r0 - r)^i, i = 1..n.

    ``coefficients = (c_1,)`` is the linear spring with k = c_1; ``(k, 0, k3)`` a hardening
    spring.  The potential is V(r) = sum_i c_i (r0 - r)^(i+1) / (i+1), so F = -dV/dr.

    Attributes
    ----------
    coefficients : tuple of float
        c_i in N/m^i; c_1 > 0 (the spring resists a small compression), all finite.
    rest_length : float
        r0, m, > 0.
    """

    coefficients: tuple[float, ...]
    rest_length: float

    def __post_init__(self) -> None:
        coeffs = tuple(float(c) for c in self.coefficients)
        object.__setattr__(self, "coefficients", coeffs)
        if not coeffs or not all(math.isfinite(c) for c in coeffs) or coeffs[0] <= 0:
            raise ConfigError(
                "coefficients", f"must be finite with c_1 > 0, got {self.coefficients!r}"
            )
        r0 = self.rest_length
        if not (isinstance(r0, (int, float)) and math.isfinite(r0) and r0 > 0):
            raise ConfigError("rest_length", f"must be a positive finite number, got {r0!r}")

    def force(self, r: float) -> float:
        """N: sum_i c_i (r0 - r)^i."""
        return polynomial_spring_force(r, self.rest_length, self.coefficients)

    def potential(self, r: float) -> float:
        """J: sum_i c_i (r0 - r)^(i+1) / (i+1)."""
        d = self.rest_length - r
        return sum(c * d ** (i + 2) / (i + 2) for i, c in enumerate(self.coefficients))


@dataclass(frozen=True)
class Slip:
    """A SLIP: point mass on a spring leg, in a gravity field.

    Attributes
    ----------
    mass : float
        kg, > 0.
    spring : SpringLaw
        The leg spring (its ``rest_length`` is r0).
    gravity : float
        m/s^2, >= 0 (0 gives the gravity-free harmonic oscillator used in tests).
    """

    mass: float
    spring: SpringLaw
    gravity: float = 9.81

    def __post_init__(self) -> None:
        if not (isinstance(self.mass, (int, float)) and math.isfinite(self.mass) and self.mass > 0):
            raise ConfigError("mass", f"must be a positive finite number, got {self.mass!r}")
        if not (math.isfinite(self.gravity) and self.gravity >= 0):
            raise ConfigError("gravity", f"must be finite and non-negative, got {self.gravity!r}")

    @classmethod
    def linear(
        cls,
        mass: float,
        rest_length: float,
        stiffness_per_mass: float,
        gravity: float = 9.81,
    ) -> Slip:
        """SLIP with a linear spring of stiffness ``k = stiffness_per_mass * mass`` (N/m)."""
        return cls(
            mass, LinearSpring(stiffness_from(stiffness_per_mass, mass), rest_length), gravity
        )

    @property
    def rest_length(self) -> float:
        """r0, m."""
        return self.spring.rest_length

    def acceleration(self, state: np.ndarray) -> tuple[float, float]:
        """(r'', phi'') of eqs. 14-15 at the stance state (r, phi, r', phi')."""
        return stance_acceleration(self, state[0], state[1], state[2], state[3])

    def rhs(self, t: float, state: np.ndarray) -> np.ndarray:
        """Right-hand side of the stance ODE in the layout (r, phi, r', phi')."""
        ddr, ddphi = self.acceleration(state)
        return np.array([state[2], state[3], ddr, ddphi])

    def leg_force(self, state: np.ndarray) -> np.ndarray:
        """Ground force on the leg, N: F(r) along the foot -> mass direction, (F_x, F_y)."""
        f = self.spring.force(state[0])
        return np.array([f * math.sin(state[1]), f * math.cos(state[1])])

    def energy(self, state: np.ndarray) -> float:
        """J: kinetic + gravitational (foot on the ground, y = r cos phi) + spring."""
        r, phi, dr, dphi = state[:4]
        kinetic = 0.5 * self.mass * (dr * dr + (r * dphi) ** 2)
        return kinetic + self.mass * self.gravity * r * math.cos(phi) + self.spring.potential(r)


def polar_acceleration(
    r: float, phi: float, dr: float, dphi: float, g: float, force_per_mass: float
) -> tuple[float, float]:
    """SLIP stance accelerations, eqs. 14-15, for a leg force already divided by the mass::

    r''   = r phi'^2 - g cos phi + F(r)/m
    phi'' = (g sin phi - 2 r' phi') / r

    This is the one formula of the SLIP dynamics in the package.  It is a pure scalar function
    (floats in, floats out, ``math`` only) so that the SLIP toolkit can compile this same
    function with numba (``numba.njit(polar_acceleration)`` in :mod:`slipgait.slip.running`)
    instead of keeping a second copy; :func:`stance_acceleration` is its Python entry point.
    The compiled path gets ``force_per_mass`` from :func:`linear_spring_force`, compiled too.
    """
    ddr = r * dphi * dphi - g * math.cos(phi) + force_per_mass
    ddphi = (g * math.sin(phi) - 2.0 * dr * dphi) / r
    return ddr, ddphi


def stance_acceleration(
    slip: Slip, r: float, phi: float, dr: float, dphi: float
) -> tuple[float, float]:
    """SLIP stance accelerations, eqs. 14-15, for any spring law::

    r''   = r phi'^2 - g cos phi + F(r)/m
    phi'' = (g sin phi - 2 r' phi') / r

    (:func:`polar_acceleration` with ``F(r) = slip.spring.force(r)``.)
    """
    return polar_acceleration(r, phi, dr, dphi, slip.gravity, slip.spring.force(r) / slip.mass)


def polar_to_cartesian(state: np.ndarray) -> np.ndarray:
    """(r, phi, r', phi') -> (x, y, x', y') of the mass relative to the foot."""
    r, phi, dr, dphi = state[:4]
    s, c = math.sin(phi), math.cos(phi)
    return np.array([r * s, r * c, dr * s + r * c * dphi, dr * c - r * s * dphi])


def cartesian_to_polar(state: np.ndarray) -> np.ndarray:
    """(x, y, x', y') of the mass relative to the foot -> (r, phi, r', phi')."""
    return np.array(polar_outputs(np.asarray(state[:2], float), np.asarray(state[2:4], float)))
