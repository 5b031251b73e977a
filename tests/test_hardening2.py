"""Hardening, round two (issue 25, items 11-14): sizes bounded, no traceback where a one-line
exit 2 belongs, every argument checked before any work, no silent or wrong messages.

In-process through :func:`slipgait.cli.main` where the behaviour allows; a subprocess where
it needs one (the peak memory of a deep TOML key).  "Before any work" is checked by making
the gait solve and the simulation fail the test if they are reached.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from slipgait.cli import main
from slipgait.errors import ConfigError

BIG = "9" * 400  # a 400-digit integer: no float holds it


def one_error_line(capsys, field: str) -> str:
    """The single stderr line of a failed command, which names ``field``."""
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    head = f"slipgait: error: {field}"
    assert lines[0].startswith(head) and lines[0][len(head)] in ":[", err  # or one entry
    assert "Traceback" not in err
    return lines[0]


@pytest.fixture
def no_work(monkeypatch):
    """Any gait solve or simulation of a hop fails the test: the check must come first."""

    def forbidden(*args, **kwargs):
        raise AssertionError("the work started before the arguments were checked")

    import slipgait.analysis.library as library
    import slipgait.design.run as design_run
    import slipgait.jobs.hop as hop
    import slipgait.jobs.library as jobs_library
    import slipgait.jobs.validate as validate

    for module, name in (
        (hop, "find_periodic_gait"),
        (hop, "run_hops"),
        (hop, "given_gait"),
        (library, "find_gait"),
        (jobs_library, "find_periodic_gait"),
        (design_run, "open_study"),
        (validate, "_gait_at"),
    ):
        monkeypatch.setattr(module, name, forbidden)


# ====================================================================== 11: sizes bounded
DEEP_KEY = "a" + ".a" * 30_000 + " = 1\n"  # 60 kB: 3.5 GB in tomllib before the bound


def test_a_deeply_dotted_toml_key_is_refused_before_tomllib_in_little_memory(tmp_path):
    cfg = tmp_path / "deep.toml"
    cfg.write_text(DEEP_KEY)
    # the child's own peak: VmHWM (it starts anew at exec; ru_maxrss is kept across exec on
    # Linux, so a child forked from a pytest of 1.1 GB read 1.1 GB, and RUSAGE_CHILDREN is the
    # largest of every child the test process ever waited for)
    code = (
        "import re, sys\n"
        "from slipgait.cli import main\n"
        f"status = main(['hop', '--config', {str(cfg)!r}, '--out', {str(tmp_path / 'o')!r}])\n"
        "text = open('/proc/self/status').read()\n"
        "print(re.search(r'VmHWM:\\s+(\\d+) kB', text).group(1))\n"
        "sys.exit(status)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith("slipgait: error: --config: "), proc.stderr
    assert "dotted key of more than 16 parts" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert int(proc.stdout.split()[-1]) < 1_000_000  # KiB: under 1 GB (tomllib took 3.5 GB)


@pytest.mark.parametrize(
    "text",
    [
        DEEP_KEY,
        "[" + "t." * 40 + "x]\n",  # a table header
        "[[" + "t." * 40 + "x]]\n",  # an array of tables
        "x = {" + "a." * 40 + "b = 1}\n",  # inside an inline table
        '"q".' * 30 + "z = 1\n",  # quoted parts count as parts
        "k = 1\n" * 20_001,  # too many keys
    ],
)
def test_too_deep_or_too_many_keys_are_one_line_naming_the_file(tmp_path, capsys, text):
    cfg = tmp_path / "c.toml"
    cfg.write_text(text)
    assert main(["hop", "--config", str(cfg), "--out", str(tmp_path / "o")]) == 2
    one_error_line(capsys, "--config")


def test_deep_keys_in_a_set_value_and_a_study_file_are_refused(tmp_path, capsys, no_work):
    value = "{" + "a." * 30_000 + "b = 1}"
    assert main(["hop", "--set", f"gait.speed={value}", "--out", str(tmp_path / "o")]) == 2
    one_error_line(capsys, "--set")
    study = tmp_path / "s.toml"
    study.write_text("[parameters]\n" + "p." * 30_000 + "x = [1.0]\n")
    assert main(["design", "sweep", "--study", str(study), "--out", str(tmp_path / "d")]) == 2
    one_error_line(capsys, "--study")


def test_no_valid_configuration_is_refused_by_the_key_scan(tmp_path):
    from slipgait.io.config import check_toml_text, default_config_toml, load_config

    check_toml_text(default_config_toml(), "--config", "default")
    # the documented shapes: dotted keys, floats, dates, quoted dots, dotted comments
    cfg = tmp_path / "ok.toml"
    cfg.write_text(
        "links.torso.mass = 0.5\n"
        "[gait]\nspeed = 1.5e-1\n"
        "[touchdown]\ntheta = [0.1, -0.5, 0.03]\n"
        '# a comment with a.b.c.d.e.f.g.h and "quoted.text.with.many.dots.in.it.a.b.c.d.e.f"\n'
    )
    assert load_config(cfg).problem.chain.links[-1].mass == 0.5
    check_toml_text(
        '[parameters]\n"torso.mass" = [0.4, 0.5]\n"slip.stiffness_per_mass" = '
        "{from = 2500.0, to = 3500.0, steps = 5}\n"
        "stamp = 1979-05-27T07:32:00.999\nurl = 'http://a.b.c.d.e.f.g.h.i.j.k.l.m.n.o.p.q.r'\n",
        "--study",
        "s",
    )


def test_workers_are_bounded_before_any_work(tmp_path, capsys, no_work):
    from slipgait.cluster import max_workers

    top = max_workers()
    study = tmp_path / "s.toml"
    study.write_text("[parameters]\n'torso.mass' = [0.4, 0.5]\n")
    commands = [
        ["gait", "library", "--from", "0", "--to", "0"],
        ["gait", "sweep", "--parameter", "hop-height", "--from", "0.01", "--to", "0.02"],
        ["gait", "optimize", "--objective", "work"],
        ["design", "sweep", "--study", str(study)],
        ["slip", "map", "--grid", "5"],
    ]
    for command in commands:
        for bad in ("1000000", str(top + 1), "0", "-3"):
            argv = command + ["--workers", bad, "--out", str(tmp_path / "o")]
            assert main(argv) == 2, argv
            line = one_error_line(capsys, "--workers")
            assert ("at most" in line) == (int(bad) > 0), line
    assert not (tmp_path / "o").exists()


def test_workers_with_a_scheduler_and_partial_tls_files_are_refused_up_front(
    tmp_path, capsys, no_work
):
    study = tmp_path / "s.toml"
    study.write_text("[parameters]\n'torso.mass' = [0.4, 0.5]\n")
    base = ["design", "sweep", "--study", str(study), "--out", str(tmp_path / "o")]
    assert main(base + ["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"]) == 2
    one_error_line(capsys, "--workers")
    assert main(base + ["--tls-ca-file", "ca.pem"]) == 2
    one_error_line(capsys, "--tls-ca-file")


def test_a_speed_schedule_has_the_bound_of_hops_in_all(tmp_path, capsys, no_work):
    out = str(tmp_path / "o")
    assert main(["hop", "--speed-schedule", "0.2:100000,0.3:100000", "--out", out]) == 2
    line = one_error_line(capsys, "--speed-schedule")
    assert "200000 hops in all: at most 10000" in line
    assert main(["hop", "--speed-schedule", "0.2:5000,0.3:5001", "--out", out]) == 2
    one_error_line(capsys, "--speed-schedule")
    from slipgait.jobs.hop import parse_schedule

    assert sum(n for _, n in parse_schedule("0.2:5000,0.3:5000")) == 10_000
    with pytest.raises(ConfigError, match="at most 1000"):  # validate's --hops bound
        from slipgait.jobs.validate import parse_speed_schedule

        parse_speed_schedule("0.2:600,1.0:600")


def test_run_hop_job_refuses_a_schedule_over_the_bound(tmp_path, no_work):
    from slipgait.io.config import default_config
    from slipgait.jobs.hop import run_hop_job

    with pytest.raises(ConfigError) as err:
        run_hop_job(default_config(), tmp_path / "o", schedule=[(0.2, 6000), (0.3, 6000)])
    assert err.value.field == "--speed-schedule"


def test_slip_toolkit_max_steps_is_bounded(tmp_path, capsys):
    for bad in ("1000000000", "0", BIG):
        argv = ["slip", "fixed-point", "--set", f"slip_toolkit.max_steps={bad}"]
        assert main(argv) == 2
        one_error_line(capsys, "slip_toolkit.max_steps")
    from slipgait.slip.options import MAX_STEPS, SlipToolkitOptions

    assert SlipToolkitOptions(max_steps=MAX_STEPS).max_steps == MAX_STEPS


def _mujoco():
    return pytest.importorskip("mujoco")


@pytest.mark.parametrize("controller", ["closed-loop", "feed-forward"])
@pytest.mark.parametrize("timestep", ["1e-12", "0", "-1e-4", "nan", "2e-3"])
def test_validate_timestep_is_bounded_before_any_work(
    tmp_path, capsys, no_work, controller, timestep
):
    _mujoco()
    argv = ["validate", "--engine", "mujoco", "--controller", controller]
    argv += [f"--timestep={timestep}", "--out", str(tmp_path / "o")]
    assert main(argv) == 2
    one_error_line(capsys, "--timestep")


def test_validate_checks_the_mujoco_steps_before_any_work(tmp_path, capsys, no_work):
    _mujoco()
    argv = ["validate", "--engine", "mujoco", "--timestep", "1e-6", "--hops", "1000"]
    assert main(argv + ["--out", str(tmp_path / "o")]) == 2
    line = one_error_line(capsys, "--timestep")
    assert "MuJoCo steps, above the limit" in line
    from slipgait.io.config import default_config
    from slipgait.jobs.validate import check_mujoco_work

    check_mujoco_work(default_config(), 1000, 5e-5)  # the replay's default: accepted
    check_mujoco_work(default_config(), 1000, 5e-4)  # the closed loop's default


# ============================================== 12: no traceback where an exit 2 belongs
FLOAT_KEYS = [
    "gait.speed",
    "gait.hop_height",
    "gait.torque_limit",
    "gait.clearance",
    "flight.duration",
    "flight.hold_time",
    "simulation.max_step",
    "slip.stiffness_per_mass",
    "controller.kp",
    "output.sample_rate_hz",
    "control.landing_speed",
    "slip_toolkit.rtol",
    "slip_toolkit.atol",
    "slip_toolkit.h_max",
    "slip_toolkit.max_stance_time",
    "links.torso.mass",
    "gravity",
]


def _every_number_key():
    from slipgait.io.config import _SECTION_TYPES, RobotOptions
    from slipgait.schema import options_of

    keys = [o.key for o in options_of(RobotOptions)]
    for section, classes in _SECTION_TYPES.items():
        for cls in classes:
            for opt in options_of(cls):
                if opt.kind in (float, object, int):
                    keys.append(f"{section}.{opt.key}")
    return keys


@pytest.mark.parametrize("key", sorted(set(FLOAT_KEYS + _every_number_key())))
def test_a_400_digit_integer_in_any_number_option_is_one_line(tmp_path, key, no_work):
    from slipgait.io.config import load_config

    with pytest.raises(ConfigError) as err:
        load_config(None, [f"{key}={BIG}"])
    assert err.value.field == key, err.value
    assert "too large" in err.value.reason or "must" in err.value.reason
    section, _, name = key.rpartition(".")
    cfg = tmp_path / "c.toml"
    if section in ("", "links.torso"):
        cfg.write_text(f"[links.torso]\nmass = {BIG}\n" if section else f"{name} = {BIG}\n")
    else:
        cfg.write_text(f"[{section}]\n{name} = {BIG}\n")
    with pytest.raises(ConfigError) as err:
        load_config(cfg)
    assert err.value.field in (key, "links.torso.mass")


@pytest.mark.parametrize(
    "assignment",
    [
        f"gait.speed={BIG}",
        f"flight.duration={BIG}",
        f"flight.target_theta=[0.1, 0.2, {BIG}]",
        f"touchdown.theta=[0.1, 0.2, {BIG}]",
        "gait.speed=" + "9" * 5000,  # beyond Python's 4300 digits of int()
    ],
)
def test_huge_integers_through_set_and_cli_are_exit_2(tmp_path, capsys, no_work, assignment):
    assert main(["hop", "--set", assignment, "--out", str(tmp_path / "o")]) == 2
    one_error_line(capsys, assignment.split("=")[0])


def test_a_5000_digit_integer_in_a_config_file_is_exit_2(tmp_path, capsys, no_work):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[gait]\nspeed = " + "9" * 5000 + "\n")
    assert main(["hop", "--config", str(cfg), "--out", str(tmp_path / "o")]) == 2
    one_error_line(capsys, "--config")


@pytest.mark.parametrize("seed", ["-1", str(2**63), BIG])
def test_a_bad_seed_is_refused_before_the_gait_solve(tmp_path, capsys, no_work, seed):
    argv = ["hop", "--stabilize", "--noise", "1e-3", "0", "--seed", seed]
    assert main(argv + ["--out", str(tmp_path / "o")]) == 2
    one_error_line(capsys, "--seed")


GOOD_TD = {"theta_rad": [0.31, -0.52, 0.03], "dtheta_rad_s": [5.66, -11.64, 7.89]}


@pytest.mark.parametrize(
    ("text", "where"),
    [
        (json.dumps(["a", "b"]), "expected a JSON object, got a list of 2"),
        (json.dumps({"touchdown_state": ["x", "y"]}), "touchdown_state: expected an object"),
        (
            json.dumps({"touchdown_state": {"theta_rad": ["a", "b", "c"], "dtheta_rad_s": []}}),
            "touchdown_state.theta_rad[0]: expected a finite number, got str 'a'",
        ),
        (
            json.dumps({"touchdown_state": {"theta_rad": 5, "dtheta_rad_s": [1, 2, 3]}}),
            "touchdown_state.theta_rad: expected a list of 3 numbers, got int 5",
        ),
        (
            '{"touchdown_state": {"theta_rad": [' + BIG + ', 1, 2], "dtheta_rad_s": [1, 2, 3]}}',
            "touchdown_state.theta_rad[0]: expected a finite number, got an integer too large",
        ),
        ('{"touchdown_state": {"theta_rad": [' + "9" * 5000 + "]}}", "more than 4300 digits"),
        (
            json.dumps({"touchdown_state": GOOD_TD, "flight_time_s": "0.1"}),
            "flight_time_s: expected a positive number, got str '0.1'",
        ),
        (
            '{"touchdown_state": ' + json.dumps(GOOD_TD) + ', "flight_time_s": ' + BIG + "}",
            "flight_time_s: expected a positive number",
        ),
        (
            json.dumps(
                {
                    "touchdown_state": GOOD_TD,
                    "flight_time_s": 0.1,
                    "flight_profile": {"kind": "cubic", "early_offset_rad": 3},
                }
            ),
            "flight_profile.early_offset_rad: expected a list of 2 numbers, got int 3",
        ),
        (
            json.dumps({"touchdown_state": GOOD_TD, "flight_time_s": 0.1, "flight_profile": 7}),
            "flight_profile: expected an object, got int 7",
        ),
        (
            json.dumps(
                {"touchdown_state": GOOD_TD, "flight_time_s": 0.1, "flight_profile": {"kind": 1}}
            ),
            "flight_profile.kind: expected a name, got int 1",
        ),
        (
            json.dumps(
                {
                    "touchdown_state": GOOD_TD,
                    "flight_time_s": 0.1,
                    "flight_profile": {
                        "kind": "septic",
                        "early_offset_rad": [0, 0],
                        "late_offset_rad": [0, 0],
                    },
                }
            ),
            "flight_profile.kind: expected one of",
        ),
    ],
)
def test_every_gait_json_field_error_names_the_field_and_what_was_expected(
    tmp_path, capsys, no_work, text, where
):
    gait = tmp_path / "gait.json"
    gait.write_text(text)
    assert main(["hop", "--gait", str(gait), "--out", str(tmp_path / "o")]) == 2
    line = one_error_line(capsys, "--gait")
    assert where in line, line
    assert "object is not" not in line and "Error" not in line


def test_an_empty_study_file_is_exit_2(tmp_path, capsys, no_work):
    for text in ("", "[study]\n", "[fixed]\n'torso.mass' = 0.5\n"):
        study = tmp_path / "empty.toml"
        study.write_text(text)
        argv = ["design", "sweep", "--study", str(study), "--out", str(tmp_path / "o")]
        assert main(argv + ["--workers", "1"]) == 2
        one_error_line(capsys, "parameters")


@pytest.mark.parametrize(
    ("text", "field"),
    [
        (f"[parameters]\n'torso.mass' = [0.4, {BIG}]\n", "parameters.torso.mass[1]"),
        (
            "[parameters]\n'torso.mass' = {from = 0.4, to = 0.6, steps = 1000000000}\n",
            "parameters.torso.mass.steps",
        ),
        (
            "[study]\ndesign = 'lhs'\nsamples = 100000000000\n"
            "[parameters]\n'torso.mass' = {min = 0.4, max = 0.6}\n",
            "study.samples",
        ),
        (f"[study]\nchunk_size = {BIG}\n[parameters]\n'torso.mass' = [0.4]\n", "study.chunk_size"),
        (
            f"[parameters]\n'torso.mass' = [0.4]\n[fixed]\n'gait.speed' = {BIG}\n",
            "fixed.gait.speed",
        ),
    ],
)
def test_study_sizes_and_huge_numbers_are_one_line(tmp_path, capsys, no_work, text, field):
    study = tmp_path / "s.toml"
    study.write_text(text)
    argv = ["design", "sweep", "--study", str(study), "--out", str(tmp_path / "o")]
    assert main(argv + ["--workers", "1"]) == 2
    one_error_line(capsys, field)


# ======================================================= 13: every argument before the work
def test_design_sweep_workers_0_is_refused_before_the_reference_gait(tmp_path, capsys, no_work):
    study = tmp_path / "s.toml"
    study.write_text("[parameters]\n'torso.mass' = [0.4, 0.5]\n")
    argv = ["design", "sweep", "--study", str(study), "--out", str(tmp_path / "o")]
    assert main(argv + ["--workers", "0"]) == 2
    one_error_line(capsys, "--workers")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("argv", "field"),
    [
        (["hop", "--seed", "-1", "--noise", "1e-3", "0"], "--seed"),
        (["hop", "--speed-schedule", ""], "--speed-schedule"),
        (["hop", "--speed-schedule", "0.2:2", "--ramp-rate", "2"], "--ramp-rate"),
        (["hop", "--noise", "2", "0"], "--noise"),
        (["hop", "--push", "1:9,0"], "--push"),
        (["gait", "optimize", "--objective", "work", "--max-iterations", "0"], "--max-iterations"),
        (
            ["gait", "optimize", "--objective", "work", "--max-iterations", "100000000"],
            "--max-iterations",
        ),
        (["gait", "optimize", "--objective", "work", "--friction-limit", "-1"], "--friction-limit"),
        (["gait", "optimize", "--objective", "work", "--torque-limit", "nan"], "--torque-limit"),
        (["gait", "library", "--clearance", "inf"], "--clearance"),
        (["gait", "library", "--step", "1e-9"], "--step"),
        (["compare", "--repeats", "0"], "--repeats"),
    ],
)
def test_argument_checks_come_before_any_work(tmp_path, capsys, no_work, argv, field):
    assert main(argv + ["--out", str(tmp_path / "o")]) == 2
    one_error_line(capsys, field)


# =========================================================== 14: silent or wrong messages
def test_a_failing_perturbed_run_exits_3_after_writing_its_hops(tmp_path, capsys):
    out = tmp_path / "p"
    argv = ["hop", "--perturb", "dtheta3=0.01", "--hops", "12", "--no-figures", "--out", str(out)]
    assert main(argv) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("slipgait: simulation failed: hop "), err
    summary = json.loads((out / "summary.json").read_text())
    failure, done = summary["failure"], summary["hops_completed"]
    assert failure is not None and failure["hop"] == done >= 1
    assert f"(hops 0..{done - 1} written to {out})" in err[0]
    assert summary["perturbation"]["failure"] is not None
    # the failure's time is the hop's, not the run's (README "Exit 3"): the failing hop starts
    # after the last row of the hops written
    import csv

    with (out / "trajectory.csv").open() as fh:
        last_t = float(list(csv.DictReader(fh))[-1]["t"])
    assert 0.0 <= failure["time_s"] < last_t
    assert failure["time_s"] < 0.5  # one hop's flight, not 4 hops' time
    assert f"at t = {failure['time_s']:.6g} s" in err[0]


def test_failure_time_is_counted_from_the_start_of_its_hop():
    """simulate_hops_until_failure, the multi-hop runner of every command: hop k's failure at
    the same point of its hop as the first hop's reports the same time."""
    import numpy as np

    from slipgait.errors import SimulationFailure
    from slipgait.simulation.hop import _since_hop_start

    exc = SimulationFailure("no_touchdown", "flight", 1.25, "m", np.zeros(6))
    exc.hop = 3
    rebased = _since_hop_start(exc, 1.0)
    assert rebased.time == pytest.approx(0.25) and rebased.hop == 3
    assert "flight at t = 0.25 s" in str(rebased)


