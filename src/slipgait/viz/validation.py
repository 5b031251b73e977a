"""Overlay figures of the MuJoCo replays (:mod:`slipgait.validation.mujoco_replay`).

===========================  =============================================================
file                         content
===========================  =============================================================
``mujoco_stance.png``        (a) pinned-foot stance: MuJoCo's CoM against our SLIP in r and
                             phi, the CoM deviation (m, log scale, every stance replayed), and
                             MuJoCo's link angles over ours
``mujoco_gait.png``          (b) the hopping gait on MuJoCo's contact: link angles and foot
                             height, MuJoCo against the planned trajectory, touchdowns marked
``mujoco_forces.png``        (b) MuJoCo's contact force against our ground force (x and
                             vertical), and the drift of the touchdown state per hop (log)
``mujoco_closed_loop_*.png``  the closed loop (:func:`write_closed_loop_figures`): MuJoCo's
                             CoM against the controller's SLIP and the link angles against
                             its flight plan; contact force against the SLIP spring force;
                             the run hop by hop (touchdown deviation and timing, speed,
                             tracking and force errors, foot slip)
``mujoco_run.gif``           the run's first seconds (:func:`write_run_animation`): MuJoCo's
                             offscreen pictures, or a stick figure from MuJoCo's state
===========================  =============================================================

The figures take plain result objects (duck-typed: ``StanceReplay``, ``GaitReplay``) and use
only the Agg canvas.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg

from slipgait.viz.figures import _new_figure, _save

__all__ = [
    "write_validation_figures",
    "VALIDATION_FIGURES",
    "write_closed_loop_figures",
    "CLOSED_LOOP_FIGURES",
    "write_run_animation",
]

VALIDATION_FIGURES = ("mujoco_stance.png", "mujoco_gait.png", "mujoco_forces.png")
"""Files written by :func:`write_validation_figures`, in order."""

_OURS = "tab:blue"
_MJ = "tab:red"


def _stance_figure(stances: Sequence, names: Sequence[str], path: Path) -> Path:
    first = stances[0]
    t_ms = first.t * 1e3
    fig, axes = _new_figure((11.0, 7.0), 2, 2, hgap=0.75)
    r_mj = np.hypot(first.com_mujoco[:, 0], first.com_mujoco[:, 1])
    phi_mj = np.arctan2(first.com_mujoco[:, 0], first.com_mujoco[:, 1])
    for ax, ours, mj, ylabel, title in (
        (
            axes[0, 0],
            first.slip[:, 0],
            r_mj,
            "length (m)",
            "(a) SLIP $r$ and MuJoCo's CoM distance",
        ),
        (
            axes[0, 1],
            first.slip[:, 1],
            phi_mj,
            "angle (rad)",
            r"(b) SLIP $\varphi$ and MuJoCo's CoM angle",
        ),
    ):
        ax.plot(t_ms, ours, color=_OURS, lw=2.6, alpha=0.6, label="our SLIP")
        ax.plot(t_ms, mj, color=_MJ, lw=1.0, ls="--", label="MuJoCo CoM")
        ax.set_title(title, fontsize=10)
        ax.set_ylabel(ylabel)
        ax.set_xlabel("time since touchdown (ms)")
        ax.grid(True, lw=0.4, alpha=0.6)
        ax.legend(fontsize=8)
    ax = axes[1, 0]
    for k, st in enumerate(stances):
        dev = np.maximum(st.com_deviation, 1e-16)
        ax.semilogy(st.t * 1e3, dev, lw=1.0, label=f"stance {k}" if k < 6 else None)
    ax.axhline(1e-3, color="k", ls=":", lw=1.0, label="1 mm")
    ax.set_title("(c) |MuJoCo CoM - SLIP mass|, every stance", fontsize=10)
    ax.set_ylabel("deviation (m)")
    ax.set_xlabel("time since touchdown (ms)")
    ax.grid(True, which="both", lw=0.4, alpha=0.5)
    ax.legend(fontsize=7, ncol=2)
    ax = axes[1, 1]
    for i, name in enumerate(names):
        ax.plot(t_ms, first.q_ours[:, i], color=f"C{i}", lw=2.6, alpha=0.5, label=f"{name} (ours)")
        ax.plot(t_ms, first.q_mujoco[:, i], color="k", lw=0.9, ls="--")
    ax.plot([], [], color="k", lw=0.9, ls="--", label="MuJoCo")
    ax.set_title(f"(d) link angles; max deviation {first.max_joint_deviation:.2g} rad", fontsize=10)
    ax.set_ylabel("angle (rad)")
    ax.set_xlabel("time since touchdown (ms)")
    ax.grid(True, lw=0.4, alpha=0.6)
    ax.legend(fontsize=7, ncol=2)
    fig.suptitle(
        f"MuJoCo replay (a): stance with the foot pinned, our torques fed forward "
        f"(RK4, dt = {first.timestep:g} s); max CoM deviation "
        f"{max(s.max_com_deviation for s in stances):.2g} m"
    )
    return _save(fig, path)


def _mark_touchdowns(ax, gait) -> None:
    for k, td in enumerate(gait.touchdowns):
        ax.axvline(
            td["time_s"], color="0.45", ls=":", lw=0.8, label="MuJoCo touchdown" if k == 0 else None
        )


def _shade_contact(ax, t, contact) -> None:
    if t.size == 0:
        return
    ax.fill_between(
        t,
        0,
        1,
        where=contact,
        transform=ax.get_xaxis_transform(),
        color="0.9",
        lw=0,
        label="MuJoCo contact",
    )


def _gait_figure(gait, names: Sequence[str], path: Path) -> Path:
    s = gait.series
    t = s["t"]
    n = len(names)
    fig, axes = _new_figure((11.0, 2.0 * (n + 1) + 0.8), n + 1, 1, sharex=True, hgap=0.35)
    axes = axes[:, 0]
    for i, ax in enumerate(axes[:n]):
        _shade_contact(ax, t, s["contact"])
        ax.plot(t, s["q_ref"][:, i], color=_OURS, lw=2.4, alpha=0.6, label="planned")
        ax.plot(t, s["q"][:, i], color=_MJ, lw=0.9, ls="--", label="MuJoCo")
        _mark_touchdowns(ax, gait)
        ax.set_ylabel(f"{names[i]} (rad)")
        ax.grid(True, lw=0.4, alpha=0.6)
        if i == 0:
            ax.legend(fontsize=8, ncol=4, loc="upper right")
    ax = axes[n]
    _shade_contact(ax, t, s["contact"])
    ax.plot(t, s["foot_ref"][:, 1] * 1e3, color=_OURS, lw=2.4, alpha=0.6, label="planned")
    ax.plot(t, s["foot"][:, 1] * 1e3, color=_MJ, lw=0.9, ls="--", label="MuJoCo")
    _mark_touchdowns(ax, gait)
    ax.set_ylabel("foot height (mm)")
    ax.set_xlabel("time (s)")
    ax.grid(True, lw=0.4, alpha=0.6)
    failure = gait.failure
    end = "" if failure is None else f", then {failure['kind']}"
    st = gait.settings
    fig.suptitle(
        f"MuJoCo replay (b): {gait.hops_completed} hops on MuJoCo's contact{end}; feed-forward "
        f"+ joint PD (kp {st.kp:g} N m/rad, kd {st.kd:g} N m s/rad), dt = {st.timestep:g} s"
    )
    return _save(fig, path)


def _force_panels(axes, t, reference, reference_label: str, grf, grf_label: str) -> None:
    """Vertical (``axes[0]``) and horizontal (``axes[1]``) ground force on the foot, N: ours
    (``reference``) against MuJoCo's contact (``grf``), both (m, 2) as (x, y)."""
    for ax, j, label in ((axes[0], 1, "vertical"), (axes[1], 0, "horizontal")):
        ax.plot(t, reference[:, j], color=_OURS, lw=2.4, alpha=0.6, label=reference_label)
        ax.plot(t, grf[:, j], color=_MJ, lw=0.9, ls="--", label=grf_label)
        ax.set_ylabel(f"{label} force (N)")
        ax.set_xlabel("time (s)")
        ax.grid(True, lw=0.4, alpha=0.6)
        ax.legend(fontsize=8, ncol=3, loc="upper right")


