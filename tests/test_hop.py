"""Synchronization controller and hybrid hop: tracking, invariants, events, failures.

Every behaviour runs on every registered engine (``engine`` fixture, as scipy's test_ivp runs
each behaviour over all methods): the reference (numpy + solve_ivp) and the compiled one.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from slipgait import (
    HopProblem,
    PlanarChain,
    SimulationFailure,
    SimulationOptions,
    Slip,
    SyncGains,
    SynchronizationController,
    TouchdownState,
    simulate_hop,
)
from slipgait.analysis.summary import summarize
from slipgait.analysis.trajectory import STANCE, sample_hops, trajectory_columns
from slipgait.control.sync import slip_initial_state
from slipgait.engines import engine_names
from slipgait.models.layout import FLIGHT, stance_layout

CHAIN = PlanarChain.paper()
DEFAULT_TOUCHDOWN = TouchdownState.default()
ST = stance_layout(CHAIN.n)


@pytest.fixture(scope="module", params=engine_names())
def engine(request):
    return request.param


def opts(engine, **kw):
    return SimulationOptions(engine=engine, **kw)


@pytest.fixture(scope="module")
def default_hop(engine):
    hop = simulate_hop(HopProblem(CHAIN, touchdown=DEFAULT_TOUCHDOWN, options=opts(engine)))
    traj = sample_hops([hop], 10_000.0)
    return hop, traj, summarize([hop], traj)


def test_default_problem_hops():
    """HopProblem's default touchdown state is one that hops (Table 2 as printed does not)."""
    hop = simulate_hop(HopProblem(CHAIN))
    assert hop.residual["eq11_norm"] < 0.05


# ------------------------------------------------------------------ what the issue must show
def test_tracking_within_1e7(default_hop):
    _, traj, summary = default_hop
    st = traj["phase"] == STANCE
    # 1e-7 m / rad: the issue's requirement; exact feedback linearization with e(0) = e'(0) = 0
    # leaves only integration error (rtol 1e-11).
    assert np.max(np.abs(traj["rho"][st] - traj["slip_r"][st])) <= 1e-7
    assert np.max(np.abs(traj["psi"][st] - traj["slip_phi"][st])) <= 1e-7
    assert summary["max_rho_error_m"] <= 1e-7 and summary["max_psi_error_rad"] <= 1e-7


def test_ground_force_matches_slip_spring(default_hop):
    hop, traj, _ = default_hop
    st = traj["phase"] == STANCE
    k = hop.slip.spring.stiffness
    r0 = hop.slip.rest_length
    # independent of the code's leg_force: k (r0 - r) along (sin phi, cos phi)
    fx = k * (r0 - traj["slip_r"][st]) * np.sin(traj["slip_phi"][st])
    fy = k * (r0 - traj["slip_r"][st]) * np.cos(traj["slip_phi"][st])
    # 1e-4 N: the bound (the paper shows 0.4 N)
    assert np.max(np.abs(traj["grf_x"][st] - fx)) <= 1e-4
    assert np.max(np.abs(traj["grf_y"][st] - fy)) <= 1e-4
    # and the ground force really is the spring's: tens of N at mid-stance
    assert np.max(traj["grf_y"][st]) > 10.0


def test_angular_momentum_about_com_constant(default_hop):
    _, traj, summary = default_hop
    L = traj["angular_momentum"]
    # 1e-8 relative: the bound; the ground force passes through the CoM in stance and
    # there is no external moment in flight (docs/method.md sec. 3).
    assert summary["angular_momentum_drift"] <= 1e-8
    assert np.max(np.abs(L - L[0])) <= 1e-8 * max(abs(L[0]), 1e-6)


