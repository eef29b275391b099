"""The recreated Baseline-1 scenarios: geometry as SPEC §9 states it, files reproducible."""

from __future__ import annotations

from pathlib import Path

import pytest
import shapely
from rebuilt_files import assert_rebuilt

from sumo_bireach.config import Config
from sumo_bireach.netbuild.baseline1 import NAME, OVERRIDES, build_network, scenarios
from sumo_bireach.network import load_roadmap
from sumo_bireach.scenario import read_scenario

ROOT = Path(__file__).resolve().parents[1]
NET = ROOT / "scenarios" / "networks" / NAME

pytestmark = pytest.mark.unit


def test_network_and_scenario_files_are_reproducible(tmp_path):
    out = build_network(tmp_path / NAME)
    assert load_roadmap(out).name == NAME  # scenario seeds derive from this name
    assert_rebuilt(out, NET)
    for sc in scenarios(NET):
        committed = read_scenario(ROOT / "scenarios" / f"{NAME}-{sc.index}.toml")
        assert committed.network == NAME
        assert committed.ego == sc.ego and committed.others == sc.others
        assert committed.config_overrides == OVERRIDES


def test_one_square_occluder_3m_from_both_road_edges():
    rm = load_roadmap(NET, Config().merged(OVERRIDES).world)
    square = rm.occluders
    assert square.geom_type == "Polygon" and square.area == pytest.approx(900.0)
    minx, miny, maxx, maxy = square.bounds
    assert maxx == pytest.approx(-3.5 - 3.0) and maxy == pytest.approx(-3.5 - 3.0)
    # it stands ahead-left of the ego (coming from the south at x = +1.75)
    ego = rm.movements["S2C_0>C2N_0"]
    start = shapely.Point(ego.path.xy(ego.stop_s - 35.0))
    assert start.x > maxx and start.y < maxy


def test_scenario_timing():
    s1, s2 = [read_scenario(ROOT / "scenarios" / f"{NAME}-{i}.toml") for i in (1, 2)]
    assert s1.others == () and len(s2.others) == 1
    o = s2.others[0]
    assert o.movement_id.startswith("W2C") and o.speed_mps == 8.0
    # the other reaches its stop line when the ego would at its 9 m/s: 35 m / 9 m/s
    assert o.arrival_s == pytest.approx(35.0 / 9.0, abs=1e-6)
    assert o.depart_s == 0.0
    assert o.depart_front_s_m + 8.0 * o.arrival_s == pytest.approx(100.0, abs=1e-5)
    assert s2.ego.start_front_s_m == pytest.approx(65.0) and s2.ego.speed_mps == 9.0
