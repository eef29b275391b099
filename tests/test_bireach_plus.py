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


# --- traffic that reacts: standing and yielding vehicles ------------------------------------


@pytest.mark.unit
def test_an_observed_track_is_constant_speed_or_speeds_up_to_its_cap():
    """The closed forms of observed_track: s + v t; and from (s, v) at a up to the cap, then
    the cap (continuous at the switch, never above the constant-speed-at-cap line)."""
    from sumo_bireach.planners.shared.gates import observed_track

    t = np.linspace(0.0, 7.0, 71)
    np.testing.assert_array_equal(observed_track((3.0, 2.0), t), 3.0 + 2.0 * t)
    o = observed_track((3.0, 1.0, 2.0, 5.0), t)  # reaches 5 m/s at t = 2 s, 3 + 1·2 + 4 = 9 m
    early = t <= 2.0
    np.testing.assert_allclose(o[early], 3.0 + t[early] + t[early] ** 2, atol=1e-12)
    np.testing.assert_allclose(o[~early], 9.0 + 5.0 * (t[~early] - 2.0), atol=1e-12)
    assert np.all(o <= 3.0 + 5.0 * t + 1e-12) and np.all(np.diff(o) > 0)


W_STRAIGHT, E_STRAIGHT, N_STRAIGHT = "W2C_0>C2E_0", "E2C_0>C2W_0", "N2C_0>C2S_0"


def _standing_at_line(rm, movement_id: str, vid: str) -> VehicleObs:
    """A vehicle standing with its front at its movement's stop line."""
    m = rm.movements[movement_id]
    xy, hd = m.path.vehicle_pose(m.stop_s - 2.25, 4.5)
    lane, pos = m.lane_position(m.stop_s - 0.01)
    return VehicleObs(vid, float(xy[0]), float(xy[1]), float(hd), 0.0, lane, pos, 4.5, 1.8)


def _shadowed(rm, cfg, obs: Observation) -> Observation:
    """``obs`` with its visibility computed with the observed vehicles' footprints (their
    shadows), as the loop computes it."""
    corners = np.array([rectangle_corners(np.array([[v.x_m, v.y_m]]), np.array([v.heading_rad]),
                                          v.length_m, v.width_m)[0] for v in obs.observed])
    vis = compute_visibility(np.array([obs.ego.x_m, obs.ego.y_m]), rm.occluder_segments,
                             corners.reshape(-1, 4, 2), cfg.sensor.range_m, 1440)
    return replace(obs, visibility=vis)


def _run_steps(planner, obs: Observation, seconds: float):
    cmd = None
    for k in range(int(round(seconds / obs.step_s)) + 1):
        cmd = planner.plan(replace(obs, t_s=k * obs.step_s))
    return cmd


