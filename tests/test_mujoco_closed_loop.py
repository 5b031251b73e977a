"""The closed-loop controller on MuJoCo's state (slipgait.control.hopper,
slipgait.validation.closed_loop, ``slipgait validate --controller closed-loop``)."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from dataclasses import replace

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from slipgait.analysis.gaits import gait_metrics_of  # noqa: E402
from slipgait.analysis.periodic import find_periodic_gait  # noqa: E402
from slipgait.cli import main  # noqa: E402
from slipgait.control.hopper import (  # noqa: E402
    ContactSensor,
    HopperGains,
    HoppingController,
    NominalGait,
)
from slipgait.control.stabilizer import INPUT_LIMITS, HopFeedback  # noqa: E402
from slipgait.control.sync import SynchronizationController  # noqa: E402
from slipgait.errors import ConfigError  # noqa: E402
from slipgait.hybrid.results import HopResult, PhaseResult  # noqa: E402
from slipgait.io.config import default_config  # noqa: E402
from slipgait.jobs.validate import parse_speed_schedule  # noqa: E402
from slipgait.validation.closed_loop import (  # noqa: E402
    HOP_COLUMNS,
    ClosedLoopSettings,
    run_closed_loop,
)
from slipgait.validation.mjcf import (  # noqa: E402
    CONTACT_PRESETS,
    Terrain,
    chain_to_mjcf,
    relative_map,
    terrain_window,
)
from slipgait.validation.mujoco_replay import PeriodicReference, to_relative  # noqa: E402


@pytest.fixture(scope="module")
def gait():
    return find_periodic_gait(default_config().problem)


@pytest.fixture(scope="module")
def nominal(gait):
    p = gait.problem
    speed = gait_metrics_of(p)["speed"]  # our simulation's speed of the gait
    return NominalGait(gait.touchdown.vector, p.stiffness_per_mass, p.profile, speed=speed)


@pytest.fixture(scope="module")
def three_hops(gait, nominal):
    """Three hops of the default gait on MuJoCo's default contact, no feedback."""
    return run_closed_loop(gait.problem.chain, nominal, 3)


# =============================================================================================
# 1. A short closed-loop run
# =============================================================================================


def test_three_hops_track_the_slip_on_default_contact(three_hops):
    run = three_hops
    assert run.hops_completed == 3 and run.failure is None
    assert run.settings.contact.solref is None  # MuJoCo's own contact parameters
    for r in run.records:
        # the bars: CoM within 1 mm RMS of the controller's SLIP (observed 0.10-0.17
        # mm: the soft contact lets the foot sink 1.2 mm, which the tracking about the foot
        # follows), ground force within 5 % RMS of the SLIP's peak (observed 3.3-4.2 %)
        assert r["com_vs_slip_rms_m"] <= 1e-3
        assert r["com_vs_slip_max_m"] < 1e-3
        assert r["force_error_rms_rel"] <= 0.05
        assert r["slip_force_peak_N"] == pytest.approx(38.0, rel=0.05)  # the gait's 38 N
        assert r["foot_slip_m"] < 1e-3  # observed up to 0.3 mm
        # each stance lasts the controller's SLIP stance, to the MuJoCo step (5e-4 s)
        assert abs(r["stance_time_s"] - r["slip_stance_time_s"]) <= 5e-4 + 1e-9
        assert r["takeoff_cause"] == "slip"
    # the first hop starts on the gait: its speed is the gait's (0.109 m/s) within 6 %
    # (observed 0.113; the open loop then drifts, 0.106 and 0.127 in hops 1 and 2)
    first = run.records[0]
    assert first["speed_m_s"] == pytest.approx(first["gait_speed_m_s"], rel=0.06)
    assert set(HOP_COLUMNS) <= set(run.records[0])
    # the real-time factor is measured (its value depends on the machine's load)
    assert run.sim_time_s > 0.5 and run.wall_time_s > 0


def test_zero_gain_feedback_is_no_feedback(gait, nominal, three_hops):
    fb = HopFeedback(gait.touchdown.vector, np.zeros((0, 6)), ())
    run = run_closed_loop(gait.problem.chain, replace(nominal, feedback=fb), 3)
    for a, b in zip(run.records, three_hops.records, strict=True):
        for key in ("t_touchdown_s", "theta3", "dtheta3", "planned_flight_time_s"):
            assert a[key] == b[key]  # the same run, step by step


def test_feedback_command_reaches_the_flight_plan(gait, nominal, three_hops):
    """A feedback on the flight time alone: hop 1's plan is the ballistic time (the same
    takeoff as without feedback) plus the command's offset, -K (x_1 - x*)."""
    gain = np.zeros((1, 6))
    gain[0, 5] = 0.01  # s per rad/s of the torso rate at touchdown
    fb = HopFeedback(gait.touchdown.vector, gain, ("flight_time",))
    run = run_closed_loop(gait.problem.chain, replace(nominal, feedback=fb), 2)
    x1 = run.events[2]["state"]
    offset = float(np.clip(-gain @ (x1 - gait.touchdown.vector), -0.02, 0.02)[0])
    assert abs(offset) > 1e-4  # the touchdown is off the gait (observed 8e-4 s)
    base = three_hops.records[1]["planned_flight_time_s"]
    # the stance of hop 1 is the same in both runs (the command changes its flight only)
    assert run.records[1]["stance_time_s"] == three_hops.records[1]["stance_time_s"]
    assert run.records[1]["planned_flight_time_s"] == pytest.approx(base + offset, abs=1e-12)
    assert run.records[1]["flight_time_offset_s"] == pytest.approx(offset, abs=1e-15)
    assert INPUT_LIMITS["flight_time"] == 0.02


