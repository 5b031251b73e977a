"""Running a design study: plan, chunks through an executor, Parquet per chunk, resume, front.

:func:`open_study` creates the study directory (or reopens it: same fingerprint, or a
ConfigError), solves the reference gait once, and fixes the plan of points and chunks
(:mod:`slipgait.design.study`).  :func:`run_chunks` sends the chunks that have no file yet to
a ``concurrent.futures.Executor`` (a dask ``Client.get_executor()``, a process pool) or runs
them here (``None``), and writes each finished chunk as one Parquet file as soon as it comes
back (:mod:`slipgait.design.store`).  :func:`finalize` gathers the chunk files into
``points.parquet``, the Pareto front (``pareto.csv``, ``pareto.png``) and ``summary.json``.

Faults
------
* A killed or interrupted run keeps every chunk file it wrote; the next run with the same
  study submits only the chunks without a file, i.e. only missing point ids.  A study whose
  files are all there is not run again (``StudyState.complete``).
* A worker that dies: dask's scheduler gives its tasks to another worker (up to
  ``distributed.scheduler.allowed-failures`` deaths per task); a task that still fails
  (``KilledWorker``, a lost connection) is submitted again here, up to ``resubmissions`` times,
  before the run stops (exit 3, the finished chunks kept).  A local process pool that loses a
  worker is broken as a whole (``BrokenExecutor``): the run stops at once (exit 3, the
  finished chunks kept; rerun to resume).
* A point that cannot be solved is a row with ``status = failed`` and its ``reason``
  (:func:`slipgait.design.solve.solve_chunk` returns one row per point, always).
* One run at a time per directory (the flock of its claim: slipgait.io.output).
"""

from __future__ import annotations

import contextlib
import json
import re
import statistics
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, BrokenExecutor, CancelledError, Executor, wait
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from slipgait.analysis.library import shipped_rows
from slipgait.analysis.periodic import GAIT_VARIABLES, find_periodic_gait, gait_vector
from slipgait.design import store
from slipgait.design.pareto import OBJECTIVES, pareto_mask
from slipgait.design.sensitivity import SENSITIVITY_COLUMNS, oat_lines, sensitivity_table
from slipgait.design.solve import (
    SOLVER_ID,
    apply_parameters,
    default_library_row,
    gait_row,
    row_columns,
    solve_chunk,
    solve_point,
    speed_continuation,
)
from slipgait.design.study import Study, fingerprint, partition, point_id
from slipgait.errors import ConfigError, SimulationFailure
from slipgait.io.output import (
    atomic_file,
    ensure_output_directory,
    release_output_directories,
    write_json,
)
from slipgait.io.tables import read_meta
from slipgait.runtime import raise_if_interrupted

__all__ = [
    "StudyState",
    "RunStats",
    "reference_gait",
    "open_study",
    "run_chunks",
    "finalize",
    "run_study",
]

OUTPUTS = ("points.parquet", "pareto.csv", "summary.json")
"""Files whose presence (with every chunk file) makes a study complete."""


@dataclass
class RunStats:
    """What one run did: chunks and points solved here, wall time, task times (s)."""

    chunks: int = 0
    points: int = 0
    wall_s: float = 0.0
    task_s: list[float] = field(default_factory=list)
    resubmissions: int = 0
    executor: str = "serial"

    def to_dict(self) -> dict:
        return {
            "executor": self.executor,
            "chunks_solved": self.chunks,
            "points_solved": self.points,
            "wall_s": self.wall_s,
            "points_per_s": self.points / self.wall_s if self.wall_s > 0 else None,
            "median_chunk_solve_s": statistics.median(self.task_s) if self.task_s else None,
            "resubmissions": self.resubmissions,
        }


