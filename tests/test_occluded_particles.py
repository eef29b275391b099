"""occluded-particles (SPEC §7, after Yu et al. 2019): phantom sampling, the exact overlap tables,
w_s against direct counts, and its behaviour in SUMO."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import shapely

from sumo_bireach.config import Config, Occluders, WorldConfig
from sumo_bireach.errors import ConfigError
from sumo_bireach.geometry.footprint import rectangle_corners
from sumo_bireach.geometry.path import Path as CurvePath
from sumo_bireach.geometry.visibility import compute_visibility
from sumo_bireach.network import Movement, load_roadmap
from sumo_bireach.planners.base import EgoObs, Observation
from sumo_bireach.planners.occluded_particles import (
    OccludedParticlesPlanner,
    count_overlaps,
    sample_phantoms,
)
from sumo_bireach.planners.shared.conflicts import GRID_M
from sumo_bireach.planners.shared.desired import desired_accel
from sumo_bireach.planners.shared.lane_visibility import PathVisibility, path_visibility
from sumo_bireach.planners.shared.overlap import overlap_tables
from sumo_bireach.planners.shared.particles import frs_position_at
from sumo_bireach.runner.episode.loop import run_episode
from sumo_bireach.scenario import EgoSpec, OtherSpec, Scenario, timed_other

SYNTHETIC = Path(__file__).resolve().parents[1] / "networks" / "synthetic"
ROUTE = "S2C_0>C2N_0"  # straight from the south: six conflict zones
NO_VEHICLES = np.zeros((0, 4, 2))
NO_SEGMENTS = np.zeros((0, 4))


@pytest.fixture(scope="module")
def rm_open():
    return load_roadmap(SYNTHETIC, WorldConfig(occluders=Occluders.OSM))  # no buildings at all


def _observation(rm, s_m: float, speed: float, range_m: float, segments=NO_SEGMENTS
                 ) -> Observation:
    route = rm.movements[ROUTE]
    xy = route.path.xy(s_m)
    ego = EgoObs(s_m=s_m, speed_mps=speed, accel_mps2=0.0, x_m=float(xy[0]), y_m=float(xy[1]),
                 heading_rad=float(route.path.heading(s_m)), length_m=4.5, width_m=1.8)
    vis = compute_visibility(xy, segments, NO_VEHICLES, range_m, 1440)
    return Observation(t_s=0.0, step_s=0.1, ego=ego, route=route, roadmap=rm, visibility=vis,
                       observed=())


def _straight_lane(length_m: float = 200.0) -> Movement:
    path = CurvePath(np.array([[0.0, 0.0], [length_m, 0.0]]))
    return Movement("a_0>b_0", "a", "b", "straight", ("a_0",), {"a_0": 0.0}, {"a_0": 1.0},
                    ("a",), path, 100.0, 110.0)


def _hand_visibility(mv: Movement, hidden: list[tuple[float, float]], ds: float = 0.5
                     ) -> PathVisibility:
    mid = (np.arange(int(math.ceil(mv.length / ds))) + 0.5) * ds
    visible = np.ones(len(mid), dtype=bool)
    for a, b in hidden:
        visible[(mid >= a) & (mid < b)] = False
    return PathVisibility(mv, ds, visible, np.concatenate([[0.0], np.cumsum(visible) * ds]))


def _overlaps(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pairwise (a[k], b[k]) footprint overlap with positive area, by shapely: an oracle
    independent of the separating-axis code under test."""
    inter = shapely.intersection(shapely.polygons(a), shapely.polygons(b))
    return shapely.area(inter) > 1e-9


# --- phantoms and overlaps (no SUMO) ---------------------------------------------------------


@pytest.mark.unit
def test_phantom_count_scales_with_the_occluded_length():
    mv = _straight_lane()
    rng = np.random.default_rng(3)
    stretches = [(20.0, 40.0), (100.0, 140.0), (150.0, 150.5)]  # 20 m, 40 m, one cell
    s, v = sample_phantoms(rng, _hand_visibility(mv, stretches), 1.0, 4.0, 12.0)
    for a, b in stretches:
        assert abs(np.count_nonzero((s >= a) & (s < b)) - (b - a)) <= 1  # 1 per metre, ±1
    assert len(s) == np.count_nonzero([(s >= a) & (s < b) for a, b in stretches])  # none outside
    assert np.all((v >= 4.0) & (v <= 12.0))
    # twice the occluded length, twice the phantoms (±1 per stretch); the density is honoured
    doubled = [(20.0, 60.0), (100.0, 180.0)]
    s2, _ = sample_phantoms(rng, _hand_visibility(mv, doubled), 1.0, 4.0, 12.0)
    s_half, _ = sample_phantoms(rng, _hand_visibility(mv, stretches[:2]), 1.0, 4.0, 12.0)
    assert abs(len(s2) - 2 * len(s_half)) <= 2
    s3, _ = sample_phantoms(rng, _hand_visibility(mv, doubled), 0.5, 4.0, 12.0)
    assert abs(len(s3) - 60) <= 2
    # nothing hidden, nothing sampled
    assert len(sample_phantoms(rng, _hand_visibility(mv, []), 1.0, 4.0, 12.0)[0]) == 0


