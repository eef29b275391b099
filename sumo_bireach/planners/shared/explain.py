"""An explanation (``Command.explain``) whose costly entries are computed on first access: the
map coordinates of particles and phantoms are for figures and ``--explain``, not the command."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from typing import Any


class LazyExplain(Mapping):
    """A read-only mapping of ``values`` and of ``lazy`` entries, each computed (once) when it
    is first read; keys in the order given, the lazy ones after the others when not listed in
    ``order``."""

    def __init__(self, values: dict[str, Any], lazy: dict[str, Callable[[], Any]],
                 order: tuple[str, ...] = ()) -> None:
        self._values, self._lazy = values, lazy
        self._keys = tuple(dict.fromkeys((*order, *values, *lazy)))

    def __getitem__(self, key: str) -> Any:
        if key not in self._values:
            if key not in self._lazy:
                raise KeyError(key)
            self._values[key] = self._lazy.pop(key)()
        return self._values[key]

    def __contains__(self, key: object) -> bool:  # without computing the entry
        return key in self._values or key in self._lazy

    def __iter__(self) -> Iterator[str]:
        return iter(self._keys)

    def __len__(self) -> int:
        return len(self._keys)
