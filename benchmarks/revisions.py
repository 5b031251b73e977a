"""Two revisions side by side: the working tree (run as installed) and ``rev``, checked out
into a temporary git worktree and run with ``PYTHONPATH`` at its ``src`` (same interpreter and
dependencies).  The shared set-up of ``bench_side_by_side.py``, ``bench_paired.py`` and
``compare_outputs.py``."""

from __future__ import annotations

import contextlib
import os
import subprocess
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@contextlib.contextmanager
def base_and_new(rev: str, tmp: Path) -> Iterator[tuple[dict, dict]]:
    """``(env_base, env_new)``: the environments that run ``rev`` (its worktree under ``tmp``,
    removed on exit) and the working tree; matplotlib headless in both."""
    tree = Path(tmp) / "base"
    subprocess.run(
        ["git", "worktree", "add", "--detach", str(tree), rev],
        cwd=ROOT, check=True, capture_output=True,
    )  # fmt: skip
    try:
        env_base = dict(os.environ, PYTHONPATH=str(tree / "src"), MPLBACKEND="Agg")
        env_new = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
        env_new["MPLBACKEND"] = "Agg"
        yield env_base, env_new
    finally:
        subprocess.run(
            ["git", "worktree", "remove", "--force", str(tree)], cwd=ROOT, capture_output=True
        )
