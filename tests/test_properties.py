"""Property-based tests (hypothesis) of bad input (issue 17, "What it must show").

Random TOML documents are built from the schema's own keys (every section and key of
``slipgait config --default``, the unset options included) with random values of random
types, missing and unknown keys, and sections of the wrong shape; random command lines are
built from the options of ``slipgait hop`` and ``slipgait config``.  The property: every
outcome is exit 0, 2 or 3 with one line naming the cause, never a traceback and never a hang.

What is not covered: the options that start a gait solve (``--speed``, ``--hop-height``,
``--speed-schedule``, ``--stabilize``: each solve takes seconds to a minute) and the reference
engine (``simulation.engine`` is left out of the random documents that are run: on extreme
robots, a 1e4 kg torso, its Python stance takes 1.9 million right-hand-side evaluations, many
minutes; the compiled engine takes 2 s).  The runs are derandomized, so the same examples run
every time; the fuzz target ``benchmarks/fuzz_config.py`` searches further.
"""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
import tomllib
import warnings
from pathlib import Path

import pytest
import tomlkit
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st

from slipgait.cli import main
from slipgait.errors import ConfigError
from slipgait.io.config import Config, default_config_toml, load_config

SLIPGAIT = [sys.executable, "-m", "slipgait"]


def _schema() -> dict[str, dict]:
    """Section -> {key: default} of the default configuration (top level under ""), the
    options without a default (commented out in the TOML) as None."""
    text = default_config_toml()
    doc = tomllib.loads(text)
    out: dict[str, dict] = {"": {}}
    for key, value in doc.items():
        if isinstance(value, dict):
            out[key] = dict(value)
        elif key != "links":
            out[""][key] = value
    section = ""
    for line in text.splitlines():
        head = re.match(r"^\[(\w+)\]$", line)
        if head:
            section = head.group(1)
        unset = re.match(r"^# (\w+) = \.\.\.", line)
        if unset:
            out[section].setdefault(unset.group(1), None)
    out["links"] = {k: v for k, v in doc["links"][0].items()}
    return out


SCHEMA = _schema()
LINK_NAMES = [lk["name"] for lk in tomllib.loads(default_config_toml())["links"]]

SETTINGS = settings(
    derandomize=True,
    database=None,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)

names = st.text(alphabet="abcdefghijklmnopqrstuvwxyz_0123456789", min_size=1, max_size=12)
special_floats = st.sampled_from(
    [math.nan, math.inf, -math.inf, 0.0, -0.0, 1e308, -1e308, 5e-324, 1e-300, 1e300]
)
huge_ints = st.sampled_from([10**300, -(10**300), 2**63, -(2**63), 2**53 + 1, 10**20])
scalars = st.one_of(
    st.booleans(),
    st.integers(-(10**6), 10**6),
    huge_ints,
    st.floats(allow_nan=True, allow_infinity=True),
    special_floats,
    st.text(max_size=20),
    st.sampled_from(["ballistic", "fast", "reference", "linear", "cubic", "quintic", "auto"]),
)


def _near(default):
    """A valid-looking value near ``default``: a number scaled by up to 30 either way, a list
    of numbers each scaled, the default itself otherwise."""
    if isinstance(default, bool) or default is None:
        return st.just(default) if default is not None else st.floats(0.01, 10.0)
    if isinstance(default, (int, float)):
        kind = type(default)
        return st.floats(-1.5, 1.5).map(lambda k: kind(default * 10.0**k) if kind is float
                                        else max(1, int(default * 10.0**k)))  # fmt: skip
    if isinstance(default, list) and default and all(isinstance(v, float) for v in default):
        return st.lists(st.floats(-1.0, 1.0), min_size=len(default), max_size=len(default)).map(
            lambda d: [v * (1.0 + e) + 0.1 * e for v, e in zip(default, d, strict=True)]
        )
    return st.just(default)


def _mutated(default, near: bool = False):
    """Values near the option's default (scaled, negated, wrong type) or anything; ``near``:
    mostly :func:`_near` values, so that a run gets past the checks."""
    if near:
        return st.one_of(_near(default), _near(default), _near(default), _mutated(default))
    options = [scalars, st.lists(scalars, max_size=5), st.dictionaries(names, scalars, max_size=2)]
    if isinstance(default, bool):
        options.append(st.booleans())
    elif isinstance(default, (int, float)):
        options.append(
            st.builds(
                lambda k, s: s * default * 10.0**k,
                st.integers(-40, 40),
                st.sampled_from([1.0, -1.0]),
            )
        )
        options.append(st.just(default))
    elif isinstance(default, list):
        options.append(st.lists(st.one_of(st.floats(-100, 100), scalars), min_size=0, max_size=5))
        options.append(st.just(default))
    elif isinstance(default, str):
        options.append(st.just(default))
    return st.one_of(*options)


