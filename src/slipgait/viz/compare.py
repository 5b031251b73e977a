"""Figures of the comparison with Kajita's method, after Meghdari et al. 2008, Figs. 9-11.

:func:`write_comparison_figures` draws the two methods' sampled hops (column dicts of
:func:`slipgait.analysis.trajectory.sample_hops` / :func:`slipgait.baselines.kajita.
sample_kajita_hop`, with ``tau_ankle``) overlaid:

================================  ==========================================================
file                              content
================================  ==========================================================
``fig09_com_trajectory.png``      CoM x and y (m), world frame, foot at the origin at touchdown
``fig10_joint_angles.png``        shank, thigh, torso angle (rad)
``fig11_torques.png``             ankle, knee, hip torque (N m); the SLIP method's ankle is 0
``compare_ground_forces.png``     ground force x and y (N) over the whole cycle (0 in flight)
================================  ==========================================================

Horizontal axis: the percentage of each method's own cycle (0 % touchdown, 100 % the next
touchdown), as in the paper; each method's takeoff is a dashed line in its colour.  Curves are
broken at the takeoff instant (it appears twice in a trajectory), so a jump shows as a gap.
Agg canvas only, through the helpers of :mod:`slipgait.viz.figures`.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from slipgait.viz.figures import _new_figure, _save, link_names

__all__ = ["write_comparison_figures", "COMPARISON_FIGURES"]

COMPARISON_FIGURES = (
    "fig09_com_trajectory.png",
    "fig10_joint_angles.png",
    "fig11_torques.png",
    "compare_ground_forces.png",
)

_STYLE = {
    "meghdari": {"color": "tab:blue", "ls": "-", "label": "SLIP synchronization (this paper)"},
    "kajita": {"color": "tab:red", "ls": "--", "label": "Kajita et al. 2002 (reconstructed)"},
}


def _percent_and_breaks(traj: Mapping[str, np.ndarray]):
    """(x in % of the cycle, row order with -1 at phase changes, takeoff x)."""
    t = np.asarray(traj["t"], float)
    phase = np.asarray(traj["phase"]).astype(str)
    x = 100.0 * (t - t[0]) / (t[-1] - t[0])
    change = np.flatnonzero(phase[1:] != phase[:-1]) + 1
    idx = np.insert(np.arange(t.size), change, -1)
    takeoff = x[change[0]] if change.size else None
    return x, idx, takeoff


def _curve(x, idx, y):
    y = np.asarray(y, float)
    ok = idx >= 0
    xs = np.full(idx.shape, np.nan)
    ys = np.full(idx.shape, np.nan)
    xs[ok] = x[idx[ok]]
    ys[ok] = y[idx[ok]]
    return xs, ys


def _overlay(ax, runs, column, ylabel, title, legend=False):
    for name, (traj, x, idx, takeoff) in runs.items():
        st = _STYLE[name]
        ax.plot(
            *_curve(x, idx, traj[column]), color=st["color"], ls=st["ls"], lw=1.5, label=st["label"]
        )
        if takeoff is not None:
            ax.axvline(takeoff, color=st["color"], ls=":", lw=0.9)
    ax.set_title(title, fontsize=10)
    ax.set_ylabel(ylabel)
    ax.set_xlim(0.0, 100.0)
    ax.grid(True, lw=0.4, alpha=0.6)
    if legend:
        ax.legend(loc="best", fontsize=8, framealpha=0.85)


def write_comparison_figures(
    trajectories: Mapping[str, Mapping[str, np.ndarray]], chain, out_dir: Path
) -> list[Path]:
    """Write :data:`COMPARISON_FIGURES` into ``out_dir``.

    Parameters
    ----------
    trajectories : mapping ``{"meghdari": columns, "kajita": columns}``
        One hop each; columns as in ``kajita_trajectory.csv`` (``tau_ankle`` included).
    chain : PlanarChain
    out_dir : Path
        Created if missing.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    runs = {}
    for name, traj in trajectories.items():
        x, idx, takeoff = _percent_and_breaks(traj)
        runs[name] = (traj, x, idx, takeoff)
    paths = [out_dir / name for name in COMPARISON_FIGURES]
    xlabel = "percentage of cycle (%)  (dotted: takeoff)"

    # Fig. 9: CoM trajectory
    fig, axes = _new_figure((10.0, 4.2), 1, 2, left=1.0)
    _overlay(axes[0, 0], runs, "com_x", "position (m)", "(a) X-component of the CoM", True)
    _overlay(axes[0, 1], runs, "com_y", "position (m)", "(b) Y-component of the CoM")
    for ax in axes[0]:
        ax.set_xlabel(xlabel)
    fig.suptitle("Fig. 9 (Meghdari et al. 2008): trajectory of the biped's CoM, both methods")
    _save(fig, paths[0])

    # Fig. 10: joint angles
    names = link_names(chain)
    n = chain.n
    fig, axes = _new_figure((7.0, 2.1 * n + 0.7), n, 1, sharex=True, hgap=0.35)
    for i in range(n):
        _overlay(
            axes[i, 0],
            runs,
            f"theta{i + 1}",
            "angle (rad)",
            f"({'abcdefgh'[i % 8]}) {names[i]} angle",
            legend=i == 0,
        )
    axes[-1, 0].set_xlabel(xlabel)
    fig.suptitle("Fig. 10 (Meghdari et al. 2008): joint angles (absolute), both methods")
    _save(fig, paths[1])

    # Fig. 11: torques with the ankle
    joints = ["ankle"] + [
        k[4:]
        for k in next(iter(trajectories.values()))
        if k.startswith("tau_") and k != "tau_ankle"
    ]
    fig, axes = _new_figure((7.0, 2.1 * len(joints) + 0.7), len(joints), 1, sharex=True, hgap=0.35)
    for i, joint in enumerate(joints):
        ax = axes[i, 0]
        ax.axhline(0.0, color="0.5", lw=0.6)
        _overlay(
            ax,
            runs,
            f"tau_{joint}",
            "torque (N m)",
            f"({'abcdefgh'[i % 8]}) {joint} joint",
            legend=i == 0,
        )
    axes[-1, 0].set_xlabel(xlabel)
    fig.suptitle("Fig. 11 (Meghdari et al. 2008): joint torques, ankle included, both methods")
    _save(fig, paths[2])

    # ground forces over the whole cycle (the continuity claim)
    fig, axes = _new_figure((10.0, 4.2), 1, 2, left=1.0)
    _overlay(axes[0, 0], runs, "grf_x", "force (N)", "(a) X-component", True)
    _overlay(axes[0, 1], runs, "grf_y", "force (N)", "(b) Y-component (0 in flight)")
    for ax in axes[0]:
        ax.set_xlabel(xlabel)
    fig.suptitle("Ground reaction force over the hop cycle, both methods")
    _save(fig, paths[3])
    return paths
