"""leading-edge (SPEC §7, after Orzechowski et al. 2018): closed forms, a phantom at a known
distance, the admissible set by hand, and its behaviour in SUMO."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sumo_bireach.config import Config, Occluders, WorldConfig
from sumo_bireach.errors import ConfigError
from sumo_bireach.geometry.visibility import compute_visibility
from sumo_bireach.network import load_roadmap
from sumo_bireach.planners.base import EgoObs, Observation
from sumo_bireach.planners.leading_edge import LeadingEdgePlanner, admissible, leader_safe
from sumo_bireach.planners.shared.conflicts import GRID_M
from sumo_bireach.planners.shared.desired import desired_accel
from sumo_bireach.planners.shared.gates import Agents, Gate, gates_for_route
from sumo_bireach.planners.shared.overlap import OverlapTable
from sumo_bireach.runner.episode.loop import run_episode
from sumo_bireach.scenario import EgoSpec, OtherSpec, Scenario, timed_other

SYNTHETIC = Path(__file__).resolve().parents[1] / "networks" / "synthetic"
ROUTE = "S2C_0>C2N_0"  # straight from the south: six conflict zones
CROSSING = "W2C_0>C2E_0"  # straight from the west on the near lane, s = x + 105 on y = -1.75
NO_VEHICLES = np.zeros((0, 4, 2))
NO_SEGMENTS = np.zeros((0, 4))
A_MIN, DT = -6.0, 0.1


@pytest.fixture(scope="module")
def rm_open():
    return load_roadmap(SYNTHETIC, WorldConfig(occluders=Occluders.OSM))  # no buildings at all


def _observation(rm, s_m: float, speed: float, range_m: float, segments=NO_SEGMENTS,
                 route_id: str = ROUTE) -> Observation:
    route = rm.movements[route_id]
    xy = route.path.xy(s_m)
    ego = EgoObs(s_m=s_m, speed_mps=speed, accel_mps2=0.0, x_m=float(xy[0]), y_m=float(xy[1]),
                 heading_rad=float(route.path.heading(s_m)), length_m=4.5, width_m=1.8)
    vis = compute_visibility(xy, segments, NO_VEHICLES, range_m, 1440)
    return Observation(t_s=0.0, step_s=DT, ego=ego, route=route, roadmap=rm, visibility=vis,
                       observed=())


def _u_d(cfg, obs) -> float:
    return desired_accel(obs.ego.front_s_m, obs.ego.speed_mps, obs.route.stop_s, cfg.desired,
                         cfg.ego.accel_min_mps2)


# --- the admissible set by hand (no SUMO) ----------------------------------------------------


def _hand_gate(first: float = 100.0, last: float = 106.0) -> Gate:
    """A zone where the ego's centre in [first, last) overlaps an other whose centre is in
    [50, 60] on its own path (a hand-made overlap table on the 0.25 m grid)."""
    grid = np.arange(80.0, 130.0, GRID_M)
    inside = (grid >= first) & (grid < last)
    table = OverlapTable(zone=None, ego_s0=80.0, lo=np.where(inside, 50.0, np.inf),
                         hi=np.where(inside, 60.0, -np.inf))
    return Gate(table=table, clear_s=last, other_in_s=50.0, other_last_s=60.0, merge=False)


def _phantom(arrival_s: float) -> Agents:
    """The phantom set whose front reaches the zone's first overlap (50 m) at ``arrival_s``."""
    return Agents(phantom_front_s=50.0 - 12.0 * arrival_s, phantom_speed_mps=12.0)


