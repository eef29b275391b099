"""The ego's observable region X_s: a 360° range sensor occluded by buildings and vehicles.

The region is an angular-bin star polygon: bin i is clear up to r_i, the minimum over the whole
bin of the ray-hit distance of every occluder edge, so it is an inner (conservative)
approximation of the exact region with at most one bin of angular error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numba
import numpy as np
import shapely
from numpy.typing import ArrayLike

from ..caches import cache

_TWO_PI = 2.0 * np.pi
# Radii are kept strictly positive so the star polygon stays simple (valid).
_MIN_RADIUS_M = 1e-6
# A segment whose supporting line passes closer than this fraction of its far end to the sensor
# is treated as degenerate (radial or through the sensor): d_perp / cos is ill-conditioned.
_DEGENERATE_REL = 1e-6


@cache(maxsize=8)
def _bin_edges(n_bins: int) -> tuple[np.ndarray, np.ndarray]:
    """cos and sin of the unwrapped bin edges -pi + k*2pi/B, k in [0, 2B)."""
    k = np.arange(2 * n_bins) % n_bins  # fold so edge k and k + B are bit-identical
    theta = -np.pi + k * (_TWO_PI / n_bins)
    cos, sin = np.cos(theta), np.sin(theta)
    cos.setflags(write=False)
    sin.setflags(write=False)
    return cos, sin


@dataclass(frozen=True, eq=False)
class Visibility:
    """Observable region of one sensor at one instant.

    Attributes:
        sensor_xy: sensor position (2,), m.
        range_m: sensor range R, m.
        n_bins: number B of angular bins over [-pi, pi).
        radius_m: clear radius per bin (B,), m, in [1e-6, R].
        owner: index of the vehicle limiting each bin (B,), -1 for static or range.
        observed: per given vehicle, whether part of its footprint is seen.
    """

    sensor_xy: np.ndarray
    range_m: float
    n_bins: int
    radius_m: np.ndarray
    owner: np.ndarray
    observed: tuple[bool, ...]

    @property
    def bin_width_rad(self) -> float:
        """Angular width of one bin, rad."""
        return _TWO_PI / self.n_bins

    def visible(self, xy: ArrayLike) -> np.ndarray:
        """Whether points are in clear line of sight and range.

        Args:
            xy: points, shape (..., 2), m.

        Returns:
            Boolean array of shape (...): distance < r[bin(angle)] (so also < R).
        """
        pts = np.asarray(xy, dtype=float)
        flat = np.ascontiguousarray(pts.reshape(-1, 2))
        return _visible(flat, *self.point_test).reshape(pts.shape[:-1])

    @cached_property
    def point_test(self) -> tuple[float, float, float, int, np.ndarray, float]:
        """The arguments after the point of :func:`point_visible`, the test of :meth:`visible`
        for compiled callers: the sensor's x and y, the bin width, the bin count, the radii and
        the largest of them."""
        return (float(self.sensor_xy[0]), float(self.sensor_xy[1]), self.bin_width_rad,
                int(self.n_bins), self.radius_m, float(self.radius_m.max()))

    def vertices(self) -> np.ndarray:
        """Star-polygon vertices (r_i, phi_i), (r_i, phi_{i+1}) per bin, shape (V, 2), m.

        Consecutive duplicates (equal radii of neighbouring bins) are dropped.
        """
        cos, sin = (t[: self.n_bins] for t in _bin_edges(self.n_bins))
        r = self.radius_m
        nxt = np.roll(np.arange(self.n_bins), -1)
        xy = np.empty((self.n_bins, 2, 2))
        xy[:, 0, 0], xy[:, 0, 1] = r * cos, r * sin
        xy[:, 1, 0], xy[:, 1, 1] = r * cos[nxt], r * sin[nxt]
        keep = np.ones((self.n_bins, 2), dtype=bool)
        # Bin i's start vertex repeats bin i-1's end vertex when the radii agree.
        keep[:, 0] = r != np.roll(r, 1)
        xy = xy.reshape(-1, 2)[keep.reshape(-1)]
        return xy + self.sensor_xy

    @cached_property
    def _polygon(self) -> shapely.Polygon:
        return shapely.Polygon(self.vertices())

    def polygon(self) -> shapely.Polygon:
        """The observable region as a valid shapely Polygon (chords inside the arcs), m."""
        return self._polygon

    def area_m2(self) -> float:
        """Area of polygon() in closed form (one triangle per bin), m^2."""
        return float(0.5 * np.sin(self.bin_width_rad) * np.sum(self.radius_m**2))


def segments_from_geometry(geom: shapely.Geometry, tolerance_m: float = 0.0) -> np.ndarray:
    """Boundary edges of the polygons in a geometry, exterior and interior rings.

    Args:
        geom: Polygon, MultiPolygon or GeometryCollection (nested too); non-polygonal
            parts are ignored.
        tolerance_m: simplification tolerance, m; 0 keeps every vertex. Simplified edges may
            move inwards by up to this much, so keep it well below the sensing margins.

    Returns:
        Segments [x1, y1, x2, y2], shape (K, 4), m; zero-length edges dropped.
    """
    if tolerance_m > 0.0:
        geom = shapely.simplify(geom, tolerance_m, preserve_topology=True)
    parts = np.asarray(shapely.get_parts(geom))
    # get_parts flattens one level; collections may nest (type ids 4..7 are multi-parts).
    while len(parts) and np.any(shapely.get_type_id(parts) >= 4):
        parts = np.asarray(shapely.get_parts(parts))
    polys = parts[(shapely.get_type_id(parts) == 3) & ~shapely.is_empty(parts)]
    if not len(polys):
        return np.zeros((0, 4))
    xy, ring = shapely.get_coordinates(shapely.get_rings(polys), return_index=True)
    same_ring = ring[:-1] == ring[1:]
    segs = np.hstack([xy[:-1], xy[1:]])[same_ring]
    return segs[np.any(segs[:, :2] != segs[:, 2:], axis=1)]


def compute_visibility(
    sensor_xy: ArrayLike,
    static_segments: ArrayLike,
    vehicle_corners: ArrayLike,
    range_m: float = 50.0,
    n_bins: int = 1440,
) -> Visibility:
    """Observable region of a 360° sensor among static edges and vehicle rectangles.

    Each bin's radius is the minimum over the occluder edges within range of their terms: the
    minimum of an edge's hit distance over (its span intersect a bin) lies at a bin edge inside
    the span, at an endpoint, or at the edge's closest point, so a bin's radius is the minimum
    of the two bin-edge values and the point values that fall in it.

    Args:
        sensor_xy: sensor position (2,), m.
        static_segments: occluder edges [x1, y1, x2, y2], shape (K, 4), m.
        vehicle_corners: other vehicles' footprints, shape (M, 4, 2), m, corners in order.
        range_m: sensor range R, m.
        n_bins: angular bins B over [-pi, pi).

    Returns:
        The Visibility; `observed[j]` says whether vehicle j limits some bin within R.
    """
    # This runs once per simulation step: the arithmetic is one compiled loop (_star), which
    # computes every float by the same IEEE operations on the same operands as the plain
    # formulation it replaced (tests/test_visibility.py keeps that as a bit-for-bit oracle):
    # numba compiles without fast-math, so nothing is reassociated or fused.
    if not range_m > 0.0:
        raise ValueError(f"range_m must be positive, got {range_m}")
    if int(n_bins) != n_bins or n_bins < 3:
        raise ValueError(f"n_bins must be an integer >= 3, got {n_bins}")
    n_bins = int(n_bins)
    sensor = np.array(sensor_xy, dtype=float).reshape(2)  # a copy: it is frozen below
    static = np.ascontiguousarray(static_segments, dtype=float).reshape(-1, 4)
    corners = np.ascontiguousarray(vehicle_corners, dtype=float).reshape(-1, 4, 2)
    cos, sin = _bin_edges(n_bins)
    radius, owner, observed = _star(float(sensor[0]), float(sensor[1]), static, corners,
                                    float(range_m), n_bins, cos, sin)
    np.maximum(radius, _MIN_RADIUS_M, out=radius)
    for arr in (sensor, radius, owner):
        arr.setflags(write=False)
    return Visibility(
        sensor_xy=sensor,
        range_m=float(range_m),
        n_bins=n_bins,
        radius_m=radius,
        owner=owner,
        observed=tuple(observed.tolist()),
    )


def warm_up() -> None:
    """Load (or, the first time on a machine, compile) the compiled visibility loop, so that a
    worker pays for it before it is timed rather than in its first simulation."""
    car = np.array([[[5.0, -1.0], [9.0, -1.0], [9.0, 1.0], [5.0, 1.0]]])
    vis = compute_visibility((0.0, 0.0), np.array([[-5.0, 5.0, 5.0, 5.0]]), car, 50.0, 16)
    pts = np.zeros((1, 2))
    vis.visible(pts)
    pts.flags.writeable = False  # the planners' cached cell midpoints
    vis.visible(pts)


@numba.njit(cache=True)
def point_visible(x, y, sx, sy, width, n_bins, radius, r_max):
    """Visibility.visible for one point (x, y), the sensor at (sx, sy), for compiled callers:
    visible when its distance from the sensor is below the radius of its angular bin
    floor((atan2(dy, dx) + pi) / width) mod B (atan2 may return +pi exactly, which is bin 0's
    start); a NaN point is not. ``r_max`` is the largest radius: a point at least that far
    is hidden whatever its bin, so its angle is not computed."""
    dx = x - sx
    dy = y - sy
    dist = math.hypot(dx, dy)
    if dist >= r_max:
        return False
    pos = (math.atan2(dy, dx) + np.pi) / width
    if not (dist == dist and pos == pos):
        return False
    return dist < radius[np.int64(math.floor(pos)) % n_bins]


@numba.njit(cache=True)
def _visible(xy, sx, sy, width, n_bins, radius, r_max):
    """Visibility.visible's loop: :func:`point_visible` of each point."""
    out = np.empty(xy.shape[0], np.bool_)
    for i in range(xy.shape[0]):
        out[i] = point_visible(xy[i, 0], xy[i, 1], sx, sy, width, n_bins, radius, r_max)
    return out


