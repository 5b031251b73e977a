"""Figure of the gait library: what each gait costs, against speed (and Froude number).

Panels, each against the forward speed (bottom axis) and the Froude number v^2 / (g r0) (top
axis, r0 the SLIP rest length of the gait): the peak joint torques, the positive work per hop
and the cost of transport, the stance fraction and apex rise, the required friction
coefficient and the foot's mid-flight clearance, and the largest Floquet multiplier (with the
stability limit 1).  Speeds with no gait are marked by red x at the bottom of every panel.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.ticker import MaxNLocator

from slipgait.viz.figures import LegendSpec, arrange, axes_grid, save

__all__ = ["write_library_figure", "library_figure"]

_PANELS = (
    (("peak_abs_tau_knee_Nm", "knee"), ("peak_abs_tau_hip_Nm", "hip"), "peak |torque| (N m)"),
    (("positive_work_J", "positive work per hop"), None, "positive work (J)"),
    (("cost_of_transport", "cost of transport"), None, "cost of transport (1)"),
    (("stance_fraction", "stance fraction"), None, "stance fraction (1)"),
    (("apex_rise_m", "apex rise"), None, "apex rise (m)"),
    (("required_friction_coefficient", "friction"), None, "required friction coeff. (1)"),
    (("mid_clearance_m", "mid-flight clearance"), None, "foot clearance mid-flight (m)"),
    (("max_abs_multiplier", "max |multiplier|"), None, "max |Floquet multiplier| (1)"),
)


def _col(rows, key):
    return np.array([float(r[key]) if r.get(key, "") not in ("", None) else np.nan for r in rows])


def library_figure(rows: list[dict]):
    """The figure (module docstring) of the library rows (dicts of str or numbers)."""
    ok = [r for r in rows if r["status"] == "ok"]
    failed = [r for r in rows if r["status"] != "ok"]
    v = _col(ok, "speed_m_s")
    fr = _col(ok, "froude")
    widths, heights = [2.7] * 4, [1.9] * 2
    fig, axes = axes_grid(widths, heights)
    for ax, (first, second, ylabel) in zip(axes.ravel(), _PANELS, strict=True):
        ax.plot(v, _col(ok, first[0]), "o-", ms=3, lw=1.2, color="C0", label=first[1])
        if second is not None:
            ax.plot(v, _col(ok, second[0]), "s--", ms=3, lw=1.2, color="C1", label=second[1])
        if first[0] == "max_abs_multiplier":
            ax.axhline(1.0, color="0.4", lw=0.8, ls=":")
        lo = ax.get_ylim()[0]
        for r in failed:
            ax.plot(float(r["speed_m_s"]), lo, "x", color="red", ms=6, mew=1.5)
        ax.set_xlabel("forward speed (m/s)")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        if len(v) >= 2 and np.all(np.isfinite(fr)) and np.all(np.diff(v) > 0):
            # the Froude number of each gait, on a top axis interpolated between the gaits
            top = ax.secondary_xaxis(
                "top",
                functions=(
                    lambda x, v=v, fr=fr: np.interp(x, v, fr),
                    lambda f, v=v, fr=fr: np.interp(f, fr, v),
                ),
            )
            top.set_xlabel("Froude number (1)", fontsize=8)
            top.tick_params(labelsize=7)
            # ticks inside the gaits' range only: np.interp clamps outside it, and ticks
            # there would pile up on the last gait's position
            ticks = MaxNLocator(6).tick_values(float(fr.min()), float(fr.max()))
            top.set_xticks(ticks[(ticks >= fr.min() - 1e-12) & (ticks <= fr.max() + 1e-12)])
    handles, labels = [], []
    for ax in axes.ravel():
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab in ("knee", "hip") and lab not in labels:
                handles.append(h)
                labels.append(lab)
    if failed:
        from matplotlib.lines import Line2D

        handles.append(Line2D([], [], ls="", marker="x", color="red", mew=1.5))
        labels.append(f"no gait ({len(failed)} speeds; reasons in library.csv)")
    fastest = max(v) if len(v) else float("nan")
    title = (
        f"Gait library: {len(ok)} of {len(rows)} speeds solved, fastest {fastest:.3g} m/s"
        if len(v)
        else f"Gait library: none of {len(rows)} speeds solved"
    )
    arrange(
        fig, axes, widths, heights, title=title, top=[LegendSpec(tuple(handles), tuple(labels))]
    )
    return fig


def write_library_figure(rows: list[dict], path: Path) -> Path:
    """Write :func:`library_figure` as PNG."""
    return save(library_figure(rows), Path(path))
