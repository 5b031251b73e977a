r"""Maps over parameters: self-stability regions of SLIP running, and one-step maps.

* :func:`stability_map`: for every (attack angle, stiffness) or (attack angle, speed) cell, all
  fixed points of the 1-D apex-height return map at the cell's energy
  (:func:`slipgait.slip.apex.fixed_points`) and whether one is self-stable, in the style of the
  published SLIP stability diagrams (Seyfarth et al. 2002, J Biomech 35:649, figs. 3-4).  The
  energy of a cell is that of an apex at the reference height ``y0`` (default l0) with forward
  speed ``v``: ``E = m g y0 + m v^2 / 2`` (Seyfarth et al. start every run from y0 = 1 m).
* :func:`step_map`: one apex-to-apex step for every (attack angle, apex height) cell at fixed
  energy: the next apex height or the reason the step fails (the state-action map of
  viability analyses, e.g. the Python SLIP library vibly).

Cells are evaluated in row-sized tasks through a passed-in :class:`concurrent.futures.Executor`
(default: a :class:`~concurrent.futures.ProcessPoolExecutor` over the machine's cores, created
and shut down here), with a ``rich`` progress bar on stderr.  A cell that fails records why in
``reason``.  Results write themselves as CSV; figures are in :mod:`slipgait.viz.slip_maps`
(this module does not import plotting).
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, Future
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from slipgait.errors import ConfigError
from slipgait.runtime import process_pool
from slipgait.slip.apex import apex_energy, dimensionless, fixed_points
from slipgait.slip.model import LinearSpring, Slip
from slipgait.slip.options import SlipToolkitOptions
from slipgait.slip.policies import FixedAngle, SwingRetraction
from slipgait.slip.results import status_name
from slipgait.slip.running import apex_to_apex_batch, warm_up

__all__ = [
    "StabilityMap",
    "StepMap",
    "stability_map",
    "step_map",
    "CELL_STATUSES",
]

#: Status of a stability-map cell.
CELL_STATUSES = ("stable", "unstable", "no_fixed_point", "error")


# =============================================================================================
# Cell evaluation (top-level functions: picklable for process pools)
# =============================================================================================


@dataclass(frozen=True)
class _CellSpec:
    mass: float
    rest_length: float
    gravity: float
    stiffness: float  # N/m
    attack_angle: float  # rad from the ground
    retraction_rate: float  # rad/s (0: fixed angle)
    speed: float  # m/s at the reference height
    reference_height: float  # m
    n_grid: int
    options: SlipToolkitOptions = SlipToolkitOptions()


def _policy(attack_angle: float, retraction_rate: float):
    if retraction_rate == 0.0:
        return FixedAngle(attack_angle)
    return SwingRetraction(attack_angle, retraction_rate)


def _stability_cell(spec: _CellSpec) -> dict[str, Any]:
    out: dict[str, Any] = {
        "n_fixed_points": 0,
        "stable": False,
        "apex_height": math.nan,
        "apex_speed": math.nan,
        "eigenvalue": math.nan,
        "status": "error",
        "reason": "",
    }
    try:
        slip = Slip(spec.mass, LinearSpring(spec.stiffness, spec.rest_length), spec.gravity)
        policy = _policy(spec.attack_angle, spec.retraction_rate)
        energy = apex_energy(slip, spec.reference_height, spec.speed)
        search = fixed_points(slip, policy, energy, n_grid=spec.n_grid, options=spec.options)
    except Exception as exc:  # a cell never takes the map down: it records why
        out["reason"] = f"{type(exc).__name__}: {exc}"
        return out
    fps = search.fixed_points
    out["n_fixed_points"] = len(fps)
    if not fps:
        counts = search.failure_counts()
        n = search.heights.size
        if counts:
            detail = ", ".join(f"{k} {v}" for k, v in sorted(counts.items(), key=lambda kv: -kv[1]))
            why = f"the step fails at {sum(counts.values())}/{n} apex heights ({detail})"
            if sum(counts.values()) < n:
                why += "; P(y) - y keeps one sign at the others"
        else:
            why = f"P(y) - y keeps one sign at all {n} apex heights"
        if search.unresolved:
            why += "; unresolved: " + "; ".join(search.unresolved)
        out["status"] = "no_fixed_point"
        out["reason"] = "no fixed point: " + why
        return out
    stable = [fp for fp in fps if fp.stable]
    best = min(stable or fps, key=lambda fp: abs(complex(fp.eigenvalues[0])))
    lam = float(np.real(best.eigenvalues[0]))
    out.update(
        stable=bool(stable),
        apex_height=best.apex_height,
        apex_speed=best.apex_speed,
        eigenvalue=lam,
        status="stable" if stable else "unstable",
        reason="" if stable else f"every fixed point has |P'| >= 1 (smallest {abs(lam):.4g})",
    )
    return out


def _stability_row(specs: Sequence[_CellSpec]) -> list[dict[str, Any]]:
    return [_stability_cell(s) for s in specs]


@dataclass(frozen=True)
class _StepRow:
    mass: float
    rest_length: float
    gravity: float
    stiffness: float
    attack_angle: float
    retraction_rate: float
    energy: float
    heights: tuple[float, ...]
    options: SlipToolkitOptions = SlipToolkitOptions()


def _step_row(row: _StepRow) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    slip = Slip(row.mass, LinearSpring(row.stiffness, row.rest_length), row.gravity)
    policy = _policy(row.attack_angle, row.retraction_rate)
    h = np.asarray(row.heights, dtype=float)
    v2 = 2.0 * (row.energy / row.mass - row.gravity * h)
    ok = v2 >= 0
    speeds = np.sqrt(np.where(ok, v2, 0.0))
    st, y1, v1 = apex_to_apex_batch(slip, policy, h, speeds, options=row.options)
    st = np.where(ok, st, -1)
    return st, np.where(ok, y1, np.nan), np.where(ok, v1, np.nan)


# =============================================================================================
# Running tasks through an executor
# =============================================================================================


def _run_tasks(
    fn: Callable[[Any], Any],
    tasks: list[Any],
    executor: Executor | None,
    progress: bool,
    description: str,
    weights: list[int],
) -> list[Any]:
    """``[fn(t) for t in tasks]`` through the executor, with a progress bar over cells."""
    warm_up()  # compile or load the kernels before any worker forks
    own = executor is None
    if own:
        executor = process_pool(max(1, min(os.cpu_count() or 1, len(tasks))))
    try:
        futures: list[Future] = [executor.submit(fn, t) for t in tasks]
        index = {id(f): i for i, f in enumerate(futures)}
        results: list[Any] = [None] * len(tasks)
        if progress:
            from concurrent.futures import as_completed

            from slipgait.runtime import progress_bar

            with progress_bar() as bar:
                task = bar.add_task(description, total=sum(weights))
                for f in as_completed(futures):
                    i = index[id(f)]
                    results[i] = f.result()
                    bar.advance(task, weights[i])
        else:
            for i, f in enumerate(futures):
                results[i] = f.result()
        return results
    finally:
        if own:
            executor.shutdown(wait=True, cancel_futures=True)


# =============================================================================================
# Stability maps
# =============================================================================================


@dataclass(frozen=True)
class StabilityMap:
    """Self-stability over (attack angle x stiffness) or (attack angle x speed).

    Arrays have shape ``(len(values), len(attack_angles_deg))``: rows along the second axis.

    Attributes
    ----------
    over : str
        ``stiffness`` (values in N/m, at fixed ``speed``) or ``speed`` (values in m/s, at fixed
        ``stiffness``).
    attack_angles_deg : ndarray
        deg from the ground.
    values : ndarray
        The second axis (N/m or m/s).
    stiffness : ndarray
        N/m of every cell.
    speed : ndarray
        m/s of every cell (apex speed at the reference height, which fixes the energy).
    energy : ndarray
        J of every cell.
    status : ndarray of str
        ``stable``, ``unstable``, ``no_fixed_point`` or ``error``.
    reason : ndarray of str
        Why a cell is not stable ("" for stable cells).
    stable : ndarray of bool
    n_fixed_points : ndarray of int
    eigenvalue : ndarray
        P'(y*) of the reported fixed point (the stable one with the smallest |P'|, else the
        fixed point with the smallest |P'|); nan without a fixed point.
    apex_height, apex_speed : ndarray
        m, m/s of the reported fixed point.
    parameters : dict
        mass_kg, rest_length_m, gravity_m_s2, reference_height_m, retraction_rate_deg_s,
        n_grid, and the fixed speed or stiffness; ``slip_toolkit`` (the
        :class:`~slipgait.slip.options.SlipToolkitOptions` fields) when not the defaults.
    """

    over: str
    attack_angles_deg: np.ndarray
    values: np.ndarray
    stiffness: np.ndarray
    speed: np.ndarray
    energy: np.ndarray
    status: np.ndarray
    reason: np.ndarray
    stable: np.ndarray
    n_fixed_points: np.ndarray
    eigenvalue: np.ndarray
    apex_height: np.ndarray
    apex_speed: np.ndarray
    parameters: dict[str, Any] = field(default_factory=dict)

    CSV_COLUMNS: tuple[str, ...] = (
        "attack_angle_deg",
        "stiffness_N_m",
        "stiffness_dimless",
        "speed_m_s",
        "energy_J",
        "energy_dimless",
        "status",
        "stable",
        "n_fixed_points",
        "apex_height_m",
        "apex_speed_m_s",
        "eigenvalue",
        "reason",
    )

    def rows(self) -> list[dict[str, Any]]:
        """One dict per cell, keys :attr:`CSV_COLUMNS`."""
        p = self.parameters
        m, g, l0 = p["mass_kg"], p["gravity_m_s2"], p["rest_length_m"]
        out = []
        for i in range(self.values.size):
            for j, a in enumerate(self.attack_angles_deg):
                out.append(
                    {
                        "attack_angle_deg": float(a),
                        "stiffness_N_m": float(self.stiffness[i, j]),
                        "stiffness_dimless": float(self.stiffness[i, j] * l0 / (m * g)),
                        "speed_m_s": float(self.speed[i, j]),
                        "energy_J": float(self.energy[i, j]),
                        "energy_dimless": float(self.energy[i, j] / (m * g * l0)),
                        "status": str(self.status[i, j]),
                        "stable": bool(self.stable[i, j]),
                        "n_fixed_points": int(self.n_fixed_points[i, j]),
                        "apex_height_m": float(self.apex_height[i, j]),
                        "apex_speed_m_s": float(self.apex_speed[i, j]),
                        "eigenvalue": float(self.eigenvalue[i, j]),
                        "reason": str(self.reason[i, j]),
                    }
                )
        return out

    def to_csv(self, path: str | Path) -> Path:
        """Write one row per cell (15 significant digits; SI units, angles in degrees)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(self.CSV_COLUMNS))
            w.writeheader()
            for row in self.rows():
                w.writerow(
                    {k: (f"{v:.15g}" if isinstance(v, float) else v) for k, v in row.items()}
                )
        return path

    def stable_ranges(self) -> list[dict[str, Any]]:
        """Per row of the second axis: the attack angles (deg) of its stable cells."""
        out = []
        for i, v in enumerate(self.values):
            a = self.attack_angles_deg[self.stable[i]]
            out.append(
                {
                    "value": float(v),
                    "stable_attack_angles_deg": [float(a.min()), float(a.max())]
                    if a.size
                    else None,
                    "n_stable": int(a.size),
                }
            )
        return out

    def summary(self) -> dict[str, Any]:
        """JSON-ready counts by status, the stable ranges, the parameters."""
        counts = {s: int(np.sum(self.status == s)) for s in CELL_STATUSES}
        return {
            "over": self.over,
            "cells": int(self.status.size),
            "counts": counts,
            "attack_angles_deg": [
                float(self.attack_angles_deg[0]),
                float(self.attack_angles_deg[-1]),
            ],
            "values": [float(self.values[0]), float(self.values[-1])],
            "stable_ranges": self.stable_ranges(),
            "parameters": self.parameters,
        }


