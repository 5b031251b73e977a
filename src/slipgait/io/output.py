"""Writing results without ever destroying a user's files or leaving a half-written output.

What is slipgait's
------------------
A directory is slipgait's only if it holds the marker file :data:`MARKER`, a regular file of
JSON that says ``"written_by": "slipgait"`` and lists, in ``"manifest"``, every file and folder
slipgait wrote there (an empty file, a folder or any other text named like the marker is no
marker).  Beside ``D``, only names of the exact forms slipgait creates (``.D.tmp-PID-XXXXXXXX``,
``.D.old-PID-XXXXXXXX``: ``tempfile.mkdtemp``'s eight characters) that hold such a marker are
slipgait's temporaries; anything else (``.D.tmp-mine``, ``.D.old-2024``) is never touched.

Claims and locks
----------------
Every writer first *claims* its directory (:func:`claim_output_directory`), before any work:
the path's checks, then an exclusive ``fcntl.flock`` on ``D`` itself (created, with a
*reserved* marker, when it does not exist yet) for as long as the command writes.  A second
writer of ``D`` (replacing or in place, in any process) gets :class:`~slipgait.errors.ConfigError`
(exit 2, one line); the claim and the recovery of a killed run's leftovers are made under a
short lock of the parent directory, so two commands that start together cannot both take ``D``.
A claim ends with the command (:func:`release_output_directories`, the CLI's last step) or, for
:func:`atomic_directory`, with its block; a reserved ``D`` that nothing was written into is
removed then.

Replacing a directory
---------------------
:func:`atomic_directory` builds the new output in ``.D.tmp-PID-XXXXXXXX`` and moves it into
place when its block completes:

* ``D`` is replaced only if every entry in it is in its marker's manifest (the output of an
  earlier run, or a reserved directory); a folder holding anything else (a user's file dropped
  into an output, a folder of an older slipgait without a manifest) is refused before the work
  (exit 2), and never emptied.  The working directory, its parents, ``/`` and the home
  directory are refused, as are files, devices, pipes, symbolic links and mount points.
* A directory that slipgait did not create (an empty folder given as ``--out``, with its
  owner, mode and sticky bit, as ``/var/tmp``) is never renamed: the new files are moved *into*
  it (its marker says ``"in_place": true``), and the next run moves its own previous files out
  again.  A mount point is refused to a replacing writer (the output is built beside it and
  cannot cross file systems); in-place writers write into it.
* The swap is two renames (``D -> .D.old-PID-XXXXXXXX/D``, then the complete temporary
  ``-> D``), made with SIGINT and SIGTERM blocked, so a Ctrl-C or a SIGTERM during the swap
  is taken once it is complete: the outcome is the old ``D`` intact or the new ``D`` complete.
  A SIGKILL between them leaves the complete temporary (it holds ``.complete``) and the old
  copy; the next command that claims ``D`` finishes the swap first.
* If the block raises, the temporary is removed and ``D`` is untouched; on an interrupt the
  block's ``on_interrupt`` may write a summary of what finished into it, and that partial
  result is kept: in ``D``'s place, or in ``D.partial`` where ``D`` holds a complete earlier
  output (a run of many hops keeps its finished hops, and never replaces a complete result).
  A temporary left by a SIGKILL that holds more than its marker is kept as ``D.partial`` (or
  ``D.partial-2``, ...) by the next command for ``D``, which says so in a warning line.
* A disk that fills up (ENOSPC, EDQUOT) or a read-only file system while the output is built
  is one line (exit 2) saying that ``D`` is as it was (and that what was written is kept in
  ``D.partial``).
* Files and folders get the permissions the user's umask gives (``tempfile`` makes them
  private, 0600/0700).

Writing in place
----------------
:func:`ensure_output_directory` claims ``D`` for a writer that adds to it (a resumable sweep,
a design study, ``slipgait report``); every file written there with :func:`atomic_file` is
added to the manifest, so the directory stays replaceable by a later run.

Files
-----
:func:`atomic_file` writes beside the destination and renames over it when complete; a reader
never sees a partial file, and a kill mid-write leaves the old file as it was.
"""

from __future__ import annotations

import contextlib
import csv
import errno
import fcntl
import json
import math
import os
import re
import shutil
import signal
import stat
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from slipgait.errors import ConfigError
from slipgait.runtime import interrupted, note_interrupt, raise_if_interrupted

__all__ = [
    "MARKER",
    "atomic_directory",
    "atomic_file",
    "check_output_directory",
    "check_output_file",
    "claim_output_directory",
    "claimed_directories",
    "ensure_output_directory",
    "read_marker",
    "recover_output_directory",
    "register_output",
    "release_output_directories",
    "signals_blocked",
    "write_csv",
    "write_json",
    "to_jsonable",
]

