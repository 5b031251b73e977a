"""CLI: outputs of `slipgait hop`, the config schema, and every bad-input case."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from slipgait.cli import main
from slipgait.io.config import config_from_dict, default_config, default_config_toml

REQUIRED_COLUMNS = (
    "t, hop, phase, theta1, theta2, theta3, dtheta1, dtheta2, dtheta3, ddtheta1, ddtheta2, "
    "ddtheta3, foot_x, foot_y, com_x, com_y, com_vx, com_vy, rho, psi, slip_r, slip_phi, "
    "tau_knee, tau_hip, grf_x, grf_y, slip_grf_x, slip_grf_y"
).split(", ")
SUMMARY_KEYS = (
    "cycle_time_s, stance_time_s, flight_time_s, stance_fraction, step_length_m, "
    "forward_speed_m_s, peak_grf_y_N, peak_abs_tau_knee_Nm, peak_abs_tau_hip_Nm, "
    "max_rho_error_m, max_psi_error_rad, max_grf_error_N, angular_momentum_drift, "
    "required_friction_coefficient, periodicity_residual, touchdown_state, wall_time_s"
).split(", ")


@pytest.fixture(scope="module")
def hop_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "hop"
    assert main(["hop", "--out", str(out)]) == 0
    return out


def read_csv(path: Path):
    with path.open() as fh:
        rows = list(csv.reader(fh))
    return rows[0], rows[1:]


def test_hop_writes_contract(hop_run):
    header, rows = read_csv(hop_run / "trajectory.csv")
    assert header[: len(REQUIRED_COLUMNS)] == REQUIRED_COLUMNS
    summary = json.loads((hop_run / "summary.json").read_text())
    for key in [*SUMMARY_KEYS, "floquet_multipliers", "stable"]:
        assert key in summary, key
    t = np.array([float(r[0]) for r in rows])
    assert np.max(np.diff(t)) <= 1 / 2000 + 1e-12  # 2 kHz or finer
    phases = {r[2] for r in rows}
    assert phases == {"stance", "flight"}
    assert {r[1] for r in rows} == {"0", "1", "2", "3", "4"}  # 5 hops by default
    # at least 12 significant digits: the time column of a 10 kHz grid has them
    digits = max(len(r[3].replace("-", "").replace(".", "").lstrip("0")) for r in rows[:50])
    assert digits >= 12
    # slip columns empty in flight, ground force zero
    i_r = header.index("slip_r")
    i_fy = header.index("grf_y")
    for r in rows:
        if r[2] == "flight":
            assert r[i_r] == "" and float(r[i_fy]) == 0.0
    for name in (
        "fig04_joint_angles.png",
        "fig05_slip_states.png",
        "fig07_torques.png",
        "fig08_ground_forces.png",
        "fig12_force_error.png",
        "fig06_snapshots.png",
        "hop.gif",
    ):
        assert (hop_run / "figures" / name).stat().st_size > 1000, name
    assert "paper" in (hop_run / "report.md").read_text()


def test_default_run_is_the_periodic_gait(hop_run):
    """Issue 3: residual <= 1e-10, touchdown states of hops 0..4 agree to 1e-8, gait.json."""
    gait = json.loads((hop_run / "gait.json").read_text())
    assert gait["residual"] <= 1e-10
    for key in ("touchdown_state", "flight_time_s", "flight_polynomials", "floquet_multipliers"):
        assert key in gait
    coeffs = np.array(gait["flight_polynomials"]["coefficients"])
    assert coeffs.shape == (2, 4)
    # the cubic ends at the touchdown angles at tau = T_f (eq. 7), independently evaluated
    tf = gait["flight_time_s"]
    ends = coeffs @ np.array([1.0, tf, tf**2, tf**3])
    np.testing.assert_allclose(ends, gait["touchdown_state"]["theta_rad"][:2], atol=1e-12)
    summary = json.loads((hop_run / "summary.json").read_text())
    states = np.array(summary["touchdown_states"])
    assert states.shape == (6, 6)  # the start and the 5 touchdowns after it
    # 1e-8: the issue's bound (a periodic orbit re-simulated with event touchdowns)
    assert np.max(np.abs(states - states[0])) <= 1e-8
    mags = [m["abs"] for m in summary["floquet_multipliers"]]
    assert summary["stable"] == all(m < 1 for m in mags)


def test_zero_ankle_torque_from_written_trajectory(hop_run):
    """Recompute T = D q'' + bias from trajectory.csv: T_1 = -tau_knee (no ankle torque)."""
    from slipgait import PlanarChain

    chain = PlanarChain.paper()
    header, rows = read_csv(hop_run / "trajectory.csv")
    col = {name: i for i, name in enumerate(header)}
    worst = 0.0
    for r in rows:
        if r[2] != "stance":
            continue
        q = np.array([float(r[col[f"theta{j}"]]) for j in (1, 2, 3)])
        dq = np.array([float(r[col[f"dtheta{j}"]]) for j in (1, 2, 3)])
        ddq = np.array([float(r[col[f"ddtheta{j}"]]) for j in (1, 2, 3)])
        t_gen = chain.mass_matrix(q) @ ddq + chain.bias(q, dq)
        tk, th = float(r[col["tau_knee"]]), float(r[col["tau_hip"]])
        worst = max(worst, abs(t_gen[0] + tk), abs(t_gen[1] - (tk - th)), abs(t_gen[2] - th))
    # 1e-9 N m: 15 significant digits written, accelerations ~100 rad/s^2, D ~1e-2 kg m^2
    assert worst < 1e-9


def test_summary_meets_the_issue_bounds(hop_run):
    s = json.loads((hop_run / "summary.json").read_text())
    assert s["max_rho_error_m"] <= 1e-7 and s["max_psi_error_rad"] <= 1e-7
    assert s["max_grf_error_N"] <= 1e-4
    assert s["angular_momentum_drift"] <= 1e-8
    assert math.isclose(s["stance_fraction"], s["stance_time_s"] / s["cycle_time_s"])


def test_rerun_replaces_existing_dir_and_leaves_no_temporaries(tmp_path):
    out = tmp_path / "hop"
    args = ["hop", "--out", str(out), "--no-figures", "--no-solve", "--hops", "1"]
    assert main(args) == 0
    (out / "figures").mkdir()  # slipgait's own file names, but not written by it: kept
    (out / "notes.txt").write_text("mine")
    assert main(args) == 2
    assert (out / "notes.txt").read_text() == "mine"
    (out / "notes.txt").unlink()
    (out / "figures").rmdir()
    assert main(args) == 0  # only what slipgait wrote: replaced
    assert (out / "summary.json").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["hop"]


def test_config_default_round_trip(capsys):
    assert main(["config", "--default"]) == 0
    text = capsys.readouterr().out
    data = tomllib.loads(text)
    assert [lk["name"] for lk in data["links"]] == ["shank", "thigh", "torso"]
    for lk in data["links"]:
        assert set(lk) == {"name", "mass", "length", "com_distance", "inertia"}
    assert "# kg" in text and "rad/s" in text and "N/(kg m)" in text
    assert config_from_dict(data) == default_config()


def test_config_file_is_used(tmp_path, capsys):
    data = tomllib.loads(default_config_toml())
    data["output"]["figures"] = False
    data["output"]["animation"] = False
    data["simulation"]["max_flight_time"] = 0.01  # far too short: fails, proving it was read
    data["gait"]["solve"] = False
    cfg = tmp_path / "c.toml"
    cfg.write_text(_dump(data))
    assert main(["hop", "--config", str(cfg), "--out", str(tmp_path / "o")]) == 3
    err = capsys.readouterr().err
    assert "no_touchdown" in err and "t = " in err
    assert not (tmp_path / "o").exists()


def _dump(data) -> str:
    import tomlkit

    return tomlkit.dumps(data)


# ------------------------------------------------------------------ bad input: exit 2
def _bad(tmp_path, text: str, capsys) -> str:
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("precious")
    code = main(["hop", "--config", str(cfg), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    assert (out / "keep.txt").read_text() == "precious"  # nothing lost
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err
    return lines[0]


def _links_toml(**override) -> str:
    links = [
        dict(name="shank", mass=0.2, length=0.1, com_distance=0.05, inertia=1e-6),
        dict(name="thigh", mass=0.2, length=0.1, com_distance=0.05, inertia=1e-6),
        dict(name="torso", mass=0.5, length=0.1, com_distance=0.07, inertia=0.001),
    ]
    links[1].update(override)
    out = []
    for lk in links:
        out.append("[[links]]")
        for k, v in lk.items():
            # the name is a TOML string; other str values are raw TOML literals (nan, inf)
            out.append(f'{k} = "{v}"' if k == "name" else f"{k} = {v}")
    return "\n".join(out) + "\n"


@pytest.mark.parametrize(
    ("text", "field", "reason"),
    [
        ("gravity = [", "--config", "malformed TOML"),
        ("bogus = 1\n", "bogus", "unknown key"),
        ("[slip]\nstiffnes_per_mass = 3000\n", "slip.stiffnes_per_mass", "unknown key"),
        (_links_toml(mass=-0.2), "links[1].mass", "positive"),
        (_links_toml(mass=0), "links[1].mass", "positive"),
        (_links_toml(length=0.0), "links[1].length", "positive"),
        (_links_toml(com_distance=0.2), "links[1].com_distance", "within the link"),
        (_links_toml(com_distance=-0.01), "links[1].com_distance", "within the link"),
        (_links_toml(inertia=-1.0), "links[1].inertia", "non-negative"),
        (_links_toml(mass="nan"), "links[1].mass", "finite"),
        (_links_toml(length="inf"), "links[1].length", "finite"),
        (_links_toml(colour=1), "links[1].colour", "unknown key"),
        ("[slip]\nstiffness_per_mass = nan\n", "slip.stiffness_per_mass", "finite"),
        ("[slip]\nstiffness_per_mass = -1\n", "slip.stiffness_per_mass", "positive"),
        ("[touchdown]\ntheta = [0.1, 0.2]\n", "touchdown.theta", "3 values"),
        ("[touchdown]\ntheta = [0.1, inf, 0.2]\n", "touchdown.theta[1]", "finite"),
        ("[touchdown]\ndtheta = [0, 0, nan]\n", "touchdown.dtheta[2]", "finite"),
        ("[touchdown]\ntheta = [2.0, 0.0, 0.0]\n", "touchdown.theta", "below the ground"),
        ("[touchdown]\ntheta = [0.0, 3.1, 2.5]\n", "touchdown.theta", "below the ground"),
        ("[touchdown]\ndtheta = [-5.0, 11.0, -8.0]\n", "touchdown.dtheta", "moves away"),
        ('[controller]\nkp = "eight"\n', "controller.kp", "expected a number"),
        ("[simulation]\nrtol = 0\n", "simulation.rtol", "must lie within"),
        ("[output]\nsample_rate_hz = 1000\n", "output.sample_rate_hz", "within [2000, 100000]"),
        ("[output]\nsample_rate_hz = 1e300\n", "output.sample_rate_hz", "within [2000, 100000]"),
        ("[simulation]\nmax_step = 1e-9\n", "simulation.max_step", "within"),
        ("[gait]\nhops = " + "9" * 300 + "\n", "gait.hops", "too large"),
        ("[links.torso]\nmas = 1.0\n", "links.torso.mas", "unknown key"),
        ("[links.head]\nmass = 1.0\n", "links.head", "no link named"),
        ('[flight]\nduration = "long"\n', "flight.duration", "ballistic"),
    ],
)
def test_bad_config_exits_2_with_one_line(tmp_path, capsys, text, field, reason):
    line = _bad(tmp_path, text, capsys)
    assert line.startswith(f"slipgait: error: {field}: "), line
    assert reason in line, line


def test_missing_config_file(tmp_path, capsys):
    code = main(["hop", "--config", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and "file not found" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_simulation_failure_exits_3_and_keeps_old_output(tmp_path, capsys):
    """Table 2 as printed: the zero dynamics diverges in stance; exit 3, DIR untouched."""
    out = tmp_path / "out"
    assert main(["hop", "--no-solve", "--hops", "1", "--no-figures", "--out", str(out)]) == 0
    before = (out / "summary.json").read_bytes()  # a directory slipgait wrote
    capsys.readouterr()
    cfg = tmp_path / "t2.toml"
    cfg.write_text(
        "[touchdown]\ntheta = [0.3141592653589793, -0.5235987755982988, "
        "0.39269908169872414]\ndtheta = [16.7, -13.7, 0.0]\n[gait]\nsolve = false\n"
    )
    code = main(["hop", "--config", str(cfg), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 3
    assert "zero_dynamics_diverged" in err and "stance at t = 0.053" in err
    assert len(err.strip().splitlines()) == 1
    assert (out / "summary.json").read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "t2.toml"]


def test_console_script_bad_input_has_no_traceback(tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[controller]\nkd = -1\n")
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "slipgait",
            "hop",
            "--config",
            str(cfg),
            "--out",
            str(tmp_path / "o"),
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip() == "slipgait: error: controller.kd: must be non-negative, got -1.0"


def test_bad_option_is_usage_error(capsys):
    with pytest.raises(SystemExit) as info:
        main(["hop", "--bogus"])
    assert info.value.code == 2


@pytest.mark.parametrize(
    "args, reason",
    [
        (["hop", "--ramp-rate", "0.01"], "ramps a --speed-schedule"),
        (["hop", "--speed-schedule", "0.2:2,0.3:2", "--ramp-rate", "0"], "within (0, 1]"),
        (["hop", "--speed-schedule", "0.2:2,0.3:2", "--ramp-rate", "nan"], "within (0, 1]"),
        (["validate", "--engine", "mujoco", "--ramp-rate", "0.01"], "ramps a --speed-schedule"),
    ],
)
def test_ramp_rate_bad_input_is_one_line(tmp_path, capsys, args, reason):
    """--ramp-rate without a schedule, or outside (0, 1] m/s per hop: exit 2 before any
    gait is solved, one line naming the option."""
    assert main([*args, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("slipgait: error: --ramp-rate: ")
    assert reason in err[0]
    assert not (tmp_path / "out").exists()


def test_ramp_rate_default_in_help_is_the_jobs():
    """The CLI's help states the hop job's ramp without importing the jobs (cli.common)."""
    from slipgait.cli.common import RAMP_RATE_DEFAULT
    from slipgait.jobs.hop import RAMP_RATE

    assert RAMP_RATE_DEFAULT == RAMP_RATE


@pytest.mark.parametrize("rate", [0.025, 0.01])
def test_schedule_speeds_ramp_at_the_given_rate(rate):
    """Each hop's nominal speed moves toward its segment's speed by at most ``rate``, and
    reaches it: 0.2 -> 0.3 m/s takes ceil(0.1 / rate) hops."""
    from slipgait.jobs.hop import schedule_speeds

    speeds = schedule_speeds([(0.2, 3), (0.3, 20), (0.2, 20)], rate)
    assert speeds.size == 43
    steps = np.diff(speeds)
    assert np.all(np.abs(steps) <= rate + 1e-12)
    ramp = math.ceil(0.1 / rate - 1e-9)
    np.testing.assert_allclose(speeds[3 + ramp - 1 : 23], 0.3, atol=1e-12)
    assert speeds[3 + ramp - 2] < 0.3 - 1e-9  # not there one hop earlier
    np.testing.assert_allclose(speeds[23 + ramp - 1 :], 0.2, atol=1e-12)
