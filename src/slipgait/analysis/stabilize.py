r"""Designing the hop-to-hop feedback: the linearized map with inputs, LQR or deadbeat gains.

The controlled hop-to-hop map takes the touchdown state ``x_k`` (angles and rates after the
foot has stopped, 6 numbers) and the inputs ``u_k`` of :mod:`slipgait.control.stabilizer`
(with a planned landing :data:`PLANNED_INPUTS`: the touchdown posture, the stance's k/m and
rest-length preload, the foot's landing velocity) to the next touchdown state::

    x_{k+1} = P(x_k, u_k),        P(x*, 0) = x*  (the periodic gait)
    x_{k+1} - x* ~ A (x_k - x*) + B u_k

``A`` and ``B`` are central differences of :func:`controlled_map` on the plan-end section
(stance from ``x_k``, the flight planned from the actual takeoff, integrated to the end of its
plan, the foot stopped by a plastic impact: smooth in ``x`` and ``u``; at a gait whose foot
lands at rest the event-based touchdown is not, see the README).  The feedback
``u_k = -K (x_k - x*)`` makes the closed loop ``A - B K``:

* ``method = "lqr"`` (default): ``K`` of the discrete LQR (``control.dlqr``) with
  ``Q = diag(1 / s_x^2)`` (s_x: 0.01 rad, 0.1 rad/s) and ``R = rho diag(1 / s_u^2)`` (s_u the
  inputs' limits; ``rho`` = :data:`DEFAULT_RHO`): small gains where the deviation allows;
  beyond :data:`FAR_THRESHOLD` the gentler gain of ``rho`` = :data:`FAR_RHO`;
* ``method = "deadbeat"``: ``K = B^+ A`` (least squares): with ``B`` of full row rank (six
  independent inputs) ``A - B K = 0``, every deviation removed in one hop (to first order).

The design is done at the gait the run follows; over a gait library (a speed schedule) it is
redone at each library gait (gain scheduling: :func:`design_feedback` per gait).
"""

from __future__ import annotations

from concurrent.futures import Executor
from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np

from slipgait.analysis.periodic import GaitSolveFailure, PeriodicGait, solve_equations
from slipgait.control.flight import DEFAULT_HOLD_TIME
from slipgait.control.hopper import APPROACH_MIN_SPEED, approach_dynamics, leg_impact
from slipgait.control.stabilizer import INPUT_LIMITS, INPUTS, HopFeedback, hop_command
from slipgait.engines import get_engine
from slipgait.errors import ConfigError, SimulationFailure
from slipgait.hybrid.engine import LANDING_FALLBACK_MISS, problem_at
from slipgait.hybrid.problem import HopProblem, TouchdownState
from slipgait.models.layout import FLIGHT, stance_layout, state_labels, touchdown_layout
from slipgait.schema import one_of, option, validate, within

__all__ = [
    "ControlOptions",
    "METHODS",
    "DEFAULT_RHO",
    "FAR_RHO",
    "DEFAULT_LANDING_SPEED",
    "PLANNED_INPUTS",
    "AT_REST_INPUTS",
    "ControlledGait",
    "controlled",
    "controlled_map",
    "hop_problem",
    "linearize",
    "design_feedback",
    "stabilizing_feedback",
    "LANDING_FALLBACKS",
    "LEG_IMPACT_INPUTS",
    "controlled_leg_impact",
    "leg_impact_feedback",
    "loop_hop_speed",
]

METHODS = ("lqr", "deadbeat")
DEFAULT_RHO = 1.0
"""Weight of the inputs against the state deviations in the LQR cost (near the gait)."""
FAR_RHO = 1000.0
"""The same for large deviations: gentler gains, a wider basin (measured 2026-12-15 on the
+-10 % touchdown-rate perturbations of ``benchmarks/sustained.py`` at the default gait, 0.5 and
1.0 m/s: 15 of the 18 recovered with 100, all 18 with 1000)."""
PLANNED_INPUTS = (
    "target_theta1",
    "target_theta2",
    "stiffness",
    "rest_length",
    "landing_vx",
    "landing_vy",
)
"""The inputs of a loop with a planned landing: the touchdown posture, the stance's k/m and
preload, the landing velocity.  The flight plan's target rates and its flight time are
re-solved at every takeoff by the planned landing (their columns of ``B`` vanish to the
landing solver's tolerance, measured at the default gait: at most 2e-8 of the used inputs'
columns: inert), so they are left out."""
AT_REST_INPUTS = tuple(name for name in INPUTS if not name.startswith("landing_"))
"""The inputs of the paper's at-rest loop (no planned landing)."""
DEFAULT_LANDING_SPEED = 0.1
"""m/s: the planned landing's downward foot speed (``[control] landing_speed``).  The
feedback's energy input through the impact, ``landing_vy``, can lower the landing speed only
down to 0, so a small nominal speed leaves a loop that must gain energy (a speed schedule's
ramp up) without that authority.  Measured 2026-12-15 (``benchmarks/sustained.py``): at
0.02 m/s the schedule 0.2:20,1.0:40,0.2:20 fell at hop 41 and 14 of the 18 +-10 % rate
perturbations recovered; at 0.08, 0.1, 0.12 and 0.15 m/s the schedule completed, and at 0.1
all 18 recovered.  The cost: the impact takes 0.7-1.9 mJ per hop (the preload returns it)."""
FAR_THRESHOLD = 3.0
"""Deviation (2-norm of the deviation over :data:`_STATE_SCALE`, per entry) beyond which the
gentle gains act."""
_STATE_SCALE = np.array([0.01, 0.01, 0.01, 0.1, 0.1, 0.1])
"""rad, rad/s: deviations of about equal concern in the LQR cost."""


