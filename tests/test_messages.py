"""Messages a researcher can work with (issue 18): labelled states, solver failures that lead
with the reason, warnings on a gait the solver should not have picked silently, one-field link
overrides."""

from __future__ import annotations

import ast
import json
import math
import re
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from slipgait.analysis.periodic import GaitSolveFailure, find_periodic_gait
from slipgait.errors import SimulationFailure, format_state
from slipgait.io.config import config_from_dict, default_config, load_config
from slipgait.models.chain import PlanarChain
from slipgait.simulation.hop import TouchdownState, simulate_hop

SRC = Path(__file__).resolve().parent.parent / "src" / "slipgait"
SLIPGAIT = [sys.executable, "-m", "slipgait"]
ENGINES = ["fast", "reference"]


def _entries(message: str) -> list[tuple[str, float, str]]:
    """The ``name=value unit`` entries of a failure message's state part."""
    state = message.rsplit("(", 1)[-1].rstrip(")")
    state = state.split("; ", 1)[-1]
    out = []
    for part in state.split(", "):
        m = re.fullmatch(r"([A-Za-z_][\w\[\]]*)=(\S+)(?: (\S+))?", part)
        assert m, f"not a labelled entry: {part!r} in {message!r}"
        out.append((m.group(1), float(m.group(2)), m.group(3) or ""))
    return out


def _assert_labelled(exc: SimulationFailure) -> None:
    """Every entry of the state is named in the message, in order, with its value to the
    message's 6 significant digits, and ``exc.state`` is still the array."""
    assert isinstance(exc.state, np.ndarray)
    assert exc.labels is not None and len(exc.labels) == exc.state.size
    entries = _entries(str(exc))
    assert [e[0] for e in entries] == [name for name, _ in exc.labels]
    for (_, value, unit), x, (_, want_unit) in zip(entries, exc.state, exc.labels, strict=True):
        assert value == pytest.approx(x, rel=1e-5, abs=1e-300)  # printed with %.6g
        assert unit == ("" if want_unit == "1" else want_unit)


def _problem(engine: str, **options):
    p = default_config().problem
    return replace(p, options=replace(p.options, engine=engine, **options))


# failure kind -> how to provoke it on the default robot (each measured on both engines)
CASES = {
    "zero_dynamics_diverged": ({}, TouchdownState.table2()),  # README "Table 2 as printed"
    "singular_decoupling": ({"singular_tolerance": 0.5}, None),
    "no_takeoff": ({"max_stance_time": 1e-4}, None),
    "no_touchdown": ({"max_flight_time": 1e-4}, None),
    "joint_rate_at_touchdown": ({"max_joint_rate": 1.0}, None),
}


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("kind", list(CASES))
def test_every_hop_failure_names_its_state_entries(engine, kind):
    options, td = CASES[kind]
    problem = _problem(engine, **options)
    if td is not None:
        problem = replace(problem, touchdown=td)
    with pytest.raises(SimulationFailure) as info:
        simulate_hop(problem)
    exc = info.value
    assert exc.kind == kind
    _assert_labelled(exc)
    names = [n for n, _ in exc.labels]
    if exc.phase == "stance":
        assert names == ["theta1", "theta2", "theta3", "dtheta1", "dtheta2", "dtheta3",
                         "r", "phi", "dr", "dphi"]  # fmt: skip
        assert "stance at t = " in str(exc)
    else:
        assert exc.phase == "flight"
        assert names == ["theta_top", "dtheta_top", "foot_x", "foot_y", "foot_vx", "foot_vy"]


def test_the_body_hitting_the_ground_is_labelled_too():
    # a spring 3e6 times softer: the stance collapses until a joint touches the ground
    p = default_config().problem
    with pytest.raises(SimulationFailure) as info:
        simulate_hop(replace(p, stiffness_per_mass=1e-3))
    assert info.value.kind == "body_hits_ground"
    _assert_labelled(info.value)


def test_solver_failures_have_no_time_and_label_the_gait_vector():
    base = default_config().problem
    with pytest.raises(GaitSolveFailure) as info:
        find_periodic_gait(base, free=("dtheta3",), max_iterations=3, seeding=False)
    exc = info.value
    assert "at t =" not in str(exc) and math.isnan(exc.time)
    _assert_labelled(exc)
    assert [n for n, _ in exc.labels] == [
        "theta1",
        "theta2",
        "theta3",
        "dtheta1",
        "dtheta2",
        "dtheta3",
        "flight_time",
    ]  # fmt: skip (the cubic's zero offsets are left out)


def test_a_gait_whose_foot_dips_says_so_first():
    """T_f = 0.08 s with the torso rate held: eq. 11 is met (README, "Families") but the foot
    goes through the ground mid-flight; the message leads with that, then what to try."""
    base = default_config().problem
    with pytest.raises(GaitSolveFailure) as info:
        find_periodic_gait(
            base, free=("theta3", "dtheta1", "dtheta2"), flight_time=0.08, seeding=False
        )
    text = info.value.message
    assert text.startswith("no periodic gait: the solution the solver found")
    assert "dips through the ground mid-flight" in text and "try " in text
    assert info.value.residual < 1e-10  # it did solve eq. 11: the reason is the foot


