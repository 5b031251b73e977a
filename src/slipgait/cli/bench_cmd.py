"""``slipgait bench``: the speed figures of the hop synthesis beside MuJoCo (one run, JSON)."""

from __future__ import annotations

import argparse
import json
import sys


def register(sub) -> None:
    p = sub.add_parser(
        "bench",
        help="measure hop synthesis speed against MuJoCo simulating the passive chain",
        description="Measure, in one run on this machine: the median time to synthesize one "
        "hop of the default periodic gait (hop_time_s), MuJoCo's time to simulate the same "
        "pinned chain passively for as long (RK4, 1e-4 s; mujoco_passive_time_s) and their "
        "ratio, the default gait solve (gait_find_time_s, gait_find_hop_evaluations), the "
        "throughput of independent hop evaluations on all CPUs (batch_hops_per_s) and the time "
        "from process start to the first hop (cold_start_s).  Takes about a minute (the "
        "reference engine: several).",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object (the default)")
    p.add_argument(
        "--engine",
        choices=("fast", "reference"),
        default="fast",
        help="path to measure (default: fast)",
    )
    p.add_argument("--quick", action="store_true", help="fewer repeats (noisier)")
    p.add_argument(
        "--quiet", action="store_true", help="no progress lines on stderr (one per measurement)"
    )
    p.add_argument(
        "--hop-command",
        action="store_true",
        help="also time `slipgait hop` end to end (figures included) as slipgait_hop_s",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from slipgait.jobs.bench import measure

    def progress(line: str) -> None:
        print(f"slipgait bench: {line}", file=sys.stderr, flush=True)

    result = measure(
        args.engine,
        quick=args.quick,
        hop_command=args.hop_command,
        progress=None if args.quiet else progress,
    )
    print(json.dumps(result, indent=2))
    return 0