MARKER = ".slipgait-output"
"""File in every output directory slipgait writes (module docstring): its manifest says what
slipgait wrote there, and only such a directory is ever replaced."""
_COMPLETE = ".complete"
"""File in a temporary output folder once it is complete and ready to be swapped in."""
_MAX_NAME = 200
"""Longest output directory name: the temporary names add about 30 characters to it and most
file systems allow 255 bytes per name."""
_NAME_MAX = 255
"""Bytes per path component that (almost) every file system allows."""
_PATH_MAX = 3900
"""Bytes of a whole output path: Linux's PATH_MAX is 4096, and the temporary's name (``.D.tmp-``
and 20 more) and the deepest file slipgait writes inside (``figures/`` and a name: under 100
bytes) add to it, so a longer path would fail only when the finished output is moved in."""
_MARKER_MAX_BYTES = 64 << 20
"""A marker larger than this is no marker (a manifest of a million entries is ~40 MB)."""
_PARENT_LOCK_WAIT_S = 30.0
"""How long a claim waits for another claim in the same parent directory (a claim holds that
lock for milliseconds: the checks, a recovery, a mkdir)."""
_FULL_DISK = (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EFBIG)
"""Errors of a write that say the disk, not the input, is at fault (module docstring)."""


def _temp_pattern(name: str) -> re.Pattern:
    """Names slipgait gives the temporaries of the output directory ``name``: ``tempfile``'s
    eight characters after ``.NAME.tmp-PID-`` or ``.NAME.old-PID-``."""
    return re.compile(rf"^\.{re.escape(name)}\.(tmp|old)-(\d+)-[a-z0-9_]{{8}}$")


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _apply_umask(path: Path, directory: bool) -> None:
    mode = (0o777 if directory else 0o666) & ~_umask()
    with contextlib.suppress(OSError):
        os.chmod(path, mode)


@contextlib.contextmanager
def signals_blocked() -> Iterator[None]:
    """SIGINT and SIGTERM held back for the block: one that arrives meanwhile is taken, by the
    handler that was in place, once the block has ended.

    In the main thread the handlers are swapped for one that only records the signal: a mask
    (``signal.pthread_sigmask``) would not do, because Python runs its handlers in the main
    thread whichever thread the kernel delivered the signal to, and the threads of numba,
    OpenBLAS or a watchdog leave it unblocked.  Elsewhere (no handler can be set there) the
    thread's mask."""
    sigs = (signal.SIGINT, signal.SIGTERM)
    if threading.current_thread() is not threading.main_thread():
        old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, set(sigs))
        try:
            yield
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
        return
    pending: list[int] = []
    old = {s: signal.getsignal(s) for s in sigs}
    for s in sigs:
        signal.signal(s, lambda signum, frame: pending.append(signum))
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler if handler is not None else signal.SIG_DFL)
        if pending:
            handler = old[pending[0]]
            if callable(handler):
                handler(pending[0], None)
            elif handler == signal.SIG_DFL:
                os.kill(os.getpid(), pending[0])


# ------------------------------------------------------------------------------ the marker
def read_marker(directory: Path) -> dict | None:
    """The marker of ``directory`` as a dict, or None where it has none: a missing marker, an
    empty file, a folder, a link or any text that is not slipgait's JSON object."""
    path = Path(directory) / MARKER
    try:
        st = os.lstat(path)
        if not stat.S_ISREG(st.st_mode) or st.st_size > _MARKER_MAX_BYTES:
            return None
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError):
        return None
    if not isinstance(record, dict) or record.get("written_by") != "slipgait":
        return None
    manifest = record.get("manifest")
    if manifest is not None and (
        not isinstance(manifest, list) or not all(isinstance(m, str) for m in manifest)
    ):
        return None
    return record


def _write_marker(directory: Path, record: dict) -> None:
    """Write the marker atomically (beside it, then renamed over it)."""
    record = {"written_by": "slipgait", **record, "pid": os.getpid()}
    tmp = directory / f".{MARKER}.tmp-{os.getpid()}"
    tmp.write_text(json.dumps(to_jsonable(record), indent=1) + "\n", encoding="utf-8")
    _apply_umask(tmp, directory=False)
    os.replace(tmp, directory / MARKER)


def _walk(directory: Path) -> list[str]:
    """Every file, folder and link under ``directory`` (POSIX relative paths), the marker and
    the completion flag at the top left out."""
    out = []
    for root, dirs, files in os.walk(directory):
        rel_root = os.path.relpath(root, directory)
        for name in dirs + files:
            rel = name if rel_root == "." else f"{rel_root}/{name}"
            if rel not in (MARKER, _COMPLETE):
                out.append(rel.replace(os.sep, "/"))
    return sorted(out)


