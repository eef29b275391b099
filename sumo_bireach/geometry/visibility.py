"""The ego's observable region X_s: a 360° range sensor occluded by buildings and vehicles.

The region is an angular-bin star polygon: bin i is clear up to r_i, the minimum over the whole
bin of the ray-hit distance of every occluder edge, so it is an inner (conservative)
approximation of the exact region with at most one bin of angular error.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import shapely
from numpy.typing import ArrayLike

from .._arrays import ramp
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
        dx = pts[..., 0] - self.sensor_xy[0]
        dy = pts[..., 1] - self.sensor_xy[1]
        dist = np.hypot(dx, dy)
        idx = np.floor((np.arctan2(dy, dx) + np.pi) / self.bin_width_rad).astype(np.intp)
        idx %= self.n_bins  # atan2 may return +pi exactly, which is bin 0's start
        return dist < self.radius_m[idx]  # radius_m <= range_m by construction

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


@cache(maxsize=8)
def _edge_table(n_bins: int) -> np.ndarray:
    """Rows cos, sin of _bin_edges (2, 2B), to gather both at once."""
    table = np.stack(_bin_edges(n_bins))
    table.setflags(write=False)
    return table


@cache(maxsize=16)
def _filled(n: int, value: float, dtype: type) -> np.ndarray:
    """A read-only array of n copies of value, to copy from (faster than np.full)."""
    arr = np.full(n, value, dtype=dtype)
    arr.setflags(write=False)
    return arr


@cache(maxsize=8)
def _bin_of(n_bins: int) -> np.ndarray:
    """Bin of each unwrapped index k in [0, 2B), k mod B; index -1 (the last) gives B - 1."""
    table = np.arange(2 * n_bins, dtype=np.intp) % n_bins
    table.setflags(write=False)
    return table


@cache(maxsize=16)
def _edge_vehicle(n_edges: int) -> np.ndarray:
    """Vehicle index of each of the 4 M vehicle edges, i // 4."""
    table = np.arange(n_edges, dtype=np.intp) >> 2
    table.setflags(write=False)
    return table


# Work array z (6, 2, S): x and y of the vectors e = b - a, then of the points a, b (segment
# ends), c (closest point) and f (foot of the perpendicular), all relative to the sensor; the
# last pair holds (t_seg, t_line), the parameters of c and f along e.
_E, _A, _B, _C, _F, _T = range(6)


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
    # This runs once per simulation step, so it is written as few numpy calls as possible on
    # stacked arrays. Every float is computed by the same IEEE operations on the same operands
    # as in the plain formulation it replaced (tests/test_visibility.py keeps that as a
    # bit-for-bit oracle); only exact steps (minima, floor of a number >= 0) are rearranged.
    if not range_m > 0.0:
        raise ValueError(f"range_m must be positive, got {range_m}")
    if int(n_bins) != n_bins or n_bins < 3:
        raise ValueError(f"n_bins must be an integer >= 3, got {n_bins}")
    n_bins = int(n_bins)
    sensor = np.array(sensor_xy, dtype=float).reshape(2)  # a copy: it is frozen below
    static = np.asarray(static_segments, dtype=float).reshape(-1, 4)
    corners = np.asarray(vehicle_corners, dtype=float).reshape(-1, 4, 2)
    n_veh, n_stat = len(corners), len(static)
    n_all = n_stat + 4 * n_veh

    # Segments a -> b, static then vehicle edges (corner i to i + 1), so vehicle terms are last.
    z = np.empty((6, 2, n_all))
    s_col = sensor[:, None]
    np.subtract(static.T.reshape(2, 2, n_stat), s_col, out=z[_A : _B + 1, :, :n_stat])
    if n_veh:
        veh_a = z[_A, :, n_stat:].reshape(2, n_veh, 4)
        veh_b = z[_B, :, n_stat:].reshape(2, n_veh, 4)
        np.subtract(corners.transpose(2, 0, 1), s_col[:, :, None], out=veh_a)
        veh_b[:, :, :3] = veh_a[:, :, 1:]
        veh_b[:, :, 3] = veh_a[:, :, 0]
    e, a, t = z[_E], z[_A], z[_T]
    np.subtract(z[_B], a, out=e)
    prod = z[_E : _A + 1] * e  # e.e and a.e, per coordinate
    ee_dot = prod[:, 0] + prod[:, 1]
    ee, t_seg, t_line = ee_dot[0], t[0], t[1]
    np.negative(ee_dot[1], out=t_line)
    # Where ee is not > 0 this leaves t_line as it is, which is t_line / 1.0 exactly.
    np.divide(t_line, ee, out=t_line, where=ee > 0.0)
    np.maximum(t_line, 0.0, out=t_seg)
    np.minimum(t_seg, 1.0, out=t_seg)
    cf = z[_C : _F + 1]
    np.multiply(t[:, None], e, out=cf)  # c = a + t_seg e, f = a + t_line e
    np.add(a, cf, out=cf)
    near = z[_C] * z[_C]
    keep = near[0] + near[1] < range_m * range_m
    n_static = int(np.count_nonzero(keep[:n_stat]))
    n_seg = n_static + int(np.count_nonzero(keep[n_stat:]))

    owner = _filled(n_bins, -1, np.intp).copy()
    observed = np.zeros(n_veh, dtype=bool)
    if n_seg:
        radius = _radius_and_owner(
            z[_A : _F + 1, :, keep], n_static, keep[n_stat:], range_m, n_bins, owner, observed
        )
        np.maximum(radius, _MIN_RADIUS_M, out=radius)
    else:
        radius = np.maximum(_filled(n_bins, float(range_m), np.float64), _MIN_RADIUS_M)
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


