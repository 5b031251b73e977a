r"""Synchronization controller: the biped's CoM follows the SLIP (paper sec. 4, eqs. 20-33).

Outputs ``lambda = (rho, psi)``: distance and angle from the foothold to the biped CoM
(eqs. 18-19).  Their second derivatives are affine in the generalized torques (eqs. 25-28)::

    lambda'' = f(q, q') + g(q) T,     g = (d lambda/dq) D^-1,
    f = q'^T (d^2 lambda/dq^2) q' - (d lambda/dq) D^-1 N,     N = H q' + G

We evaluate ``d lambda/dq = Lam J_c`` and the Hessian term through the Cartesian CoM
(:func:`slipgait.geometry.polar_maps`), which is the same quantity without forming the
3 x 3 x 2 Hessian.  With no ankle torque ``T = Mt u``, ``u = (tau_knee, tau_hip)`` (eqs. 29-30,
docs/method.md sec. 1 convention), and the feedback-linearizing law (eqs. 23, 31-32)::

    u = A^-1 ( [r'', phi''] - Kd e' - Kp e - f ),    A = g Mt,    e = lambda - (r, phi)

gives ``e'' + Kd e' + Kp e = 0`` (eq. 24).  ``A`` is singular exactly on the set of eq. 33; its
reciprocal condition number is monitored (:meth:`SynchronizationController.conditioning`) so that
the simulation stops and reports instead of dividing through a near-singular matrix.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from slipgait.errors import ConfigError
from slipgait.models.chain import (
    PlanarChain,
    bias,
    com,
    com_drift,
    com_jacobian,
    mass_matrix,
)
from slipgait.models.geometry import polar_maps
from slipgait.models.layout import stance_layout
from slipgait.schema import all_of, non_negative, option, validate, within
from slipgait.slip.model import Slip, stance_acceleration

__all__ = [
    "SyncGains",
    "SynchronizationController",
    "StanceControl",
    "slip_initial_state",
]


@dataclass(frozen=True)
class SyncGains:
    """PD gains of the error dynamics e'' + Kd e' + Kp e = 0 (eq. 24; Table 2: Kp = 8, Kd = 6),
    TOML section ``[controller]``."""

    SECTION: ClassVar[str] = "controller"

    kp: float = option(
        8.0,
        unit="1/s^2",
        doc="proportional gain of e'' + Kd e' + Kp e = 0 (eq. 24)",
        check=all_of(non_negative, within(0.0, 1e8)),
    )
    kd: float = option(
        6.0, unit="1/s", doc="derivative gain", check=all_of(non_negative, within(0.0, 1e5))
    )

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class StanceControl:
    """Everything the controller computes at one instant of stance.

    Attributes
    ----------
    ddq : ndarray (n,)
        Joint accelerations of the closed loop, rad/s^2.
    torque : ndarray (n-1,)
        Joint torques (tau_knee, tau_hip), N m.
    decoupling : ndarray (2, 2)
        A = g(q) Mt of eq. 31.
    slip_acceleration : tuple
        (r'', phi'') of the SLIP.
    outputs : tuple
        (rho, psi, rho', psi') of the biped.
    """

    ddq: np.ndarray
    torque: np.ndarray
    decoupling: np.ndarray
    slip_acceleration: tuple[float, float]
    outputs: tuple[float, float, float, float]


def slip_initial_state(chain: PlanarChain, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """SLIP state equal to the biped's CoM in polar form at touchdown (eqs. 16-19).

    Returns (r, phi, r', phi') = (rho, psi, rho', psi'); the rest length is r0 = rho, so that
    the spring is unloaded at touchdown and e(0) = e'(0) = 0.
    """
    return np.array(chain.polar(q, dq))


@dataclass(frozen=True)
class SynchronizationController:
    """Feedback-linearizing controller that makes the biped's (rho, psi) track a SLIP (eq. 32).

    Attributes
    ----------
    chain : PlanarChain
        Must have exactly 3 links (2 actuated joints for 2 tracked outputs).
    slip : Slip
        The master model; its rest length is the touchdown rho.
    gains : SyncGains
    """

    chain: PlanarChain
    slip: Slip
    gains: SyncGains = SyncGains()

    def __post_init__(self) -> None:
        if self.chain.n != 3:
            raise ConfigError(
                "links",
                f"the synchronization controller needs exactly 3 links (2 actuated joints "
                f"for the 2 outputs rho, psi), got {self.chain.n}",
            )
        object.__setattr__(self, "_mt", self.chain.actuation)

    def control(self, q: np.ndarray, dq: np.ndarray, s: np.ndarray) -> StanceControl:
        """Closed-loop torques and accelerations at biped state (q, q') and SLIP state s."""
        ch = self.chain
        mtot = ch.total_mass
        mt = self._mt
        dmat = mass_matrix(ch.cmat, q)
        nvec = bias(ch.cmat, ch.w, ch.gravity, q, dq)
        jc = com_jacobian(ch.w, mtot, q)
        c = com(ch.w, mtot, q)
        dc = jc @ dq
        lam, kappa, rho, psi, drho, dpsi = polar_maps(c, dc)
        # D^-1 [Mt, N] in one factorisation
        sol = np.linalg.solve(dmat, np.column_stack((mt, nvec)))
        lj = lam @ jc
        a = lj @ sol[:, :2]
        f = lj @ (-sol[:, 2]) + lam @ com_drift(ch.w, mtot, q, dq) + kappa
        ddr, ddphi = stance_acceleration(self.slip, s[0], s[1], s[2], s[3])
        kp, kd = self.gains.kp, self.gains.kd
        v = np.array(
            [
                ddr - kd * (drho - s[2]) - kp * (rho - s[0]),
                ddphi - kd * (dpsi - s[3]) - kp * (psi - s[1]),
            ]
        )
        u = np.linalg.solve(a, v - f)
        ddq = sol[:, :2] @ u - sol[:, 2]
        return StanceControl(ddq, u, a, (ddr, ddphi), (rho, psi, drho, dpsi))

    def rhs(self, t: float, y: np.ndarray) -> np.ndarray:
        """Closed-loop stance ODE in the layout y = (q, q', r, phi, r', phi')."""
        st = stance_layout(self.chain.n)
        out = self.control(y[st.q], y[st.dq], y[st.r :])
        ddr, ddphi = out.slip_acceleration
        return np.concatenate((y[st.dq], out.ddq, (y[st.dr], y[st.dphi], ddr, ddphi)))

    def conditioning(self, q: np.ndarray) -> float:
        """Reciprocal condition number (sigma_min / sigma_max) of A = g(q) Mt (eq. 33).

        Zero on the singular set of eq. 33; depends on q only.
        """
        ch = self.chain
        mtot = ch.total_mass
        jc = com_jacobian(ch.w, mtot, q)
        c = com(ch.w, mtot, q)
        lam, *_ = polar_maps(c, np.zeros(2))
        a = lam @ jc @ np.linalg.solve(mass_matrix(ch.cmat, q), self._mt)
        sv = np.linalg.svd(a, compute_uv=False)
        return float(sv[-1] / sv[0])
