"""The ``slipgait compare`` job: the SLIP method beside Kajita's pattern, at one gait or at
several speeds (each folder of ``out_dir`` one speed), written through :mod:`slipgait.io`."""

from __future__ import annotations

import math
import os
import platform
import time
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path

from slipgait.errors import ConfigError, SimulationFailure
from slipgait.hybrid.problem import HopProblem
from slipgait.io.config import Config
from slipgait.io.results import load_gait

__all__ = ["run_compare_job", "machine_info"]


def _main_problem(config: Config, gait_path: str | None) -> tuple[HopProblem, dict]:
    """The SLIP method's hop for a run without --speed, and a record of where it came from."""
    base = config.problem
    if gait_path is not None:
        td, tf = load_gait(gait_path, base.chain.n)
        problem = replace(base, touchdown=td, target=None, flight_time=tf)
        return problem, {"source": str(gait_path), "flight_time_s": tf}
    if not config.gait.solve:
        return replace(base, target=None), {"source": "configured touchdown state (no solve)"}
    from slipgait.analysis.periodic import find_periodic_gait

    t0 = time.perf_counter()
    gait = find_periodic_gait(base, free=config.gait.free, tol=config.gait.tolerance)
    return gait.problem, _gait_info(gait, "solved (find_periodic_gait)", t0)


def _gait_info(gait, source: str, t0: float) -> dict:
    return {
        "source": source,
        "flight_time_s": gait.flight_time,
        "residual": gait.residual,
        "free": list(gait.free),
        "flight_profile": gait.problem.profile.resolved,
        "solve_wall_time_s": time.perf_counter() - t0,
        "map_evaluations": gait.map_evaluations,
    }


def machine_info() -> dict:
    """Date, host and library versions for the records (the README table quotes them)."""
    import numpy
    import scipy

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        load = os.getloadavg()
    except OSError:
        load = None
    return {
        "date_utc": datetime.now(UTC).strftime("%Y-%m-%d %H:%M"),
        "cpu": cpu,
        "nproc": os.cpu_count(),
        "load_average": None if load is None else [round(v, 2) for v in load],
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
    }


def _speed_folder(speed: float) -> str:
    return f"v{speed:.3f}"


def _write_one(folder: Path, comp, record: dict, figures: bool) -> None:
    from slipgait.baselines.compare import comparison_report
    from slipgait.io.output import write_csv, write_json

    folder.mkdir(parents=True, exist_ok=True)
    write_csv(folder / "kajita_trajectory.csv", comp.kajita.trajectory)
    write_csv(folder / "trajectory.csv", comp.meghdari.trajectory)
    if figures:
        from slipgait.viz.compare import write_comparison_figures

        write_comparison_figures(
            {"meghdari": comp.meghdari.trajectory, "kajita": comp.kajita.trajectory},
            comp.target.problem.chain,
            folder / "figures",
            comp.design.foot.length,
        )
    write_json(folder / "comparison.json", record)
    (folder / "comparison.md").write_text(comparison_report(record), encoding="utf-8")


def _design(foot_length: float, force_floor: float, cop_travel: float):
    from slipgait.baselines.kajita import Foot, KajitaDesign

    for name, value in (
        ("--foot-length", foot_length),
        ("--force-floor", force_floor),
        ("--cop-travel", cop_travel),
    ):
        if not math.isfinite(value):
            raise ConfigError(name, f"must be finite, got {value!r}")
    if not foot_length > 0:
        raise ConfigError("--foot-length", f"must be positive (m), got {foot_length!r}")
    if not 0.0 <= force_floor < 1.0:
        raise ConfigError("--force-floor", f"must lie in [0, 1), got {force_floor!r}")
    if not 0.0 <= cop_travel <= 1.0:
        raise ConfigError("--cop-travel", f"must lie in [0, 1], got {cop_travel!r}")
    return KajitaDesign(foot=Foot(foot_length), force_floor=force_floor, cop_travel=cop_travel)


