"""The ``slipgait hop`` job: simulate, sample, summarize and write one results directory.

Layout of the directory::

    trajectory.csv   one row per sample (output.sample_rate_hz) plus every event instant
    summary.json     numbers of the run (analysis.summary), wall times, configuration echo
    report.md        the run beside the paper's reported numbers
    config.toml      the configuration that produced it (re-runnable with --config)
    figures/         fig04..fig12 PNGs, fig06 snapshots, hop.gif

Everything is built in a temporary folder and moved into place at the end
(:func:`slipgait.io.output.atomic_directory`).
"""

from __future__ import annotations

import time
from pathlib import Path

from slipgait.analysis.report import hop_report
from slipgait.analysis.summary import summarize
from slipgait.analysis.trajectory import sample_hops
from slipgait.io.config import Config, config_to_toml
from slipgait.io.output import atomic_directory, write_csv, write_json
from slipgait.simulation.hop import simulate_hop

__all__ = ["run_hop_job"]


def run_hop_job(config: Config, out_dir: Path, figures: bool = True) -> dict:
    """Run one hop of ``config`` and write the results directory ``out_dir``.

    Returns the summary dictionary (also written as summary.json).
    """
    t_start = time.perf_counter()
    hop = simulate_hop(config.problem)
    t_sim = time.perf_counter() - t_start
    traj = sample_hops([hop], config.output.sample_rate_hz)
    summary = summarize([hop], traj)
    summary["wall_time_s"] = t_sim
    with atomic_directory(out_dir) as tmp:
        write_csv(tmp / "trajectory.csv", traj)
        (tmp / "config.toml").write_text(config_to_toml(config), encoding="utf-8")
        (tmp / "report.md").write_text(hop_report(summary), encoding="utf-8")
        if figures and (config.output.figures or config.output.animation):
            fig_dir = tmp / "figures"
            fig_dir.mkdir()
            chain = config.problem.chain
            if config.output.figures:
                from slipgait.viz.figures import write_hop_figures

                write_hop_figures(traj, chain, fig_dir)
            if config.output.animation:
                from slipgait.viz.animation import write_hop_gif

                write_hop_gif(traj, chain, fig_dir / "hop.gif", fps=config.output.animation_fps)
        summary["total_wall_time_s"] = time.perf_counter() - t_start
        write_json(tmp / "summary.json", summary)
    return summary