def _check_options(options: SlipToolkitOptions | None) -> SlipToolkitOptions:
    if options is None:
        return SlipToolkitOptions()
    if not isinstance(options, SlipToolkitOptions):
        raise ConfigError("options", f"must be a SlipToolkitOptions, got {type(options).__name__}")
    return options


def _record_options(params: dict[str, Any], options: SlipToolkitOptions) -> dict[str, Any]:
    """``params`` with ``slip_toolkit`` (the options' fields) when they are not the defaults."""
    if options != SlipToolkitOptions():
        params["slip_toolkit"] = options.to_dict()
    return params


def _as_axis(name: str, values: Any) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(values, dtype=float))
    if arr.ndim != 1 or arr.size == 0 or not np.all(np.isfinite(arr)):
        raise ConfigError(name, "must be a non-empty 1-D sequence of finite numbers")
    return arr


def stability_map(
    over: str,
    attack_angles_deg: Sequence[float] | np.ndarray,
    values: Sequence[float] | np.ndarray,
    *,
    mass: float = 80.0,
    rest_length: float = 1.0,
    gravity: float = 9.81,
    speed: float = 5.0,
    stiffness: float = 20000.0,
    reference_height: float | None = None,
    retraction_rate_deg_s: float = 0.0,
    n_grid: int = 120,
    options: SlipToolkitOptions | None = None,
    executor: Executor | None = None,
    progress: bool = True,
) -> StabilityMap:
    """Self-stability of SLIP running over the attack angle and a second parameter.

    Parameters
    ----------
    over : {"stiffness", "speed"}
        The second axis: ``values`` are leg stiffnesses (N/m, at ``speed``) or speeds (m/s, at
        ``stiffness``).
    attack_angles_deg : sequence of float
        Attack angles, deg from the ground (horizontal); with ``retraction_rate_deg_s`` != 0
        the angle at the apex, from which the leg retracts.
    values : sequence of float
        The second axis.
    mass, rest_length, gravity : float
        kg, m (l0), m/s^2.
    speed : float
        m/s, forward speed at the reference height (fixes the energy) for ``over="stiffness"``.
    stiffness : float
        N/m, for ``over="speed"``.
    reference_height : float, optional
        m, y0 of ``E = m g y0 + m v^2 / 2`` (default l0).
    retraction_rate_deg_s : float
        deg/s of swing-leg retraction after the apex (0: fixed angle of attack).
    n_grid : int
        Apex heights of the fixed-point bracketing grid per cell.
    options : SlipToolkitOptions, optional
        Engine and tolerances of every apex-to-apex evaluation (recorded in ``parameters`` as
        ``slip_toolkit`` when not the defaults).
    executor : concurrent.futures.Executor, optional
        Where the rows run (default: a ProcessPoolExecutor over the cores, shut down after).
    progress : bool
        Show a rich progress bar on stderr.

    Returns
    -------
    StabilityMap
    """
    if over not in ("stiffness", "speed"):
        raise ConfigError("over", f"must be 'stiffness' or 'speed', got {over!r}")
    angles = _as_axis("attack_angles_deg", attack_angles_deg)
    vals = _as_axis("values", values)
    if np.any(angles <= 0) or np.any(angles >= 180):
        raise ConfigError("attack_angles_deg", "must lie in (0, 180) deg from the ground")
    if over == "stiffness" and np.any(vals <= 0):
        raise ConfigError("stiffness", "must be positive (N/m)")
    if over == "speed" and np.any(vals < 0):
        raise ConfigError("speed", "must be >= 0 (m/s)")
    for name, v in (("mass", mass), ("rest_length", rest_length), ("stiffness", stiffness)):
        if not (math.isfinite(v) and v > 0):
            raise ConfigError(name, f"must be a positive finite number, got {v!r}")
    if not (math.isfinite(speed) and speed >= 0):
        raise ConfigError("speed", f"must be >= 0 m/s, got {speed!r}")
    if not (math.isfinite(gravity) and gravity > 0):
        raise ConfigError("gravity", f"must be positive, got {gravity!r}")
    if not math.isfinite(retraction_rate_deg_s):
        raise ConfigError("retraction_rate_deg_s", "must be finite")
    y0 = rest_length if reference_height is None else float(reference_height)
    if not (math.isfinite(y0) and y0 > 0):
        raise ConfigError("reference_height", f"must be positive, got {reference_height!r}")
    opts = _check_options(options)

    nb, na = vals.size, angles.size
    k_grid = np.empty((nb, na))
    v_grid = np.empty((nb, na))
    for i, v in enumerate(vals):
        k_grid[i] = v if over == "stiffness" else stiffness
        v_grid[i] = speed if over == "stiffness" else v
    rate = math.radians(retraction_rate_deg_s)
    tasks = [
        [
            _CellSpec(
                mass,
                rest_length,
                gravity,
                float(k_grid[i, j]),
                math.radians(a),
                rate,
                float(v_grid[i, j]),
                y0,
                int(n_grid),
                opts,
            )
            for j, a in enumerate(angles)
        ]
        for i in range(nb)
    ]
    results = _run_tasks(
        _stability_row, tasks, executor, progress, f"SLIP stability map ({over})", [na] * nb
    )

    def grid(key: str, dtype: Any) -> np.ndarray:
        return np.array([[cell[key] for cell in row] for row in results], dtype=dtype)

    energy = mass * (gravity * y0 + 0.5 * v_grid**2)
    probe = Slip(
        mass, LinearSpring(float(stiffness if over == "speed" else vals[0]), rest_length), gravity
    )
    params = {
        "mass_kg": mass,
        "rest_length_m": rest_length,
        "gravity_m_s2": gravity,
        "reference_height_m": y0,
        "retraction_rate_deg_s": retraction_rate_deg_s,
        "n_grid": int(n_grid),
    }
    _record_options(params, opts)
    if over == "stiffness":
        params["speed_m_s"] = speed
        params["energy_dimless"] = dimensionless(probe, float(energy[0, 0])).energy
    else:
        params["stiffness_N_m"] = stiffness
        params["stiffness_dimless"] = dimensionless(probe, 1.0).stiffness
    return StabilityMap(
        over=over,
        attack_angles_deg=angles,
        values=vals,
        stiffness=k_grid,
        speed=v_grid,
        energy=energy,
        status=grid("status", object).astype(str),
        reason=grid("reason", object).astype(str),
        stable=grid("stable", bool),
        n_fixed_points=grid("n_fixed_points", int),
        eigenvalue=grid("eigenvalue", float),
        apex_height=grid("apex_height", float),
        apex_speed=grid("apex_speed", float),
        parameters=params,
    )


