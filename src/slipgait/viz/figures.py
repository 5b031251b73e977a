"""Static figures of simulated hops, after Meghdari et al. 2008, Figs. 4-8 and 12.

:func:`write_hop_figures` turns a sampled trajectory (the column dict of
:func:`slipgait.analysis.trajectory.sample_hops`) into PNG files:

===========================  ======================================================  =========
file                         content                                                 rows used
===========================  ======================================================  =========
``fig04_joint_angles.png``   shank, thigh, torso angle (rad), 3 panels               all
``fig05_slip_states.png``    SLIP leg length / angle with the biped's rho / psi      stance
``fig06_snapshots.png``      stick-figure snapshots with the SLIP leg and the CoM    all
``fig07_torques.png``        knee and hip torque (N m)                               all
``fig08_ground_forces.png``  ground force, biped vs SLIP, x and y (N)                stance
``fig12_force_error.png``    biped minus SLIP ground force, x and y (N)              stance
``slip_tracking_error.png``  abs(rho - r) (m) and abs(psi - phi) (rad), log scale    stance
===========================  ======================================================  =========

Horizontal axis.  For a single hop it is the percentage of the hop cycle, 0 % at the first row
(touchdown) and 100 % at the last (the next touchdown), as in the paper.  For several hops it is
the time in s.  Flight is shaded grey and takeoff marked by a dashed vertical line (touchdowns
after the first by a dotted one).  Stance-only figures of a single hop are cut to the stance
part of the cycle; their x axis is still the percentage of the whole cycle.

Line breaks.  The instant between two phases appears twice in the trajectory (last row of one
phase, first row of the next).  Every curve is broken there, so a jump of a torque or force at
takeoff shows as a gap instead of a vertical line that looks like data.

Snapshots (Fig. 6).  The frames are drawn side by side: frame ``k`` is shifted by ``k * D``
along x (``D`` is printed in the axis label and chosen so that the frames do not overlap),
otherwise in world coordinates with equal aspect.  One hop moves the biped only a few cm, so
frames at their true positions would overlap into an unreadable blot.

Only the Agg canvas is used (``matplotlib.figure.Figure`` objects, no pyplot), so importing
or calling this module never selects a GUI backend or leaks figures.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import NullFormatter, ScalarFormatter

__all__ = ["write_hop_figures", "FIGURE_FILES"]

STANCE = "stance"
FLIGHT = "flight"
DPI = 120

FIGURE_FILES = (
    "fig04_joint_angles.png",
    "fig05_slip_states.png",
    "fig06_snapshots.png",
    "fig07_torques.png",
    "fig08_ground_forces.png",
    "fig12_force_error.png",
    "slip_tracking_error.png",
)
"""Names of the files written by :func:`write_hop_figures`, in order."""

_PAPER = "Meghdari et al. 2008"
_FLIGHT_SHADE = "0.92"
_STANCE_COLOR = "tab:blue"
_FLIGHT_COLOR = "tab:orange"
_SLIP_COLOR = "tab:red"

_BASE_COLUMNS = (
    "t",
    "hop",
    "phase",
    "foot_x",
    "foot_y",
    "com_x",
    "com_y",
    "rho",
    "psi",
    "slip_r",
    "slip_phi",
    "grf_x",
    "grf_y",
    "slip_grf_x",
    "slip_grf_y",
)


# --------------------------------------------------------------------------------------------
# Shared helpers (also used by slipgait.viz.animation)
# --------------------------------------------------------------------------------------------


def check_columns(traj: Mapping[str, np.ndarray], names: Sequence[str]) -> int:
    """Raise ``ValueError`` unless every column in ``names`` is present with a common length.

    Returns the number of rows (>= 2).
    """
    missing = [k for k in names if k not in traj]
    if missing:
        raise ValueError(f"trajectory lacks column(s): {', '.join(missing)}")
    lengths = {k: len(np.asarray(traj[k])) for k in names}
    if len(set(lengths.values())) != 1:
        raise ValueError(f"trajectory columns differ in length: {lengths}")
    n = lengths[names[0]]
    if n < 2:
        raise ValueError(f"trajectory needs at least 2 rows, got {n}")
    t = np.asarray(traj["t"], float)
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0):
        raise ValueError("trajectory column 't' must be finite and non-decreasing")
    return n


def joint_angle_columns(chain) -> list[str]:
    """``theta1..n`` for the ``n``-link chain."""
    return [f"theta{i + 1}" for i in range(chain.n)]


def link_names(chain) -> list[str]:
    """Link labels from the chain (``link i`` where a link has no name)."""
    out = []
    for i, link in enumerate(getattr(chain, "links", ())[: chain.n]):
        out.append(str(getattr(link, "name", "") or f"link {i + 1}"))
    return out + [f"link {i + 1}" for i in range(len(out), chain.n)]


def phases(traj: Mapping[str, np.ndarray]) -> np.ndarray:
    """The phase column as an array of ``str``."""
    return np.asarray(traj["phase"]).astype(str)


def slip_mass_positions(traj: Mapping[str, np.ndarray]) -> np.ndarray:
    """(rows, 2) positions of the SLIP point mass, m; NaN where there is no SLIP (flight)."""
    r = np.asarray(traj["slip_r"], float)
    phi = np.asarray(traj["slip_phi"], float)
    x = np.asarray(traj["foot_x"], float) + r * np.sin(phi)
    return np.column_stack((x, r * np.cos(phi)))


def spring_points(
    p0: np.ndarray, p1: np.ndarray, coils: int = 6, width: float = 0.008
) -> np.ndarray:
    """Zigzag polyline of a spring from ``p0`` to ``p1`` (m): straight ends, ``coils`` zigzags.

    ``width`` is the peak-to-peak zigzag width in m. Returns an array of shape (2 coils + 4, 2).
    """
    p0 = np.asarray(p0, float)
    p1 = np.asarray(p1, float)
    d = p1 - p0
    length = float(np.hypot(*d))
    if not np.isfinite(length) or length < 1e-12:
        return np.vstack((p0, p1))
    u = d / length
    nrm = np.array([-u[1], u[0]])
    s = np.concatenate(([0.0, 0.15], np.linspace(0.15, 0.85, 2 * coils + 1)[1:-1], [0.85, 1.0]))
    off = np.zeros_like(s)
    off[2:-2] = 0.5 * width * np.where(np.arange(2 * coils - 1) % 2 == 0, 1.0, -1.0)
    return p0 + np.outer(s * length, u) + np.outer(off, nrm)


@dataclass(frozen=True)
class _Timeline:
    """Horizontal axis and phase segments of a trajectory."""

    x: np.ndarray
    xlabel: str
    stance: np.ndarray  # bool per row
    starts: np.ndarray  # first row of each segment (constant phase and hop)
    stops: np.ndarray  # one past the last row of each segment
    seg_phase: np.ndarray
    multi: bool
    bidx: np.ndarray  # row index per plotted point, -1 = line break

    def broken(self, y: np.ndarray, mask: np.ndarray | None = None) -> tuple:
        """(x, y) with NaN breaks between segments; rows outside ``mask`` become NaN."""
        y = np.asarray(y, float)
        if mask is not None:
            y = np.where(mask, y, np.nan)
        ok = self.bidx >= 0
        xs = np.full(self.bidx.shape, np.nan)
        ys = np.full(self.bidx.shape, np.nan)
        xs[ok] = self.x[self.bidx[ok]]
        ys[ok] = y[self.bidx[ok]]
        return xs, ys

    def stance_xlim(self) -> tuple[float, float] | None:
        """x range of the stance rows for a single hop (None for several hops or no stance)."""
        if self.multi or not self.stance.any():
            return None
        xs = self.x[self.stance]
        lo, hi = float(xs.min()), float(xs.max())
        pad = 0.02 * (hi - lo) if hi > lo else 1.0
        return lo - pad, hi + pad


def timeline(traj: Mapping[str, np.ndarray]) -> _Timeline:
    """Percentage of the cycle (one hop) or time in s (several hops), and phase segments."""
    t = np.asarray(traj["t"], float)
    phase = phases(traj)
    hop = np.asarray(traj["hop"]).astype(int)
    change = (phase[1:] != phase[:-1]) | (hop[1:] != hop[:-1])
    starts = np.concatenate(([0], np.flatnonzero(change) + 1))
    stops = np.concatenate((starts[1:], [t.size]))
    multi = np.unique(hop).size > 1
    if multi:
        x, label = t.copy(), "time (s)"
    else:
        span = t[-1] - t[0]
        x = 100.0 * (t - t[0]) / span if span > 0 else np.zeros_like(t)
        label = "percentage of cycle (%)"
    pieces = []
    for a, b in zip(starts, stops, strict=True):
        pieces.append(np.arange(a, b))
        pieces.append(np.array([-1]))
    bidx = np.concatenate(pieces[:-1]) if pieces else np.zeros(0, int)
    return _Timeline(
        x=x,
        xlabel=label,
        stance=phase == STANCE,
        starts=starts,
        stops=stops,
        seg_phase=phase[starts],
        multi=multi,
        bidx=bidx,
    )


def _mark_phases(ax, tl: _Timeline) -> None:
    """Shade flight, dashed line at takeoff, dotted line at later touchdowns."""
    first_shade = first_to = first_td = True
    for a, b, ph in zip(tl.starts, tl.stops, tl.seg_phase, strict=True):
        xa, xb = tl.x[a], tl.x[b - 1]
        if ph == FLIGHT:
            ax.axvspan(
                xa,
                xb,
                color=_FLIGHT_SHADE,
                zorder=0,
                lw=0,
                label="flight" if first_shade else None,
            )
            first_shade = False
            if a > 0:
                ax.axvline(xa, color="0.35", ls="--", lw=0.9, label="takeoff" if first_to else None)
                first_to = False
        elif ph == STANCE and a > 0:
            ax.axvline(xa, color="0.35", ls=":", lw=0.9, label="touchdown" if first_td else None)
            first_td = False


def _new_figure(
    figsize: tuple[float, float],
    nrows: int = 1,
    ncols: int = 1,
    *,
    sharex: bool = False,
    left: float = 0.85,
    right: float = 0.2,
    bottom: float = 0.55,
    top: float = 0.6,
    wgap: float = 0.85,
    hgap: float = 0.45,
):
    """Figure on an Agg canvas with an ``nrows x ncols`` grid; margins and gaps in inches.

    A fixed layout instead of ``layout="constrained"``, which would cost a second draw per
    figure (about half of the time spent here).
    """
    w, h = figsize
    fig = Figure(figsize=figsize, dpi=DPI)
    FigureCanvasAgg(fig)
    aw = (w - left - right - (ncols - 1) * wgap) / ncols
    ah = (h - top - bottom - (nrows - 1) * hgap) / nrows
    axes = fig.subplots(
        nrows,
        ncols,
        sharex=sharex,
        squeeze=False,
        gridspec_kw={
            "left": left / w,
            "right": 1.0 - right / w,
            "bottom": bottom / h,
            "top": 1.0 - top / h,
            "wspace": wgap / aw,
            "hspace": hgap / ah,
        },
    )
    return fig, axes


def _save(fig: Figure, path: Path) -> Path:
    # zlib level 1: about 3x faster than Pillow's default for ~20 % larger files
    fig.savefig(path, dpi=DPI, pil_kwargs={"compress_level": 1})
    return path


def _finish_axes(ax, tl: _Timeline, ylabel: str, xlim=None, legend: bool = True) -> None:
    ax.set_xlabel(tl.xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, lw=0.4, alpha=0.6)
    if xlim is not None:
        ax.set_xlim(*xlim)
    else:
        ax.set_xlim(tl.x[0], tl.x[-1])
    if legend:
        ax.legend(loc="best", fontsize=8, framealpha=0.85)


def _sci(ax) -> None:
    fmt = ScalarFormatter(useMathText=True)
    fmt.set_powerlimits((-2, 3))
    ax.yaxis.set_major_formatter(fmt)


# --------------------------------------------------------------------------------------------
# The figures
# --------------------------------------------------------------------------------------------


def _fig04(traj, chain, tl, path):
    names = link_names(chain)
    n = chain.n
    fig, axes = _new_figure((7.0, 2.1 * n + 0.7), n, 1, sharex=True, hgap=0.35)
    axes = axes[:, 0]
    letters = "abcdefghij"
    for i, ax in enumerate(axes):
        _mark_phases(ax, tl)
        ax.plot(*tl.broken(traj[f"theta{i + 1}"]), color="C0", lw=1.4, label=f"$\\theta_{i + 1}$")
        ax.set_title(f"({letters[i % 10]}) {names[i]} angle $\\theta_{i + 1}$", fontsize=10)
        _finish_axes(ax, tl, "angle (rad)", legend=i == 0)
        if i < n - 1:
            ax.set_xlabel("")
    fig.suptitle(f"Fig. 4 ({_PAPER}): biped joint angles (absolute, from the vertical)")
    return _save(fig, path)


def _fig05(traj, tl, path):
    fig, axes = _new_figure((10.0, 4.0), 1, 2)
    ax1, ax2 = axes[0]
    xlim = tl.stance_xlim()
    st = tl.stance
    for ax, slip, bip, title, ylabel, sl, bl in (
        (ax1, "slip_r", "rho", "spring length", "length (m)", "SLIP $r$", r"biped $\rho$"),
        (ax2, "slip_phi", "psi", "spring angle", "angle (rad)", r"SLIP $\varphi$", r"biped $\psi$"),
    ):
        if tl.multi:
            _mark_phases(ax, tl)
        ax.plot(*tl.broken(traj[slip], st), color="C0", lw=2.6, alpha=0.6, label=sl)
        ax.plot(*tl.broken(traj[bip], st), color="k", lw=1.0, ls="--", label=bl)
        ax.set_title(f"{title} (stance)", fontsize=10)
        _finish_axes(ax, tl, ylabel, xlim=xlim)
    fig.suptitle(f"Fig. 5 ({_PAPER}): SLIP states, with the biped's foot-CoM polar coordinates")
    return _save(fig, path)


def _fig06(traj, chain, path, frames: int = 12):
    t = np.asarray(traj["t"], float)
    phase = phases(traj)
    hop = np.asarray(traj["hop"]).astype(int)
    q = np.column_stack([np.asarray(traj[c], float) for c in joint_angle_columns(chain)])
    foot = np.column_stack((np.asarray(traj["foot_x"], float), np.asarray(traj["foot_y"], float)))
    com = np.column_stack((np.asarray(traj["com_x"], float), np.asarray(traj["com_y"], float)))
    slip = slip_mass_positions(traj)

    idx = np.clip(np.searchsorted(t, np.linspace(t[0], t[-1], frames)), 0, t.size - 1)
    # put the takeoff instants (last stance row before a flight row) into the sequence
    takeoffs = np.flatnonzero((phase[:-1] == STANCE) & (phase[1:] == FLIGHT))
    for e in takeoffs:
        idx[np.argmin(np.abs(t[idx] - t[e]))] = e
    idx = np.unique(idx)

    pts = [chain.joint_positions(q[k], foot[k]) for k in idx]
    width = max(
        float(np.ptp(np.concatenate((p[:, 0], [com[k, 0]])))) for p, k in zip(pts, idx, strict=True)
    )
    spacing = float(np.ceil((width + 0.03) * 100.0) / 100.0)  # m, rounded up to cm
    top = max(float(p[:, 1].max()) for p in pts)

    multi = np.unique(hop).size > 1
    lo = min(float(p[:, 0].min()) + j * spacing for j, p in enumerate(pts)) - 0.03
    hi = max(float(p[:, 0].max()) + j * spacing for j, p in enumerate(pts)) + 0.03
    ylo, yhi = (-0.075 if multi else -0.06), top + 0.075
    # size the figure to the data aspect (equal axes) so that no blank margin is left over
    left, right, bottom, topm = 0.8, 0.2, 0.55, 0.35
    ah = 3.3
    aw = ah * (hi - lo) / (yhi - ylo)
    if aw > 15.0:
        aw, ah = 15.0, 15.0 * (yhi - ylo) / (hi - lo)
    figsize = (left + right + aw, bottom + topm + ah)
    fig, axes = _new_figure(figsize, left=left, right=right, bottom=bottom, top=topm)
    ax = axes[0, 0]
    for j, (k, p) in enumerate(zip(idx, pts, strict=True)):
        dx = j * spacing
        stance = phase[k] == STANCE
        color = _STANCE_COLOR if stance else _FLIGHT_COLOR
        ax.plot(p[:, 0] + dx, p[:, 1], "-o", color=color, lw=2.2, ms=3.5, zorder=3)
        if stance and np.all(np.isfinite(slip[k])):
            s = spring_points(foot[k], slip[k], coils=6, width=0.012)
            ax.plot(s[:, 0] + dx, s[:, 1], color=_SLIP_COLOR, lw=0.9, zorder=2)
            ax.plot(slip[k, 0] + dx, slip[k, 1], "o", mfc="none", mec=_SLIP_COLOR, ms=8, zorder=4)
        ax.plot(com[k, 0] + dx, com[k, 1], "o", color="k", ms=4, zorder=5)
        label = f"{t[k] - t[0]:.3f} s\n{phase[k]}"
        if multi:
            label += f"\nhop {hop[k]}"
        ax.text(foot[k, 0] + dx, -0.012, label, ha="center", va="top", fontsize=7)
    ax.axhline(0.0, color="0.3", lw=1.2, zorder=1)
    ax.set_xlim(lo, hi)
    ax.set_ylim(ylo, yhi)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel(f"x (m) + k · {spacing:.2f} m  (frame k drawn shifted for clarity)")
    ax.set_ylabel("y (m)")
    handles = [
        Line2D([], [], color=_STANCE_COLOR, marker="o", ms=3.5, lw=2.2, label="biped, stance"),
        Line2D([], [], color=_FLIGHT_COLOR, marker="o", ms=3.5, lw=2.2, label="biped, flight"),
        Line2D([], [], color=_SLIP_COLOR, lw=0.9, label="SLIP leg (spring)"),
        Line2D([], [], color=_SLIP_COLOR, marker="o", mfc="none", ls="", ms=8, label="SLIP mass"),
        Line2D([], [], color="k", marker="o", ls="", ms=4, label="biped CoM"),
    ]
    ax.legend(handles=handles, loc="upper center", ncol=5, fontsize=8, bbox_to_anchor=(0.5, 1.0))
    since = f" (times from t = {t[0]:.3f} s)" if t[0] != 0.0 else ""
    ax.set_title(
        f"Fig. 6 ({_PAPER}): synchronization of the biped with its SLIP model{since}",
        fontsize=10,
    )
    return _save(fig, path)


def _fig07(traj, tl, path):
    taus = [k for k in traj if k.startswith("tau_")]
    if not taus:
        raise ValueError("trajectory has no torque column (tau_*)")
    fig, axes = _new_figure((7.5, 4.3), top=0.4)
    ax = axes[0, 0]
    _mark_phases(ax, tl)
    for j, name in enumerate(taus):
        joint = name[4:]
        ax.plot(*tl.broken(traj[name]), color=f"C{j}", lw=1.4, label=f"{joint} joint")
    ax.axhline(0.0, color="0.5", lw=0.6)
    _finish_axes(ax, tl, "torque (N m)")
    ax.set_title(f"Fig. 7 ({_PAPER}): input control torques")
    return _save(fig, path)


def _fig08(traj, tl, path):
    fig, axes = _new_figure((10.0, 4.0), 1, 2)
    axes = axes[0]
    xlim = tl.stance_xlim()
    st = tl.stance
    for ax, c, letter in zip(axes, "xy", "ab", strict=True):
        if tl.multi:
            _mark_phases(ax, tl)
        ax.plot(
            *tl.broken(traj[f"grf_{c}"], st),
            color="C0",
            lw=2.6,
            alpha=0.6,
            label="link-segmental model (biped)",
        )
        ax.plot(
            *tl.broken(traj[f"slip_grf_{c}"], st), color="k", lw=1.0, ls="--", label="SLIP model"
        )
        ax.set_title(f"({letter}) {c.upper()}-component (stance)", fontsize=10)
        _finish_axes(ax, tl, "force (N)", xlim=xlim)
    fig.suptitle(f"Fig. 8 ({_PAPER}): ground reaction forces")
    return _save(fig, path)


def _fig12(traj, tl, path):
    fig, axes = _new_figure((10.0, 4.0), 1, 2)
    axes = axes[0]
    xlim = tl.stance_xlim()
    st = tl.stance
    for ax, c, letter in zip(axes, "xy", "ab", strict=True):
        err = np.asarray(traj[f"grf_{c}"], float) - np.asarray(traj[f"slip_grf_{c}"], float)
        err = np.where(st, err, np.nan)
        if tl.multi:
            _mark_phases(ax, tl)
        finite = err[np.isfinite(err)]
        peak = float(np.max(np.abs(finite))) if finite.size else float("nan")
        ax.plot(
            *tl.broken(err), color="C3", lw=1.2, label=f"biped $-$ SLIP (max |e| = {peak:.2g} N)"
        )
        ax.axhline(0.0, color="0.5", lw=0.6)
        if finite.size and peak == 0.0:
            ax.set_ylim(-1.0, 1.0)
            ax.text(0.5, 0.3, "identically zero", transform=ax.transAxes, ha="center")
        _sci(ax)
        ax.set_title(f"({letter}) {c.upper()}-component (stance)", fontsize=10)
        _finish_axes(ax, tl, "force error (N)", xlim=xlim)
    fig.suptitle(f"Fig. 12 ({_PAPER}): error in ground reaction force, biped minus SLIP")
    return _save(fig, path)


def _tracking(traj, tl, path):
    fig, axes = _new_figure((10.0, 4.0), 1, 2)
    axes = axes[0]
    xlim = tl.stance_xlim()
    st = tl.stance
    specs = (("rho", "slip_r", r"\rho - r", "m"), ("psi", "slip_phi", r"\psi - \varphi", "rad"))
    for ax, (bip, slip, sym, unit) in zip(axes, specs, strict=True):
        err = np.asarray(traj[bip], float) - np.asarray(traj[slip], float)
        mag = np.abs(np.where(st, err, np.nan))
        finite = mag[np.isfinite(mag)]
        peak = float(finite.max()) if finite.size else float("nan")
        if tl.multi:
            _mark_phases(ax, tl)
        pos = np.where(mag > 0, mag, np.nan)
        zeros = " (exact zeros not shown)" if np.any(finite == 0.0) else ""
        ax.plot(*tl.broken(pos), color="C2", lw=1.0, label=f"max {peak:.2g} {unit}{zeros}")
        if np.any(np.isfinite(pos)):
            ax.set_yscale("log")
            small, big = float(np.nanmin(pos)), float(np.nanmax(pos))
            ax.set_ylim(min(small / 2.0, big / 20.0), big * 3.0)  # at least one decade
            ax.yaxis.set_minor_formatter(NullFormatter())
        else:
            ax.set_ylim(-1.0, 1.0)
            ax.text(0.5, 0.5, "identically zero", transform=ax.transAxes, ha="center")
        ax.set_title(f"$|{sym}|$ (stance)", fontsize=10)
        _finish_axes(ax, tl, f"absolute error ({unit})", xlim=xlim)
    fig.suptitle("Synchronization error of the biped's CoM w.r.t. the SLIP mass (eq. 21)")
    return _save(fig, path)


def write_hop_figures(
    traj: Mapping[str, np.ndarray], chain, out_dir: Path, *, snapshot_frames: int = 12
) -> list[Path]:
    """Write the paper-style PNG figures of a sampled trajectory into ``out_dir``.

    Parameters
    ----------
    traj : mapping of str -> ndarray
        Columns of :func:`slipgait.analysis.trajectory.sample_hops` (SI units, radians); one
        or several consecutive hops.
    chain : slipgait.models.chain.PlanarChain
        The biped (link names, ``n`` and :meth:`~PlanarChain.joint_positions`).
    out_dir : pathlib.Path
        Created if missing; existing files of the same names are overwritten.
    snapshot_frames : int
        Number of stick-figure frames of ``fig06_snapshots.png`` over the whole trajectory
        (takeoff instants are always among them).

    Returns
    -------
    list of pathlib.Path
        The written files, in the order of :data:`FIGURE_FILES`.

    Raises
    ------
    ValueError
        A column is missing, the columns differ in length, or there are fewer than 2 rows.
    """
    check_columns(traj, _BASE_COLUMNS + tuple(joint_angle_columns(chain)))
    if snapshot_frames < 1:
        raise ValueError(f"snapshot_frames must be >= 1, got {snapshot_frames}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    tl = timeline(traj)
    f = [out_dir / name for name in FIGURE_FILES]
    return [
        _fig04(traj, chain, tl, f[0]),
        _fig05(traj, tl, f[1]),
        _fig06(traj, chain, f[2], frames=snapshot_frames),
        _fig07(traj, tl, f[3]),
        _fig08(traj, tl, f[4]),
        _fig12(traj, tl, f[5]),
        _tracking(traj, tl, f[6]),
    ]
