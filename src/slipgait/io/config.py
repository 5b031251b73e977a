"""The TOML configuration of a run, generated from the options the components declare.

``slipgait config --default`` prints :func:`default_config_toml`; ``--config FILE`` reads the
same schema through :func:`load_config`.  Every section is one dataclass whose fields are made
with :func:`slipgait.schema.option` (TOML key, unit, description, check): the reader, the
writer, the unit comments and the validation all come from those declarations, so an option
added to a component is reachable from TOML with nothing else to write.  Sections::

    gravity = ...             RobotOptions            top level
    [[links]] / [links.NAME]  models.chain.Link       the robot (see below)
    [slip]                    SlipOptions
    [controller]              control.sync.SyncGains
    [touchdown]               TouchdownOptions
    [flight]                  FlightOptions
    [simulation]              hybrid.problem.SimulationOptions
    [gait]                    GaitOptions
    [output]                  OutputOptions
    [control]                 analysis.stabilize.ControlOptions (hop-to-hop feedback)
    [slip_toolkit]            slip.options.SlipToolkitOptions (``slipgait slip``)

Every key is optional: missing keys take the default of the paper's case study.  The robot is
the paper's (Table 1) unless ``links`` says otherwise: ``[[links]]`` tables replace the links in
order (a partial table takes the missing fields from the paper's link at that position), and
``[links.torso]`` (or ``--set links.torso.mass=1.0`` on the command line) overrides fields of
one named link of the paper's robot.  Unknown keys, wrong types, non-finite numbers and values
outside their documented bounds raise :class:`~slipgait.errors.ConfigError` naming the field.

The default touchdown state (:meth:`~slipgait.hybrid.problem.TouchdownState.default`) keeps
Table 2's shank and thigh angles and uses the torso angle and rates of a near-periodic hop found
by a least-squares search on the eq. 11 residual with those two angles held: Table 2 as printed
runs into a diverging zero dynamics about 53 ms into the stance (README, "Table 2 as printed").
"""

from __future__ import annotations

import math
import os
import re
import stat
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, ClassVar

import tomlkit

from slipgait.analysis.gaits import GaitRequest
from slipgait.analysis.periodic import DEFAULT_FREE, GAIT_VARIABLES
from slipgait.analysis.stabilize import ControlOptions
from slipgait.control.flight import FlightProfile
from slipgait.control.sync import SyncGains
from slipgait.engines import engine_names
from slipgait.errors import ConfigError
from slipgait.hybrid.problem import HopProblem, SimulationOptions, TouchdownState
from slipgait.models.chain import STANDARD_GRAVITY, Link, PlanarChain
from slipgait.schema import (
    Option,
    all_of,
    integer_within,
    one_of,
    option,
    options_of,
    positive,
    validate,
    within,
)
from slipgait.slip.options import SlipToolkitOptions

__all__ = [
    "Config",
    "OutputOptions",
    "GaitOptions",
    "RobotOptions",
    "SlipOptions",
    "TouchdownOptions",
    "FlightOptions",
    "DEFAULT_TOUCHDOWN",
    "GAIT_VARIABLES",
    "DEFAULT_FREE",
    "default_config",
    "default_config_toml",
    "config_to_toml",
    "load_config",
    "config_from_dict",
    "apply_override",
    "read_input_text",
]

DEFAULT_TOUCHDOWN = TouchdownState.default()
"""Default touchdown state (rad, rad/s): Table 2's shank/thigh angles, a near-periodic rest."""

MAX_CONFIG_BYTES = 1 << 20
"""A configuration file larger than 1 MiB is refused (it is a few kB)."""


# ============================================================================ the sections
@dataclass(frozen=True)
class RobotOptions:
    """Top-level keys of the configuration."""

    SECTION: ClassVar[str] = ""

    gravity: float = option(
        STANDARD_GRAVITY,
        unit="m/s^2",
        doc="gravitational acceleration",
        check=all_of(positive, within(1e-3, 1e3)),
    )

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class SlipOptions:
    """The SLIP template (``[slip]``)."""

    SECTION: ClassVar[str] = "slip"

    stiffness_per_mass: float = option(
        3000.0,
        unit="N/(kg m)",
        doc="k/m of the SLIP spring (Table 1)",
        check=all_of(positive, within(1e-3, 1e7)),
    )
    spring: str = option(
        "linear", unit="-", doc='spring law of the SLIP leg: "linear"', check=one_of("linear")
    )

    def __post_init__(self) -> None:
        validate(self)


