"""Planner names -> classes, imported lazily so a missing optional planner never breaks the rest.

Three kinds of names: the built-in planners (:data:`KNOWN`); planners that installed packages
register under the entry-point group ``sumo_bireach.planners`` (``name = "module:Class"``); and
``package.module:Class`` for any importable class (a planner of one's own, not installed).
"""

from __future__ import annotations

import importlib
import importlib.util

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


ENTRY_POINT_GROUP = "sumo_bireach.planners"


def warm_up_compiled() -> None:
    """Load the compiled loops (numba) of the visibility engine and the built-in planners, so
    that a process pays for them before its first simulation is timed: from numba's cache in a
    few tenths of a second, or compiled (some seconds) the first time on a machine."""
    from ..geometry import footprint, visibility
    from . import bireach_plus, leading_edge, occluded_particles
    from .shared import dbscan1d, gates, lane_visibility, overlap, particles, reachability

    for module in (visibility, footprint, reachability, particles, dbscan1d, occluded_particles,
                   gates, lane_visibility, leading_edge, overlap, bireach_plus):
        module.warm_up()


def installed() -> dict[str, str]:
    """Planners that installed packages register: name -> "module:Class" (entry points of the
    group ``sumo_bireach.planners``), the built-in names excepted."""
    from importlib import metadata

    out = {}
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        if ep.name not in KNOWN:
            out[ep.name] = ep.value
    return dict(sorted(out.items()))


def available() -> list[str]:
    """Names of the planners of this installation: the built-in ones, then the installed ones."""
    out = []
    for name, (mod, _) in KNOWN.items():
        if importlib.util.find_spec(f"{__package__}.{mod}") is not None:
            out.append(name)
    return out + list(installed())


def _import_spec(spec: str) -> type:
    mod_name, _, cls_name = spec.partition(":")
    if not mod_name or not cls_name:
        raise InputError(f"planner {spec!r}: expected package.module:Class")
    try:
        obj = importlib.import_module(mod_name)
        for part in cls_name.split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError) as exc:
        raise InputError(f"planner {spec!r} cannot be imported: {exc}") from None
    except Exception as exc:  # noqa: BLE001 - an outside module may fail any way on import
        raise InputError(f"planner {spec!r} failed on import: {type(exc).__name__}: {exc}"
                         ) from None
    return obj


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
    """The class for a planner name (built-in, installed, or ``module:Class``), or an
    InputError listing the available ones."""
    if ":" in name:
        cls = _import_spec(name)
    elif name in KNOWN and importlib.util.find_spec(f"{__package__}.{KNOWN[name][0]}"):
        mod, attr = KNOWN[name]
        return getattr(importlib.import_module(f"{__package__}.{mod}"), attr)
    elif spec := installed().get(name):
        cls = _import_spec(spec)
    else:
        raise InputError(f"unknown planner {name!r} (available: {', '.join(available())}; "
                         "or package.module:Class)")
    if not (isinstance(cls, type) and issubclass(cls, Planner)):
        raise InputError(f"planner {name!r}: {cls!r} is not a subclass of "
                         "sumo_bireach.api.Planner")
    return cls
