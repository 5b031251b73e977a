"""The ``slipgait validate`` job: the periodic gait replayed in MuJoCo, results written."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from slipgait.io.config import Config
from slipgait.io.output import check_output_directory
from slipgait.io.results import load_gait, write_validation_directory

__all__ = ["run_validate_job"]


def run_validate_job(
    config: Config,
    out_dir: Path,
    hops: int,
    settings,
    gait_path: str | None = None,
    figures: bool = True,
    progress=None,
) -> dict:
    """Solve the gait (or read ``gait_path``), replay it in MuJoCo
    (:func:`slipgait.validation.mujoco_replay.validate_in_mujoco`) and write ``out_dir``;
    returns the summary.  ``progress(line)`` is called as each stage starts."""
    from slipgait.validation.mujoco_replay import validate_in_mujoco

    def say(line: str) -> None:
        if progress is not None:
            progress(line)

    check_output_directory(out_dir)
    gait_source: dict = {"file": gait_path} if gait_path else {"solved": True}
    if gait_path:
        td, flight_time = load_gait(gait_path, config.problem.chain.n)
        problem = replace(config.problem, touchdown=td, target=None, flight_time=None)
        gait_source["flight_time_s"] = flight_time
    else:
        from slipgait.analysis.periodic import find_periodic_gait

        say("solving the periodic gait")
        gopt = config.gait
        gait = find_periodic_gait(config.problem, free=gopt.free, tol=gopt.tolerance)
        problem = replace(gait.problem, flight_time=None)
        gait_source.update(residual=gait.residual, flight_time_s=gait.flight_time)
    say(f"replaying the stances and {hops} hops in MuJoCo")
    result = validate_in_mujoco(problem, hops, settings)
    summary = dict(result.summary)
    summary["gait_source"] = gait_source
    say(f"writing {out_dir}" + (" (figures)" if figures else ""))
    write_validation_directory(out_dir, summary, result, figures=figures)
    return summary
