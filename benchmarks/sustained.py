"""Sustained hopping, measured: closed-loop multipliers against measured decay, long noisy runs,
large perturbations, ground steps, a speed schedule, basins; open loop against closed loop.

Usage::

    python benchmarks/sustained.py [--quick] [--landing-window] [--json FILE] [--figure PNG]

At the default gait, 0.5 m/s and 1.0 m/s (the gait library's), with the planned landing and the
LQR feedback of ``slipgait hop --stabilize`` (``[control]`` defaults):

* the closed loop's multipliers (linearized map) and the decay per hop measured in simulation
  from +-1e-3 rad/s perturbations of each touchdown rate (the geometric mean of the deviation
  ratios over hops 2..6: later hops reach the floor of the loop's fixed point, solved to 1e-9);
* 1,000 hops with touchdown noise 1e-3 rad and 1e-2 rad/s (seed 1): hops completed, the largest
  deviation, the time per hop (this machine; with the per-hop records of hops.csv);
* the physics checks of every hop of that run (``hop_record``: tracking of the SLIP, ground
  force against the SLIP's leg force, angular momentum about the CoM): their largest;
* +-10 % of each touchdown rate, and +-5 / +-10 mm ground steps at hop 3, blind and known to
  the planned landing: hops completed of 30, the failure, the final deviation (recovered: 30
  hops and a final deviation below 1e-3); for a step also how its touchdown came (ms before
  or after the plan's end, the foot's velocity, the impact) and the deviation it caused;
* the default gait's speed with more swing clearance (``find_gait(request=GaitRequest(speed,
  clearance=0.012))``): the steps again;
* the largest perturbation of each entry recovered, both signs, closed loop and open loop;
* a 2-D slice (dtheta1 x dtheta3) of the basin at 0.5 m/s, closed vs open loop (figure);
* the speed schedule 0.2:20, 1.0:40, 0.2:20 (``slipgait hop --speed-schedule``'s gains
  scheduled over the gait library, ramp ``jobs.hop.RAMP_RATE``): hops completed, the failure,
  the largest speed reached, the largest deviation.

The README's "Sustained hopping" numbers come from this script (its JSON output).
``--landing-window`` runs the same with :data:`LANDING_WINDOW`'s ``[control]`` options (the
landing window, a 0.4 m/s landing, the nominal stance after a surprising touchdown, the
target thigh solved with the fixed point) instead of the defaults, at every gait and in the
speed schedule.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from slipgait.analysis.basin import largest_recovered, slice_2d
from slipgait.analysis.gaits import GaitRequest, gait_metrics_of
from slipgait.analysis.library import find_gait
from slipgait.analysis.periodic import GaitSolveFailure, find_periodic_gait
from slipgait.analysis.stabilize import ControlOptions
from slipgait.hybrid.problem import TouchdownState
from slipgait.io.config import default_config
from slipgait.jobs.hop import RAMP_RATE, feedback_for, parse_schedule, scheduled_feedback
from slipgait.simulation.hop import Disturbances, simulate_hops_until_failure

LABELS = ("theta1", "theta2", "theta3", "dtheta1", "dtheta2", "dtheta3")

LANDING_WINDOW = {
    "landing_window": 0.004,
    "landing_speed": 0.4,
    "surprise_time": 0.002,
    "far_rho": 3000.0,
    "window_free_thigh": True,
}
"""``[control]`` options of the landing-window loop, one setting for every gait (chosen
2026-12-15 from ``benchmarks/window_sweep.py``'s grid, docs/window_sweep.json: the one of
its settings that recovered the blind +-5 mm steps and all six +-10 % rate perturbations at
the default gait, 0.5 and 1.0 m/s)."""
CONTROL = ControlOptions()
"""The loop's options (``--landing-window`` replaces them)."""


CHECKS = (
    "max_tracking_error_m",
    "max_tracking_error_rad",
    "max_grf_error_N",
    "angular_momentum_drift",
)
"""The physics checks of every hop (``simulation.hop.hop_record``), their largest over a run."""


def run_loop(loop, fb, x0, hops, dist=None, checks=None, watch=None):
    """Deviation per hop, the failure, the wall time; ``checks``: a dict that receives the
    largest of each of :data:`CHECKS` over the run's hops; ``watch``: a dict hop -> dict that
    receives that hop's touchdown (:func:`touchdown_of`)."""
    devs = []

    def on_hop(k, h, r):
        devs.append(r["deviation"])
        if checks is not None:
            for c in CHECKS:
                checks[c] = max(checks.get(c, 0.0), float(r[c]))
        if watch is not None and k in watch:
            watch[k].update(touchdown_of(h, fb.nominal))

    problem = replace(loop.gait.problem, flight_time=None, touchdown=TouchdownState.from_vector(x0))
    t = time.perf_counter()
    _, failure = simulate_hops_until_failure(
        problem, hops, feedback=fb, disturbances=dist, on_hop=on_hop, keep=lambda k: False
    )
    return devs, failure, time.perf_counter() - t