@dataclass
class StudyState:
    """An opened study directory (see :func:`open_study`).

    Attributes
    ----------
    out : Path
    study : Study
    meta : dict
        Contents of study.json (fingerprint, reference gait, ...).
    plan : pyarrow.Table
        One row per point: point_id, index, chunk, position, the varied parameters.
    chunks : list of list of int
        Point indices of each chunk in solve order.
    done : set of int
        Chunks with a finished file.
    created : bool
        The study was created by this call (not resumed).
    """

    out: Path
    study: Study
    meta: dict
    plan: pa.Table
    chunks: list[list[int]]
    done: set[int]
    created: bool
    _columns: list = field(default_factory=list, repr=False)
    _cache: dict = field(default_factory=dict, repr=False)

    @property
    def missing(self) -> list[int]:
        """Chunks without a file, in order."""
        return [c for c in range(len(self.chunks)) if c not in self.done]

    @property
    def complete(self) -> bool:
        """Every chunk solved and the final tables written: nothing left to do."""
        return not self.missing and all((self.out / f).exists() for f in OUTPUTS)

    @property
    def columns(self) -> list[tuple[str, str]]:
        if not self._columns:
            self._columns = row_columns(self.study.parameter_names, self.study.config.problem.chain)
        return self._columns

    def chunk_points(self, chunk: int) -> list[dict]:
        """The point dicts of one chunk, in solve order (input of ``solve_chunk``)."""
        study = self.study
        names = [a.name for a in study.axes]
        if "ids" not in self._cache:
            self._cache["ids"] = self.plan.column("point_id").to_pylist()
            self._cache["values"] = np.column_stack(
                [self.plan.column(n).to_numpy() for n in names] or [np.zeros(self.plan.num_rows)]
            )[:, : len(names)]
        ids = self._cache["ids"]
        idx = self.chunks[chunk]
        values = self._cache["values"][idx]
        coords = study.normalized(values)
        reference = [self.meta["reference"]["gait"][v] for v in GAIT_VARIABLES]
        library = self.meta["reference"].get("library") or []
        reference_speed = self.meta["reference"]["metrics"]["forward_speed_m_s"]
        points = []
        for k, i in enumerate(idx):
            params = {n: float(values[k, j]) for j, n in enumerate(names)}
            params.update(dict(study.fixed))
            points.append(
                {
                    "point_id": ids[i],
                    "index": int(i),
                    "chunk": int(chunk),
                    "parameters": params,
                    "coords": coords[k].tolist(),
                    "problem": study.config.problem,
                    "reference": reference,
                    "free": study.free,
                    "tolerance": study.tolerance,
                    "request": study.config.request,
                    "library": library,
                    "reference_speed": reference_speed,
                    "closed_loop": study.closed_loop,
                    "control": study.config.control,
                }
            )
        return points


# ----------------------------------------------------------------------------------- open
@contextlib.contextmanager
def _held(out: Path) -> Iterator[None]:
    """The study directory claimed for the block (its flock: a second run of any slipgait
    command into it is refused, exit 2; slipgait.io.output.claim_output_directory)."""
    try:
        yield
    finally:
        release_output_directories(out)


def reference_gait(study: Study) -> dict:
    """The reference gait: the base configuration with the fixed parameters, solved as
    ``slipgait hop`` solves it (the configuration's free variables, seeds allowed), with its
    metrics; and, for a study of gaits on request, the *reference library*: the base robot's
    gaits along the speed up to the study's speeds (:func:`reference_library`)."""
    fixed = dict(study.fixed)
    try:
        problem, gait_params = apply_parameters(study.config.problem, fixed)
    except ConfigError as exc:
        raise ConfigError(
            "fixed", f"the fixed parameters do not give a valid robot: {exc}"
        ) from None
    tf = gait_params.get("flight_time")
    free = tuple(study.config.gait.free)
    if tf is not None:
        free = tuple(v for v in free if v != "flight_time")
    try:
        gait = find_periodic_gait(problem, flight_time=tf, free=free, tol=study.tolerance)
        metrics = gait_row(gait)
    except SimulationFailure as exc:
        raise SimulationFailure(
            exc.kind,
            exc.phase,
            exc.time,
            f"no reference gait for the study: {exc.message}",
            exc.state,
            exc.labels,
        ) from None
    x = gait_vector(gait.problem).tolist()
    out = {"gait": dict(zip(GAIT_VARIABLES, x, strict=True)), "metrics": metrics}
    if study.requests_gaits:
        out.update(reference_library(study, problem, gait))
    return out