@pytest.mark.unit
def test_admissible_accelerations_match_a_hand_computation():
    # one zone: the ego must stop short of 100 m or be past 106 m before the phantom's front
    # gets there, 2.03 s from now; the plans are checked every 0.05 s, so "before" means by 2.0 s
    gate = _hand_gate()
    s0, v0 = 94.5, 8.0
    cands = np.linspace(A_MIN, 2.5, 43)
    got = admissible(s0, v0, cands, [gate], [_phantom(2.03)], DT, A_MIN, 12.0)
    # held: s0 + v0·t + a·t²/2 reaches 106 by t = 2.0 (no clip, no stop on the way here)
    a_clear = 2.0 * (106.0 - s0 - v0 * 2.0) / 2.0 ** 2
    # one step held, then a_min: s1 + v1²/(2·6) < 100 with s1 = s0 + v0·dt + a·dt²/2 and
    # v1 = v0 + a·dt, a quadratic in a: (dt²/12)·a² + (2·v0·dt/12 + dt²/2)·a + c < 0
    c = s0 + v0 * DT + v0 ** 2 / 12.0 - 100.0
    qa, qb = DT ** 2 / 12.0, 2.0 * v0 * DT / 12.0 + DT ** 2 / 2.0
    a_stop = (-qb + math.sqrt(qb * qb - 4.0 * qa * c)) / (2.0 * qa)
    assert a_clear == pytest.approx(-2.25) and a_stop == pytest.approx(-4.712, abs=1e-3)
    expected = (cands < a_stop) | (cands >= a_clear)
    np.testing.assert_array_equal(got, expected)
    assert 0 < expected.sum() < len(cands)
    # a later phantom admits more; none at all admits everything
    later = admissible(s0, v0, cands, [gate], [_phantom(3.0)], DT, A_MIN, 12.0)
    assert later.sum() > got.sum() and np.all(later[got])
    assert admissible(s0, v0, cands, [gate], [Agents()], DT, A_MIN, 12.0).all()


@pytest.mark.unit
def test_an_observed_vehicle_admits_going_after_it():
    gate = _hand_gate()
    cands = np.linspace(A_MIN, 2.5, 43)
    # an observed vehicle at 10 m/s, in the overlap range [50, 60] from 1.0 s to 2.0 s
    late = Agents(observed=[(40.0, 10.0)])
    ok = admissible(94.5, 8.0, cands, [gate], [late], DT, A_MIN, 12.0)
    # held from 94.5 m at 8 m/s the ego is at 100 m (the zone) by ~0.7 s whatever it does,
    # so it must clear 106 m before 1.0 s (impossible) or keep out of the zone until 2.0 s
    s_at_2 = 94.5 + 8.0 * 2.0 + 0.5 * cands * 4.0
    stop_b = 94.5 + 0.8 + 0.005 * cands + (8.0 + 0.1 * cands) ** 2 / 12.0
    keeps_out = np.where(cands < 0, np.minimum(94.5 + 32.0 / np.maximum(-cands, 1e-9),
                                               s_at_2), s_at_2) < 100.0
    np.testing.assert_array_equal(ok, keeps_out | (stop_b < 100.0))
    assert ok.any() and not ok.all()


@pytest.mark.unit
def test_inside_a_zone_it_must_be_cleared_unless_it_is_standing_at_its_edge():
    gate = _hand_gate()
    cands = np.linspace(A_MIN, 2.5, 43)
    # inside (centre at 101 m): stopping is no longer an option; clear 106 m by 1.0 s
    ok = admissible(101.0, 5.0, cands, [gate], [_phantom(1.03)], DT, A_MIN, 12.0)
    np.testing.assert_array_equal(ok, 101.0 + 5.0 + 0.5 * cands >= 106.0)
    # someone there now: nothing is admissible
    assert not admissible(101.0, 5.0, cands, [gate], [_phantom(0.0)], DT, A_MIN, 12.0).any()
    # standing a few centimetres into the zone (where SUMO let it roll): it may stay
    stand = admissible(100.05, 0.0, cands, [gate], [_phantom(0.5)], DT, A_MIN, 12.0)
    np.testing.assert_array_equal(stand, cands <= 0.0)
    assert not admissible(100.3, 0.0, cands, [gate], [_phantom(0.5)], DT, A_MIN, 12.0).any()


@pytest.mark.unit
def test_leader_ahead_leaves_room_for_the_fail_safe_stop():
    cands = np.linspace(A_MIN, 2.5, 43)
    s0, v0, margin = 50.0, 10.0, 0.5
    # a leader standing 14.5 m ahead (centre to centre): the stop after one step must end
    # 4.5 m + margin behind it; a leader driving away at 12 m/s never limits anything
    ok = leader_safe(s0, v0, cands, [(s0 + 14.5, 0.0, 4.5)], 4.5, margin, DT, A_MIN, 12.0)
    s1 = s0 + v0 * DT + 0.5 * cands * DT ** 2
    v1 = v0 + cands * DT
    np.testing.assert_array_equal(ok, s1 + v1 ** 2 / 12.0 < s0 + 14.5 - 4.5 - margin)
    assert 0 < ok.sum() < len(cands)
    assert leader_safe(s0, v0, cands, [(s0 + 6.0, 12.0, 4.5)], 4.5, margin, DT, A_MIN,
                       12.0).all()