def run_compare_job(
    config: Config,
    out_dir: Path,
    gait_path: str | None = None,
    speeds: list[float] | None = None,
    foot_length: float = 0.04,
    force_floor: float = 0.2,
    cop_travel: float = 0.0,
    repeats: int = 5,
    figures: bool = True,
) -> dict:
    """Run the comparison and write ``out_dir`` (module docstring).

    Returns comparison.json's record (no speeds) or index.json's (speeds).  Raises
    SimulationFailure after writing everything when a requested speed was not reached.
    """
    from slipgait.baselines.compare import (
        compare_at,
        comparison_record,
        gait_at_speed,
        speed_summary,
        speeds_report,
    )
    from slipgait.io.output import atomic_directory, claim_output_directory, write_json

    claim_output_directory(out_dir)
    if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 1:
        raise ConfigError("--repeats", f"must be an integer >= 1, got {repeats!r}")
    design = _design(foot_length, force_floor, cop_travel)
    rate = config.output.sample_rate_hz
    if speeds is None:
        problem, gait_info = _main_problem(config, gait_path)
        comp = compare_at(problem, design, rate, repeats)
        record = comparison_record(comp)
        record["gait"] = gait_info
        record["machine"] = machine_info()
        with atomic_directory(out_dir, {"command": "compare"}) as tmp:
            _write_one(tmp, comp, record, figures)
        return record

    entries, done = [], []
    for v in speeds:
        entry = {"speed_m_s": v, "folder": None}
        t0 = time.perf_counter()
        try:
            gait = gait_at_speed(config, v)
            info = _gait_info(gait, "find_gait (seeded from the shipped gait library)", t0)
            comp = compare_at(gait.problem, design, rate, repeats)
            record = comparison_record(comp, v)
        except SimulationFailure as exc:
            reason = str(exc.message if hasattr(exc, "message") else exc)
            entry.update(
                status="failed",
                failed_method=getattr(exc, "method", "meghdari"),
                reason=reason,
                short_reason=getattr(exc, "short", reason),
            )
            entries.append(entry)
            continue
        record["gait"] = info
        record["machine"] = machine_info()
        if not record["checks"]["equal_terms_ok"]:
            reason = (
                "speed, apex rise or cycle time differ by more than 1 % (see equal_terms in "
                "comparison.json)"
            )
            entry.update(status="failed", failed_method="both", reason=reason, short_reason=reason)
        else:
            entry.update(status="ok", summary=speed_summary(record))
        entry["folder"] = _speed_folder(v)
        entries.append(entry)
        done.append((entry["folder"], comp, record))
    ok = [e for e in entries if e["status"] == "ok"]
    index = {
        "speeds_requested_m_s": list(speeds),
        "design": {
            "foot_length_m": design.foot.length,
            "force_floor": design.force_floor,
            "cop_travel": design.cop_travel,
        },
        "repeats": repeats,
        "entries": entries,
        "fastest_reached_m_s": max((e["speed_m_s"] for e in ok), default=None),
        "machine": machine_info(),
    }
    with atomic_directory(out_dir, {"command": "compare"}) as tmp:
        for folder, comp, record in done:
            _write_one(tmp / folder, comp, record, figures)
        write_json(tmp / "index.json", index)
        (tmp / "index.md").write_text(
            "# The SLIP method beside Kajita's pattern, by speed\n\n" + speeds_report(index),
            encoding="utf-8",
        )
        if figures and ok:
            from slipgait.viz.compare import write_speed_figure

            write_speed_figure([e["summary"] for e in ok], tmp / "figures" / "compare_vs_speed.png")
    failed = [e for e in entries if e["status"] != "ok"]
    if failed:
        raise SimulationFailure(
            "speed_not_reached",
            "compare",
            0.0,
            f"wrote {out_dir}; not reached: "
            + "; ".join(f"{e['speed_m_s']:g} m/s ({e['short_reason']})" for e in failed),
        )
    return index