@pytest.mark.unit
def test_overlap_tables_never_miss_an_overlap_of_the_footprints(rm, cfg):
    margin = cfg.occluded_particles.margin_m
    route = rm.movements[ROUTE]
    rng = np.random.default_rng(5)
    for tab in overlap_tables(rm, route, 4.5, 1.8, 4.5, 1.8, margin):
        other = tab.zone.other
        s_e = rng.uniform(tab.zone.ego_s_in - 8.0, min(tab.zone.ego_s_out + 8.0, route.length),
                          4000)
        s_o = rng.uniform(max(tab.zone.other_s_in - 8.0, 0.0),
                          min(tab.zone.other_s_out + 8.0, other.length), 4000)
        # the footprints where SUMO puts them (front on the lane, heading along the chord)
        e_xy, e_hd = route.path.vehicle_pose(s_e, 4.5)
        o_xy, o_hd = other.path.vehicle_pose(s_o, 4.5)
        ec = rectangle_corners(e_xy, e_hd, 4.5, 1.8)
        oc = rectangle_corners(o_xy, o_hd, 4.5 + 2 * margin, 1.8 + 2 * margin)
        truth = _overlaps(ec, oc)
        lo, hi = tab.lookup(s_e)
        flagged = (s_o >= lo) & (s_o <= hi)
        assert truth.sum() > 50
        assert np.all(flagged[truth])  # never optimistic
        # and hardly ever far off: a flagged pair is nearly always within a grid cell or two of
        # a true overlap (the interval is the hull of the overlapping positions of two
        # neighbouring ego grid points, which on curves can bridge a gap)
        oc_big = rectangle_corners(o_xy, o_hd, 4.5 + 2 * margin + 8 * GRID_M,
                                   1.8 + 2 * margin + 4 * GRID_M)
        near = _overlaps(ec, oc_big)
        assert np.mean(~near[flagged]) < 0.02


@pytest.mark.unit
@pytest.mark.parametrize("sumo_pose", [True, False])
def test_overlap_tables_equal_their_array_formulation(sumo_pose):
    """The compiled hull of overlapping positions against the array code it replaced:
    rect_pairs_overlap on every pair within reach and np.minimum.at / np.maximum.at."""
    from sumo_bireach.geometry.footprint import rect_pairs_overlap
    from sumo_bireach.planners.shared.overlap import _CURVE_PAD_M, _poses

    le, we, lo, wo = 4.5, 1.8, 4.8, 2.0
    for net in ("synthetic", "austin-152388954", "austin-152393442"):
        rm = load_roadmap(SYNTHETIC.parent / net)
        for route in rm.movements.values():
            for margin in (0.0, 0.5):
                lo_m, wo_m = lo + 2.0 * margin, wo + 2.0 * margin
                reach = 0.5 * (np.hypot(le + GRID_M, we + _CURVE_PAD_M)
                               + np.hypot(lo_m + GRID_M, wo_m + _CURVE_PAD_M))
                for tab in overlap_tables(rm, route, le, we, lo, wo, margin, sumo_pose):
                    z = tab.zone
                    s_e = tab.ego_s0 + GRID_M * np.arange(len(tab.lo) + 1)
                    s_o = np.arange(max(z.other_s_in - reach, 0.0),
                                    min(z.other_s_out + reach, z.other.length) + GRID_M, GRID_M)
                    (e_xy, e_hd), (o_xy, o_hd) = (_poses(route, s_e, le, sumo_pose),
                                                  _poses(z.other, s_o, lo, sumo_pose))
                    d2 = (np.sum(e_xy * e_xy, axis=1)[:, None]
                          + np.sum(o_xy * o_xy, axis=1)[None, :] - 2.0 * e_xy @ o_xy.T)
                    i, j = np.nonzero(d2 < reach * reach)
                    hit = rect_pairs_overlap(e_xy[i], e_hd[i], le + GRID_M, we + _CURVE_PAD_M,
                                             o_xy[j], o_hd[j], lo_m + GRID_M,
                                             wo_m + _CURVE_PAD_M)
                    lo_k = np.full(len(s_e), np.inf)
                    hi_k = np.full(len(s_e), -np.inf)
                    np.minimum.at(lo_k, i[hit], s_o[j[hit]])
                    np.maximum.at(hi_k, i[hit], s_o[j[hit]])
                    want_lo = np.minimum(lo_k[:-1], lo_k[1:]) - GRID_M
                    want_hi = np.maximum(hi_k[:-1], hi_k[1:]) + GRID_M
                    assert hit.any()
                    assert tab.lo.tobytes() == want_lo.tobytes(), (net, route.movement_id)
                    assert tab.hi.tobytes() == want_hi.tobytes(), (net, route.movement_id)


