"""Tests of the SLIP template toolkit: forward running (slip/running.py), the apex return map
and its fixed points (slip/apex.py), parameter maps (slip/maps.py), their figure and the
``slipgait slip`` CLI.

Layers (STYLE.md sec. 7): closed-form limits (gravity-free radial stance is a harmonic
oscillator, the vertical bounce, flight is a parabola), invariants (energy through every
phase; dimensionless similarity), cross-checks (the compiled stance against scipy's solve_ivp;
the 1-D map's eigenvalue against the 2-D map's), event behaviour (every event function zero at
its event, every failure named, no phantom stance), and the published behaviour of SLIP running
(Seyfarth et al. 2002, J Biomech 35:649; Seyfarth, Geyer and Herr 2003, J Exp Biol 206:2547).
Tolerances are stated per assertion, with a reason.
"""

from __future__ import annotations

import csv
import json
import math
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import pytest

from slipgait.cli import main
from slipgait.errors import ConfigError
from slipgait.slip import model, running
from slipgait.slip.apex import (
    ApexReturnMap,
    apex_energy,
    dimensionless,
    fixed_point_2d,
    fixed_points,
    slip_from_dimensionless,
)
from slipgait.slip.maps import _CellSpec, _stability_cell, stability_map, step_map
from slipgait.slip.model import LinearSpring, PolynomialSpring, Slip
from slipgait.slip.running import (
    FAILURES,
    FixedAngle,
    FlightState,
    RaibertPlacement,
    SwingRetraction,
    apex_to_apex,
    integrate_stance,
    simulate,
    touchdown_guard,
)

G = 9.81
MASS = 80.0  # kg (Seyfarth et al. 2002)
L0 = 1.0  # m
K = 20000.0  # N/m
OMEGA = math.sqrt(K / MASS)  # rad/s, leg-spring natural frequency
ALPHA68 = math.radians(68.0)

# The stable fixed point at alpha0 = 68 deg, E = E(1 m, 5 m/s): found by this code and checked
# against the literature range below; used as a known periodic gait.
Y_STAR = 0.9402671443792824  # m


@pytest.fixture(scope="module")
def slip() -> Slip:
    return Slip(MASS, LinearSpring(K, L0))


@pytest.fixture(scope="module")
def energy5(slip) -> float:
    return apex_energy(slip, 1.0, 5.0)


@dataclass(frozen=True)
class CubicSpring:
    """A spring law the compiled path does not know: forces the reference path."""

    stiffness: float
    rest_length: float

    def force(self, r: float) -> float:
        return self.stiffness * (self.rest_length - r) * (1 + (self.rest_length - r) ** 2)

    def potential(self, r: float) -> float:
        d = self.rest_length - r
        return self.stiffness * (d**2 / 2 + d**4 / 4)


# =============================================================================================
# 1. One implementation of the dynamics; compiled vs reference
# =============================================================================================


def test_compiled_kernel_is_the_model_function():
    # the compiled path compiles model.polar_acceleration itself, not a copy of the formula
    assert running._accel.py_func is model.polar_acceleration
    assert running._linear_force.py_func is model.linear_spring_force
    assert running._polynomial_force.py_func is model.polynomial_spring_force


def test_compiled_rhs_equals_slip_rhs_bitwise(slip):
    rng = np.random.default_rng(1)
    out = np.empty(4)
    for _ in range(50):
        s = np.array([rng.uniform(0.6, 1.0), rng.uniform(-0.6, 0.6), *rng.normal(0, 2, 2)])
        running._deriv(s, G, MASS, 0, np.array([K, L0]), out)
        # exactly equal: the same floating-point operations in the same order
        assert np.array_equal(out, slip.rhs(0.0, s))


SPRINGS = {
    "linear": LinearSpring(K, L0),
    "polynomial": PolynomialSpring((K, 0.0, 2.0e5), L0),
}
POLICIES = {
    "fixed": FixedAngle(ALPHA68),
    "retraction": SwingRetraction.from_degrees(63.0, 50.0),  # runs at 5 m/s
    "raibert": RaibertPlacement(target_speed=5.0, gain=0.05, stance_time=0.17),
}