@pytest.mark.unit
def test_a_vehicle_standing_at_its_line_while_the_ego_holds_the_junction_yields(rm_open):
    """The ego stands inside the junction, just short of its first zone, with a 25 m view;
    three vehicles stand at their stop lines (west, east, north) and shadow their lanes. At
    first the gate counts the hidden vehicles behind them (from behind each standing one, as
    it may start) and creeps; once they have stood for yield_after_s while the ego holds the
    junction, nothing can come past them, and it commits."""
    cfg = _cfg(25.0)
    foes = [_standing_at_line(rm_open, m, f"o{k}")
            for k, m in enumerate((W_STRAIGHT, E_STRAIGHT, N_STRAIGHT))]
    s = _entry(rm_open, cfg) - 0.3
    route = rm_open.movements[ROUTE]
    assert s + 2.25 > route.stop_s  # the ego's front is past its own line
    obs = _shadowed(rm_open, cfg, _obs(rm_open, cfg, s, 0.0, observed=foes))
    planner = BireachPlusPlanner(cfg, rm_open, route, np.random.default_rng(0))
    first = _run_steps(planner, obs, 0.0)
    assert first.explain["mode"] == "creep"
    west = [z for z in first.explain["zones"] if z["movement"].startswith("W2C")]
    # the hidden set waits behind the standing car, not at its shadow's edge
    assert west and all(np.isfinite(z["phantom_front_s"]) for z in west)
    m_w = rm_open.movements[W_STRAIGHT]
    assert all(z["phantom_front_s"] <= m_w.stop_s - 4.5 - 2.25 + 1e-9 for z in west)
    later = _run_steps(planner, obs, cfg.bireach_plus.yield_after_s + 0.2)
    assert later.explain["mode"] == "commit", later.explain["mode"]
    assert all(not np.isfinite(z["phantom_front_s"]) for z in later.explain["zones"])
    assert later.accel_mps2 > 1.0
    # it may cross in front of them, but never stop in their way: the stops are judged as if
    # nobody yielded (the same verdicts as a planner that never believes a car yields)
    never = cfg.merged({"bireach_plus": {"yield_after_s": 1e6}})
    doubt = _run_steps(BireachPlusPlanner(never, rm_open, route, np.random.default_rng(0)), obs,
                       cfg.bireach_plus.yield_after_s + 0.2)
    assert doubt.explain["mode"] == "creep" and not doubt.explain["go_safe"].any()
    # (on the fixed grid of candidates both have: the nominal command differs, as bireach's
    # particles went another way)
    grid = np.intersect1d(later.explain["candidates"], doubt.explain["candidates"])
    assert len(grid) >= Config().bireach_plus.n_candidates

    def stops(cmd):
        return cmd.explain["stop_safe"][np.isin(cmd.explain["candidates"], grid)]

    assert stops(later).any()
    np.testing.assert_array_equal(stops(later), stops(doubt))
    # inside the west zone at 1 m/s: a stop there is in the way of the west car if it goes, so
    # no stop counts, while going on does
    inside = _shadowed(rm_open, cfg, _obs(rm_open, cfg, _entry(rm_open, cfg) + 1.0, 1.0,
                                          observed=foes))
    cmd = _run_steps(BireachPlusPlanner(cfg, rm_open, route, np.random.default_rng(0)), inside,
                     cfg.bireach_plus.yield_after_s + 0.2)
    assert cmd.explain["go_safe"].any() and not cmd.explain["stop_safe"].any()
    assert cmd.accel_mps2 > 1.0


@pytest.mark.unit
def test_before_its_line_it_does_not_go_in_front_of_a_standing_car_that_may_start(rm_open):
    """The ego stands before its stop line with an 80 m view, a car stands at the west stop
    line: SUMO lets that car go once the ego stands there, so the gate assumes it may start
    (at start_accel_mps2) and does not commit in front of it. With the start hypothesis off
    (slow_mps = 0: a standing car stays), the same scene is a commit."""
    cfg = _cfg(80.0)
    route = rm_open.movements[ROUTE]
    s = route.stop_s - 2.25 - 0.5
    foe = _standing_at_line(rm_open, W_STRAIGHT, "o0")
    obs = _shadowed(rm_open, cfg, _obs(rm_open, cfg, s, 0.0, observed=[foe]))
    cmd = _run_steps(BireachPlusPlanner(cfg, rm_open, route, np.random.default_rng(0)), obs, 2.0)
    assert cmd.explain["mode"] == "creep" and not cmd.explain["go_safe"].any()
    binding = [z["movement"] for z in cmd.explain["zones"] if z["binding"]]
    assert binding and all(m.startswith("W2C") for m in binding)
    off = cfg.merged({"bireach_plus": {"slow_mps": 0.0}})
    cmd = _run_steps(BireachPlusPlanner(off, rm_open, route, np.random.default_rng(0)), obs, 2.0)
    assert cmd.explain["mode"] == "commit"