# =============================================================================================
# One-step map (attack angle x apex height)
# =============================================================================================


@dataclass(frozen=True)
class StepMap:
    """One apex-to-apex step per (attack angle, apex height) cell at fixed energy.

    Arrays have shape ``(len(apex_heights), len(attack_angles_deg))``.

    Attributes
    ----------
    attack_angles_deg, apex_heights : ndarray
        deg from the ground; m.
    energy : float
        J.
    next_height, next_speed : ndarray
        m, m/s of the next apex (nan where the step fails).
    status : ndarray of str
        ``ok`` or the failure (``above_energy_ceiling`` where the apex height exceeds E/(m g)).
    """

    attack_angles_deg: np.ndarray
    apex_heights: np.ndarray
    energy: float
    next_height: np.ndarray
    next_speed: np.ndarray
    status: np.ndarray
    parameters: dict[str, Any] = field(default_factory=dict)

    def to_csv(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(
                [
                    "attack_angle_deg",
                    "apex_height_m",
                    "energy_J",
                    "status",
                    "next_apex_height_m",
                    "next_apex_speed_m_s",
                ]
            )
            for i, y in enumerate(self.apex_heights):
                for j, a in enumerate(self.attack_angles_deg):
                    w.writerow(
                        [
                            f"{a:.15g}",
                            f"{y:.15g}",
                            f"{self.energy:.15g}",
                            self.status[i, j],
                            f"{self.next_height[i, j]:.15g}",
                            f"{self.next_speed[i, j]:.15g}",
                        ]
                    )
        return path


def step_map(
    attack_angles_deg: Sequence[float] | np.ndarray,
    apex_heights: Sequence[float] | np.ndarray,
    energy: float,
    *,
    mass: float = 80.0,
    rest_length: float = 1.0,
    gravity: float = 9.81,
    stiffness: float = 20000.0,
    retraction_rate_deg_s: float = 0.0,
    options: SlipToolkitOptions | None = None,
    executor: Executor | None = None,
    progress: bool = True,
) -> StepMap:
    """One apex-to-apex step from every (attack angle, apex height) at total energy ``energy``.

    One task per attack angle (a compiled loop over its apex heights), through ``executor``
    (default: a ProcessPoolExecutor over the cores).
    """
    angles = _as_axis("attack_angles_deg", attack_angles_deg)
    heights = _as_axis("apex_heights", apex_heights)
    if not (math.isfinite(energy) and energy > 0):
        raise ConfigError("energy", f"must be a positive finite number, got {energy!r}")
    if not (math.isfinite(stiffness) and stiffness > 0):
        raise ConfigError("stiffness", f"must be a positive finite number, got {stiffness!r}")
    opts = _check_options(options)
    rate = math.radians(retraction_rate_deg_s)
    tasks = [
        _StepRow(
            mass,
            rest_length,
            gravity,
            stiffness,
            math.radians(a),
            rate,
            float(energy),
            tuple(float(h) for h in heights),
            opts,
        )
        for a in angles
    ]
    results = _run_tasks(
        _step_row, tasks, executor, progress, "SLIP step map", [heights.size] * angles.size
    )
    status = np.empty((heights.size, angles.size), dtype=object)
    y1 = np.empty((heights.size, angles.size))
    v1 = np.empty((heights.size, angles.size))
    for j, (st, yy, vv) in enumerate(results):
        status[:, j] = ["above_energy_ceiling" if c < 0 else status_name(int(c)) for c in st]
        y1[:, j] = yy
        v1[:, j] = vv
    return StepMap(
        attack_angles_deg=angles,
        apex_heights=heights,
        energy=float(energy),
        next_height=y1,
        next_speed=v1,
        status=status.astype(str),
        parameters=_record_options(
            {
                "mass_kg": mass,
                "rest_length_m": rest_length,
                "gravity_m_s2": gravity,
                "stiffness_N_m": stiffness,
                "retraction_rate_deg_s": retraction_rate_deg_s,
            },
            opts,
        ),
    )
