"""Process-level plumbing shared by every layer: worker pools, interrupts, compiled kernels.

Worker pools
------------
:func:`process_pool` is ``concurrent.futures.ProcessPoolExecutor`` whose workers end when
the process that started them ends, however it ends (a kill included): on Linux the kernel
sends them SIGKILL when the parent dies (``prctl(PR_SET_PDEATHSIG)``); elsewhere a watchdog
thread in each worker exits once its parent PID changes.  Without this a killed
``slipgait gait sweep`` left its workers running forever, holding the terminal's
stdout/stderr open (a ``| tee`` or a CI log never closes).  Workers ignore SIGINT: Ctrl-C
reaches the whole process group, and only the parent decides what it means (it shuts the pool
down and exits 130).

Interrupts
----------
:func:`install_interrupt_handler` (called first thing by the CLI) makes SIGINT and SIGTERM set
a flag before raising ``KeyboardInterrupt``.  Compiled code can swallow that exception (numba
and llvmlite turned it into a ``SystemError``, or dropped it, in 3 of 129 interrupt trials), so
code that commits results calls :func:`raise_if_interrupted` first: an interrupted run never
moves its output into place, whatever happened to the exception.

Compiled kernels
----------------
:func:`jit` is ``numba.njit(cache=True, **options)`` where numba can write its cache, and
``numba.njit(**options)`` where it cannot: numba looks for a writable ``__pycache__`` beside the
source, then ``NUMBA_CACHE_DIR`` or the user's cache directory, and raises ``RuntimeError`` ("no
locator available") at decoration time, that is on import, when none is writable (a read-only
install with a read-only home: every command failed, ``config --check`` included).  Without a
cache the kernels still work, compiled on first use in every process; one line on stderr says
so.  :func:`announce_compiles` (called by the CLI) prints one line when the first kernel is
actually compiled (numba's ``numba:compile`` event fires on a cache miss only), so the 20-40 s
of a first run are not silent.
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import os
import signal
import sys
import threading
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

__all__ = [
    "refresh_kernel_cache",
    "process_pool",
    "install_interrupt_handler",
    "interrupted",
    "raise_if_interrupted",
    "note_interrupt",
    "interrupt_note",
    "jit",
    "announce_compiles",
    "kernel_cache_available",
    "progress_bar",
]

_PR_SET_PDEATHSIG = 1
_WATCHDOG_PERIOD_S = 0.5


def _exit_with_parent(parent_pid: int) -> None:
    """Pool initializer: die with the parent; leave SIGINT to the parent."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _ANNOUNCE.clear()  # the parent has said it (a worker's compile is the parent's)
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os._exit(1)

    def watchdog() -> None:  # portable fallback (and belt and braces on Linux)
        while True:
            threading.Event().wait(_WATCHDOG_PERIOD_S)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watchdog, name="slipgait-parent-watchdog", daemon=True).start()


def process_pool(workers: int) -> ProcessPoolExecutor:
    """A process pool of ``workers`` processes that end with this process (module docstring)."""
    return ProcessPoolExecutor(
        max_workers=workers, initializer=_exit_with_parent, initargs=(os.getpid(),)
    )


_INTERRUPTED = threading.Event()


def _on_signal(signum, frame) -> None:
    _INTERRUPTED.set()
    raise KeyboardInterrupt


def _unraisable(args) -> None:
    """sys.unraisablehook: an interrupt that arrived inside a callback of compiled code
    (llvmlite's object cache while numba compiles) cannot propagate, and Python would print it
    as "Exception ignored ... Traceback"; the interrupt flag carries it instead (the command
    ends with exit 130 and its one line).  Everything else goes to Python's own hook."""
    if isinstance(args.exc_value, KeyboardInterrupt) and _INTERRUPTED.is_set():
        return
    sys.__unraisablehook__(args)


def install_interrupt_handler() -> None:
    """SIGINT and SIGTERM set the interrupt flag and raise KeyboardInterrupt (main thread);
    an interrupt raised where it cannot propagate is not printed (:func:`_unraisable`).

    Idempotent: a second call keeps a flag that the first one's handler has set.  Outside the
    main thread (signals cannot be handled there) it does nothing.
    """
    if signal.getsignal(signal.SIGINT) is _on_signal:
        return
    with contextlib.suppress(ValueError):
        signal.signal(signal.SIGINT, _on_signal)
        _INTERRUPTED.clear()
        sys.unraisablehook = _unraisable
        with contextlib.suppress(OSError):
            signal.signal(signal.SIGTERM, _on_signal)


def progress_bar():
    """A rich progress bar on stderr (description, bar, done/total, elapsed and remaining
    time) that stays on screen when it ends: the one of the long runs (design sweeps, SLIP
    maps)."""
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=Console(stderr=True),
        transient=False,
    )


