"""Benchmark of sustained hopping (issue 12's bar: 1,000 stabilized hops in <= 5 s on this
machine with the compiled engine).

Run:  .venv/bin/python benchmarks/bench_sustained.py [--hops 1000] [--rounds 3] [--json FILE]
      [--landing-window]

At the default gait, with the planned landing and the LQR feedback of ``slipgait hop
--stabilize`` (``[control]`` defaults, designed once before the clock starts), ``--hops``
consecutive hops under the issue's touchdown noise (1e-3 rad, 1e-2 rad/s, seed 1) are run
through :func:`slipgait.simulation.hop.simulate_hops_until_failure` with no per-hop records
(no ``on_hop``) and no hops kept (``keep`` returns False), ``--rounds`` times; the median
wall time is reported with the machine, its load and the date, and the median CPU time of the
process (on a shared machine the wall time counts the other processes' share of the cores).
One warm-up hop first, so that the numba kernels are loaded (compiled on the first run after a
source change) outside the clock.
A failure of any round is reported (and the exit status is 1).
``--landing-window``: the same loop with ``benchmarks/sustained.py``'s ``LANDING_WINDOW``
options (the landing window of the blind steps) instead of the defaults.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path

from slipgait.analysis.periodic import find_periodic_gait
from slipgait.analysis.stabilize import ControlOptions
from slipgait.hybrid.problem import TouchdownState
from slipgait.io.config import default_config
from slipgait.jobs.hop import feedback_for
from slipgait.simulation.hop import Disturbances, simulate_hops_until_failure

BAR_S = 5.0
"""s for 1,000 hops: the issue's bar."""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--hops", type=int, default=1000)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--json", default=None)
    ap.add_argument("--landing-window", action="store_true", help="sustained.LANDING_WINDOW")
    args = ap.parse_args()
    config = default_config()
    gait = find_periodic_gait(config.problem)
    control = ControlOptions()
    if args.landing_window:
        from sustained import LANDING_WINDOW

        control = ControlOptions(stabilize=True, **LANDING_WINDOW)
    loop, fb = feedback_for(gait, control)
    problem = replace(
        loop.gait.problem, flight_time=None, touchdown=TouchdownState.from_vector(loop.nominal)
    )
    assert problem.options.engine == "fast", problem.options.engine
    simulate_hops_until_failure(problem, 1, feedback=fb, keep=lambda k: False)  # warm-up
    times, cpu, failures = [], [], []
    for _ in range(args.rounds):
        t, c = time.perf_counter(), time.process_time()
        _, failure = simulate_hops_until_failure(
            problem, args.hops, feedback=fb, disturbances=Disturbances(1e-3, 1e-2, seed=1),
            keep=lambda k: False,
        )  # fmt: skip
        times.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
        failures.append(None if failure is None else str(failure))
    median = statistics.median(times)
    record = {
        "date_utc": datetime.now(UTC).strftime("%Y-%m-%d %H:%M"),
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores "
        f"(load average {os.getloadavg()[0]:.1f} at the end)",
        "engine": problem.options.engine,
        "landing_window": bool(args.landing_window),
        "control": {k: getattr(control, k) for k in ("landing_window", "landing_speed", "far_rho")},
        "hops": args.hops,
        "rounds_s": times,
        "median_s": median,
        "median_per_hop_ms": 1e3 * median / args.hops,
        "cpu_rounds_s": cpu,
        "cpu_median_s": statistics.median(cpu),
        "bar_s_per_1000_hops": BAR_S,
        "within_bar": median * 1000 / args.hops <= BAR_S,
        "failures": failures,
    }
    print(json.dumps(record, indent=1))
    if args.json:
        Path(args.json).write_text(json.dumps(record, indent=2) + "\n")
    return 0 if all(f is None for f in failures) else 1


if __name__ == "__main__":
    sys.exit(main())
