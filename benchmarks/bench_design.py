"""Benchmark of design sweeps (not a timed test): points/s against workers, task time,
scheduler overhead per task, and an estimate for 64 workers from those measurements.

Run:  .venv/bin/python benchmarks/bench_design.py [--points-per-axis 12 8] [--json FILE]
      .venv/bin/python benchmarks/bench_design.py --large DIR [--study FILE] [--slice N]

Default mode: one study (torso mass x SLIP stiffness around the paper's robot, every point the
gentlest gait at 1 m/s, ``slipgait.analysis.gaits.solve_gait`` seeded from its chunk's
neighbours) is run four times through ``run_chunks``, each in a fresh directory: serially in
this process (``--workers 1``), on an embedded LocalCluster of 1 worker process and of 2
(``slipgait.cluster.local_cluster``: TLS with a per-run certificate, so it needs the
``cryptography`` package; the model of a remote cluster), and on the process pool of 2 that
``design sweep`` uses by default (``slipgait.cluster.executor_for``).
Cluster start-up and the workers' first import (numba kernels loaded from the cache) are
excluded: every worker first runs a warm-up task.  Also measured: the round trip of an empty
task through the same executor (the scheduler's and the client's cost per task), and the time
to write one chunk's Parquet file (the client writes every chunk).

The estimate for W workers (printed with its inputs) takes three ceilings, each measured here:
the workers finish ``W c / t_task`` points/s (c points per chunk, t_task the median chunk time on
one worker), the scheduler handles at most ``c / t_sched`` (t_sched: the pipelined round trip of
an empty task), and the client, which writes every chunk file (encode + fsync), at most
``c / t_write``; the prediction is the smallest.  The scheduler and the writes run on different
threads, so they overlap; Amdahl's form, with both counted as serial work per task,
``f = (t_sched + t_write) / (t_task + t_sched + t_write)`` and speed-up
``1 / (f + (1 - f) / W)`` over one worker, is the pessimistic bound.  Both assume the 64
workers are as fast per core as this machine was during the run, and ignore network latency
(hidden while each worker holds a queued task).

``--large DIR [--study FILE]``: runs ``slipgait design sweep`` on ``benchmarks/study_10k.toml``
(10,000 points, 100 torso masses x 100 stiffnesses at 1 m/s) or FILE with the local cluster,
resuming if DIR holds part of it, then checks that points.parquet holds every planned point id
exactly once, and prints the wall time and counts.  ``--slice N``: the first N torso masses x
the first two stiffnesses of the same grid (the same spacing, so the same cost per point): the
estimate of the full run's time that decides whether it fits.  On the 2-core development
machine the 1 m/s study did not (README "Design studies"); ``--study
benchmarks/study_10k_square.toml`` is the cheaper 10,000-point study run there instead.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import date
from pathlib import Path

HERE = Path(__file__).resolve().parent


SPEED = 1.0
"""m/s: the speed of every point of the benchmark's studies."""


def _warm(_: int) -> float:
    """Worker warm-up: import the solver (kernels from numba's cache) and solve one point."""
    import time as _time

    t0 = _time.perf_counter()
    from slipgait.analysis.gaits import GaitRequest
    from slipgait.analysis.library import find_gait
    from slipgait.io.config import default_config

    find_gait(base=default_config().problem, request=GaitRequest(speed=SPEED))
    _time.sleep(1.0)  # hold the worker so that the next warm-up goes to another one
    return _time.perf_counter() - t0


def _noop(x: int) -> int:
    return x


def _study(nm: int, nk: int, chunk: int):
    from slipgait.design.study import study_from_dict

    return study_from_dict(
        {
            "study": {"chunk_size": chunk},
            "parameters": {
                "torso.mass": {"from": 0.42, "to": 0.58, "steps": nm},
                "slip.stiffness_per_mass": {"from": 2600.0, "to": 3400.0, "steps": nk},
            },
            "fixed": {"gait.speed": SPEED},
        }
    )