# --- the planner on the synthetic geometry (no SUMO simulation) ------------------------------


@pytest.mark.unit
def test_phantom_at_the_sensor_range_edge_arrives_when_computed_by_hand(rm_open, cfg):
    s_e, range_m = 60.0, 50.0
    obs = _observation(rm_open, s_e, 8.0, range_m)  # no buildings: only the range hides
    cmd = LeadingEdgePlanner(cfg, rm_open, obs.route, np.random.default_rng(0)).plan(obs)
    ex = cmd.explain
    k = ex["phantom_movements"].index(CROSSING)
    # the crossing lane y = -1.75 leaves the sensor disc at x_lim; cells of 0.5 m along
    # s = x + 105 are visible when their midpoint is inside; the leading edge is the
    # downstream end of the last hidden cell, and the phantom's front is there
    sx, sy = obs.ego.x_m, obs.ego.y_m
    x_lim = sx - math.sqrt(range_m ** 2 - (-1.75 - sy) ** 2)
    ds = cfg.leading_edge.lane_sample_m
    k_last = math.floor((x_lim + 105.0) / ds - 0.5)  # last cell whose midpoint is outside
    edge = (k_last + 1) * ds
    assert edge == pytest.approx(81.5)
    s_ph = edge - 0.5 * cfg.traffic.length_m
    assert ex["phantom_s"][k] == pytest.approx(s_ph)
    np.testing.assert_allclose(ex["phantoms_xy"][k], [s_ph - 105.0, -1.75], atol=1e-9)
    # it arrives where its footprint, inflated by the margin, can first touch the ego's path:
    # its front at x = 0.85 (the ego's left side), within the tables' grid rounding
    margin = cfg.leading_edge.margin_m
    gate = next(g for g in gates_for_route(rm_open, obs.route, 4.5, 1.8, 4.5, 1.8, margin)
                if g.zone.other.movement_id == CROSSING)
    first_touch = 0.85 - 0.5 * (4.5 + 2.0 * margin) + 105.0
    assert first_touch - 2 * GRID_M - 1e-9 <= gate.other_in_s <= first_touch + 1e-9
    assert ex["phantom_arrival_s"][k] == pytest.approx((gate.other_in_s - s_ph) / 12.0)
    # far from the junction every zone can still be stopped for: it drives u_d
    assert cmd.accel_mps2 == pytest.approx(_u_d(cfg, obs)) and not ex["failsafe"]
    assert ex["phantoms_xy"].shape == (6, 2) and len(ex["phantom_arrival_s"]) == 6


@pytest.mark.unit
@pytest.mark.parametrize("s_m, speed", [(60.0, 8.0), (97.75, 3.0), (102.0, 4.0), (112.0, 7.0)])
def test_with_everything_visible_and_empty_it_follows_u_d(rm_open, cfg, s_m, speed):
    obs = _observation(rm_open, s_m, speed, 2000.0)  # the whole map in view
    cmd = LeadingEdgePlanner(cfg, rm_open, obs.route, np.random.default_rng(0)).plan(obs)
    assert cmd.accel_mps2 == pytest.approx(_u_d(cfg, obs))
    assert cmd.risk == 0.0 and not cmd.explain["failsafe"]
    # the phantoms stand at the map's edges, ~100 m out: more than 7 s away
    assert np.all(cmd.explain["phantom_arrival_s"] > 7.0)