def test_noise_errors_name_the_real_option(tmp_path, capsys):
    from slipgait.simulation.hop import Disturbances

    with pytest.raises(ConfigError) as err:
        Disturbances(noise_theta=2.0)
    assert err.value.field == "--noise" and "RAD" in err.value.reason
    assert main(["hop", "--noise", "0", "5", "--out", str(tmp_path / "o")]) == 2
    line = one_error_line(capsys, "--noise")
    assert "--noise-theta" not in line and "RAD_S" in line


# ------------------------------------------------ 12: a damaged result folder for `report`
@pytest.fixture(scope="module")
def hop_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "hop"
    assert main(["hop", "--no-solve", "--hops", "2", "--no-figures", "--out", str(out)]) == 0
    assert main(["hop", "--hops", "1", "--no-figures", "--out", str(out.with_name("gait"))]) == 0
    return out


def _all_strings(path: Path) -> None:
    data = json.loads(path.read_text())
    path.write_text(json.dumps({k: "x" for k in data}))


def _theta_text(path: Path) -> None:
    data = json.loads(path.read_text())
    data["touchdown_state"]["theta_rad"] = "abc"
    data["floquet_multipliers"] = 5
    path.write_text(json.dumps(data))


@pytest.mark.parametrize(
    ("run", "file", "damage"),
    [
        ("hop", "summary.json", "[1, 2]"),
        ("hop", "summary.json", "garbage{"),
        ("hop", "summary.json", '{"a": ' + "9" * 5000 + "}"),
        ("hop", "summary.json", _all_strings),
        ("hop", "trajectory.csv", "a,b\n1,2\n"),
        ("hop", "config.toml", "[["),
        ("gait", "gait.json", '["a"]'),
        ("gait", "gait.json", _all_strings),
        ("gait", "gait.json", _theta_text),
    ],
)
def test_report_of_a_damaged_folder_names_the_file(hop_run, tmp_path, capsys, run, file, damage):
    import shutil

    folder = tmp_path / run
    shutil.copytree(hop_run.with_name(run), folder)
    if callable(damage):
        damage(folder / file)
    else:
        (folder / file).write_text(damage)
    before = (folder / "report.html").read_bytes() if (folder / "report.html").exists() else None
    assert main(["report", str(folder)]) == 2
    line = one_error_line(capsys, "DIR")
    assert str(folder / file) in line and ("damaged" in line or "not readable" in line), line
    after = (folder / "report.html").read_bytes() if (folder / "report.html").exists() else None
    assert after == before  # nothing rewritten


