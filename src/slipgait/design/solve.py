"""One design point: the robot from its parameters, its gait, the gait's metrics and stability.

:func:`solve_point` is the pluggable point solver of a design study: a dict in (the point's
parameters, the base problem, the request, the seeds), one result row out
(:func:`row_columns`).  It is the only function that knows how a gait is found; the study
machinery (chunks, executors, Parquet, resume) calls it through :func:`solve_chunk` and never
looks inside.

What it does
------------
1. The robot: the base configuration's chain with the point's link parameters
   (``LINK.mass``, ``.length``, ``.com_distance``, ``.inertia``) and SLIP stiffness per mass;
   a combination that is not a valid robot (a CoM beyond its link, a touchdown posture with a
   joint below the ground) is a ``failed`` row with the reason.
2. The gait.  A point with a speed or a hop height (``gait.speed``, ``gait.hop_height``, or the
   base configuration's ``[gait]`` request) is a *gait on request*:
   :func:`slipgait.analysis.gaits.solve_gait` (SLSQP on the 11 gait variables with the quintic
   flight profile, the gentlest gait by the request's criterion, eq. 11 polished to the study's
   tolerance) with the configuration's criterion, clearance, friction and torque limit.  Seeds,
   in turn, until one solves:

   a. the secant through the two nearest points already solved in the chunk (their gait
      vectors extrapolated linearly along the line through them, at most twice its length:
      the interpolation of :func:`slipgait.analysis.library.predict`, in parameter space);
   b. the nearest point already solved in the chunk;
   c. the *reference library*: the base robot's gaits along the speed (the shipped library for
      the paper's robot, else a continuation from its default gait, solved once per study),
      predicted at the point's speed;
   d. only when no point of the chunk is solved yet (its first point, or all before it
      failed): continuation from the point's robot's own default gait
      (:func:`~slipgait.analysis.periodic.find_periodic_gait`) along the speed in steps of at
      most :data:`MAX_STEP`, halved up to :data:`HALVINGS` times where a step fails (what
      :func:`slipgait.analysis.library.find_gait` does, without its per-process cache, so that
      a row depends on its chunk alone).

   A point with neither is the periodic gait of a square system as
   :func:`~slipgait.analysis.periodic.find_periodic_gait` solves it (what ``find_gait`` does
   without a request): ``theta3, dtheta1, dtheta2`` moved (eq. 11's three independent
   conditions; :func:`default_free`, or the study's ``free``), the rest held at the reference
   gait's (the base configuration solved once, or ``gait.flight_time``); seeds a, b, then the
   reference gait.
3. The metrics: the gait library's (:func:`slipgait.analysis.library.library_row`: one fused
   evaluation of the hop, 60 samples per phase: cycle and stance time, stance fraction, step,
   speed, apex rise, peak |tau| per joint, positive work, cost of transport
   ``W+ / (M g |step|)`` (NaN when hopping in place), effort, required friction, least
   vertical force, foot clearance, Froude number ``v^2 / (g r0)``, the binding constraints),
   the largest peak |tau| over the joints, and the six open-loop Floquet multipliers
   (:func:`~slipgait.analysis.periodic.floquet_multipliers`: the event-based hop-to-hop map).
4. Closed-loop multipliers, when the study asks (``closed_loop = true``; about 2 s per point on
   an idle core of the 2-core development machine, 7-17 s while it ran other jobs): the
   hop-to-hop feedback as ``slipgait hop --stabilize`` designs it
   (:func:`slipgait.analysis.stabilize.controlled` with the configuration's
   ``[control] landing_speed``, else the first of :data:`LANDING_FALLBACKS` whose swing does
   not scuff, then :func:`~slipgait.analysis.stabilize.design_feedback`): the multipliers of
   ``A - B K``, the landing speed, the loop's fixed point, horizontal landing velocity and
   rest-length preload.  Off, the columns are NaN (null for ``stable_closed_loop``).

Every step is deterministic: a chunk's rows depend on its points and their order only (the
test compares a cluster with a killed worker to a serial run to 1e-12), which is why the
continuation keeps no cache between points and the batched evaluations run on one thread
(``workers=1``; the study's parallelism is its chunks).

What a row does not promise: the gentlest gait is SLSQP's local optimum from the seed that
solved it, so one robot reached from two seeds can end at two optima (measured at 1 m/s: 0.9645
and 0.9628 N m for one robot, 1.0657 and 1.0690 for another, each unmoved by restarts), and a
parameter effect below a few tenths of a per cent is not resolved.  The closed loop's fixed
point is not unique either (it has more unknowns than equations: :func:`_closed_loop`).
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from slipgait.analysis.gaits import GaitRequest, gait_metrics_of, solve_gait
from slipgait.analysis.library import gait_from_row, library_row, nearest_rows, predict
from slipgait.analysis.periodic import (
    GAIT_VARIABLES,
    PeriodicGait,
    find_periodic_gait,
    floquet_multipliers,
    gait_vector,
)
from slipgait.analysis.stabilize import (
    ControlledGait,
    ControlOptions,
    controlled,
    design_feedback,
)
from slipgait.analysis.trajectory import torque_names
from slipgait.errors import ConfigError, SimulationFailure
from slipgait.models.chain import PlanarChain
from slipgait.simulation.hop import HopProblem, TouchdownState

__all__ = [
    "SOLVER_ID",
    "STATUSES",
    "MAX_STEP",
    "HALVINGS",
    "LANDING_FALLBACKS",
    "row_columns",
    "default_free",
    "apply_parameters",
    "point_request",
    "library_seed_row",
    "default_library_row",
    "speed_continuation",
    "gait_row",
    "solve_point",
    "solve_chunk",
]

SOLVER_ID = "solve_gait|find_periodic_gait+library_row+design_feedback/2"
"""Names the point solver in the study fingerprint: a study started with one solver is not
resumed with another.  Change it when :func:`solve_point` changes what it computes."""

STATUSES = ("ok", "failed", "error")
"""``ok``: a periodic gait and its metrics; ``failed``: invalid robot or no gait (the reason
says which); ``error``: an unexpected exception in the solver (a bug; the row keeps it)."""

MAX_STEP = 0.1
"""m/s: the largest speed step of a continuation (that of ``find_gait``)."""
HALVINGS = 3
"""Times a continuation halves its step where one fails, before it gives up."""
LANDING_FALLBACKS = (0.01, 0.03, 0.05, 0.1, 0.005)
"""m/s: landing speeds tried, in turn, where the configured one's swing scuffs (the list of
``slipgait hop --stabilize``, ``slipgait.jobs.hop``, which this layer cannot import)."""
SECANT_REACH = 2.0
"""A secant seed extrapolates at most this many times the distance of its two points."""

_REASON_CHARS = 600
_SCALARS = (
    "residual",
    "cycle_time_s",
    "stance_time_s",
    "stance_fraction",
    "step_length_m",
    "forward_speed_m_s",
    "froude_number",
    "apex_rise_m",
)
_LIBRARY_KEYS = {"froude": "froude_number"}
_NOMINAL = tuple(f"nominal_{v}" for v in GAIT_VARIABLES[:6])
"""Columns of the closed loop's fixed point (the touchdown state it repeats, after the
impact; rad, rad/s): a transversal landing shifts it from the gait's."""
"""library_row's names that the study table spells otherwise."""


