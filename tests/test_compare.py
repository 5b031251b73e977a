"""The comparison on equal terms and `slipgait compare` (slipgait.baselines.compare, issue 14).

The verdict tests feed synthetic numbers; the speed tests and the CLI tests take our gaits from
the provider (``find_gait`` seeded from the shipped library: at the library's speeds a polish of
its row, well under a second) with one timing repeat.
"""

from __future__ import annotations

import csv
import json
import math
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import slipgait
from slipgait.baselines.compare import (
    CLAIMS,
    CONFIRMED,
    INCONCLUSIVE,
    NOT_REPRODUCED,
    compare_at,
    comparison_record,
    comparison_report,
    gait_at_speed,
    timing_stats,
    verdict,
)
from slipgait.baselines.kajita import kajita_columns
from slipgait.cli import main
from slipgait.io.config import default_config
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
FIGURES = (
    "fig09_com_trajectory.png",
    "fig10_joint_angles.png",
    "fig11_torques.png",
    "compare_ground_forces.png",
    "kajita_cop.png",
)


# --------------------------------------------------------------------------------------------
# Verdicts from synthetic numbers
# --------------------------------------------------------------------------------------------

BASE = {
    "kajita_ankle_torque_ratio": 0.0,
    "meghdari_ankle_torque_Nm": 0.0,
    "kajita_force_jump_relative": 0.0,
    "meghdari_force_jump_relative": 0.0,
    "kajita_impact_relative": 0.0,
    "meghdari_impact_relative": 0.0,
    "kajita_step_length_m": 0.2,
    "meghdari_step_length_m": 0.1,
    "step_length_ratio": 1.0,
    "time_ratio": 1.0,
    "time_ratio_low": 1.0,
    "time_ratio_high": 1.0,
    "torque_ratio": 1.0,
    "work_ratio": 1.0,
}
"""Numbers far from every threshold; each case below moves one across its threshold."""

THRESHOLD_CASES = [
    # (claim, measure, threshold name, what else must hold for "confirmed")
    ("ankle_torque", "kajita_ankle_torque_ratio", "ratio", {}),
    ("force_discontinuity", "kajita_force_jump_relative", "relative_jump", {}),
    ("impact", "kajita_impact_relative", "relative_impulse", {}),
    ("step_length", "step_length_ratio", "ratio", {}),
    ("step_length", "kajita_step_length_m", "step_m", {"step_length_ratio": 2.0}),
    ("joint_torques", "torque_ratio", "ratio", {}),
    ("energy_per_hop", "work_ratio", "ratio", {}),
]


@pytest.mark.parametrize("key, measure, name, extra", THRESHOLD_CASES)
def test_a_verdict_flips_when_its_number_crosses_its_threshold(key, measure, name, extra):
    claim = next(c for c in CLAIMS if c.key == key)
    thr = claim.thresholds[name]
    below = {**BASE, **extra, measure: thr * (1 - 1e-6)}
    above = {**BASE, **extra, measure: thr * (1 + 1e-6)}
    if key == "step_length" and measure == "step_length_ratio":  # the step must be long too
        below["kajita_step_length_m"] = above["kajita_step_length_m"] = 0.2
    assert verdict(key, below) == NOT_REPRODUCED
    assert verdict(key, above) == CONFIRMED
    # and with another threshold the same number gives the other verdict
    assert verdict(key, above, {**claim.thresholds, name: thr * 1.01}) == NOT_REPRODUCED


@pytest.mark.parametrize("key, measure", [("force_discontinuity", "meghdari_force_jump_relative"),
                                          ("impact", "meghdari_impact_relative")])  # fmt: skip
def test_the_slip_side_of_a_two_sided_claim_flips_it(key, measure):
    claim = next(c for c in CLAIMS if c.key == key)
    (thr,) = claim.thresholds.values()
    kajita_measure = measure.replace("meghdari", "kajita")
    ok = {**BASE, kajita_measure: 10 * thr, measure: thr * (1 - 1e-6)}
    assert verdict(key, ok) == CONFIRMED
    assert verdict(key, {**ok, measure: thr * (1 + 1e-6)}) == NOT_REPRODUCED