@pytest.mark.unit
def test_ground_seen_empty_stays_empty_when_a_passing_car_shadows_it(rm_open):
    """Standing before the first zone with a 30 m view: the west approach is seen empty up to
    the range. Then a car leaving southwards passes beside the ego and shadows most of it:
    without memory the hidden set's front jumps to the shadow; with it, it moves on by
    hidden_speed_mps x dt only. A car seen one step and gone the next (it may hide in the
    shadow) drops the memory."""
    cfg = _cfg(30.0)
    route = rm_open.movements[ROUTE]
    s = _entry(rm_open, cfg) - 0.3
    empty = _obs(rm_open, cfg, s, 0.0)
    south = rm_open.movements[N_STRAIGHT]  # its exit runs beside the ego, the other way
    grid = np.arange(south.exit_s, south.length, 0.05)
    s_c = float(grid[np.argmin(np.abs(south.path.xy(grid)[:, 1] - empty.ego.y_m))])
    xy, hd = south.path.vehicle_pose(s_c, 4.5)
    lane, pos = south.lane_position(s_c + 2.25)
    car = VehicleObs("o9", float(xy[0]), float(xy[1]), float(hd), 8.0, lane, pos, 4.5, 1.8)
    shadowed = _shadowed(rm_open, cfg, _obs(rm_open, cfg, s, 0.0, observed=[car]))

    def west_front(planner, obs, t):
        cmd = planner.plan(replace(obs, t_s=t))
        return min(z["phantom_front_s"] for z in cmd.explain["zones"]
                   if z["movement"].startswith("W2C"))

    for memory in (True, False):
        c = cfg.merged({"bireach_plus": {"memory": memory}})
        planner = BireachPlusPlanner(c, rm_open, route, np.random.default_rng(0))
        f0 = west_front(planner, empty, 0.0)
        f1 = west_front(planner, shadowed, 0.1)
        fresh = west_front(BireachPlusPlanner(c, rm_open, route, np.random.default_rng(0)),
                           shadowed, 0.1)
        if memory:
            assert fresh > f0 + 1.0  # the shadow hides a stretch seen empty a step ago
            assert f1 == pytest.approx(f0 + c.bireach_plus.hidden_speed_mps * 0.1)
            # the car leaving southwards goes out of view: it cannot be on the west approach,
            # so the memory stays; a car on the west approach that goes out of view may be in
            # the shadow now, so that memory goes
            kept = west_front(planner, replace(shadowed, observed=()), 0.2)
            assert kept == pytest.approx(f1 + c.bireach_plus.hidden_speed_mps * 0.1)
            west = rm_open.movements[W_STRAIGHT]
            xy_w, hd_w = west.path.vehicle_pose(west.stop_s - 30.0, 4.5)
            lane_w, pos_w = west.lane_position(west.stop_s - 27.75)
            w_car = VehicleObs("o8", float(xy_w[0]), float(xy_w[1]), float(hd_w), 5.0, lane_w,
                               pos_w, 4.5, 1.8)
            west_front(planner, replace(shadowed, observed=(car, w_car)), 0.3)
            gone = west_front(planner, shadowed, 0.4)
            assert gone == pytest.approx(fresh)
        else:
            assert f1 == fresh


@pytest.mark.unit
def test_explain_rows_show_the_gate_s_decision_and_the_zone_it_waits_for(rm_open):
    """``--explain``'s gate rows: the mode and command, each candidate's verdicts as the gate
    made them, and the zones: with a 15 m view the ego creeps, and the zones it waits for are
    those whose hidden vehicles arrive sooner than it could clear them; with 80 m none binds."""
    from sumo_bireach.runner.episode.explain import explain_rows

    for range_m, waits in ((15.0, True), (80.0, False)):
        cfg = _cfg(range_m)
        s = _entry(rm_open, cfg) - 0.3
        cmd = _plan(rm_open, cfg, _obs(rm_open, cfg, s, 0.0))
        rows = list(explain_rows(0.0, cmd.accel_mps2, cmd.risk, cmd.explain))
        gate = [r for r in rows if r[1] == "gate"]
        assert gate == [["0.0", "gate", "", "", "", "", "", cmd.explain["mode"],
                         f"{cmd.accel_mps2:.4f}"]]
        cands = [r for r in rows if r[1] == "candidate"]
        assert [float(r[8]) for r in cands] == pytest.approx(list(cmd.explain["candidates"]),
                                                             abs=1e-4)
        assert [("go" in r[7].split(), "stop" in r[7].split()) for r in cands] == \
            list(zip(cmd.explain["go_safe"], cmd.explain["stop_safe"], strict=True))
        zones = [r for r in rows if r[1] == "zone"]
        assert len(zones) == len(cmd.explain["zones"]) > 0
        binding = [r for r in zones if r[8] == "1"]
        assert bool(binding) == waits
        # a zone it waits for: its hidden vehicles can get there before the ego, from rest at
        # full acceleration (one step at the command first: 0.1 s of slack), is past it
        clear = {g.zone.other.movement_id: g.clear_s for g in gates_for_route(
            rm_open, rm_open.movements[ROUTE], 4.5, 1.8, 4.5, 1.8, cfg.bireach_plus.margin_m)}
        for r in binding:
            t_clear = np.sqrt(2.0 * (clear[r[7]] - s) / cfg.ego.accel_max_mps2) + 0.1
            assert float(r[5]) < t_clear


