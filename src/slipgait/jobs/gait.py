"""The ``slipgait gait`` jobs: follow a family of periodic gaits, optimize one.

:func:`run_sweep_job` runs the continuation of :mod:`slipgait.analysis.families` into the
resumable table of :mod:`slipgait.io.tables` (``sweep.csv``, ``sweep.json``) and draws
``sweep.png``; :func:`run_optimize_job` runs :func:`slipgait.analysis.optimize.optimize_gait`
and writes ``optimum.json``.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Executor
from pathlib import Path

from slipgait.analysis.families import (
    SWEEP_PARAMETERS,
    SweepSpec,
    run_sweep,
    sweep_columns,
    sweep_fingerprint,
)
from slipgait.hybrid.problem import HopProblem
from slipgait.io.output import (
    atomic_directory,
    claim_output_directory,
    register_output,
    write_json,
)
from slipgait.io.tables import ResumableTable

__all__ = ["open_sweep_table", "run_sweep_job", "run_optimize_job"]


def open_sweep_table(base: HopProblem, spec: SweepSpec, out_dir: Path) -> ResumableTable:
    """The sweep's resumable table in ``out_dir`` (created, or reopened to resume)."""
    return ResumableTable(
        Path(out_dir),
        "sweep",
        sweep_columns(base.chain),
        sweep_fingerprint(base, spec),
        meta={"parameter": spec.parameter, "values": list(spec.values), "free": list(spec.free)},
        command="gait sweep",
    )


def run_sweep_job(
    base: HopProblem,
    spec: SweepSpec,
    out_dir: Path,
    executor: Executor | None = None,
    progress: Callable[[int, int, dict], None] | None = None,
    figure: bool = True,
) -> list[dict]:
    """Sweep ``spec`` from ``base`` into ``out_dir`` (resuming what it holds); returns the
    rows in parameter order."""
    table = open_sweep_table(base, spec, out_dir)
    rows = run_sweep(base, spec, table, executor=executor, progress=progress)
    if figure:
        from slipgait.viz.families import write_sweep_figure

        write_sweep_figure(
            rows, spec.parameter, SWEEP_PARAMETERS[spec.parameter], table.directory / "sweep.png"
        )
        register_output(table.directory / "sweep.png")  # saved by matplotlib, not atomic_file
    return rows


def run_optimize_job(base: HopProblem, out_dir: Path, executor: Executor | None = None, **kw):
    """Optimize the gait of ``base`` (:func:`slipgait.analysis.optimize.optimize_gait` with
    ``kw``) and write ``out_dir/optimum.json``; returns the result.

    Raises :class:`~slipgait.analysis.optimize.InfeasibleOptimum` (exit 3, its ``result``
    written first) when no gait found meets the constraints."""
    from slipgait.analysis.optimize import InfeasibleOptimum, optimize_gait

    claim_output_directory(out_dir)  # checked and taken before the work
    result = optimize_gait(base, executor=executor, **kw)
    with atomic_directory(out_dir, {"command": "gait optimize"}) as tmp:
        write_json(tmp / "optimum.json", result)
    if not result["feasible"]:
        raise InfeasibleOptimum(result, f"; the best gait found is in {out_dir}/optimum.json")
    return result
