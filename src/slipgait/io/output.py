"""Writing results without ever destroying a user's files or leaving a half-written output.

Output directories
------------------
:func:`atomic_directory` yields a temporary folder beside the destination ``D``
(``.D.tmp-PID-XXXX``); only when the block completes is it moved into place.  The rules:

* ``D`` is replaced only if slipgait wrote it: it holds the marker file :data:`MARKER`, or it
  is an empty directory.  The working directory, any parent of it, ``/`` and the user's home
  are refused, as are an existing file, device or pipe at ``D`` and a non-empty folder without
  the marker (:class:`~slipgait.errors.ConfigError`, exit status 2, before any work is done:
  call :func:`check_output_directory` first).
* The swap is two renames (``D -> .D.old-PID-XXXX/D``, then the complete temporary folder
  ``-> D``).  A run killed between them leaves no ``D`` but a complete temporary folder (it
  carries the marker ``.complete``) and the old copy; the next run for ``D`` finishes that swap
  (or, if the new copy is incomplete, restores the old one) before anything else, and removes
  temporaries left by killed runs (a PID in the name that is no longer alive).
* If the block raises (or is interrupted), the temporary folder is removed and ``D`` is
  untouched.
* Files and folders get the permissions the user's umask gives (``tempfile`` makes them
  private, 0600/0700).

Files
-----
:func:`atomic_file` writes beside the destination and renames over it when complete; a reader
never sees a partial file, and a kill mid-write leaves the old file as it was.
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import os
import shutil
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from slipgait.errors import ConfigError
from slipgait.runtime import raise_if_interrupted

__all__ = [
    "MARKER",
    "atomic_directory",
    "atomic_file",
    "check_output_directory",
    "check_output_file",
    "recover_output_directory",
    "write_csv",
    "write_json",
    "to_jsonable",
]

MARKER = ".slipgait-output"
"""File in every output directory slipgait writes: only such a directory is ever replaced."""
_COMPLETE = ".complete"
"""File in a temporary output folder once it is complete and ready to be swapped in."""
_MAX_NAME = 200
"""Longest output directory name: the temporary names add about 30 characters to it and most
file systems allow 255 bytes per name."""
_NAME_MAX = 255
"""Bytes per path component that (almost) every file system allows."""
_PATH_MAX = 4000
"""Bytes of a whole path: Linux's PATH_MAX is 4096, and the temporary names and the files
inside an output directory add to it."""


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _apply_umask(path: Path, directory: bool) -> None:
    mode = (0o777 if directory else 0o666) & ~_umask()
    with contextlib.suppress(OSError):
        os.chmod(path, mode)


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _owner_pid(name: str, prefix: str) -> int | None:
    """PID in a temporary name ``{prefix}{pid}-{random}``, or None."""
    rest = name[len(prefix) :]
    pid, sep, _ = rest.partition("-")
    return int(pid) if sep and pid.isdigit() else None


def _resolved(text: str, field: str) -> Path:
    """``text`` as an absolute path (the parent's symbolic links resolved), its components and
    its length checked before any system call sees it (ENAMETOOLONG is an error message, not a
    traceback)."""
    if not text.strip():
        raise ConfigError(field, "empty path: name an output")
    if "\0" in text:
        raise ConfigError(field, "the path contains a NUL character")
    try:
        path = Path(text).expanduser()
    except RuntimeError as exc:  # ~user that does not exist
        raise ConfigError(field, f"cannot resolve {text!r}: {exc}") from None
    for part in path.parts:
        size = len(os.fsencode(part))
        if size > _NAME_MAX:
            raise ConfigError(
                field, f"a component of the path is {size} bytes long (at most {_NAME_MAX})"
            )
    try:
        if path.name in ("", ".", ".."):
            path = path.resolve()
        else:
            path = path.parent.resolve() / path.name
    except (OSError, RuntimeError) as exc:
        raise ConfigError(field, f"cannot resolve {text!r}: {exc}") from None
    size = len(os.fsencode(str(path)))
    if size > _PATH_MAX:
        raise ConfigError(field, f"the path is {size} bytes long (at most {_PATH_MAX})")
    return path


def _writable_parent(path: Path, field: str) -> None:
    """The nearest existing ancestor of ``path`` is a directory this process may write."""
    probe = path.parent
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise ConfigError(field, f"{probe} is not a directory")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ConfigError(field, f"{probe} is not writable")


def check_output_file(
    dest: str | os.PathLike, field: str = "--out", signature: str | None = None
) -> Path:
    """Validate ``dest`` as a file slipgait may create or replace (:func:`atomic_file`).

    Returns the absolute path.  Raises :class:`~slipgait.errors.ConfigError` naming ``field``
    when ``dest`` is empty, the root or an existing directory, device, pipe or symbolic link,
    has a parent that is not a directory or cannot be written, has a component longer than 255
    bytes, or, with ``signature``, is an existing file that does not start with it (a file
    slipgait did not write is never replaced).
    """
    text = os.fspath(dest)
    path = _resolved(text, field)
    if path.parent == path or path.name in ("", ".", ".."):
        raise ConfigError(field, f"{text!r} is a directory: name a file")
    if len(os.fsencode(path.name)) > _MAX_NAME:
        raise ConfigError(field, f"the file name is longer than {_MAX_NAME} bytes")
    try:
        if path.is_symlink():
            raise ConfigError(field, f"{path} is a symbolic link: give the file itself")
        if path.exists():
            mode = path.stat().st_mode
            if stat.S_ISDIR(mode):
                raise ConfigError(field, f"{path} is a directory: name a file")
            if not stat.S_ISREG(mode):
                raise ConfigError(field, f"{path} is a device, pipe or socket: refusing")
            if signature is not None:
                with open(path, "rb") as fh:
                    head = fh.read(len(signature.encode()))
                if head != signature.encode():
                    raise ConfigError(
                        field,
                        f"{path} exists and was not written by slipgait: choose another name "
                        "or remove it",
                    )
        _writable_parent(path, field)
    except OSError as exc:
        raise ConfigError(field, f"cannot use {path}: {exc.strerror}") from None
    return path


def check_output_directory(dest: str | os.PathLike, field: str = "--out") -> Path:
    """Validate ``dest`` as an output directory slipgait may create or replace.

    Returns the absolute path (symbolic links in the parent resolved).  Raises
    :class:`~slipgait.errors.ConfigError` (exit 2) naming ``field`` when ``dest`` is empty,
    the working directory, a parent of it, ``/`` or the home directory, an existing file,
    device or pipe, a non-empty folder slipgait did not write, or has a parent that is not a
    directory or cannot be written.  Call it before the work starts.
    """
    text = os.fspath(dest)
    if not text.strip():
        raise ConfigError(field, "empty path: name an output directory")
    path = _resolved(text, field)
    size = len(os.fsencode(path.name))
    if size > _MAX_NAME:
        raise ConfigError(field, f"the directory name is {size} bytes long (at most {_MAX_NAME})")
    cwd = Path.cwd().resolve()
    if path == Path("/") or path.parent == path:
        raise ConfigError(field, f"{text!r} is the root directory: refusing to replace it")
    if path == cwd or path in cwd.parents:
        raise ConfigError(
            field, f"{text!r} is the working directory or one of its parents: refusing"
        )
    with contextlib.suppress(RuntimeError, KeyError, OSError):
        if path == Path.home().resolve():
            raise ConfigError(field, f"{text!r} is the home directory: refusing")
    try:
        _check_existing(path, field)
    except OSError as exc:
        raise ConfigError(field, f"cannot use {path}: {exc.strerror}") from None
    return path


def _check_existing(path: Path, field: str) -> None:
    if path.is_symlink():
        raise ConfigError(field, f"{path} is a symbolic link: give the directory itself")
    if path.exists():
        mode = path.stat().st_mode
        if not stat.S_ISDIR(mode):
            kind = "a file" if stat.S_ISREG(mode) else "a device, pipe or socket"
            raise ConfigError(field, f"{path} exists and is {kind}, not a directory: refusing")
        try:
            entries = os.listdir(path)
        except OSError as exc:
            raise ConfigError(field, f"cannot read {path}: {exc.strerror}") from None
        if entries and MARKER not in entries:
            raise ConfigError(
                field,
                f"{path} is a non-empty directory that slipgait did not write (no {MARKER}): "
                "choose another directory or empty it",
            )
    _writable_parent(path, field)


def recover_output_directory(dest: Path) -> None:
    """Finish or undo a swap into ``dest`` that a killed run left half done, and remove the
    temporary folders of runs that are no longer alive (see the module docstring)."""
    parent = dest.parent
    if not parent.is_dir():
        return
    tmp_prefix = f".{dest.name}.tmp-"
    old_prefix = f".{dest.name}.old-"
    try:
        names = os.listdir(parent)
    except OSError:
        return
    stale_tmp = []
    for name in names:
        if name.startswith(tmp_prefix):
            pid = _owner_pid(name, tmp_prefix)
            if pid is None or not _pid_alive(pid):
                stale_tmp.append(parent / name)
    for name in names:
        if not name.startswith(old_prefix):
            continue
        pid = _owner_pid(name, old_prefix)
        if pid is not None and _pid_alive(pid):
            continue  # a swap in progress in another process
        holder = parent / name
        old = holder / dest.name
        if not dest.exists() and not dest.is_symlink():
            complete = [t for t in stale_tmp if (t / _COMPLETE).exists()]
            if complete:  # the kill came between the two renames: finish the swap
                os.replace(complete[0], dest)
                stale_tmp.remove(complete[0])
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(dest / _COMPLETE)
            elif old.exists():  # restore the old copy
                os.replace(old, dest)
        shutil.rmtree(holder, ignore_errors=True)
    for tmp in stale_tmp:
        shutil.rmtree(tmp, ignore_errors=True)


def _write_marker(directory: Path, info: dict | None) -> None:
    record = {"written_by": "slipgait", **(info or {})}
    (directory / MARKER).write_text(json.dumps(record) + "\n", encoding="utf-8")


@contextlib.contextmanager
def atomic_directory(
    dest: str | Path, info: dict | None = None, field: str = "--out"
) -> Iterator[Path]:
    """Build a directory in a temporary place and move it to ``dest`` when complete.

    ``dest`` is checked first (:func:`check_output_directory`); ``info`` goes into the marker
    file.  Raises ConfigError (exit 2) for a destination that may not be replaced.
    """
    dest = check_output_directory(dest, field)
    try:
        dest.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(field, f"cannot create {dest.parent}: {exc.strerror}") from None
    recover_output_directory(dest)
    try:
        tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}.tmp-{os.getpid()}-", dir=dest.parent))
    except OSError as exc:
        raise ConfigError(field, f"cannot write into {dest.parent}: {exc.strerror}") from None
    try:
        _apply_umask(tmp, directory=True)
        _write_marker(tmp, info)
        yield tmp
        raise_if_interrupted()  # an interrupt that compiled code swallowed still counts
        (tmp / _COMPLETE).write_text("", encoding="utf-8")
        check_output_directory(dest, field)  # nothing else has appeared at dest meanwhile
        holder = _swap_in(tmp, dest)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    with contextlib.suppress(FileNotFoundError):
        os.unlink(dest / _COMPLETE)
    if holder is not None:
        shutil.rmtree(holder, ignore_errors=True)


def _swap_in(tmp: Path, dest: Path) -> Path | None:
    """Move the complete ``tmp`` to ``dest``; an existing ``dest`` goes into a holder folder
    first (returned, to be removed).  If a rename fails, ``dest`` is as it was."""
    if not dest.exists():
        os.replace(tmp, dest)
        return None
    holder = Path(tempfile.mkdtemp(prefix=f".{dest.name}.old-{os.getpid()}-", dir=dest.parent))
    try:
        os.replace(dest, holder / dest.name)
    except BaseException:
        shutil.rmtree(holder, ignore_errors=True)
        raise
    try:
        os.replace(tmp, dest)
    except BaseException:
        with contextlib.suppress(OSError):
            os.replace(holder / dest.name, dest)
        shutil.rmtree(holder, ignore_errors=True)
        raise
    return holder


def ensure_output_directory(dest: str | Path, info: dict | None = None, field: str = "--out"):
    """Create (or reuse) ``dest`` as a directory that slipgait writes into in place (a
    resumable sweep).  Same checks as :func:`atomic_directory`; writes the marker."""
    dest = check_output_directory(dest, field)
    try:
        dest.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(field, f"cannot create {dest}: {exc.strerror}") from None
    if not (dest / MARKER).exists():
        _write_marker(dest, info)
    return dest


@contextlib.contextmanager
def atomic_file(dest: str | Path, mode: str = "w") -> Iterator:
    """Open a temporary file beside ``dest``; rename it over ``dest`` when the block completes."""
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{dest.name}.tmp-", dir=dest.parent)
    try:
        with os.fdopen(fd, mode, newline="" if "b" not in mode else None) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        _apply_umask(Path(name), directory=False)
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