@pytest.mark.unit
def test_blind_it_stops_before_the_zones_and_ignores_cleared_ones(rm_open, cfg):
    blind = 1.0  # a 1 m sensor: every zone may hold a hidden vehicle right now
    planner = LeadingEdgePlanner(cfg, rm_open, rm_open.movements[ROUTE], np.random.default_rng(0))
    before = planner.plan(_observation(rm_open, 98.2, 3.0, blind))  # front past the line
    assert np.all(before.explain["phantom_arrival_s"] == 0.0)
    safe = before.explain["safe_accels"]
    gates = gates_for_route(rm_open, rm_open.movements[ROUTE], 4.5, 1.8, 4.5, 1.8,
                            cfg.leading_edge.margin_m)
    first = min(g.table.ego_extent[0] for g in gates)  # where the first zone begins
    # exactly those whose one-step-then-brake stop lies short of the first zone
    cands = before.explain["candidates"]
    s1 = 98.2 + 3.0 * DT + 0.5 * cands * DT ** 2
    v1 = 3.0 + cands * DT
    np.testing.assert_array_equal(safe, cands[s1 + v1 ** 2 / 12.0 < first])
    u_d = _u_d(cfg, _observation(rm_open, 98.2, 3.0, blind))
    assert u_d == 2.5 and 0 < len(safe) < len(cands)
    assert before.accel_mps2 == safe.max() and before.risk == 1.0  # u_d is not admissible
    # inside the first zone, blind: nothing is admissible, fail-safe braking
    inside = planner.plan(_observation(rm_open, 103.0, 4.0, blind))
    assert inside.explain["failsafe"] and inside.accel_mps2 == A_MIN
    # past every zone the phantoms are irrelevant
    past = planner.plan(_observation(rm_open, 118.0, 7.0, blind))
    assert len(past.explain["phantom_arrival_s"]) == 0
    assert past.accel_mps2 == pytest.approx(_u_d(cfg, _observation(rm_open, 118.0, 7.0, blind)))


@pytest.mark.unit
def test_same_inputs_same_commands(rm, cfg):
    obs = _observation(rm, 97.0, 3.2, 50.0, rm.occluder_segments)
    cmds = [LeadingEdgePlanner(cfg, rm, obs.route, np.random.default_rng(seed)).plan(obs)
            for seed in (0, 1)]
    assert cmds[0] == cmds[1]  # command and risk; the rng is never used
    for key in ("phantoms_xy", "phantom_arrival_s", "safe_accels"):
        np.testing.assert_array_equal(cmds[0].explain[key], cmds[1].explain[key])


@pytest.mark.unit
def test_config_margin_and_phantom_speed_are_honoured(rm_open):
    obs = _observation(rm_open, 60.0, 8.0, 50.0)
    base = Config()
    slow = base.merged({"leading_edge": {"phantom_speed_mps": 6.0, "margin_m": 0.0}})
    ex = [LeadingEdgePlanner(c, rm_open, obs.route, np.random.default_rng(0)).plan(obs).explain
          for c in (base, slow)]
    k = ex[0]["phantom_movements"].index(CROSSING)
    # half the speed, and a later first touch without the margin: more than twice the time
    assert ex[1]["phantom_arrival_s"][k] > 2.0 * ex[0]["phantom_arrival_s"][k]


# --- behaviour in SUMO ------------------------------------------------------------------------


def _other(rm, movement_id: str, speed: float, arrival_s: float) -> OtherSpec:
    """An other whose front reaches its stop line at ``arrival_s`` (SPEC §3's departure rule)."""
    return timed_other(rm.movements[movement_id], "o0", speed, arrival_s, 4.5, 0.1)


def _scenario(rm, others=(), seed: int = 0) -> Scenario:
    m = rm.movements[ROUTE]
    ego = EgoSpec(ROUTE, m.stop_s - 50.0, 9.0, m.exit_s + 30.0)
    return Scenario(rm.name, str(rm.folder), seed, 0, ego, tuple(others))


@pytest.mark.sumo
@pytest.mark.parametrize("movement_id, speed, arrival_s, stop_line_mps", [
    ("E2C_0>C2S_0", 8.0, 10.0, 3.0),  # a left turn from behind the right-hand corner building
    ("W2C_0>C2E_0", 12.0, 6.0, 8.0),  # an ego that barely slows: the left-hand one at 12 m/s
])
def test_a_vehicle_hidden_behind_the_corner_hits_naive_but_not_leading_edge(
        rm, movement_id, speed, arrival_s, stop_line_mps):
    cfg = Config().merged({"desired": {"stop_line_speed_mps": stop_line_mps}})
    sc = _scenario(rm, [_other(rm, movement_id, speed, arrival_s)])
    naive = run_episode(rm, sc, "naive", cfg, record=True)
    assert naive.row["outcome"] == "collision" and naive.row["collision_other"] == "o0"
    stop = rm.movements[ROUTE].stop_s
    first_seen = next(st for st in naive.steps if "o0" in st.observed_ids)
    assert first_seen.ego.front_s_m > stop - 5.0  # hidden until the ego was at the corner
    res = run_episode(rm, sc, "leading-edge", cfg, record=True)
    assert res.row["outcome"] == "goal"
    assert res.row["min_distance_m"] > 0.0