@dataclass(frozen=True)
class ControlOptions:
    """Hop-to-hop feedback (TOML section ``[control]``; ``slipgait hop --stabilize``)."""

    SECTION: ClassVar[str] = "control"

    stabilize: bool = option(
        False, unit="-", doc="run the gait with the hop-to-hop feedback (otherwise open loop)"
    )
    method: str = option(
        "lqr",
        unit="-",
        doc='"lqr" (discrete LQR on the linearized hop-to-hop map) or "deadbeat"',
        check=one_of(*METHODS),
    )
    landing_speed: float = option(
        DEFAULT_LANDING_SPEED,
        unit="m/s",
        doc="planned landing: the foot meets the ground where the plan ends, moving down at "
        "this speed (0: at rest)",
        check=within(0.0, 0.5),
    )
    rho: float = option(
        DEFAULT_RHO, unit="1", doc="LQR weight of the inputs near the gait", check=within(1e-6, 1e6)
    )
    far_rho: float = option(
        FAR_RHO,
        unit="1",
        doc="LQR weight of the inputs for large deviations (gentler gains)",
        check=within(1e-6, 1e6),
    )
    hold_time: float = option(
        DEFAULT_HOLD_TIME,
        unit="s",
        doc="a foot that has not landed when its plan ends: the leg stops with this time "
        "constant and falls with the body (control.flight; 0: the polynomial continues)",
        check=within(0.0, 1.0),
    )

    landing_window: float = option(
        0.0,
        unit="m",
        doc="landing window: the swing brings the foot this far above its touchdown point and "
        "lowers it from there at the landing velocity (control.flight.landing_window_plan; "
        "0: none)",
        check=within(0.0, 0.03),
    )
    window_overrun: float = option(
        0.008,
        unit="m",
        doc="landing window: its descent continues this far below the planned ground past the "
        "plan's end",
        check=within(0.0, 0.03),
    )

    window_free_thigh: bool = option(
        False,
        unit="-",
        doc="landing window: the loop's fixed point also solves the flight plan's target thigh "
        "angle (from a 0.5 m/s, 0.02 preload start; at 1.0 m/s the window loop has no fixed "
        "point without it)",
    )

    surprise_time: float = option(
        0.0,
        unit="s",
        doc="a touchdown sensed more than this before or after its plan's end (a ground the "
        "plan did not know): the stance there runs on the nominal inputs (0: off)",
        check=within(0.0, 0.1),
    )

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class ControlledGait:
    """A gait as the closed loop follows it.

    ``gait``: the periodic gait; ``nominal``: the touchdown state (after the impact) the loop
    repeats; ``target``: the flight plan's nominal target (theta, dtheta); ``base``: the
    nominal values of the scalar inputs (``flight_time``, ``stiffness``, ``rest_length``,
    ``landing_vx``, ``landing_vy``, see :mod:`slipgait.control.stabilizer`); ``section``:
    where the hop-to-hop map is taken.

    The paper's gait (:func:`controlled`, ``landing=None``): the foot lands at rest where the
    flight plan ends; the event-based touchdown is a grazing contact (not differentiable), the
    map is taken at the plan's end.  With a planned landing (``landing`` a speed, m/s) the plan
    is corrected at each takeoff so that the foot meets the ground at the plan's end (at rest
    for 0; transversally, moving down, otherwise): the touchdown *is* the plan's end, and the
    map is smooth.  A transversal landing costs the impact's energy each hop; the stance's
    rest-length preload returns it (:func:`controlled` solves for both).
    """

    gait: PeriodicGait
    nominal: np.ndarray
    target: np.ndarray
    base: dict
    section: str = "plan_end"
    impact_energy_loss_J: float = 0.0
    impact: str = "plastic"
    """``"plastic"``: the hop ends with our model's plastic impact; ``"leg"``: with
    :func:`slipgait.control.hopper.leg_impact` to the nominal state's angular momentum
    (:func:`controlled_leg_impact`)."""
    approach: float = 0.0
    """m; > 0: the planned landing ends this high above the ground and the foot then moves on
    at its landing velocity to the ground (the controller's straight approach,
    ``HopperGains.landing_clearance``; :func:`_approach`)."""

    @property
    def landing_speed(self) -> float | None:
        return self.base.get("landing_vy")