def _angles(value) -> str | None:
    if not isinstance(value, list):
        return f"expected a list of numbers (one per link), got {value!r}"
    return None


@dataclass(frozen=True)
class TouchdownOptions:
    """The touchdown state (``[touchdown]``): the solver's starting guess, or the state run as
    given with ``gait.solve = false``."""

    SECTION: ClassVar[str] = "touchdown"

    theta: list = option(
        unit="rad",
        doc="absolute link angles from the vertical, + tilts forward (shank, thigh, torso)",
        kind=list,
        check=_angles,
        default_factory=lambda: list(DEFAULT_TOUCHDOWN.theta),
    )
    dtheta: list = option(
        unit="rad/s",
        doc="link angular rates at touchdown",
        kind=list,
        check=_angles,
        default_factory=lambda: list(DEFAULT_TOUCHDOWN.dtheta),
    )

    def __post_init__(self) -> None:
        validate(self)


def _duration(value) -> str | None:
    if value == "ballistic":
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return f'expected seconds or "ballistic", got {value!r}'
    if not (math.isfinite(value) and 0 < value <= 10.0):
        return f'must be positive (at most 10 s) or "ballistic", got {value!r}'
    return None


@dataclass(frozen=True)
class FlightOptions:
    """The flight plan (``[flight]``)."""

    SECTION: ClassVar[str] = "flight"

    duration: Any = option(
        "ballistic",
        unit="s",
        doc='flight time of the cubics, or "ballistic" (CoM back to its touchdown height)',
        kind=object,
        check=_duration,
    )
    target_theta: list = option(
        unit="rad",
        doc="desired next-touchdown angles; empty = the touchdown state",
        kind=list,
        check=_angles,
        default_factory=list,
    )
    target_dtheta: list = option(
        unit="rad/s",
        doc="desired next-touchdown rates; empty = the touchdown state",
        kind=list,
        check=_angles,
        default_factory=list,
    )

    def __post_init__(self) -> None:
        validate(self)
        if (self.target_theta == []) != (self.target_dtheta == []):
            raise ConfigError(
                "flight.target_theta", "give both target_theta and target_dtheta, or neither"
            )


def _free(value) -> str | None:
    bad = [v for v in value if v not in GAIT_VARIABLES]
    if not isinstance(value, list | tuple) or bad or not value or len(set(value)) != len(value):
        return f"expected distinct names from {', '.join(GAIT_VARIABLES)}, got {list(value)}"
    return None


@dataclass(frozen=True)
class GaitOptions:
    """How ``slipgait hop`` finds and runs the gait (``[gait]``)."""

    SECTION: ClassVar[str] = "gait"

    solve: bool = option(
        True,
        unit="-",
        doc="solve for the periodic gait nearest the touchdown state (false: run it as given)",
    )
    hops: int = option(
        5, unit="-", doc="number of consecutive hops to simulate", check=integer_within(1, 10_000)
    )
    free: tuple[str, ...] = option(
        DEFAULT_FREE,
        unit="-",
        doc="gait variables the solver moves (theta1..3, dtheta1..3, flight_time); rest held",
        kind=list,
        check=_free,
    )
    tolerance: float = option(
        1e-10,
        unit="1",
        doc="required 2-norm of the eq. 11 residual (rad, rad/s, m, m/s mixed)",
        check=all_of(positive, within(1e-15, 1.0)),
    )

    def __post_init__(self) -> None:
        object.__setattr__(self, "free", tuple(self.free))
        validate(self)


