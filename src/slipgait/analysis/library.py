r"""The gait library: one gait per forward speed, from hopping in place to running.

:func:`build_library` follows the gaits on request (:mod:`slipgait.analysis.gaits`: every free
variable free, the selection criterion at every speed) along a list of speeds, outward from the
speed of its seed gait.  Each speed starts from a prediction: the secant through the two
nearest solved speeds (the gait vector against the speed), or the nearest one.  A speed that
fails from there is approached in halves (up to three intermediate speeds toward the last
solved one, used only as seeds); a speed that still fails is a row with ``status = failed``
and the reason, and the continuation goes on from the last solved gait.

This is natural-parameter continuation with adaptive steps, not pseudo-arclength: the curve
being followed is the optimum of a constrained problem, whose active set (the foot clearance,
friction) changes along it, so the smooth solution curve that pseudo-arclength continuation
needs to go round a fold does not exist; where the optimum stops existing (no feasible gait
faster than the fastest one) there is nothing to go round to.  The table says which
constraints bind at each solved speed and why each failed speed failed.

Every row goes to a row store (``slipgait.io.tables.ResumableTable`` in the CLI) as soon as it
is computed, so an interrupted library resumes where it stopped.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from dataclasses import replace

import numpy as np

from slipgait.analysis.families import RowStore
from slipgait.analysis.gaits import GaitRequest, solve_gait
from slipgait.analysis.periodic import (
    GAIT_VARIABLES,
    GaitSolveFailure,
    PeriodicGait,
    floquet_multipliers,
    gait_vector,
    with_profile,
)
from slipgait.analysis.trajectory import torque_names
from slipgait.errors import ConfigError, SimulationFailure
from slipgait.hybrid.problem import HopProblem, TouchdownState

__all__ = [
    "library_columns",
    "library_fingerprint",
    "library_row",
    "build_library",
    "gait_from_row",
    "nearest_rows",
    "find_gait",
    "robot_fingerprint",
    "shipped_rows",
]

_HALVINGS = 3


def library_columns(chain) -> list[str]:
    """The columns of library.csv, in order (units in the names)."""
    names = torque_names(chain)
    return (
        ["index", "library_id", "speed_m_s", "status", "reason", "binding"]
        + ["froude", "step_length_m", "cycle_time_s", "stance_time_s", "stance_fraction"]
        + ["apex_rise_m", "flight_time_s"]
        + [f"peak_abs_tau_{n}_Nm" for n in names]
        + ["positive_work_J", "cost_of_transport", "effort_N2m2s"]
        + ["required_friction_coefficient", "min_clearance_m", "mid_clearance_m"]
        + ["max_abs_multiplier", "residual", "map_evaluations", "wall_time_s"]
        + list(GAIT_VARIABLES)
        + ["complete"]
    )


def library_fingerprint(base: HopProblem, speeds: Sequence[float], request: GaitRequest) -> str:
    """A digest of everything that determines the library's rows (its rows carry it)."""
    text = json.dumps(
        {"speeds": list(speeds), "request": repr(request), "base": repr(base)}, sort_keys=True
    )
    return hashlib.sha256(text.encode()).hexdigest()


def library_row(gait: PeriodicGait, executor: Executor | None = None) -> dict:
    """The library's numbers of one solved gait (its metrics and multipliers)."""
    m = gait.metrics
    ch = gait.problem.chain
    rest_length = ch.polar(gait.touchdown.q, gait.touchdown.dq)[0]
    mult, _ = floquet_multipliers(gait, executor=executor)
    step = m["step_length"]
    weight = ch.total_mass * ch.gravity
    names = torque_names(ch)
    row = {
        "froude": m["speed"] ** 2 / (ch.gravity * rest_length),
        "step_length_m": step,
        "cycle_time_s": m["cycle_time"],
        "stance_time_s": m["stance_time"],
        "stance_fraction": m["stance_time"] / m["cycle_time"],
        "apex_rise_m": m["apex_rise"],
        "flight_time_s": gait.flight_time,
        f"peak_abs_tau_{names[0]}_Nm": m["peak_tau_knee"],
        f"peak_abs_tau_{names[1]}_Nm": m["peak_tau_hip"],
        "positive_work_J": m["positive_work"],
        # undefined when hopping in place (no distance travelled): NaN, not a huge number
        "cost_of_transport": (
            m["positive_work"] / (weight * abs(step)) if abs(step) > 1e-9 else math.nan
        ),
        "effort_N2m2s": m["effort"],
        "required_friction_coefficient": m["friction"],
        "min_clearance_m": m["min_clearance"],
        "mid_clearance_m": m["mid_clearance"],
        "max_abs_multiplier": float(np.max(np.abs(mult))),
        "residual": gait.residual,
        "map_evaluations": gait.map_evaluations,
        "wall_time_s": gait.wall_time_s,
        "binding": "; ".join(gait.binding),
    }
    row.update(dict(zip(GAIT_VARIABLES, gait_vector(gait.problem).tolist(), strict=True)))
    return row