def interrupted() -> bool:
    """Whether SIGINT or SIGTERM arrived since :func:`install_interrupt_handler`."""
    return _INTERRUPTED.is_set()


_NOTE: list[str] = []


def note_interrupt(text: str | None) -> None:
    """What an interrupted command kept (``hops 0..k-1 written to DIR``): the CLI's
    ``slipgait: interrupted`` line says it in parentheses; None forgets it."""
    _NOTE[:] = [] if text is None else [text]


def interrupt_note() -> str | None:
    """The text of :func:`note_interrupt`, or None."""
    return _NOTE[0] if _NOTE else None


def raise_if_interrupted() -> None:
    """Raise KeyboardInterrupt if an interrupt arrived, even one that compiled code swallowed."""
    if _INTERRUPTED.is_set():
        raise KeyboardInterrupt


def refresh_kernel_cache(
    sources, cache: Path, stamp_name: str, modules: tuple[str, ...], versions: str
) -> None:
    """Delete the numba cache files of ``modules`` (their stems) in ``cache`` when any of
    ``sources`` or ``versions`` (the library versions the kernels were compiled with) has
    changed since the stamp file ``stamp_name`` was written.

    numba's own cache keys on the source file of each jitted function only, not on the files
    whose functions and constants it compiles in, so an edit there would reuse stale machine
    code; a digest of all of them decides instead.  A read-only install leaves the cache alone
    (numba then falls back to its user cache directory)."""
    digest = hashlib.sha256(versions.encode())
    for path in sources:
        try:
            digest.update(Path(path).read_bytes())
        except OSError:
            return
    stamp = digest.hexdigest()
    stamp_file = cache / stamp_name
    try:
        if stamp_file.read_text() == stamp:
            return
    except OSError:
        pass
    try:
        cache.mkdir(exist_ok=True)
        for f in cache.iterdir():
            if f.suffix in (".nbi", ".nbc") and f.name.split(".")[0] in modules:
                f.unlink(missing_ok=True)
        tmp = stamp_file.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(stamp)
        os.replace(tmp, stamp_file)
    except OSError:
        pass


# ------------------------------------------------------------------------ compiled kernels
_ANNOUNCE = threading.Event()
_STATE = {"announced": False, "listening": False, "cache": True, "warned": False}
_LOCK = threading.Lock()

COMPILE_NOTICE = (
    "slipgait: compiling the compiled engine's kernels (the first run after an install or a "
    "change; about 30 s, cached afterwards)..."
)
NO_CACHE_WARNING = (
    "slipgait: warning: numba cannot write its kernel cache (no writable __pycache__ beside the "
    "package, NUMBA_CACHE_DIR or user cache directory): the kernels are compiled without a "
    "cache, on every run (about 30 s)"
)


def announce_compiles() -> None:
    """Print :data:`COMPILE_NOTICE` on stderr when a slipgait kernel is first compiled (not
    when it is loaded from numba's cache) in this process."""
    _ANNOUNCE.set()


def kernel_cache_available() -> bool:
    """False once a kernel could not be cached (:func:`jit` fell back to no cache)."""
    return _STATE["cache"]


def _listen_for_compiles(numba) -> None:
    from numba.core import event

    class _Notice(event.Listener):
        def on_start(self, ev) -> None:
            if not _ANNOUNCE.is_set() or _STATE["announced"]:
                return
            disp = (ev.data or {}).get("dispatcher")
            module = getattr(getattr(disp, "py_func", None), "__module__", "") or ""
            if module.startswith("slipgait"):
                _STATE["announced"] = True
                line = COMPILE_NOTICE
                if not _STATE["cache"]:
                    line = line.replace(
                        "the first run after an install or a change; about 30 s, cached afterwards",
                        "no kernel cache: on every run, about 30 s",
                    )
                print(line, file=sys.stderr, flush=True)

        def on_end(self, ev) -> None:
            pass

    event.register("numba:compile", _Notice())


def jit(**options):
    """``numba.njit(cache=True, **options)``, or without the cache where numba has nowhere to
    write it (module docstring); use as ``_jit = jit(nogil=True)`` then ``_jit(fn)``."""
    import numba

    with _LOCK:
        if not _STATE["listening"]:
            _STATE["listening"] = True
            with contextlib.suppress(ImportError, AttributeError):
                _listen_for_compiles(numba)

    def decorate(fn):
        dispatcher = numba.njit(**options)(fn)
        enable = getattr(dispatcher, "enable_caching", None)  # absent with NUMBA_DISABLE_JIT
        if enable is not None:
            try:
                enable()
            except RuntimeError:  # numba: "cannot cache function ...: no locator available"
                _STATE["cache"] = False
                if not _STATE["warned"]:
                    _STATE["warned"] = True
                    print(NO_CACHE_WARNING, file=sys.stderr, flush=True)
        return dispatcher

    return decorate
