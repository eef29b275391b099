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
def sumo_version() -> str:
    """The SUMO version string, e.g. '1.28.0' (from the installed wheel's metadata)."""
    for dist in ("eclipse-sumo", "libsumo"):
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            continue
    return "unknown"