def touchdown_of(hop, nominal) -> dict:
    """How a hop's foot met the ground: the touchdown's time minus the plan's end (ms; < 0: the
    foot met the ground before its plan ended), the foot's velocity then (m/s), the impact's
    impulse (N s), the touchdown posture's difference from the loop's ``nominal`` (rad) and the
    deviation of the touchdown state after the impact (2-norm, rad and rad/s)."""
    td = hop.next_touchdown
    x = np.concatenate((td["theta"], td["dtheta_after_impact"]))
    return {
        "touchdown_minus_plan_ms": 1e3 * hop.residual["touchdown_time_minus_plan_s"],
        "foot_velocity_m_s": [float(v) for v in td["foot_velocity"]],
        "impact_impulse_Ns": float(np.linalg.norm(td.get("impact_impulse", (0.0, 0.0)))),
        "posture_error_rad": (x[:3] - nominal[:3]).tolist(),
        "deviation": float(np.linalg.norm(x - nominal)),
    }


def ground_steps(loop, fb) -> dict:
    """Steps of +-5 and +-10 mm at hop 3, met blind (the landing planned for the takeoff
    ground) and known to the planned landing (``Disturbances.known_steps``): :func:`outcome`,
    with the step's touchdown (:func:`touchdown_of` of hop 3; None where the foot tripped)."""
    steps = {}
    for known in (False, True):
        for h in (0.005, -0.005, 0.01, -0.01):
            dist = Disturbances(steps={3: h}, known_steps=known)
            watch = {3: {}}
            devs, failure, _ = run_loop(loop, fb, loop.nominal, 30, dist, watch=watch)
            out = outcome(devs, failure)
            out["step_touchdown"] = watch[3] or None
            steps[f"{h * 1000:+.0f} mm{' known' if known else ''}"] = out
    return steps


def outcome(devs, failure) -> dict:
    """What a perturbed run came to: hops completed, the failure, the final deviation."""
    return {
        "completed": len(devs),
        "failure": None if failure is None else failure.kind,
        "failure_hop": None if failure is None else failure.hop,
        "final_deviation": float(devs[-1]) if devs else None,
    }


def rate_perturbations(loop, fb) -> dict:
    """+-10 % of each touchdown rate, 30 hops each: :func:`outcome` of each run."""
    runs = {}
    for j in (3, 4, 5):
        for sign in (1, -1):
            x = loop.nominal.copy()
            x[j] *= 1 + 0.1 * sign
            devs, failure, _ = run_loop(loop, fb, x, 30)
            runs[f"{LABELS[j]} {'+' if sign > 0 else '-'}10%"] = outcome(devs, failure)
    return runs


def measure_clearance_gait(gait, clearance: float = 0.012) -> dict:
    """The +-5 mm steps on a gait of the default gait's speed with more swing clearance."""
    speed = float(gait.metrics["speed"])
    g = find_gait(request=GaitRequest(speed=speed, clearance=clearance))
    try:
        loop, fb = feedback_for(g, CONTROL)
    except GaitSolveFailure as exc:  # no loop with these options (the landing window's)
        return {
            "speed_m_s": float(g.metrics["speed"]),
            "clearance_required_m": clearance,
            "loop": False,
            "failure": str(exc),
        }
    return {
        "speed_m_s": float(g.metrics["speed"]),
        "clearance_required_m": clearance,
        "mid_clearance_m": float(g.metrics["mid_clearance"]),
        "closed_loop_multipliers_abs": np.abs(fb.closed_loop).tolist(),
        "ground_steps": ground_steps(loop, fb),
    }


def measure_schedule(text: str = "0.2:20,1.0:40,0.2:20") -> dict:
    """The speed schedule as ``slipgait hop --speed-schedule`` runs it (with :data:`CONTROL`)."""
    schedule = parse_schedule(text)
    config = default_config()
    config = replace(config, request=replace(config.request, speed=schedule[0][0]), control=CONTROL)
    gait = find_gait(base=config.problem, request=config.request)
    loop, fb = feedback_for(gait, config.control)
    at = scheduled_feedback(config, schedule, loop, fb)
    records = []
    problem = replace(
        gait.problem, flight_time=None, touchdown=TouchdownState.from_vector(loop.nominal)
    )
    t = time.perf_counter()
    _, failure = simulate_hops_until_failure(
        problem, len(at.speeds), feedback=at, on_hop=lambda k, h, r: records.append(r),
        keep=lambda k: False,
    )  # fmt: skip
    speeds = [r["speed_m_s"] for r in records]
    return {
        "schedule": text,
        "ramp_m_s_per_hop": RAMP_RATE,
        "hops": len(at.speeds),
        "completed": len(records),
        "failure": None if failure is None else str(failure),
        "largest_scheduled_speed_m_s": float(np.max(at.speeds)),
        "largest_speed_reached_m_s": float(max(speeds)) if speeds else None,
        "speed_per_hop_m_s": speeds,
        "scheduled_speed_per_hop_m_s": at.speeds.tolist(),
        "max_deviation": float(max(r["deviation"] for r in records)) if records else None,
        "seconds": time.perf_counter() - t,
    }


