"""Visibility engine and footprints: invariants and an exact shapely oracle."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon, box

from sumo_bireach.geometry.footprint import (
    any_overlap,
    footprints_overlap,
    overlap_matrix,
    rectangle_corners,
)
from sumo_bireach.geometry.visibility import compute_visibility, segments_from_geometry

pytestmark = pytest.mark.unit

R = 50.0
NO_VEHICLES = np.zeros((0, 4, 2))
NO_SEGMENTS = np.zeros((0, 4))


def _car(x: float, y: float, heading: float = 0.0) -> np.ndarray:
    return rectangle_corners(np.array([x, y]), heading, 4.5, 1.8)


def _exact_region(sensor, buildings, vehicle_corners, range_m=R, n_disc=4096):
    """Exact observable region: disc minus every edge's shadow, buildings and vehicles.

    The disc is circumscribed (vertices at R / cos(pi / n)) so it contains the true disc.
    """
    sensor = np.asarray(sensor, dtype=float)
    ang = np.linspace(-np.pi, np.pi, n_disc, endpoint=False)
    rad = range_m / np.cos(np.pi / n_disc)
    disc = Polygon(np.c_[np.cos(ang), np.sin(ang)] * rad + sensor)
    solids = list(buildings) + [Polygon(c) for c in vehicle_corners]
    shadows = []
    for seg in segments_from_geometry(shapely.GeometryCollection(solids)):
        a, b = seg[:2] - sensor, seg[2:] - sensor
        ta, tb = np.arctan2(a[1], a[0]), np.arctan2(b[1], b[0])
        dt = (tb - ta + np.pi) % (2 * np.pi) - np.pi
        far = 2.0 * max(range_m, np.hypot(*a), np.hypot(*b)) + 10.0
        # Far arc from b's direction back to a's, fine enough that its chords stay beyond R.
        arc = tb - np.linspace(0.0, dt, 33)
        ring = np.vstack([a, b, np.c_[np.cos(arc), np.sin(arc)] * far]) + sensor
        shadows.append(Polygon(ring).buffer(0))
    blocked = shapely.union_all(shadows + solids)
    return disc.difference(blocked)


def _random_layout(rng, n_buildings=6, n_vehicles=3):
    """Random rotated buildings and cars around a sensor at the origin that is outside all."""
    while True:
        buildings = []
        for _ in range(n_buildings):
            cx, cy = rng.uniform(-45, 45, 2)
            w, h = rng.uniform(3, 20, 2)
            b = shapely.affinity.rotate(box(cx - w, cy - h, cx + w, cy + h), rng.uniform(0, 180))
            buildings.append(b)
        cars = []
        for _ in range(n_vehicles):
            cars.append(_car(*rng.uniform(-40, 40, 2), rng.uniform(-np.pi, np.pi)))
        cars = np.array(cars).reshape(-1, 4, 2)
        solids = shapely.union_all(buildings + [Polygon(c) for c in cars])
        sensor = rng.uniform(-5, 5, 2)
        if solids.distance(shapely.Point(sensor)) > 0.5:
            return sensor, buildings, cars


# --- observation of vehicles ------------------------------------------------------------------


def test_vehicle_behind_building_not_observed_in_view_observed_beyond_range_not():
    building = box(10, -5, 20, 5)
    segs = segments_from_geometry(building)
    hidden = compute_visibility([0, 0], segs, _car(30, 0))
    assert hidden.observed == (False,)
    in_view = compute_visibility([0, 0], segs, _car(0, 30))
    assert in_view.observed == (True,)
    far = compute_visibility([0, 0], segs, _car(0, R + 5.0))
    assert far.observed == (False,)
    # Straddling the range: its near end is within R, so it is seen.
    edge = compute_visibility([0, 0], segs, _car(0, R + 1.0, np.pi / 2))
    assert edge.observed == (True,)


def test_vehicle_shadows_the_vehicle_behind_it():
    cars = np.stack([_car(10, 0), _car(25, 0)])
    vis = compute_visibility([0, 0], NO_SEGMENTS, cars)
    assert vis.observed == (True, False)
    assert not vis.visible(np.array([[20.0, 0.0], [25.0, 0.5], [14.0, 0.0]])).any()
    assert vis.visible(np.array([[5.0, 0.0], [25.0, 6.0]])).all()
    centres = -np.pi + (np.arange(vis.n_bins) + 0.5) * vis.bin_width_rad
    ahead = np.abs(centres) < np.radians(3.0)
    assert np.all(vis.owner[ahead] == 0)
    assert np.all(vis.owner[np.abs(centres) > np.radians(10.0)] == -1)
    # Without the front car the rear one is seen.
    assert compute_visibility([0, 0], NO_SEGMENTS, cars[1:]).observed == (True,)


def test_observed_agrees_with_exact_visibility_on_random_layouts():
    rng = np.random.default_rng(7)
    n_seen = n_hidden = 0
    for _ in range(25):
        sensor, buildings, cars = _random_layout(rng)
        segs = segments_from_geometry(shapely.MultiPolygon(buildings))
        vis = compute_visibility(sensor, segs, cars)
        exact = _exact_region(sensor, buildings, cars)
        for j, corners in enumerate(cars):
            car = Polygon(corners)
            gap = exact.distance(car)
            if vis.observed[j]:
                n_seen += 1
                assert gap < 1e-6  # observed implies some of its outline is truly seen
            if gap > 1e-3:
                n_hidden += 1
                assert not vis.observed[j]
            # A seen piece of outline wider than 3 bins contains a whole bin, which it must own.
            seen = exact.buffer(1e-7).intersection(car.boundary)
            for piece in shapely.get_parts(seen):
                xy = shapely.get_coordinates(piece) - sensor
                ang = np.unwrap(np.arctan2(xy[:, 1], xy[:, 0]))
                if len(ang) > 1 and np.ptp(ang) > 3 * vis.bin_width_rad:
                    assert vis.observed[j]
    assert n_seen > 5 and n_hidden > 5


# --- buildings and range ----------------------------------------------------------------------


def test_polygon_never_enters_a_building():
    rng = np.random.default_rng(1)
    buildings = [
        box(1.0, -2.0, 6.0, 2.0),  # 1 m from a sensor at the origin
        box(-20, 5, -8, 15),
        shapely.affinity.rotate(box(10, 10, 25, 18), 30),
        shapely.Point(-15, -20).buffer(6.0),
        box(-40, -5, -30, 5).difference(box(-37, -2, -33, 2)),  # courtyard
    ]
    union = shapely.union_all(buildings)
    segs = segments_from_geometry(union)
    sensors = [np.array([0.0, 0.0]), np.array([0.0, 0.999]), np.array([6.001, 0.0])]
    while len(sensors) < 40:
        p = rng.uniform(-35, 35, 2)
        if not union.contains(shapely.Point(p)):
            sensors.append(p)
    for sensor in sensors:
        vis = compute_visibility(sensor, segs, NO_VEHICLES)
        poly = vis.polygon()
        assert poly.is_valid
        assert poly.intersection(union).area < 1e-9
        inside = rng.uniform(-45, 45, (4000, 2))
        inside = inside[shapely.contains_xy(union, inside[:, 0], inside[:, 1])]
        assert not vis.visible(inside).any()


def test_range_is_respected():
    rng = np.random.default_rng(2)
    sensor, buildings, cars = _random_layout(rng)
    for segs, vehicles in [
        (NO_SEGMENTS, NO_VEHICLES),
        (segments_from_geometry(shapely.MultiPolygon(buildings)), cars),
    ]:
        vis = compute_visibility(sensor, segs, vehicles, range_m=R)
        xy = shapely.get_coordinates(vis.polygon()) - sensor
        assert np.hypot(xy[:, 0], xy[:, 1]).max() <= R + 1e-9
        ang = rng.uniform(-np.pi, np.pi, 500)
        beyond = sensor + np.c_[np.cos(ang), np.sin(ang)] * rng.uniform(R, 3 * R, (500, 1))
        assert not vis.visible(beyond).any()
    free = compute_visibility(sensor, NO_SEGMENTS, NO_VEHICLES, range_m=20.0)
    dirs = np.c_[np.cos(ang), np.sin(ang)]
    assert free.visible(sensor + dirs * 19.9).all()
    assert not free.visible(sensor + dirs * 20.1).any()


def test_area_closed_form():
    vis = compute_visibility([3.0, -4.0], NO_SEGMENTS, NO_VEHICLES, range_m=R, n_bins=1440)
    expected = 1440 * 0.5 * R**2 * np.sin(2 * np.pi / 1440)
    assert vis.area_m2() == pytest.approx(expected, rel=1e-12)
    assert vis.polygon().area == pytest.approx(expected, rel=1e-9)
    rng = np.random.default_rng(3)
    for _ in range(5):
        sensor, buildings, cars = _random_layout(rng)
        vis = compute_visibility(
            sensor, segments_from_geometry(shapely.MultiPolygon(buildings)), cars
        )
        assert vis.polygon().is_valid
        assert vis.area_m2() == pytest.approx(vis.polygon().area, rel=1e-9)
        assert vis.area_m2() < 0.99 * expected


# --- oracle -----------------------------------------------------------------------------------


def test_matches_exact_construction():
    rng = np.random.default_rng(4)
    for _ in range(12):
        sensor, buildings, cars = _random_layout(rng)
        segs = segments_from_geometry(shapely.MultiPolygon(buildings))
        vis = compute_visibility(sensor, segs, cars, range_m=R, n_bins=1440)
        exact = _exact_region(sensor, buildings, cars)
        radial = vis.polygon()
        assert radial.difference(exact).area < 1e-6
        assert radial.area >= 0.97 * exact.area
        pts = sensor + rng.uniform(-R - 5, R + 5, (3000, 2))
        # Conservative error is at most r * bin width (0.22 m at 50 m): skip a 0.3 m band.
        far = shapely.distance(exact.boundary, shapely.points(pts)) > 0.3
        truth = shapely.contains_xy(exact, pts[:, 0], pts[:, 1])
        assert far.sum() > 2000
        np.testing.assert_array_equal(vis.visible(pts[far]), truth[far])


def test_coarse_bins_are_still_conservative():
    rng = np.random.default_rng(5)
    for _ in range(5):
        sensor, buildings, cars = _random_layout(rng)
        segs = segments_from_geometry(shapely.MultiPolygon(buildings))
        vis = compute_visibility(sensor, segs, cars, n_bins=90)
        exact = _exact_region(sensor, buildings, cars)
        assert vis.polygon().difference(exact).area < 1e-6
        pts = sensor + rng.uniform(-R, R, (3000, 2))
        seen = vis.visible(pts)
        assert shapely.contains_xy(exact.buffer(1e-9), pts[seen, 0], pts[seen, 1]).all()


def test_degenerate_segments_do_not_break_the_polygon():
    segs = np.array(
        [
            [-5.0, 0.0, 5.0, 0.0],  # through the sensor
            [10.0, 10.0, 20.0, 20.0],  # radial
            [3.0, 3.0, 3.0, 3.0],  # zero length
            [0.0, 0.0, 0.0, 10.0],  # starts at the sensor
        ]
    )
    vis = compute_visibility([0.0, 0.0], segs, NO_VEHICLES)
    assert np.all(np.isfinite(vis.radius_m)) and vis.radius_m.min() >= 1e-6
    assert vis.polygon().is_valid
    # The segment through the sensor blocks a half plane on one side only.
    assert vis.area_m2() < 0.6 * np.pi * R**2
    radial = compute_visibility([0.0, 0.0], segs[1:2], NO_VEHICLES)
    assert not radial.visible(np.array([[15.0, 15.0], [30.0, 30.0]])).any()
    assert radial.visible(np.array([[5.0, 5.0], [15.0, 14.0]])).all()


def test_segments_from_geometry_rings():
    ring_poly = box(0, 0, 10, 10).difference(box(4, 4, 6, 6))
    gc = shapely.GeometryCollection(
        [
            shapely.MultiPolygon([box(20, 0, 21, 1), box(30, 0, 31, 1)]),
            ring_poly,
            shapely.LineString([(0, 0), (1, 1)]),
        ]
    )
    segs = segments_from_geometry(gc)
    assert segs.shape == (16, 4)
    lengths = np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1])
    assert lengths.sum() == pytest.approx(4 + 4 + 40 + 8)
    circle = shapely.Point(0, 0).buffer(10.0, quad_segs=32)
    assert len(segments_from_geometry(circle, tolerance_m=0.5)) < len(
        segments_from_geometry(circle)
    )


# --- bit-for-bit oracle of the fast engine ---------------------------------------------------


def _reference_visibility(sensor, static, corners, range_m=R, n_bins=1440):
    """The plain formulation compute_visibility was optimised from: (radius, owner, observed).

    compute_visibility must reproduce it bit for bit (same IEEE operations, minima rearranged).
    """
    width = 2.0 * np.pi / n_bins
    k_all = np.arange(2 * n_bins) % n_bins
    theta = -np.pi + k_all * (2.0 * np.pi / n_bins)
    cos, sin = np.cos(theta), np.sin(theta)
    sensor = np.array(sensor, dtype=float).reshape(2)
    static = np.asarray(static, dtype=float).reshape(-1, 4)
    corners = np.asarray(corners, dtype=float).reshape(-1, 4, 2)
    n_veh = len(corners)
    offset = np.array([[sensor[0]], [sensor[1]], [sensor[0]], [sensor[1]]])
    veh = np.concatenate([corners, corners[:, [1, 2, 3, 0]]], axis=2).reshape(-1, 4)
    rows = np.concatenate([static.T, veh.T], axis=1) - offset

    def clip_t(ax, ay, ex, ey):
        ee = ex * ex + ey * ey
        t_line = -(ax * ex + ay * ey) / np.where(ee > 0.0, ee, 1.0)
        return t_line, np.minimum(np.maximum(t_line, 0.0), 1.0)

    ax, ay, bx, by = rows
    _, t = clip_t(ax, ay, bx - ax, by - ay)
    cx, cy = ax + t * (bx - ax), ay + t * (by - ay)
    keep = cx * cx + cy * cy < range_m * range_m
    ax, ay, bx, by = (row[keep] for row in rows)
    n_static = int(np.count_nonzero(keep[: len(static)]))
    edge_owner = np.repeat(np.arange(n_veh), 4)[keep[len(static) :]]
    owner = np.full(n_bins, -1, dtype=np.intp)
    observed = np.zeros(n_veh, dtype=bool)
    radius = np.full(n_bins, float(range_m))
    n_seg = len(ax)
    if n_seg:
        ex, ey = bx - ax, by - ay
        t_line, t_seg = clip_t(ax, ay, ex, ey)
        fx, fy = ax + t_line * ex, ay + t_line * ey
        cx, cy = ax + t_seg * ex, ay + t_seg * ey
        d_perp = np.hypot(fx, fy)
        d_a, d_b, d_min = np.hypot(ax, ay), np.hypot(bx, by), np.hypot(cx, cy)
        alpha, beta = np.arctan2(ay, ax), np.arctan2(by, bx)
        dtheta = (beta - alpha + np.pi) % (2.0 * np.pi) - np.pi
        lo = np.where(dtheta >= 0.0, alpha, beta)
        span = np.abs(dtheta)
        k_first = np.ceil((lo + np.pi) / width).astype(np.intp)
        n_edges = np.floor((lo + span + np.pi) / width).astype(np.intp) - k_first + 1
        n_edges = np.maximum(n_edges, 0)
        safe = np.where(d_perp > 0.0, d_perp, 1.0)
        num, gx, gy = d_perp, fx / safe, fy / safe
        degenerate = d_perp <= 1e-6 * np.maximum(d_a, d_b)
        mid = lo + 0.5 * span
        num = np.where(degenerate, d_min * np.cos(0.5 * span), num)
        gx = np.where(degenerate, np.cos(mid), gx)
        gy = np.where(degenerate, np.sin(mid), gy)
        point_angle = np.concatenate([alpha, beta, np.arctan2(cy, cx)])
        point_bin = np.floor((point_angle + np.pi) / width).astype(np.intp) % n_bins
        point_dist = np.concatenate([d_a, d_b, d_min])

        start = np.cumsum(n_edges) - n_edges
        k = np.arange(int(n_edges.sum())) + np.repeat(k_first - start, n_edges)
        edge_dist = np.repeat(num, n_edges) / (
            cos[k] * np.repeat(gx, n_edges) + sin[k] * np.repeat(gy, n_edges)
        )
        edge_min = np.full(2 * n_bins, np.inf)
        np.minimum.at(edge_min, k, edge_dist)
        edge_min = np.minimum(edge_min[:n_bins], edge_min[n_bins:])
        np.minimum.at(radius, point_bin, point_dist)
        np.minimum(radius, edge_min, out=radius)
        np.minimum(radius[:-1], edge_min[1:], out=radius[:-1])
        radius[-1] = min(radius[-1], edge_min[0])
        if len(edge_owner):
            tail = int(start[n_static]) if n_static < n_seg else len(k)
            v_k = k[tail:] % n_bins
            v_dist = edge_dist[tail:]
            v_owner = np.repeat(edge_owner, n_edges[n_static:])
            bins, dists, owners = [v_k, (v_k - 1) % n_bins], [v_dist, v_dist], [v_owner, v_owner]
            for part in range(3):
                sl = slice(part * n_seg + n_static, (part + 1) * n_seg)
                bins.append(point_bin[sl])
                dists.append(point_dist[sl])
                owners.append(edge_owner)
            bins, dists, owners = map(np.concatenate, (bins, dists, owners))
            wins = (dists <= radius[bins]) & (dists < range_m)
            owner[bins[wins]] = owners[wins]
            observed[owners[wins]] = True
    return np.maximum(radius, 1e-6), owner, tuple(bool(o) for o in observed)


def _assert_matches_reference(sensor, static, corners, range_m=R, n_bins=1440):
    static_before = np.array(static, dtype=float, copy=True)
    vis = compute_visibility(sensor, static, corners, range_m, n_bins)
    radius, owner, observed = _reference_visibility(sensor, static, corners, range_m, n_bins)
    np.testing.assert_array_equal(vis.radius_m.view(np.int64), radius.view(np.int64))
    np.testing.assert_array_equal(vis.owner, owner)
    assert vis.observed == observed
    assert np.all(vis.radius_m[vis.owner >= 0] < range_m)  # a bin limited by R is not owned
    np.testing.assert_array_equal(np.asarray(static, dtype=float), static_before)
    return vis


def _oracle_layouts(rng):
    """Random segment sets around a sensor, with the cases the fast paths must get right."""
    for i in range(240):
        kind = i % 8
        sensor = np.round(rng.uniform(-3, 3, 2)) if kind == 7 else rng.uniform(-3, 3, 2)
        n = int(rng.integers(0, 60))
        ang = rng.uniform(-np.pi, np.pi, n)
        u = np.c_[np.cos(ang), np.sin(ang)]
        r1, r2 = rng.uniform(0, 60, (2, n, 1))
        if kind == 0:  # random segments
            segs = rng.uniform(-70, 70, (n, 4)) + np.tile(sensor, 2)
        elif kind == 1:  # radial
            segs = np.c_[sensor + u * r1, sensor + u * r2]
        elif kind == 2:  # through the sensor, some exactly
            segs = np.c_[sensor + u * r1, sensor - u * r2]
            segs[::3] = np.c_[sensor + u[::3] * 5.0, sensor - u[::3] * 5.0]
        elif kind == 3:  # zero length, a third at the sensor
            p = rng.uniform(-60, 60, (n, 2)) + sensor
            p[::3] = sensor
            segs = np.c_[p, p]
        elif kind == 4:  # across the -x axis (atan2 = +-pi), endpoints on it (+0.0 and -0.0)
            x = -rng.uniform(0, 60, n)
            y1, y2 = rng.uniform(0, 30, n), -rng.uniform(0, 30, n)
            y1[::4], y2[1::4] = 0.0, -0.0
            segs = np.c_[x, y1, x + rng.normal(0, 2, n), y2] + np.tile(sensor, 2)
        elif kind == 5:  # crossing the range circle
            tangent = np.c_[-u[:, 1], u[:, 0]] * rng.uniform(0, 20, (n, 1))
            at = sensor + u * (R + rng.normal(0, 0.5, (n, 1)))
            segs = np.c_[at + tangent, at - tangent]
        elif kind == 6:  # tiny, next to the sensor
            segs = rng.normal(0, 1e-3, (n, 4)) + np.tile(sensor, 2)
        else:  # integer grid: endpoints on bin edges for small B
            segs = np.round(rng.uniform(-55, 55, (n, 4)))
        m = int(rng.integers(0, 6))
        centres = sensor + rng.uniform(-60, 60, (m, 2))
        if kind == 5:  # straddling the range
            centres = sensor + R * np.c_[np.cos(ang[:m]), np.sin(ang[:m])] if m <= n else centres
        cars = rectangle_corners(
            centres, rng.uniform(-np.pi, np.pi, m), rng.uniform(1, 12, m), rng.uniform(0.5, 3, m)
        ).reshape(m, 4, 2)
        if m >= 2 and kind in (0, 7):  # an exact duplicate nearby: ties between vehicles
            cars[0] = rectangle_corners(
                sensor + rng.uniform(-20, 20, 2), ang[0] if n else 0.0, 4.5, 1.8
            )
            cars[1] = cars[0]
        if m and kind == 6:  # the sensor inside a vehicle
            cars[0] = rectangle_corners(sensor, 0.3, 4.0, 2.0)
        range_m = (R, 20.0, 1e-3, 75)[i % 4] if i % 5 == 0 else R
        n_bins = (1440, 90, 3, 4, 1441)[i % 5] if i % 3 == 0 else 1440
        yield sensor, segs, cars, range_m, n_bins


def test_matches_reference_formulation_bit_for_bit():
    rng = np.random.default_rng(11)
    n_owned = n_tied = 0
    for sensor, segs, cars, range_m, n_bins in _oracle_layouts(rng):
        vis = _assert_matches_reference(sensor, segs, cars, range_m, n_bins)
        n_owned += bool((vis.owner >= 0).any())
        n_tied += len(cars) >= 2 and bool(np.all(cars[1] == cars[0])) and vis.observed[0]
    assert n_owned > 50 and n_tied > 10
    # Layouts from the other tests: buildings and cars, and input types other than arrays.
    for _ in range(10):
        sensor, buildings, cars = _random_layout(rng)
        segs = segments_from_geometry(shapely.MultiPolygon(buildings))
        _assert_matches_reference(sensor, segs, cars)
        _assert_matches_reference(tuple(sensor), segs.tolist(), cars.tolist(), 50, 720)


def test_bin_edge_and_seam_cases_match_reference():
    # A vehicle corner and segment endpoints exactly at atan2 = +pi (bin 0's start, the last
    # bin position B) and at -pi; segments ending exactly on bin edges (B = 4 and 8).
    car = np.array([[[-10.0, 0.0], [-10.0, -2.0], [-14.0, -2.0], [-14.0, 0.0]]])
    segs = np.array([[-20.0, 0.0, -20.0, 5.0], [-20.0, -0.0, -25.0, -5.0], [3.0, 0.0, 0.0, 3.0]])
    for n_bins in (4, 8, 1440):
        vis = _assert_matches_reference([0.0, 0.0], segs, car, R, n_bins)
        assert vis.observed == (True,)
        _assert_matches_reference([0.0, 0.0], segs, np.concatenate([car, car]), R, n_bins)
        # Alone, a segment from exactly -pi limits the last bin only through that edge.
        for seg in segs[:2]:
            vis = _assert_matches_reference([0.0, 0.0], seg[None], NO_VEHICLES, R, n_bins)
            assert vis.radius_m[-1] == pytest.approx(20.0) and vis.radius_m[0] < R
    # A vehicle touching the range circle from outside (nearest corner exactly at R) is unseen;
    # one reaching into it with a corner exactly at R owns no bin there.
    touching = np.array([[[R, 0.0], [R + 4.0, 0.0], [R + 4.0, 2.0], [R, 2.0]]])
    h = np.linspace(0.0, 2.0 * np.pi, 16, endpoint=False)[6]
    u, v = np.array([np.cos(h), np.sin(h)]), np.array([-np.sin(h), np.cos(h)])
    p = np.array([0.0, R])
    reaching = np.array([[p, p + 4.0 * u, p + 4.0 * u + 2.0 * v, p + 2.0 * v]])
    for n_bins in (8, 1440):
        vis = _assert_matches_reference([0.0, 0.0], NO_SEGMENTS, touching, R, n_bins)
        assert vis.observed == (False,) and np.all(vis.owner == -1)
        vis = _assert_matches_reference([0.0, 0.0], NO_SEGMENTS, reaching, R, n_bins)
        assert vis.observed == (True,)


def test_many_edges_and_table_sizes_match_reference():
    # Enough edge terms to outgrow the cached index ramp, and alternating table sizes.
    circle = shapely.Point(0, 0).buffer(20.0, quad_segs=16).exterior.buffer(1.0)
    segs = segments_from_geometry(circle)
    for n_bins in (40000, 1440, 90, 40000):
        for range_m in (R, 30.0):
            _assert_matches_reference([0.5, -0.25], segs, _car(5, 0)[None], range_m, n_bins)


def _visible_numpy(vis, xy):
    """Visibility.visible as numpy formulated it before its compiled loop."""
    pts = np.asarray(xy, dtype=float)
    dx = pts[..., 0] - vis.sensor_xy[0]
    dy = pts[..., 1] - vis.sensor_xy[1]
    dist = np.hypot(dx, dy)
    with np.errstate(invalid="ignore"):
        idx = np.floor((np.arctan2(dy, dx) + np.pi) / vis.bin_width_rad).astype(np.intp)
    idx %= vis.n_bins
    return dist < vis.radius_m[idx]


def test_visible_matches_the_numpy_formulation_bit_for_bit():
    """The compiled point test gives numpy's answers: on random layouts and points, at the
    sensor, on bin edges and the atan2 = +-pi seam, at the range, for NaN and infinite points,
    and in any leading shape."""
    rng = np.random.default_rng(4)
    n_in = n_out = 0
    for sensor, segs, cars, range_m, n_bins in _oracle_layouts(rng):
        vis = compute_visibility(sensor, segs, cars, range_m, n_bins)
        sx, sy = vis.sensor_xy
        edges = -np.pi + np.arange(n_bins + 1) * vis.bin_width_rad
        r = rng.uniform(0.0, 1.2 * range_m, n_bins + 1)
        pts = np.concatenate([
            vis.sensor_xy + rng.uniform(-1.3 * range_m, 1.3 * range_m, (300, 2)),
            vis.sensor_xy + np.c_[r * np.cos(edges), r * np.sin(edges)],  # on the bin edges
            [[sx - 10.0, sy], [sx - 10.0, sy - 0.0], [sx, sy], [sx + range_m, sy],
             [np.nan, sy], [sx, np.inf], [-np.inf, np.inf]]])
        got = vis.visible(pts)
        want = _visible_numpy(vis, pts)
        assert got.dtype == bool and got.tobytes() == want.tobytes()
        cube = pts[:300].reshape(5, 30, 2, 2).transpose(0, 2, 1, 3)  # not contiguous
        assert vis.visible(cube).tobytes() == _visible_numpy(vis, cube).tobytes()
        assert vis.visible(pts[0]).shape == ()
        n_in += int(got.sum())
        n_out += int((~got).sum())
    assert n_in > 1000 and n_out > 1000


# --- footprints -------------------------------------------------------------------------------


def test_rectangle_corners():
    c = rectangle_corners(np.array([1.0, 2.0]), np.pi / 2, 4.0, 2.0)
    np.testing.assert_allclose(c, [[2, 0], [2, 4], [0, 4], [0, 0]], atol=1e-12)
    many = rectangle_corners(
        np.array([[0.0, 0.0], [1.0, 2.0]]), np.array([0.0, np.pi / 2]), 4.0, 2.0
    )
    assert many.shape == (2, 4, 2)
    np.testing.assert_allclose(many[1], c)
    assert Polygon(many[0]).area == pytest.approx(8.0)
    assert Polygon(many[0]).exterior.is_ccw


def test_footprints_overlap_cases():
    a = rectangle_corners(np.array([0.0, 0.0]), 0.0, 4.0, 2.0)
    touching = rectangle_corners(np.array([4.0, 0.0]), 0.0, 4.0, 2.0)
    assert not footprints_overlap(a, touching)
    assert footprints_overlap(a, rectangle_corners(np.array([3.9, 0.0]), 0.0, 4.0, 2.0))
    assert footprints_overlap(a, rectangle_corners(np.array([0.2, 0.1]), 0.3, 1.0, 0.5))
    # Rotated 45°: its corner reaches sqrt(2) ~ 1.414 along +x from its centre.
    diamond = rectangle_corners
    assert not footprints_overlap(a, diamond(np.array([3.5, 0.0]), np.pi / 4, 2.0, 2.0))
    assert footprints_overlap(a, diamond(np.array([3.3, 0.0]), np.pi / 4, 2.0, 2.0))
    # Axis-aligned bounding boxes overlap, but the diamond's edge separates them.
    assert not footprints_overlap(a, diamond(np.array([3.3, 2.3]), np.pi / 4, 2.0, 2.0))
    corner_touch = diamond(np.array([2.0 + np.sqrt(2), 0.0]), np.pi / 4, 2.0, 2.0)
    assert not footprints_overlap(a, corner_touch)


def test_overlap_matrix_matches_shapely():
    rng = np.random.default_rng(6)
    quads = rectangle_corners(
        rng.uniform(-5, 5, (40, 2)),
        rng.uniform(-np.pi, np.pi, 40),
        rng.uniform(1, 5, 40),
        rng.uniform(0.5, 2, 40),
    )
    got = overlap_matrix(quads, quads)
    polys = [Polygon(q) for q in quads]
    want = np.array([[p.intersection(q).area > 1e-9 for q in polys] for p in polys])
    np.testing.assert_array_equal(got, want)
    assert any_overlap(quads[0], quads[1:]) == bool(want[0, 1:].any())
    assert not any_overlap(quads[0], np.zeros((0, 4, 2)))
