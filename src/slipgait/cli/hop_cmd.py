"""``slipgait hop``: simulate the SLIP-synchronized hop and write its results."""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

from slipgait.cli.common import (
    MAX_HOPS,
    RAMP_RATE_DEFAULT,
    add_config_options,
    check_count,
    check_finite,
    with_options,
)
from slipgait.errors import ConfigError
from slipgait.io.config import load_config


def register(sub) -> None:
    p = sub.add_parser(
        "hop",
        help="solve the periodic gait nearest the paper's case study (or --config FILE), "
        "simulate N hops, write results",
        description="Solve for the periodic gait nearest the configured touchdown state (the "
        "paper's case study by default), simulate N hops of it (stance SLIP-synchronized -> "
        "takeoff -> flight with cubic shank/thigh -> touchdown) and write trajectory.csv, "
        "summary.json, gait.json, report.md and figures/ into DIR. DIR is replaced only when "
        "the run succeeds.",
    )
    add_config_options(p)
    p.add_argument(
        "--out",
        metavar="DIR",
        default="results/hop",
        help="output directory (default: results/hop)",
    )
    p.add_argument("--no-figures", action="store_true", help="skip the figures and the animation")
    p.add_argument(
        "--hops", type=int, metavar="N", help="consecutive hops to simulate (default: gait.hops, 5)"
    )
    p.add_argument(
        "--no-solve",
        action="store_true",
        help="simulate the configured touchdown state as given instead of solving for the "
        "periodic gait nearest it",
    )
    p.add_argument(
        "--perturb",
        action="append",
        metavar="NAME=VALUE",
        help="start the hops off the periodic gait by VALUE (rad or rad/s) in NAME (theta1..3, "
        "dtheta1..3); repeatable; writes figures/stability_perturbation.png",
    )
    p.add_argument(
        "--speed",
        type=float,
        metavar="V",
        help="m/s: solve for the periodic gait at this forward speed (+x; negative: backward), "
        "the gentlest by gait.criterion, seeded from the gait library (gait.speed)",
    )
    p.add_argument(
        "--hop-height",
        type=float,
        metavar="H",
        help="m: rise of the CoM in flight above its takeoff height (gait.hop_height)",
    )
    p.add_argument(
        "--gait",
        metavar="FILE",
        help="run the gait of a gait.json (written by slipgait hop) instead of solving",
    )
    p.add_argument(
        "--stabilize",
        action="store_true",
        help="run with the hop-to-hop feedback ([control]): a planned landing and LQR gains on "
        "the linearized hop-to-hop map; writes hops.csv, closed-loop multipliers in summary.json",
    )
    p.add_argument(
        "--noise",
        nargs=2,
        type=float,
        metavar=("RAD", "RAD_S"),
        help="standard deviations of the noise added to the touchdown state at every touchdown "
        "(angles, rates)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the noise (default 0)")
    p.add_argument(
        "--push",
        action="append",
        metavar="HOP:VX,VY",
        help="a push at that hop's touchdown: the CoM velocity changes by (VX, VY) m/s",
    )
    p.add_argument(
        "--ground-step",
        action="append",
        metavar="HOP:H",
        help="that hop lands on ground H m higher (negative: lower) than it took off from",
    )
    p.add_argument(
        "--known-steps",
        action="store_true",
        help="the planned landing aims at each --ground-step's height (a robot that sees the "
        "step); without it the step is met unannounced",
    )
    p.add_argument(
        "--speed-schedule",
        metavar="V:N,...",
        help='speeds and hop counts, e.g. "0.2:20,1.0:40,0.2:20" (gaits from the library, '
        "ramped at --ramp-rate; implies --stabilize and sets --hops)",
    )
    p.add_argument(
        "--ramp-rate",
        type=float,
        metavar="R",
        help="m/s per hop: how fast --speed-schedule ramps between its speeds (default "
        f"{RAMP_RATE_DEFAULT}: slipgait.jobs.hop.RAMP_RATE)",
    )
    p.set_defaults(func=run)


