"""``slipgait export mjcf``: write the biped as an MJCF (MuJoCo) model."""

from __future__ import annotations

import argparse

from slipgait.cli.common import add_config_options
from slipgait.io.config import load_config


def register(sub) -> None:
    p = sub.add_parser(
        "export",
        help="export the biped to another format (mjcf: a MuJoCo model)",
        description="Export the configured biped for another tool.",
    )
    formats = p.add_subparsers(dest="format", required=True, metavar="FORMAT")
    m = formats.add_parser(
        "mjcf",
        help="write an MJCF model of the biped (MuJoCo)",
        description="Write an MJCF model of the configured biped: its links with masses, CoM "
        "offsets and inertias (Table 1; the 'negligible' inertias as 1e-6 kg m^2), knee and hip "
        "motors (gear 1), a point foot (a 10-micrometre sphere) and a ground plane with "
        "friction; RK4 with a 1e-4 s step; keyframe 'touchdown' at the configured touchdown "
        "state.  Hinges about +y (a positive angle tilts the link toward +x), angles relative "
        "to the parent link.  When MuJoCo is installed the file is loaded back and its mass "
        "matrix and bias forces are compared with ours at random states.",
    )
    add_config_options(m)
    m.add_argument(
        "--out",
        metavar="FILE",
        default="results/biped.xml",
        help="output file (default: results/biped.xml)",
    )
    m.add_argument(
        "--foot",
        choices=("free", "pinned"),
        default="free",
        help="free: the foot slides in x and z and touches the ground (default); pinned: the "
        "shank hinges on the world (stance)",
    )
    m.add_argument(
        "--friction",
        type=float,
        default=1.0,
        metavar="MU",
        help="Coulomb friction coefficient of the foot on the ground (default 1)",
    )
    m.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from slipgait.io.output import atomic_file, check_output_file
    from slipgait.validation.mjcf import MJCF_SIGNATURE, ContactParameters, chain_to_mjcf

    # an existing file is replaced only if slipgait wrote it (it starts with the signature)
    out = check_output_file(args.out, "--out", signature=MJCF_SIGNATURE)
    config = load_config(args.config, args.set)
    problem = config.problem
    td = problem.touchdown
    xml = chain_to_mjcf(
        problem.chain,
        foot=args.foot,
        contact=ContactParameters(friction=args.friction),
        keyframe=(td.q, td.dq),
    )
    with atomic_file(out) as fh:
        fh.write(xml)
    message = f"wrote {args.out} ({args.foot} foot, {problem.chain.n} links)"
    try:
        import mujoco  # noqa: F401
    except ImportError:
        print(f"{message}; MuJoCo not installed, not checked")
        return 0
    from slipgait.validation.mujoco_replay import check_dynamics

    check = check_dynamics(problem.chain, foot=args.foot, xml=out.read_text(encoding="utf-8"))
    print(
        f"{message}; MuJoCo vs ours at {check['samples']} random states: mass matrix "
        f"{check['mass_matrix_max_rel_error']:.1e}, bias {check['bias_max_rel_error']:.1e} "
        "relative"
    )
    return 0