# =============================================================================================
# 2. The controller reads MuJoCo's state, nothing else
# =============================================================================================


def _stance_twins(gait, nominal, steps: int):
    """MuJoCo and the controller `steps` steps into the first stance."""
    chain = gait.problem.chain
    dt = 2e-4
    model = mujoco.MjModel.from_xml_string(
        chain_to_mjcf(chain, foot="free", contact=CONTACT_PRESETS["default"], timestep=dt)
    )
    data = mujoco.MjData(model)
    x = gait.touchdown.vector
    data.qpos[:] = np.r_[0.0, 0.0, to_relative(x[:3])]
    data.qvel[:] = np.r_[0.0, 0.0, to_relative(x[3:])]
    mujoco.mj_forward(model, data)
    ctl = HoppingController(chain, nominal)
    ctl.reset(0.0, x[:3], x[3:], data.qpos[:2])
    s = relative_map(3)
    for _ in range(steps):
        data.ctrl[:] = ctl.torques(data.time, s @ data.qpos[2:], s @ data.qvel[2:],
                                   data.qpos[:2], data.qvel[:2], True)  # fmt: skip
        mujoco.mj_step(model, data)
    return model, data, ctl, s


def test_controller_torques_react_to_mujocos_state(gait, nominal):
    """Perturb MuJoCo's joint rates mid-stance: the controller's torques follow the
    synchronization law applied to the perturbed measurement (and differ from the
    unperturbed twin's)."""
    model, data, ctl, s = _stance_twins(gait, nominal, 150)  # 30 ms, mid-stance
    assert ctl.phase == "stance"
    twin = mujoco.MjData(model)
    mujoco.mj_copyData(twin, model, data)
    twin.qvel[2:] += np.array([0.5, -0.3, 0.2])  # rad/s, relative hinge rates
    t = data.time
    q = s @ data.qpos[2:]
    dq, dq_twin = s @ data.qvel[2:], s @ twin.qvel[2:]
    u = ctl.torques(t, q, dq, data.qpos[:2], data.qvel[:2], True)
    u_twin = ctl.torques(t, q, dq_twin, twin.qpos[:2], twin.qvel[:2], True)
    # the law of eq. 32 on the measurement: the same SLIP state, MuJoCo's (q, q')
    sync = SynchronizationController(gait.problem.chain, ctl._stance.slip, ctl.gains.stance)
    slip_state = ctl.slip_state(t)
    np.testing.assert_allclose(u, sync.control(q, dq, slip_state).torque, rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        u_twin, sync.control(q, dq_twin, slip_state).torque, rtol=0, atol=1e-12
    )
    # Kd = 100 1/s on an output rate error of order 0.05 m/s, 0.5 rad/s: tenths of N m
    assert np.max(np.abs(u_twin - u)) > 0.05


def test_controller_holds_no_trajectory_of_our_simulation(gait, nominal):
    """Walk the controller's attributes: no hop of our simulation, no tabulated reference,
    no time series longer than a state; its only function of time is its own SLIP."""
    _, _, ctl, _ = _stance_twins(gait, nominal, 100)
    forbidden = (HopResult, PhaseResult, PeriodicReference)
    seen: set[int] = set()
    arrays = []

    def walk(obj, depth=0):
        if id(obj) in seen or depth > 6:
            return
        seen.add(id(obj))
        assert not isinstance(obj, forbidden), type(obj)
        if isinstance(obj, np.ndarray):
            arrays.append(obj)
            return
        if isinstance(obj, dict):
            for v in obj.values():
                walk(v, depth + 1)
        elif isinstance(obj, (list, tuple)):
            for v in obj:
                walk(v, depth + 1)
        elif dataclasses.is_dataclass(obj) or hasattr(obj, "__dict__"):
            if type(obj).__module__.startswith("scipy"):  # the SLIP's own dense solution
                return
            for v in vars(obj).values():
                walk(v, depth + 1)

    walk(ctl)
    # vectors of a state, a gain or a chain's constants; no time series
    assert arrays and max(a.size for a in arrays) <= 36
    sol = ctl._stance.sol
    assert sol.t_min == 0.0 and sol.t_max == pytest.approx(ctl._stance.duration, abs=1e-12)


def test_contact_sensor_hysteresis():
    s = ContactSensor(on=0.5, off=0.05, hold=1e-3)
    assert not s.update(0.0, 0.4)  # below on
    assert s.update(1e-4, 0.6)
    assert s.update(2e-4, 0.01)  # dropped, not yet held
    assert s.update(5e-4, 0.3)  # back above off: the hold restarts
    assert s.update(6e-4, 0.0)
    assert s.update(1.5e-3, 0.0)
    assert not s.update(1.6e-3, 0.0)  # 1 ms at or below off
    with pytest.raises(ConfigError):
        ContactSensor(on=0.1, off=0.2)


