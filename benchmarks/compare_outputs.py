"""Same numbers before and after a change: run the main commands on two revisions and diff.

Usage::

    python benchmarks/compare_outputs.py [--base REV] [--quick] [--json FILE]

``REV`` (default ``5262cbf``, the last commit before the engine-interface redesign) is checked
out into a temporary git worktree and run with ``PYTHONPATH`` pointing at its ``src``, with the
same interpreter and dependencies as the working tree's; the working tree runs as installed.
Commands (the issue's list): ``slipgait hop`` (the default run; trajectory.csv compared column
by column, relative to the column's largest magnitude, bound 1e-12, and every number of
summary.json and gait.json except wall times), ``gait sweep`` along the flight time (3 steps),
``slip map`` (a small stiffness map), ``compare`` and ``validate --engine mujoco`` (2 hops).
Prints the worst relative difference per file and exits 1 if any exceeds its bound.
Timing fields (``*time*``, ``timings``, ``*_s`` of wall clocks, ``wall``) are excluded: they
are measured.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path

from revisions import base_and_new

ROOT = Path(__file__).resolve().parents[1]

COMMANDS = {
    "hop": ["hop", "--out", "{out}"],
    "sweep": [
        "gait", "sweep", "--parameter", "flight-time", "--from", "0.10", "--to", "0.12",
        "--steps", "3", "--workers", "1", "--out", "{out}",
    ],
    "slip_map": [
        "slip", "map", "--over", "stiffness", "--stiffness-range", "15000", "25000", "3",
        "--attack-angles-deg", "60", "75", "4", "--workers", "1", "--no-progress",
        "--out", "{out}",
    ],
    "compare": ["compare", "--repeats", "1", "--no-figures", "--out", "{out}"],
    "validate": ["validate", "--engine", "mujoco", "--hops", "2", "--no-figures", "--out", "{out}"],
}  # fmt: skip
"""Command -> arguments; ``{out}`` is the output directory."""

BOUND = {"trajectory.csv": 1e-12}
DEFAULT_BOUND = 1e-9
"""The trajectory of the default hop must agree to 1e-12 (the issue); the other numbers, which
pass through solvers whose termination may differ in the last digits, to 1e-9."""

_TIMING = ("time", "timing", "wall", "_per_s", "hops_per_s", "speedup", "machine", "date", "python")


def _is_timing(key: str) -> bool:
    k = key.lower()
    return any(t in k for t in _TIMING)


def _run(python: str, args: list[str], out: Path, env: dict) -> tuple[int, str]:
    cmd = [python, "-m", "slipgait"] + [a.replace("{out}", str(out)) for a in args]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=out.parent)
    return proc.returncode, proc.stdout + proc.stderr


def _numbers(obj, prefix: str = "") -> dict[str, float]:
    """Flatten a JSON value to path -> number (timings and strings dropped)."""
    out: dict[str, float] = {}
    if isinstance(obj, dict):
        for k, v in obj.items():
            if not _is_timing(str(k)):
                out.update(_numbers(v, f"{prefix}.{k}" if prefix else str(k)))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            out.update(_numbers(v, f"{prefix}[{i}]"))
    elif isinstance(obj, bool):
        out[prefix] = float(obj)
    elif isinstance(obj, (int, float)):
        out[prefix] = float(obj)
    return out


def _rel(a: float, b: float, scale: float) -> float:
    if math.isnan(a) and math.isnan(b):
        return 0.0
    return abs(a - b) / max(scale, 1e-300)


def compare_json(a: Path, b: Path) -> tuple[float, str]:
    na, nb = _numbers(json.loads(a.read_text())), _numbers(json.loads(b.read_text()))
    common = sorted(set(na) & set(nb))
    worst, where = 0.0, ""
    for key in common:
        r = _rel(na[key], nb[key], max(abs(na[key]), abs(nb[key]), 1e-12))
        if r > worst:
            worst, where = r, key
    return worst, where


def compare_csv(a: Path, b: Path) -> tuple[float, str]:
    def load(p):
        with p.open() as fh:
            rows = list(csv.reader(fh))
        return rows[0], rows[1:]

    ha, ra = load(a)
    hb, rb = load(b)
    if len(ra) != len(rb):
        return math.inf, f"rows {len(ra)} vs {len(rb)}"
    worst, where = 0.0, ""
    for name in sorted(set(ha) & set(hb)):
        if _is_timing(name) or name in ("sweep_id",):
            continue
        ia, ib = ha.index(name), hb.index(name)
        try:
            xa = [float(r[ia]) if r[ia] != "" else math.nan for r in ra]
            xb = [float(r[ib]) if r[ib] != "" else math.nan for r in rb]
        except ValueError:  # a text column: equal or not
            if any(x[ia] != y[ib] for x, y in zip(ra, rb, strict=True)):
                return math.inf, name
            continue
        scale = max((abs(v) for v in xa + xb if not math.isnan(v)), default=1.0)
        for u, v in zip(xa, xb, strict=True):
            r = math.inf if math.isnan(u) != math.isnan(v) else _rel(u, v, scale)
            if r > worst:
                worst, where = r, name
    return worst, where


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", default="5262cbf", help="revision to compare with")
    ap.add_argument("--only", nargs="*", choices=list(COMMANDS), help="commands to run")
    ap.add_argument("--json", metavar="FILE", help="write the differences as JSON")
    args = ap.parse_args()
    python = sys.executable
    results = {}
    with tempfile.TemporaryDirectory(prefix="slipgait-compare-") as tmp:
        tmp = Path(tmp)
        with base_and_new(args.base, tmp) as (env_base, env_new):
            for name, cmd in COMMANDS.items():
                if args.only and name not in args.only:
                    continue
                outs = {}
                for side, env in (("base", env_base), ("new", env_new)):
                    d = tmp / side / name
                    d.parent.mkdir(parents=True, exist_ok=True)
                    code, log = _run(python, cmd, d, env)
                    outs[side] = (code, d, log)
                (ca, da, la), (cb, db, lb) = outs["base"], outs["new"]
                entry = {"exit": [ca, cb]}
                if ca != cb:
                    entry["error"] = f"exit {ca} vs {cb}: {la[-300:]} | {lb[-300:]}"
                elif da.is_dir() and db.is_dir():
                    for fa in sorted(da.rglob("*")):
                        if fa.suffix not in (".csv", ".json") or fa.name.startswith("."):
                            continue
                        fb = db / fa.relative_to(da)
                        if not fb.exists():
                            entry[str(fa.relative_to(da))] = "missing after"
                            continue
                        fun = compare_csv if fa.suffix == ".csv" else compare_json
                        worst, where = fun(fa, fb)
                        bound = BOUND.get(fa.name, DEFAULT_BOUND)
                        entry[str(fa.relative_to(da))] = {
                            "worst_relative": worst,
                            "where": where,
                            "bound": bound,
                            "ok": worst <= bound,
                        }
                results[name] = entry
                print(name, json.dumps(entry, indent=1), flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")
    bad = [
        (n, f)
        for n, e in results.items()
        for f, v in e.items()
        if (f == "error") or (isinstance(v, dict) and not v["ok"]) or v == "missing after"
    ]
    for n, f in bad:
        print(f"DIFFERENT: {n} {f}", file=sys.stderr)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