def row_columns(parameter_names, chain: PlanarChain) -> list[tuple[str, str]]:
    """``(name, kind)`` of every column of a result row; kind is str, int, float or bool."""
    n_state = 2 * chain.n
    cols = [
        ("point_id", "str"),
        ("index", "int"),
        ("chunk", "int"),
        ("status", "str"),
        ("reason", "str"),
        ("seed", "str"),
    ]
    cols += [(n, "float") for n in parameter_names]
    cols += [(v, "float") for v in GAIT_VARIABLES]
    cols += [(n, "float") for n in _SCALARS]
    cols += [(f"peak_abs_tau_{n}_Nm", "float") for n in torque_names(chain)]
    cols += [
        ("peak_abs_tau_Nm", "float"),
        ("positive_work_J", "float"),
        ("cost_of_transport", "float"),
        ("effort_N2m2s", "float"),
        ("required_friction_coefficient", "float"),
        ("min_stance_grf_y_N", "float"),
        ("min_clearance_m", "float"),
        ("mid_clearance_m", "float"),
        ("binding", "str"),
        ("max_abs_multiplier", "float"),
        ("stable", "bool"),
    ]
    cols += [(f"multiplier{k}_{p}", "float") for k in range(n_state) for p in ("re", "im")]
    cols += [("closed_loop_max_abs_multiplier", "float"), ("stable_closed_loop", "bool")]
    cols += [
        (f"closed_loop_multiplier{k}_{p}", "float") for k in range(n_state) for p in ("re", "im")
    ]
    cols += [
        ("closed_loop_landing_speed_m_s", "float"),
        ("closed_loop_landing_vx_m_s", "float"),
        ("closed_loop_rest_length_preload", "float"),
    ]
    cols += [(f"closed_loop_{k}", "float") for k in _NOMINAL[:n_state]]
    cols += [
        ("closed_loop_reason", "str"),
        ("iterations", "int"),
        ("map_evaluations", "int"),
        ("closed_loop_wall_s", "float"),
        ("wall_s", "float"),
    ]
    return cols


