"""Physics tests of the SLIP template (slipgait.slip.model) and the flight plan (control/flight).

Layers (STYLE.md sec. 7): closed-form limits (gravity-free and vertical bounces are harmonic
oscillators; the ballistic flight time solves its quadratic), invariants (energy, angular
momentum of the central-force problem), cross-checks against independent implementations
(Newton's law in Cartesian coordinates, scipy's CubicHermiteSpline), and event/validation
behaviour.  Tolerances are stated per assertion, with a reason.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicHermiteSpline

from slipgait.control.flight import CubicProfile, FlightDynamics, ballistic_flight_time
from slipgait.errors import ConfigError
from slipgait.models.chain import PlanarChain
from slipgait.slip.model import (
    LinearSpring,
    Slip,
    cartesian_to_polar,
    polar_to_cartesian,
    stance_acceleration,
)

G = 9.81
MASS = 0.9  # kg, total biped mass of Table 1
REST = 0.19  # m, about rho at touchdown for the paper's biped
K_PER_M = 3000.0  # N/(kg m), the paper's k/m
OMEGA = math.sqrt(K_PER_M)  # rad/s, natural frequency sqrt(k/m) of the leg spring

RTOL = 1e-11
ATOL = 1e-13


def integrate(fun, t_end, y0, **kw):
    return solve_ivp(
        fun, (0.0, t_end), np.asarray(y0, float), method="DOP853", rtol=RTOL, atol=ATOL, **kw
    )


@pytest.fixture(scope="module")
def slip() -> Slip:
    return Slip.linear(MASS, REST, K_PER_M)


@pytest.fixture(scope="module")
def slip_free() -> Slip:
    return Slip.linear(MASS, REST, K_PER_M, gravity=0.0)


def cartesian_newton_rhs(mass, stiffness, rest, gravity):
    """m a = k (r0 - r) e_r + m g, written in Cartesian coordinates of the mass."""

    def rhs(t, y):
        x, z = y[:2]
        r = math.hypot(x, z)
        f = stiffness * (rest - r)
        return np.array([y[2], y[3], f * x / r / mass, f * z / r / mass - gravity])

    return rhs


def takeoff(slip_model):
    def event(t, s):
        return s[0] - slip_model.rest_length

    event.terminal = True
    event.direction = 1.0  # outward only: at touchdown r = r0 but r' < 0
    return event


# =============================================================================================
# 1. Energy
# =============================================================================================


@pytest.mark.parametrize(
    "state0",
    [(REST, -0.25, -0.4, 1.8), (REST, 0.1, -0.9, -0.6), (0.8 * REST, 0.0, 0.0, 3.0)],
    ids=["forward", "backward", "compressed"],
)
def test_stance_conserves_energy(slip, state0):
    sol = integrate(slip.rhs, 0.2, state0, events=takeoff(slip))
    assert sol.success
    assert sol.status == 1  # ended by the takeoff event, not by the time limit
    energy = np.array([slip.energy(s) for s in sol.y.T])
    spring_peak = max(slip.spring.potential(s[0]) for s in sol.y.T)
    # the spring really stores energy (not a trivial sweep)
    assert spring_peak > 1e-3 * abs(energy[0])
    # 10 x rtol relative: DOP853's global error over one stance (10-20 steps) stays within a
    # few rtol; observed below 1 x rtol
    assert np.max(np.abs(energy - energy[0])) < 10 * RTOL * abs(energy[0])


def test_takeoff_event_is_at_rest_length_moving_outward(slip):
    sol = integrate(slip.rhs, 0.2, (REST, -0.25, -0.4, 1.8), events=takeoff(slip))
    s_to = sol.y_events[0][0]
    # event function zero at the event: 1e-12 m, root finding to ~rtol x r0
    assert abs(s_to[0] - REST) < 1e-12
    assert s_to[2] > 0  # leaving: r' > 0
    # the leg force vanishes at rest length; 1e-9 N: k (~2700 N/m) x 1e-12 m, with margin
    np.testing.assert_allclose(slip.leg_force(s_to), 0.0, rtol=0, atol=1e-9)
    # energy balance with the spring relaxed at both ends: v_to^2 = v_td^2 + 2 g (y_td - y_to);
    # 1e-10 m^2/s^2: 10 x rtol of the ~0.5 m^2/s^2 scale (observed ~1e-13)
    v_td2 = 0.4**2 + (REST * 1.8) ** 2
    v_to2 = s_to[2] ** 2 + (s_to[0] * s_to[3]) ** 2
    h_drop = REST * (math.cos(-0.25) - math.cos(s_to[1]))
    assert abs(v_to2 - (v_td2 + 2 * G * h_drop)) < 1e-10


# =============================================================================================
# 2. Closed-form limits: harmonic oscillators
# =============================================================================================


def test_gravity_free_radial_bounce_is_harmonic(slip_free):
    speed = 0.5  # m/s, inward at touchdown
    amplitude = speed / OMEGA
    t_end = 2 * (2 * math.pi / OMEGA)  # two full periods (the leg stretches past r0 too)
    t_eval = np.linspace(0.0, t_end, 41)
    sol = integrate(slip_free.rhs, t_end, (REST, 0.0, -speed, 0.0), t_eval=t_eval)
    assert sol.success
    expected = REST - amplitude * np.sin(OMEGA * sol.t)
    # 1e-9 m (~1e-7 of the 9 mm amplitude): closed form vs DOP853 at rtol 1e-11 over two
    # periods, far above the integrator error
    np.testing.assert_allclose(sol.y[0], expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(sol.y[2], -speed * np.cos(OMEGA * sol.t), rtol=0, atol=1e-9 * OMEGA)
    # phi' = 0 and no gravity: the angle stays exactly 0 (every term of phi'' is a product
    # with sin(0) or phi' = 0)
    assert np.all(sol.y[1] == 0.0)
    assert np.all(sol.y[3] == 0.0)


def test_vertical_bounce_with_gravity_closed_form(slip):
    """phi = phi' = 0: r'' = -g - w^2 (r - r0) with w = sqrt(k/m).

    r(t) = r0 - g/w^2 (1 - cos w t) - (v/w) sin w t; takeoff when r = r0 again, with r' = v.
    """
    speed = 0.6
    sol = integrate(slip.rhs, 0.2, (REST, 0.0, -speed, 0.0), events=takeoff(slip))
    assert sol.status == 1
    s = G / OMEGA**2
    expected = REST - s * (1 - np.cos(OMEGA * sol.t)) - speed / OMEGA * np.sin(OMEGA * sol.t)
    # 1e-9 m: closed form vs DOP853 at rtol 1e-11 over one stance
    np.testing.assert_allclose(sol.y[0], expected, rtol=0, atol=1e-9)
    # stance time: r = r0 again when s (1 - cos) + (v/w) sin = 0, i.e. tan(w t / 2) = -v/(w s)
    t_stance = (math.pi + 2 * math.atan(s * OMEGA / speed)) / OMEGA
    # 1e-10 s: event location at rtol 1e-11 on a ~0.06 s stance
    assert abs(sol.t_events[0][0] - t_stance) < 1e-10
    # symmetric: the takeoff speed equals the touchdown speed; 1e-9 m/s: same reason
    assert abs(sol.y_events[0][0][2] - speed) < 1e-9


def test_gravity_free_central_force_conserves_angular_momentum(slip_free):
    state0 = (REST, 0.2, -0.3, 4.0)
    sol = integrate(slip_free.rhs, 0.15, state0, dense_output=True)
    assert sol.success
    momentum = MASS * sol.y[0] ** 2 * sol.y[3]
    # the leg really sweeps and compresses (otherwise the check is weak)
    assert np.ptp(sol.y[1]) > 0.3
    assert np.ptp(sol.y[0]) > 0.01
    # 10 x rtol relative: integrator global error of a smooth 0.15 s solution
    assert np.max(np.abs(momentum - momentum[0])) < 10 * RTOL * abs(momentum[0])
    energy = np.array([slip_free.energy(s) for s in sol.y.T])
    assert np.max(np.abs(energy - energy[0])) < 10 * RTOL * abs(energy[0])  # same reason


@pytest.mark.parametrize("gravity", [0.0, G])
def test_stance_trajectory_matches_cartesian_newton(gravity):
    """Whole stance against an independent Cartesian integration of m a = F_leg + m g."""
    model = Slip.linear(MASS, REST, K_PER_M, gravity=gravity)
    state0 = np.array([REST, -0.3, -0.5, 2.0])
    t_end = 0.06
    t_eval = np.linspace(0.0, t_end, 13)
    polar = integrate(model.rhs, t_end, state0, t_eval=t_eval)
    cart = integrate(
        cartesian_newton_rhs(MASS, K_PER_M * MASS, REST, gravity),
        t_end,
        polar_to_cartesian(state0),
        t_eval=t_eval,
    )
    assert polar.success and cart.success
    mapped = np.array([polar_to_cartesian(s) for s in polar.y.T]).T
    # 1e-10 of the state scale (0.2 m, ~1 m/s): two integrations at rtol 1e-11 in different
    # coordinates, each accurate to a few rtol
    np.testing.assert_allclose(mapped[:2], cart.y[:2], rtol=0, atol=1e-10)
    np.testing.assert_allclose(mapped[2:], cart.y[2:], rtol=0, atol=1e-9)  # same, x OMEGA/10


# =============================================================================================
# 3. Kinematics, forces, accelerations
# =============================================================================================


def test_polar_cartesian_round_trip():
    rng = np.random.default_rng(1)
    for _ in range(50):
        state = np.array(
            [rng.uniform(0.05, 1.0), rng.uniform(-3.0, 3.0), rng.normal(), 5 * rng.normal()]
        )
        cart = polar_to_cartesian(state)
        # position is r (sin phi, cos phi); 1e-15 m: one product in double precision
        np.testing.assert_allclose(
            cart[:2], state[0] * np.array([math.sin(state[1]), math.cos(state[1])]), atol=1e-15
        )
        # 1e-13: atan2/hypot and the rate formulas, a few roundings of O(1) numbers
        np.testing.assert_allclose(cartesian_to_polar(cart), state, rtol=0, atol=1e-13)
        back = polar_to_cartesian(cartesian_to_polar(cart))
        np.testing.assert_allclose(back, cart, rtol=0, atol=1e-13)  # same reason


def test_polar_velocity_is_time_derivative_of_position():
    # x(t) = r(t) sin phi(t) along r = r0 + a t, phi = b t + c; central differences
    r0, a, b, c = 0.2, -0.7, 3.0, -0.4
    h = 1e-6

    def pos(t):
        return (r0 + a * t) * np.array([math.sin(b * t + c), math.cos(b * t + c)])

    fd = (pos(h) - pos(-h)) / (2 * h)
    # 1e-9 m/s: truncation h^2/6 |x'''| ~ 1e-12 (|x'''| < 10) plus rounding eps |x| / h ~ 4e-11
    np.testing.assert_allclose(polar_to_cartesian(np.array([r0, c, a, b]))[2:], fd, atol=1e-9)


def test_leg_force_is_hooke_along_the_leg(slip):
    k = K_PER_M * MASS
    for r, phi in [(0.17, -0.3), (0.19, 0.0), (0.2, 0.4), (0.15, 1.2)]:
        force = slip.leg_force(np.array([r, phi, 0.3, -1.0]))
        expected = k * (REST - r) * np.array([math.sin(phi), math.cos(phi)])
        # 1e-12 N: a product of three numbers in double precision (|F| < 110 N)
        np.testing.assert_allclose(force, expected, rtol=0, atol=1e-12)
        # compressed leg pushes the mass away from the foot (the ground pushes the foot down)
        if r < REST:
            assert force @ np.array([math.sin(phi), math.cos(phi)]) > 0


@pytest.mark.parametrize("gravity", [0.0, G])
def test_stance_acceleration_matches_cartesian_newton(gravity):
    model = Slip.linear(MASS, REST, K_PER_M, gravity=gravity)
    rng = np.random.default_rng(2)
    for _ in range(30):
        r, phi, dr, dphi = (
            rng.uniform(0.1, 0.25),
            rng.uniform(-1.2, 1.2),
            rng.uniform(-2, 2),
            rng.uniform(-8, 8),
        )
        e_r = np.array([math.sin(phi), math.cos(phi)])
        e_phi = np.array([math.cos(phi), -math.sin(phi)])  # direction of increasing phi
        accel = K_PER_M * (REST - r) * e_r + np.array([0.0, -gravity])  # F/m + g
        # a = (r'' - r phi'^2) e_r + (r phi'' + 2 r' phi') e_phi
        ddr = accel @ e_r + r * dphi**2
        ddphi = (accel @ e_phi - 2 * dr * dphi) / r
        got = stance_acceleration(model, r, phi, dr, dphi)
        # 1e-12 relative to the acceleration scale (k/m r0 ~ 570 m/s^2): double-precision
        # evaluation of two algebraically equal expressions
        scale = K_PER_M * REST
        assert abs(got[0] - ddr) < 1e-12 * scale
        assert abs(got[1] - ddphi) < 1e-12 * scale / r
        # the Cartesian acceleration of the mass from (r'', phi'') is F/m + g; same reason
        a_back = (got[0] - r * dphi**2) * e_r + (r * got[1] + 2 * dr * dphi) * e_phi
        np.testing.assert_allclose(a_back, accel, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(
            model.acceleration(np.array([r, phi, dr, dphi])), got, rtol=0, atol=0
        )  # exact: the same function


# =============================================================================================
# 4. Validation
# =============================================================================================


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"stiffness": 0.0}, "stiffness"),
        ({"stiffness": -1.0}, "stiffness"),
        ({"stiffness": math.nan}, "stiffness"),
        ({"stiffness": math.inf}, "stiffness"),
        ({"stiffness": "1"}, "stiffness"),
        ({"rest_length": 0.0}, "rest_length"),
        ({"rest_length": -0.19}, "rest_length"),
        ({"rest_length": math.nan}, "rest_length"),
    ],
)
def test_linear_spring_validation(kwargs, field):
    params = {"stiffness": 2700.0, "rest_length": 0.19}
    params.update(kwargs)
    with pytest.raises(ConfigError) as info:
        LinearSpring(**params)
    assert info.value.field == field


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"mass": 0.0}, "mass"),
        ({"mass": -1.0}, "mass"),
        ({"mass": math.nan}, "mass"),
        ({"gravity": -9.81}, "gravity"),
        ({"gravity": math.nan}, "gravity"),
    ],
)
def test_slip_validation(kwargs, field):
    params = {"mass": MASS, "spring": LinearSpring(K_PER_M * MASS, REST), "gravity": G}
    params.update(kwargs)
    with pytest.raises(ConfigError) as info:
        Slip(**params)
    assert info.value.field == field


def test_slip_linear_stiffness_is_per_mass():
    model = Slip.linear(2.0, 0.3, 1500.0)
    # 0: exact product 2 x 1500
    assert model.spring.stiffness == 3000.0
    assert model.rest_length == 0.3


# =============================================================================================
# 5. Flight plan (control/flight.py)
# =============================================================================================


@pytest.mark.parametrize("duration", [0.05, 1.0])
def test_cubic_hermite_matches_scipy(duration):
    q0 = np.array([0.6, -0.3])
    dq0 = np.array([4.0, -12.0])
    q1 = np.array([0.31, -0.52])
    dq1 = np.array([-2.0, 0.5])
    profile = CubicProfile.hermite(q0, dq0, q1, dq1, duration)
    ref = CubicHermiteSpline([0.0, duration], np.vstack((q0, q1)), np.vstack((dq0, dq1)))
    # includes a point past T_f (the plan extends the same cubic)
    for tau in np.linspace(0.0, 1.1 * duration, 12):
        got = profile.evaluate(tau)
        for order in range(3):
            expected = ref(tau, nu=order)
            scale = max(np.max(np.abs(ref(np.linspace(0, duration, 5), nu=order))), 1.0)
            # 1e-12 relative to the derivative's scale: two evaluations of the same cubic
            np.testing.assert_allclose(got[order], expected, rtol=0, atol=1e-12 * scale)


def test_cubic_hermite_boundary_conditions_exact_enough():
    q0, dq0, q1, dq1 = np.array([0.2]), np.array([3.0]), np.array([-0.4]), np.array([1.0])
    profile = CubicProfile.hermite(q0, dq0, q1, dq1, 0.08)
    q, dq, _ = profile.evaluate(0.0)
    np.testing.assert_array_equal(q, q0)  # exact: the constant coefficient is q0
    np.testing.assert_array_equal(dq, dq0)  # exact: the linear coefficient is dq0
    q, dq, _ = profile.evaluate(0.08)
    # 1e-13: cancellation in a0 + a1 T + a2 T^2 + a3 T^3 with terms up to ~1 rad
    np.testing.assert_allclose(q, q1, rtol=0, atol=1e-13)
    np.testing.assert_allclose(dq, dq1, rtol=0, atol=1e-12)  # terms up to ~10 rad/s


@pytest.mark.parametrize("duration", [0.0, -0.1, math.nan, math.inf])
def test_cubic_hermite_rejects_bad_duration(duration):
    with pytest.raises(ConfigError) as info:
        CubicProfile.hermite([0.0], [0.0], [1.0], [0.0], duration)
    assert info.value.field == "duration"


@pytest.mark.parametrize(
    ("y0", "v0", "h"),
    [
        (0.25, 0.8, 0.19),  # rising takeoff, lands lower
        (0.25, -0.3, 0.19),  # already falling
        (0.19, 0.5, 0.19),  # same height: t = 2 v0 / g
        (0.18, 0.9, 0.19),  # lands higher than it took off, still reachable
        (0.3, 0.0, 0.1),  # dropped: t = sqrt(2 (y0 - h) / g)
    ],
)
def test_ballistic_flight_time_solves_the_quadratic(y0, v0, h):
    t = ballistic_flight_time(y0, v0, h, G)
    assert t > 0
    residual = y0 + v0 * t - 0.5 * G * t * t - h
    # 1e-14 m: the quadratic's terms are < 1 m, a few roundings
    assert abs(residual) < 1e-14
    # the larger root: the CoM is coming down (or at the apex) when it reaches h
    assert v0 - G * t <= 1e-14  # 1e-14 m/s: rounding of v0 - g t at the apex case
    if y0 == h:
        assert abs(t - 2 * v0 / G) < 1e-15  # 1e-15 s: closed form, one rounding
    if v0 == 0.0:
        assert abs(t - math.sqrt(2 * (y0 - h) / G)) < 1e-15  # same reason


@pytest.mark.parametrize(
    ("y0", "v0", "h"),
    [
        (0.15, 0.5, 0.19),  # apex 0.1627 m < 0.19 m
        (0.15, 0.0, 0.19),  # below and at rest
        (0.15, -1.0, 0.19),  # below and falling
    ],
)
def test_ballistic_flight_time_unreachable_is_nan(y0, v0, h):
    assert math.isnan(ballistic_flight_time(y0, v0, h, G))


def test_flight_dynamics_is_a_free_body_with_internal_torques():
    """Prescribed shank/thigh, free torso and foot: only internal torques act, so the CoM is a
    parabola and the centroidal angular momentum is constant; the solved accelerations satisfy
    the full flight equation M p'' + h = B u."""
    chain = PlanarChain.paper()
    n = chain.n
    t_f = 0.08
    profile = CubicProfile.hermite([0.3, -0.4], [2.0, -5.0], [0.1, -0.6], [-1.0, 1.0], t_f)
    flight = FlightDynamics(chain, profile)
    y0 = np.array([0.35, 1.0, 0.05, 0.0, 0.3, 0.9])  # q3, q3', x_f, y_f, x_f', y_f'
    sol = integrate(flight.rhs, t_f, y0, dense_output=True)
    assert sol.success
    b = np.zeros((n + 2, n - 1))
    b[:n] = chain.actuation
    com0 = vel0 = None
    moms, coms, times = [], [], []
    for tau in np.linspace(0.0, t_f, 9):
        y = sol.sol(tau)
        q, dq, ddq, af, u = flight.solve(tau, y)
        qp, dqp, ddqp = profile.evaluate(tau)
        # prescribed joints follow the cubic; exact: copied from the profile
        np.testing.assert_array_equal(q[: n - 1], qp)
        np.testing.assert_array_equal(ddq[: n - 1], ddqp)
        lhs = chain.flight_mass_matrix(q) @ np.r_[ddq, af] + chain.flight_bias(q, dq)
        # 1e-12 relative to |B u|: residual of one well-conditioned 5x5 solve
        np.testing.assert_allclose(lhs, b @ u, rtol=0, atol=1e-12 * max(np.abs(b @ u).max(), 1))
        c = y[2:4] + chain.com(q)
        v = y[4:6] + chain.com_velocity(q, dq)
        if com0 is None:
            com0, vel0 = c, v
        coms.append(c)
        times.append(tau)
        moms.append(chain.angular_momentum_about_com(q, dq))
    times = np.array(times)
    parabola = np.column_stack(
        (com0[0] + vel0[0] * times, com0[1] + vel0[1] * times - 0.5 * G * times**2)
    )
    # 1e-10 m: integrator error at rtol 1e-11 on states of order 1 (a few x rtol, with margin)
    np.testing.assert_allclose(np.array(coms), parabola, rtol=0, atol=1e-10)
    moms = np.array(moms)
    # the torques are real (not a trivially passive flight)
    assert abs(u).max() > 1e-3
    # 1e-9 relative: same integrator-error reason (momentum ~1e-2 kg m^2/s, rates ~10 rad/s)
    assert np.max(np.abs(moms - moms[0])) < 1e-9 * max(abs(moms[0]), 1e-3)