@pytest.mark.parametrize("spring", SPRINGS, ids=list(SPRINGS))
@pytest.mark.parametrize("policy", POLICIES, ids=list(POLICIES))
def test_compiled_and_reference_paths_agree(spring, policy):
    slip = Slip(MASS, SPRINGS[spring])
    start = FlightState.apex(1.0, 5.0)
    a = simulate(slip, POLICIES[policy], start, 3, method="compiled")
    b = simulate(slip, POLICIES[policy], start, 3, method="reference")
    assert a.method == "compiled" and b.method == "reference"
    assert a.succeeded and b.succeeded
    assert [e.name for e in a.events] == [e.name for e in b.events]
    for ea, eb in zip(a.events, b.events, strict=True):
        # 1e-9 s and 1e-9 m, m/s: DP5 at rtol 1e-11 vs DOP853 at 1e-12 over three steps, each
        # accurate to ~1e-11 (observed differences ~1e-11)
        assert abs(ea.time - eb.time) < 1e-9
        np.testing.assert_allclose(ea.state, eb.state, rtol=0, atol=1e-9)


def test_unknown_spring_law_runs_on_the_reference_path():
    slip = Slip(MASS, CubicSpring(K, L0))
    assert not running.compiled_supported(slip)
    res = simulate(slip, FixedAngle(ALPHA68), FlightState.apex(1.0, 5.0), 2)
    assert res.method == "reference" and res.succeeded
    # conservative spring law: energy kept to 1e-10 relative (DOP853 at rtol 1e-12)
    assert res.energy_error < 1e-10
    with pytest.raises(ConfigError, match="compiled path supports"):
        simulate(slip, FixedAngle(ALPHA68), FlightState.apex(1.0, 5.0), 1, method="compiled")


def test_polynomial_spring_with_one_coefficient_is_the_linear_spring(slip):
    a = apex_to_apex(slip, FixedAngle(ALPHA68), 1.0, 5.0)
    b = apex_to_apex(Slip(MASS, PolynomialSpring((K,), L0)), FixedAngle(ALPHA68), 1.0, 5.0)
    # 1e-12 m: same integrator, forces equal to rounding (Horner with one term)
    assert abs(a.height - b.height) < 1e-12 and abs(a.speed - b.speed) < 1e-12


# =============================================================================================
# 2. Closed-form limits
# =============================================================================================


def test_gravity_free_radial_stance_is_a_harmonic_oscillator():
    slip0 = Slip(MASS, LinearSpring(K, L0), gravity=0.0)
    v = 1.5  # m/s inward at touchdown
    res = integrate_stance(slip0, np.array([L0, 0.0, -v, 0.0]))
    assert res.status == "takeoff"
    t, s = res.record.t, res.record.states
    assert t.size > 20  # the comparison runs over many integrator steps
    # r(t) = r0 - (v / w) sin(w t); 1e-10 m: DP5 at rtol 1e-11 over half a period
    np.testing.assert_allclose(s[:, 0], L0 - v / OMEGA * np.sin(OMEGA * t), rtol=0, atol=1e-10)
    np.testing.assert_allclose(s[:, 2], -v * np.cos(OMEGA * t), rtol=0, atol=1e-9)
    # takeoff after exactly half a period, leaving at the landing speed; 1e-11 s: event
    # location to round-off on a state accurate to ~1e-11 relative
    assert abs(res.duration - math.pi / OMEGA) < 1e-11
    assert abs(res.final[2] - v) < 1e-9
    assert np.all(s[:, 1] == 0.0)  # no angular motion without gravity or phi' (exact)


def test_vertical_bounce_with_gravity_matches_closed_form(slip):
    v = 2.0
    res = integrate_stance(slip, np.array([L0, 0.0, -v, 0.0]))
    s_g = G / OMEGA**2
    t_stance = (math.pi + 2 * math.atan(s_g * OMEGA / v)) / OMEGA
    # 1e-11 s: as above
    assert abs(res.duration - t_stance) < 1e-11
    t = res.record.t
    expected = L0 - s_g * (1 - np.cos(OMEGA * t)) - v / OMEGA * np.sin(OMEGA * t)
    np.testing.assert_allclose(res.record.states[:, 0], expected, rtol=0, atol=1e-10)