_ATOMIC_TEMP = re.compile(r"^\.(.+)\.tmp-[a-z0-9_]{8}$")
"""A temporary that :func:`atomic_file` leaves beside ``NAME`` when it is killed: mkstemp's
eight characters after ``.NAME.tmp-``."""
_MARKER_TEMP = re.compile(rf"^\.{re.escape(MARKER)}\.tmp-\d+$")
"""The temporary of :func:`_write_marker` (``..slipgait-output.tmp-PID``)."""


def foreign_entries(directory: Path, record: dict | None) -> list[str]:
    """Entries of ``directory`` that its manifest does not list (the marker's folders of listed
    files count as listed, and so do the temporaries :func:`atomic_file` leaves beside a listed
    file when it is killed); all of them for a marker without a manifest."""
    manifest = set((record or {}).get("manifest") or [])
    folders = {m.rsplit("/", 1)[0] for m in manifest if "/" in m}
    for f in list(folders):
        parts = f.split("/")
        folders.update("/".join(parts[:k]) for k in range(1, len(parts)))
    foreign = []
    for rel in _walk(directory):
        if rel in manifest or rel in folders:
            continue
        head, _, base = rel.rpartition("/")
        full = Path(directory) / rel
        if _regular_file(full):  # only a file of exactly these forms is a killed write's
            m = _ATOMIC_TEMP.match(base)
            if m and (f"{head}/{m.group(1)}" if head else m.group(1)) in manifest:
                continue
            if not head and _MARKER_TEMP.match(base):
                continue
        foreign.append(rel)
    return foreign


def _regular_file(path: Path) -> bool:
    try:
        return stat.S_ISREG(os.lstat(path).st_mode)
    except OSError:
        return False


# ----------------------------------------------------------------------------- path checks
def _resolved(text: str, field: str) -> Path:
    """``text`` as an absolute path (the parent's symbolic links resolved), its components and
    its length checked before any system call sees it (ENAMETOOLONG is an error message, not a
    traceback)."""
    if not text.strip():
        raise ConfigError(field, "empty path: name an output")
    if "\0" in text:
        raise ConfigError(field, "the path contains a NUL character")
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        # a name of undecodable bytes (os.fsdecode's surrogates) cannot go into the UTF-8 of
        # summary.json, report.html or the marker: refused up front, not after the run
        raise ConfigError(
            field, f"the path {text!r} is not valid UTF-8: give a name in UTF-8"
        ) from None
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


def _probe_write(path: Path, field: str) -> None:
    """Create and remove a file beside ``path`` (in its nearest existing ancestor): a parent
    that takes no file (``/proc``, ``/sys``, a read-only mount, even for root, whom
    ``os.access`` lets through) is refused before the work, not when the result is written."""
    probe = path.parent
    while not probe.exists():
        probe = probe.parent
    try:
        fd, name = tempfile.mkstemp(prefix=".slipgait-probe-", dir=probe)
    except OSError as exc:
        raise ConfigError(field, f"cannot write into {probe}: {exc.strerror}") from None
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(name)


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
        _probe_write(path, field)
    except OSError as exc:
        raise ConfigError(field, f"cannot use {path}: {exc.strerror}") from None
    return path


def check_output_directory(
    dest: str | os.PathLike, field: str = "--out", replace: bool = True
) -> Path:
    """Validate ``dest`` as an output directory slipgait may create, replace (``replace``) or
    write into (not ``replace``): the module docstring's rules, without touching anything.

    Returns the absolute path (symbolic links in the parent resolved).  Raises
    :class:`~slipgait.errors.ConfigError` (exit 2) naming ``field`` when ``dest`` is empty,
    the working directory, a parent of it, ``/`` or the home directory, an existing file,
    device, pipe, link or mount point, a non-empty folder without slipgait's marker, one whose
    entries are not all in its manifest (``replace``), or has a parent that is not a
    directory or cannot be written.  :func:`claim_output_directory` makes these checks and
    takes the directory; call that before the work starts.
    """
    path = _checked_path(dest, field)
    _check_contents(path, field, replace)
    return path


def _check_contents(path: Path, field: str, replace: bool) -> None:
    try:
        _check_existing(path, field, replace)
    except OSError as exc:
        raise ConfigError(field, f"cannot use {path}: {exc.strerror}") from None