def default_free() -> tuple[str, ...]:
    """Gait variables that make a point's system square when it requests no gait: eq. 11's
    three independent conditions (module docstring, step 2)."""
    return ("theta3", "dtheta1", "dtheta2")


def apply_parameters(
    base: HopProblem, parameters: dict[str, float], touchdown: TouchdownState | None = None
) -> tuple[HopProblem, dict[str, float]]:
    """The point's hop problem and its gait parameters (``speed``, ``hop_height``,
    ``flight_time``: those the point gives).

    Raises ConfigError naming the parameter when the combination is not a valid robot (or the
    touchdown posture puts a joint below the ground).
    """
    chain = base.chain
    links = {lk.name: lk for lk in chain.links}
    kpm = base.stiffness_per_mass
    gait: dict[str, float] = {}
    changed: dict[str, dict[str, float]] = {}
    for name, value in parameters.items():
        head, key = name.rsplit(".", 1)
        if head in links:
            changed.setdefault(head, {})[key] = float(value)
        elif name == "slip.stiffness_per_mass":
            kpm = float(value)
        elif name in ("gait.speed", "gait.hop_height", "gait.flight_time"):
            gait[key] = float(value)
        else:
            raise ConfigError(name, "unknown design parameter")
    if changed:
        new = []
        for link in chain.links:
            if link.name in changed:
                try:
                    link = replace(link, **changed[link.name])
                except ConfigError as exc:
                    raise ConfigError(f"{link.name}.{exc.field}", exc.reason) from None
            new.append(link)
        chain = PlanarChain(tuple(new), chain.gravity)
    problem = replace(
        base,
        chain=chain,
        stiffness_per_mass=kpm,
        touchdown=base.touchdown if touchdown is None else touchdown,
        target=None,
        flight_time=None,
    )
    return problem, gait


def point_request(request: GaitRequest, gait: dict[str, float]) -> GaitRequest | None:
    """The request of a point: the configuration's, with the point's speed and hop height;
    None when it asks for neither (the square system)."""
    request = replace(
        request,
        speed=gait.get("speed", request.speed),
        hop_height=gait.get("hop_height", request.hop_height),
    )
    if request.speed is None and request.hop_height is None:
        return None
    return request


# ============================================================================ continuation
def library_seed_row(gait: PeriodicGait, speed: float) -> dict:
    """A gait as a row of a (pseudo) library: status, speed and the gait vector."""
    row = {"status": "ok", "speed_m_s": float(speed)}
    row.update(dict(zip(GAIT_VARIABLES, gait_vector(gait.problem).tolist(), strict=True)))
    return row


def _seed_at(problem: HopProblem, rows: list[dict], speed: float) -> HopProblem:
    """``predict``'s seed for ``speed``; where its secant gives no valid gait (a flight time
    extrapolated below zero), the nearest row's gait."""
    try:
        seed = predict(problem, rows, speed)
    except ConfigError:
        seed = None
    if seed is None:
        seed = gait_from_row(problem, nearest_rows(rows, speed, 1)[0])
    return seed


def default_library_row(problem: HopProblem, gait: PeriodicGait) -> dict:
    """A periodic gait of ``problem`` found without a request (its default gait) as a library
    row at its speed, with the quintic profile (zero offsets: the same motion) that gaits on
    request use."""
    x = gait_vector(gait.problem)
    seed = gait_from_row(problem, dict(zip(GAIT_VARIABLES, x, strict=True)))
    return library_seed_row(replace(gait, problem=seed), gait_metrics_of(seed)["speed"])


def _default_row(problem: HopProblem) -> tuple[dict, int]:
    """The robot's own default periodic gait (``find_gait`` without a request) as a library
    row, and its evaluations.  Raises SimulationFailure when there is none."""
    gait = find_periodic_gait(problem)
    return default_library_row(problem, gait), int(gait.map_evaluations)


