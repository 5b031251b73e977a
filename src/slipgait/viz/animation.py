"""Animated GIF of simulated hops: the biped stick figure with its SLIP model overlaid.

:func:`write_hop_gif` draws, per frame, the biped (foot, knee, hip, torso tip), the SLIP leg
as a zigzag spring from the foot to the SLIP point mass (stance only; the SLIP does not exist
in flight), the biped CoM and the path it has travelled so far, the ground line and a label
with time, hop number and phase.  Axis limits are fixed over the whole motion, equal aspect.

Frames and timing.  ``frames`` frames are spread uniformly over the trajectory's time span
(first and last row included) and played back at ``fps`` frames per second, so with the
defaults (45 frames at 20 fps) a 0.18 s hop lasts 2.25 s on screen (12.5x slow motion).  If
``speed`` is given instead, the frame spacing is ``speed / fps`` s of simulated time, so that
playback at ``fps`` runs at ``speed`` times real time; ``frames`` is then ignored, and the
count is capped at :data:`MAX_FRAMES`.  GIF frame delays are whole centiseconds, so ``fps``
above 50 is not honoured by most viewers.

Only the Agg canvas is used (no pyplot); artists are created once and updated with
``set_data`` in each frame.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.animation import FuncAnimation, PillowWriter
from matplotlib.artist import Artist
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from PIL import Image

from slipgait.viz.figures import (
    STANCE,
    check_columns,
    joint_angle_columns,
    phases,
    slip_mass_positions,
    spring_points,
)

__all__ = ["write_hop_gif", "MAX_FRAMES"]

MAX_FRAMES = 600
"""Upper bound on the number of frames when they are derived from ``speed``."""

_STANCE_COLOR = "tab:blue"
_FLIGHT_COLOR = "tab:orange"
_SLIP_COLOR = "tab:red"

_COLUMNS = ("t", "hop", "phase", "foot_x", "foot_y", "com_x", "com_y", "slip_r", "slip_phi")
_LIMIT_SAMPLES = 400  # rows used to find the axis limits


class _FrameCanvas(FigureCanvasAgg):
    """Agg canvas whose ``draw_idle`` does nothing.

    ``FuncAnimation`` (``blit=False``) calls ``draw_idle`` after updating each frame and the
    writer then renders the frame again in ``savefig``; on a plain Agg canvas ``draw_idle``
    draws at once, so every frame would be rendered twice.
    """

    def draw_idle(self, *args, **kwargs) -> None:
        pass


class _Pixels(Artist):
    """RGBA pixels of the whole figure, drawn 1:1 below everything else (no resampling)."""

    def __init__(self, rgba: np.ndarray) -> None:
        super().__init__()
        self._rgba = np.ascontiguousarray(rgba[::-1])  # Agg's draw_image: row 0 at the bottom
        self.set_zorder(-10)

    def draw(self, renderer) -> None:
        gc = renderer.new_gc()
        renderer.draw_image(gc, 0, 0, self._rgba)
        gc.restore()


class _FastPillowWriter(PillowWriter):
    """PillowWriter that maps each frame to a palette with the fast octree quantizer.

    Pillow's GIF encoder would otherwise quantize every RGB frame with median cut, which is
    about ten times slower and dominated the run time.
    """

    def grab_frame(self, **savefig_kwargs) -> None:
        super().grab_frame(**savefig_kwargs)
        im = self._frames[-1]
        if im.mode == "RGB":
            self._frames[-1] = im.quantize(256, method=Image.Quantize.FASTOCTREE)


def _static_background(fig: Figure, rect, xlim, ylim) -> np.ndarray:
    """Render the parts that do not change (axes, ticks, grid, ground, legend) once.

    Returns the RGBA pixels; the figure is cleared afterwards.  Each frame then composites
    this image and draws only the moving artists, which is several times cheaper than
    laying out and drawing the tick labels again.
    """
    ax = fig.add_axes(rect)
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, lw=0.5, color="0.85")
    ax.axhline(0.0, color="0.25", lw=1.5, zorder=1)
    ax.set_title("biped hopping, synchronized with its SLIP model", fontsize=10)
    handles = [
        Line2D([], [], color=_STANCE_COLOR, marker="o", ms=4, lw=2.5, label="biped, stance"),
        Line2D([], [], color=_FLIGHT_COLOR, marker="o", ms=4, lw=2.5, label="biped, flight"),
        Line2D([], [], color=_SLIP_COLOR, lw=1.0, label="SLIP leg"),
        Line2D([], [], color=_SLIP_COLOR, marker="o", mfc="none", ls="", ms=9, label="SLIP mass"),
        Line2D([], [], color="k", marker="o", ls="", ms=4, label="CoM"),
        Line2D([], [], color="0.6", lw=0.8, label="CoM path"),
    ]
    ax.legend(handles=handles, loc="upper right", fontsize=7, framealpha=0.8)
    fig.canvas.draw()
    pixels = np.asarray(fig.canvas.buffer_rgba()).copy()
    fig.clear()
    return pixels


def _frame_rows(t: np.ndarray, count: int) -> np.ndarray:
    """Row indices nearest to ``count`` instants spread uniformly over ``t``."""
    targets = np.linspace(t[0], t[-1], count)
    hi = np.clip(np.searchsorted(t, targets), 1, t.size - 1)
    lo = hi - 1
    return np.where(np.abs(t[lo] - targets) <= np.abs(t[hi] - targets), lo, hi)


def write_hop_gif(
    traj: Mapping[str, np.ndarray],
    chain,
    path: Path,
    fps: float = 20.0,
    speed: float | None = None,
    *,
    frames: int = 45,
    dpi: float = 80.0,
    figsize: tuple[float, float] = (5.0, 4.0),
) -> Path:
    """Write an animated GIF of the biped and its SLIP model.

    Parameters
    ----------
    traj : mapping of str -> ndarray
        Columns of :func:`slipgait.analysis.trajectory.sample_hops`; one or several hops.
    chain : slipgait.models.chain.PlanarChain
        The biped (:meth:`~PlanarChain.joint_positions`).
    path : pathlib.Path
        Output file, must end in ``.gif``; parent folders are created.
    fps : float
        Playback rate, frames per second (> 0).
    speed : float or None
        None: use ``frames`` frames.  Otherwise playback speed relative to real time (> 0);
        the frame count follows from the trajectory's duration (see the module docstring).
    frames : int
        Number of frames (>= 2) spread uniformly over the trajectory when ``speed`` is None.
    dpi : float
        Resolution of the frames (5 x 4 in at 80 dpi: 400 x 320 px).
    figsize : (float, float)
        Figure size in inches.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    n_rows = check_columns(traj, _COLUMNS + tuple(joint_angle_columns(chain)))
    path = Path(path)
    if path.suffix.lower() != ".gif":
        raise ValueError(f"GIF path must end in .gif, got {path}")
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be positive, got {fps}")
    t = np.asarray(traj["t"], float)
    duration = float(t[-1] - t[0])
    if speed is not None:
        if not (np.isfinite(speed) and speed > 0):
            raise ValueError(f"speed must be positive, got {speed}")
        count = int(min(MAX_FRAMES, max(2, np.floor(duration * fps / speed + 1e-9) + 1)))
    else:
        if int(frames) < 2:
            raise ValueError(f"frames must be >= 2, got {frames}")
        count = int(frames)
    rows = _frame_rows(t, count)

    phase = phases(traj)
    hop = np.asarray(traj["hop"]).astype(int)
    q = np.column_stack([np.asarray(traj[c], float) for c in joint_angle_columns(chain)])
    foot = np.column_stack((np.asarray(traj["foot_x"], float), np.asarray(traj["foot_y"], float)))
    com = np.column_stack((np.asarray(traj["com_x"], float), np.asarray(traj["com_y"], float)))
    slip = slip_mass_positions(traj)
    pts = {int(k): chain.joint_positions(q[k], foot[k]) for k in np.unique(rows)}

    # fixed limits over the whole motion (a subsample of rows plus every frame)
    sub = np.unique(np.concatenate((np.linspace(0, n_rows - 1, _LIMIT_SAMPLES).astype(int), rows)))
    allp = np.vstack(
        [pts[int(k)] if int(k) in pts else chain.joint_positions(q[k], foot[k]) for k in sub]
        + [com[sub], slip[sub][np.all(np.isfinite(slip[sub]), axis=1)]]
    )
    pad = 0.03
    xlo, xhi = float(allp[:, 0].min()) - pad, float(allp[:, 0].max()) + pad
    ylo, yhi = min(float(allp[:, 1].min()), 0.0) - pad, float(allp[:, 1].max()) + pad

    # Fixed layout, axis limits widened to the axes' aspect so that "equal" changes nothing.
    rect = (0.15, 0.12, 0.82, 0.8)  # left, bottom, width, height (figure fractions)
    box_w, box_h = figsize[0] * rect[2], figsize[1] * rect[3]
    scale = max((xhi - xlo) / box_w, (yhi - ylo) / box_h)  # m per inch
    xc, yc = 0.5 * (xlo + xhi), 0.5 * (ylo + yhi)
    xlim = (xc - 0.5 * scale * box_w, xc + 0.5 * scale * box_w)
    ylim = (yc - 0.5 * scale * box_h, yc + 0.5 * scale * box_h)

    fig = Figure(figsize=figsize, dpi=dpi)
    _FrameCanvas(fig)
    background = _static_background(fig, rect, xlim, ylim)
    ax = fig.add_axes(rect)
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_aspect("equal", adjustable="box")
    ax.set_axis_off()
    fig.add_artist(_Pixels(background))

    (trace,) = ax.plot([], [], color="0.6", lw=0.8)
    (spring,) = ax.plot([], [], color=_SLIP_COLOR, lw=1.0, zorder=2)
    (body,) = ax.plot([], [], "-o", color=_STANCE_COLOR, lw=2.5, ms=4, zorder=3)
    (mass,) = ax.plot([], [], "o", mfc="none", mec=_SLIP_COLOR, ms=9, zorder=4)
    (cm,) = ax.plot([], [], "o", color="k", ms=4, zorder=5)
    label = ax.text(
        0.02, 0.97, "", transform=ax.transAxes, va="top", ha="left", fontsize=9, family="monospace"
    )
    multi = np.unique(hop).size > 1
    t0 = t[0]

    def update(j: int):
        k = int(rows[j])
        p = pts[k]
        stance = phase[k] == STANCE
        body.set_data(p[:, 0], p[:, 1])
        body.set_color(_STANCE_COLOR if stance else _FLIGHT_COLOR)
        if stance and np.all(np.isfinite(slip[k])):
            s = spring_points(foot[k], slip[k], coils=7, width=0.012)
            spring.set_data(s[:, 0], s[:, 1])
            mass.set_data([slip[k, 0]], [slip[k, 1]])
        else:
            spring.set_data([], [])
            mass.set_data([], [])
        cm.set_data([com[k, 0]], [com[k, 1]])
        trace.set_data(com[: k + 1, 0], com[: k + 1, 1])
        text = f"t = {t[k] - t0:6.3f} s  {phase[k]}"
        label.set_text(f"{text}  hop {hop[k]}" if multi else text)
        return body, spring, mass, cm, trace, label

    path.parent.mkdir(parents=True, exist_ok=True)
    anim = FuncAnimation(
        fig, update, frames=count, blit=False, repeat=False, cache_frame_data=False
    )
    anim.save(path, writer=_FastPillowWriter(fps=fps), dpi=dpi)
    return path
