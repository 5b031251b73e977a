"""Kajita's running pattern (slipgait.baselines.kajita) and `slipgait compare` (issue 5).

The SLIP method's periodic gait is given as a precomputed gait.json (the default gait of
`slipgait hop`, README "Periodic gaits"), so no test pays for the 10 s gait solve.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from slipgait.analysis.trajectory import trajectory_columns
from slipgait.baselines.kajita import (
    KajitaDesign,
    VerticalForceProfile,
    design_stance,
    joint_torques_from_generalized,
    kajita_hop,
    solve_horizontal_bvp,
    stance_accelerations,
    stance_inverse_kinematics,
    stance_rates,
)
from slipgait.cli import main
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
OUTPUT_FILES = (
    "comparison.json",
    "comparison.md",
    "kajita_trajectory.csv",
    "trajectory.csv",
    "figures/fig09_com_trajectory.png",
    "figures/fig10_joint_angles.png",
    "figures/fig11_torques.png",
    "figures/compare_ground_forces.png",
)


@pytest.fixture(scope="module")
def problem():
    return replace(default_config().problem, touchdown=TD, flight_time=None)


@pytest.fixture(scope="module")
def chain(problem):
    return problem.chain


@pytest.fixture(scope="module")
def khop(problem):
    return kajita_hop(problem)


@pytest.fixture(scope="module")
def gait_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("gait") / "gait.json"
    path.write_text(json.dumps(GAIT))
    return path


@pytest.fixture(scope="module")
def compare_run(tmp_path_factory, gait_file):
    out = tmp_path_factory.mktemp("compare") / "cmp"
    assert main(["compare", "--gait", str(gait_file), "--out", str(out), "--repeats", "1"]) == 0
    return out


def read_csv(path):
    with path.open() as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    cols = {k: [r[i] for r in rows[1:]] for i, k in enumerate(header)}
    return header, cols


def numeric(cols, key, rows):
    return np.array([float(v) for v in np.asarray(cols[key])[rows]])


# --------------------------------------------------------------------------------------------
# Step 2: the vertical force profile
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
    # y' and y'' are the derivatives of y and y' (central differences, h = 1e-6 s: the
    # truncation error h^2 |y'''| / 6 is ~1e-10 m/s)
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


# --------------------------------------------------------------------------------------------
# Step 3: the boundary value problem
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("floor", [0.0, 0.3])
def test_bvp_boundary_conditions_hold(chain, floor):
    c0, v0 = chain.com(TD.q), chain.com_velocity(TD.q, TD.dq)
    hz = solve_horizontal_bvp(chain.total_mass, chain.gravity, c0, v0, floor, tol=1e-10)
    assert hz.raw.status == 0
    res = hz.boundary_residual()
    # imposed: x(0) = x0, x'(0) = x0', x(T) = -x0, to bc_tol = 1e-10 (m, m/s)
    assert np.all(np.abs(res[:3]) <= 1e-10)
    # implied by the time-symmetric force: x'(T) = x'(0), to the collocation accuracy (the
    # spline's relative residual is below tol = 1e-10; 1e-8 m/s leaves a factor 100 on 0.1 m/s)
    assert abs(res[3]) <= 1e-8
    assert np.max(hz.raw.rms_residuals) <= 1e-10
    # independent check: integrate x'' = F_y x / (M y) as an initial value problem from
    # (x0, x0') over the solved T (rtol 1e-12): it reaches -x0 and x0' to 1e-11 (m, m/s; the
    # IVP's own error is ~1e-14 on these 4 mm and 0.1 m/s, the BVP's ~1e-10 relative)
    v = hz.vertical

    def rhs(t, y):
        return [y[1], v.force(t) * y[0] / (v.mass * v.height(t))]

    ivp = solve_ivp(rhs, (0.0, hz.duration), [c0[0], v0[0]], rtol=1e-12, atol=1e-14)
    assert ivp.y[0, -1] == pytest.approx(-c0[0], abs=1e-11)
    assert ivp.y[1, -1] == pytest.approx(v0[0], abs=1e-11)
    # the spline agrees with the IVP solution inside the interval
    t = np.linspace(0.0, hz.duration, 9)
    dense = solve_ivp(rhs, (0.0, hz.duration), [c0[0], v0[0]], rtol=1e-12, atol=1e-14, t_eval=t)
    x, _ = hz.state(t)
    assert np.allclose(x, dense.y[0], atol=1e-11)


def test_bvp_rejects_a_touchdown_that_cannot_start_a_symmetric_stance(chain):
    with pytest.raises(ConfigError, match="toward the point above the foot"):
        solve_horizontal_bvp(chain.total_mass, chain.gravity, [0.01, 0.18], [0.1, -0.5])
    with pytest.raises(ConfigError, match="move down"):
        solve_horizontal_bvp(chain.total_mass, chain.gravity, [-0.01, 0.18], [0.1, 0.5])


# --------------------------------------------------------------------------------------------
# Step 4: inverse kinematics
# --------------------------------------------------------------------------------------------


def test_ik_round_trip_gives_the_designed_com_back(khop, chain):
    st = khop.stance
    t = np.linspace(0.0, st.duration, 201)
    c, dc, ddc = st.com_motion(t)
    s = st.evaluate(t)
    com_fk = np.array([chain.com(q) for q in s.q])
    # closed-form IK (atan2/arccos, knee bent ~0.8 rad, far from arccos' ill-conditioned ends):
    # round-off only, ~1e-17 m on a 0.18 m CoM height
    assert np.max(np.abs(com_fk - c)) <= 1e-12
    # the torso follows its prescribed cubic exactly
    qu, _, _ = st.upper_motion(t)
    assert np.max(np.abs(s.q[:, 2] - qu[:, 0])) == 0.0
    # differentiated IK: J q' = c' and J q'' + J' q' = c'' (linear solves, round-off)
    vel = np.array([chain.com_velocity(q, dq) for q, dq in zip(s.q, s.dq, strict=True)])
    acc = np.array(
        [chain.com_acceleration(q, dq, a) for q, dq, a in zip(s.q, s.dq, s.ddq, strict=True)]
    )
    assert np.max(np.abs(vel - dc)) <= 1e-12
    assert np.max(np.abs(acc - ddc)) <= 1e-9  # |c''| ~ 40 m/s^2
    # the rates and accelerations are the derivatives of the IK angles and rates (central
    # differences, h = 1e-6 s: truncation h^2 |q'''| / 6 ~ 1e-8 rad/s, round-off 1e-16 / h ~
    # 1e-10; for q'' (|q''| ~ 700 rad/s^2) the spline's x' against the ODE's x'' adds the
    # collocation error, ~1e-7 rad/s^2 measured)
    h = 1e-6
    tm = t[1:-1]
    sp, sm = st.evaluate(tm + h), st.evaluate(tm - h)
    assert np.max(np.abs((sp.q - sm.q) / (2 * h) - s.dq[1:-1])) <= 1e-7
    assert np.max(np.abs((sp.dq - sm.dq) / (2 * h) - s.ddq[1:-1])) <= 1e-5
    # the stance starts in the touchdown state itself (same touchdown for both methods)
    assert np.max(np.abs(s.q[0] - TD.q)) <= 1e-12
    assert np.max(np.abs(s.dq[0] - TD.dq)) <= 1e-9
    # the knee stays bent the same way
    assert np.all(s.q[:, 0] - s.q[:, 1] > 0)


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
    dq_true = rng.normal(0.0, 5.0, (50, 4))
    dc = np.array([chain.com_velocity(a, b) for a, b in zip(q_true, dq_true, strict=True)])
    assert np.max(np.abs(stance_rates(chain, q, dc, dq_true[:, 2:]) - dq_true)) <= 1e-10
    ddq_true = rng.normal(0.0, 100.0, (50, 4))
    ddc = np.array(
        [chain.com_acceleration(a, b, d) for a, b, d in zip(q_true, dq_true, ddq_true, strict=True)]
    )
    ddq = stance_accelerations(chain, q, dq_true, ddc, ddq_true[:, 2:])
    assert np.max(np.abs(ddq - ddq_true)) <= 1e-8  # ~1e-13 relative to 100 rad/s^2


def test_ik_reports_an_unreachable_com(chain):
    with pytest.raises(SimulationFailure, match="out of reach"):
        stance_inverse_kinematics(chain, [0.0, 0.5], [0.0], branch=1.0)


# --------------------------------------------------------------------------------------------
# Step 5: inverse dynamics, ankle torque; the inverted-pendulum condition
# --------------------------------------------------------------------------------------------


def test_joint_torques_invert_the_actuation_map(chain):
    rng = np.random.default_rng(1)
    gen = rng.normal(size=(20, 3))
    tau = joint_torques_from_generalized(gen)  # (ankle, knee, hip)
    rebuilt = tau[:, 1:] @ chain.actuation.T + np.outer(tau[:, 0], [1.0, 0.0, 0.0])
    assert np.allclose(rebuilt, gen, atol=1e-14)


def test_inverse_dynamics_from_the_written_csv(compare_run, chain):
    header, cols = read_csv(compare_run / "kajita_trajectory.csv")
    assert header == trajectory_columns(chain) + ["tau_ankle"]
    rows = np.asarray(cols["phase"]) == "stance"
    q = np.column_stack([numeric(cols, f"theta{i}", rows) for i in (1, 2, 3)])
    dq = np.column_stack([numeric(cols, f"dtheta{i}", rows) for i in (1, 2, 3)])
    ddq = np.column_stack([numeric(cols, f"ddtheta{i}", rows) for i in (1, 2, 3)])
    ta, tk, th = (numeric(cols, f"tau_{k}", rows) for k in ("ankle", "knee", "hip"))
    expected = np.column_stack((ta - tk, tk - th, th))
    got = np.array(
        [chain.mass_matrix(a) @ c + chain.bias(a, b) for a, b, c in zip(q, dq, ddq, strict=True)]
    )
    # the CSV keeps 15 significant digits: |q''| <= 300 rad/s^2 times D ~ 0.02 kg m^2 gives
    # ~1e-13 N m of rounding; 1e-9 N m is solver accuracy with a wide margin
    assert np.max(np.abs(got - expected)) <= 1e-9
    # the paper's finding: Kajita's pattern needs an ankle torque
    assert np.max(np.abs(ta)) > 0.1


def test_ground_force_is_along_the_leg(compare_run, chain, khop):
    _, cols = read_csv(compare_run / "kajita_trajectory.csv")
    rows = np.asarray(cols["phase"]) == "stance"
    q = np.column_stack([numeric(cols, f"theta{i}", rows) for i in (1, 2, 3)])
    dq = np.column_stack([numeric(cols, f"dtheta{i}", rows) for i in (1, 2, 3)])
    ddq = np.column_stack([numeric(cols, f"ddtheta{i}", rows) for i in (1, 2, 3)])
    force = np.array([chain.ground_force(a, b, c) for a, b, c in zip(q, dq, ddq, strict=True)])
    x = numeric(cols, "com_x", rows) - numeric(cols, "foot_x", rows)
    y = numeric(cols, "com_y", rows) - numeric(cols, "foot_y", rows)
    # F_x / F_y = x / y, written as a cross product scaled by |F| |r| (the ratio is 0/0 at the
    # ends, where F = 0): CSV rounding (1e-15 relative) through q'' gives ~1e-12
    scale = np.hypot(*force.T).max() * np.hypot(x, y).max()
    assert np.max(np.abs(force[:, 0] * y - force[:, 1] * x)) <= 1e-10 * scale
    # the recomputed force is the written one, and its vertical part is the prescribed profile
    assert np.allclose(force[:, 0], numeric(cols, "grf_x", rows), atol=1e-10)
    assert np.allclose(force[:, 1], numeric(cols, "grf_y", rows), atol=1e-10)
    t = numeric(cols, "t", rows)
    assert np.allclose(force[:, 1], khop.stance.vertical.force(t), atol=1e-9)


def test_force_floor_puts_jumps_at_touchdown_and_takeoff(chain):
    st = design_stance(chain, TD, design=KajitaDesign(force_floor=0.3))
    s = st.evaluate(np.array([0.0, st.duration]))
    # the prescribed force at both ends is 0.3 x peak; the IK/ID reproduce it (round-off)
    assert np.allclose(s.grf[:, 1], 0.3 * st.vertical.amplitude, rtol=1e-12)
    r = s.com
    assert np.allclose(s.grf[:, 0] * r[:, 1], s.grf[:, 1] * r[:, 0], atol=1e-12)


# --------------------------------------------------------------------------------------------
# The hop: flight and periodicity
# --------------------------------------------------------------------------------------------


def test_kajita_hop_is_periodic_and_lands_at_rest(khop):
    # the torso solve: 1e-10 rad requested; the whole touchdown state then repeats (eq. 11)
    # to the integrator's accuracy (rtol 1e-11)
    assert khop.torso_solve.residual <= 1e-10
    assert khop.residual["eq11_norm"] <= 1e-9
    assert khop.residual["full_norm"] <= 1e-8
    assert np.hypot(*khop.next_touchdown["foot_velocity"]) <= 1e-9
    # the takeoff CoM velocity is the mirror image of the touchdown one (BVP + half-sine)
    ch = khop.problem.chain
    v_td = ch.com_velocity(TD.q, TD.dq)
    assert khop.takeoff["com_velocity"] == pytest.approx([v_td[0], -v_td[1]], abs=1e-8)


# --------------------------------------------------------------------------------------------
# The command
# --------------------------------------------------------------------------------------------


def test_compare_writes_every_output(compare_run):
    for name in OUTPUT_FILES:
        assert (compare_run / name).stat().st_size > 1000, name
    rec = json.loads((compare_run / "comparison.json").read_text())
    for method in ("meghdari", "kajita"):
        m = rec["methods"][method]
        for key in (
            "step_length_m",
            "forward_speed_m_s",
            "cycle_time_s",
            "stance_fraction",
            "positive_work_J",
            "grf_y_jump_touchdown_N",
            "grf_y_jump_takeoff_N",
            "foot_velocity_at_touchdown_m_s",
        ):
            assert math.isfinite(np.sum(m[key])), (method, key)
        for joint in ("ankle", "knee", "hip"):
            assert {"peak_abs_Nm", "rms_Nm"} <= set(m["torques"][joint])
        assert m["wall_time_s"]["generate_median"] > 0
    # the SLIP method has no ankle torque; Kajita's has one
    assert rec["methods"]["meghdari"]["torques"]["ankle"]["peak_abs_Nm"] == 0.0
    assert rec["methods"]["kajita"]["torques"]["ankle"]["peak_abs_Nm"] > 0.1
    assert rec["gait"]["source"].endswith("gait.json")
    assert len(rec["paper_claims"]) == 6
    assert {c["verdict"] for c in rec["paper_claims"]} <= {
        "confirmed",
        "partly",
        "not reproduced",
    }
    # same touchdown state for both methods, the given one
    assert rec["touchdown_state"]["theta_rad"] == GAIT["touchdown_state"]["theta_rad"]
    md = (compare_run / "comparison.md").read_text()
    assert "Kajita" in md and "## The paper's claims" in md
    # the SLIP method's trajectory has the same columns
    header, _ = read_csv(compare_run / "trajectory.csv")
    assert header[-1] == "tau_ankle"


@pytest.mark.parametrize(
    "content, match",
    [
        (None, "no such file"),
        ("{not json", "cannot read"),
        (json.dumps({"touchdown_state": {"theta_rad": [0.1, 0.2]}}), "theta_rad"),
        (
            json.dumps(
                {"touchdown_state": {**GAIT["touchdown_state"], "dtheta_rad_s": [1, "a", 2]}}
            ),
            "dtheta_rad_s",
        ),
    ],
)
def test_compare_rejects_a_bad_gait_file(tmp_path, capsys, content, match):
    path = tmp_path / "gait.json"
    if content is not None:
        path.write_text(content)
    out = tmp_path / "out"
    assert main(["compare", "--gait", str(path), "--out", str(out), "--no-figures"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("slipgait: error: ") and match in err and "\n" not in err
    assert not out.exists()


@pytest.mark.parametrize("args", [["--force-floor", "1.5"], ["--repeats", "0"]])
def test_compare_rejects_bad_options(tmp_path, capsys, gait_file, args):
    out = tmp_path / "out"
    assert main(["compare", "--gait", str(gait_file), "--out", str(out), *args]) == 2
    assert capsys.readouterr().err.startswith("slipgait: error: ")
    assert not out.exists()