def _study_speeds(study: Study) -> list[float]:
    speeds = [v for a in study.axes if a.name == "gait.speed" for v in (a.low, a.high)]
    speeds += [v for n, v in study.fixed if n == "gait.speed"]
    if study.config.request.speed is not None:
        speeds.append(float(study.config.request.speed))
    return speeds


def reference_library(study: Study, problem, gait) -> dict:
    """The base robot's gaits along the speed, the seeds of the chunks' first points
    (:mod:`slipgait.design.solve`, seed c): the library shipped for the paper's robot when the
    base robot is that one, otherwise the base robot's default gait (``gait``, at ``speed``);
    then continued (:func:`~slipgait.design.solve.speed_continuation`, the study's request
    without its hop height) to the study's highest and lowest speeds beyond it.  A speed it
    cannot reach stops it there (``library_note``): the points beyond are seeded from the
    fastest gait found, or fail with their own reasons."""
    shipped = shipped_rows(problem)
    if shipped is not None:
        rows = [
            {"status": "ok", "speed_m_s": float(r["speed_m_s"])}
            | {v: float(r[v]) for v in GAIT_VARIABLES}
            for r in shipped
        ]
        source = "shipped library (slipgait.data)"
    else:
        rows = [default_library_row(problem, gait)]
        source = "continuation from the base robot's default gait"
    notes = []
    request = replace(study.config.request, hop_height=None)
    for target in sorted(set(_study_speeds(study))):
        have = [r["speed_m_s"] for r in rows]
        if min(have) - 1e-12 <= target <= max(have) + 1e-12:
            continue
        found, rows, reason, _ = speed_continuation(
            problem, replace(request, speed=target), rows, tol=study.tolerance
        )
        if found is None:
            notes.append(f"{target:g} m/s: {reason}")
    rows = sorted(rows, key=lambda r: r["speed_m_s"])
    return {"library": rows, "library_source": source, "library_note": "; ".join(notes)}


def _reference_coords(study: Study, reference: dict) -> np.ndarray:
    """The reference gait's parameters, normalized: where each chunk's continuation starts."""
    base = study.config.problem
    links = {lk.name: lk for lk in base.chain.links}
    out = []
    for axis in study.axes:
        head, key = axis.name.rsplit(".", 1)
        if head in links:
            value = getattr(links[head], key)
        elif axis.name == "slip.stiffness_per_mass":
            value = base.stiffness_per_mass
        elif axis.name in ("gait.speed", "gait.hop_height") and study.center is not None:
            value = study.center[study.axes.index(axis)]
        elif axis.name == "gait.speed":
            value = reference["metrics"]["forward_speed_m_s"]
        elif axis.name == "gait.flight_time":
            value = reference["gait"]["flight_time"]
        elif axis.name == "gait.hop_height":
            value = reference["metrics"]["apex_rise_m"]
        else:
            value = axis.low
        out.append(value)
    return study.normalized(np.array(out)).reshape(-1)


def _create(out: Path, study: Study, fp: str) -> tuple[dict, pa.Table]:
    reference = reference_gait(study)
    values = study.values()
    names = [a.name for a in study.axes]
    fixed = dict(study.fixed)
    ids = []
    for row in values:
        params = dict(zip(names, (float(v) for v in row), strict=True))
        params.update(fixed)
        ids.append(point_id(params))
    if len(set(ids)) != len(ids):
        raise ConfigError("parameters", "two points have the same parameter values")
    chunks = partition(
        study.normalized(values), study.chunk_size, _reference_coords(study, reference)
    )
    chunk_of = np.empty(len(ids), dtype=np.int64)
    position = np.empty(len(ids), dtype=np.int64)
    for c, idx in enumerate(chunks):
        chunk_of[idx] = c
        position[idx] = np.arange(len(idx))
    data = {
        "point_id": pa.array(ids, pa.string()),
        "index": pa.array(np.arange(len(ids), dtype=np.int64)),
        "chunk": pa.array(chunk_of),
        "position": pa.array(position),
    }
    for j, n in enumerate(names):
        data[n] = pa.array(values[:, j].astype(float))
    plan = pa.table(data)
    store.write_table(out / "plan.parquet", plan)
    if study.source:  # the file as given (a study built in Python has none)
        with atomic_file(out / "study.toml") as fh:
            fh.write(study.source)
    meta = {
        "fingerprint": fp,
        "solver": SOLVER_ID,
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "study": study.describe(),
        "n_chunks": len(chunks),
        "reference": reference,
    }
    write_json(out / "study.json", meta)  # last: the study exists once this file does
    return json.loads((out / "study.json").read_text(encoding="utf-8")), plan