def _checked_path(dest: str | os.PathLike, field: str, in_cwd: bool = False) -> Path:
    text = os.fspath(dest)
    if isinstance(text, bytes):
        text = os.fsdecode(text)
    if not text.strip():
        raise ConfigError(field, "empty path: name an output directory")
    path = _resolved(text, field)
    size = len(os.fsencode(path.name))
    if size > _MAX_NAME:
        raise ConfigError(field, f"the directory name is {size} bytes long (at most {_MAX_NAME})")
    cwd = Path.cwd().resolve()
    if path == Path("/") or path.parent == path:
        raise ConfigError(field, f"{text!r} is the root directory: refusing to replace it")
    if in_cwd:  # `slipgait report .`: written into, never replaced
        return path
    if path == cwd or path in cwd.parents:
        raise ConfigError(
            field, f"{text!r} is the working directory or one of its parents: refusing"
        )
    with contextlib.suppress(RuntimeError, KeyError, OSError):
        if path == Path.home().resolve():
            raise ConfigError(field, f"{text!r} is the home directory: refusing")
    return path


def _check_existing(path: Path, field: str, replace: bool = True) -> None:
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
        record = read_marker(path)
        if entries and record is None:
            why = f"its {MARKER} is not slipgait's" if MARKER in entries else f"no {MARKER}"
            raise ConfigError(
                field,
                f"{path} is a non-empty directory that slipgait did not write ({why}): "
                "choose another directory or empty it",
            )
        if record is not None and replace:
            if record.get("manifest") is None:
                raise ConfigError(
                    field,
                    f"{path} was written by an older slipgait (its {MARKER} has no manifest "
                    "of what it wrote): remove it or choose another directory",
                )
            foreign = foreign_entries(path, record)
            if foreign:
                shown = ", ".join(foreign[:3]) + (" ..." if len(foreign) > 3 else "")
                raise ConfigError(
                    field,
                    f"{path} holds {len(foreign)} entries slipgait did not write ({shown}): "
                    "it is never replaced with them; move them out or choose another directory",
                )
        if replace:
            with contextlib.suppress(OSError):
                if os.stat(path).st_dev != os.stat(path.parent).st_dev:
                    raise ConfigError(
                        field,
                        f"{path} is a mount point: an output is built beside it and moved "
                        "in, which cannot cross file systems; give a folder inside it",
                    )
        if not os.access(path, os.W_OK | os.X_OK):
            raise ConfigError(field, f"{path} is not writable")
        if not replace:  # written into in place: its parent is not written
            return
    _writable_parent(path, field)


# ---------------------------------------------------------------------------------- claims
@dataclass
class _Claim:
    fd: int
    created: bool  # slipgait made D (reserved) for this claim
    in_place: bool  # D is not slipgait's own folder: files are moved into it, never it
    thread: int  # the thread that claimed it: only that one claims it again
    made: list[Path]  # parents that the claim created (removed with a reserved DIR)


_CLAIMS: dict[Path, _Claim] = {}


@contextlib.contextmanager
def _parent_lock(parent: Path, field: str) -> Iterator[None]:
    """A short exclusive lock of the parent directory: claims and recoveries of outputs in it
    are made one at a time (module docstring).  Where the parent cannot be opened (no read
    permission), none."""
    try:
        fd = os.open(parent, os.O_RDONLY | os.O_DIRECTORY)
    except OSError:
        yield
        return
    try:
        deadline = time.monotonic() + _PARENT_LOCK_WAIT_S
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() > deadline:
                    raise ConfigError(
                        field, f"{parent} stays locked by another slipgait command"
                    ) from None
                time.sleep(0.01)
            except OSError:  # a file system without flock: no lock
                break
        yield
    finally:
        os.close(fd)


def _busy(path: Path, field: str) -> ConfigError:
    return ConfigError(
        field,
        f"{path} is being written by another slipgait command: wait for it to end or "
        "choose another directory",
    )


