"""The adversarial suite of issue 25 (benchmarks/adversarial.py): its classifier, its generator,
and a small sample of its cases run through the same harness.

The full suite (680 cases; 31 minutes with 2 jobs on a shared 2-core machine, 2026-12-25) is run
by hand::

    .venv/bin/python benchmarks/adversarial.py --jobs 2

Here: the classifier on crafted outputs (a traceback is a failure whatever the status, a
one-line exit 2 is fine, ...), so that the check itself can fail; the generator (at least 300
cases, deterministic, every family, the issue's cases); the harness's timeout; and a sample of
cases, one or two per family, each of which must exit 2 with one line (or 0/3 where allowed),
within 60 s and 1 GiB, without a traceback.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _load():
    spec = importlib.util.spec_from_file_location(
        "slipgait_adversarial", ROOT / "benchmarks" / "adversarial.py"
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look the module up
    spec.loader.exec_module(module)
    return module


adv = _load()

TRACEBACK = """\
Traceback (most recent call last):
  File "<frozen runpy>", line 198, in _run_module_as_main
  File "/src/slipgait/io/config.py", line 424, in _read
    return cls(**kwargs)
OverflowError: int too large to convert to float
"""


# ------------------------------------------------------------------------------ classifier
def test_a_traceback_is_a_failure_whatever_the_status():
    for status in (1, 2, 3, 0):
        cls, reason = adv.classify(status, TRACEBACK)
        assert cls == "FAIL", status
        assert reason == "traceback: OverflowError: int too large to convert to float"


def test_one_error_line_is_exit_2_and_more_lines_are_not():
    line = "slipgait: error: gait.speed: must be finite, got nan\n"
    assert adv.classify(2, line, adv.BAD) == ("exit 2", "")
    compile_notice = "slipgait: compiling the compiled engine's kernels (...)...\n"
    assert adv.classify(2, compile_notice + line, adv.BAD) == ("exit 2", "")
    assert adv.classify(2, line + line, adv.BAD)[0] == "FAIL"
    progress = "gait library      0% -:--:--\n"
    assert adv.classify(2, progress + line, adv.BAD)[0] == "FAIL"
    assert adv.classify(2, "", adv.BAD)[0] == "FAIL"
    assert adv.classify(2, "error: something\n", adv.BAD)[0] == "FAIL"


def test_argparse_usage_and_one_error_line_is_exit_2():
    text = (
        "usage: slipgait hop [-h] [--config FILE]\n"
        "                    [--hops N]\n"
        "slipgait hop: error: argument --hops: invalid int value: 'x'\n"
    )
    assert adv.classify(2, text, adv.BAD) == ("exit 2", "")
    assert adv.classify(2, text + "slipgait: error: x: y\n", adv.BAD)[0] == "FAIL"


def test_exit_3_exit_0_and_the_expected_classes():
    line = (
        "slipgait: simulation failed: no_takeoff: the spring did not return (stance at t = 0.5 s)"
    )
    assert adv.classify(3, line, adv.ANY) == ("exit 3", "")
    assert adv.classify(3, line, adv.BAD)[0] == "FAIL"  # a bad input must be refused
    assert adv.classify(3, "slipgait: error: x: y", adv.ANY)[0] == "FAIL"
    assert adv.classify(0, "hop complete", adv.ANY) == ("exit 0", "")
    cls, reason = adv.classify(0, "", adv.BAD)
    assert cls == "FAIL" and reason.startswith("accepted")


def test_hangs_memory_signals_and_other_statuses_are_failures():
    assert adv.classify(-9, "", adv.ANY, timed_out=True)[1].startswith("hang")
    assert adv.classify(0, "", adv.ANY, peak_mb=1500.0)[1].startswith("memory")
    assert "SIGSEGV" in adv.classify(-11, "", adv.ANY)[1]
    assert adv.classify(1, "boom", adv.ANY)[1].startswith("exit status 1")
    assert adv.classify(130, "slipgait: interrupted", adv.ANY)[0] == "FAIL"


# ------------------------------------------------------------------------------- generator
def test_the_generator_is_deterministic_and_covers_every_family():
    cases = adv.all_cases()
    assert len(cases) >= 300
    assert [c.name for c in cases] == [c.name for c in adv.all_cases()]
    assert [c.argv for c in cases] == [c.argv for c in adv.all_cases()]
    families = {c.family for c in cases}
    assert families == set(adv.FAMILIES)
    assert all(sum(c.family == f for c in cases) >= 20 for f in adv.FAMILIES)
    names = {c.name for c in cases}
    for issue_case in (
        "issue/toml-gait.speed-400-digits",
        "issue/set-flight.duration-400-digits",
        "issue/hop-seed-negative",
        "issue/gait.json-list-of-strings",
        "issue/gait.json-5000-digit-number",
        "issue/empty-study-file",
        "issue/design-scheduler-garbage",
        "issue/hop-out-proc",
        "issue/design-workers-0",
        "issue/design-workers-1000000",
        "issue/hop-speed-schedule-200k-hops",
        "issue/hop-speed-schedule-empty",
        "issue/validate-timestep-1e-12",
        "issue/set-slip_toolkit.max_steps-1e9",
        "issue/toml-60kB-deeply-dotted-key",
        "issue/hop-out-4kB-path",
        "issue/hop-out-non-utf8-name",
        "issue/report-summary-json-replaced-by-list",
    ):
        assert issue_case in names, issue_case
    # every option of the schema, through TOML and --set
    for section, opt, _ in adv.schema_options():
        where = f"{section}.{opt.key}" if section else opt.key
        assert any(n.startswith(f"toml/{where}=") for n in names), where
        assert any(n.startswith(f"set/{where}=") for n in names), where
    quick = adv.quick_cases(cases)
    assert 35 <= len(quick) <= 50 and {c.family for c in quick} == families


def test_the_harness_kills_a_case_past_its_timeout():
    # `bench` runs for ~20 s: with a 2 s limit the harness kills its process group
    case = adv.Case("flags", "harness/timeout", ("bench", "--quick", "--quiet"), adv.ANY)
    record = adv.run_case(case, timeout=2.0)
    assert record["class"] == "FAIL"
    assert record["failure"].startswith("hang"), record
    assert record["seconds"] < 10


# ------------------------------------------------------------------------------ the sample
SAMPLE = [
    "issue/toml-gait.speed-400-digits",
    "issue/set-flight.duration-400-digits",
    "issue/hop-seed-negative",
    "issue/gait.json-5000-digit-number",
    "issue/empty-study-file",
    "issue/design-workers-0",
    "issue/hop-out-proc",
    "issue/report-summary-json-replaced-by-list",
    "toml/nested-arrays-100k",
    "set/deep-key-2000",
    "gait_json/hop/list-of-strings",
    "study/param-unknown",
    "flags/hop/--hops=million",
    "paths/hop/--out=4kB-path",
]


@pytest.mark.slow
def test_a_sample_of_the_adversarial_cases_passes():
    """14 cases, one or more per family (~20 s).  On the code of 2026-12-25 the first six
    failed with a traceback (the bugs of issue 25); the others passed."""
    by_name = {c.name: c for c in adv.all_cases()}
    cases = [by_name[n] for n in SAMPLE]
    results = adv.run_cases(cases, jobs=2)
    failures = [f"{r['name']}: {r['failure']}" for r in results if r["class"] == "FAIL"]
    assert not failures, "\n".join(failures)
    assert all(r["seconds"] < adv.TIMEOUT_S and r["peak_mb"] < 1024 for r in results)