def _radius_and_owner(
    pts: np.ndarray,
    n_static: int,
    veh_keep: np.ndarray,
    range_m: float,
    n_bins: int,
    owner: np.ndarray,
    observed: np.ndarray,
) -> np.ndarray:
    """Bin radii (B,) before the 1e-6 floor, the sensor at the origin; fills owner, observed.

    Args:
        pts: points a, b, c, f (4, 2, S) of the S > 0 segments within range (see z above);
            the first n_static are static edges, the rest vehicle edges.
        n_static: number of static segments in pts.
        veh_keep: which of the 4 M vehicle edges are in pts.
        range_m: sensor range R, m.
        n_bins: number of bins B.
        owner: (B,) -1, overwritten with the vehicle owning a bin.
        observed: (M,) False, set where a vehicle owns some bin.
    """
    n_seg = pts.shape[2]
    # Per segment: rows d_a, d_b, d_min (distances of a, b, c), then the edge-term factors num,
    # gx, gy (the hit distance along u is num / (u . g)) and, as intp, the offset of its edges'
    # unwrapped indices k from their positions in the expanded arrays.
    seg = np.empty((7, n_seg))
    d_perp = seg[3]
    np.hypot(pts[:, 0], pts[:, 1], out=seg[0:4])
    # Angles alpha, beta, gamma of a, b, c; then lo and hi of the shorter arc from a to b.
    ang = np.empty((5, n_seg))
    np.arctan2(pts[0:3, 1], pts[0:3, 0], out=ang[0:3])
    dtheta = ang[1] - ang[0]  # wrapped into [-pi, pi)
    dtheta += np.pi
    dtheta %= _TWO_PI
    dtheta -= np.pi
    lo = ang[3]
    lo[...] = ang[1]
    np.copyto(lo, ang[0], where=dtheta >= 0.0)
    span = np.abs(dtheta, out=dtheta)
    np.add(lo, span, out=ang[4])  # hi may exceed pi: edges are unwrapped
    # g = f / d_perp. d_perp is finite or +inf here (the coordinates of segments within range
    # are finite); where it is 0, g is left unset: the segment is degenerate, g is set below.
    np.divide(pts[3], d_perp, out=seg[4:6], where=d_perp > 0.0)
    degenerate = d_perp <= _DEGENERATE_REL * np.maximum(seg[0], seg[1])
    if np.count_nonzero(degenerate):
        # Radial or through the sensor: d_min cos(span/2) / cos(theta - mid) <= d_min over
        # the span (cos(theta - mid) >= cos(span/2)), conservative and well-conditioned.
        mid = lo + 0.5 * span
        seg[3] = np.where(degenerate, seg[2] * np.cos(0.5 * span), d_perp)
        seg[4] = np.where(degenerate, np.cos(mid), seg[4])
        seg[5] = np.where(degenerate, np.sin(mid), seg[5])
    # Bin positions (angle + pi) / width >= 0 (atan2 >= -pi), so truncation is floor: point
    # bins in [0, B] (B: atan2 = +pi, bin 0's start), the first edge ceil(lo), the last hi.
    ang += np.pi
    ang /= _TWO_PI / n_bins
    np.ceil(lo, out=lo)
    pos = ang.astype(np.intp)
    point_bin, k_first, k_end = pos[0:3], pos[3], pos[4]
    k_end += 1  # k_first + n_edges, n_edges >= 0 as hi >= lo
    n_edges = k_end - k_first
    end = np.add.accumulate(n_edges)
    np.subtract(k_end, end, out=seg[6].view(np.intp))  # k - j for the edges j of a segment
    rep = np.repeat(seg[3:7], n_edges, axis=1)
    k = ramp(int(end[-1])) + rep[3].view(np.intp)
    # Edge term: num / (cos(theta_k) gx + sin(theta_k) gy).
    prod = _edge_table(n_bins).take(k, axis=1)
    prod *= rep[1:3]
    edge_dist = prod[0]
    edge_dist += prod[1]
    np.divide(rep[0], edge_dist, out=edge_dist)

    # Minima (R at most): per unwrapped edge k in [0, 2B], edge 2B being edge 0 (and k + B the
    # same ray as k); per pair k, k + 1, which bound bin k mod B; with the points; then fold.
    edge_min = _filled(2 * n_bins + 1, float(range_m), np.float64).copy()
    np.minimum.at(edge_min, k, edge_dist)
    edge_min[-1] = edge_min[0]
    pair_min = np.minimum(edge_min[:-1], edge_min[1:])
    np.minimum.at(pair_min, point_bin, seg[0:3])
    radius = np.minimum(pair_min[:n_bins], pair_min[n_bins:])

    if n_static < n_seg:
        # A vehicle owns a bin when one of its terms attains the bin's minimum: that point of
        # its footprint is then seen. Terms in order: edges as the start of bin k, as the end of
        # bin k - 1, then endpoints a, b and closest points c; the last winner owns the bin.
        edge_owner = _edge_vehicle(len(veh_keep))[veh_keep]
        tail = int(end[n_static - 1]) if n_static else 0
        v_k = k[tail:]
        v_dist = edge_dist[tail:]
        v_owner = np.repeat(edge_owner, n_edges[n_static:])
        # Unwrapped bins in [-1, 2B): they index the radius twice over (-1 is the last bin).
        bins = np.concatenate((v_k, v_k - 1, point_bin[:, n_static:]), axis=None)
        dists = np.concatenate((v_dist, v_dist, seg[0:3, n_static:]), axis=None)
        owners = np.concatenate((v_owner, v_owner, edge_owner, edge_owner, edge_owner))
        wins = dists <= np.concatenate((radius, radius))[bins]
        wins &= dists < range_m
        wins = wins.nonzero()[0]
        owners = owners.take(wins)
        owner[_bin_of(n_bins).take(bins.take(wins))] = owners
        # A winning term is < R, so an observed vehicle's nearest point is within range.
        observed[owners] = True
    return radius
