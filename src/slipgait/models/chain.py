r"""Planar serial chain with absolute link angles (paper sec. 2, eqs. 1-5 and 8).

Conventions (method.md sec. 1)::

          o  <- distal end of link n (torso tip)
         /
        / link n (angle q_n from the vertical, + tilts the distal end toward +x)
       o
       |  ...
       o  <- knee
      /
     / link 1 (shank)
    o  <- foot / ankle at (x_f, y_f)
    ----------------------------- ground, x = direction of travel, y up

Link ``i`` (1-based in the paper, 0-based here) has length ``l_i``, CoM distance ``d_i`` from its
proximal joint, mass ``m_i`` and inertia ``I_i`` about its CoM.  All quantities are SI: m, kg,
kg m^2, rad, s.

Stance (foot pinned at the origin), eq. 4-5::

    D(q) q'' + H(q, q') q' + G(q) = T
    D_ij = c_ij cos(q_i - q_j),  H_ij = c_ij sin(q_i - q_j) q'_j,  G_i = -g w_i sin q_i
    c_ii = I_i + m_i d_i^2 + l_i^2 sum_{k>i} m_k,  c_ij = l_i w_j (i < j)
    w_i  = m_i d_i + l_i sum_{k>i} m_k

``w_i`` is the first mass moment of everything above joint ``i`` about that joint, so the CoM
relative to the foot is ``c = (sum w_i sin q_i, sum w_i cos q_i) / M`` (eqs. 16-17).

Flight (foot free, n + 2 DOF p = (q, x_f, y_f)), eq. 8: with ``B = M J_c`` (J_c the CoM
Jacobian)::

    [ D   B^T ] [q'' ]   [ H q' + G        ]   [ T ]
    [ B   M I ] [a_f ] + [ M (Jc' q' + g e_y) ] = [ F ]

where F is the ground force on the foot (zero in flight).  The foot rows say that the total
momentum changes only by the ground force and gravity; the angle rows are the stance equation
plus the reaction of the accelerating foot.

The numerical kernels are module-level functions of plain arrays (no Python objects built per
call) so a compiled path can take them over; :class:`PlanarChain` binds them to parameters.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

import numpy as np

from slipgait.errors import ConfigError
from slipgait.models.geometry import polar_outputs
from slipgait.schema import all_of, non_negative, option, positive, validate, within

__all__ = ["Link", "PlanarChain", "STANDARD_GRAVITY", "NEGLIGIBLE_INERTIA"]

STANDARD_GRAVITY = 9.81
"""Gravitational acceleration of the paper's case study, m/s^2."""

NEGLIGIBLE_INERTIA = 1.0e-6
"""kg m^2. Table 1 calls the shank and thigh inertias "negligible"; we use this small positive
value (0.6 % of a uniform 0.2 kg, 0.1 m rod's m l^2/12) so that every body has a proper inertia
(needed by an independent engine such as MuJoCo) while its effect on the dynamics stays below
1e-4 relative."""


@dataclass(frozen=True)
class Link:
    """One rigid link of the chain.

    Attributes
    ----------
    name : str
        Label used in outputs.
    mass : float
        kg, > 0.
    length : float
        m, > 0: distance from the proximal to the distal joint.
    com_distance : float
        m, in [0, length]: distance of the link CoM from its proximal joint.
    inertia : float
        kg m^2, >= 0: moment of inertia about the link CoM.
    """

    name: str = option(unit="-", doc="label of the link", kind=str)
    mass: float = option(unit="kg", doc="mass", check=all_of(positive, within(1e-6, 1e4)))
    length: float = option(
        unit="m",
        doc="proximal to distal joint",
        check=all_of(positive, within(1e-4, 100.0)),
    )
    com_distance: float = option(unit="m", doc="from the proximal joint, within [0, length]")
    inertia: float = option(
        unit="kg m^2", doc="about the link CoM", check=all_of(non_negative, within(0.0, 1e4))
    )

    def __post_init__(self) -> None:
        for key in ("mass", "length", "com_distance", "inertia"):
            value = getattr(self, key)
            if not isinstance(value, numbers.Real) or isinstance(value, bool):
                raise ConfigError(key, f"expected a number, got {value!r}")
        validate(self, section="")
        if not 0.0 <= self.com_distance <= self.length:
            raise ConfigError(
                "com_distance",
                f"must lie within the link [0, {self.length}], got {self.com_distance}",
            )