def speed_continuation(
    problem: HopProblem,
    request: GaitRequest,
    rows: list[dict],
    tol: float = 1e-10,
    workers: int | None = 1,
) -> tuple[PeriodicGait | None, list[dict], str | None, int]:
    """Follow the gaits of ``problem`` from the nearest of ``rows`` (solved gaits, library rows)
    to ``request``: steps of at most :data:`MAX_STEP` m/s (the hop height only at the last),
    a failed step halved up to :data:`HALVINGS` times in all.

    Returns ``(gait or None, rows with the gaits solved on the way, reason or None,
    evaluations)``; a request without a speed is one solve from the row nearest the first
    row's speed.
    """
    rows = [r for r in rows if r["status"] == "ok"]
    if not rows:
        return None, rows, "no solved gait to start from", 0
    target = request.speed if request.speed is not None else float(rows[0]["speed_m_s"])
    current = float(nearest_rows(rows, target, 1)[0]["speed_m_s"])
    step = MAX_STEP
    halvings = 0
    evaluations = 0
    while True:
        gap = target - current
        v = target if abs(gap) <= step else current + math.copysign(step, gap)
        final = v == target
        step_request = request if final else replace(request, speed=v, hop_height=None)
        try:
            seed = _seed_at(problem, rows, v)
            gait = solve_gait(problem, step_request, seed=seed, tol=tol, workers=workers)
        except (SimulationFailure, ConfigError) as exc:
            evaluations += int(getattr(exc, "nfev", 0) or 0)
            if halvings >= HALVINGS:
                where = "" if final else f" at {v:g} m/s on the way"
                return (
                    None,
                    rows,
                    f"continuation from {current:g} m/s stopped{where}: {exc}",
                    evaluations,
                )
            halvings += 1
            step = min(step, abs(v - current)) / 2.0
            continue
        evaluations += int(gait.map_evaluations)
        rows = rows + [library_seed_row(gait, v)]
        if final:
            return gait, rows, None, evaluations
        current = v


# ================================================================================== points
def _blank_row(point: dict) -> dict:
    row = {
        "point_id": point["point_id"],
        "index": int(point["index"]),
        "chunk": int(point["chunk"]),
        "status": "error",
        "reason": "",
        "seed": "",
    }
    row.update({k: float(v) for k, v in point["parameters"].items()})
    return row


def _short(text: str) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= _REASON_CHARS else text[: _REASON_CHARS - 3] + "..."


def _seed_problem(problem: HopProblem, x) -> HopProblem:
    return gait_from_row(problem, dict(zip(GAIT_VARIABLES, np.asarray(x, float), strict=True)))


def _solve_request(point: dict, problem: HopProblem, request: GaitRequest):
    """Module docstring, step 2 (a gait on request).  Returns (gait, seed label, evaluations,
    failures)."""
    tol = point["tolerance"]
    failures = []
    evaluations = 0
    attempts = [(label, lambda x=x: _seed_problem(problem, x)) for label, x in point["seeds"]]
    library = point.get("library") or []
    if library:
        at = request.speed if request.speed is not None else point["reference_speed"]
        attempts.append(("reference library", lambda: _seed_at(problem, library, at)))
    for label, make_seed in attempts:
        try:
            gait = solve_gait(problem, request, seed=make_seed(), tol=tol, workers=1)
        except (SimulationFailure, ConfigError) as exc:
            evaluations += int(getattr(exc, "nfev", 0) or 0)
            failures.append(f"{label}: {exc}")
            continue
        return gait, label, evaluations + int(gait.map_evaluations), failures
    if point["seeds"]:
        return None, "", evaluations, failures
    # the first point of its chunk: continuation from the robot's own default gait
    try:
        start, n_default = _default_row(problem)
        evaluations += n_default
    except SimulationFailure as exc:
        failures.append(f"continuation: no default gait of this robot: {exc}")
        return None, "", evaluations, failures
    gait, _, reason, n = speed_continuation(problem, request, [start], tol=tol)
    evaluations += n
    if gait is None:
        failures.append(f"continuation: {reason}")
        return None, "", evaluations, failures
    return gait, f"continuation from {start['speed_m_s']:.3g} m/s", evaluations, failures