def test_report_of_an_intact_folder_still_works(hop_run, capsys):
    assert main(["report", str(hop_run.with_name("gait"))]) == 0
    assert "report.html" in capsys.readouterr().out


# ------------------------------------------ 11, 13, 14: the audit of every command's options
@pytest.mark.parametrize(
    ("argv", "field"),
    [
        (["hop", "--hop-height", "1e300"], "--hop-height"),
        (["hop", "--speed", "1e300"], "--speed"),
        (["hop", "--push", "99999999999999999999999:0.1,0"], "--push"),
        (["hop", "--hops", "3", "--ground-step", "3:0.01"], "--ground-step"),
        (["hop", "--stabilize", "--known-steps"], "--known-steps"),  # silently nothing
        (["hop", "--speed-schedule", ",".join(["0.2:1"] * 10_000)], "--speed-schedule"),
        (
            ["gait", "sweep", "--parameter", "hop-height", "--from", "0.01", "--to", "0.02"]
            + ["--free", "theta3,theta3"],
            "--free",
        ),
        (["gait", "library", "--hop-height", "-1"], "--hop-height"),
        (["gait", "library", "--clearance", "-1"], "--clearance"),
        (["gait", "library", "--step", "1e-300"], "--step"),
        (["gait", "library", "--from", "1e308", "--to", "1e308"], "--from"),
        (["compare", "--speeds", ",".join(f"{0.01 * i:.2f}" for i in range(1, 200))], "--speeds"),
    ],
)
def test_audited_options_are_bounded_and_named(tmp_path, capsys, no_work, argv, field):
    assert main(argv + ["--out", str(tmp_path / "o")]) == 2
    line = one_error_line(capsys, field)
    assert len(line) < 300  # no 300-digit count in it


