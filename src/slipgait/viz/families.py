"""Figures of a gait family: sweep metrics against the swept parameter."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from slipgait.viz.figures import _new_figure, _save

__all__ = ["write_sweep_figure"]

_PANELS = (
    ("cycle_time_s", "cycle time (s)"),
    ("flight_time", "flight time (s)"),
    ("peak_abs_tau_knee_Nm", "peak |tau_knee| (N m)"),
    ("peak_abs_tau_hip_Nm", "peak |tau_hip| (N m)"),
    ("positive_work_J", "positive work per hop (J)"),
    ("required_friction_coefficient", "required friction coefficient (1)"),
    ("min_stance_grf_y_N", "min vertical ground force (N)"),
    ("max_abs_multiplier", "max |Floquet multiplier| (1)"),
)


def write_sweep_figure(rows: list[dict], parameter: str, unit: str, path: Path) -> Path:
    """Eight panels of the sweep table against the parameter; failed steps marked with x."""
    fig, axes = _new_figure((11.0, 5.6), 2, 4, wgap=0.9, hgap=0.75)
    ok = [r for r in rows if r["status"] == "ok"]
    failed = [float(r["value"]) for r in rows if r["status"] != "ok"]
    p = np.array([float(r["value"]) for r in ok])
    for ax, (key, label) in zip(axes.ravel(), _PANELS, strict=True):
        if key in (ok[0] if ok else {}):
            y = np.array([float(r[key]) for r in ok])
            ax.plot(p, y, "o-", ms=3)
        for v in failed:
            ax.axvline(v, color="tab:red", lw=0.8, ls=":")
        if key == "max_abs_multiplier":
            ax.axhline(1.0, color="k", lw=0.8, ls="--")
        ax.set_xlabel(f"{parameter} ({unit.split(',')[0]})")
        ax.set_ylabel(label, fontsize=8)
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"Periodic gaits along {parameter} (dotted red: failed steps)")
    return _save(fig, Path(path))
