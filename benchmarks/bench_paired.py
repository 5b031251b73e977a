"""The figures of ``slipgait bench`` on two revisions as CPU time, paired and interleaved.

Usage::

    python benchmarks/bench_paired.py [--base REV] [--rounds N] [--json FILE]

``slipgait bench`` (and ``bench_side_by_side.py``) report wall-time medians; on the shared
2-core machines here another job's burst moves those by 30-100 % between runs (2026-12-15: the
same MuJoCo call, identical on both sides, took 13-19 ms within one comparison), which hides a
5 % change.  This script measures the same four figures by the process's own CPU time
(``time.thread_time``; a cold start by the child's ``getrusage`` user + system time), each as
the minimum over many repeats, in fresh processes that alternate base, new, base, new ... for
``N`` rounds.  The minimum CPU time of a deterministic computation is what the code costs; the
noise of a shared machine only adds to it.  Figures per round:

* ``hop_cpu_s``: one hop of the default gait (``simulate_hop``, flight re-planned as in
  ``slipgait bench``), minimum over 15 batches of 100;
* ``gait_cpu_s``: the default fixed-point solve (``find_periodic_gait``), minimum over 15;
* ``batch_cpu_s_per_hop``: the plan-end hop evaluation of ``slipgait bench``'s batch (2,000
  touchdown states around the gait, on one thread: the pool's per-hop work), minimum over 3;
* ``cold_start_cpu_s``: a fresh ``python`` to the end of its first hop (numba's caches warm),
  minimum over 4.

Reports per figure the minimum over rounds on each side and the ratio new / base (> 1: the new
revision costs more).  ``REV`` (default ``5262cbf``, the commit before the engine-interface
redesign) is checked out into a temporary git worktree and run with ``PYTHONPATH`` at its
``src``; the working tree runs as installed.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

from revisions import base_and_new

ROOT = Path(__file__).resolve().parents[1]

_MEASURE = r"""
import json, sys, time
from dataclasses import replace
import numpy as np
from slipgait.analysis.periodic import find_periodic_gait
from slipgait.io.config import default_config
from slipgait.simulation.hop import simulate_hop
try:
    from slipgait.engines import get_engine
    batch = lambda base, xs, tf: get_engine("fast").plan_end_residuals(base, xs, tf, workers=1)
except ImportError:  # before the engine interface
    from slipgait.fast.hop import plan_end_residuals
    batch = lambda base, xs, tf: plan_end_residuals(base, xs, tf, workers=1)

def cpu_min(fn, repeats, inner=1):
    best = float("inf")
    for _ in range(repeats):
        t = time.thread_time()
        for _ in range(inner):
            fn()
        best = min(best, (time.thread_time() - t) / inner)
    return best

base = default_config().problem
gait = find_periodic_gait(base)
out = {"gait_cpu_s": cpu_min(lambda: find_periodic_gait(base), 15)}
problem = replace(gait.problem, flight_time=None)
for _ in range(50):
    simulate_hop(problem)
out["hop_cpu_s"] = cpu_min(lambda: simulate_hop(problem), 15, 100)
q, dq = problem.touchdown.q, problem.touchdown.dq
xs = np.r_[q, dq] + np.random.default_rng(0).normal(0.0, 1e-3, (2000, 6))
batch(base, xs[:10], gait.flight_time)
out["batch_cpu_s_per_hop"] = cpu_min(lambda: batch(base, xs, gait.flight_time), 3) / len(xs)
print(json.dumps(out))
"""

_COLD = r"""
from slipgait.io.config import default_config
from slipgait.simulation.hop import simulate_hop
simulate_hop(default_config().problem)
"""


def _cold_cpu(env: dict, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        subprocess.run([sys.executable, "-c", _COLD], env=env, check=True, capture_output=True)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        best = min(best, cpu)
    return best


def _round(env: dict) -> dict:
    proc = subprocess.run(
        [sys.executable, "-c", _MEASURE], env=env, capture_output=True, text=True, check=True
    )
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    out["cold_start_cpu_s"] = _cold_cpu(env, 4)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", default="5262cbf")
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args()
    runs: dict[str, list[dict]] = {"base": [], "new": []}
    with tempfile.TemporaryDirectory(prefix="slipgait-paired-") as tmp:
        with base_and_new(args.base, Path(tmp)) as (env_base, env_new):
            # one run each first: compiles the base's kernels into its fresh tree, warms caches
            for env in (env_base, env_new):
                subprocess.run(
                    [sys.executable, "-c", _COLD], env=env, check=True, capture_output=True
                )
            for k in range(args.rounds):
                for side, env in (("base", env_base), ("new", env_new)):
                    runs[side].append(_round(env))
                    print(f"round {k + 1} {side}: {runs[side][-1]}", file=sys.stderr, flush=True)
    figures = {}
    for name in ("hop_cpu_s", "gait_cpu_s", "batch_cpu_s_per_hop", "cold_start_cpu_s"):
        b = min(r[name] for r in runs["base"])
        n = min(r[name] for r in runs["new"])
        figures[name] = {"base": b, "new": n, "ratio": n / b}
        print(f"{name:22s} base {b:10.4g}  new {n:10.4g}  new/base x{n / b:.3f}")
    sys.path.insert(0, str(ROOT / "src"))
    from slipgait.jobs.bench import machine

    result = {"base": args.base, "rounds": args.rounds, "figures": figures, "runs": runs}
    result["machine"] = machine()
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