def test_processing_load_verdict_uses_the_quartile_bounds():
    thr = next(c for c in CLAIMS if c.key == "processing_load").thresholds["ratio"]
    clear = {**BASE, "time_ratio_low": thr * 1.001, "time_ratio_high": 3 * thr}
    assert verdict("processing_load", clear) == CONFIRMED
    assert verdict("processing_load", {**clear, "time_ratio_low": thr * 0.999}) == INCONCLUSIVE
    faster = {**BASE, "time_ratio_low": 0.2 * thr, "time_ratio_high": thr * 0.999}
    assert verdict("processing_load", faster) == NOT_REPRODUCED
    assert verdict("processing_load", {**faster, "time_ratio_high": thr * 1.001}) == INCONCLUSIVE


@pytest.mark.parametrize("true_ratio, never", [(4.0, NOT_REPRODUCED), (1.0, CONFIRMED)])
def test_processing_load_verdict_is_robust_to_timing_noise(true_ratio, never):
    """Timings with 30 % multiplicative noise and a 2x outlier now and then (a shared machine):
    a true ratio twice the threshold, or half of it, never gives the opposite verdict; the
    noise can only make it inconclusive."""
    rng = np.random.default_rng(7)
    seen = set()
    for _ in range(300):
        slow = true_ratio * 0.1 * rng.lognormal(0.0, 0.3, 5)
        fast = 0.1 * rng.lognormal(0.0, 0.3, 5)
        slow[rng.random(5) < 0.1] *= 2.0
        fast[rng.random(5) < 0.1] *= 2.0
        k, m = timing_stats(slow), timing_stats(fast)
        measures = {
            **BASE,
            "time_ratio_low": k["q25_s"] / m["q75_s"],
            "time_ratio_high": k["q75_s"] / m["q25_s"],
        }
        seen.add(verdict("processing_load", measures))
    assert never not in seen
    assert seen - {INCONCLUSIVE}  # mostly decisive, not always inconclusive


def test_timing_stats():
    s = timing_stats([0.3, 0.1, 0.2, 0.5])
    assert (s["median_s"], s["min_s"], s["max_s"], s["runs"]) == (0.25, 0.1, 0.5, 4)
    assert s["q25_s"] == pytest.approx(0.175) and s["q75_s"] == pytest.approx(0.35)


# --------------------------------------------------------------------------------------------
# Both methods at one target
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def comparison():
    problem = replace(default_config().problem, touchdown=TD, flight_time=GAIT["flight_time_s"])
    comp = compare_at(problem, repeats=1)
    return comp, comparison_record(comp)


def test_both_methods_on_equal_terms(comparison):
    _, rec = comparison
    m, k = rec["methods"]["meghdari"], rec["methods"]["kajita"]
    tgt = rec["target"]
    # the 1 %; both meet 1e-9 relative (the BVP to 1e-10, the integrators to 1e-11)
    for key, ref in (
        ("forward_speed_m_s", tgt["speed_m_s"]),
        ("apex_rise_m", tgt["apex_rise_m"]),
        ("cycle_time_s", tgt["cycle_time_s"]),
    ):
        assert m[key] == pytest.approx(ref, rel=1e-9), key
        assert k[key] == pytest.approx(ref, rel=1e-9), key
        assert k[key] == pytest.approx(m[key], rel=0.01), key
    assert rec["checks"]["equal_terms_ok"]
    # the checks of the record: inverse dynamics, CoP on the plan and on the foot
    assert rec["checks"]["kajita_inverse_dynamics_residual_Nm"] <= 1e-9
    assert rec["checks"]["kajita_cop_minus_plan_max_m"] <= 1e-12
    assert rec["checks"]["kajita_foot_bound_ratio_max"] <= 1.0
    # every claim has a verdict computed from the record's own numbers
    assert [c["key"] for c in rec["claims"]] == [c.key for c in CLAIMS]
    for c in rec["claims"]:
        assert c["verdict"] == verdict(c["key"], rec["claim_measures"])
    # timings: median with its spread, from the requested repeats
    for part in ("pattern_hop", "pattern_hop_fast", "stance_only"):
        for method in ("meghdari", "kajita"):
            s = rec["timings"][part][method]
            assert s["runs"] == 1 and s["min_s"] <= s["median_s"] <= s["max_s"]


