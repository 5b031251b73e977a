"""``slipgait config``: print the configuration schema with its defaults."""

from __future__ import annotations

import argparse
import sys

from slipgait.io.config import default_config_toml, load_config


def register(sub) -> None:
    p = sub.add_parser(
        "config",
        help="print the default configuration (TOML) or check a file",
        description="Print the full default configuration as TOML (the schema that --config "
        "reads, every parameter with its unit), or validate a configuration file.",
    )
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--default", action="store_true", help="print the default configuration")
    g.add_argument("--check", metavar="FILE", help="validate FILE and report the first error")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.default:
        sys.stdout.write(default_config_toml())
        return 0
    load_config(args.check)
    print(f"{args.check}: ok")
    return 0
