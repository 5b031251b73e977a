"""Design studies (issue 16): ``slipgait design sweep`` serial, on a real dask cluster with a
worker killed mid-run, resumed after a killed run, rerun as a no-op, and bad study files.

The study of these tests is small and fast: torso mass x SLIP stiffness around the paper's
robot at 0.5 m/s (20 gaits on request, 0.1-0.3 s each, seeded from their chunk's neighbours)
and a CoM distance that is valid for half the points (20 rows that fail at once with their
reason).  The cluster is real: a ``dask scheduler`` and ``dask worker`` processes on 127.0.0.1
(ports chosen by the system, addresses through a scheduler file), killed at the end whatever
happens.

Tolerances: runs of one study are compared to 1e-12 (the same code on the same machine gives
the same bits; the bound leaves room for nothing but last-digit library differences).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from slipgait.cli import main

PY = sys.executable
SLIPGAIT = [PY, "-m", "slipgait"]
ENV = {**os.environ, "MPLBACKEND": "Agg", "PYTHONUNBUFFERED": "1"}

STUDY = """\
[study]
design = "grid"
chunk_size = 4

[parameters]
"torso.mass" = [0.45, 0.5, 0.55, 0.6]
"slip.stiffness_per_mass" = {from = 2700.0, to = 3300.0, steps = 5}
torso.com_distance = [0.07, 0.11]    # 0.11 lies beyond the 0.1 m torso: a failed row

