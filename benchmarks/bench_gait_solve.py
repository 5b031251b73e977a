"""Benchmark: the default fixed-point solve of `slipgait hop` (not a timed test).

Run:  .venv/bin/python benchmarks/bench_gait_solve.py [--repeat N]

Prints JSON: median wall time of find_periodic_gait from the default touchdown state, the
number of hop evaluations (map evaluations, each a stance + flight), the iterations, the
final residual, and the machine.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time

from slipgait.analysis.periodic import find_periodic_gait
from slipgait.io.config import default_config


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    base = default_config().problem
    times, gait = [], None
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        gait = find_periodic_gait(base)
        times.append(time.perf_counter() - t0)
    print(
        json.dumps(
            {
                "gait_find_time_s_median": statistics.median(times),
                "gait_find_time_s_all": times,
                "hop_evaluations": gait.map_evaluations,
                "iterations": gait.iterations,
                "residual": gait.residual,
                "machine": {
                    "cpus": os.cpu_count(),
                    "processor": platform.processor() or platform.machine(),
                    "python": platform.python_version(),
                },
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
