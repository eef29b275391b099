"""Where the SUMO binaries of the eclipse-sumo wheel live, and which SUMO version this is.

No SUMO_HOME is needed: the pip wheel brings SUMO and says where it is.
"""

from __future__ import annotations

import os
import shutil
from importlib import metadata

from .caches import cache
from .errors import SumoError


@cache(maxsize=None)
def sumo_home() -> str:
    """The SUMO installation directory (the eclipse-sumo wheel's, else $SUMO_HOME)."""
    try:
        import sumo  # the eclipse-sumo wheel

        return sumo.SUMO_HOME
    except ImportError:  # pragma: no cover - only without the wheel
        home = os.environ.get("SUMO_HOME")
        if not home:
            raise SumoError("SUMO not found: install the 'eclipse-sumo' package") from None
        return home


@cache(maxsize=None)
def tool_path(name: str) -> str:
    """Absolute path of a SUMO binary such as 'netconvert', 'polyconvert' or 'sumo'."""
    candidate = os.path.join(sumo_home(), "bin", name)
    if os.path.isfile(candidate) and os.access(candidate, os.X_OK):
        return candidate
    found = shutil.which(name)
    if found:
        return found
    raise SumoError(f"SUMO binary {name!r} not found under {sumo_home()}")


@cache(maxsize=None)
def _wheel_version(*dists: str) -> str:
    for dist in dists:
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            continue
    return "unknown"


def sumo_version() -> str:
    """The version of the SUMO that runs the simulations, e.g. '1.28.0': the libsumo wheel's
    (its metadata), else the eclipse-sumo wheel's. The two wheels are released apart, so they
    can differ; a run's row and a sweep's provenance name the simulator."""
    return _wheel_version("libsumo", "eclipse-sumo")


def tools_version() -> str:
    """The version of SUMO's binaries (netconvert, polyconvert): the eclipse-sumo wheel's, else
    the libsumo wheel's. A built network's meta.json names it."""
    return _wheel_version("eclipse-sumo", "libsumo")