@pytest.mark.sumo
def test_same_scenario_same_trajectory(rm, cfg):
    sc = _scenario(rm, [_other(rm, CROSSING, 9.0, 7.0)])
    runs = [run_episode(rm, sc, "leading-edge", cfg, record=True) for _ in range(2)]
    a, b = (np.array([st.command.accel_mps2 for st in r.steps]) for r in runs)
    assert len(a) > 50
    np.testing.assert_array_equal(a, b)
    assert runs[0].row["outcome"] == runs[1].row["outcome"] == "goal"


@pytest.mark.unit
@pytest.mark.parametrize("key, value", [("margin_m", -0.1), ("lane_sample_m", 0.0),
                                        ("phantom_speed_mps", 0.0), ("n_candidates", 1)])
def test_config_rejects_bad_values(key, value):
    with pytest.raises(ConfigError, match=f"leading_edge.{key}"):
        Config().merged({"leading_edge": {key: value}})


# --- plans_clear against its definition ------------------------------------------------------


def _plans_clear_by_definition(s, t, gates, agents, s0, v0, clear_s, observed_clear_s):
    """plans_clear as its docstring states it, zone by zone and agent by agent, with every
    overlap interval tested for being in reach (lo <= hi) explicitly."""
    bad = np.zeros(s.shape[:2], dtype=bool)
    look = np.where(np.abs(s - s0) <= 1e-9, s - 0.1, s) if v0 <= 1e-3 else s
    for k, (g, ag) in enumerate(zip(gates, agents, strict=True)):
        lo, hi = g.lookup_cells(np.floor(look / GRID_M).astype(np.int64))
        lo_p = np.minimum(lo[..., :-1], lo[..., 1:])
        hi_p = np.maximum(hi[..., :-1], hi[..., 1:])
        reach = lo_p <= hi_p
        before = s < clear_s[k]
        if np.isfinite(ag.phantom_front_s):
            front = ag.phantom_front_s + ag.phantom_speed_mps * t[1:]
            bad |= np.any(before[..., :-1] & reach & (front >= lo_p), axis=-1)
            bad |= before[..., -1] & (lo[..., -1] <= hi[..., -1])
        live_o = (s[..., :-1] < observed_clear_s[k]) & reach
        for s_o, v_o in ag.observed:
            o = s_o + v_o * t
            bad |= np.any(live_o & (o[1:] >= lo_p) & (o[:-1] <= hi_p), axis=-1)
    return ~bad


