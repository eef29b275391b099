"""The compiled loops (numba): ``warm_up_compiled`` loads every one of them with the argument
types the simulations pass, so that a sweep's worker, warmed up before its clock starts,
compiles nothing in its first timed simulation."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

import sumo_bireach

ROOT = Path(__file__).resolve().parents[1]
PKG = Path(sumo_bireach.__file__).parent

# every module with compiled loops, and the loops the package calls from Python
COMPILED = {
    # (_np_min is compiled into _star, point_visible into _visible, _window_edges and
    # _weigh_zones)
    "sumo_bireach.geometry.visibility": ("_star", "_visible"),
    # (rect_pair_overlaps is compiled into _overlap_hull; _point_segment, _segments_cross and
    # _in_or_on into quad_distances)
    "sumo_bireach.geometry.footprint": ("quad_distances",),
    # (_visible_fraction is compiled into _weigh_zones)
    "sumo_bireach.planners.shared.reachability": ("_states_pairs", "_weigh_zones"),
    "sumo_bireach.planners.shared.particles": ("_transition", "_weigh_resample", "_exponent",
                                                "_command_ascending", "_lowest_mean",
                                                "_command_of_sorted"),
    # (neighbour_ranges and its within_bound are compiled into both)
    "sumo_bireach.planners.shared.dbscan1d": ("ascending_labels", "sorted_labels"),
    "sumo_bireach.planners.occluded_particles": ("_count", "_hidden_stretches",
                                                  "_place", "_states"),
    # (prepare_clear and row_clear are compiled into _clear and leading_edge's _admissible)
    "sumo_bireach.planners.shared.gates": ("_clear",),
    "sumo_bireach.planners.shared.lane_visibility": ("_window_edges",),
    # (plan_row, _braking_at, _candidate_clear and _candidate_behind are compiled into the
    # three that use them)
    "sumo_bireach.planners.leading_edge": ("_admissible", "_leader_safe", "_insert_ascending",
                                           "_first_admissible"),
    "sumo_bireach.planners.bireach_plus": ("_first_step", "_braking", "_go_plan",
                                           "_closest"),
    "sumo_bireach.planners.shared.overlap": ("_overlap_hull", "_sparse_tables"),
}

# In a fresh process: warm up, count each loop's compiled signatures, run every built-in
# planner on a real network in both traffic models, count again.
_SCRIPT = """
import importlib, json, sys
from dataclasses import replace
from sumo_bireach.config import Config, TrafficModel
from sumo_bireach.network import cached_roadmap
from sumo_bireach.planners.registry import KNOWN, warm_up_compiled
from sumo_bireach.runner.episode.loop import run_episode
from sumo_bireach.scenario import generate_scenario

compiled = json.loads(sys.argv[2])
warm_up_compiled()
def signatures():
    return {f"{m}.{f}": len(getattr(importlib.import_module(m), f).signatures)
            for m, fs in compiled.items() for f in fs}
before = signatures()
outcomes = []
for model in ("constant", "sumo"):
    cfg = Config()
    cfg = replace(cfg, traffic=replace(cfg.traffic, model=TrafficModel(model)))
    rm = cached_roadmap(sys.argv[1], cfg.world)
    for planner in KNOWN:
        row = run_episode(rm, generate_scenario(rm, 0, 3, cfg), planner, cfg).row
        outcomes.append(row["error"])
print(json.dumps({"before": before, "after": signatures(), "errors": outcomes}))
"""


@pytest.mark.sumo
def test_warm_up_covers_what_the_simulations_call():
    out = subprocess.run(
        [sys.executable, "-c", _SCRIPT, str(ROOT / "networks" / "austin-152388954"),
         json.dumps(COMPILED)], capture_output=True, text=True, check=True, cwd=ROOT)
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert not any(got["errors"])
    assert all(n >= 1 for n in got["before"].values())  # each loop was loaded by the warm-up
    assert got["after"] == got["before"]  # and no simulation compiled another variant


@pytest.mark.unit
def test_every_module_with_compiled_loops_is_listed():
    """A new compiled loop must join COMPILED above (and warm_up_compiled)."""
    users = set()
    for path in PKG.rglob("*.py"):
        if "@numba.njit" in path.read_text():
            parts = path.relative_to(PKG.parent).with_suffix("").parts
            users.add(".".join(parts))
    assert users == set(COMPILED)