def _adjusted_problem(gait: PeriodicGait, x, target, base: dict, adj: dict):
    """The hop from touchdown state ``x`` with the nominal inputs ``base`` plus ``adj``, by the
    simulation's own rule (:func:`slipgait.control.stabilizer.hop_command`)."""
    problem = gait.problem
    cmd = hop_command(target, base, adj, problem.profile)
    return problem_at(
        replace(
            problem,
            stiffness_per_mass=problem.stiffness_per_mass * cmd.stiffness_scale,
            flight_time_offset=cmd.flight_time_offset,
            rest_length_scale=cmd.rest_length_scale,
            landing_speed=cmd.landing_speed,
            landing_vx=cmd.landing_vx,
            profile=cmd.profile,
        ),
        TouchdownState.from_vector(x),
        TouchdownState(tuple(cmd.target_q), tuple(cmd.target_dq)),
        None,
    )


def hop_problem(loop: ControlledGait, x: np.ndarray, adjustments: dict) -> HopProblem:
    """The :class:`HopProblem` of the loop's hop from touchdown state ``x`` with the inputs
    ``adjustments`` (names of :data:`~slipgait.control.stabilizer.INPUTS`) added to the
    loop's nominal ones: what :func:`controlled_map` and a closed-loop run simulate."""
    return _adjusted_problem(loop.gait, x, loop.target, loop.base, adjustments)


def _plan_end_hop(loop: ControlledGait, x, u, inputs):
    """The hop of :func:`controlled_map` from ``x`` with the inputs ``u``: the next touchdown
    state (after the impact), the impact's energy loss (J), and the hop's speed (the foot's
    displacement over the cycle time, m/s) and apex rise (``v_y^2 / 2 g`` at takeoff, m)."""
    adj = dict(zip(inputs, np.asarray(u, dtype=float), strict=True))
    problem = _loop_problem(loop, x, adj)
    st = stance_layout(problem.chain.n)
    stance, _, flight, plan = get_engine(problem.options.engine).to_plan_end(problem)
    y_to = stance.final_state
    y = flight.final_state
    q, dq, _ = flight.model.full_state(plan.duration, y)
    v = y[FLIGHT.foot_v]
    ch = problem.chain
    t_approach = 0.0
    if loop.approach > 0:
        q, dq, t_approach = _approach(ch, q, dq, v, float(y[FLIGHT.foot][1]))
    if loop.impact == "leg":
        n = ch.n
        l_star = ch.angular_momentum_about_com(loop.nominal[:n], loop.nominal[n:])
        dq_plus, _ = leg_impact(ch, q, dq, v, l_star)
    else:
        dq_plus, _ = ch.foot_impact(q, dq, v)
    loss = ch.kinetic_energy(q, dq, v) - ch.kinetic_energy(q, dq_plus)
    speed = float(y[FLIGHT.foot][0] + v[0] * t_approach) / (stance.t1 + plan.duration + t_approach)
    vy_to = float(ch.com_velocity(y_to[st.q], y_to[st.dq])[1])
    apex = 0.5 * max(vy_to, 0.0) ** 2 / ch.gravity
    return np.concatenate((q, dq_plus)), float(loss), speed, apex


def _loop_problem(loop: ControlledGait, x, adj: dict | None = None) -> HopProblem:
    """The hop of ``loop`` from touchdown state ``x`` with the input adjustments ``adj``; with
    an approach (:attr:`ControlledGait.approach`) its planned landing aims that high above the
    ground."""
    problem = _adjusted_problem(loop.gait, x, loop.target, loop.base, adj or {})
    if loop.approach > 0:
        problem = replace(problem, planned_ground_height=float(loop.approach))
    return problem


def _speed_and_apex(gait: PeriodicGait) -> tuple[float, float]:
    """The gait's own speed and apex rise (its foot lands at rest where its plan ends): what a
    loop around it keeps (:func:`_loop_residual`)."""
    x_star = gait.touchdown.vector
    _, _, speed, apex = _plan_end_hop(ControlledGait(gait, x_star, x_star, {}), x_star, (), ())
    return speed, apex


def _loop_residual(loop: ControlledGait, x, speed0: float, apex0: float) -> np.ndarray:
    """The fixed-point conditions of a loop: its hop from ``x`` back at ``x``, at the speed
    ``speed0`` and apex rise ``apex0`` (the apex weighted 10: m against m/s)."""
    try:
        x_next, _, speed, apex = _plan_end_hop(loop, x, (), ())
    except ConfigError as exc:  # an input beyond its bounds: a failed trial point
        raise SimulationFailure("invalid_input", "solver", 0.0, str(exc)) from None
    return np.concatenate((x_next - x, [speed - speed0, 10.0 * (apex - apex0)]))