@pytest.mark.parametrize("speed", [0.5, 1.0])
def test_both_methods_at_the_requested_speed(speed):
    """The issue's equal terms at real speeds: our gait from find_gait, Kajita's designed to it."""
    gait = gait_at_speed(default_config(), speed)
    rec = comparison_record(compare_at(gait.problem, repeats=1), speed)
    m, k = rec["methods"]["meghdari"], rec["methods"]["kajita"]
    # the 1 %: each method against the requested speed and against the other; the
    # apex rise and cycle time against the SLIP gait's (the target)
    for method in (m, k):
        assert abs(method["forward_speed_m_s"] - speed) <= 0.01 * speed
    assert abs(k["forward_speed_m_s"] - m["forward_speed_m_s"]) <= 0.01 * m["forward_speed_m_s"]
    for key in ("apex_rise_m", "cycle_time_s"):
        assert abs(k[key] - m[key]) <= 0.01 * m[key], key
    assert rec["checks"]["equal_terms_ok"]
    # both periodic (eq. 11 to the integrators' accuracy), both flights on the gait's quintic
    assert m["periodicity_residual"] <= 1e-9 and k["periodicity_residual"] <= 1e-9
    prof = rec["flight_profile"]
    assert prof["kind"] == "quintic" and prof["same_for_both"]
    assert prof["kajita_plan_degree"] == prof["meghdari_plan_degree"] == 5
    # Kajita's CoP on the foot (here at the ankle: c_p = 0) and both feet above the ground at
    # mid-flight
    assert rec["checks"]["kajita_foot_bound_ratio_max"] <= 1.0
    assert m["mid_flight_foot_height_m"] > 0 and k["mid_flight_foot_height_m"] > 0


def test_report_has_a_table_row_per_claim(comparison):
    _, rec = comparison
    md = comparison_report(rec)
    rows = [line for line in md.splitlines() if line.startswith("| ") and "**" in line]
    assert len(rows) == len(CLAIMS)
    # a literal | inside a cell (|tau|) is escaped, so every claim row has the 6 columns
    assert all(len(re.split(r"(?<!\\)\|", row)) == 8 for row in rows)


def test_analysis_does_not_import_baselines():
    """Layering: baselines sits above analysis; nothing in analysis/ imports it."""
    root = Path(slipgait.__file__).parent / "analysis"
    for path in root.glob("*.py"):
        text = path.read_text(encoding="utf-8")
        assert not re.search(r"^\s*(from|import)\s+slipgait\.baselines", text, re.M), path.name


# --------------------------------------------------------------------------------------------
# The command
# --------------------------------------------------------------------------------------------


def read_csv(path):
    with path.open() as fh:
        rows = list(csv.reader(fh))
    return rows[0], rows[1:]


@pytest.fixture(scope="module")
def gait_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("gait") / "gait.json"
    path.write_text(json.dumps(GAIT))
    return path


@pytest.fixture(scope="module")
def gait_run(tmp_path_factory, gait_file):
    out = tmp_path_factory.mktemp("compare") / "cmp"
    assert main(["compare", "--gait", str(gait_file), "--out", str(out), "--repeats", "1"]) == 0
    return out


@pytest.fixture(scope="module")
def speeds_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("compare") / "speeds"
    args = ["compare", "--speeds", "0.1,0.5", "--out", str(out), "--repeats", "1"]
    assert main(args) == 0
    return out


def test_compare_gait_writes_every_output(gait_run):
    for name in ("comparison.json", "comparison.md", "kajita_trajectory.csv", "trajectory.csv"):
        assert (gait_run / name).stat().st_size > 1000, name
    for name in FIGURES:
        assert (gait_run / "figures" / name).stat().st_size > 1000, name
    rec = json.loads((gait_run / "comparison.json").read_text())
    assert rec["gait"]["source"].endswith("gait.json")
    assert rec["target"]["touchdown_state"]["theta_rad"] == GAIT["touchdown_state"]["theta_rad"]
    header, _ = read_csv(gait_run / "kajita_trajectory.csv")
    chain = default_config().problem.chain
    assert header == kajita_columns(chain)
    header, _ = read_csv(gait_run / "trajectory.csv")
    assert header[-2:] == ["tau_ankle", "cop_x"]


