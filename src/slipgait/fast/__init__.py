"""The compiled fast path of the hop: kernels, integrator and hop, checked against the reference.

``SimulationOptions(engine="fast")`` makes the library's entry points (``simulate_stance``,
``simulate_flight`` and so ``simulate_hop``; ``plan_end_residual``) run here; the reference
path (numpy kernels, scipy's ``solve_ivp``) stays as ``engine="reference"``.

numba caches the compiled kernels beside their sources (``cache=True``), but it checks only
the source file of each compiled function, while these kernels inline code of
``models/chain.py``, ``geometry.py``, ``slip/model.py`` and each other.  So on import the
cached kernels of this package are dropped when any of those files (or scipy, whose DOP853
coefficients are compiled in) has changed since they were cached (:func:`_refresh_cache`).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

__all__ = [
    "simulate_hop_fast",
    "simulate_stance_fast",
    "simulate_flight_fast",
    "plan_end_residual_fast",
    "plan_end_residuals",
    "warm_up",
]

_HERE = Path(__file__).resolve().parent
_SOURCES = (
    _HERE / "kernels.py",
    _HERE / "integrate.py",
    _HERE / "hop.py",
    _HERE.parent / "models" / "chain.py",
    _HERE.parent / "geometry.py",
    _HERE.parent / "slip" / "model.py",
)


def _refresh_cache() -> None:
    """Delete this package's numba cache files if a source they depend on has changed."""
    import numba
    import scipy

    digest = hashlib.sha256(f"{scipy.__version__} {numba.__version__}".encode())
    for path in _SOURCES:
        try:
            digest.update(path.read_bytes())
        except OSError:
            return
    stamp = digest.hexdigest()
    cache = _HERE / "__pycache__"
    stamp_file = cache / "fast-kernels.stamp"
    try:
        if stamp_file.read_text() == stamp:
            return
    except OSError:
        pass
    try:
        cache.mkdir(exist_ok=True)
        for f in cache.iterdir():
            if f.suffix in (".nbi", ".nbc") and f.name.split(".")[0] in (
                "kernels",
                "integrate",
                "hop",
            ):
                f.unlink(missing_ok=True)
        tmp = stamp_file.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(stamp)
        os.replace(tmp, stamp_file)
    except OSError:  # a read-only install: numba falls back to its user cache directory
        pass


_refresh_cache()

from slipgait.fast.hop import (  # noqa: E402
    plan_end_residual_fast,
    plan_end_residuals,
    simulate_flight_fast,
    simulate_hop_fast,
    simulate_stance_fast,
    warm_up,
)