def _forces_figure(gait, path: Path) -> Path:
    s = gait.series
    t = s["t"]
    fig, axes = _new_figure((11.0, 8.0), 3, 1, hgap=0.7)
    axes = axes[:, 0]
    _shade_contact(axes[0], t, s["contact"])
    _shade_contact(axes[1], t, s["contact"])
    _force_panels(axes[:2], t, s["grf_ref"], "ours (planned)", s["grf"], "MuJoCo contact")
    axes[0].set_title(
        f"(a, b) ground force on the foot; RMS error {gait.force_error_rms:.3g} N", fontsize=10
    )
    ax = axes[2]
    drift = np.asarray(gait.drift, float)
    if drift.size:
        ax.semilogy(np.arange(1, drift.size + 1), np.maximum(drift, 1e-16), "o-", color=_MJ)
    ax.set_xlabel("touchdown k")
    ax.set_ylabel(r"$\|x_k - x^*\|$ (rad, rad/s)")
    ax.set_title("(c) drift of MuJoCo's touchdown state from the gait's", fontsize=10)
    ax.grid(True, which="both", lw=0.4, alpha=0.5)
    fig.suptitle("MuJoCo replay (b): contact forces and touchdown drift")
    return _save(fig, path)


def write_validation_figures(result, out_dir: str | Path) -> list[Path]:
    """Write :data:`VALIDATION_FIGURES` for a ``ValidationResult`` into ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    names = [lk.name for lk in result.reference.chain.links]
    return [
        _stance_figure(result.stance, names, out_dir / VALIDATION_FIGURES[0]),
        _gait_figure(result.gait, names, out_dir / VALIDATION_FIGURES[1]),
        _forces_figure(result.gait, out_dir / VALIDATION_FIGURES[2]),
    ]


# =============================================================================================
# The closed loop in MuJoCo (slipgait.validation.closed_loop)
# =============================================================================================

CLOSED_LOOP_FIGURES = (
    "mujoco_closed_loop_tracking.png",
    "mujoco_closed_loop_forces.png",
    "mujoco_closed_loop_hops.png",
)
"""Files written by :func:`write_closed_loop_figures`, in order."""


def _phase_shade(ax, t, stance) -> None:
    if t.size:
        ax.fill_between(
            t, 0, 1, where=stance, transform=ax.get_xaxis_transform(), color="0.92", lw=0,
            label="controller in stance",
        )  # fmt: skip


def _tracking_figure(run, names, path: Path) -> Path:
    s = run.series
    t = s["t"]
    st = s["stance"]
    com = s["com_rel"]
    sp = s["slip_point"]
    r_mj, phi_mj = np.hypot(com[:, 0], com[:, 1]), np.arctan2(com[:, 0], com[:, 1])
    r_sl, phi_sl = np.hypot(sp[:, 0], sp[:, 1]), np.arctan2(sp[:, 0], sp[:, 1])
    fig, axes = _new_figure((12.0, 8.0), 2, 2, hgap=0.75)
    for ax, mj, sl, ylabel, title in (
        (axes[0, 0], r_mj, r_sl, "length (m)", "(a) CoM distance from the foot: MuJoCo, SLIP r"),
        (axes[0, 1], phi_mj, phi_sl, "angle (rad)", r"(b) CoM angle: MuJoCo, SLIP $\varphi$"),
    ):
        _phase_shade(ax, t, st)
        ax.plot(t, np.where(st, sl, np.nan), color=_OURS, lw=2.6, alpha=0.6, label="SLIP")
        ax.plot(t, np.where(st, mj, np.nan), color=_MJ, lw=1.0, ls="--", label="MuJoCo CoM")
        ax.set_title(title, fontsize=10)
        ax.set_ylabel(ylabel)
        ax.set_xlabel("time (s)")
        ax.grid(True, lw=0.4, alpha=0.6)
        ax.legend(fontsize=8, loc="lower right")
    ax = axes[1, 0]
    dev = np.hypot(*(com - sp).T)
    ax.semilogy(t, np.where(st & np.isfinite(dev), np.maximum(dev, 1e-12), np.nan), color=_MJ)
    ax.axhline(1e-3, color="k", ls=":", lw=1.0, label="1 mm")
    ax.set_title("(c) |MuJoCo CoM - SLIP mass| (about the foot joint), in stance", fontsize=10)
    ax.set_ylabel("deviation (m)")
    ax.set_xlabel("time (s)")
    ax.grid(True, which="both", lw=0.4, alpha=0.5)
    ax.legend(fontsize=8)
    ax = axes[1, 1]
    _phase_shade(ax, t, st)
    for i, name in enumerate(names):
        ax.plot(t, s["q"][:, i], color=f"C{i}", lw=1.2, label=f"{name} (MuJoCo)")
    for i in range(s["q_plan"].shape[1]):
        ax.plot(
            t,
            s["q_plan"][:, i],
            color="k",
            lw=0.9,
            ls="--",
            label="flight plan" if i == 0 else None,
        )
    ax.set_title("(d) link angles (MuJoCo) and the controller's flight plan", fontsize=10)
    ax.set_ylabel("angle (rad)")
    ax.set_xlabel("time (s)")
    ax.grid(True, lw=0.4, alpha=0.6)
    ax.legend(fontsize=7, ncol=2)
    cfg = run.settings
    stances = int(np.count_nonzero(np.diff(np.r_[0, st.astype(int)]) == 1))
    fig.suptitle(
        f"Closed loop in MuJoCo: the controller on MuJoCo's state, the first {stances} stances; "
        f"contact {cfg.contact_name}, dt {cfg.timestep:g} s"
    )
    return _save(fig, path)


def _closed_forces_figure(run, path: Path) -> Path:
    s = run.series
    t = s["t"]
    fig, axes = _new_figure((12.0, 6.5), 2, 1, hgap=0.7)
    axes = axes[:, 0]
    _phase_shade(axes[0], t, s["stance"])
    _phase_shade(axes[1], t, s["stance"])
    _force_panels(axes, t, s["slip_force"], "SLIP spring force", s["grf"], "MuJoCo contact force")
    rel = [r["force_error_rms_rel"] for r in run.records]
    worst = f"{100 * np.nanmax(rel):.3g} %" if rel else "n/a"
    fig.suptitle(
        "Ground force on the foot: MuJoCo's contact against the controller's SLIP "
        f"(RMS error per stance up to {worst} of the SLIP's peak)"
    )
    return _save(fig, path)


def _hops_figure(run, path: Path) -> Path:
    rec = run.records
    k = np.array([r["hop"] for r in rec], float)

    def col(name, scale=1.0):
        return np.array([r[name] for r in rec], float) * scale

    fig, axes = _new_figure((12.0, 9.0), 3, 2, hgap=0.75)
    panels = (
        (
            axes[0, 0],
            "deviation",
            1.0,
            r"$\|x_k - x^*\|$",
            "(a) touchdown state off the gait",
            True,
        ),
        (axes[0, 1], "touchdown_time_error_s", 1e3, "ms", "(b) touchdown minus plan end", False),
        (axes[1, 0], "speed_m_s", 1.0, "m/s", "(c) speed (step / cycle) and the gait's", False),
        (axes[1, 1], "com_vs_slip_rms_m", 1e3, "mm", "(d) stance CoM vs SLIP, RMS and max", False),
        (
            axes[2, 0],
            "force_error_rms_rel",
            100.0,
            "% of peak",
            "(e) ground force vs SLIP, RMS",
            False,
        ),
        (axes[2, 1], "foot_slip_m", 1e3, "mm", "(f) foot slip per stance", False),
    )
    for ax, name, scale, unit, title, log in panels:
        y = col(name, scale) if rec else np.zeros(0)
        if log:
            ax.semilogy(k, np.maximum(y, 1e-12), ".-", color=_MJ, lw=0.8, ms=3)
        else:
            ax.plot(k, y, ".-", color=_MJ, lw=0.8, ms=3, label="MuJoCo")
        if name == "speed_m_s" and rec:
            ax.plot(k, col("gait_speed_m_s"), color=_OURS, lw=2.0, alpha=0.6, label="gait")
            ax.legend(fontsize=8)
        if name == "com_vs_slip_rms_m" and rec:
            ax.plot(k, col("com_vs_slip_max_m", 1e3), ".-", color="0.4", lw=0.6, ms=2, label="max")
            ax.axhline(1.0, color="k", ls=":", lw=1.0, label="1 mm")
            ax.legend(fontsize=8)
        if name == "force_error_rms_rel":
            ax.axhline(5.0, color="k", ls=":", lw=1.0, label="5 %")
            ax.legend(fontsize=8)
        if name == "foot_slip_m":
            ax.axhline(1.0, color="k", ls=":", lw=1.0, label="1 mm")
            ax.legend(fontsize=8)
        ax.set_title(title, fontsize=10)
        ax.set_ylabel(unit)
        ax.set_xlabel("hop")
        ax.grid(True, which="both", lw=0.4, alpha=0.5)
    fail = run.failure
    end = "no failure" if fail is None else f"then {fail['kind']} in hop {fail['hop']}"
    fig.suptitle(f"Closed loop in MuJoCo, hop by hop: {run.hops_completed} hops completed, {end}")
    return _save(fig, path)


def write_closed_loop_figures(run, chain, out_dir: str | Path) -> list[Path]:
    """Write :data:`CLOSED_LOOP_FIGURES` for a ``ClosedLoopRun`` into ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    names = [lk.name for lk in chain.links]
    return [
        _tracking_figure(run, names, out_dir / CLOSED_LOOP_FIGURES[0]),
        _closed_forces_figure(run, out_dir / CLOSED_LOOP_FIGURES[1]),
        _hops_figure(run, out_dir / CLOSED_LOOP_FIGURES[2]),
    ]


