r"""The engine contract and the hybrid logic of the hop, written once for every backend.

Phases, guards and resets::

    stance  y = (q, q', r, phi, r', phi')           foot pinned at (x_foot, 0)
      guards GUARD_SETS[GS_STANCE]: takeoff (r = r0, moving out) ends it; the others are failures
      reset:  foot released with zero velocity; flight plan from the takeoff state
    flight  y = (q_n, q_n', x_f, y_f, x_f', y_f')   lower n-1 angles prescribed (eq. 7)
      guards GUARD_SETS[GS_TOUCHDOWN]: the foot reaches the ground (robust to grazing contact)
      or, for the periodic-gait map, GUARD_SETS[GS_PLAN_END] up to the end of the plan
    touchdown: the next stance starts; a foot landing with a velocity is stopped by a plastic
      impact (``PlanarChain.foot_impact``), the SLIP re-initialised from the state (eqs. 16-19)

:class:`Engine` is the contract, after scipy's ``OdeSolver``: a backend declares only what
differs (how the closed-loop models are evaluated, how a phase is integrated with a guard set,
how a guard's root is located on the dense output), and this class builds the phases, the
touchdown logic, the hop, the periodicity residual of eq. 11 and the failures from those
primitives.  The backends are registered by name in :mod:`slipgait.engines`; nothing above that
registry branches on an engine's name.

Failures (terminal guards, time limits, a solver that gives up) are
:class:`~slipgait.errors.SimulationFailure` with the kind, message and direction of the guard
from :mod:`slipgait.hybrid.guards`, the time since the start of the hop and the phase state.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping
from contextlib import contextmanager
from dataclasses import replace
from typing import ClassVar

import numpy as np

from slipgait.control.flight import CubicProfile, landing_window_plan
from slipgait.control.flight import plan_flight as _plan_flight
from slipgait.errors import ConfigError, SimulationFailure
from slipgait.hybrid.guards import GS_PLAN_END, GS_STANCE, GS_TOUCHDOWN, GUARD_SETS
from slipgait.hybrid.problem import HopProblem, SimulationOptions, TouchdownState
from slipgait.hybrid.results import HopResult, PhaseResult
from slipgait.models.layout import (
    FLIGHT,
    METRICS,
    stance_layout,
    state_labels,
    touchdown_layout,
)
from slipgait.slip.model import Slip

__all__ = [
    "Engine",
    "with_offsets",
    "EQ11_LABELS",
    "eq11_residual",
    "plan_flight",
    "problem_at",
    "raise_failure",
    "no_flight",
    "windowed",
]

EQ11_LABELS = ("theta_top", "dtheta_top", "foot_y", "foot_vy", "foot_vx")
"""The five conditions of eq. 11 at the next touchdown (rad, rad/s, m, m/s, m/s)."""

LANDING_REUSE_MISS = 1e-9
"""m, m/s: a planned landing that converged this far leaves its Jacobian for the next one."""
CLEARANCE_ROUNDS = 3
"""Times a planned landing whose foot dips below the ground before the plan's end lifts the
swing and solves again (:meth:`Engine.planned_landing`)."""
WINDOW_CLEARANCE_ROUNDS = 12
"""The same for a plan with a landing window (:func:`~slipgait.control.flight.landing_window_plan`):
its first segment squeezes the swing into T_w and matches the window's acceleration there, so
a lift raises the foot less than :func:`_lifted_profile`'s first-order estimate; measured
2026-12-15 at the 1.0 m/s gait's nominal hop (windows 5-8 mm, landings 0.2-0.4 m/s): after 3
rounds the foot still dipped 1.1-5.0 mm through the ground mid-swing, after 12 it cleared."""
WINDOW_DIP_TOLERANCE = 0.25
"""Fraction of a landing window's height by which its swing may pass below the window's start
before the window without a lift (:meth:`Engine.planned_landing`).  Without it (any dip
above round-off lifted) the window loop's nominal swing touched that line, so that a
perturbation of one sign lifted the swing and the other did not: measured 2026-12-15 at
0.5 m/s with a 4 mm window, -1e-3 rad/s of dtheta1 dipped 5 micrometres below it, 12 lifts of
2 mm followed, and the deviation after one hop was 0.34 (the +1e-3 one: 2e-4)."""
CLEARANCE_SAMPLES = 64
"""Instants of the flight at which a planned landing checks the foot's clearance."""
CLEARANCE_ROUNDOFF = 1e-9
"""m: a foot this little below the ground before the plan's end is round-off, not a dip."""
CLEARANCE_MARGIN = 0.002
"""m: a lifted swing aims this far above the ground where the foot dipped."""
LIFT_LIMIT = 0.3
"""rad: the largest offset of the quintic's shape a lift adds per joint."""
LANDING_FALLBACK_MISS = 1e-3
"""m, m/s: a planned landing whose best plan misses the ground (height, velocity) by more
than this flies the unadjusted plan instead (:meth:`Engine.planned_landing`)."""
_PENETRATION_ROUNDOFF = 1e-12
"""m. A foot-height minimum this little below zero is round-off of a tangential landing."""
_RESTART_DELAY = 1e-9
"""s. After a minimum above the ground, integration restarts this much later (state from the
dense output) so that the guard starts strictly positive."""


