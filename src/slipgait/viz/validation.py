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
===========================  =============================================================

The figures take plain result objects (duck-typed: ``StanceReplay``, ``GaitReplay``) and use
only the Agg canvas.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from slipgait.viz.figures import _new_figure, _save

__all__ = ["write_validation_figures", "VALIDATION_FIGURES"]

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


def _forces_figure(gait, path: Path) -> Path:
    s = gait.series
    t = s["t"]
    fig, axes = _new_figure((11.0, 8.0), 3, 1, hgap=0.7)
    axes = axes[:, 0]
    for ax, j, label in ((axes[0], 1, "vertical"), (axes[1], 0, "horizontal")):
        _shade_contact(ax, t, s["contact"])
        ax.plot(t, s["grf_ref"][:, j], color=_OURS, lw=2.4, alpha=0.6, label="ours (planned)")
        ax.plot(t, s["grf"][:, j], color=_MJ, lw=0.9, ls="--", label="MuJoCo contact")
        ax.set_ylabel(f"{label} force (N)")
        ax.set_xlabel("time (s)")
        ax.grid(True, lw=0.4, alpha=0.6)
        ax.legend(fontsize=8, ncol=3, loc="upper right")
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