def _direct_counts(tab, s_e, tau, s_o, v_o):
    """The count written out: every particle (row) against every other at every time."""
    lo, hi = tab.lookup(s_e)
    pos = s_o[None, None, :] + v_o[None, None, :] * tau[:, :, None]
    return ((pos >= lo[..., None]) & (pos <= hi[..., None])).any(axis=1).sum(axis=1)


V_MAX = 13.9


def _particles(rng, n, s_lo, s_hi, t_max=1.5):
    """n particles (s0, v0, a, T) with starts in [s_lo, s_hi): braking to a stop, holding v_max,
    coasting and accelerating, over times up to t_max."""
    s0 = rng.uniform(s_lo, s_hi, n)
    v0 = np.where(rng.random(n) < 0.2, V_MAX, rng.uniform(0.0, V_MAX, n))
    a = np.where(rng.random(n) < 0.1, 0.0, rng.uniform(-6.0, 2.5, n))
    return s0, v0, a, rng.uniform(0.0, t_max, n)


def _trajectories(s0, v0, a, T, m):
    """Each particle's positions and times (N, m) at linspace(0, 1, m)·T (numpy)."""
    tau = np.linspace(0.0, 1.0, m)[None, :] * T[:, None]
    return frs_position_at(s0[:, None], v0[:, None], a[:, None], tau, V_MAX), tau


@pytest.mark.unit
def test_count_overlaps_matches_a_direct_count(rm, cfg):
    route = rm.movements[ROUTE]
    tab = next(t for t in overlap_tables(rm, route, 4.5, 1.8, 4.5, 1.8, 0.5)
               if t.zone.other.movement_id == "W2C_0>C2E_0")
    rng = np.random.default_rng(2)
    n, m, k = 300, 16, 200
    # some particles start far from the zone: the prefilter must drop only those that never
    # reach it
    s0, v0, a, T = _particles(rng, n, 70.0, 125.0)
    s_e, tau = _trajectories(s0, v0, a, T, m)
    e_lo, e_hi = tab.ego_extent
    reaches = (s_e[:, -1] >= e_lo) & (s_e[:, 0] < e_hi)
    assert 0 < reaches.sum() < n
    s_o = rng.uniform(80.0, 112.0, k)
    v_o = rng.uniform(4.0, 12.0, k)
    got = count_overlaps(tab, s0, v0, a, T, m, V_MAX, s_o, v_o)
    np.testing.assert_array_equal(got, _direct_counts(tab, s_e, tau, s_o, v_o))
    assert 0 < got.max() and (got == 0).any()


@pytest.mark.unit
@pytest.mark.parametrize("seed", range(12))
def test_count_overlaps_prefilters_are_exact(rm, seed):
    """The prefilters (a particle passed over unless its trajectory's cells have an overlap
    and some other lies in the band of those cells; the others sorted by position, a run per
    particle) drop only pairs that cannot overlap: the counts equal the direct count on random
    particles (stopping, at v_max, coasting) and others, at the band's edges too (others placed
    exactly where a particle's overlap starts or ends), at one speed too."""
    route = rm.movements[ROUTE]
    tabs = overlap_tables(rm, route, 4.5, 1.8, 4.5, 1.8, 0.5)
    rng = np.random.default_rng(100 + seed)
    tab = tabs[seed % len(tabs)]
    e_lo, e_hi = tab.ego_extent
    n, m = int(rng.integers(1, 400)), int(rng.integers(2, 20))
    s0, v0, a, T = _particles(rng, n, e_lo - 20.0, e_hi + 5.0, 2.0)
    s_e, tau = _trajectories(s0, v0, a, T, m)
    has = tab.lo <= tab.hi
    o_lo, o_hi = float(tab.lo[has].min()), float(tab.hi[has].max())
    k = int(rng.integers(1, 300))
    v_o = rng.uniform(0.0, 15.0, k) if seed % 3 else np.full(k, 9.0)  # one speed, too
    s_o = rng.uniform(o_lo - 30.0, o_hi + 5.0, k)
    # others exactly on an interval's end at t = 0 (tau = 0: pos = s_o)
    lo0, hi0 = tab.lookup(s_e[:, 0])
    ends = np.concatenate([lo0[lo0 <= hi0], hi0[lo0 <= hi0]])
    if len(ends):
        pick = rng.integers(0, len(ends), min(k, 20))
        s_o[:len(pick)] = ends[pick]
    got = count_overlaps(tab, s0, v0, a, T, m, V_MAX, s_o, v_o)
    np.testing.assert_array_equal(got, _direct_counts(tab, s_e, tau, s_o, v_o))