def _chunks_from_plan(plan: pa.Table) -> list[list[int]]:
    chunk = plan.column("chunk").to_numpy()
    position = plan.column("position").to_numpy()
    order = np.lexsort((position, chunk))
    n = int(chunk.max()) + 1 if chunk.size else 0
    out: list[list[int]] = [[] for _ in range(n)]
    for i in order:
        out[int(chunk[i])].append(int(i))
    return out


@contextlib.contextmanager
def open_study(study: Study, out_dir: str | Path, solver_id: str = SOLVER_ID):
    """Create or reopen the study directory ``out_dir``; yields a :class:`StudyState`.

    Raises ConfigError when ``out_dir`` holds another study (a different fingerprint: other
    parameters, configuration or solver), damaged files, or is in use by another run.
    """
    out = ensure_output_directory(out_dir, {"command": "design sweep"})
    with _held(out):
        fp = fingerprint(study, solver_id)
        meta = read_meta(out / "study.json", required="fingerprint")
        created = meta is None
        if meta is not None and meta["fingerprint"] != fp:
            raise ConfigError(
                "--out",
                f"{out} holds another study (other parameters, configuration or solver); "
                "choose another directory",
            )
        if created:
            meta, plan = _create(out, study, fp)
        else:
            plan = store.read_table(out / "plan.parquet")
            if plan.num_rows != study.n_points:
                raise ConfigError("--out", f"{out / 'plan.parquet'} is damaged (wrong length)")
        chunks = _chunks_from_plan(plan)
        store.remove_stale_temporaries(out)
        ids = plan.column("point_id").to_pylist()
        done = set()
        for c, path in store.chunk_files(out).items():
            try:
                got = store.read_table(path).column("point_id").to_pylist()
            except (ConfigError, KeyError):
                print(f"slipgait: warning: {path} is unreadable; solving it again", file=sys.stderr)
                continue
            if c >= len(chunks) or sorted(got) != sorted(ids[i] for i in chunks[c]):
                raise ConfigError(
                    "--out", f"{path} does not hold the points of chunk {c} of this study"
                )
            done.add(c)
        yield StudyState(out, study, meta, plan, chunks, done, created)


# ------------------------------------------------------------------------------------ run
def _write_chunk(state: StudyState, chunk: int, rows: list[dict]) -> None:
    want = {state.plan.column("point_id")[i].as_py() for i in state.chunks[chunk]}
    got = [r.get("point_id") for r in rows]
    if sorted(got) != sorted(want) or len(got) != len(want):
        raise RuntimeError(f"chunk {chunk}: the solver returned rows for other points")
    rows = sorted(rows, key=lambda r: r["index"])
    store.write_table(store.chunk_path(state.out, chunk), store.rows_to_table(rows, state.columns))
    state.done.add(chunk)


def _timed_chunk(points: list[dict], solver) -> tuple[list[dict], float]:
    """A task: the chunk's rows and the time it took on the worker (s)."""
    t0 = time.perf_counter()
    rows = solve_chunk(points, solver)
    return rows, time.perf_counter() - t0