def _lock_directory(path: Path, field: str) -> int:
    """An open descriptor of ``path`` holding its exclusive flock; ConfigError when another
    command holds it."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW)
    except OSError as exc:
        raise ConfigError(field, f"cannot open {path}: {exc.strerror}") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise _busy(path, field) from None
    except OSError:  # no flock on this file system: the claim goes on without the lock
        pass
    try:  # the lock is on the inode that `path` names now, not one swapped out meanwhile
        held, named = os.fstat(fd), os.lstat(path)
        same = (held.st_dev, held.st_ino) == (named.st_dev, named.st_ino)
    except OSError:
        same = False
    if not same:
        os.close(fd)
        raise ConfigError(
            field, f"{path} was replaced by another slipgait command meanwhile: run again"
        )
    return fd


def claim_output_directory(
    dest: str | os.PathLike,
    field: str = "--out",
    replace: bool = True,
    info: dict | None = None,
    create: bool = True,
    in_cwd: bool = False,
) -> Path:
    """Check ``dest`` (:func:`check_output_directory`) and take it for this process: an
    exclusive flock on it for as long as the claim lasts (module docstring).  A missing
    ``dest`` is created with a *reserved* marker (``create``; else ConfigError).  Claiming a
    directory this process holds already returns at once.  Call it before the work starts;
    :func:`release_output_directories` ends it.  ``in_cwd``: the working directory may be
    ``dest`` (``slipgait report .``; never with ``replace``).  Returns the absolute path.
    """
    path = _checked_path(dest, field, in_cwd and not replace)
    if path in _CLAIMS:
        if _CLAIMS[path].thread != threading.get_ident():
            raise _busy(path, field)
        if replace:
            _check_contents(path, field, True)
        return path
    if not (os.path.isdir(path) and not replace):  # an in-place DIR's parent is not written
        _writable_parent(path, field)
    made = [a for a in [path.parent, *path.parent.parents] if not os.path.lexists(a)]
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(field, f"cannot create {path.parent}: {exc.strerror}") from None
    try:
        return _claim(path, field, replace, info, create, made)
    except BaseException:
        for folder in made:  # the parents this claim made, deepest first, if still empty
            with contextlib.suppress(OSError):
                os.rmdir(folder)
        raise


def _claim(path: Path, field: str, replace: bool, info, create: bool, made: list) -> Path:
    with _parent_lock(path.parent, field):
        if os.path.lexists(path) and not _fill_pending(path):
            _check_contents(path, field, replace)  # refused: nothing recovered
        recover_output_directory(path)
        created = False
        if not os.path.lexists(path) and not create:
            raise ConfigError(field, f"{path} is not a directory")
        with signals_blocked():  # a folder made here gets its marker: never a bare one
            if not os.path.lexists(path):
                try:
                    os.mkdir(path)
                    created = True
                except FileExistsError:
                    pass
                except OSError as exc:
                    raise ConfigError(field, f"cannot create {path}: {exc.strerror}") from None
            fd = _lock_directory(path, field)
            try:
                if created:
                    _apply_umask(path, directory=True)
                    _write_marker(path, {**(info or {}), "role": "reserved", "manifest": []})
                else:
                    _check_contents(path, field, replace)
            except BaseException as exc:
                os.close(fd)
                if created:
                    shutil.rmtree(path, ignore_errors=True)
                if isinstance(exc, OSError):  # a full disk, a quota, a read-only mount
                    raise ConfigError(field, f"cannot write into {path}: {exc.strerror}") from None
                raise
    record = read_marker(path)
    in_place = bool(record.get("in_place")) if record is not None else True
    _CLAIMS[path] = _Claim(fd, created, in_place, threading.get_ident(), made)
    return path


def claimed_directories() -> list[Path]:
    """The directories this process claims now (:func:`claim_output_directory`)."""
    return list(_CLAIMS)


def release_output_directories(*paths: Path) -> None:
    """End the claims on ``paths`` (all of this process's claims without arguments); a
    reserved directory that nothing was written into is removed."""
    for path in list(paths or _CLAIMS):
        claim = _CLAIMS.pop(Path(path), None)
        if claim is None:
            continue
        with contextlib.suppress(OSError):
            record = read_marker(path)
            if (
                claim.created
                and record is not None
                and record.get("role") == "reserved"
                and os.listdir(path) == [MARKER]
            ):
                os.unlink(Path(path) / MARKER)
                os.rmdir(path)
                for folder in claim.made:
                    os.rmdir(folder)  # deepest first; stops at the first one that holds more
        with contextlib.suppress(OSError):
            os.close(claim.fd)


def register_output(dest: Path) -> None:
    """Add ``dest``, a file this process wrote into a directory it claims, to that directory's
    manifest (:func:`atomic_file` does it for every file; call it for a file written another
    way, a figure saved by matplotlib)."""
    dest = Path(dest).absolute()
    with _REGISTER_LOCK:  # a read-modify-write of the marker: one thread at a time
        _register_locked(dest)


_REGISTER_LOCK = threading.Lock()


def _register_locked(dest: Path) -> None:
    for root in list(_CLAIMS):
        try:
            rel = dest.relative_to(root)
        except ValueError:
            continue
        record = read_marker(root)
        if record is None:
            return
        manifest = set(record.get("manifest") or [])
        name = rel.as_posix()
        if name not in manifest and name != MARKER:
            record["manifest"] = sorted(manifest | {name})
            _write_marker(root, record)
        return


# -------------------------------------------------------------------------------- recovery
def _live(path: Path) -> bool:
    """Whether the temporary ``path`` may still be in use: its flock is held (every writer
    locks its temporary while it builds it).  The process ID in the name is not asked: a dead
    run's PID may be alive again (a container's PID 1).  A holder is never locked; it is only
    looked at under the parent's lock, which its swap holds too."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW)
    except OSError:
        return True
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    except OSError:
        pass
    finally:
        os.close(fd)
    return False