@pytest.mark.parametrize("method", ["compiled", "reference"])
def test_hopping_in_place_is_the_vertical_bounce(slip, method):
    res = simulate(
        slip, FixedAngle.from_degrees(90.0), FlightState.apex(1.2, 0.0), 3, method=method
    )
    assert res.succeeded
    # apex height kept and no drift: 1e-9 m (energy to ~1e-11 relative), 1e-12 m (x stays at
    # round-off: cos(90 deg) = 6e-17)
    np.testing.assert_allclose(res.apex_heights, 1.2, rtol=0, atol=1e-9)
    assert max(abs(e.state[0]) for e in res.events) < 1e-12
    td, to = res.events_named("touchdown")[0], res.events_named("takeoff")[0]
    v = math.sqrt(2 * G * 0.2)  # landing speed from 0.2 m above the touchdown height
    s_g = G / OMEGA**2
    t_stance = (math.pi + 2 * math.atan(s_g * OMEGA / v)) / OMEGA
    assert abs((to.time - td.time) - t_stance) < 1e-10  # closed form; event location


@pytest.mark.parametrize("policy", ["fixed", "retraction"])
def test_flight_is_an_exact_parabola(slip, policy):
    res = simulate(slip, POLICIES[policy], FlightState.apex(1.0, 5.0), 3)
    ev = res.events
    pairs = [(a, b) for a, b in zip(ev, ev[1:], strict=False) if a.name == "apex"]
    assert len(pairs) == 3
    for apex, td in pairs:
        assert td.name == "touchdown"
        tau = td.time - apex.time
        x, y, vx, _ = apex.state
        # 1e-12 m, m/s: closed form evaluated twice, round-off only
        np.testing.assert_allclose(
            td.state, [x + vx * tau, y - G * tau**2 / 2, vx, -G * tau], rtol=0, atol=1e-12
        )
    # the reference path integrates the flight with solve_ivp: same touchdowns to 1e-10 s
    # (DOP853 at rtol 1e-12 on a quadratic, plus event location)
    ref = simulate(slip, POLICIES[policy], FlightState.apex(1.0, 5.0), 3, method="reference")
    for a, b in zip(res.events_named("touchdown"), ref.events_named("touchdown"), strict=True):
        assert abs(a.time - b.time) < 1e-10


# =============================================================================================
# 3. Invariants: energy, conventions, similarity
# =============================================================================================


@pytest.mark.parametrize("policy", list(POLICIES))
def test_energy_is_conserved_through_every_phase(slip, policy):
    res = simulate(slip, POLICIES[policy], FlightState.apex(1.0, 5.0), 10)
    assert res.succeeded
    assert sum(s.t.size for s in res.stances) > 500  # every accepted stance step is checked
    # 1e-9 relative (the issue's bound): DP5 at rtol 1e-11 accumulates ~1e-12 per stance
    # (observed 2e-11 over 10 steps); flight is exact
    assert res.energy_error < 1e-9
    ref = simulate(slip, POLICIES[policy], FlightState.apex(1.0, 5.0), 10, method="reference")
    # 1e-10 relative: DOP853 at rtol = atol = 1e-12 (observed ~2e-13)
    assert ref.energy_error < 1e-10


def test_attack_angle_is_measured_from_the_ground_with_the_foot_ahead(slip):
    res = simulate(slip, FixedAngle.from_degrees(68.0), FlightState.apex(1.0, 5.0), 1)
    td = res.events_named("touchdown")[0]
    assert td.attack_angle == pytest.approx(ALPHA68, abs=1e-15)
    # foot ahead of the mass by l0 cos(alpha), mass at l0 sin(alpha) above it (1e-12 m)
    assert td.foot_x - td.state[0] == pytest.approx(L0 * math.cos(ALPHA68), abs=1e-12)
    assert td.state[1] == pytest.approx(L0 * math.sin(ALPHA68), abs=1e-12)
    # package angle phi (from the vertical, + forward) = alpha - 90 deg < 0: mass behind
    assert td.polar[1] == pytest.approx(ALPHA68 - math.pi / 2, abs=1e-15)
    assert td.polar[0] == L0
    np.testing.assert_allclose(model.polar_to_cartesian(td.polar)[2:], td.state[2:], atol=1e-12)
    to = res.events_named("takeoff")[0]
    assert to.polar[1] > 0  # the mass has vaulted over the foot


