"""``slipgait slip``: the SLIP template on its own (fixed points, stability maps).

``slipgait slip fixed-point``: every fixed point of the apex-height return map at the energy of
a given apex state, with its eigenvalue and stability.  ``slipgait slip map``: self-stability
over (attack angle x stiffness) and/or (attack angle x speed), as CSV files and a figure.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from slipgait.cli.common import add_config_options
from slipgait.errors import ConfigError

ANGLE_HELP = (
    "angle of attack in degrees, measured from the ground (horizontal) as in the SLIP running "
    "literature: 90 is a vertical leg, below 90 puts the foot ahead of the mass (68: human-like "
    "running)"
)
ANGLE_NOTE = "The attack angle is an " + ANGLE_HELP + "."


MAX_GRID = 10_000
"""Apex heights of the fixed-point bracketing grid, at most (default 120)."""
MAX_AXIS = 10_000
"""Values along one axis of a map, at most."""
MAX_CELLS = 1_000_000
"""Cells of one map, at most (each keeps its fixed points: memory grows with them; 2.5e7 cells
took 7 GB)."""
MAX_MAP_WORK = 1e9
"""Apex-map evaluations of one map (cells x grid), at most: a 50 x 50 map with the default grid
(3e5 evaluations) takes 0.11 s here, so 1e9 is several minutes; the default maps need 1e5."""


def _add_slip_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--mass", type=float, default=80.0, help="body mass, kg (default 80)")
    p.add_argument(
        "--rest-length", type=float, default=1.0, help="leg rest length l0, m (default 1.0)"
    )
    p.add_argument("--gravity", type=float, default=9.81, help="m/s^2 (default 9.81)")
    p.add_argument(
        "--retraction-rate-deg-s",
        type=float,
        default=0.0,
        help="swing-leg retraction: the leg rotates backward (steeper) at this rate, deg/s, "
        "from the apex on; the attack angle is then the angle at the apex (default 0: fixed "
        "angle of attack)",
    )
    p.add_argument(
        "--grid",
        type=int,
        default=120,
        help="apex heights of the fixed-point bracketing grid (default 120)",
    )
    p.add_argument(
        "--engine",
        choices=("fast", "reference"),
        default=None,
        help="stance integrator: fast (compiled Dormand-Prince 5(4), the default) or reference "
        "(scipy's DOP853, some 40-60 times slower; benchmarks/bench_slip.py)",
    )
    p.add_argument(
        "--rtol",
        type=float,
        default=None,
        help="relative tolerance of the stance integrator (default 1e-11 fast, 1e-12 reference)",
    )
    p.add_argument(
        "--atol",
        type=float,
        default=None,
        help="absolute tolerance of the stance integrator, in m, rad, m/s, rad/s of "
        "(r, phi, r', phi') (default 1e-12)",
    )
    p.add_argument("--json", action="store_true", help="print the result as JSON on stdout")
    add_config_options(p)  # its [slip_toolkit] section: engine, tolerances, step limits


def register(sub) -> None:
    p = sub.add_parser(
        "slip",
        help="the SLIP template alone: periodic running gaits, their stability, maps",
        description="Spring-loaded inverted pendulum running and hopping: fixed points of the "
        "apex return map and self-stability maps.",
    )
    ssub = p.add_subparsers(dest="slip_command", required=True, metavar="SUBCOMMAND")

    fp = ssub.add_parser(
        "fixed-point",
        help="every periodic gait at the energy of an apex state",
        description="Take the total energy from the apex state (--apex-height, --apex-speed) "
        "and print every fixed point of the apex-height return map at that energy, with its "
        "eigenvalue P'(y*) and whether it is self-stable (|P'| < 1). " + ANGLE_NOTE,
    )
    fp.add_argument("--stiffness", type=float, default=20000.0, help="leg stiffness k, N/m")
    fp.add_argument("--attack-angle-deg", type=float, default=68.0, help=ANGLE_HELP)
    fp.add_argument(
        "--apex-height", type=float, default=1.0, help="apex height that fixes the energy, m"
    )
    fp.add_argument(
        "--apex-speed",
        type=float,
        default=5.0,
        help="apex forward speed that fixes the energy, m/s",
    )
    _add_slip_options(fp)
    fp.set_defaults(func=run_fixed_point)

    mp = ssub.add_parser(
        "map",
        help="self-stability maps over attack angle x stiffness / speed (CSV and figure)",
        description="For every cell, all fixed points of the apex-height map at the energy of "
        "an apex at --reference-height with the cell's speed, and whether one is self-stable. "
        "Writes stability_<over>.csv, stability_map.png and summary.json into --out. " + ANGLE_NOTE,
    )
    mp.add_argument(
        "--over",
        choices=("stiffness", "speed", "both"),
        default="both",
        help="second axis of the map (default both)",
    )
    mp.add_argument(
        "--attack-angles-deg",
        nargs=3,
        type=float,
        metavar=("MIN", "MAX", "N"),
        default=(60.0, 80.0, 41),
        help="attack angles, deg from the ground (default 60 80 41)",
    )
    mp.add_argument(
        "--stiffness-range",
        nargs=3,
        type=float,
        metavar=("MIN", "MAX", "N"),
        default=(5000.0, 50000.0, 19),
        help="stiffnesses of the stiffness map, N/m (default 5000 50000 19)",
    )
    mp.add_argument(
        "--speed-range",
        nargs=3,
        type=float,
        metavar=("MIN", "MAX", "N"),
        default=(2.5, 8.0, 12),
        help="speeds of the speed map, m/s at the reference height (default 2.5 8 12)",
    )
    mp.add_argument(
        "--speed", type=float, default=5.0, help="speed of the stiffness map, m/s (default 5)"
    )
    mp.add_argument(
        "--stiffness", type=float, default=20000.0, help="stiffness of the speed map, N/m"
    )
    mp.add_argument(
        "--reference-height",
        type=float,
        default=None,
        help="apex height y0 at which the speed fixes the energy E = m g y0 + m v^2/2, m "
        "(default: the rest length)",
    )
    from slipgait.cluster import add_cluster_arguments

    add_cluster_arguments(mp, "processes (default: all cores; 1 = serial)")
    mp.add_argument("--out", default="results/slip_map", help="output directory")
    mp.add_argument("--no-figure", action="store_true", help="skip the PNG")
    mp.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_slip_options(mp)
    mp.set_defaults(func=run_map)


def _positive(name: str, value: float) -> float:
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(name, f"must be a positive finite number, got {value!r}")
    return value


def _non_negative(name: str, value: float) -> float:
    if not (math.isfinite(value) and value >= 0):
        raise ConfigError(name, f"must be a finite number >= 0, got {value!r}")
    return value


def _angle(name: str, value: float) -> float:
    if not (math.isfinite(value) and 0 < value < 180):
        raise ConfigError(name, f"must be in (0, 180) deg from the ground, got {value!r}")
    return value


def _common(args: argparse.Namespace) -> None:
    _positive("--mass", args.mass)
    _positive("--rest-length", args.rest_length)
    _positive("--gravity", args.gravity)
    if not math.isfinite(args.retraction_rate_deg_s):
        raise ConfigError("--retraction-rate-deg-s", "must be finite")
    if not 3 <= args.grid <= MAX_GRID:
        raise ConfigError("--grid", f"must be an integer within [3, {MAX_GRID}], got {args.grid}")


def _toolkit_options(args: argparse.Namespace):
    """SlipToolkitOptions: the configuration's [slip_toolkit] (--config, --set), with
    --engine, --rtol, --atol on top (errors name the flag)."""
    from dataclasses import replace

    from slipgait.io.config import load_config

    base = load_config(args.config, args.set).slip_toolkit
    over = {k: getattr(args, k) for k in ("engine", "rtol", "atol") if getattr(args, k) is not None}
    try:
        return replace(base, **over)
    except ConfigError as exc:
        raise ConfigError("--" + exc.field.split(".")[-1], exc.reason) from None


def _policy(args: argparse.Namespace):
    from slipgait.slip.policies import FixedAngle, SwingRetraction

    if args.retraction_rate_deg_s == 0.0:
        return FixedAngle.from_degrees(args.attack_angle_deg)
    return SwingRetraction.from_degrees(args.attack_angle_deg, args.retraction_rate_deg_s)


def run_fixed_point(args: argparse.Namespace) -> int:
    _common(args)
    _positive("--stiffness", args.stiffness)
    _angle("--attack-angle-deg", args.attack_angle_deg)
    _positive("--apex-height", args.apex_height)
    _non_negative("--apex-speed", args.apex_speed)
    options = _toolkit_options(args)

    from slipgait.slip.apex import apex_energy, dimensionless, fixed_points
    from slipgait.slip.model import LinearSpring, Slip

    slip = Slip(args.mass, LinearSpring(args.stiffness, args.rest_length), args.gravity)
    energy = apex_energy(slip, args.apex_height, args.apex_speed)
    search = fixed_points(slip, _policy(args), energy, n_grid=args.grid, options=options)
    found = [fp.to_dict() for fp in search.fixed_points]
    if args.json:
        json.dump(found, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0
    d = dimensionless(slip, energy)
    print(
        f"energy {energy:.6g} J (E/(m g l0) = {d.energy:.4g}), k l0/(m g) = {d.stiffness:.4g}; "
        f"{len(found)} fixed point(s) of the apex-height map:"
    )
    for fp in search.fixed_points:
        lam = complex(fp.eigenvalues[0])
        print(
            f"  apex height {fp.apex_height:.6f} m, speed {fp.apex_speed:.6f} m/s, "
            f"P' = {lam.real:.6g}: {'stable' if fp.stable else 'unstable'}"
        )
    if not found:
        counts = search.failure_counts()
        if counts:
            print("  (the step fails at: " + ", ".join(f"{k} {v}" for k, v in counts.items()) + ")")
    return 0


def _axis(name: str, spec, *, positive: bool) -> list[float]:
    import numpy as np

    lo, hi, n = spec
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise ConfigError(name, f"MIN and MAX must be finite with MIN <= MAX, got {lo} {hi}")
    if n != int(n) or not 1 <= n <= MAX_AXIS:
        raise ConfigError(name, f"N must be a whole number within [1, {MAX_AXIS}], got {n}")
    if (positive and lo <= 0) or lo < 0:
        raise ConfigError(name, f"must be {'positive' if positive else '>= 0'}, got MIN = {lo}")
    return list(np.linspace(lo, hi, int(n)))


def run_map(args: argparse.Namespace) -> int:
    from slipgait.cli.common import check_workers

    check_workers(args)  # --workers 1000000: before the maps start
    _common(args)
    angles = _axis("--attack-angles-deg", args.attack_angles_deg, positive=True)
    if angles[-1] >= 180:
        raise ConfigError("--attack-angles-deg", "must lie in (0, 180) deg from the ground")
    _positive("--stiffness", args.stiffness)
    _non_negative("--speed", args.speed)
    if args.reference_height is not None:
        _positive("--reference-height", args.reference_height)
    options = _toolkit_options(args)
    overs = ["stiffness", "speed"] if args.over == "both" else [args.over]
    axes = {}
    if "stiffness" in overs:
        axes["stiffness"] = _axis("--stiffness-range", args.stiffness_range, positive=True)
    if "speed" in overs:
        axes["speed"] = _axis("--speed-range", args.speed_range, positive=False)

    for over in overs:
        cells = len(angles) * len(axes[over])
        field = "--attack-angles-deg" if len(angles) > len(axes[over]) else f"--{over}-range"
        if cells > MAX_CELLS:
            raise ConfigError(
                field, f"the {over} map would have {cells:.3g} cells, at most {MAX_CELLS:.0e}"
            )
        work = cells * args.grid
        if work > MAX_MAP_WORK:
            raise ConfigError(
                field,
                f"the {over} map would take {len(angles)} x {len(axes[over])} cells x {args.grid} "
                f"grid points = {work:.3g} apex-map evaluations, at most {MAX_MAP_WORK:.0e} "
                "(minutes here): use fewer cells or a coarser --grid",
            )

    from concurrent.futures import ThreadPoolExecutor

    from slipgait.cluster import executor_from_args
    from slipgait.io.output import atomic_directory, claim_output_directory
    from slipgait.slip.maps import stability_map
    from slipgait.slip.running import warm_up

    out = claim_output_directory(args.out)
    warm_up()
    maps = []
    with executor_from_args(args) as pool, pool or ThreadPoolExecutor(1) as executor:
        for over in overs:
            maps.append(
                stability_map(
                    over,
                    angles,
                    axes[over],
                    mass=args.mass,
                    rest_length=args.rest_length,
                    gravity=args.gravity,
                    speed=args.speed,
                    stiffness=args.stiffness,
                    reference_height=args.reference_height,
                    retraction_rate_deg_s=args.retraction_rate_deg_s,
                    n_grid=args.grid,
                    options=options,
                    executor=executor,
                    progress=not args.no_progress,
                )
            )
    files = {f"csv_{smap.over}": f"stability_{smap.over}.csv" for smap in maps}
    if not args.no_figure:
        files["figure"] = "stability_map.png"
    files["summary"] = "summary.json"
    files = {k: str(out / v) for k, v in files.items()}
    summary = {"files": files, "maps": [m.summary() for m in maps]}
    with atomic_directory(out, {"command": "slip map"}) as tmp:
        for smap in maps:
            smap.to_csv(tmp / f"stability_{smap.over}.csv")
        if not args.no_figure:
            from slipgait.viz.slip_maps import plot_stability_maps

            plot_stability_maps(maps, tmp / "stability_map.png")
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if args.json:
        json.dump(summary, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0
    for smap in maps:
        s = smap.summary()
        unit = "N/m" if smap.over == "stiffness" else "m/s"
        print(f"{smap.over} map: {s['cells']} cells, {s['counts']}")
        for row in s["stable_ranges"]:
            rng = row["stable_attack_angles_deg"]
            text = f"{rng[0]:.2f}-{rng[1]:.2f} deg" if rng else "none"
            print(f"  {smap.over} {row['value']:.6g} {unit}: stable attack angles {text}")
    print("wrote " + ", ".join(files.values()))
    return 0