# --- the planner on the synthetic geometry (no SUMO simulation) ------------------------------


@pytest.mark.unit
def test_with_nothing_occluded_it_follows_u_d(rm_open, cfg):
    obs = _observation(rm_open, 60.0, 8.0, 5000.0)  # the whole map in view, nobody there
    u_d = desired_accel(obs.ego.front_s_m, 8.0, obs.route.stop_s, cfg.desired, -6.0)
    planner = OccludedParticlesPlanner(cfg, rm_open, obs.route, np.random.default_rng(0))
    cmds = [planner.plan(obs) for _ in range(6)]
    assert all(c.explain["n_phantoms"] == 0 and c.risk == 0.0 for c in cmds)
    assert all(np.all(c.explain["w_s"] == 1.0) for c in cmds)
    # the resampled actions settle on u_d (w ∝ w_d when nothing is at risk)
    assert all(abs(c.accel_mps2 - u_d) < 0.15 for c in cmds[2:])


@pytest.mark.unit
def test_blind_every_lane_is_full_of_phantoms_and_risk_appears(rm_open, cfg):
    obs = _observation(rm_open, 96.0, 4.0, 1.0)  # a 1 m sensor: nothing is visible
    ex = OccludedParticlesPlanner(cfg, rm_open, obs.route, np.random.default_rng(0)).plan(
        obs).explain
    tabs = overlap_tables(rm_open, obs.route, 4.5, 1.8, 4.5, 1.8, cfg.occluded_particles.margin_m)
    total = sum(t.zone.other.length for t in tabs)  # 1 per metre of every conflicting movement
    assert abs(ex["n_phantoms"] - total) <= len(tabs)
    assert ex["phantoms_xy"].shape == (ex["n_phantoms"], 2)
    assert ex["risk"] > 0.0 and ex["frs_xy"].shape == (cfg.occluded_particles.particles, 2)
    # risk is only where the particle reaches a zone; particles that stay short of all are safe
    first = min(t.ego_extent[0] for t in tabs)
    s_T = ex["frs_xy"][:, 1] + 105.0  # the route runs north along x = 1.75: s = y + 105
    assert np.all(ex["w_s"][s_T < first - 1e-6] == 1.0)
    assert np.any(ex["w_s"][s_T > first + 1.0] < 1.0)
    # half the visibility range, more phantoms: the cost grows with the occluded length
    vis_far = path_visibility(_observation(rm_open, 96.0, 4.0, 60.0).visibility,
                              tabs[0].zone.other)
    assert vis_far.occluded_m < tabs[0].zone.other.length


# --- behaviour in SUMO ------------------------------------------------------------------------


def _other(rm, movement_id: str, speed: float, arrival_s: float) -> OtherSpec:
    """An other whose front reaches its stop line at ``arrival_s`` (SPEC §3's departure rule)."""
    return timed_other(rm.movements[movement_id], "o0", speed, arrival_s, 4.5, 0.1)


def _scenario(rm, others=(), seed: int = 0) -> Scenario:
    m = rm.movements[ROUTE]
    ego = EgoSpec(ROUTE, m.stop_s - 50.0, 9.0, m.exit_s + 30.0)
    return Scenario(rm.name, str(rm.folder), seed, 0, ego, tuple(others))