[fixed]
"gait.speed" = 0.5
"""
SPEED = 0.5
N_POINTS = 40
N_CHUNKS = 10


def _study(tmp_path: Path, text: str = STUDY, name: str = "study.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _sweep(study: Path, out: Path, *extra: str) -> list[str]:
    return ["design", "sweep", "--study", str(study), "--out", str(out), "--no-progress", *extra]


def _points(out: Path):
    return pq.read_table(out / "points.parquet")


def _assert_same_table(a, b) -> None:
    """Same point ids in the same order, same values to 1e-12 (wall times excepted)."""
    assert a.column_names == b.column_names
    assert a.column("point_id").to_pylist() == b.column("point_id").to_pylist()
    for name in a.column_names:
        if name == "wall_s":
            continue
        x, y = a.column(name), b.column(name)
        if str(x.type) == "double":
            np.testing.assert_allclose(
                x.to_numpy(), y.to_numpy(), rtol=1e-12, atol=1e-12, equal_nan=True, err_msg=name
            )
        else:
            assert x.to_pylist() == y.to_pylist(), name


def _chunk_files(out: Path) -> list[Path]:
    folder = out / "chunks"
    return sorted(folder.glob("chunk-*.parquet")) if folder.is_dir() else []


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    """The study run serially in this process: the reference table of the other tests."""
    tmp = tmp_path_factory.mktemp("serial")
    study = _study(tmp)
    out = tmp / "out"
    assert main(_sweep(study, out, "--workers", "1")) == 0
    return study, out, _points(out)


# ---------------------------------------------------------------------------- the cluster
class DaskCluster:
    """A ``dask scheduler`` and ``n`` single-threaded ``dask worker`` processes (no nanny, so
    the worker is the process we kill) on 127.0.0.1, ports chosen by the system."""

    def __init__(self, tmp_path: Path, n: int, tls: tuple[str, str, str] | None = None) -> None:
        self.tmp = tmp_path
        self.n = n
        self.tls = []  # the same --tls-* files for the scheduler and the workers
        self.security = None
        if tls is not None:
            from distributed.security import Security

            self.tls = ["--tls-ca-file", tls[0], "--tls-cert", tls[1], "--tls-key", tls[2]]
            self.security = Security(
                tls_ca_file=tls[0],
                tls_client_cert=tls[1],
                tls_client_key=tls[2],
                require_encryption=True,
            )
        self.procs: list[subprocess.Popen] = []
        self.workers: dict[str, subprocess.Popen] = {}
        self.address = ""

    def _spawn(self, args: list[str], log: str) -> subprocess.Popen:
        fh = open(self.tmp / log, "w")  # noqa: SIM115 - closed with the process
        proc = subprocess.Popen(
            [PY, "-m", "dask", *args],
            stdout=fh,
            stderr=subprocess.STDOUT,
            cwd=self.tmp,
            env=ENV,
            start_new_session=True,
        )
        proc.log = fh  # type: ignore[attr-defined]
        self.procs.append(proc)
        return proc

    def __enter__(self) -> DaskCluster:
        try:
            sfile = self.tmp / "scheduler.json"
            protocol = ["--protocol", "tls"] if self.tls else []
            self._spawn(
                "scheduler --host 127.0.0.1 --port 0 --no-dashboard".split()
                + ["--scheduler-file", str(sfile), *protocol, *self.tls],
                "scheduler.log",
            )
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline:
                with contextlib.suppress(OSError, ValueError, KeyError):
                    self.address = json.loads(sfile.read_text())["address"]
                    break
                time.sleep(0.1)
            assert "://127.0.0.1:" in self.address, "the scheduler did not start"
            for k in range(self.n):
                name = f"w{k}"
                self.workers[name] = self._spawn(
                    ["worker", "--scheduler-file", str(sfile), "--name", name]
                    + "--nthreads 1 --no-nanny --host 127.0.0.1 --no-dashboard".split()
                    + ["--memory-limit", "0", *self.tls],
                    f"{name}.log",
                )
            from distributed import Client

            with Client(
                self.address, timeout=30, set_as_default=False, security=self.security
            ) as client:
                client.wait_for_workers(self.n, timeout=60)
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *exc) -> None:
        # only the processes started here, each by its own process group; no graceful close
        # needed (a worker without a scheduler would try to reconnect for a while)
        for proc in self.procs:
            if proc.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.pid, signal.SIGKILL)
        for proc in self.procs:
            proc.wait(timeout=30)
            proc.log.close()  # type: ignore[attr-defined]


def test_worker_killed_mid_run_gives_the_serial_table(serial, tmp_path):
    study, _, reference = serial
    out = tmp_path / "cluster-out"
    with DaskCluster(tmp_path, 2) as cluster:
        from distributed import Client

        client = Client(cluster.address, timeout=30, set_as_default=False)
        cli = subprocess.Popen(
            SLIPGAIT + _sweep(study, out, "--scheduler", cluster.address),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=ENV,
            start_new_session=True,
        )
        try:
            # kill w1 once the run is under way (a chunk written) and w1 is working on one
            victim = cluster.workers["w1"]
            deadline = time.monotonic() + 120
            busy = []
            while time.monotonic() < deadline and cli.poll() is None:
                names = {a: w["name"] for a, w in client.scheduler_info()["workers"].items()}
                busy = [
                    k
                    for a, keys in client.processing().items()
                    if names.get(a) == "w1"
                    for k in keys
                ]
                if busy and _chunk_files(out):
                    break
                time.sleep(0.02)
            assert busy and cli.poll() is None, "the run ended before a worker could be killed"
            done_at_kill = len(_chunk_files(out))
            os.kill(victim.pid, signal.SIGKILL)
            victim.wait(timeout=10)
            stdout, stderr = cli.communicate(timeout=300)
            assert cli.returncode == 0, stderr
            assert done_at_kill < N_CHUNKS  # the kill came mid-run
            # the scheduler lost w1, and the chunk task it was running counts as suspicious
            # (it was rescheduled onto w0, whose result the table holds)
            assert [w["name"] for w in client.scheduler_info()["workers"].values()] == ["w0"]
            # (a lambda: cloudpickle sends it by value; the scheduler cannot import this file)
            suspicious = client.run_on_scheduler(
                lambda dask_scheduler: sum(
                    p.suspicious for p in dask_scheduler.task_prefixes.values()
                )
            )
            assert suspicious >= 1
        finally:
            if cli.poll() is None:
                os.killpg(cli.pid, signal.SIGKILL)
                cli.wait()
            client.close()
    assert "design sweep complete: 40 points (20 ok, 20 failed, 0 error)" in stdout
    table = _points(out)
    assert table.num_rows == N_POINTS
    assert len(set(table.column("point_id").to_pylist())) == N_POINTS
    _assert_same_table(table, reference)


def test_gait_sweep_and_slip_map_take_the_scheduler(tmp_path):
    """The same --scheduler on the existing sweeps (their Executor seam): same tables as
    serial runs."""
    gait = [
        "gait",
        "sweep",
        "--parameter",
        "stiffness-per-mass",
        "--from",
        "3000",
        "--to",
        "3100",
        "--steps",
        "2",
    ]
    slip = [
        "slip",
        "map",
        "--over",
        "stiffness",
        "--attack-angles-deg",
        "66",
        "70",
        "3",
        "--stiffness-range",
        "15000",
        "25000",
        "3",
        "--no-progress",
        "--no-figure",
    ]
    with DaskCluster(tmp_path, 1) as cluster:
        for args, name in ((gait, "sweep.csv"), (slip, "stability_stiffness.csv")):
            remote, local = tmp_path / f"r-{name}", tmp_path / f"l-{name}"
            assert main(args + ["--out", str(remote), "--scheduler", cluster.address]) == 0
            assert main(args + ["--out", str(local), "--workers", "1"]) == 0
            assert (remote / name).read_text() == (local / name).read_text()


@pytest.mark.skipif(shutil.which("openssl") is None, reason="needs openssl for a certificate")
def test_a_tls_cluster_takes_the_certificates_and_refuses_without(tmp_path, capsys):
    """The documented TLS setting: scheduler and worker with --tls-*, the CLI with the same
    files.  One self-signed certificate serves as CA and as every party's certificate."""
    cert, key = tmp_path / "cert.pem", tmp_path / "key.pem"
    subprocess.run(
        "openssl req -x509 -newkey rsa:2048 -nodes -days 1 -subj /CN=localhost".split()
        + ["-keyout", str(key), "-out", str(cert)],
        check=True,
        capture_output=True,
    )
    study = _study(
        tmp_path,
        "[study]\nchunk_size = 2\n[parameters]\n"
        "'torso.mass' = [0.48, 0.52]\n'slip.stiffness_per_mass' = [2900.0]\n",
    )
    files = ["--tls-ca-file", str(cert), "--tls-cert", str(cert), "--tls-key", str(key)]
    with DaskCluster(tmp_path, 1, tls=(str(cert), str(cert), str(key))) as cluster:
        assert cluster.address.startswith("tls://127.0.0.1:")
        out = tmp_path / "tls-out"
        assert main(_sweep(study, out, "--scheduler", cluster.address)) == 2
        assert "is a TLS scheduler: give --tls-ca-file" in capsys.readouterr().err
        assert main(_sweep(study, out, "--scheduler", cluster.address, *files)) == 0
    assert "2 points (2 ok, 0 failed, 0 error)" in capsys.readouterr().out


