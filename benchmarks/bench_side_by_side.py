"""``slipgait bench`` on two revisions, interleaved, on this machine: is a change slower?

Usage::

    python benchmarks/bench_side_by_side.py [--base REV] [--rounds N] [--json FILE]

``REV`` (default ``5262cbf``, the commit before the engine-interface redesign) is checked out
into a temporary git worktree and run with ``PYTHONPATH`` at its ``src``; the working tree runs
as installed; same interpreter and dependencies.  The two alternate (base, new, base, new, ...)
so that the machine's load drifts affect both alike; each round is one ``slipgait bench
--json`` (its own medians).  Reports, per figure, the median over rounds for each side and the
ratio new / base (for throughputs, base / new, so that > 1 always means slower).  The machines
here have 2 shared cores and are noisy: read ratios within about 10 % as equal.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from revisions import base_and_new

ROOT = Path(__file__).resolve().parents[1]
FIGURES = {
    "hop_time_s": "time",
    "gait_find_time_s": "time",
    "batch_hops_per_s": "rate",
    "cold_start_s": "time",
    "ratio": "time",
}


def _bench(env: dict) -> dict:
    proc = subprocess.run(
        [sys.executable, "-m", "slipgait", "bench", "--json"],
        env=env, capture_output=True, text=True, check=True,
    )  # fmt: skip
    return json.loads(proc.stdout)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", default="5262cbf")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args()
    runs: dict[str, list[dict]] = {"base": [], "new": []}
    with tempfile.TemporaryDirectory(prefix="slipgait-bench-") as tmp:
        with base_and_new(args.base, Path(tmp)) as (env_base, env_new):
            _bench(env_base)  # compile both sides' kernels into their caches first
            _bench(env_new)
            for _ in range(args.rounds):
                runs["base"].append(_bench(env_base))
                runs["new"].append(_bench(env_new))
    table = {}
    for key, kind in FIGURES.items():
        b = statistics.median(r[key] for r in runs["base"])
        n = statistics.median(r[key] for r in runs["new"])
        slower = n / b if kind == "time" else b / n
        table[key] = {"base": b, "new": n, "slowdown": slower}
        print(f"{key:20s} base {b:10.4g}  new {n:10.4g}  slowdown x{slower:.3f}")
    out = {"base": args.base, "rounds": args.rounds, "figures": table, "machine":
           runs["new"][-1].get("machine"), "runs": runs}  # fmt: skip
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