def test_no_ankle_torque_in_stance(default_hop):
    _, traj, _ = default_hop
    st = np.flatnonzero(traj["phase"] == STANCE)
    for i in st[:: max(1, len(st) // 40)]:
        q = np.array([traj[f"theta{j}"][i] for j in (1, 2, 3)])
        dq = np.array([traj[f"dtheta{j}"][i] for j in (1, 2, 3)])
        ddq = np.array([traj[f"ddtheta{j}"][i] for j in (1, 2, 3)])
        t_gen = CHAIN.mass_matrix(q) @ ddq + CHAIN.bias(q, dq)
        tk, th = traj["tau_knee"][i], traj["tau_hip"][i]
        expected = np.array([-tk, tk - th, th])
        # 1e-9 N m: a linear solve and its product in double precision, torques ~1 N m
        np.testing.assert_allclose(t_gen, expected, rtol=0, atol=1e-9)


def test_flight_equations_hold(default_hop):
    """Flight rows satisfy the free-chain dynamics with zero ground force (eq. 8)."""
    _, traj, _ = default_hop
    fl = np.flatnonzero(traj["phase"] == "flight")
    mt = CHAIN.actuation
    for i in fl[:: max(1, len(fl) // 30)]:
        q = np.array([traj[f"theta{j}"][i] for j in (1, 2, 3)])
        dq = np.array([traj[f"dtheta{j}"][i] for j in (1, 2, 3)])
        p2 = np.array(
            [traj[f"ddtheta{j}"][i] for j in (1, 2, 3)] + [traj["foot_ax"][i], traj["foot_ay"][i]]
        )
        lhs = CHAIN.flight_mass_matrix(q) @ p2 + CHAIN.flight_bias(q, dq)
        u = np.array([traj["tau_knee"][i], traj["tau_hip"][i]])
        rhs = np.concatenate((mt @ u, [0.0, 0.0]))
        # 1e-9: double-precision linear solve, forces ~10 N
        np.testing.assert_allclose(lhs, rhs, rtol=0, atol=1e-9)
        # CoM ballistic: its acceleration is -g
        acc = CHAIN.com_acceleration(q, dq, p2[:3]) + p2[3:]
        np.testing.assert_allclose(acc, [0.0, -CHAIN.gravity], rtol=0, atol=1e-9)


def test_default_hop_completes_cleanly(default_hop):
    hop, traj, summary = default_hop
    # a real hop: stance, a flight of the planned length, the foot lifted off the ground
    assert 0.03 < hop.stance.duration < 0.2
    fl = traj["phase"] == "flight"
    assert np.max(traj["foot_y"][fl]) > 1e-3  # > 1 mm of clearance
    # touchdown within 1 ms of the plan: the flight duration rule works for this state
    assert abs(summary["touchdown_time_minus_plan_s"]) < 1e-3
    # the periodicity residual is reported and small for the default (near-periodic) state
    assert 0 < summary["periodicity_residual"] < 0.05
    # the minimum vertical ground force is non-negative in stance (unilateral contact)
    assert summary["min_stance_grf_y_N"] >= -1e-9


# ------------------------------------------------------------------ events
def test_takeoff_event_located(default_hop):
    hop, _, _ = default_hop
    y = hop.stance.final_state
    r, dr = y[ST.r], y[ST.dr]
    # event function zero at the event to root-finder accuracy (scipy uses ~4 eps in t)
    assert abs(r - hop.slip.rest_length) < 1e-12
    assert dr > 0  # direction +1: spring extending
    # the leg force vanishes at takeoff
    assert np.linalg.norm(hop.slip.leg_force(y[ST.r :])) < 1e-8


def test_touchdown_event_located(default_hop):
    hop, _, _ = default_hop
    y = hop.flight.final_state
    assert abs(y[FLIGHT.foot][1]) < 1e-12  # foot height zero at touchdown
    assert y[FLIGHT.foot_v][1] <= 0  # direction -1: foot moving down (or at rest)
    # the flight started with the foot at rest on the ground where the stance left it
    y0 = hop.flight.raw.y[:, 0]
    np.testing.assert_array_equal(y0[FLIGHT.foot], [hop.stance.foot_x, 0.0])
    np.testing.assert_array_equal(y0[FLIGHT.foot_v], [0.0, 0.0])


def test_no_lost_event_rows(default_hop):
    hop, traj, _ = default_hop
    t = traj["t"]
    # every event instant is a row: start, takeoff (twice: end of stance, start of flight),
    # touchdown; 1e-15 s: the values are copied, not recomputed
    for te in (hop.stance.t0, hop.stance.t1, hop.flight.t1):
        assert np.min(np.abs(t - te)) < 1e-15
    assert np.sum(np.abs(t - hop.stance.t1) < 1e-15) == 2
    assert np.all(np.diff(t) >= 0)
    assert np.max(np.diff(t)) <= 1 / 2000 + 1e-12  # 2 kHz or finer


def test_trajectory_columns_contract(default_hop):
    _, traj, _ = default_hop
    required = (
        "t, hop, phase, theta1, theta2, theta3, dtheta1, dtheta2, dtheta3, ddtheta1, ddtheta2, "
        "ddtheta3, foot_x, foot_y, com_x, com_y, com_vx, com_vy, rho, psi, slip_r, slip_phi, "
        "tau_knee, tau_hip, grf_x, grf_y, slip_grf_x, slip_grf_y"
    ).split(", ")
    assert list(traj)[: len(required)] == required
    assert list(traj) == trajectory_columns(CHAIN)
    fl = traj["phase"] == "flight"
    assert np.all(traj["grf_x"][fl] == 0) and np.all(traj["grf_y"][fl] == 0)
    assert np.all(np.isnan(traj["slip_r"][fl]))


# ------------------------------------------------------------------ controller
def test_error_dynamics_is_the_designed_second_order_system():
    """Start the SLIP off the biped: e(t) must follow e'' + Kd e' + Kp e = 0 (eq. 24)."""
    td = DEFAULT_TOUCHDOWN
    q0, dq0 = td.q, td.dq
    s_b = slip_initial_state(CHAIN, q0, dq0)
    slip = Slip.linear(CHAIN.total_mass, float(s_b[0]), 3000.0)
    gains = SyncGains(kp=400.0, kd=30.0)  # faster than Table 2's, to see e(t) within a stance
    ctl = SynchronizationController(CHAIN, slip, gains)
    e0 = np.array([2e-4, -1e-3])  # biped minus SLIP: rho - r, psi - phi
    s0 = s_b.copy()
    s0[:2] -= e0
    y0 = np.concatenate((q0, dq0, s0))
    sol = solve_ivp(
        ctl.rhs, (0, 0.03), y0, method="DOP853", rtol=1e-11, atol=1e-13, dense_output=True
    )
    # e'' + 30 e' + 400 e = 0 with e(0) = e0, e'(0) = 0: underdamped, wn = 20, zeta = 0.75
    wn, zeta = 20.0, 0.75
    wd = wn * math.sqrt(1 - zeta**2)
    for t in np.linspace(0, 0.03, 13):
        y = sol.sol(t)
        rho, psi, _, _ = CHAIN.polar(y[ST.q], y[ST.dq])
        e = np.array([rho - y[ST.r], psi - y[ST.phi]])
        expected = (
            e0 * math.exp(-zeta * wn * t) * (math.cos(wd * t) + zeta * wn / wd * math.sin(wd * t))
        )
        # 1e-9 absolute on errors of 1e-4..1e-3: integration error only
        np.testing.assert_allclose(e, expected, rtol=0, atol=1e-9)


def test_tracking_error_scales_with_tolerance(engine):
    """Tracking error is integration error: looser tolerances give larger (but bounded) errors."""
    errs = []
    for rtol in (1e-6, 1e-9):
        o = opts(engine, rtol=rtol, atol=rtol * 1e-2)
        hop = simulate_hop(HopProblem(CHAIN, touchdown=DEFAULT_TOUCHDOWN, options=o))
        traj = sample_hops([hop], 2000.0)
        st = traj["phase"] == STANCE
        errs.append(np.max(np.abs(traj["rho"][st] - traj["slip_r"][st])))
    assert errs[1] <= errs[0]
    assert errs[0] < 1e-5  # rtol 1e-6 on ~0.18 m lengths


def test_table2_as_printed_diverges_and_is_reported(engine):
    problem = HopProblem(CHAIN, touchdown=TouchdownState.table2(), options=opts(engine))
    with pytest.raises(SimulationFailure) as info:
        simulate_hop(problem)
    exc = info.value
    assert exc.kind == "zero_dynamics_diverged"
    assert exc.phase == "stance"
    # the divergence happens in the last milliseconds of a ~53 ms stance (issue's fact)
    assert 0.045 < exc.time < 0.06
    assert exc.state is not None and np.max(np.abs(exc.state[3:6])) >= 299.0
    assert "t = " in str(exc)


def test_near_singular_decoupling_reported_at_threshold(engine):
    """With a threshold above the Table 2 stance's final conditioning, the singularity guard
    fires, and the reported state has exactly that conditioning."""
    tol = 0.3
    problem = HopProblem(
        CHAIN, touchdown=TouchdownState.table2(), options=opts(engine, singular_tolerance=tol)
    )
    with pytest.raises(SimulationFailure) as info:
        simulate_hop(problem)
    exc = info.value
    assert exc.kind == "singular_decoupling"
    s0 = slip_initial_state(CHAIN, problem.touchdown.q, problem.touchdown.dq)
    ctl = SynchronizationController(CHAIN, Slip.linear(CHAIN.total_mass, float(s0[0]), 3000.0))
    # event function zero at the event: conditioning == tol to root-finder accuracy
    assert abs(ctl.conditioning(exc.state[ST.q]) - tol) < 1e-8


def test_singular_at_start_is_reported_not_divided(engine):
    problem = HopProblem(
        CHAIN, touchdown=DEFAULT_TOUCHDOWN, options=opts(engine, singular_tolerance=0.99)
    )
    with pytest.raises(SimulationFailure) as info:
        simulate_hop(problem)
    assert info.value.kind == "singular_decoupling" and info.value.time == 0.0


def test_no_touchdown_within_time_limit(engine):
    problem = HopProblem(
        CHAIN, touchdown=DEFAULT_TOUCHDOWN, options=opts(engine, max_flight_time=0.05)
    )
    with pytest.raises(SimulationFailure) as info:
        simulate_hop(problem)
    assert info.value.kind == "no_touchdown" and info.value.phase == "flight"


def test_no_takeoff_within_time_limit(engine):
    problem = HopProblem(
        CHAIN, touchdown=DEFAULT_TOUCHDOWN, options=opts(engine, max_stance_time=0.02)
    )
    with pytest.raises(SimulationFailure) as info:
        simulate_hop(problem)
    assert info.value.kind == "no_takeoff" and info.value.time == pytest.approx(0.02)


class _FreeFoot:
    """A flight model whose foot has a constant upward acceleration of 1 m/s^2 and whose body
    stands still and upright (no failure guard can fire)."""

    def rhs(self, t, y):
        out = np.zeros(FLIGHT.size)
        out[FLIGHT.foot], out[FLIGHT.foot_v] = y[FLIGHT.foot_v], (0.0, 1.0)
        return out

    def full_state(self, tau, y):
        return np.zeros(3), np.zeros(3), np.zeros(2)


def test_grazing_touchdown_between_steps_is_found():
    """A foot that dips below the ground and back within one step is still a touchdown, found
    at the first root (the sign-change guard alone sees two positive samples).  The touchdown
    logic is the engines' shared one; a stub model needs the reference engine's integrator."""
    from slipgait.engines import get_engine

    problem = HopProblem(
        CHAIN,
        touchdown=DEFAULT_TOUCHDOWN,
        options=SimulationOptions(engine="reference", max_step=0.01, max_flight_time=0.05),
    )
    y0 = FLIGHT.empty()
    y0[FLIGHT.foot], y0[FLIGHT.foot_v] = (0.0, 4e-7), (0.0, -1e-3)
    res = get_engine("reference")._flight_to_touchdown(problem, _FreeFoot(), y0, 0.0)
    expected = 1e-3 - math.sqrt(1e-6 - 8e-7)  # first root of 4e-7 - 1e-3 t + t^2 / 2
    # 1e-12 s: brentq on a dense output that is exact for this quadratic
    assert abs(res.t[-1] - expected) < 1e-12
    assert abs(res.y[FLIGHT.foot][1, -1]) < 1e-15


def test_touchdown_independent_of_absolute_tolerance(engine):
    """The default hop's nearly tangential touchdown (foot at ~3 mm/s) is found whatever atol."""
    times = []
    for atol in (1e-12, 1e-13):
        o = opts(engine, atol=atol)
        hop = simulate_hop(HopProblem(CHAIN, touchdown=DEFAULT_TOUCHDOWN, options=o))
        times.append(hop.flight.t1)
    # 1e-9 s: event location to solver accuracy, both runs at rtol 1e-11
    assert abs(times[0] - times[1]) < 1e-9