@dataclass(frozen=True)
class OutputOptions:
    """What ``slipgait hop`` writes (``[output]``)."""

    SECTION: ClassVar[str] = "output"

    sample_rate_hz: float = option(
        4_000.0,
        unit="Hz",
        doc="trajectory.csv rows per second (2000..100000), plus every event",
        check=within(2000.0, 100_000.0),
    )
    figures: bool = option(True, unit="-", doc="write the PNG figures")
    animation: bool = option(True, unit="-", doc="write figures/hop.gif")
    animation_fps: float = option(
        20.0, unit="1/s", doc="frames per second of the animation", check=within(1.0, 1000.0)
    )

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class Config:
    """A full configuration: the hop problem, the gait options and the output options."""

    problem: HopProblem
    output: OutputOptions = field(default_factory=OutputOptions)
    gait: GaitOptions = field(default_factory=GaitOptions)
    request: GaitRequest = field(default_factory=GaitRequest)
    slip_toolkit: SlipToolkitOptions = field(default_factory=SlipToolkitOptions)
    control: ControlOptions = field(default_factory=ControlOptions)


def default_config() -> Config:
    """The paper's case study (Tables 1-2) with the default touchdown state."""
    return Config(HopProblem(PlanarChain.paper(), touchdown=DEFAULT_TOUCHDOWN))


# ===================================================================== config -> sections
def _sections(cfg: Config) -> list[tuple[str, object]]:
    p = cfg.problem
    return [
        ("slip", SlipOptions(stiffness_per_mass=p.stiffness_per_mass)),
        ("controller", p.gains),
        ("touchdown", TouchdownOptions(list(p.touchdown.theta), list(p.touchdown.dtheta))),
        (
            "flight",
            FlightOptions(
                "ballistic" if p.flight_time is None else p.flight_time,
                [] if p.target is None else list(p.target.theta),
                [] if p.target is None else list(p.target.dtheta),
            ),
            p.profile,
        ),
        ("simulation", p.options),
        ("gait", cfg.gait, cfg.request),
        ("output", cfg.output),
        ("control", cfg.control),
        ("slip_toolkit", cfg.slip_toolkit),
    ]


def _item(value, opt: Option):
    if isinstance(value, tuple):
        value = list(value)
    it = tomlkit.item(value)
    it.comment(opt.comment)
    return it


def _table_of(*objs) -> tomlkit.items.Table:
    t = tomlkit.table()
    for obj in objs:
        for opt in options_of(obj):
            value = getattr(obj, opt.name)
            if value is None:  # TOML has no null: an option not set is a comment
                t.add(tomlkit.comment(f"{opt.key} = ...  # {opt.comment}"))
            else:
                t.add(opt.key, _item(value, opt))
    return t


def default_config_toml() -> str:
    """The default configuration as TOML text, each parameter with its unit in a comment."""
    return config_to_toml(default_config())


def config_to_toml(cfg: Config) -> str:
    """``cfg`` as TOML text in the schema that :func:`load_config` reads, units in comments."""
    p = cfg.problem
    doc = tomlkit.document()
    doc.add(tomlkit.comment("slipgait configuration: the paper's case study (Tables 1-2)."))
    doc.add(tomlkit.comment("SI units and radians throughout; every key is optional."))
    robot = RobotOptions(p.chain.gravity)
    for opt in options_of(robot):
        doc.add(opt.key, _item(getattr(robot, opt.name), opt))
    links = tomlkit.aot()
    for lk in p.chain.links:
        links.append(_table_of(lk))
    doc.add("links", links)
    for name, *objs in _sections(cfg):
        doc.add(name, _table_of(*objs))
    return tomlkit.dumps(doc)


# ===================================================================== reading the sections
_SECTION_TYPES: dict[str, tuple[type, ...]] = {
    "slip": (SlipOptions,),
    "controller": (SyncGains,),
    "touchdown": (TouchdownOptions,),
    "flight": (FlightOptions, FlightProfile),
    "simulation": (SimulationOptions,),
    "gait": (GaitOptions, GaitRequest),
    "output": (OutputOptions,),
    "control": (ControlOptions,),
    "slip_toolkit": (SlipToolkitOptions,),
}
"""Section -> the dataclasses whose options it holds (their keys are distinct)."""


MAX_EXACT_INT = 2**53
"""An integer beyond this is refused where an integer is asked (a float loses its digits)."""


