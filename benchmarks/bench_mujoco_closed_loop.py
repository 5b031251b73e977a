"""The closed-loop controller in MuJoCo: hops completed, tracking, forces, real-time factor.

    .venv/bin/python benchmarks/bench_mujoco_closed_loop.py [--hops N] [--only NAME,...]
                                                            [--out DIR] [--extended]

Runs ``slipgait validate --engine mujoco --controller closed-loop`` (the job itself,
:func:`slipgait.jobs.validate.run_closed_loop_job`, without figures) for each scenario, with
and without the hop-to-hop stabilizer, and prints one JSON object per run and a summary table:

* ``default``: the periodic gait nearest the configured touchdown state (0.109 m/s);
* ``v0.5``, ``v1.0``: the library gaits at 0.5 and 1.0 m/s (``find_gait``);
* with ``--extended`` also the speed schedule 0.2 -> 1.0 -> 0.2 m/s (a quarter, half and a
  quarter of the hops, or ``--schedule``; ``--ramp-rate`` ramps it slower or faster than
  ``slipgait hop``'s 0.025 m/s per hop), and at the default gait: the +-5 mm terrain,
  friction 0.3, a torque limit of 1.2 N m, sensor noise (1e-3 rad, 1e-2 rad/s), a 1 kHz
  control rate (zero-order hold) with a 1-step delay.

``--momentum-gain K`` and ``--foot-motion frame`` run every scenario with those stance options
of :class:`slipgait.control.hopper.HopperGains` (default: off, the paper's stance);
``--landing-clearance M`` with the planned landing ending M above the ground and a straight
approach at the landing velocity from there (``HopperGains.landing_clearance``);
``--landing straight`` (the default; ``--straight-landing`` says the same) with the loop whose
foot lands straight down after that approach (``run_closed_loop_job(straight_landing=True)``),
``--landing planned`` with ``slipgait hop --stabilize``'s loop (the planned landing);
``--settle-landing`` with the planned landing that ends the foot's acceleration
(``ClosedLoopSettings.settle_landing``);
``--timestep`` sets MuJoCo's step (the control runs at every step).

``--contact`` chooses the contact of every run: MuJoCo's default (the headline), ``firm``
(1 ms) or ``stiff`` (0.1 ms, with a 5e-5 s step).

``--sweep contact``: instead, the default gait with the stabilizer on MuJoCo's default solimp
with contact time constants from 20 ms (MuJoCo's default) down to 0.5 ms: hops completed, how
far the foot sinks, and how much the centroidal angular momentum changes in a stance (the
synchronized stance keeps it in our model).  ``--sweep timestep``: the first three hops of the
default gait without feedback on the default contact at MuJoCo steps of 0.1-1 ms (the control
loop runs at every step): tracking, forces, real-time factor.

The stabilizer is ``slipgait.analysis.stabilize.design_feedback`` of each gait where that
module exists (the job's default); the summary says which was used ("unavailable: ..." when it
does not exist, in which case the stabilized runs are the open loop).  The real-time factor
is simulated time over the wall time of the control loop (MuJoCo and the controller, not the
gait solve); the machine is shared, so compare runs made together.  Each run's output
directory (validation.json, hops.csv) is kept under ``--out``.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import tempfile
import time
from dataclasses import replace
from pathlib import Path


def _scenarios(
    extended: bool,
    hops: int,
    contact: str,
    timestep: float | None = None,
    settle: bool = False,
    schedule: str | None = None,
):
    from slipgait.validation.closed_loop import ClosedLoopSettings
    from slipgait.validation.mjcf import CONTACT_PRESETS, Terrain

    base = ClosedLoopSettings(
        timestep=timestep or (5e-5 if contact == "stiff" else 5e-4),
        contact=CONTACT_PRESETS[contact],
        contact_name=contact,
        settle_landing=settle,
    )
    out = [
        ("default", {"hops": hops}, base),
        ("v0.5", {"hops": hops, "speed": 0.5}, base),
        ("v1.0", {"hops": hops, "speed": 1.0}, base),
    ]
    if extended:
        k = max(hops // 4, 3)
        every = 2 if contact != "stiff" else 20  # 1 kHz
        out += [
            ("schedule", {"schedule": _schedule(schedule, k)}, base),
            ("terrain5mm", {"hops": hops}, replace(base, terrain=Terrain(step_height=0.005))),
            (
                "friction0.3",
                {"hops": hops},
                replace(base, contact=replace(base.contact, friction=0.3)),
            ),
            ("torque1.2Nm", {"hops": hops}, replace(base, torque_limit=1.2)),
            ("noise", {"hops": hops}, replace(base, noise_theta=1e-3, noise_dtheta=1e-2)),
            (
                "1kHz_delay1",
                {"hops": hops},
                replace(base, control_rate=1.0 / (every * base.timestep), delay_steps=1),
            ),
        ]
    return out


def _schedule(text: str | None, k: int) -> list[tuple[float, int]]:
    """``--schedule`` (as ``--speed-schedule`` reads it) or 0.2 -> 1.0 -> 0.2 m/s over k, 2 k
    and k hops."""
    if text is None:
        return [(0.2, k), (1.0, 2 * k), (0.2, k)]
    from slipgait.jobs.validate import parse_speed_schedule

    return parse_speed_schedule(text)


def _mean(values) -> float | None:
    return sum(values) / len(values) if values else None


def _at_top(summary) -> dict | None:
    """MuJoCo's speed (mean, min, max) over the hops whose gait is the run's fastest (a speed
    schedule: the hops at its top speed)."""
    gs, sp = summary["gait_speed_m_s"], summary["speed_m_s"]
    if not gs:
        return None
    top = max(gs)
    at = [v for g, v in zip(gs, sp, strict=True) if g >= top - 1e-9]
    return {"gait_m_s": top, "hops": len(at), "mean": _mean(at), "min": min(at), "max": max(at)}


def _sweep(kind: str, hops: int, root: Path) -> None:
    import csv

    import numpy as np

    from slipgait.io.config import default_config
    from slipgait.jobs.validate import run_closed_loop_job
    from slipgait.validation.closed_loop import ClosedLoopSettings
    from slipgait.validation.mjcf import ContactParameters

    config = default_config()
    if kind == "contact":
        cases = []
        for tc in (0.02, 0.01, 0.005, 0.002, 0.001, 5e-4):
            contact = ContactParameters(solref=(tc, 1.0), solimp=None)
            name = f"solref {tc:g} s, MuJoCo's solimp"
            settings = ClosedLoopSettings(
                timestep=min(5e-4, tc / 2), contact=contact, contact_name=name
            )
            cases.append((f"solref_{tc:g}", settings, True, hops))
    else:
        cases = [
            (f"dt_{dt:g}", ClosedLoopSettings(timestep=dt), False, 3)
            for dt in (1e-4, 2e-4, 5e-4, 1e-3)
        ]
    for name, settings, stab, n in cases:
        s = run_closed_loop_job(
            config, root / name, hops=n, settings=settings, stabilizer=stab, figures=False,
            animation=False,
        )  # fmt: skip
        rows = list(csv.DictReader((root / name / "hops.csv").open()))
        dl = [abs(float(r["angular_momentum_takeoff"]) - float(r["angular_momentum_touchdown"]))
              for r in rows]  # fmt: skip
        fail = s["failure"]
        print(json.dumps({
            "run": name,
            "timestep_s": settings.timestep,
            "contact": s["settings"]["contact"],
            "stabilizer": s["stabilizer"],
            "hops_completed": s["hops_completed"],
            "hops_requested": n,
            "failure": None if fail is None else f"{fail['kind']} in hop {fail['hop']}",
            "foot_sink_max_m": s["foot_sink_max_m"],
            "stance_angular_momentum_change_median": float(np.median(dl)) if dl else None,
            "angular_momentum_touchdown_0": float(rows[0]["angular_momentum_touchdown"])
            if rows else None,
            "touchdown_deviation_max": max(s["touchdown_deviation"], default=None),
            "stance_com_vs_slip_rms_m": s["stance_com_vs_slip_rms_m"],
            "ground_force_vs_slip_rms_relative": s["ground_force_vs_slip_rms_relative"],
            "real_time_factor": s["real_time_factor"],
        }), flush=True)  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hops", type=int, default=200, help="hops per run (default 200)")
    ap.add_argument("--only", help="comma-separated scenario names")
    ap.add_argument("--out", help="keep the runs' directories here (default: a temporary one)")
    ap.add_argument("--extended", action="store_true", help="also the harder scenarios")
    ap.add_argument("--no-open-loop", action="store_true", help="skip the runs without feedback")
    ap.add_argument("--sweep", choices=("contact", "timestep"), help="a sweep instead (above)")
    ap.add_argument(
        "--momentum-gain",
        type=float,
        default=0.0,
        help="HopperGains.momentum_gain, 1/s (the stance's angular momentum regulation; 0: off)",
    )
    ap.add_argument(
        "--timestep",
        type=float,
        help="MuJoCo's step, s (default 5e-4; 5e-5 with --contact stiff); the control runs at "
        "every step",
    )
    ap.add_argument(
        "--settle-landing",
        action="store_true",
        help="ClosedLoopSettings.settle_landing (the foot's acceleration zero at the plan's end)",
    )
    ap.add_argument(
        "--foot-motion",
        choices=("pinned", "frame"),
        default="pinned",
        help="HopperGains.foot_motion (the stance on the foot's measured motion)",
    )
    ap.add_argument(
        "--landing-clearance",
        type=float,
        default=0.0,
        help="HopperGains.landing_clearance, m (the planned landing ends this high and the foot "
        "approaches the ground straight at the landing velocity; 0: off)",
    )
    ap.add_argument(
        "--landing",
        choices=("straight", "planned"),
        default="straight",
        help="straight (default): the loop that lands the foot straight down after a straight "
        "approach (run_closed_loop_job straight_landing; momentum gain and clearance then "
        "default to 1000 1/s and 0.2 mm); planned: slipgait hop --stabilize's loop",
    )
    ap.add_argument("--straight-landing", action="store_true", help="--landing straight")
    ap.add_argument(
        "--schedule",
        help="the schedule scenario's speeds, as --speed-schedule (default: 0.2 -> 1.0 -> 0.2 "
        "m/s over a quarter, half and a quarter of --hops)",
    )
    ap.add_argument(
        "--ramp-rate",
        type=float,
        help="m/s per hop: the speed schedule ramps at this rate instead of slipgait hop's "
        "0.025 (validate --ramp-rate)",
    )
    ap.add_argument(
        "--contact",
        choices=("default", "firm", "stiff"),
        default="default",
        help="MuJoCo's default contact (the headline), firm (1 ms) or stiff (0.1 ms, dt 5e-5 s)",
    )
    args = ap.parse_args()

    from slipgait.control.hopper import HopperGains
    from slipgait.io.config import default_config
    from slipgait.jobs.validate import run_closed_loop_job

    config = default_config()
    gains = HopperGains(
        momentum_gain=args.momentum_gain,
        foot_motion=args.foot_motion,
        landing_clearance=args.landing_clearance,
    )
    root = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="bench_mujoco_"))
    root.mkdir(parents=True, exist_ok=True)
    if args.sweep:
        _sweep(args.sweep, args.hops, root)
        return
    only = set(args.only.split(",")) if args.only else None
    machine = {
        "date": datetime.date.today().isoformat(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
        "load_average": os.getloadavg(),
    }
    rows = []
    if args.ramp_rate is not None and not 0 < args.ramp_rate <= 1:
        ap.error("--ramp-rate: expected a rate in (0, 1] m/s per hop")
    machine["ramp_rate_m_s_per_hop"] = args.ramp_rate
    scenarios = _scenarios(
        args.extended, args.hops, args.contact, args.timestep, args.settle_landing, args.schedule
    )
    for name, kw, settings in scenarios:
        if only is not None and name not in only:
            continue
        for stab in (True, False):
            if not stab and args.no_open_loop:
                continue
            tag = f"{args.contact}_{name}_{'stabilized' if stab else 'open_loop'}"
            t0 = time.perf_counter()
            s = run_closed_loop_job(
                config,
                root / tag,
                settings=settings,
                gains=gains,
                stabilizer=stab,
                figures=False,
                animation=False,
                straight_landing=args.straight_landing or args.landing == "straight",
                **kw,
                **({"ramp_rate": args.ramp_rate} if "schedule" in kw and args.ramp_rate else {}),
            )
            fail = s["failure"]
            row = {
                "run": tag,
                "stabilizer": s["stabilizer"],
                "momentum_gain_1_s": gains.momentum_gain,
                "foot_motion": gains.foot_motion,
                "landing_clearance_m": s["controller_settings"]["landing_clearance_m"],
                "momentum_gain_run_1_s": s["controller_settings"]["momentum_gain_1_s"],
                "impact_model": s["controller_settings"]["impact_model"],
                "landing": s["landing"],
                "contact": s["settings"]["contact"]["preset"],
                "control_rate_hz": s["control_rate_hz"],
                "timestep_s": settings.timestep,
                "settle_landing": settings.settle_landing,
                "hops_requested": s["hops_requested"],
                "hops_completed": s["hops_completed"],
                "failure": None if fail is None else f"{fail['kind']} in hop {fail['hop']}",
                "stance_com_vs_slip_rms_m": s["stance_com_vs_slip_rms_m"],
                "stance_com_vs_slip_max_m": s["stance_com_vs_slip_max_m"],
                "ground_force_vs_slip_rms_relative": s["ground_force_vs_slip_rms_relative"],
                "foot_slip_per_stance_max_m": s["foot_slip_per_stance_m"]["max"],
                "touchdown_time_error_max_s": s["touchdown_time_error_stats_s"]["max"],
                "speed_mean_m_s": _mean(s["speed_m_s"]),
                "speed_at_top_m_s": _at_top(s),
                "peak_abs_tau_knee_Nm": s["peak_abs_tau_knee_Nm"],
                "peak_abs_tau_hip_Nm": s["peak_abs_tau_hip_Nm"],
                "simulated_time_s": s["simulated_time_s"],
                "loop_wall_time_s": s["wall_time_s"],
                "real_time_factor": s["real_time_factor"],
                "job_wall_time_s": time.perf_counter() - t0,
                "dir": str(root / tag),
            }
            rows.append(row)
            print(json.dumps(row), flush=True)
    print(json.dumps({"machine": machine}))
    print()
    cols = ("speed", "CoM RMS", "F RMS", "slip", "RTF")
    print(f"{'run':28s} {'hops':>9s}  {'then':22s} " + " ".join(f"{c:>9s}" for c in cols))
    for r in rows:
        com = r["stance_com_vs_slip_rms_m"]
        rel = r["ground_force_vs_slip_rms_relative"]
        slip = r["foot_slip_per_stance_max_m"]
        speed = r["speed_mean_m_s"]
        print(
            f"{r['run']:28s} {r['hops_completed']:4d}/{r['hops_requested']:<4d}  "
            f"{(r['failure'] or 'no failure'):22s} "
            f"{'' if speed is None else f'{speed:.3f}':>9s} "
            f"{'' if com is None else f'{com * 1e3:.3f} mm':>9s} "
            f"{'' if rel is None else f'{rel * 100:.2f} %':>9s} "
            f"{'' if slip is None else f'{slip * 1e3:.3f} mm':>9s} "
            f"{r['real_time_factor']:9.2f}"
        )


if __name__ == "__main__":
    main()
