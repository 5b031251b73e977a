"""``slipgait gait``: families of periodic gaits - sweep one, pick the gentlest."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from slipgait.cli.common import (
    add_config_options,
    check_count,
    check_finite,
    check_workers,
    with_options,
)
from slipgait.errors import ConfigError
from slipgait.io.config import load_config


def register(sub) -> None:
    from slipgait.cluster import add_cluster_arguments

    p = sub.add_parser(
        "gait", help="families of periodic gaits: sweep along a parameter, optimize torque or work"
    )
    gsub = p.add_subparsers(dest="gait_command", required=True, metavar="ACTION")

    s = gsub.add_parser(
        "sweep",
        help="follow the periodic gaits along a parameter (continuation) into a CSV table",
        description="Natural-parameter continuation of the periodic gait family of the "
        "configuration along PARAMETER, each solution seeding the next. Writes sweep.csv "
        "(one row per value, failed steps with their reason), sweep.json and sweep.png into "
        "DIR; rerun with the same arguments to resume an interrupted sweep.",
    )
    from slipgait.analysis.families import SWEEP_PARAMETERS

    s.add_argument(
        "--parameter",
        required=True,
        choices=list(SWEEP_PARAMETERS),
        help="; ".join(f"{k}: {v}" for k, v in SWEEP_PARAMETERS.items()),
    )
    s.add_argument("--from", dest="start", type=float, required=True, help="first value")
    s.add_argument("--to", dest="stop", type=float, required=True, help="last value")
    s.add_argument("--steps", type=int, default=11, help="number of values (default 11)")
    s.add_argument(
        "--free",
        metavar="NAMES",
        help="comma-separated gait variables the solver moves (default: a square system, "
        "theta3,dtheta1,dtheta2,flight_time; without flight_time for stiffness-per-mass)",
    )
    add_config_options(s)
    s.add_argument(
        "--out", metavar="DIR", help="output directory (default results/sweep-PARAMETER)"
    )
    add_cluster_arguments(
        s, "processes for the independent hop evaluations (default: all cores; 1 = serial)"
    )
    s.set_defaults(func=run_sweep_cmd)

    lib = gsub.add_parser(
        "library",
        help="one periodic gait per forward speed (continuation), with torques, work, "
        "stability; the fastest gait and what limits it",
        description="Solve the gait at each speed from --from to --to every --step (m/s): every "
        "gait variable free, the flight on the quintic profile, the gentlest gait by "
        "gait.criterion (least peak torque by default) subject to periodicity (eq. 11), the "
        "speed, foot clearance (gait.clearance at mid-flight), friction and F_y >= 0; each "
        "speed seeded from its solved neighbours, outward from the default gait.  Writes "
        "library.csv (one row per speed, failed speeds with their reason), library.json "
        "(the fastest gait and what limits it), figures/library.png and report.html into "
        "DIR; rerun to resume.",
    )
    lib.add_argument("--from", dest="start", type=float, default=0.0, help="m/s (default 0)")
    lib.add_argument("--to", dest="stop", type=float, default=1.5, help="m/s (default 1.5)")
    lib.add_argument("--step", type=float, default=0.05, help="m/s (default 0.05)")
    _add_request_options(lib)
    add_config_options(lib)
    lib.add_argument("--out", metavar="DIR", default="results/library", help="output directory")
    lib.add_argument(
        "--workers",
        type=int,
        default=None,
        help="threads for the batched hop evaluations (default: all cores)",
    )
    lib.add_argument("--no-figures", action="store_true", help="skip figures/library.png")
    lib.set_defaults(func=run_library_cmd)

    o = gsub.add_parser(
        "optimize",
        help="the periodic gait that minimises peak |tau| or positive work",
        description="Minimise peak |tau| or the positive mechanical work per hop over the "
        "periodic gait family (SLSQP with periodicity as equality constraints), subject to "
        "vertical ground force >= 0, a friction coefficient bound and optional torque limits. "
        "Writes optimum.json and prints the reduction against the gait nearest Table 2.",
    )
    o.add_argument("--objective", choices=("peak-torque", "work"), required=True)
    o.add_argument(
        "--friction-limit",
        type=float,
        default=1.0,
        help="largest allowed required friction coefficient (default 1.0)",
    )
    o.add_argument("--torque-limit", type=float, help="N m, bound on every |tau| (optional)")
    add_config_options(o)
    o.add_argument("--out", metavar="DIR", default="results/optimize", help="output directory")
    o.add_argument("--max-iterations", type=int, default=100)
    add_cluster_arguments(o, "processes for the hop evaluations (default: all cores; 1 = serial)")
    o.set_defaults(func=run_optimize_cmd)


def _add_request_options(p, speed_required: bool = False) -> None:
    """--hop-height, --criterion, --clearance, --friction-limit, --torque-limit (the
    GaitRequest, on top of the configuration's [gait] section)."""
    p.add_argument("--hop-height", type=float, metavar="H", help="m, rise of the CoM in flight")
    p.add_argument(
        "--criterion",
        choices=("peak-torque", "work", "effort"),
        help="what picks the gait at each speed (default: gait.criterion, peak-torque)",
    )
    p.add_argument(
        "--clearance", type=float, metavar="M", help="m, foot clearance at mid-flight (0.005)"
    )


def run_sweep_cmd(args: argparse.Namespace) -> int:
    from rich.progress import Progress

    from slipgait.analysis.families import SweepSpec, sweep_values
    from slipgait.jobs.gait import run_sweep_job

    check_workers(args)
    check_count(args.steps, "--steps", 1, 10_000)
    check_finite(args.start, "--from")
    check_finite(args.stop, "--to")
    config = load_config(args.config, args.set)
    free = args.free.split(",") if args.free else None
    if free is not None and len(set(free)) != len(free):
        raise ConfigError("--free", f"names a gait variable twice: {args.free!r}")
    spec = SweepSpec(
        args.parameter,
        tuple(sweep_values(args.start, args.stop, args.steps)),
        free=tuple(args.free.split(",")) if args.free else None,
        tolerance=config.gait.tolerance,
    )
    out = Path(args.out or f"results/sweep-{args.parameter}")
    from slipgait.cluster import executor_from_args
    from slipgait.io.output import claim_output_directory

    claim_output_directory(out, replace=False)  # a refusal before the progress bar starts

    with executor_from_args(args) as executor, Progress(transient=False) as bar:
        task = bar.add_task(f"sweep {args.parameter}", total=len(spec.values))

        def tick(k, total, row):
            bar.advance(task)
            bar.update(
                task,
                description=f"sweep {args.parameter} = {float(row['value']):.4g}: {row['status']}",
            )

        rows = run_sweep_job(config.problem, spec, out, executor=executor, progress=tick)
        bar.update(task, completed=len(spec.values))
    ok = sum(r["status"] == "ok" for r in rows)
    print(f"sweep complete: {ok}/{len(rows)} gaits found; wrote {out}/sweep.csv and sweep.png")
    return 0


def request_from(config, args):
    """The configuration's GaitRequest with the command line's overrides."""
    req = config.request
    over = {}
    for key in ("hop_height", "criterion", "clearance"):
        v = getattr(args, key, None)
        if v is not None:
            over[key] = v
    return with_options(req, over) if over else req


def run_library_cmd(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.progress import Progress

    from slipgait.jobs.library import library_speeds, run_library_job

    check_workers(args)
    for option in ("hop_height", "clearance"):
        check_finite(getattr(args, option), f"--{option.replace('_', '-')}")
    config = load_config(args.config, args.set)
    request = request_from(config, args)
    speeds = library_speeds(args.start, args.stop, args.step)
    out = Path(args.out)
    from slipgait.io.output import claim_output_directory

    claim_output_directory(out, replace=False)  # a refusal before the progress bar starts
    with Progress(console=Console(stderr=True), transient=False) as bar:
        task = bar.add_task("gait library", total=len(speeds))

        def tick(k, total, row):
            bar.advance(task)
            bar.update(
                task,
                description=f"gait library {float(row['speed_m_s']):.3g} m/s: {row['status']}",
            )

        summary = run_library_job(
            config, out, speeds, request, workers=args.workers, progress=tick,
            figures=not args.no_figures,
        )  # fmt: skip
        bar.update(task, completed=len(speeds))
    n_ok = len(summary["solved"])
    line = f"gait library: {n_ok}/{len(speeds)} speeds solved"
    if "fastest" in summary:
        f = summary["fastest"]
        line += (
            f"; fastest {f['speed_m_s']:.3g} m/s (Froude {f['froude']:.3g}); limit: "
            f"{f['limit'][:200]}"
        )
    print(f"{line}; wrote {out}/library.csv")
    return 0


def optimize_table(result: dict) -> str:
    """The result of ``gait optimize`` as a short table: the default gait and the optimum side
    by side, the constraints at the optimum (value, limit, binding or violated)."""
    ref, opt = result["reference"], result["optimum"]
    unit = result["objective_unit"]
    name = "peak |tau|" if result["objective"] == "peak-torque" else "positive work per hop"
    taus = sorted(k for k in ref if k.startswith("peak_abs_tau_") and k.endswith("_Nm"))
    rows = [(f"{name} ({unit}, objective)", ref["objective_value"], opt["objective_value"])]
    rows += [(f"peak |tau_{k[len('peak_abs_tau_') : -3]}| (N m)", ref[k], opt[k]) for k in taus]
    rows += [
        ("positive work per hop (J)", ref["positive_work_J"], opt["positive_work_J"]),
        ("required friction", ref["required_friction_coefficient"],
         opt["required_friction_coefficient"]),
        ("cycle time (s)", ref["cycle_time_s"], opt["cycle_time_s"]),
        ("forward speed (m/s)", ref["forward_speed_m_s"], opt["forward_speed_m_s"]),
        ("flight time (s)", ref["flight_time_s"], opt["flight_time_s"]),
        ("theta3 at touchdown (rad)", ref["touchdown_state"]["theta_rad"][-1],
         opt["touchdown_state"]["theta_rad"][-1]),
        ("largest |multiplier|", ref["max_abs_multiplier"], opt["max_abs_multiplier"]),
    ]  # fmt: skip
    width = max(len(r[0]) for r in rows)
    lines = [f"{'':{width}}  {'default gait':>12}  {'optimum':>12}"]
    lines += [f"{label:{width}}  {a:12.4g}  {b:12.4g}" for label, a, b in rows]
    lines.append(f"reduction of the objective: {100 * result['reduction']:.1f} %")
    for c in result["constraints_at_optimum"].values():
        u = f" {c['unit']}" if c["unit"] else ""
        op = "<=" if c["sense"] == "max" else ">="
        state = "violated" if not c["feasible"] else ("binding" if c["binding"] else "slack")
        lines.append(
            f"constraint {c['label']} {op} {c['limit']:g}{u}: {c['value']:.4g}{u} ({state})"
        )
    return "\n".join(lines)


MAX_OPTIMIZE_ITERATIONS = 10_000
"""Most SLSQP iterations of ``gait optimize`` (each a gait solve's worth of hops; the default
100 converges)."""


def run_optimize_cmd(args: argparse.Namespace) -> int:
    from slipgait.analysis.optimize import InfeasibleOptimum
    from slipgait.cluster import executor_from_args
    from slipgait.jobs.gait import run_optimize_job

    check_workers(args)
    check_count(args.max_iterations, "--max-iterations", 1, MAX_OPTIMIZE_ITERATIONS)
    for option in ("friction_limit", "torque_limit"):
        value = getattr(args, option)
        if value is not None and not (math.isfinite(value) and value > 0):
            raise ConfigError(f"--{option.replace('_', '-')}", f"must be positive, got {value}")
    config = load_config(args.config, args.set)
    try:
        with executor_from_args(args) as executor:
            result = run_optimize_job(
                config.problem,
                Path(args.out),
                executor=executor,
                objective=args.objective,
                friction_limit=args.friction_limit,
                torque_limit=args.torque_limit,
                free=config.gait.free,
                max_iterations=args.max_iterations,
            )
    except InfeasibleOptimum as exc:  # the table of the best gait found, then exit 3
        print(optimize_table(exc.result))
        raise
    print(optimize_table(result))
    print(f"wrote {args.out}/optimum.json")
    return 0