def test_dimensionless_parameters_and_similarity(slip, energy5):
    d = dimensionless(slip, energy5)
    assert d.stiffness == pytest.approx(K * L0 / (MASS * G), rel=1e-12)  # 25.48
    assert d.energy == pytest.approx(energy5 / (MASS * G * L0), rel=1e-12)
    # a SLIP of other mass and size with the same k l0/(m g) and E/(m g l0) has the same gait
    # in units of l0
    other = slip_from_dimensionless(d.stiffness, mass=60.0, rest_length=0.9)
    e_other = d.energy * 60.0 * G * 0.9
    a = fixed_points(slip, FixedAngle(ALPHA68), energy5).fixed_points
    b = fixed_points(other, FixedAngle(ALPHA68), e_other).fixed_points
    assert len(a) == len(b) == 2
    for fa, fb in zip(a, b, strict=True):
        # 1e-9: fixed points converge to 1e-12 m, the maps agree to ~1e-11 relative
        assert fa.apex_height / L0 == pytest.approx(fb.apex_height / 0.9, abs=1e-9)
        # 1e-6: central-difference eigenvalues, good to ~1e-7
        assert float(fa.eigenvalues[0]) == pytest.approx(float(fb.eigenvalues[0]), abs=1e-6)


# =============================================================================================
# 4. Events and failures
# =============================================================================================

FAILURE_CASES = {
    # name: (stiffness N/m, policy, apex height m, apex speed m/s, simulate keywords)
    "no_touchdown": (K, FixedAngle(ALPHA68), 0.9, 5.0, {}),
    "body_hits_ground": (500.0, FixedAngle.from_degrees(80.0), 1.0, 1.0, {}),
    "velocity_reversed": (K, FixedAngle.from_degrees(60.0), 1.5, 2.0, {}),
    "no_takeoff": (K, FixedAngle(ALPHA68), 1.0, 5.0, {"max_stance_time": 0.01}),
    "no_apex": (K, FixedAngle.from_degrees(76.0), 1.0, 5.0, {}),
    "no_stance": (K, FixedAngle.from_degrees(120.0), 0.87, 5.0, {}),
    "leg_angle_out_of_range": (K, RaibertPlacement(5.0, 1.0, 0.2), 1.0, 3.0, {}),
    "integration_failed": (K, FixedAngle(ALPHA68), 1.0, 5.0, {"max_integrator_steps": 3}),
}


def test_every_failure_has_a_case():
    assert set(FAILURE_CASES) == set(FAILURES)


@pytest.mark.parametrize(
    ("name", "method"),
    [
        (n, m)
        for n in FAILURE_CASES
        for m in ("compiled", "reference")
        if (n, m) != ("integration_failed", "reference")  # the compiled integrator's budget
    ],
)
def test_each_failure_is_named_in_the_result(name, method):
    k, policy, y, v, kw = FAILURE_CASES[name]
    res = simulate(
        Slip(MASS, LinearSpring(k, L0)), policy, FlightState.apex(y, v), 3, method=method, **kw
    )
    assert res.failure is not None
    assert res.failure.kind == name
    assert res.events[-1].name == name
    assert res.failure.message == FAILURES[name]


def _check_guards(res: running.GaitResult, r0: float) -> int:
    checked = 0
    for e in res.events:
        if e.name == "apex":
            value = e.state[3]
        elif e.name == "touchdown":
            value = touchdown_guard(e.state[1], e.attack_angle, r0)
        elif e.name == "takeoff":
            value = e.polar[0] - r0
        elif e.name == "body_hits_ground":
            value = e.polar[0] * math.cos(e.polar[1])
        elif e.name == "velocity_reversed":
            value = e.state[2]
        else:
            continue
        # 1e-12 (m or m/s): event location to round-off (observed <= 2e-16); recomputed from
        # the reported state, and the stored guard value too
        assert abs(value) < 1e-12, (e.name, value)
        assert abs(e.guard) < 1e-12, (e.name, e.guard)
        checked += 1
    return checked


@pytest.mark.parametrize("method", ["compiled", "reference"])
def test_every_event_function_is_zero_at_its_event(slip, method):
    checked = 0
    for policy in POLICIES.values():
        res = simulate(slip, policy, FlightState.apex(1.0, 5.0), 4, method=method)
        checked += _check_guards(res, L0)
    for name in ("body_hits_ground", "velocity_reversed"):
        k, policy, y, v, kw = FAILURE_CASES[name]
        res = simulate(
            Slip(MASS, LinearSpring(k, L0)), policy, FlightState.apex(y, v), 2, method=method
        )
        assert res.failure.kind == name
        checked += _check_guards(res, L0)
    assert checked >= 3 * 13 + 2 * 3  # apex, touchdown, takeoff of every step, and failures