def measure_gait(label, gait, quick: bool) -> dict:
    loop, fb = feedback_for(gait, CONTROL)
    out = {
        "label": label,
        "speed_m_s": float(gait.metrics["speed"]) if gait.metrics else None,
        "landing_speed_m_s": loop.landing_speed,
        "impact_energy_loss_J": loop.impact_energy_loss_J,
        "open_loop_multipliers_abs": np.abs(fb.open_loop).tolist(),
        "closed_loop_multipliers_abs": np.abs(fb.closed_loop).tolist(),
    }
    decay = {}
    for j in (3, 4, 5):
        for sign in (1, -1):
            x = loop.nominal.copy()
            x[j] += sign * 1e-3
            devs, failure, _ = run_loop(loop, fb, x, 10)
            d = np.array(devs[2:7])
            rate = float(np.exp(np.mean(np.diff(np.log(d))))) if failure is None else None
            decay[f"{LABELS[j]}{'+' if sign > 0 else '-'}"] = rate
    out["measured_decay_per_hop"] = decay
    n = 200 if quick else 1000
    checks: dict = {}
    devs, failure, dt = run_loop(
        loop, fb, loop.nominal, n, Disturbances(1e-3, 1e-2, seed=1), checks=checks
    )
    out["noise_run"] = {
        "hops": n,
        "completed": len(devs),
        "failure": None if failure is None else failure.kind,
        "max_deviation": float(max(devs)) if devs else None,
        "seconds": dt,
        "seconds_per_hop": dt / max(len(devs), 1),
        "physics_checks_max": checks,
    }
    out["rate_perturbations"] = rate_perturbations(loop, fb)
    out["ground_steps"] = ground_steps(loop, fb)
    if not quick:
        rec = {}
        for j in range(6):
            upper = 0.2 if j < 3 else 3.0
            for sign in (1, -1):
                key = f"{LABELS[j]}{'+' if sign > 0 else '-'}"
                rec[key] = {
                    "closed_loop": largest_recovered(loop, fb, j, sign, upper=upper, iterations=6),
                    "open_loop": largest_recovered(loop, None, j, sign, upper=upper, iterations=6),
                }
        out["largest_recovered"] = rec
    out["_loop"] = (loop, fb)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", default=None)
    ap.add_argument("--figure", default=None)
    ap.add_argument("--landing-window", action="store_true", help="the LANDING_WINDOW options")
    args = ap.parse_args()
    global CONTROL
    if args.landing_window:
        CONTROL = ControlOptions(stabilize=True, **LANDING_WINDOW)
    gaits = [
        ("default gait", find_periodic_gait(default_config().problem)),
        ("0.5 m/s", find_gait(speed=0.5)),
        ("1.0 m/s", find_gait(speed=1.0)),
    ]
    results = []
    for label, gait in gaits:
        if gait.metrics is None:
            gait = replace(gait, metrics=gait_metrics_of(gait.problem))
        r = measure_gait(label, gait, args.quick)
        print(json.dumps({k: v for k, v in r.items() if k != "_loop"}, indent=1), flush=True)
        results.append(r)
    if args.figure:
        loop, fb = results[1]["_loop"]
        n = 7 if args.quick else 13
        ext = (1.5, 1.5)
        a0, a1, done_c, ok_c = slice_2d(loop, fb, (3, 5), ext, n)
        _, _, done_o, ok_o = slice_2d(loop, None, (3, 5), ext, n)
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, 2, figsize=(9, 4), constrained_layout=True)
        for ax, done, title in ((axes[0], done_o, "open loop"), (axes[1], done_c, "closed loop")):
            im = ax.pcolormesh(a0, a1, done.T, shading="nearest", vmin=0, vmax=30, cmap="viridis")
            ax.set_xlabel("perturbation of dtheta1 at touchdown (rad/s)")
            ax.set_ylabel("perturbation of dtheta3 at touchdown (rad/s)")
            ax.set_title(f"{title}: hops completed of 30 (0.5 m/s gait)")
        fig.colorbar(im, ax=axes, label="hops completed")
        fig.savefig(args.figure, dpi=110)
        print(f"wrote {args.figure}")
    for r in results:
        r.pop("_loop")
    default_gait = find_periodic_gait(default_config().problem)
    default_gait = replace(default_gait, metrics=gait_metrics_of(default_gait.problem))
    clearance = measure_clearance_gait(default_gait)
    print(json.dumps({"clearance_gait": clearance}, indent=1), flush=True)
    schedule = measure_schedule()
    print(json.dumps({k: v for k, v in schedule.items() if "per_hop" not in k}, indent=1))
    record = {
        "date_utc": datetime.now(UTC).strftime("%Y-%m-%d %H:%M"),
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
        "quick": args.quick,
        "control": {k: getattr(CONTROL, k) for k in LANDING_WINDOW},
        "gaits": results,
        "default_speed_more_clearance": clearance,
        "speed_schedule": schedule,
    }
    if args.json:
        Path(args.json).write_text(json.dumps(record, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
