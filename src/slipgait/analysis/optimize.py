"""Torque-aware gait selection: the periodic gait that minimises peak |tau| or positive work.

The paper names its high joint torques as its only weak point.  Periodic gaits form a family
(:mod:`slipgait.analysis.periodic`), and this module picks its gentlest member::

    minimise    J(x)                              x = gait variables (touchdown state, T_f)
    subject to  theta3(T_f) = theta3(0), y_f'(T_f) = 0, x_f'(T_f) = 0      (eq. 11, independent)
                mu_required(x) <= friction_limit,  F_y >= 0 in stance,
                y_f(tau) >= 0 inside the flight (the foot does not dip through the ground)
                max |tau| <= torque_limit          (optional)

with ``J`` the peak |tau| over the hop (smoothed as a p-norm with p = 20 so that its gradient
exists; the reported value is the true peak) or the positive mechanical work per hop.  The other
two conditions of eq. 11 follow from these three (module periodic, "Unknowns and conditions"),
so they are not imposed: a rank-deficient equality set would stall SLSQP.  The optimum is then
polished with the Newton solver to the 1e-10 residual of a periodic gait, and re-evaluated.

SLSQP (scipy.optimize.minimize) with forward-difference gradients whose columns, independent
hop evaluations, run through the executor passed in.
"""

from __future__ import annotations

import math
import time
from concurrent.futures import Executor
from dataclasses import replace
from functools import partial

import numpy as np
from scipy.optimize import minimize

from slipgait.analysis.families import gait_metrics
from slipgait.analysis.periodic import (
    GAIT_LABELS,
    GAIT_VARIABLES,
    _split,
    find_periodic_gait,
    gait_vector,
    plan_end_residual,
    with_profile,
)
from slipgait.errors import ConfigError, SimulationFailure
from slipgait.models.layout import FLIGHT, stance_layout
from slipgait.simulation.hop import HopProblem

__all__ = [
    "OBJECTIVES",
    "hop_profile",
    "optimize_gait",
    "constraint_report",
    "InfeasibleOptimum",
]

OBJECTIVES = ("peak-torque", "work")
_P = 20.0  # p-norm exponent of the smoothed peak torque


def hop_profile(info: dict, samples: int = 120) -> dict:
    """Torques, joint powers and ground force over a hop from plan_end_residual's ``info``.

    ``samples`` points per phase, uniformly in time (stance to takeoff, flight to T_f).
    """
    stance, flight, plan = info["stance"], info["flight"], info["plan"]
    chain = info["problem"].chain
    st = stance_layout(chain.n)
    rows_t, rows_tau, rows_rate, grf = [], [], [], []
    for t in np.linspace(stance.t0, stance.t1, samples):
        y = stance.state(t)
        out = stance.model.control(y[st.q], y[st.dq], y[st.r :])
        rows_t.append(t)
        rows_tau.append(out.torque)
        rows_rate.append(np.diff(y[st.dq]))
        grf.append(chain.ground_force(y[st.q], y[st.dq], out.ddq))
    grf = np.array(grf)
    foot_y = []
    for tau in np.linspace(0.0, plan.duration, samples):
        y = flight.raw.sol(tau)
        _, dq, _, _, u = flight.model.solve(tau, y)
        rows_t.append(flight.t0 + tau)
        rows_tau.append(u)
        rows_rate.append(np.diff(dq))
        foot_y.append(y[FLIGHT.foot][1])
    t = np.array(rows_t)
    tau = np.array(rows_tau)
    power = tau * np.array(rows_rate)
    loaded = grf[:, 1] > 1e-6 * grf[:, 1].max()
    return {
        "t": t,
        "tau": tau,
        "power": power,
        "grf": grf,
        "peak_tau": float(np.max(np.abs(tau))),
        "smooth_peak_tau": float(np.sum(np.abs(tau) ** _P) ** (1.0 / _P)),
        "positive_work": float(np.trapezoid(np.maximum(power, 0.0).sum(axis=1), t)),
        "friction": float(np.max(np.abs(grf[loaded, 0] / grf[loaded, 1]))),
        "min_grf_y": float(grf[:, 1].min()),
        # lowest foot height strictly inside the flight (it is 0 at both ends), m
        "min_clearance": float(np.min(foot_y[1:-1])),
    }


def _evaluate(base: HopProblem, objective: str, x_full: np.ndarray) -> np.ndarray:
    """(objective, 3 equality residuals, friction, min grf_y, smooth peak |tau|, min foot
    clearance in flight) at x_full."""
    td, tf = _split(x_full)
    try:
        res, info = plan_end_residual(with_profile(base, x_full), td, tf)
        prof = hop_profile(info)
    except SimulationFailure:
        return np.array([1e3, 1.0, 1.0, 1.0, 1e3, -1e3, 1e3, -1.0])
    obj = prof["smooth_peak_tau"] if objective == "peak-torque" else prof["positive_work"]
    return np.array(
        [
            obj,
            res[0],
            res[3],
            res[4],
            prof["friction"],
            prof["min_grf_y"],
            prof["smooth_peak_tau"],
            prof["min_clearance"],
        ]
    )


