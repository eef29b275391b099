"""The process-wide caches: all of them in the one registry, and clearing them changes no result."""

from __future__ import annotations

import importlib
import pkgutil
import re
from pathlib import Path

import numpy as np
import pytest

import sumo_bireach
from sumo_bireach import caches
from sumo_bireach.config import Config
from sumo_bireach.network import cached_roadmap
from sumo_bireach.planners.shared.conflicts import zones_for_route
from sumo_bireach.planners.shared.gates import gates_for_route

PKG = Path(sumo_bireach.__file__).parent
SYNTHETIC = PKG.parent / "networks" / "synthetic"


def _import_all() -> None:
    for mod in pkgutil.walk_packages([str(PKG)], "sumo_bireach."):
        if mod.name.endswith("cli") or ".viz" in mod.name:
            continue  # matplotlib's backend choice belongs to the caller
        importlib.import_module(mod.name)


@pytest.mark.unit
def test_no_cache_outside_the_registry():
    """A wrong program: a module that caches with functools directly, or a global it grows."""
    for path in PKG.rglob("*.py"):
        if path.name == "caches.py":
            continue
        text = path.read_text()
        assert not re.search(r"lru_cache|functools\.cache\b|@cache\b(?!\()", text), path
    _import_all()
    found = caches.names()
    # every decorated function shows up under its own module's dotted name
    for path in PKG.rglob("*.py"):
        mod = ".".join(path.relative_to(PKG.parent).with_suffix("").parts)
        for fn in re.findall(r"@cache\(maxsize=\w+\)\n(?:@\w+.*\n)*def (\w+)", path.read_text()):
            assert f"{mod}.{fn}" in found, (mod, fn)
    assert "sumo_bireach._arrays.ramp" in found
    assert len(found) >= 15


@pytest.mark.sumo
def test_clearing_the_caches_changes_no_result():
    cfg = Config()
    rm = cached_roadmap(SYNTHETIC, cfg.world)
    route = rm.movements["S2C_0>C2N_0"]
    zones = zones_for_route(rm, route, 4.5, 1.8, 4.5, 1.8)
    gates = gates_for_route(rm, route, 4.5, 1.8, 4.5, 1.8, 0.3)
    assert zones_for_route(rm, route, 4.5, 1.8, 4.5, 1.8) is zones  # cached: the same object
    caches.clear_all()
    rm2 = cached_roadmap(SYNTHETIC, cfg.world)
    assert rm2 is not rm  # the network was read again
    route2 = rm2.movements["S2C_0>C2N_0"]
    zones2 = zones_for_route(rm2, route2, 4.5, 1.8, 4.5, 1.8)
    gates2 = gates_for_route(rm2, route2, 4.5, 1.8, 4.5, 1.8, 0.3)
    assert zones2 is not zones and len(zones2) == len(zones)
    for a, b in zip(zones, zones2, strict=True):
        assert a.other.movement_id == b.other.movement_id
        np.testing.assert_array_equal(a.ego_s, b.ego_s)
        np.testing.assert_array_equal(a.match_s, b.match_s)
    for a, b in zip(gates, gates2, strict=True):
        assert (a.clear_s, a.other_in_s, a.other_last_s, a.merge) == \
            (b.clear_s, b.other_in_s, b.other_last_s, b.merge)
        np.testing.assert_array_equal(a.table.lo, b.table.lo)


@pytest.mark.unit
def test_a_name_registers_once():
    caches.register("tests.test_caches.once", lambda: None)
    with pytest.raises(ValueError, match="twice"):
        caches.register("tests.test_caches.once", lambda: None)
