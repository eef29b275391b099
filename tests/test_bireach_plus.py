"""bireach-plus: the commitment gate on hand-made scenes (no buildings, the view set by the sensor
range), and in SUMO: it does not enter when the visible stretch is too short and does when it
is long enough, never stops inside a zone, and gets away from a faster follower."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from sumo_bireach.config import Config, Occluders, WorldConfig
from sumo_bireach.geometry.footprint import pairwise_overlap, rectangle_corners
from sumo_bireach.geometry.visibility import compute_visibility
from sumo_bireach.network import load_roadmap
from sumo_bireach.planners.base import EgoObs, Observation, VehicleObs
from sumo_bireach.planners.bireach_plus import BireachPlusPlanner
from sumo_bireach.planners.shared.gates import gates_for_route
from sumo_bireach.planners.shared.overlap import overlap_tables
from sumo_bireach.runner.episode.loop import run_episode
from sumo_bireach.scenario import EgoSpec, Scenario, timed_other

SYNTHETIC = Path(__file__).resolve().parents[1] / "networks" / "synthetic"
ROUTE = "S2C_0>C2N_0"  # straight from the south
RIGHT = "S2C_0>C2E_0"  # right turn from the south onto the east exit
NO_VEHICLES = np.zeros((0, 4, 2))


@pytest.fixture(scope="module")
def rm_open():
    return load_roadmap(SYNTHETIC, WorldConfig(occluders=Occluders.OSM))  # no buildings


def _cfg(range_m: float = 50.0) -> Config:
    return Config().merged({"sensor": {"range_m": range_m}})


def _entry(rm, cfg, route_id=ROUTE) -> float:
    """The first ego centre position at which a zone's footprints may overlap (the gate's
    view: others inflated by the margin)."""
    gates = gates_for_route(rm, rm.movements[route_id], 4.5, 1.8, 4.5, 1.8,
                            cfg.bireach_plus.margin_m)
    return min(g.table.ego_extent[0] for g in gates)


def _obs(rm, cfg, s_m: float, speed: float, route_id=ROUTE, observed=(), goal=None):
    route = rm.movements[route_id]
    xy, hd = route.path.vehicle_pose(s_m, 4.5)
    ego = EgoObs(s_m=s_m, speed_mps=speed, accel_mps2=0.0, x_m=float(xy[0]), y_m=float(xy[1]),
                 heading_rad=float(hd), length_m=4.5, width_m=1.8)
    vis = compute_visibility(xy, rm.occluder_segments, NO_VEHICLES, cfg.sensor.range_m, 1440)
    return Observation(t_s=0.0, step_s=0.1, ego=ego, route=route, roadmap=rm, visibility=vis,
                       observed=tuple(observed),
                       goal_front_s_m=goal if goal is not None else route.exit_s + 30.0)


def _plan(rm, cfg, obs, steps: int = 5):
    planner = BireachPlusPlanner(cfg, rm, obs.route, np.random.default_rng(0))
    for _ in range(steps):  # let the particle filter settle on the same observation
        cmd = planner.plan(obs)
    return cmd


@pytest.mark.unit
def test_at_the_zone_it_waits_when_the_view_is_short_and_goes_when_it_is_long(rm_open):
    """Standing 0.3 m before the first zone: with a 15 m sensor range a hidden car could reach
    the crossing before the ego clears it, so it creeps no further; with 80 m it commits."""
    short, long_ = _cfg(15.0), _cfg(80.0)
    s = _entry(rm_open, short) - 0.3
    cmd = _plan(rm_open, short, _obs(rm_open, short, s, 0.0))
    assert cmd.explain["mode"] == "creep"
    assert not cmd.explain["go_safe"].any()
    # a crawl, and one after which it can still stop before the zone
    assert cmd.accel_mps2 * 0.1 <= short.bireach_plus.creep_speed_mps + 1e-9
    chosen = cmd.explain["candidates"] == cmd.accel_mps2
    assert cmd.explain["stop_safe"][chosen].all()
    cmd = _plan(rm_open, long_, _obs(rm_open, long_, s, 0.0))
    assert cmd.explain["mode"] == "commit" and cmd.explain["go_safe"].any()
    assert cmd.accel_mps2 > 1.0


@pytest.mark.unit
def test_inside_a_zone_it_does_not_brake(rm_open):
    """In the middle of the crossing at 2 m/s with a short view: bireach's particles see risk
    everywhere and brake; bireach-plus keeps going, since stopping there only waits for a
    collision."""
    cfg = _cfg(15.0)
    cmd = _plan(rm_open, cfg, _obs(rm_open, cfg, 103.25, 2.0))
    assert cmd.explain["nominal"] < 0.0 and cmd.risk > 0.5
    assert cmd.explain["mode"] == "committed"
    assert cmd.accel_mps2 > 0.0


@pytest.mark.unit
def test_in_front_of_a_faster_follower_it_accelerates_away(rm_open):
    """Past the junction on the east exit at 8.5 m/s (u_d: +0.5 m/s²), a car 9 m behind it at
    12 m/s on the same lane, closing at 3.5 m/s: keeping to u_d would be a collision within
    about 1.5 s; it accelerates."""
    cfg = _cfg(50.0)
    route = rm_open.movements[RIGHT]
    s_e = route.exit_s + 8.0
    s_f = s_e - 9.0
    xy, hd = route.path.vehicle_pose(s_f, 4.5)
    lane, pos = route.lane_position(s_f + 2.25)
    follower = VehicleObs("o0", float(xy[0]), float(xy[1]), float(hd), 12.0, lane, pos, 4.5,
                          1.8)
    obs = _obs(rm_open, cfg, s_e, 8.5, RIGHT, observed=[follower])
    cmd = _plan(rm_open, cfg, obs)
    assert cmd.explain["mode"] == "escape"
    assert cmd.accel_mps2 >= 2.0
    alone = _plan(rm_open, cfg, replace(obs, observed=()))
    assert alone.accel_mps2 < 1.0  # u_d alone would not hurry


def _episode(rm, cfg, route_id=ROUTE, others=(), seed=0):
    m = rm.movements[route_id]
    ego = EgoSpec(route_id, m.stop_s - 50.0, 9.0, m.exit_s + 30.0)
    sc = Scenario(rm.name, str(rm.folder), seed, 0, ego, tuple(others))
    return run_episode(rm, sc, "bireach-plus", cfg, record=True)


@pytest.mark.sumo
def test_in_sumo_it_enters_only_with_a_long_enough_view_and_never_stops_inside(rm_open):
    short, long_ = _cfg(15.0), _cfg(80.0)
    res = _episode(rm_open, short)
    assert res.row["outcome"] == "timeout"
    entry = _entry(rm_open, short)
    assert max(st.ego.s_m for st in res.steps) < entry  # it never entered a zone
    assert max(st.ego.s_m for st in res.steps) > entry - 1.0  # but crept up to it
    res = _episode(rm_open, long_)
    assert res.row["outcome"] == "goal"
    route = rm_open.movements[ROUTE]
    gates = gates_for_route(rm_open, route, 4.5, 1.8, 4.5, 1.8, long_.bireach_plus.margin_m)
    inside = [st for st in res.steps
              if any(g.table.ego_extent[0] <= st.ego.s_m < g.clear_s for g in gates)]
    assert inside and min(st.ego.speed_mps for st in inside) > 1.0


@pytest.mark.sumo
@pytest.mark.parametrize("arrival_s, victim", [(10.0, "bireach"), (12.0, "naive")])
def test_in_sumo_a_faster_car_merging_behind_does_not_hit_it(rm_open, arrival_s, victim):
    """The ego turns right onto the east exit; a car from the west goes straight onto the same
    lane at 12 m/s and never yields. Timed to arrive behind the ego, it runs into bireach
    (which brakes under risk) or naive (which merges without looking back); bireach-plus gets
    away or lets it pass."""
    cfg = _cfg(50.0)
    other = timed_other(rm_open.movements["W2C_0>C2E_0"], "o0", 12.0, arrival_s, 4.5, 0.1)
    m = rm_open.movements[RIGHT]
    sc = Scenario(rm_open.name, str(rm_open.folder), 0, 0,
                  EgoSpec(RIGHT, m.stop_s - 50.0, 9.0, m.exit_s + 30.0), (other,))
    hit = run_episode(rm_open, sc, victim, cfg).row
    assert hit["outcome"] == "collision" and hit["collision_other"] == "o0"
    res = _episode(rm_open, cfg, RIGHT, [other])
    assert res.row["outcome"] == "goal", res.row


@pytest.mark.parametrize("sumo_pose", [True, pytest.param(False, marks=pytest.mark.xfail(
    strict=True, reason="the path-point pose misses SUMO's footprint on tight turns"))])
def test_gate_tables_hold_every_sumo_footprint_overlap(sumo_pose):
    """Where SUMO puts the two footprints (front on the lane, heading along the chord), any
    overlap with the other grown by the margin lies inside the gate table's interval, between
    its grid points too. The opposing left turns of austin-152393442 (a collision, standing,
    of the sweep before the tables took SUMO's pose: the other's corner was 1.0 m and 12.5°
    from the path-point footprint)."""
    rm = load_roadmap(SYNTHETIC.parent / "austin-152393442", WorldConfig())
    route = rm.movements["124953238_0>124953223#0_1"]
    margin = Config().bireach_plus.margin_m
    le, we, lo, wo = 4.5, 1.8, 4.5, 1.8
    tables = overlap_tables(rm, route, le, we, lo, wo, margin, sumo_pose=sumo_pose)
    assert any(t.zone.other.movement_id == "128248206_1>-124953238_0" for t in tables)
    checked = 0
    for tab in tables:
        # the table's rows (beyond them the corridors are more than a footprint apart), sampled
        # off its 0.25 m grid
        s_e = np.arange(tab.ego_s0, tab.ego_s0 + len(tab.lo) * 0.25, 0.07)
        s_o = np.arange(0.0, tab.zone.other.length, 0.07)
        e_xy, e_hd = route.path.vehicle_pose(s_e, le)
        o_xy, o_hd = tab.zone.other.path.vehicle_pose(s_o, lo)
        i, j = np.nonzero(np.hypot(*(e_xy[:, None] - o_xy[None]).transpose(2, 0, 1)) < 6.0)
        hit = pairwise_overlap(rectangle_corners(e_xy[i], e_hd[i], le, we),
                               rectangle_corners(o_xy[j], o_hd[j], lo + 2 * margin,
                                                 wo + 2 * margin))
        t_lo, t_hi = tab.lookup(s_e[i[hit]])
        assert np.all((t_lo <= s_o[j[hit]]) & (s_o[j[hit]] <= t_hi)), tab.zone.other.movement_id
        checked += int(hit.sum())
    assert checked > 1000


def test_a_stop_it_chooses_is_still_a_stop_at_the_next_step():
    """helsinki-1372470119, scenario 78 of root seed 0: creeping towards the second lane of a
    crossing arm, it once chose a stop that ended 0.4 mm short of that lane's zone; one step
    later not even the emergency stop stayed out, so it counted itself committed and drove in
    front of an observed car at 11 m/s. Every creep step must leave a stop for the next one."""
    from sumo_bireach.scenario import generate_scenario

    cfg = Config()
    rm = load_roadmap(SYNTHETIC.parent / "helsinki-1372470119", cfg.world)
    res = run_episode(rm, generate_scenario(rm, 0, 78, cfg), "bireach-plus", cfg, record=True)
    modes = [st.command.explain["mode"] for st in res.steps]
    assert "creep" in modes
    after_creep = {b for a, b in zip(modes, modes[1:], strict=False) if a == "creep"}
    assert "committed" not in after_creep, after_creep
    assert res.row["outcome"] != "collision"


def test_leading_edges_within_is_the_nearest_hidden_point_of_each_window(rm):
    """The gate's leading edges (one visibility call for all windows, their layout cached) are
    PathVisibility.leading_edge where the window covers the whole path upstream, and otherwise
    the downstream end of the nearest hidden cell in the window (its start if none is hidden),
    on the buffered synthetic map seen from points along every route."""
    from sumo_bireach.planners.shared.lane_visibility import leading_edges_within, path_visibility

    rng = np.random.default_rng(5)
    movements = list(rm.movements.values())
    kinds = set()
    for trial in range(60):
        ego = movements[trial % len(movements)]
        xy = ego.path.xy(np.array([rng.uniform(0.0, ego.length)]))[0]
        vis = compute_visibility(xy, rm.occluder_segments, NO_VEHICLES, 50.0, 1440)
        sel = [movements[i] for i in rng.integers(0, len(movements), 4)]
        s_b = [float(rng.uniform(0.0, m.length)) for m in sel]
        reach = float(rng.choice([8.0, 30.0, 1e4]))
        got = leading_edges_within(vis, sel, s_b, reach, 0.5)
        for mv, s, e in zip(sel, s_b, got, strict=True):
            pv = path_visibility(vis, mv, 0.5)
            if reach >= s:
                assert e == pv.leading_edge(s)
                kinds.add("whole")
                continue
            lo_k, hi_k = int(np.floor((s - reach) / 0.5)), int(np.ceil(s / 0.5))
            hidden = np.flatnonzero(~pv.visible[lo_k:hi_k])
            want = min((lo_k + hidden[-1] + 1) * 0.5, s) if len(hidden) else lo_k * 0.5
            assert e == want
            kinds.add("hidden" if len(hidden) else "clear")
    assert kinds == {"whole", "hidden", "clear"}
