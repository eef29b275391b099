"""Small numpy helpers shared by the hot paths (the visibility engine, DBSCAN)."""

from __future__ import annotations

import numpy as np

from .caches import register

_RAMP = np.arange(0, dtype=np.intp)


def ramp(n: int) -> np.ndarray:
    """A read-only view of ``np.arange(n)`` (intp), from a cached array grown on demand: the
    per-step callers need an index ramp every step and should not build one each time."""
    global _RAMP
    if len(_RAMP) < n:
        grown = np.arange(max(n, 2 * len(_RAMP), 1 << 14), dtype=np.intp)
        grown.setflags(write=False)
        _RAMP = grown
    return _RAMP[:n]


def _clear_ramp() -> None:
    global _RAMP
    _RAMP = np.arange(0, dtype=np.intp)


register(f"{__name__}.ramp", _clear_ramp)
