"""``slipgait validate --engine mujoco``: replay the synthesized gait in MuJoCo."""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

from slipgait.cli.common import add_config_options, check_count
from slipgait.io.config import load_config


def register(sub) -> None:
    p = sub.add_parser(
        "validate",
        help="replay the periodic gait in an independent physics engine (MuJoCo)",
        description="Replay the synthesized gait in MuJoCo and write validation.json and "
        "overlay figures into DIR: (a) each stance with the foot pinned by a hinge, our "
        "torques fed forward (CoM against the SLIP, joint angles against ours); (b) N hops on "
        "MuJoCo's own ground contact, our torques fed forward plus a joint-space PD on knee "
        "and hip around the planned trajectory (hops completed before a fall or a slip, drift "
        "of the touchdown state per hop, contact forces against ours).  The gait is solved as "
        "by `slipgait hop` unless --gait gives it.  The numbers are reported whatever they "
        "are (exit status 0).",
    )
    p.add_argument("--engine", choices=("mujoco",), required=True, help="the engine: mujoco")
    add_config_options(p)
    p.add_argument(
        "--gait",
        metavar="FILE",
        help="gait.json written by `slipgait hop` (touchdown state, flight time): skip the solve",
    )
    p.add_argument("--hops", type=int, default=10, metavar="N", help="hops to replay (default 10)")
    p.add_argument(
        "--out",
        metavar="DIR",
        default="results/validation",
        help="output directory (default: results/validation)",
    )
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    p.add_argument(
        "--timestep",
        type=float,
        metavar="S",
        help="MuJoCo step of the gait replay, s (default 5e-5; at most 1e-4)",
    )
    p.add_argument("--kp", type=float, help="joint PD stiffness, N m/rad (default 10)")
    p.add_argument("--kd", type=float, help="joint PD damping, N m s/rad (default 0.2)")
    p.add_argument(
        "--resync",
        choices=("none", "touchdown", "replan"),
        help="reference clock: none (MuJoCo's clock, default), touchdown (restart at each "
        "MuJoCo touchdown), replan (re-run our method from each MuJoCo touchdown)",
    )
    p.add_argument("--friction", type=float, metavar="MU", help="ground friction (default 1)")
    p.set_defaults(func=run)


def _settings(args):
    from slipgait.validation.mujoco_replay import DEFAULT_CONTACT, ReplaySettings

    over = {}
    for key in ("timestep", "kp", "kd", "resync"):
        if getattr(args, key) is not None:
            over[key] = getattr(args, key)
    if args.friction is not None:
        over["contact"] = replace(DEFAULT_CONTACT, friction=args.friction)
    return ReplaySettings(**over)


def run(args: argparse.Namespace) -> int:
    from slipgait.jobs.validate import run_validate_job
    from slipgait.validation.mujoco_replay import load_mujoco

    load_mujoco()  # a missing engine is bad input (exit 2), before any work
    check_count(args.hops, "--hops", 1, 1000)
    config = load_config(args.config, args.set)
    summary = run_validate_job(
        config,
        Path(args.out),
        hops=args.hops,
        settings=_settings(args),
        gait_path=args.gait,
        figures=not args.no_figures,
        progress=lambda line: print(f"slipgait validate: {line}...", file=sys.stderr, flush=True),
    )
    s = summary
    fail = s["failure"]
    drift = s["touchdown_drift_per_hop"]
    print(
        f"MuJoCo (a): stance CoM deviation from the SLIP {s['stance_com_max_deviation_m']:.2e} m "
        f"(joint angles {s['stance_joint_angle_max_deviation_rad']:.2e} rad) over "
        f"{s['stance_replays']} stances"
    )
    print(
        f"MuJoCo (b): {s['hops_completed']} of {args.hops} hops"
        + ("" if fail is None else f", then {fail['kind']}: {fail['message']}")
        + (f"; touchdown drift {drift[0]:.2e} -> {drift[-1]:.2e}" if drift else "")
        + f"; contact force RMS error {s['contact_force_rms_error_N']:.3g} N; wrote {args.out}"
    )
    return 0