def write_run_animation(frames: dict, images, path: str | Path, settings=None) -> Path:
    """An animated GIF of the MuJoCo run: MuJoCo's own pictures (``images``, (m, h, w, 3)
    uint8) or, when there are none, a stick figure drawn from MuJoCo's state (``frames
    ["points"]``: foot, knee, hip and head, world x and height, per frame).  Frames at
    ``frames["t"]``, played in real time."""
    from matplotlib.figure import Figure
    from PIL import Image

    path = Path(path)
    t = np.asarray(frames["t"], float)
    fps = float(getattr(settings, "animation_fps", 30.0)) if settings is not None else 30.0
    if images is None:
        pts = np.asarray(frames["points"], float)
        x0, x1 = float(pts[:, :, 0].min()) - 0.05, float(pts[:, :, 0].max()) + 0.05
        y1 = float(pts[:, :, 1].max()) + 0.03
        terrain = getattr(settings, "terrain", None)
        pics = []
        for k in range(t.size):
            fig = Figure(figsize=(6.4, 3.6), dpi=80)
            canvas = FigureCanvasAgg(fig)
            ax = fig.add_axes((0.1, 0.15, 0.85, 0.72))
            if terrain is None:
                ax.axhline(0.0, color="0.3", lw=1.5)
            else:
                j = np.arange(terrain.index_at(x0) - 1, terrain.index_at(x1) + 2)
                edges = (np.r_[j, j[-1] + 1] - 0.5) * terrain.tile_length
                xs = np.repeat(edges, 2)[1:-1]
                ax.plot(xs, np.repeat(terrain.height_of(j), 2), color="0.3", lw=1.5)
            p = pts[k]
            ax.plot(p[:, 0], p[:, 1], "-o", color=_MJ, lw=3, ms=4)
            ax.set_xlim(x0, x1)
            ax.set_ylim(-0.02, y1)
            ax.set_aspect("equal")
            ax.set_xlabel("x (m)")
            ax.set_title(f"MuJoCo's state (stick figure), t = {t[k]:.3f} s", fontsize=10)
            canvas.draw()
            pics.append(Image.fromarray(np.asarray(canvas.buffer_rgba())[:, :, :3].copy()))
    else:
        pics = [Image.fromarray(np.asarray(im, dtype=np.uint8)) for im in images]
    duration = max(20, int(round(1000.0 / fps)))
    path.parent.mkdir(parents=True, exist_ok=True)
    pics[0].save(path, save_all=True, append_images=pics[1:], duration=duration, loop=0)
    return path
