r"""The spring-loaded inverted pendulum (SLIP), the master model of the method (paper sec. 3).

A point mass ``m`` on a massless spring leg pivoting about the foothold.  Stance state in polar
coordinates about the foot (NOTES.md sec. 2)::

    s = (r, phi, r', phi')      r: leg length (m), phi: leg angle from the vertical, + forward (rad)

          o  mass m at (r sin phi, r cos phi)
         /
        /  spring leg, force F(r) along it
       /phi|
    --o----+-----  foothold (origin)

Stance equations (eqs. 14-15, divided by m)::

    r''   = r phi'^2 - g cos phi + F(r) / m
    phi'' = (g sin phi - 2 r' phi') / r

with ``F(r) = k (r0 - r)`` for the linear spring of the paper.  Stance ends at takeoff, when the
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
from slipgait.geometry import polar_outputs

__all__ = [
    "SpringLaw",
    "LinearSpring",
    "Slip",
    "stance_acceleration",
    "polar_to_cartesian",
    "cartesian_to_polar",
]


@runtime_checkable
class SpringLaw(Protocol):
    """A leg spring: force along the leg (N, positive pushes the mass away from the foot)."""

    rest_length: float

    def force(self, r: float) -> float: ...

    def potential(self, r: float) -> float: ...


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
        return self.stiffness * (self.rest_length - r)

    def potential(self, r: float) -> float:
        """J: k (r - r0)^2 / 2."""
        return 0.5 * self.stiffness * (r - self.rest_length) ** 2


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
        return cls(mass, LinearSpring(stiffness_per_mass * mass, rest_length), gravity)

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


def stance_acceleration(
    slip: Slip, r: float, phi: float, dr: float, dphi: float
) -> tuple[float, float]:
    """SLIP stance accelerations, eqs. 14-15::

    r''   = r phi'^2 - g cos phi + F(r)/m
    phi'' = (g sin phi - 2 r' phi') / r
    """
    g = slip.gravity
    ddr = r * dphi * dphi - g * math.cos(phi) + slip.spring.force(r) / slip.mass
    ddphi = (g * math.sin(phi) - 2.0 * dr * dphi) / r
    return ddr, ddphi


def polar_to_cartesian(state: np.ndarray) -> np.ndarray:
    """(r, phi, r', phi') -> (x, y, x', y') of the mass relative to the foot."""
    r, phi, dr, dphi = state[:4]
    s, c = math.sin(phi), math.cos(phi)
    return np.array([r * s, r * c, dr * s + r * c * dphi, dr * c - r * s * dphi])


def cartesian_to_polar(state: np.ndarray) -> np.ndarray:
    """(x, y, x', y') of the mass relative to the foot -> (r, phi, r', phi')."""
    return np.array(polar_outputs(np.asarray(state[:2], float), np.asarray(state[2:4], float)))