@pytest.mark.sumo
def test_a_vehicle_hidden_behind_the_corner_hits_naive_but_not_occluded_particles(rm, cfg):
    # a left turn from the east, behind the right-hand corner building, timed to meet u_d
    sc = _scenario(rm, [_other(rm, "E2C_0>C2S_0", 8.0, 10.0)])
    naive = run_episode(rm, sc, "naive", cfg, record=True)
    assert naive.row["outcome"] == "collision" and naive.row["collision_other"] == "o0"
    stop = rm.movements[ROUTE].stop_s
    first_seen = next(st for st in naive.steps if "o0" in st.observed_ids)
    assert first_seen.ego.front_s_m > stop - 5.0  # hidden until the ego was at the corner
    for seed in (0, 1):
        res = run_episode(rm, _scenario(rm, sc.others, seed), "occluded-particles", cfg,
                          record=True)
        assert res.row["outcome"] == "goal"
        before = [st for st in res.steps if st.t_s < first_seen.t_s]
        assert max(st.command.risk for st in before) > 0.0  # the phantoms, before it is seen
    # the phantoms are what saves it: without them (only observed vehicles) it collides
    blind_to_occlusion = cfg.merged({"occluded_particles": {"phantoms_per_m": 1e-6}})
    res = run_episode(rm, sc, "occluded-particles", blind_to_occlusion)
    assert res.row["outcome"] == "collision"


@pytest.mark.sumo
def test_same_seed_same_commands(rm, cfg):
    sc = _scenario(rm, [_other(rm, "W2C_0>C2E_0", 9.0, 7.0)])
    small = Config().merged({"occluded_particles": {"particles": 500}})
    runs = [run_episode(rm, sc, "occluded-particles", small, record=True) for _ in range(2)]
    a, b = (np.array([st.command.accel_mps2 for st in r.steps]) for r in runs)
    assert len(a) > 50
    np.testing.assert_array_equal(a, b)


@pytest.mark.unit
@pytest.mark.parametrize("key, value", [("margin_m", -0.1), ("lane_sample_m", 0.0),
                                        ("phantoms_per_m", 0.0), ("speed_min_mps", 13.0)])
def test_config_rejects_bad_values(key, value):
    with pytest.raises(ConfigError, match=f"occluded_particles.{key}"):
        Config().merged({"occluded_particles": {key: value}})


@pytest.mark.unit
def test_overlap_lookup_is_the_table_entry_inside_and_no_overlap_outside(rm):
    route = rm.movements[ROUTE]
    tab = overlap_tables(rm, route, 4.5, 1.8, 4.5, 1.8, 0.5)[0]
    n = len(tab.lo)
    s = tab.ego_s0 + GRID_M * np.concatenate([np.arange(-3, n + 3) + 0.5, [-1e9, 1e9]])
    lo, hi = tab.lookup(s.reshape(-1, 2))
    assert lo.shape == hi.shape == (len(s) // 2, 2)
    k = np.floor((s - tab.ego_s0) / GRID_M).astype(np.int64)
    inside = (k >= 0) & (k < n)
    want_lo = np.where(inside, tab.lo[np.clip(k, 0, n - 1)], np.inf)
    want_hi = np.where(inside, tab.hi[np.clip(k, 0, n - 1)], -np.inf)
    assert lo.ravel().tobytes() == want_lo.tobytes() and hi.ravel().tobytes() == want_hi.tobytes()


@pytest.mark.unit
@pytest.mark.parametrize("seed", range(6))
def test_lookup_matches_the_plain_formulation(rm, seed):
    """The padded one-gather lookup equals the plain formulation (floor, inside mask, clipped
    gather, where) bit for bit, on random positions around and on the cell edges of every
    table; the sparse tables give every range's least lo and greatest hi of the padded ones."""
    rng = np.random.default_rng(seed)
    route = rm.movements[ROUTE]
    for tab in overlap_tables(rm, route, 4.5, 1.8, 4.5, 1.8, 0.5):
        n = len(tab.lo)
        s = tab.ego_s0 + GRID_M * np.concatenate([rng.uniform(-5, n + 5, 500),
                                                  rng.integers(-3, n + 3, 100)])
        k = np.floor((s - tab.ego_s0) / GRID_M).astype(np.int64)
        inside = (k >= 0) & (k < n)
        want_lo = np.where(inside, tab.lo[np.clip(k, 0, n - 1)], np.inf)
        want_hi = np.where(inside, tab.hi[np.clip(k, 0, n - 1)], -np.inf)
        lo, hi = tab.lookup(s)
        assert lo.tobytes() == want_lo.tobytes() and hi.tobytes() == want_hi.tobytes()
        p_lo, p_hi, _ = tab.padded
        lo_t, hi_t, log2 = tab.padded_ranges
        for _ in range(200):
            ka, kb = np.sort(rng.integers(0, len(p_lo), 2))
            j = log2[kb - ka + 1]
            assert min(lo_t[j, ka], lo_t[j, kb - 2**j + 1]) == p_lo[ka:kb + 1].min()
            assert max(hi_t[j, ka], hi_t[j, kb - 2**j + 1]) == p_hi[ka:kb + 1].max()
