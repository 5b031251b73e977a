"""The Python API (issue 15 item 3): slipgait.find_gait, slipgait.simulate, slipgait.load.

What is checked against what:

* ``simulate(find_gait())`` against the directory ``slipgait hop`` writes, read with pandas
  and json (not with the API's reader): same columns, same numbers.  Both are the same engine
  on the same gait, so they agree to the 15 significant digits of the CSV files.
* ``load(DIR)`` against the same files, and ``simulate(load(DIR).gait)`` against the
  trajectory on disk (the gait survives the round trip through gait.json).
* The feedback: the deviation from the gait shrinks hop over hop with ``stabilize`` and grows
  at the rate of the largest Floquet multiplier without it (multipliers computed by
  analysis.periodic from the plan-end map; the deviations measured on the event-based hops).
* The README's "Python API" block runs as printed.
"""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import slipgait
from slipgait.cli import main
from slipgait.errors import ConfigError, SimulationFailure
from slipgait.hybrid.problem import HopProblem, TouchdownState
from slipgait.models.chain import PlanarChain
from slipgait.viz.figures import FIGURE_FILES

ROOT = Path(__file__).resolve().parents[1]

CSV_RTOL = 1e-10
"""Same engine, same gait, same machine: equal up to the CSV's 15 significant digits (5e-15
relative); 1e-10 leaves room for the last digits of the solver path and nothing else."""


@pytest.fixture(scope="module")
def hop_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("api") / "hop"
    assert main(["hop", "--out", str(out), "--no-figures"]) == 0
    return out


@pytest.fixture(scope="module")
def default_run():
    return slipgait.simulate(slipgait.find_gait())


@pytest.fixture(scope="module")
def fast_gait():
    return slipgait.find_gait(speed=1.0)


def _assert_same_table(ours: pd.DataFrame, disk: pd.DataFrame) -> None:
    assert list(ours.columns) == list(disk.columns)
    assert len(ours) == len(disk)
    for name in disk.columns:
        if disk[name].dtype.kind in "fi":
            np.testing.assert_allclose(
                ours[name].to_numpy(float), disk[name].to_numpy(float), rtol=CSV_RTOL,
                atol=1e-12, err_msg=name,
            )  # fmt: skip
        else:
            assert list(ours[name]) == list(disk[name]), name