class _Cache:
    """Evaluations at x and its finite-difference neighbours, shared by fun, jac, constraints."""

    def __init__(self, base, objective, x_full0, idx, executor, rel_step=1e-6) -> None:
        self.f = partial(_evaluate, base, objective)
        self.x_full0, self.idx, self.executor, self.rel_step = x_full0, idx, executor, rel_step
        self.key = None
        self.count = 0

    def full(self, z):
        x = self.x_full0.copy()
        x[self.idx] = z
        return x

    def at(self, z):
        key = np.asarray(z, float).tobytes()
        if key != self.key:
            steps = self.rel_step * np.maximum(1.0, np.abs(z))
            pts = [self.full(z)] + [
                self.full(z + steps[k] * np.eye(z.size)[k]) for k in range(z.size)
            ]
            vals = (
                list(self.executor.map(self.f, pts))
                if self.executor is not None
                else [self.f(p) for p in pts]
            )
            self.count += len(pts)
            self.value = vals[0]
            self.grad = np.column_stack(
                [(v - vals[0]) / h for v, h in zip(vals[1:], steps, strict=True)]
            )
            self.key = key
        return self.value, self.grad


class InfeasibleOptimum(SimulationFailure):
    """No gait found meets the constraints (exit status 3 in the CLI): ``result`` is what
    :func:`optimize_gait` returned, its ``optimum`` the best gait found."""

    def __init__(self, result: dict, where: str = "") -> None:
        self.result = result
        w = result["worst_violation"]
        unit = f" {w['unit']}" if w["unit"] else ""
        opt = result["optimum"]
        state = [*opt["touchdown_state"]["theta_rad"], *opt["touchdown_state"]["dtheta_rad_s"]]
        state.append(opt["flight_time_s"])
        super().__init__(
            "infeasible",
            "solver",
            None,
            f"no periodic gait meets the constraints: the best found has {w['label']} "
            f"{w['value']:.4g}{unit} against the limit {w['limit']:.4g}{unit} (violation "
            f"{w['violation']:.3g}{unit}); loosen the limit{where}",
            np.array(state),
            GAIT_LABELS[:7],
        )


BINDING = 0.01
"""A constraint is binding at a gait when its value is within 1 % of its limit (for the lower
bounds at 0: within 1e-3 N of the force, 1e-5 m of the clearance)."""
FEASIBILITY_TOLERANCE = 1e-6
"""Relative to the limit: a gait that exceeds a constraint by less is feasible (the polished
gait meets the constraints to SLSQP's tolerance)."""


def constraint_report(
    base: HopProblem,
    gait,
    metrics: dict,
    friction_limit: float,
    torque_limit: float | None,
) -> dict:
    """Each constraint of :func:`optimize_gait` at ``gait`` (with its ``metrics``): value,
    limit, violation (>= 0, in the constraint's unit) and whether it binds.

    The torque limit is checked on the true peak |tau| of the event-based hop (the optimizer
    bounds a smooth p-norm, which is above it), the foot clearance on the hop evaluated at the
    plan end (its lowest point strictly inside the flight)."""
    x = gait_vector(gait.problem)
    td, tf = _split(x)
    try:
        _, info = plan_end_residual(with_profile(base, x), td, tf)
        clearance = hop_profile(info)["min_clearance"]
    except SimulationFailure:
        clearance = -math.inf
    peak = max(v for k, v in metrics.items() if k.startswith("peak_abs_tau_"))
    rows = {
        "friction": ("required friction coefficient", metrics["required_friction_coefficient"],
                     friction_limit, "max", ""),
        "vertical_force": ("min vertical ground force", metrics["min_stance_grf_y_N"], 0.0,
                           "min", "N"),
        "clearance": ("min foot height in flight", clearance, 0.0, "min", "m"),
    }  # fmt: skip
    if torque_limit is not None:
        rows["torque"] = ("peak |tau|", peak, torque_limit, "max", "N m")
    out = {}
    for key, (label, value, limit, sense, unit) in rows.items():
        over = value - limit if sense == "max" else limit - value
        scale = max(abs(limit), 1.0)
        if sense == "max":
            binding = value >= (1.0 - BINDING) * limit
        else:
            binding = value <= {"vertical_force": 1e-3, "clearance": 1e-5}[key]
        out[key] = {
            "label": label,
            "value": value,
            "limit": limit,
            "sense": sense,
            "unit": unit,
            "violation": max(0.0, over),
            "feasible": over <= FEASIBILITY_TOLERANCE * scale,
            "binding": bool(binding),
        }
    return out


