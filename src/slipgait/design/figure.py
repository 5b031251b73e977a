"""Figures of a design study: its Pareto front and its one-at-a-time sensitivity (matplotlib,
Agg backend; no physics here)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["write_pareto_figure", "write_sensitivity_figure"]


def write_pareto_figure(
    torque: np.ndarray,
    cot: np.ndarray,
    speed: np.ndarray,
    front: np.ndarray,
    path: Path,
    counts: dict[str, int],
) -> None:
    """Peak |tau| against cost of transport and against speed; the front coloured by speed.

    ``torque``, ``cot``, ``speed``: the solved points' objectives; ``front``: their Pareto mask;
    ``counts``: points per status (for the title).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.6), constrained_layout=True)
    finite = np.isfinite(torque) & np.isfinite(cot) & np.isfinite(speed)
    rest = finite & ~front
    vmin = float(np.min(speed[finite])) if finite.any() else 0.0
    vmax = float(np.max(speed[finite])) if finite.any() else 1.0
    sc = None
    for ax, x, xlabel in (
        (axes[0], cot, "cost of transport W+/(M g d) (1)"),
        (axes[1], speed, "forward speed (m/s)"),
    ):
        ax.scatter(x[rest], torque[rest], s=8, c="0.75", label="solved points", linewidths=0)
        sc = ax.scatter(
            x[front],
            torque[front],
            s=22,
            c=speed[front],
            cmap="viridis",
            vmin=vmin,
            vmax=vmax if vmax > vmin else vmin + 1e-9,
            edgecolors="k",
            linewidths=0.4,
            label="Pareto front",
        )
        ax.set_xlabel(xlabel)
        ax.set_ylabel("peak |tau| over knee and hip (N m)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    fig.colorbar(sc, ax=axes[1], label="forward speed (m/s)")
    axes[0].set_title("least torque and least cost of transport")
    axes[1].set_title("least torque and most speed")
    text = ", ".join(f"{v} {k}" for k, v in counts.items())
    fig.suptitle(f"design study: {text}; {int(front.sum())} points on the Pareto front")
    from slipgait.io.output import atomic_file

    with atomic_file(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=120)
    plt.close(fig)


def write_sensitivity_figure(
    lines: dict[str, list[dict]],
    center: dict[str, float],
    path: Path,
    title: str,
) -> None:
    """One-at-a-time sensitivity (``design = "oat"``): peak |tau| and the largest |multiplier|
    against each parameter's relative change, one column per link (and one for the rest).

    ``lines``: each parameter's rows sorted by its value (:func:`slipgait.design.sensitivity
    .oat_lines`); ``center``: the base values; unsolved points are gaps.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups: dict[str, list[str]] = {}
    for name in lines:
        head = name.rsplit(".", 1)[0]
        groups.setdefault(head if head not in ("slip", "gait") else "SLIP and gait", []).append(
            name
        )
    ncol = len(groups)
    fig, axes = plt.subplots(
        2, ncol, figsize=(3.6 * ncol + 0.6, 6.4), sharex=True, sharey="row", squeeze=False,
        constrained_layout=True,
    )  # fmt: skip
    base_tau = None
    for col, (head, names) in enumerate(groups.items()):
        top, bottom = axes[0, col], axes[1, col]
        for k, name in enumerate(names):
            color = f"C{k}"
            rows = lines[name]
            p0 = center[name]
            rel = np.array([100.0 * (r[name] - p0) / p0 for r in rows])
            ok = np.array([r["status"] == "ok" for r in rows])

            def col_of(key, rows=rows, ok=ok):
                return np.array(
                    [
                        r.get(key) if good and r.get(key) is not None else np.nan
                        for r, good in zip(rows, ok, strict=True)
                    ],
                    dtype=float,
                )

            tau = col_of("peak_abs_tau_Nm")
            label = name.rsplit(".", 1)[1] if head != "SLIP and gait" else name
            top.plot(rel, tau, "o-", ms=3, color=color, label=label)
            bottom.plot(rel, col_of("max_abs_multiplier"), "--", color=color, lw=1)
            closed = col_of("closed_loop_max_abs_multiplier")
            if np.isfinite(closed).any():
                bottom.plot(rel, closed, "o-", ms=3, color=color, lw=1.2)
            at = [r for r in rows if r[name] == p0 and r["status"] == "ok"]
            if at:
                base_tau = at[0]["peak_abs_tau_Nm"]
        top.set_title(head)
        top.legend(fontsize=8, loc="best")
        top.grid(True, alpha=0.3)
        bottom.axhline(1.0, color="k", lw=0.8)
        bottom.grid(True, alpha=0.3)
        bottom.set_xlabel("change from the base robot (%)")
    if base_tau is not None:
        for ax in axes[0]:
            ax.axhline(base_tau, color="0.5", lw=0.8, ls=":")
    axes[0, 0].set_ylabel("peak |tau| over knee and hip (N m)")
    axes[1, 0].set_ylabel("largest |multiplier|\n(dashed: open loop; solid: closed loop)")
    axes[1, 0].set_yscale("log")
    fig.suptitle(title)
    from slipgait.io.output import atomic_file

    with atomic_file(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=120)
    plt.close(fig)
