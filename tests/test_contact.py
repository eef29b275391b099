"""The loop's per-step footprints and contact check against their plain formulation: the
ego's and the others' corners, the closest approach (shapely's distance, bit for bit) and the
first overlapping other, on many random scenes; the compiled footprint distance against
shapely's on quads apart, crossing, inside one another and on a grid (touching)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from sumo_bireach.geometry.footprint import overlap_matrix, quad_distances, rectangle_corners
from sumo_bireach.runner.episode.loop import _contact, _footprints
from sumo_bireach.sim.session import VehicleState

pytestmark = pytest.mark.unit


def _state(rng: np.random.Generator, i: int, spread_m: float) -> VehicleState:
    return VehicleState(f"v{i}", float(rng.uniform(-spread_m, spread_m)),
                        float(rng.uniform(-spread_m, spread_m)), float(rng.uniform(-4.0, 4.0)),
                        float(rng.uniform(0.0, 15.0)), "", 0.0,
                        float(rng.choice([4.5, rng.uniform(2.0, 12.0)])),
                        float(rng.choice([1.8, rng.uniform(1.0, 2.6)])))


def _plain_contact(ego, ego_c, others, oth_c, min_dist):
    """Every other's shapely distance; the first whose footprint overlaps the ego's."""
    ego_p = shapely.polygons(ego_c)
    for c in oth_c:
        min_dist = min(min_dist, float(shapely.distance(ego_p, shapely.polygons(c))))
    hits = overlap_matrix(ego_c, oth_c)[0]
    return (int(np.argmax(hits)) if hits.any() else None), min_dist


@pytest.mark.parametrize("seed", range(8))
def test_footprints_and_contact_match_the_plain_formulation(seed):
    rng = np.random.default_rng(seed)
    hits = 0
    for _ in range(60):
        spread = float(rng.choice([3.0, 8.0, 30.0]))
        ego = _state(rng, 0, spread)
        others = tuple(_state(rng, i + 1, spread) for i in range(int(rng.integers(1, 7))))
        ego_c, oth_c = _footprints(ego, others)
        assert ego_c.tobytes() == rectangle_corners(
            np.array([ego.x_m, ego.y_m]), ego.heading_rad, ego.length_m, ego.width_m).tobytes()
        for o, c in zip(others, oth_c, strict=True):
            assert c.tobytes() == rectangle_corners(
                np.array([o.x_m, o.y_m]), o.heading_rad, o.length_m, o.width_m).tobytes()
        min_dist = float(rng.choice([math.inf, rng.uniform(0.0, 20.0)]))
        if rng.random() < 0.5:  # just above one other's distance: it must be found
            k = int(rng.integers(len(others)))
            d_k = float(shapely.distance(shapely.polygons(ego_c), shapely.polygons(oth_c[k])))
            min_dist = d_k + float(rng.uniform(0.0, 0.3))
        got = _contact(ego, ego_c, others, oth_c, min_dist)
        want = _plain_contact(ego, ego_c, others, oth_c, min_dist)
        assert got[0] == want[0]
        assert got[1] == want[1] or (math.isinf(got[1]) and math.isinf(want[1]))
        hits += got[0] is not None
    assert 5 < hits < 55  # scenes with and without contact


def test_no_others_gives_an_empty_footprint_array():
    rng = np.random.default_rng(0)
    ego = _state(rng, 0, 5.0)
    ego_c, oth_c = _footprints(ego, ())
    assert ego_c.shape == (4, 2) and oth_c.shape == (0, 4, 2)


@pytest.mark.parametrize("seed", range(4))
def test_quad_distances_are_shapelys_bit_for_bit(seed):
    rng = np.random.default_rng(seed)
    kinds = {"apart": 0, "crossing": 0, "inside": 0}
    for _ in range(1500):
        spread = float(rng.choice([2.0, 5.0, 20.0]))
        n = int(rng.integers(1, 6))
        a = rectangle_corners(rng.uniform(-spread, spread, 2), rng.uniform(-4.0, 4.0),
                              rng.uniform(1.0, 12.0), rng.uniform(0.5, 3.0))
        b = rectangle_corners(rng.uniform(-spread, spread, (n, 2)), rng.uniform(-4.0, 4.0, n),
                              rng.uniform(1.0, 12.0, n), rng.uniform(0.5, 3.0, n))
        u = rng.random()  # one inside the other, no edges crossing, either way round
        if u < 0.1:
            b[0] = a.mean(axis=0) + 0.04 * (b[0] - b[0].mean(axis=0))
        elif u < 0.2:
            a = b[0].mean(axis=0) + 0.04 * (a - a.mean(axis=0))
        if rng.random() < 0.1:  # on a 1 m grid: shared and axis-parallel edges, touching
            a, b = np.round(a), np.round(b)
        want = shapely.distance(shapely.polygons(a), shapely.polygons(b))
        got = quad_distances(a, b)
        assert got.tobytes() == want.tobytes()
        inside = shapely.contains(shapely.polygons(a), shapely.polygons(b)) | shapely.contains(
            shapely.polygons(b), shapely.polygons(a))
        kinds["apart"] += int((want > 0).sum())
        kinds["inside"] += int(inside.sum())
        kinds["crossing"] += int(((want == 0) & ~inside).sum())
    assert min(kinds.values()) > 100, kinds