def _approach(ch, q, dq, v, height: float):
    """The straight approach from the plan's end: the foot moves on at its velocity ``v``
    (no acceleration, :func:`slipgait.control.hopper.approach_dynamics`) from ``height`` to
    the ground, over ``height / max(-v_y, APPROACH_MIN_SPEED)`` s (the controller's rule);
    the angles and rates at its end and its duration, by ``solve_ivp`` (DOP853, rtol 1e-10,
    atol 1e-12)."""
    from scipy.integrate import solve_ivp

    n = ch.n
    t_a = max(height, 0.0) / max(-float(v[1]), APPROACH_MIN_SPEED)
    if t_a == 0.0:
        return q, dq, 0.0

    def rhs(_t, s):
        ddq, _ = approach_dynamics(ch, s[:n], s[n:], np.zeros(2))
        return np.concatenate((s[n:], ddq))

    sol = solve_ivp(rhs, (0.0, t_a), np.concatenate((q, dq)), method="DOP853", rtol=1e-10,
                    atol=1e-12)  # fmt: skip
    return sol.y[:n, -1], sol.y[n:, -1], t_a


def controlled_map(
    controlled: ControlledGait, x: np.ndarray, u: np.ndarray, inputs=INPUTS
) -> tuple[np.ndarray, float]:
    """The next touchdown state (after the impact) from touchdown state ``x`` (theta, dtheta)
    with the inputs ``u`` (named by ``inputs``) added to the loop's nominal ones, on the
    loop's section (plan end, or the event: the same with a planned landing); and the
    kinetic energy the impact took (J)."""
    x_next, loss, _, _ = _plan_end_hop(controlled, x, u, inputs)
    return x_next, loss


