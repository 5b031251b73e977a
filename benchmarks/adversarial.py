"""The adversarial suite of issue 25 ("Hardening, round two"): bad inputs against the CLI.

    .venv/bin/python benchmarks/adversarial.py --jobs 2            # every case, docs/adversarial.json
    .venv/bin/python benchmarks/adversarial.py --quick             # ~40 cases, a few minutes
    .venv/bin/python benchmarks/adversarial.py --family gait_json --out /tmp/adv.json
    .venv/bin/python benchmarks/adversarial.py --list              # the cases, nothing run

Every case is one ``python -m slipgait ...`` invocation, run in a subprocess whose working
directory is a fresh temporary directory (the case's files written there first: a TOML
configuration, a gait.json, a study file, an existing output directory, or a real hop result
edited afterwards), with ``HOME`` a temporary directory, ``MPLBACKEND=Agg``, a 60 s timeout
(the process group is killed at the end) and an address-space cap (``RLIMIT_AS``, 3 GiB per
process, set before ``exec``) so that a runaway allocation cannot take the machine down.  Peak
memory is the larger of the process's own ``ru_maxrss`` (``os.wait4``) and the summed RSS of
its process tree sampled every 0.1 s (dask workers, process pools).

The cases (deterministic: a seeded generator over the schema and the parsers, read
programmatically from ``slipgait.io.config`` and ``slipgait.cli.build_parser``):

``issue``      the inputs named in issue 25, written by hand
``toml``       every option of the configuration schema set to bad values in a TOML file (wrong
               type, NaN, inf, 400-digit integers, empty and control-character strings, negative,
               zero, huge), plus unknown keys, deeply dotted keys, huge arrays, malformed files
``set``        the same through ``--set KEY=VALUE``, plus malformed assignments
``gait_json``  ``--gait FILE`` of hop, validate and compare: lists of strings, wrong lengths,
               5000-digit numbers, nested junk, non-UTF-8 bytes, empty files
``study``      ``design sweep --study FILE``: empty, wrong types, huge grids
``flags``      every option of every command (argparse's own list): out-of-range and
               non-finite numbers, negative seeds, huge counts, junk strings, bad choices
``paths``      bad ``--out``, ``--config``, ``--gait``, ``--study`` and ``report DIR`` paths: /proc/x,
               a file, a 4 kB path, a non-UTF-8 name, /dev/zero, a non-empty foreign directory

Each outcome is classified (:func:`classify`): ``exit 2`` (exactly one stderr line
``slipgait: error: ...``, or argparse's usage and one ``error:`` line), ``exit 3`` (one line
``slipgait: simulation failed: ...``), ``exit 0`` (accepted: plausible only where the case
allows it), or ``FAIL``: a traceback, any other status, more or other stderr lines than that one,
a status the case does not allow (a definitely bad input accepted), a hang over 60 s, a peak
over 1 GiB.  The one line ``slipgait: compiling ...`` (numba's first compile) is ignored.

Writes ``--out`` (default docs/adversarial.json: date, machine, per case its argv, class, exit
status, stderr's first line, peak MB and seconds) and prints the Markdown summary table per
family (the README's errors section) and the failures.  Exit status 1 when a case failed.
"""

# ruff: noqa: E501 - the case tables keep one case per line, however long

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import datetime
import json
import os
import platform
import random
import re
import shutil
import signal
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SRC = ROOT / "src"
if str(SRC) not in sys.path:
    sys.path.insert(0, str(SRC))

TIMEOUT_S = 60.0
MEMORY_LIMIT_MB = 1024.0
ADDRESS_CAP = 3 << 30
"""RLIMIT_AS of every case (bytes): numba/LLVM and the BLAS threads reserve address space, a
normal run stays far below this; a runaway allocation meets MemoryError (a traceback: FAIL)."""

SEED = 25
FAMILIES = ("issue", "toml", "set", "gait_json", "study", "flags", "paths")
ANY = frozenset({0, 2, 3})
BAD = frozenset({2})

# -------------------------------------------------------------------------------- the cases
Step = tuple  # ("write", path, bytes) | ("mkdir", path) | ("run", argv) | ("symlink", target, path)


@dataclasses.dataclass(frozen=True)
class Case:
    """One CLI invocation: ``slipgait *argv`` in a fresh directory prepared by ``setup``."""

    family: str
    name: str
    argv: tuple  # str or bytes items (a non-UTF-8 name)
    expect: frozenset = BAD
    setup: tuple = ()

    def argv_text(self, limit: int = 300) -> list[str]:
        out = []
        for a in self.argv:
            s = os.fsdecode(a) if isinstance(a, bytes) else a
            s = s.encode("utf-8", "backslashreplace").decode("utf-8")
            out.append(s if len(s) <= limit else s[:limit] + f"...({len(s)} chars)")
        return out


def _w(path, text) -> Step:
    return ("write", path, text.encode("utf-8") if isinstance(text, str) else text)


BIG400 = "1" + "0" * 399
BIG5000 = "1" + "0" * 4999
CTRL = "\x01\x1b[2J\x7f<!--<script>alert(1)</script>-->"
CTRL_TOML = '"\\u0001\\u001b[2J\\u007f<!--<script>alert(1)</script>-->"'
LONG_PATH = "/".join(["d" * 100] * 41)  # 4.1 kB of 100-byte components
LONG_NAME = "n" * 4096  # one 4 kB component
NON_UTF8 = b"out-\xff\xfe\xc3"

HOP = ("hop", "--hops", "1", "--no-figures", "--out", "o")
HOP_FAST = ("hop", "--no-solve", "--hops", "1", "--no-figures", "--out", "o")
TINY_STUDY = '[study]\nchunk_size = 1\n[parameters]\n"torso.mass" = [0.5]\n'
SWEEP_BASE = ("design", "sweep", "--study", "s.toml", "--workers", "1", "--no-progress")
SWEEP_TAIL = ("--no-figure", "--out", "o")

BASES: dict[str, tuple[tuple, tuple]] = {
    # command -> (argv that runs cheaply and succeeds, setup)
    "hop": (HOP, ()),
    "gait sweep": (
        ("gait", "sweep", "--parameter", "hop-height", "--from", "0.01", "--to", "0.01",
         "--steps", "1", "--workers", "1", "--out", "o"),
        (),
    ),
    "gait library": (
        ("gait", "library", "--from", "0", "--to", "0", "--workers", "1", "--no-figures",
         "--out", "o"),
        (),
    ),
    "gait optimize": (
        ("gait", "optimize", "--objective", "work", "--max-iterations", "1", "--workers", "1",
         "--out", "o"),
        (),
    ),
    "design sweep": (SWEEP_BASE + SWEEP_TAIL, (_w("s.toml", TINY_STUDY),)),
    "config": (("config", "--check", "c.toml"), (_w("c.toml", "gravity = 9.81\n"),)),
    "slip fixed-point": (("slip", "fixed-point", "--grid", "20", "--json"), ()),
    "slip map": (
        ("slip", "map", "--attack-angles-deg", "60", "62", "2", "--stiffness-range", "5000",
         "6000", "2", "--speed-range", "3", "4", "2", "--workers", "1", "--no-figure",
         "--no-progress", "--out", "o"),
        (),
    ),
    "compare": (("compare", "--repeats", "1", "--no-figures", "--out", "o"), ()),
    "bench": (("bench", "--quick", "--quiet"), ()),
    "export mjcf": (("export", "mjcf", "--out", "m.xml"), ()),
    "validate": (
        ("validate", "--engine", "mujoco", "--hops", "1", "--no-figures", "--no-animation",
         "--out", "o"),
        (),
    ),
    "report": (("report", "r"), (("run", HOP_FAST[:-1] + ("r",)),)),
}  # fmt: skip


def _with(command: str, option: str, values: list, drop_value: bool = True) -> tuple:
    """The base argv of ``command`` with ``option`` set to ``values`` (the base's own
    occurrence of the option, if any, removed)."""
    base, _ = BASES[command]
    argv = list(base)
    if option in argv:
        i = argv.index(option)
        j = i + 1
        while j < len(argv) and not argv[j].startswith("--"):
            j += 1
        del argv[i:j]
    return tuple(argv) + (option, *values)


def _setup(command: str) -> tuple:
    return BASES[command][1]


