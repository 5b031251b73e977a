"""Writing results without ever leaving a half-written output.

:func:`atomic_directory` yields a temporary folder beside the destination; only when the block
completes is it moved into place (an existing destination is replaced at that moment and not
before).  If the block raises, the temporary folder is removed and the destination is untouched.
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

__all__ = ["atomic_directory", "atomic_file", "write_csv", "write_json", "to_jsonable"]


@contextlib.contextmanager
def atomic_directory(dest: str | Path) -> Iterator[Path]:
    """Build a directory in a temporary place and move it to ``dest`` when complete."""
    dest = Path(dest).resolve()
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}.tmp-", dir=dest.parent))
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = None
    if dest.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{dest.name}.old-", dir=dest.parent))
        os.replace(dest, old / dest.name)
    os.replace(tmp, dest)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


@contextlib.contextmanager
def atomic_file(dest: str | Path, mode: str = "w") -> Iterator:
    """Open a temporary file beside ``dest``; rename it over ``dest`` when the block completes."""
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{dest.name}.tmp-", dir=dest.parent)
    try:
        with os.fdopen(fd, mode, newline="" if "b" not in mode else None) as fh:
            yield fh
        os.replace(name, dest)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(name)
        raise


def _fmt(value) -> str:
    if isinstance(value, str):
        return value
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    v = float(value)
    return "" if math.isnan(v) else f"{v:.15g}"


def write_csv(path: str | Path, columns: dict[str, np.ndarray]) -> None:
    """Write named columns as CSV with 15 significant digits; NaN is written empty."""
    names = list(columns)
    nrows = len(next(iter(columns.values())))
    with atomic_file(path) as fh:
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(names)
        cols = [columns[k] for k in names]
        for i in range(nrows):
            writer.writerow([_fmt(c[i]) for c in cols])


def to_jsonable(obj):
    """Convert numpy scalars/arrays (and NaN/inf) into plain JSON values."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    return obj


def write_json(path: str | Path, data) -> None:
    """Write ``data`` as indented JSON (NaN and infinity become null)."""
    with atomic_file(path) as fh:
        json.dump(to_jsonable(data), fh, indent=2)
        fh.write("\n")