@st.composite
def section_tables(draw, section: str):
    keys = list(SCHEMA[section])
    chosen = draw(st.lists(st.sampled_from(keys), unique=True, max_size=min(4, len(keys))))
    table = {k: draw(_mutated(SCHEMA[section][k])) for k in chosen}
    if draw(st.integers(0, 9)) == 0:  # now and then an unknown key
        table[draw(names)] = draw(scalars)
    return table


@st.composite
def links_value(draw):
    shape = draw(st.sampled_from(["array", "named", "garbage"]))
    if shape == "array":
        n = draw(st.integers(0, 4))
        return [draw(section_tables("links")) for _ in range(n)]
    if shape == "named":
        chosen = draw(st.lists(st.sampled_from(LINK_NAMES + ["foot"]), unique=True, max_size=3))
        return {name: draw(section_tables("links")) for name in chosen}
    return draw(scalars)


@st.composite
def documents(draw, run_safe: bool = False):
    """A random configuration document (a dict for tomlkit).  ``run_safe``: the documents
    whose hop is run, near the defaults (1-3 mutated keys) and on the compiled engine."""
    doc: dict = {}
    sections = [s for s in SCHEMA if s not in ("", "links")]
    if run_safe:
        for _ in range(draw(st.integers(1, 3))):
            section = draw(st.sampled_from(sections + ["links"]))
            if section == "links":
                name = draw(st.sampled_from(LINK_NAMES))
                key = draw(st.sampled_from([k for k in SCHEMA["links"] if k != "name"]))
                doc.setdefault("links", {}).setdefault(name, {})[key] = draw(
                    _mutated(SCHEMA["links"][key], near=True)
                )
                continue
            key = draw(st.sampled_from(list(SCHEMA[section])))
            if section == "simulation" and key == "engine":
                continue
            doc.setdefault(section, {})[key] = draw(_mutated(SCHEMA[section][key], near=True))
        return doc
    doc.update(draw(section_tables("")))
    for section in draw(st.lists(st.sampled_from(sections), unique=True, max_size=5)):
        doc[section] = draw(
            st.one_of(section_tables(section), scalars) if draw(st.booleans()) else
            section_tables(section)
        )  # fmt: skip
    if draw(st.booleans()):
        doc["links"] = draw(links_value())
    if draw(st.integers(0, 9)) == 0:
        doc[draw(names)] = draw(scalars)
    return doc


def _write(doc: dict, path: Path) -> bool:
    """Write ``doc`` as TOML; False when it has no TOML form (tomlkit refuses it)."""
    try:
        text = tomlkit.dumps(doc)
        tomllib.loads(text)  # a document tomlkit writes but TOML cannot hold is skipped
    except Exception:  # noqa: BLE001 - any refusal of the serializer means "no TOML form"
        return False
    path.write_text(text, encoding="utf-8")
    return True


# ------------------------------------------------------------------ the TOML -> Config path
@settings(SETTINGS, max_examples=300)
@given(doc=documents())
def test_any_document_is_a_config_or_a_config_error(tmp_path, doc):
    path = tmp_path / "c.toml"
    assume(_write(doc, path))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a warning from the reader is a finding too
        try:
            cfg = load_config(path)
        except ConfigError as exc:
            event("ConfigError")
            assert exc.field and exc.reason and "\n" not in str(exc)
            return
    event("Config")
    assert isinstance(cfg, Config)


@settings(SETTINGS, max_examples=60)
@given(doc=documents())
def test_config_check_exits_0_or_2_with_one_line(tmp_path, doc, capsys):
    path = tmp_path / "c.toml"
    assume(_write(doc, path))
    status = main(["config", "--check", str(path)])
    out, err = capsys.readouterr()
    event(f"exit {status}")
    assert status in (0, 2)
    if status == 2:
        assert err.startswith("slipgait: error: ") and err.count("\n") == 1
    else:
        assert out.strip() == f"{path}: ok" and err == ""