def test_takeoff_below_touchdown_height_lands_after_the_apex(slip):
    """After takeoff the leg swings to its touchdown angle, which puts the foot below the ground
    when the takeoff is lower than l0 sin(alpha) (here: the first step from an apex above the
    fixed point, an asymmetric stance).  The foot must come up out of the ground with the
    rising mass and land after the apex: no stance may start at the takeoff (the phantom stance
    of a published notebook, which loses energy)."""
    y_td = L0 * math.sin(ALPHA68)
    res = simulate(slip, FixedAngle(ALPHA68), FlightState.apex(1.0, 5.0), 1)
    to = res.events_named("takeoff")[0]
    assert to.state[1] < y_td - 0.01  # the takeoff really is lower than the touchdown height
    # now start the gait at that takeoff: the next events are apex, touchdown, takeoff
    start = FlightState(y=to.state[1], vx=to.state[2], vy=to.state[3], x=to.state[0])
    nxt = simulate(slip, FixedAngle(ALPHA68), start, 1)
    assert [e.name for e in nxt.events] == ["apex", "touchdown", "takeoff", "apex"]
    apex, td = nxt.events[0], nxt.events[1]
    assert td.time > apex.time
    assert td.state[3] < 0  # landing while falling
    assert abs(td.state[1] - y_td) < 1e-12  # at the touchdown height (round-off)
    assert nxt.stances[0].states[0, 0] == L0  # the stance starts with the spring at rest
    # no energy lost anywhere (1e-9: solver tolerance, as above)
    assert nxt.energy_error < 1e-9
    # too slow to lift the foot out of the ground: a failure, not a stance
    vy_low = 0.3 * math.sqrt(2 * G * (y_td - to.state[1]))  # apex below the touchdown height
    low = FlightState(y=to.state[1], vx=to.state[2], vy=vy_low)
    bad = simulate(slip, FixedAngle(ALPHA68), low, 1)
    assert bad.failure.kind == "no_touchdown"
    assert bad.stances == ()
    assert [e.name for e in bad.events] == ["apex", "no_touchdown"]


def test_a_start_in_the_ground_while_falling_does_not_start_a_stance(slip):
    y_td = L0 * math.sin(ALPHA68)
    res = simulate(slip, FixedAngle(ALPHA68), FlightState(y=y_td - 0.02, vx=5.0, vy=-0.5), 1)
    assert res.failure.kind == "no_touchdown"
    assert res.stances == ()


# =============================================================================================
# 5. Apex return map and fixed points
# =============================================================================================


def test_fixed_points_at_68_degrees(slip, energy5):
    search = fixed_points(slip, FixedAngle(ALPHA68), energy5)
    fps = search.fixed_points
    assert len(fps) == 2
    low, high = fps
    assert low.stable and not high.stable
    assert low.apex_height == pytest.approx(Y_STAR, abs=1e-9)  # 1e-9 m: as found above
    amap = ApexReturnMap(slip, FixedAngle(ALPHA68), energy5)
    for fp in fps:
        # a fixed point: P(y*) = y* to 1e-10 m (Newton to 1e-12 m on a map good to 1e-11 m)
        assert abs(amap(fp.apex_height) - fp.apex_height) < 1e-10
        assert fp.apex_speed == pytest.approx(float(amap.speed(fp.apex_height)), rel=1e-14)
        # the eigenvalue is P'(y*): check with a 10x larger step; 1e-5: difference of two
        # central differences (truncation ~1e-8, round-off ~1e-6 at the larger step)
        h = 1e-4
        slope = (amap(fp.apex_height + h) - amap(fp.apex_height - h)) / (2 * h)
        assert float(fp.eigenvalues[0]) == pytest.approx(slope, abs=1e-5)
    assert float(low.eigenvalues[0]) == pytest.approx(-0.1613, abs=1e-3)
    assert float(high.eigenvalues[0]) > 1