# ============================================================================== failures
def phase_labels(phase: str, size: int) -> tuple[tuple[str, str], ...]:
    """``(name, unit)`` of the entries of a ``phase`` state of ``size`` entries: the stance
    layout (q, dq, r, phi, dr, dphi), the flight layout (q_top, dq_top, foot, foot_v) or the
    touchdown state (q, dq)."""
    if phase == "stance":
        return state_labels(stance_layout((size - 4) // 2))
    if phase == "flight" and size == FLIGHT.size:
        return state_labels(FLIGHT)
    return state_labels(touchdown_layout(size // 2))


def raise_failure(raw, guard_set: int, t0: float, limit: tuple[str, str]) -> None:
    """Raise the SimulationFailure of a phase that did not end on its own event: the first
    failure guard that fired (kind and message from the guard table), a solver failure, or
    ``limit = (kind, message)`` when it ran out of time."""
    gs = GUARD_SETS[guard_set]
    for guard, times, states in zip(gs.guards, raw.t_events, raw.y_events, strict=True):
        if not guard.failure or len(times) == 0:
            continue
        raise SimulationFailure(
            guard.name, gs.phase, t0 + times[0], guard.message, states[0],
            phase_labels(gs.phase, len(states[0])),
        )  # fmt: skip
    labels = phase_labels(gs.phase, raw.y.shape[0])
    if raw.status == -1:
        raise SimulationFailure(
            "integration_failed", gs.phase, t0 + raw.t[-1],
            "the integrator could not continue: its step fell below the spacing of floating-"
            "point numbers (the dynamics is stiff or singular there)",
            raw.y[:, -1], labels,
        )  # fmt: skip
    raise SimulationFailure(limit[0], gs.phase, t0 + raw.t[-1], limit[1], raw.y[:, -1], labels)


def no_flight(t0: float, q, dq) -> SimulationFailure:
    """The failure of a takeoff after which the ballistic CoM never comes back down to its
    height in the touchdown posture (no ballistic flight time)."""
    return SimulationFailure(
        "no_flight",
        "flight",
        t0,
        "the ballistic CoM never comes down to its height in the touchdown posture",
        np.concatenate((q, dq)),
        state_labels(touchdown_layout(len(q))),
    )


def _lifted_profile(chain, profile, plan, tau: float, lift: float):
    """``profile`` (made quintic) with offsets that raise the foot by about ``lift`` (m) at
    time ``tau`` of ``plan``, relative to the hip: the foot's height below the hip is
    ``sum_j l_j cos q_j`` over the prescribed joints, so offsets ``dq = lift g / |g|^2`` with
    ``g_j = l_j sin q_j`` raise it by ``lift`` to first order; the quintic's correction at
    ``s = tau / T`` is ``(256 / 9) s^2 (1 - s)^2`` times equal early and late offsets (its
    value at s = 1/4 and 3/4), so these are ``dq`` over that weight.  None where the lift
    needs more than :data:`LIFT_LIMIT` (the joints cannot raise the foot there)."""
    m = chain.n - 1
    qp, _, _ = plan.evaluate(tau)
    g = np.array([chain.links[j].length * math.sin(qp[j]) for j in range(m)])
    s = tau / plan.duration
    weight = 256.0 / 9.0 * s * s * (1.0 - s) ** 2
    if not (g @ g > 1e-12 and weight > 1e-3):
        return None
    dq = lift * g / (g @ g) / weight
    if np.max(np.abs(dq)) > LIFT_LIMIT:
        return None
    early = np.asarray(profile.early, dtype=float) + dq
    late = np.asarray(profile.late, dtype=float) + dq
    if np.max(np.abs(np.concatenate((early, late)))) > math.pi:
        # lifts that add up past the offsets' range ([flight] early_offset, late_offset):
        # no such swing (a ConfigError escaped a windowed loop's design here, measured
        # 2026-12-15: a 4 mm window with a 0.35 m/s landing at the default gait)
        return None
    return replace(
        profile,
        kind="quintic",
        early=tuple(float(v) for v in early),
        late=tuple(float(v) for v in late),
    )


def _check_touchdown_conditioning(rc0: float, opt: SimulationOptions, t0: float, state) -> None:
    """Raise singular_decoupling when the stance starts on the singular set of eq. 33 (the
    guard, which watches for a downward crossing, cannot see a start below its threshold)."""
    if rc0 < opt.singular_tolerance:
        raise SimulationFailure(
            "singular_decoupling",
            "stance",
            t0,
            f"the decoupling matrix of eq. 31 is near-singular at touchdown "
            f"(sigma_min/sigma_max = {rc0:.3g} < {opt.singular_tolerance:.3g})",
            state,
            phase_labels("stance", len(state)),
        )


def _check_touchdown_rates(dq, opt: SimulationOptions, t0: float, state) -> None:
    """Raise joint_rate_at_touchdown when a joint rate already exceeds ``max_joint_rate`` as
    the stance starts (the zero_dynamics_diverged guard, max_joint_rate - max |q_i'|, watches
    for a downward crossing, which a stance that starts above the limit never makes)."""
    rates = np.abs(np.asarray(dq, dtype=float))
    i = int(np.argmax(rates))
    if rates[i] > opt.max_joint_rate:
        raise SimulationFailure(
            "joint_rate_at_touchdown",
            "stance",
            t0,
            f"|dtheta{i + 1}| = {rates[i]:.4g} rad/s at touchdown already exceeds "
            f"simulation.max_joint_rate = {opt.max_joint_rate:g} rad/s (raise the limit or "
            "lower the touchdown rates)",
            state,
            phase_labels("stance", len(state)),
        )


def problem_at(
    base: HopProblem, td: TouchdownState, target: TouchdownState | None, flight_time
) -> HopProblem:
    """``base`` at another touchdown state; a state that cannot start a stance (body below the
    ground, CoM moving away from the foot) is a SimulationFailure of that trial point."""
    try:
        return replace(base, touchdown=td, target=target, flight_time=flight_time)
    except ConfigError as exc:
        raise SimulationFailure(
            "invalid_touchdown", "touchdown", 0.0, str(exc), np.concatenate((td.theta, td.dtheta)),
            state_labels(touchdown_layout(len(td.theta))),
        ) from None  # fmt: skip


def with_offsets(base: HopProblem, offsets) -> HopProblem:
    """``base`` with the quintic profile's offsets (early1, early2, late1, late2), rad."""
    off = np.asarray(offsets, dtype=float)
    return replace(
        base,
        profile=replace(base.profile, early=(off[0], off[1]), late=(off[2], off[3])),
    )


# ============================================================================ flight plan
def plan_flight(problem: HopProblem, q: np.ndarray, dq: np.ndarray, t0: float):
    """The flight plan of ``problem`` from the takeoff state (q, q') toward its flight target
    (:func:`slipgait.control.flight.plan_flight` with the problem's profile and flight time);
    raises ``no_flight`` when there is no ballistic flight time."""
    target = problem.flight_target
    plan = _plan_flight(
        problem.chain, q, dq, target.q, target.dq, problem.profile, problem.flight_time,
        problem.flight_time_offset,
    )  # fmt: skip
    if plan is None:
        raise no_flight(t0, q, dq)
    return plan


def windowed(problem: HopProblem, profile, q, dq, plan, foot_velocity):
    """``plan`` with the landing window of ``profile`` (``profile.landing_window`` m above the
    touchdown point, :func:`slipgait.control.flight.landing_window_plan`) toward the foot's
    planned landing velocity ``foot_velocity`` (m/s; None: no planned landing, no window);
    ``plan`` itself where there is no window or it does not fit into the flight."""
    if foot_velocity is None or not profile.landing_window > 0.0:
        return plan
    out = landing_window_plan(
        problem.chain, q, dq, plan, float(problem.flight_target.theta[-1]), foot_velocity,
        profile.landing_window, profile.window_overrun,
    )  # fmt: skip
    return plan if out is None else out


def eq11_residual(q_top: float, dq_top: float, foot: np.ndarray, foot_v: np.ndarray, target):
    """The five conditions of eq. 11 (:data:`EQ11_LABELS`): torso angle and rate back at the
    target's, foot on the ground at rest."""
    return np.array(
        [q_top - target.theta[-1], dq_top - target.dtheta[-1], foot[1], foot_v[1], foot_v[0]]
    )


def _sampled_metrics(info: Mapping, n: int, margin: float) -> np.ndarray:
    """``Engine.evaluate_gait``'s numbers from the phases of a plan-end evaluation (the
    definitions of ``models.layout.METRICS``, trapezoid rule over ``n`` samples per phase)."""
    problem, stance, flight, plan = info["problem"], info["stance"], info["flight"], info["plan"]
    ch = problem.chain
    st = stance_layout(ch.n)
    m = np.zeros(METRICS.size)
    for key in ("min_grf_y", "min_clearance", "clearance_margin", "min_body_height"):
        m[getattr(METRICS, key)] = np.inf
    y_to = stance.final_state
    v_to = ch.com_velocity(y_to[st.q], y_to[st.dq])
    t_st, tf = stance.duration, plan.duration
    y_end = flight.final_state
    m[METRICS.step_length] = y_end[FLIGHT.foot][0]
    m[METRICS.stance_time] = t_st
    m[METRICS.cycle_time] = t_st + tf
    m[METRICS.speed] = y_end[FLIGHT.foot][0] / (t_st + tf)
    m[METRICS.takeoff_vx], m[METRICS.takeoff_vy] = v_to
    m[METRICS.apex_rise] = 0.5 * max(v_to[1], 0.0) ** 2 / ch.gravity
    taus, powers = [], []

    def integrals(phase_taus, phase_powers, phase_times):
        e = np.trapezoid([float(u @ u) for u in phase_taus], phase_times)
        w = np.trapezoid([float(np.maximum(pw, 0.0).sum()) for pw in phase_powers], phase_times)
        return e, w

    fx, fy = [], []
    st_times = np.linspace(0.0, t_st, n)
    for t in st_times:
        y = stance.raw.sol(t)
        q, dq = y[st.q], y[st.dq]
        out = stance.model.control(q, dq, y[st.r :])
        f = ch.ground_force(q, dq, out.ddq)
        fx.append(f[0])
        fy.append(f[1])
        m[METRICS.min_body_height] = min(
            m[METRICS.min_body_height], np.min(ch.joint_positions(q)[1:, 1])
        )
        taus.append(out.torque)
        powers.append(out.torque * np.diff(dq))
    fy_arr = np.array(fy)
    loaded = fy_arr > 1e-6 * max(fy_arr.max(), 0.0)
    m[METRICS.min_grf_y] = fy_arr[1:-1].min()  # F_y = k (r0 - r) is 0 at both ends by design
    m[METRICS.friction] = float(np.max(np.abs(np.array(fx)[loaded] / fy_arr[loaded]), initial=0))
    effort, work = integrals(taus, powers, st_times)
    fl_times = np.linspace(0.0, tf, n)
    f_taus, f_powers = [], []
    for k, tau in enumerate(fl_times):
        y = flight.raw.sol(tau)
        q, dq, _, _, u = flight.model.solve(tau, y)
        f_taus.append(u)
        f_powers.append(u * np.diff(dq))
        foot_y = y[FLIGHT.foot][1]
        m[METRICS.min_body_height] = min(
            m[METRICS.min_body_height], foot_y + np.min(ch.joint_positions(q)[1:, 1])
        )
        if 0 < k < n - 1:
            s = tau / tf
            need = margin * 16.0 * s * s * (1.0 - s) ** 2
            m[METRICS.min_clearance] = min(m[METRICS.min_clearance], foot_y)
            m[METRICS.clearance_margin] = min(m[METRICS.clearance_margin], foot_y - need)
    e, w = integrals(f_taus, f_powers, fl_times)
    effort, work = effort + e, work + w
    tau_all = np.abs(np.vstack((np.array(taus), np.array(f_taus))))
    m[METRICS.peak_tau_knee], m[METRICS.peak_tau_hip] = tau_all.max(axis=0)
    m[METRICS.smooth_peak_tau] = float(np.sum(tau_all**20.0) ** (1.0 / 20.0))
    m[METRICS.effort] = effort
    m[METRICS.positive_work] = work
    m[METRICS.mid_clearance] = flight.raw.sol(0.5 * tf)[FLIGHT.foot][1]
    return m


# ================================================================================ engine
def _joined(parts: list, axis: int = 0) -> np.ndarray:
    """``np.concatenate(parts, axis)``, the one part itself when there is one (no copy)."""
    return parts[0] if len(parts) == 1 else np.concatenate(parts, axis=axis)


def _check_step(problem: HopProblem, segments, t: float, y: np.ndarray) -> None:
    """A flight onto higher ground whose foot never rose above it trips on the step (a
    SimulationFailure ``foot_trips``), rather than land inside it."""
    if problem.ground_height <= 0.0:
        return
    peak = max(float(np.max(seg.y[FLIGHT.foot][1])) for seg in segments)
    if peak < problem.ground_height:
        raise SimulationFailure(
            "foot_trips",
            "flight",
            t,
            f"the foot never rose above the ground it lands on ({problem.ground_height * 1e3:.3g}"
            f" mm higher; its highest {peak * 1e3:.3g} mm): it trips on the step",
            y,
            phase_labels("flight", len(y)),
        )


class Engine(ABC):
    """A backend of the hybrid simulation (module docstring).

    A backend declares :attr:`name` and the primitives below; everything else is built here.
    """

    name: ClassVar[str]

    # ------------------------------------------------------------- backend primitives
    def check(self, problem: HopProblem) -> None:  # noqa: B027 - optional hook
        """Raise ConfigError when this backend cannot simulate ``problem``."""

    @abstractmethod
    def slip_state(self, problem: HopProblem, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """(rho, psi, rho', psi') of the biped's CoM about the foot: the SLIP's start (eqs.
        16-19)."""

    @abstractmethod
    def stance_model(self, problem: HopProblem, slip: Slip):
        """The closed-loop stance model: a SynchronizationController (``control``,
        ``conditioning``, ``rhs``)."""

    @abstractmethod
    def flight_model(self, problem: HopProblem, plan: CubicProfile):
        """The closed-loop flight model: a FlightDynamics (``solve``, ``full_state``, ``rhs``)."""

    @abstractmethod
    def integrate(self, problem, model, guard_set: int, t_start: float, y0, t_bound: float):
        """Integrate ``model`` from (t_start, y0) toward ``t_bound`` until a guard of
        ``GUARD_SETS[guard_set]`` fires.  Returns a solve_ivp-like result (``status`` 0 at
        t_bound, 1 on a guard, -1 failed; ``t``, ``y``, ``t_events``, ``y_events`` per guard,
        dense ``sol`` with breakpoints ``sol.ts``, ``nfev``, ``message``)."""

    @abstractmethod
    def foot_root(self, problem, model, raw, t_a: float, t_b: float) -> float:
        """The root of the foot height (the touchdown guard) on ``raw``'s dense output within
        [t_a, t_b], to 1e-15 s."""

    @abstractmethod
    def join(self, raws: list, **fields):
        """One result from consecutive integrations ``raws`` of a flight (restarts), with the
        given fields (``t``, ``y``, ``sol``, ``t_events``, ``y_events``)."""

    @abstractmethod
    def join_dense(self, ts: np.ndarray, raws: list):
        """One dense solution with breakpoints ``ts`` from those of ``raws``."""

    def flight_plan(self, problem: HopProblem, q: np.ndarray, dq: np.ndarray, t0: float):
        """The flight plan from the takeoff state (:func:`plan_flight`); a backend may evaluate
        the same rule on its own kernels."""
        return plan_flight(problem, q, dq, t0)

    def warm_up(self) -> None:  # noqa: B027 - nothing to prepare by default
        """Prepare the backend (compile kernels); a no-op by default."""

    # ----------------------------------------------------------------------- phases
    def stance(
        self, problem: HopProblem, t0: float = 0.0, foot_x: float = 0.0, ground: float = 0.0
    ):
        """Integrate the synchronized stance from ``problem.touchdown`` until takeoff.

        Returns ``(PhaseResult, Slip)``; raises SimulationFailure.
        """
        self.check(problem)
        ch, opt = problem.chain, problem.options
        q0, dq0 = problem.touchdown.q, problem.touchdown.dq
        s0 = self.slip_state(problem, q0, dq0)
        r0 = float(s0[0]) * problem.rest_length_scale
        slip = Slip.linear(ch.total_mass, r0, problem.stiffness_per_mass, ch.gravity)
        ctl = self.stance_model(problem, slip)
        y0 = np.concatenate((q0, dq0, s0))
        _check_touchdown_rates(dq0, opt, t0, y0)
        _check_touchdown_conditioning(ctl.conditioning(q0), opt, t0, y0)
        raw = self.integrate(problem, ctl, GS_STANCE, 0.0, y0, opt.max_stance_time)
        if raw.status != 1 or len(raw.t_events[GUARD_SETS[GS_STANCE].index("takeoff")]) == 0:
            raise_failure(
                raw,
                GS_STANCE,
                t0,
                (
                    "no_takeoff",
                    f"the spring did not return to rest length within "
                    f"max_stance_time = {opt.max_stance_time} s",
                ),
            )
        return PhaseResult("stance", t0, t0 + raw.t[-1], raw, ctl, foot_x, ground), slip

    def flight(
        self,
        problem: HopProblem,
        q: np.ndarray,
        dq: np.ndarray,
        t0: float,
        foot_x: float,
        until: str = "touchdown",
        ground: float = 0.0,
    ) -> tuple[PhaseResult, CubicProfile]:
        """Integrate the flight from the takeoff state (q, q') with the foot at (foot_x, 0) at
        rest.

        ``until="touchdown"`` stops when the foot reaches the ground (the physical hop);
        ``until="plan_end"`` integrates to the end of the flight plan, tau = T_f, without a
        touchdown guard: the state there is what eq. 11 tests, and it depends smoothly on the
        touchdown state (the periodic-gait solver uses it).
        """
        if until not in ("touchdown", "plan_end"):
            raise ValueError(f"until: expected 'touchdown' or 'plan_end', got {until!r}")
        self.check(problem)
        q = np.ascontiguousarray(q, dtype=float)
        dq = np.ascontiguousarray(dq, dtype=float)
        landing_v = None
        if problem.landing_speed is not None:
            landing_v = (float(problem.landing_vx), -float(problem.landing_speed))
            problem = self.planned_landing(problem, q, dq, t0)
        plan = self.flight_plan(problem, q, dq, t0)
        plan = windowed(problem, problem.profile, q, dq, plan, landing_v)
        dyn = self.flight_model(problem, plan)
        y0 = FLIGHT.empty()
        y0[FLIGHT.q_top], y0[FLIGHT.dq_top] = q[-1], dq[-1]
        y0[FLIGHT.foot] = (foot_x, 0.0)
        _, _, _, af0, _ = dyn.solve(0.0, y0)
        if not af0[1] > 0:
            raise SimulationFailure(
                "foot_does_not_lift",
                "flight",
                t0,
                f"the flight plan accelerates the foot into the ground "
                f"(y_f'' = {af0[1]:.4g} m/s^2)",
                y0,
                state_labels(FLIGHT),
            )
        if until == "plan_end":
            raw = self._flight_to_plan_end(problem, dyn, y0, plan)
            if raw.status != 0:
                raise_failure(raw, GS_PLAN_END, t0, ("integration_failed", ""))
        else:
            raw = self._flight_to_touchdown(problem, dyn, y0, t0, plan.window_start)
        return PhaseResult("flight", t0, t0 + raw.t[-1], raw, dyn, 0.0, ground), plan

    _landing_reuse: bool = False
    _landing_jacobian: np.ndarray | None = None
    _landing_z: np.ndarray | None = None

    @contextmanager
    def reusing_landing_jacobian(self):
        """Within this context each planned landing starts from the Jacobian the previous one
        ended with (:meth:`planned_landing`): consecutive hops of one run, whose flights differ
        little, skip the finite differences.  Outside it (the design of a loop, its
        linearization) every landing is computed afresh, so that its result does not depend
        on what ran before."""
        self._landing_reuse, self._landing_jacobian, self._landing_z = True, None, None
        try:
            yield self
        finally:
            self._landing_reuse, self._landing_jacobian, self._landing_z = False, None, None

    def planned_landing(self, problem: HopProblem, q, dq, t0: float) -> HopProblem:
        """``problem`` with the flight time offset and the target shank and thigh rates that
        land the foot at the plan's end on the ground ``problem.planned_ground_height`` above the
        takeoff ground (0: the takeoff ground; a perceived step otherwise), moving at
        (``problem.landing_vx``, -``problem.landing_speed``): Broyden's method (a forward-
        difference Jacobian, updated along every step by the secant condition
        ``J += (df - J dz) dz^T / (dz^T dz)``) on the flight to the plan's end from the
        takeoff state (q, q'), at most 8 iterations, to 1e-12 m and m/s.  Within
        :meth:`reusing_landing_jacobian` the Jacobian is the previous landing's (when that one
        converged to :data:`LANDING_REUSE_MISS`), replaced by a fresh one as soon as a step
        does not halve the miss; measured 2026-12-15 on 200 noisy hops of the default and the
        1.0 m/s loop: 8 flight integrations per hop instead of 14 (the chord method with a
        fixed Jacobian converged by a factor ~15 per step and used all 8 iterations).  Where
        it does not converge (far from the gait) the best iterate is flown if it misses by
        less than :data:`LANDING_FALLBACK_MISS`; with a landing window, the plain planned
        landing (the window dropped for this hop) is tried next; the unadjusted plan
        otherwise, and the foot then lands where it meets the ground, as a robot's would."""
        n = problem.chain.n
        target = problem.flight_target
        v = np.array([problem.landing_vx, -float(problem.landing_speed)])
        landing_height = float(problem.planned_ground_height)
        y0 = FLIGHT.empty()
        y0[FLIGHT.q_top], y0[FLIGHT.dq_top] = q[-1], dq[-1]

        def trial(z):
            tdq = np.array(target.dtheta, dtype=float)
            tdq[: n - 1] += z[1:]
            return tdq, problem.flight_time_offset + z[0]

        def flight_end(z, profile):
            """The miss (foot height, velocity error) at the plan's end, and the deepest dip
            of the foot below the ground before the plan's end (m; <= 0: none; on the dense
            output at :data:`CLEARANCE_SAMPLES` instants), its time and the plan."""
            tdq, offset = trial(z)
            plan = _plan_flight(
                problem.chain, q, dq, target.q, tdq, profile, problem.flight_time, offset
            )
            if plan is None:
                raise no_flight(t0, q, dq)
            plan = windowed(problem, profile, q, dq, plan, v)  # the torso: target's angle
            raw = self._flight_to_plan_end(problem, self.flight_model(problem, plan), y0, plan)
            if raw.status != 0:
                raise_failure(raw, GS_PLAN_END, t0, ("integration_failed", ""))
            y = raw.y[:, -1]
            ts = np.linspace(0.0, plan.duration, CLEARANCE_SAMPLES + 1)[:-1]
            heights = raw.sol(ts)[FLIGHT.foot][1]
            # the ground under the foot: the takeoff ground up to the foot's highest point, the
            # landing ground (``planned_ground_height``) after it (a step's edge lies under the
            # swing's apex); with no step, the takeoff ground throughout
            ground = np.where(np.arange(ts.size) < np.argmax(heights), 0.0, landing_height)
            dips = ground - heights
            if plan.window_start > 0.0:
                # a landing window: once the swing has risen above the window's start, it stays
                # above it until the window (a blind step up to that height meets the foot in
                # the window, not in a low forward sweep), to within WINDOW_DIP_TOLERANCE of
                # the window's height: that line is no ground, and a lift for a dip of
                # micrometres made the map jump (module constant)
                need = landing_height + profile.landing_window
                risen = heights >= need
                if risen.any():
                    later = (np.arange(ts.size) > np.argmax(risen)) & (ts < plan.window_start)
                    slack = WINDOW_DIP_TOLERANCE * profile.landing_window
                    dips = np.where(later, np.maximum(dips, need - slack - heights), dips)
            i = int(np.argmax(dips))
            dip = (float(dips[i]), float(ts[i]), plan)
            miss_height = y[FLIGHT.foot][1] - landing_height
            return np.concatenate(([miss_height], y[FLIGHT.foot_v] - v)), dip

        h = np.array([1e-7] + [1e-6] * (n - 1))

        def solve(profile):
            def miss(z):
                return flight_end(z, profile)[0]

            def fd_jacobian(z, f):
                return np.column_stack(
                    [(miss(z + h[k] * np.eye(n)[k]) - f) / h[k] for k in range(n)]
                )

            z = np.zeros(n)
            if self._landing_reuse and self._landing_z is not None and profile is problem.profile:
                z = self._landing_z.copy()
            f, dip = flight_end(z, profile)
            best = (float(np.max(np.abs(f))), z, f, dip)
            jac = self._landing_jacobian if self._landing_reuse else None
            fresh = jac is None or jac.shape != (n, n)
            if fresh:
                jac = fd_jacobian(z, f)
            for _ in range(8):
                if best[0] < 1e-12:
                    break
                try:
                    dz = -np.linalg.solve(jac, f)
                    f_new, dip = flight_end(z + dz, profile)
                except (np.linalg.LinAlgError, SimulationFailure):
                    f_new = None
                if f_new is None or (not fresh and np.max(np.abs(f_new)) > 0.5 * np.max(np.abs(f))):
                    if fresh:
                        break
                    # the last landing's Jacobian does not fit this flight: a fresh one
                    z, f = best[1], best[2]
                    jac, fresh = fd_jacobian(z, f), True
                    continue
                if dz @ dz > 0.0:  # Broyden's update: the secant condition along the step
                    jac = jac + np.outer(f_new - f - jac @ dz, dz) / (dz @ dz)
                z, f = z + dz, f_new
                if float(np.max(np.abs(f))) < best[0]:
                    best = (float(np.max(np.abs(f))), z, f, dip)
            if self._landing_reuse and best[0] < LANDING_REUSE_MISS:
                self._landing_jacobian, self._landing_z = jac, best[1]
            return best

        def lifted_solve(profile):
            best = solve(profile)
            rounds = WINDOW_CLEARANCE_ROUNDS if profile.landing_window > 0.0 else CLEARANCE_ROUNDS
            for _ in range(rounds):
                dip, tau, plan = best[3]
                if best[0] > LANDING_FALLBACK_MISS or dip <= CLEARANCE_ROUNDOFF:
                    break
                # the foot passes through the ground before the plan ends: lift it there with
                # the quintic's offsets (module control.flight) and solve again
                lifted = _lifted_profile(problem.chain, profile, plan, tau, dip + CLEARANCE_MARGIN)
                if lifted is None:
                    break
                trial_best = solve(lifted)
                if trial_best[0] > LANDING_FALLBACK_MISS:
                    break
                profile, best = lifted, trial_best
            return best, profile

        best, profile = lifted_solve(problem.profile)
        if best[0] > LANDING_FALLBACK_MISS and problem.profile.landing_window > 0.0:
            # no windowed plan lands as asked (far from the gait: a large flight-time or rate
            # correction squeezes the swing before the window): the plain planned landing, the
            # window dropped (measured 2026-12-15 at 1.0 m/s, +10 % of dtheta1 at touchdown:
            # the windowed solve missed by 8 mm, the unadjusted plan landed 25 ms late and the
            # next stance had no flight; the plain landing lands at the plan's end)
            best, profile = lifted_solve(replace(problem.profile, landing_window=0.0))
        if best[0] > LANDING_FALLBACK_MISS:
            # no plan lands the foot as asked: fly the unadjusted plan, and let the foot land
            # where it meets the ground (the hop goes on; its impact is larger)
            # (and without a landing window: its descent aims at a landing not planned)
            best, profile = (best[0], np.zeros(n)), replace(problem.profile, landing_window=0.0)
        tdq, offset = trial(best[1])
        return replace(
            problem,
            target=TouchdownState(target.theta, tuple(tdq)),
            flight_time_offset=offset,
            landing_speed=None,
            profile=profile,
        )

    def _flight_to_plan_end(self, problem: HopProblem, dyn, y0: np.ndarray, plan):
        """The flight from takeoff to the plan's end, tau = T_f (no touchdown guard), restarted
        at a landing window's start T_w (``plan.window_start``, 0: none): the profile is only
        C^2 there (:func:`~slipgait.control.flight.landing_window_plan`), the joints' third
        derivative jumps, and an integrator stepping across it loses its error control (as at
        the touchdown flight's restarts, :meth:`_flight_to_touchdown`)."""
        split = plan.window_start
        if not 0.0 < split < plan.duration:
            return self.integrate(problem, dyn, GS_PLAN_END, 0.0, y0, plan.duration)
        first = self.integrate(problem, dyn, GS_PLAN_END, 0.0, y0, split)
        if first.status != 0:
            return first
        second = self.integrate(problem, dyn, GS_PLAN_END, split, first.y[:, -1], plan.duration)
        return self._joined_flight([first, second], y0.size)

    def _joined_flight(self, segments: list, size: int):
        """One result from a flight's consecutive integrations (:meth:`join`): their steps,
        events and dense outputs joined; a segment that starts where the one before it ended
        (a restart at a landing window's start) drops its first point, the same instant."""
        n_g = len(segments[0].t_events)
        if len(segments) == 1:  # the usual flight: its own interpolant, nothing to join
            sol = segments[0].sol
        else:
            ts = np.concatenate([seg.sol.ts[:-1] for seg in segments] + [segments[-1].sol.ts[-1:]])
            sol = self.join_dense(ts, segments)
        pairs = zip(segments[:-1], segments[1:], strict=True)
        first = [0] + [1 if seg.t[0] == prev.t[-1] else 0 for prev, seg in pairs]
        t_all = _joined([seg.t[i:] for seg, i in zip(segments, first, strict=True)])
        y_all = _joined([seg.y[:, i:] for seg, i in zip(segments, first, strict=True)], axis=1)
        t_events = [_joined([seg.t_events[i] for seg in segments]) for i in range(n_g)]
        y_events = [
            _joined([seg.y_events[i].reshape(-1, size) for seg in segments]) for i in range(n_g)
        ]
        return self.join(segments, t=t_all, y=y_all, sol=sol, t_events=t_events, y_events=y_events)

    def _flight_to_touchdown(
        self, problem: HopProblem, dyn, y0: np.ndarray, t0: float, split: float = 0.0
    ):
        """The flight's touchdown logic, robust to grazing contact.

        A foot that lands (nearly) at rest touches the ground tangentially, so ``y_f`` may dip
        below zero and come back within one step, and a sign-change guard alone would miss it.
        A second terminal guard stops at every minimum of the foot height (``y_f' = 0``,
        upward); a minimum below the ground means the foot went through it between two steps:
        the touchdown is the first root of ``y_f`` before it; a minimum above the ground but
        within ``contact_tolerance`` is a tangential touchdown at the minimum; a minimum higher
        up restarts the integration just after it.  A landing window's start ``split`` (s; 0:
        none) restarts it there too (:meth:`_flight_to_plan_end`).
        """
        opt = problem.options
        gs = GUARD_SETS[GS_TOUCHDOWN]
        i_td, i_min = gs.index("touchdown"), gs.index("foot_minimum")
        t_start, y_start = 0.0, y0
        segments = []
        t_td = None
        while True:
            bound = split if t_start < split < opt.max_flight_time else opt.max_flight_time
            raw = self.integrate(problem, dyn, GS_TOUCHDOWN, t_start, y_start, bound)
            segments.append(raw)
            if raw.status == 0 and bound < opt.max_flight_time:  # the window's start
                t_start, y_start = bound, raw.y[:, -1]
                continue
            if raw.status != 1:
                break
            if len(raw.t_events[i_td]):
                t_td = raw.t_events[i_td][0]
                break
            if len(raw.t_events[i_min]) == 0:
                break  # another (failure) guard
            t_min = raw.t_events[i_min][0]
            y_min = raw.y_events[i_min][0]
            above = y_min[FLIGHT.foot][1] - problem.ground_height
            if above <= opt.contact_tolerance:
                t_td = t_min  # tangential contact: the foot lands (nearly) at rest
                if above < -_PENETRATION_ROUNDOFF:  # went through the ground
                    _check_step(problem, segments, t0 + t_min, y_min)
                    t_td = self.foot_root(problem, dyn, raw, float(raw.t[-2]), float(t_min))
                break
            t_start = t_min + _RESTART_DELAY
            y_start = raw.sol(t_start)
        out = self._joined_flight(segments, y0.size)
        t_all, y_all, sol = out.t, out.y, out.sol
        if t_td is None:  # the last segment ended on a failure guard or at max_flight_time
            _check_step(problem, segments, t0 + float(t_all[-1]), y_all[:, -1])
            raise_failure(
                segments[-1],
                GS_TOUCHDOWN,
                t0,
                (
                    "no_touchdown",
                    f"the foot did not reach the ground within "
                    f"max_flight_time = {opt.max_flight_time} s",
                ),
            )
        y_td = sol(t_td)
        if not (t_all[-1] == t_td and np.array_equal(y_all[:, -1], y_td)):
            # the touchdown is not the last point (a foot-minimum or root touchdown)
            keep = t_all < t_td
            out.t = np.append(t_all[keep], t_td)
            out.y = np.column_stack((y_all[:, keep], y_td))
        out.t_events[i_td] = np.array([t_td])
        out.y_events[i_td] = y_td[None, :]
        return out

    # ------------------------------------------------------------------------- a hop
    def hop(
        self, problem: HopProblem, t0: float = 0.0, foot_x: float = 0.0, ground: float = 0.0
    ) -> HopResult:
        """One hop from ``problem.touchdown`` (at time ``t0``, foothold ``foot_x`` on ground at
        height ``ground``) to the next touchdown (on ground ``problem.ground_height`` higher),
        with the eq. 11 residual against ``problem.flight_target``."""
        ch = problem.chain
        st = stance_layout(ch.n)
        stance, slip = self.stance(problem, t0, foot_x, ground)
        yto = stance.final_state
        q_to, dq_to = yto[st.q], yto[st.dq]
        flight, plan = self.flight(problem, q_to, dq_to, stance.t1, foot_x, ground=ground)
        tau_td = flight.t1 - flight.t0
        ytd = flight.final_state
        q_td, dq_td, _ = flight.model.full_state(tau_td, ytd)
        target = problem.flight_target
        foot_vel = ytd[FLIGHT.foot_v]
        foot = ytd[FLIGHT.foot] - (0.0, problem.ground_height)
        eq11 = eq11_residual(q_td[-1], dq_td[-1], foot, foot_vel, target)
        full = np.concatenate((q_td - target.q, dq_td - target.dq, foot_vel))
        residual = {
            "eq11": eq11.tolist(),
            "eq11_labels": list(EQ11_LABELS),
            "eq11_norm": float(np.linalg.norm(eq11)),
            "full": full.tolist(),
            "full_norm": float(np.linalg.norm(full)),
            "touchdown_time_minus_plan_s": float(tau_td - plan.duration),
        }
        return HopResult(
            problem=problem,
            stance=stance,
            flight=flight,
            slip=slip,
            plan=plan,
            takeoff={
                "time_s": stance.t1,
                "theta": q_to.tolist(),
                "dtheta": dq_to.tolist(),
                "com_position": (ch.com(q_to) + [foot_x, 0.0]).tolist(),
                "com_velocity": ch.com_velocity(q_to, dq_to).tolist(),
            },
            next_touchdown={
                "time_s": flight.t1,
                "theta": q_td.tolist(),
                "dtheta": dq_td.tolist(),
                "foot_position": ytd[FLIGHT.foot].tolist(),
                "foot_velocity": foot_vel.tolist(),
            },
            residual=residual,
        )

    # ------------------------------------------------------------ the periodic-gait map
    def to_plan_end(self, problem: HopProblem):
        """The stance from ``problem.touchdown`` and the flight to the end of its plan (the
        section of the periodic-gait map and of the hop-to-hop feedback): ``(stance, slip,
        flight, plan)``."""
        st = stance_layout(problem.chain.n)
        stance, slip = self.stance(problem)
        y_to = stance.final_state
        flight, plan = self.flight(problem, y_to[st.q], y_to[st.dq], stance.t1, 0.0, "plan_end")
        return stance, slip, flight, plan

    def plan_end_residual(self, base: HopProblem, td: TouchdownState, flight_time: float):
        """Eq. 11 at the end of the flight plan for the gait (``td``, ``flight_time``).

        Returns ``(residual, info)``: the 5-vector (theta3 - theta3(0), dtheta3 - dtheta3(0),
        y_f, y_f', x_f') at tau = T_f (rad, rad/s, m, m/s, m/s), and a mapping with the
        ``stance``, ``flight``, ``plan``, ``slip`` and ``problem``.  Raises SimulationFailure
        when the hop fails on the way.
        """
        problem = problem_at(base, td, None, flight_time)
        stance, slip, flight, plan = self.to_plan_end(problem)
        y = flight.final_state
        q, dq, _ = flight.model.full_state(plan.duration, y)
        res = eq11_residual(q[-1], dq[-1], y[FLIGHT.foot], y[FLIGHT.foot_v], td)
        info: Mapping = {
            "stance": stance,
            "flight": flight,
            "plan": plan,
            "slip": slip,
            "problem": problem,
        }
        return res, info

    def evaluate_gait(
        self,
        base: HopProblem,
        td: TouchdownState,
        flight_time: float,
        samples: int = 60,
        margin: float = 0.005,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The eq. 11 residual of :meth:`plan_end_residual` and the numbers of the hop that the
        gait solvers use (``models.layout.METRICS``: speed, apex rise, torques, work, friction,
        clearance, ...) from ``samples`` uniform samples of each phase; ``margin`` (m) is the
        clearance required at mid-flight.  Returns ``(residual (5,), metrics (METRICS.size,))``.
        This is the phase-wise definition; a backend may fuse it."""
        res, info = self.plan_end_residual(base, td, flight_time)
        return res, _sampled_metrics(info, samples, margin)

    def evaluate_gaits(
        self,
        base: HopProblem,
        states: np.ndarray,
        flight_times,
        offsets: np.ndarray | None = None,
        samples: int = 60,
        margin: float = 0.005,
        workers: int | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`evaluate_gait` for many gaits: ``states`` (m, 2 n), ``flight_times`` (m,),
        ``offsets`` (m, 4): the quintic profile's (early1, early2, late1, late2) of each row
        (default: ``base``'s).  Returns ``(residuals (m, 5), metrics (m, METRICS.size),
        ok (m,))``; a failed row is NaN with ``ok`` False."""
        xs = np.asarray(states, dtype=float).reshape(-1, 2 * base.chain.n)
        m = xs.shape[0]
        tfs = np.broadcast_to(np.asarray(flight_times, dtype=float), (m,))
        res = np.full((m, 5), np.nan)
        met = np.full((m, METRICS.size), np.nan)
        ok = np.zeros(m, dtype=bool)
        for i in range(m):
            problem = base if offsets is None else with_offsets(base, offsets[i])
            try:
                res[i], met[i] = self.evaluate_gait(
                    problem, TouchdownState.from_vector(xs[i]), float(tfs[i]), samples, margin
                )
                ok[i] = True
            except (SimulationFailure, ConfigError):
                pass
        return res, met, ok

    def plan_end_residuals(
        self, base: HopProblem, states: np.ndarray, flight_times, workers: int | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`plan_end_residual` for many gaits: ``states`` (m, 2 n) touchdown rows,
        ``flight_times`` (m,) or a scalar.  Returns ``(residuals (m, 5), ok (m,))``; a row that
        fails is NaN with ``ok`` False.  ``workers``: threads, where the backend can use them."""
        xs = np.asarray(states, dtype=float).reshape(-1, 2 * base.chain.n)
        tfs = np.broadcast_to(np.asarray(flight_times, dtype=float), (xs.shape[0],))
        res = np.full((xs.shape[0], 5), np.nan)
        ok = np.zeros(xs.shape[0], dtype=bool)
        for i, (x, tf) in enumerate(zip(xs, tfs, strict=True)):
            try:
                res[i], _ = self.plan_end_residual(base, TouchdownState.from_vector(x), float(tf))
                ok[i] = True
            except SimulationFailure:
                pass
        return res, ok
