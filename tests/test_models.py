"""Physics tests of the planar chain (slipgait.models.chain) and the polar maps (slipgait.geometry).

Four layers (STYLE.md sec. 7):

1. closed-form limits derived by hand (Table 1 numbers, a physical pendulum, a double pendulum);
2. invariants (SPD mass matrices, energy, CoM parabola, centroidal angular momentum, ground
   force = M (a_c + g));
3. cross-checks against independent implementations: a Lagrangian derived here with sympy from
   the link CoM positions, and MuJoCo (relative hinge angles, mapped to absolute ones);
4. kinematics against finite differences and sympy derivatives.

Tolerances are relative to the largest entry of the reference unless stated otherwise.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp
from scipy.special import ellipk

from slipgait.errors import ConfigError
from slipgait.models.chain import NEGLIGIBLE_INERTIA, Link, PlanarChain
from slipgait.models.geometry import polar_maps

G = 9.81

# Table 1 of the paper, typed in from docs/method.md sec. 5 (mass kg, length m, CoM distance m,
# inertia kg m^2), independent of PlanarChain.paper().
TABLE1 = (
    (0.2, 0.1, 0.05, NEGLIGIBLE_INERTIA),
    (0.2, 0.1, 0.05, NEGLIGIBLE_INERTIA),
    (0.5, 0.1, 0.07, 0.001),
)

RTOL_IVP = 1e-11
ATOL_IVP = 1e-13


def max_rel(actual, desired) -> float:
    """Largest entry-wise discrepancy relative to the largest entry of the reference."""
    actual = np.asarray(actual, float)
    desired = np.asarray(desired, float)
    return float(np.max(np.abs(actual - desired)) / np.max(np.abs(desired)))


def random_chain(rng: np.random.Generator, n: int) -> PlanarChain:
    links = []
    for i in range(n):
        length = rng.uniform(0.05, 0.5)
        links.append(
            Link(
                f"link{i}",
                mass=rng.uniform(0.1, 2.0),
                length=length,
                com_distance=rng.uniform(0.1, 0.9) * length,
                inertia=rng.uniform(1e-4, 1e-2),
            )
        )
    return PlanarChain(tuple(links), gravity=G)


@pytest.fixture(scope="module")
def paper() -> PlanarChain:
    return PlanarChain.paper()


@pytest.fixture(scope="module")
def chain4() -> PlanarChain:
    return random_chain(np.random.default_rng(20080101), 4)


# =============================================================================================
# 1. Closed-form limits
# =============================================================================================


def test_paper_parameters_match_table1(paper):
    got = np.column_stack((paper.m, paper.length, paper.d, paper.inertia))
    # exact: the same decimal literals parsed into doubles on both sides
    np.testing.assert_array_equal(got, np.array(TABLE1))
    assert paper.gravity == G  # exact: the same literal


def test_paper_com_upright_by_hand(paper):
    # First mass moments about each joint of everything above it, by hand from Table 1:
    # w1 = 0.2*0.05 + 0.1*(0.2 + 0.5) = 0.08, w2 = 0.2*0.05 + 0.1*0.5 = 0.06, w3 = 0.5*0.07
    w_hand = np.array([0.08, 0.06, 0.035])
    mtot = 0.9
    # 1e-15: a few roundings of decimal sums of order 0.1 in double precision
    np.testing.assert_allclose(paper.w, w_hand, rtol=0, atol=1e-15)
    # 1e-15: same reason; the CoM at q = 0 is straight above the foot at sum(w)/M = 0.194444 m
    np.testing.assert_allclose(
        paper.com(np.zeros(3)), [0.0, w_hand.sum() / mtot], rtol=0, atol=1e-15
    )
    # the same CoM from the link CoM heights 0.05, 0.15, 0.27 m; 1e-15: double rounding
    heights = np.array([0.05, 0.1 + 0.05, 0.2 + 0.07])
    masses = np.array([0.2, 0.2, 0.5])
    np.testing.assert_allclose(
        paper.com(np.zeros(3))[1], masses @ heights / mtot, rtol=0, atol=1e-15
    )


def test_paper_mass_matrix_upright_by_hand(paper):
    eps = NEGLIGIBLE_INERTIA
    # c11 = I1 + m1 d1^2 + l1^2 (m2 + m3), c22 = I2 + m2 d2^2 + l2^2 m3, c33 = I3 + m3 d3^2,
    # c12 = l1 w2, c13 = l1 w3, c23 = l2 w3 (all links vertical: D_ij = c_ij)
    c_hand = np.array(
        [
            [eps + 0.0005 + 0.007, 0.006, 0.0035],
            [0.006, eps + 0.0005 + 0.005, 0.0035],
            [0.0035, 0.0035, 0.001 + 0.00245],
        ]
    )
    # 1e-12 relative: closed forms of decimal inputs, only a few roundings apart
    assert max_rel(paper.mass_matrix(np.zeros(3)), c_hand) < 1e-12
    # all links tilted by the same angle: cos(q_i - q_j) = 1, so D is still c_ij
    assert max_rel(paper.mass_matrix(np.full(3, 0.7)), c_hand) < 1e-12  # same reason


def test_two_link_textbook_double_pendulum():
    """The (inverted) double pendulum written out by hand, Lagrange with absolute angles."""
    m1, l1, d1, i1 = 1.3, 0.4, 0.15, 0.02
    m2, l2, d2, i2 = 0.7, 0.3, 0.2, 0.01
    chain = PlanarChain((Link("a", m1, l1, d1, i1), Link("b", m2, l2, d2, i2)), gravity=G)
    rng = np.random.default_rng(2)
    for _ in range(5):
        q1, q2 = rng.uniform(-np.pi, np.pi, 2)
        u1, u2 = rng.uniform(-5, 5, 2)
        a = i1 + m1 * d1**2 + m2 * l1**2
        b = m2 * l1 * d2 * math.cos(q1 - q2)
        c = i2 + m2 * d2**2
        d_hand = np.array([[a, b], [b, c]])
        s = math.sin(q1 - q2)
        bias_hand = np.array(
            [
                m2 * l1 * d2 * s * u2**2 - G * (m1 * d1 + m2 * l1) * math.sin(q1),
                -m2 * l1 * d2 * s * u1**2 - G * m2 * d2 * math.sin(q2),
            ]
        )
        # 1e-13: both sides are closed forms evaluated in double precision
        assert max_rel(chain.mass_matrix([q1, q2]), d_hand) < 1e-13
        assert max_rel(chain.bias([q1, q2], [u1, u2]), bias_hand) < 1e-13  # same reason


def test_physical_pendulum_period_exact():
    """Hanging compound pendulum plus a decoupled rotor.

    Link 2 has its CoM on the knee (d2 = 0), so c12 = l1 w2 = 0 and G2 = 0: q2 spins freely at
    constant rate, and q1 (hanging, q1 = pi + theta) obeys c11 theta'' + g w1 sin theta = 0
    with c11 = I1 + m1 d1^2 + m2 l1^2, w1 = m1 d1 + m2 l1.  The exact period at amplitude
    theta0 is 4 K(sin^2(theta0/2)) / omega, omega = sqrt(g w1 / c11).
    """
    m1, l1, d1, i1 = 0.8, 0.5, 0.2, 0.01
    m2, i2 = 0.6, 0.003
    chain = PlanarChain((Link("rod", m1, l1, d1, i1), Link("bob", m2, 0.2, 0.0, i2)), gravity=G)
    c11 = i1 + m1 * d1**2 + m2 * l1**2
    w1 = m1 * d1 + m2 * l1
    omega = math.sqrt(G * w1 / c11)
    theta0 = 1.0
    period = 4.0 * ellipk(math.sin(theta0 / 2) ** 2) / omega
    q0 = np.array([math.pi + theta0, 0.3])
    dq0 = np.array([0.0, 2.0])

    def rhs(t, y):
        return np.concatenate((y[2:], chain.stance_acceleration(y[:2], y[2:], np.zeros(2))))

    def crossing(t, y):
        return y[0] - math.pi

    sol = solve_ivp(
        rhs,
        (0.0, 1.1 * period),
        np.concatenate((q0, dq0)),
        method="DOP853",
        rtol=1e-12,
        atol=1e-14,
        events=crossing,
    )
    t_cross = sol.t_events[0]
    assert t_cross.shape == (2,)  # theta crosses zero at T/4 and 3T/4 within 1.1 T
    # 1e-9 relative: event location with rtol 1e-12 over ~1 period, well above the error
    np.testing.assert_allclose(t_cross, [period / 4, 3 * period / 4], rtol=1e-9)
    # rotor: q2(t) = q2(0) + q2'(0) t; 1e-9 in units of rad, rtol 1e-12 times |q2| ~ 5 rad
    y_end = sol.y[:, -1]
    assert abs(y_end[1] - (q0[1] + dq0[1] * sol.t[-1])) < 1e-9
    assert abs(y_end[3] - dq0[1]) < 1e-9  # same reason


def test_centroidal_angular_momentum_rigid_rotation_by_hand(paper):
    # All links vertical and rotating together at omega (clockwise for omega > 0): the body is
    # rigid, so L_c = -(sum I_i + sum m_i (y_i - y_c)^2) omega.  Heights from Table 1.
    masses = np.array([0.2, 0.2, 0.5])
    heights = np.array([0.05, 0.15, 0.27])
    inertias = np.array([NEGLIGIBLE_INERTIA, NEGLIGIBLE_INERTIA, 0.001])
    y_c = masses @ heights / masses.sum()
    i_c = inertias.sum() + masses @ (heights - y_c) ** 2
    omega = 3.0
    expected = -i_c * omega
    got = paper.angular_momentum_about_com(np.zeros(3), np.full(3, omega))
    # 1e-13 relative: a closed form of decimal inputs in double precision
    assert abs(got - expected) < 1e-13 * abs(expected)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"mass": 0.0}, "mass"),
        ({"mass": -1.0}, "mass"),
        ({"mass": math.nan}, "mass"),
        ({"mass": math.inf}, "mass"),
        ({"mass": "1.0"}, "mass"),
        ({"length": 0.0}, "length"),
        ({"length": -0.1}, "length"),
        ({"length": math.nan}, "length"),
        ({"com_distance": -1e-9}, "com_distance"),
        ({"com_distance": 0.1 + 1e-9}, "com_distance"),
        ({"com_distance": math.nan}, "com_distance"),
        ({"inertia": -1e-9}, "inertia"),
        ({"inertia": math.nan}, "inertia"),
        ({"inertia": True}, "inertia"),
    ],
)
def test_link_validation(kwargs, field):
    params = {"name": "x", "mass": 0.2, "length": 0.1, "com_distance": 0.05, "inertia": 1e-3}
    params.update(kwargs)
    with pytest.raises(ConfigError) as info:
        Link(**params)
    assert info.value.field == field


def test_link_accepts_boundary_values():
    # com_distance at either end of the link and zero inertia are physically meaningful
    Link("a", 0.2, 0.1, 0.0, 0.0)
    Link("b", 0.2, 0.1, 0.1, 0.0)


def test_chain_validation():
    link = Link("a", 0.2, 0.1, 0.05, 1e-3)
    with pytest.raises(ConfigError) as info:
        PlanarChain((link,))
    assert info.value.field == "links"
    for g in (0.0, -9.81, math.nan):
        with pytest.raises(ConfigError) as info:
            PlanarChain((link, link), gravity=g)
        assert info.value.field == "gravity"


# =============================================================================================
# 2. Invariants
# =============================================================================================


@pytest.mark.parametrize("which", ["paper", "chain4"])
def test_mass_matrices_spd(which, request):
    chain = request.getfixturevalue(which)
    rng = np.random.default_rng(3)
    for _ in range(50):
        q = rng.uniform(-np.pi, np.pi, chain.n)
        for mm in (chain.mass_matrix(q), chain.flight_mass_matrix(q)):
            # exact: symmetry is structural (c_ij = c_ji, cos even; B and B^T from one array)
            np.testing.assert_array_equal(mm, mm.T)
            eig = np.linalg.eigvalsh(mm)
            # strictly positive, with margin: the smallest eigenvalue is bounded below by the
            # smallest link inertia (>= 1e-6 here), far above rounding (1e-16 * max eig)
            assert eig.min() > 1e-3 * NEGLIGIBLE_INERTIA


def _stance_rhs(chain):
    n = chain.n
    zero = np.zeros(n)

    def rhs(t, y):
        return np.concatenate((y[n:], chain.stance_acceleration(y[:n], y[n:], zero)))

    return rhs


def _flight_rhs(chain):
    n = chain.n

    def rhs(t, y):
        # y = (q, x_f, y_f, q', x_f', y_f'); zero torques and zero ground force
        p, dp = y[: n + 2], y[n + 2 :]
        acc = np.linalg.solve(chain.flight_mass_matrix(p[:n]), -chain.flight_bias(p[:n], dp[:n]))
        return np.concatenate((dp, acc))

    return rhs


@pytest.fixture(scope="module")
def passive_stance(paper):
    q0 = np.array([0.3, -0.5, 0.2])
    dq0 = np.array([1.0, -2.0, 0.5])
    return solve_ivp(
        _stance_rhs(paper),
        (0.0, 0.2),  # the chain falls over; rates reach ~25 rad/s by 0.2 s
        np.concatenate((q0, dq0)),
        method="DOP853",
        rtol=RTOL_IVP,
        atol=ATOL_IVP,
        dense_output=True,
    )


def test_passive_stance_conserves_energy(paper, passive_stance):
    sol = passive_stance
    assert sol.success
    n = paper.n
    energy = np.array(
        [paper.kinetic_energy(y[:n], y[n:]) + paper.potential_energy(y[:n]) for y in sol.y.T]
    )
    kinetic_max = max(paper.kinetic_energy(y[:n], y[n:]) for y in sol.y.T)
    # the chain really moves: the kinetic energy at least doubles as it falls
    assert kinetic_max > 2 * paper.kinetic_energy(sol.y[:n, 0], sol.y[n:, 0])
    drift = np.max(np.abs(energy - energy[0])) / abs(energy[0])
    # 1e-9 relative: 100 x rtol, the global error of DOP853 over a few hundred steps
    assert drift < 100 * RTOL_IVP


@pytest.fixture(scope="module")
def free_flight(paper):
    n = paper.n
    q0 = np.array([0.4, -0.6, 0.3])
    dq0 = np.array([5.0, -8.0, 3.0])
    foot0 = np.array([0.1, 0.05])
    dfoot0 = np.array([0.7, 1.5])
    y0 = np.concatenate((q0, foot0, dq0, dfoot0))
    sol = solve_ivp(
        _flight_rhs(paper),
        (0.0, 0.3),
        y0,
        method="DOP853",
        rtol=RTOL_IVP,
        atol=ATOL_IVP,
        dense_output=True,
    )
    assert sol.success
    return sol, n


def test_free_flight_conserves_energy(paper, free_flight):
    sol, n = free_flight
    energy = np.array(
        [
            paper.kinetic_energy(y[:n], y[n + 2 : 2 * n + 2], y[2 * n + 2 :])
            + paper.potential_energy(y[:n], y[n + 1])
            for y in sol.y.T
        ]
    )
    drift = np.max(np.abs(energy - energy[0])) / abs(energy[0])
    # 1e-9 relative: 100 x rtol, the global error of DOP853 over a few hundred steps
    assert drift < 100 * RTOL_IVP


def test_free_flight_com_parabola_and_centroidal_momentum(paper, free_flight):
    sol, n = free_flight
    y0 = sol.y[:, 0]
    c0 = y0[n : n + 2] + paper.com(y0[:n])
    v0 = y0[2 * n + 2 :] + paper.com_velocity(y0[:n], y0[n + 2 : 2 * n + 2])
    t = sol.t
    parabola = np.column_stack((c0[0] + v0[0] * t, c0[1] + v0[1] * t - 0.5 * G * t**2))
    com_abs = np.array([y[n : n + 2] + paper.com(y[:n]) for y in sol.y.T])
    scale = np.max(np.abs(com_abs))
    # 100 x rtol of the CoM scale: the CoM is a sum of integrated coordinates, each accurate to
    # the integrator's global error (a few x rtol relative)
    assert np.max(np.abs(com_abs - parabola)) < 100 * RTOL_IVP * max(scale, 1.0)
    # the links really move relative to each other (otherwise the momentum check is weak)
    assert np.min(np.ptp(sol.y[:n], axis=1)) > 0.3
    momentum = np.array(
        [paper.angular_momentum_about_com(y[:n], y[n + 2 : 2 * n + 2]) for y in sol.y.T]
    )
    # 100 x rtol relative: same integrator-error reason
    assert np.max(np.abs(momentum - momentum[0])) < 100 * RTOL_IVP * abs(momentum[0])


def test_passive_stance_ground_force_matches_com_acceleration(paper, passive_stance):
    sol = passive_stance
    n = paper.n
    h = 3e-4

    def com_at(t):
        return paper.com(sol.sol(t)[:n])

    worst = 0.0
    for t in np.linspace(0.01, 0.19, 10):
        y = sol.sol(t)
        q, dq = y[:n], y[n:]
        ddq = paper.stance_acceleration(q, dq, np.zeros(n))
        force = paper.ground_force(q, dq, ddq)
        # five-point second difference: truncation error h^4/90 |c^(6)|
        stencil = (-1.0, 16.0, -30.0, 16.0, -1.0)
        acc_fd = sum(a * com_at(t + k * h) for a, k in zip(stencil, range(-2, 3), strict=True))
        acc_fd = acc_fd / (12 * h * h)
        expected = paper.total_mass * (acc_fd + np.array([0.0, G]))
        worst = max(worst, float(np.max(np.abs(force - expected))))
    # 1e-7 of M g (~8.8 N): the FD truncation h^4/90 |c^(6)| is ~1e-8 m/s^2 at these rates
    # (|c^(6)| ~ 0.2 m x (25 rad/s)^6); the rest is the dense-output interpolant's error
    # (~rtol x |c|) differentiated twice, observed ~2e-8 M g.  A wrong ground force would be
    # off by O(M g).
    assert worst < 1e-7 * paper.total_mass * G


# =============================================================================================
# 3. Cross-checks against independent implementations
# =============================================================================================


def _derive_lagrangian(n: int):
    """Free-chain mass matrix and bias in p = (q, x_f, y_f), by sympy from the link CoMs.

    x_ci = x_f + sum_{j<i} l_j sin q_j + d_i sin q_i, y_ci = y_f + sum_{j<i} l_j cos q_j +
    d_i cos q_i; T = sum 1/2 m_i |v_ci|^2 + 1/2 I_i q_i'^2; V = sum m_i g y_ci.  Lagrange:
    M(p) p'' + b(p, p') = Q with M = d^2 T / dp'^2 and
    b_i = sum_k d^2 T/(dp'_i dp_k) p'_k - dT/dp_i + dV/dp_i.
    """
    q = sp.symbols(f"q0:{n}")
    dq = sp.symbols(f"dq0:{n}")
    xf, yf, dxf, dyf = sp.symbols("xf yf dxf dyf")
    m = sp.symbols(f"m0:{n}")
    ln = sp.symbols(f"l0:{n}")
    d = sp.symbols(f"d0:{n}")
    inertia = sp.symbols(f"I0:{n}")
    g = sp.Symbol("g")
    p = [*q, xf, yf]
    dp = [*dq, dxf, dyf]
    kinetic = sp.Integer(0)
    potential = sp.Integer(0)
    for i in range(n):
        x = xf + sum(ln[j] * sp.sin(q[j]) for j in range(i)) + d[i] * sp.sin(q[i])
        y = yf + sum(ln[j] * sp.cos(q[j]) for j in range(i)) + d[i] * sp.cos(q[i])
        vx = sum(sp.diff(x, pk) * vk for pk, vk in zip(p, dp, strict=True))
        vy = sum(sp.diff(y, pk) * vk for pk, vk in zip(p, dp, strict=True))
        kinetic += (m[i] * (vx**2 + vy**2) + inertia[i] * dq[i] ** 2) / 2
        potential += m[i] * g * y
    mass = sp.hessian(kinetic, dp)
    dt_dv = [sp.diff(kinetic, v) for v in dp]
    bias = [
        sum(sp.diff(dt_dv[i], p[k]) * dp[k] for k in range(n + 2))
        - sp.diff(kinetic, p[i])
        + sp.diff(potential, p[i])
        for i in range(n + 2)
    ]
    args = (p, dp, m, ln, d, inertia, g)
    return sp.lambdify(args, mass, cse=True), sp.lambdify(args, bias, cse=True)


@pytest.fixture(scope="module")
def lagrangian():
    return {n: _derive_lagrangian(n) for n in (3, 4)}


def _sympy_eval(lagr, chain, p, dp):
    mass_fn, bias_fn = lagr[chain.n]
    params = (chain.m, chain.length, chain.d, chain.inertia, chain.gravity)
    return np.array(mass_fn(p, dp, *params), float), np.array(bias_fn(p, dp, *params), float)


@pytest.mark.parametrize("which", ["paper", "chain4"])
def test_stance_dynamics_match_sympy_lagrangian(which, request, lagrangian):
    chain = request.getfixturevalue(which)
    n = chain.n
    rng = np.random.default_rng(4)
    worst_m = worst_b = 0.0
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, n)
        dq = rng.uniform(-15.0, 15.0, n)
        # foot pinned at the origin: foot coordinates and rates zero, keep the angle block
        mass, bias = _sympy_eval(lagrangian, chain, np.r_[q, 0, 0], np.r_[dq, 0, 0])
        worst_m = max(worst_m, max_rel(chain.mass_matrix(q), mass[:n, :n]))
        worst_b = max(worst_b, max_rel(chain.bias(q, dq), bias[:n]))
    # 1e-10 relative: two double-precision evaluations of the same function by different
    # formulas (observed ~1e-15)
    assert worst_m < 1e-10
    assert worst_b < 1e-10  # same reason


@pytest.mark.parametrize("which", ["paper", "chain4"])
def test_flight_dynamics_match_sympy_lagrangian(which, request, lagrangian):
    chain = request.getfixturevalue(which)
    n = chain.n
    rng = np.random.default_rng(5)
    worst_m = worst_b = 0.0
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, n)
        dq = rng.uniform(-15.0, 15.0, n)
        foot = rng.uniform(-1.0, 1.0, 2)
        dfoot = rng.uniform(-3.0, 3.0, 2)
        mass, bias = _sympy_eval(lagrangian, chain, np.r_[q, foot], np.r_[dq, dfoot])
        worst_m = max(worst_m, max_rel(chain.flight_mass_matrix(q), mass))
        worst_b = max(worst_b, max_rel(chain.flight_bias(q, dq), bias))
    # 1e-10 relative: two double-precision evaluations of the same function (observed ~1e-15)
    assert worst_m < 1e-10
    assert worst_b < 1e-10  # same reason


@pytest.mark.parametrize("which", ["paper", "chain4"])
def test_angular_momentum_matches_sympy(which, request):
    """Centroidal angular momentum from link CoM positions/velocities derived with sympy."""
    chain = request.getfixturevalue(which)
    n = chain.n
    q = sp.symbols(f"q0:{n}")
    dq = sp.symbols(f"dq0:{n}")
    pos = []
    for i in range(n):
        x = sum(chain.length[j] * sp.sin(q[j]) for j in range(i)) + chain.d[i] * sp.sin(q[i])
        y = sum(chain.length[j] * sp.cos(q[j]) for j in range(i)) + chain.d[i] * sp.cos(q[i])
        pos.append((x, y))
    mtot = sum(chain.m)
    cx = sum(chain.m[i] * pos[i][0] for i in range(n)) / mtot
    cy = sum(chain.m[i] * pos[i][1] for i in range(n)) / mtot

    def rate(expr):
        return sum(sp.diff(expr, q[k]) * dq[k] for k in range(n))

    vcx, vcy = rate(cx), rate(cy)
    # counter-clockwise positive; a link with q' > 0 spins clockwise (its top moves to +x)
    ang = sum(
        chain.m[i]
        * ((pos[i][0] - cx) * (rate(pos[i][1]) - vcy) - (pos[i][1] - cy) * (rate(pos[i][0]) - vcx))
        - chain.inertia[i] * dq[i]
        for i in range(n)
    )
    fn = sp.lambdify((q, dq), ang)
    rng = np.random.default_rng(6)
    for _ in range(10):
        qv = rng.uniform(-np.pi, np.pi, n)
        dqv = rng.uniform(-10, 10, n)
        ref = fn(qv, dqv)
        # 1e-12 relative to the rotor scale sum(c_ii)|q'|: same function, different formulas
        scale = np.trace(chain.cmat) * np.max(np.abs(dqv))
        assert abs(chain.angular_momentum_about_com(qv, dqv) - ref) < 1e-12 * scale


def _mjcf(chain: PlanarChain, free: bool) -> str:
    """Pinned (or free-floating) chain in the x-z plane, z up, hinges about +y.

    A positive rotation about +y turns +z toward +x, so a positive hinge angle tilts the link's
    distal end toward +x, as in the package.  Hinge angles are relative to the parent link.
    """
    body = ""
    for i in reversed(range(chain.n)):
        joints = '<joint type="hinge" axis="0 1 0"/>'
        if free and i == 0:
            joints = '<joint type="slide" axis="1 0 0"/><joint type="slide" axis="0 0 1"/>' + joints
        pos = "0 0 0" if i == 0 else f"0 0 {float(chain.length[i - 1])!r}"
        inertia = float(chain.inertia[i])
        body = (
            f'<body pos="{pos}">{joints}'
            f'<inertial pos="0 0 {float(chain.d[i])!r}" mass="{float(chain.m[i])!r}" '
            f'diaginertia="{inertia!r} {inertia!r} {inertia!r}"/>{body}</body>'
        )
    return (
        f'<mujoco><option gravity="0 0 {-float(chain.gravity)!r}"/>'
        f"<worldbody>{body}</worldbody></mujoco>"
    )


def _mujoco_full_mass(mujoco, model, data):
    out = np.zeros((model.nv, model.nv))
    try:
        mujoco.mj_fullM(model, data, out)  # MuJoCo >= 3.x signature (m, d, dst)
    except TypeError:
        mujoco.mj_fullM(model, out, data.qM)  # older signature (m, dst, M)
    return out


@pytest.mark.parametrize("free", [False, True], ids=["stance", "flight"])
@pytest.mark.parametrize("which", ["paper", "chain4"])
def test_dynamics_match_mujoco(which, free, request):
    mujoco = pytest.importorskip("mujoco")
    chain = request.getfixturevalue(which)
    n = chain.n
    model = mujoco.MjModel.from_xml_string(_mjcf(chain, free))
    data = mujoco.MjData(model)
    # absolute = S relative, S lower-triangular ones; MuJoCo's dofs are (x, z, rel) in flight
    s = np.tril(np.ones((n, n)))
    if free:
        p_of_mj = np.zeros((n + 2, n + 2))
        p_of_mj[:n, 2:] = s
        p_of_mj[n, 0] = p_of_mj[n + 1, 1] = 1.0
    else:
        p_of_mj = s
    assert model.nv == p_of_mj.shape[0]
    rng = np.random.default_rng(7)
    worst_m = worst_b = 0.0
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, n)
        dq = rng.uniform(-15.0, 15.0, n)
        qrel = np.r_[q[0], np.diff(q)]
        dqrel = np.r_[dq[0], np.diff(dq)]
        if free:
            data.qpos[:] = np.r_[rng.uniform(-1, 1, 2), qrel]
            data.qvel[:] = np.r_[rng.uniform(-3, 3, 2), dqrel]
            mass = chain.flight_mass_matrix(q)
            bias = chain.flight_bias(q, dq)
        else:
            data.qpos[:] = qrel
            data.qvel[:] = dqrel
            mass = chain.mass_matrix(q)
            bias = chain.bias(q, dq)
        mujoco.mj_forward(model, data)
        # p = P q_mj with P constant: M_mj = P^T M P, bias_mj = P^T bias (no P' terms)
        worst_m = max(
            worst_m, max_rel(p_of_mj.T @ mass @ p_of_mj, _mujoco_full_mass(mujoco, model, data))
        )
        worst_b = max(worst_b, max_rel(p_of_mj.T @ bias, data.qfrc_bias))
    # 1e-9 relative: two double-precision implementations (recursive vs closed form),
    # observed ~1e-15
    assert worst_m < 1e-9
    assert worst_b < 1e-9  # same reason


# =============================================================================================
# 4. Kinematics
# =============================================================================================


@pytest.mark.parametrize("which", ["paper", "chain4"])
def test_com_jacobian_central_differences(which, request):
    chain = request.getfixturevalue(which)
    n = chain.n
    rng = np.random.default_rng(8)
    h = 1e-5
    for _ in range(10):
        q = rng.uniform(-np.pi, np.pi, n)
        fd = np.column_stack(
            [(chain.com(q + h * e) - chain.com(q - h * e)) / (2 * h) for e in np.eye(n)]
        )
        # 1e-10 m/rad: truncation h^2/6 |c'''| <= h^2/6 sum(w)/M < 1e-11 plus rounding
        # eps |c| / h < 1e-11 (|c| < 1 m)
        np.testing.assert_allclose(chain.com_jacobian(q), fd, rtol=0, atol=1e-10)


@pytest.mark.parametrize("which", ["paper", "chain4"])
def test_com_drift_central_differences(which, request):
    chain = request.getfixturevalue(which)
    n = chain.n
    rng = np.random.default_rng(9)
    h = 1e-6
    for _ in range(10):
        q = rng.uniform(-np.pi, np.pi, n)
        dq = rng.uniform(-5.0, 5.0, n)
        # J' q' = d/dt (J(q(t)) q') at fixed q' = derivative of J(q + s q') q' in s at s = 0
        fd = (chain.com_jacobian(q + h * dq) @ dq - chain.com_jacobian(q - h * dq) @ dq) / (2 * h)
        got = chain.com_acceleration(q, dq, np.zeros(n))
        # 1e-8 m/s^2: truncation h^2/6 sum(w)/M |q'|^4 < 1e-9 plus rounding eps |J q'| / h
        # < 1e-9 (|J q'| < 5 m/s)
        np.testing.assert_allclose(got, fd, rtol=0, atol=1e-8)


@pytest.mark.parametrize("which", ["paper", "chain4"])
def test_joint_positions_and_link_coms(which, request):
    chain = request.getfixturevalue(which)
    rng = np.random.default_rng(10)
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, chain.n)
        foot = rng.uniform(-1, 1, 2)
        pts = chain.joint_positions(q, foot)
        assert pts.shape == (chain.n + 1, 2)
        top = foot + np.array([chain.length @ np.sin(q), chain.length @ np.cos(q)])
        # 1e-14 m: a sum of < 5 terms of size < 1 m in double precision
        np.testing.assert_allclose(pts[-1], top, rtol=0, atol=1e-14)
        np.testing.assert_allclose(pts[0], foot, rtol=0, atol=0)  # exact: foot + 0
        # every link spans its own length; 1e-14 m: same reason
        np.testing.assert_allclose(
            np.linalg.norm(np.diff(pts, axis=0), axis=1), chain.length, rtol=0, atol=1e-14
        )
        # the mass-weighted mean of the link CoMs is com(); 1e-14 m: same reason
        np.testing.assert_allclose(
            chain.m @ chain.link_coms(q) / chain.total_mass, chain.com(q), rtol=0, atol=1e-14
        )


def _polar_reference(cx_expr, cy_expr, t):
    rho = sp.sqrt(cx_expr**2 + cy_expr**2)
    psi = sp.atan2(cx_expr, cy_expr)
    exprs = [
        cx_expr,
        cy_expr,
        sp.diff(cx_expr, t),
        sp.diff(cy_expr, t),
        sp.diff(cx_expr, t, 2),
        sp.diff(cy_expr, t, 2),
        rho,
        psi,
        sp.diff(rho, t),
        sp.diff(psi, t),
        sp.diff(rho, t, 2),
        sp.diff(psi, t, 2),
    ]
    return sp.lambdify(t, exprs)


@pytest.mark.parametrize(
    "curve",
    [
        lambda t: (0.1 + 0.2 * t, 0.5 - t**2),
        lambda t: (0.2 * sp.sin(3 * t), 0.15 + 0.05 * sp.cos(2 * t)),
        lambda t: (-0.3 + 0.4 * t**3, 0.2 * sp.exp(t)),
    ],
    ids=["quadratic", "trig", "cubic-exp"],
)
def test_polar_maps_against_sympy_derivatives(curve):
    t = sp.Symbol("t")
    cx, cy = curve(t)
    ref = _polar_reference(cx, cy, t)
    for tv in np.linspace(-0.6, 0.6, 7):
        vals = [float(v) for v in ref(tv)]
        c, dc, ddc = np.array(vals[0:2]), np.array(vals[2:4]), np.array(vals[4:6])
        rho, psi, drho, dpsi, ddrho, ddpsi = vals[6:]
        lam, kappa, rho_g, psi_g, drho_g, dpsi_g = polar_maps(c, dc)
        # 1e-12: closed forms evaluated in double precision on both sides (|values| < 100)
        np.testing.assert_allclose(
            [rho_g, psi_g, drho_g, dpsi_g], [rho, psi, drho, dpsi], rtol=1e-12, atol=1e-12
        )
        # [rho'', psi''] = Lam c'' + kappa; 1e-12: same reason
        np.testing.assert_allclose(lam @ ddc + kappa, [ddrho, ddpsi], rtol=1e-12, atol=1e-12)


def test_polar_of_chain_matches_com(paper):
    rng = np.random.default_rng(11)
    for _ in range(5):
        q = rng.uniform(-1, 1, 3)
        dq = rng.uniform(-5, 5, 3)
        c = paper.com(q)
        v = paper.com_velocity(q, dq)
        rho, psi, drho, dpsi = paper.polar(q, dq)
        # 1e-14: the definitions rho = |c|, psi = atan2(c_x, c_y) in double precision
        assert abs(rho - math.hypot(*c)) < 1e-14
        assert abs(psi - math.atan2(c[0], c[1])) < 1e-14  # same reason
        # rates: rho' = (c.v)/rho and rho psi' = (v . e_psi), e_psi = (cos psi, -sin psi)
        assert abs(drho - c @ v / rho) < 1e-13  # 1e-13: |v| ~ 1 m/s, a few roundings
        assert abs(rho * dpsi - (v[0] * math.cos(psi) - v[1] * math.sin(psi))) < 1e-13  # same
