r"""Simulating hops: one hop, or many in a row, on the engine the options name.

The hybrid system (phases, guards, resets, failures) is :mod:`slipgait.hybrid`; the engines
that integrate it are :mod:`slipgait.engines` (``SimulationOptions.engine``: ``"fast"``, the
compiled default, or ``"reference"``).  These functions choose the engine once, by name, and
call it; they are the library's entry points (re-exported with the problem types)::

    problem = HopProblem(PlanarChain.paper())        # default touchdown state: one that hops
    hop = simulate_hop(problem)                      # stance -> takeoff -> flight -> touchdown
    hops = simulate_hops(problem, 5)                 # consecutive hops, flights re-planned
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from slipgait.engines import get_engine
from slipgait.errors import ConfigError, SimulationFailure
from slipgait.hybrid.problem import (
    HopProblem,
    SimulationOptions,
    TouchdownState,
    validate_touchdown,
)
from slipgait.hybrid.results import HopResult, PhaseResult
from slipgait.models.layout import stance_layout, state_labels, touchdown_layout

__all__ = [
    "TouchdownState",
    "SimulationOptions",
    "HopProblem",
    "PhaseResult",
    "HopResult",
    "simulate_stance",
    "simulate_flight",
    "simulate_hop",
    "simulate_hops",
    "simulate_hops_until_failure",
    "Disturbances",
    "hop_record",
    "validate_touchdown",
]


def simulate_stance(problem: HopProblem, t0: float = 0.0, foot_x: float = 0.0):
    """The synchronized stance from ``problem.touchdown`` until takeoff: ``(PhaseResult,
    Slip)`` (:meth:`slipgait.hybrid.engine.Engine.stance`)."""
    return get_engine(problem.options.engine).stance(problem, t0, foot_x)


def simulate_flight(
    problem: HopProblem,
    q: np.ndarray,
    dq: np.ndarray,
    t0: float,
    foot_x: float,
    until: str = "touchdown",
):
    """The flight from the takeoff state (q, q'): ``(PhaseResult, plan)``, until the touchdown
    or the end of the plan (:meth:`slipgait.hybrid.engine.Engine.flight`)."""
    return get_engine(problem.options.engine).flight(problem, q, dq, t0, foot_x, until)


def simulate_hop(problem: HopProblem, t0: float = 0.0, foot_x: float = 0.0) -> HopResult:
    """Simulate one hop from ``problem.touchdown`` to the next touchdown.

    Parameters
    ----------
    problem : HopProblem
    t0 : float
        s, time at touchdown.
    foot_x : float
        m, position of the foothold.

    Raises
    ------
    SimulationFailure
        With the kind, phase, time and state of the failure.
    """
    return get_engine(problem.options.engine).hop(problem, t0, foot_x)


@dataclass(frozen=True)
class Disturbances:
    """What the world does to a run of hops (all optional; SI units, radians).

    Attributes
    ----------
    noise_theta, noise_dtheta : float
        rad, rad/s: standard deviations of Gaussian noise added to the touchdown state at
        every touchdown after the first (the state itself is perturbed, not a measurement).
    seed : int
        Seed of the noise (numpy's default_rng).
    pushes : dict of int -> (float, float)
        Hop -> velocity change of the CoM (m/s, x and y) at that hop's touchdown: an impulse
        M dv at the CoM, applied through the joint rates (minimum-norm, the foot stays put).
    steps : dict of int -> float
        Hop -> height (m) of the ground that hop lands on above the ground it took off from.
    known_steps : bool
        Whether the planned landing knows the steps (aims the foot at the step's height: a
        robot that sees the foothold), or lands for the takeoff ground and meets the step
        early or late (False, the default: a blind robot).  Without a planned landing it has
        no effect.
    """

    noise_theta: float = 0.0
    noise_dtheta: float = 0.0
    seed: int = 0
    pushes: dict = field(default_factory=dict)
    steps: dict = field(default_factory=dict)
    known_steps: bool = False

    def __post_init__(self) -> None:
        # the command line's --noise RAD RAD_S (slipgait hop) gives both
        for name, what in (("noise_theta", "RAD (angles)"), ("noise_dtheta", "RAD_S (rates)")):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0.0 <= v <= 1.0):
                raise ConfigError("--noise", f"{what}: must lie in [0, 1], got {v}")
        seed = self.seed
        integer = isinstance(seed, (int, np.integer)) and not isinstance(seed, bool)
        if not (integer and 0 <= seed < 2**63):
            raise ConfigError("--seed", f"must be an integer within [0, 2**63 - 1], got {seed}")
        for k, dv in self.pushes.items():
            if len(dv) != 2 or not all(math.isfinite(c) and abs(c) <= 5.0 for c in dv):
                raise ConfigError("--push", f"hop {k}: a velocity change (vx, vy) within 5 m/s")
        for k, h in self.steps.items():
            if not (math.isfinite(h) and abs(h) <= 0.05):
                raise ConfigError("--ground-step", f"hop {k}: a step within 5 cm, got {h}")


def _pushed(chain, q: np.ndarray, dq: np.ndarray, dv) -> np.ndarray:
    """Joint rates after a CoM velocity change ``dv`` with the foot pinned (min-norm)."""
    jc = chain.com_jacobian(q)
    return dq + np.linalg.lstsq(jc, np.asarray(dv, dtype=float), rcond=None)[0]


def hop_record(hop: HopResult, k: int, nominal: np.ndarray | None) -> dict:
    """One row of ``hops.csv``: the hop's touchdown state, its deviation from the gait, speed,
    apex rise, peak torques and the physics checks of the core hop (tracking, ground force
    against the SLIP's: at every accepted stance step; peak torques: every accepted step of
    both phases; angular momentum about the CoM: at 5 steps of each phase)."""
    ch = hop.problem.chain
    st = stance_layout(ch.n)
    x = hop.problem.touchdown.vector
    stance, flight = hop.stance, hop.flight
    ys = stance.raw.y
    ctl = stance.model
    rho_err = psi_err = grf_err = peak_k = peak_h = 0.0
    moments = []

    def every(m):
        return set(np.linspace(0, m - 1, 5).astype(int).tolist())

    for j in range(ys.shape[1]):
        y = ys[:, j]
        q, dq, s = y[st.q], y[st.dq], y[st.r :]
        out = ctl.control(q, dq, s)
        rho, psi = out.outputs[0], out.outputs[1]
        rho_err = max(rho_err, abs(rho - s[0]))
        psi_err = max(psi_err, abs(psi - s[1]))
        f = ch.ground_force(q, dq, out.ddq)
        grf_err = max(grf_err, float(np.max(np.abs(f - hop.slip.leg_force(s)))))
        peak_k = max(peak_k, abs(out.torque[0]))
        peak_h = max(peak_h, abs(out.torque[-1]))
        if j in every(ys.shape[1]):
            moments.append(ch.angular_momentum_about_com(q, dq))
    m_flight = flight.raw.y.shape[1]
    for j in range(m_flight):
        tau = flight.raw.t[j]
        q, dq, _, _, u = flight.model.solve(tau, flight.raw.y[:, j])
        peak_k = max(peak_k, abs(u[0]))
        peak_h = max(peak_h, abs(u[-1]))
        if j in every(m_flight):
            moments.append(ch.angular_momentum_about_com(q, dq))
    moments = np.array(moments)
    vy_to = hop.takeoff["com_velocity"][1]
    td = hop.next_touchdown
    step = td["foot_position"][0] - stance.foot_x
    row = {
        "hop": k,
        "t_s": stance.t0,
        **{f"theta{i + 1}": float(x[i]) for i in range(ch.n)},
        **{f"dtheta{i + 1}": float(x[ch.n + i]) for i in range(ch.n)},
        "deviation": float(np.linalg.norm(x - nominal)) if nominal is not None else math.nan,
        "speed_m_s": step / hop.cycle_time,
        "step_length_m": step,
        "cycle_time_s": hop.cycle_time,
        "apex_rise_m": 0.5 * max(vy_to, 0.0) ** 2 / ch.gravity,
        "peak_abs_tau_knee_Nm": peak_k,
        "peak_abs_tau_hip_Nm": peak_h,
        "max_tracking_error_m": rho_err,
        "max_tracking_error_rad": psi_err,
        "max_grf_error_N": grf_err,
        "angular_momentum_drift": float(np.ptp(moments) / max(np.max(np.abs(moments)), 1e-9)),
        "touchdown_speed_m_s": float(np.linalg.norm(td["foot_velocity"])),
        "impact_impulse_Ns": float(np.linalg.norm(td.get("impact_impulse", (0.0, 0.0)))),
        "ground_m": hop.landing_ground,
        "stiffness_per_mass": hop.problem.stiffness_per_mass,
        "flight_time_offset_s": hop.problem.flight_time_offset,
    }
    return row


def simulate_hops(
    problem: HopProblem, hops: int, target: TouchdownState | None = None
) -> list[HopResult]:
    """Simulate ``hops`` consecutive hops from ``problem.touchdown``.

    Each next touchdown state starts the next stance (the SLIP is re-initialised from it,
    eqs. 16-19).  A foot that lands moving is stopped by a plastic impact
    (:meth:`PlanarChain.foot_impact`), whose impulse is recorded in ``next_touchdown``.  Every
    flight is re-planned from its actual takeoff state toward ``target`` (default: the
    problem's flight target) with the problem's flight-time rule.

    Raises SimulationFailure for the first hop that fails; ``exc.hop`` is its index.
    """
    results, failure = simulate_hops_until_failure(problem, hops, target)
    if failure is not None:
        raise failure
    return results


def simulate_hops_until_failure(
    problem: HopProblem,
    hops: int,
    target: TouchdownState | None = None,
    feedback=None,
    disturbances: Disturbances | None = None,
    on_hop: Callable[[int, HopResult, dict], None] | None = None,
    keep: Callable[[int], bool] | None = None,
) -> tuple[list[HopResult], SimulationFailure | None]:
    """As :func:`simulate_hops`, but return the hops completed and the failure (or None).

    ``feedback``: a :class:`~slipgait.control.stabilizer.HopFeedback` (or a callable ``k ->
    HopFeedback`` for a schedule of gaits): at each touchdown it sets the coming hop's flight
    target, flight-time offset and k/m from the touchdown state.  ``disturbances``: noise,
    pushes and ground steps (:class:`Disturbances`).  ``on_hop(k, hop, record)`` is called
    after each hop with its :func:`hop_record` (when given, the records are computed);
    ``keep(k)`` says which hops to return (default: all; a long run keeps a few and streams
    the records).  The hops of one run plan their landings from each other's Jacobian
    (:meth:`~slipgait.hybrid.engine.Engine.reusing_landing_jacobian`); a run is reproducible,
    whatever ran before it.
    """
    if hops < 1:
        raise ConfigError("--hops", f"must be at least 1, got {hops}")
    with get_engine(problem.options.engine).reusing_landing_jacobian():
        return _hops_until_failure(problem, hops, target, feedback, disturbances, on_hop, keep)


def _since_hop_start(exc: SimulationFailure, t0: float) -> SimulationFailure:
    """``exc`` with its time counted from the start of its hop (``t0``, s on the run's clock,
    where the engines count it): the time the error line and summary.json give (README,
    "Exit 3")."""
    if t0 == 0.0 or not math.isfinite(exc.time) or type(exc) is not SimulationFailure:
        return exc
    rebased = SimulationFailure(
        exc.kind, exc.phase, exc.time - t0, exc.message, exc.state, exc.labels
    )
    for key, value in vars(exc).items():  # what a caller set on it (none in the engines)
        if key not in vars(rebased):
            setattr(rebased, key, value)
    return rebased.with_traceback(exc.__traceback__)


def _hops_until_failure(problem, hops, target, feedback, disturbances, on_hop, keep):
    chain = problem.chain
    target = problem.flight_target if target is None else target
    dist = disturbances or Disturbances()
    rng = np.random.default_rng(dist.seed)
    results: list[HopResult] = []
    touchdown, t0, foot_x, ground = problem.touchdown, 0.0, 0.0, 0.0
    kpm = problem.stiffness_per_mass
    surprise = 0.0  # s: the last touchdown's sensed time minus its plan's end
    for k in range(hops):
        q, dq = touchdown.q, touchdown.dq
        if k > 0 and (dist.noise_theta or dist.noise_dtheta):
            q = q + rng.normal(0.0, dist.noise_theta, q.size)
            dq = dq + rng.normal(0.0, dist.noise_dtheta, dq.size)
        if k in dist.pushes:
            dq = _pushed(chain, q, dq, dist.pushes[k])
        touchdown = TouchdownState(tuple(q), tuple(dq))
        fb = feedback(k) if callable(feedback) and not hasattr(feedback, "command") else feedback
        hop_target = target
        nominal = None
        over: dict = {}
        if fb is not None:
            cmd = fb.command(touchdown.vector, surprise)
            hop_target = TouchdownState(tuple(cmd.target_q), tuple(cmd.target_dq))
            over = {
                "flight_time_offset": cmd.flight_time_offset,
                "stiffness_per_mass": kpm * cmd.stiffness_scale,
                "rest_length_scale": cmd.rest_length_scale,
                "landing_vx": cmd.landing_vx,
                "landing_speed": cmd.landing_speed,
            }
            if cmd.profile is not None:
                over["profile"] = cmd.profile
            nominal = fb.nominal
        elif target is not None:
            nominal = target.vector
        step = float(dist.steps.get(k, 0.0))
        try:
            hop_problem = replace(
                problem,
                touchdown=touchdown,
                target=hop_target,
                ground_height=step,
                planned_ground_height=step if dist.known_steps else 0.0,
                **over,
            )
            hop = get_engine(problem.options.engine).hop(hop_problem, t0, foot_x, ground)
        except SimulationFailure as exc:
            exc = _since_hop_start(exc, t0)
            exc.hop = k
            exc.args = (f"hop {k}: {exc.args[0]}",)
            return results, exc
        except ConfigError as exc:  # the state reached is no valid touchdown (CoM moving away)
            failure = SimulationFailure(
                "invalid_touchdown",
                "touchdown",
                0.0,  # at the hop's start
                exc.reason,
                np.concatenate((touchdown.theta, touchdown.dtheta)),
                state_labels(touchdown_layout(len(touchdown.theta))),
            )
            failure.hop = k
            return results, failure
        td = hop.next_touchdown
        dq_plus, impulse = chain.foot_impact(
            np.array(td["theta"]), np.array(td["dtheta"]), np.array(td["foot_velocity"])
        )
        td["dtheta_after_impact"] = dq_plus.tolist()
        td["impact_impulse"] = impulse.tolist()
        if keep is None or keep(k):
            results.append(hop)
        if on_hop is not None:
            on_hop(k, hop, hop_record(hop, k, nominal))
        touchdown = TouchdownState(tuple(td["theta"]), tuple(float(v) for v in dq_plus))
        t0, foot_x = hop.flight.t1, td["foot_position"][0]
        surprise = float(hop.residual["touchdown_time_minus_plan_s"])
        ground = hop.landing_ground
    return results, None
