"""Figure of a perturbed start: does the touchdown state return to the periodic gait?"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from slipgait.viz.figures import _new_figure, _save

__all__ = ["write_perturbation_figure"]


def write_perturbation_figure(perturbation: dict[str, np.ndarray], path: Path) -> Path:
    """Deviation of the touchdown state from the gait per hop, log scale, beside the slope
    ``|lambda_max|^k`` of the largest Floquet multiplier (drawn through the last hop).

    ``perturbation`` has the columns ``hop``, ``deviation_simulated`` (hybrid simulation with
    event touchdown and plastic impact), ``deviation_return_map`` (the linearized section's
    map) and ``predicted``.
    """
    fig, axes = _new_figure((6.0, 4.0))
    ax = axes[0, 0]
    k = perturbation["hop"]
    ax.semilogy(k, perturbation["deviation_simulated"], "o-", label="hybrid simulation")
    ax.semilogy(
        k, perturbation["deviation_return_map"], "s--", mfc="none", label="plan-end return map"
    )
    ax.semilogy(k, perturbation["predicted"], "k:", label=r"slope of $|\lambda_{max}|^k$")
    ax.set_xlabel("hop k (touchdown number)")
    ax.set_ylabel(r"$\|x_k - x^*\|$ (rad, rad/s)")
    ax.set_title("Perturbed start: touchdown state vs the periodic gait")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, Path(path))
