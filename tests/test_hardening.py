"""Hardening (issue 17): output paths never destroy a user's files, swaps are recoverable,
sweeps never lose rows, workers die with their parent, interrupts exit 130.

Subprocess tests for paths, kills and signals (the console script as a user runs it); a
monkeypatched rename or write for the faults in between.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from slipgait.cli import main
from slipgait.errors import ConfigError
from slipgait.io import output
from slipgait.io.output import MARKER, atomic_directory, check_output_directory

SLIPGAIT = [sys.executable, "-m", "slipgait"]
QUICK = ["hop", "--no-solve", "--hops", "1", "--no-figures"]


def run_cli(args, cwd, **kw):
    return subprocess.run(
        SLIPGAIT + args, cwd=cwd, capture_output=True, text=True, timeout=300, **kw
    )


# ------------------------------------------------------------------ 1, 2: dangerous outputs
@pytest.mark.parametrize("out", [".", "", "..", "./", "../s"])
def test_out_never_replaces_the_working_directory_or_its_parent(tmp_path, out):
    work = tmp_path / "s"
    work.mkdir()
    (work / "keep").write_text("x")
    (work / ".git").mkdir()
    (tmp_path / "sibling").write_text("y")
    proc = run_cli(QUICK + ["--out", out], cwd=work)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith("slipgait: error: --out: ")
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr
    assert (work / "keep").read_text() == "x" and (work / ".git").is_dir()
    assert (tmp_path / "sibling").read_text() == "y"
    assert sorted(p.name for p in work.iterdir()) == [".git", "keep"]


def test_out_refuses_root_and_a_foreign_non_empty_directory(tmp_path):
    foreign = tmp_path / "data"
    foreign.mkdir()
    (foreign / "thesis.tex").write_text("years of work")
    for out in ("/", str(foreign)):
        with pytest.raises(ConfigError) as err:
            check_output_directory(out)
        assert err.value.field == "--out"
    assert main(QUICK + ["--out", str(foreign)]) == 2
    assert (foreign / "thesis.tex").read_text() == "years of work"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data"]


def test_out_that_is_a_file_or_device_exits_2(tmp_path, capsys):
    f = tmp_path / "F"
    f.write_text("precious")
    for out in (str(f), "/dev/null", str(f / "sub")):
        assert main(QUICK + ["--out", out]) == 2
        err = capsys.readouterr().err
        assert err.startswith("slipgait: error: --out:") and len(err.strip().splitlines()) == 1
    assert f.read_text() == "precious"
    assert Path("/dev/null").is_char_device()


def test_out_written_by_slipgait_is_replaced_and_keeps_the_umask(tmp_path):
    out = tmp_path / "hop"
    out.mkdir()  # an empty directory may be used
    old = os.umask(0o022)
    try:
        assert main(QUICK + ["--out", str(out)]) == 0
    finally:
        os.umask(old)
    marker = json.loads((out / MARKER).read_text())
    assert marker["written_by"] == "slipgait" and marker["command"] == "hop"
    assert (out.stat().st_mode & 0o777) == 0o755
    assert ((out / "summary.json").stat().st_mode & 0o777) == 0o644
    (out / "notes").write_text("mine")  # a file slipgait did not write: never replaced
    assert main(QUICK + ["--out", str(out)]) == 2
    assert (out / "notes").read_text() == "mine"
    (out / "notes").unlink()
    assert main(QUICK + ["--out", str(out)]) == 0  # only slipgait's files: replaced


def test_long_and_unwritable_output_paths_are_clean_errors(tmp_path, capsys):
    assert main(QUICK + ["--out", str(tmp_path / ("x" * 250))]) == 2
    assert "bytes long" in capsys.readouterr().err
    if os.geteuid() == 0:
        pytest.skip("root writes into read-only directories")
    ro = tmp_path / "ro"
    ro.mkdir(mode=0o555)
    assert main(QUICK + ["--out", str(ro / "out")]) == 2
    assert "not writable" in capsys.readouterr().err


# ------------------------------------------------------------------------- 3: the swap
_KILL_BETWEEN_RENAMES = """
import os, sys
from slipgait.io import output
dest = sys.argv[1]
real = os.replace
def replace(a, b):
    real(a, b)
    if os.fspath(a) == dest:   # the old copy moved aside, the new one not yet in place
        os._exit(9)
output.os.replace = replace
with output.atomic_directory(dest) as tmp:
    (tmp / "result").write_text("new")