def _too_large(value: int) -> str:
    """The reason for an integer too large to use, without converting it to text (Python
    refuses ``str`` of an integer over 4300 digits)."""
    digits = int(abs(value).bit_length() * 0.30103) + 1
    return f"an integer of about {digits} digits"


def _number(where: str, opt: Option, value: Any) -> Any:
    """An integer where a number (a float, or an option of several types) is asked: a float,
    or a ConfigError when it has no float (an OverflowError otherwise, in every check)."""
    if isinstance(value, bool) or not isinstance(value, int):
        return value
    if opt.kind is float or (opt.kind is object and abs(value) > MAX_EXACT_INT):
        try:
            return float(value)
        except OverflowError:
            raise ConfigError(where, f"number too large: {_too_large(value)}") from None
    return value


def _coerce(where: str, opt: Option, value: Any) -> Any:
    """The TOML value as the option's kind (an integer where a number is asked becomes a float;
    a number too large for a float is an error, not an OverflowError)."""
    value = _number(where, opt, value)
    if opt.kind is float and isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(where, f"must be finite, got {value}")
    if opt.kind is int and isinstance(value, int) and abs(value) > MAX_EXACT_INT:
        raise ConfigError(where, f"integer too large: {_too_large(value)}")
    if opt.kind is list or isinstance(opt.default, (list, tuple)):
        if not isinstance(value, list):
            raise ConfigError(where, f"expected a list, got {type(value).__name__} {value!r}")
        default = list(opt.default or [])
        numbers = bool(default) and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in default
        )
        names = bool(default) and all(isinstance(v, str) for v in default)
        for i, v in enumerate(value):
            if isinstance(v, (list, dict)):
                raise ConfigError(f"{where}[{i}]", f"expected a value, got {type(v).__name__}")
            if isinstance(v, int) and not isinstance(v, bool) and abs(v) > MAX_EXACT_INT:
                raise ConfigError(f"{where}[{i}]", f"integer too large: {_too_large(v)}")
            if numbers and (isinstance(v, bool) or not isinstance(v, (int, float))):
                raise ConfigError(f"{where}[{i}]", f"expected a number, got {v!r}")
            if numbers and not math.isfinite(v):
                raise ConfigError(f"{where}[{i}]", f"must be finite, got {v}")
            if names and not isinstance(v, str):
                raise ConfigError(f"{where}[{i}]", f"expected a name, got {v!r}")
    return value


def _read(cls: type, table: dict, section: str, base=None, known: set[str] | None = None):
    """An instance of the section dataclass ``cls`` from its TOML ``table`` (other fields from
    ``base`` or the defaults); ConfigError names ``section.key``.  ``known``: every key the
    section may hold (those of ``cls`` by default); the others are skipped here."""
    opts = {o.key: o for o in options_of(cls)}
    for key in table:
        if key not in (known or opts):
            where = f"{section}.{key}" if section else key
            names = ", ".join(sorted(known or opts))
            raise ConfigError(where, f"unknown key (known: {names})")
    table = {k: v for k, v in table.items() if k in opts}
    kwargs = {}
    for key, value in table.items():
        where = f"{section}.{key}" if section else key
        kwargs[opts[key].name] = _coerce(where, opts[key], value)
    if base is not None:
        return replace(base, **kwargs)
    return cls(**kwargs)


def _table(data: dict, name: str) -> dict:
    section = data.get(name, {})
    if not isinstance(section, dict):
        raise ConfigError(name, "expected a table")
    return section


def _link(entry: Any, where: str, default: Link | None, name: str) -> Link:
    if not isinstance(entry, dict):
        raise ConfigError(where, "expected a table")
    if default is None:
        missing = [o.key for o in options_of(Link) if o.key not in entry and o.key != "name"]
        if missing:
            raise ConfigError(f"{where}.{missing[0]}", "missing (no paper link to take it from)")
        entry = {"name": name, **entry}
    try:
        return _read(Link, entry, where, base=default)
    except ConfigError as exc:
        if exc.field.startswith(where):
            raise
        raise ConfigError(f"{where}.{exc.field}", exc.reason) from None