@pytest.mark.parametrize(
    ("extra", "field"),
    [
        (["--seed", "-1"], "--seed"),
        (["--terrain", "steps", "--seed", "-1"], "--seed"),
        (["--speed", "1e300"], "--speed"),
        (["--speed", "nan"], "--speed"),
        (["--control-rate", "1e-300"], "--control-rate"),
        (["--friction", "-1"], "--friction"),
        (["--controller", "feed-forward", "--friction", "nan"], "--friction"),
        (["--controller", "feed-forward", "--timestep", "2e-4"], "--timestep"),
    ],
)
def test_validate_options_before_any_work(tmp_path, capsys, no_work, extra, field):
    _mujoco()
    argv = ["validate", "--engine", "mujoco", *extra, "--out", str(tmp_path / "o")]
    assert main(argv) == 2
    one_error_line(capsys, field)


def test_the_reference_slip_engine_refuses_a_step_that_never_ends(capsys):
    argv = ["slip", "fixed-point", "--engine", "reference", "--set", "slip_toolkit.h_max=1e-9"]
    assert main(argv) == 2
    line = one_error_line(capsys, "slip_toolkit.h_max")
    assert "steps per stance" in line


def test_validate_reads_the_whole_gait_json_before_its_progress_bar(tmp_path, capsys, no_work):
    _mujoco()
    gait = tmp_path / "gait.json"
    gait.write_text(
        json.dumps(
            {
                "touchdown_state": GOOD_TD,
                "flight_time_s": 0.1,
                "flight_profile": {"kind": "cubic", "early_offset_rad": 1.0},
            }
        )
    )
    argv = ["validate", "--engine", "mujoco", "--gait", str(gait), "--out", str(tmp_path / "o")]
    assert main(argv) == 2
    one_error_line(capsys, "--gait")  # the only line: no progress bar before it


def test_sizes_of_a_study_and_a_gait_json(tmp_path, capsys, no_work):
    from slipgait.design.study import MAX_POINTS

    study = tmp_path / "s.toml"
    study.write_text(
        "[parameters]\n'torso.mass' = {from = 0.4, to = 0.6, steps = 1000}\n"
        "'thigh.mass' = {from = 0.1, to = 0.3, steps = 1000}\n"
    )
    argv = ["design", "sweep", "--study", str(study), "--out", str(tmp_path / "d")]
    assert main(argv + ["--workers", "1"]) == 2  # 1e6 points: minutes of planning
    assert f"at most {MAX_POINTS}" in one_error_line(capsys, "parameters")
    gait = tmp_path / "gait.json"
    gait.write_text(json.dumps({"touchdown_state": GOOD_TD, "pad": "x" * 1_100_000}))
    assert main(["hop", "--gait", str(gait), "--out", str(tmp_path / "o")]) == 2
    one_error_line(capsys, "--gait")
