"""Every process-wide cache of the package, in one registry with a way to list and clear them.

The caches keep what is the same for every episode of a worker: a network read from disk, its
conflict zones, overlap tables and gates per route, the visibility engine's fixed tables. They
hold only values computed from their arguments (never a result that depends on the order of
calls), so clearing them changes no result, only the time the next call takes. A module makes
a cache with :func:`cache` (instead of ``functools.lru_cache``) or, for state of another shape,
registers its clearing function with :func:`register`; :func:`names` lists them and
:func:`clear_all` empties them (tests use both).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

_CLEARERS: dict[str, Callable[[], None]] = {}


def register(name: str, clear: Callable[[], None]) -> None:
    """Register a cache by its dotted name (``module.function``) and its clearing function."""
    if name in _CLEARERS:
        raise ValueError(f"cache {name!r} is registered twice")
    _CLEARERS[name] = clear


def cache(maxsize: int) -> Callable[[F], F]:
    """``functools.lru_cache(maxsize)``, registered under the function's dotted name."""

    def wrap(fn: F) -> F:
        cached = functools.lru_cache(maxsize=maxsize)(fn)
        register(f"{fn.__module__}.{fn.__qualname__}", cached.cache_clear)
        return cached  # type: ignore[return-value]

    return wrap


def names() -> list[str]:
    """The dotted names of every cache registered so far (modules register on import)."""
    return sorted(_CLEARERS)


def clear_all() -> None:
    """Empty every registered cache."""
    for clear in _CLEARERS.values():
        clear()