def gait_from_row(base: HopProblem, row: dict) -> HopProblem:
    """The gait of a library row as a problem (touchdown state, flight time, profile)."""
    x = np.array([float(row[v]) for v in GAIT_VARIABLES])
    prof = base.profile if base.profile.kind != "auto" else replace(base.profile, kind="quintic")
    problem = with_profile(replace(base, profile=prof), x)
    return replace(
        problem, touchdown=TouchdownState.from_vector(x[:6]), target=None, flight_time=x[6]
    )


def nearest_rows(rows: Sequence[dict], speed: float, count: int = 2) -> list[dict]:
    """The solved rows nearest ``speed`` (at most ``count``)."""
    ok = [r for r in rows if r["status"] == "ok"]
    return sorted(ok, key=lambda r: abs(float(r["speed_m_s"]) - speed))[:count]


def predict(base: HopProblem, rows: Sequence[dict], speed: float) -> HopProblem | None:
    """A seed for ``speed``: the secant through the two nearest solved rows, or the nearest."""
    near = nearest_rows(rows, speed)
    if not near:
        return None
    xs = [np.array([float(r[v]) for v in GAIT_VARIABLES]) for r in near]
    vs = [float(r["speed_m_s"]) for r in near]
    x = xs[0]
    if len(xs) == 2 and vs[1] != vs[0] and abs(speed - vs[0]) <= 2.0 * abs(vs[1] - vs[0]):
        x = xs[0] + (xs[1] - xs[0]) * (speed - vs[0]) / (vs[1] - vs[0])
        try:
            return gait_from_row(base, dict(zip(GAIT_VARIABLES, x, strict=True)))
        except ConfigError:  # the secant left the valid range (e.g. a flight time <= 0)
            x = xs[0]
    return gait_from_row(base, dict(zip(GAIT_VARIABLES, x, strict=True)))


def _solve_toward(base, request, rows, speed, workers):
    """Solve ``speed`` from the prediction; on failure approach it in halves from the nearest
    solved speed (intermediate gaits used as seeds only).  Returns (gait, None) or (None, the
    reason the requested speed failed)."""
    solved = list(rows)
    stack = [speed]
    halvings = 0
    reason = None
    while stack:
        v = stack[-1]
        seed = predict(base, solved, v)
        if seed is None:
            return None, "no solved gait to start from"
        try:
            gait = solve_gait(base, replace(request, speed=v), seed=seed, workers=workers)
        except (GaitSolveFailure, SimulationFailure) as exc:
            if reason is None:
                reason = str(exc)
            near = float(nearest_rows(solved, v, 1)[0]["speed_m_s"])
            if halvings >= _HALVINGS or abs(v - near) < 1e-3:
                return None, reason
            halvings += 1
            stack.append(0.5 * (v + near))
            continue
        stack.pop()
        if not stack:
            return gait, None
        solved.append(_pseudo_row(gait, v))
    return None, reason


def _pseudo_row(gait: PeriodicGait, speed: float) -> dict:
    row = {"status": "ok", "speed_m_s": speed}
    row.update(dict(zip(GAIT_VARIABLES, gait_vector(gait.problem).tolist(), strict=True)))
    return row


def build_library(
    base: HopProblem,
    speeds: Sequence[float],
    request: GaitRequest,
    store: RowStore,
    seed: PeriodicGait,
    executor: Executor | None = None,
    workers: int | None = None,
    progress: Callable[[int, int, dict], None] | None = None,
) -> list[dict]:
    """One gait per speed of ``speeds`` (module docstring) into ``store``; ``seed`` (a solved
    gait, e.g. the default one) starts the continuation at its own speed.  ``request``'s speed
    is ignored (each row's own); its hop height, criterion, clearance, friction and torque
    limit hold for every row.  Returns every row (the store's earlier ones included) in speed
    order."""
    library_id = library_fingerprint(base, speeds, request)[:16]
    columns = library_columns(base.chain)
    done = list(store.rows())
    done_idx = {int(r["index"]) for r in done}
    seed_speed = float(seed.metrics["speed"]) if seed.metrics else 0.0
    i0 = int(np.argmin(np.abs(np.asarray(speeds) - seed_speed)))
    order = list(range(i0, len(speeds))) + list(range(i0 - 1, -1, -1))
    seed_row = _pseudo_row(seed, seed_speed)
    for k in order:
        if k in done_idx:
            continue
        v = float(speeds[k])
        solved = [r for r in done if r["status"] == "ok"] or [seed_row]
        gait, reason = _solve_toward(base, request, solved, v, workers)
        row = dict.fromkeys(columns, "")
        row.update(index=k, library_id=library_id, speed_m_s=v, complete="true")
        if gait is not None:
            try:
                row.update(library_row(gait, executor))
                row["status"] = "ok"
            except SimulationFailure as exc:
                row.update(status="failed", reason=f"multipliers: {exc}")
        else:
            row.update(status="failed", reason=str(reason).replace("\n", " ")[:400])
        line = store.append(row)
        done.append(line)
        if progress is not None:
            progress(k, len(speeds), line)
    return sorted(done, key=lambda r: float(r["speed_m_s"]))