LINK_NAME = re.compile(r"[A-Za-z0-9_]{1,64}")
"""A link's name: letters, digits and underscores, at most 64 (it names the link in every
output, and a body of the MJCF model, where a quote, ``<`` or ``-->`` would break the XML)."""


def _check_names(links: tuple[Link, ...], where: list[str]) -> tuple[Link, ...]:
    seen: dict[str, str] = {}
    for lk, at in zip(links, where, strict=True):
        if not LINK_NAME.fullmatch(lk.name):
            raise ConfigError(
                f"{at}.name",
                f"must be 1-64 letters, digits or underscores, got {lk.name[:80]!r}",
            )
        if lk.name in seen:
            raise ConfigError(f"{at}.name", f"{lk.name!r} is also the name of {seen[lk.name]}")
        seen[lk.name] = at
    return links


def _links(raw: Any, paper: PlanarChain) -> tuple[Link, ...]:
    """The robot's links: the paper's, replaced in order by ``[[links]]`` tables (missing fields
    from the paper's link at that position) or overridden by name by ``[links.NAME]``; names
    as :data:`LINK_NAME`, distinct."""
    if raw is None:
        return paper.links
    if isinstance(raw, dict):  # [links.NAME] overrides of the paper's links
        names = [lk.name for lk in paper.links]
        for name in raw:
            if name not in names:
                raise ConfigError(
                    f"links.{name}", f"no link named {name!r} (links: {', '.join(names)})"
                )
        return _check_names(
            tuple(
                _link(raw[lk.name], f"links.{lk.name}", lk, lk.name) if lk.name in raw else lk
                for lk in paper.links
            ),
            [f"links.{lk.name}" for lk in paper.links],
        )
    if not isinstance(raw, list) or not raw:
        raise ConfigError("links", "expected an array of tables [[links]] or [links.NAME] tables")
    out = []
    for i, entry in enumerate(raw):
        default = paper.links[i] if i < paper.n else None
        out.append(_link(entry, f"links[{i}]", default, f"link{i + 1}"))
    return _check_names(tuple(out), [f"links[{i}]" for i in range(len(out))])


def _vector(field_name: str, values: list, n: int) -> tuple[float, ...]:
    if len(values) != n:
        raise ConfigError(field_name, f"expected {n} values (one per link), got {len(values)}")
    for i, v in enumerate(values):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ConfigError(f"{field_name}[{i}]", f"expected a number, got {v!r}")
        if not math.isfinite(v):
            raise ConfigError(f"{field_name}[{i}]", f"must be finite, got {v}")
    return tuple(float(v) for v in values)


def config_from_dict(data: dict) -> Config:
    """Build a validated :class:`Config` from a parsed TOML document."""
    if not isinstance(data, dict):
        raise ConfigError("config", "expected a TOML table at the top level")
    top = {o.key for o in options_of(RobotOptions)}
    known = set(_SECTION_TYPES) | top | {"links"}
    for key in data:
        if key not in known:
            raise ConfigError(key, f"unknown key (known: {', '.join(sorted(known))})")
    robot = _read(RobotOptions, {k: data[k] for k in top if k in data}, "")
    paper = PlanarChain.paper()
    chain = PlanarChain(_links(data.get("links"), paper), robot.gravity)
    n = chain.n
    if n != 3:
        raise ConfigError(
            "links", f"the synchronization controller needs exactly 3 links (got {n})"
        )
    sec = {}
    for name, classes in _SECTION_TYPES.items():
        table = _table(data, name)
        known = {o.key for cls in classes for o in options_of(cls)}
        for cls in classes:
            sec[cls] = _read(cls, table, name, known=known)
    sec = {
        "slip": sec[SlipOptions],
        "controller": sec[SyncGains],
        "touchdown": sec[TouchdownOptions],
        "flight": sec[FlightOptions],
        "profile": sec[FlightProfile],
        "simulation": sec[SimulationOptions],
        "gait": sec[GaitOptions],
        "request": sec[GaitRequest],
        "output": sec[OutputOptions],
        "slip_toolkit": sec[SlipToolkitOptions],
        "control": sec[ControlOptions],
    }
    options = sec["simulation"]
    if options.engine not in engine_names():
        known_engines = ", ".join(f'"{k}"' for k in engine_names())
        raise ConfigError(
            "simulation.engine", f"expected one of {known_engines}, got {options.engine!r}"
        )
    td, fl = sec["touchdown"], sec["flight"]
    touchdown = TouchdownState(
        _vector("touchdown.theta", td.theta, n), _vector("touchdown.dtheta", td.dtheta, n)
    )
    target = None
    if fl.target_theta != []:
        target = TouchdownState(
            _vector("flight.target_theta", fl.target_theta, n),
            _vector("flight.target_dtheta", fl.target_dtheta, n),
        )
    problem = HopProblem(
        chain=chain,
        stiffness_per_mass=sec["slip"].stiffness_per_mass,
        gains=sec["controller"],
        touchdown=touchdown,
        target=target,
        flight_time=None if fl.duration == "ballistic" else float(fl.duration),
        options=options,
        profile=sec["profile"],
    )
    return Config(
        problem, sec["output"], sec["gait"], sec["request"], sec["slip_toolkit"], sec["control"]
    )


