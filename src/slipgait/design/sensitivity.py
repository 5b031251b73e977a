"""One-at-a-time sensitivity of a design study (``design = "oat"``): what each parameter does.

For each varied parameter ``p`` (base value ``p0``), its line of points (``p`` at each of its
values, every other parameter at the base point) gives, for the peak torque
``tau = peak_abs_tau_Nm`` (the largest peak |tau| over the joints):

* ``best_relative_change`` and ``best_peak_abs_tau_Nm``: the value of the line with the least
  peak torque, as ``(p - p0) / p0``, and that torque; ``best_change_percent``:
  ``100 (tau_best - tau_0) / tau_0`` against the base point's ``tau_0``;
* ``elasticity``: ``d ln tau / d ln p`` at the base point, the central difference over the
  nearest values on either side, ``ln(tau_+ / tau_-) / ln(p_+ / p_-)`` (a one-sided difference
  when the base point is at an end; NaN when the line has no solved neighbour): a 1 % change
  of ``p`` changes the peak torque by about ``elasticity`` %;
* the ends of the line, and the stability at the best value (open-loop and, when the study
  computed it, closed-loop largest |multiplier|).

Rows are sorted by ``best_change_percent`` (the largest reduction first).  Only solved points
(status ``ok``) count; ``failed`` says how many of the line did not solve.  What it does not
show: interactions between parameters (each line moves one parameter alone; a Latin
hypercube study shows combinations).
"""

from __future__ import annotations

import math

__all__ = ["SENSITIVITY_COLUMNS", "sensitivity_table", "oat_lines"]

SENSITIVITY_COLUMNS = (
    "parameter",
    "base_value",
    "base_peak_abs_tau_Nm",
    "points",
    "failed",
    "elasticity",
    "best_relative_change",
    "best_value",
    "best_peak_abs_tau_Nm",
    "best_change_percent",
    "best_max_abs_multiplier",
    "best_closed_loop_max_abs_multiplier",
    "low_relative_change",
    "low_peak_abs_tau_Nm",
    "high_relative_change",
    "high_peak_abs_tau_Nm",
)


def oat_lines(rows: list[dict], names: list[str], center: list[float]) -> dict[str, list[dict]]:
    """The rows of each parameter's line, sorted by its value; the base point in every line."""
    base = [r for r in rows if all(r[n] == c for n, c in zip(names, center, strict=True))]
    lines = {}
    for j, name in enumerate(names):
        line = [
            r
            for r in rows
            if r[name] != center[j]
            and all(r[n] == c for k, (n, c) in enumerate(zip(names, center, strict=True)) if k != j)
        ]
        lines[name] = sorted(line + base, key=lambda r: r[name])
    return lines


def _rel(value: float, base: float) -> float:
    return (value - base) / base if base != 0 else math.nan


def _finite(x) -> bool:
    return x is not None and math.isfinite(x)


def sensitivity_table(rows: list[dict], names: list[str], center: list[float]) -> list[dict]:
    """One row per parameter (module docstring), the largest torque reduction first."""
    out = []
    base_rows = [r for r in rows if all(r[n] == c for n, c in zip(names, center, strict=True))]
    base = base_rows[0] if base_rows else None
    tau0 = base["peak_abs_tau_Nm"] if base and base["status"] == "ok" else math.nan
    for (name, line), p0 in zip(oat_lines(rows, names, center).items(), center, strict=True):
        ok = [r for r in line if r["status"] == "ok" and _finite(r["peak_abs_tau_Nm"])]
        rec = dict.fromkeys(SENSITIVITY_COLUMNS, math.nan)
        rec.update(
            parameter=name,
            base_value=p0,
            base_peak_abs_tau_Nm=tau0,
            points=len(line),
            failed=len(line) - len(ok),
        )
        if ok:
            best = min(ok, key=lambda r: r["peak_abs_tau_Nm"])
            closed = best.get("closed_loop_max_abs_multiplier")
            rec.update(
                best_relative_change=_rel(best[name], p0),
                best_value=best[name],
                best_peak_abs_tau_Nm=best["peak_abs_tau_Nm"],
                best_change_percent=100.0 * (best["peak_abs_tau_Nm"] - tau0) / tau0,
                best_max_abs_multiplier=best["max_abs_multiplier"],
                best_closed_loop_max_abs_multiplier=closed if _finite(closed) else math.nan,
                low_relative_change=_rel(ok[0][name], p0),
                low_peak_abs_tau_Nm=ok[0]["peak_abs_tau_Nm"],
                high_relative_change=_rel(ok[-1][name], p0),
                high_peak_abs_tau_Nm=ok[-1]["peak_abs_tau_Nm"],
            )
            below = [r for r in ok if r[name] < p0]
            above = [r for r in ok if r[name] > p0]
            at = [r for r in ok if r[name] == p0]
            lo = below[-1] if below else (at[0] if at else None)
            hi = above[0] if above else (at[0] if at else None)
            if lo is not None and hi is not None and lo is not hi and lo[name] > 0:
                rec["elasticity"] = math.log(hi["peak_abs_tau_Nm"] / lo["peak_abs_tau_Nm"]) / (
                    math.log(hi[name] / lo[name])
                )
        out.append(rec)
    out.sort(key=lambda r: r["best_change_percent"] if _finite(r["best_change_percent"]) else 1e9)
    return out