# ------------------------------------------------------------------------ faults, reruns
def test_killed_run_resumes_each_point_exactly_once(serial, tmp_path):
    study, _, reference = serial
    out = tmp_path / "resumed"
    cli = subprocess.Popen(
        SLIPGAIT + _sweep(study, out, "--workers", "1"),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=ENV,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and cli.poll() is None and len(_chunk_files(out)) < 2:
            time.sleep(0.01)
        assert cli.poll() is None, "the run ended before it could be killed"
    finally:
        if cli.poll() is None:
            os.killpg(cli.pid, signal.SIGKILL)
        cli.wait()
    before = {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in _chunk_files(out)}
    assert 2 <= len(before) < N_CHUNKS and not (out / "points.parquet").exists()

    rerun = subprocess.run(
        SLIPGAIT + _sweep(study, out, "--workers", "1"),
        capture_output=True,
        text=True,
        env=ENV,
        timeout=300,
    )
    assert rerun.returncode == 0, rerun.stderr
    solved_before = sum(pq.read_metadata(out / "chunks" / n).num_rows for n in before)
    assert f"resuming {out}: {solved_before} of {N_POINTS} points solved" in rerun.stdout
    after = {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in _chunk_files(out)}
    assert len(after) == N_CHUNKS
    # the chunks finished before the kill were not solved (nor written) again
    assert {n: after[n] for n in before} == before
    assert not list((out / "chunks").glob(".*"))  # no half-written file left
    table = _points(out)
    ids = table.column("point_id").to_pylist()
    assert len(ids) == len(set(ids)) == N_POINTS
    _assert_same_table(table, reference)


def test_rerun_of_a_finished_study_is_a_no_op(serial, capsys):
    study, out, _ = serial
    files = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()}
    capsys.readouterr()
    assert main(_sweep(study, out, "--workers", "1")) == 0
    assert "already holds the complete study (40 points): nothing to do" in capsys.readouterr().out
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()} == files


def test_another_study_in_the_same_directory_is_refused(serial, tmp_path, capsys):
    _, out, _ = serial
    other = _study(tmp_path, STUDY.replace("0.45, 0.5", "0.4, 0.5"))
    assert main(_sweep(other, out, "--workers", "1")) == 2
    assert "holds another study" in capsys.readouterr().err


