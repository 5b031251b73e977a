"""Options shared by the commands."""

from __future__ import annotations

import math

from slipgait.errors import ConfigError

__all__ = ["add_config_options", "check_count", "check_finite"]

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
