"""Reading an output directory for the HTML report: which files are there, parsed.

Every file is optional; :class:`RunData` holds ``None`` for the ones that are absent, and the
report shows a section only where its files exist:

=======================================  ===============================================
file(s)                                  written by
=======================================  ===============================================
``summary.json``, ``trajectory.csv``,    ``slipgait hop`` (``gait.json`` when the gait was
``gait.json``, ``config.toml``,          solved, ``perturbation.csv`` with ``--perturb``)
``perturbation.csv``
``sweep.csv``, ``sweep.json``            ``slipgait gait sweep``
``library.csv``, ``library.json``        ``slipgait gait library`` (issue 11)
``comparison.json``, ``trajectory.csv``, ``slipgait compare``
``kajita_trajectory.csv``
``validation.json``                      ``slipgait validate``
=======================================  ===============================================

The robot (link lengths, masses, CoM offsets) is not read here: ``config.toml`` belongs to
:mod:`slipgait.io.config`, a layer above this one, so the caller that reads it passes the chain
in (``load_config(DIR / "config.toml").problem.chain``).
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from slipgait.errors import ConfigError
from slipgait.models.chain import PlanarChain

__all__ = ["RunData", "read_run", "read_table", "MARKER_NAME"]

MARKER_NAME = ".slipgait-output"
"""Marker file of an output directory (``slipgait.io.output.MARKER``; repeated here because
io is a layer above viz)."""


def _fail(path: Path, reason: str) -> ConfigError:
    return ConfigError("DIR", f"{path}: {reason}")


def read_table(path: Path) -> dict[str, np.ndarray]:
    """Columns of a CSV file with a header row: float arrays where every non-empty cell is a
    number (empty cells become NaN), arrays of str otherwise.  A partial last line (a writer
    killed mid-row) is dropped."""
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise _fail(path, "not UTF-8 text") from None
    except OSError as exc:
        raise _fail(path, f"cannot read: {exc.strerror}") from None
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    try:
        rows = list(csv.reader(text.splitlines()))
    except csv.Error as exc:
        raise _fail(path, f"not a CSV table: {exc}") from None
    if not rows:
        raise _fail(path, "empty table")
    header, body = rows[0], [r for r in rows[1:] if r]
    if any(len(r) != len(header) for r in body):
        raise _fail(path, "rows of different lengths")
    out: dict[str, np.ndarray] = {}
    for j, name in enumerate(header):
        cells = [r[j] for r in body]
        try:
            out[name] = np.array([float(c) if c != "" else math.nan for c in cells], float)
        except ValueError:
            out[name] = np.array(cells, dtype=str)
    return out


def _read_json(path: Path):
    """The JSON object of ``path`` (every JSON file slipgait writes is one), None if absent;
    ConfigError ``DIR`` naming the file when it is not readable or not an object."""
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except RecursionError:
        raise _fail(path, "damaged: nests objects or arrays too deeply") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:  # JSONDecodeError, 5000 digits
        raise _fail(path, f"not readable JSON ({exc})") from None
    if not isinstance(data, dict):
        raise _fail(path, f"damaged: expected a JSON object, got {type(data).__name__}")
    return data


def _maybe_table(path: Path) -> dict[str, np.ndarray] | None:
    return read_table(path) if path.exists() else None


@dataclass(frozen=True)
class RunData:
    """The parsed files of one output directory (module docstring); ``None`` where absent.

    Attributes
    ----------
    path : Path
    command : str or None
        The command that wrote the directory (from its marker file).
    chain : PlanarChain or None
        The robot, passed in by the caller (from ``config.toml``).
    summary, gait, comparison, validation, sweep_meta, library_meta : dict or None
    trajectory, kajita_trajectory, perturbation, sweep, library : dict of arrays or None
        Columns of the CSV files (:func:`read_table`).
    """

    path: Path
    command: str | None
    chain: PlanarChain | None
    summary: dict | None
    gait: dict | None
    trajectory: dict[str, np.ndarray] | None
    perturbation: dict[str, np.ndarray] | None
    sweep: dict[str, np.ndarray] | None
    sweep_meta: dict | None
    library: dict[str, np.ndarray] | None
    library_meta: dict | None
    comparison: dict | None
    kajita_trajectory: dict[str, np.ndarray] | None
    validation: dict | None

    @property
    def is_hop_run(self) -> bool:
        """A ``slipgait hop`` directory: a summary and its trajectory."""
        return self.summary is not None and self.trajectory is not None


def read_run(run_dir: str | Path, chain: PlanarChain | None = None) -> RunData:
    """Read the output directory ``run_dir`` (module docstring).

    Raises :class:`~slipgait.errors.ConfigError` (field ``DIR``) when ``run_dir`` is not a
    directory, when a file is damaged, and when it holds a hop run but ``chain`` is not given.
    """
    path = Path(run_dir)
    if not path.is_dir():
        raise ConfigError("DIR", f"{path} is not a directory")
    try:  # the marker only names the command: a damaged one names none
        marker = _read_json(path / MARKER_NAME) if (path / MARKER_NAME).exists() else None
    except ConfigError:
        marker = None
    command = marker.get("command") if isinstance(marker, dict) else None
    summary = _read_json(path / "summary.json")
    trajectory = _maybe_table(path / "trajectory.csv")
    if summary is not None and chain is None:
        raise ConfigError(
            "DIR",
            f"{path} holds a hop run: pass the robot that produced it "
            "(chain=load_config(DIR / 'config.toml').problem.chain)",
        )
    return RunData(
        path=path,
        command=command,
        chain=chain,
        summary=summary,
        gait=_read_json(path / "gait.json"),
        trajectory=trajectory,
        perturbation=_maybe_table(path / "perturbation.csv"),
        sweep=_maybe_table(path / "sweep.csv"),
        sweep_meta=_read_json(path / "sweep.json"),
        library=_maybe_table(path / "library.csv"),
        library_meta=_read_json(path / "library.json"),
        comparison=_read_json(path / "comparison.json"),
        kajita_trajectory=_maybe_table(path / "kajita_trajectory.csv"),
        validation=_read_json(path / "validation.json"),
    )