# ------------------------------------------------------------------------------ the schema
def schema_options() -> list[tuple[str, object, type]]:
    """(TOML section, Option, dataclass) of every option of the configuration; the section is
    ``""`` for the top level and ``links.torso`` for a link's fields."""
    from slipgait.io import config as C
    from slipgait.models.chain import Link
    from slipgait.schema import options_of

    out = []
    for section, classes in [("", (C.RobotOptions,)), *C._SECTION_TYPES.items()]:
        for cls in classes:
            out.extend((section, o, cls) for o in options_of(cls))
    out.extend(("links.torso", o, Link) for o in options_of(Link))
    return out


def _kind(opt) -> str:
    if opt.kind is bool:
        return "bool"
    if opt.kind is int:
        return "int"
    if opt.kind is str:
        return "str"
    if opt.kind is list or isinstance(opt.default, (list, tuple)):
        return "list"
    if opt.key == "engine":
        return "str"
    return "float"  # float, and the optional numbers (kind object): flight.duration, ...


def _array(n: int, item: str = "0.0") -> str:
    return "[" + ", ".join([item] * n) + "]"


# (label, TOML text, definitely bad?) per kind; the others are judged by the option's check
VALUES: dict[str, list[tuple[str, str, bool]]] = {
    "float": [
        ("nan", "nan", True), ("inf", "inf", True), ("-inf", "-inf", True),
        ("string", '"x"', True), ("bool", "true", True), ("int400", BIG400, True),
        ("neg-int400", "-" + "9" * 400, True), ("array", "[1.0, 2.0]", True),
        ("table", "{a = 1}", True), ("empty-string", '""', True),
        ("control-chars", CTRL_TOML, True),
        ("negative", "-1.0", False), ("zero", "0.0", False), ("huge", "1e308", False),
        ("subnormal", "5e-324", False), ("neg-huge", "-1e308", False),
        ("int-2^53+1", "9007199254740993", False),
    ],
    "int": [
        ("float", "1.5", True), ("float-1e9", "1e9", True), ("int400", BIG400, True),
        ("nan", "nan", True), ("string", '"5"', True), ("bool", "true", True),
        ("array", "[1]", True), ("int64", "9223372036854775808", True),
        ("negative", "-1", False), ("zero", "0", False), ("huge", "1000000000", False),
    ],
    "bool": [
        ("int", "1", True), ("string", '"true"', True), ("nan", "nan", True),
        ("array", "[true]", True), ("int400", BIG400, True), ("table", "{}", True),
    ],
    "str": [
        ("number", "1", True), ("bool", "true", True), ("array", '["x"]', True),
        ("empty", '""', True), ("nul", '"\\u0000"', True), ("control-chars", CTRL_TOML, True),
        ("long", '"' + "x" * 100_000 + '"', True), ("bidi", '"fast\\u202e"', True),
        ("table", "{}", True), ("nan", "nan", True),
    ],
    "list": [
        ("scalar", "1.0", True), ("string", '"x"', True), ("nan-element", "[nan, 0.0, 0.0]", True),
        ("inf-element", "[inf, 0.0, 0.0]", True), ("strings", '["a", "b", "c"]', True),
        ("nested", "[[1.0], [2.0], [3.0]]", True), ("tables", "[{a = 1}]", True),
        ("int400-element", f"[{BIG400}, 0, 0]", True), ("bools", "[true, false, true]", True),
        ("huge-array", _array(20_000), False), ("wrong-length", "[0.1, 0.2]", False),
        ("empty", "[]", False), ("long-1000", _array(1000, "0.1"), False),
    ],
}  # fmt: skip


def _expect_range(section: str, opt, cls, text: str) -> frozenset:
    """Exit 2 where the option's declared check (or the section's own validation) rejects the
    value; otherwise any of 0, 2, 3 is plausible (a cross-field check, a failing hop)."""
    import tomllib

    from slipgait.errors import ConfigError

    value = tomllib.loads(f"v = {text}")["v"]
    try:
        if cls.__name__ == "Link":
            reason = opt.check(value) if opt.check is not None else None
            return BAD if reason else ANY
        cls(**{opt.name: value})
    except ConfigError:
        return BAD
    except Exception:  # noqa: BLE001 - a bug of the check: the subprocess shows it
        return BAD
    return ANY


def _toml_doc(section: str, key: str, text: str) -> str:
    if not section:
        return f"{key} = {text}\n"
    return f"[{section}]\n{key} = {text}\n"


TOML_COMMANDS = (
    ("hop", HOP_FAST),
    ("export mjcf", ("export", "mjcf", "--out", "m.xml")),
    ("slip fixed-point", ("slip", "fixed-point", "--grid", "20", "--json")),
    ("config", ("config",)),
)


def _toml_argv(k: int, section: str) -> tuple:
    if section == "slip_toolkit":
        return TOML_COMMANDS[2][1] + ("--config", "c.toml")
    name, base = TOML_COMMANDS[k % len(TOML_COMMANDS)]
    return base + (("--check", "c.toml") if name == "config" else ("--config", "c.toml"))


def _pick(rng: random.Random, pool: list, n: int, offset: int) -> list:
    """``n`` entries of ``pool``: one by rotation (so every entry comes up), the rest random."""
    first = pool[offset % len(pool)]
    rest = rng.sample([p for p in pool if p is not first], min(n - 1, len(pool) - 1))
    return [first, *rest]


def toml_cases(per_option_bad: int = 1, per_option_range: int = 1) -> list[Case]:
    rng = random.Random(SEED)
    cases = []
    for k, (section, opt, cls) in enumerate(schema_options()):
        pool = VALUES[_kind(opt)]
        bad = [v for v in pool if v[2]]
        rng_ = [v for v in pool if not v[2]]
        chosen = _pick(rng, bad, per_option_bad, k)
        if rng_:
            chosen += _pick(rng, rng_, per_option_range, k)
        where = f"{section}.{opt.key}" if section else opt.key
        for j, (label, text, definite) in enumerate(chosen):
            expect = BAD if definite else _expect_range(section, opt, cls, text)
            cases.append(
                Case(
                    "toml",
                    f"toml/{where}={label}",
                    _toml_argv(k + j, section),
                    expect,
                    (_w("c.toml", _toml_doc(section, opt.key, text)),),
                )
            )
    # the structure of the file
    deep_key = ".".join(["a"] * 30_000) + " = 1\n"  # 60 kB, one key 30000 tables deep
    many = "".join(f"a{i}.b.c.d.e.f.g.h = {i}\n" for i in range(2_500))  # 60 kB of dotted keys
    structural = [
        ("empty-file", b"", frozenset({0})),
        ("whitespace", b"  \n\t\n", frozenset({0})),
        ("non-utf8", b"gravity = 9.81 # \xff\xfe\n", BAD),
        ("utf16", "gravity = 9.81\n".encode("utf-16"), BAD),
        ("bom", b"\xef\xbb\xbfgravity = 9.81\n", BAD),
        ("nul-byte", b"gravity = 9.81\x00\n", BAD),
        ("malformed", b"[gait\nspeed = = 1\n", BAD),
        ("unknown-top-key", b"colour = 'red'\n", BAD),
        ("unknown-section-key", b"[gait]\nspeedd = 1.0\n", BAD),
        ("unknown-section", b"[turbo]\nboost = 1\n", BAD),
        ("section-is-int", b"simulation = 3\n", BAD),
        ("section-is-array", b"gait = [1, 2]\n", BAD),
        ("section-array-of-tables", b"[[gait]]\nspeed = 1.0\n", BAD),
        ("deep-dotted-key-60kB", deep_key.encode(), BAD),
        ("many-dotted-keys-60kB", many.encode(), BAD),
        ("dotted-known-60kB", ("gait." + ".".join(["x"] * 30_000) + " = 1\n").encode(), BAD),
        ("nested-arrays-100k", ("gravity = " + "[" * 100_000 + "]" * 100_000 + "\n").encode(), BAD),
        ("nested-inline-tables", ("gait = " + "{a = " * 5_000 + "1" + "}" * 5_000 + "\n").encode(), BAD),
        ("huge-array-900kB", ("gravity = " + _array(180_000) + "\n").encode(), BAD),
        ("over-1MiB", (("# " + "x" * 1000 + "\n") * 1100).encode(), BAD),
        ("links-is-int", b"links = 3\n", BAD),
        ("links-empty-array", b"links = []\n", BAD),
        ("links-unknown-name", b"[links.foot]\nmass = 1.0\n", BAD),
        ("links-four", b"[[links]]\n[[links]]\n[[links]]\n[[links]]\nname='x'\nmass=1.0\nlength=0.1\ncom_distance=0.05\ninertia=1e-3\n", BAD),
        ("links-one", b"[[links]]\nname = 'solo'\n", BAD),
        ("links-array-of-ints", b"links = [1, 2, 3]\n", BAD),
        ("links-duplicate-names", b"[[links]]\nname='a'\n[[links]]\nname='a'\n[[links]]\nname='b'\n", BAD),
        ("link-name-xml", b"[links.torso]\nname = '--><script>'\n", BAD),
        ("link-com-beyond-length", b"[links.torso]\ncom_distance = 5.0\n", BAD),
        ("touchdown-below-ground", b"[touchdown]\ntheta = [3.0, 3.0, 3.0]\n", frozenset({2, 3})),
        ("target-theta-alone", b"[flight]\ntarget_theta = [0.3, -0.5, 0.05]\n", BAD),
        ("duplicate-key", b"gravity = 9.81\ngravity = 9.81\n", BAD),
        ("ten-thousand-keys", "".join(f"k{i} = {i}\n" for i in range(10_000)).encode(), BAD),
        ("long-key", ("k" * 500_000 + " = 1\n").encode(), BAD),
    ]  # fmt: skip
    for k, (label, data, expect) in enumerate(structural):
        argv = _toml_argv(k, "")
        cases.append(Case("toml", f"toml/{label}", argv, expect, (_w("c.toml", data),)))
    return cases