def _fill_pending(dest: Path) -> bool:
    """Whether a killed run left its moves into ``dest`` half done (a complete temporary that
    fills in place): ``dest`` may then lack its marker until the recovery finishes them."""
    pattern = _temp_pattern(dest.name)
    with contextlib.suppress(OSError):
        for name in os.listdir(dest.parent):
            m = pattern.match(name)
            if m and m.group(1) == "tmp":
                path = dest.parent / name
                record = read_marker(path)
                if (
                    record is not None
                    and record.get("in_place")
                    and (path / _COMPLETE).is_file()
                    and not _live(path)
                ):
                    return True
    return False


def _free_partial_name(dest: Path) -> Path:
    for k in range(1, 10_000):
        candidate = dest.with_name(f"{dest.name}.partial" + ("" if k == 1 else f"-{k}"))
        if not os.path.lexists(candidate):
            return candidate
    raise ConfigError("--out", f"too many {dest.name}.partial folders beside it")


def _keep_partial(tmp: Path, dest: Path, why: str) -> Path:
    """Keep the temporary ``tmp`` as ``D.partial`` (marked as slipgait's partial result)."""
    record = read_marker(tmp) or {}
    record.update(role="partial", manifest=_walk(tmp), partial_reason=why)
    _write_marker(tmp, record)
    with contextlib.suppress(FileNotFoundError):
        os.unlink(tmp / _COMPLETE)
    target = _free_partial_name(dest)
    os.rename(tmp, target)
    return target


def recover_output_directory(dest: Path) -> None:
    """Finish or undo a swap into ``dest`` that a killed run left half done; keep a killed
    run's partial result as ``D.partial`` (with a warning line); remove the other temporaries
    of runs that are no longer alive.  Only names of slipgait's exact forms that hold its
    marker are touched (module docstring)."""
    dest = Path(dest)
    parent = dest.parent
    try:
        names = os.listdir(parent)
    except OSError:
        return
    pattern = _temp_pattern(dest.name)
    tmps, holders = [], []
    for name in sorted(names):
        m = pattern.match(name)
        if not m:
            continue
        path = parent / name
        if _live(path):
            continue
        with contextlib.suppress(OSError):  # a fill killed after its last move: only the flag
            if os.listdir(path) == [_COMPLETE] and os.path.getsize(path / _COMPLETE) == 0:
                shutil.rmtree(path, ignore_errors=True)
                continue
        record = read_marker(path)
        if record is None:
            continue
        if m.group(1) == "tmp" and record.get("role") in ("building", "complete"):
            tmps.append((path, record))
        elif m.group(1) == "old" and record.get("role") == "holder":
            holders.append(path)
    complete = [(t, r) for t, r in tmps if (t / _COMPLETE).is_file()]
    if complete:
        tmp, record = complete[0]
        holder = holders[0] if holders else None
        if not os.path.lexists(dest):  # the kill came between the two renames
            os.rename(tmp, dest)
            with contextlib.suppress(FileNotFoundError):
                os.unlink(dest / _COMPLETE)
            tmps.remove(complete[0])
        elif record.get("in_place") and dest.is_dir():  # the kill came amid the moves
            try:
                used = _fill(tmp, dest, holder, resume=True)
                shutil.rmtree(used, ignore_errors=True)
                tmps.remove(complete[0])
            except _FillRefused:  # kept below as DIR.partial; dest is the old output again
                pass
    elif not os.path.lexists(dest):
        for holder in holders:  # no new copy: the old one goes back
            if os.path.isdir(holder / dest.name):
                os.rename(holder / dest.name, dest)
                break
    for tmp, _record in tmps:
        if (tmp / _COMPLETE).is_file() or _walk(tmp):
            kept = _keep_partial(tmp, dest, "a run was killed before it finished")
            print(
                f"slipgait: warning: a run for {dest} was killed before it finished; what it "
                f"had written is kept in {kept}",
                file=sys.stderr,
            )
        else:
            shutil.rmtree(tmp, ignore_errors=True)
    for holder in holders:
        if os.path.lexists(dest):
            shutil.rmtree(holder, ignore_errors=True)


# ------------------------------------------------------------------------------ the swap
def _new_holder(dest: Path) -> Path:
    holder = Path(tempfile.mkdtemp(prefix=f".{dest.name}.old-{os.getpid()}-", dir=dest.parent))
    _write_marker(holder, {"role": "holder", "of": dest.name})
    return holder


