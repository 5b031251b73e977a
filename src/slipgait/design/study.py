"""Design studies: the TOML study file, its points, their ids and their chunks.

A study varies robot and template parameters over a grid (every combination), a Latin
hypercube (``scipy.stats.qmc.LatinHypercube``) or one parameter at a time around the base
robot, with the rest of the robot fixed; each point is one periodic-gait solve
(:mod:`slipgait.design.solve`).  The study file::

    [study]
    design = "grid"            # "grid": every combination; "lhs": a Latin hypercube;
    #                          # "oat": one at a time (each parameter's values with every
    #                          # other parameter at the base configuration's value)
    # samples = 200            # lhs: number of points (required)
    # seed = 0                 # lhs: random seed (default 0)
    chunk_size = 8             # points per task (default 8); part of the study
    # config = "robot.toml"    # base configuration (slipgait config format), relative to
    #                          # this file; or a [base] table in that format; default: the
    #                          # paper's robot
    # free = ["theta3", "dtheta1", "dtheta2"]   # gait variables solved for, studies
    #                          # without a requested speed or hop height only (default below)
    # tolerance = 1e-10        # eq. 11 residual (default: the configuration's)
    # closed_loop = false      # also the hop-to-hop feedback's closed-loop multipliers
    #                          # (about 2 s more per point; off: NaN columns)

    [parameters]               # grid, oat: a list of values, or {from, to, steps}
    "torso.mass" = [0.4, 0.5, 0.6]
    "slip.stiffness_per_mass" = {from = 2500.0, to = 3500.0, steps = 5}
    # lhs: {min, max} for each

    [fixed]                    # constants for every point (optional)
    "thigh.length" = 0.11

Parameter names (:func:`parameter_units`): ``LINK.mass`` (kg), ``LINK.length`` (m),
``LINK.com_distance`` (m), ``LINK.inertia`` (kg m^2) for each link of the base configuration
(``shank``, ``thigh``, ``torso``), ``slip.stiffness_per_mass`` (N/(kg m)), ``gait.speed``
(m/s, forward), ``gait.hop_height`` (m, rise of the CoM in flight above its takeoff height)
and ``gait.flight_time`` (s).  A bare dotted key (``torso.mass = [...]``) is the same as the
quoted one.

A point with a speed or a hop height (its own, from ``[fixed]``, or the base configuration's
``[gait] speed`` / ``hop_height``) is a *gait on request*
(:func:`slipgait.analysis.gaits.solve_gait`: every gait variable free, the gentlest gait by the
configuration's ``[gait] criterion``); ``free`` and ``gait.flight_time`` belong to the other
points only (the periodic gait of a square system, :mod:`slipgait.design.solve`), and a study
that names them together with a requested gait is refused.

One at a time (``design = "oat"``): the base point (every varied parameter at the base
configuration's value: the link's, the SLIP's, the ``[gait]`` speed or hop height, the flight
time) and, for each parameter in turn, its listed values with the others at the base point; a
parameter without a base value (a speed when the configuration requests none) is refused.  The
base point is listed once (first) even when the values include it.

Points and ids
--------------
Points are numbered in the order of the design (the grid's last parameter varies fastest; a
hypercube's rows as sampled); a point's id is the first 16 hex digits of the SHA-256 of its
parameter values (all of them, fixed ones included, as exact hexadecimal floats): the same
point has the same id in every study and on every machine.  Two points with the same values
are refused.

Chunks
------
A task is a chunk of ``chunk_size`` neighbouring points, solved in order by one worker, each
seeded from the points already solved in its chunk (continuation, :mod:`slipgait.design.solve`).
So that the result of a point depends on the study alone, and not on which worker ran what
first, the chunks are fixed by the study: recursive bisection of the points (normalized to
[0, 1] by each parameter's range) along the widest coordinate into groups of exactly
``chunk_size`` (the last one smaller), and within a chunk a greedy nearest-neighbour order
starting from the point nearest the reference gait's parameters (for ``oat``, the base
point).  The chunk size is therefore part of the study (its
fingerprint): a serial run, local worker processes and a remote cluster give the same table.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from slipgait.analysis.periodic import GAIT_VARIABLES
from slipgait.errors import ConfigError
from slipgait.io.config import (
    Config,
    config_from_dict,
    config_to_toml,
    default_config,
    load_config,
    parse_toml,
    read_input_text,
)

__all__ = [
    "DESIGNS",
    "DEFAULT_CHUNK_SIZE",
    "MAX_POINTS",
    "Axis",
    "Study",
    "load_study",
    "study_from_dict",
    "parameter_units",
    "base_value",
    "point_id",
    "partition",
]

DESIGNS = ("grid", "lhs", "oat")
DEFAULT_CHUNK_SIZE = 8
"""Points per task.  A gait on request costs about 0.1-0.3 s here seeded from a neighbour
(2-core machine, README "Design studies"), a task's round trip through dask 2.5-4.2 ms and the
client's write of its Parquet file 2.3-3.0 ms (``benchmarks/bench_design.py``), so a chunk of 8
keeps both well under 1 % of the task while a study of a few hundred points still makes enough
tasks for a few dozen workers."""
MAX_POINTS = 100_000
"""Largest study accepted: at 0.1-0.3 s a point, 100,000 points are 3-8 hours on 100 workers;
the plan (every point, its chunk, in memory) takes 2 s to partition here, and a million-point
study spent more than a minute planning before its first point (benchmarks/adversarial.py)."""

LINK_FIELDS = {"mass": "kg", "length": "m", "com_distance": "m", "inertia": "kg m^2"}
GAIT_PARAMETERS = {
    "slip.stiffness_per_mass": "N/(kg m)",
    "gait.speed": "m/s",
    "gait.hop_height": "m",
    "gait.flight_time": "s",
}
_STUDY_KEYS = {
    "design",
    "samples",
    "seed",
    "chunk_size",
    "config",
    "free",
    "tolerance",
    "closed_loop",
}
REQUEST_PARAMETERS = ("gait.speed", "gait.hop_height")
"""Parameters that make a point a gait on request (module docstring)."""
_TOP_KEYS = {"study", "parameters", "fixed", "base"}
_GRID_KEYS = {"from", "to", "steps"}
_LHS_KEYS = {"min", "max"}


def parameter_units(config: Config) -> dict[str, str]:
    """Every parameter a study may name for ``config``'s robot, with its unit."""
    out = {
        f"{link.name}.{key}": unit
        for link in config.problem.chain.links
        for key, unit in LINK_FIELDS.items()
    }
    out.update(GAIT_PARAMETERS)
    return out