def test_two_dimensional_map_has_the_energy_eigenvalue_and_the_1d_one(slip, energy5):
    """E(P2(x)) = E(x) makes grad E a left eigenvector with eigenvalue 1; the other eigenvalue
    is the 1-D map's P'(y*) (det J = J11 - J12 g / v)."""
    fp1 = fixed_points(slip, FixedAngle(ALPHA68), energy5).stable[0]
    fp2 = fixed_point_2d(slip, FixedAngle(ALPHA68), fp1.apex_height, fp1.apex_speed)
    assert fp2.dims == 2 and fp2.residual < 1e-10
    eig = sorted(np.real(fp2.eigenvalues), key=abs)
    # 1e-6 and 1e-5: central differences on a map good to ~1e-11 with step 1e-5
    assert eig[1] == pytest.approx(1.0, abs=1e-6)
    assert eig[0] == pytest.approx(float(fp1.eigenvalues[0]), abs=1e-5)
    assert not fp2.stable  # the conservative SLIP is never asymptotically stable in 2-D
    d = fp2.to_dict()
    assert set(d) >= {"apex_height_m", "apex_speed_m_s", "eigenvalues", "stable"}


def test_the_stable_gait_attracts_nearby_apexes(slip, energy5):
    start_y = Y_STAR + 0.03
    v = float(ApexReturnMap(slip, FixedAngle(ALPHA68), energy5).speed(start_y))
    res = simulate(slip, FixedAngle(ALPHA68), FlightState.apex(start_y, v), 15)
    dev = np.abs(res.apex_heights - Y_STAR)
    # |P'| = 0.16: 15 steps shrink 3 cm to far below 1e-8 m; 1e-8 m bounds the drift of energy
    # (1e-11 per step) and the fixed point's accuracy
    assert dev[0] == pytest.approx(0.03) and dev[-1] < 1e-8


# =============================================================================================
# 6. The published behaviour of SLIP running
# =============================================================================================


def _stable_angles(slip, energy, angles_deg, rate_deg_s=0.0):
    out = []
    for a in angles_deg:
        pol = (
            FixedAngle.from_degrees(a)
            if rate_deg_s == 0
            else SwingRetraction.from_degrees(a, rate_deg_s)
        )
        if fixed_points(slip, pol, energy).stable:
            out.append(float(a))
    return out


def test_self_stable_running_at_5_m_s(slip, energy5):
    """Seyfarth et al. 2002: m = 80 kg, l0 = 1 m, k = 20 kN/m, v = 5 m/s (apex 1 m) runs
    self-stably for attack angles of roughly 67-70 deg.  Measured here: 66.3-68.8 deg."""
    stable = _stable_angles(slip, energy5, np.arange(64.0, 72.01, 0.5))
    assert stable, "no self-stable angle of attack at 5 m/s"
    assert 66.0 <= min(stable) <= 67.0 and 68.5 <= max(stable) <= 69.0  # 0.5 deg grid
    assert {67.0, 68.0} <= set(stable)


def test_stable_range_shrinks_with_speed_and_vanishes_below_a_minimum():
    """Seyfarth et al. 2002: the self-stable angle range narrows as speed drops and vanishes
    below a minimum speed.  Measured here with E = m g (1 m) + m v^2 / 2: none at 2.5 and 3.0
    m/s, a window narrower than 0.05 deg at 3.1 m/s, 1.1 deg at 4 m/s, 2.5 at 5 (README)."""
    with ProcessPoolExecutor(2) as ex:
        smap = stability_map(
            "speed",
            np.arange(60.0, 80.01, 0.5),
            [2.5, 3.0, 4.0, 5.0, 6.0],
            executor=ex,
            progress=False,
        )
    n = smap.stable.sum(axis=1)
    assert n[0] == 0 and n[1] == 0
    assert 0 < n[2] < n[3] < n[4]
    # the range moves to steeper angles as speed drops
    lo = [smap.attack_angles_deg[smap.stable[i]].min() for i in (2, 3, 4)]
    assert lo[0] > lo[1] > lo[2]