def run_chunks(
    state: StudyState,
    executor: Executor | None,
    progress: Callable[[int, int], None] | None = None,
    solver=solve_point,
    resubmissions: int = 3,
    describe: str | None = None,
) -> RunStats:
    """Solve the chunks without a file; each is written when it comes back (module docstring).

    ``progress(points_done, points_total)`` is called after every chunk.
    """
    stats = RunStats(
        executor=describe or ("serial" if executor is None else type(executor).__name__)
    )
    total = state.study.n_points
    done_points = sum(len(state.chunks[c]) for c in state.done)
    t0 = time.perf_counter()

    def finished(chunk: int, rows: list[dict], seconds: float) -> None:
        nonlocal done_points
        _write_chunk(state, chunk, rows)
        stats.chunks += 1
        stats.points += len(rows)
        stats.task_s.append(seconds)
        done_points += len(rows)
        if progress is not None:
            progress(done_points, total)

    missing = state.missing
    if executor is None:
        for chunk in missing:
            raise_if_interrupted()
            rows, seconds = _timed_chunk(state.chunk_points(chunk), solver)
            finished(chunk, rows, seconds)
    else:
        attempts: dict[int, int] = {}
        pending = {}
        for chunk in missing:
            pending[executor.submit(_timed_chunk, state.chunk_points(chunk), solver)] = chunk
        try:
            while pending:
                ready, _ = wait(list(pending), timeout=0.5, return_when=FIRST_COMPLETED)
                raise_if_interrupted()
                for fut in ready:
                    chunk = pending.pop(fut)
                    try:
                        rows, seconds = fut.result()
                    except (Exception, CancelledError) as exc:  # a lost worker, a lost link
                        attempts[chunk] = attempts.get(chunk, 0) + 1
                        if isinstance(exc, BrokenExecutor):  # a process pool that lost one
                            raise SimulationFailure(
                                "task_lost",
                                "study",
                                0.0,
                                f"chunk {chunk} lost: a local worker process died "
                                f"({type(exc).__name__}); the finished chunks are kept, rerun "
                                "to resume",
                            ) from None
                        if attempts[chunk] > resubmissions:
                            raise SimulationFailure(
                                "task_lost",
                                "study",
                                0.0,
                                f"chunk {chunk} failed {attempts[chunk]} times, last: "
                                f"{type(exc).__name__}: {exc}; the finished chunks are kept, "
                                "rerun to resume",
                            ) from None
                        stats.resubmissions += 1
                        print(
                            f"slipgait: warning: chunk {chunk} lost ({type(exc).__name__}: "
                            f"{exc}); submitting it again",
                            file=sys.stderr,
                        )
                        points = state.chunk_points(chunk)
                        pending[executor.submit(_timed_chunk, points, solver)] = chunk
                        continue
                    finished(chunk, rows, seconds)
        finally:
            for fut in pending:
                fut.cancel()
    stats.wall_s = time.perf_counter() - t0
    return stats


# ------------------------------------------------------------------------------- finalize
def _reason_kind(reason: str) -> str:
    """Group key of a failure reason: ``invalid parameters: FIELD``, or the failure kind of the
    last attempt (``no_periodic_gait``, ...), without the seed label."""
    last = reason.split(" | ")[-1]
    parts = [p.strip() for p in last.split(":")]
    if len(parts) > 1 and parts[0] == "invalid parameters":
        return ": ".join(parts[:2])
    kind = re.search(r"\b([a-z]+(?:_[a-z]+)+): ", last)
    return kind.group(1) if kind else (parts[1] if len(parts) > 1 else parts[0])


