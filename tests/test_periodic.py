"""Periodic gaits: solver, Jacobian, multipliers, multi-hop, impact."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from slipgait import PlanarChain, TouchdownState
from slipgait.analysis.periodic import (
    GaitSolveFailure,
    find_periodic_gait,
    floquet_multipliers,
    forward_difference_jacobian,
    plan_end_residual,
    return_map,
    solve_equations,
)
from slipgait.io.config import default_config
from slipgait.simulation.hop import simulate_hops

CHAIN = PlanarChain.paper()


@pytest.fixture(scope="module")
def gait():
    return find_periodic_gait(default_config().problem)


@pytest.fixture(scope="module")
def multipliers(gait):
    return floquet_multipliers(gait)


# ------------------------------------------------------------------ generic solver
def test_solver_finds_known_fixed_point():
    """x = P(x) with P(x) = (cos x1, 0.5 x0 + 0.3): fixed point known in closed form."""

    def residual(x):
        return np.array([math.cos(x[1]) - x[0], 0.5 * x[0] + 0.3 - x[1]])

    raw = solve_equations(residual, np.array([0.0, 0.0]))
    # closed form: x1 = 0.5 cos x1 + 0.3, solved independently by bisection
    lo, hi = 0.0, 1.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if 0.5 * math.cos(mid) + 0.3 - mid > 0 else (lo, mid)
    # 1e-12: LM on a smooth 2x2 system converges quadratically to round-off
    assert abs(raw.x[1] - lo) < 1e-12
    assert abs(raw.x[0] - math.cos(lo)) < 1e-12


def test_solver_underdetermined_and_dependent_equations():
    """Fewer independent equations than unknowns (the gait's situation): still solved."""
    # one equation, two unknowns (padded internally for MINPACK's m >= n)
    raw = solve_equations(lambda x: np.array([x[0] + x[1] - 1.0]), np.array([2.0, 0.0]))
    assert abs(raw.x.sum() - 1.0) < 1e-12  # round-off of a linear residual
    # three equations of rank two in three unknowns
    raw = solve_equations(
        lambda x: np.array([x[0] - x[2], 2 * (x[0] - x[2]), x[1] ** 2 - 0.25]),
        np.array([0.3, 0.4, 0.1]),
    )
    assert abs(raw.x[0] - raw.x[2]) < 1e-12 and abs(raw.x[1] - 0.5) < 1e-9


def test_forward_difference_jacobian_matches_analytic():
    def f(z):
        return np.array([math.sin(z[0]) * z[1], z[0] ** 2 + math.exp(z[1])])

    z = np.array([0.7, -0.3])
    exact = np.array([[math.cos(0.7) * -0.3, math.sin(0.7)], [1.4, math.exp(-0.3)]])
    jac = forward_difference_jacobian(f, z, f(z))
    # 1e-6: forward-difference truncation h |f''| / 2 with h = 1e-7, plus round-off 1e-16 / h
    np.testing.assert_allclose(jac, exact, atol=1e-6)


# ------------------------------------------------------------------ the default gait
def test_default_gait_residual(gait):
    # 1e-10: the requirement on the eq. 11 residual
    assert gait.residual <= 1e-10
    res, _ = plan_end_residual(gait.problem, gait.touchdown, gait.flight_time)
    assert np.linalg.norm(res) <= 1e-10  # recomputed, not copied from the solver
    # held variables were held: Table 2's shank and thigh angles
    assert gait.touchdown.theta[:2] == pytest.approx((math.pi / 10, -math.pi / 6), abs=0)
    assert gait.iterations >= 1 and gait.map_evaluations > gait.iterations


def test_hop_jacobian_well_chosen_steps(gait):
    """The solver's forward differences agree with central differences at another step."""
    x = np.array(list(gait.touchdown.theta) + list(gait.touchdown.dtheta) + [gait.flight_time])
    idx = [2, 3, 6]  # theta3, dtheta1, flight_time

    def fun(z):
        xx = x.copy()
        xx[idx] = z
        td = TouchdownState(tuple(xx[:3]), tuple(xx[3:6]))
        return plan_end_residual(gait.problem, td, float(xx[6]))[0]

    z = x[idx]
    fwd = forward_difference_jacobian(fun, z, fun(z))
    cen = np.empty_like(fwd)
    for k in range(z.size):
        h = 1e-5 * max(1.0, abs(z[k]))
        zp, zm = z.copy(), z.copy()
        zp[k] += h
        zm[k] -= h
        cen[:, k] = (fun(zp) - fun(zm)) / (2 * h)
    # 1e-5 relative to the largest entry: forward truncation ~1e-7 |f''|, central ~1e-10 |f'''|
    assert np.max(np.abs(fwd - cen)) <= 1e-5 * np.max(np.abs(cen))


def test_five_hops_of_the_gait_repeat(gait):
    hops = simulate_hops(replace(gait.problem, flight_time=None), 5, target=gait.touchdown)
    x0 = np.concatenate((gait.touchdown.theta, gait.touchdown.dtheta))
    for hop in hops:
        td = hop.next_touchdown
        x = np.concatenate((td["theta"], td["dtheta_after_impact"]))
        assert np.max(np.abs(x - x0)) <= 1e-8  # the bound
        assert np.linalg.norm(td["foot_velocity"]) < 1e-9  # lands at rest: no impact
        assert abs(hop.flight.t1 - hop.flight.t0 - gait.flight_time) < 1e-9


def test_multipliers_predict_perturbation_growth(gait, multipliers):
    mult, jac = multipliers
    lam = float(np.max(np.abs(mult)))
    x_star = np.concatenate((gait.touchdown.theta, gait.touchdown.dtheta))
    x = x_star.copy()
    x[3] += 1e-5
    devs = [1e-5]
    for _ in range(7):
        x = return_map(gait, x[:3], x[3:])
        devs.append(np.linalg.norm(x - x_star))
    rate = (devs[-1] / devs[-4]) ** (1 / 3)
    # 5 %: after 4 hops the other modes (|mu| <= 0.9 here) have decayed relative to the
    # dominant one by (0.9 / lam)^4; the perturbation stays small enough to be linear
    assert rate == pytest.approx(lam, rel=0.05)
    assert (lam > 1) == (devs[-1] > devs[0])  # diverges iff the multiplier says so
    # the map's shank/thigh rows vanish: at the plan end they equal the target by construction
    # (the impact only acts on the rates, and the foot lands at rest on the orbit)
    assert np.max(np.abs(jac[:2])) < 1e-6


def test_solver_failure_reports_best():
    """Only the torso rate free: 1 unknown cannot meet 3 independent conditions."""
    base = default_config().problem
    with pytest.raises(GaitSolveFailure) as info:
        find_periodic_gait(base, free=("dtheta3",), max_iterations=3, seeding=False)
    assert info.value.kind == "no_periodic_gait"
    assert info.value.residual > 1e-10 or math.isinf(info.value.residual)
    text = str(info.value)
    # the reason first, in the user's terms, then what to try; no scipy internals
    assert text.startswith("no_periodic_gait: no periodic gait")
    assert "residual" in text and "try " in text
    assert "termination condition" not in text and "at t = " not in text


# ------------------------------------------------------------------ impact
def test_plastic_impact_stops_foot_and_conserves_momentum_about_contact():
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(-0.5, 0.5, 3)
        dq = rng.uniform(-5, 5, 3)
        vf = rng.uniform(-0.5, 0.5, 2)
        dq_plus, impulse = CHAIN.foot_impact(q, dq, vf)
        # foot velocity after: zero (by construction of the constraint); check via momentum:
        mm = CHAIN.flight_mass_matrix(q)
        p_minus = mm @ np.concatenate((dq, vf))
        p_plus = mm @ np.concatenate((dq_plus, [0.0, 0.0]))
        # the generalized momentum changes only in the foot rows (the impulse acts there)
        np.testing.assert_allclose(p_plus[:3], p_minus[:3], atol=1e-12)
        np.testing.assert_allclose(p_plus[3:] - p_minus[3:], impulse, atol=1e-12)
        # and the kinetic energy cannot increase in a plastic impact
        assert CHAIN.kinetic_energy(q, dq_plus) <= CHAIN.kinetic_energy(q, dq, vf) + 1e-12
    dq0, imp0 = CHAIN.foot_impact(q, dq, np.zeros(2))
    np.testing.assert_allclose(dq0, dq, atol=1e-14)  # no impact when the foot lands at rest


def test_table2_is_a_valid_starting_guess():
    """Table 2 as printed diverges in stance; the solver seeds from it (rates scaled down, the
    same angles) and converges to a periodic gait with Table 2's shank and thigh angles."""
    base = replace(default_config().problem, touchdown=TouchdownState.table2())
    g = find_periodic_gait(base)
    assert g.residual <= 1e-10  # the bound
    assert g.seed != "guess"  # the printed rates themselves cannot start a Newton iteration
    assert g.touchdown.theta[:2] == TouchdownState.table2().theta[:2]