def test_no_fixed_angle_of_attack_is_stable_at_3_m_s(slip):
    """Seyfarth, Geyer and Herr 2003: at 3 m/s no fixed angle of attack gives stable running
    (k = 20 kN/m).  Every fixed point between 60 and 80 deg, on a 0.05 deg grid, has
    |P'| > 1 (smallest 1.18 near 72 deg)."""
    energy = apex_energy(Slip(MASS, LinearSpring(K, L0)), 1.0, 3.0)
    lams = []
    for a in np.arange(60.0, 80.001, 0.05):
        search = fixed_points(Slip(MASS, LinearSpring(K, L0)), FixedAngle.from_degrees(a), energy)
        lams += [abs(complex(fp.eigenvalues[0])) for fp in search.fixed_points]
    assert len(lams) > 50  # fixed points exist; they are all unstable
    assert min(lams) > 1.1


@pytest.mark.parametrize(("angle", "rate"), [(70.0, 50.0), (70.0, 100.0), (68.0, 75.0)])
def test_swing_leg_retraction_stabilizes_running_at_3_m_s(slip, angle, rate):
    """Seyfarth, Geyer and Herr 2003: retracting the leg from the apex at 50-100 deg/s makes
    running at 3 m/s self-stable."""
    policy = SwingRetraction.from_degrees(angle, rate)
    energy = apex_energy(slip, 1.0, 3.0)
    stable = fixed_points(slip, policy, energy).stable
    assert stable
    fp = stable[0]
    # and the gait really converges: 30 steps from 1 cm above the fixed point
    v = float(ApexReturnMap(slip, policy, energy).speed(fp.apex_height + 0.01))
    res = simulate(slip, policy, FlightState.apex(fp.apex_height + 0.01, v), 30)
    assert res.succeeded
    # 1e-4 m: |P'| <= 0.73 here, 0.73^30 x 1 cm = 8e-7 m, with margin
    assert abs(res.apex_heights[-1] - fp.apex_height) < 1e-4


# =============================================================================================
# 7. Maps, executors, CSV, figure
# =============================================================================================


@pytest.fixture(scope="module")
def small_map():
    with ThreadPoolExecutor(2) as ex:
        return stability_map(
            "stiffness", [60.0, 66.0, 68.0, 72.0], [10000.0, 20000.0], executor=ex, progress=False
        )


def test_stability_map_cells_and_reasons(small_map):
    assert small_map.status.shape == (2, 4)
    assert set(small_map.status.ravel()) <= {"stable", "unstable", "no_fixed_point", "error"}
    assert small_map.status[1, 2] == "stable"  # 68 deg, 20 kN/m, 5 m/s (test above)
    for i, j in np.ndindex(small_map.status.shape):
        if small_map.status[i, j] == "stable":
            assert small_map.reason[i, j] == ""
            assert abs(small_map.eigenvalue[i, j]) < 1
        else:
            assert small_map.reason[i, j]  # every non-stable cell says why
    assert small_map.stiffness[0, 0] == 10000.0 and small_map.speed[0, 0] == 5.0


def test_thread_and_process_executors_give_the_same_map(small_map):
    with ProcessPoolExecutor(2) as ex:
        again = stability_map(
            "stiffness", [60.0, 66.0, 68.0, 72.0], [10000.0, 20000.0], executor=ex, progress=True
        )
    assert np.array_equal(again.status, small_map.status)
    np.testing.assert_array_equal(again.eigenvalue, small_map.eigenvalue)  # deterministic


def test_a_failing_cell_records_why():
    cell = _stability_cell(_CellSpec(MASS, L0, G, -5.0, ALPHA68, 0.0, 5.0, 1.0, 20))
    assert cell["status"] == "error"
    assert "stiffness" in cell["reason"]


def test_stability_map_csv(small_map, tmp_path):
    path = small_map.to_csv(tmp_path / "map.csv")
    with path.open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 8
    assert list(rows[0]) == list(small_map.CSV_COLUMNS)
    r = next(r for r in rows if r["attack_angle_deg"] == "68" and r["stiffness_N_m"] == "20000")
    assert r["status"] == "stable" and r["stable"] == "True"
    assert float(r["stiffness_dimless"]) == pytest.approx(K * L0 / (MASS * G))
    assert float(r["apex_height_m"]) == pytest.approx(Y_STAR, abs=1e-9)


def test_stability_figure(small_map, tmp_path):
    from slipgait.viz.slip_maps import plot_stability_maps

    path = plot_stability_maps([small_map, small_map], tmp_path / "fig.png")
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