def finalize(state: StudyState, stats: RunStats | None = None, figure: bool = True) -> dict:
    """Gather the chunk files into points.parquet; Pareto front, figure and summary.json.

    Returns the summary.  Raises RuntimeError if a point is missing or present twice (a chunk
    file of this study can only hold its own points, so this is a bug, not a user error).
    """
    out = state.out
    if state.missing:
        raise RuntimeError(f"chunks {state.missing[:5]} are not solved yet")
    tables = [store.read_table(store.chunk_path(out, c)) for c in range(len(state.chunks))]
    table = pa.concat_tables(tables) if tables else store.rows_to_table([], state.columns)
    table = table.sort_by("index")
    ids = table.column("point_id").to_pylist()
    if ids != state.plan.column("point_id").to_pylist():
        raise RuntimeError("the chunk files do not hold every point of the plan exactly once")
    store.write_table(out / "points.parquet", table)

    status = table.column("status").to_pylist()
    counts = Counter(status)
    ok = pc.equal(table.column("status"), "ok")
    solved = table.filter(ok)
    obj = (
        np.column_stack(
            [solved.column(name).to_numpy(zero_copy_only=False) for name, _, _ in OBJECTIVES]
        )
        if solved.num_rows
        else np.zeros((0, len(OBJECTIVES)))
    )
    front = pareto_mask(obj, tuple(s for _, s, _ in OBJECTIVES))
    pareto = solved.filter(pa.array(front)).sort_by("forward_speed_m_s")
    store.write_csv(out / "pareto.csv", pareto)
    if figure:
        from slipgait.design.figure import write_pareto_figure

        write_pareto_figure(
            obj[:, 0],
            obj[:, 1],
            obj[:, 2],
            front,
            out / "pareto.png",
            {k: counts.get(k, 0) for k in ("ok", "failed", "error")},
        )
    sensitivity = None
    if state.study.design == "oat":
        sensitivity = _write_sensitivity(state, table, figure)
    reasons = Counter(
        _reason_kind(r)
        for r, s in zip(table.column("reason").to_pylist(), status, strict=True)
        if s != "ok"
    )
    summary = {
        "study": state.meta["study"],
        "fingerprint": state.meta["fingerprint"],
        "solver": state.meta["solver"],
        "points": len(ids),
        "counts": {k: counts.get(k, 0) for k in ("ok", "failed", "error")},
        "failure_kinds": dict(reasons.most_common()),
        "reference": {k: v for k, v in state.meta["reference"].items() if k != "library"},
        "pareto_points": int(front.sum()),
        "objectives": {name: sense for name, sense, _ in OBJECTIVES},
        "last_run": None if stats is None else stats.to_dict(),
        "files": {
            "points": "points.parquet",
            "pareto": "pareto.csv",
            "figure": "pareto.png" if figure else None,
            "chunks": "chunks/",
            "plan": "plan.parquet",
        },
    }
    if sensitivity is not None:
        summary["sensitivity"] = sensitivity
        summary["files"]["sensitivity"] = "sensitivity.csv"
        summary["files"]["sensitivity_figure"] = "sensitivity.png" if figure else None
    write_json(out / "summary.json", summary)
    return summary


def _write_sensitivity(state: StudyState, table: pa.Table, figure: bool) -> list[dict]:
    """sensitivity.csv (and sensitivity.png) of a one-at-a-time study."""
    study = state.study
    names = [a.name for a in study.axes]
    center = list(study.center)
    rows = table.to_pylist()
    sens = sensitivity_table(rows, names, center)
    store.write_csv(
        state.out / "sensitivity.csv",
        pa.table({c: [r[c] for r in sens] for c in SENSITIVITY_COLUMNS}),
    )
    if figure:
        from slipgait.design.figure import write_sensitivity_figure

        counts = Counter(r["status"] for r in rows)
        speed = [r.get("gait.speed") for r in rows if r.get("gait.speed") is not None]
        at = f" at {speed[0]:g} m/s" if speed and len(set(speed)) == 1 else ""
        write_sensitivity_figure(
            oat_lines(rows, names, center),
            dict(zip(names, center, strict=True)),
            state.out / "sensitivity.png",
            f"one parameter at a time around the base robot{at}: "
            f"{counts.get('ok', 0)} of {len(rows)} points solved",
        )
    return sens


def run_study(
    study: Study,
    out_dir: str | Path,
    executor: Executor | None = None,
    solver=solve_point,
    figure: bool = False,
) -> dict:
    """Open, run what is missing and finalize (Python API); returns the summary, or the
    existing one if the study was complete."""
    with open_study(study, out_dir) as state:
        if state.complete:
            return json.loads((state.out / "summary.json").read_text(encoding="utf-8"))
        stats = run_chunks(state, executor, solver=solver)
        return finalize(state, stats, figure=figure)
