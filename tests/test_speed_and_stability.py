"""Fast gaits on request (issue 11) and sustained hopping with hop-to-hop feedback (issue 12).

Gaits come from :func:`slipgait.analysis.library.find_gait` (seeded from the shipped library of
the paper's robot); the feedback from :mod:`slipgait.analysis.stabilize`.  Tolerances are
stated at each assertion.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from slipgait.analysis.gaits import GaitRequest, solve_gait
from slipgait.analysis.library import find_gait, shipped_rows
from slipgait.analysis.periodic import GaitSolveFailure, find_periodic_gait, gait_vector
from slipgait.analysis.stabilize import ControlOptions, controlled, controlled_map, design_feedback
from slipgait.cli import main
from slipgait.engines import get_engine
from slipgait.hybrid.problem import TouchdownState
from slipgait.io.config import default_config
from slipgait.io.results import load_gait_problem
from slipgait.simulation.hop import Disturbances, simulate_hops_until_failure


@pytest.fixture(scope="module")
def fast_gait():
    return find_gait(speed=1.0)


# ------------------------------------------------------------------------- gaits at a speed
def test_gait_at_one_metre_per_second(fast_gait):
    g, m = fast_gait, fast_gait.metrics
    assert g.residual <= 1e-10  # eq. 11, the bound
    assert abs(m["speed"] - 1.0) <= 1e-3 * 1.0  # within 1e-3 relative of the request
    assert m["speed"] > 0  # forward
    # foot above the ground at every sampled instant of the flight, >= 5 mm at mid-flight
    assert m["min_clearance"] > 0 and m["mid_clearance"] >= 0.005 - 1e-9
    assert m["clearance_margin"] >= -1e-6  # the solver's clearance constraint holds
    assert m["friction"] <= 0.8 + 1e-6


def test_clearance_constraint_is_active_at_speed(fast_gait):
    """Without the constraint the cheapest gait would let the foot swing low: it binds."""
    assert "foot clearance" in fast_gait.binding
    loose = solve_gait(
        fast_gait.problem, GaitRequest(speed=1.0, clearance=0.0), seed=fast_gait.problem
    )
    # a looser clearance lowers the criterion (the constraint costs torque)
    assert loose.metrics["smooth_peak_tau"] < fast_gait.metrics["smooth_peak_tau"] - 1e-4


def test_backward_only_when_asked():
    g = find_gait(speed=-0.3)
    assert g.metrics["speed"] == pytest.approx(-0.3, rel=1e-6)
    fwd = find_gait(speed=0.3)
    assert fwd.metrics["speed"] == pytest.approx(0.3, rel=1e-6)


def test_library_rows_are_periodic_to_1e10():
    rows = shipped_rows(default_config().problem)
    assert rows is not None and len(rows) >= 20
    base = replace(default_config().problem, profile=replace(default_config().problem.profile,
                                                             kind="quintic"))  # fmt: skip
    engine = get_engine("fast")
    for r in rows[::5]:
        from slipgait.analysis.library import gait_from_row

        p = gait_from_row(base, r)
        res, met = engine.evaluate_gait(p, p.touchdown, p.flight_time)
        assert np.linalg.norm(res) <= 1e-10
        assert met[0] == pytest.approx(float(r["speed_m_s"]), abs=1e-8)


def test_unreachable_speed_exits_3_with_a_reason(tmp_path, capsys):
    code = main(["hop", "--speed", "6.0", "--no-figures", "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert code == 3
    assert "no gait at 6 m/s" in err and len(err.strip().splitlines()) == 1


def test_saved_gait_is_reproduced(tmp_path):
    out = tmp_path / "run"
    assert main(["hop", "--speed", "0.5", "--hops", "2", "--no-figures", "--out", str(out)]) == 0
    again = tmp_path / "again"
    args = ["hop", "--gait", str(out / "gait.json"), "--hops", "2", "--no-figures"]
    assert main([*args, "--out", str(again)]) == 0
    a = json.loads((out / "summary.json").read_text())["touchdown_states"]
    b = json.loads((again / "summary.json").read_text())["touchdown_states"]
    # 1e-10: the same gait (read back from its 17-digit JSON) run the same way
    assert np.max(np.abs(np.array(a) - np.array(b))) <= 1e-10
    problem = load_gait_problem(out / "gait.json", default_config().problem)
    assert problem.profile.kind == "quintic"


def test_run_directory_is_reproducible_from_its_config(tmp_path):
    out = tmp_path / "run"
    assert main(["hop", "--hops", "3", "--no-figures", "--out", str(out)]) == 0
    again = tmp_path / "again"
    cfg = str(out / "config.toml")
    assert main(["hop", "--config", cfg, "--no-solve", "--hops", "3", "--no-figures",
                 "--out", str(again)]) == 0  # fmt: skip
    a = json.loads((out / "summary.json").read_text())["touchdown_states"]
    b = json.loads((again / "summary.json").read_text())["touchdown_states"]
    assert np.max(np.abs(np.array(a) - np.array(b))) <= 1e-10


# --------------------------------------------------------------------- hop-to-hop feedback
@pytest.fixture(scope="module")
def default_loop():
    gait = find_periodic_gait(default_config().problem)
    loop = controlled(gait, ControlOptions().landing_speed)
    return gait, loop, design_feedback(loop)


def test_closed_loop_multipliers_inside_one_half(default_loop):
    _, _, fb = default_loop
    assert np.max(np.abs(fb.open_loop)) > 1.0  # the open loop is unstable
    assert np.max(np.abs(fb.closed_loop)) <= 0.5  # the bound


def _deviations(loop, fb, dx, hops):
    problem = replace(
        loop.gait.problem, flight_time=None, touchdown=TouchdownState.from_vector(loop.nominal + dx)
    )
    devs = []
    _, failure = simulate_hops_until_failure(
        problem, hops, feedback=fb, on_hop=lambda k, h, r: devs.append(r["deviation"]),
        keep=lambda k: False,
    )  # fmt: skip
    assert failure is None
    return np.array(devs)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_measured_decay_matches_the_closed_loop_multipliers(default_loop, sign):
    """Perturbations of both signs decay at the rate of the largest closed-loop multiplier."""
    _, loop, fb = default_loop
    lam = float(np.max(np.abs(fb.closed_loop)))
    dx = np.zeros(6)
    dx[3] = sign * 1e-3
    d = _deviations(loop, fb, dx, 10)
    # hops 2..6: the slowest mode dominates after two hops, and the deviation (>= 1e-7) is
    # well above the floor set by the loop's fixed point (solved to 1e-9), which hops 8, 9
    # reach; 25 %: the faster modes and the nonlinearity
    rate = float(np.exp(np.mean(np.diff(np.log(d[2:7])))))
    assert abs(rate - lam) <= 0.25 * lam
    assert d[-1] < 1e-3 * d[0]


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_simulated_deviation_follows_the_linearized_closed_loop(default_loop, sign):
    """Hop by hop, the simulated deviation is the linearized closed loop's ``(A - B K)^k dx``
    (a sharper check than a rate: the dominant multipliers can be a nearly repeated pair)."""
    from slipgait.analysis.stabilize import linearize

    _, loop, fb = default_loop
    a, b = linearize(loop, fb.inputs)
    dx = np.zeros(6)
    dx[4] = sign * 1e-3
    d = _deviations(loop, fb, dx, 8)
    x, lin = dx.copy(), []
    for _ in range(8):
        lin.append(np.linalg.norm(x))
        x = (a - b @ fb.gain) @ x
    # 2 %: the nonlinearity of a 1e-3 rad/s deviation (measured agreement ~0.3 %); hops 0..7
    # stay above the 1e-9 floor of the loop's fixed point
    np.testing.assert_allclose(d, lin, rtol=0.02)


def test_noisy_run_keeps_hopping(default_loop):
    _, loop, fb = default_loop
    problem = replace(
        loop.gait.problem, flight_time=None, touchdown=TouchdownState.from_vector(loop.nominal)
    )
    devs = []
    _, failure = simulate_hops_until_failure(
        problem, 150, feedback=fb, disturbances=Disturbances(1e-3, 1e-2, seed=3),
        on_hop=lambda k, h, r: devs.append(r), keep=lambda k: False,
    )  # fmt: skip
    assert failure is None and len(devs) == 150
    # every hop passes the core checks: tracking, ground force against the SLIP's
    assert max(r["max_tracking_error_m"] for r in devs) <= 1e-7
    assert max(r["max_grf_error_N"] for r in devs) <= 1e-4
    dev = np.array([r["deviation"] for r in devs])
    # near the gait the deviation stays at the noise's own size (sqrt(3) 1e-2 rad/s per hop;
    # measured median 0.025) ...
    assert np.median(dev) < 0.05
    # ... and stays within 0.5 (measured at most 0.23 over these 150 hops and over 1,000 hops
    # with seed 1)
    assert dev.max() < 0.5


def _fd(fun, x, j, h):
    e = np.zeros(x.size)
    e[j] = h
    return (fun(x + e) - fun(x - e)) / (2 * h)


def test_at_rest_touchdown_is_not_differentiable_the_planned_one_is(default_loop):
    """The paper's foot lands at rest: a grazing contact, the event-based map's central
    differences depend on the step (it scales like sqrt).  With the planned landing the
    touchdown is the plan's end and the map is smooth: two steps agree."""
    gait, loop, _ = default_loop
    engine = get_engine("fast")
    base = replace(gait.problem, flight_time=None)

    def event_map(x):
        hop = engine.hop(replace(base, touchdown=TouchdownState.from_vector(x)))
        td = hop.next_touchdown
        dq, _ = gait.problem.chain.foot_impact(
            np.array(td["theta"]), np.array(td["dtheta"]), np.array(td["foot_velocity"])
        )
        return np.concatenate((td["theta"], dq))

    x = gait.touchdown.vector
    a, b = _fd(event_map, x, 3, 1e-6), _fd(event_map, x, 3, 1e-4)
    assert np.max(np.abs(a - b)) > 0.5 * np.max(np.abs(b))  # not a derivative

    def planned(x):
        return controlled_map(loop, x, np.zeros(0), ())[0]

    a, b = _fd(planned, loop.nominal, 3, 1e-6), _fd(planned, loop.nominal, 3, 1e-4)
    # 1e-3 relative: truncation ~ h^2 and round-off ~ 1e-13 / h for these steps
    assert np.max(np.abs(a - b)) <= 1e-3 * np.max(np.abs(b))


