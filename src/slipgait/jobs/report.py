"""The ``slipgait report DIR`` job: rebuild report.html (and a hop run's report.md)."""

from __future__ import annotations

import os
from pathlib import Path

from slipgait.errors import ConfigError

__all__ = ["rebuild_report"]


FILES = {
    "perturbation": "perturbation.csv",
    "sweep": "sweep.csv",
    "sweep_meta": "sweep.json",
    "library": "library.csv",
    "library_meta": "library.json",
    "comparison": "comparison.json",
    "kajita_trajectory": "kajita_trajectory.csv",
    "validation": "validation.json",
    "gait": "gait.json",
    "trajectory": "trajectory.csv",
    "summary": "summary.json",
}
"""RunData's fields -> the files they are read from (slipgait.viz.html.data.read_run), in
the order they are suspected: without summary.json or trajectory.csv a hop run is no hop
run, whose report renders whatever those hold, so they come last (and a hop run's
trajectory.csv is checked on its own first: :func:`_check_trajectory`)."""

DAMAGE = (TypeError, ValueError, KeyError, IndexError, AttributeError, OverflowError)
"""What the report's code raises on a file edited to hold other types or keys."""


def _damaged(data, render, exc: Exception) -> str:
    """The reason for a report that failed with ``exc``: the file whose removal lets it render
    (every file of a run is optional to the report), each tried in turn; the original error is
    raised again when no single file explains it (a bug, not a damaged file)."""
    from dataclasses import replace

    for name, file in FILES.items():
        if getattr(data, name) is None or (name == "trajectory" and data.is_hop_run):
            continue
        try:
            render(replace(data, **{name: None}))
        except DAMAGE:
            continue
        detail = f"{type(exc).__name__}: {exc}"
        return f"{data.path / file} is damaged (the report cannot read it: {detail})"
    raise exc


def _check_trajectory(data, chain) -> None:
    """A hop run's trajectory.csv has the columns slipgait writes, numbers but the phase."""
    from slipgait.analysis.trajectory import trajectory_columns

    table = data.trajectory
    for column in trajectory_columns(chain):
        values = table.get(column)
        if values is None:
            reason = f"no column {column!r}"
        elif column != "phase" and values.dtype.kind != "f":
            reason = f"column {column!r} holds text where numbers belong"
        else:
            continue
        raise ConfigError("DIR", f"{data.path / 'trajectory.csv'} is damaged ({reason})")


def rebuild_report(path: Path) -> list[str]:
    """Rewrite ``path``'s report.html (and report.md of a hop run) from its files; returns
    what was written.  ``path`` must be an output directory slipgait wrote."""
    from slipgait.analysis.report import hop_report
    from slipgait.io.config import load_config
    from slipgait.io.output import MARKER, atomic_file, claim_output_directory, read_marker
    from slipgait.viz.html import read_run, render_report_html

    if os.path.lexists(path) and (not path.is_dir() or read_marker(path) is None):
        # refused before anything is touched: no recovery beside a folder report will not write
        if not path.is_dir():
            raise ConfigError("DIR", f"{path} is not a directory")
        raise ConfigError(
            "DIR", f"{path} was not written by slipgait (no {MARKER}): refusing to write there"
        )
    # the claim (a second writer is refused) finishes or undoes a swap that a killed run left
    # half done (DIR in .DIR.old-*/, or its complete new copy in .DIR.tmp-*), as a writing
    # command would
    path = claim_output_directory(path, "DIR", replace=False, create=False, in_cwd=True)
    record = read_marker(path)
    if record is None:
        raise ConfigError(
            "DIR", f"{path} was not written by slipgait (no {MARKER}): refusing to write there"
        )
    if record.get("role") == "reserved":
        raise ConfigError("DIR", f"{path} holds no results (its run ended before writing any)")
    chain = None
    if (path / "summary.json").exists():
        if not (path / "config.toml").is_file():
            raise ConfigError("DIR", f"{path} holds a hop run without its config.toml")
        try:
            chain = load_config(path / "config.toml").problem.chain
        except ConfigError as exc:
            raise ConfigError("DIR", f"{path / 'config.toml'} is damaged: {exc}") from None
    data = read_run(path, chain)
    if data.is_hop_run:
        _check_trajectory(data, chain)

    def render(run):
        md = hop_report(run.summary, chain, run.gait) if run.is_hop_run else None
        return md, render_report_html(run)

    try:
        markdown, text = render(data)
    except DAMAGE as exc:  # a file of the right shape with wrong contents: say which
        raise ConfigError("DIR", _damaged(data, render, exc)) from None
    written = []
    try:
        if markdown is not None:
            with atomic_file(path / "report.md") as fh:
                fh.write(markdown)
            written.append("report.md")
        with atomic_file(path / "report.html") as fh:
            fh.write(text)
    except OSError as exc:  # a full disk, a read-only mount: the old report stays
        raise ConfigError(
            "DIR", f"cannot write the report into {path}: {exc.strerror}; it is as it was"
        ) from None
    written.append(f"report.html ({len(text.encode()) / 1e6:.2f} MB)")
    return written
