"""``python -m slipgait``: same as the ``slipgait`` console script."""

from slipgait.cli import run

run()