def controlled(
    gait: PeriodicGait,
    landing: float | None = None,
    seed: ControlledGait | None = None,
    hold_time: float = DEFAULT_HOLD_TIME,
    window: tuple[float, float] = (0.0, 0.0),
    free_thigh: bool = False,
) -> ControlledGait:
    """The loop around ``gait``: the paper's at-rest landing (``landing=None``), or a planned
    landing at ``landing`` m/s straight down (0: at rest).  For a transversal landing
    (``landing > 0``) the state the loop repeats, the foot's horizontal landing velocity (so
    that the impact keeps the centroidal angular momentum) and the rest-length preload (so that
    the stance returns the impact's energy) are solved for: the fixed point of the map, by
    Levenberg-Marquardt from the gait's touchdown state, or, with ``seed`` (the loop of a
    neighbouring gait), from the same offsets as the seed's: a continuous branch of loops.
    The fixed point keeps the gait's speed and apex rise (two more conditions on the 6 + 2
    unknowns, which the periodicity alone leaves a two-parameter family of loops: without them
    the loop of the default gait, with a 0.02 m/s landing, hopped backward at -0.19 m/s
    instead of the gait's +0.109, measured 2026-12-15).
    With a planned landing the gait's flight profile holds the posture past the plan's end
    with ``hold_time`` (s, :mod:`slipgait.control.flight`; nothing before it changes), and
    ``window = (height, overrun)`` (m) gives its plan a landing window
    (:func:`slipgait.control.flight.landing_window_plan`; height 0: none).  ``free_thigh``
    (with a window only): the flight plan's target thigh angle is a ninth unknown of the fixed
    point (the loop's ``target``), solved from a 0.5 m/s landing velocity and a 0.02 preload
    (from no landing velocity, at 1.0 m/s, every planned landing falls back).  Measured
    2026-12-15 at 1.0 m/s with a 6 mm window and a 0.3 m/s landing: without it the solve
    stops at residual 4e-3 to 2e-2 with the torso at 0.82-0.92 rad; with it, residual 8e-13,
    the target thigh 0.012 rad up and the torso at 0.90 rad (the gait's: 0.535)."""
    x_star = gait.touchdown.vector
    if landing is None:
        return ControlledGait(gait, x_star, x_star.copy(), {})
    profile = gait.problem.profile
    shaped = replace(
        profile, hold_time=hold_time, landing_window=float(window[0]),
        window_overrun=float(window[1]),
    )  # fmt: skip
    if shaped != profile:
        gait = replace(gait, problem=replace(gait.problem, profile=shaped))
    if not (np.isfinite(landing) and 0.0 <= landing <= 1.0):
        raise ConfigError("control.landing_speed", f"must lie in [0, 1] m/s, got {landing}")
    base = {"landing_vy": float(landing), "landing_vx": 0.0, "rest_length": 0.0}
    if landing == 0.0:
        return ControlledGait(gait, x_star, x_star.copy(), base)
    n = gait.problem.chain.n
    free_thigh = bool(free_thigh and window[0] > 0.0)
    start = {**base, "landing_vx": 0.5, "rest_length": 0.02} if free_thigh else base
    if window[0] > 0.0:
        gait = _window_lifted(gait, x_star, x_star, start)

    # m/s of the landing's vx, 1 of the preload (rad of the target thigh): z of order 1
    scale = np.array([0.1, 0.01, 0.01][: 3 if free_thigh else 2])

    def inputs_of(z):
        vx, pre = z[2 * n : 2 * n + 2] * scale[:2]
        return {**base, "landing_vx": float(vx), "rest_length": float(pre)}

    def target_of(z):
        if not free_thigh:
            return x_star
        target = x_star.copy()
        target[1] += float(z[2 * n + 2] * scale[2])
        return target

    speed0, apex0 = _speed_and_apex(gait)

    def fixed_point(z):
        c = ControlledGait(gait, z[: 2 * n], target_of(z), inputs_of(z))
        return _loop_residual(c, z[: 2 * n], speed0, apex0)

    z0 = np.concatenate((x_star, [0.0, 0.0]))
    if free_thigh:
        z0 = np.concatenate((x_star, [start["landing_vx"], start["rest_length"], 0.0] / scale))
    if seed is not None and seed.landing_speed == landing:  # continuation from a neighbour
        shift = seed.nominal - seed.gait.touchdown.vector
        start = [seed.base["landing_vx"], seed.base["rest_length"]]
        if free_thigh:
            start.append(float(seed.target[1] - seed.gait.touchdown.vector[1]))
        z0 = np.concatenate((x_star + shift, np.array(start) / scale))
    raw, err = _solve_loop(fixed_point, z0, 2 * n + 2)
    for _ in range(WINDOW_RELIFT_ROUNDS if window[0] > 0.0 else 0):
        # the swing lifted at the gait's state with no horizontal landing velocity does not
        # fit the loop's (measured 2026-12-15 at 1.0 m/s: 367 of 438 hops of the solve lifted
        # again, a map in pieces); lift it at the solve's end point and solve again from there
        try:
            lifted = _window_lifted(gait, raw.x[: 2 * n], target_of(raw.x), inputs_of(raw.x))
        except GaitSolveFailure:  # the nominal hop at the end point fails: no fixed point
            err = np.inf
            break
        if lifted.problem.profile == gait.problem.profile and err <= 1e-9:
            break
        gait = lifted
        raw, err = _solve_loop(fixed_point, raw.x, 2 * n + 2)
    if err > 1e-9:
        inputs = inputs_of(raw.x)
        raise GaitSolveFailure(
            f"no periodic gait with a {landing:g} m/s landing: the fixed point of the hop-to-hop "
            f"map has residual {err:.2e}",
            np.concatenate((raw.x[: 2 * n], [inputs["landing_vx"], inputs["rest_length"]])),
            err,
            int(raw.nfev),
            state_labels(touchdown_layout(n)) + (("landing_vx", "m/s"), ("rest_length", "1")),
        )
    c = ControlledGait(gait, raw.x[: 2 * n], target_of(raw.x), inputs_of(raw.x))
    _, loss = controlled_map(c, c.nominal, np.zeros(0), ())
    _check_lands_at_plan_end(c, landing)
    return replace(c, impact_energy_loss_J=loss)


def _solve_loop(fixed_point, z0, size: int):
    """A loop's fixed point by :func:`solve_equations` from ``z0`` (60 iterations): the raw
    result and the residual's 2-norm at its end point.  That residual is the solver's own
    (``raw.fun``): where the hop fails there, it is solve_equations' failed value, a large
    residual, and the caller refuses the loop as having no fixed point (evaluating the
    residual again let the SimulationFailure escape, so that :func:`stabilizing_feedback`
    never tried its fallback landings)."""
    raw = solve_equations(fixed_point, z0, max_iterations=60, size=size)
    return raw, float(np.linalg.norm(raw.fun))


WINDOW_LIFT_ROUNDS = 3
"""Times :func:`controlled` lifts a landing-window loop's swing at its nominal hop."""
WINDOW_RELIFT_ROUNDS = 3
"""Times :func:`controlled` lifts a landing-window loop's swing again at the fixed point
found, and solves again (the first lift is at the gait's state, no landing velocity known)."""


