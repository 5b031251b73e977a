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
``kajita_cop.png``                Kajita's CoP over the stance (mm) with the foot's edges, and
                                  |tau_ankle| against its bound F_y l/2 (N m)
================================  ==========================================================

:func:`write_speed_figure` draws ``compare_vs_speed.png`` from the per-speed summaries of
``slipgait compare --speeds``: peak knee and hip torques, the peak ankle torque, Kajita's CoP
excursion and the positive work per hop against the forward speed, both methods (computed
layout, legend above the panels).

Horizontal axis: the percentage of each method's own cycle (0 % touchdown, 100 % the next
touchdown), as in the paper; each method's takeoff is a dashed line in its colour.  Curves are
broken at the takeoff instant (it appears twice in a trajectory), so a jump shows as a gap.
Agg canvas only, through the helpers of :mod:`slipgait.viz.figures`.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.ticker import FuncFormatter, NullFormatter

from slipgait.viz.figures import _new_figure, _save, arrange, axes_grid, legend_items, link_names

__all__ = ["write_comparison_figures", "write_speed_figure", "COMPARISON_FIGURES"]

COMPARISON_FIGURES = (
    "fig09_com_trajectory.png",
    "fig10_joint_angles.png",
    "fig11_torques.png",
    "compare_ground_forces.png",
    "kajita_cop.png",
)

