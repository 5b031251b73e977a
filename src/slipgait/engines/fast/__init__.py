"""The compiled engine ``"fast"``: numba kernels, a compiled DOP853 and the backend.

:class:`~slipgait.engines.fast.backend.CompiledEngine` implements the engine contract of
:mod:`slipgait.hybrid.engine` (registered in :mod:`slipgait.engines`); the reference engine
(numpy kernels, scipy's ``solve_ivp``) is :mod:`slipgait.engines.reference`.

numba caches the compiled kernels beside their sources (``cache=True``), but it checks only
the source file of each compiled function, while these kernels inline code of
``models/chain.py``, ``models/geometry.py``, ``slip/model.py``, ``control/flight.py``, the
layouts and guard table of ``hybrid/`` and each other.  So on import the cached kernels of this
package are dropped when any of those files (or scipy, whose DOP853 coefficients are compiled
in) has changed since they were cached (:func:`_refresh_cache`).
"""

from __future__ import annotations

from pathlib import Path

from slipgait.runtime import refresh_kernel_cache

__all__ = ["CompiledEngine"]

_HERE = Path(__file__).resolve().parent
_PKG = _HERE.parent.parent
_SOURCES = (
    _HERE / "kernels.py",
    _HERE / "integrate.py",
    _HERE / "backend.py",
    _PKG / "models" / "chain.py",
    _PKG / "models" / "geometry.py",
    _PKG / "slip" / "model.py",
    _PKG / "control" / "flight.py",
    _PKG / "models" / "layout.py",
    _PKG / "hybrid" / "guards.py",
)


def _refresh_cache() -> None:
    """Delete this package's numba cache files if a source they depend on has changed."""
    import numba
    import scipy

    refresh_kernel_cache(
        _SOURCES, _HERE / "__pycache__", "fast-kernels.stamp", ("kernels", "integrate", "backend"),
        f"{scipy.__version__} {numba.__version__}",
    )  # fmt: skip


_refresh_cache()

from slipgait.engines.fast.backend import CompiledEngine  # noqa: E402
