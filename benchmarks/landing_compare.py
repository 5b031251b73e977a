"""The paper's at-rest touchdown against the planned transversal one, measured (issue 12, item 2).

Usage::

    python benchmarks/landing_compare.py [--json FILE]

At the default gait and at 1.0 m/s (the gait library's), two loops with the same LQR design
(``analysis.stabilize.design_feedback``, ``[control]`` defaults):

* ``at rest``: the paper's flight plan (the cubics end at the touchdown target at the
  ballistic flight time, the foot at rest: a grazing contact, found by the event), with the
  at-rest loop's inputs (``AT_REST_INPUTS``: touchdown posture and rates, flight time, k/m,
  preload; a planned landing at 0 m/s instead re-solves the rates and the flight time every
  hop and leaves a family of fixed points, a unit multiplier no feedback of the other inputs
  moves);
* ``transversal``: the default planned landing, ``ControlOptions().landing_speed`` m/s straight
  down, absorbed by the plastic impact.

For each: the open- and closed-loop multipliers of the linearized plan-end map; the kinetic
energy the impact takes per hop at the loop's fixed point (J); the event-based simulation's
deviation after one hop from +-1e-4 rad/s perturbations of each touchdown rate, over the
perturbation (the linear map's gain would be the same for both signs); and the runs of
``benchmarks/sustained.py`` in small: 200 hops of touchdown noise 1e-3 rad, 1e-2 rad/s
(seed 1) and the six +-10 % touchdown-rate perturbations (30 hops each).

The README's "Sustained hopping" comparison comes from this script's JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
from sustained import LABELS, rate_perturbations, run_loop  # this folder's script

from slipgait.analysis.library import find_gait
from slipgait.analysis.periodic import find_periodic_gait
from slipgait.analysis.stabilize import ControlOptions, controlled, design_feedback
from slipgait.errors import SimulationFailure
from slipgait.io.config import default_config
from slipgait.simulation.hop import Disturbances


def measure(loop, fb) -> dict:
    out = {
        "landing_speed_m_s": loop.landing_speed,
        "impact_energy_loss_J": loop.impact_energy_loss_J,
        "open_loop_multipliers_abs": np.abs(fb.open_loop).tolist(),
        "closed_loop_multipliers_abs": np.abs(fb.closed_loop).tolist(),
    }
    gain = {}
    for j in (3, 4, 5):
        for sign in (1, -1):
            x = loop.nominal.copy()
            x[j] += sign * 1e-4
            devs, failure, _ = run_loop(loop, fb, x, 2)
            key = f"{LABELS[j]}{'+' if sign > 0 else '-'}"
            gain[key] = devs[1] / 1e-4 if failure is None and len(devs) > 1 else failure.kind
    out["one_hop_gain_of_1e-4"] = gain
    devs, failure, _ = run_loop(loop, fb, loop.nominal, 200, Disturbances(1e-3, 1e-2, seed=1))
    out["noise_run_200"] = {
        "completed": len(devs),
        "failure": None if failure is None else failure.kind,
        "max_deviation": float(max(devs)) if devs else None,
    }
    out["rate_perturbations"] = rate_perturbations(loop, fb)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    gaits = [
        ("default gait", find_periodic_gait(default_config().problem)),
        ("1.0 m/s", find_gait(speed=1.0)),
    ]
    record = {
        "date_utc": datetime.now(UTC).strftime("%Y-%m-%d %H:%M"),
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
        "gaits": {},
    }
    for label, gait in gaits:
        rows = {}
        for name, landing in (("at rest", None), ("transversal", ControlOptions().landing_speed)):
            try:
                loop = controlled(gait, landing)
                rows[name] = measure(loop, design_feedback(loop))
            except SimulationFailure as exc:
                rows[name] = {"failure": str(exc)}
            print(label, name, json.dumps(rows[name], indent=1), flush=True)
        record["gaits"][label] = rows
    if args.json:
        Path(args.json).write_text(json.dumps(record, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
