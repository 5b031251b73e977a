"""Command-line interface: ``slipgait <command>``.

Exit statuses (documented in ``slipgait --help`` and the README):

* 0 success;
* 2 bad input (config file, option values): one line ``slipgait: error: FIELD: REASON``;
* 3 the simulation (or solver) failed: one line saying what happened, where and when;
* 130 interrupted (Ctrl-C); outputs already in place are left as they were.

An error is the only line a failing command prints on stderr: numpy's and scipy's
RuntimeWarnings (overflow or an invalid value on a solver's trial point, which the solver
rejects) are not shown; what failed is said by the error itself.  The same holds in worker
processes (``PYTHONWARNINGS``).
"""

from __future__ import annotations

import os
import sys
import warnings

EXIT_OK = 0
EXIT_USAGE = 2
EXIT_FAILED = 3
EXIT_INTERRUPTED = 130

EPILOG = """exit status: 0 success; 2 bad input (one line naming the field and the reason);
3 simulation failed (what happened, in which phase, when); 130 interrupted."""


def build_parser():
    import argparse

    from slipgait.cli import (
        bench_cmd,
        compare_cmd,
        config_cmd,
        design_cmd,
        export_cmd,
        gait_cmd,
        hop_cmd,
        report_cmd,
        slip_cmd,
        validate_cmd,
    )

    commands = [
        hop_cmd,
        gait_cmd,
        design_cmd,
        config_cmd,
        slip_cmd,
        compare_cmd,
        bench_cmd,
        export_cmd,
        validate_cmd,
        report_cmd,
    ]

    parser = argparse.ArgumentParser(
        prog="slipgait",
        description="Gait synthesis for bipedal hopping by synchronizing a multi-link biped "
        "with a SLIP (Meghdari et al., J Intell Robot Syst 2008).",
        epilog=EPILOG,
    )
    from slipgait import __version__

    parser.add_argument("--version", action="version", version=f"slipgait {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in commands:
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``slipgait`` console script; returns the exit status."""
    from slipgait.runtime import install_interrupt_handler, interrupted, note_interrupt

    install_interrupt_handler()
    note_interrupt(None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # module docstring
        return _main(argv, interrupted)


def _main(argv, interrupted) -> int:
    held = None  # a caller's own claims (main() called from Python) stay
    try:
        from slipgait.io.output import claimed_directories

        held = set(claimed_directories())
        from slipgait.errors import ConfigError, SimulationFailure

        parser = build_parser()
        args = parser.parse_args(argv)
        if args.command is None:  # a bare `slipgait`: the help, not an error
            parser.print_help()
            return EXIT_OK
        try:
            out = getattr(args, "out", None)
            if isinstance(out, str) and not out.strip():
                raise ConfigError("--out", "empty path: name an output directory")
            status = int(args.func(args) or 0)
        except ConfigError as exc:
            print(f"slipgait: error: {exc}", file=sys.stderr)
            status = EXIT_USAGE
        except SimulationFailure as exc:
            print(f"slipgait: simulation failed: {exc}", file=sys.stderr)
            status = EXIT_FAILED
        except Exception:
            if not interrupted():  # a real bug: let it show
                raise
            status = EXIT_INTERRUPTED  # compiled code turned the interrupt into another error
    except KeyboardInterrupt:
        status = EXIT_INTERRUPTED
    finally:
        if held is not None:
            _release_outputs(held)
    if interrupted():
        status = EXIT_INTERRUPTED
    if status == EXIT_INTERRUPTED:
        from slipgait.runtime import interrupt_note

        note = interrupt_note()
        print("slipgait: interrupted" + (f" ({note})" if note else ""), file=sys.stderr)
    return status


def _release_outputs(held: set) -> None:
    """End the claims this command took on its output directories (their locks; a reserved
    directory that nothing was written into is removed): ``slipgait.io.output``."""
    from slipgait.io.output import (
        claimed_directories,
        release_output_directories,
        signals_blocked,
    )

    taken = [p for p in claimed_directories() if p not in held]
    if taken:
        with signals_blocked():  # a Ctrl-C here is taken after, as the command's own
            release_output_directories(*taken)


def _interrupted_early(signum, frame) -> None:
    """Ctrl-C (or SIGTERM) before the library's handler is in place: nothing has been read or
    written yet, so end at once with the documented status and line."""
    os.write(2, b"slipgait: interrupted\n")
    os._exit(EXIT_INTERRUPTED)


def install_early_interrupt_handler() -> None:
    """The first thing the console script does (``signal`` is imported with the interpreter):
    an interrupt during the imports below (runtime's ~0.1 s) ends with exit 130, no traceback."""
    import signal

    signal.signal(signal.SIGINT, _interrupted_early)
    signal.signal(signal.SIGTERM, _interrupted_early)


def run() -> None:  # console script
    install_early_interrupt_handler()
    from slipgait.runtime import announce_compiles, install_interrupt_handler

    install_interrupt_handler()  # Ctrl-C from here on: the flag, KeyboardInterrupt, exit 130
    announce_compiles()  # a line on stderr when the kernels are compiled (first run)
    # worker processes that do not fork (a spawned pool, dask) read their filters from here
    os.environ.setdefault("PYTHONWARNINGS", "ignore::RuntimeWarning")
    status = main()
    # the command has ended and said so (its outputs are in place or untouched): an interrupt
    # from here on, during the interpreter's shutdown, changes nothing and must not turn a
    # finished run into a death by signal
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    if status == EXIT_INTERRUPTED:
        # an interrupt that compiled code swallowed can surface again while the interpreter
        # shuts down (numba/llvmlite keep it pending): end here, with the documented status
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(EXIT_INTERRUPTED)
    sys.exit(status)