def _events(items, option: str, size: int) -> dict:
    """``HOP:V[,V]`` items -> {hop: value or tuple}."""
    out = {}
    for item in items or []:
        hop, sep, value = item.partition(":")
        try:
            k = int(hop)
            vals = tuple(float(v) for v in value.split(","))
        except ValueError:
            raise ConfigError(
                option, f"expected HOP:{'VX,VY' if size == 2 else 'H'}, got {item!r}"
            ) from None
        if not sep or k < 0 or len(vals) != size:
            raise ConfigError(option, f"expected HOP:{'VX,VY' if size == 2 else 'H'}, got {item!r}")
        out[k] = vals if size > 1 else vals[0]
    return out


def run(args: argparse.Namespace) -> int:
    from slipgait.jobs.hop import parse_perturbation, run_hop_job

    config = load_config(args.config, args.set)
    check_count(args.hops, "--hops", 1, MAX_HOPS)
    for option in ("speed", "hop_height"):
        check_finite(getattr(args, option), f"--{option.replace('_', '-')}")
    over = {k: getattr(args, k) for k in ("speed", "hop_height") if getattr(args, k) is not None}
    if over:
        if args.gait or args.no_solve:
            raise ConfigError("--speed", "solves for a gait: drop --gait / --no-solve")
        config = replace(config, request=with_options(config.request, over))
    from slipgait.jobs.hop import parse_schedule
    from slipgait.simulation.hop import Disturbances

    noise = args.noise or (0.0, 0.0)
    disturbances = Disturbances(
        noise[0], noise[1], args.seed, _events(args.push, "--push", 2),
        _events(args.ground_step, "--ground-step", 1), args.known_steps,
    )  # fmt: skip
    schedule = None if args.speed_schedule is None else parse_schedule(args.speed_schedule)
    if schedule and (args.speed is not None or args.gait):
        raise ConfigError("--speed-schedule", "sets the speeds: drop --speed / --gait")
    if args.ramp_rate is not None and not schedule:
        raise ConfigError("--ramp-rate", "ramps a --speed-schedule: give one or drop it")
    if args.known_steps and not args.ground_step:  # it would change nothing, silently
        raise ConfigError("--known-steps", "aims the landing at --ground-step: give one or drop it")
    total = sum(n for _, n in schedule) if schedule else (args.hops or config.gait.hops)
    for option, events in (("--push", disturbances.pushes), ("--ground-step", disturbances.steps)):
        late = [k for k in events if k >= total]
        if late:  # it would never happen: the run ends first
            raise ConfigError(
                option, f"hop {min(late)} is beyond the run's {total} hops (0..{total - 1})"
            )
    summary = run_hop_job(
        config,
        Path(args.out),
        figures=not args.no_figures,
        hops=args.hops,
        solve=False if args.no_solve else None,
        perturb=parse_perturbation(args.perturb),
        gait_file=args.gait,
        stabilize=True if args.stabilize else None,
        disturbances=disturbances,
        schedule=schedule,
        **({} if args.ramp_rate is None else {"ramp_rate": args.ramp_rate}),
    )
    s = summary
    print(
        f"hop complete: cycle {s['cycle_time_s']:.4f} s (stance {s['stance_time_s']:.4f} s), "
        f"step {s['step_length_m']:.4f} m, peak |tau| knee {s['peak_abs_tau_knee_Nm']:.3g} / "
        f"hip {s['peak_abs_tau_hip_Nm']:.3g} N m, periodicity residual "
        f"{s['periodicity_residual']:.2e}; wrote {args.out}"
    )
    if "floquet_multipliers" in s:
        mags = ", ".join(f"{m['abs']:.3g}" for m in s["floquet_multipliers"])
        print(
            f"periodic gait: residual {s['gait_residual']:.2e}, |multipliers| {mags} "
            f"({'stable' if s['stable'] else 'unstable'} open loop); {s['hops_completed']} hops"
        )
    if s.get("stabilized"):
        mags = ", ".join(f"{m['abs']:.3g}" for m in s["closed_loop_multipliers"])
        print(
            f"closed loop: |multipliers| {mags}; {s['hops_completed']}/{s['hops_requested']} "
            f"hops, max deviation from the gait {s.get('max_deviation_from_gait', 0):.3g}"
        )
    for warning in s.get("warnings", []):
        print(f"slipgait: warning: {warning}", file=sys.stderr)
    return 0
