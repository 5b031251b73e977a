"""How the landing window's bars depend on its setting: a grid of ``[control]`` options, each
at the default gait, 0.5 m/s and 1.0 m/s.

Usage::

    python benchmarks/window_sweep.py [--json FILE]

For every combination of ``landing_window`` (4, 5, 6 mm), ``landing_speed`` (0.35, 0.4,
0.45 m/s) and ``far_rho`` (1000, 3000, 10000), with ``surprise_time = 0.002`` and
``window_free_thigh = true`` (:data:`sustained.LANDING_WINDOW`'s other options), at each gait:
whether the loop exists (:func:`slipgait.analysis.stabilize.stabilizing_feedback` at the
configured landing speed: a loop found at a fallback speed counts as none), its largest
closed-loop multiplier, the blind +-5 mm steps at hop 3 and the +-10 % touchdown-rate
perturbations of ``sustained.py`` (30 hops each; recovered: 30 hops and a final deviation
below 1e-3).  ``sustained.LANDING_WINDOW`` is
the setting chosen from this grid; the README's "Sustained hopping" cites the counts.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import platform
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
from sustained import LANDING_WINDOW, outcome, rate_perturbations, run_loop

from slipgait.analysis.library import find_gait
from slipgait.analysis.periodic import GaitSolveFailure, find_periodic_gait
from slipgait.analysis.stabilize import ControlOptions, stabilizing_feedback
from slipgait.errors import SimulationFailure
from slipgait.io.config import default_config
from slipgait.simulation.hop import Disturbances

GRID = {
    "landing_window": (0.004, 0.005, 0.006),
    "landing_speed": (0.35, 0.4, 0.45),
    "far_rho": (1000.0, 3000.0, 10000.0),
}
"""The options varied (m, m/s, 1); the others are :data:`sustained.LANDING_WINDOW`'s."""


def recovered(out: dict) -> bool:
    """sustained.py's bar: 30 hops and a final deviation below 1e-3."""
    return out["completed"] == 30 and out["final_deviation"] < 1e-3


def measure(gait, options: dict) -> dict:
    """One setting at one gait: the loop, the blind steps and the rate perturbations."""
    c = ControlOptions(stabilize=True, **options)
    t = time.perf_counter()
    try:
        loop, fb = stabilizing_feedback(gait, c)
    except (GaitSolveFailure, SimulationFailure) as exc:
        return {"loop": False, "reason": str(exc)[:200], "seconds": time.perf_counter() - t}
    if loop.landing_speed != c.landing_speed:  # a fallback landing speed: not this setting
        reason = f"no loop at {c.landing_speed} m/s (a fallback at {loop.landing_speed} m/s)"
        return {"loop": False, "reason": reason, "seconds": time.perf_counter() - t}
    out = {"loop": True, "closed_loop_max_abs": float(np.max(np.abs(fb.closed_loop)))}
    for h in (0.005, -0.005):
        devs, failure, _ = run_loop(loop, fb, loop.nominal, 30, Disturbances(steps={3: h}))
        out[f"blind {h * 1000:+.0f} mm"] = outcome(devs, failure)
    out["rates"] = rate_perturbations(loop, fb)
    out["steps_recovered"] = sum(recovered(out[k]) for k in ("blind +5 mm", "blind -5 mm"))
    out["rates_recovered"] = sum(recovered(v) for v in out["rates"].values())
    out["seconds"] = time.perf_counter() - t
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    gaits = {
        "default gait": find_periodic_gait(default_config().problem),
        "0.5 m/s": find_gait(speed=0.5),
        "1.0 m/s": find_gait(speed=1.0),
    }
    rows = []
    for combo in itertools.product(*GRID.values()):
        options = {**LANDING_WINDOW, **dict(zip(GRID, combo, strict=True))}
        row = {"options": options, "gaits": {k: measure(g, options) for k, g in gaits.items()}}
        row["all_bars"] = all(
            r["loop"] and r["steps_recovered"] == 2 and r["rates_recovered"] == 6
            for r in row["gaits"].values()
        )
        cells = [
            f"{k}: " + (f"steps {r['steps_recovered']}/2 rates {r['rates_recovered']}/6"
                        if r["loop"] else "no loop")
            for k, r in row["gaits"].items()
        ]  # fmt: skip
        print(f"{combo}  " + "; ".join(cells) + ("  ALL" if row["all_bars"] else ""), flush=True)
        rows.append(row)
    found = [r for r in rows if all(g["loop"] for g in r["gaits"].values())]
    summary = {
        "settings": len(rows),
        "with_a_loop_at_every_gait": len(found),
        "blind_steps_recovered_at_every_gait": sum(
            all(g["steps_recovered"] == 2 for g in r["gaits"].values()) for r in found
        ),
        "every_bar_at_every_gait": sum(r["all_bars"] for r in rows),
        "chosen": {k: LANDING_WINDOW[k] for k in GRID},
        "chosen_meets_every_bar": any(
            r["all_bars"] and all(r["options"][k] == LANDING_WINDOW[k] for k in GRID) for r in rows
        ),
    }
    print(json.dumps(summary, indent=1))
    record = {
        "date_utc": datetime.now(UTC).strftime("%Y-%m-%d %H:%M"),
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
        "script": "benchmarks/window_sweep.py",
        "fixed_options": {k: v for k, v in LANDING_WINDOW.items() if k not in GRID},
        "grid": GRID,
        "summary": summary,
        "rows": rows,
    }
    if args.json:
        Path(args.json).write_text(json.dumps(record, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
