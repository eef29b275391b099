"""Planner names -> classes, imported lazily so a missing optional planner never breaks the rest."""

from __future__ import annotations

import importlib

from ..errors import InputError
from .base import Planner

# name -> (module, class). The order is the order of reports.
KNOWN = {
    "bireach": ("bireach", "BireachPlanner"),
    "bireach-plus": ("bireach_plus", "BireachPlusPlanner"),
    "leading-edge": ("leading_edge", "LeadingEdgePlanner"),
    "occluded-particles": ("occluded_particles", "OccludedParticlesPlanner"),
    "naive": ("naive", "NaivePlanner"),
    "oracle": ("oracle", "OraclePlanner"),
}


def available() -> list[str]:
    """Names of the planners that are implemented in this installation."""
    out = []
    for name, (mod, _) in KNOWN.items():
        if importlib.util.find_spec(f"{__package__}.{mod}") is not None:
            out.append(name)
    return out


def planner_source(cls: type | None, name: str) -> str:
    """Where a planner's code comes from, for result rows: ``sumo-bireach VERSION`` for the
    built-in ones, else ``module:Class (distribution VERSION)`` (the distribution that installed
    the module, when there is one)."""
    from importlib import metadata

    from .. import __version__

    if cls is None:
        try:
            cls = planner_class(name)
        except InputError:
            return ""
    module = cls.__module__
    if module == __package__ or module.startswith(__package__ + "."):
        return f"sumo-bireach {__version__}"
    top = module.split(".")[0]
    dists = metadata.packages_distributions().get(top, [])
    where = ""
    if dists:
        try:
            where = f" ({dists[0]} {metadata.version(dists[0])})"
        except metadata.PackageNotFoundError:  # pragma: no cover
            where = f" ({dists[0]})"
    return f"{module}:{cls.__qualname__}{where}"


def planner_class(name: str) -> type[Planner]:
    """The class for a planner name, or an InputError listing the available ones."""
    if name not in KNOWN or name not in available():
        raise InputError(f"unknown planner {name!r} (available: {', '.join(available())})")
    mod, cls = KNOWN[name]
    return getattr(importlib.import_module(f"{__package__}.{mod}"), cls)