@numba.njit(cache=True)
def _np_min(a: float, b: float) -> float:
    """numpy's minimum of two floats: a NaN in either wins."""
    if a <= b or a != a:
        return a
    return b


@numba.njit(cache=True)
def _star(sx, sy, static, corners, range_m, n_bins, cos_t, sin_t):  # noqa: C901 (one loop nest)
    """Bin radii (B,) before the 1e-6 floor, the owner of each bin (B,) and which vehicles own
    one (M,), the sensor at (sx, sy); cos_t, sin_t: the unwrapped bin edges (2B,).

    Each bin's radius is the minimum of the terms of the occluder edges within range: the
    edge's hit distance num / (u . g) at each bin edge u inside its angular span, and the
    distances of its endpoints a, b and closest point c in the bins they fall in.
    """
    n_stat = static.shape[0]
    n_veh = corners.shape[0]
    n_all = n_stat + 4 * n_veh
    # segments a -> b relative to the sensor, static then vehicle edges (corner i to i + 1)
    ax = np.empty(n_all)
    ay = np.empty(n_all)
    bx = np.empty(n_all)
    by = np.empty(n_all)
    for i in range(n_stat):
        ax[i] = static[i, 0] - sx
        ay[i] = static[i, 1] - sy
        bx[i] = static[i, 2] - sx
        by[i] = static[i, 3] - sy
    for v in range(n_veh):
        for c in range(4):
            j = n_stat + 4 * v + c
            ax[j] = corners[v, c, 0] - sx
            ay[j] = corners[v, c, 1] - sy
            bx[j] = corners[v, (c + 1) % 4, 0] - sx
            by[j] = corners[v, (c + 1) % 4, 1] - sy
    # the segments whose closest point c is within range, with c and the foot f of the
    # perpendicular: c = a + t_seg e, f = a + t_line e, e = b - a
    seg = np.empty(n_all, np.intp)
    cx = np.empty(n_all)
    cy = np.empty(n_all)
    fx = np.empty(n_all)
    fy = np.empty(n_all)
    n_seg = 0
    n_static = 0
    for j in range(n_all):
        ex = bx[j] - ax[j]
        ey = by[j] - ay[j]
        ee = ex * ex + ey * ey
        t_line = -(ax[j] * ex + ay[j] * ey)
        if ee > 0.0:
            t_line = t_line / ee
        t_seg = t_line
        if t_seg < 0.0:
            t_seg = 0.0
        if t_seg > 1.0:
            t_seg = 1.0
        c_x = ax[j] + t_seg * ex
        c_y = ay[j] + t_seg * ey
        if c_x * c_x + c_y * c_y < range_m * range_m:
            seg[n_seg] = j
            cx[n_seg] = c_x
            cy[n_seg] = c_y
            fx[n_seg] = ax[j] + t_line * ex
            fy[n_seg] = ay[j] + t_line * ey
            n_seg += 1
            if j < n_stat:
                n_static += 1
    owner = np.full(n_bins, -1, np.intp)
    observed = np.zeros(n_veh, np.bool_)
    if n_seg == 0:
        return np.full(n_bins, range_m), owner, observed

    # per segment: its edge term (num, g) and its first and end unwrapped bin edge k; its point
    # terms (distance, bin position in [0, B]: atan2 = +pi is bin 0's start)
    width = _TWO_PI / n_bins
    num = np.empty(n_seg)
    gx = np.empty(n_seg)
    gy = np.empty(n_seg)
    k_first = np.empty(n_seg, np.intp)
    k_end = np.empty(n_seg, np.intp)
    point_bin = np.empty((3, n_seg), np.intp)
    point_dist = np.empty((3, n_seg))
    edge_min = np.full(2 * n_bins + 1, range_m)  # unwrapped edge 2B is edge 0
    for s in range(n_seg):
        j = seg[s]
        d_perp = math.hypot(fx[s], fy[s])
        d_a = math.hypot(ax[j], ay[j])
        d_b = math.hypot(bx[j], by[j])
        d_min = math.hypot(cx[s], cy[s])
        alpha = math.atan2(ay[j], ax[j])
        beta = math.atan2(by[j], bx[j])
        # the shorter arc from a to b: from lo, span wide (hi may exceed pi: edges unwrap)
        dtheta = beta - alpha
        dtheta += np.pi
        dtheta %= _TWO_PI
        dtheta -= np.pi
        lo = alpha if dtheta >= 0.0 else beta
        span = abs(dtheta)
        hi = lo + span
        n_s, g_x, g_y = d_perp, 0.0, 0.0
        if d_perp > 0.0:
            g_x = fx[s] / d_perp
            g_y = fy[s] / d_perp
        if d_perp <= _DEGENERATE_REL * max(d_a, d_b):
            # radial or through the sensor: d_min cos(span/2) / cos(theta - mid) <= d_min over
            # the span (cos(theta - mid) >= cos(span/2)), conservative and well-conditioned
            mid = lo + 0.5 * span
            n_s = d_min * math.cos(0.5 * span)
            g_x = math.cos(mid)
            g_y = math.sin(mid)
        num[s], gx[s], gy[s] = n_s, g_x, g_y
        point_dist[0, s] = d_a
        point_dist[1, s] = d_b
        point_dist[2, s] = d_min
        # positions (angle + pi) / width >= 0, so truncation is floor
        point_bin[0, s] = int((alpha + np.pi) / width)
        point_bin[1, s] = int((beta + np.pi) / width)
        point_bin[2, s] = int((math.atan2(cy[s], cx[s]) + np.pi) / width)
        k_first[s] = int(math.ceil((lo + np.pi) / width))
        k_end[s] = int((hi + np.pi) / width) + 1
        for k in range(k_first[s], k_end[s]):
            edge_min[k] = _np_min(edge_min[k], n_s / (cos_t[k] * g_x + sin_t[k] * g_y))
    # bin k mod B is bounded by edges k and k + 1 (and k + B the same ray as k), with the points
    edge_min[2 * n_bins] = edge_min[0]
    pair_min = np.empty(2 * n_bins)
    for k in range(2 * n_bins):
        pair_min[k] = _np_min(edge_min[k], edge_min[k + 1])
    for r in range(3):
        for s in range(n_seg):
            b = point_bin[r, s]
            pair_min[b] = _np_min(pair_min[b], point_dist[r, s])
    radius = np.empty(n_bins)
    for i in range(n_bins):
        radius[i] = _np_min(pair_min[i], pair_min[i + n_bins])

    # A vehicle owns a bin when one of its terms attains the bin's minimum (< R): that point of
    # its footprint is then seen. Terms in order: edges as the start of bin k, as the end of bin
    # k - 1, then endpoints a, b and closest points c; the last winner owns the bin.
    for end in range(2):
        for s in range(n_static, n_seg):
            o = (seg[s] - n_stat) // 4
            for k in range(k_first[s], k_end[s]):
                d = num[s] / (cos_t[k] * gx[s] + sin_t[k] * gy[s])
                b = (k - end) % n_bins
                if d <= radius[b] and d < range_m:
                    owner[b] = o
                    observed[o] = True
    for r in range(3):
        for s in range(n_static, n_seg):
            o = (seg[s] - n_stat) // 4
            b = point_bin[r, s] % n_bins
            d = point_dist[r, s]
            if d <= radius[b] and d < range_m:
                owner[b] = o
                observed[o] = True
    return radius, owner, observed