def _window_lifted(gait: PeriodicGait, x, target, base: dict) -> PeriodicGait:
    """``gait`` with the swing offsets that its planned landing lifts to at the nominal hop
    (:meth:`~slipgait.hybrid.engine.Engine.planned_landing`: with a landing window the swing
    must stay above the window's start once it has risen above it): the loop's own profile, so
    that near its fixed point no hop needs a lift (a lift is a discrete change of the plan,
    and the map must be smooth for the fixed point and the linearization)."""
    engine = get_engine(gait.problem.options.engine)
    st = stance_layout(gait.problem.chain.n)
    for _ in range(WINDOW_LIFT_ROUNDS):
        problem = _adjusted_problem(gait, x, target, base, {})
        try:
            stance, _ = engine.stance(problem)
            y = stance.final_state
            planned = engine.planned_landing(problem, y[st.q], y[st.dq], 0.0)
        except SimulationFailure as exc:  # no hop there: no loop (the caller's fallbacks)
            raise GaitSolveFailure(
                f"no periodic gait with a landing window: the hop at the loop's state fails "
                f"({exc.kind})",
                np.asarray(x, dtype=float),
                np.inf,
                0,
            ) from None
        if planned.profile == gait.problem.profile or planned.profile.landing_window == 0.0:
            break  # nothing lifted, or no plan landed as asked (the fallback has no window)
        gait = replace(gait, problem=replace(gait.problem, profile=planned.profile))
    return gait


def _check_lands_at_plan_end(
    loop: ControlledGait, landing: float, kind: str = "landing", late: bool = False
) -> None:
    """The event-based hop of the loop's fixed point must touch down where its plan ends (the
    plan-end map is then the simulation's): a foot that meets the ground earlier scuffs.
    ``late``: a touchdown after the plan's end is the loop's own (an approach: the plan ends
    above the ground; the straight loop of :func:`controlled_leg_impact`), only an early one
    fails.  ``kind`` names the landing in the failure's message."""
    problem = _loop_problem(loop, loop.nominal)
    hop = get_engine(problem.options.engine).hop(problem)
    early = -hop.residual["touchdown_time_minus_plan_s"]
    if (early if late else abs(early)) > 1e-6:
        raise GaitSolveFailure(
            f"no periodic gait with a {landing:g} m/s {kind}: its foot reaches the ground "
            f"{early:.3g} s before the plan ends (the swing scuffs)",
            loop.nominal,
            0.0,
            0,
        )
    if loop.gait.problem.profile.landing_window > 0.0:
        # a windowed loop whose planned landing fell back to the unadjusted plan lands at rest,
        # not as planned: a fixed point of another loop (measured 2026-12-15 at 1.0 m/s with a
        # 6 mm window and a 0.2 m/s landing: the solver stopped at the gait's own state, every
        # one of its 35 landings fallen back, impact 0); one that fell back to the plain
        # planned landing has dropped its window: a loop without it
        miss = np.asarray(hop.next_touchdown["foot_velocity"]) - (
            loop.base["landing_vx"], -loop.base["landing_vy"],
        )  # fmt: skip
        windowed = hop.flight.model.profile.window_start > 0.0
        if float(np.max(np.abs(miss))) > LANDING_FALLBACK_MISS or not windowed:
            raise GaitSolveFailure(
                f"no periodic gait with a {landing:g} m/s landing and a landing window: its "
                f"planned landing falls back ({'with' if windowed else 'without'} the window; "
                f"the landing velocity missed by {np.max(np.abs(miss)):.3g} m/s)",
                loop.nominal,
                0.0,
                0,
            )


def _run(fun, points, executor):
    return list(executor.map(fun, points)) if executor is not None else [fun(p) for p in points]


class _MapAt:
    """Picklable x, u -> controlled_map (for process pools)."""

    def __init__(self, loop: ControlledGait, inputs) -> None:
        self.loop, self.inputs = loop, inputs

    def __call__(self, xu):
        x, u = xu
        return controlled_map(self.loop, x, u, self.inputs)[0]