def test_failing_run_keeps_its_hops(tmp_path, capsys):
    out = tmp_path / "fail"
    code = main(["hop", "--no-solve", "--hops", "5", "--no-figures", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 3 and "hops 0..2 written" in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["hops_completed"] == 3 and summary["failure"]["hop"] == 3
    assert len((out / "hops.csv").read_text().strip().splitlines()) == 1 + 3


def test_stabilized_cli_run(tmp_path):
    out = tmp_path / "st"
    args = ["hop", "--stabilize", "--hops", "30", "--noise", "1e-3", "1e-2", "--no-figures"]
    assert main([*args, "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    g = json.loads((out / "gait.json").read_text())
    assert s["stabilized"] and s["hops_completed"] == 30
    assert max(m["abs"] for m in s["closed_loop_multipliers"]) <= 0.5
    assert g["stable_closed_loop"] is True and not g["stable"]
    assert len((out / "hops.csv").read_text().strip().splitlines()) == 31
    assert math.isfinite(s["max_deviation_from_gait"])
    assert s["disturbances"]["noise_theta_rad"] == 1e-3 and s["disturbances"]["seed"] == 0


def test_stabilized_cli_run_over_a_known_step(tmp_path):
    """--ground-step with --known-steps: the run records both and lands on the step."""
    out = tmp_path / "step"
    args = ["hop", "--stabilize", "--hops", "12", "--ground-step", "3:0.005", "--known-steps"]
    assert main([*args, "--no-figures", "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["hops_completed"] == 12
    assert s["disturbances"]["ground_steps_m"] == {"3": 0.005}
    assert s["disturbances"]["known_steps"] is True
    rows = (out / "hops.csv").read_text().strip().splitlines()
    ground = rows[0].split(",").index("ground_m")
    assert float(rows[-1].split(",")[ground]) == pytest.approx(0.005, abs=1e-12)


def test_solver_refuses_an_infeasible_torque_limit():
    """0.1 N m is far below the least peak torque of any gait at 0.5 m/s (about 0.9 N m)."""
    g = find_gait(speed=0.5)
    with pytest.raises(GaitSolveFailure, match="torque limit"):
        solve_gait(g.problem, GaitRequest(speed=0.5, torque_limit=0.1), seed=g.problem)


def test_gait_vector_round_trip(fast_gait):
    x = gait_vector(fast_gait.problem)
    assert x.size == 11 and x[6] == fast_gait.flight_time


# ------------------------------------------------------------- after the plan's end: the hold
def test_hold_after_plan_end_closed_form():
    """Past T_f the joints stop with time constant h: q = q_T + q'_T h (1 - e^{-s/h}) (the
    closed form of control.flight's docstring), continuous in value and rate at T_f."""
    from slipgait.control.flight import FlightProfile

    prof = FlightProfile(kind="cubic", hold_time=0.01)
    plan = prof.plan(np.array([0.3, -0.5]), np.array([1.0, -2.0]), np.array([0.2, -0.4]),
                     np.array([3.0, -4.0]), 0.1)  # fmt: skip
    q_t, dq_t, _ = replace(plan, hold=0.0).evaluate(0.1)
    np.testing.assert_allclose(dq_t, [3.0, -4.0], atol=1e-12)  # the plan's end rate
    for s in (1e-9, 0.005, 0.01, 0.05):
        q, dq, ddq = plan.evaluate(0.1 + s)
        e = math.exp(-s / 0.01)
        # 1e-12: rounding of a handful of operations on numbers of order 1
        np.testing.assert_allclose(q, q_t + dq_t * 0.01 * (1 - e), atol=1e-12)
        np.testing.assert_allclose(dq, dq_t * e, atol=1e-12)
        np.testing.assert_allclose(ddq, -dq_t * e / 0.01, atol=1e-9)
    # before T_f the hold changes nothing
    for tau in (0.0, 0.05, 0.1):
        np.testing.assert_array_equal(
            plan.evaluate(tau)[0], replace(plan, hold=0.0).evaluate(tau)[0]
        )


def test_hold_on_both_engines_and_a_lower_ground():
    """A foot that reaches a 5 mm lower ground after its plan's end: the two engines (the
    compiled kernel's hold and the reference profile's) land it at the same state."""
    from slipgait.control.flight import FlightProfile

    base = default_config().problem
    prof = FlightProfile(hold_time=0.01)
    tds = []
    for engine in ("fast", "reference"):
        p = replace(base, profile=prof, ground_height=-0.005,
                    options=replace(base.options, engine=engine))  # fmt: skip
        hop = get_engine(engine).hop(p)
        assert hop.residual["touchdown_time_minus_plan_s"] > 1e-3  # it lands after the plan
        td = hop.next_touchdown
        tds.append(np.concatenate((td["theta"], td["dtheta"], td["foot_velocity"])))
    # 1e-7: both integrate to rtol 1e-11 with different step sequences and event solvers
    np.testing.assert_allclose(tds[0], tds[1], atol=1e-7)
    # the leg stopped: the foot arrives at the body's speed, not the plan's (at rest)
    assert np.linalg.norm(tds[0][6:]) > 0.1


def test_a_step_up_the_foot_never_clears_trips():
    """The default gait's foot rises 6.6 mm: a 1 cm step up is a wall, reported as such (with
    the hold, so that the leg does not swing up again after its plan's end)."""
    from slipgait.control.flight import FlightProfile
    from slipgait.errors import SimulationFailure

    base = replace(default_config().problem, profile=FlightProfile(hold_time=0.01))
    with pytest.raises(SimulationFailure) as err:
        get_engine("fast").hop(replace(base, ground_height=0.01))
    assert err.value.kind == "foot_trips"


# --------------------------------------------------------------------- tracking within a stance
@pytest.mark.parametrize("lam", [None, 60.0])
def test_tracking_error_left_at_takeoff_matches_eq24(lam):
    """The feedback linearization is exact, so a stance started off the SLIP leaves the error
    that e'' + Kd e' + Kp e = 0 predicts over the stance time: (2 e^{-2T} - e^{-4T}) for the
    paper's poles -2, -4; (1 + 60 T) e^{-60 T} for a double pole at -60 1/s."""
    from slipgait.analysis.tracking import critically_damped, tracking_response
    from slipgait.control.sync import SyncGains

    problem = find_periodic_gait(default_config().problem).problem
    gains = SyncGains() if lam is None else critically_damped(lam)
    r = tracking_response(problem, gains, (0.001, 0.01, 0.0, 0.0))
    t = r.stance_time
    expected = (
        2 * math.exp(-2 * t) - math.exp(-4 * t)
        if lam is None
        else (1 + lam * t) * math.exp(-lam * t)
    )
    # 1e-7: the stance is integrated to rtol 1e-11; the error is 1e-3..1e-2 of the state
    np.testing.assert_allclose(r.remaining, [expected, expected], rtol=1e-7)
    np.testing.assert_allclose(r.initial, [-0.001, -0.01], rtol=1e-9)
    if lam is None:
        assert r.remaining[0] > 0.95  # the paper's gains leave almost all of it
    else:
        assert r.remaining[0] < 0.15


def test_the_transversal_loop_keeps_the_gaits_speed():
    """The loop's fixed point has two more unknowns than the map's six equations (landing vx,
    preload): it must be the one at the gait's own speed and hop height (an unconstrained
    solve slid to -0.19 m/s at the default gait).  Speed measured on the event-based hop of
    the loop's fixed point."""
    gait = find_periodic_gait(default_config().problem)
    loop = controlled(gait, 0.02)
    problem = replace(
        gait.problem,
        touchdown=TouchdownState.from_vector(loop.nominal),
        landing_speed=loop.base["landing_vy"],
        landing_vx=loop.base["landing_vx"],
        rest_length_scale=1.0 + loop.base["rest_length"],
        profile=replace(gait.problem.profile, hold_time=0.01),
    )
    hop = get_engine("fast").hop(problem)
    speed = hop.next_touchdown["foot_position"][0] / hop.cycle_time
    ref = get_engine("fast").hop(gait.problem)
    v_gait = ref.next_touchdown["foot_position"][0] / ref.cycle_time
    # 1e-6 relative: the fixed point is solved to 1e-9 (speed residual scaled by 0.1 m/s)
    assert speed == pytest.approx(v_gait, rel=1e-6)
    assert speed > 0.1


# ------------------------------------------------ robustness of the feedback (issue 12's bars)
def test_planned_loop_leaves_out_the_inert_inputs(default_loop):
    """With a planned landing the target rates and the flight time are re-solved at every
    takeoff: their columns of B vanish, so the design leaves them out."""
    from slipgait.analysis.stabilize import PLANNED_INPUTS, linearize

    _, loop, fb = default_loop
    _, b = linearize(loop, ("target_dtheta1", "target_dtheta2", "flight_time"))
    _, b_used = linearize(loop, PLANNED_INPUTS)
    # 1e-7 of the used inputs' columns: the re-solved landing lands at the same point to the
    # solver's 1e-12 m, m/s, which a central difference over 2e-7 s (flight time) turns into
    # ~1e-6 (measured 1.0e-6 against 53)
    assert np.max(np.abs(b)) <= 1e-7 * np.max(np.abs(b_used))
    assert fb.inputs == PLANNED_INPUTS


@pytest.fixture(scope="module")
def fast_loop(fast_gait):
    loop = controlled(fast_gait, ControlOptions().landing_speed)
    return loop, design_feedback(loop)


@pytest.mark.slow
@pytest.mark.parametrize("which", ["default", "1.0 m/s"])
@pytest.mark.parametrize("entry", [3, 4, 5])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_recovers_from_ten_percent_of_a_touchdown_rate(default_loop, fast_loop, which, entry,
                                                       sign):  # fmt: skip
    """+-10 % of each touchdown rate (issue 12): 30 hops, no failure, back on the gait."""
    loop, fb = (default_loop[1], default_loop[2]) if which == "default" else fast_loop
    dx = np.zeros(6)
    dx[entry] = 0.1 * sign * loop.nominal[entry]
    d = _deviations(loop, fb, dx, 30)
    assert len(d) == 30
    # recovered: the 1e-3; measured 1e-11..3e-8 (the closed loop contracts by <= 0.3
    # per hop once near, down to the landing solver's 1e-12)
    assert d[-1] < 1e-6
    assert max(abs(m) for m in fb.closed_loop) <= 0.5


@pytest.mark.parametrize("thigh", [-0.15, 0.0, 0.15])
def test_planned_landing_lifts_a_swing_that_would_scuff(fast_loop, monkeypatch, thigh):
    """The 1.0 m/s loop commanded to land with the shank 0.15 rad further back and the foot
    at rest: the plan takes the foot through the ground before its end (measured: 14-29 ms
    early), so the planned landing lifts the swing (quintic offsets) and the foot lands where
    the plan ends."""
    import slipgait.hybrid.engine as hybrid_engine
    from slipgait.analysis.stabilize import hop_problem

    loop, _ = fast_loop
    u = {"target_theta1": -0.15, "target_theta2": thigh, "landing_vy": -loop.base["landing_vy"]}
    problem = hop_problem(loop, loop.nominal, u)
    engine = get_engine("fast")
    hop = engine.hop(problem)
    # the plan's end within 1e-6 s (the landing is solved to 1e-12 m, m/s)
    assert abs(hop.residual["touchdown_time_minus_plan_s"]) <= 1e-6
    monkeypatch.setattr(hybrid_engine, "CLEARANCE_ROUNDS", 0)
    unlifted = engine.hop(problem)
    assert unlifted.residual["touchdown_time_minus_plan_s"] < -1e-3  # it scuffs without


def test_a_run_reusing_landing_jacobians_is_reproducible(default_loop):
    """Within a run each planned landing starts from the previous one's Jacobian: the run is
    the same whatever ran before it, and each hop agrees with a hop solved afresh."""
    _, loop, fb = default_loop
    problem = replace(
        loop.gait.problem, flight_time=None, touchdown=TouchdownState.from_vector(loop.nominal)
    )
    runs = []
    for _ in range(2):
        hops, failure = simulate_hops_until_failure(
            problem, 8, feedback=fb, disturbances=Disturbances(1e-3, 1e-2, seed=5)
        )
        assert failure is None
        runs.append(np.array([h.next_touchdown["dtheta"] for h in hops]))
    np.testing.assert_array_equal(runs[0], runs[1])
    engine = get_engine("fast")
    for h in hops[3:6]:
        fresh = engine.hop(h.problem)  # outside a run: a fresh Jacobian
        # 1e-9: both landings are solved to 1e-12 m and m/s; the stance amplifies little
        np.testing.assert_allclose(
            fresh.next_touchdown["dtheta"], h.next_touchdown["dtheta"], atol=1e-9
        )


# ------------------------------------------------------------------------ known ground steps
@pytest.mark.parametrize("which", ["default", "1.0 m/s"])
@pytest.mark.parametrize("height", [0.005, -0.005])
def test_a_known_ground_step_is_recovered(default_loop, fast_loop, which, height):
    """A +-5 mm step at hop 3 that the planned landing knows (issue 12's bar): the foot lands
    on the step where its plan ends, and the loop returns to the gait.  (Met blind, a step up
    makes the default and the 1.0 m/s gait fall: README, "Sustained hopping".)"""
    loop, fb = (default_loop[1], default_loop[2]) if which == "default" else fast_loop
    problem = replace(
        loop.gait.problem, flight_time=None, touchdown=TouchdownState.from_vector(loop.nominal)
    )
    records = []
    hops, failure = simulate_hops_until_failure(
        problem, 30, feedback=fb, disturbances=Disturbances(steps={3: height}, known_steps=True),
        on_hop=lambda k, h, r: records.append(r), keep=lambda k: k == 3,
    )  # fmt: skip
    assert failure is None and len(records) == 30
    step_hop = hops[0]
    # the landing on the step at the plan's end: solved to 1e-12 m, m/s; 1e-6 s allows the
    # event location's tolerance
    assert abs(step_hop.residual["touchdown_time_minus_plan_s"]) <= 1e-6
    assert records[3]["ground_m"] == pytest.approx(height, abs=1e-12)
    assert records[-1]["ground_m"] == pytest.approx(height, abs=1e-12)  # a step, not a bump
    # recovered: the 1e-3 (measured 1e-10..2e-9)
    assert records[-1]["deviation"] < 1e-6


def test_planned_ground_height_zero_is_the_takeoff_ground(default_loop):
    """planned_ground_height = 0 plans the landing exactly as before it existed: the same
    problem with and without the field set to 0.0 gives the same hop, bit for bit."""
    _, loop, fb = default_loop
    from slipgait.analysis.stabilize import hop_problem

    p = hop_problem(loop, loop.nominal, {})
    a = get_engine("fast").hop(p)
    b = get_engine("fast").hop(replace(p, planned_ground_height=0.0))
    assert a.next_touchdown["dtheta"] == b.next_touchdown["dtheta"]
    assert a.problem.flight_time_offset == b.problem.flight_time_offset


# ------------------------------------------------------------------------- blind ground steps
def _blind_step(loop, fb, height, hops=30):
    """30 hops with a step of ``height`` at hop 3 that the planned landing does not know: the
    records, the failure, and the stepped hop (hop 3)."""
    problem = replace(
        loop.gait.problem, flight_time=None, touchdown=TouchdownState.from_vector(loop.nominal)
    )
    records = []
    hops_kept, failure = simulate_hops_until_failure(
        problem, hops, feedback=fb, disturbances=Disturbances(steps={3: height}),
        on_hop=lambda k, h, r: records.append(r), keep=lambda k: k == 3,
    )  # fmt: skip
    return records, failure, hops_kept[0]


def test_a_blind_step_down_is_recovered_at_one_metre_per_second(fast_loop):
    """A -5 mm step met blind at 1.0 m/s (issue 12's bar; README "Sustained hopping"): the
    plan ends 5 mm above the ground, the leg holds its posture (``[control] hold_time``) and
    the foot lands later, faster; the loop returns to the gait within 30 hops."""
    loop, fb = fast_loop
    records, failure, step_hop = _blind_step(loop, fb, -0.005)
    assert failure is None and len(records) == 30
    # the foot meets the lower ground after its plan's end (measured +16.2 ms), falling faster
    # than the planned 0.1 m/s (measured 0.50 m/s)
    assert step_hop.residual["touchdown_time_minus_plan_s"] > 5e-3
    assert -step_hop.next_touchdown["foot_velocity"][1] > 2 * loop.base["landing_vy"]
    assert records[4]["deviation"] > 1.0  # a real disturbance (measured 2.6, rad and rad/s)
    # recovered: the 1e-3 (as benchmarks/sustained.py judges it)
    assert records[-1]["deviation"] < 1e-3


def test_a_blind_step_up_meets_the_slow_end_of_the_default_swing(default_loop):
    """Why a blind +5 mm step makes the default gait fall (README "Sustained hopping", "does
    not show"): its foot descends at 0.1-0.2 m/s over the swing's last 40 ms, so it meets a
    step 5 mm higher about 31 ms before its plan ends, while the thigh still swings at ~9
    rad/s: the touchdown posture is 0.1-0.3 rad off the gait's, far outside the basin
    measured along each angle (0.13-0.2 rad), and the stance on the step diverges (its zero
    dynamics, measured 2026-12-15)."""
    _, loop, fb = default_loop
    _, _, step_hop = _blind_step(loop, fb, 0.005, hops=4)
    early = -step_hop.residual["touchdown_time_minus_plan_s"]
    assert 0.02 < early < 0.045  # measured 31.3 ms; a 5 mm step at 0.1 m/s would be 50 ms
    posture = np.array(step_hop.next_touchdown["theta"]) - loop.nominal[:3]
    assert np.max(np.abs(posture)) > 0.2  # measured (-0.089, +0.316, -0.245) rad


# ------------------------------------------------------------------ the landing window
WINDOW = {
    "landing_window": 0.004,
    "landing_speed": 0.4,
    "surprise_time": 0.002,
    "far_rho": 3000.0,
    "window_free_thigh": True,
}
"""The landing-window setting measured for blind steps at every gait (README "Sustained
hopping"; benchmarks/sustained.py's LANDING_WINDOW)."""


@pytest.fixture(scope="module")
def window_loop():
    from slipgait.analysis.stabilize import stabilizing_feedback

    gait = find_periodic_gait(default_config().problem)
    return stabilizing_feedback(gait, ControlOptions(stabilize=True, **WINDOW))


@pytest.fixture(scope="module")
def fast_window_loop(fast_gait):
    from slipgait.analysis.stabilize import stabilizing_feedback

    return stabilizing_feedback(fast_gait, ControlOptions(stabilize=True, **WINDOW))


def test_landing_window_descends_steadily_on_both_engines():
    """The window's foot path (control.flight.landing_window_plan): from 8 mm above the
    touchdown point the foot comes down at the planned velocity, reaches the ground at the
    plan's end, and a 5 mm lower ground is met on the continued descent ~12.5 ms later at
    about the same velocity; the two engines agree on that touchdown."""
    gait = find_periodic_gait(default_config().problem)
    base = replace(
        gait.problem,
        profile=replace(gait.problem.profile, landing_window=0.008, window_overrun=0.008),
        landing_speed=0.4, landing_vx=0.0, target=gait.touchdown,
    )  # fmt: skip
    tds = []
    for engine in ("fast", "reference"):
        p = replace(base, ground_height=-0.005, options=replace(base.options, engine=engine))
        hop = get_engine(engine).hop(p)
        plan = hop.plan
        assert plan.window_start > 0.0
        # the window starts h / v = 20 ms before the plan's end (to round-off)
        assert abs(plan.duration - plan.window_start - 0.02) < 1e-12
        late = hop.residual["touchdown_time_minus_plan_s"]
        # 5 mm at 0.4 m/s: 12.5 ms; 1 ms allowed for the path's fit and the torso's estimate
        assert abs(late - 0.0125) < 1e-3
        sol = hop.flight.raw.sol
        for tau in np.linspace(plan.window_start, plan.duration + 0.9 * late, 9):
            v = sol(tau)[4:6]  # foot velocity (FLIGHT layout)
            # steady: within 0.05 m/s of the planned (0, -0.4) over the window and past it
            assert np.max(np.abs(v - (0.0, -0.4))) < 0.05
        td = hop.next_touchdown
        tds.append(np.concatenate((td["theta"], td["dtheta"], td["foot_velocity"])))
    # 1e-7: both integrate to rtol 1e-11 with different step sequences and event solvers
    np.testing.assert_allclose(tds[0], tds[1], atol=1e-7)


@pytest.mark.parametrize("which", ["default", "1.0 m/s"])
@pytest.mark.parametrize("height", [0.005, -0.005])
def test_a_blind_step_is_recovered_with_the_landing_window(window_loop, fast_window_loop, which,
                                                           height):  # fmt: skip
    """Issue 12's blind +-5 mm step, at the default gait and at 1.0 m/s with one window
    setting (README "Sustained hopping"): the foot meets the step on its steady 0.4 m/s
    descent, about 12.5 ms from the plan's end (not 31 ms early as without the window; 5 mm
    at 0.4 m/s), the loop completes 30 hops and ends within 1e-3 of its fixed point (the bar
    as benchmarks/sustained.py judges it).  Measured 2026-12-15: -12.7 / +11.7 ms at the
    default gait, -12.3 / +13.2 ms at 1.0 m/s; final deviations 2e-11 to 8e-9."""
    loop, fb = window_loop if which == "default" else fast_window_loop
    records, failure, step_hop = _blind_step(loop, fb, height)
    assert failure is None and len(records) == 30
    off = step_hop.residual["touchdown_time_minus_plan_s"]
    # 12.5 ms, 2 ms for the path's fit and the CoM's fall past the plan's end
    assert abs(abs(off) - 0.0125) < 2e-3 and np.sign(off) == -np.sign(height)
    assert records[4]["deviation"] > 0.3  # a real disturbance (measured 0.39-1.2)
    assert records[-1]["deviation"] < 1e-3


def test_the_fast_window_loop_solves_the_target_thigh(fast_gait, fast_window_loop):
    """At 1.0 m/s the window loop exists only with the target thigh a free variable of its
    fixed point (without it the solve stops at residual 4e-3 to 2e-2, measured 2026-12-15):
    the target thigh moves off the gait's touchdown angle (measured +0.112 rad); the loop
    lands as planned (0.4 m/s, in the 4 mm window) and meets issue 12's multiplier bar."""
    loop, fb = fast_window_loop
    assert loop.landing_speed == 0.4 and loop.gait.problem.profile.landing_window == 0.004
    assert abs(loop.target[1] - fast_gait.touchdown.vector[1]) > 1e-2
    assert np.max(np.abs(fb.closed_loop)) <= 0.5  # measured 0.208


def test_a_window_hop_far_from_the_gait_falls_back_to_the_plain_planned_landing(
    fast_window_loop,
):
    """+10 % of dtheta1 at 1.0 m/s: no windowed plan of the first hop lands as asked (the
    solve misses by 8 mm, measured 2026-12-15), so the planned landing drops the window and
    plans the plain landing: the foot still lands at the plan's end (before, the unadjusted
    plan landed it 25 ms late and the next stance had no flight), and the loop recovers."""
    loop, fb = fast_window_loop
    x = loop.nominal.copy()
    x[3] *= 1.1
    problem = replace(loop.gait.problem, flight_time=None, touchdown=TouchdownState.from_vector(x))
    records = []
    kept, failure = simulate_hops_until_failure(
        problem, 30, feedback=fb, on_hop=lambda k, h, r: records.append(r),
        keep=lambda k: k == 0,
    )  # fmt: skip
    assert failure is None and len(records) == 30
    first = kept[0]
    assert first.plan.window_start == 0.0  # the window dropped
    assert abs(first.residual["touchdown_time_minus_plan_s"]) < 1e-9  # lands where planned
    assert records[-1]["deviation"] < 1e-3


def test_landing_window_flight_keeps_the_angular_momentum_on_both_engines():
    """In flight nothing acts about the CoM, so its angular momentum must stay constant.  The
    window's profile is only C^2 at its start T_w (the joints' third derivative jumps): both
    engines restart the flight's integration there (hybrid.engine: _flight_to_plan_end, the
    touchdown flight's restarts), as a step across it loses DOP853's error control.  Measured
    2026-12-15 on this hop (a 5 mm lower ground: the flight crosses T_w and the plan's end):
    relative drift 2.9e-9 stepping across T_w, 1.2e-12 (fast) and 1.8e-12 (reference) with
    the restart, 1.0e-12 without a window; bound 1e-10."""
    gait = find_periodic_gait(default_config().problem)
    base = replace(
        gait.problem,
        profile=replace(gait.problem.profile, landing_window=0.008, window_overrun=0.008),
        landing_speed=0.4, landing_vx=0.46, target=gait.touchdown, ground_height=-0.005,
    )  # fmt: skip
    for engine in ("fast", "reference"):
        p = replace(base, options=replace(base.options, engine=engine))
        eng = get_engine(engine)
        hop = eng.hop(p)
        tw = hop.plan.window_start
        assert tw > 0.0 and tw in hop.flight.raw.t  # a step ends exactly at the window's start
        stance = hop.stance.final_state
        n = p.chain.n
        to_plan_end, _ = eng.flight(p, stance[:n], stance[n : 2 * n], 0.0, 0.0, until="plan_end")
        for f in (hop.flight, to_plan_end):
            ts = np.linspace(f.raw.t[0], f.raw.t[-1], 801)
            moments = []
            for t in ts:
                q, dq, _ = f.model.full_state(t, f.raw.sol(t))
                moments.append(p.chain.angular_momentum_about_com(q, dq))
            assert np.ptp(moments) < 1e-10 * np.max(np.abs(moments))


def test_a_window_loop_whose_landing_falls_back_is_refused(fast_gait):
    """At 1.0 m/s a 6 mm window with a 0.2 m/s landing and no horizontal landing velocity
    (the fixed point's start) has no plan that lands as asked (the best found ends 1 mm above
    the ground nearly at rest, measured 2026-12-15), so every planned landing falls back
    to the unadjusted plan, which lands at rest: the solver's "fixed point" was then the gait's
    own state with no impact, a loop without its window.  controlled refuses it, whether its
    solve stops on such a point (refused by the check of the nominal hop's landing: "landing
    window") or, as since the windowless planned landing is the first fallback, stops short
    of any fixed point (measured 2026-12-15: residual 2e-3)."""
    with pytest.raises(GaitSolveFailure, match="no periodic gait with a 0.2 m/s landing"):
        controlled(fast_gait, 0.2, None, 0.01, (0.006, 0.008))


def test_a_loop_whose_hops_fail_at_the_solve_end_is_refused_not_raised(monkeypatch):
    """A loop whose hop fails at every trial point (here forced: the fixed-point residual
    raises) has no fixed point: controlled raises GaitSolveFailure, so that
    stabilizing_feedback goes on to its fallback landings, and stabilizing_feedback raises the
    GaitSolveFailure when none has one (the residual at the solve's end point used to be
    evaluated again, and its SimulationFailure escaped both)."""
    from slipgait.analysis import stabilize
    from slipgait.errors import SimulationFailure

    gait = find_periodic_gait(default_config().problem)
    tried = []

    def failing(loop, x, speed0, apex0):
        tried.append(loop.landing_speed)
        raise SimulationFailure("integration_failed", "flight", 0.0, "forced")

    monkeypatch.setattr(stabilize, "_loop_residual", failing)
    with pytest.raises(GaitSolveFailure, match="no periodic gait with a 0.1 m/s landing"):
        controlled(gait, 0.1)
    tried.clear()
    with pytest.raises(GaitSolveFailure):
        stabilize.stabilizing_feedback(gait, ControlOptions(stabilize=True))
    # the configured 0.1 m/s landing and then every fallback were tried
    assert sorted(set(tried)) == sorted({0.1, *stabilize.LANDING_FALLBACKS})


def test_a_window_loop_whose_nominal_hop_drops_its_window_is_refused(window_loop, monkeypatch):
    """The planned landing's first fallback, where no windowed plan lands as asked, is the
    plain planned landing (the window dropped): it lands at the asked velocity, so the check of
    the loop's nominal hop must see the dropped window itself (forced here: every planned
    landing drops it) and refuse the loop."""
    from slipgait.analysis import stabilize
    from slipgait.hybrid.engine import Engine

    loop, _ = window_loop
    landing = Engine.planned_landing

    def dropping(self, problem, q, dq, t0):
        plain = replace(problem, profile=replace(problem.profile, landing_window=0.0))
        return landing(self, plain, q, dq, t0)

    stabilize._check_lands_at_plan_end(loop, loop.landing_speed)  # as found: windowed, passes
    monkeypatch.setattr(Engine, "planned_landing", dropping)
    with pytest.raises(GaitSolveFailure, match="falls back \\(without the window"):
        stabilize._check_lands_at_plan_end(loop, loop.landing_speed)


def test_window_rates_move_the_foot_and_keep_the_momentum():
    """The landing window's compiled rate solve (control.flight._window_rates, numba) against
    the chain's own kinematics (models.chain: com_velocity, angular_momentum_about_com, an
    independent numpy implementation tested against sympy): the CoM moves relative to the foot
    at v_c - v_f and the angular momentum about the CoM is L, at random postures.  1e-12:
    round-off of a 3 x 3 solve with O(1) entries and rates of O(10) rad/s."""
    from slipgait.control.flight import _window_matrix, _window_rates

    chain = default_config().problem.chain
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform(-0.8, 0.8, 3)
        vc, vf = rng.normal(0.0, 1.0, 2), rng.normal(0.0, 1.0, 2)
        mom = float(rng.normal(0.0, 0.02))
        dq = _window_rates(chain, q, vc, vf, mom)
        np.testing.assert_allclose(chain.com_velocity(q, dq), vc - vf, atol=1e-12)
        assert abs(chain.angular_momentum_about_com(q, dq) - mom) < 1e-12
        # the matrix itself, as the window's plan evaluates the takeoff's CoM velocity and
        # momentum with it
        rows = _window_matrix(chain.length, chain.d, chain.m, chain.inertia, q) @ dq
        np.testing.assert_allclose(rows[:2], chain.com_velocity(q, dq), atol=1e-13)
        assert abs(rows[2] - chain.angular_momentum_about_com(q, dq)) < 1e-13


def test_the_window_loop_map_is_smooth_for_both_signs():
    """A landing-window loop's hop-to-hop map near its fixed point must not jump: at 0.5 m/s
    (the one setting, 4 mm window) +-1e-3 rad/s of dtheta1 give deviations after one hop
    within 20 % of each other (measured 2026-12-15: 1.95e-4 and 1.92e-4).  Before
    engine.WINDOW_DIP_TOLERANCE the nominal swing touched the window's start and the
    negative sign dipped 5 micrometres below it, lifted the swing 12 times and deviated by
    0.34 after one hop."""
    from slipgait.analysis.stabilize import stabilizing_feedback

    loop, fb = stabilizing_feedback(find_gait(speed=0.5), ControlOptions(stabilize=True, **WINDOW))
    after = []
    for sign in (1.0, -1.0):
        dx = np.zeros(6)
        dx[3] = sign * 1e-3
        after.append(_deviations(loop, fb, dx, 2)[1])
    assert after[0] < 1e-3 and after[1] < 1e-3  # both contract (measured ~0.19 per hop)
    assert abs(after[0] - after[1]) < 0.2 * max(after)