def test_a_directory_in_use_is_refused(serial, capsys):
    from slipgait.design.run import open_study
    from slipgait.design.study import load_study

    study, out, _ = serial
    code = (
        "import sys, time\n"
        "from slipgait.design.run import open_study\n"
        "from slipgait.design.study import load_study\n"
        "with open_study(load_study(sys.argv[1]), sys.argv[2]):\n"
        "    print('held', flush=True)\n"
        "    time.sleep(120)\n"
    )
    holder = subprocess.Popen(
        [sys.executable, "-c", code, str(study), str(out)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout.readline().strip() == "held"  # another run holds the lock
        assert main(_sweep(study, out, "--workers", "1")) == 2
    finally:
        holder.kill()
        holder.wait()
    assert "is being written by another slipgait command" in capsys.readouterr().err
    with open_study(load_study(study), out):  # in this process, once the other has ended
        pass


# ---------------------------------------------------------------------------- the table
def test_failed_points_are_rows_with_their_reason(serial):
    _, out, table = serial
    rows = table.to_pylist()
    assert len(rows) == N_POINTS
    failed = [r for r in rows if r["status"] == "failed"]
    ok = [r for r in rows if r["status"] == "ok"]
    assert {r["torso.com_distance"] for r in failed} == {0.11}
    assert all("torso.com_distance" in r["reason"] for r in failed)
    assert len(ok) == 20 and all(r["residual"] <= 1e-10 for r in ok)
    # gaits on request at the study's speed: solve_gait accepts 1e-9 + 1e-6 V (its check)
    assert all(abs(r["forward_speed_m_s"] - SPEED) <= 1e-9 + 1e-6 * SPEED for r in ok)
    # seeded from the reference library (first of a chunk) or a solved neighbour, never by the
    # slow continuation: every chunk of this study has a point at the paper's robot's side
    assert {r["seed"].split(" ")[0] for r in ok} <= {"reference", "neighbour", "secant"}
    # cost of transport as documented: positive work / (M g |step|)
    for r in ok:
        mass = 0.2 + 0.2 + r["torso.mass"]
        cot = r["positive_work_J"] / (mass * 9.81 * abs(r["step_length_m"]))
        assert r["cost_of_transport"] == pytest.approx(cot, rel=1e-12)
        assert r["peak_abs_tau_Nm"] == max(r["peak_abs_tau_knee_Nm"], r["peak_abs_tau_hip_Nm"])
    # closed-loop multipliers: off in this study (the default): NaN, null, and said so
    assert all(np.isnan(r["closed_loop_max_abs_multiplier"]) for r in rows)
    assert all(r["stable_closed_loop"] is None for r in rows)
    assert {r["closed_loop_reason"] for r in ok} == {"off (study.closed_loop = false)"}
    # the Pareto table: solved points that no other solved point dominates
    pareto = (out / "pareto.csv").read_text().splitlines()
    front = {line.split(",")[0].strip('"') for line in pareto[1:]}
    objs = {
        r["point_id"]: (r["peak_abs_tau_Nm"], r["cost_of_transport"], -r["forward_speed_m_s"])
        for r in ok
    }
    for pid, a in objs.items():
        dominated = any(
            all(bj <= aj for aj, bj in zip(a, b, strict=True)) and b != a for b in objs.values()
        )
        assert (pid in front) == (not dominated), pid
    assert (out / "pareto.png").stat().st_size > 10_000
    summary = json.loads((out / "summary.json").read_text())
    assert summary["counts"] == {"ok": 20, "failed": 20, "error": 0}
    assert summary["failure_kinds"] == {"invalid parameters: torso.com_distance": 20}
    assert summary["study"]["gaits_on_request"] is True


def _point(study, ref, parameters):
    """A point dict as ``StudyState.chunk_points`` builds it (no solved neighbours)."""
    from slipgait.analysis.periodic import GAIT_VARIABLES

    return {
        "point_id": "p",
        "index": 0,
        "chunk": 0,
        "parameters": parameters,
        "problem": study.config.problem,
        "reference": [ref["gait"][k] for k in GAIT_VARIABLES],
        "free": study.free,
        "tolerance": study.tolerance,
        "request": study.config.request,
        "library": ref.get("library"),
        "reference_speed": ref["metrics"]["forward_speed_m_s"],
        "closed_loop": study.closed_loop,
        "control": study.config.control,
        "seeds": [],
    }


def test_a_speed_request_holds_and_an_unreachable_one_is_a_failed_row():
    """gait.speed goes to the gait solver as its speed; the event-based hop of the solved gait
    (simulate_hop, not the solver's fused evaluation) travels at that speed.  A torque limit no
    gait can meet (0.3 N m against the 1.1 N m of the gentlest 0.6 m/s gait) is a failed row
    with the solver's reason, after every seed (the reference library, the continuation)."""
    from dataclasses import replace

    from slipgait.analysis.library import gait_from_row
    from slipgait.design.run import reference_gait
    from slipgait.design.solve import solve_point
    from slipgait.design.study import study_from_dict
    from slipgait.simulation.hop import simulate_hop

    study = study_from_dict({"parameters": {"gait.speed": [0.6, 0.7]}})
    ref = reference_gait(study)
    row = solve_point(_point(study, ref, {"gait.speed": 0.6}))
    assert row["status"] == "ok" and row["seed"] == "reference library"
    hop = simulate_hop(replace(gait_from_row(study.config.problem, row), flight_time=None))
    step = hop.next_touchdown["foot_position"][0]
    # the event-based touchdown lands where the plan ends to ~1e-9 s (a foot at rest)
    assert step / hop.cycle_time == pytest.approx(0.6, rel=1e-6)
    assert row["step_length_m"] == pytest.approx(step, rel=1e-6)

    limited = study_from_dict(
        {"base": {"gait": {"torque_limit": 0.3}}, "parameters": {"gait.speed": [0.6, 0.7]}}
    )
    bad = solve_point(_point(limited, reference_gait(limited), {"gait.speed": 0.6}))
    assert bad["status"] == "failed"
    assert "reference library: no_periodic_gait" in bad["reason"]
    assert "the torque limit constraint cannot be met" in bad["reason"]
    assert "continuation:" in bad["reason"]


def test_another_robot_is_seeded_by_continuation():
    """A base robot without a shipped library (torso 0.55 kg): the study's reference library is
    a continuation from its default gait up to the study's speed; a point solved from it and
    the same point solved by continuation from its own default gait (the first point of a
    chunk without a library) reach the same speed and, within the spread of SLSQP's local
    optima (a few tenths of a per cent, module docstring of design.solve), the same torque."""
    from slipgait.design.run import reference_gait
    from slipgait.design.solve import MAX_STEP, solve_point
    from slipgait.design.study import study_from_dict

    study = study_from_dict(
        {
            "parameters": {"thigh.mass": [0.19, 0.21]},
            "fixed": {"torso.mass": 0.55, "gait.speed": 0.3},
        }
    )
    ref = reference_gait(study)
    assert ref["library_source"] == "continuation from the base robot's default gait"
    speeds = [r["speed_m_s"] for r in ref["library"]]
    assert max(speeds) == 0.3 and ref["library_note"] == ""
    assert all(b - a <= MAX_STEP + 1e-12 for a, b in zip(speeds, speeds[1:], strict=False))
    params = {"thigh.mass": 0.21, "torso.mass": 0.55, "gait.speed": 0.3}
    from_library = solve_point(_point(study, ref, params))
    alone = solve_point({**_point(study, ref, params), "library": []})
    assert from_library["seed"] == "reference library"
    assert alone["seed"].startswith("continuation from")
    for row in (from_library, alone):
        assert row["status"] == "ok"
        assert abs(row["forward_speed_m_s"] - 0.3) <= 1e-9 + 1e-6 * 0.3
    assert alone["peak_abs_tau_Nm"] == pytest.approx(from_library["peak_abs_tau_Nm"], rel=5e-3)


def test_without_a_request_the_square_system_keeps_the_held_variables(tmp_path):
    """A study without a speed or hop height: the periodic gait of the square system (theta3,
    dtheta1, dtheta2 moved), the reference's other variables held exactly."""
    from slipgait.design.run import run_study
    from slipgait.design.study import study_from_dict

    study = study_from_dict(
        {"study": {"chunk_size": 2}, "parameters": {"torso.mass": [0.48, 0.5, 0.52]}}
    )
    assert not study.requests_gaits
    summary = run_study(study, tmp_path / "square")
    assert summary["counts"] == {"ok": 3, "failed": 0, "error": 0}
    ref = summary["reference"]["gait"]
    rows = _points(tmp_path / "square").to_pylist()
    for key in ("theta1", "theta2", "dtheta3", "flight_time", "early1", "late2"):
        assert all(r[key] == ref[key] for r in rows), key
    assert all(r["residual"] <= 1e-10 for r in rows)
    # the base robot's row is the reference gait itself (theta3, dtheta1, dtheta2 to 1e-9:
    # solved again from a neighbour's seed to the 1e-10 residual)
    base = next(r for r in rows if r["torso.mass"] == 0.5)
    for key in ("theta3", "dtheta1", "dtheta2"):
        assert base[key] == pytest.approx(ref[key], abs=1e-9), key


def test_closed_loop_multipliers_on_request(tmp_path):
    """closed_loop = true: the feedback designed as ``hop --stabilize`` designs it; its closed
    loop is stable (the LQR of a stabilizable map), the open loop at 1 m/s is not (measured
    2.1), and the row's multipliers are those of that design for the row's gait."""
    from slipgait.analysis.library import gait_from_row
    from slipgait.analysis.stabilize import ControlOptions
    from slipgait.design.run import run_study
    from slipgait.design.study import study_from_dict

    study = study_from_dict(
        {
            "study": {"closed_loop": True},
            "parameters": {"torso.mass": [0.5, 0.55]},
            "fixed": {"gait.speed": 1.0},
        }
    )
    summary = run_study(study, tmp_path / "closed")
    assert summary["counts"]["ok"] == 2
    rows = _points(tmp_path / "closed").to_pylist()
    for r in rows:
        assert r["stable_closed_loop"] is True and r["closed_loop_max_abs_multiplier"] < 1.0
        assert r["stable"] is False and r["max_abs_multiplier"] > 1.0
        assert r["closed_loop_landing_speed_m_s"] == ControlOptions().landing_speed
        mags = [abs(complex(r[f"closed_loop_multiplier{k}_re"], r[f"closed_loop_multiplier{k}_im"]))
                for k in range(6)]  # fmt: skip
        # by decreasing magnitude (a conjugate pair's two magnitudes may differ in the last bit)
        assert all(a >= b - 1e-15 for a, b in zip(mags, mags[1:], strict=False))
        assert r["closed_loop_max_abs_multiplier"] == pytest.approx(mags[0], rel=1e-15)
    # the same design, done here from the row's gait vector alone
    from slipgait.analysis.periodic import PeriodicGait
    from slipgait.analysis.stabilize import controlled, design_feedback
    from slipgait.design.solve import apply_parameters

    r = rows[1]
    problem, _ = apply_parameters(study.config.problem, {"torso.mass": r["torso.mass"]})
    gait = PeriodicGait(gait_from_row(problem, r), r["residual"], (), (), 0, 0, 0.0, None)
    fb = design_feedback(controlled(gait, r["closed_loop_landing_speed_m_s"]), far_rho=None)
    row_mult = [complex(r[f"closed_loop_multiplier{k}_re"], r[f"closed_loop_multiplier{k}_im"])
                for k in range(6)]  # fmt: skip
    # the row's gait vector is stored exactly (float64), so the design repeats to round-off
    np.testing.assert_allclose(np.abs(fb.closed_loop), np.abs(row_mult), rtol=1e-9, atol=1e-12)


def test_one_at_a_time_study_and_its_sensitivity(tmp_path):
    """design = "oat": the base point once, then each parameter's values with the others at the
    base; sensitivity.csv from the table (the least peak torque of each line, the elasticity
    at the base point as a central difference), recomputed here from points.parquet."""
    import csv
    import math

    from slipgait.design.run import run_study
    from slipgait.design.study import study_from_dict

    study = study_from_dict(
        {
            "study": {"design": "oat", "chunk_size": 3},
            "parameters": {"torso.mass": [0.45, 0.5, 0.55], "thigh.length": [0.09, 0.11]},
            "fixed": {"gait.speed": 0.5},
        }
    )
    assert study.center == (0.5, 0.1) and study.n_points == 5
    assert study.values().tolist() == [[0.5, 0.1], [0.45, 0.1], [0.55, 0.1], [0.5, 0.09],
                                       [0.5, 0.11]]  # fmt: skip
    out = tmp_path / "oat"
    summary = run_study(study, out, figure=True)
    assert summary["counts"]["ok"] == 5
    rows = {(r["torso.mass"], r["thigh.length"]): r for r in _points(out).to_pylist()}
    tau = {k: r["peak_abs_tau_Nm"] for k, r in rows.items()}
    with open(out / "sensitivity.csv") as fh:
        sens = {r["parameter"]: r for r in csv.DictReader(fh)}
    base = tau[(0.5, 0.1)]
    for name, keys, values in (
        ("torso.mass", [(0.45, 0.1), (0.5, 0.1), (0.55, 0.1)], (0.45, 0.5, 0.55)),
        ("thigh.length", [(0.5, 0.09), (0.5, 0.1), (0.5, 0.11)], (0.09, 0.1, 0.11)),
    ):
        line = [tau[k] for k in keys]
        best = min(range(3), key=lambda i: line[i])
        rec = sens[name]
        assert float(rec["best_peak_abs_tau_Nm"]) == line[best]
        assert float(rec["best_value"]) == values[best]
        assert float(rec["best_change_percent"]) == pytest.approx(
            100 * (line[best] - base) / base, rel=1e-12, abs=1e-12
        )
        elasticity = math.log(line[2] / line[0]) / math.log(values[2] / values[0])
        assert float(rec["elasticity"]) == pytest.approx(elasticity, rel=1e-12)
    changes = [float(r["best_change_percent"]) for r in sens.values()]
    assert changes == sorted(changes)  # the largest reduction first
    assert (out / "sensitivity.png").stat().st_size > 10_000


# ------------------------------------------------------------------------ bad study files
BAD = [
    ("[study]\ndesign = 'random'\n", "study.design"),
    ("[study]\nchunks = 3\n", "study.chunks"),
    ("[parameters]\n'torso.weight' = [1.0, 2.0]\n", "parameters.torso.weight"),
    ("[parameters]\n'torso.mass' = []\n", "parameters.torso.mass"),
    ("[parameters]\n'torso.mass' = [0.5, 0.5]\n", "parameters.torso.mass"),
    ("[parameters]\n'torso.mass' = [0.5, -0.5]\n", "parameters.torso.mass"),
    ("[parameters]\n'torso.mass' = 0.5\n", "parameters.torso.mass"),
    ("[parameters]\n'torso.mass' = {from = 0.4, to = 0.6}\n", "parameters.torso.mass"),
    (
        "[parameters]\n'torso.mass' = {from = 0.4, to = 0.6, steps = 0}\n",
        "parameters.torso.mass.steps",
    ),
    ("[parameters]\n'torso.mass' = [0.4, 0.6]\n[fixed]\n'torso.mass' = 0.5\n", "fixed.torso.mass"),
    (
        "[study]\ndesign = 'lhs'\n[parameters]\n'torso.mass' = {min = 0.4, max = 0.6}\n",
        "study.samples",
    ),
    (
        "[study]\ndesign = 'lhs'\nsamples = 10\n[parameters]\n'torso.mass' = [0.4, 0.6]\n",
        "parameters.torso.mass",
    ),
    ("[study]\nconfig = 'missing.toml'\n", "study.config"),
    ("[study]\nfree = ['theta9']\n", "study.free"),
    ("[study]\nfree = ['theta3']\n[fixed]\n'gait.speed' = 0.5\n", "study.free"),
    (
        "[parameters]\n'gait.flight_time' = [0.05, 0.06]\n[fixed]\n'gait.speed' = 0.5\n",
        "parameters.gait.flight_time",
    ),
    ("[study]\nclosed_loop = 'yes'\n", "study.closed_loop"),
    ("[study]\ndesign = 'oat'\n", "parameters"),
    ("[study]\ndesign = 'oat'\n[parameters]\n'gait.speed' = [0.5, 1.0]\n", "parameters.gait.speed"),
    ("[base]\nslip = {stiffness_per_mass = -1.0}\n", "base.slip.stiffness_per_mass"),
    ("[sweep]\n", "sweep"),
    ("[study\n", "--study"),
]


@pytest.mark.parametrize(("text", "field"), BAD)
def test_bad_study_file_exits_2_naming_the_field(tmp_path, capsys, text, field):
    study = _study(tmp_path, text)
    assert main(_sweep(study, tmp_path / "out", "--workers", "1")) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"slipgait: error: {field}: "), err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()  # refused before anything was written


def test_missing_study_file_and_bad_workers(tmp_path, capsys):
    assert main(_sweep(tmp_path / "nope.toml", tmp_path / "out")) == 2
    assert "--study: file not found" in capsys.readouterr().err
    study = _study(tmp_path)
    assert main(_sweep(study, tmp_path / "out", "--workers", "0")) == 2
    assert "--workers: must be at least 1" in capsys.readouterr().err


# --------------------------------------------------------------------- points and chunks
def test_point_ids_chunks_and_latin_hypercube(tmp_path):
    import hashlib

    from slipgait.design.study import load_study, partition, point_id

    # the documented id: SHA-256 of sorted name=hex-float pairs, first 16 hex digits
    text = "slip.stiffness_per_mass=" + float.hex(3000.0) + ";torso.mass=" + float.hex(0.5)
    assert (
        point_id({"torso.mass": 0.5, "slip.stiffness_per_mass": 3000.0})
        == (hashlib.sha256(text.encode()).hexdigest()[:16])
    )
    rng = np.random.default_rng(3)
    coords = rng.random((103, 3))
    chunks = partition(coords, 8, np.zeros(3))
    flat = np.concatenate(chunks)
    assert sorted(flat.tolist()) == list(range(103))  # every point in exactly one chunk
    assert sorted(len(c) for c in chunks) == [7] + [8] * 12
    again = partition(coords, 8, np.zeros(3))
    assert all(np.array_equal(a, b) for a, b in zip(chunks, again, strict=True))
    # chunks are compact: their mean diameter well below that of random groups of 8
    diam = np.mean([np.ptp(coords[c], axis=0).max() for c in chunks])
    rand = np.mean([np.ptp(coords[rng.permutation(103)[:8]], axis=0).max() for _ in range(50)])
    assert diam < 0.8 * rand

    lhs = load_study(
        _study(
            tmp_path,
            "[study]\ndesign = 'lhs'\nsamples = 20\nseed = 5\n"
            "[parameters]\n'torso.mass' = {min = 0.4, max = 0.6}\n"
            "'slip.stiffness_per_mass' = {min = 2500.0, max = 3500.0}\n",
        )
    )
    values = lhs.values()
    assert values.shape == (20, 2)
    # Latin: each of the 20 equal strata of each range holds exactly one sample
    for j, (lo, hi) in enumerate(((0.4, 0.6), (2500.0, 3500.0))):
        strata = np.floor((values[:, j] - lo) / (hi - lo) * 20).astype(int)
        assert sorted(strata.tolist()) == list(range(20))
    assert np.array_equal(values, lhs.values())  # the seed fixes the sample


def test_pareto_mask_on_a_known_set():
    from slipgait.design.pareto import pareto_mask

    # (torque, cot, speed): minimise, minimise, maximise
    pts = np.array(
        [
            [1.0, 2.0, 0.1],  # front: least cot at its speed
            [1.0, 2.0, 0.2],  # front: dominates the first (faster, same otherwise)
            [2.0, 1.0, 0.1],  # front: least cot
            [2.0, 2.5, 0.1],  # dominated by the second
            [0.5, 3.0, 0.05],  # front: least torque
            [0.5, 3.0, 0.05],  # an equal copy stays
            [np.nan, 1.0, 1.0],  # not finite: never on the front
        ]
    )
    mask = pareto_mask(pts, ("min", "min", "max"))
    assert mask.tolist() == [False, True, True, False, True, True, False]


# --------------------------------------------------------------------------- executors
def _listening(proc) -> tuple[list, int]:
    """(listening inet sockets, child processes) of ``proc`` and its children right now."""
    import psutil

    found, children = [], []
    with contextlib.suppress(psutil.NoSuchProcess):
        children = proc.children(recursive=True)
    for p in [proc, *children]:
        with contextlib.suppress(psutil.NoSuchProcess, psutil.AccessDenied):
            found += [c.laddr for c in p.net_connections(kind="inet") if c.status == "LISTEN"]
    return found, len(children)


def test_default_design_sweep_opens_no_listening_port(serial, tmp_path):
    """Issue 25 item 8: the default executor of ``design sweep`` (no --scheduler) is a process
    pool talking over pipes; the embedded dask cluster it replaced listened on 127.0.0.1,
    where any local user could connect and have their task run as us.  The run's process and
    all its children are polled for LISTEN sockets from start to end; the table is the serial
    run's (to 1e-12, module docstring)."""
    import psutil

    study, _, reference = serial
    out = tmp_path / "pool"
    cli = subprocess.Popen(
        SLIPGAIT + _sweep(study, out, "--workers", "2"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=ENV,
        start_new_session=True,
    )
    listening, most_children = [], 0
    try:
        proc = psutil.Process(cli.pid)
        deadline = time.monotonic() + 300
        while cli.poll() is None and time.monotonic() < deadline:
            found, children = _listening(proc)
            listening += found
            most_children = max(most_children, children)
            time.sleep(0.05)
        stdout, stderr = cli.communicate(timeout=60)
    finally:
        if cli.poll() is None:
            os.killpg(cli.pid, signal.SIGKILL)
            cli.wait()
    assert cli.returncode == 0, stderr
    assert most_children >= 2, "the workers were never seen: the check saw nothing"
    assert listening == []
    assert b"2 local worker processes" in stdout
    _assert_same_table(_points(out), reference)


def test_a_local_worker_killed_stops_the_run_and_the_rerun_resumes(serial, tmp_path):
    """A process pool that loses a worker is broken as a whole: the run stops with one
    ``task_lost`` line (exit 3), the chunks finished so far kept, and the same command resumes
    the study to the serial table (to 1e-12, module docstring)."""
    import psutil

    study, _, reference = serial
    out = tmp_path / "killed"
    cli = subprocess.Popen(
        SLIPGAIT + _sweep(study, out, "--workers", "2"),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        env=ENV,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and cli.poll() is None and not _chunk_files(out):
            time.sleep(0.01)
        workers = psutil.Process(cli.pid).children() if cli.poll() is None else []
        assert workers, "the run ended before a worker could be killed"
        os.kill(workers[0].pid, signal.SIGKILL)
        _, stderr = cli.communicate(timeout=120)
    finally:
        if cli.poll() is None:
            os.killpg(cli.pid, signal.SIGKILL)
            cli.wait()
    lines = stderr.decode().splitlines()
    assert cli.returncode == 3, stderr
    assert lines[-1].startswith("slipgait: simulation failed: task_lost: chunk "), lines
    assert "a local worker process died" in lines[-1]
    kept = len(_chunk_files(out))
    assert 1 <= kept < N_CHUNKS and not (out / "points.parquet").exists()
    rerun = subprocess.run(
        SLIPGAIT + _sweep(study, out, "--workers", "2"),
        capture_output=True,
        text=True,
        env=ENV,
        timeout=300,
    )
    assert rerun.returncode == 0, rerun.stderr
    assert f"resuming {out}: " in rerun.stdout
    _assert_same_table(_points(out), reference)


def test_embedded_cluster_opt_in_is_tls_on_loopback_only():
    """``local="cluster"`` (Python only): every listening socket on loopback, the scheduler on
    tls://, and a TLS handshake without the run's certificate gets nothing from it."""
    import socket
    import ssl

    import psutil

    pytest.importorskip("cryptography", reason="the TLS LocalCluster needs cryptography")
    from slipgait.cluster import executor_for

    with executor_for(2, local="cluster") as executor:
        assert executor.submit(pow, 3, 2).result() == 9
        address = executor._client.scheduler.address
        listening, _ = _listening(psutil.Process())
        assert address.startswith("tls://127.0.0.1:")
        port = int(address.rsplit(":", 1)[1])
        ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_CLIENT)
        ctx.check_hostname, ctx.verify_mode = False, ssl.CERT_NONE  # a stranger: no cert
        refused = False
        with socket.create_connection(("127.0.0.1", port), timeout=10) as raw:
            try:
                with ctx.wrap_socket(raw) as tls:
                    tls.sendall(b"x" * 64)
                    refused = tls.recv(1) == b""
            except (ssl.SSLError, ConnectionError):
                refused = True
        assert refused, "the scheduler spoke to a client without the run's certificate"
        assert executor.submit(pow, 2, 5).result() == 32  # and still serves its own client
    # scheduler and two workers (nannies too); no dashboard: all on loopback
    assert len(listening) >= 3
    assert {a.ip for a in listening} == {"127.0.0.1"}


def test_embedded_cluster_without_cryptography_is_refused(monkeypatch):
    from distributed.security import Security

    from slipgait.cluster import executor_for
    from slipgait.errors import ConfigError

    def missing(cls, **kwargs):
        raise ImportError("Using `Security.temporary` requires `cryptography`")

    monkeypatch.setattr(Security, "temporary", classmethod(missing))
    with (
        pytest.raises(ConfigError, match="--workers: the embedded dask cluster needs the crypto"),
        executor_for(2, local="cluster"),
    ):
        pass


@pytest.mark.parametrize(
    ("address", "warned"),
    [
        ("tcp://10.1.2.3:8786", True),
        ("ws://10.1.2.3:8786", True),
        ("ws://scheduler.example:8786", True),
        ("10.1.2.3:8786", True),  # a bare HOST:PORT is tcp://
        ("tcp://127.0.0.1:8786", False),
        ("tcp://127.8.9.10:8786", False),  # all of 127.0.0.0/8 is loopback
        ("tcp://localhost:8786", False),
        ("ws://[::1]:8786", False),
    ],
)
def test_cleartext_scheduler_off_this_machine_is_warned(monkeypatch, capsys, address, warned):
    """Issue 25 item 9: tcp:// and ws:// to a non-loopback host print one warning line (tasks
    travel as pickles in the clear).  The connection itself is replaced by one that fails at
    once, so that nothing leaves this machine."""
    import distributed

    from slipgait import cluster
    from slipgait.errors import ConfigError

    def refuse(address, **kwargs):
        raise OSError("refused by the test")

    monkeypatch.setattr(distributed, "Client", refuse)
    with pytest.raises(ConfigError, match="--scheduler: cannot connect"):
        with cluster.executor_for(None, address):
            pass
    err = capsys.readouterr().err
    if warned:
        assert err.count("\n") == 1 and err.startswith("slipgait: warning: "), err
        assert "pickles in the clear" in err
    else:
        assert err == ""


@pytest.mark.parametrize(
    ("address", "reason"),
    [
        ("garbage://x", "unknown scheme 'garbage' in garbage://x (expected tcp://HOST:PORT"),
        ("inproc://x", "unknown scheme 'inproc'"),
        ("tcp://", "no host in tcp://"),
        ("tcp://h:port", "the port must be an integer in 1..65535, got 'port'"),
        ("tcp://h:70000", "the port must be an integer in 1..65535, got '70000'"),
        ("tls://127.0.0.1:9", "tls://127.0.0.1:9 is a TLS scheduler: give --tls-ca-file"),
        ("wss://127.0.0.1:9", "wss://127.0.0.1:9 is a TLS scheduler: give --tls-ca-file"),
    ],
)
def test_bad_scheduler_address_is_one_line_before_any_work(tmp_path, capsys, address, reason):
    """Issue 25 item 9: a scheme other than tcp, tls, ws, wss, a missing host, a bad port, and
    an encrypted scheme without certificates: exit 2, one line, and the study directory not
    even created (``garbage://x`` used to hang in dask's client for 30 s and end in a
    traceback).  No connection is attempted, so no time bound is needed."""
    study = _study(tmp_path, '[parameters]\n"torso.mass" = [0.5]\n')
    out = tmp_path / "out"
    assert main(_sweep(study, out, "--scheduler", address)) == 2
    err = capsys.readouterr().err
    assert err.startswith("slipgait: error: --scheduler: "), err
    assert err.count("\n") == 1 and reason in err, err
    assert not out.exists()


def test_executor_for_refuses_bad_choices(monkeypatch):
    from slipgait import cluster
    from slipgait.errors import ConfigError

    with pytest.raises(ConfigError, match="--workers"), cluster.executor_for(0):
        pass
    with pytest.raises(ConfigError, match="not both"), cluster.executor_for(2, "tcp://x:1"):
        pass
    with cluster.executor_for(1) as serial:
        assert serial is None
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT_S", 1.0)
    with (
        pytest.raises(ConfigError, match="--scheduler: cannot connect"),
        cluster.executor_for(None, "tcp://127.0.0.1:9"),
    ):
        pass