@pytest.mark.parametrize("monotone", [True, False])
@pytest.mark.parametrize("seed", range(6))
def test_plans_clear_agrees_with_its_definition_on_random_plans(rm, seed, monotone):
    """The check (a compiled loop over plans, zones and steps that stops at a plan's first
    conflict, the upper ends of the overlap intervals only where observed vehicles need them)
    decides exactly as the definition does, on every gate of a real network's busiest routes,
    for random plans, phantoms and observed vehicles; also for plans that go back and forth
    and with the gates' own clearing points (the defaults)."""
    from sumo_bireach.planners.shared.gates import plans_clear

    rng = np.random.default_rng(seed)
    outcomes = np.zeros(2, dtype=int)  # plans found not clear, clear
    for route in list(rm.movements.values())[::3]:
        gates = gates_for_route(rm, route, 4.5, 1.8, 4.5, 1.8, 0.5)
        if not gates:
            continue
        for grid in gates:  # the grids hold intervals or "no overlap", nothing in between
            lo, hi = grid._route_grid
            assert np.array_equal(np.isfinite(lo), np.isfinite(hi))
            assert np.all(lo[np.isfinite(lo)] <= hi[np.isfinite(lo)])
        t = np.arange(0.0, 7.05, 0.1)
        first = min(g.table.ego_extent[0] for g in gates)
        s0 = float(rng.uniform(first - 15.0, first + 5.0))
        v0 = float(rng.choice([0.0, rng.uniform(0.0, 12.0)]))
        acc = rng.uniform(-6.0, 2.5, size=(3, 12, 1))
        s = s0 + np.maximum(v0 * t + 0.5 * acc * t * t, 0.0)
        if monotone:
            s = np.maximum.accumulate(s, axis=-1)
        else:  # jitter back and forth by up to two cells
            s = s + rng.uniform(-0.5, 0.5, s.shape)
        agents = []
        for g in gates:
            ag = Agents(float(rng.uniform(g.other_in_s - 40.0, g.other_in_s)) if rng.random() < 0.7
                        else -np.inf, float(rng.uniform(4.0, 12.0)))
            ag.observed = [(float(rng.uniform(g.other_in_s - 30.0, g.other_last_s + 5.0)),
                            float(rng.uniform(0.0, 12.0))) for _ in range(rng.integers(0, 4))]
            agents.append(ag)
        clear = [g.clear_s - float(rng.choice([0.0, rng.uniform(0.0, 8.0)])) for g in gates]
        observed_clear = [c + float(rng.uniform(0.0, 10.0)) for c in clear]
        for sel in [[k] for k in range(len(gates))] + [list(range(len(gates)))]:
            args = ([gates[k] for k in sel], [agents[k] for k in sel], s0, v0,
                    [clear[k] for k in sel], [observed_clear[k] for k in sel])
            want = _plans_clear_by_definition(s, t, *args)
            assert np.array_equal(plans_clear(s, t, *args), want)
            own = [gates[k].clear_s for k in sel]
            assert np.array_equal(plans_clear(s, t, *args[:4]),
                                  _plans_clear_by_definition(s, t, *args[:4], own, own))
            outcomes += np.bincount(want.ravel().astype(int), minlength=2)
    assert outcomes.min() > 20  # both verdicts, many times


@pytest.mark.unit
def test_leading_edges_of_all_zones_at_once_equal_each_path_visibility(rm_open):
    """The planner's one call (the whole path upstream of each zone) gives the leading edge of
    each zone's full path_visibility, exactly."""
    from sumo_bireach.planners.shared.lane_visibility import (
        leading_edges_within,
        path_visibility,
    )

    route = rm_open.movements[ROUTE]
    gates = gates_for_route(rm_open, route, 4.5, 1.8, 4.5, 1.8, 0.5)
    rng = np.random.default_rng(5)
    for trial in range(40):
        # a few random square occluders near the junction, a random sensor position and range
        centres = rng.uniform(-40.0, 40.0, (int(rng.integers(0, 6)), 2))
        half = rng.uniform(1.0, 8.0, len(centres))
        segs = []
        for (x, y), h in zip(centres, half, strict=True):
            sq = [(x - h, y - h), (x + h, y - h), (x + h, y + h), (x - h, y + h)]
            segs += [(*sq[i], *sq[(i + 1) % 4]) for i in range(4)]
        vis = compute_visibility(route.path.xy(rng.uniform(60.0, 110.0)),
                                 np.array(segs).reshape(-1, 4), NO_VEHICLES,
                                 rng.uniform(20.0, 200.0), 1440)
        active = gates[int(rng.integers(0, len(gates))):]
        s_before = [g.other_last_s + 2.25 + trial % 3 for g in active]
        got = leading_edges_within(vis, [g.zone.other for g in active], s_before, np.inf, 0.5)
        want = [path_visibility(vis, g.zone.other, 0.5).leading_edge(s)
                for g, s in zip(active, s_before, strict=True)]
        assert got == want


