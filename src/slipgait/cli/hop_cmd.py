"""``slipgait hop``: simulate the SLIP-synchronized hop and write its results."""

from __future__ import annotations

import argparse
from pathlib import Path

from slipgait.io.config import default_config, load_config


def register(sub) -> None:
    p = sub.add_parser(
        "hop",
        help="simulate the paper's case study (or --config FILE) and write results",
        description="Simulate stance (SLIP-synchronized) -> takeoff -> flight (cubic "
        "shank/thigh) -> touchdown and write trajectory.csv, summary.json, report.md and "
        "figures/ into DIR. DIR is replaced only when the run succeeds.",
    )
    p.add_argument(
        "--config", metavar="FILE", help="TOML configuration (see `slipgait config --default`)"
    )
    p.add_argument(
        "--out",
        metavar="DIR",
        default="results/hop",
        help="output directory (default: results/hop)",
    )
    p.add_argument("--no-figures", action="store_true", help="skip the figures and the animation")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from slipgait.io.results import run_hop_job

    config = load_config(args.config) if args.config else default_config()
    summary = run_hop_job(config, Path(args.out), figures=not args.no_figures)
    s = summary
    print(
        f"hop complete: cycle {s['cycle_time_s']:.4f} s (stance {s['stance_time_s']:.4f} s), "
        f"step {s['step_length_m']:.4f} m, peak |tau| knee {s['peak_abs_tau_knee_Nm']:.3g} / "
        f"hip {s['peak_abs_tau_hip_Nm']:.3g} N m, periodicity residual "
        f"{s['periodicity_residual']:.2e}; wrote {args.out}"
    )
    return 0