def _solve_square(point: dict, problem: HopProblem, held_tf: float | None):
    """Module docstring, step 2 (no request: the square system).  Returns (gait, seed label,
    evaluations, failures)."""
    ref = np.asarray(point["reference"], dtype=float)
    free = tuple(point.get("free") or default_free())
    idx = [GAIT_VARIABLES.index(v) for v in free]
    attempts = [(label, np.asarray(x, float)) for label, x in point["seeds"]]
    attempts.append(("reference", ref))
    failures = []
    evaluations = 0
    for label, seed in attempts:
        x = ref.copy()  # held variables: the reference's (or the point's flight time)
        x[idx] = seed[idx]
        if held_tf is not None:
            x[6] = held_tf
        try:
            gait = find_periodic_gait(
                problem,
                guess=TouchdownState(tuple(x[:3]), tuple(x[3:6])),
                flight_time=float(x[6]),
                free=free,
                tol=point["tolerance"],
                seeding=False,
            )
        except SimulationFailure as exc:
            evaluations += int(getattr(exc, "nfev", 0) or 0)
            failures.append(f"{label}: {exc}")
            continue
        gait = replace(gait, metrics=gait_metrics_of(gait.problem), binding=())
        return gait, label, evaluations + int(gait.map_evaluations), failures
    return None, "", evaluations, failures


def _closed_loop(gait: PeriodicGait, control: ControlOptions) -> tuple[np.ndarray, ControlledGait]:
    """The closed-loop multipliers of the designed feedback and the loop (module docstring,
    step 4).  Raises SimulationFailure when no landing speed gives a loop.

    The loop is sought from the gait's own touchdown state with zero offsets, as ``slipgait
    hop --stabilize`` seeks it, never from a neighbour's loop: its fixed point has two more
    unknowns (the landing's horizontal velocity, the preload) than equations, so the loop
    found depends on where the search starts (measured: 2 % in the multipliers from a
    neighbour's offsets), and a row must not depend on its neighbours beyond convergence."""
    tries = [control.landing_speed] + [v for v in LANDING_FALLBACKS if v != control.landing_speed]
    failure = None
    for landing in tries:
        try:
            loop = controlled(gait, landing)
        except SimulationFailure as exc:
            failure = failure or exc
            continue
        fb = design_feedback(loop, control.method, rho=control.rho, far_rho=None)
        return np.asarray(fb.closed_loop), loop
    raise failure


def _metrics(row: dict, gait: PeriodicGait) -> None:
    """Step 3 of the module docstring, into ``row``."""
    lib = library_row(gait)
    names = torque_names(gait.problem.chain)
    for key, value in lib.items():
        if key in ("flight_time_s", "wall_time_s", "map_evaluations"):
            continue
        row[_LIBRARY_KEYS.get(key, key)] = value
    mult, _ = floquet_multipliers(gait)
    row.update(
        forward_speed_m_s=gait.metrics["speed"],
        min_stance_grf_y_N=gait.metrics["min_grf_y"],
        peak_abs_tau_Nm=max(lib[f"peak_abs_tau_{n}_Nm"] for n in names),
        max_abs_multiplier=float(np.max(np.abs(mult))),
        stable=bool(np.all(np.abs(mult) < 1.0)),
        iterations=int(gait.iterations),
    )
    for k, m in enumerate(mult):
        row[f"multiplier{k}_re"] = float(m.real)
        row[f"multiplier{k}_im"] = float(m.imag)


def gait_row(gait: PeriodicGait) -> dict:
    """The metric columns of a solved gait (module docstring, step 3), e.g. the reference's."""
    if gait.metrics is None:
        gait = replace(gait, metrics=gait_metrics_of(gait.problem))
    row: dict = {"residual": gait.residual}
    _metrics(row, gait)
    return row