def base_value(config: Config, name: str) -> float | None:
    """The base configuration's value of parameter ``name`` (None where it has none: a speed
    or hop height it does not request, a ballistic flight time)."""
    problem = config.problem
    head, key = name.rsplit(".", 1)
    links = {lk.name: lk for lk in problem.chain.links}
    if head in links:
        return float(getattr(links[head], key))
    value = {
        "slip.stiffness_per_mass": problem.stiffness_per_mass,
        "gait.speed": config.request.speed,
        "gait.hop_height": config.request.hop_height,
        "gait.flight_time": problem.flight_time,
    }[name]
    return None if value is None else float(value)


def _check_value(where: str, name: str, value: float) -> None:
    """Domain of one value (combinations, e.g. a CoM beyond its link, fail per point)."""
    field_ = name.rsplit(".", 1)[1]
    if field_ in ("mass", "length", "stiffness_per_mass", "hop_height", "flight_time"):
        if not value > 0:
            raise ConfigError(where, f"{name} must be positive, got {value!r}")
    elif field_ in ("com_distance", "inertia") and not value >= 0:
        raise ConfigError(where, f"{name} must be >= 0, got {value!r}")


def _number(where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(where, f"expected a number, got {type(value).__name__} {value!r}")
    try:
        value = float(value)
    except OverflowError:  # an integer of hundreds of digits
        raise ConfigError(where, "number too large for a float") from None
    if not math.isfinite(value):
        raise ConfigError(where, f"must be finite, got {value}")
    return value


def _integer(where: str, value: Any, low: int, high: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(where, f"expected a whole number, got {value!r}")
    if value < low:
        raise ConfigError(where, f"must be at least {low}, got {value}")
    if high is not None and value > high:
        shown = value if value < 10**20 else "more than 1e20"
        raise ConfigError(where, f"must be at most {high}, got {shown}")
    return value


@dataclass(frozen=True)
class Axis:
    """One varied parameter: grid ``values``, or a hypercube range ``[low, high]``.

    Attributes
    ----------
    name : str
        A :func:`parameter_units` name.
    values : tuple of float
        Grid values in the given order (empty for a hypercube axis).
    low, high : float
        The range: of the values (grid) or of the samples (hypercube); normalizes distances.
    """

    name: str
    values: tuple[float, ...]
    low: float
    high: float

    def normalize(self, x: np.ndarray) -> np.ndarray:
        """(x - low) / (high - low); 0 for an axis of one value."""
        span = self.high - self.low
        return (x - self.low) / span if span > 0 else np.zeros_like(x)


def _flatten(where: str, table: Mapping, range_keys: set[str]) -> dict[str, Any]:
    """Dotted names: ``{"torso": {"mass": v}}`` (bare dotted keys) -> ``{"torso.mass": v}``; a
    table whose keys are range keys (from/to/steps, min/max) is a value, not a level."""
    out: dict[str, Any] = {}
    for key, value in table.items():
        name = f"{where}.{key}" if where else key
        if isinstance(value, Mapping) and not (value and set(value) <= range_keys):
            if not value:
                raise ConfigError(name, "empty table")
            out.update(_flatten(name, value, range_keys))
        else:
            out[name] = value
    return out


def _grid_values(where: str, value: Any) -> tuple[float, ...]:
    if isinstance(value, list):
        if not value:
            raise ConfigError(where, "empty list of values")
        vals = tuple(_number(f"{where}[{i}]", v) for i, v in enumerate(value))
    elif isinstance(value, Mapping):
        if set(value) != _GRID_KEYS:
            raise ConfigError(
                where, f"a grid range needs exactly from, to and steps, got {sorted(value)}"
            )
        lo, hi = _number(f"{where}.from", value["from"]), _number(f"{where}.to", value["to"])
        steps = _integer(f"{where}.steps", value["steps"], 1, MAX_POINTS)  # before linspace
        vals = tuple(float(v) for v in np.linspace(lo, hi, steps))
    else:
        raise ConfigError(
            where,
            f"expected a list of values or {{from, to, steps}}, got {value!r} "
            "(a constant belongs in [fixed])",
        )
    if len(set(vals)) != len(vals):
        raise ConfigError(where, "lists a value twice (two points would be the same)")
    return vals


def _lhs_range(where: str, value: Any) -> tuple[float, float]:
    if not isinstance(value, Mapping) or set(value) != _LHS_KEYS:
        raise ConfigError(where, f"a Latin hypercube parameter needs {{min, max}}, got {value!r}")
    lo, hi = _number(f"{where}.min", value["min"]), _number(f"{where}.max", value["max"])
    if not lo < hi:
        raise ConfigError(where, f"needs min < max, got {lo} and {hi}")
    return lo, hi


@dataclass(frozen=True)
class Study:
    """A validated design study (module docstring).

    Attributes
    ----------
    design : {"grid", "lhs", "oat"}
    axes : tuple of Axis
        The varied parameters, in the file's order.
    fixed : tuple of (name, value)
        Constants applied to every point.
    samples, seed : int or None
        Hypercube size and random seed.
    chunk_size : int
    free : tuple of str or None
        Gait variables solved for where a point requests no gait; None:
        :func:`slipgait.design.solve.default_free`.
    tolerance : float
        Required eq. 11 residual.
    config : Config
        The base configuration (robot, gains, options, touchdown guess, the ``[gait]``
        request's criterion, clearance, friction and torque limit, the ``[control]`` feedback).
    source : str
        The study file's text (copied into the study directory).
    closed_loop : bool
        Also design the hop-to-hop feedback at every solved gait (closed-loop multipliers).
    center : tuple of float or None
        ``oat``: the base point (each varied parameter's base value).
    """

    design: str
    axes: tuple[Axis, ...]
    fixed: tuple[tuple[str, float], ...]
    samples: int | None
    seed: int | None
    chunk_size: int
    free: tuple[str, ...] | None
    tolerance: float
    config: Config = field(repr=False)
    source: str = field(default="", repr=False, compare=False)
    closed_loop: bool = False
    center: tuple[float, ...] | None = None

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Varied names, then fixed ones: the parameter columns of the results."""
        return tuple(a.name for a in self.axes) + tuple(n for n, _ in self.fixed)

    @property
    def n_points(self) -> int:
        if self.design == "lhs":
            return int(self.samples)
        if self.design == "oat":
            return 1 + sum(
                sum(v != c for v in a.values) for a, c in zip(self.axes, self.center, strict=True)
            )
        return math.prod(len(a.values) for a in self.axes)

    @property
    def requests_gaits(self) -> bool:
        """Whether the points are gaits on request (a speed or hop height, module docstring)."""
        names = self.parameter_names
        return any(n in names for n in REQUEST_PARAMETERS) or (
            self.config.request.speed is not None or self.config.request.hop_height is not None
        )

    def values(self) -> np.ndarray:
        """The varied parameters of every point, shape (n_points, n_axes), in point order."""
        d = len(self.axes)
        if self.design == "oat":
            center = np.array(self.center, dtype=float)
            rows = [center]
            for j, axis in enumerate(self.axes):
                for v in axis.values:
                    if v != center[j]:
                        row = center.copy()
                        row[j] = v
                        rows.append(row)
            return np.array(rows, dtype=float).reshape(len(rows), d)
        if self.design == "grid":
            rows = list(itertools.product(*(a.values for a in self.axes)))
            return np.array(rows, dtype=float).reshape(len(rows), d)
        from scipy.stats import qmc

        unit = qmc.LatinHypercube(d, rng=np.random.default_rng(self.seed)).random(self.samples)
        lo = np.array([a.low for a in self.axes])
        hi = np.array([a.high for a in self.axes])
        return lo + unit * (hi - lo)

    def normalized(self, values: np.ndarray) -> np.ndarray:
        """Each column mapped to [0, 1] by its axis range (distances between points)."""
        values = np.asarray(values, dtype=float).reshape(-1, len(self.axes))
        cols = [a.normalize(values[:, j]) for j, a in enumerate(self.axes)]
        return np.column_stack(cols) if cols else np.zeros((values.shape[0], 0))

    def canonical(self) -> dict:
        """The study as plain data: what the fingerprint covers (with the configuration)."""
        return {
            "design": self.design,
            "axes": [
                {
                    "name": a.name,
                    "values": [float.hex(v) for v in a.values],
                    "range": [float.hex(a.low), float.hex(a.high)],
                }
                for a in self.axes
            ],
            "fixed": [[n, float.hex(v)] for n, v in self.fixed],
            "samples": self.samples,
            "seed": self.seed,
            "chunk_size": self.chunk_size,
            "free": None if self.free is None else list(self.free),
            "tolerance": float.hex(self.tolerance),
            "closed_loop": self.closed_loop,
            "center": None if self.center is None else [float.hex(v) for v in self.center],
            "config": config_to_toml(self.config),
        }

    def describe(self) -> dict:
        """The study for people (study.json): names, values or ranges, units."""
        units = parameter_units(self.config)
        return {
            "design": self.design,
            "n_points": self.n_points,
            "samples": self.samples,
            "seed": self.seed,
            "chunk_size": self.chunk_size,
            "free": None if self.free is None else list(self.free),
            "tolerance": self.tolerance,
            "closed_loop": self.closed_loop,
            "gaits_on_request": self.requests_gaits,
            "center": None
            if self.center is None
            else {a.name: c for a, c in zip(self.axes, self.center, strict=True)},
            "parameters": {
                a.name: {"unit": units[a.name], "values": list(a.values), "range": [a.low, a.high]}
                for a in self.axes
            },
            "fixed": {n: {"unit": units[n], "value": v} for n, v in self.fixed},
        }


def point_id(parameters: Mapping[str, float]) -> str:
    """16 hex digits of SHA-256 over ``name=value`` (exact hex floats), names sorted."""
    text = ";".join(f"{k}={float.hex(float(parameters[k]))}" for k in sorted(parameters))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def study_from_dict(data: Mapping, base_dir: Path | None = None, source: str = "") -> Study:
    """Validate a parsed study file (module docstring); ConfigError names the field."""
    if not isinstance(data, Mapping):
        raise ConfigError("study", "expected a TOML table at the top level")
    for key in data:
        if key not in _TOP_KEYS:
            raise ConfigError(key, f"unknown table (known: {', '.join(sorted(_TOP_KEYS))})")
    head = data.get("study", {})
    if not isinstance(head, Mapping):
        raise ConfigError("study", "expected a table [study]")
    for key in head:
        if key not in _STUDY_KEYS:
            raise ConfigError(
                f"study.{key}", f"unknown key (known: {', '.join(sorted(_STUDY_KEYS))})"
            )
    design = head.get("design", "grid")
    if design not in DESIGNS:
        raise ConfigError("study.design", f"expected one of {', '.join(DESIGNS)}, got {design!r}")

    config = _base_config(data, head, base_dir)
    units = parameter_units(config)

    samples = seed = None
    if design == "lhs":
        if "samples" not in head:
            raise ConfigError("study.samples", "a Latin hypercube needs a number of samples")
        samples = _integer("study.samples", head["samples"], 1, MAX_POINTS)
        seed = _integer("study.seed", head.get("seed", 0), 0, 2**63 - 1)
    else:
        for key in ("samples", "seed"):
            if key in head:
                raise ConfigError(f"study.{key}", 'only for design = "lhs"')
    chunk_size = _integer(
        "study.chunk_size", head.get("chunk_size", DEFAULT_CHUNK_SIZE), 1, MAX_POINTS
    )

    free = head.get("free")
    if free is not None:
        if not isinstance(free, list) or not free or not all(isinstance(v, str) for v in free):
            raise ConfigError("study.free", f"expected a list of gait variable names, got {free!r}")
        bad = [v for v in free if v not in GAIT_VARIABLES]
        if bad:
            raise ConfigError(
                "study.free", f"unknown gait variables {bad} (known: {', '.join(GAIT_VARIABLES)})"
            )
        free = tuple(free)
    tolerance = _number("study.tolerance", head.get("tolerance", config.gait.tolerance))
    if tolerance <= 0:
        raise ConfigError("study.tolerance", f"must be positive, got {tolerance}")
    closed_loop = head.get("closed_loop", False)
    if not isinstance(closed_loop, bool):
        raise ConfigError("study.closed_loop", f"expected true or false, got {closed_loop!r}")

    raw = data.get("parameters", {})
    if not isinstance(raw, Mapping):
        raise ConfigError("parameters", "expected a table [parameters]")
    range_keys = _LHS_KEYS if design == "lhs" else _GRID_KEYS
    axes = []
    center = []
    for name, value in _flatten("", raw, range_keys).items():
        where = f"parameters.{name}"
        if name not in units:
            raise ConfigError(where, f"unknown parameter (known: {', '.join(units)})")
        if design == "oat":
            vals = _grid_values(where, value)
            for v in vals:
                _check_value(where, name, v)
            c = base_value(config, name)
            if c is None:
                raise ConfigError(
                    where,
                    'design = "oat" varies each parameter around the base configuration\'s '
                    f"value, and {name} has none there (set it in the base configuration)",
                )
            center.append(c)
            axes.append(Axis(name, vals, min(min(vals), c), max(max(vals), c)))
        elif design == "grid":
            vals = _grid_values(where, value)
            for v in vals:
                _check_value(where, name, v)
            axes.append(Axis(name, vals, min(vals), max(vals)))
        else:
            lo, hi = _lhs_range(where, value)
            for v in (lo, hi):
                _check_value(where, name, v)
            axes.append(Axis(name, (), lo, hi))
    if design == "lhs" and not axes:
        raise ConfigError("parameters", "a Latin hypercube needs at least one parameter range")
    if design == "oat" and not axes:
        raise ConfigError("parameters", 'design = "oat" needs at least one parameter')

    raw_fixed = data.get("fixed", {})
    if not isinstance(raw_fixed, Mapping):
        raise ConfigError("fixed", "expected a table [fixed]")
    fixed = []
    for name, value in _flatten("", raw_fixed, set()).items():
        where = f"fixed.{name}"
        if name not in units:
            raise ConfigError(where, f"unknown parameter (known: {', '.join(units)})")
        if any(a.name == name for a in axes):
            raise ConfigError(where, "is also a varied parameter")
        v = _number(where, value)
        _check_value(where, name, v)
        fixed.append((name, v))

    names = [a.name for a in axes] + [n for n, _ in fixed]
    on_request = any(n in names for n in REQUEST_PARAMETERS) or (
        config.request.speed is not None or config.request.hop_height is not None
    )
    if on_request and free is not None:
        raise ConfigError(
            "study.free",
            "only for studies without a requested gait: a gait at a speed or hop height moves "
            "every gait variable (slipgait.analysis.gaits.solve_gait)",
        )
    if on_request and "gait.flight_time" in names:
        where = (
            "parameters.gait.flight_time"
            if any(a.name == "gait.flight_time" for a in axes)
            else "fixed.gait.flight_time"
        )
        raise ConfigError(
            where,
            "a gait at a speed or hop height chooses its flight time (every gait variable is "
            "free); give gait.flight_time only in studies without gait.speed / gait.hop_height",
        )
    if not axes:  # an empty study file, or one with [fixed] only
        raise ConfigError(
            "parameters",
            "a study needs at least one varied parameter ([parameters], e.g. "
            '"torso.mass" = [0.4, 0.5, 0.6]); see `slipgait design sweep --help`',
        )
    study = Study(
        design,
        tuple(axes),
        tuple(fixed),
        samples,
        seed,
        chunk_size,
        free,
        tolerance,
        config,
        source,
        closed_loop=closed_loop,
        center=tuple(center) if design == "oat" else None,
    )
    if study.n_points > MAX_POINTS:
        raise ConfigError(
            "parameters", f"{study.n_points} points: at most {MAX_POINTS} in one study"
        )
    return study


def _base_config(data: Mapping, head: Mapping, base_dir: Path | None) -> Config:
    if "config" in head and "base" in data:
        raise ConfigError("study.config", "give study.config or a [base] table, not both")
    if "base" in data:
        try:
            return config_from_dict(data["base"])
        except ConfigError as exc:
            raise ConfigError(f"base.{exc.field}", exc.reason) from None
    if "config" not in head:
        return default_config()
    path = head["config"]
    if not isinstance(path, str) or not path.strip():
        raise ConfigError("study.config", f"expected a file name, got {path!r}")
    full = Path(path) if base_dir is None else base_dir / path
    try:
        return load_config(full)
    except ConfigError as exc:
        raise ConfigError("study.config", f"{full}: {exc}") from None


def load_study(path: str | Path) -> Study:
    """Read and validate a study file; ConfigError (``--study`` or the field) if it is bad."""
    path = Path(path)
    text = read_input_text(path, "--study")  # a pipe, /dev/zero, a huge file: exit 2
    data = parse_toml(text, "--study", str(path))  # too deep, malformed, ...: exit 2
    return study_from_dict(data, path.parent, text)


def partition(coords: np.ndarray, chunk_size: int, start: np.ndarray) -> list[np.ndarray]:
    """Chunks of neighbouring points, each in its solve order (module docstring, "Chunks").

    Parameters
    ----------
    coords : ndarray, shape (n, d)
        Normalized parameters of the points.
    chunk_size : int
    start : ndarray, shape (d,)
        Normalized parameters of the reference gait: each chunk starts nearest to it.

    Returns
    -------
    list of int arrays
        Point indices of each chunk, in solve order; chunks ordered by their smallest index.
    """
    coords = np.asarray(coords, dtype=float)
    n = coords.shape[0]
    groups: list[np.ndarray] = []

    def bisect(idx: np.ndarray) -> None:
        if idx.size <= chunk_size:
            groups.append(idx)
            return
        sub = coords[idx]
        spread = sub.max(axis=0) - sub.min(axis=0) if sub.shape[1] else np.zeros(0)
        axis = int(np.argmax(spread)) if spread.size else 0
        key = sub[:, axis] if sub.shape[1] else np.zeros(idx.size)
        order = np.lexsort((idx, key))  # by the coordinate, ties by index: deterministic
        chunks = math.ceil(idx.size / chunk_size)
        left = chunk_size * math.ceil(chunks / 2)
        bisect(idx[order[:left]])
        bisect(idx[order[left:]])

    bisect(np.arange(n))
    start = np.asarray(start, dtype=float)
    out = []
    for idx in groups:
        sub = coords[idx]
        # greedy nearest neighbour: first the point nearest the reference, then repeatedly
        # the point nearest to any point already placed (argmin takes the lowest on ties)
        d0 = np.linalg.norm(sub - start, axis=1) if sub.shape[1] else np.zeros(idx.size)
        placed = [int(np.argmin(d0))]
        dist = np.linalg.norm(sub - sub[placed[0]], axis=1) if sub.shape[1] else np.zeros(idx.size)
        dist[placed[0]] = math.inf
        while len(placed) < idx.size:
            k = int(np.argmin(dist))
            placed.append(k)
            if sub.shape[1]:
                dist = np.minimum(dist, np.linalg.norm(sub - sub[k], axis=1))
            dist[placed] = math.inf
        out.append(idx[placed])
    out.sort(key=lambda ix: int(ix.min()))
    return out


def fingerprint(study: Study, solver_id: str) -> str:
    """SHA-256 of the canonical study, its configuration and the point solver's id."""
    text = json.dumps({"study": study.canonical(), "solver": solver_id}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()
