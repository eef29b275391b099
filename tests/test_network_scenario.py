"""The synthetic network as a road map, and seeded scenarios on it."""

from __future__ import annotations

import numpy as np
import pytest
from rebuilt_files import assert_rebuilt

from sumo_bireach.config import Config
from sumo_bireach.errors import InputError
from sumo_bireach.netbuild.synthetic import build_synthetic
from sumo_bireach.network import load_roadmap
from sumo_bireach.scenario import generate_scenario, read_scenario

pytestmark = pytest.mark.unit


def test_synthetic_map_has_four_arms_and_twelve_movements(rm):
    assert sorted(rm.incoming_edges) == ["E2C", "N2C", "S2C", "W2C"]
    assert len(rm.movements) == 12
    for e in rm.incoming_edges:
        dirs = sorted(m.direction for m in rm.edge_movements(e).values())
        assert dirs == ["left", "right", "straight"]
    for m in rm.movements.values():
        assert m.stop_s == pytest.approx(100.0)  # arms are 100 m from dead end to junction
        assert m.length - m.exit_s == pytest.approx(100.0)
        # the path is continuous: every lane starts where the previous ended
        for lane_id in m.lanes:
            start = rm.lanes[lane_id].path.points[0]
            np.testing.assert_allclose(m.path.xy(m.lane_offsets[lane_id]), start, atol=1e-6)


def test_buffer_occluders_closed_form(rm):
    # 210 m square minus two crossing 7 m roads widened by 2 m on each side (11 m strips);
    # the junction's rounded corners only add a few square metres of road.
    strips = 2 * 210 * 11 - 11 * 11
    assert rm.occluders.area == pytest.approx(210 * 210 - strips, rel=2e-3)
    assert rm.occluders.intersection(rm.surface.buffer(1.99)).area < 1e-6
    assert rm.occluders.distance(rm.surface) == pytest.approx(2.0, abs=0.01)


def test_synthetic_generator_is_byte_identical(tmp_path, synthetic_dir):
    out = build_synthetic(tmp_path / "syn")
    assert_rebuilt(out, synthetic_dir)


def test_scenarios_are_seeded_and_follow_the_spec(rm, cfg):
    seen_counts = set()
    for i in range(40):
        a = generate_scenario(rm, 3, i, cfg)
        assert a == generate_scenario(rm, 3, i, cfg)
        ego = rm.movements[a.ego.movement_id]
        assert a.ego.start_front_s_m == pytest.approx(ego.stop_s - 50.0)
        assert a.ego.goal_front_s_m == pytest.approx(ego.exit_s + 30.0)
        assert 1 <= len(a.others) <= 5
        seen_counts.add(len(a.others))
        for o in a.others:
            m = rm.movements[o.movement_id]
            assert m.from_edge != ego.from_edge
            assert 4.0 <= o.speed_mps <= 12.0 and 0.0 <= o.arrival_s <= 10.0
            # it reaches the stop line at its arrival time
            t_front = o.depart_front_s_m + o.speed_mps * (o.arrival_s - o.depart_s)
            assert t_front == pytest.approx(m.stop_s, abs=1e-5)
    assert seen_counts == {1, 2, 3, 4, 5}
    assert generate_scenario(rm, 3, 0, cfg) != generate_scenario(rm, 4, 0, cfg)


def test_short_arms_delay_the_departure(rm):
    cfg = Config().merged({"traffic": {"arrival_min_s": 9.5, "arrival_max_s": 10.0,
                                        "speed_min_mps": 11.5}})
    sc = generate_scenario(rm, 0, 1, cfg)
    for o in sc.others:  # 10 s at >= 11.5 m/s is farther than the 100 m arm
        assert o.depart_s > 0 and o.depart_front_s_m >= cfg.traffic.length_m - 1e-9
        assert round(o.depart_s / cfg.sim.step_s, 6) == round(o.depart_s / cfg.sim.step_s)


def test_scenario_toml_round_trip(rm, cfg, tmp_path):
    sc = generate_scenario(rm, 11, 5, cfg)
    f = tmp_path / "sub" / "s.toml"
    f.parent.mkdir()
    sc.write(f)
    assert "network_path = \"../" in f.read_text()  # relative, so the file can be moved along
    back = read_scenario(f)
    assert back.ego == sc.ego and back.others == sc.others
    assert (back.network, back.root_seed, back.index) == (sc.network, 11, 5)


def test_bad_network_folders(tmp_path):
    with pytest.raises(InputError, match="not found"):
        load_roadmap(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="meta.json"):
        load_roadmap(tmp_path / "empty")
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "meta.json").write_text('{"junction_id": "C"}')
    (bad / "net.net.xml.gz").write_bytes(b"this is not gzip")
    with pytest.raises(InputError, match="not a readable SUMO network"):
        load_roadmap(bad)


def test_planner_stream_is_not_the_scenario_stream(rm, cfg):
    sc = generate_scenario(rm, 3, 0, cfg)
    scenario_stream = np.random.default_rng(sc.seed_sequence.spawn(1)[0]).random(4)
    assert not np.allclose(sc.component_rng(0).random(4), scenario_stream)
    assert np.array_equal(sc.component_rng(0).random(4), sc.component_rng(0).random(4))