# ============================================================================== files
def apply_override(data: dict, assignment: str) -> None:
    """Apply ``KEY=VALUE`` (``--set``) to the parsed TOML ``data`` in place.

    ``KEY`` is a dotted path (``simulation.engine``, ``links.torso.mass``); ``VALUE`` is read as
    a TOML value (``1.0``, ``true``, ``[0.1, 0.2]``, ``"text"``), or taken as a string when it
    is not one.  ``links.NAME.FIELD`` finds the named link in a ``[[links]]`` array too.
    """
    key, sep, text = assignment.partition("=")
    key = key.strip()
    if not sep or not key or any(not part for part in key.split(".")):
        raise ConfigError("--set", f"expected KEY=VALUE with a dotted KEY, got {assignment!r}")
    check_toml_text(key, "--set", f"the key {key[:40]!r}")
    check_toml_text(text, "--set", f"the value of {key[:40]}")
    try:
        value = tomllib.loads(f"v = {text.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = text.strip()
    except RecursionError:
        raise ConfigError("--set", f"{key}: the value nests arrays or tables too deeply") from None
    except ValueError:  # int('9' * 5000): Python's limit on an integer's digits
        raise ConfigError(key, "number too large: more than 4300 digits") from None
    parts = key.split(".")
    node: Any = data
    for i, part in enumerate(parts[:-1]):
        if isinstance(node, list):  # [[links]]: find the entry by name
            match = [e for e in node if isinstance(e, dict) and e.get("name") == part]
            if not match:
                raise ConfigError("--set", f"{'.'.join(parts[: i + 1])}: no entry named {part!r}")
            node = match[0]
            continue
        if not isinstance(node, dict):
            raise ConfigError("--set", f"{'.'.join(parts[:i])} is not a table")
        node = node.setdefault(part, {})
    if not isinstance(node, dict):
        raise ConfigError("--set", f"{'.'.join(parts[:-1])} is not a table")
    node[parts[-1]] = value


def read_config_data(path: str | Path | None, overrides: list[str] | None = None) -> dict:
    """The parsed TOML of ``path`` (empty without a file) with the ``--set`` overrides."""
    data: dict = {}
    if path is not None:
        data = _read_toml(path)
    for item in overrides or []:
        apply_override(data, item)
    return data


def read_input_text(path: str | Path, field: str, max_bytes: int = MAX_CONFIG_BYTES) -> str:
    """The UTF-8 text of the input file ``path`` (a configuration, a gait.json, a study).

    ConfigError naming ``field`` for an empty name, a missing file, a directory, anything but a
    regular file (a pipe or a device such as /dev/zero: reading it may never end, or never stop
    growing), a file over ``max_bytes``, and text that is not UTF-8.
    """
    text_path = os.fspath(path)
    if not text_path.strip():
        raise ConfigError(field, "empty path: name a file")
    if "\0" in text_path:
        raise ConfigError(field, "the path contains a NUL character")
    path = Path(text_path)
    try:
        st = path.stat()
    except FileNotFoundError:
        raise ConfigError(field, f"file not found: {path}") from None
    except OSError as exc:
        raise ConfigError(field, f"cannot read {path}: {exc.strerror}") from None
    if stat.S_ISDIR(st.st_mode):
        raise ConfigError(field, f"{path} is a directory, not a file")
    if not stat.S_ISREG(st.st_mode):  # a pipe or a device: reading it may never end
        raise ConfigError(field, f"{path} is not a regular file")
    if st.st_size > max_bytes:
        raise ConfigError(field, f"{path} is {st.st_size} bytes (at most {max_bytes} bytes)")
    try:
        with open(path, "rb") as fh:
            data = fh.read(max_bytes + 1)  # a file that grows while it is read stops here
    except OSError as exc:
        raise ConfigError(field, f"cannot read {path}: {exc.strerror}") from None
    if len(data) > max_bytes:
        raise ConfigError(field, f"{path} is over {max_bytes} bytes")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError(field, f"{path} is not UTF-8 text") from None


MAX_KEY_DEPTH = 16
"""Most parts of one dotted TOML key (``a.b.c`` has 3).  The schema's deepest key has 3
(``links.torso.mass``; a study's quoted ``"torso.mass"`` is one part): a deeper key is no
configuration, and tomllib's time and memory grow with the square of a key's depth (a 60 kB
key of 30,000 parts takes 3.5 GB)."""
MAX_TOML_KEYS = 20_000
"""Most ``=`` signs in one TOML text (key/value pairs, inline tables included): the full
configuration has about 100 keys, a study file a few per parameter."""

_QUOTED = re.compile(r'"[^"\n]*"|\'[^\'\n]*\'')
"""A quoted key (or string) on one line: one part of a key, whatever dots it holds."""
_DOTTED_KEY = re.compile(
    rf"(?<![A-Za-z0-9_-])[A-Za-z0-9_-]++(?:[ \t]*+\.[ \t]*+[A-Za-z0-9_-]++){{{MAX_KEY_DEPTH},}}"
)
"""A run of more than MAX_KEY_DEPTH key parts joined by dots, once each quoted part is one
letter (a float or a date has one dot).  Each attempt starts at a word's start and never backs
off (possessive repeats): the scan is linear in the text."""


def check_toml_text(text: str, field: str, what: str) -> None:
    """Refuse, before tomllib reads it, a TOML text whose keys are too deep or too many
    (:data:`MAX_KEY_DEPTH`, :data:`MAX_TOML_KEYS`): a linear scan of the text.  ``what``
    names the text in the reason (a file, a --set value)."""
    keys = text.count("=")
    if keys > MAX_TOML_KEYS:
        raise ConfigError(field, f"{what} has {keys} '=' signs (at most {MAX_TOML_KEYS} keys)")
    if "." in text and _DOTTED_KEY.search(_QUOTED.sub("q", text)) is not None:
        raise ConfigError(
            field,
            f"{what} has a dotted key of more than {MAX_KEY_DEPTH} parts: no configuration key "
            "is that deep",
        )


def parse_toml(text: str, field: str, what: str) -> dict:
    """``tomllib.loads(text)`` with every way it can fail as ConfigError naming ``field``:
    too deep or too many keys (:func:`check_toml_text`), malformed TOML, nesting too deep,
    an integer of more than 4300 digits."""
    check_toml_text(text, field, what)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(field, f"malformed TOML in {what}: {exc}") from None
    except RecursionError:
        raise ConfigError(field, f"{what} nests tables or arrays too deeply") from None
    except ValueError as exc:  # int('9' * 5000): Python's limit on an integer's digits
        raise ConfigError(field, f"a number in {what} is too large: {exc}") from None


def _read_toml(path: str | Path) -> dict:
    text = read_input_text(path, "--config")
    return parse_toml(text, "--config", str(Path(path)))


def load_config(path: str | Path | None = None, overrides: list[str] | None = None) -> Config:
    """Read and validate a TOML configuration file (or the defaults, with no file), with
    ``--set KEY=VALUE`` overrides applied on top."""
    return config_from_dict(read_config_data(path, overrides))
