"""MuJoCo as the independent judge: the exported MJCF, its dynamics against ours, the replays.

Layers (../shared/STYLE.md): cross-checks of D, the bias and the actuation against an
independent engine; the pinned-stance replay against our SLIP (a); a short replay of the gait
on MuJoCo's contact (b); the two CLI commands.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import xml.etree.ElementTree as ET
from dataclasses import replace

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from slipgait.analysis.periodic import find_periodic_gait  # noqa: E402
from slipgait.cli import main  # noqa: E402
from slipgait.errors import ConfigError  # noqa: E402
from slipgait.io.config import default_config  # noqa: E402
from slipgait.models.chain import NEGLIGIBLE_INERTIA, Link, PlanarChain  # noqa: E402
from slipgait.simulation.hop import simulate_hops  # noqa: E402
from slipgait.validation.mjcf import (  # noqa: E402
    ContactParameters,
    actuator_names,
    chain_to_mjcf,
    hinge_names,
    relative_map,
)
from slipgait.validation.mujoco_replay import (  # noqa: E402
    PeriodicReference,
    ReplaySettings,
    check_dynamics,
    replay_gait,
    replay_stance,
    to_absolute,
    to_relative,
)


@pytest.fixture(scope="module")
def gait():
    """The default periodic gait (README), as ``slipgait hop`` and ``validate`` solve it."""
    return find_periodic_gait(default_config().problem)


@pytest.fixture(scope="module")
def problem(gait):
    return replace(gait.problem, flight_time=None)


@pytest.fixture(scope="module")
def hop0(problem, gait):
    return simulate_hops(problem, 1, target=gait.touchdown)[0]


@pytest.fixture(scope="module")
def reference(hop0):
    return PeriodicReference(hop0)


@pytest.fixture(scope="module")
def gait_file(tmp_path_factory, gait):
    """A gait.json with the keys that `validate --gait` reads (as `slipgait hop` writes)."""
    path = tmp_path_factory.mktemp("gait") / "gait.json"
    td = gait.touchdown
    state = {
        "theta_rad": [float(v) for v in td.theta],
        "dtheta_rad_s": [float(v) for v in td.dtheta],
    }
    path.write_text(json.dumps({"touchdown_state": state, "flight_time_s": gait.flight_time}))
    return path


def test_reference_hop_is_periodic(hop0, gait):
    # eq. 11 at the event touchdown: 1e-8 (the solver reaches 1e-14 at tau = T_f; the event
    # touchdown of a grazing landing agrees to 1e-11, README)
    assert hop0.residual["full_norm"] < 1e-8
    assert hop0.problem.touchdown == gait.touchdown


# =============================================================================================
# 1. The MJCF model
# =============================================================================================


@pytest.mark.parametrize("foot", ["pinned", "free"])
def test_mjcf_loads_with_table1_bodies(foot):
    chain = PlanarChain.paper()
    td = default_config().problem.touchdown
    xml = chain_to_mjcf(chain, foot=foot, keyframe=(td.q, td.dq))
    model = mujoco.MjModel.from_xml_string(xml)
    n = chain.n
    assert model.nq == model.nv == n + (2 if foot == "free" else 0)
    assert model.nu == n - 1
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert model.opt.timestep == 1e-4
    np.testing.assert_array_equal(model.opt.gravity, [0.0, 0.0, -9.81])
    for i, link in enumerate(chain.links):
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, link.name)
        # exact: the numbers are written with repr() and read back as doubles
        assert model.body_mass[b] == link.mass
        assert model.body_ipos[b][2] == link.com_distance
        assert model.body_inertia[b][1] == link.inertia  # the in-plane (y) axis
        assert np.all(model.body_inertia[b] > 0)
        if i > 0:
            assert model.body_pos[b][2] == chain.links[i - 1].length
    for name in hinge_names(chain):
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        np.testing.assert_array_equal(model.jnt_axis[j], [0.0, 1.0, 0.0])
    for name in actuator_names(chain):
        a = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
        assert model.actuator_gear[a][0] == 1.0
        assert not model.actuator_ctrllimited[a]
    foot_geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "foot")
    ground = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "ground")
    assert model.geom_friction[ground][0] == 1.0
    assert model.geom_contype[foot_geom] == (1 if foot == "free" else 0)
    # the keyframe holds the relative hinge angles of the touchdown state
    key = model.key_qpos[0][2:] if foot == "free" else model.key_qpos[0]
    np.testing.assert_allclose(to_absolute(key), td.q, rtol=0, atol=1e-15)
    # the "negligible" inertia is stated in the file
    assert f"{NEGLIGIBLE_INERTIA:g} kg m^2" in xml


def test_mjcf_zero_inertia_link_gets_negligible_value():
    links = (
        Link("shank", 0.2, 0.1, 0.05, 0.0),
        Link("thigh", 0.2, 0.1, 0.05, 0.0),
        Link("torso", 0.5, 0.1, 0.07, 0.001),
    )
    xml = chain_to_mjcf(PlanarChain(links))
    model = mujoco.MjModel.from_xml_string(xml)
    assert model.body_inertia[1][1] == NEGLIGIBLE_INERTIA
    assert "links with zero inertia (shank, thigh)" in xml


def test_mjcf_hinge_sign_tilts_toward_plus_x():
    chain = PlanarChain.paper()
    model = mujoco.MjModel.from_xml_string(chain_to_mjcf(chain, foot="pinned"))
    data = mujoco.MjData(model)
    q = np.array([0.3, -0.5, 0.2])
    data.qpos[:] = to_relative(q)
    mujoco.mj_forward(model, data)
    # the torso's body origin (the hip) and subtree CoM against our kinematics, x-z <-> x-y
    hip = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "torso")
    np.testing.assert_allclose(
        data.xpos[hip][[0, 2]], chain.joint_positions(q)[2], rtol=0, atol=1e-15
    )
    np.testing.assert_allclose(data.subtree_com[1][[0, 2]], chain.com(q), rtol=0, atol=1e-15)


@pytest.mark.parametrize("foot", ["pinned", "free"])
def test_mass_matrix_and_bias_match_ours(foot):
    check = check_dynamics(PlanarChain.paper(), foot=foot, samples=10, seed=3)
    # 1e-9 relative (the bar): two double-precision implementations, recursive vs
    # closed form, observed ~1e-15
    assert check["mass_matrix_max_rel_error"] < 1e-9
    assert check["bias_max_rel_error"] < 1e-9


def test_motors_give_our_generalized_forces():
    """Gear-1 motors on knee and hip = T = Mt (tau_knee, tau_hip) in absolute coordinates."""
    chain = PlanarChain.paper()
    model = mujoco.MjModel.from_xml_string(chain_to_mjcf(chain, foot="pinned"))
    data = mujoco.MjData(model)
    s = relative_map(chain.n)
    rng = np.random.default_rng(11)
    for _ in range(10):
        q = rng.uniform(-np.pi, np.pi, 3)
        dq = rng.uniform(-10, 10, 3)
        u = rng.uniform(-2, 2, 2)
        data.qpos[:] = to_relative(q)
        data.qvel[:] = to_relative(dq)
        data.ctrl[:] = u
        mujoco.mj_forward(model, data)
        np.testing.assert_allclose(data.qfrc_actuator, np.r_[0.0, u], rtol=0, atol=1e-15)
        ours = chain.stance_acceleration(q, dq, chain.actuation @ u)
        # 1e-9 relative to the largest acceleration: same dynamics, two factorisations
        np.testing.assert_allclose(s @ data.qacc, ours, rtol=0, atol=1e-9 * np.max(np.abs(ours)))


def test_mjcf_rejects_bad_options():
    chain = PlanarChain.paper()
    with pytest.raises(ConfigError, match="foot"):
        chain_to_mjcf(chain, foot="hovering")
    with pytest.raises(ConfigError, match="friction"):
        ContactParameters(friction=0.0)
    with pytest.raises(ConfigError, match="timestep"):
        ReplaySettings(timestep=2e-4)
    with pytest.raises(ConfigError, match="solref"):
        ReplaySettings(timestep=1e-4)  # the default contact's 1e-4 s needs dt <= 5e-5


def test_mjcf_servo_gains_add_position_actuators():
    chain = PlanarChain.paper()
    model = mujoco.MjModel.from_xml_string(chain_to_mjcf(chain, servo_gains=(10.0, 0.2)))
    assert model.nu == 4
    a = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, "knee_pd")
    assert model.actuator_gainprm[a][0] == 10.0
    np.testing.assert_array_equal(model.actuator_biasprm[a][:3], [0.0, -10.0, -0.2])


# =============================================================================================
# 2. The reference
# =============================================================================================


def test_reference_matches_our_dense_solution(hop0, reference):
    st, fl = hop0.stance, hop0.flight
    for tau in np.linspace(0, st.duration, 7):
        y = st.state(st.t0 + tau)
        ref = reference.sample(tau)
        assert ref["phase"] == "stance"
        # 1e-9 rad: cubic splines on a 20-microsecond grid, h^4 |q''''| / 384 << 1e-9
        np.testing.assert_allclose(ref["q"], y[:3], rtol=0, atol=1e-9)
        u = st.model.control(y[:3], y[3:6], y[6:]).torque
        np.testing.assert_allclose(ref["torque"], u, rtol=0, atol=1e-7)  # same, torque scale 1
    t = st.duration + 0.5 * fl.duration
    y = fl.state(fl.t0 + 0.5 * fl.duration)
    q, *_ = fl.model.solve(0.5 * fl.duration, y)
    ref = reference.sample(t)
    assert ref["phase"] == "flight"
    np.testing.assert_allclose(ref["q"], q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(ref["foot"], y[2:4], rtol=0, atol=1e-9)
    # periodic: hop 3 is hop 0 shifted by the cycle and the step
    later = reference.sample(3 * reference.cycle_time + t)
    np.testing.assert_allclose(later["q"], ref["q"], rtol=0, atol=1e-12)
    assert later["foot"][0] == pytest.approx(ref["foot"][0] + 3 * reference.step_length)


def test_reference_mean_torque_is_the_step_average(reference):
    # across the takeoff (the torque jumps there) and inside a phase: against a fine trapezoid
    for t0 in (reference.stance_time - 3e-5, 0.02, reference.cycle_time - 2e-5):
        t1 = t0 + 1e-4
        ts = np.linspace(t0, t1, 20001)
        vals = np.array([reference.sample(t)["torque"] for t in ts])
        mean = np.trapezoid(vals, ts, axis=0) / (t1 - t0)
        # 1e-4 N m: the trapezoid's one-interval error at the jump (|jump| h / 2 / dt)
        np.testing.assert_allclose(reference.mean_torque(t0, t1), mean, rtol=0, atol=1e-4)


# =============================================================================================
# 3. Replays
# =============================================================================================


def test_pinned_stance_replay_follows_the_slip(hop0):
    rep = replay_stance(hop0, timestep=1e-4)
    assert rep.t[-1] == pytest.approx(hop0.stance.duration, abs=1e-4)
    # the bar is 1 mm; observed 7e-8 m with step-mean torques (a zero-order hold of
    # the value at the start of each step gives 1.3e-4 m): 1e-6 m leaves room for platforms
    assert rep.max_com_deviation <= 1e-3
    assert rep.max_com_deviation < 1e-6
    assert rep.max_joint_deviation < 1e-4  # observed 1.9e-6 rad
    s = rep.summary()
    assert s["r_max_deviation_m"] <= s["com_max_deviation_m"] + 1e-15


def test_pinned_stance_replay_converges_with_the_step(hop0):
    coarse = replay_stance(hop0, timestep=1e-4).max_com_deviation
    fine = replay_stance(hop0, timestep=5e-5).max_com_deviation
    # second order in dt (observed ratio 4.0): at least 3
    assert coarse / fine > 3.0


def test_gait_replay_two_hops(reference, problem):
    rep = replay_gait(reference, 2, ReplaySettings(), problem)
    assert rep.hops_completed == 2
    assert rep.failure is None
    assert len(rep.touchdowns) == 2 and len(rep.takeoffs) == 2
    # takeoff and touchdown where the plan has them: within 1 ms (observed 0.1-0.4 ms)
    for to in rep.takeoffs:
        assert abs(to["stance_duration_minus_plan_s"]) < 1e-3
    for td in rep.touchdowns:
        assert abs(td["time_minus_plan_s"]) < 1e-3
    # touchdown drift (rad, rad/s) observed 0.05 and 0.01 in the first two hops
    assert max(rep.drift) < 0.2
    # MuJoCo's contact force against our ground force (peak 38 N): observed 0.16 N RMS
    assert rep.force_error_rms < 0.5
    assert rep.max_stance_slip_speed < 0.05
    s = rep.series
    assert s["q"].shape == s["q_ref"].shape and s["q"].shape[1] == 3
    # the vertical contact force peaks where ours does, within 2 %
    assert np.max(s["grf"][:, 1]) == pytest.approx(np.max(s["grf_ref"][:, 1]), rel=0.02)


# =============================================================================================
# 4. CLI
# =============================================================================================


def test_cli_export_mjcf_writes_a_loadable_file(tmp_path, capsys):
    out = tmp_path / "model" / "biped.xml"
    assert main(["export", "mjcf", "--out", str(out)]) == 0
    text = out.read_text()
    ET.fromstring(text.split("-->", 1)[1])  # well-formed XML after the comment
    model = mujoco.MjModel.from_xml_path(str(out))
    assert model.nv == 5 and model.nu == 2
    printed = capsys.readouterr().out
    assert "mass matrix" in printed and "relative" in printed
    out2 = tmp_path / "pinned.xml"
    assert (
        main(["export", "mjcf", "--foot", "pinned", "--friction", "0.7", "--out", str(out2)]) == 0
    )
    model = mujoco.MjModel.from_xml_path(str(out2))
    assert model.nv == 3
    assert model.geom_friction[0][0] == 0.7


VALIDATION_KEYS = (
    "stance_com_max_deviation_m",
    "stance_joint_angle_max_deviation_rad",
    "hops_completed",
    "touchdown_drift_per_hop",
    "contact_force_rms_error_N",
    "failure",
    "settings",
)


def test_cli_validate_writes_validation_json(tmp_path, gait_file, capsys):
    out = tmp_path / "val"
    argv = ["validate", "--engine", "mujoco", "--controller", "feed-forward", "--hops", "2"]
    assert main([*argv, "--gait", str(gait_file), "--out", str(out)]) == 0
    data = json.loads((out / "validation.json").read_text())
    for key in VALIDATION_KEYS:
        assert key in data, key
    assert data["hops_completed"] == 2
    assert len(data["touchdown_drift_per_hop"]) == 2
    assert data["stance_com_max_deviation_m"] <= 1e-3
    assert data["gait_source"]["file"] == str(gait_file)
    assert math.isfinite(data["contact_force_rms_error_N"])
    for name in ("mujoco_stance.png", "mujoco_gait.png", "mujoco_forces.png"):
        assert (out / "figures" / name).stat().st_size > 10_000
    assert "MuJoCo (b): 2 of 2 hops" in capsys.readouterr().out


def test_cli_validate_bad_input(tmp_path, capsys):
    base = ["validate", "--engine", "mujoco", "--controller", "feed-forward"]
    base += ["--out", str(tmp_path / "v")]
    assert main([*base, "--gait", str(tmp_path / "missing.json")]) == 2
    assert "--gait: no such file" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text('{"touchdown_state": {"theta_rad": [0.1, 0.2]}}')
    assert main([*base, "--gait", str(bad)]) == 2
    assert "--gait" in capsys.readouterr().err
    assert main([*base, "--hops", "0"]) == 2
    assert main([*base, "--timestep", "1e-3"]) == 2
    assert "1e-4 s or finer" in capsys.readouterr().err
    assert not (tmp_path / "v").exists()


def test_package_imports_without_mujoco():
    # the engine is imported inside functions only: importing the package, the CLI and the
    # validation modules must not load it
    code = (
        "import sys; import slipgait.cli, slipgait.validation, slipgait.validation.mjcf, "
        "slipgait.viz.validation, slipgait.cli.export_cmd, slipgait.cli.validate_cmd; "
        "slipgait.cli.build_parser(); print('mujoco' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
