"""bireach (SPEC §6): its BRS and w_s against hand computations, and its behaviour in SUMO."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from filter_oracles import step_numpy

from sumo_bireach.config import Config, Occluders, WorldConfig
from sumo_bireach.geometry.footprint import rectangle_corners
from sumo_bireach.geometry.visibility import compute_visibility
from sumo_bireach.network import load_roadmap
from sumo_bireach.planners.base import EgoObs, Observation, VehicleObs
from sumo_bireach.planners.bireach import BireachPlanner
from sumo_bireach.planners.shared.conflicts import zones_for_route
from sumo_bireach.planners.shared.desired import desired_accel, idm_accel
from sumo_bireach.planners.shared.lane_visibility import path_visibility
from sumo_bireach.runner.episode.loop import run_episode
from sumo_bireach.scenario import EgoSpec, OtherSpec, Scenario, generate_scenario, timed_other

SYNTHETIC = Path(__file__).resolve().parents[1] / "networks" / "synthetic"
ROUTE = "S2C_0>C2N_0"  # straight from the south: six conflict zones
CROSSING = "W2C_0>C2E_0"  # straight from the west, crossing it on the near lane
NO_VEHICLES = np.zeros((0, 4, 2))
WALL_X = -8.0  # a wall across the west arm: W2C lanes visible only for s > 97 (s = x + 105)
S_V = WALL_X + 105.0


def _observation(rm, route_id: str, s_m: float, speed: float, segments: np.ndarray | None):
    route = rm.movements[route_id]
    xy = route.path.xy(s_m)
    ego = EgoObs(s_m=s_m, speed_mps=speed, accel_mps2=0.0, x_m=float(xy[0]), y_m=float(xy[1]),
                 heading_rad=float(route.path.heading(s_m)), length_m=4.5, width_m=1.8)
    segs = rm.occluder_segments if segments is None else segments
    vis = compute_visibility(xy, segs, NO_VEHICLES, 50.0, 1440)
    return Observation(t_s=0.0, step_s=0.1, ego=ego, route=route, roadmap=rm, visibility=vis,
                       observed=())


def _plan_once(cfg, rm, obs, seed=0):
    planner = BireachPlanner(cfg, rm, obs.route, np.random.default_rng(seed))
    return planner.plan(obs).explain


# --- BRS and w_s (no SUMO) --------------------------------------------------------------------


@pytest.mark.unit
def test_brs_initial_points_lie_v_o_T_upstream_of_the_matching_point(rm, cfg):
    obs = _observation(rm, ROUTE, 99.0, 3.0, None)
    ex = _plan_once(cfg, rm, obs)
    zones = zones_for_route(rm, obs.route, 4.5, 1.8, 4.5, 1.8)
    assert ex["movements"] == tuple(z.other.movement_id for z in zones)
    jj, part = ex["brs_movement"], ex["brs_particle"]
    assert len(jj) > 500  # the reachable set overlaps the zones
    s_T, T, v_o = ex["frs_s"][part], ex["frs_T"][part], ex["v_o"][part]
    for j, z in enumerate(zones):
        sel = jj == j
        in_zone = (ex["frs_s"] >= z.ego_s_in) & (ex["frs_s"] <= z.ego_s_out)
        # every particle inside the zone has its hypothesis, none farther than one grid step out
        assert set(np.flatnonzero(in_zone)) <= set(part[sel])
        assert np.all(s_T[sel] >= z.ego_s_in - 0.25) and np.all(s_T[sel] <= z.ego_s_out + 0.25)
        s_star = np.interp(s_T[sel], z.ego_s, z.match_s)
        np.testing.assert_allclose(ex["brs_s"][sel], s_star - v_o[sel] * T[sel], atol=1e-9)
        xy = ex["brs_xy"][sel]
        np.testing.assert_allclose(xy, z.other.path.xy(ex["brs_s"][sel]), atol=1e-9)
        on_map = ex["brs_s"][sel] >= 0.0
        s_proj, lateral = z.other.path.project(xy[on_map])
        np.testing.assert_allclose(lateral, 0.0, atol=1e-6)  # on the conflicting lane
        np.testing.assert_allclose(s_proj, ex["brs_s"][sel][on_map], atol=1e-6)
    # the FRS points are the ego's centre positions at T on its route
    np.testing.assert_allclose(ex["frs_xy"], obs.route.path.xy(ex["frs_s"]))


@pytest.mark.unit
def test_w_s_is_the_visible_fraction_behind_a_wall(rm, cfg):
    wall = np.array([[WALL_X, -30.0, WALL_X, 30.0]])
    obs = _observation(rm, ROUTE, 99.0, 3.0, wall)
    ex = _plan_once(cfg, rm, obs)
    mv = ex["movements"]
    jj, ws, s0 = ex["brs_movement"], ex["brs_ws"], ex["brs_s"]
    part = ex["brs_particle"]
    s_star = s0 + ex["v_o"][part] * ex["frs_T"][part]
    west = np.array([mv[j].startswith("W2C_") for j in jj])
    assert west.sum() > 100 and (s0[west] < S_V).sum() > 50
    # by hand: the stretch [s_o(0), s*] is visible only beyond the wall
    expected = (s_star - np.maximum(S_V, s0)) / (s_star - s0)
    np.testing.assert_allclose(ws[west], expected[west], atol=1e-9)
    np.testing.assert_array_equal(ws[~west], 1.0)  # nothing else is hidden within range
    # per particle: the product over the zones it reaches, 1 where it reaches none
    prod = np.ones(len(ex["w_s"]))
    np.multiply.at(prod, part, ws)
    np.testing.assert_allclose(ex["w_s"], prod, atol=1e-12)
    assert ex["risk"] == pytest.approx(1.0 - ex["w_s"].min())

    # the initial-state option: the indicator at s_o(0)
    cfg_init = cfg.merged({"bireach": {"risk": "initial-state"}})
    ex0 = _plan_once(cfg_init, rm, obs)
    west0 = np.array([ex0["movements"][j].startswith("W2C_") for j in ex0["brs_movement"]])
    np.testing.assert_array_equal(ex0["brs_ws"][west0], (ex0["brs_s"][west0] > S_V).astype(float))


@pytest.mark.unit
@pytest.mark.parametrize("s_m, speed", [(95.0, 5.0), (99.0, 3.0), (104.0, 4.0)])
def test_w_s_equals_path_visibility_fraction_with_buffer_occluders(rm, cfg, s_m, speed):
    obs = _observation(rm, ROUTE, s_m, speed, None)
    ex = _plan_once(cfg, rm, obs)
    part = ex["brs_particle"]
    s_star = ex["brs_s"] + ex["v_o"][part] * ex["frs_T"][part]
    for j, mid in enumerate(ex["movements"]):
        sel = ex["brs_movement"] == j
        if not sel.any():
            continue
        pv = path_visibility(obs.visibility, rm.movements[mid], cfg.bireach.lane_sample_m)
        ref = pv.fraction(ex["brs_s"][sel], s_star[sel])
        np.testing.assert_allclose(ex["brs_ws"][sel], ref, atol=1e-9)


@pytest.mark.unit
def test_explain_and_risk_are_consistent(rm, cfg):
    obs = _observation(rm, ROUTE, 99.0, 3.0, None)
    planner = BireachPlanner(cfg, rm, obs.route, np.random.default_rng(1))
    cmd = planner.plan(obs)
    ex = cmd.explain
    n = cfg.bireach.particles
    assert set(ex) >= {"frs_xy", "brs_xy", "brs_ws", "brs_movement", "movements", "risk"}
    assert ex["frs_xy"].shape == (n, 2) and ex["brs_xy"].shape == (len(ex["brs_ws"]), 2)
    assert cmd.risk == ex["risk"] == pytest.approx(1.0 - ex["w_s"].min())
    assert np.all((ex["w_s"] >= 0) & (ex["w_s"] <= 1))
    np.testing.assert_array_equal(planner.prev_actions, ex["resampled"])


# --- behaviour in SUMO ------------------------------------------------------------------------


def _ego(rm, route_id: str = ROUTE) -> EgoSpec:
    m = rm.movements[route_id]
    return EgoSpec(route_id, m.stop_s - 50.0, 9.0, m.exit_s + 30.0)


def _other(rm, movement_id: str, speed: float, arrival_s: float) -> OtherSpec:
    """An other whose front reaches its stop line at ``arrival_s`` (SPEC §3's departure rule)."""
    return timed_other(rm.movements[movement_id], "o0", speed, arrival_s, 4.5, 0.1)


def _scenario(rm, ego: EgoSpec, others=(), seed: int = 0) -> Scenario:
    return Scenario(rm.name, str(rm.folder), seed, 0, ego, tuple(others))


def _first_zone_entry(rm) -> float:
    route = rm.movements[ROUTE]
    return min(z.ego_s_in for z in zones_for_route(rm, route, 4.5, 1.8, 4.5, 1.8))


def _entered_after_other_passed(rm, res) -> bool:
    """Whether the ego's centre entered the crossing zone only after o0's centre had left it."""
    zone = next(z for z in zones_for_route(rm, rm.movements[ROUTE], 4.5, 1.8, 4.5, 1.8)
                if z.other.movement_id == CROSSING)
    crossing = rm.movements[CROSSING]

    def other_s(st):  # its centre on its movement (-inf before it departs and after it left)
        o = next((o for o in st.snapshot.others if o.vehicle_id == "o0"), None)
        return -math.inf if o is None else \
            crossing.s_of(o.lane_id, o.lane_pos_m) - 0.5 * o.length_m

    t_enter = next(st.t_s for st in res.steps if st.ego.s_m >= zone.ego_s_in)
    t_passed = next((st.t_s for st in res.steps if other_s(st) > zone.other_s_out), math.inf)
    return t_enter > t_passed


@pytest.fixture(scope="module")
def rm_open():
    return load_roadmap(SYNTHETIC, WorldConfig(occluders=Occluders.OSM))  # no buildings at all


def _rm_buffer(buffer_m: float):
    # buildings closer to the road than the default 2 m: the crossing lanes open up late
    return load_roadmap(SYNTHETIC, WorldConfig(buffer_m=buffer_m))


@pytest.mark.sumo
def test_with_nothing_hidden_it_follows_u_d(rm_open, cfg):
    sc = _scenario(rm_open, _ego(rm_open))
    res = run_episode(rm_open, sc, "bireach", cfg, record=True)
    ref = run_episode(rm_open, sc, "naive", cfg)  # naive drives u_d exactly when alone
    assert res.row["outcome"] == "goal"
    assert all(st.command.risk == 0.0 for st in res.steps)
    stop = rm_open.movements[ROUTE].stop_s
    dev = np.array([st.command.accel_mps2 - desired_accel(st.ego.front_s_m, st.ego.speed_mps,
                                                          stop, cfg.desired, -6.0)
                    for st in res.steps])
    # The cluster mean tracks u_d with the transition's lag (u_d jumps from braking to
    # a_max at the stop line, and a_max = u_d truncates the cluster there), but closely.
    assert np.median(np.abs(dev)) < 0.05
    assert np.percentile(np.abs(dev), 90) < 0.5
    assert abs(res.row["time_to_goal_s"] - ref.row["time_to_goal_s"]) < 0.5


@pytest.mark.sumo
def test_with_the_view_blocked_it_slows_creeps_and_goes(cfg):
    rm = _rm_buffer(1.25)
    entry = _first_zone_entry(rm)
    ref = run_episode(rm, _scenario(rm, _ego(rm)), "naive", cfg, record=True)
    assert min(st.ego.speed_mps for st in ref.steps if st.ego.s_m < entry) > 2.5  # u_d
    for seed in (0, 1, 2):
        res = run_episode(rm, _scenario(rm, _ego(rm), seed=seed), "bireach", cfg, record=True)
        approach = [st for st in res.steps if st.ego.s_m < entry]
        assert min(st.ego.speed_mps for st in approach) < 1.5  # well below u_d's profile
        assert max(st.command.risk for st in approach) > 0.5  # because of what it cannot see
        # it does not stop for good: it moves on once the crossing lanes are in view
        assert res.row["outcome"] == "goal"
        assert res.row["time_to_goal_s"] < ref.row["time_to_goal_s"] + 5.0


@pytest.mark.sumo
def test_a_vehicle_hidden_behind_the_corner_hits_naive_but_not_bireach(cfg):
    rm = _rm_buffer(1.0)
    other = _other(rm, CROSSING, 12.0, 10.0)  # timed to meet the ego under u_d
    naive = run_episode(rm, _scenario(rm, _ego(rm), [other]), "naive", cfg, record=True)
    assert naive.row["outcome"] == "collision" and naive.row["collision_other"] == "o0"
    stop = rm.movements[ROUTE].stop_s
    at_line = next(st for st in naive.steps if st.ego.front_s_m >= stop)
    assert "o0" not in at_line.observed_ids  # naive committed while it was hidden
    for seed in (0, 1):
        res = run_episode(rm, _scenario(rm, _ego(rm), [other], seed=seed), "bireach", cfg,
                          record=True)
        assert res.row["outcome"] == "goal"
        assert _entered_after_other_passed(rm, res)  # not by luck: it waited for it


@pytest.mark.sumo
def test_an_observed_vehicle_on_the_crossing_lane_makes_it_yield(rm_open, cfg):
    other = _other(rm_open, CROSSING, 12.0, 8.5)  # in plain view from the start
    free = run_episode(rm_open, _scenario(rm_open, _ego(rm_open)), "bireach", cfg)
    for seed in (0, 1):
        sc = _scenario(rm_open, _ego(rm_open), [other], seed=seed)
        res = run_episode(rm_open, sc, "bireach", cfg, record=True)
        assert res.row["outcome"] == "goal"
        assert _entered_after_other_passed(rm_open, res)  # the observed vehicle went first
        assert min(st.ego.speed_mps for st in res.steps) < 1.0  # it braked for it
        assert res.row["time_to_goal_s"] > free.row["time_to_goal_s"] + 1.0


@pytest.mark.sumo
def test_same_seed_same_commands(rm, cfg):
    sc = generate_scenario(rm, 0, 0, cfg)
    runs = [run_episode(rm, sc, "bireach", cfg, record=True) for _ in range(2)]
    a, b = (np.array([st.command.accel_mps2 for st in r.steps]) for r in runs)
    assert len(a) > 50
    np.testing.assert_array_equal(a, b)


@pytest.mark.unit
def test_config_particles_and_clusterer_are_honoured(rm):
    cfg = Config().merged({"bireach": {"particles": 300, "clusterer": "sklearn"}})
    obs = _observation(rm, ROUTE, 99.0, 3.0, None)
    ex = _plan_once(cfg, rm, obs)
    assert ex["frs_s"].shape == (300,) and ex["labels"].shape == (300,)
    ex_fast = _plan_once(cfg.merged({"bireach": {"clusterer": "fast"}}), rm, obs)
    np.testing.assert_array_equal(ex["labels"], ex_fast["labels"])  # same seed, same labels


# --- the observed-vehicle rule and the shared u_d (SPEC §5, §6.4) ----------------------------


def _observed_on(rm, movement_id: str, s_centre: float, speed: float) -> VehicleObs:
    mv = rm.movements[movement_id]
    xy, hd = mv.path.vehicle_pose(s_centre, 4.5)
    lane, pos = mv.lane_position(s_centre + 2.25)
    return VehicleObs("o0", float(xy[0]), float(xy[1]), float(hd), speed, lane, pos, 4.5, 1.8)


@pytest.mark.unit
def test_an_observed_car_on_a_crossing_lane_makes_the_particles_that_meet_it_risky(rm_open, cfg):
    """The ego at 3 m/s just before the line sees everything (no buildings); a car on the
    crossing lane 12 m before the crossing point. Hypotheses that start on it ARE it: w_s = 0 on
    that lane; with the earlier reading its footprint is only cut out of X_s, and the same
    hypotheses keep most of their w_s (their backward path is mostly visible road)."""
    base = _observation(rm_open, ROUTE, 96.0, 3.0, None)
    car = _observed_on(rm_open, CROSSING, 103.25 - 12.0, 8.0)
    corners = rectangle_corners(np.array([car.x_m, car.y_m]), car.heading_rad, 4.5, 1.8)
    vis = compute_visibility((base.ego.x_m, base.ego.y_m), rm_open.occluder_segments,
                             corners[None], 50.0, 1440)
    obs = replace(base, visibility=vis, observed=(car,))
    ex = _plan_once(cfg, rm_open, obs)
    cut = _plan_once(cfg.merged({"bireach": {"observed": "cut-out"}}), rm_open, obs)
    on = []
    for e in (ex, cut):
        west = np.array([e["movements"][j] == CROSSING for j in e["brs_movement"]])
        on.append(west & (np.abs(e["brs_s"] - (103.25 - 12.0)) < 2.25))
        assert on[-1].sum() > 20
    np.testing.assert_array_equal(ex["brs_ws"][on[0]], 0.0)
    assert np.median(cut["brs_ws"][on[1]]) > 0.5
    assert ex["risk"] == 1.0 and cut["risk"] < ex["risk"]


@pytest.mark.unit
def test_idm_term_closed_form(cfg):
    d = cfg.desired
    # on a free road at the desired speed, and at the equilibrium gap behind an equally fast
    # leader, the IDM acceleration is 0
    v = 6.0
    s_star = d.idm_min_gap_m + v * d.idm_time_gap_s
    s_eq = s_star / math.sqrt(1.0 - (v / d.idm_speed_mps) ** d.idm_delta)
    assert idm_accel(v, s_eq, v, d) == pytest.approx(0.0, abs=1e-9)
    assert idm_accel(d.idm_speed_mps, 1e9, d.idm_speed_mps, d) == pytest.approx(0.0, abs=1e-9)
    # closing in on a slower leader brakes harder than the base term; far behind one, u_d is
    # the lesser of the base term and IDM's free-road term a·(1 - (v/v0)^δ)
    base = desired_accel(110.0, 8.0, 100.0, d, -6.0)
    assert desired_accel(110.0, 8.0, 100.0, d, -6.0, leader=(8.0, 4.0)) < min(base, -1.0)
    free = d.idm_accel_mps2 * (1.0 - (8.0 / d.idm_speed_mps) ** d.idm_delta)
    assert desired_accel(110.0, 8.0, 100.0, d, -6.0, leader=(1e6, 8.0)) == pytest.approx(
        min(base, free))
    # never below the hardest braking
    assert desired_accel(110.0, 12.0, 100.0, d, -6.0, leader=(0.5, 0.0)) == -6.0


@pytest.mark.sumo
@pytest.mark.parametrize("planner", ["naive", "bireach", "leading-edge"])
def test_the_ego_follows_a_slow_leader_without_contact(rm_open, cfg, planner):
    """A car turns left from the west into the ego's exit lane well ahead of it at 4 m/s; the
    ego comes up behind it on the exit lane and follows (the shared IDM term of u_d)."""
    leader = _other(rm_open, "W2C_0>C2N_0", 4.0, 2.0)
    route = rm_open.movements[ROUTE]
    far_goal = replace(_ego(rm_open), goal_front_s_m=route.length - 10.0)  # 90 m behind it
    sc = _scenario(rm_open, far_goal, [leader])
    res = run_episode(rm_open, sc, planner, cfg, record=True)
    assert res.row["outcome"] == "goal", res.row
    assert float(res.row["min_distance_m"]) > 1.0
    behind = [st for st in res.steps if st.ego.s_m > route.exit_s + 5.0]
    assert len(behind) > 50 and max(st.ego.speed_mps for st in behind[-20:]) < 4.5  # its pace


# --- the compiled filter against the numpy code it replaced (bit for bit) -------------------


@pytest.mark.sumo
def test_the_compiled_filter_equals_the_numpy_code_bit_for_bit(rm, cfg):
    """On every step of real episodes with traffic (observed vehicles, hidden ones, zones
    reached and not), the step with its compiled loops and the numpy code it replaced, each
    from the same generator state and previous actions, give the same bytes everywhere."""
    import copy

    seen = {"steps": 0, "observed": 0, "pairs": 0, "diff": []}

    class Twin(BireachPlanner):
        def _plan(self, obs):
            reach = self._reach
            twin = copy.copy(reach)
            twin.rng = copy.deepcopy(reach.rng)
            cmd = super()._plan(obs)
            want = step_numpy(twin, obs)
            got = dict(cmd.explain)
            got["accel"] = cmd.accel_mps2
            seen["steps"] += 1
            seen["observed"] += bool(obs.observed)
            seen["pairs"] += len(want["brs_ws"]) > 0
            for key, value in want.items():
                x, y = np.asarray(got[key]), np.asarray(value)
                if x.dtype != y.dtype or x.shape != y.shape or x.tobytes() != y.tobytes():
                    seen["diff"].append((obs.t_s, key))
            assert reach.rng.bit_generator.state == twin.rng.bit_generator.state
            return cmd

    for index in range(4):
        res = run_episode(rm, generate_scenario(rm, 0, index, cfg), "bireach", cfg,
                          planner_factory=Twin)
        assert res.row["error"] == ""
    assert seen["steps"] > 200 and seen["observed"] > 20 and seen["pairs"] > 50
    assert seen["diff"] == []


@pytest.mark.unit
def test_the_observed_rule_holds_on_the_initial_cell_and_never_below_the_window(rm_open, cfg):
    """zone_weights on a real geometry, nothing hidden: a hypothesis that starts on the first
    cell of a zone's window, under an observed vehicle's box, IS that vehicle (w_s = 0); one
    that starts below the window (as only one off the map can: the window reaches v_o·T
    upstream) takes the window's first cell only as the start of its prefix sums, not as its
    initial cell, so the box leaves it alone; so does one that starts beyond the box."""
    planner = BireachPlanner(cfg, rm_open, rm_open.movements[ROUTE], np.random.default_rng(0))
    geo = planner._reach.geometry
    obs = _observation(rm_open, ROUTE, 99.0, 3.0, None)
    j = 1
    fx = geo.floor_x[j]
    x_match = np.full(3, fx + 30.0)
    reach_x = np.array([35.0, 29.6, 12.0])  # x0: 5 cells below the window, in cell 0, cell 18
    pi, jj = np.arange(3), np.full(3, j)
    cx, cy = geo.cell_xy[int(fx)]
    box = np.array([[cx + 50.0, cy, 1.0, 0.0, 0.6, 0.6],  # a vehicle elsewhere
                    [cx, cy, 1.0, 0.0, 0.6, 0.6]])  # covers cell 0's midpoint only
    free = geo.zone_weights(obs.visibility, None, 3, pi, jj, x_match, reach_x, False)
    on = geo.zone_weights(obs.visibility, box, 3, pi, jj, x_match, reach_x, False)
    assert np.all(free[0] > 0.0)
    np.testing.assert_array_equal(on[0], [free[0][0], 0.0, free[0][2]])
    assert on[3] == 0.0 and free[3] == min(free[0])
