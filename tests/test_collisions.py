"""How collisions are classified, and a real collision rerun and described."""

from __future__ import annotations

import math

import pytest

from sumo_bireach.runner.analysis.collisions import (
    CollisionFacts,
    collision_facts,
    collision_kind,
    facts_markdown,
)


@pytest.mark.unit
@pytest.mark.parametrize(("ego", "other", "kind"), [
    # ego heading east at the origin
    (((0.0, 0.0), 0.0), ((-6.0, 0.3), 0.1), "hit from behind"),
    (((0.0, 0.0), 0.0), ((6.0, -0.3), -0.1), "ran into the other"),
    (((0.0, 0.0), 0.0), ((2.0, -3.0), math.pi / 2), "crossing"),
    (((0.0, 0.0), 0.0), ((5.0, 0.0), math.pi), "crossing"),  # head-on is not a rear-end
    # headings either side of ±pi are the same way: the wrap must not make them opposite
    (((0.0, 0.0), math.radians(179.0)), ((4.0, 0.0), math.radians(-179.0)), "hit from behind"),
    # just inside and just outside the 45° same-way limit
    (((0.0, 0.0), 0.0), ((-5.0, 0.0), math.radians(44.0)), "hit from behind"),
    (((0.0, 0.0), 0.0), ((-5.0, 0.0), math.radians(46.0)), "crossing"),
])
def test_collision_kind(ego, other, kind):
    assert collision_kind(ego[0], ego[1], other[0], other[1]) == kind


@pytest.mark.unit
def test_facts_table_counts_each_kind_and_late_sightings():
    f = [CollisionFacts("n", 0, "bireach", "crossing", 0.0, 3.0, 30.0),
         CollisionFacts("n", 1, "bireach", "hit from behind", 4.0, 0.5, 10.0),
         CollisionFacts("n", 2, "bireach", "crossing", 2.0, None, None)]
    md = facts_markdown(f, ["bireach", "naive"]).splitlines()
    # 3 collisions: 1 from behind, 0 ran into, 2 crossing; 1 standing; median of 3.0 and 0.5;
    # two seen late (0.5 s, never); median distance of 30 and 10
    assert md[2] == "| bireach | 3 | 1 | 0 | 2 | 1 | 1.8 | 2 | 20.0 |"
    assert md[3] == "| naive | 0 | 0 | 0 | 0 | 0 | – | 0 | – |"


@pytest.mark.sumo
def test_a_real_collision_is_rerun_and_described(synthetic_dir, cfg):
    # synthetic scenario 24 (root seed 0): naive, turning left, meets o4 at 10.7 s
    row = {"network": "synthetic", "scenario_index": "24", "root_seed": "0",
           "planner": "naive", "collision_other": "o4", "collision_time_s": "10.7"}
    f = collision_facts(synthetic_dir, row, cfg)
    assert f.kind == "crossing"  # a left turn across the oncoming lane
    assert f.first_seen_before_s is not None and 0.0 < f.first_seen_before_s <= 10.7
    # it was first seen inside the sensor disc (centre distance less than range + a car)
    assert 0.0 < f.first_seen_distance_m < cfg.sensor.range_m + 5.0
    with pytest.raises(ValueError, match="not a collision with 'o1'"):
        collision_facts(synthetic_dir, {**row, "collision_other": "o1"}, cfg)