SET_COMMANDS = (
    HOP_FAST,
    ("export", "mjcf", "--out", "m.xml"),
    ("slip", "fixed-point", "--grid", "20", "--json"),
    ("gait", "optimize", "--objective", "work", "--max-iterations", "1", "--workers", "1",
     "--out", "o"),
)  # fmt: skip


def set_cases() -> list[Case]:
    rng = random.Random(SEED + 1)
    cases = []
    for k, (section, opt, cls) in enumerate(schema_options()):
        pool = [v for v in VALUES[_kind(opt)] if v[0] not in ("long", "huge-array")]
        bad = [v for v in pool if v[2]]
        rng_ = [v for v in pool if not v[2]]
        # one value per option: a definitely bad one, or (every other option) a range one
        if rng_ and k % 2:
            chosen = _pick(rng, rng_, 1, k // 2)
        else:
            chosen = _pick(rng, bad, 1, k + 3)
        where = f"{section}.{opt.key}" if section else opt.key
        base = SET_COMMANDS[2] if section == "slip_toolkit" else SET_COMMANDS[k % 3]
        for label, text, definite in chosen:
            expect = BAD if definite else _expect_range(section, opt, cls, text)
            cases.append(
                Case("set", f"set/{where}={label}", base + ("--set", f"{where}={text}"), expect)
            )
    structural = [
        ("no-equals", "gait.speed", BAD),
        ("empty-key", "=1", BAD),
        ("empty-component", "gait..speed=1", BAD),
        ("dot-only", ".=1", BAD),
        ("trailing-dot", "gait.=1", BAD),
        ("unknown-key", "gait.speedd=1", BAD),
        ("unknown-section", "turbo.boost=1", BAD),
        ("scalar-as-table", "gravity.x=1", BAD),
        ("through-a-value", "links.torso.mass.x=1", BAD),
        ("unknown-link", "links.foot.mass=1", BAD),
        ("link-name-markup", "links.torso.name=<!--<script>", BAD),
        ("section-is-value", "simulation=3", BAD),
        ("deep-key-2000", ".".join(["a"] * 2_000) + "=1", BAD),
        ("deep-known-key", "gait." + ".".join(["x"] * 2_000) + "=1", BAD),
        ("nested-array-value", "gravity=" + "[" * 20_000 + "]" * 20_000, BAD),
        ("nested-table-value", "gait.speed=" + "{a=" * 5_000 + "1" + "}" * 5_000, BAD),
        ("huge-array-value", "gravity=" + _array(20_000), BAD),
        ("long-key-100k", "k" * 100_000 + "=1", BAD),
        ("control-char-key", "gait.spe\x01ed=1", BAD),
        ("unicode-key", "gäit.speed=1", BAD),
        ("links-index", "links.0.mass=1", BAD),
        ("value-unterminated", 'simulation.engine="fast', BAD),
        ("value-multiline", "gait.speed=1\n2", BAD),
        ("issue-400-digit-speed", f"gait.speed={BIG400}", BAD),
    ]
    for k, (label, assignment, expect) in enumerate(structural):
        base = SET_COMMANDS[k % 3]
        cases.append(Case("set", f"set/{label}", base + ("--set", assignment), expect))
    return cases


# ------------------------------------------------------------------------------- gait.json
GOOD_GAIT = {
    "touchdown_state": {
        "theta_rad": [0.3141592653589793, -0.5235987755982988, 0.0567973372219484],
        "dtheta_rad_s": [5.656734284821508, -11.690713252627976, 7.906104464899836],
    },
    "flight_time_s": 0.11468381692085289,
    "flight_profile": {"kind": "cubic", "early_offset_rad": [0.0, 0.0], "late_offset_rad": [0.0, 0.0]},
}  # fmt: skip


def _gait_with(path: list, value) -> bytes:
    data = json.loads(json.dumps(GOOD_GAIT))
    node = data
    for p in path[:-1]:
        node = node[p]
    if value is _DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return json.dumps(data).encode()


_DELETE = object()


def _raw_gait_number(path: str, number: str) -> bytes:
    """GOOD_GAIT with one number replaced by the literal text ``number`` (a 5000-digit integer,
    NaN, 1e999: JSON text that json.dumps would not write)."""
    marker = "__NUMBER__"
    data = json.loads(json.dumps(GOOD_GAIT))
    if path == "flight_time_s":
        data["flight_time_s"] = marker
    else:
        data["touchdown_state"][path][0] = marker
    return json.dumps(data).replace(f'"{marker}"', number).encode()


def gait_json_cases() -> list[Case]:
    td = ["touchdown_state"]
    variants = [
        ("empty", b"", BAD),
        ("whitespace", b"\n \n", BAD),
        ("list-of-strings", b'["theta1", "theta2", "theta3"]', BAD),
        ("list", b"[]", BAD),
        ("null", b"null", BAD),
        ("string", b'"gait"', BAD),
        ("number", b"3", BAD),
        ("empty-object", b"{}", BAD),
        ("non-utf8", b'{"touchdown_state": "\xff\xfe"}', BAD),
        ("utf16", json.dumps(GOOD_GAIT).encode("utf-16"), BAD),
        ("truncated", json.dumps(GOOD_GAIT).encode()[:40], BAD),
        ("trailing-junk", json.dumps(GOOD_GAIT).encode() + b" ]]", BAD),
        ("nested-100k", b"[" * 100_000 + b"]" * 100_000, BAD),
        ("nested-objects", b'{"a":' * 20_000 + b"1" + b"}" * 20_000, BAD),
        ("int5000-flight-time", _raw_gait_number("flight_time_s", BIG5000), BAD),
        ("int5000-theta", _raw_gait_number("theta_rad", BIG5000), BAD),
        ("float5000-theta", _raw_gait_number("theta_rad", BIG5000 + ".5"), BAD),
        ("nan-theta", _raw_gait_number("theta_rad", "NaN"), BAD),
        ("infinity-rate", _raw_gait_number("dtheta_rad_s", "Infinity"), BAD),
        ("1e999-flight-time", _raw_gait_number("flight_time_s", "1e999"), BAD),
        ("theta-strings", _gait_with(td + ["theta_rad"], ["a", "b", "c"]), BAD),
        ("theta-short", _gait_with(td + ["theta_rad"], [0.3, -0.5]), BAD),
        ("theta-long", _gait_with(td + ["theta_rad"], [0.1] * 10_000), BAD),
        ("theta-nested", _gait_with(td + ["theta_rad"], [[0.3], [-0.5], [0.05]]), BAD),
        ("theta-bools", _gait_with(td + ["theta_rad"], [True, False, True]), BAD),
        ("theta-object", _gait_with(td + ["theta_rad"], {"a": 1}), BAD),
        ("touchdown-list", _gait_with(td, [1, 2, 3]), BAD),
        ("touchdown-missing", _gait_with(td, _DELETE), BAD),
        ("rates-missing", _gait_with(td + ["dtheta_rad_s"], _DELETE), BAD),
        ("flight-time-string", _gait_with(["flight_time_s"], "0.1"), BAD),
        ("flight-time-negative", _gait_with(["flight_time_s"], -0.1), BAD),
        ("flight-time-zero", _gait_with(["flight_time_s"], 0), BAD),
        ("flight-time-bool", _gait_with(["flight_time_s"], True), BAD),
        ("flight-time-missing", _gait_with(["flight_time_s"], _DELETE), BAD),
        ("flight-time-huge", _gait_with(["flight_time_s"], 1e300), frozenset({2, 3})),
        ("profile-string", _gait_with(["flight_profile"], "cubic"), BAD),
        ("profile-kind-garbage", _gait_with(["flight_profile", "kind"], "<!--<script>"), BAD),
        ("profile-kind-number", _gait_with(["flight_profile", "kind"], 7), BAD),
        ("profile-offsets-missing", _gait_with(["flight_profile", "late_offset_rad"], _DELETE), BAD),
        ("profile-offsets-strings", _gait_with(["flight_profile", "early_offset_rad"], ["a", "b"]), BAD),
        ("profile-offsets-scalar", _gait_with(["flight_profile", "early_offset_rad"], 1.0), BAD),
        ("profile-offsets-long", _gait_with(["flight_profile", "early_offset_rad"], [0.0] * 1000), BAD),
        ("body-below-ground", _gait_with(td + ["theta_rad"], [3.0, 3.0, 3.0]), frozenset({2, 3})),
        ("huge-rates", _gait_with(td + ["dtheta_rad_s"], [1e300, -1e300, 1e300]), frozenset({2, 3})),
        ("over-1MiB", json.dumps({**GOOD_GAIT, "pad": "x" * 1_100_000}).encode(), BAD),
        ("valid", json.dumps(GOOD_GAIT).encode(), frozenset({0, 3})),
    ]  # fmt: skip
    commands = [
        HOP,
        ("validate", "--engine", "mujoco", "--hops", "1", "--no-figures", "--no-animation", "--out", "o"),
        ("compare", "--repeats", "1", "--no-figures", "--out", "o"),
    ]  # fmt: skip
    cases = []
    for k, (label, data, expect) in enumerate(variants):
        base = commands[0] if k % 4 else commands[(k // 4) % 3]
        if label == "valid":
            base = commands[0]
        cmd = "hop" if base[0] == "hop" else base[0]
        cases.append(
            Case(
                "gait_json",
                f"gait_json/{cmd}/{label}",
                base + ("--gait", "g.json"),
                expect,
                (_w("g.json", data),),
            )
        )
    return cases


# ------------------------------------------------------------------------------ study files
def study_cases() -> list[Case]:
    P = '[parameters]\n"torso.mass" = [0.5]\n'

    def grid(n: int, k: int) -> str:  # k parameters of n values each: n**k points
        names = ["torso.mass", "thigh.mass", "shank.mass", "torso.length"][:k]
        return "[parameters]\n" + "".join(
            f'"{p}" = {{from = 0.4, to = 0.6, steps = {n}}}\n' for p in names
        )

    variants = [
        ("empty", "", BAD),
        ("whitespace", "\n\n  \n", BAD),
        ("study-only", "[study]\n", BAD),
        ("non-utf8", b'[study]\ndesign = "\xff"\n', BAD),
        ("malformed", "[study\n", BAD),
        ("study-is-int", "study = 3\n" + P, BAD),
        ("parameters-is-int", "parameters = 3\n", BAD),
        ("parameters-is-array", "parameters = [1, 2]\n", BAD),
        ("unknown-top-key", "[studdy]\n" + P, BAD),
        ("design-number", "[study]\ndesign = 1\n" + P, BAD),
        ("design-garbage", "[study]\ndesign = '<!--<script>'\n" + P, BAD),
        ("samples-negative", "[study]\ndesign = 'lhs'\nsamples = -1\n[parameters]\n'torso.mass' = {min = 0.4, max = 0.6}\n", BAD),
        ("samples-int400", f"[study]\ndesign = 'lhs'\nsamples = {BIG400}\n[parameters]\n'torso.mass' = {{min = 0.4, max = 0.6}}\n", BAD),
        ("samples-float", "[study]\ndesign = 'lhs'\nsamples = 1e9\n[parameters]\n'torso.mass' = {min = 0.4, max = 0.6}\n", BAD),
        ("samples-1e8", "[study]\ndesign = 'lhs'\nsamples = 100000000\n[parameters]\n'torso.mass' = {min = 0.4, max = 0.6}\n", BAD),
        ("samples-1e7", "[study]\ndesign = 'lhs'\nsamples = 10000000\n[parameters]\n'torso.mass' = {min = 0.4, max = 0.6}\n", BAD),
        ("lhs-min-nan", "[study]\ndesign = 'lhs'\nsamples = 4\n[parameters]\n'torso.mass' = {min = nan, max = 0.6}\n", BAD),
        ("chunk-size-zero", "[study]\nchunk_size = 0\n" + P, BAD),
        ("chunk-size-int400", f"[study]\nchunk_size = {BIG400}\n" + P, frozenset({0, 2})),
        ("chunk-size-string", "[study]\nchunk_size = '8'\n" + P, BAD),
        ("seed-negative", "[study]\ndesign = 'lhs'\nseed = -1\nsamples = 2\n[parameters]\n'torso.mass' = {min = 0.4, max = 0.6}\n", BAD),
        ("seed-int400", f"[study]\ndesign = 'lhs'\nseed = {BIG400}\nsamples = 2\n[parameters]\n'torso.mass' = {{min = 0.4, max = 0.6}}\n", frozenset({0, 2})),
        ("config-number", "[study]\nconfig = 1\n" + P, BAD),
        ("config-empty", "[study]\nconfig = ''\n" + P, BAD),
        ("config-dev-zero", "[study]\nconfig = '/dev/zero'\n" + P, BAD),
        ("config-proc", "[study]\nconfig = '/proc/x'\n" + P, BAD),
        ("config-itself", "[study]\nconfig = 's.toml'\n" + P, BAD),
        ("config-directory", "[study]\nconfig = '.'\n" + P, BAD),
        ("config-nul", "[study]\nconfig = 'a\\u0000b'\n" + P, BAD),
        ("closed-loop-string", "[study]\nclosed_loop = 'yes'\n" + P, BAD),
        ("free-string", "[study]\nfree = 'theta3'\n" + P, BAD),
        ("free-numbers", "[study]\nfree = [1, 2]\n" + P, BAD),
        ("tolerance-nan", "[study]\ntolerance = nan\n" + P, BAD),
        ("tolerance-negative", "[study]\ntolerance = -1.0\n" + P, BAD),
        ("param-string", "[parameters]\n'torso.mass' = 'heavy'\n", BAD),
        ("param-nan", "[parameters]\n'torso.mass' = [nan, 0.5]\n", BAD),
        ("param-inf", "[parameters]\n'torso.mass' = [inf]\n", BAD),
        ("param-int400", f"[parameters]\n'torso.mass' = [{BIG400}]\n", BAD),
        ("param-nested", "[parameters]\n'torso.mass' = [[0.5]]\n", BAD),
        ("param-unknown", "[parameters]\n'foot.mass' = [0.5]\n", BAD),
        ("param-markup", "[parameters]\n'<!--<script>' = [0.5]\n", BAD),
        ("param-huge-list", "[parameters]\n'torso.mass' = " + "[" + ", ".join(f"{0.4 + i * 1e-6:.7f}" for i in range(100_000)) + "]\n", BAD),
        ("range-steps-int400", f"[parameters]\n'torso.mass' = {{from = 0.4, to = 0.6, steps = {BIG400}}}\n", BAD),
        ("range-steps-1e9", "[parameters]\n'torso.mass' = {from = 0.4, to = 0.6, steps = 1000000000}\n", BAD),
        ("range-steps-float", "[parameters]\n'torso.mass' = {from = 0.4, to = 0.6, steps = 2.5}\n", BAD),
        ("range-from-nan", "[parameters]\n'torso.mass' = {from = nan, to = 0.6, steps = 3}\n", BAD),
        ("grid-1e8-points", grid(100, 4), BAD),
        ("grid-8e6-points", grid(200, 3), BAD),
        ("grid-1e6-points", grid(1000, 2), BAD),
        ("fixed-string", P + "[fixed]\n'gait.speed' = 'fast'\n", BAD),
        ("fixed-unknown", P + "[fixed]\n'gait.turbo' = 1.0\n", BAD),
        ("fixed-int400", P + f"[fixed]\n'gait.speed' = {BIG400}\n", BAD),
        ("base-junk", P + "[base]\ncolour = 'red'\n", BAD),
        ("base-and-config", "[study]\nconfig = 'c.toml'\n" + P + "[base]\ngravity = 9.81\n", BAD),
        ("base-nan", P + "[base]\ngravity = nan\n", BAD),
        ("deep-nesting", "x = " + "[" * 50_000 + "]" * 50_000 + "\n", BAD),
    ]  # fmt: skip
    cases = []
    for label, text, expect in variants:
        setup = [_w("s.toml", text)]
        if "c.toml" in (text if isinstance(text, str) else ""):
            setup.append(_w("c.toml", "gravity = 9.81\n"))
        cases.append(Case("study", f"study/{label}", SWEEP_BASE + SWEEP_TAIL, expect, tuple(setup)))
    return cases


# -------------------------------------------------------------------------- command flags
PATH_OPTIONS = {
    "--out",
    "--config",
    "--gait",
    "--study",
    "--tls-ca-file",
    "--tls-cert",
    "--tls-key",
}
COUNTS = {"--hops", "--steps", "--grid", "--repeats", "--workers", "--max-iterations", "--delay"}
SEEDS = {"--seed"}

INT_VALUES = [
    ("negative", "-1", None), ("zero", "0", None), ("million", "1000000", None),
    ("int400", BIG400, BAD), ("2^63", "9223372036854775808", None), ("x", "x", BAD),
    ("float", "1.5", BAD), ("empty", "", BAD), ("neg-huge", "-" + BIG400, BAD),
]  # fmt: skip
FLOAT_VALUES = [
    ("nan", "nan", BAD), ("inf", "inf", BAD), ("-inf", "-inf", BAD), ("1e999", "1e999", BAD),
    ("x", "x", BAD), ("empty", "", BAD), ("negative", "-1", None), ("zero", "0", None),
    ("huge", "1e308", None), ("tiny", "1e-300", None), ("neg-huge", "-1e308", None),
    ("int400", BIG400, None),
]  # fmt: skip
STR_VALUES = [
    ("empty", "", BAD), ("x", "x", BAD), ("nan", "nan", BAD), ("colons", ":::", BAD),
    ("control-chars", CTRL, BAD), ("digits400", "9" * 400, BAD), ("commas", ",,,", BAD),
    ("nan-item", "1:nan", BAD), ("huge-item", f"1:{BIG400}", BAD),
]  # fmt: skip
SPECIFIC = {
    # option -> extra (label, values, expect): the inputs of the issue and their neighbours
    "--speed-schedule": [
        ("200k-hops", ["0.2:100000,1.0:100000"], BAD), ("empty", [""], BAD),
        ("nan-speed", ["nan:10"], BAD), ("zero-hops", ["0.2:0"], BAD),
        ("negative-hops", ["0.2:-5"], BAD), ("int400-hops", [f"0.2:{BIG400}"], BAD),
        ("10k-segments", [",".join(["0.2:1"] * 10_000)], BAD),
    ],
    "--perturb": [("unknown-name", ["theta9=0.1"], BAD), ("nan", ["theta1=nan"], BAD),
                  ("huge", ["theta1=1e308"], frozenset({2, 3}))],
    "--push": [("nan", ["0:nan,0"], BAD), ("hop-int400", [f"{BIG400}:0.1,0"], BAD),
               ("negative-hop", ["-1:0.1,0"], BAD)],
    "--ground-step": [("inf", ["0:inf"], BAD), ("huge", ["0:1e308"], frozenset({2, 3}))],
    "--noise": [("nan", ["nan", "0"], BAD), ("negative", ["-1", "0"], BAD),
                ("huge", ["1e308", "1e308"], frozenset({2, 3}))],
    "--scheduler": [("garbage-scheme", ["garbage://x"], BAD), ("empty", [""], BAD),
                    ("unreachable", ["tcp://127.0.0.1:1"], BAD)],
    "--free": [("unknown", ["theta9"], BAD), ("duplicate", ["theta3,theta3"], BAD),
               ("empty-item", ["theta3,,dtheta1"], BAD)],
    "--sensor-noise": [("negative", ["-1,0"], BAD), ("nan", ["nan,nan"], BAD)],
    "--sync-gains": [("nan", ["nan,1"], BAD), ("negative", ["-1,-1"], BAD)],
    "--flight-gains": [("nan", ["nan,1"], BAD), ("negative", ["-1,-1"], BAD)],
    "--speeds": [("nan", ["nan"], BAD), ("10k", [",".join(["0.5"] * 10_000)], BAD),
                 ("empty-items", [",,"], BAD)],
    "--attack-angles-deg": [("count-1e9", ["60", "80", "1000000000"], BAD),
                            ("count-zero", ["60", "80", "0"], BAD),
                            ("count-fraction", ["60", "80", "2.5"], BAD),
                            ("nan", ["nan", "80", "3"], BAD)],
    "--stiffness-range": [("count-1e9", ["5000", "6000", "1000000000"], BAD),
                          ("inverted", ["6000", "5000", "2"], frozenset({0, 2}))],
    "--speed-range": [("count-1e6", ["3", "4", "1000000"], BAD),
                      ("negative", ["-3", "-4", "2"], frozenset({0, 2, 3}))],
}  # fmt: skip
EXPECT_OVERRIDES = {
    # (option, label) -> expect, where the issue (or the documented bound) says exit 2
    ("--seed", "negative"): BAD,
    ("--workers", "zero"): BAD,
    ("--workers", "negative"): BAD,
    ("--workers", "million"): BAD,
    ("--timestep", "tiny"): BAD,
    ("--hops", "million"): BAD,
    ("--steps", "million"): BAD,
    ("--grid", "million"): BAD,
    ("--repeats", "million"): BAD,
}


def parser_options() -> list[tuple[str, argparse.Action]]:
    """(command, action) of every option of every command, from ``slipgait.cli``'s parser."""
    from slipgait.cli import build_parser

    out = []

    def walk(p, path):
        for a in p._actions:
            if isinstance(a, argparse._SubParsersAction):
                for name, sp in a.choices.items():
                    walk(sp, [*path, name])
            elif (
                a.option_strings
                and path
                and not isinstance(a, (argparse._HelpAction, argparse._VersionAction))
            ):
                out.append((" ".join(path), a))

    walk(build_parser(), [])
    return out


def flag_cases(per_option_default: int = 2) -> list[Case]:
    rng = random.Random(SEED + 2)
    cases = []
    seen = set()
    generated: set[str] = set()  # an option shared by several commands: fewer values again
    for k, (command, action) in enumerate(parser_options()):
        opt = action.option_strings[-1]
        if opt in PATH_OPTIONS or opt == "--set" or action.nargs == 0:
            continue
        per_option = 1 if opt in generated else per_option_default
        generated.add(opt)
        entries: list[tuple[str, list, frozenset]] = []
        if action.choices is not None:
            entries = [("garbage", ["garbage"], BAD), ("ctrl", [CTRL], BAD)][k % 2 :][:1]
            if k % 3 == 0:
                entries.append(("empty", [""], BAD))
        elif action.type is int:
            pool = INT_VALUES
            picked = _pick(rng, pool, per_option, k)
            if opt in COUNTS | SEEDS:
                picked += [v for v in pool if v[0] in ("negative", "million") and v not in picked]
            for label, text, exp in picked:
                entries.append((label, [text], exp))
        elif action.type is float:
            n = action.nargs if isinstance(action.nargs, int) else 1
            for label, text, exp in _pick(rng, FLOAT_VALUES, per_option, k):
                values = [text]
                if n > 1:
                    rest = list(action.default) if action.default else [0.01] * n
                    values += [str(v) for v in rest[1:n]]
                entries.append((label, values, exp))
        else:
            for label, text, exp in _pick(rng, STR_VALUES, 1, k):
                entries.append((label, [text], exp))
        entries += SPECIFIC.get(opt, [])
        for label, values, exp in entries:
            expect = EXPECT_OVERRIDES.get((opt, label), exp)
            if expect is None:
                expect = ANY
            if opt == "--seed" and label == "neg-huge":
                expect = BAD
            if opt == "--seed" and label in ("2^63", "int400"):
                expect = frozenset({0, 2})  # numpy takes a seed of any size
            name = f"flags/{command}/{opt}={label}"
            if name in seen:
                continue
            seen.add(name)
            cases.append(Case("flags", name, _with(command, opt, values), expect, _setup(command)))
    return cases


# ----------------------------------------------------------------------------------- paths
BAD_OUTS = [
    ("proc", "/proc/x", BAD, ()),
    ("a-file", "f.txt", BAD, (_w("f.txt", "not a directory\n"),)),
    ("4kB-path", LONG_PATH, BAD, ()),
    ("4kB-name", LONG_NAME, BAD, ()),
    ("non-utf8-name", NON_UTF8, frozenset({0, 2}), ()),
    ("empty", "", BAD, ()),
    ("root", "/", BAD, ()),
    ("cwd", ".", BAD, ()),
    ("parent", "..", BAD, ()),
    ("dev-null", "/dev/null", BAD, ()),
    ("under-a-file", "f.txt/sub", BAD, (_w("f.txt", "x\n"),)),
    ("foreign-dir", "mine", BAD, (("mkdir", "mine"), _w("mine/notes.txt", "keep me\n"))),
    ("symlink", "link", BAD, (("mkdir", "real"), ("symlink", "real", "link"))),
    ("proc-self", "/proc/self/fd/1", BAD, ()),
    ("control-chars", "out\x01\x1b[2J", frozenset({0, 2}), ()),
    ("spaces-only", "   ", BAD, ()),
    ("nul-in-middle-unreachable", "sys/x", BAD, ()),
]
BAD_INPUTS = [
    ("proc", "/proc/x", ()),
    ("dev-zero", "/dev/zero", ()),
    ("dev-stdin", "/dev/stdin", ()),
    ("directory", "d", (("mkdir", "d"),)),
    ("missing", "nope/x", ()),
    ("empty", "", ()),
    ("4kB-path", LONG_PATH, ()),
    ("4kB-name", LONG_NAME, ()),
    ("non-utf8-name", NON_UTF8, ()),
    ("fifo", "fifo", (("mkfifo", "fifo"),)),
    ("proc-self-mem", "/proc/self/mem", ()),
    ("unreadable", "secret", (_w("secret", "gravity = 9.81\n"), ("chmod", "secret", 0))),
]


def path_cases() -> list[Case]:
    cases = []
    with_out = sorted({c for c, a in parser_options() if "--out" in a.option_strings})
    for k, command in enumerate(with_out):
        for j, (label, value, expect, setup) in enumerate(BAD_OUTS):
            if (j + k) % 6 and label not in ("proc", "4kB-path", "non-utf8-name"):
                continue  # every command: the issue's three; the rest by rotation
            if label == "nul-in-middle-unreachable":
                value, expect = "/sys/x", BAD
            if command == "export mjcf" and label == "a-file":
                expect = BAD  # a file slipgait did not write
            argv = _with(command, "--out", [value])
            cases.append(
                Case(
                    "paths", f"paths/{command}/--out={label}", argv, expect, _setup(command) + setup
                )
            )
    inputs = [
        ("hop", "--config"), ("config", "--check"), ("hop", "--gait"), ("design sweep", "--study"),
        ("validate", "--gait"), ("gait sweep", "--tls-ca-file"),
    ]  # fmt: skip
    for k, (command, opt) in enumerate(inputs):
        for j, (label, value, setup) in enumerate(BAD_INPUTS):
            if (j + k) % 2:
                continue  # half of them per option, by rotation
            values = [value]
            if opt == "--tls-ca-file":
                argv = _with(command, "--scheduler", ["tls://127.0.0.1:1"])
                argv += ("--tls-ca-file", value, "--tls-cert", "f", "--tls-key", "f")
            else:
                argv = _with(command, opt, values)
            # root reads a file of mode 000: there "unreadable" may be accepted
            expect = frozenset({0, 2}) if label == "unreadable" else BAD
            cases.append(
                Case(
                    "paths", f"paths/{command}/{opt}={label}", argv, expect, _setup(command) + setup
                )
            )
    report_dirs = [
        ("missing", "nope", ()),
        ("empty-dir", "e", (("mkdir", "e"),)),
        ("a-file", "f.txt", (_w("f.txt", "x\n"),)),
        ("foreign-dir", "mine", (("mkdir", "mine"), _w("mine/summary.json", "{}"))),
        ("proc", "/proc/x", ()),
        ("root", "/", ()),
        ("4kB-path", LONG_PATH, ()),
        ("non-utf8-name", NON_UTF8, ()),
    ]
    for label, value, setup in report_dirs:
        cases.append(Case("paths", f"paths/report/DIR={label}", ("report", value), BAD, setup))
    return cases


# ---------------------------------------------------------------------- the issue's cases
def issue_cases() -> list[Case]:
    hop_run = ("run", HOP_FAST[:-1] + ("r",))
    dotted = ".".join(["a"] * 30_000) + " = 1\n"
    many_dotted = "".join(f"s{i}.b.c.d.e.f.g = 1\n" for i in range(3_000))
    valid_study = (_w("s.toml", TINY_STUDY),)
    C = [
        ("toml-gait.speed-400-digits", HOP + ("--config", "c.toml"), (_w("c.toml", f"[gait]\nspeed = {BIG400}\n"),)),
        ("toml-flight.duration-400-digits", HOP_FAST + ("--config", "c.toml"), (_w("c.toml", f"[flight]\nduration = {BIG400}\n"),)),
        ("set-gait.speed-400-digits", HOP + ("--set", f"gait.speed={BIG400}"), ()),
        ("set-flight.duration-400-digits", HOP_FAST + ("--set", f"flight.duration={BIG400}"), ()),
        ("hop-seed-negative", HOP_FAST + ("--seed", "-1"), ()),
        ("validate-seed-negative", BASES["validate"][0] + ("--seed", "-1"), ()),
        ("gait.json-list-of-strings", HOP + ("--gait", "g.json"), (_w("g.json", '["a", "b", "c"]'),)),
        ("gait.json-theta-strings", HOP + ("--gait", "g.json"), (_w("g.json", _gait_with(["touchdown_state", "theta_rad"], ["a", "b", "c"])),)),
        ("gait.json-5000-digit-number", HOP + ("--gait", "g.json"), (_w("g.json", _raw_gait_number("flight_time_s", BIG5000)),)),
        ("empty-study-file", SWEEP_BASE + SWEEP_TAIL, (_w("s.toml", ""),)),
        ("design-scheduler-garbage", SWEEP_BASE[:-3] + ("--scheduler", "garbage://x") + SWEEP_TAIL, valid_study),
        ("gait-sweep-scheduler-garbage", _with("gait sweep", "--workers", []) + ("--scheduler", "garbage://x"), ()),
        ("slip-map-scheduler-garbage", _with("slip map", "--workers", []) + ("--scheduler", "garbage://x"), ()),
        ("hop-out-proc", _with("hop", "--out", ["/proc/x"]), ()),
        ("design-workers-0", _with("design sweep", "--workers", ["0"]), valid_study),
        ("design-workers-1000000", _with("design sweep", "--workers", ["1000000"]), valid_study),
        ("gait-sweep-workers-1000000", _with("gait sweep", "--workers", ["1000000"]), ()),
        ("gait-library-workers-1000000", _with("gait library", "--workers", ["1000000"]), ()),
        ("slip-map-workers-1000000", _with("slip map", "--workers", ["1000000"]), ()),
        ("hop-speed-schedule-200k-hops", ("hop", "--no-figures", "--out", "o", "--speed-schedule", "0.2:100000,1.0:100000"), ()),
        ("validate-speed-schedule-200k-hops", _with("validate", "--hops", []) + ("--speed-schedule", "0.2:100000,1.0:100000"), ()),
        ("hop-speed-schedule-empty", ("hop", "--no-figures", "--out", "o", "--speed-schedule", ""), ()),
        ("validate-speed-schedule-empty", _with("validate", "--hops", []) + ("--speed-schedule", ""), ()),
        ("validate-timestep-1e-12", BASES["validate"][0] + ("--timestep", "1e-12"), ()),
        ("set-slip_toolkit.max_steps-1e9", ("slip", "fixed-point", "--grid", "20", "--json", "--set", "slip_toolkit.max_steps=1e9"), ()),
        ("set-slip_toolkit.max_steps-1000000000", ("slip", "fixed-point", "--grid", "20", "--json", "--set", "slip_toolkit.max_steps=1000000000"), ()),
        ("toml-60kB-deeply-dotted-key", HOP_FAST + ("--config", "c.toml"), (_w("c.toml", dotted),)),
        ("toml-60kB-dotted-keys", HOP_FAST + ("--config", "c.toml"), (_w("c.toml", many_dotted),)),
        ("hop-out-4kB-path", _with("hop", "--out", [LONG_PATH]), ()),
        ("hop-out-4kB-name", _with("hop", "--out", [LONG_NAME]), ()),
        ("report-summary-json-replaced-by-list", ("report", "r"), (hop_run, _w("r/summary.json", "[1, 2, 3]"))),
        ("report-summary-json-empty", ("report", "r"), (hop_run, _w("r/summary.json", ""))),
        ("report-summary-json-nested", ("report", "r"), (hop_run, _w("r/summary.json", "[" * 100_000 + "]" * 100_000))),
        ("report-summary-json-5000-digits", ("report", "r"), (hop_run, _w("r/summary.json", '{"cycle_time_s": ' + BIG5000 + "}"))),
        ("report-summary-json-non-utf8", ("report", "r"), (hop_run, _w("r/summary.json", b'{"a": "\xff"}'))),
        ("report-gait-json-list", ("report", "r"), (hop_run, _w("r/gait.json", '["a"]'))),
        ("report-config-toml-junk", ("report", "r"), (hop_run, _w("r/config.toml", "[gait\n"))),
        ("report-trajectory-csv-junk", ("report", "r"), (hop_run, _w("r/trajectory.csv", "a,b\nx,y\n"))),
    ]  # fmt: skip
    # the int budget is a plausible value (a stance rarely needs many steps); 1e9, a float, is not
    lenient = {"set-slip_toolkit.max_steps-1000000000": ANY}
    cases = [
        Case("issue", f"issue/{label}", argv, lenient.get(label, BAD), setup)
        for label, argv, setup in C
    ]
    cases.append(
        Case(
            "issue",
            "issue/hop-out-non-utf8-name",
            _with("hop", "--out", [NON_UTF8]),
            frozenset({0, 2}),
        )
    )
    return cases


def all_cases() -> list[Case]:
    cases = (
        issue_cases() + toml_cases() + set_cases() + gait_json_cases() + study_cases()
        + flag_cases() + path_cases()
    )  # fmt: skip
    names = [c.name for c in cases]
    dup = {n for n in names if names.count(n) > 1}
    assert not dup, f"duplicate case names: {sorted(dup)[:5]}"
    return cases


def quick_cases(cases: list[Case], per_family: int = 6) -> list[Case]:
    """A deterministic subset: the first issue cases, then an even spread of each family."""
    out = []
    for family in FAMILIES:
        fam = [c for c in cases if c.family == family]
        n = 10 if family == "issue" else per_family
        step = max(1, len(fam) // n)
        out.extend(fam[::step][:n])
    return out


# ------------------------------------------------------------------------------ the harness
COMPILE_LINE = "slipgait: compiling "
_WRAP = (
    "import os,resource,sys;c=int(sys.argv[1]);"
    "resource.setrlimit(resource.RLIMIT_AS,(c,c));os.execv(sys.argv[2],sys.argv[2:])"
)
_ARGPARSE_ERROR = re.compile(r"^slipgait( [\w-]+)*: error: ")


def classify(status, stderr: str, expect=ANY, timed_out=False, peak_mb=0.0) -> tuple[str, str]:
    """(class, reason): class ``exit 0``, ``exit 2``, ``exit 3`` or ``FAIL``; reason says why
    a failure failed (empty otherwise)."""
    if timed_out:
        return "FAIL", f"hang: no exit within {TIMEOUT_S:.0f} s"
    lines = [ln for ln in stderr.splitlines() if ln.strip() and not ln.startswith(COMPILE_LINE)]
    if "Traceback (most recent call last)" in stderr:
        last = next((ln for ln in reversed(lines) if not ln.startswith(" ")), "?")
        return "FAIL", f"traceback: {last[:300]}"
    if peak_mb > MEMORY_LIMIT_MB:
        return "FAIL", f"memory: peak {peak_mb:.0f} MB > {MEMORY_LIMIT_MB:.0f} MB"
    if status == 0:
        if 0 not in expect:
            return "FAIL", "accepted (exit 0) an input that must be refused"
        return "exit 0", ""
    if status == 2:
        errors = [ln for ln in lines if ln.startswith("slipgait: error: ")]
        usage = bool(lines) and lines[0].startswith("usage: ")
        if usage:
            errs = [ln for ln in lines if ": error: " in ln]
            ok = len(errs) == 1 and _ARGPARSE_ERROR.match(lines[-1]) and errs[0] == lines[-1]
            if not ok:
                return (
                    "FAIL",
                    f"exit 2: argparse output without one error line ({len(lines)} lines)",
                )
        elif len(lines) != 1 or len(errors) != 1:
            return "FAIL", f"exit 2 with {len(lines)} stderr lines ({len(errors)} error lines)"
        if 2 not in expect:
            return "FAIL", "exit 2 where the case expects " + "/".join(map(str, sorted(expect)))
        return "exit 2", ""
    if status == 3:
        if len(lines) != 1 or not lines[0].startswith("slipgait: simulation failed: "):
            return "FAIL", f"exit 3 with {len(lines)} stderr lines (not one failure line)"
        if 3 not in expect:
            return "FAIL", "exit 3 (simulation failed) on an input that must be refused (exit 2)"
        return "exit 3", ""
    if isinstance(status, int) and status < 0:
        return "FAIL", f"killed by signal {-status} ({signal.Signals(-status).name})"
    return "FAIL", f"exit status {status}: {(lines[-1] if lines else '')[:300]}"


MAX_PROCESSES = 48
"""A case whose process tree grows beyond this many processes is killed at once (FAIL,
runaway): a million dask workers would take the machine down long before 60 s."""


def _tree_memory(pid: int) -> tuple[int, int]:
    """(bytes, processes) of the tree under ``pid``: the root's RSS plus each descendant's
    private resident memory (RSS less its shared pages: a forked worker shares the parent's
    pages, counting them again would add the interpreter once per worker)."""
    try:
        import psutil
    except ImportError:
        return 0, 1
    try:
        root = psutil.Process(pid)
        children = root.children(recursive=True)
        total = root.memory_info().rss
    except psutil.Error:
        return 0, 1
    for p in children:
        with contextlib.suppress(psutil.Error):
            m = p.memory_info()
            total += max(0, m.rss - getattr(m, "shared", 0))
    return total, 1 + len(children)


def _prepare(case: Case, work: Path, env: dict, python: str) -> None:
    import subprocess

    for step in case.setup:
        op = step[0]
        if op == "write":
            path = work / os.fsdecode(step[1])
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(step[2])
        elif op == "mkdir":
            (work / step[1]).mkdir(parents=True, exist_ok=True)
        elif op == "symlink":
            os.symlink(step[1], work / step[2])
        elif op == "mkfifo":
            os.mkfifo(work / step[1])
        elif op == "chmod":
            os.chmod(work / step[1], step[2])
        elif op == "run":
            subprocess.run(
                [python, "-m", "slipgait", *step[1]], cwd=work, env=env, timeout=300,
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True,
            )  # fmt: skip


def _own_rss_mb() -> float:
    """This process's peak resident size (VmHWM, MB): what a child inherits as ru_maxrss."""
    try:
        text = Path("/proc/self/status").read_text()
        return int(re.search(r"VmHWM:\s+(\d+) kB", text).group(1)) / 1024.0
    except (OSError, AttributeError):
        return 0.0


def run_case(case: Case, python: str = sys.executable, timeout: float = TIMEOUT_S) -> dict:
    """Run one case (module docstring) and return its record."""
    import subprocess

    with tempfile.TemporaryDirectory(prefix="slipgait-adv-") as tmp:
        tmp_path = Path(tmp)
        work, home = tmp_path / "work", tmp_path / "home"
        work.mkdir()
        home.mkdir()
        env = {
            k: v
            for k, v in os.environ.items()
            if not k.startswith(("PYTHON", "SLIPGAIT", "MPL", "DASK", "COLUMNS", "LINES"))
        }
        env.update(
            HOME=str(home),
            MPLBACKEND="Agg",
            MPLCONFIGDIR=str(_mpl_dir()),
            PYTHONPATH=str(SRC),
            PYTHONUNBUFFERED="1",
            PYTHONDONTWRITEBYTECODE="1",
        )
        _prepare(case, work, env, python)
        out_f, err_f = tmp_path / "stdout", tmp_path / "stderr"
        cmd = [python, "-S", "-c", _WRAP, str(ADDRESS_CAP), python, "-m", "slipgait", *case.argv]
        start = time.monotonic()
        spawn_rss_mb = _own_rss_mb()
        with open(out_f, "wb") as out, open(err_f, "wb") as err:
            proc = subprocess.Popen(
                cmd, cwd=work, env=env, stdin=subprocess.DEVNULL, stdout=out, stderr=err,
                start_new_session=True,
            )  # fmt: skip
        timed_out, tree_peak, rusage, status, runaway = False, 0, None, None, ""
        next_sample = start
        while True:
            pid, wstatus, ru = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                status, rusage = os.waitstatus_to_exitcode(wstatus), ru
                proc.returncode = status
                break
            now = time.monotonic()
            if now >= next_sample:
                mem, nproc = _tree_memory(proc.pid)
                tree_peak = max(tree_peak, mem)
                next_sample = now + 0.1
                if nproc > MAX_PROCESSES:
                    runaway = f"runaway: {nproc} processes after {now - start:.1f} s (killed)"
                elif mem > 2 * MEMORY_LIMIT_MB * 2**20:
                    runaway = f"memory: {mem / 2**20:.0f} MB after {now - start:.1f} s (killed)"
            if now - start > timeout or runaway:
                timed_out = not runaway
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.pid, signal.SIGKILL)
                _, wstatus, rusage = os.wait4(proc.pid, 0)
                status = os.waitstatus_to_exitcode(wstatus)
                proc.returncode = status
                break
            time.sleep(0.02)
        seconds = time.monotonic() - start
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(proc.pid, signal.SIGKILL)  # what the case left running (dask workers)
        # Linux keeps ru_maxrss across fork and exec: a child of a large process (this harness
        # inside a pytest of 1 GB) reports at least that process's size, so its own figure
        # counts only where it exceeds what the harness held when the case started
        own_mb = rusage.ru_maxrss / 1024.0
        peak_mb = max(own_mb if own_mb > 1.05 * spawn_rss_mb else 0.0, tree_peak / 2**20)
        stderr = _read_head_tail(err_f)
        stdout_bytes = out_f.stat().st_size
        with contextlib.suppress(OSError):
            os.chmod(work, 0o755)
            for step in case.setup:
                if step[0] == "chmod":
                    os.chmod(work / step[1], 0o644)
    cls, reason = classify(status, stderr, case.expect, timed_out, peak_mb)
    if runaway:
        cls, reason = "FAIL", runaway
    lines = [ln for ln in stderr.splitlines() if ln.strip() and not ln.startswith(COMPILE_LINE)]
    first = next((ln for ln in lines if ln.startswith("slipgait: ")), lines[0] if lines else "")
    return {
        "family": case.family,
        "name": case.name,
        "argv": case.argv_text(),
        "expect": sorted(case.expect),
        "class": cls,
        "failure": reason,
        "status": status,
        "stderr_first_line": first[:500],
        "stderr_lines": len(lines),
        "stderr_tail": [ln[:300] for ln in lines[-3:]] if cls == "FAIL" else [],
        "stdout_bytes": stdout_bytes,
        "peak_mb": round(peak_mb, 1),
        "seconds": round(seconds, 2),
    }


def _read_head_tail(path: Path, limit: int = 65_536) -> str:
    size = path.stat().st_size
    with open(path, "rb") as fh:
        if size <= 2 * limit:
            data = fh.read()
        else:
            data = fh.read(limit) + b"\n...\n"
            fh.seek(size - limit)
            data += fh.read()
    return data.decode("utf-8", "replace")


_MPL = {}


def _mpl_dir() -> Path:
    """One matplotlib config directory for every case (its font cache is built once, not in
    each case's fresh HOME, where it would print a line and cost seconds)."""
    if "dir" not in _MPL:
        _MPL["dir"] = Path(tempfile.mkdtemp(prefix="slipgait-adv-mpl-"))
    return _MPL["dir"]


def run_cases(cases: list[Case], jobs: int = 2, python: str = sys.executable, progress=None):
    results = [None] * len(cases)

    def one(i):
        results[i] = run_case(cases[i], python)
        if progress is not None:
            progress(results[i])

    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        list(pool.map(one, range(len(cases))))
    return results


# ------------------------------------------------------------------------------- reporting
def summary_table(results: list[dict]) -> str:
    rows = [
        "| input family | cases | exit 2 | exit 3 | exit 0 | failures | max peak MB | max s |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]

    def row(name, rs):
        def count(c):
            return sum(r["class"] == c for r in rs)

        return (
            f"| {name} | {len(rs)} | {count('exit 2')} | {count('exit 3')} | {count('exit 0')} | "
            f"{count('FAIL')} | {max(r['peak_mb'] for r in rs):.0f} | "
            f"{max(r['seconds'] for r in rs):.1f} |"
        )

    for family in FAMILIES:
        rs = [r for r in results if r["family"] == family]
        if rs:
            rows.append(row(f"`{family}`", rs))
    if results:
        rows.append(row("**all**", results))
    return "\n".join(rows)


def machine() -> dict:
    cpu = platform.processor() or platform.machine()
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    return {
        "platform": platform.platform(),
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="a deterministic subset (~40 cases)")
    ap.add_argument("--jobs", type=int, default=2, help="cases run at once (default 2)")
    ap.add_argument("--family", action="append", choices=FAMILIES, help="only these families")
    ap.add_argument("--case", metavar="TEXT", help="only cases whose name contains TEXT")
    ap.add_argument("--out", default=str(ROOT / "docs" / "adversarial.json"), help="JSON record")
    ap.add_argument("--python", default=sys.executable, help="interpreter that runs slipgait")
    ap.add_argument("--list", action="store_true", help="list the cases, run nothing")
    args = ap.parse_args(argv)
    cases = all_cases()
    if args.quick:
        cases = quick_cases(cases)
    if args.family:
        cases = [c for c in cases if c.family in args.family]
    if args.case:
        cases = [c for c in cases if args.case in c.name]
    if args.list:
        for c in cases:
            print(
                f"{c.name}\texpect {'/'.join(map(str, sorted(c.expect)))}\t{' '.join(c.argv_text(60))}"
            )
        print(f"{len(cases)} cases", file=sys.stderr)
        return 0
    t0 = time.monotonic()
    done = [0]

    def progress(r):
        done[0] += 1
        mark = "FAIL " + r["failure"] if r["class"] == "FAIL" else r["class"]
        print(f"[{done[0]}/{len(cases)}] {r['seconds']:6.1f} s {r['peak_mb']:6.0f} MB  "
              f"{r['name'][:90]}: {mark[:160]}", file=sys.stderr, flush=True)  # fmt: skip

    results = run_cases(cases, args.jobs, args.python, progress)
    wall = time.monotonic() - t0
    record = {
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "machine": machine(),
        "jobs": args.jobs,
        "timeout_s": TIMEOUT_S,
        "memory_limit_mb": MEMORY_LIMIT_MB,
        "address_cap_bytes": ADDRESS_CAP,
        "wall_s": round(wall, 1),
        "counts": {c: sum(r["class"] == c for r in results) for c in ("exit 0", "exit 2", "exit 3", "FAIL")},
        "cases": results,
    }  # fmt: skip
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(record, indent=1, ensure_ascii=True) + "\n", encoding="utf-8")
    print(summary_table(results))
    fails = [r for r in results if r["class"] == "FAIL"]
    print(f"\n{len(results)} cases in {wall:.0f} s ({args.jobs} jobs); {len(fails)} failures; "
          f"wrote {out}")  # fmt: skip
    for r in fails:
        print(f"- {r['name']}: {r['failure']}  [{' '.join(a[:60] for a in r['argv'])}]")
    shutil.rmtree(_mpl_dir(), ignore_errors=True)
    return 1 if fails else 0


if __name__ == "__main__":
    with contextlib.suppress(BrokenPipeError):
        sys.exit(main())