def _swap(tmp: Path, dest: Path) -> Path | None:
    """Move the complete ``tmp`` to ``dest`` (signals blocked by the caller); an existing
    ``dest`` goes into a holder folder first (returned, to be removed).  If a rename fails,
    ``dest`` is as it was."""
    if not os.path.lexists(dest):
        os.rename(tmp, dest)
        return None
    holder = _new_holder(dest)
    try:
        os.replace(dest, holder / dest.name)
    except BaseException:
        shutil.rmtree(holder, ignore_errors=True)
        raise
    try:
        os.replace(tmp, dest)
    except BaseException:
        try:
            os.replace(holder / dest.name, dest)
        except OSError:  # the old copy stays in its holder: the next claim puts it back
            raise ConfigError(
                "--out",
                f"{dest} could not be swapped in; the previous output is kept in {holder}",
            ) from None
        shutil.rmtree(holder, ignore_errors=True)
        raise
    return holder


class _FillRefused(Exception):
    """A fill resumed after a kill found entries in ``dest`` that are not the old output's."""


def _fill(tmp: Path, dest: Path, holder: Path | None = None, resume: bool = False) -> Path:
    """Move the complete ``tmp``'s entries into ``dest``, a directory slipgait did not create
    (never renamed: its owner and mode stay).  ``dest``'s previous slipgait files (its old
    manifest's) go to a holder first (returned, to be removed); the marker moves last.  Safe to
    resume after a kill (``resume``): while every entry of ``tmp`` is still there, nothing new
    has moved in; an entry of ``dest`` that the old manifest does not list (a file the user
    added meanwhile) stops it: what had moved out goes back and :class:`_FillRefused` says so."""
    new = [n for n in sorted(os.listdir(tmp)) if n not in (MARKER, _COMPLETE)]
    listed = {m.split("/", 1)[0] for m in (read_marker(tmp) or {}).get("manifest", [])}
    if holder is None:
        holder = _new_holder(dest)
    old_dir = holder / dest.name
    old_dir.mkdir(exist_ok=True)
    if set(new) >= listed:  # nothing of the new output moved in yet
        old = read_marker(dest) or read_marker(old_dir) or {}
        old_top = {m.split("/", 1)[0] for m in old.get("manifest") or []}
        present = [n for n in sorted(os.listdir(dest)) if n != MARKER]
        foreign = [
            n
            for n in present
            if n not in old_top and not (_regular_file(dest / n) and _MARKER_TEMP.match(n))
        ]
        if foreign:  # (a resume only: a commit checks before it starts)
            for name in sorted(os.listdir(old_dir)):
                os.rename(old_dir / name, dest / name)
            raise _FillRefused(", ".join(foreign[:3]))
        for name in present:
            os.rename(dest / name, old_dir / name)
        if os.path.lexists(dest / MARKER):
            os.rename(dest / MARKER, old_dir / MARKER)
    elif not resume:
        raise RuntimeError("slipgait: a fill in progress cannot restart")  # pragma: no cover
    for name in new:
        os.rename(tmp / name, dest / name)
    os.rename(tmp / MARKER, dest / MARKER)  # the commit: dest is the new output from here
    shutil.rmtree(tmp, ignore_errors=True)  # (a kill here leaves only .complete in it)
    return holder


def _commit(
    tmp: Path, dest: Path, field: str, in_place: bool, tmp_fd: int, interrupted: bool = False
) -> Path | None:
    """Move the complete ``tmp`` into place (signals blocked by the caller); returns the holder
    of the old copy, to be removed.  A ``dest`` that gained foreign files during the run is
    left as it is, and the new output kept as ``D.partial`` (ConfigError saying so)."""
    record = read_marker(tmp) or {}
    record.update(role="complete", manifest=_walk(tmp), in_place=in_place)
    if interrupted:
        record["interrupted"] = True
    _write_marker(tmp, record)
    (tmp / _COMPLETE).write_text("", encoding="utf-8")
    try:
        _check_existing(dest, field, replace=True)
    except ConfigError as exc:
        kept = _keep_partial(tmp, dest, "the destination changed during the run")
        raise ConfigError(field, f"{exc.reason}; this run's output is kept in {kept}") from None
    if in_place and os.path.isdir(dest):
        holder = _fill(tmp, dest)
    else:
        holder = _swap(tmp, dest)
        claim = _CLAIMS.get(dest)
        if claim is not None:  # the lock follows the new directory's inode (tmp's descriptor)
            with contextlib.suppress(OSError):
                os.close(claim.fd)
            claim.fd = os.dup(tmp_fd)
            claim.created = False
    with contextlib.suppress(FileNotFoundError):
        os.unlink(dest / _COMPLETE)
    final = read_marker(dest) or record
    final["role"] = "output"
    _write_marker(dest, final)
    return holder


def _disk_error(exc: OSError, dest: Path, field: str, kept: str = "") -> ConfigError:
    return ConfigError(
        field,
        f"cannot write the output: {exc.strerror or exc} (errno {exc.errno}); "
        f"{dest} is as it was{kept}",
    )