def _estimate(one: dict, chunk: int, workers: int) -> dict:
    """Points/s for ``workers`` from the 1-worker LocalCluster run (module docstring)."""
    t_task = one["median_task_s"]
    t_sched = one["empty_task_round_trip_s"]
    t_write = one["chunk_write_s"]
    ceilings = {
        "workers": workers * chunk / t_task,
        "scheduler": chunk / t_sched,
        "client_writes": chunk / t_write,
    }
    limit = min(ceilings, key=ceilings.get)
    f = (t_sched + t_write) / (t_task + t_sched + t_write)
    return {
        "workers": workers,
        "inputs": {
            "t_task_s": t_task,
            "t_sched_s": t_sched,
            "t_write_s": t_write,
            "chunk_size": chunk,
        },
        "ceilings_points_per_s": ceilings,
        "points_per_s": ceilings[limit],
        "limited_by": limit,
        "amdahl_serial_fraction": f,
        "amdahl_speedup_over_one_worker": 1.0 / (f + (1.0 - f) / workers),
        "amdahl_points_per_s": chunk / t_task / (f + (1.0 - f) / workers),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points-per-axis", nargs=2, type=int, default=(12, 8))
    parser.add_argument("--chunk-size", type=int, default=8)
    parser.add_argument("--json", metavar="FILE", help="also write the results here")
    parser.add_argument("--large", metavar="DIR", help="run and check the 10,000-point study")
    parser.add_argument(
        "--study",
        default=str(HERE / "study_10k.toml"),
        metavar="FILE",
        help="with --large: the study file (default benchmarks/study_10k.toml)",
    )
    parser.add_argument(
        "--slice",
        type=int,
        metavar="N",
        help="with --large: only N torso masses x 2 stiffnesses of its grid (an estimate)",
    )
    args = parser.parse_args()
    machine = {
        "date": date.today().isoformat(),
        "cpus": os.cpu_count(),
        "processor": platform.processor() or platform.machine(),
        "python": platform.python_version(),
        "load_average_1_5_15_min_at_start": list(os.getloadavg()),
    }
    if args.large:
        result = large(Path(args.large), Path(args.study), args.slice)
    else:
        result = throughput(args.points_per_axis, args.chunk_size)
    result["machine"] = machine
    text = json.dumps(result, indent=2)
    print(text)
    if args.json:
        Path(args.json).write_text(text + "\n")


def throughput(axes, chunk: int) -> dict:
    from slipgait.cluster import executor_for, local_cluster
    from slipgait.design import store
    from slipgait.design.run import open_study, run_chunks

    study = _study(axes[0], axes[1], chunk)
    tmp = Path(tempfile.mkdtemp(prefix="bench-design-"))
    runs = []
    try:
        for label, workers, local in (
            ("serial", 1, None),
            ("LocalCluster(1)", 1, "cluster"),
            ("LocalCluster(2)", 2, "cluster"),
            ("process pool(2)", 2, "pool"),
        ):
            out = tmp / label
            with open_study(study, out) as state:
                if local == "cluster":
                    ctx = local_cluster(workers)
                else:
                    ctx = executor_for(1 if local is None else workers)
                with ctx as ex:
                    noop_s = None
                    if ex is not None:
                        list(ex.map(_warm, range(workers)))
                        n = 400
                        t0 = time.perf_counter()
                        for f in [ex.submit(_noop, i) for i in range(n)]:
                            f.result()
                        noop_s = (time.perf_counter() - t0) / n
                    stats = run_chunks(state, ex, describe=label)
                table = store.read_table(store.chunk_path(out, 0))
                t0 = time.perf_counter()
                for _ in range(20):
                    store.write_table(tmp / "probe.parquet", table)
                write_s = (time.perf_counter() - t0) / 20
            busy = sum(stats.task_s)
            runs.append(
                {
                    "path": label,
                    "workers": workers,
                    "points": stats.points,
                    "tasks": stats.chunks,
                    "wall_s": stats.wall_s,
                    "points_per_s": stats.points / stats.wall_s,
                    "median_task_s": statistics.median(stats.task_s),
                    "median_point_s": statistics.median(stats.task_s) / chunk,
                    "empty_task_round_trip_s": noop_s,
                    "chunk_write_s": write_s,
                    "overhead_per_task_s": (stats.wall_s * workers - busy) / stats.chunks,
                }
            )
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    one = runs[1]
    return {
        "study": {
            "points": study.n_points,
            "chunk_size": chunk,
            "parameters": f"torso.mass x slip.stiffness_per_mass at {SPEED} m/s",
        },
        "runs": runs,
        "estimate_64_workers": _estimate(one, chunk, 64),
        "speedup_2_workers_measured": runs[2]["points_per_s"] / runs[1]["points_per_s"],
    }


def _slice_study(study: Path, n: int, out: Path) -> Path:
    """The first ``n`` torso masses x the first two stiffnesses of ``study``'s grid."""
    import tomllib

    import numpy as np

    data = tomllib.loads(study.read_text())
    grid = {}
    for name, spec in data["parameters"].items():
        values = np.linspace(spec["from"], spec["to"], spec["steps"])
        grid[name] = values[: n if name == "torso.mass" else 2].tolist()
    lines = [f"[study]\nchunk_size = {data['study']['chunk_size']}\n", "[fixed]"]
    lines += [f'"{k}" = {v!r}' for k, v in data.get("fixed", {}).items()]
    lines += ["", "[parameters]"] + [f'"{k}" = {v!r}' for k, v in grid.items()]
    out.parent.mkdir(parents=True, exist_ok=True)
    path = out.parent / f"{out.name}-study.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def large(out: Path, study: Path, slice_n: int | None = None) -> dict:
    """The >= 10,000-solve study through the CLI (or a slice of it), then an exactly-once
    check."""
    import pyarrow.parquet as pq

    study = study.resolve() if slice_n is None else _slice_study(study, slice_n, out)
    t0 = time.perf_counter()
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "slipgait",
            "design",
            "sweep",
            "--study",
            str(study),
            "--out",
            str(out),
            "--no-progress",
        ],
        capture_output=True,
        text=True,
    )
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"design sweep failed ({proc.returncode}): {proc.stderr}")
    plan = pq.read_table(out / "plan.parquet").column("point_id").to_pylist()
    points = pq.read_table(out / "points.parquet")
    ids = points.column("point_id").to_pylist()
    status = points.column("status").to_pylist()
    summary = json.loads((out / "summary.json").read_text())
    return {
        "study": str(study),
        "command_wall_s": wall,
        "stdout": proc.stdout.strip(),
        "points_planned": len(plan),
        "points_in_table": len(ids),
        "each_point_exactly_once": sorted(ids) == sorted(plan) and len(set(ids)) == len(ids),
        "counts": {s: status.count(s) for s in ("ok", "failed", "error")},
        "last_run": summary["last_run"],
        "pareto_points": summary["pareto_points"],
    }


if __name__ == "__main__":
    main()
