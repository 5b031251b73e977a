"""Kajita's running pattern on a foot (slipgait.baselines.kajita, issue 14).

Two targets: the default periodic gait of `slipgait hop`, given as a precomputed touchdown state
(README "Periodic gaits"), and the SLIP gait at 1.0 m/s from the provider (``find_gait`` seeded
from the shipped library: a polish of its 1.0 m/s row, well under a second once the kernels are
compiled), whose flight profile is the quintic.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from slipgait.analysis.trajectory import trajectory_columns
from slipgait.baselines.compare import gait_at_speed, gait_target
from slipgait.baselines.kajita import (
    CopPlan,
    Foot,
    KajitaDesign,
    VerticalForceProfile,
    joint_torques_from_generalized,
    kajita_hop,
    kajita_pattern,
    momentum_drift,
    momentum_row,
    resolve_accelerations,
    sample_kajita_hop,
    solve_horizontal_bvp,
    stance_inverse_kinematics,
)
from slipgait.control.flight import PolynomialProfile
from slipgait.errors import ConfigError, SimulationFailure
from slipgait.io.config import default_config
from slipgait.models.chain import NEGLIGIBLE_INERTIA, Link, PlanarChain
from slipgait.simulation.hop import TouchdownState

GAIT = {
    "touchdown_state": {
        "theta_rad": [0.3141592653589793, -0.5235987755982988, 0.05680179161430935],
        "dtheta_rad_s": [5.6562939817312, -11.689719197511522, 7.905414053925906],
    },
    "flight_time_s": 0.11467456382686893,
}
"""The default periodic gait of `slipgait hop` (eq. 11 residual 2.8e-15)."""

TD = TouchdownState(
    tuple(GAIT["touchdown_state"]["theta_rad"]), tuple(GAIT["touchdown_state"]["dtheta_rad_s"])
)

DESIGNS = {
    "default": KajitaDesign(),
    # the CoP rolls over the whole sole and F_y vanishes at touchdown and takeoff: the foot
    # bound is active at both ends, where the ankle torque must vanish with F_y
    "edge-to-edge, continuous force": KajitaDesign(cop_travel=1.0, force_floor=0.0),
    "long foot, jump": KajitaDesign(foot=Foot(0.06), cop_travel=0.7, force_floor=0.35),
}


@pytest.fixture(scope="module")
def problem():
    return replace(default_config().problem, touchdown=TD, flight_time=GAIT["flight_time_s"])


@pytest.fixture(scope="module")
def chain(problem):
    return problem.chain


FAST = 1.0
"""m/s: the speed of the second target (the issue's 1.0 m/s)."""
TARGETS = ("default gait", f"{FAST} m/s")
CASES = [(t, d) for t in TARGETS for d in DESIGNS]
"""Every design at every target."""


@pytest.fixture(scope="module")
def fast_gait():
    return gait_at_speed(default_config(), FAST)


@pytest.fixture(scope="module")
def targets(problem, fast_gait):
    return {TARGETS[0]: gait_target(problem)[0], TARGETS[1]: gait_target(fast_gait.problem)[0]}


@pytest.fixture(scope="module")
def target(targets):
    return targets[TARGETS[0]]


@pytest.fixture(scope="module")
def hops(targets):
    return {(t, d): kajita_hop(targets[t], DESIGNS[d]) for t, d in CASES}


def stance_columns(traj, chain):
    rows = np.asarray(traj["phase"]).astype(str) == "stance"

    def stack(prefix):
        return np.column_stack([traj[f"{prefix}{i + 1}"][rows] for i in range(chain.n)])

    return rows, stack("theta"), stack("dtheta"), stack("ddtheta")


# --------------------------------------------------------------------------------------------
# Steps 2-3: the vertical profile and the horizontal BVP
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("floor", [0.0, 0.3])
def test_vertical_profile_reverses_the_vertical_velocity(floor):
    prof = VerticalForceProfile(0.9, 9.81, 0.18, -0.56, 0.07, floor)
    t_end = prof.duration
    # closed forms: y'(T) = -y'(0) and y(T) = y(0) (time-symmetric force); round-off only
    assert prof.velocity(t_end) == pytest.approx(0.56, abs=1e-14)
    assert prof.height(t_end) == pytest.approx(0.18, abs=1e-14)
    # the impulse condition, by quadrature (quad's default 1.5e-8 relative accuracy)
    impulse, _ = quad(prof.force, 0.0, t_end)
    assert impulse == pytest.approx(0.9 * (9.81 * t_end + 2 * 0.56), rel=1e-10)
    # y' and y'' are the derivatives of y and y' (central differences, h = 1e-6 s: truncation
    # h^2 |y'''| / 6 ~ 1e-10 m/s)
    t = np.linspace(0.005, t_end - 0.005, 11)
    h = 1e-6
    assert np.allclose(
        (prof.height(t + h) - prof.height(t - h)) / (2 * h), prof.velocity(t), atol=1e-8
    )
    assert np.allclose(
        (prof.velocity(t + h) - prof.velocity(t - h)) / (2 * h), prof.acceleration(t), atol=1e-5
    )
    # the force at the ends is floor x peak (the continuity question of the paper)
    assert prof.force(0.0) == pytest.approx(floor * prof.amplitude, abs=1e-12)
    assert prof.force(t_end) == pytest.approx(floor * prof.amplitude, abs=1e-12)


@pytest.mark.parametrize("floor, half_travel", [(0.0, 0.0), (0.3, 0.015)])
def test_bvp_boundary_conditions_hold(floor, half_travel):
    prof = VerticalForceProfile(0.9, 9.81, 0.181, -0.5625, 0.0685, floor)
    cop = CopPlan(half_travel, prof.duration)
    step, tf = 0.05, 0.1147
    hz = solve_horizontal_bvp(prof, cop, step, tf, tol=1e-10)
    res = hz.boundary_residual()
    # imposed: x(0) = -a, x(T) = a, 2 a + x'(0) T_f = S, to bc_tol = 1e-10 (m)
    assert np.all(np.abs(res[:3]) <= 1e-10)
    # implied by the symmetric force and antisymmetric CoP: x'(T) = x'(0), to the collocation
    # accuracy (relative residual below 1e-10; 1e-8 m/s leaves a factor 30 on 0.3 m/s)
    assert abs(res[3]) <= 1e-8
    # independent check: integrate x'' = F_y (x - p) / (M y) as an initial value problem from
    # the BVP's touchdown values (rtol 1e-12): it reaches x(T) = a to 1e-11 m
    a = hz.half_excursion
    x0, v0 = hz.state(0.0)

    def rhs(t, y):
        return [y[1], prof.force(t) * (y[0] - cop.position(t)) / (prof.mass * prof.height(t))]

    ivp = solve_ivp(rhs, (0.0, prof.duration), [float(x0), float(v0)], rtol=1e-12, atol=1e-14)
    assert ivp.y[0, -1] == pytest.approx(a, abs=1e-11)
    assert ivp.y[1, -1] == pytest.approx(float(v0), abs=1e-10)


def test_bvp_reports_a_ground_contact_of_the_designed_com():
    # a CoM 1 cm up that comes down at 2 m/s within 70 ms cannot stay above the ground
    prof = VerticalForceProfile(0.9, 9.81, 0.01, -2.0, 0.07, 0.0)
    with pytest.raises(SimulationFailure, match="reaches the ground"):
        solve_horizontal_bvp(prof, CopPlan(0.0, 0.07), 0.05, 0.4)


# --------------------------------------------------------------------------------------------
# Step 5: inverse kinematics and resolved momentum
# --------------------------------------------------------------------------------------------


def test_momentum_row_and_drift(chain):
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, dq, ddq = rng.normal(size=3), rng.normal(0.0, 5.0, 3), rng.normal(0.0, 100.0, 3)
        # L = A(q) q' against the link-by-link angular momentum about the CoM (an independent
        # formula: orbital m (r x v) of each link about the CoM minus the spins I q')
        assert momentum_row(chain, q) @ dq == pytest.approx(
            chain.angular_momentum_about_com(q, dq), rel=1e-12, abs=1e-16
        )

        # dL/dt = A q'' + b, against a central difference of L along q(t) = q + q' t + q'' t^2/2
        def mom(t, q=q, dq=dq, ddq=ddq):
            return chain.angular_momentum_about_com(q + dq * t + 0.5 * ddq * t * t, dq + ddq * t)

        h = 1e-6  # truncation h^2 |L'''| / 6 ~ 1e-10 relative here; round-off 1e-16 / h
        fd = (mom(h) - mom(-h)) / (2 * h)
        exact = momentum_row(chain, q) @ ddq + momentum_drift(chain, q, dq)
        assert exact == pytest.approx(fd, rel=1e-7, abs=1e-9)


def test_ik_round_trip_on_a_four_link_chain():
    chain = PlanarChain(
        (
            Link("shank", 0.2, 0.1, 0.05, NEGLIGIBLE_INERTIA),
            Link("thigh", 0.2, 0.1, 0.05, NEGLIGIBLE_INERTIA),
            Link("torso", 0.5, 0.1, 0.07, 0.001),
            Link("head", 0.1, 0.05, 0.025, 1e-5),
        )
    )
    rng = np.random.default_rng(5)
    q_true = np.column_stack(
        (
            rng.uniform(0.1, 0.5, 50),
            rng.uniform(-0.8, -0.2, 50),
            rng.uniform(-0.3, 0.3, 50),
            rng.uniform(-0.3, 0.3, 50),
        )
    )
    c = np.array([chain.com(q) for q in q_true])
    q = stance_inverse_kinematics(chain, c, q_true[:, 2:], branch=1.0)
    # the same branch (q1 > q2) gives back the angles themselves, to round-off
    assert np.max(np.abs(q - q_true)) <= 1e-12


def test_ik_reports_an_unreachable_com(chain):
    with pytest.raises(SimulationFailure, match="out of reach"):
        stance_inverse_kinematics(chain, [0.0, 0.5], [0.0], branch=1.0)


def test_resolved_stance_follows_the_pattern(hops, chain):
    st = hops[(TARGETS[0], "default")].stance
    t = np.linspace(0.0, st.duration, 301)
    c, dc, ddc = st.com_motion(t)
    s = st.evaluate(t)
    # the CoM by forward kinematics is the designed one: closed IK, round-off (~1e-17 m)
    assert np.max(np.abs(np.array([chain.com(q) for q in s.q]) - c)) <= 1e-12
    # resolved rates: J q' = c' and A q' = L_ref (linear solves, round-off)
    vel = np.array([chain.com_velocity(q, dq) for q, dq in zip(s.q, s.dq, strict=True)])
    assert np.max(np.abs(vel - dc)) <= 1e-12
    assert np.max(np.abs(s.momentum - st.momentum)) <= 1e-15  # |L| ~ 1e-4 kg m^2/s
    # the accelerations: J q'' + J' q' = c'' and the angular momentum constant, i.e. the ground
    # force recomputed from (q, q', q'') passes through the CoM: its moment about the CoM is 0
    acc = np.array(
        [chain.com_acceleration(q, dq, a) for q, dq, a in zip(s.q, s.dq, s.ddq, strict=True)]
    )
    assert np.max(np.abs(acc - ddc)) <= 1e-9  # |c''| ~ 40 m/s^2
    # q' and q'' are the derivatives of the sampled angles and rates (central differences, h =
    # 1e-6 s: truncation ~1e-8 rad/s; for q'' the spline's x' against the ODE's x'' adds the
    # collocation error, ~1e-7 rad/s^2 measured on ~700 rad/s^2)
    h = 1e-6
    tm = t[1:-1]
    sp, sm = st.evaluate(tm + h), st.evaluate(tm - h)
    assert np.max(np.abs((sp.q - sm.q) / (2 * h) - s.dq[1:-1])) <= 1e-6
    assert np.max(np.abs((sp.dq - sm.dq) / (2 * h) - s.ddq[1:-1])) <= 1e-4
    # the knee stays bent the same way as the target's
    assert np.all(s.q[:, 0] - s.q[:, 1] > 0)


def test_resolve_accelerations_inverts_the_kinematics(chain):
    rng = np.random.default_rng(11)
    q, dq, ddq = rng.normal(size=3), rng.normal(0.0, 5.0, 3), rng.normal(0.0, 50.0, 3)
    ddc = chain.com_acceleration(q, dq, ddq)
    dl = momentum_row(chain, q) @ ddq + momentum_drift(chain, q, dq)
    assert np.allclose(resolve_accelerations(chain, q, dq, ddc, dl), ddq, atol=1e-9)


# --------------------------------------------------------------------------------------------
# Step 0 and 6: the foot, the ankle torque, the CoP
# --------------------------------------------------------------------------------------------


def test_joint_torques_invert_the_actuation_map(chain):
    rng = np.random.default_rng(1)
    gen = rng.normal(size=(20, 3))
    tau = joint_torques_from_generalized(gen)  # (ankle, knee, hip)
    rebuilt = tau[:, 1:] @ chain.actuation.T + np.outer(tau[:, 0], [1.0, 0.0, 0.0])
    assert np.allclose(rebuilt, gen, atol=1e-14)


def test_cop_sign_on_a_static_posture(chain):
    # standing still, leaning forward: the CoP must lie under the CoM (static equilibrium);
    # -tau_ankle / F_y from the inverse dynamics with q' = q'' = 0 gives it back
    q = np.array([0.2, -0.1, 0.15])
    tau = joint_torques_from_generalized(chain.bias(q, np.zeros(3)))
    fy = chain.ground_force(q, np.zeros(3), np.zeros(3))[1]
    assert -tau[0] / fy == pytest.approx(chain.com(q)[0], rel=1e-12)


@pytest.mark.parametrize("case", CASES, ids=" / ".join)
def test_ankle_torque_bound_holds_at_every_stance_sample(hops, chain, case):
    hop = hops[case]
    design = DESIGNS[case[1]]
    half = design.foot.half_length
    traj = sample_kajita_hop(hop, 4_000.0)
    rows, q, dq, ddq = stance_columns(traj, chain)
    # the ankle torque and the ground force recomputed from the sampled angles, rates and
    # accelerations (inverse dynamics and M (c'' + g)), not taken from the pattern's own
    gen = np.array(
        [chain.mass_matrix(a) @ c + chain.bias(a, b) for a, b, c in zip(q, dq, ddq, strict=True)]
    )
    tau_a = gen.sum(axis=1)
    assert np.allclose(tau_a, traj["tau_ankle"][rows], atol=1e-12)
    fy = np.array([chain.ground_force(a, b, c)[1] for a, b, c in zip(q, dq, ddq, strict=True)])
    # F_y >= 0 (the prescribed profile; round-off below 1e-12 N at its zeros)
    assert np.min(fy) >= -1e-12
    # |tau_ankle| <= F_y l/2 at every stance sample, with 1e-9 relative plus 1e-12 N m of
    # round-off (tau ~ 0.3 N m, F_y ~ 40 N): the CoP stays on the sole
    assert np.all(np.abs(tau_a) <= fy * half * (1 + 1e-9) + 1e-12)
    # where F_y vanishes (the ends of a continuous profile) the ankle torque vanishes too
    zero = fy <= 1e-9 * fy.max()
    if design.force_floor == 0.0:
        assert zero.sum() >= 2  # touchdown and takeoff rows
    else:
        assert not zero.any()
    assert np.all(np.abs(tau_a[zero]) <= 1e-12)
    # the CoP is the plan p(t) (resolved momentum: no moment about the CoM), to round-off
    cop = traj["cop_x"][rows]
    plan = hop.horizontal.cop.position(traj["t"][rows])
    ok = ~zero
    assert np.max(np.abs(cop[ok] - plan[ok])) <= 1e-12
    assert np.max(np.abs(cop[ok])) <= half * (1 + 1e-12)
    if design.cop_travel == 1.0:
        # the plan reaches the edges, so the bound is nearly active next to them: the first
        # loaded sample, 0.25 ms after touchdown, has the CoP at 1 - 2 x 0.25 / T of l/2
        # (T = 68.5 ms for the default gait, 62.4 ms at 1.0 m/s)
        assert np.max(np.abs(tau_a[ok]) / (fy[ok] * half)) >= 0.99


# --------------------------------------------------------------------------------------------
# Steps 7-8: periodicity and the target
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("case", CASES, ids=" / ".join)
def test_kajita_hop_is_periodic_and_on_target(hops, targets, case):
    hop = hops[case]
    target = targets[case[0]]
    # the torso solve to 1e-10 rad; the whole touchdown state then repeats (eq. 11) to the
    # integrators' accuracy (rtol 1e-11)
    assert hop.solve["residual_rad"] <= 1e-10
    assert hop.residual["eq11_norm"] <= 1e-9
    assert hop.residual["full_norm"] <= 1e-8
    assert np.hypot(*hop.next_touchdown["foot_velocity"]) <= 1e-9
    # on the target: speed, apex rise and cycle time; the 1 % of the issue is far wider than
    # the 1e-9 relative these meet (BVP to 1e-10, ballistic flight, integrators to 1e-11)
    step = hop.next_touchdown["foot_position"][0]
    vy = hop.takeoff["com_velocity"][1]
    assert step / hop.cycle_time == pytest.approx(target.speed, rel=1e-9)
    assert vy * vy / (2 * 9.81) == pytest.approx(target.apex_rise, rel=1e-9)
    assert hop.cycle_time == pytest.approx(target.cycle_time, rel=1e-9)
    assert hop.stance.duration == pytest.approx(target.stance_time, rel=1e-12)


def test_flight_is_planned_on_the_gait_profile(hops, targets, fast_gait):
    """Step 7: Kajita's flight uses the target gait's own profile, find_gait's quintic."""
    prof = fast_gait.problem.profile
    assert prof.resolved == "quintic" and any(prof.early + prof.late)  # the gait's own offsets
    tgt = targets[TARGETS[1]]
    slip_hop = gait_target(fast_gait.problem)[1]
    hop = hops[(TARGETS[1], "default")]
    assert slip_hop.problem.profile == prof and slip_hop.plan.degree == 5
    assert hop.flight_profile == prof and hop.plan.degree == 5
    # the plan: from Kajita's takeoff to Kajita's touchdown state over the ballistic flight of
    # the target's apex rise; at a quarter and three quarters of it the shank and thigh are
    # off the Hermite cubic between the same ends by the gait's offsets (round-off, 1e-12 rad)
    q0, dq0 = np.array(hop.takeoff["theta"])[:2], np.array(hop.takeoff["dtheta"])[:2]
    td = hop.problem.touchdown
    tf = hop.plan.duration
    assert tf == pytest.approx(tgt.flight_time, rel=1e-9)
    cubic = PolynomialProfile.hermite(q0, dq0, td.q[:2], td.dq[:2], tf)
    for frac, offsets in ((0.25, prof.early), (0.75, prof.late)):
        diff = hop.plan.evaluate(frac * tf)[0] - cubic.evaluate(frac * tf)[0]
        assert diff == pytest.approx(offsets, abs=1e-12)
    for tau in (0.0, tf):
        q, dq, _ = hop.plan.evaluate(tau)
        end = (q0, dq0) if tau == 0.0 else (td.q[:2], td.dq[:2])
        assert q == pytest.approx(end[0], abs=1e-12) and dq == pytest.approx(end[1], abs=1e-10)


def test_pattern_from_the_solved_values_is_the_same_hop(hops, target):
    hop = hops[(TARGETS[0], "default")]
    again = kajita_pattern(target, hop.design, hop.stance.torso0, hop.stance.momentum)
    assert again.next_touchdown["theta"] == pytest.approx(hop.next_touchdown["theta"], abs=1e-13)
    assert again.solve is None


def test_angular_momentum_given_solves_the_torso_angle(hops, target):
    # with L_ref given (the value the default design solved for), the torso angle is solved
    # instead and lands on the default design's touchdown angle
    hop = hops[(TARGETS[0], "default")]
    design = replace(hop.design, angular_momentum=hop.stance.momentum)
    other = kajita_hop(target, design)
    assert other.solve["unknown"] == "torso_angle"
    assert other.stance.torso0 == pytest.approx(hop.stance.torso0, abs=1e-8)


def test_kajita_columns(hops, chain):
    traj = sample_kajita_hop(hops[(TARGETS[0], "default")], 4_000.0)
    assert list(traj) == trajectory_columns(chain) + ["tau_ankle", "cop_x"]
    flight = np.asarray(traj["phase"]) == "flight"
    assert np.all(traj["tau_ankle"][flight] == 0.0) and np.all(np.isnan(traj["cop_x"][flight]))


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"force_floor": 1.0}, "kajita.force_floor"),
        ({"cop_travel": 1.5}, "kajita.cop_travel"),
        ({"cop_travel": math.nan}, "kajita.cop_travel"),
        ({"angular_momentum": math.inf}, "kajita.angular_momentum"),
        ({"bvp_nodes": 2}, "kajita.bvp_nodes"),
    ],
)
def test_design_rejects_bad_values(kwargs, field):
    with pytest.raises(ConfigError) as err:
        KajitaDesign(**kwargs)
    assert err.value.field == field


@pytest.mark.parametrize("length", [0.0, -0.01, math.inf])
def test_foot_rejects_bad_lengths(length):
    with pytest.raises(ConfigError, match="kajita.foot_length"):
        Foot(length)
