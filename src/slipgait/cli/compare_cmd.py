"""``slipgait compare``: the SLIP method beside Kajita's running pattern, on equal terms.

Kajita's pattern is designed to the SLIP method's periodic gait (its speed, apex rise, stance
and cycle time); see :mod:`slipgait.baselines.compare`.

Without ``--speed``/``--speeds`` the gait is the one of ``slipgait hop`` (solved, or read from
``--gait``) and DIR (default ``results/compare``) holds::

    comparison.json          target, design, both methods' numbers, equal terms, checks,
                             timings, the paper's claims with their verdicts
    comparison.md            the same as tables
    kajita_trajectory.csv    Kajita's hop: the trajectory contract's columns plus tau_ankle, cop_x
    trajectory.csv           the SLIP method's hop, same columns (tau_ankle = 0, cop_x = 0)
    figures/                 fig09_com_trajectory.png, fig10_joint_angles.png,
                             fig11_torques.png, compare_ground_forces.png, kajita_cop.png

With ``--speed V`` or ``--speeds V1,V2,...`` the gait at each speed comes from
:func:`~slipgait.baselines.compare.gait_at_speed` (``find_gait`` with the configured request at
that speed, seeded from the shipped gait library; its flight profile is the quintic, which
Kajita's pattern flies with too), and DIR holds one folder ``v<speed>`` per
speed (the files above), ``index.json`` and ``index.md`` (every speed, reached or not, and the
verdicts) and ``figures/compare_vs_speed.png``.  A speed that a method cannot reach is a row
with its reason; the command then exits with status 3 after writing the rest.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from slipgait.cli.common import add_config_options, check_count
from slipgait.errors import ConfigError
from slipgait.io.config import load_config

__all__ = ["register", "run", "parse_speeds", "MAX_SPEED", "MAX_SPEEDS"]

MAX_SPEEDS = 100
"""Most speeds of one ``compare --speeds`` (each a gait solve and a Kajita design, seconds)."""

MAX_SPEED = 10.0
"""m/s, the largest speed a gait can be requested at (``GaitRequest.speed``)."""


def register(sub) -> None:
    p = sub.add_parser(
        "compare",
        help="the SLIP method beside Kajita's running pattern on equal terms (paper Figs. 9-11)",
        description="Design Kajita et al.'s running pattern (ICRA 2002; resolved momentum, a "
        "foot with the CoP on it; see the README) to the SLIP method's periodic gait, at the "
        "same forward speed, apex rise and cycle time, and compare the two with verdicts on "
        "the paper's claims.  Without --speed/--speeds: the gait of `slipgait hop` (or "
        "--gait).  Writes comparison.json, comparison.md, both trajectories and figures/ into "
        "DIR (one folder per speed plus index.json, index.md and figures/compare_vs_speed.png "
        "with --speed/--speeds); DIR is replaced only when the run is written completely.",
    )
    add_config_options(p)
    which = p.add_mutually_exclusive_group()
    which.add_argument(
        "--gait",
        metavar="FILE",
        help="gait.json written by `slipgait hop` (touchdown_state.theta_rad, "
        "touchdown_state.dtheta_rad_s, flight_time_s): skip the gait solve",
    )
    which.add_argument(
        "--speed", metavar="V", help="forward speed, m/s (same as --speeds with one value)"
    )
    which.add_argument(
        "--speeds", metavar="LIST", help="comma-separated forward speeds, m/s (e.g. 0.1,0.2)"
    )
    p.add_argument(
        "--out",
        metavar="DIR",
        default="results/compare",
        help="output directory (default: results/compare)",
    )
    p.add_argument(
        "--foot-length",
        type=float,
        default=0.04,
        metavar="L",
        help="Kajita's foot, heel to toe, m (default 0.04; the ankle at its middle)",
    )
    p.add_argument(
        "--force-floor",
        type=float,
        default=0.2,
        metavar="F",
        help="Kajita's vertical force at touchdown and takeoff as a fraction of its peak, in "
        "[0, 1) (default 0.2: a jump; 0: a continuous half-sine)",
    )
    p.add_argument(
        "--cop-travel",
        type=float,
        default=0.0,
        metavar="C",
        help="Kajita's CoP plan: from -C l/2 at touchdown to +C l/2 at takeoff, C in [0, 1] "
        "(default 0: at the ankle)",
    )
    p.add_argument(
        "--repeats",
        type=int,
        default=5,
        metavar="N",
        help="time each method's hop N times after a warm-up; median, quartiles and range "
        "(default 5)",
    )
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    p.set_defaults(func=run)


def parse_speeds(text: str, option: str = "--speeds") -> list[float]:
    """``"0.1,0.2"`` -> [0.1, 0.2] (m/s); ConfigError naming ``option`` for a bad list."""
    parts = [p.strip() for p in str(text).split(",")]
    if not parts or any(not p for p in parts):
        raise ConfigError(option, f"expected comma-separated speeds in m/s, got {text!r}")
    out = []
    for part in parts:
        try:
            v = float(part)
        except ValueError:
            raise ConfigError(option, f"not a number: {part!r}") from None
        if not math.isfinite(v) or v <= 0:
            raise ConfigError(option, f"speeds must be positive and finite (m/s), got {part!r}")
        if v > MAX_SPEED:  # the gait request's range, checked here before any work is done
            raise ConfigError(option, f"speeds must be at most {MAX_SPEED:g} m/s, got {part!r}")
        out.append(v)
    if len(set(out)) != len(out):
        raise ConfigError(option, f"repeated speed in {text!r}")
    if len(out) > MAX_SPEEDS:  # each speed is a gait solve and a pattern design
        raise ConfigError(option, f"{len(out)} speeds: at most {MAX_SPEEDS}")
    return out


def run(args: argparse.Namespace) -> int:
    check_count(args.repeats, "--repeats", 1, 1000)
    config = load_config(args.config, args.set)
    speeds = None
    if args.speed is not None:
        speeds = parse_speeds(args.speed, "--speed")
        if len(speeds) != 1:
            raise ConfigError("--speed", "one speed (use --speeds for a list)")
    elif args.speeds is not None:
        speeds = parse_speeds(args.speeds)
    from slipgait.jobs.compare import run_compare_job

    rec = run_compare_job(
        config,
        Path(args.out),
        gait_path=args.gait,
        speeds=speeds,
        foot_length=args.foot_length,
        force_floor=args.force_floor,
        cop_travel=args.cop_travel,
        repeats=args.repeats,
        figures=not args.no_figures,
    )
    if speeds is not None:
        for e in rec["entries"]:
            verdicts = ", ".join(f"{k}: {v}" for k, v in e["summary"]["verdicts"].items())
            print(f"{e['speed_m_s']:g} m/s: {verdicts}")
        print(f"compare complete: wrote {args.out}")
        return 0
    m, k = rec["methods"]["meghdari"], rec["methods"]["kajita"]
    print(
        f"compare complete: {m['forward_speed_m_s']:.4g} / {k['forward_speed_m_s']:.4g} m/s, "
        f"peak |tau| knee/hip {m['peak_abs_torque_knee_hip_Nm']:.3g} / "
        f"{k['peak_abs_torque_knee_hip_Nm']:.3g} N m, peak |tau_ankle| "
        f"{k['torques']['ankle']['peak_abs_Nm']:.2g} N m (Kajita) (SLIP method / Kajita); "
        f"wrote {args.out}"
    )
    for claim in rec["claims"]:
        print(f"  {claim['verdict']}: {claim['key']}")
    return 0
