"""Figures of SLIP self-stability maps (:class:`slipgait.slip.maps.StabilityMap`).

In the style of the published SLIP stability diagrams (Seyfarth et al. 2002, J Biomech 35:649,
figs. 3-4): the attack angle (deg from the ground) on the horizontal axis, the leg stiffness
(kN/m, with k l0 / (m g) on the right) or the running speed (m/s) on the vertical one.  Cells
with a self-stable fixed point are coloured by the magnitude of its eigenvalue |P'(y*)| (dark:
fast convergence); cells whose fixed points are all unstable are light grey; cells without a
fixed point are white; cells whose evaluation raised an error are red.

Only the Agg canvas is used (``matplotlib.figure.Figure``, no pyplot).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from slipgait.slip.maps import StabilityMap

__all__ = ["plot_stability_maps"]

_UNSTABLE = "#d9d9d9"
_NONE = "#ffffff"
_ERROR = "#d62728"


def _edges(centers: np.ndarray) -> np.ndarray:
    c = np.asarray(centers, dtype=float)
    if c.size == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = 0.5 * (c[1:] + c[:-1])
    return np.concatenate([[2 * c[0] - mid[0]], mid, [2 * c[-1] - mid[-1]]])


def _panel(ax, smap: StabilityMap, cmap) -> object:
    x = _edges(smap.attack_angles_deg)
    scale = 1e-3 if smap.over == "stiffness" else 1.0
    y = _edges(smap.values * scale)
    category = np.zeros(smap.status.shape)
    category[smap.status == "unstable"] = 1
    category[smap.status == "error"] = 2
    background = ListedColormap([_NONE, _UNSTABLE, _ERROR])
    ax.pcolormesh(x, y, category, cmap=background, vmin=-0.5, vmax=2.5, shading="flat")
    lam = np.where(smap.stable, np.abs(smap.eigenvalue), np.nan)
    mesh = ax.pcolormesh(
        x, y, np.ma.masked_invalid(lam), cmap=cmap, vmin=0.0, vmax=1.0, shading="flat"
    )
    p = smap.parameters
    ax.set_xlabel("angle of attack alpha0 (deg from the ground)")
    if smap.over == "stiffness":
        ax.set_ylabel("leg stiffness k (kN/m)")
        mg_l0 = p["mass_kg"] * p["gravity_m_s2"] / p["rest_length_m"]
        right = ax.secondary_yaxis(
            "right", functions=(lambda k: k * 1e3 / mg_l0, lambda kt: kt * mg_l0 * 1e-3)
        )
        right.set_ylabel("k l0 / (m g)")
        ax.set_title(
            f"speed {p['speed_m_s']:g} m/s at apex height {p['reference_height_m']:g} m",
            fontsize=10,
        )
    else:
        ax.set_ylabel(f"speed v (m/s) at apex height {p['reference_height_m']:g} m")
        ax.set_title(
            f"k = {p['stiffness_N_m'] * 1e-3:g} kN/m (k l0/(m g) = {p['stiffness_dimless']:.3g})",
            fontsize=10,
        )
    return mesh


def plot_stability_maps(
    maps: Sequence[StabilityMap] | StabilityMap, path: str | Path, *, dpi: int = 130
) -> Path:
    """Draw one panel per map side by side and save a PNG at ``path``; returns the path."""
    if isinstance(maps, StabilityMap):
        maps = [maps]
    maps = list(maps)
    fig = Figure(figsize=(5.2 * len(maps) + 1.2, 4.6), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(maps), squeeze=False)[0]
    cmap = "viridis"
    mesh = None
    for ax, smap in zip(axes, maps, strict=True):
        mesh = _panel(ax, smap, cmap)
    p = maps[0].parameters
    policy = (
        "fixed angle of attack"
        if p.get("retraction_rate_deg_s", 0.0) == 0.0
        else f"swing-leg retraction {p['retraction_rate_deg_s']:g} deg/s from the apex"
    )
    fig.suptitle(
        f"SLIP self-stability, m = {p['mass_kg']:g} kg, l0 = {p['rest_length_m']:g} m, {policy}",
        fontsize=11,
    )
    cbar = fig.colorbar(mesh, ax=list(axes), fraction=0.03, pad=0.02)
    cbar.set_label("|P'(y*)| of the stable fixed point")
    handles = [
        Patch(facecolor=_UNSTABLE, edgecolor="k", linewidth=0.5, label="fixed point, unstable"),
        Patch(facecolor=_NONE, edgecolor="k", linewidth=0.5, label="no fixed point"),
    ]
    if any(np.any(m.status == "error") for m in maps):
        handles.append(Patch(facecolor=_ERROR, label="error"))
    axes[0].legend(handles=handles, loc="lower left", fontsize=8, framealpha=0.9)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path