# ----------------------------------------------------------------- command lines of `hop`
_PERTURB = st.builds(
    lambda n, v: f"{n}={v}",
    st.sampled_from(["theta1", "dtheta2", "theta9", "", "x"]),
    st.one_of(st.floats(allow_nan=True), st.text(max_size=5)),
)
_EVENT = st.one_of(
    st.builds(lambda k, a, b: f"{k}:{a},{b}", st.integers(-2, 3), st.floats(-1, 1), st.floats()),
    st.text(max_size=8),
)
_SET = st.builds(
    lambda section, key, value: f"{section}.{key}={value}" if section else f"{key}={value}",
    st.sampled_from(["", "simulation", "gait", "output", "links.torso", "touchdown", "nope"]),
    st.sampled_from(["mass", "max_step", "hops", "rtol", "theta", "gravity", "x"]),
    st.sampled_from(["1", "-1", "0", "1e300", "nan", "inf", '"text"', "[1, 2]", "true", "{"]),
)


_SET_NEAR = st.builds(
    lambda key, k: f"{key}={SCHEMA[key.split('.')[0]][key.split('.')[1]] * 10.0**k:g}",
    st.sampled_from(
        ["simulation.max_step", "simulation.rtol", "simulation.max_joint_rate",
         "slip.stiffness_per_mass", "output.sample_rate_hz", "simulation.contact_tolerance",
         "simulation.singular_tolerance"]
    ),
    st.floats(-2.0, 2.0),
)  # fmt: skip


@st.composite
def hop_argv(draw):
    """A valid ``hop --no-solve`` command line with at most two changes, each valid-looking or
    broken: the hops, --set, --perturb, --noise with --seed, --push/--ground-step, --out."""
    argv = ["hop", "--no-solve", "--no-figures", "--hops", str(draw(st.integers(1, 3)))]
    out = "out"
    for change in draw(st.lists(st.integers(0, 9), max_size=2)):
        if change == 0:
            argv += ["--hops", str(draw(st.sampled_from([0, -1, 10**12, 20000, 40])))]
        elif change in (1, 2):
            argv += ["--set", draw(st.one_of(_SET, _SET_NEAR, _SET_NEAR))]
        elif change == 3:
            argv += ["--perturb", draw(_PERTURB)]
        elif change in (4, 5):
            argv += ["--noise", str(draw(st.floats(0, 0.05))), str(draw(st.floats(0, 2.0)))]
            argv += ["--seed", str(draw(st.integers(0, 2**70)))]
        elif change in (6, 7):
            argv += [draw(st.sampled_from(["--push", "--ground-step"])), draw(_EVENT)]
        else:
            out = draw(st.sampled_from(["a/b", "../up", "x" * 260, "sub/" + "y" * 210, "", "."]))
    return argv + ["--out", out]


@settings(SETTINGS, max_examples=25)
@given(argv=hop_argv())
def test_hop_command_lines_exit_0_2_or_3(tmp_path, monkeypatch, capsys, argv):
    work = tmp_path / "work"
    work.mkdir(exist_ok=True)
    monkeypatch.chdir(work)  # every relative --out lands under tmp_path
    try:
        status = main(argv)
    except SystemExit as stop:  # argparse: a malformed option (usage and one error line)
        status = stop.code
    _, err = capsys.readouterr()
    event(f"exit {status}")
    assert status in (0, 2, 3), (argv, err)
    if status in (2, 3) and not err.startswith("usage:"):
        assert err.count("\n") == 1, (argv, err)
        assert err.startswith(("slipgait: error: ", "slipgait: simulation failed: "))


# -------------------------------------------------- whole runs in a subprocess, with a timeout
@settings(SETTINGS, max_examples=6)
@given(doc=documents(run_safe=True))
def test_hop_on_random_configs_never_tracebacks_or_hangs(tmp_path, doc):
    path = tmp_path / "c.toml"
    assume(_write(doc, path))
    out = tmp_path / "out"
    try:
        proc = subprocess.run(
            SLIPGAIT + ["hop", "--no-solve", "--hops", "1", "--no-figures", "--config", str(path),
                        "--out", str(out)],
            capture_output=True, text=True, timeout=90, cwd=tmp_path,
            env={**os.environ, "PYTHONWARNINGS": "default"},
        )  # fmt: skip
    except subprocess.TimeoutExpired:
        pytest.fail(f"hangs (over 90 s) on {doc}")
    event(f"exit {proc.returncode}")
    assert "Traceback" not in proc.stderr, (doc, proc.stderr)
    assert proc.returncode in (0, 2, 3), (doc, proc.stderr)
    lines = [ln for ln in proc.stderr.splitlines() if not ln.startswith("slipgait: compiling")]
    if proc.returncode:
        assert len(lines) == 1 and lines[0].startswith("slipgait: "), (doc, proc.stderr)
