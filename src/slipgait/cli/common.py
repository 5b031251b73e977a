"""Options shared by the commands."""

from __future__ import annotations

import math

from slipgait.errors import ConfigError

__all__ = [
    "add_config_options",
    "check_count",
    "check_finite",
    "check_seed",
    "check_workers",
]

MAX_HOPS = 10_000
"""Most hops one command simulates (gait.hops has the same bound)."""


RAMP_RATE_DEFAULT = 0.025
"""m/s per hop: slipgait.jobs.hop.RAMP_RATE, for the help texts (the CLI does not import the
jobs before it runs one; tests/test_cli.py checks that the two agree)."""


def check_count(value: int | None, option: str, lo: int, hi: int) -> None:
    """A size-like option (hops, steps, repeats) within [lo, hi]: ConfigError otherwise (a
    count the user did not mean, 10**9 hops, would otherwise run for days)."""
    if value is not None and not lo <= value <= hi:
        raise ConfigError(option, f"must be an integer within [{lo}, {hi}], got {value}")


def check_finite(value: float | None, option: str) -> None:
    if value is not None and not math.isfinite(value):
        raise ConfigError(option, f"must be finite, got {value}")


def check_workers(args) -> None:
    """``--workers`` (and, where the command has them, ``--scheduler`` and the ``--tls-*``
    files) as :mod:`slipgait.cluster` will take them, before any work
    (:func:`slipgait.cluster.check_cluster_args`: the checks that need no connection)."""
    from slipgait.cluster import check_cluster_args

    check_cluster_args(args)


def with_options(obj, options: dict):
    """``dataclasses.replace(obj, **options)`` for values given on the command line: a
    ConfigError names the option (``--hop-height``), not the configuration key it sets
    (``gait.hop_height``)."""
    from dataclasses import replace

    try:
        return replace(obj, **options)
    except ConfigError as exc:
        key = exc.field.rsplit(".", 1)[-1]
        if key in options:
            raise ConfigError("--" + key.replace("_", "-"), exc.reason) from None
        raise


MAX_SEED = 2**63 - 1
"""The largest ``--seed`` (numpy's generators take any integer >= 0; a seed is stored in
summary.json, where a 64-bit integer is what every reader keeps exactly)."""


def check_seed(value: int | None, option: str = "--seed") -> None:
    """A random seed: an integer within [0, 2**63 - 1] (numpy refuses a negative one, only
    when the first random number is drawn: after the gait solve)."""
    if value is not None and not 0 <= value <= MAX_SEED:
        shown = value if abs(value) < 10**20 else ("-" if value < 0 else "") + "1e20 or more"
        raise ConfigError(option, f"must be an integer within [0, 2**63 - 1], got {shown}")


def add_config_options(parser) -> None:
    """``--config FILE`` and repeatable ``--set KEY=VALUE`` (applied on top of the file)."""
    parser.add_argument(
        "--config", metavar="FILE", help="TOML configuration (see `slipgait config --default`)"
    )
    parser.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override one configuration key on top of --config, e.g. links.torso.mass=1.0 or "
        "simulation.engine=reference (repeatable; VALUE is a TOML value)",
    )