def test_step_map_matches_single_evaluations(slip, energy5):
    with ThreadPoolExecutor(2) as ex:
        sm = step_map([64.0, 68.0], [0.95, 1.2, 2.5], energy5, executor=ex, progress=False)
    assert sm.status[2, 0] == "above_energy_ceiling"  # 2.5 m > E / (m g) = 2.27 m
    speed = float(ApexReturnMap(slip, FixedAngle(ALPHA68), energy5).speed(1.2))
    one = apex_to_apex(slip, FixedAngle(ALPHA68), 1.2, speed)
    assert sm.status[1, 1] == "ok"
    assert sm.next_height[1, 1] == one.height  # the same compiled computation, bit for bit


def test_map_input_errors():
    with pytest.raises(ConfigError, match="over"):
        stability_map("mass", [68.0], [1.0], progress=False)
    with pytest.raises(ConfigError, match="stiffness"):
        stability_map("stiffness", [68.0], [-1.0], progress=False)
    with pytest.raises(ConfigError, match="attack_angles_deg"):
        stability_map("speed", [200.0], [5.0], progress=False)


# =============================================================================================
# 8. CLI
# =============================================================================================

FP_ARGS = [
    "slip",
    "fixed-point",
    "--mass",
    "80",
    "--rest-length",
    "1.0",
    "--stiffness",
    "20000",
    "--attack-angle-deg",
    "68",
    "--apex-height",
    "1.0",
    "--apex-speed",
    "5.0",
]


def test_cli_fixed_point_json(capsys):
    assert main([*FP_ARGS, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert isinstance(out, list) and len(out) == 2
    for fp in out:
        assert {"apex_height_m", "apex_speed_m_s", "eigenvalues", "stable"} <= set(fp)
        # same energy as the apex state (1 m, 5 m/s): 1e-9 J of 1785 J (round-off)
        e = MASS * (G * fp["apex_height_m"] + fp["apex_speed_m_s"] ** 2 / 2)
        assert e == pytest.approx(MASS * (G + 12.5), abs=1e-9)
    assert [fp["stable"] for fp in out] == [True, False]
    assert out[0]["apex_height_m"] == pytest.approx(Y_STAR, abs=1e-9)
    assert out[0]["eigenvalues"][0] == pytest.approx(-0.1613, abs=1e-3)


def test_cli_fixed_point_text_and_help(capsys):
    assert main(FP_ARGS) == 0
    out = capsys.readouterr().out
    assert "2 fixed point(s)" in out and "stable" in out
    with pytest.raises(SystemExit):
        main(["slip", "fixed-point", "--help"])
    assert "from the ground (horizontal)" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("flag", "value"),
    [("--stiffness", "-20000"), ("--attack-angle-deg", "200"), ("--apex-height", "nan")],
)
def test_cli_bad_input_exits_2_with_one_line(capsys, flag, value):
    args = [a for a in FP_ARGS]
    args[args.index(flag) + 1] = value
    assert main([*args, "--json"]) == 2
    cap = capsys.readouterr()
    assert cap.out == ""
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"slipgait: error: {flag}:")


def test_cli_map_json_writes_csv_and_figure(capsys, tmp_path):
    out_dir = tmp_path / "map"
    args = [
        "slip",
        "map",
        "--over",
        "both",
        "--attack-angles-deg",
        "66",
        "70",
        "3",
        "--stiffness-range",
        "15000",
        "20000",
        "2",
        "--speed-range",
        "4",
        "5",
        "2",
        "--workers",
        "1",
        "--no-progress",
        "--out",
        str(out_dir),
        "--json",
    ]
    assert main(args) == 0
    summary = json.loads(capsys.readouterr().out)
    assert [m["over"] for m in summary["maps"]] == ["stiffness", "speed"]
    assert summary["maps"][0]["cells"] == 6
    for key in ("csv_stiffness", "csv_speed", "figure", "summary"):
        assert (out_dir / summary["files"][key].split("/")[-1]).exists()
    assert json.loads((out_dir / "summary.json").read_text()) == summary


def test_cli_map_bad_range_exits_2(capsys, tmp_path):
    code = main(["slip", "map", "--speed-range", "5", "4", "3", "--out", str(tmp_path)])
    assert code == 2
    assert capsys.readouterr().err.startswith("slipgait: error: --speed-range:")