def test_compare_speeds_writes_a_folder_per_speed_and_an_index(speeds_run):
    index = json.loads((speeds_run / "index.json").read_text())
    assert [e["speed_m_s"] for e in index["entries"]] == [0.1, 0.5]
    assert (speeds_run / "index.md").stat().st_size > 500
    assert (speeds_run / "figures" / "compare_vs_speed.png").stat().st_size > 10_000
    for entry, v in zip(index["entries"], (0.1, 0.5), strict=True):
        assert entry["status"] == "ok"
        folder = speeds_run / entry["folder"]
        for name in ("comparison.json", "comparison.md"):
            assert (folder / name).stat().st_size > 1000
        rec = json.loads((folder / "comparison.json").read_text())
        m, k = rec["methods"]["meghdari"], rec["methods"]["kajita"]
        # both methods within 1 % of the requested speed and of the apex rise
        assert m["forward_speed_m_s"] == pytest.approx(v, rel=0.01)
        assert k["forward_speed_m_s"] == pytest.approx(v, rel=0.01)
        assert k["apex_rise_m"] == pytest.approx(m["apex_rise_m"], rel=0.01)
        assert rec["speed_requested_m_s"] == v
        assert rec["gait"]["source"].startswith("find_gait")
        assert rec["flight_profile"]["kind"] == "quintic" and rec["checks"]["same_flight_profile"]


def test_compare_speed_is_one_speed(tmp_path):
    out = tmp_path / "one"
    assert main(["compare", "--speed", "0.1", "--out", str(out), "--repeats", "1",
                 "--no-figures"]) == 0  # fmt: skip
    index = json.loads((out / "index.json").read_text())
    assert [e["status"] for e in index["entries"]] == ["ok"]
    rec = json.loads((out / index["entries"][0]["folder"] / "comparison.json").read_text())
    assert rec["methods"]["kajita"]["forward_speed_m_s"] == pytest.approx(0.1, rel=0.01)
    assert not (out / "figures").exists()


def test_an_unreachable_speed_is_reported_and_exits_3(tmp_path, capsys):
    # a torque limit of 0.8 N m: find_gait's gait of least peak torque needs 0.50 N m at 0.1 m/s
    # and 1.66 N m at 1.5 m/s (measured, README table), so 1.5 m/s has no gait under the limit
    out = tmp_path / "far"
    args = ["compare", "--speeds", "0.1,1.5", "--set", "gait.torque_limit=0.8", "--out", str(out),
            "--repeats", "1", "--no-figures"]  # fmt: skip
    assert main(args) == 3
    err = capsys.readouterr().err.strip()
    assert err.startswith("slipgait: simulation failed:") and "1.5 m/s" in err and "\n" not in err
    assert "torque limit" in err
    index = json.loads((out / "index.json").read_text())
    by_speed = {e["speed_m_s"]: e for e in index["entries"]}
    assert by_speed[0.1]["status"] == "ok"
    assert by_speed[1.5]["status"] == "failed" and by_speed[1.5]["failed_method"] == "meghdari"
    assert len(by_speed[1.5]["short_reason"]) <= 160
    assert index["fastest_reached_m_s"] == 0.1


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


@pytest.mark.parametrize(
    "args, field",
    [
        (["--force-floor", "1.5"], "--force-floor"),
        (["--cop-travel", "-0.1"], "--cop-travel"),
        (["--foot-length", "0"], "--foot-length"),
        (["--foot-length", "nan"], "--foot-length"),
        (["--repeats", "0"], "--repeats"),
        (["--speeds", "0.1,abc"], "--speeds"),
        (["--speeds", "0.1,,0.2"], "--speeds"),
        (["--speeds", "0.1,0.1"], "--speeds"),
        (["--speed", "0"], "--speed"),
        (["--speed", "inf"], "--speed"),
        (["--speeds", "0.1,12"], "--speeds"),
    ],
)
def test_compare_rejects_bad_options(tmp_path, capsys, args, field):
    out = tmp_path / "out"
    assert main(["compare", "--out", str(out), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"slipgait: error: {field}: ") and "\n" not in err
    assert not out.exists()


def test_bad_speed_value_is_checked_before_any_work(tmp_path):
    # the speed list is parsed before a gait is solved: a bad entry late in the list costs
    # nothing (no index written)
    out = tmp_path / "late"
    assert main(["compare", "--speeds", "0.1," + str(math.nan), "--out", str(out)]) == 2
    assert not out.exists()