"""


def _make_old(dest: Path) -> None:
    with atomic_directory(dest) as tmp:
        (tmp / "result").write_text("old")


def test_a_kill_between_the_two_renames_is_finished_by_the_next_run(tmp_path):
    dest = tmp_path / "D"
    _make_old(dest)
    proc = subprocess.run([sys.executable, "-c", _KILL_BETWEEN_RENAMES, str(dest)])
    assert proc.returncode == 9
    assert not dest.exists()  # the state a kill leaves, as the issue describes
    names = sorted(p.name for p in tmp_path.iterdir())
    assert any(n.startswith(".D.old-") for n in names) and any(
        n.startswith(".D.tmp-") for n in names
    )
    output.recover_output_directory(dest)  # what the next run does first
    assert (dest / "result").read_text() == "new"  # the complete new copy was swapped in
    assert sorted(p.name for p in tmp_path.iterdir()) == ["D"]


def test_a_kill_while_building_leaves_the_old_copy_and_its_temporary_is_cleaned(tmp_path):
    dest = tmp_path / "D"
    _make_old(dest)
    code = "\n".join(
        [
            "import os, sys",
            "from slipgait.io import output",
            "with output.atomic_directory(sys.argv[1]) as tmp:",
            "    (tmp / 'half').write_text('x')",
            "    os._exit(9)",
        ]
    )
    assert subprocess.run([sys.executable, "-c", code, str(dest)]).returncode == 9
    assert (dest / "result").read_text() == "old"
    with atomic_directory(dest) as tmp:  # the next run keeps the dead run's partial result
        (tmp / "result").write_text("newer")
    assert (dest / "result").read_text() == "newer"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["D", "D.partial"]
    assert (tmp_path / "D.partial" / "half").read_text() == "x"  # issue 25, item 6


def test_a_half_swap_with_an_incomplete_new_copy_restores_the_old_one(tmp_path):
    dest = tmp_path / "D"
    _make_old(dest)
    holder = tmp_path / ".D.old-999999999-abcdefgh"  # a PID that cannot be alive
    holder.mkdir()
    output._write_marker(holder, {"role": "holder", "of": "D"})
    os.replace(dest, holder / "D")
    building = tmp_path / ".D.tmp-999999999-abcdefgh"  # no .complete: a build that was killed
    building.mkdir()
    output._write_marker(building, {"role": "building"})
    output.recover_output_directory(dest)
    assert (dest / "result").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["D"]


def test_a_failing_rename_leaves_the_destination_untouched(tmp_path, monkeypatch):
    dest = tmp_path / "D"
    _make_old(dest)

    def broken(a, b):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(output.os, "replace", broken)
    with pytest.raises(ConfigError, match="No space left on device.*D is as it was"):
        with atomic_directory(dest) as tmp:
            (tmp / "result").write_text("new")
    monkeypatch.undo()
    assert (dest / "result").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["D"]


# ---------------------------------------------------------------- 4, 5: sweeps keep rows
def _sweep_fixture(tmp_path):
    from slipgait.analysis.families import SweepSpec, _columns, _fingerprint
    from slipgait.io.config import default_config

    base = default_config().problem
    spec = SweepSpec("flight-time", (0.1, 0.11))
    out = tmp_path / "sweep"
    output.ensure_output_directory(out, {"command": "gait sweep"})  # slipgait's marker
    output.release_output_directories(out)
    columns = _columns(base.chain)
    sweep_id = _fingerprint(base, spec)[:16]
    rows = []
    for k, v in enumerate(spec.values):
        row = dict.fromkeys(columns, "")
        row.update(index=str(k), sweep_id=sweep_id, parameter=spec.parameter, value=str(v))
        row.update(status="failed", reason="test row", stable="")
        rows.append(row)
    text = ",".join(columns) + "\n" + "".join(",".join(r[c] for c in columns) + "\n" for r in rows)
    (out / "sweep.csv").write_text(text)
    meta = {"fingerprint": _fingerprint(base, spec), "parameter": spec.parameter}
    (out / "sweep.json").write_text(json.dumps(meta))
    return base, spec, out, text


def test_a_resumed_sweep_holds_each_point_once(tmp_path):
    """Issue 25, item 4: two sweeps that an older slipgait let write one folder at once left
    every row twice ("14/14 gaits found" for 7 steps); resuming reads each point (its index)
    once and rewrites the table so (a second writer is now refused: tests/test_outputs.py)."""
    from slipgait.jobs.gait import run_sweep_job as run_sweep

    base, spec, out, text = _sweep_fixture(tmp_path)
    header, *rows = text.splitlines(keepends=True)
    (out / "sweep.csv").write_text(header + "".join(rows * 2))
    got = run_sweep(base, spec, out, figure=False)
    assert [r["index"] for r in got] == ["0", "1"]
    assert (out / "sweep.csv").read_text() == text


def test_a_kill_during_the_resume_rewrite_loses_no_row(tmp_path, monkeypatch):
    import csv

    from slipgait.jobs.gait import run_sweep_job as run_sweep

    base, spec, out, text = _sweep_fixture(tmp_path)

    def dies(self, rows):
        raise KeyboardInterrupt  # stands for a kill in the middle of the rewrite

    monkeypatch.setattr(csv.DictWriter, "writerows", dies)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(base, spec, out, figure=False)
    monkeypatch.undo()
    assert (out / "sweep.csv").read_text() == text
    rows = run_sweep(base, spec, out, figure=False)  # every value done: nothing to solve, rows kept
    assert [r["reason"] for r in rows] == ["test row", "test row"]
    assert (out / "sweep.csv").read_text() == text


def test_rows_of_another_configuration_are_refused_without_sweep_json(tmp_path):
    from dataclasses import replace

    from slipgait.jobs.gait import run_sweep_job as run_sweep

    base, spec, out, text = _sweep_fixture(tmp_path)
    (out / "sweep.json").unlink()
    other = replace(base, stiffness_per_mass=2500.0)
    with pytest.raises(ConfigError, match="rows of a sweep with other arguments"):
        run_sweep(other, spec, out, figure=False)
    assert (out / "sweep.csv").read_text() == text
    assert len(run_sweep(base, spec, out, figure=False)) == 2  # its own configuration resumes


@pytest.mark.parametrize(
    "damage",
    ["truncated-json", "binary-csv", "csv-directory"],
)
def test_damaged_sweep_metadata_is_a_clean_error(tmp_path, damage):
    from slipgait.jobs.gait import run_sweep_job as run_sweep

    base, spec, out, _ = _sweep_fixture(tmp_path)
    if damage == "truncated-json":
        (out / "sweep.json").write_text('{"fingerprint": "ab')
    elif damage == "binary-csv":
        (out / "sweep.csv").write_bytes(b"\x00\xff\xfe" * 100)
    else:
        (out / "sweep.csv").unlink()
        (out / "sweep.csv").mkdir()
    with pytest.raises(ConfigError) as err:
        run_sweep(base, spec, out, figure=False)
    assert err.value.field == "--out"


# ------------------------------------------------------------ 6: workers die with parent
def _children(pid: int) -> list[int]:
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout
    return [int(p) for p in out.split()]


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc to find the workers")
def test_killed_sweep_leaves_no_worker_alive(tmp_path):
    args = SLIPGAIT + [
        "gait", "sweep", "--parameter", "flight-time", "--from", "0.09", "--to", "0.12",
        "--steps", "40", "--workers", "2", "--out", str(tmp_path / "sw"),
    ]  # fmt: skip
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        workers: list[int] = []
        while time.monotonic() < deadline and len(workers) < 2:
            time.sleep(0.2)
            workers = [c for c in _children(proc.pid) if _alive(c)]
            assert proc.poll() is None, proc.stderr.read().decode()
        assert len(workers) >= 2, "the sweep never started its workers"
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and any(_alive(w) for w in workers):
            time.sleep(0.1)
        assert not any(_alive(w) for w in workers)
        # nothing holds the pipes open any more: reading them ends
        proc.stdout.read()
        proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()


# --------------------------------------------------------------------- 11, 16: interrupts
@pytest.mark.parametrize("delay", [0.3, 1.0, 2.0, 3.0])
def test_sigint_exits_130_and_leaves_the_destination(tmp_path, delay):
    """Ctrl-C during the imports, the kernel load, the solve or the figures: exit 130, one
    line, DIR as it was (a run that finished before the signal may replace it).  The
    handler is installed once the interpreter has started (its first ~50 ms are Python's)."""
    out = tmp_path / "hop"
    assert main(QUICK + ["--out", str(out)]) == 0
    before = (out / "summary.json").read_text()
    proc = subprocess.Popen(
        SLIPGAIT + ["hop", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) in (["hop"], ["hop", "hop.partial"])
    if proc.returncode == 0:  # finished before the signal arrived
        assert delay >= 2.0
        return
    assert proc.returncode == 130, err
    lines = err.strip().splitlines()
    assert (out / "summary.json").read_text() == before  # a complete DIR stays as it was
    if lines != ["slipgait: interrupted"]:  # amid the hops: they go beside it (issue 25, 6)
        assert lines == [f"slipgait: interrupted (hops 0..{lines[0].split('..')[1]}"]
        assert lines[0].endswith(f"written to {tmp_path / 'hop.partial'})")
        partial = json.loads((tmp_path / "hop.partial" / "summary.json").read_text())
        assert partial["interrupted"] is True
        return


def test_version_and_bare_command(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0 and capsys.readouterr().out.startswith("slipgait ")
    assert main([]) == 0
    assert "usage: slipgait" in capsys.readouterr().out


# ------------------------------------------------------------- 7: the work, estimated first
@pytest.mark.parametrize(
    "sets, field, limit",
    [
        (["output.sample_rate_hz=1e5", "simulation.max_flight_time=10"],
         "output.sample_rate_hz", "5e+06"),
        (["simulation.max_step=1e-5"], "simulation.max_step", "2e+06"),
    ],
)  # fmt: skip
def test_too_much_work_is_refused_before_starting(tmp_path, sets, field, limit):
    """20 hops at 100 kHz for up to 10.5 s each: 2.1e7 trajectory rows (the issue's 3.2 GB);
    max_step 1e-5 s over 20 hops of up to 1.5 s: 3e6 integrator steps.  Exit 2 naming the
    option and the limit, before anything is simulated or written."""
    args = ["hop", "--no-solve", "--no-figures", "--hops", "20", "--out", str(tmp_path / "o")]
    for s in sets:
        args += ["--set", s]
    start = time.monotonic()
    proc = run_cli(args, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    line = proc.stderr.strip()
    assert line.startswith(f"slipgait: error: {field}: ") and f"limit of {limit}" in line
    assert "\n" not in line
    assert sorted(p.name for p in tmp_path.iterdir()) == []
    assert time.monotonic() - start < 60  # refused up front (a run would take minutes)


def test_the_work_estimate_admits_the_defaults_and_bounds_hops():
    from slipgait.io.config import default_config
    from slipgait.jobs.hop import MAX_TRAJECTORY_ROWS, check_work

    cfg = default_config()
    check_work(cfg, 10_000)  # a long run keeps 10 hops: 4 kHz x 1.5 s x 10 = 6e4 rows
    check_work(replace_output(cfg, 100_000.0), 20)  # 1e5 x 1.5 x 20 = 3e6 rows: admitted
    assert 100_000.0 * 1.5 * 20 < MAX_TRAJECTORY_ROWS
    assert main(QUICK + ["--hops", str(10**9)]) == 2  # --hops has the bound of gait.hops


def replace_output(cfg, rate):
    from dataclasses import replace

    return replace(cfg, output=replace(cfg.output, sample_rate_hz=rate))


# ------------------------------------------------------------ 8: every path a clean error
@pytest.mark.parametrize(
    "out, reason",
    [
        ("p" * 300 + "/x", "a component of the path is 300 bytes long"),
        ("/".join(["q" * 200] * 25) + "/x", "bytes long (at most 3900)"),
        ("F/sub", "is not a directory"),
        ("x" * 250, "the directory name is 250 bytes long"),
        ("x" * 245, "the directory name is 245 bytes long"),
        ("/", "is the root directory"),
        ("/proc/self/out", "is not writable"),  # a directory even root cannot write into
    ],
)
def test_output_path_errors_are_one_line(tmp_path, out, reason):
    (tmp_path / "F").write_text("precious")
    proc = run_cli(QUICK + ["--out", out], cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith("slipgait: error: --out: ") and reason in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr
    assert (tmp_path / "F").read_text() == "precious"


def test_export_never_replaces_a_file_slipgait_did_not_write(tmp_path):
    (tmp_path / "thesis.tex").write_text("years of work")
    for out, reason in [
        ("thesis.tex", "was not written by slipgait"),
        ("/", "is a directory"),
        (".", "is a directory"),
        ("thesis.tex/x.xml", "is not a directory"),
        ("p" * 300, "300 bytes long"),
    ]:
        proc = run_cli(["export", "mjcf", "--out", out], cwd=tmp_path)
        assert proc.returncode == 2, (out, proc.stderr)
        assert proc.stderr.startswith("slipgait: error: --out: ") and reason in proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1
    assert (tmp_path / "thesis.tex").read_text() == "years of work"
    assert run_cli(["export", "mjcf", "--out", "biped.xml"], cwd=tmp_path).returncode == 0
    first = (tmp_path / "biped.xml").read_text()
    assert run_cli(["export", "mjcf", "--out", "biped.xml"], cwd=tmp_path).returncode == 0
    assert (tmp_path / "biped.xml").read_text() == first  # its own file is replaced


@pytest.mark.parametrize(
    "argv",
    [
        ["hop", "--hops", "1", "--no-figures", "--gait", "{}"],
        ["compare", "--no-figures", "--gait", "{}"],
        ["validate", "--engine", "mujoco", "--hops", "1", "--no-figures", "--gait", "{}"],
        ["design", "sweep", "--study", "{}"],
        ["hop", "--no-solve", "--hops", "1", "--no-figures", "--config", "{}"],
    ],
)
@pytest.mark.parametrize("source", ["/dev/zero", "pipe", "dir", "damaged"])
def test_input_files_that_are_devices_pipes_or_damaged_are_one_line(tmp_path, argv, source):
    """/dev/zero was read until memory ran out (rc 137 here) and a named pipe hung forever."""
    if source == "pipe":
        os.mkfifo(tmp_path / "pipe")
        path = str(tmp_path / "pipe")
    elif source == "dir":
        path = str(tmp_path)
    elif source == "damaged":
        (tmp_path / "damaged").write_bytes(b'{"touchdown_state": \x00\xff [[[')
        path = str(tmp_path / "damaged")
    else:
        path = source
    args = [path if a == "{}" else a for a in argv] + ["--out", str(tmp_path / "out")]
    proc = run_cli(args, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr
    assert proc.stderr.startswith("slipgait: error: --")


# ---------------------------------------------------------- 9: rates, reasons, warnings
@pytest.mark.parametrize("engine", ["fast", "reference"])
def test_max_joint_rate_is_enforced_when_the_touchdown_rates_exceed_it(engine):
    """The guard max_joint_rate - max |q'| watches a downward crossing; a stance that starts
    above the limit (|dtheta2| = 11.64 rad/s > 5) never crosses it and ran to takeoff."""
    from dataclasses import replace

    from slipgait.analysis.periodic import plan_end_residual
    from slipgait.errors import SimulationFailure
    from slipgait.io.config import default_config
    from slipgait.simulation.hop import simulate_hop

    p = default_config().problem
    p = replace(p, options=replace(p.options, engine=engine, max_joint_rate=5.0))
    for run in (lambda: simulate_hop(p), lambda: plan_end_residual(p, p.touchdown, 0.115)):
        with pytest.raises(SimulationFailure) as info:
            run()  # the hop, and the fused plan-end evaluation of the solver
        exc = info.value
        assert (exc.kind, exc.phase, exc.time) == ("joint_rate_at_touchdown", "stance", 0.0)
        assert "|dtheta2| = 11.64 rad/s" in exc.message and "max_joint_rate = 5" in exc.message
    ok = replace(p, options=replace(p.options, max_joint_rate=50.0))  # above every rate: hops
    assert simulate_hop(ok).stance.t1 > 0.06


@pytest.mark.parametrize(
    "setting, field",
    [
        ("simulation.max_stance_time=1e-20", "simulation.max_stance_time"),
        ("slip.stiffness_per_mass=1e300", "slip.stiffness_per_mass"),
        ("links.torso.mass=1e300", "links.torso.mass"),
    ],
)
def test_the_issues_misleading_reasons_name_the_option(tmp_path, setting, field, capsys):
    """Once reported as "no_flight ... at t = 0 s" or blamed on touchdown.dtheta."""
    assert main(QUICK + ["--out", str(tmp_path / "o"), "--set", setting]) == 2
    assert capsys.readouterr().err.startswith(f"slipgait: error: {field}: must lie within")


_WARNS_THEN_FAILS = """
import sys
import numpy as np
import slipgait.jobs.hop as job
from slipgait.errors import SimulationFailure

def run_hop_job(*args, **kwargs):
    np.log(np.zeros(2))                 # RuntimeWarning: divide by zero
    np.sqrt(-np.ones(1))                # RuntimeWarning: invalid value
    raise SimulationFailure("no_takeoff", "stance", 0.1, "test", np.zeros(2), (("r", "m"),) * 2)

job.run_hop_job = run_hop_job
sys.argv = ["slipgait", "hop", "--no-solve", "--hops", "1", "--no-figures", "--out", sys.argv[1]]
from slipgait.cli import run
run()
"""


def test_runtime_warnings_do_not_precede_the_error_line(tmp_path):
    env = {**os.environ, "PYTHONWARNINGS": "default"}  # what a user's environment may set
    proc = subprocess.run(
        [sys.executable, "-c", _WARNS_THEN_FAILS, str(tmp_path / "o")],
        capture_output=True, text=True, timeout=120, env=env,
    )  # fmt: skip
    assert proc.returncode == 3
    assert proc.stderr.strip().splitlines() == [
        "slipgait: simulation failed: no_takeoff: test (stance at t = 0.1 s; r=0 m, r=0 m)"
    ]


# ------------------------------------------------------------------- 10: MJCF link names
EVIL = [
    'torso" pos="0 0 0"/><geom type="box" size="1 1 1" mass="1000"/><body name="x',
    "a<b>c",
    "x-->y",
    "thigh",  # a duplicate
    "",
    "a b",
]


@pytest.mark.parametrize("name", EVIL)
def test_link_names_are_restricted_at_config_load(name, tmp_path):
    from slipgait.io.config import config_from_dict, load_config

    with pytest.raises(ConfigError) as err:
        config_from_dict({"links": {"torso": {"name": name}}})
    assert err.value.field == "links.torso.name"
    with pytest.raises(ConfigError) as err:
        config_from_dict({"links": [{"name": "shank"}, {"name": "thigh"}, {"name": name}]})
    assert err.value.field == "links[2].name"
    path = tmp_path / "c.toml"
    path.write_text(f"[links.torso]\nname = {json.dumps(name)}\n")
    with pytest.raises(ConfigError):
        load_config(path)
    assert "\n" not in str(err.value)


def test_the_mjcf_writer_escapes_any_name():
    """A chain built in Python is not checked by the configuration: the writer escapes."""
    import xml.etree.ElementTree as ET
    from dataclasses import replace

    from slipgait.models.chain import PlanarChain
    from slipgait.validation.mjcf import chain_to_mjcf

    paper = PlanarChain.paper()
    names = [EVIL[0], "a<b>c & d", "x-->y--"]
    chain = PlanarChain(
        tuple(replace(lk, name=n) for lk, n in zip(paper.links, names, strict=True)),
        paper.gravity,
    )
    xml = chain_to_mjcf(chain, foot="free")
    root = ET.fromstring(xml)  # well-formed: the comment and the attributes hold
    bodies = root.findall(".//body")
    assert [b.get("name") for b in bodies] == names  # the names as given, nothing injected
    geoms = root.findall(".//geom")
    assert sorted(g.get("name") for g in geoms) == sorted(
        ["ground", "foot"] + [f"{n}_visual" for n in names]
    )
    assert all(g.get("type") != "box" for g in geoms)
    mujoco = pytest.importorskip("mujoco")
    model = mujoco.MjModel.from_xml_string(xml)
    assert (model.nbody, model.ngeom) == (4, 5)
    total = float(model.body_mass.sum())
    assert total == pytest.approx(chain.total_mass, rel=1e-12)  # no 1000 kg box


# --------------------------------------------------- 12, 16: numba's cache, compile notice
def _unwritable_copy(tmp_path) -> tuple[Path, dict]:
    """A copy of the package whose every __pycache__ is a plain file (no cache beside the
    sources, for root too), with NUMBA_CACHE_DIR and HOME under a file (no user cache)."""
    import shutil

    import slipgait

    pkg = tmp_path / "pkg"
    shutil.copytree(
        Path(slipgait.__file__).parent, pkg / "slipgait",
        ignore=shutil.ignore_patterns("__pycache__"),
    )  # fmt: skip
    for d in [pkg, *[p for p in pkg.rglob("*") if p.is_dir()]]:
        (d / "__pycache__").write_text("")
    blocked = tmp_path / "blocked"
    blocked.write_text("")
    env = {k: v for k, v in os.environ.items() if k not in ("XDG_CACHE_HOME", "PYTHONWARNINGS")}
    env.update(
        PYTHONPATH=str(pkg), NUMBA_CACHE_DIR=str(blocked / "numba"), HOME=str(blocked),
        PYTHONDONTWRITEBYTECODE="1",
    )  # fmt: skip
    if os.geteuid() != 0:
        for p in [pkg, *pkg.rglob("*")]:
            p.chmod(p.stat().st_mode & ~0o222)
    return pkg, env


@pytest.mark.slow
def test_an_unwritable_numba_cache_falls_back_to_compiling(tmp_path):
    """numba raised "cannot cache function ...: no locator available" on import, so every
    command failed, `config --check` included.  Now: one warning line, then the command."""
    from slipgait.runtime import COMPILE_NOTICE, NO_CACHE_WARNING

    pkg, env = _unwritable_copy(tmp_path)
    cfg = tmp_path / "c.toml"
    cfg.write_text("[links.torso]\nmass = 0.5\n")
    for args in (["config", "--check", str(cfg)], QUICK + ["--out", str(tmp_path / "o")]):
        proc = subprocess.run(
            SLIPGAIT + args, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600
        )
        assert proc.returncode == 0, proc.stderr
        import_check = "import slipgait; print(slipgait.__file__)"
        here = subprocess.run([sys.executable, "-c", import_check], env=env, capture_output=True,
                              text=True).stdout  # fmt: skip
        assert here.startswith(str(pkg))  # the copy ran, not the installed package
        lines = proc.stderr.strip().splitlines()
        assert lines.count(NO_CACHE_WARNING) == 1
        assert all(ln == NO_CACHE_WARNING or ln.startswith("slipgait: compiling") for ln in lines)
        if args[0] == "hop":  # the kernels compiled (no cache), and said so once
            notice = [ln for ln in lines if ln.startswith("slipgait: compiling")]
            assert len(notice) == 1 and "no kernel cache" in notice[0]
            assert COMPILE_NOTICE.split(" (")[0] in notice[0]
            assert json.loads((tmp_path / "o" / "summary.json").read_text())["hops_completed"]
    assert not any(p.suffix in (".nbi", ".nbc") for p in tmp_path.rglob("*"))


def test_the_compile_notice_is_printed_on_a_cache_miss_only(tmp_path):
    """A kernel of a fresh module (its cache empty) is compiled: the notice, once; the same
    kernel loaded from its cache in a second process: no notice."""
    mod = tmp_path / "slipgait_probe_kernels.py"
    mod.write_text(
        "from slipgait.runtime import jit\n"
        "f = jit(nogil=True)(lambda x: x + 1.0)\n"
        "g = jit(nogil=True)(lambda x: 2.0 * x)\n"
    )
    code = (
        "import slipgait_probe_kernels as k\n"
        "from slipgait.runtime import announce_compiles\n"
        "announce_compiles()\n"
        "print(k.f(1.0), k.g(1.0))\n"
    )
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    runs = [
        subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True,
                       text=True, timeout=300)
        for _ in range(2)
    ]  # fmt: skip
    assert [r.stdout.split() for r in runs] == [["2.0", "2.0"]] * 2
    assert runs[0].stderr.count("slipgait: compiling") == 1
    assert "slipgait: compiling" not in runs[1].stderr


# ----------------------------------------------------------- 14: infeasible optimization
def test_infeasible_optimization_exits_3_with_the_best_violation_and_a_table(tmp_path):
    """--torque-limit 0.1 N m: no periodic gait needs so little (the default needs 1.5 N m).
    Once exit 0 with "reduction": 0.0 and ~100 lines of JSON on stdout."""
    out = tmp_path / "opt"
    proc = run_cli(
        ["gait", "optimize", "--objective", "peak-torque", "--torque-limit", "0.1", "--out",
         str(out)], cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 3, proc.stderr
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("slipgait: simulation failed: infeasible: ")
    result = json.loads((out / "optimum.json").read_text())  # the JSON stays in the file
    assert result["feasible"] is False
    worst = result["worst_violation"]
    assert worst["label"] == "peak |tau|" and worst["limit"] == 0.1
    peak = max(v for k, v in result["optimum"].items() if k.startswith("peak_abs_tau_"))
    assert worst["value"] == peak and worst["violation"] == pytest.approx(peak - 0.1, abs=1e-12)
    assert f"violation {worst['violation']:.3g} N m" in err[0]
    table = proc.stdout
    assert "{" not in table and len(table.splitlines()) < 25
    assert "default gait" in table and "optimum" in table
    assert "constraint peak |tau| <= 0.1 N m" in table and "(violated)" in table


# -------------------------------------------------------------- 16: bench and validate
@pytest.mark.slow
def test_bench_prints_a_progress_line_per_measurement():
    from slipgait.jobs.bench import measure

    lines: list[str] = []
    result = measure("fast", quick=True, progress=lines.append)
    assert len(lines) == 7 and lines[0].startswith("warming up")
    for key, line in (("warm-up", 1), ("gait solve", 2), ("one hop", 3), ("MuJoCo", 4),
                      ("batch", 5)):  # fmt: skip
        assert lines[line].lower().startswith(key.lower()), lines
    assert lines[-1] == f"cold start: median {result['cold_start_s']:.3g} s"


def test_validate_says_what_it_is_doing(tmp_path):
    """The feed-forward replay's stages (the closed loop has its progress bar)."""
    pytest.importorskip("mujoco")
    proc = run_cli(
        ["validate", "--engine", "mujoco", "--controller", "feed-forward", "--hops", "1",
         "--no-figures", "--out", str(tmp_path / "v")], cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    lines = [ln for ln in proc.stderr.strip().splitlines() if "compiling" not in ln]  # 1st run
    assert lines == [
        "slipgait validate: solving the periodic gait...",
        "slipgait validate: replaying the stances and 1 hops in MuJoCo...",
        f"slipgait validate: writing {tmp_path / 'v'}...",
    ]


# ------------------------------------------------- gaps found by the audit of issues 17 and 18
def test_an_interrupt_before_the_librarys_handler_is_exit_130():
    """The console script's first act: an interrupt during the imports that follow (runtime's
    ~0.1 s, where a traceback used to come from) ends with exit 130 and the one line."""
    code = (
        "import os, signal, time\n"
        "from slipgait.cli import install_early_interrupt_handler\n"
        "install_early_interrupt_handler()\n"
        "os.kill(os.getpid(), signal.SIGINT)\n"
        "time.sleep(10)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 130
    assert proc.stderr.strip().splitlines() == ["slipgait: interrupted"]


@pytest.mark.parametrize("where", ["file", "--set"])
def test_deeply_nested_values_are_one_line(tmp_path, capsys, where):
    """5000 nested arrays (tomllib recurses): exit 2 naming the field, no RecursionError."""
    deep = "[" * 5000 + "]" * 5000
    if where == "file":
        path = tmp_path / "deep.toml"
        path.write_text(f"[gait]\nhops = {deep}\n")
        args = ["config", "--check", str(path)]
    else:
        args = [*QUICK, "--set", f"gait.hops={deep}", "--out", str(tmp_path / "o")]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "too deeply" in err[0]
    assert ("--config" if where == "file" else "--set") in err[0]


def test_an_empty_config_path_is_refused(tmp_path, capsys):
    assert main([*QUICK, "--config", "", "--out", str(tmp_path / "o")]) == 2
    assert "--config" in capsys.readouterr().err and not (tmp_path / "o").exists()


BIG_MAP = ["--attack-angles-deg", "60", "80", "5000", "--stiffness-range", "5000", "50000", "5000"]
LONG_MAP = ["--attack-angles-deg", "60", "80", "1000", "--stiffness-range", "5000", "50000", "1000"]


@pytest.mark.parametrize(
    "extra, field",
    [
        (["--grid", "1000000000"], "--grid"),
        (["--attack-angles-deg", "60", "80", "100000000"], "--attack-angles-deg"),
        (BIG_MAP, "--stiffness-range"),  # 2.5e7 cells (equal axes: the second named)
        ([*LONG_MAP, "--grid", "10000"], "--stiffness-range"),  # 1e10 evaluations
    ],
)
def test_slip_map_sizes_are_bounded(tmp_path, capsys, extra, field):
    """Issue 17, item 7 for ``slip map``: a grid or an axis of 1e8-1e9 points (23 GB before),
    a map of 2.5e7 cells (7 GB) and one of 1e10 apex-map evaluations are refused before the
    work starts."""
    out = tmp_path / "m"
    assert main(["slip", "map", "--over", "stiffness", *extra, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"slipgait: error: {field}")
    assert not out.exists()


def test_a_drifting_run_warns(tmp_path, capsys):
    """Issue 17, item 15: 20 open-loop hops drift off the unstable gait (multiplier 2.18:
    measured 0.2 rad/s after 20 hops); the run says so instead of only 'hop complete'."""
    out = tmp_path / "drift"
    assert main(["hop", "--hops", "20", "--no-figures", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "drifts off the periodic gait" in err
    summary = json.loads((out / "summary.json").read_text())
    assert any("drifts off" in w for w in summary["warnings"])


@pytest.mark.parametrize("command", ["sweep", "library"])
def test_a_refused_out_prints_no_progress_bar(tmp_path, command):
    """``gait sweep``/``gait library --out .``: the one-line refusal, nothing before it."""
    args = {
        "sweep": ["gait", "sweep", "--parameter", "flight-time", "--from", "0.1", "--to", "0.11",
                  "--steps", "2"],
        "library": ["gait", "library", "--from", "0", "--to", "0.1", "--step", "0.05"],
    }[command]  # fmt: skip
    proc = subprocess.run(
        [*SLIPGAIT, *args, "--out", "."], capture_output=True, text=True, timeout=300,
        cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 2
    assert (proc.stdout + proc.stderr).strip().splitlines() == [
        "slipgait: error: --out: '.' is the working directory or one of its parents: refusing"
    ]


def test_the_sweep_progress_bar_ends_at_100_percent(tmp_path):
    """Issue 17, item 16: with a failed step among them (0.08 s: the foot dips mid-flight) the
    bar still reaches the end."""
    proc = subprocess.run(
        [*SLIPGAIT, "gait", "sweep", "--parameter", "flight-time", "--from", "0.08", "--to",
         "0.09", "--steps", "2", "--workers", "1", "--out", str(tmp_path / "sw")],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "100%" in proc.stdout + proc.stderr


def test_report_finishes_a_half_swap_first(tmp_path, capsys):
    """Item 3 for ``slipgait report DIR``: a run killed between the two renames of its swap
    left DIR inside .DIR.old-*/ (its owner dead); report restores it and rebuilds the page."""
    dest = tmp_path / "D"
    assert main([*QUICK, "--out", str(dest)]) == 0
    holder = tmp_path / ".D.old-999999999-abcdefgh"  # a PID that cannot be alive
    holder.mkdir()
    output._write_marker(holder, {"role": "holder", "of": "D"})
    os.replace(dest, holder / "D")
    capsys.readouterr()
    assert main(["report", str(dest)]) == 0
    assert (dest / "report.html").is_file() and (dest / "summary.json").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["D"]


def test_an_interrupt_inside_a_callback_is_not_printed():
    """A Ctrl-C that lands in a callback of compiled code (llvmlite's object cache while numba
    compiles: seen once in CI) is 'unraisable': Python printed 'Exception ignored ...
    Traceback'.  With the handler installed the flag carries it and nothing is printed; an
    unraisable error of any other kind still is."""
    code = (
        "import os, signal\n"
        "from slipgait.runtime import install_interrupt_handler, interrupted\n"
        "install_interrupt_handler()\n"
        "class Raises:\n"
        "    def __init__(self, exc): self.exc = exc\n"
        "    def __del__(self): raise self.exc\n"
        "try:\n"
        "    os.kill(os.getpid(), signal.SIGINT)\n"
        "except KeyboardInterrupt:\n"
        "    pass\n"
        "assert interrupted()\n"
        "Raises(KeyboardInterrupt())\n"
        "Raises(ValueError('shown'))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert "KeyboardInterrupt" not in proc.stderr
    assert "ValueError: shown" in proc.stderr
