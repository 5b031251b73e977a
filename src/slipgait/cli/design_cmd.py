"""``slipgait design sweep``: robot-parameter studies, serial, local processes or dask cluster."""

from __future__ import annotations

import argparse
import os
import sys
import textwrap
from pathlib import Path

SCHEMA = """\
study file (TOML; every [study] key is optional):

  [study]
  design = "grid"         # "grid" (every combination), "lhs" (Latin hypercube) or "oat"
                          # (one at a time around the base configuration's values)
  samples = 200           # lhs only: number of points
  seed = 0                # lhs only: random seed
  chunk_size = 8          # points per task (part of the study: seeds follow chunks)
  config = "robot.toml"   # base configuration (slipgait config format), relative to
                          # the study file; or a [base] table; default: the paper's robot
  closed_loop = false     # true: also the closed-loop multipliers of the hop-to-hop
                          # feedback ([control] of the configuration; ~2 s more per point)
  free = ["theta3", "dtheta1", "dtheta2"]  # without gait.speed/hop_height only: gait
                          # variables solved for (default: this square system)
  tolerance = 1e-10       # eq. 11 residual (default: the configuration's)

  [parameters]            # grid, oat: a list or {from, to, steps}; lhs: {min, max}
  "torso.mass" = [0.4, 0.5, 0.6]
  "slip.stiffness_per_mass" = {from = 2500.0, to = 3500.0, steps = 5}

  [fixed]                 # the same for every point
  "gait.speed" = 1.0

parameters: LINK.mass (kg), LINK.length (m), LINK.com_distance (m), LINK.inertia (kg m^2)
for LINK in shank, thigh, torso (the configuration's link names); slip.stiffness_per_mass
(N/(kg m)); gait.speed (m/s), gait.hop_height (m, CoM rise in flight); gait.flight_time (s,
without a speed or hop height only).  A point with a speed or hop height (or the base
configuration's [gait] speed / hop_height) is the gentlest periodic gait at that request
([gait] criterion, clearance, friction_limit, torque_limit of the configuration); one with
neither, the periodic gait nearest the reference gait (a square system).

writes into DIR: study.toml (copy), study.json (fingerprint, reference gait and library),
plan.parquet, chunks/chunk-NNNNNN.parquet (one per finished chunk), points.parquet (every
point: id, parameters, status, reason, gait, metrics, open- and closed-loop multipliers),
pareto.csv and pareto.png (peak |tau| vs cost of transport vs speed), sensitivity.csv and
sensitivity.png (oat: peak |tau| and multipliers against each parameter's change),
summary.json.  Rerun the same command to resume an interrupted study; a complete study is
not run again; another study in DIR is refused.

security: the local workers are a process pool talking over pipes: no port is opened.  With
--scheduler, tasks and results travel as pickles: only for a trusted cluster; tcp:// and ws://
off this machine print a warning; across machines use tls:// (or wss://) with
--tls-ca-file/--tls-cert/--tls-key (the scheduler and workers started with the same --tls-*
options of `dask scheduler` / `dask worker`); tls:// without them is refused."""


def register(sub) -> None:
    from slipgait.cluster import add_cluster_arguments

    p = sub.add_parser(
        "design", help="design studies: periodic gaits over a grid of robot parameters"
    )
    dsub = p.add_subparsers(dest="design_command", required=True, metavar="ACTION")
    s = dsub.add_parser(
        "sweep",
        help="solve the periodic gait of every point of a study file (grid or Latin "
        "hypercube), resumable, locally or on a dask cluster",
        description=textwrap.fill(
            "Solve the periodic gait, its metrics and multipliers for every point of the "
            "study file, in chunks of points (tasks) on local worker processes (default: one "
            "per core), serially (--workers 1) or on a running dask cluster (--scheduler). "
            "Each finished chunk is one Parquet file, so an "
            "interrupted study resumes where it stopped.",
            92,
        ),
        epilog=SCHEMA,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    s.add_argument("--study", required=True, metavar="FILE", help="study file (TOML, below)")
    s.add_argument("--out", metavar="DIR", help="study directory (default results/design-STEM)")
    add_cluster_arguments(
        s,
        "local worker processes (default: all cores, "
        f"{os.cpu_count() or 1} here); 1 = serial in this process",
    )
    s.add_argument("--no-figure", action="store_true", help="skip pareto.png (and sensitivity.png)")
    s.add_argument("--no-progress", action="store_true", help="no progress bar")
    s.set_defaults(func=run_design_sweep)


def _describe(args) -> str:
    if args.scheduler:
        return f"dask cluster at {args.scheduler}"
    n = args.workers if args.workers is not None else (os.cpu_count() or 1)
    return "serial" if n == 1 else f"{n} local worker processes"


def run_design_sweep(args: argparse.Namespace) -> int:
    from slipgait.cluster import check_cluster_args, executor_from_args
    from slipgait.design.run import finalize, open_study, run_chunks
    from slipgait.design.study import load_study

    check_cluster_args(args)  # a bad --scheduler or --workers before the study is written
    study = load_study(args.study)
    out = Path(args.out or f"results/design-{Path(args.study).stem}")
    with open_study(study, out) as state:
        total = study.n_points
        if state.complete:
            print(
                f"design sweep: {state.out} already holds the complete study ({total} points): "
                "nothing to do"
            )
            return 0
        stats = None
        if state.missing:
            left = sum(len(state.chunks[c]) for c in state.missing)
            if left < total:
                print(
                    f"design sweep: resuming {state.out}: {total - left} of {total} points "
                    f"solved, {left} to go"
                )
            describe = _describe(args)
            with executor_from_args(args) as executor:
                if args.no_progress:
                    stats = run_chunks(state, executor, describe=describe)
                else:
                    stats = _with_bar(state, executor, describe, total)
        summary = finalize(state, stats, figure=not args.no_figure)
    c = summary["counts"]
    rate = ""
    if stats is not None and stats.wall_s > 0:
        speed = stats.points / stats.wall_s
        rate = f" in {stats.wall_s:.1f} s ({speed:.2f} points/s, {stats.executor})"
    print(
        f"design sweep complete: {total} points ({c['ok']} ok, {c['failed']} failed, "
        f"{c['error']} error){rate}; {summary['pareto_points']} on the Pareto front; "
        f"wrote {state.out}/points.parquet, pareto.csv"
        + ("" if args.no_figure else ", pareto.png")
        + (
            (", sensitivity.csv" + ("" if args.no_figure else ", sensitivity.png"))
            if "sensitivity" in summary
            else ""
        )
    )
    if c["error"]:
        print(
            f"slipgait: warning: {c['error']} points raised an unexpected error (status "
            "'error' in points.parquet): please report it",
            file=sys.stderr,
        )
    return 0


def _with_bar(state, executor, describe: str, total: int):
    from slipgait.design.run import run_chunks
    from slipgait.runtime import progress_bar

    done = sum(len(state.chunks[c]) for c in state.done)
    with progress_bar() as bar:
        task = bar.add_task(f"design sweep ({describe})", total=total, completed=done)
        return run_chunks(
            state,
            executor,
            progress=lambda n, _total: bar.update(task, completed=n),
            describe=describe,
        )
