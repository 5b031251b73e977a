r"""How much of a tracking error the stance controller removes within one stance.

The synchronization controller imposes the error dynamics of eq. 24 on the polar CoM outputs
``e = (rho - r, psi - phi)``::

    e'' + Kd e' + Kp e = 0,     poles  s = (-Kd +- sqrt(Kd^2 - 4 Kp)) / 2

The paper's gains (Table 2: Kp = 8 1/s^2, Kd = 6 1/s; poles -2 and -4 1/s) leave
``e(T) ~ 0.87 e(0)`` after a 68 ms stance: the tracking of the default hop is exact only
because the SLIP starts on the biped's CoM (eqs. 16-19) and the errors start at zero.  A
controller on a real robot (or on MuJoCo's state, where the model differs) starts each stance
with an error and needs error poles fast enough to converge within it.

:func:`tracking_response` integrates one stance whose SLIP starts ``offset`` away from the
biped's CoM (the stance's usual takeoff guard: the SLIP's spring back at rest length) and
reports the error left at takeoff and the torques it costs.  :func:`critically_damped` gives
the gains of a double pole at ``-lam``.  The recommended setting (README "Sustained hopping",
``benchmarks/tracking_gains.py``) is the slowest double pole that leaves at most 1 % of an
initial error at takeoff: ``(1 + lam T) e^{-lam T} <= 0.01``, i.e. ``lam T >= 6.64``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from slipgait.control.sync import SyncGains
from slipgait.engines import get_engine
from slipgait.errors import ConfigError
from slipgait.hybrid.engine import raise_failure
from slipgait.hybrid.guards import GS_STANCE, GUARD_SETS
from slipgait.hybrid.problem import HopProblem
from slipgait.models.layout import stance_layout
from slipgait.slip.model import Slip

__all__ = ["TrackingResponse", "critically_damped", "tracking_response", "poles"]


def critically_damped(lam: float) -> SyncGains:
    """Kp = lam^2, Kd = 2 lam: the error dynamics (eq. 24) with a double pole at -lam (1/s)."""
    if not (np.isfinite(lam) and lam > 0):
        raise ConfigError("lam", f"must be a positive pole magnitude in 1/s, got {lam}")
    return SyncGains(kp=lam * lam, kd=2.0 * lam)


def poles(gains: SyncGains) -> np.ndarray:
    """The two roots of s^2 + Kd s + Kp (1/s), eq. 24."""
    return np.roots([1.0, gains.kd, gains.kp])


@dataclass(frozen=True)
class TrackingResponse:
    """One stance started off the SLIP.

    ``initial`` and ``final``: the tracking error (rho - r, psi - phi, m and rad) at touchdown
    and at takeoff; ``remaining``: |final| / |initial| per output (NaN where the initial error
    is 0); ``peak_tau``: max |tau| over the stance's steps (knee, hip; N m); ``stance_time``: s;
    ``raw``: the integrator's output."""

    initial: np.ndarray
    final: np.ndarray
    remaining: np.ndarray
    peak_tau: np.ndarray
    stance_time: float
    raw: object


def tracking_response(
    problem: HopProblem, gains: SyncGains, offset=(0.0, 0.0, 0.0, 0.0)
) -> TrackingResponse:
    """The stance from ``problem.touchdown`` with the controller's ``gains`` and the SLIP
    started at the CoM's polar state plus ``offset`` (rho, psi, rho', psi'; m, rad, m/s, rad/s),
    so that the tracking error starts at ``-offset``."""
    problem = replace(problem, gains=gains)
    engine = get_engine(problem.options.engine)
    ch = problem.chain
    q0, dq0 = problem.touchdown.q, problem.touchdown.dq
    s0 = engine.slip_state(problem, q0, dq0) + np.asarray(offset, dtype=float)
    slip = Slip.linear(ch.total_mass, float(s0[0]), problem.stiffness_per_mass, ch.gravity)
    ctl = engine.stance_model(problem, slip)
    y0 = np.concatenate((q0, dq0, s0))
    raw = engine.integrate(problem, ctl, GS_STANCE, 0.0, y0, problem.options.max_stance_time)
    if raw.status != 1 or not len(raw.t_events[GUARD_SETS[GS_STANCE].index("takeoff")]):
        raise_failure(raw, GS_STANCE, 0.0, ("no_takeoff", "the stance off the SLIP did not end"))
    st = stance_layout(ch.n)
    errors, peak = [], np.zeros(ch.n - 1)
    for j in range(raw.y.shape[1]):
        y = raw.y[:, j]
        out = ctl.control(y[st.q], y[st.dq], y[st.r :])
        errors.append([out.outputs[0] - y[st.r], out.outputs[1] - y[st.r + 1]])
        peak = np.maximum(peak, np.abs(out.torque))
    errors = np.array(errors)
    initial, final = errors[0], errors[-1]
    with np.errstate(divide="ignore", invalid="ignore"):
        remaining = np.where(initial != 0, np.abs(final) / np.abs(initial), np.nan)
    return TrackingResponse(initial, final, remaining, peak, float(raw.t[-1]), raw)
