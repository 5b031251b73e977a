r"""Gaits on request: the periodic gait at a forward speed (and hop height), chosen by a criterion.

Periodic gaits form a family (:mod:`slipgait.analysis.periodic`): with the quintic flight
profile's four shape variables the gait has 11 unknowns (touchdown angles and rates, flight
time, profile offsets) and eq. 11 imposes 3 independent conditions.  A request fixes the
forward speed ``V`` (step length over cycle time) and optionally the hop height ``H`` (rise of
the CoM in flight above its takeoff height), and the rest of the family is fixed by a
documented criterion::

    minimise    J(x)                                   (GaitRequest.criterion, default the
                                                        peak |tau| over the hop, a 20-norm)
    subject to  theta3(T_f) = theta3(0), y_f'(T_f) = 0, x_f'(T_f) = 0       (eq. 11)
                speed(x) = V,  [apex_rise(x) = H]
                y_f(tau) >= c 16 s^2 (1 - s)^2   at 58 samples inside the flight (clearance:
                                                  c at mid-flight, s = tau / T_f)
                |F_x| <= mu F_y and F_y >= 0       at 60 samples of the stance
                [max |tau| <= torque_limit]

SLSQP (scipy.optimize.minimize) on scaled variables with forward-difference gradients; every
point and its 11 neighbours are one batch of the engine's fused evaluation
(``Engine.evaluate_gaits``: residual and metrics in one compiled call each, on threads).  The
optimum is then polished by Levenberg-Marquardt (:func:`~slipgait.analysis.periodic
.solve_equations`) on eq. 11 with the speed (and height) rows to the 1e-10 residual of a
periodic gait, re-checked against every inequality and against the event-based touchdown (the
foot must not reach the ground before the planned touchdown).  The clearance constraint is
inside the solver: it is not a check after it.

Why the gentlest member and why this criterion: the paper names its high torques its only weak
point; the 20-norm of |tau| over ~240 samples is within a few per cent of the peak and smooth
enough for a gradient (the reported peaks are the sampled maxima).  ``"work"`` (positive
mechanical work per hop) and ``"effort"`` (the integral of the squared torques) are the other
criteria.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np
from scipy.optimize import minimize

from slipgait.analysis.periodic import (
    GAIT_LABELS,
    GAIT_VARIABLES,
    GaitSolveFailure,
    PeriodicGait,
    _early_touchdown,
    gait_vector,
    solve_equations,
    with_profile,
)
from slipgait.engines import get_engine
from slipgait.errors import ConfigError, SimulationFailure
from slipgait.hybrid.problem import HopProblem, TouchdownState
from slipgait.models.layout import METRICS
from slipgait.schema import all_of, one_of, option, positive, validate, within

__all__ = [
    "CRITERIA",
    "GaitRequest",
    "solve_gait",
    "gait_metrics_of",
    "binding_constraints",
]

CRITERIA = {
    "peak-torque": "smooth_peak_tau",
    "work": "positive_work",
    "effort": "effort",
}
"""Selection criterion -> the metric it minimises (models.layout.METRICS)."""

_SAMPLES = 60
"""Samples per phase of the constraints and the criterion."""
_SCALE = np.array([0.1, 0.1, 0.1, 1.0, 1.0, 1.0, 0.01, 0.05, 0.05, 0.05, 0.05])
"""Typical size of each gait variable (rad, rad/s, s, rad): SLSQP works on x / scale."""
_LOWER = np.array([-1.4, -1.4, -1.4, -60, -60, -60, 0.03, -1.0, -1.0, -1.0, -1.0])
_UPPER = -_LOWER
_UPPER[6] = 0.5
"""Bounds of the gait variables: no link beyond 80 deg from the vertical, rates within 60
rad/s, flight time 0.03..0.5 s, profile offsets within 1 rad."""
_FTOL = 1e-6
"""SLSQP's tolerance on the (scaled) criterion: the gentlest gait to a part in a million; the
equalities are polished to 1e-10 afterwards."""
_EQ_WEIGHT = np.array([1.0, 1.0, 1.0])
_SPEED_WEIGHT = 10.0
_HEIGHT_WEIGHT = 100.0


def _optional_positive(value) -> str | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return f"expected a number or nothing, got {value!r}"
    return None if value > 0 else f"must be positive, got {value!r}"


MAX_HOP_HEIGHT = 1.0
"""m: the largest CoM rise a gait can be asked for (the paper's robot stands 0.4 m tall and
rises a few centimetres; beyond a metre no solve can succeed, and each is a minute's work)."""


def _optional_hop_height(value) -> str | None:
    reason = _optional_positive(value)
    if reason is None and value is not None and value > MAX_HOP_HEIGHT:
        return f"must lie within (0, {MAX_HOP_HEIGHT:g}] m, got {value!r}"
    return reason


def _optional_speed(value) -> str | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return f"expected a speed in m/s, got {value!r}"
    return None if abs(value) <= 10.0 else f"must lie within [-10, 10] m/s, got {value!r}"


@dataclass(frozen=True)
class GaitRequest:
    """What a gait is asked to be (TOML section ``[gait]``; ``slipgait hop --speed``).

    ``speed`` m/s (forward +x; negative backward; None: not requested), ``hop_height`` m (rise
    of the CoM in flight above its takeoff height; None: free), the ``criterion`` that picks
    the family member, the foot ``clearance`` required at mid-flight (m), the friction
    coefficient available, and an optional torque limit (N m).
    """

    SECTION: ClassVar[str] = "gait"

    speed: float | None = option(
        None,
        unit="m/s",
        doc="forward speed of the gait to solve for (+x; negative: backward); unset: the "
        "periodic gait nearest the touchdown state",
        kind=object,
        check=_optional_speed,
    )
    hop_height: float | None = option(
        None,
        unit="m",
        doc="rise of the CoM in flight above its takeoff height (at most 1 m); unset: free",
        kind=object,
        check=_optional_hop_height,
    )
    criterion: str = option(
        "peak-torque",
        unit="-",
        doc='what picks the gait at a speed: "peak-torque", "work" (positive work per hop) '
        'or "effort" (integral of the squared torques)',
        check=one_of(*CRITERIA),
    )
    clearance: float = option(
        0.005,
        unit="m",
        doc="foot clearance required at mid-flight (vanishing toward takeoff and touchdown)",
        check=within(0.0, 0.1),
    )
    friction_limit: float = option(
        0.8,
        unit="1",
        doc="friction coefficient available: |F_x| <= mu F_y in stance",
        check=all_of(positive, within(1e-3, 10.0)),
    )
    torque_limit: float | None = option(
        None,
        unit="N m",
        doc="bound on every |tau| (unset: none)",
        kind=object,
        check=_optional_positive,
    )

    def __post_init__(self) -> None:
        validate(self)


# ================================================================== the batched evaluations
class _Evaluations:
    """Fused evaluations at a point and its forward-difference neighbours, cached by point."""

    def __init__(self, base: HopProblem, request: GaitRequest, workers: int | None) -> None:
        self.base, self.request, self.workers = base, request, workers
        self.engine = get_engine(base.options.engine)
        self.count = 0
        self.key = None
        self.value: np.ndarray | None = None
        self.jac: np.ndarray | None = None

    def batch(self, xs: np.ndarray):
        xs = np.atleast_2d(xs)
        self.count += xs.shape[0]
        return self.engine.evaluate_gaits(
            self.base, xs[:, :6], xs[:, 6], xs[:, 7:11], _SAMPLES, self.request.clearance,
            workers=self.workers,
        )  # fmt: skip

    def _rows(self, res, met, ok) -> np.ndarray:
        """Per point: (objective, equalities..., inequalities...)."""
        r = self.request
        crit = met[:, getattr(METRICS, CRITERIA[r.criterion])]
        eqs = [res[:, 0], res[:, 3], res[:, 4]]
        eqs = [w * e for w, e in zip(_EQ_WEIGHT, eqs, strict=True)]
        if r.speed is not None:
            eqs.append(_SPEED_WEIGHT * (met[:, METRICS.speed] - r.speed))
        if r.hop_height is not None:
            eqs.append(_HEIGHT_WEIGHT * (met[:, METRICS.apex_rise] - r.hop_height))
        weight = self.base.chain.total_mass * self.base.chain.gravity
        ineqs = [
            100.0 * met[:, METRICS.clearance_margin],
            r.friction_limit - met[:, METRICS.friction],
            met[:, METRICS.min_grf_y] / weight,
        ]
        if r.torque_limit is not None:
            ineqs.append(1.0 - met[:, METRICS.smooth_peak_tau] / r.torque_limit)
        out = np.column_stack([crit] + eqs + ineqs)
        bad = ~ok
        out[bad, 0] = 1e3
        out[bad, 1 : 1 + len(eqs)] = 1.0
        out[bad, 1 + len(eqs) :] = -1.0
        self.n_eq, self.n_ineq = len(eqs), len(ineqs)
        return out

    def value_at(self, x: np.ndarray) -> np.ndarray:
        """The rows at x (one evaluation; cached)."""
        key = np.asarray(x, float).tobytes()
        if key != self.key:
            self.key = key
            self.value = self._rows(*self.batch(x[None, :]))[0]
            self.jac = None
        return self.value

    def at(self, x: np.ndarray):
        """(rows at x, their Jacobian d rows / d x): the forward differences are one batch of
        11 evaluations, computed only when a gradient is asked for (not in line searches)."""
        value = self.value_at(x)
        if self.jac is None:
            h = 1e-6 * _SCALE
            pts = np.vstack([x + h[k] * np.eye(x.size)[k] for k in range(x.size)])
            rows = self._rows(*self.batch(pts))
            self.jac = (rows - value).T / h
        return value, self.jac


def gait_metrics_of(problem: HopProblem, clearance: float = 0.005) -> dict[str, float]:
    """The METRICS of the gait ``problem`` (touchdown state, flight time, profile) as a dict."""
    engine = get_engine(problem.options.engine)
    _, met = engine.evaluate_gait(
        problem, problem.touchdown, problem.flight_time, _SAMPLES, clearance
    )
    return {name: float(v) for name, v in zip(METRICS.names, met, strict=True)}


def binding_constraints(metrics: Mapping[str, float], request: GaitRequest) -> list[str]:
    """The inequality constraints active (within 1 %) at a gait with ``metrics``."""
    out = []
    if metrics["clearance_margin"] <= 1e-2 * max(request.clearance, 1e-4):
        out.append("foot clearance")
    if metrics["friction"] >= 0.99 * request.friction_limit:
        out.append("friction")
    if metrics["min_grf_y"] <= 1e-3:
        out.append("vertical ground force >= 0")
    if request.torque_limit is not None and metrics["smooth_peak_tau"] >= 0.99 * (
        request.torque_limit
    ):
        out.append("torque limit")
    return out


# ==================================================================================== solve
def _resolved(base: HopProblem) -> HopProblem:
    """``base`` with the ``auto`` profile resolved to the quintic (a gait at a speed needs the
    shape freedom)."""
    if base.profile.kind == "auto":
        return replace(base, profile=replace(base.profile, kind="quintic"))
    return base


def _polish(evals: _Evaluations, x: np.ndarray, tol: float, max_iterations: int):
    """Levenberg-Marquardt on the equalities alone from x (all variables free)."""
    n_eq = evals.n_eq

    def fun(z):
        res, met, ok = evals.batch(z[None, :])
        if not ok[0]:
            raise SimulationFailure(
                "polish_failed", "solver", None, "the hop fails", z, GAIT_LABELS[: len(z)]
            )
        rows = evals._rows(res, met, ok)[0]
        # the full eq. 11 (its two dependent rows too: they must vanish as well)
        return np.concatenate((rows[1 : 1 + n_eq], [res[0, 1], 10.0 * res[0, 2]]))

    raw = solve_equations(fun, x, max_iterations=max_iterations, size=n_eq + 2)
    return raw


def solve_gait(
    base: HopProblem,
    request: GaitRequest,
    seed: HopProblem | None = None,
    tol: float = 1e-10,
    max_iterations: int = 100,
    workers: int | None = None,
) -> PeriodicGait:
    """The gait of ``request`` (module docstring) for the robot and options of ``base``.

    Parameters
    ----------
    base : HopProblem
        Robot, SLIP, gains, options and profile (``auto`` becomes the quintic).
    request : GaitRequest
    seed : HopProblem, optional
        A gait to start from (touchdown state, flight time, profile offsets): a neighbour in a
        library or a continuation; default: ``base`` itself (with ``flight_time`` required).
    tol : float
        Required 2-norm of eq. 11 after polishing.
    workers : int, optional
        Threads for the batched evaluations (default: all CPUs).

    Returns a :class:`~slipgait.analysis.periodic.PeriodicGait` whose ``metrics`` hold the
    hop's numbers, ``request`` the request and ``binding`` the active inequalities.

    Raises
    ------
    GaitSolveFailure
        No gait meets the request: the message says which condition could not be met.
    """
    t0 = time.perf_counter()
    base = _resolved(base)
    seed = base if seed is None else seed
    if seed.flight_time is None:
        raise ConfigError("flight.duration", "the seed gait needs a flight time")
    x0 = np.clip(gait_vector(seed), _LOWER, _UPPER)
    evals = _Evaluations(base, request, workers)
    v0 = evals.value_at(x0)
    scale0 = max(abs(v0[0]), 1e-3) if v0[0] < 1e3 else 1.0
    n_eq = evals.n_eq

    def obj(u):
        return evals.value_at(u * _SCALE)[0] / scale0

    def obj_jac(u):
        return evals.at(u * _SCALE)[1][0] * _SCALE / scale0

    constraints = [
        {
            "type": "eq",
            "fun": lambda u: evals.value_at(u * _SCALE)[1 : 1 + n_eq],
            "jac": lambda u: evals.at(u * _SCALE)[1][1 : 1 + n_eq] * _SCALE,
        },
        {
            "type": "ineq",
            "fun": lambda u: evals.value_at(u * _SCALE)[1 + n_eq :],
            "jac": lambda u: evals.at(u * _SCALE)[1][1 + n_eq :] * _SCALE,
        },
    ]
    bounds = list(zip(_LOWER / _SCALE, _UPPER / _SCALE, strict=True))
    raw = minimize(
        obj,
        x0 / _SCALE,
        jac=obj_jac,
        method="SLSQP",
        bounds=bounds,
        constraints=constraints,
        options={"maxiter": max_iterations, "ftol": _FTOL},
    )
    x_opt = raw.x * _SCALE
    value = evals.value_at(x_opt)
    eq_err = float(np.max(np.abs(value[1 : 1 + n_eq])))
    ineq_min = float(np.min(value[1 + n_eq :]))
    names = ["foot clearance", "friction", "vertical ground force >= 0", "torque limit"]
    if eq_err > 1e-4 or ineq_min < -1e-4:
        worst = names[int(np.argmin(value[1 + n_eq :]))] if ineq_min < -1e-4 else None
        reason = (
            f"the {worst} constraint cannot be met (the closest gait found misses it by "
            f"{-ineq_min:.2g})"
            if worst
            else "periodicity and the request cannot be met together (the closest gait found "
            f"misses them by {eq_err:.2g})"
        )
        raise GaitSolveFailure(
            f"no gait at {_describe(request)}: {reason}; {_TRY}; {evals.count} hop evaluations",
            x_opt,
            eq_err,
            evals.count,
        )
    polished = _polish(evals, x_opt, tol, 30)
    x = polished.x
    res, met, ok = evals.batch(x[None, :])
    if not ok[0]:
        raise GaitSolveFailure(
            f"no gait at {_describe(request)}: the gait found does not complete a hop once "
            f"polished to periodicity; {_TRY}",
            x,
            math.inf,
            evals.count,
        )
    residual = float(np.linalg.norm(res[0]))
    metrics = {name: float(v) for name, v in zip(METRICS.names, met[0], strict=True)}
    problems = []
    if residual > tol:
        problems.append(f"eq. 11 residual {residual:.2e} > {tol:g}")
    if request.speed is not None and abs(metrics["speed"] - request.speed) > 1e-9 + 1e-6 * abs(
        request.speed
    ):
        problems.append(f"speed {metrics['speed']:.6g} m/s")
    if metrics["clearance_margin"] < -1e-5:
        problems.append(f"clearance margin {metrics['clearance_margin']:.2g} m")
    if metrics["friction"] > request.friction_limit + 1e-4:
        problems.append(f"friction {metrics['friction']:.3g}")
    td = TouchdownState.from_vector(x[:6])
    solved = replace(with_profile(base, x), touchdown=td, target=None, flight_time=float(x[6]))
    early = _early_touchdown(solved, td, float(x[6]))
    if early is not None:
        problems.append(
            f"its foot dips through the ground mid-flight ({early[1]})"
            if early[0] == "early"
            else early[1]
        )
    if problems:
        raise GaitSolveFailure(
            f"no gait at {_describe(request)}: the gait found, polished to periodicity, misses "
            f"the request: {'; '.join(problems)}; {_TRY}",
            x,
            residual,
            evals.count,
        )
    return PeriodicGait(
        problem=solved,
        residual=residual,
        residual_vector=tuple(float(v) for v in res[0]),
        free=GAIT_VARIABLES,
        iterations=int(raw.nit),
        map_evaluations=evals.count,
        wall_time_s=time.perf_counter() - t0,
        raw=raw,
        seed="request",
        metrics=metrics,
        request=request,
        binding=tuple(binding_constraints(metrics, request)),
    )


_TRY = (
    "try a lower speed or hop height, looser limits (--friction-limit, --torque-limit, "
    "--clearance), or another criterion"
)


def _describe(request: GaitRequest) -> str:
    parts = []
    if request.speed is not None:
        parts.append(f"{request.speed:g} m/s")
    if request.hop_height is not None:
        parts.append(f"hop height {request.hop_height:g} m")
    return ", ".join(parts) or "the request"