def solve_point(point: dict) -> dict:
    """The result row of one design point (module docstring).

    Parameters
    ----------
    point : dict
        ``point_id``, ``index``, ``chunk``; ``parameters`` (name -> value, varied and fixed);
        ``problem`` (the base HopProblem); ``reference`` (the reference gait, the values of
        :data:`GAIT_VARIABLES`); ``free`` (tuple or None); ``tolerance``; ``request`` (the
        configuration's GaitRequest); ``library`` (reference library rows) and
        ``reference_speed`` (m/s, of the reference gait); ``closed_loop`` (bool) and
        ``control`` (ControlOptions); ``seeds`` (``(label, gait vector)`` pairs from solved
        neighbours, :func:`solve_chunk`).

    Returns
    -------
    dict
        Keys of :func:`row_columns`; missing metrics are absent (NaN / null in the table).
        Never raises for a point that cannot be solved: ``status`` and ``reason`` say why.
    """
    t0 = time.perf_counter()
    row = _blank_row(point)
    ref = np.asarray(point["reference"], dtype=float)
    try:
        problem, gait_params = apply_parameters(
            point["problem"], point["parameters"], TouchdownState(tuple(ref[:3]), tuple(ref[3:6]))
        )
    except ConfigError as exc:
        row.update(status="failed", reason=_short(f"invalid parameters: {exc}"))
        row["wall_s"] = time.perf_counter() - t0
        return row
    request = point_request(point.get("request") or GaitRequest(), gait_params)
    if request is not None:
        gait, label, evaluations, failures = _solve_request(point, problem, request)
    else:
        gait, label, evaluations, failures = _solve_square(
            point, problem, gait_params.get("flight_time")
        )
    row["map_evaluations"] = int(evaluations)
    if gait is None:
        row.update(status="failed", reason=_short(" | ".join(failures)))
        row["wall_s"] = time.perf_counter() - t0
        return row
    try:
        _metrics(row, gait)
    except SimulationFailure as exc:
        row.update(status="failed", seed=label, reason=_short(f"metrics: {exc}"))
        row["wall_s"] = time.perf_counter() - t0
        return row
    row.update(status="ok", reason="", seed=label)
    if point.get("closed_loop"):
        t1 = time.perf_counter()
        try:
            closed, loop = _closed_loop(gait, point.get("control") or ControlOptions())
        except (SimulationFailure, ConfigError) as exc:
            row["closed_loop_reason"] = _short(f"no feedback: {exc}")
        else:
            row["closed_loop_max_abs_multiplier"] = float(np.max(np.abs(closed)))
            row["stable_closed_loop"] = bool(np.all(np.abs(closed) < 1.0))
            row["closed_loop_landing_speed_m_s"] = float(loop.landing_speed)
            row["closed_loop_landing_vx_m_s"] = float(loop.base["landing_vx"])
            row["closed_loop_rest_length_preload"] = float(loop.base["rest_length"])
            row.update(
                {f"closed_loop_{k}": float(v) for k, v in zip(_NOMINAL, loop.nominal, strict=False)}
            )
            for k, m in enumerate(closed):
                row[f"closed_loop_multiplier{k}_re"] = float(m.real)
                row[f"closed_loop_multiplier{k}_im"] = float(m.imag)
        row["closed_loop_wall_s"] = time.perf_counter() - t1
    else:
        row["closed_loop_reason"] = "off (study.closed_loop = false)"
    row["wall_s"] = time.perf_counter() - t0
    return row


def _neighbour_seeds(c: np.ndarray, solved: list[tuple[np.ndarray, dict]]) -> list:
    """Seeds a and b of the module docstring from the chunk's solved points."""
    dist = np.array([float(np.linalg.norm(c - cs)) for cs, _ in solved])
    order = np.argsort(dist, kind="stable")  # ties: the earlier point
    c1, r1 = solved[int(order[0])]
    x1 = np.array([r1[v] for v in GAIT_VARIABLES], dtype=float)
    seeds = []
    if len(solved) >= 2:
        c2, r2 = solved[int(order[1])]
        d = c1 - c2
        dd = float(d @ d)
        if dd > 0:
            t = float((c - c1) @ d) / dd  # position along the line through the two
            if 1e-9 < abs(t) <= SECANT_REACH:
                x2 = np.array([r2[v] for v in GAIT_VARIABLES], dtype=float)
                label = f"secant {r1['point_id']} {r2['point_id']}"
                seeds.append((label, (x1 + t * (x1 - x2)).tolist()))
    seeds.append((f"neighbour {r1['point_id']}", x1.tolist()))
    return seeds


def solve_chunk(points: list[dict], solver=solve_point) -> list[dict]:
    """Solve the points of one chunk in order, each seeded from the solved ones before it.

    ``points[i]["coords"]`` are the normalized parameters (distances); a point gets the seeds
    of the two nearest earlier points of the chunk whose status is ok (ties: the earlier
    one), the secant first (module docstring).  An exception escaping ``solver`` becomes an
    ``error`` row: a chunk returns one row per point.
    """
    rows: list[dict] = []
    solved: list[tuple[np.ndarray, dict]] = []
    for point in points:
        point = dict(point)
        c = np.asarray(point["coords"], dtype=float)
        point["seeds"] = _neighbour_seeds(c, solved) if solved else []
        try:
            row = solver(point)
        except Exception as exc:  # noqa: BLE001 - a bug in one point must not lose the chunk
            row = _blank_row(point)
            row.update(status="error", reason=_short(f"{type(exc).__name__}: {exc}"))
        rows.append(row)
        if row.get("status") == "ok":
            solved.append((c, row))
    return rows