# ============================================================================ gaits on request
_SHIPPED = "library_paper.csv"
"""The library of the paper's robot shipped with the package (``slipgait.data``), built by
``benchmarks/build_default_library.py``: the seeds of ``find_gait`` for that robot."""
_CONTINUATIONS: dict[str, list[dict]] = {}
"""Gaits solved on the way to earlier requests, per robot (this process only)."""
_MAX_STEP = 0.1
"""m/s: the largest speed step of the continuation toward a request with no library."""


def robot_fingerprint(base: HopProblem) -> str:
    """What the gait geometry depends on: the links, gravity, the SLIP's k/m, the gains and
    the numerical options (a library of another robot is no seed)."""
    text = repr((base.chain.links, base.chain.gravity, base.stiffness_per_mass, base.gains,
                 base.options))  # fmt: skip
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def shipped_rows(base: HopProblem) -> list[dict] | None:
    """The shipped library's rows when ``base`` is the robot it was built for, else None."""
    from importlib import resources

    try:
        text = resources.files("slipgait.data").joinpath(_SHIPPED).read_text(encoding="utf-8")
    except (FileNotFoundError, ModuleNotFoundError):
        return None
    lines = text.splitlines()
    if not lines or not lines[0].startswith("# robot "):
        return None
    if lines[0].split()[2] != robot_fingerprint(base):
        return None
    import csv

    return [r for r in csv.DictReader(lines[1:]) if r["status"] == "ok"]


def find_gait(
    speed: float | None = None,
    hop_height: float | None = None,
    robot=None,
    request: GaitRequest | None = None,
    base: HopProblem | None = None,
    workers: int | None = None,
) -> PeriodicGait:
    """The periodic gait at ``speed`` (m/s, forward +x; negative backward) and ``hop_height``
    (m, optional), the gentlest by ``request.criterion``; with neither, the periodic gait
    nearest the configured touchdown state (``slipgait hop``'s default).

    ``robot``: a :class:`~slipgait.models.chain.PlanarChain` (default the paper's); ``base``:
    a full HopProblem instead (SLIP, gains, options, profile).  The solve starts from the
    nearest gait of a library: the one shipped for the paper's robot, or, for another robot,
    a continuation from its own default gait in steps of at most 0.1 m/s (kept for later
    requests in this process).  The returned gait has ``metrics`` (the hop's numbers),
    ``binding`` (the active constraints) and, through
    :func:`~slipgait.analysis.periodic.floquet_multipliers`, its stability.

    Raises GaitSolveFailure (exit 3 in the CLI) when no gait meets the request, with the
    fastest gait found on the way and what failed.
    """
    from slipgait.analysis.gaits import _resolved, gait_metrics_of
    from slipgait.analysis.periodic import find_periodic_gait
    from slipgait.models.chain import PlanarChain

    if base is None:
        base = HopProblem(robot if robot is not None else PlanarChain.paper())
    request = request if request is not None else GaitRequest()
    request = replace(request, speed=speed if speed is not None else request.speed)
    request = replace(
        request, hop_height=hop_height if hop_height is not None else request.hop_height
    )
    if request.speed is None and request.hop_height is None:
        gait = find_periodic_gait(base)
        return replace(gait, metrics=gait_metrics_of(gait.problem))
    key = robot_fingerprint(base)
    rows = shipped_rows(base)
    if rows is None:
        rows = _CONTINUATIONS.get(key)
    if not rows:
        default = find_periodic_gait(base)
        problem = _resolved(default.problem)
        metrics = gait_metrics_of(problem)
        rows = [_pseudo_row(replace(default, problem=problem), metrics["speed"])]
    target = request.speed if request.speed is not None else float(rows[0]["speed_m_s"])
    v_near = float(nearest_rows(rows, target, 1)[0]["speed_m_s"])
    # continue toward the target in steps of at most _MAX_STEP from the nearest solved speed
    n_steps = max(1, int(math.ceil(abs(target - v_near) / _MAX_STEP)))
    gait = None
    fastest = None
    for k in range(1, n_steps + 1):
        v = v_near + (target - v_near) * k / n_steps
        step_request = replace(request, speed=v) if k < n_steps else request
        if k < n_steps:
            step_request = replace(step_request, hop_height=None)
        g, reason = _solve_toward(_resolved(base), step_request, rows, v, workers)
        if g is None:
            msg = f"no gait at {target:g} m/s"
            if fastest is not None:
                msg += f"; the nearest found on the way: {fastest:g} m/s"
            raise GaitSolveFailure(
                f"{msg}: {reason}", np.array([v]), math.inf, 0, (("speed", "m/s"),)
            )
        gait = g
        fastest = v
        rows = rows + [_pseudo_row(g, v)]
    if shipped_rows(base) is None:
        _CONTINUATIONS[key] = rows
    return gait