@pytest.mark.unit
def test_plans_clear_checks_the_step_into_a_zone_that_ends_past_its_clearing_point(rm):
    """A plan that jumps within one step from short of a zone's reach to past its clearing point
    is caught on that step (its end is in reach while its start is before clearing)."""
    from sumo_bireach.planners.shared.gates import plans_clear

    route = next(r for r in rm.movements.values()
                 if gates_for_route(rm, r, 4.5, 1.8, 4.5, 1.8, 0.5))
    gate = gates_for_route(rm, route, 4.5, 1.8, 4.5, 1.8, 0.5)[0]
    k_a = int(np.flatnonzero(np.isfinite(gate._route_grid[0]))[0])  # the first cell in reach
    s_in = (k_a + 0.5) * GRID_M  # in reach at t = 0.1 s
    s = np.array([[[s_in - 10.0, s_in - 10.0, s_in]]])  # (1, 1, 3)
    t = np.array([0.0, 0.05, 0.1])
    agents = [Agents(gate.other_last_s + 50.0, 10.0)]  # the phantom set is already everywhere
    args = ([gate], agents, float(s[0, 0, 0]), 5.0, [s_in - 0.01], [s_in - 0.01])
    want = _plans_clear_by_definition(s, t, *args)
    assert not want.any()  # the definition: not clear
    assert np.array_equal(plans_clear(s, t, *args), want)


def _plans_numpy(s0, v0, cands, t, dt, a_stop, v_max):
    """Both plans of every candidate (2, C, T), numpy: held, and held for dt then a_stop."""
    from sumo_bireach.planners.shared.particles import frs_const_accel

    held, _ = frs_const_accel(s0, v0, cands[:, None], t[None, :], v_max)
    s1, v1 = frs_const_accel(s0, v0, cands[:, None], dt, v_max)
    after, _ = frs_const_accel(s1, v1, np.full_like(s1, a_stop), np.maximum(t[None, :] - dt, 0.0),
                               v_max)
    return np.stack([held, np.where(t[None, :] <= dt, held, after)])


@pytest.mark.unit
@pytest.mark.parametrize("seed", range(6))
def test_plans_and_candidates_equal_their_plain_formulation(seed):
    """Each plan row equals numpy's frs_const_accel and np.where (bit for bit), and the
    candidate set equals np.unique(np.append(grid, u_d)), on random states and u_d (on the
    grid, between its points, beyond it, zeros of either sign)."""
    from sumo_bireach.planners.leading_edge import candidates_with, plan_row

    rng = np.random.default_rng(seed)
    grid = np.linspace(-6.0, 2.5, 43)
    for _ in range(40):
        u_d = float(rng.choice([rng.uniform(-8.0, 4.0), rng.choice(grid), 0.0, -0.0]))
        want = np.unique(np.append(grid, u_d))
        got = candidates_with(grid, u_d)
        assert got.tobytes() == want.tobytes()
        assert candidates_with(grid[::-1].copy(), u_d).tobytes() == want.tobytes()
        s0, v0 = float(rng.uniform(0.0, 100.0)), float(rng.uniform(0.0, 14.0))
        t = np.arange(0.0, 10.0 + 0.025, 0.05) if rng.random() < 0.5 else \
            np.sort(rng.uniform(0.0, 10.0, 50))
        dt = float(rng.choice([0.1, 0.05, 0.3]))
        plain = _plans_numpy(s0, v0, got, t, dt, -6.0, 15.0)
        row = np.empty(len(t))
        for c, a in enumerate(got):
            for plan in (0, 1):
                plan_row(row, bool(plan), s0, v0, float(a), t, dt, -6.0, 15.0)
                assert row.tobytes() == plain[plan, c].tobytes()


def _held_then_brake(s0, v0, a, hold_s, a_brake, t, v_max):
    """Centre arc lengths (C, T): accel a for hold_s, then a_brake to a stop (numpy)."""
    from sumo_bireach.planners.shared.particles import frs_const_accel, frs_position_at

    a = np.asarray(a, dtype=float)[:, None]
    t = np.asarray(t, dtype=float)[None, :]
    s_hold, v_hold = frs_const_accel(s0, v0, a, hold_s, v_max)
    s1 = frs_position_at(s0, v0, a, np.minimum(t, hold_s), v_max)
    s2 = frs_position_at(s_hold, v_hold, a_brake, np.maximum(t - hold_s, 0.0), v_max)
    return np.where(t <= hold_s, s1, s2)


