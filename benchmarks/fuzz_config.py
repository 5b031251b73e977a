"""Coverage-guided fuzzing of the TOML-to-configuration path (atheris; not a test, not in CI).

    .venv/bin/pip install 'atheris>=3.0'          # the `fuzz` extra of pyproject.toml
    .venv/bin/python benchmarks/fuzz_config.py -max_total_time=120 [CORPUS_DIR]

Each input is one configuration file: its bytes are written to a file and read by
:func:`slipgait.io.config.load_config` (size and type checks, UTF-8, ``tomllib``, the schema's
sections and keys, every option's type and bound, the links), once without and once with a
``--set KEY=VALUE`` override taken from the input's last line.  The property: a ``Config`` or a
``ConfigError`` (the CLI's exit status 2); anything else is a finding, which atheris reports
with the input that caused it (saved as ``crash-*``).  The seed corpus is the default
configuration and ``examples/*.toml``; a dictionary of the schema's keys and words guides the
mutations.  ``-max_total_time`` (seconds) or ``-runs`` bound the run (libFuzzer options).

What it does not do: run a simulation (the property tests, tests/test_properties.py, run random
configurations through ``slipgait hop``).
"""

from __future__ import annotations

import os
import re
import sys
import tempfile
from pathlib import Path

import atheris

with atheris.instrument_imports(
    include=["slipgait", "tomllib"], exclude=["slipgait.slip.compiled"]
):
    from slipgait.errors import ConfigError
    from slipgait.io.config import Config, default_config_toml, load_config

_DIR = tempfile.mkdtemp(prefix="slipgait-fuzz-")
_PATH = os.path.join(_DIR, "config.toml")


def test_one_input(data: bytes) -> None:
    with open(_PATH, "wb") as fh:
        fh.write(data)
    lines = data.decode("utf-8", "replace").strip().splitlines()
    overrides = [None, [lines[-1].lstrip("# ")]] if lines else [None]
    for override in overrides:
        try:
            cfg = load_config(_PATH, override)
        except ConfigError as exc:
            if "\n" in str(exc):
                raise AssertionError(f"a ConfigError of more than one line: {exc!r}") from None
            continue
        if not isinstance(cfg, Config):
            raise AssertionError(f"load_config returned {type(cfg).__name__}")


def _seed_corpus(directory: Path) -> None:
    directory.mkdir(parents=True, exist_ok=True)
    (directory / "default.toml").write_text(default_config_toml(), encoding="utf-8")
    root = Path(__file__).resolve().parent.parent
    for example in sorted((root / "examples").glob("*.toml")):
        (directory / example.name).write_bytes(example.read_bytes())
    (directory / "override.toml").write_text(
        "[links.torso]\nmass = 1.0\n# simulation.max_step=1e-4\n", encoding="utf-8"
    )


def _dictionary() -> str:
    """A libFuzzer dictionary: the keys and section names of the schema, TOML punctuation."""
    words = set(re.findall(r"^\s*#?\s*(\w+)\s*=", default_config_toml(), re.M))
    words |= set(re.findall(r"^\[+(\w+)\]+", default_config_toml(), re.M))
    words |= {"[[links]]", "[links.torso]", "= ", "nan", "inf", "true", "false", '"', "[", "]"}
    path = os.path.join(_DIR, "keys.dict")
    with open(path, "w", encoding="utf-8") as fh:
        for w in sorted(words):
            fh.write('"' + w.replace("\\", "\\\\").replace('"', '\\"') + '"\n')
    return path


def main() -> None:
    args = list(sys.argv)
    corpus = [a for a in args[1:] if not a.startswith("-")]
    if not corpus:  # a fresh corpus directory, seeded
        seed = Path(_DIR) / "corpus"
        _seed_corpus(seed)
        args.append(str(seed))
    if not any(a.startswith("-dict=") for a in args):
        args.append(f"-dict={_dictionary()}")
    if not any(a.startswith(("-max_total_time=", "-runs=")) for a in args):
        args.append("-max_total_time=60")  # bounded by default
    atheris.Setup(args, test_one_input)
    atheris.Fuzz()


if __name__ == "__main__":
    main()