@pytest.mark.sumo
def test_in_sumo_traffic_it_no_longer_waits_for_cars_that_wait_for_it():
    """The deadlock of the issue that brought these rules (austin-152388954 #1, root seed 0,
    traffic.model = "sumo", a right turn): the ego crept onto the junction while two foes
    stood at their lines and a third behind them; the gate counted hidden cars coming at
    6 m/s out of the shadow of the standing ones, every car waited, and the run timed out (the
    committed traffic-sumo rows). A hidden car cannot pass a standing one: it goes (with the
    hidden speed of then)."""
    from sumo_bireach.scenario import generate_scenario

    cfg = Config().merged({"traffic": {"model": "sumo"},
                           "bireach_plus": {"hidden_speed_mps": 6.0}})
    rm = load_roadmap(SYNTHETIC.parent / "austin-152388954", cfg.world)
    res = run_episode(rm, generate_scenario(rm, 0, 1, cfg), "bireach-plus", cfg, record=True)
    assert res.row["outcome"] == "goal", res.row["outcome"]
    assert "commit" in {st.command.explain["mode"] for st in res.steps}


@pytest.mark.sumo
@pytest.mark.parametrize("index", [3, 7, 12])
def test_in_constant_traffic_the_rules_for_traffic_that_reacts_never_fire(index):
    """Constant traffic never stands and never drives below its minimum speed, so the rules for
    standing, slow and yielding cars must change nothing there: the same commands, step by
    step, as with them switched off (helsinki-1372470119, root seed 0)."""
    from sumo_bireach.scenario import generate_scenario

    on = Config()
    off = on.merged({"bireach_plus": {"slow_mps": 0.0, "yield_after_s": 1e6}})
    rm = load_roadmap(SYNTHETIC.parent / "helsinki-1372470119", on.world)
    sc = generate_scenario(rm, 0, index, on)
    a = run_episode(rm, sc, "bireach-plus", on, record=True)
    b = run_episode(rm, sc, "bireach-plus", off, record=True)
    assert [st.command.accel_mps2 for st in a.steps] == [st.command.accel_mps2 for st in b.steps]
    assert any(st.observed_ids for st in a.steps)