def test_every_failure_raised_with_a_state_passes_its_labels():
    """Static check of the source: a SimulationFailure(...) given a state also gets labels
    (GaitFailure and GaitSolveFailure label their own states)."""
    missing = []
    for path in SRC.rglob("*.py"):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if not isinstance(node, ast.Call):
                continue
            name = getattr(node.func, "id", getattr(node.func, "attr", ""))
            if name != "SimulationFailure":
                continue
            keywords = {k.arg for k in node.keywords}
            has_state = len(node.args) >= 5 or "state" in keywords
            if has_state and len(node.args) < 6 and "labels" not in keywords:
                missing.append(f"{path.relative_to(SRC)}:{node.lineno}")
    assert not missing, missing


def test_format_state_units_and_fallback():
    text = format_state(np.array([0.4006, 2.0, 3.0]), (("theta1", "rad"), ("k", "1")))
    assert text == "theta1=0.4006 rad, k=2, x[2]=3"


def test_cli_failure_is_one_labelled_line(tmp_path):
    proc = subprocess.run(
        SLIPGAIT + ["hop", "--no-solve", "--hops", "1", "--no-figures", "--out",
                    str(tmp_path / "o"), "--set", "simulation.max_joint_rate=1"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 3
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr
    assert "joint_rate_at_touchdown: |dtheta2| = 11.64 rad/s at touchdown" in lines[0]
    assert "dtheta2=-11.6416 rad/s" in lines[0] and "dphi=" in lines[0]


# ---------------------------------------------------------------- warnings on a changed robot
def test_doubled_torso_from_table2_warns_backward_lean_and_far(tmp_path):
    """The doubled torso (links.torso.mass = 1.0), the solver started from Table 2 as printed:
    it converges (from a derived seed) to a gait hopping backward with the torso leaning
    0.59 rad.  Each of the three warnings fires, with how to constrain it."""
    out = tmp_path / "o"
    proc = subprocess.run(
        SLIPGAIT + ["hop", "--config", "examples/table2_as_printed.toml", "--set",
                    "gait.solve=true", "--set", "links.torso.mass=1.0", "--hops", "1",
                    "--no-figures", "--out", str(out)],
        capture_output=True, text=True, timeout=600, cwd=SRC.parent.parent,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    gait = json.loads((out / "gait.json").read_text())
    warnings = summary["warnings"]
    assert summary["forward_speed_m_s"] < 0 and abs(gait["touchdown_state"]["theta_rad"][2]) > 0.4
    assert any(w.startswith("the solved gait moves backward") and "--speed" in w for w in warnings)
    assert any(w.startswith("the solved gait leans the torso") and "theta3" in w for w in warnings)
    assert any(w.startswith("the solved gait is far from the configured") for w in warnings)
    printed = [ln for ln in proc.stderr.splitlines() if ln.startswith("slipgait: warning: ")]
    assert len(printed) == len(warnings) == 3


def test_the_paper_robot_and_the_doubled_torso_from_the_default_guess_do_not_warn(tmp_path):
    """The default guess: forward gaits, torso within 0.1 rad, near the guess (no warning)."""
    for extra in ([], ["--set", "links.torso.mass=1.0"]):
        out = tmp_path / f"o{len(extra)}"
        proc = subprocess.run(
            SLIPGAIT + ["hop", "--hops", "1", "--no-figures", "--out", str(out), *extra],
            capture_output=True, text=True, timeout=600,
        )  # fmt: skip
        assert proc.returncode == 0, proc.stderr
        assert json.loads((out / "summary.json").read_text())["warnings"] == []
        assert "warning" not in proc.stderr


# ------------------------------------------------------------------ one-field link override
def test_one_field_of_one_named_link():
    paper = PlanarChain.paper()
    for cfg in (
        config_from_dict({"links": {"torso": {"mass": 1.0}}}),
        load_config(None, ["links.torso.mass=1.0"]),
    ):
        links = cfg.problem.chain.links
        assert [lk.name for lk in links] == [lk.name for lk in paper.links]
        assert links[2].mass == 1.0 and links[2].mass != paper.links[2].mass
        assert links[2] == replace(paper.links[2], mass=1.0)  # every other field the paper's
        assert links[:2] == paper.links[:2]


def test_one_field_override_from_a_file_and_the_command_line(tmp_path, capsys):
    from slipgait.cli import main

    path = tmp_path / "torso.toml"
    path.write_text("[links.torso]\nmass = 1.0\n")
    assert main(["config", "--check", str(path)]) == 0
    assert load_config(path).problem.chain.links[2].mass == 1.0
    assert load_config(None, ["links.thigh.length=0.2"]).problem.chain.links[1].length == 0.2