@contextlib.contextmanager
def atomic_directory(
    dest: str | Path,
    info: dict | None = None,
    field: str = "--out",
    on_interrupt: Callable[[Path], str | None] | None = None,
) -> Iterator[Path]:
    """Build a directory in a temporary place and move it to ``dest`` when complete.

    ``dest`` is claimed first (:func:`claim_output_directory`; ConfigError, exit 2, for a
    destination that may not be replaced); ``info`` goes into the marker.  When the block is
    interrupted (KeyboardInterrupt: SIGINT or SIGTERM), ``on_interrupt(tmp)`` is called with
    signals blocked; if it returns a text (what was kept: ``hops 0..K``), what the block had
    written is kept before the interrupt goes on: it takes ``dest``'s place, or, where
    ``dest`` holds a complete earlier output, goes to ``D.partial`` beside it (module
    docstring); the interrupt's line says where.  A full disk while the block writes keeps
    what it had written the same way.  The claim ends with the block.
    """
    dest = claim_output_directory(dest, field, replace=True, info=info)
    claim = _CLAIMS[dest]
    try:
        try:
            tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}.tmp-{os.getpid()}-", dir=dest.parent))
        except OSError as exc:
            raise ConfigError(field, f"cannot write into {dest.parent}: {exc.strerror}") from None
        tmp_fd = _lock_directory(tmp, field)
        done = False  # tmp is in place (or kept aside): never removed from here on
        holder = None
        try:
            try:
                _apply_umask(tmp, directory=True)
                _write_marker(tmp, {**(info or {}), "role": "building"})
                yield tmp
                raise_if_interrupted()  # an interrupt that compiled code swallowed still counts
            except BaseException as exc:
                full = isinstance(exc, OSError) and exc.errno in _FULL_DISK
                if not (full or isinstance(exc, KeyboardInterrupt) or interrupted()):
                    raise
                with signals_blocked():  # an interrupt, its compiled-code form, a full disk
                    kept = None if full or on_interrupt is None else on_interrupt(tmp)
                    where = None
                    if kept is not None and _is_complete_output(dest):
                        where = _keep_partial(tmp, dest, "interrupted")  # the old one stays
                    elif kept is not None:
                        with _parent_lock(dest.parent, field):
                            holder = _commit(tmp, dest, field, claim.in_place, tmp_fd, True)
                        where = dest
                    elif full and _walk(tmp):
                        where = _keep_partial(tmp, dest, "the disk was full")
                    done = where is not None
                    if kept is not None:  # said before a pending signal can raise
                        note_interrupt(f"{kept} written to {where}")
                if full:
                    kept_text = f"; what it had written is kept in {where}" if where else ""
                    raise _disk_error(exc, dest, field, kept_text) from None
                raise
            with signals_blocked():  # a signal is taken once the swap is whole
                with _parent_lock(dest.parent, field):  # no claim sees the swap half done
                    holder = _commit(tmp, dest, field, claim.in_place, tmp_fd)
                done = True
        except OSError as exc:
            if not done:
                shutil.rmtree(tmp, ignore_errors=True)
            if exc.errno in _FULL_DISK:
                raise _disk_error(exc, dest, field) from None
            raise
        except BaseException:
            if not done:
                shutil.rmtree(tmp, ignore_errors=True)
            raise
        finally:
            os.close(tmp_fd)
            if holder is not None:  # the old copy, once the new one is in place
                shutil.rmtree(holder, ignore_errors=True)
    finally:
        release_output_directories(dest)


def _is_complete_output(dest: Path) -> bool:
    """Whether ``dest`` holds a complete earlier output (not reserved, not interrupted)."""
    record = read_marker(dest)
    return (
        record is not None
        and record.get("role") == "output"
        and not record.get("interrupted")
        and bool(record.get("manifest"))
    )


def ensure_output_directory(dest: str | Path, info: dict | None = None, field: str = "--out"):
    """Claim ``dest`` as a directory that slipgait writes into in place (a resumable sweep, a
    design study): created if missing, refused if it is a non-empty folder slipgait did not
    write.  Its marker is kept (or written, with an empty manifest), and every file written
    into it with :func:`atomic_file` is added to the manifest.  Returns the absolute path."""
    dest = claim_output_directory(dest, field, replace=False, info=info)
    record = read_marker(dest)
    try:
        if record is None:  # an empty folder that slipgait did not create
            _write_marker(
                dest, {**(info or {}), "role": "output", "in_place": True, "manifest": []}
            )
        elif record.get("role") == "reserved" or record.get("manifest") is None:
            record.update(info or {})
            record["role"] = "output"
            record.setdefault("manifest", [])  # an older marker: what is there stays unlisted
            _write_marker(dest, record)
    except OSError as exc:
        raise ConfigError(field, f"cannot write into {dest}: {exc.strerror}") from None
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
        if _CLAIMS:
            register_output(dest)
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