@pytest.mark.unit
def test_first_step_go_and_braking_equal_their_array_formulation():
    """The plans' compiled first step, go plan and stepped stop against the numpy code they
    replaced, bit for bit: speeds at and off the limit, standing, NaN-free extremes, stops that
    end on, before and after the check times."""
    from sumo_bireach.planners.bireach_plus import _STOP_EPS_M, _braking, _first_step, _go_plan
    from sumo_bireach.planners.shared.particles import frs_position_at

    rng = np.random.default_rng(8)
    t = np.arange(0.0, 6.0 + 0.025, 0.05)
    t.setflags(write=False)
    mixed = 0
    for case in range(200):
        dt = float(rng.choice([0.1, 0.05, 0.25]))
        decel = float(rng.choice([2.0, 3.5, 8.0, 2.1]))
        # speeds on the stepped stop's grid (k·b·dt, which may divide to just below k)
        on_grid = int(rng.integers(1, 12)) * decel * dt
        s0 = float(rng.uniform(-5.0, 80.0))
        v0 = float(rng.choice([0.0, 13.89, rng.uniform(0, 14), on_grid]))
        if case < 10:  # 5·3.5·0.1 / (3.5·0.1) is 4.999999999999999 in float64
            decel, dt, v0 = 3.5, 0.1, (5 + 5 * (case % 2)) * 3.5 * 0.1
        cands = np.r_[np.linspace(-8.0, 2.5, int(rng.integers(2, 30))), rng.uniform(-9, 3, 3),
                      0.0]
        v_max = 13.89
        v1 = np.minimum(np.maximum(v0 + cands * dt, 0.0), v_max)
        s1 = s0 + (v0 + v1) * (0.5 * dt)
        n_first = int(np.count_nonzero(t <= dt))
        held = s0 + (s1 - s0)[:, None] * (t[:n_first] / dt)[None, :]
        tail = np.maximum(t - dt, 0.0)
        got = _first_step(s0, v0, cands, dt, t, v_max)
        for a, b in zip(got, (s1, v1, held, tail), strict=True):
            assert a.tobytes() == b.tobytes(), case
        go = frs_position_at(s1[:, None], v1[:, None], 2.6, tail[None, :], v_max)
        go[:, :n_first] = held
        assert _go_plan(s1, v1, held, tail, 2.6, v_max).tobytes() == go.tobytes(), case
        after = frs_position_at(s1[:, None], v1[:, None], -decel, tail[None, :], v_max)
        r = v1 - np.floor(v1 / (decel * dt) + 1e-12) * (decel * dt)
        extra = 0.5 * dt * r - r * r / (2.0 * decel)
        stopped = tail[None, :] >= (v1 / decel)[:, None] - 1e-12
        after += np.where(stopped, extra[:, None], 0.0) + _STOP_EPS_M
        mixed += bool(stopped.any() and not stopped.all())
        assert _braking(s1, v1, tail, decel, dt, v_max, 0.0, False).tobytes() == after.tobytes()
        after += 0.05
        assert _braking(s1, v1, tail, decel, dt, v_max, 0.05, True).tobytes() == after.tobytes()
    assert mixed > 100  # stops that end within the checked times


@pytest.mark.unit
def test_closest_candidate_is_numpys_first_of_equals():
    """The compiled pick of the candidate closest to a target among a mask, against the numpy
    expression it replaced: ties (a target halfway between two candidates, repeated candidates)
    go to the first, as np.argmin's, and so does a NaN (np.argmin's first NaN, ahead of any
    smaller distance before it; an infinite candidate's distance is no NaN)."""
    from sumo_bireach.planners.bireach_plus import _closest

    rng = np.random.default_rng(3)
    ties = nans = 0
    for case in range(500):
        cands = np.round(rng.uniform(-8.0, 2.5, int(rng.integers(1, 30))) * 4) / 4
        if case % 10 == 0:  # a NaN or an infinite candidate somewhere
            cands[int(rng.integers(cands.shape[0]))] = rng.choice([np.nan, np.inf, -np.inf])
        mask = rng.random(cands.shape[0]) < 0.6
        mask[int(rng.integers(cands.shape[0]))] = True
        target = float(np.round(rng.uniform(-9.0, 3.0) * 8) / 8)
        d = np.abs(cands[mask] - target)
        want = float(cands[mask][np.argmin(d)])
        if np.isnan(d).any():
            nans += int(np.argmin(d)) > 0  # the NaN wins over a finite distance before it
        else:
            ties += np.unique(cands[mask][d == d.min()]).size > 1
        got = _closest(cands, mask, target)
        assert got == want or (np.isnan(got) and np.isnan(want)), case
    assert ties > 20  # equidistant candidates of different values, where the order decides
    assert nans > 3