@pytest.mark.unit
@pytest.mark.parametrize("seed", range(4))
def test_fused_checks_equal_the_plans_checked_one_by_one(rm, seed):
    """admissible (held plan first, the braking plan only where the held one is not clear, in
    one compiled pass) decides as plans_clear does on both plans made with numpy; the compiled
    leader check as the gaps of the numpy plans; the planner's search (candidates by distance
    to u_d until one passes both) picks argmin's choice among those that pass. On every gate
    of a real network's routes, with random states, phantoms and observed vehicles."""
    from sumo_bireach.planners.leading_edge import (
        _CHECK_T,
        candidates_with,
        first_admissible,
    )
    from sumo_bireach.planners.shared.gates import plans_clear

    rng = np.random.default_rng(seed)
    grid = np.linspace(-6.0, 2.5, 21)
    verdicts = np.zeros(2, dtype=int)  # candidates not admissible, admissible
    leader_verdicts = np.zeros(2, dtype=int)  # not clear of the leaders, clear
    for route in rm.movements.values():
        gates = gates_for_route(rm, route, 4.5, 1.8, 4.5, 1.8, 0.5)
        if not gates:
            continue
        first = min(g.table.ego_extent[0] for g in gates)
        s0 = float(rng.uniform(first - 20.0, first + 3.0))
        v0 = float(rng.choice([0.0, rng.uniform(0.0, 13.0)]))
        agents = []
        for g in gates:
            ag = Agents(float(rng.uniform(g.other_in_s - 25.0, g.other_in_s))
                        if rng.random() < 0.8 else -np.inf, float(rng.uniform(4.0, 12.0)))
            ag.observed = [(float(rng.uniform(g.other_in_s - 30.0, g.other_last_s)),
                            float(rng.uniform(0.0, 12.0))) for _ in range(rng.integers(0, 3))]
            agents.append(ag)
        u_d = float(rng.uniform(-7.0, 3.0))
        cands = candidates_with(grid, u_d)
        plans = _plans_numpy(s0, v0, cands, _CHECK_T, DT, A_MIN, 13.9)
        want = plans_clear(plans, _CHECK_T, gates, agents, s0, v0).any(axis=0)
        got = admissible(s0, v0, cands, gates, agents, DT, A_MIN, 13.9)
        assert np.array_equal(got, want)
        verdicts += np.bincount(want.astype(int), minlength=2)

        v_hi = min(v0 + max(float(cands.max()), 0.0) * DT, 13.9)
        t = np.arange(0.0, DT + v_hi / -A_MIN + 2 * 0.05, 0.05)
        s_e = _held_then_brake(s0, v0, cands, DT, A_MIN, t, 13.9)
        # a standing leader just beyond where a random candidate's plan stops: the verdicts
        # then depend on the candidate; and one that drives away, further ahead
        len_l = float(rng.uniform(3.0, 12.0))
        stop = s_e[rng.integers(len(cands)), -1] + 0.5 * (4.5 + len_l) + 0.5
        leaders = [(stop + float(rng.uniform(-0.05, 0.05)), 0.0, len_l)]
        if rng.random() < 0.5:
            leaders.append((stop + float(rng.uniform(0.0, 3.0)), float(rng.uniform(0.0, 3.0)),
                            4.5))
        ok = np.ones(len(cands), dtype=bool)
        for s_l, v_l, len_l in leaders:
            ok &= np.all(s_l + v_l * t[None, :] - s_e - 0.5 * (4.5 + len_l) - 0.5 > 0.0, axis=1)
        assert np.array_equal(leader_safe(s0, v0, cands, leaders, 4.5, 0.5, DT, A_MIN, 13.9), ok)
        leader_verdicts += np.bincount(ok.astype(int), minlength=2)

        # the planner's search: the admissible candidate closest to u_d, as argmin picks it
        order = np.argsort(np.abs(cands - u_d), kind="stable")
        for lead in (leaders, []):
            both = got & (ok if lead else True)
            k = first_admissible(s0, v0, cands, order, gates, agents, lead, 4.5, 0.5, DT, A_MIN,
                                 13.9)
            if both.any():
                safe = cands[both]
                assert cands[k] == safe[np.argmin(np.abs(safe - u_d))]
                assert (k == np.argmin(np.abs(cands - u_d))) == both[np.argmin(np.abs(cands - u_d))]
            else:
                assert k == -1
        no_gates = first_admissible(s0, v0, cands, order, gates, [Agents() for _ in gates],
                                    leaders, 4.5, 0.5, DT, A_MIN, 13.9)
        assert no_gates == (order[ok[order]][0] if ok.any() else -1)
    assert verdicts.min() > 20 and leader_verdicts.min() > 20  # both verdicts, many times
