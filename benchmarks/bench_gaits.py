"""Fast gaits, measured: the gait library from 0 to 1.5 m/s and gaits on request.

Usage::

    python benchmarks/bench_gaits.py [--workers N] [--extended STOP] [--json FILE]
                                     [--figure PNG] [--rounds R]

* the library (``slipgait gait library --from 0 --to 1.5 --step 0.05``, 31 speeds) built
  from scratch ``--rounds`` times (default 1; median wall time), serially and with
  ``--workers`` processes (default 2): which speeds exist, the fastest gait, what binds there,
  the largest required friction coefficient and peak torques;
* gait requests seeded from the shipped library (:func:`slipgait.analysis.library.find_gait`,
  what ``slipgait hop --speed V`` does): 15 speeds between the library's grid points (and
  three on it), each timed after one warm-up request (the compiled kernels loaded), median
  and max, with the residual and the speed error;
* ``--extended STOP``: the library continued past 1.5 m/s to STOP (0.1 m/s steps), to find
  where the family ends and why.

The README's "Fast gaits" numbers come from this script (its JSON output); ``--figure`` copies
the library's figure (torque, work, cost of transport, stance fraction and multipliers against
speed and Froude number).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from slipgait.analysis.gaits import GaitRequest
from slipgait.analysis.library import find_gait
from slipgait.io.config import default_config
from slipgait.jobs.library import library_speeds, run_library_job

REQUESTS = (0.07, 0.13, 0.22, 0.33, 0.41, 0.48, 0.57, 0.66, 0.74, 0.83, 0.91, 0.98, 1.12,
            1.27, 1.43, 0.5, 1.0, 1.3)  # fmt: skip


def _library(config, speeds, workers, figure: Path | None = None):
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "library"
        t = time.perf_counter()
        summary = run_library_job(
            config, out, speeds, GaitRequest(), workers=workers, figures=figure is not None
        )
        wall = time.perf_counter() - t
        rows = json.loads((out / "library.json").read_text())["rows"]
        if figure is not None:
            shutil.copyfile(out / "figures" / "library.png", figure)
    return wall, summary, rows


def _row_summary(r: dict) -> dict:
    def f(name):
        try:
            return float(r[name])
        except (KeyError, TypeError, ValueError):
            return None

    return {
        "speed_m_s": f("speed_m_s"),
        "status": r["status"],
        "froude": f("froude"),
        "peak_tau_knee_Nm": f("peak_abs_tau_knee_Nm"),
        "peak_tau_hip_Nm": f("peak_abs_tau_hip_Nm"),
        "friction": f("required_friction_coefficient"),
        "min_clearance_m": f("min_clearance_m"),
        "max_multiplier": f("max_abs_multiplier"),
        "binding": r.get("binding"),
        "reason": r.get("reason"),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--extended", type=float, default=None, metavar="STOP")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--figure", type=Path, default=None)
    args = ap.parse_args()
    config = default_config()
    speeds = library_speeds(0.0, 1.5, 0.05)
    out: dict = {
        "date_utc": datetime.now(UTC).strftime("%Y-%m-%d %H:%M"),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, {platform.python_version()}",
    }
    # gait requests first (the shipped library, compiled kernels warm after one request)
    find_gait(speed=0.3)
    times, res, err = [], [], []
    for v in REQUESTS:
        t = time.perf_counter()
        g = find_gait(speed=v)
        times.append(time.perf_counter() - t)
        res.append(g.residual)
        err.append(abs(g.metrics["speed"] - v) / abs(v))
        print(f"request {v:5.2f} m/s: {times[-1]:.3f} s, residual {g.residual:.1e}", flush=True)
    out["requests"] = {
        "speeds_m_s": list(REQUESTS),
        "seconds": times,
        "median_s": statistics.median(times),
        "max_s": max(times),
        "max_residual": max(res),
        "max_relative_speed_error": max(err),
    }
    walls = {"serial": [], f"{args.workers}_workers": []}
    rows = summary = None
    for k in range(args.rounds):
        for key, workers in (("serial", 1), (f"{args.workers}_workers", args.workers)):
            fig = args.figure if (k == 0 and key == "serial") else None
            wall, s, r = _library(config, speeds, workers, fig)
            walls[key].append(wall)
            if rows is None:
                rows, summary = r, s
            print(f"library ({key}): {wall:.1f} s, {len(s['solved'])} solved", flush=True)
    ok = [r for r in rows if r["status"] == "ok"]
    out["library"] = {
        "speeds": len(speeds),
        "solved": len(ok),
        "wall_s_median": {k: statistics.median(v) for k, v in walls.items()},
        "wall_s_rounds": walls,
        "fastest": summary.get("fastest"),
        "failed": summary["failed"],
        "max_friction": max(float(r["required_friction_coefficient"]) for r in ok),
        "max_peak_tau_knee_Nm": max(float(r["peak_abs_tau_knee_Nm"]) for r in ok),
        "max_peak_tau_hip_Nm": max(float(r["peak_abs_tau_hip_Nm"]) for r in ok),
        "max_residual": max(float(r["residual"]) for r in ok),
        "rows": [_row_summary(r) for r in rows],
    }
    if args.extended is not None:
        ext = tuple(np.round(np.arange(0.0, args.extended + 1e-9, 0.1), 10).tolist())
        wall, s, r = _library(config, ext, args.workers)
        out["extended"] = {
            "to_m_s": args.extended,
            "wall_s": wall,
            "solved": s["solved"],
            "fastest": s.get("fastest"),
            "failed": s["failed"],
            "rows": [_row_summary(x) for x in r],
        }
        print(f"extended to {args.extended} m/s: fastest {s.get('fastest')}", flush=True)
    text = json.dumps(out, indent=2)
    if args.json:
        args.json.write_text(text + "\n", encoding="utf-8")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
