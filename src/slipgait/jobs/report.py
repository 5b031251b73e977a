"""The ``slipgait report DIR`` job: rebuild report.html (and a hop run's report.md)."""

from __future__ import annotations

import os
from pathlib import Path

from slipgait.errors import ConfigError

__all__ = ["rebuild_report"]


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
        chain = load_config(path / "config.toml").problem.chain
    data = read_run(path, chain)
    written = []
    try:
        if data.is_hop_run:
            with atomic_file(path / "report.md") as fh:
                fh.write(hop_report(data.summary, chain, data.gait))
            written.append("report.md")
        text = render_report_html(data)
        with atomic_file(path / "report.html") as fh:
            fh.write(text)
    except OSError as exc:  # a full disk, a read-only mount: the old report stays
        raise ConfigError(
            "DIR", f"cannot write the report into {path}: {exc.strerror}; it is as it was"
        ) from None
    written.append(f"report.html ({len(text.encode()) / 1e6:.2f} MB)")
    return written
