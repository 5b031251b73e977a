"""Tables that survive interruptions: rows appended one at a time, resumable, tagged.

:class:`ResumableTable` is the row store of ``slipgait gait sweep`` (``sweep.csv`` and
``sweep.json``): each row is appended, flushed and fsynced, so a killed run keeps every row it
finished; reopened, it reads the rows back (dropping a partial last line), refuses rows or
metadata of another run (every row carries the run's id, ``sweep.json`` its full fingerprint),
and rewrites the file as a new complete file renamed over the old one, so a kill during that
rewrite leaves the old file, never an empty one.  Damaged files are a clean ConfigError naming
``--out``.
"""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path

from slipgait.errors import ConfigError
from slipgait.io.output import atomic_file, ensure_output_directory

__all__ = ["ResumableTable", "read_rows", "read_meta", "format_cell"]


def format_cell(v) -> str:
    """A CSV cell: booleans as true/false, floats with 15 significant digits, NaN empty."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "" if math.isnan(v) else f"{v:.15g}"
    return str(v)


def read_rows(path: Path, complete_column: str | None = None) -> list[dict]:
    """Rows of a CSV table as dicts of str; a partial last line (killed writer) is dropped, and
    with ``complete_column`` every row that lacks it.  ConfigError naming ``--out`` when the file
    cannot be read as a table (a directory, binary content, rows without an index)."""
    if not path.exists():
        return []
    try:
        text = path.read_text(encoding="utf-8")
    except IsADirectoryError:
        raise ConfigError("--out", f"{path} is a directory, not a table") from None
    except UnicodeDecodeError:
        raise ConfigError("--out", f"{path} is damaged (not UTF-8 text)") from None
    except OSError as exc:
        raise ConfigError("--out", f"cannot read {path}: {exc.strerror}") from None
    if "\0" in text:
        raise ConfigError("--out", f"{path} is damaged (binary content)")
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    try:
        rows = list(csv.DictReader(text.splitlines()))
    except csv.Error as exc:
        raise ConfigError("--out", f"{path} is damaged: {exc}") from None
    if complete_column is not None:
        rows = [r for r in rows if r.get(complete_column) is not None]
    for r in rows:
        try:
            int(r["index"])
        except (KeyError, TypeError, ValueError):
            raise ConfigError("--out", f"{path} is damaged (a row without an index)") from None
    return rows


def read_meta(path: Path, required: str | None = None) -> dict | None:
    """The JSON object of a resumable directory's metadata file (None where it does not exist
    yet); ConfigError ``--out`` where it is damaged, or lacks the key ``required``."""
    if not path.exists():
        return None
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError("--out", f"{path} is damaged ({exc}); remove it to start over") from None
    if required is not None and (not isinstance(meta, dict) or required not in meta):
        raise ConfigError("--out", f"{path} is damaged (no {required})")
    if not isinstance(meta, dict):
        raise ConfigError("--out", f"{path} is damaged (not a JSON object)")
    return meta


def _unique(rows: list[dict]) -> list[dict]:
    """The first row of each point (its ``index``): a table that an older slipgait let two
    runs append to at once holds every row twice, and is read back once."""
    seen: set[str] = set()
    out = []
    for r in rows:
        if r["index"] not in seen:
            seen.add(r["index"])
            out.append(r)
    return out


class ResumableTable:
    """A resumable CSV table ``directory/name.csv`` with its metadata ``directory/name.json``.

    Parameters
    ----------
    directory : Path
        Created if needed (it gets slipgait's output marker); refused if it is a directory that
        slipgait did not write (:func:`slipgait.io.output.ensure_output_directory`).
    name : str
        File stem (``sweep``).
    columns : list of str
        In order; ``index`` and ``id_column`` among them; the last column must be written in
        every complete row (a row without it is a partial line).
    fingerprint : str
        Digest of everything that determines the rows; ``id_column`` holds its first 16 hex.
    meta : dict
        Written into the metadata file with the fingerprint.
    """

    def __init__(
        self,
        directory: Path,
        name: str,
        columns: list[str],
        fingerprint: str,
        meta: dict | None = None,
        command: str = "",
        id_column: str = "sweep_id",
    ) -> None:
        self.directory = ensure_output_directory(directory, {"command": command})
        self.path = self.directory / f"{name}.csv"
        self.meta_path = self.directory / f"{name}.json"
        self.columns = columns
        self.fingerprint = fingerprint
        self.run_id = fingerprint[:16]
        self.id_column = id_column
        old_meta = read_meta(self.meta_path)
        if old_meta is not None and old_meta.get("fingerprint") != fingerprint:
            raise ConfigError(
                "--out",
                f"{self.directory} holds a {name} with other arguments; choose another directory",
            )
        done = _unique(read_rows(self.path, complete_column=columns[-1]))
        foreign = [r for r in done if r.get(id_column) != self.run_id]
        if foreign:  # rows of another run (or of a version that did not tag them)
            raise ConfigError(
                "--out",
                f"{self.path} holds {len(foreign)} rows of a {name} with other arguments or "
                "another configuration; choose another directory",
            )
        if old_meta is None:
            with atomic_file(self.meta_path) as fh:
                json.dump({"fingerprint": fingerprint, **(meta or {})}, fh)
        # a new complete file renamed over the old one (without a partial last line)
        with atomic_file(self.path) as fh:
            writer = csv.DictWriter(fh, fieldnames=columns, lineterminator="\n")
            writer.writeheader()
            writer.writerows(done)
        self._rows = done

    def rows(self) -> list[dict]:
        """The rows held so far (dicts of str)."""
        return list(self._rows)

    def append(self, row: dict) -> dict:
        """Append ``row`` (missing columns empty), flushed and synced; returns it as str."""
        line = {c: format_cell(row.get(c, "")) for c in self.columns}
        with self.path.open("a", encoding="utf-8", newline="") as fh:
            csv.DictWriter(fh, fieldnames=self.columns, lineterminator="\n").writerow(line)
            fh.flush()
            os.fsync(fh.fileno())
        self._rows.append(line)
        return line
