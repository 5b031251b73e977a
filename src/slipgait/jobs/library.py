"""The ``slipgait gait library`` job: one gait per speed into library.csv, library.json and
figures (:mod:`slipgait.analysis.library`)."""

from __future__ import annotations

import time
from collections.abc import Callable
from concurrent.futures import Executor
from dataclasses import replace
from pathlib import Path

import numpy as np

from slipgait.analysis.gaits import GaitRequest, gait_metrics_of
from slipgait.analysis.library import build_library, library_columns, library_fingerprint
from slipgait.analysis.periodic import find_periodic_gait
from slipgait.errors import ConfigError
from slipgait.io.config import Config
from slipgait.io.output import atomic_file, write_json
from slipgait.io.tables import ResumableTable

__all__ = ["library_speeds", "default_seed", "run_library_job", "library_summary"]


MAX_LIBRARY_SPEED = 10.0
"""m/s: the range of a gait's requested speed (GaitRequest.speed)."""


def library_speeds(start: float, stop: float, step: float) -> tuple[float, ...]:
    """Speeds from ``start`` to ``stop`` (both included) every ``step`` (m/s)."""
    for name, v in (("--from", start), ("--to", stop), ("--step", step)):
        if not np.isfinite(v):
            raise ConfigError(name, f"must be finite, got {v}")
    if not step > 0:
        raise ConfigError("--step", f"must be positive, got {step}")
    if stop < start:
        raise ConfigError("--to", f"must be at least --from ({start}), got {stop}")
    for name, v in (("--from", start), ("--to", stop)):  # GaitRequest.speed's range
        if abs(v) > MAX_LIBRARY_SPEED:
            raise ConfigError(
                name,
                f"must lie within [-{MAX_LIBRARY_SPEED:g}, {MAX_LIBRARY_SPEED:g}] m/s, got {v}",
            )
    count = (stop - start) / step + 1e-9  # a float: 1e300 speeds is no integer to print
    if count + 1 > 2000:
        raise ConfigError("--step", f"{count + 1:.3g} speeds: at most 2000 per library")
    n = int(np.floor(count)) + 1
    return tuple(round(start + k * step, 12) for k in range(n))


def default_seed(config: Config):
    """The gait the continuation starts from: the periodic gait nearest the configured
    touchdown state (``slipgait hop``'s), with its metrics on the quintic profile."""
    gopt = config.gait
    gait = find_periodic_gait(config.problem, free=gopt.free, tol=gopt.tolerance)
    problem = gait.problem
    if problem.profile.kind == "auto":
        problem = replace(problem, profile=replace(problem.profile, kind="quintic"))
    return replace(gait, problem=problem, metrics=gait_metrics_of(problem))


def library_summary(rows: list[dict], request: GaitRequest) -> dict:
    """Which speeds have a gait, the fastest one and what limits it."""
    ok = [r for r in rows if r["status"] == "ok"]
    failed = [r for r in rows if r["status"] != "ok"]
    out: dict = {
        "speeds": [float(r["speed_m_s"]) for r in rows],
        "solved": [float(r["speed_m_s"]) for r in ok],
        "failed": [{"speed_m_s": float(r["speed_m_s"]), "reason": r["reason"]} for r in failed],
        "request": {
            "hop_height_m": request.hop_height,
            "criterion": request.criterion,
            "clearance_m": request.clearance,
            "friction_limit": request.friction_limit,
            "torque_limit_Nm": request.torque_limit,
        },
    }
    if ok:
        fastest = max(ok, key=lambda r: float(r["speed_m_s"]))
        v = float(fastest["speed_m_s"])
        above = [r for r in failed if float(r["speed_m_s"]) > v]
        out["fastest"] = {
            "speed_m_s": v,
            "froude": float(fastest["froude"]),
            "binding": fastest["binding"],
            "next_failure": above[0]["reason"] if above else None,
        }
        if above:
            limit = f"the next speed fails: {above[0]['reason']}"
        else:
            limit = "the fastest speed requested; constraints binding there: " + (
                fastest["binding"] or "none"
            )
        out["fastest"]["limit"] = limit
    return out


def run_library_job(
    config: Config,
    out_dir: Path,
    speeds: tuple[float, ...],
    request: GaitRequest,
    executor: Executor | None = None,
    workers: int | None = None,
    progress: Callable[[int, int, dict], None] | None = None,
    figures: bool = True,
) -> dict:
    """Build (or resume) the library in ``out_dir``; returns library.json's content."""
    t0 = time.perf_counter()
    base = config.problem
    table = ResumableTable(
        Path(out_dir),
        "library",
        library_columns(base.chain),
        library_fingerprint(base, speeds, request),
        meta={"speeds": list(speeds)},
        command="gait library",
        id_column="library_id",
    )
    if len(table.rows()) == len(speeds):
        rows = sorted(table.rows(), key=lambda r: float(r["speed_m_s"]))
    else:
        seed = default_seed(config)
        rows = build_library(
            base, speeds, request, table, seed, executor=executor, workers=workers,
            progress=progress,
        )  # fmt: skip
    summary = library_summary(rows, request)
    summary["wall_time_s"] = time.perf_counter() - t0
    # library.csv and library.json are the table; library.json is rewritten whole
    write_json(table.directory / "library.json", {"summary": summary, "rows": rows})
    if figures:
        from slipgait.viz.library import library_figure

        (table.directory / "figures").mkdir(exist_ok=True)
        fig = library_figure(rows)
        with atomic_file(table.directory / "figures" / "library.png", "wb") as fh:
            fig.savefig(fh, format="png", dpi=fig.dpi)
    from slipgait.viz.html import read_run, render_report_html

    with atomic_file(table.directory / "report.html") as fh:
        fh.write(render_report_html(read_run(table.directory)))
    return summary