_STYLE = {
    "meghdari": {"color": "tab:blue", "ls": "-", "label": "SLIP synchronization (this paper)"},
    "kajita": {
        "color": "tab:red",
        "ls": "--",
        "label": "Kajita et al. 2002 (resolved momentum, foot)",
    },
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
    trajectories: Mapping[str, Mapping[str, np.ndarray]],
    chain,
    out_dir: Path,
    foot_length: float,
) -> list[Path]:
    """Write :data:`COMPARISON_FIGURES` into ``out_dir``.

    Parameters
    ----------
    trajectories : mapping ``{"meghdari": columns, "kajita": columns}``
        One hop each; columns as in ``kajita_trajectory.csv`` (``tau_ankle``, ``cop_x``).
    chain : PlanarChain
    out_dir : Path
        Created if missing.
    foot_length : float
        m, Kajita's foot (its edges are drawn at +-l/2 around the ankle).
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
        if k.startswith("tau_") and k not in ("tau_ankle",)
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

    # Kajita's centre of pressure and the foot bound
    traj = trajectories["kajita"]
    rows = np.asarray(traj["phase"]).astype(str) == "stance"
    t = 1e3 * (np.asarray(traj["t"], float)[rows] - float(traj["t"][0]))
    half = 0.5 * foot_length
    fig, axes = _new_figure((10.0, 4.2), 1, 2, left=1.0, wgap=1.0)
    ax = axes[0, 0]
    ax.axhspan(-1e3 * half, 1e3 * half, color="0.92", label=f"foot ({1e3 * foot_length:.3g} mm)")
    for edge in (-half, half):
        ax.axhline(1e3 * edge, color="0.4", lw=0.8)
    ax.axhline(0.0, color="0.6", lw=0.6, ls=":")
    ax.plot(
        t,
        1e3 * np.asarray(traj["cop_x"], float)[rows],
        color="tab:red",
        lw=1.5,
        label="CoP = -tau_ankle / F_y",
    )
    ax.set_xlabel("time since touchdown (ms)")
    ax.set_ylabel("CoP from the ankle (mm)")
    ax.set_title("(a) centre of pressure on the foot", fontsize=10)
    ax.set_ylim(-1.3e3 * half, 1.3e3 * half)
    ax.grid(True, lw=0.4, alpha=0.6)
    ax.legend(loc="best", fontsize=8, framealpha=0.85)
    ax = axes[0, 1]
    fy = np.asarray(traj["grf_y"], float)[rows]
    ax.plot(t, fy * half, color="0.3", lw=1.2, ls="--", label="bound F_y l/2")
    ax.plot(
        t,
        np.abs(np.asarray(traj["tau_ankle"], float)[rows]),
        color="tab:red",
        lw=1.5,
        label="|tau_ankle|",
    )
    ax.set_xlabel("time since touchdown (ms)")
    ax.set_ylabel("torque (N m)")
    ax.set_title("(b) ankle torque and the foot's bound", fontsize=10)
    ax.grid(True, lw=0.4, alpha=0.6)
    ax.legend(loc="best", fontsize=8, framealpha=0.85)
    fig.suptitle("Kajita's pattern on a foot: the centre of pressure and the ankle-torque bound")
    _save(fig, paths[4])
    return paths


def write_speed_figure(summaries, path: Path) -> Path:
    """``compare_vs_speed.png``: four panels against the forward speed (m/s), both methods.

    (a) peak |tau| of knee and hip, (b) peak |tau_ankle| (the SLIP method's point foot has
    none), (c) Kajita's largest |CoP| from the ankle against the foot's edge l/2, (d) positive
    joint work per hop.  (a) and (d) have a logarithmic y axis: across 0.1-4.4 m/s they span
    more than a decade, and the low speeds would otherwise be flat.  The layout is computed
    (:func:`slipgait.viz.figures.arrange`): one legend above the panels, none over the data.

    Parameters
    ----------
    summaries : sequence of dict
        One per speed that both methods reached, with ``speed_m_s`` and, per method
        (``meghdari``, ``kajita``), ``peak_abs_tau_knee_Nm``, ``peak_abs_tau_hip_Nm``,
        ``peak_abs_tau_ankle_Nm``, ``cop_max_abs_m``, ``foot_half_length_m``,
        ``positive_work_J`` (the ``summary`` of an index entry of ``slipgait compare
        --speeds``).
    path : Path
        The PNG to write (its folder is created).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rows = sorted(summaries, key=lambda r: r["speed_m_s"])
    v = np.array([r["speed_m_s"] for r in rows])

    def col(method, key, scale=1.0):
        return scale * np.array([r[method][key] for r in rows], dtype=float)

    widths, heights = [4.3, 4.3], [2.9, 2.9]
    fig, axes = axes_grid(widths, heights)
    (ax_t, ax_a), (ax_c, ax_w) = axes
    for method in ("meghdari", "kajita"):
        st = _STYLE[method]
        line = {"color": st["color"], "ls": st["ls"]}
        ax_t.plot(v, col(method, "peak_abs_tau_knee_Nm"), marker="o", label=st["label"], **line)
        ax_t.plot(
            v,
            col(method, "peak_abs_tau_hip_Nm"),
            marker="s",
            mfc="none",
            label=f"hip, {st['label']}",
            **line,
        )
        ax_a.plot(v, col(method, "peak_abs_tau_ankle_Nm"), marker="o", label=st["label"], **line)
        ax_w.plot(v, col(method, "positive_work_J"), marker="o", label=st["label"], **line)
    cop = col("kajita", "cop_max_abs_m", 1e3)
    half = col("kajita", "foot_half_length_m", 1e3)
    ax_c.plot(v, cop, color="tab:purple", ls=":", marker="^", label="Kajita: largest |CoP|")
    ax_c.plot(v, half, color="0.5", lw=0.9, label="foot edge (l/2)")
    ax_c.set_ylim(0.0, 1.25 * float(np.max(np.concatenate((cop, half)))))
    for ax in (ax_t, ax_w):  # 1-2-5 ticks as plain numbers (0.5, 2, 10), not 5 x 10^-1
        ax.set_yscale("log")
        lo, hi = ax.get_ylim()
        ticks = [m * 10.0**e for e in range(-3, 4) for m in (1, 2, 5) if lo <= m * 10.0**e <= hi]
        ax.set_yticks(ticks)
        ax.yaxis.set_major_formatter(FuncFormatter(lambda y, _: f"{y:g}"))
        ax.yaxis.set_minor_formatter(NullFormatter())
    ax_a.set_ylim(bottom=0.0)
    for ax, title, ylabel in (
        (ax_t, "(a) peak joint torques: knee (filled), hip (open)", "peak |tau| (N m)"),
        (ax_a, "(b) peak ankle torque (SLIP method: point foot, 0)", "peak |tau_ankle| (N m)"),
        (ax_c, "(c) Kajita: CoP excursion on the foot", "largest |CoP| from ankle (mm)"),
        (ax_w, "(d) energy per hop", "positive joint work (J)"),
    ):
        ax.set_title(title, fontsize=10)
        ax.set_ylabel(ylabel)
        ax.set_xlabel("forward speed (m/s)")
        ax.grid(True, which="both", lw=0.4, alpha=0.6)
    arrange(
        fig,
        axes,
        widths,
        heights,
        title="The two methods on equal terms (same speed, apex rise and cycle time)",
        top=[legend_items(axes)],
    )
    return _save(fig, path)
