"""The SUMO export replays the run exactly (issue "Hardening, round two"): in the plain ``sumo``
binary, every vehicle is where the run had it, at every step, also where several vehicles start
on one lane (SUMO's own insertion checks once delayed the followers by a step, and the
fcd-replay device then kept them a step behind for the whole replay).
"""

from __future__ import annotations

import collections
import math
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from sumo_bireach.config import Config
from sumo_bireach.network import load_roadmap
from sumo_bireach.runner.episode.loop import run_episode
from sumo_bireach.scenario import generate_scenario
from sumo_bireach.sim.export import FCD_FILE, SUMOCFG, export_sumo, fcd_args
from sumo_bireach.sumo_tools import tool_path

ROOT = Path(__file__).resolve().parents[1]
TOLERANCE_M = 0.01

Key = tuple[float, str]  # (SUMO time in s, vehicle id)


def _front_positions_m(fcd_path: Path) -> dict[Key, tuple[float, float]]:
    """Every vehicle's front-bumper position (SUMO's x, y) at every step of an FCD file."""
    out = {}
    for ts in ET.parse(fcd_path).getroot().iter("timestep"):
        t_s = round(float(ts.get("time")), 3)
        for v in ts.iter("vehicle"):
            out[(t_s, v.get("id"))] = (float(v.get("x")), float(v.get("y")))
    return out


def _run_positions_m(steps, t0_s: float) -> dict[Key, tuple[float, float]]:
    """The run's own vehicles (the loop's snapshots) as front-bumper positions at SUMO times."""
    out = {}
    for step in steps:
        snap = step.snapshot
        for st in (snap.ego, *snap.others):
            half_m = 0.5 * st.length_m
            out[(round(t0_s + snap.t_s, 3), st.vehicle_id)] = (
                st.x_m + half_m * math.cos(st.heading_rad),
                st.y_m + half_m * math.sin(st.heading_rad))
    return out


def _crowded_lanes(rm, sc) -> dict[str, list[str]]:
    """The departure lanes on which two or more of the scenario's others start."""
    by_lane = collections.defaultdict(list)
    for o in sc.others:
        lane_id, _pos = rm.movements[o.movement_id].lane_position(o.depart_front_s_m)
        by_lane[lane_id].append(o.vehicle_id)
    return {lane: ids for lane, ids in by_lane.items() if len(ids) >= 2}


# Scenarios with several others starting on one lane, found by generating scenarios on these
# networks: the (three on one lane, the followers 12 m apart), four on one lane, later
# departures from an arm's start behind others, overlapping starts (the others never interact).
CASES = [
    ("synthetic", 7, 4),
    ("synthetic", 0, 20),
    ("synthetic", 7, 14),
    ("austin-152393442", 0, 8),
    ("austin-152393442", 0, 36),
    ("helsinki-25291537", 0, 8),
    ("helsinki-25291537", 0, 24),
]


@pytest.mark.sumo
@pytest.mark.parametrize("network, seed, index", CASES)
def test_the_replay_puts_every_vehicle_where_the_run_had_it(tmp_path, network, seed, index):
    config = Config()
    rm = load_roadmap(ROOT / "networks" / network, config.world)
    sc = generate_scenario(rm, seed, index, config)
    assert _crowded_lanes(rm, sc), "the case must start several vehicles on one lane"
    res = run_episode(rm, sc, "naive", config, record=True,
                      sumo_extra_args=fcd_args(tmp_path / FCD_FILE))
    assert res.row["outcome"] != "error", res.row["error"]
    export_sumo(sc, rm, config, tmp_path, float(res.row["sim_time_s"]))
    replay_fcd = tmp_path / "replay.fcd.xml"
    p = subprocess.run([tool_path("sumo"), "-c", str(tmp_path / SUMOCFG), "--fcd-output",
                        str(replay_fcd), "--precision", "6", "--no-step-log", "true",
                        "--no-warnings", "true"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    run_fcd = _front_positions_m(tmp_path / FCD_FILE)
    t0_s = min(t for t, vid in run_fcd if vid == "ego")  # the run's clock starts with the ego
    run = _run_positions_m(res.steps, t0_s)
    replay = _front_positions_m(replay_fcd)
    assert {vid for _, vid in run} == {"ego", *(o.vehicle_id for o in sc.others)}
    worst_m = {}  # per vehicle, its largest distance from the run, at every replayed step
    for key in run.keys() & replay.keys():
        (x_m, y_m), (rx_m, ry_m) = run[key], replay[key]
        worst_m[key[1]] = max(worst_m.get(key[1], 0.0), math.hypot(rx_m - x_m, ry_m - y_m))
    assert max(worst_m.values()) < TOLERANCE_M, worst_m
    late = sorted(k for k in run if k not in replay)
    assert not late, f"not in the replay at the run's time (inserted late): {late[:5]}"
