"""Tracking gains, measured: how much of a tracking error one stance removes, and its torque.

Usage::

    python benchmarks/tracking_gains.py [--json FILE]

For the paper's gains (Kp = 8, Kd = 6) and critically damped error poles at -lam
(Kp = lam^2, Kd = 2 lam; lam = 20 ... 100 1/s), at the default gait and at 1.0 m/s (the gait
library's), one stance is started with the SLIP off the biped's CoM
(:func:`slipgait.analysis.tracking.tracking_response`) by

* a position error: 1 mm of rho and 0.01 rad of psi;
* a rate error: 0.01 m/s of rho' and 0.1 rad/s of psi';
* a larger position error: 2 mm and 0.02 rad;

and the script reports the fraction of the error left at takeoff (measured, and the closed
form of eq. 24's linear error dynamics over the measured stance time), the peak |tau| of knee
and hip (against the error-free stance's), or the failure.  The README's recommendation
("Sustained hopping", tracking) comes from this output.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
from datetime import UTC, datetime
from pathlib import Path

from slipgait.analysis.library import find_gait
from slipgait.analysis.periodic import find_periodic_gait
from slipgait.analysis.tracking import critically_damped, tracking_response
from slipgait.control.sync import SyncGains
from slipgait.errors import SimulationFailure
from slipgait.io.config import default_config

OFFSETS = {
    "position": (0.001, 0.01, 0.0, 0.0),
    "rate": (0.0, 0.0, 0.01, 0.1),
    "large position": (0.002, 0.02, 0.0, 0.0),
}
POLES = (20.0, 40.0, 60.0, 80.0, 100.0)


def closed_form(gains: SyncGains, t: float, kind: str) -> float:
    """|e(t)| / |e(0)| (position error, e'(0) = 0) or |e(t)| / |e'(0)| (rate error, e(0) = 0)
    of e'' + Kd e' + Kp e = 0 with real poles a, b (a double pole where equal)."""
    kp, kd = gains.kp, gains.kd
    disc = kd * kd - 4 * kp
    if abs(disc) < 1e-9 * kd * kd:  # double pole at -lam
        lam = kd / 2
        return (1 + lam * t) * math.exp(-lam * t) if kind != "rate" else t * math.exp(-lam * t)
    a, b = (-kd + math.sqrt(disc)) / 2, (-kd - math.sqrt(disc)) / 2
    if kind != "rate":
        return abs((b * math.exp(a * t) - a * math.exp(b * t)) / (b - a))
    return abs((math.exp(a * t) - math.exp(b * t)) / (a - b))


def measure(problem, label):
    out = {"gait": label, "rows": []}
    nominal = tracking_response(problem, SyncGains())
    out["nominal_peak_tau_Nm"] = nominal.peak_tau.tolist()
    out["stance_time_s"] = nominal.stance_time
    settings = [("paper (Kp 8, Kd 6)", SyncGains())] + [
        (f"double pole -{lam:g} 1/s", critically_damped(lam)) for lam in POLES
    ]
    for name, gains in settings:
        row = {"setting": name, "kp": gains.kp, "kd": gains.kd}
        for kind, off in OFFSETS.items():
            try:
                r = tracking_response(problem, gains, off)
            except SimulationFailure as exc:
                row[kind] = {"failure": exc.kind}
                continue
            entry = {
                "left_at_takeoff": [float(v) for v in r.remaining] if kind != "rate" else None,
                "final_error": r.final.tolist(),
                "closed_form_left": closed_form(gains, r.stance_time, kind),
                "peak_tau_Nm": r.peak_tau.tolist(),
            }
            if kind == "rate":  # the error starts at 0; what is left, per unit rate error
                entry["final_error_per_rate_error_s"] = [
                    float(abs(r.final[i]) / off[2 + i]) for i in range(2)
                ]
            row[kind] = entry
        out["rows"].append(row)
        print(label, json.dumps(row), flush=True)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    res = {
        "date_utc": datetime.now(UTC).strftime("%Y-%m-%d %H:%M"),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores",
        "offsets": OFFSETS,
        "gaits": [
            measure(find_periodic_gait(default_config().problem).problem, "default gait"),
            measure(find_gait(speed=1.0).problem, "1.0 m/s"),
        ],
    }
    text = json.dumps(res, indent=2)
    if args.json:
        args.json.write_text(text + "\n", encoding="utf-8")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