def linearize(
    loop: ControlledGait,
    inputs=INPUTS,
    step: float = 1e-6,
    executor: Executor | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)``: central differences of :func:`controlled_map` at the loop's fixed point,
    steps ``step`` times each state's size (rad, rad/s) and ten times each input's limit."""
    x0 = loop.nominal
    u0 = np.zeros(len(inputs))
    hx = step * np.maximum(1.0, np.abs(x0))
    hu = step * np.array([INPUT_LIMITS[name] for name in inputs]) * 10.0
    points = []
    for k in range(x0.size):
        e = np.eye(x0.size)[k] * hx[k]
        points += [(x0 + e, u0), (x0 - e, u0)]
    for k in range(u0.size):
        e = np.eye(u0.size)[k] * hu[k]
        points += [(x0, u0 + e), (x0, u0 - e)]
    values = _run(_MapAt(loop, tuple(inputs)), points, executor)
    a = np.column_stack([(values[2 * k] - values[2 * k + 1]) / (2 * hx[k]) for k in range(x0.size)])
    off = 2 * x0.size
    b = np.column_stack(
        [(values[off + 2 * k] - values[off + 2 * k + 1]) / (2 * hu[k]) for k in range(u0.size)]
    )
    return a, b


def design_feedback(
    gait: PeriodicGait | ControlledGait,
    method: str = "lqr",
    inputs=None,
    rho: float = DEFAULT_RHO,
    executor: Executor | None = None,
    far_rho: float | None = FAR_RHO,
) -> HopFeedback:
    """The hop-to-hop feedback for ``gait`` (a PeriodicGait: its foot lands at rest; or a
    :class:`ControlledGait`, e.g. a transversal one), module docstring; its ``open_loop`` and
    ``closed_loop`` are the multipliers of ``A`` and ``A - B K``, by decreasing magnitude."""
    loop = gait if isinstance(gait, ControlledGait) else controlled(gait)
    if inputs is None:  # the landing inputs exist with a planned landing only
        inputs = PLANNED_INPUTS if loop.landing_speed is not None else AT_REST_INPUTS
    if method not in METHODS:
        raise ConfigError("control.method", f"expected one of {METHODS}, got {method!r}")
    bad = [name for name in inputs if name not in INPUTS]
    if bad or not inputs:
        raise ConfigError("control.inputs", f"unknown inputs {bad} (known: {', '.join(INPUTS)})")
    a, b = linearize(loop, tuple(inputs), executor=executor)
    su = np.array([INPUT_LIMITS[name] for name in inputs])

    def lqr(weight):
        import control

        q = np.diag(1.0 / _STATE_SCALE**2)
        r = weight * np.diag(1.0 / su**2)
        k, _, _ = control.dlqr(a, b, q, r)
        return np.asarray(k)

    k = np.linalg.pinv(b) @ a if method == "deadbeat" else lqr(rho)
    far = lqr(far_rho) if far_rho is not None else None
    open_loop = np.linalg.eigvals(a)
    closed = np.linalg.eigvals(a - b @ k)
    return HopFeedback(
        nominal=loop.nominal,
        gain=k,
        inputs=tuple(inputs),
        open_loop=open_loop[np.argsort(-np.abs(open_loop))],
        closed_loop=closed[np.argsort(-np.abs(closed))],
        target=loop.target,
        base=dict(loop.base),
        far_gain=far,
        far_threshold=FAR_THRESHOLD if far is not None else np.inf,
        scale=_STATE_SCALE,
        profile=loop.gait.problem.profile,
    )


LANDING_FALLBACKS = (0.01, 0.03, 0.05, 0.1, 0.005)
"""m/s: the planned landing speeds tried, in this order, where the configured one's loop has no
fixed point (its foot scuffs) (:func:`stabilizing_feedback`)."""


def stabilizing_feedback(
    gait: PeriodicGait, control: ControlOptions | None = None, seed: ControlledGait | None = None
) -> tuple[ControlledGait, HopFeedback]:
    """The loop around ``gait`` with a planned landing (:func:`controlled`) and its feedback
    (:func:`design_feedback`) as ``control`` (default :class:`ControlOptions`) configures them:
    the configured landing speed first and, where its loop has no fixed point, the first of
    :data:`LANDING_FALLBACKS` that has.  ``seed``: the loop of a neighbouring gait (a
    continuous branch over a gait library).  Raises the first GaitSolveFailure when none has."""
    control = control if control is not None else ControlOptions()
    tries = [control.landing_speed] + [v for v in LANDING_FALLBACKS if v != control.landing_speed]
    failure = None
    for v in tries:
        try:
            loop = controlled(
                gait, v, seed, control.hold_time,
                (control.landing_window, control.window_overrun), control.window_free_thigh,
            )  # fmt: skip
            break
        except GaitSolveFailure as exc:
            failure = failure or exc
    else:
        raise failure
    fb = design_feedback(loop, control.method, rho=control.rho, far_rho=control.far_rho)
    if control.surprise_time > 0.0:
        fb = replace(fb, surprise_time=float(control.surprise_time))
    return loop, fb


LEG_IMPACT_INPUTS = ("target_theta1", "target_theta2", "stiffness", "rest_length", "landing_vy")
"""The inputs of the loop of :func:`controlled_leg_impact`: its landing's horizontal velocity is
held at 0 (the foot's slip on a soft contact follows it), the rest as :data:`PLANNED_INPUTS`."""


def controlled_leg_impact(
    gait: PeriodicGait,
    landing: float,
    hold_time: float = DEFAULT_HOLD_TIME,
    approach: float = 0.0,
    seed: ControlledGait | None = None,
    preload_guess: float = 0.0,
) -> ControlledGait:
    """The loop around ``gait`` whose foot lands straight down at ``landing`` m/s (horizontal
    landing velocity 0) and whose stance regulates the angular momentum: the hop ends with
    :func:`slipgait.control.hopper.leg_impact` to the angular momentum ``L*`` of the loop's
    own touchdown state (the impact's impulse across the leg is replaced by the one that gives
    ``L*``: the regulated stance of a controller with ``HopperGains(momentum_gain > 0,
    impact_model="leg")``).  ``L`` is then the same at every touchdown, and the fixed point
    has the touchdown state and the rest-length preload (the energy balance: the impulse
    across the leg may add kinetic energy as well as take it, e.g. +4 mJ at the default gait
    with a 0.07 m/s landing, so the preload may come out negative) as unknowns, with the
    gait's speed and apex rise kept (as :func:`controlled`; 8 equations, one of them, L's, met
    by construction, 7 unknowns).  The loop's touchdown state is not the gait's: its ``L*``
    is the one that keeps the speed and the apex with a straight-down landing.
    ``approach`` (m): the plan ends that high above the ground and the foot moves on straight
    at its landing velocity to it (:attr:`ControlledGait.approach`; the controller's
    ``HopperGains.landing_clearance``).
    ``seed``: the loop of a neighbouring gait, whose touchdown state and preload start the
    solve (a schedule's continuation: solved from the gait's own touchdown state, the fixed
    point jumps to another branch between 0.55 and 0.6 m/s and back at 0.75, measured
    2026-12-15: the preload -0.013 instead of +0.015, the torso 0.2 rad less inclined).
    ``preload_guess``: without a seed, the solve starts from the gait's touchdown state and
    this rest-length preload (0.01-0.015 keeps 0.6-0.7 m/s on the branch of the other speeds,
    0 does not; the same fixed point at 0.2, 0.5, 0.75 and 1.0 m/s and the default gait).
    Raises GaitSolveFailure where the fixed point is not found or the foot scuffs."""
    if not (np.isfinite(landing) and 0.0 < landing <= 1.0):
        raise ConfigError("control.landing_speed", f"must lie in (0, 1] m/s, got {landing}")
    profile = gait.problem.profile
    if profile.hold_time != hold_time:
        gait = replace(
            gait, problem=replace(gait.problem, profile=replace(profile, hold_time=hold_time))
        )
    n = gait.problem.chain.n
    x_star = gait.touchdown.vector
    base = {"landing_vy": float(landing), "landing_vx": 0.0, "rest_length": 0.0}

    def loop_at(z):
        return ControlledGait(
            gait,
            z[: 2 * n],
            x_star,
            {**base, "rest_length": float(z[2 * n])},
            impact="leg",
            approach=float(approach),
        )

    speed0, apex0 = _speed_and_apex(gait)

    def fixed_point(z):
        return _loop_residual(loop_at(z), z[: 2 * n], speed0, apex0)

    z0 = (
        np.append(x_star, float(preload_guess))
        if seed is None
        else np.append(np.asarray(seed.nominal, float), float(seed.base["rest_length"]))
    )
    raw, err = _solve_loop(fixed_point, z0, 2 * n + 2)
    if err > 1e-9:
        raise GaitSolveFailure(
            f"no periodic gait with a {landing:g} m/s straight-down landing: the fixed point of "
            f"the hop-to-hop map has residual {err:.2e}",
            raw.x,
            err,
            int(raw.nfev),
            state_labels(touchdown_layout(n)) + (("rest_length", "1"),),
        )
    c = loop_at(raw.x)
    _, loss = controlled_map(c, c.nominal, np.zeros(0), ())
    _check_lands_at_plan_end(c, landing, "straight-down landing", late=True)
    return replace(c, impact_energy_loss_J=loss)


def leg_impact_feedback(
    gait: PeriodicGait,
    control: ControlOptions | None = None,
    approach: float = 0.0,
    seed: ControlledGait | None = None,
    preload_guess: float = 0.0,
) -> tuple[ControlledGait, HopFeedback]:
    """The loop of :func:`controlled_leg_impact` at ``control.landing_speed`` (with the straight
    approach from ``approach`` m; ``seed`` a neighbouring gait's loop to start from, else
    ``preload_guess``) and its
    feedback (:func:`design_feedback` on :data:`LEG_IMPACT_INPUTS`, ``control``'s method and
    weights)."""
    control = control if control is not None else ControlOptions()
    loop = controlled_leg_impact(
        gait, control.landing_speed, control.hold_time, approach, seed, preload_guess
    )
    fb = design_feedback(
        loop, control.method, LEG_IMPACT_INPUTS, rho=control.rho, far_rho=control.far_rho
    )
    return loop, fb


def loop_hop_speed(loop: ControlledGait) -> float:
    """m/s: the speed of the hop the loop repeats (from its nominal touchdown state, its own
    impact and approach: the foot's displacement over the cycle time)."""
    return float(_plan_end_hop(loop, loop.nominal, (), ())[2])