# --------------------------------------------------------------------------------------------
# Kernels: plain arrays in, arrays out.
# --------------------------------------------------------------------------------------------


def mass_matrix(cmat: np.ndarray, q: np.ndarray) -> np.ndarray:
    """D(q)_ij = c_ij cos(q_i - q_j) (eq. 5)."""
    return cmat * np.cos(q[:, None] - q[None, :])


def bias(cmat: np.ndarray, w: np.ndarray, g: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """H(q, q') q' + G(q) with H_ij = c_ij sin(q_i - q_j) q'_j and G_i = -g w_i sin q_i (eq. 5)."""
    s = np.sin(q[:, None] - q[None, :])
    return (cmat * s) @ (dq * dq) - g * w * np.sin(q)


def com(w: np.ndarray, mtot: float, q: np.ndarray) -> np.ndarray:
    """CoM relative to the foot, eqs. 16-17: (sum w_i sin q_i, sum w_i cos q_i) / M."""
    return np.array([w @ np.sin(q), w @ np.cos(q)]) / mtot


def com_jacobian(w: np.ndarray, mtot: float, q: np.ndarray) -> np.ndarray:
    """J_c = d c / d q, shape (2, n)."""
    return np.vstack((w * np.cos(q), -w * np.sin(q))) / mtot


def com_drift(w: np.ndarray, mtot: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """J_c'(q, q') q' = (-sum w_i sin q_i q_i'^2, -sum w_i cos q_i q_i'^2) / M."""
    dq2 = dq * dq
    return -np.array([w @ (np.sin(q) * dq2), w @ (np.cos(q) * dq2)]) / mtot


def flight_mass_matrix(cmat: np.ndarray, w: np.ndarray, mtot: float, q: np.ndarray) -> np.ndarray:
    """(n+2) x (n+2) mass matrix of the free chain in p = (q, x_f, y_f) (eq. 8)."""
    n = q.shape[0]
    out = np.empty((n + 2, n + 2))
    out[:n, :n] = mass_matrix(cmat, q)
    b = mtot * com_jacobian(w, mtot, q)
    out[n:, :n] = b
    out[:n, n:] = b.T
    out[n:, n:] = mtot * np.eye(2)
    return out


def flight_bias(
    cmat: np.ndarray,
    w: np.ndarray,
    mtot: float,
    g: float,
    q: np.ndarray,
    dq: np.ndarray,
) -> np.ndarray:
    """Bias of the free chain: (H q' + G, M (J_c' q' + g e_y)) (eq. 8)."""
    n = q.shape[0]
    out = np.empty(n + 2)
    out[:n] = bias(cmat, w, g, q, dq)
    out[n:] = mtot * com_drift(w, mtot, q, dq)
    out[n + 1] += mtot * g
    return out


# --------------------------------------------------------------------------------------------


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class PlanarChain:
    """A planar serial chain of ``n`` links with absolute angles, foot at the bottom.

    Parameters
    ----------
    links : tuple of Link
        From the foot up (paper: shank, thigh, torso).
    gravity : float
        m/s^2, > 0.

    Examples
    --------
    >>> chain = PlanarChain.paper()
    >>> q = np.array([np.pi / 10, -np.pi / 6, np.pi / 8])
    >>> chain.mass_matrix(q).shape
    (3, 3)
    """

    links: tuple[Link, ...]
    gravity: float = STANDARD_GRAVITY
    # derived, read-only arrays
    m: np.ndarray = field(init=False, repr=False, compare=False)
    length: np.ndarray = field(init=False, repr=False, compare=False)
    d: np.ndarray = field(init=False, repr=False, compare=False)
    inertia: np.ndarray = field(init=False, repr=False, compare=False)
    w: np.ndarray = field(init=False, repr=False, compare=False)
    cmat: np.ndarray = field(init=False, repr=False, compare=False)
    total_mass: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        links = tuple(self.links)
        if len(links) < 2:
            raise ConfigError("links", f"a chain needs at least 2 links, got {len(links)}")
        if not all(isinstance(link, Link) for link in links):
            raise ConfigError("links", "every entry must be a Link")
        g = self.gravity
        if not isinstance(g, (int, float)) or not math.isfinite(g) or g <= 0:
            raise ConfigError("gravity", f"must be a positive finite number, got {g!r}")
        object.__setattr__(self, "links", links)
        m = np.array([lk.mass for lk in links])
        length = np.array([lk.length for lk in links])
        d = np.array([lk.com_distance for lk in links])
        inertia = np.array([lk.inertia for lk in links])
        above = np.concatenate((np.cumsum(m[::-1])[::-1][1:], [0.0]))  # sum_{k>i} m_k
        w = m * d + length * above
        n = len(links)
        cmat = np.empty((n, n))
        for i in range(n):
            cmat[i, i] = inertia[i] + m[i] * d[i] ** 2 + length[i] ** 2 * above[i]
            for j in range(i + 1, n):
                cmat[i, j] = cmat[j, i] = length[i] * w[j]
        for key, value in (
            ("m", m),
            ("length", length),
            ("d", d),
            ("inertia", inertia),
            ("w", w),
            ("cmat", cmat),
        ):
            object.__setattr__(self, key, _readonly(value))
        object.__setattr__(self, "total_mass", float(m.sum()))
        mt = np.zeros((n, n - 1))
        for j in range(n - 1):
            mt[j + 1, j] = 1.0
            mt[j, j] = -1.0
        object.__setattr__(self, "_actuation", _readonly(mt))

    # ---------------------------------------------------------------- constructors
    @classmethod
    def paper(cls) -> PlanarChain:
        """The three-link biped of Table 1 (shank, thigh, torso), g = 9.81 m/s^2."""
        return cls(
            links=(
                Link("shank", 0.2, 0.1, 0.05, NEGLIGIBLE_INERTIA),
                Link("thigh", 0.2, 0.1, 0.05, NEGLIGIBLE_INERTIA),
                Link("torso", 0.5, 0.1, 0.07, 0.001),
            )
        )

    @property
    def n(self) -> int:
        """Number of links (stance degrees of freedom)."""
        return len(self.links)

    @property
    def actuation(self) -> np.ndarray:
        """Mt (n x (n-1)): joint torques -> generalized forces, no ankle torque.

        Joint ``j`` (between links ``j-1`` and ``j``) torque acts +1 on link ``j`` and -1 on
        link ``j-1``; for n = 3, T = (-tau_knee, tau_knee - tau_hip, tau_hip) (method.md sec. 1).
        Read-only, built once (every stance and flight model of every hop reads it).
        """
        return self._actuation

    # ---------------------------------------------------------------- dynamics
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Stance mass matrix D(q) (eq. 5), kg m^2, symmetric positive definite."""
        return mass_matrix(self.cmat, np.asarray(q, dtype=float))

    def bias(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """H(q, q') q' + G(q) of the stance dynamics (eq. 4-5), N m."""
        return bias(self.cmat, self.w, self.gravity, np.asarray(q, float), np.asarray(dq, float))

    def flight_mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Free-chain mass matrix in (q, x_f, y_f) (eq. 8)."""
        return flight_mass_matrix(self.cmat, self.w, self.total_mass, np.asarray(q, float))

    def flight_bias(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Free-chain bias in (q, x_f, y_f) (eq. 8); independent of the foot state."""
        return flight_bias(
            self.cmat,
            self.w,
            self.total_mass,
            self.gravity,
            np.asarray(q, float),
            np.asarray(dq, float),
        )

    def stance_acceleration(self, q: np.ndarray, dq: np.ndarray, torque: np.ndarray) -> np.ndarray:
        """q'' = D^-1 (T - H q' - G) with the foot pinned."""
        return np.linalg.solve(self.mass_matrix(q), np.asarray(torque, float) - self.bias(q, dq))

    # ---------------------------------------------------------------- kinematics
    def com(self, q: np.ndarray) -> np.ndarray:
        """CoM relative to the foot (eqs. 16-17), m."""
        return com(self.w, self.total_mass, np.asarray(q, float))

    def com_jacobian(self, q: np.ndarray) -> np.ndarray:
        """d com / d q, shape (2, n), m/rad."""
        return com_jacobian(self.w, self.total_mass, np.asarray(q, float))

    def com_velocity(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """CoM velocity relative to the foot, m/s."""
        return self.com_jacobian(q) @ np.asarray(dq, float)

    def com_acceleration(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        """CoM acceleration relative to the foot, m/s^2."""
        q = np.asarray(q, float)
        dq = np.asarray(dq, float)
        return self.com_jacobian(q) @ np.asarray(ddq, float) + com_drift(
            self.w, self.total_mass, q, dq
        )

    def polar(self, q: np.ndarray, dq: np.ndarray) -> tuple[float, float, float, float]:
        """(rho, psi, rho', psi'): distance and angle foot -> CoM and their rates (eqs. 18-19)."""
        return polar_outputs(self.com(q), self.com_velocity(q, dq))

    def joint_positions(self, q: np.ndarray, foot: np.ndarray | None = None) -> np.ndarray:
        """Positions of foot, joints and the top end, shape (n + 1, 2), m."""
        q = np.asarray(q, float)
        steps = self.length[:, None] * np.column_stack((np.sin(q), np.cos(q)))
        pts = np.vstack((np.zeros(2), np.cumsum(steps, axis=0)))
        return pts + (np.zeros(2) if foot is None else np.asarray(foot, float))

    def link_coms(self, q: np.ndarray) -> np.ndarray:
        """CoM of each link relative to the foot, shape (n, 2), m."""
        q = np.asarray(q, float)
        e = np.column_stack((np.sin(q), np.cos(q)))
        return self.joint_positions(q)[:-1] + self.d[:, None] * e

    def link_com_velocities(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Velocity of each link CoM relative to the foot, shape (n, 2), m/s."""
        q = np.asarray(q, float)
        dq = np.asarray(dq, float)
        de = np.column_stack((np.cos(q), -np.sin(q))) * dq[:, None]
        joint_vel = np.vstack((np.zeros(2), np.cumsum(self.length[:, None] * de, axis=0)))
        return joint_vel[:-1] + self.d[:, None] * de

    # ---------------------------------------------------------------- invariants
    def kinetic_energy(
        self, q: np.ndarray, dq: np.ndarray, foot_velocity: np.ndarray | None = None
    ) -> float:
        """J. 1/2 p'^T M p' with the foot velocity (zero in stance)."""
        dq = np.asarray(dq, float)
        if foot_velocity is None:
            return 0.5 * float(dq @ self.mass_matrix(q) @ dq)
        p = np.concatenate((dq, np.asarray(foot_velocity, float)))
        return 0.5 * float(p @ self.flight_mass_matrix(q) @ p)

    def potential_energy(self, q: np.ndarray, foot_height: float = 0.0) -> float:
        """J. M g y_c (eq. 1)."""
        return self.gravity * (self.total_mass * (foot_height + self.com(q)[1]))

    def angular_momentum_about_com(self, q: np.ndarray, dq: np.ndarray) -> float:
        """Angular momentum about the CoM, kg m^2/s, counter-clockwise positive.

        A link rotating with q' > 0 turns clockwise (its top moves toward +x), so its spin
        contributes ``-I_i q_i'``.  Independent of the foot velocity.
        """
        pos = self.link_coms(q) - self.com(q)
        vel = self.link_com_velocities(q, dq) - self.com_velocity(q, dq)
        orbital = self.m @ (pos[:, 0] * vel[:, 1] - pos[:, 1] * vel[:, 0])
        return float(orbital - self.inertia @ np.asarray(dq, float))

    def foot_impact(
        self, q: np.ndarray, dq: np.ndarray, foot_velocity: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Plastic impact of the foot on the ground (rigid, no slip, no bounce).

        The free chain with velocity ``p- = (q', v_f)`` receives an impulse ``Lambda`` at the foot
        that brings the foot to rest::

            M (p+ - p-) = J^T Lambda,   J p+ = 0,   J = [0  I_2]

        so ``Lambda = -(J M^-1 J^T)^-1 J p-``.  Returns ``(q'+, Lambda)`` (rad/s, N s).  With
        ``v_f = 0`` it is the identity (the paper's impact-free touchdown).
        """
        n = self.n
        mm = self.flight_mass_matrix(q)
        p = np.concatenate((np.asarray(dq, float), np.asarray(foot_velocity, float)))
        minv_jt = np.linalg.solve(mm, np.vstack((np.zeros((n, 2)), np.eye(2))))
        impulse = -np.linalg.solve(minv_jt[n:], p[n:])
        p_plus = p + minv_jt @ impulse
        return p_plus[:n], impulse

    def ground_force(
        self,
        q: np.ndarray,
        dq: np.ndarray,
        ddq: np.ndarray,
        foot_acceleration=(0.0, 0.0),
    ) -> np.ndarray:
        """Ground force on the foot, N: F = M (a_c + g e_y); a_c: absolute CoM acceleration."""
        acc = self.com_acceleration(q, dq, ddq) + np.asarray(foot_acceleration, float)
        return self.total_mass * (acc + np.array([0.0, self.gravity]))