def test_import_slipgait_stays_cheap():
    code = (
        "import sys, slipgait\n"
        "heavy = [m for m in ('numpy', 'scipy', 'numba', 'pandas', 'matplotlib') "
        "if m in sys.modules]\n"
        "assert not heavy, heavy\n"
        "names = dir(slipgait)\n"
        "assert {'find_gait', 'simulate', 'load', 'HopRun'} <= set(names), names\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)


def test_the_first_two_lines_are_the_default_run_of_slipgait_hop(default_run, hop_dir):
    run = default_run
    assert run.failure is None and run.summary["hops_completed"] == 5
    assert isinstance(run.gait, slipgait.PeriodicGait)
    _assert_same_table(run.to_pandas(), pd.read_csv(hop_dir / "trajectory.csv"))
    _assert_same_table(run.to_pandas("hops"), pd.read_csv(hop_dir / "hops.csv"))
    disk = json.loads((hop_dir / "summary.json").read_text())
    compared = 0
    for key, value in disk.items():
        if "wall_time" in key or "solve_time" in key or key not in run.summary:
            continue
        if isinstance(value, float):
            assert run.summary[key] == pytest.approx(value, rel=CSV_RTOL, abs=1e-14), key
            compared += 1
    assert compared >= 25  # the numbers of summarize() and the per-hop maxima, not a few
    # the same computation on the same gait (the two near-zero ones are finite-difference noise)
    ours = [m["abs"] for m in run.summary["floquet_multipliers"]]
    theirs = [m["abs"] for m in disk["floquet_multipliers"]]
    assert ours == pytest.approx(theirs, rel=1e-9, abs=1e-8)
    assert run.summary["stable"] is disk["stable"] is False


def test_load_reads_the_directory_back(hop_dir, default_run):
    old = slipgait.load(hop_dir)
    assert old.path == hop_dir
    assert old.summary == json.loads((hop_dir / "summary.json").read_text())
    _assert_same_table(old.to_pandas(), pd.read_csv(hop_dir / "trajectory.csv"))
    _assert_same_table(old.to_pandas("hops"), pd.read_csv(hop_dir / "hops.csv"))
    assert old.to_pandas()["hop"].dtype == np.int64
    record = json.loads((hop_dir / "gait.json").read_text())
    assert old.gait.touchdown.theta == tuple(record["touchdown_state"]["theta_rad"])
    assert old.gait.touchdown.dtheta == tuple(record["touchdown_state"]["dtheta_rad_s"])
    assert old.gait.flight_time == record["flight_time_s"]
    assert old.gait.residual == record["residual"]
    assert old.chain == PlanarChain.paper()
    # the gait survives the round trip: run again, it gives the trajectory on disk
    again = slipgait.simulate(old, hops=old.summary["hops_requested"])
    _assert_same_table(again.to_pandas(), old.to_pandas())
    assert "from " in repr(old) and "5 hops" in repr(old)


NOISE = (1e-4, 1e-3)
"""rad, rad/s per entry: the README's example."""


@pytest.fixture(scope="module")
def steady(fast_gait):
    """The README's stabilized run: 20 hops at 1.0 m/s with noise on every touchdown."""
    return slipgait.simulate(fast_gait, hops=20, stabilize=True, noise=NOISE, seed=1)


def test_the_feedback_removes_a_deviation_the_open_loop_amplifies(fast_gait, steady):
    kick = {"dtheta1": 1e-2}
    closed = slipgait.simulate(fast_gait, hops=8, perturb=kick, feedback=steady.feedback)
    assert closed.summary["stabilized"]
    lam = max(m["abs"] for m in closed.summary["closed_loop_multipliers"])
    assert closed.summary["stable_closed_loop"] and lam < 1.0
    dev = closed.to_pandas("hops")["deviation"].to_numpy()
    assert dev[0] == pytest.approx(1e-2, rel=1e-9)  # the kick, measured from the loop's state
    # linear decay at |lambda|max per hop (the transversal loop is smooth: first order holds
    # once the kick is small); 1.5 |lambda| allows the faster modes' transient
    assert np.all(dev[1:] < dev[:-1])
    assert dev[-1] < dev[0] * (1.5 * lam) ** 7

    # open loop, the default gait: growth at its largest multiplier (2.18 when this was
    # written) after the faster modes (|0.88 / 2.18| per hop) have died out
    gait = slipgait.find_gait()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # 6 hops of a 1e-3 kick complete
        open_loop = slipgait.simulate(gait, hops=6, perturb={"dtheta1": 1e-3})
    big = max(m["abs"] for m in open_loop.summary["floquet_multipliers"])
    assert big > 1.0 and open_loop.summary["stable"] is False
    dev = open_loop.to_pandas("hops")["deviation"].to_numpy()
    rate = (dev[-1] / dev[-4]) ** (1 / 3)
    assert rate == pytest.approx(big, rel=0.1)


def test_the_readme_claim_noise_is_held_closed_loop_and_not_open_loop(fast_gait, steady):
    scale = math.sqrt(3 * NOISE[0] ** 2 + 3 * NOISE[1] ** 2)  # expected norm of one kick
    assert steady.failure is None and steady.summary["hops_completed"] == 20
    assert steady.summary["stable_closed_loop"]
    # each hop removes most of the previous kicks (|lambda| < 0.3): the deviation stays at the
    # level of a few kicks
    assert steady.summary["max_deviation_from_gait"] < 5 * scale
    # the same noise (same seed) open loop: the deviation grows until a hop fails
    with pytest.warns(RuntimeWarning, match="the run ended after"):
        drifting = slipgait.simulate(fast_gait, hops=20, noise=NOISE, seed=1)
    assert drifting.failure is not None
    assert (
        drifting.summary["max_deviation_from_gait"] > 5 * steady.summary["max_deviation_from_gait"]
    )


def test_noise_is_seeded_and_starts_after_the_first_touchdown(fast_gait):
    clean = slipgait.simulate(fast_gait, hops=3, sample_rate=2000.0)
    zero = slipgait.simulate(fast_gait, hops=3, noise=(0.0, 0.0), sample_rate=2000.0)
    a = slipgait.simulate(fast_gait, hops=3, noise=(1e-5, 1e-4), seed=3, sample_rate=2000.0)
    b = slipgait.simulate(fast_gait, hops=3, noise=(1e-5, 1e-4), seed=3, sample_rate=2000.0)
    c = slipgait.simulate(fast_gait, hops=3, noise=(1e-5, 1e-4), seed=4, sample_rate=2000.0)
    states = ["theta1", "theta2", "theta3", "dtheta1", "dtheta2", "dtheta3"]

    def td(run):
        return run.to_pandas("hops")[states].to_numpy()

    np.testing.assert_array_equal(td(zero), td(clean))
    np.testing.assert_array_equal(td(a), td(b))
    np.testing.assert_array_equal(td(a)[0], td(clean)[0])  # no noise on the first touchdown
    kick_a = td(a)[1] - td(clean)[1]
    kick_c = td(c)[1] - td(clean)[1]
    assert not np.allclose(kick_a, kick_c)
    # of the size asked for (a few standard deviations at most), angles vs rates
    assert 0 < np.max(np.abs(kick_a[:3])) < 5e-5 and 0 < np.max(np.abs(kick_a[3:])) < 5e-4


def test_a_run_that_fails_later_keeps_its_hops(fast_gait):
    gait = slipgait.find_gait()
    with pytest.warns(RuntimeWarning, match=r"the run ended after \d+ of 12 hops"):
        run = slipgait.simulate(gait, hops=12, perturb={"dtheta1": 1e-3})
    done = run.summary["hops_completed"]
    assert 1 <= done < 12
    assert run.failure["hop"] == done and run.failure["kind"]
    assert len(run.to_pandas("hops")) == done == len(run.hops)
    assert sorted(set(run.to_pandas()["hop"])) == list(range(done))
    assert f"failed: {run.failure['kind']}" in repr(run)


def test_the_problem_out_of_the_box_hops_and_table2_as_printed_fails():
    run = slipgait.simulate(HopProblem(PlanarChain.paper()), hops=1)
    assert run.gait is None and run.failure is None
    assert set(run.to_pandas()["phase"]) == {"stance", "flight"}
    assert run.summary["touchdown_state"]["theta_rad"] == list(TouchdownState.default().theta)
    with pytest.raises(SimulationFailure) as exc:
        slipgait.simulate(HopProblem(PlanarChain.paper(), touchdown=TouchdownState.table2()))
    assert exc.value.kind == "zero_dynamics_diverged"  # README, "Table 2 as printed"


def test_a_long_run_keeps_the_first_and_last_hops_as_slipgait_hop_does(fast_gait, steady):
    # stabilized: the open-loop gait drifts off (and fails) within about 20 hops
    run = slipgait.simulate(fast_gait, hops=22, feedback=steady.feedback, sample_rate=2000.0)
    assert run.failure is None and len(run.to_pandas("hops")) == 22
    assert sorted(set(run.to_pandas()["hop"])) == [0, 1, 2, 3, 4, 17, 18, 19, 20, 21]
    assert run.summary["hops"] == 5 and run.summary["hops_in_trajectory"][-1] == 21
    # the summary is that of the first 5 hops (those of a 5-hop run of the same gait)
    first = slipgait.simulate(fast_gait, hops=5, feedback=steady.feedback, sample_rate=2000.0)
    for key in ("cycle_time_s", "forward_speed_m_s", "peak_abs_tau_knee_Nm"):
        assert run.summary[key] == pytest.approx(first.summary[key], rel=1e-12), key
    assert run.summary["all_hops_max_grf_error_N"] >= first.summary["all_hops_max_grf_error_N"]


def test_plot_returns_the_papers_figures_of_this_run(default_run, hop_dir):
    from matplotlib.figure import Figure

    figs = default_run.plot()
    assert list(figs) == [Path(name).stem for name in FIGURE_FILES]
    assert all(isinstance(f, Figure) and f.axes for f in figs.values())
    for run, fig in (
        (default_run, figs["fig04_joint_angles"]),
        (slipgait.load(hop_dir), slipgait.load(hop_dir).plot("fig04")),
    ):
        # panel (a) draws this run's theta1, every sample once (NaN between phases)
        ys = [np.asarray(line.get_ydata(), float) for line in fig.axes[0].lines]
        drawn = [y[~np.isnan(y)] for y in ys]
        drawn = [y for y in drawn if y.size == run.trajectory["theta1"].size]
        assert len(drawn) == 1
        np.testing.assert_allclose(drawn[0], run.trajectory["theta1"], rtol=0, atol=0)


def test_bad_input_is_a_config_error(default_run, hop_dir, tmp_path):
    gait = default_run.gait
    cases = [
        (lambda: slipgait.simulate("gait.json"), "gait"),
        (lambda: slipgait.simulate(gait, hops=0), "hops"),
        (lambda: slipgait.simulate(gait, hops=2.5), "hops"),
        (lambda: slipgait.simulate(gait, noise=1e-3), "noise"),
        (lambda: slipgait.simulate(gait, noise=(1e-3, 2.0)), "noise"),  # the argument's name
        (lambda: slipgait.simulate(gait, noise=(1e-3, 0.0), seed=-1), "seed"),
        (lambda: slipgait.simulate(gait, perturb={"theta9": 0.1}), "perturb"),
        (lambda: slipgait.simulate(gait, perturb={"theta1": "a"}), "perturb"),
        (lambda: slipgait.simulate(gait, perturb={"theta1": math.nan}), "perturb"),
        (lambda: slipgait.simulate(gait, sample_rate=10.0), "output.sample_rate_hz"),
        (lambda: slipgait.simulate(HopProblem(PlanarChain.paper()), stabilize=True), "stabilize"),
        (lambda: slipgait.simulate(gait, feedback="lqr"), "feedback"),
        (
            lambda: slipgait.simulate(gait, noise=(0, 0), disturbances=slipgait.Disturbances()),
            "noise",
        ),
        (lambda: slipgait.load(tmp_path / "missing"), "DIR"),
        (lambda: slipgait.load(tmp_path), "DIR"),
        (lambda: default_run.to_pandas("hop"), "table"),
        (lambda: default_run.plot("fig0"), "which"),
    ]
    for call, field in cases:
        with pytest.raises(ConfigError) as exc:
            call()
        assert exc.value.field == field, (field, exc.value)


def test_load_says_which_file_is_damaged(hop_dir, tmp_path):
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(hop_dir, bad)
    (bad / "gait.json").write_text('{"touchdown_state": {"theta_rad": [1, 2]}}')
    with pytest.raises(ConfigError, match="gait.json"):
        slipgait.load(bad)
    (bad / "gait.json").unlink()
    (bad / "summary.json").write_text("{not json")
    with pytest.raises(ConfigError, match="summary.json"):
        slipgait.load(bad)


def test_the_readme_example_runs(hop_dir, tmp_path, monkeypatch, capsys):
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text[text.index("## Python API") :]
    section = section[: section.index("\n## ", 1)]
    blocks = re.findall(r"```python\n(.*?)```", section, re.S)
    assert len(blocks) == 1
    monkeypatch.chdir(tmp_path)
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "hop").symlink_to(hop_dir)  # what `slipgait hop` wrote
    namespace: dict = {}
    exec(compile(blocks[0], "README.md (Python API)", "exec"), namespace)  # noqa: S102
    assert (tmp_path / "joint_angles.png").stat().st_size > 10_000
    assert isinstance(namespace["again"], slipgait.HopRun)
    assert namespace["steady"].summary["stable_closed_loop"]
    assert capsys.readouterr().out.startswith("HopRun(5 hops")