def optimize_gait(
    base: HopProblem,
    objective: str,
    friction_limit: float = 1.0,
    torque_limit: float | None = None,
    free: tuple[str, ...] = GAIT_VARIABLES[:7],
    max_iterations: int = 30,
    executor: Executor | None = None,
) -> dict:
    """Minimise ``objective`` over the periodic gaits; returns a JSON-ready dict.

    The reference is the gait nearest the configured touchdown state (that of ``slipgait hop``,
    nearest Table 2); the result reports both, and the relative reduction of the objective.
    """
    if objective not in OBJECTIVES:
        raise ConfigError("--objective", f"expected one of {OBJECTIVES}, got {objective!r}")
    if not (math.isfinite(friction_limit) and friction_limit > 0):
        raise ConfigError("--friction-limit", f"must be positive, got {friction_limit}")
    if torque_limit is not None and not (math.isfinite(torque_limit) and torque_limit > 0):
        raise ConfigError("--torque-limit", f"must be positive, got {torque_limit}")
    t0 = time.perf_counter()
    ref = find_periodic_gait(base, executor=executor)
    ref_metrics = gait_metrics(ref, executor)
    idx = np.array([GAIT_VARIABLES.index(v) for v in free])
    x_full0 = gait_vector(ref.problem)
    cache = _Cache(base, objective, x_full0, idx, executor)
    scale = abs(cache.at(x_full0[idx])[0][0]) or 1.0

    constraints = [
        {"type": "eq", "fun": lambda z: cache.at(z)[0][1:4], "jac": lambda z: cache.at(z)[1][1:4]},
        {
            "type": "ineq",
            "fun": lambda z: np.array(
                [friction_limit - cache.at(z)[0][4], cache.at(z)[0][5], cache.at(z)[0][7]]
            ),
            "jac": lambda z: np.vstack((-cache.at(z)[1][4], cache.at(z)[1][5], cache.at(z)[1][7])),
        },
    ]
    if torque_limit is not None:
        constraints.append(
            {
                "type": "ineq",
                "fun": lambda z: np.array([torque_limit - cache.at(z)[0][6]]),
                "jac": lambda z: -cache.at(z)[1][6:7],
            }
        )
    raw = minimize(
        lambda z: cache.at(z)[0][0] / scale,
        x_full0[idx],
        jac=lambda z: cache.at(z)[1][0] / scale,
        method="SLSQP",
        constraints=constraints,
        options={"maxiter": max_iterations, "ftol": 1e-10},
    )
    x_opt = cache.full(raw.x)
    td, tf = _split(x_opt)
    polish_failure = None
    try:
        best = find_periodic_gait(
            replace(with_profile(base, x_opt), touchdown=td),
            guess=td,
            flight_time=tf,
            free=tuple(free),
            executor=executor,
            seeding=False,
        )
        best_metrics = gait_metrics(best, executor)
    except SimulationFailure as exc:  # SLSQP's point does not polish into a feasible gait
        polish_failure = str(exc)
        best, best_metrics = ref, ref_metrics
    key = "positive_work_J" if objective == "work" else None

    def value(m):
        if key is not None:
            return m[key]
        return max(v for k, v in m.items() if k.startswith("peak_abs_tau_"))

    ref_v, opt_v = value(ref_metrics), value(best_metrics)
    if opt_v > ref_v:  # never report a worse gait than the reference as the optimum
        best, best_metrics, opt_v = ref, ref_metrics, ref_v

    def record(g, m):
        return {
            "touchdown_state": {
                "theta_rad": list(g.touchdown.theta),
                "dtheta_rad_s": list(g.touchdown.dtheta),
            },
            "flight_time_s": g.flight_time,
            "residual": g.residual,
            "objective_value": value(m),
            **m,
        }

    checks = constraint_report(base, best, best_metrics, friction_limit, torque_limit)
    violated = [c for c in checks.values() if not c["feasible"]]
    worst = max(violated, key=lambda c: c["violation"] / max(abs(c["limit"]), 1.0), default=None)

    return {
        "objective": objective,
        "objective_unit": "J" if objective == "work" else "N m",
        "constraints": {
            "friction_limit": friction_limit,
            "torque_limit": torque_limit,
            "min_vertical_ground_force_N": 0.0,
        },
        "free": list(free),
        "reference": record(ref, ref_metrics),
        "optimum": record(best, best_metrics),
        "reduction": (ref_v - opt_v) / ref_v if ref_v else 0.0,
        # the optimum meets every constraint; otherwise "optimum" is the best gait found and
        # "worst_violation" the constraint it misses most (the CLI exits 3)
        "feasible": not violated,
        "constraints_at_optimum": checks,
        "binding_constraints": [c["label"] for c in checks.values() if c["binding"]],
        "worst_violation": None
        if worst is None
        else {k: worst[k] for k in ("label", "value", "limit", "unit", "violation")},
        "polish_failure": polish_failure,
        "slsqp": {
            "success": bool(raw.success),
            "message": str(raw.message),
            "iterations": int(raw.nit),
            "hop_evaluations": cache.count,
        },
        "wall_time_s": time.perf_counter() - t0,
    }