def test_control_rate_holds_the_torque(gait, nominal):
    """1 kHz on a 5 kHz MuJoCo: the torque changes only every 5 steps (zero-order hold)."""
    st = ClosedLoopSettings(timestep=2e-4, control_rate=1000.0)
    run = run_closed_loop(gait.problem.chain, nominal, 1, st)
    tau = run.series["tau"]
    blocks = tau[: (tau.shape[0] // 5) * 5].reshape(-1, 5, 2)
    assert np.all(blocks == blocks[:, :1, :])  # exact: the same numbers held
    assert np.any(np.diff(blocks[:, 0, 0]) != 0)
    assert run.hops_completed == 1
    assert run.records[0]["com_vs_slip_rms_m"] < 1e-3  # observed 0.2 mm


# =============================================================================================
# 3. Terrain, schedules, settings
# =============================================================================================


def test_terrain_window_follows_the_foot():
    terrain = Terrain(step_height=0.005, tile_length=0.05, seed=3)
    assert terrain.height_at(0.0) == 0.0  # the start tile
    h = terrain.height_of(np.arange(-500, 500))
    assert np.max(np.abs(h)) <= 0.0025 and np.ptp(h) > 0.004
    for x in (0.0, 0.37, 12.3, -4.1):
        j, pos = terrain_window(terrain, x, 1e-5)
        assert terrain.index_at(x) in j and len(set(j)) == terrain.window
        assert terrain.index_at(x) - terrain.behind == j.min()
        np.testing.assert_allclose(pos[:, 0], j * 0.05)
    model = mujoco.MjModel.from_xml_string(
        chain_to_mjcf(
            default_config().problem.chain,
            foot="free",
            contact=CONTACT_PRESETS["default"],
            terrain=terrain,
        )  # fmt: skip
    )
    assert model.nmocap == terrain.window


def test_speed_schedule_is_read_as_slipgait_hop_reads_it():
    assert parse_speed_schedule("0.2:20,1.0:40,0.2:20") == [(0.2, 20), (1.0, 40), (0.2, 20)]
    for bad in ("0.2", "a:3", "0.2:0", ""):
        with pytest.raises(ConfigError, match="--speed-schedule"):
            parse_speed_schedule(bad)


def test_settings_reject_bad_values():
    with pytest.raises(ConfigError, match="--control-rate"):
        ClosedLoopSettings(control_rate=3000.0)  # faster than MuJoCo's 2 kHz
    with pytest.raises(ConfigError, match="--control-rate"):
        ClosedLoopSettings(timestep=2e-4, control_rate=3000.0)  # does not divide 5 kHz
    with pytest.raises(ConfigError, match="--timestep"):
        ClosedLoopSettings(contact=CONTACT_PRESETS["stiff"], contact_name="stiff")
    with pytest.raises(ConfigError, match="--delay"):
        ClosedLoopSettings(delay_steps=-1)
    with pytest.raises(ConfigError, match="flight_kp"):
        HopperGains(flight_kp=-1.0)


# =============================================================================================
# 4. The command
# =============================================================================================


def test_cli_closed_loop_without_stabilizer_falls_and_keeps_its_hops(tmp_path, capsys):
    out = tmp_path / "val"
    argv = ["validate", "--engine", "mujoco", "--hops", "40", "--no-stabilizer"]
    assert main([*argv, "--no-animation", "--out", str(out)]) == 0
    data = json.loads((out / "validation.json").read_text())
    assert data["controller"] == "closed-loop" and data["stabilizer"].startswith("off")
    # the open loop falls within a few hops on MuJoCo (observed 2026-12-15 with the default
    # straight landing: a slip at hop 21; with the planned landing at hop 6)
    assert data["failure"] is not None and data["hops_completed"] < 40
    assert data["landing"] == "straight"
    rows = list(csv.DictReader((out / "hops.csv").open()))
    assert len(rows) == data["hops_completed"] >= 2
    assert [int(r["hop"]) for r in rows] == list(range(len(rows)))
    assert len(data["touchdown_time_error_s"]) == len(data["speed_m_s"]) == len(rows)
    for key in ("stance_com_vs_slip_rms_m", "ground_force_vs_slip_rms_relative",
                "peak_abs_tau_knee_Nm", "real_time_factor", "control_rate_hz"):  # fmt: skip
        assert data[key] is not None and math.isfinite(data[key]), key
    assert data["settings"]["contact"]["solref"] == [0.02, 1.0]  # MuJoCo's default, spelt out
    for name in data["figures"]:
        assert (out / "figures" / name).stat().st_size > 10_000
    assert "hops" in capsys.readouterr().out


def test_cli_feed_forward_still_replays(tmp_path):
    out = tmp_path / "ff"
    argv = ["validate", "--engine", "mujoco", "--controller", "feed-forward", "--hops", "1"]
    assert main([*argv, "--no-figures", "--out", str(out)]) == 0
    data = json.loads((out / "validation.json").read_text())
    assert data["controller"] == "feed-forward" and data["hops_completed"] == 1
    assert data["stance_com_max_deviation_m"] < 1e-6  # the pinned replay (observed 7e-8 m)


@pytest.mark.parametrize(
    ("extra", "field"),
    [
        (["--kp", "5"], "--kp"),
        (["--controller", "feed-forward", "--speed", "0.5"], "--speed"),
        (["--controller", "feed-forward", "--no-stabilizer"], "--no-stabilizer"),
        (["--control-rate", "3000"], "--control-rate"),
        (["--delay", "-1"], "--delay"),
        (["--sensor-noise", "0.001"], "--sensor-noise"),
        (["--speed-schedule", "0.2"], "--speed-schedule"),
        (["--speed-schedule", "0.2:3", "--hops", "5"], "--speed-schedule"),
        (["--timestep", "2e-3"], "--timestep"),
        (["--contact", "stiff"], "--timestep"),
        (["--step-height", "0.01"], "--step-height"),
        (["--terrain", "steps", "--step-height", "0.2"], "--step-height"),
        (["--sync-gains", "8"], "--sync-gains"),
        (["--momentum-gain", "-1"], "--momentum-gain"),
        (["--controller", "feed-forward", "--momentum-gain", "100"], "--momentum-gain"),
        (["--controller", "feed-forward", "--foot-motion", "frame"], "--foot-motion"),
        (["--landing-clearance=-1e-4"], "--landing-clearance"),
        (["--landing-clearance", "0.05"], "--landing-clearance"),
        (["--controller", "feed-forward", "--landing-clearance", "1e-4"], "--landing-clearance"),
        (["--controller", "feed-forward", "--straight-landing"], "--straight-landing"),
        (["--straight-landing", "--landing", "planned"], "--straight-landing"),
        (["--controller", "feed-forward", "--landing", "planned"], "--landing"),
        (["--hops", "0"], "--hops"),
    ],
)
def test_cli_bad_options_exit_2(tmp_path, capsys, extra, field):
    out = tmp_path / "v"
    assert main(["validate", "--engine", "mujoco", *extra, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert field in err and err.count("\n") == 1 and "Traceback" not in err
    assert not out.exists()


# =============================================================================================
# 5. The planned landing from a measured takeoff, and the stabilized loop
# =============================================================================================


@pytest.fixture(scope="module")
def loop_and_feedback(gait):
    from slipgait.jobs.hop import feedback_for

    return feedback_for(gait, default_config().control)


def _takeoff_of(loop):
    from slipgait.simulation.hop import TouchdownState, simulate_stance

    problem = replace(
        loop.gait.problem, touchdown=TouchdownState.from_vector(loop.nominal), flight_time=None
    )
    stance, _ = simulate_stance(problem)
    y = stance.final_state
    return problem, y[:3], y[3:6]


def test_landing_planner_at_rest_is_the_engines_planned_landing(loop_and_feedback):
    """With the foot at rest on the ground at takeoff the planner is Engine.planned_landing."""
    from slipgait.engines import get_engine
    from slipgait.simulation.hop import TouchdownState
    from slipgait.validation.closed_loop import landing_planner

    loop, _ = loop_and_feedback
    problem, q, dq = _takeoff_of(loop)
    vx, speed = loop.base["landing_vx"], loop.base["landing_vy"]
    engine = get_engine(problem.options.engine)
    ref = engine.planned_landing(
        replace(problem, target=TouchdownState.from_vector(loop.target), landing_speed=speed,
                landing_vx=vx),
        q, dq, 0.0,
    )  # fmt: skip
    ref_tf = engine.flight_plan(ref, q, dq, 0.0).duration
    target, tf = landing_planner(problem)(
        q, dq, 0.0, np.zeros(2), loop.target, 0.0, (vx, speed), problem.profile, None
    )
    # both converge to 1e-12 on the same equations (engine) or 1e-10 (planner): the rates to
    # 1e-6 rad/s and the flight time to 1e-9 s
    np.testing.assert_allclose(target[3:], ref.flight_target.dtheta, rtol=0, atol=1e-6)
    assert tf == pytest.approx(ref_tf, abs=1e-9)


def test_landing_planner_accounts_for_the_feet_measured_state(loop_and_feedback):
    """A foot 1 mm deep and rising at takeoff (a soft contact unloading): the plan lands it on
    the ground at the plan's end with the commanded velocity, checked by integrating the flight
    dynamics of the plan from that foot state (scipy, independent of the engine)."""
    from scipy.integrate import solve_ivp

    from slipgait.control.flight import FlightDynamics, plan_flight
    from slipgait.validation.closed_loop import landing_planner

    loop, _ = loop_and_feedback
    problem, q, dq = _takeoff_of(loop)
    vx, speed = loop.base["landing_vx"], loop.base["landing_vy"]
    h0, v0 = -1e-3, np.array([0.01, 0.04])
    target, tf = landing_planner(problem)(
        q, dq, h0, v0, loop.target, 0.0, (vx, speed), problem.profile, None
    )
    plan = plan_flight(problem.chain, q, dq, target[:3], target[3:], problem.profile, tf, 0.0)
    dyn = FlightDynamics(problem.chain, plan)
    y0 = np.array([q[2], dq[2], 0.0, h0, v0[0], v0[1]])
    sol = solve_ivp(dyn.rhs, (0.0, tf), y0, method="DOP853", rtol=1e-11, atol=1e-13)
    foot, foot_v = sol.y[2:4, -1], sol.y[4:6, -1]
    # on the ground within the planner's 1e-5 acceptance, observed 1e-10
    assert abs(foot[1]) < 1e-5
    np.testing.assert_allclose(foot_v, [vx, -speed], rtol=0, atol=1e-5)


def test_settled_landing_arrives_without_acceleration(loop_and_feedback):
    """``settle``: with a quintic profile the planner also reshapes the plan's late offsets so
    that the foot's acceleration at the plan's end is zero, the landing conditions still met
    (checked as above, by scipy on the plan's flight dynamics); the gait's own plan ends
    with the foot accelerating (here 6.9 m/s^2; ~400 m/s^2 horizontally at 1.0 m/s, measured
    in MuJoCo)."""
    from scipy.integrate import solve_ivp

    from slipgait.control.flight import FlightDynamics, plan_flight
    from slipgait.validation.closed_loop import landing_planner

    loop, _ = loop_and_feedback
    problem, q, dq = _takeoff_of(loop)
    quintic = replace(problem.profile, kind="quintic")  # zero offsets: the gait's cubic
    problem = replace(problem, profile=quintic)
    vx, speed = loop.base["landing_vx"], loop.base["landing_vy"]
    h0, v0 = -1e-3, np.array([0.01, 0.04])
    args = (q, dq, h0, v0, loop.target, 0.0, (vx, speed), quintic, None)
    plain = landing_planner(problem)(*args)
    target, tf, profile = landing_planner(problem, settle=True)(*args)
    assert profile.late != quintic.late and profile.early == quintic.early

    def end_of(target, tf, profile):
        plan = plan_flight(problem.chain, q, dq, target[:3], target[3:], profile, tf, 0.0)
        dyn = FlightDynamics(problem.chain, plan)
        y0 = np.array([q[2], dq[2], 0.0, h0, v0[0], v0[1]])
        sol = solve_ivp(dyn.rhs, (0.0, tf), y0, method="DOP853", rtol=1e-11, atol=1e-13)
        y = sol.y[:, -1]
        return y[2:4], y[4:6], dyn.solve(tf, y)[3]

    foot, foot_v, foot_a = end_of(target, tf, profile)
    assert abs(foot[1]) < 1e-5
    np.testing.assert_allclose(foot_v, [vx, -speed], rtol=0, atol=1e-5)
    # the accelerations enter the chord method in km/s^2, accepted within 1e-5 of that
    np.testing.assert_allclose(foot_a, [0.0, 0.0], rtol=0, atol=1e-2)
    _, _, plain_a = end_of(*plain, quintic)
    assert np.max(np.abs(plain_a)) > 1.0


def test_stabilized_loop_on_firm_contact(gait, loop_and_feedback):
    """The designed feedback in the loop for a few hops on the firm contact: it runs, it acts,
    and the stance bounds hold (observed 1,000 hops in the benchmark)."""
    from slipgait.jobs.validate import _nominal
    from slipgait.validation.closed_loop import landing_planner

    _, fb = loop_and_feedback
    nominal = _nominal(gait, fb, math.nan)
    st = ClosedLoopSettings(contact=CONTACT_PRESETS["firm"], contact_name="firm")
    run = run_closed_loop(gait.problem.chain, nominal, 5, st, landing=landing_planner(gait.problem))
    assert run.hops_completed == 5 and run.failure is None
    assert max(r["feedback_adjustment_norm"] for r in run.records) > 0
    for r in run.records:
        assert r["com_vs_slip_rms_m"] < 1e-3  # observed 0.05 mm
        assert r["force_error_rms_rel"] < 0.05  # observed 1.2-2.4 %
        assert r["foot_slip_m"] < 1e-3  # observed 0.03 mm
        # the touchdown is the plan's end (the planned landing meets the ground there) to two
        # MuJoCo steps (5e-4 s each): the soft contact pushes from the first penetration, so
        # the 0.5 N that marks touchdown may come a step early (observed up to 0.56 ms)
        assert abs(r["touchdown_time_error_s"]) <= 2 * 5e-4 + 1e-9


# =============================================================================================
# 5. The stance options for a soft contact: angular momentum regulation, the foot's frame
# =============================================================================================


def _ground_moment(chain, q, dq, u):
    """dL/dt about the CoM in our model (foot pinned at the origin) under the torques u: the
    moment (f - c) x F of the ground force F = M (c'' + g) applied at the foot."""
    ddq = chain.stance_acceleration(q, dq, chain.actuation @ u)
    f = chain.ground_force(q, dq, ddq)
    c = chain.com(q)
    return -(c[0] * f[1] - c[1] * f[0])


@pytest.mark.parametrize("gain", [0.0, 300.0])
def test_momentum_regulation_gives_the_ground_force_its_moment(gait, nominal, gain):
    """A joint-rate change in the null space of the CoM Jacobian leaves the CoM on the SLIP
    (no tracking error) but changes L; the controller's torques then make our model's ground
    force turn L back at the rate K_L (L_td - L) (zero without regulation: the central SLIP
    force of the paper)."""
    chain = gait.problem.chain
    x = gait.touchdown.vector
    q, dq = x[:3], x[3:]
    ctl = HoppingController(chain, nominal, HopperGains(momentum_gain=gain))
    ctl.reset(0.0, q, dq)
    z = np.linalg.svd(chain.com_jacobian(q))[2][-1]  # J_c z = 0
    dq2 = dq + 0.5 * z / np.linalg.norm(z)
    np.testing.assert_allclose(chain.com_velocity(q, dq2), chain.com_velocity(q, dq), atol=1e-12)
    l_td = chain.angular_momentum_about_com(q, dq)
    l_now = chain.angular_momentum_about_com(q, dq2)
    assert abs(l_now - l_td) > 1e-5  # the perturbation is an angular momentum error
    u = ctl.torques(0.0, q, dq2, (0.0, 0.0), (0.0, 0.0), True)
    moment = _ground_moment(chain, q, dq2, u)
    # exact in our model up to rounding (the moment is ~1e-2 N m with the gain, 0 without)
    assert moment == pytest.approx(gain * (l_td - l_now), rel=1e-8, abs=1e-12)


def test_foot_frame_slip_on_a_resting_foot_is_the_papers_slip(gait, nominal):
    """With the foot at rest (our model's stance) the SLIP integrated alongside (RK4 at the
    control rate, no foot acceleration) is the paper's SLIP integrated once (DOP853): within
    1e-9 m and rad, 2e-8 m/s and rad/s, over 40 ms of stance at 2 kHz (RK4's error at a step
    of ~0.02 of the SLIP's period; observed 5e-9 m/s); the torques within 1e-5 N m (Kd = 100
    1/s on those rate differences)."""
    chain = gait.problem.chain
    x = gait.touchdown.vector
    q, dq = x[:3], x[3:]
    pinned = HoppingController(chain, nominal)
    frame = HoppingController(chain, nominal, HopperGains(foot_motion="frame"))
    for c in (pinned, frame):
        c.reset(0.0, q, dq)
    for k in range(1, 81):
        t = k * 5e-4
        u_p = pinned.torques(t, q, dq, (0.0, 0.0), (0.0, 0.0), True)
        u_f = frame.torques(t, q, dq, (0.0, 0.0), (0.0, 0.0), True)
        s_f, s_p = frame.slip_state(t), pinned.slip_state(t)
        np.testing.assert_allclose(s_f[:2], s_p[:2], rtol=0, atol=1e-9)
        np.testing.assert_allclose(s_f[2:], s_p[2:], rtol=0, atol=2e-8)
        np.testing.assert_allclose(u_f, u_p, rtol=0, atol=1e-5)
    assert frame.phase == pinned.phase == "stance"


def test_stance_options_reject_bad_values():
    with pytest.raises(ConfigError, match="foot_motion"):
        HopperGains(foot_motion="sliding")
    with pytest.raises(ConfigError, match="momentum_gain"):
        HopperGains(momentum_gain=-1.0)
    with pytest.raises(ConfigError, match="landing_clearance"):
        HopperGains(landing_clearance=-1e-4)
    with pytest.raises(ConfigError, match="landing_clearance"):
        HopperGains(landing_clearance=0.02)


def test_momentum_regulation_in_mujoco_keeps_the_stances_angular_momentum(
    gait, nominal, three_hops
):
    """On MuJoCo's default contact the foot sinks and creeps and the stance's angular momentum
    about the CoM changes (observed 1.5e-4 to 9.2e-4 kg m^2/s in the first three hops, the
    nominal being 8.9e-5); regulated at 1000 1/s it stays within 2e-5 (observed <= 5.6e-6),
    MuJoCo's L from MuJoCo's state at the controller's touchdown and takeoff, with the
    tracking bars still met."""
    run = run_closed_loop(gait.problem.chain, nominal, 3, gains=HopperGains(momentum_gain=1000.0))
    assert run.hops_completed == 3 and run.failure is None

    def change(r):
        return abs(r["angular_momentum_takeoff"] - r["angular_momentum_touchdown"])

    assert max(change(r) for r in three_hops.records) > 1e-4
    for r in run.records:
        assert change(r) < 2e-5
        assert r["com_vs_slip_rms_m"] <= 1e-3 and r["force_error_rms_rel"] <= 0.05


# =============================================================================================
# 6. The straight approach (HopperGains.landing_clearance)
# =============================================================================================


def test_approach_torques_give_the_foot_the_commanded_acceleration(gait, loop_and_feedback):
    """Past the plan's end of a planned landing with a clearance, the torques make the free
    chain's foot accelerate at K_v (v_land - v_f): checked on our model's forward flight
    dynamics (eq. 8, M z'' + h = B u solved for z'' under the controller's torques), to
    rounding (1e-9 m/s^2 on accelerations of ~10 m/s^2)."""
    from slipgait.jobs.validate import _nominal
    from slipgait.models.chain import flight_bias, flight_mass_matrix
    from slipgait.validation.closed_loop import landing_planner

    loop, fb = loop_and_feedback
    chain = gait.problem.chain
    nominal = _nominal(gait, fb, math.nan)
    gains = HopperGains(landing_clearance=1e-4, approach_gain=150.0)
    ctl = HoppingController(chain, nominal, gains, landing=landing_planner(gait.problem))
    x = fb.nominal
    ctl.reset(0.0, x[:3], x[3:])
    _, q_to, dq_to = _takeoff_of(loop)  # our model's takeoff from the loop's touchdown
    ctl.torques(ctl._stance.duration + 1e-6, q_to, dq_to, (0.0, 0.0), (0.0, 0.0), True)
    assert ctl.phase == "flight" and ctl.current.landing is not None
    end = ctl._flight.t0 + ctl._flight.plan.duration
    q, dq, _ = ctl._flight.plan.evaluate(ctl._flight.plan.duration)
    q = np.append(q, x[2])
    dq = np.append(dq, -1.0)
    v_f = np.array([0.3, -0.02])
    # past the plan's end, foot in the air, no contact: no touchdown, the approach's torques
    u = ctl.torques(end + 1e-3, q, dq, (0.05, 1e-4), v_f, False)
    assert ctl.phase == "flight"
    mm = flight_mass_matrix(chain.cmat, chain.w, chain.total_mass, q)
    h = flight_bias(chain.cmat, chain.w, chain.total_mass, chain.gravity, q, dq)
    b = np.zeros((5, 2))
    b[:3] = chain.actuation
    zdd = np.linalg.solve(mm, b @ u - h)
    vx, speed = ctl.current.landing
    want = 150.0 * (np.array([vx, -max(speed, 0.02)]) - v_f)
    np.testing.assert_allclose(zdd[3:], want, rtol=0, atol=1e-9)
    # and the sensed contact is the touchdown
    ctl.torques(end + 1.5e-3, q, dq, (0.05, 0.0), v_f, True)
    assert ctl.phase == "stance" and ctl.events[-1]["cause"] == "contact"


def test_approach_lands_at_the_commanded_velocity_in_mujoco(gait, loop_and_feedback):
    """On MuJoCo's default contact with the momentum regulation, the stabilized default gait
    with a 0.1 mm clearance: every touchdown is a sensed contact after the plan's end (the
    foot approaches from 0.1 mm at the ~0.1 m/s landing speed: about 1 ms later; observed
    0.5-1.5 ms), and the foot's measured velocity at it is the commanded landing velocity
    to 0.05 m/s (the approach's velocity loop at 200 1/s over ~1 ms, the contact's first
    push; observed <= 0.03 m/s)."""
    from slipgait.jobs.validate import _nominal
    from slipgait.validation.closed_loop import landing_planner

    _, fb = loop_and_feedback
    nominal = _nominal(gait, fb, math.nan)
    gains = HopperGains(momentum_gain=1000.0, landing_clearance=1e-4)
    run = run_closed_loop(
        gait.problem.chain, nominal, 5, gains=gains, landing=landing_planner(gait.problem)
    )
    assert run.hops_completed == 5 and run.failure is None
    tds = [e for e in run.events if e["kind"] == "touchdown"][1:]
    tos = [e for e in run.events if e["kind"] == "takeoff"]
    assert len(tds) >= 5
    for r, td, to in zip(run.records, tds, tos, strict=False):
        assert td["cause"] == "contact" and to["hop"] == r["hop"] == td["hop"] - 1
        assert 0.0 < r["touchdown_time_error_s"] < 3e-3
        v, want = np.array(td["foot_velocity_m_s"]), np.array(to["landing_velocity_m_s"])
        assert np.max(np.abs(v - want)) < 0.05


# =============================================================================================
# 7. The straight landing: the touchdown of a momentum-regulated stance, its loop, in MuJoCo
# =============================================================================================


def test_leg_impact_keeps_the_impulse_along_the_leg_and_sets_the_momentum(gait):
    """leg_impact against the plastic impact: where the plastic impulse already lies along the
    leg (a foot velocity chosen for it) and L is kept, the two are the same impact; otherwise
    the impulse's component along the leg is the plastic one, L after it is the one asked for,
    and the CoM's velocity changes by P / m (momentum), the foot at rest after it (to 1e-12
    relative: one linear solve)."""
    from slipgait.control.hopper import leg_impact

    chain = gait.problem.chain
    x = gait.touchdown.vector
    q, dq = x[:3], x[3:]
    c = chain.com(q)
    e = c / np.hypot(*c)
    mm = chain.flight_mass_matrix(q)
    inv = np.linalg.inv(mm)[3:, 3:]  # J M^-1 J^T, J = [0 I]
    v_along = -inv @ (0.02 * e)  # the foot velocity whose plastic impulse is 0.02 N s along e
    plastic, p_plastic = chain.foot_impact(q, dq, v_along)
    np.testing.assert_allclose(p_plastic, 0.02 * e, rtol=1e-12)
    same, p_same = leg_impact(chain, q, dq, v_along)
    np.testing.assert_allclose(same, plastic, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(p_same, p_plastic, rtol=1e-12, atol=1e-15)
    v = np.array([0.0, -0.1])  # straight down: the plastic impulse has a part across the leg
    _, p0 = chain.foot_impact(q, dq, v)
    l_star = chain.angular_momentum_about_com(q, dq) + 3e-4
    dq_plus, p = leg_impact(chain, q, dq, v, l_star)
    assert abs(p0 @ np.array([e[1], -e[0]])) > 1e-3  # the case is not the trivial one
    assert p @ e == pytest.approx(p0 @ e, rel=1e-12)
    assert chain.angular_momentum_about_com(q, dq_plus) == pytest.approx(l_star, rel=1e-12)
    v_com = v + chain.com_velocity(q, dq) + p / chain.total_mass
    np.testing.assert_allclose(chain.com_velocity(q, dq_plus), v_com, rtol=1e-12, atol=1e-15)


@pytest.fixture(scope="module")
def straight_loop(gait):
    from slipgait.analysis.stabilize import LEG_IMPACT_INPUTS, controlled_leg_impact

    loop = controlled_leg_impact(gait, 0.07, approach=2e-4)
    return loop, LEG_IMPACT_INPUTS


def test_straight_landing_loop_is_a_fixed_point_with_a_constant_momentum(gait, straight_loop):
    """The loop of controlled_leg_impact repeats its touchdown state (residual <= 1e-9, the
    solver's acceptance) with the landing's horizontal velocity 0, keeps the gait's speed
    (to 1e-6 m/s), and from any touchdown state lands with its own L* (the regulated stance:
    to rounding)."""
    from slipgait.analysis.stabilize import controlled_map, loop_hop_speed

    loop, _ = straight_loop
    chain = gait.problem.chain
    assert loop.base["landing_vx"] == 0.0 and loop.approach == 2e-4
    x_next, _ = controlled_map(loop, loop.nominal, np.zeros(0), ())
    np.testing.assert_allclose(x_next, loop.nominal, rtol=0, atol=1e-9)
    assert loop_hop_speed(loop) == pytest.approx(gait_metrics_of(gait.problem)["speed"], abs=1e-6)
    l_star = chain.angular_momentum_about_com(loop.nominal[:3], loop.nominal[3:])
    x = loop.nominal + np.array([0.0, 0.0, 0.0, 0.05, -0.05, 0.1])
    x2, _ = controlled_map(loop, x, np.zeros(0), ())
    assert chain.angular_momentum_about_com(x2[:3], x2[3:]) == pytest.approx(l_star, rel=1e-9)


def test_straight_landing_in_mujoco_default_contact(tmp_path):
    """The job's straight landing on MuJoCo's default contact at the default gait, 5 hops:
    every stance within the issue's bars (foot slip < 1 mm: observed <= 0.19 mm over 200 hops;
    force RMS <= 5 % of the SLIP's peak: observed 3.7 %; CoM RMS <= 1 mm: observed 0.1 mm), the
    controller on the leg impact with the straight approach, and the loop the feedback's."""
    from slipgait.jobs.validate import run_closed_loop_job

    s = run_closed_loop_job(
        default_config(), tmp_path / "v", hops=5, figures=False, animation=False
    )  # the default: straight_landing=None, with no feedback_design the straight landing
    assert s["hops_completed"] == 5 and s["failure"] is None and s["landing"] == "straight"
    assert "leg_impact_feedback" in s["stabilizer"]
    cs = s["controller_settings"]
    assert cs["impact_model"] == "leg" and cs["landing_clearance_m"] == 2e-4
    assert cs["momentum_gain_1_s"] == 1000.0
    rows = list(csv.DictReader((tmp_path / "v" / "hops.csv").open()))
    assert len(rows) == 5
    for r in rows:
        assert float(r["foot_slip_m"]) < 1e-3
        assert float(r["force_error_rms_rel"]) <= 0.05
        assert float(r["com_vs_slip_rms_m"]) <= 1e-3


def test_planned_landing_is_kept_as_an_option(tmp_path):
    """straight_landing=False: slipgait hop --stabilize's loop (the planned landing, the
    paper's stance: no momentum regulation, the plastic impact, no approach)."""
    from slipgait.jobs.validate import run_closed_loop_job

    s = run_closed_loop_job(
        default_config(), tmp_path / "v", hops=1, figures=False, animation=False,
        straight_landing=False,
    )  # fmt: skip
    assert s["landing"] == "planned" and "design_feedback" in s["stabilizer"]
    cs = s["controller_settings"]
    assert cs["impact_model"] == "plastic" and cs["landing_clearance_m"] == 0.0
    assert cs["momentum_gain_1_s"] == 0.0


# =============================================================================================
# 8. The straight landing over a speed schedule
# =============================================================================================


def test_scheduled_feedback_schedules_the_given_design():
    """jobs.hop.scheduled_feedback with the straight landing's designer: it is called once at
    each grid speed (0.2, 0.25, 0.3 m/s: the schedule's SCHEDULE_STEP grid), and every hop's
    feedback is that loop's (its inputs, its straight-down landing), interpolated between the
    two grid loops around the hop's speed."""
    from slipgait.analysis.stabilize import LEG_IMPACT_INPUTS, leg_impact_feedback
    from slipgait.jobs.hop import SCHEDULE_STEP, scheduled_feedback

    config = default_config()
    calls = []

    def design(g, control, previous=None):
        calls.append(round(gait_metrics_of(g.problem)["speed"], 3))
        return leg_impact_feedback(g, replace(control, landing_speed=0.07), 2e-4)

    assert SCHEDULE_STEP == 0.05
    at = scheduled_feedback(config, [(0.2, 2), (0.3, 5)], None, None, design=design)
    assert sorted(calls) == pytest.approx([0.2, 0.25, 0.3], abs=2e-3)  # library gaits' speeds
    fb = at(0)
    assert fb.inputs == LEG_IMPACT_INPUTS
    assert fb.base["landing_vx"] == 0.0 and fb.base["landing_vy"] == 0.07
    # the ramp's hop at 0.225 m/s: halfway between the 0.2 and 0.25 m/s grid loops
    speeds = at.speeds
    assert speeds[:5] == pytest.approx([0.2, 0.2, 0.225, 0.25, 0.275])
    mid = 0.5 * (at(0).nominal + at(3).nominal)
    assert at(2).nominal == pytest.approx(mid, abs=1e-12)
    assert np.max(np.abs(at(3).nominal - at(0).nominal)) > 1e-3  # two different loops


def test_straight_landing_over_a_speed_schedule_in_mujoco(tmp_path):
    """The job's default (straight) landing with --speed-schedule: the feedback gain-scheduled
    over the straight loops of the library's gaits, every stance within the issue's bars
    (observed 2026-12-15 over 0.2 -> 1.0 -> 0.2 m/s, 50/100/50 hops ramped at 0.015 m/s per
    hop: 200 of 200, slip <= 0.59 mm, force RMS 3.6 %; at the hop job's 0.025 it falls at
    hop 72)."""
    from slipgait.jobs.validate import run_closed_loop_job

    s = run_closed_loop_job(
        default_config(), tmp_path / "v", schedule=[(0.2, 3), (0.25, 3)], figures=False,
        animation=False,
    )  # fmt: skip
    assert s["landing"] == "straight" and "leg_impact_feedback" in s["stabilizer"]
    assert s["hops_requested"] == s["hops_completed"] == 6 and s["failure"] is None
    rows = list(csv.DictReader((tmp_path / "v" / "hops.csv").open()))
    speeds = [round(float(r["gait_speed_m_s"]), 3) for r in rows]
    assert speeds == [0.2, 0.2, 0.2, 0.225, 0.25, 0.25]  # the ramp of slipgait hop's schedule
    for r in rows:
        assert float(r["foot_slip_m"]) < 1e-3
        assert float(r["force_error_rms_rel"]) <= 0.05


def test_straight_loop_preload_guess_and_seed_pick_the_continuous_branch():
    """At 0.6 m/s the straight loop's fixed point solved from a zero preload is another branch
    (preload < 0; observed -0.013 where 0.55 and 0.75 m/s have +0.015 and +0.016); the job's
    preload guess and a neighbouring loop's seed both give the branch of the other speeds, and
    at 0.55 m/s (one branch only) the guess changes nothing beyond the solver's tolerance."""
    from slipgait.analysis.library import find_gait
    from slipgait.analysis.stabilize import controlled_leg_impact
    from slipgait.jobs.validate import STRAIGHT_LANDING_PRELOAD_GUESS as guess

    config = default_config()

    def gait_at(v):
        return find_gait(base=config.problem, request=replace(config.request, speed=v))

    g55, g60 = gait_at(0.55), gait_at(0.6)
    hold = config.control.hold_time
    plain = controlled_leg_impact(g60, 0.07, hold, 2e-4)
    guessed = controlled_leg_impact(g60, 0.07, hold, 2e-4, preload_guess=guess)
    l55 = controlled_leg_impact(g55, 0.07, hold, 2e-4)
    seeded = controlled_leg_impact(g60, 0.07, hold, 2e-4, seed=l55)
    assert plain.base["rest_length"] < 0.0
    assert 0.01 < guessed.base["rest_length"] < 0.02
    assert seeded.nominal == pytest.approx(guessed.nominal, abs=1e-8)
    # the continuous branch: the 0.6 m/s loop near the 0.55 m/s one, the other far from it
    assert np.max(np.abs(guessed.nominal - l55.nominal)) < 0.7
    assert np.max(np.abs(plain.nominal - l55.nominal)) > 1.5
    l55g = controlled_leg_impact(g55, 0.07, hold, 2e-4, preload_guess=guess)
    assert l55g.nominal == pytest.approx(l55.nominal, abs=1e-8)
