"""Vehicle footprints as oriented rectangles, their overlap tests (separating axes) and their
distance (shapely's, compiled)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numba
import numpy as np
from numpy.typing import ArrayLike

# Projections must overlap by more than this (m) to count: touching is not overlap.
_OVERLAP_TOL_M = 1e-9

# Corner offsets in the body frame (x forward, y left), counter-clockwise from rear-right.
_UNIT_CORNERS = np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]])


def rectangle_corners(
    center_xy: ArrayLike, heading_rad: ArrayLike, length_m: ArrayLike, width_m: ArrayLike
) -> np.ndarray:
    """Corners of oriented rectangles, counter-clockwise from rear-right.

    Args:
        center_xy: footprint centre(s), shape (..., 2), m.
        heading_rad: heading(s), radians CCW from +x, shape (...).
        length_m: length(s) along the heading, m, broadcastable to (...).
        width_m: width(s) across the heading, m, broadcastable to (...).

    Returns:
        Corners, shape (..., 4, 2), m. A single rectangle gives (4, 2).
    """
    center = np.asarray(center_xy, dtype=float)
    if center.shape[-1:] != (2,):
        raise ValueError(f"center_xy must have shape (..., 2), got {center.shape}")
    heading = np.asarray(heading_rad, dtype=float)
    if center.ndim == 1 and heading.ndim == 0 and np.ndim(length_m) == 0 \
            and np.ndim(width_m) == 0:
        return _one_rectangle(center, heading, float(length_m), float(width_m))
    length = np.asarray(length_m, dtype=float)
    width = np.asarray(width_m, dtype=float)
    shape = np.broadcast_shapes(center.shape[:-1], heading.shape, length.shape, width.shape)
    c, s = np.cos(heading)[..., None], np.sin(heading)[..., None]
    bx = _UNIT_CORNERS[:, 0] * length[..., None]  # (..., 4) body-frame x
    by = _UNIT_CORNERS[:, 1] * width[..., None]
    out = np.empty(shape + (4, 2))
    out[..., 0] = center[..., 0, None] + c * bx - s * by
    out[..., 1] = center[..., 1, None] + s * bx + c * by
    return out


def _one_rectangle(center: np.ndarray, heading: np.ndarray, length: float, width: float
                   ) -> np.ndarray:
    """:func:`rectangle_corners` of one rectangle (4, 2) in Python floats, with the array path's
    roundings: its corner k is (x + c·bx_k) − s·by_k, (y + s·bx_k) + c·by_k with bx_k = ±L/2 and
    by_k = ±W/2, and c·(−L/2) = −(c·L/2) exactly, so each is (x ± p) ∓ q or (y ± r) ∓ u."""
    c, s = float(np.cos(heading)), float(np.sin(heading))
    return np.array(_corner_floats(float(center[0]), float(center[1]), c, s, length,
                                   width)).reshape(4, 2)


def _corner_floats(x: float, y: float, c: float, s: float, length: float, width: float
                   ) -> tuple[float, ...]:
    """The 8 corner coordinates (x0, y0, ..., x3, y3) of one rectangle with cos c and sin s of
    its heading, in Python floats with the array path's roundings (see :func:`_one_rectangle`)."""
    hl, hw = 0.5 * length, 0.5 * width
    p, q, r, u = c * hl, s * hw, s * hl, c * hw
    xm, xp, ym, yp = x - p, x + p, y - r, y + r
    return (xm + q, ym - u, xp + q, yp - u, xp - q, yp + u, xm - q, ym + u)


def corners_of_poses(x: Sequence[float], y: Sequence[float], heading: Sequence[float],
                     length: Sequence[float], width: Sequence[float]) -> np.ndarray:
    """:func:`rectangle_corners` of a few rectangles given as sequences of floats, (N, 4, 2),
    bit for bit: cos and sin in one array call each (the array path's), the rest in Python
    floats with the roundings of :func:`_one_rectangle` (:func:`_corner_floats`). Cheaper than
    the array path for the handful of vehicles of one simulation step."""
    n = len(x)
    if n == 0:
        return np.zeros((0, 4, 2))
    h = np.array(heading, dtype=float)
    cos, sin = np.cos(h).tolist(), np.sin(h).tolist()
    out: list[float] = []
    for xi, yi, c, s, le, wi in zip(x, y, cos, sin, length, width, strict=True):
        out += _corner_floats(xi, yi, c, s, le, wi)
    return np.array(out).reshape(n, 4, 2)


def _axes(corners: np.ndarray) -> np.ndarray:
    """Unit edge normals of convex quads, shape (..., 4, 2)."""
    edges = np.roll(corners, -1, axis=-2) - corners
    normals = np.stack([-edges[..., 1], edges[..., 0]], axis=-1)
    norm = np.linalg.norm(normals, axis=-1, keepdims=True)
    return normals / np.maximum(norm, 1e-300)


def overlap_matrix(corners_a: ArrayLike, corners_b: ArrayLike) -> np.ndarray:
    """Pairwise strict overlap of convex quads by the separating-axis test.

    Args:
        corners_a: quads, shape (M, 4, 2), m.
        corners_b: quads, shape (N, 4, 2), m.

    Returns:
        Boolean matrix (M, N): True where the interiors overlap by more than 1e-9 m.
    """
    a = np.asarray(corners_a, dtype=float).reshape(-1, 4, 2)
    b = np.asarray(corners_b, dtype=float).reshape(-1, 4, 2)
    m, n = len(a), len(b)
    if m == 0 or n == 0:
        return np.zeros((m, n), dtype=bool)
    # Candidate axes for pair (i, j): 4 normals of a_i and 4 of b_j -> (M, N, 8, 2).
    axes = np.concatenate(
        [
            np.broadcast_to(_axes(a)[:, None], (m, n, 4, 2)),
            np.broadcast_to(_axes(b)[None, :], (m, n, 4, 2)),
        ],
        axis=2,
    )
    proj_a = np.einsum("mnkd,mcd->mnkc", axes, a)  # (M, N, 8, 4)
    proj_b = np.einsum("mnkd,ncd->mnkc", axes, b)
    lo = np.maximum(proj_a.min(-1), proj_b.min(-1))
    hi = np.minimum(proj_a.max(-1), proj_b.max(-1))
    return np.all(hi - lo > _OVERLAP_TOL_M, axis=-1)


def footprints_overlap(corners_a: ArrayLike, corners_b: ArrayLike) -> bool:
    """Whether two convex quads (4, 2) overlap strictly (touching is not overlap)."""
    return bool(overlap_matrix(corners_a, corners_b)[0, 0])


def any_overlap(corners: ArrayLike, others: ArrayLike) -> bool:
    """Whether quad `corners` (4, 2) strictly overlaps any of `others` (N, 4, 2)."""
    return bool(overlap_matrix(corners, others).any())


def pairwise_overlap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Strict overlap of convex quads a[k] and b[k], pair by pair (K, 4, 2) -> (K,).

    The element-wise twin of :func:`overlap_matrix`, for many (ego, other) pairs at once.
    """
    edges = np.concatenate([np.roll(a, -1, axis=1) - a, np.roll(b, -1, axis=1) - b], axis=1)
    axes = np.stack([-edges[..., 1], edges[..., 0]], axis=-1)  # (K, 8, 2)
    pa = np.einsum("kcd,kad->kac", a, axes)
    pb = np.einsum("kcd,kad->kac", b, axes)
    sep = (pa.max(-1) <= pb.min(-1) + 1e-9) | (pb.max(-1) <= pa.min(-1) + 1e-9)
    return ~sep.any(axis=1)


def rect_pairs_overlap(center_a: np.ndarray, heading_a: np.ndarray, length_a: ArrayLike,
                       width_a: ArrayLike, center_b: np.ndarray, heading_b: np.ndarray,
                       length_b: ArrayLike, width_b: ArrayLike) -> np.ndarray:
    """Strict overlap of rectangles a[k] and b[k], pair by pair, given as centre (K, 2),
    heading (K,), length and width: the separating-axis test of :func:`pairwise_overlap` in
    closed form (the four edge normals, each rectangle's half-extent along them), about ten
    times cheaper for many pairs. Touching (within 1e-9 m) is not overlap.
    """
    d = np.asarray(center_b, dtype=float) - np.asarray(center_a, dtype=float)
    ca, sa = np.cos(heading_a), np.sin(heading_a)
    cb, sb = np.cos(heading_b), np.sin(heading_b)
    la, wa = 0.5 * np.asarray(length_a, dtype=float), 0.5 * np.asarray(width_a, dtype=float)
    lb, wb = 0.5 * np.asarray(length_b, dtype=float), 0.5 * np.asarray(width_b, dtype=float)
    # |u_a·u_b| and |u_a·v_b| (= |v_a·u_b|, = |v_a·v_b|): the cosines between the axes
    c = np.abs(ca * cb + sa * sb)
    s = np.abs(sa * cb - ca * sb)
    dx, dy = d[..., 0], d[..., 1]
    sep = np.abs(dx * ca + dy * sa) >= la + lb * c + wb * s - _OVERLAP_TOL_M  # along u_a
    sep |= np.abs(-dx * sa + dy * ca) >= wa + lb * s + wb * c - _OVERLAP_TOL_M  # along v_a
    sep |= np.abs(dx * cb + dy * sb) >= lb + la * c + wa * s - _OVERLAP_TOL_M  # along u_b
    sep |= np.abs(-dx * sb + dy * cb) >= wb + la * s + wa * c - _OVERLAP_TOL_M  # along v_b
    return ~sep


@numba.njit(cache=True)
def rect_pair_overlaps(dx, dy, ca, sa, cb, sb, la, wa, lb, wb):
    """:func:`rect_pairs_overlap` for one pair, compiled (numba compiles without fast-math, so
    these are the same operations in the same order, and the same bits): the centre offset
    (dx, dy) = b - a, the cosines and sines of both headings, the half lengths and widths."""
    c = abs(ca * cb + sa * sb)
    s = abs(sa * cb - ca * sb)
    return not (abs(dx * ca + dy * sa) >= la + lb * c + wb * s - _OVERLAP_TOL_M
                or abs(-dx * sa + dy * ca) >= wa + lb * s + wb * c - _OVERLAP_TOL_M
                or abs(dx * cb + dy * sb) >= lb + la * c + wa * s - _OVERLAP_TOL_M
                or abs(-dx * sb + dy * cb) >= wb + la * s + wa * c - _OVERLAP_TOL_M)


@numba.njit(cache=True)
def _point_segment(px, py, ax, ay, bx, by):
    """GEOS's ``Distance::pointToSegment`` (the distance of p from segment ab), its operations
    in its order: the projection r = (p − a)·(b − a)/|b − a|², the nearer end outside [0, 1],
    else |s|·|b − a| with s the cross product over |b − a|²."""
    if ax == bx and ay == by:
        dx, dy = px - ax, py - ay
        return math.sqrt(dx * dx + dy * dy)
    len2 = (bx - ax) * (bx - ax) + (by - ay) * (by - ay)
    r = ((px - ax) * (bx - ax) + (py - ay) * (by - ay)) / len2
    if r <= 0.0:
        dx, dy = px - ax, py - ay
        return math.sqrt(dx * dx + dy * dy)
    if r >= 1.0:
        dx, dy = px - bx, py - by
        return math.sqrt(dx * dx + dy * dy)
    s = ((ay - py) * (bx - ax) - (ax - px) * (by - ay)) / len2
    return abs(s) * math.sqrt(len2)


@numba.njit(cache=True)
def _segments_cross(ax, ay, bx, by, cx, cy, dx, dy):
    """GEOS's intersection test in ``Distance::segmentToSegment``: the envelopes meet and the
    parameters r, s of the lines' crossing are both in [0, 1] (parallel lines: no)."""
    if min(ax, bx) > max(cx, dx) or max(ax, bx) < min(cx, dx):
        return False
    if min(ay, by) > max(cy, dy) or max(ay, by) < min(cy, dy):
        return False
    denom = (bx - ax) * (dy - cy) - (by - ay) * (dx - cx)
    if denom == 0.0:
        return False
    r = ((ay - cy) * (dx - cx) - (ax - cx) * (dy - cy)) / denom
    s = ((ay - cy) * (bx - ax) - (ax - cx) * (by - ay)) / denom
    return not (r < 0.0 or r > 1.0 or s < 0.0 or s > 1.0)


@numba.njit(cache=True)
def _in_or_on(px, py, q):
    """Whether point p is inside quad q (4, 2) or on its boundary: GEOS's ray-crossing count
    (``RayCrossingCounter``; the orientation as the plain determinant, which has the exact
    sign except within rounding of an edge's line)."""
    if not (min(q[0, 0], q[1, 0], q[2, 0], q[3, 0]) <= px <= max(q[0, 0], q[1, 0], q[2, 0],
                                                                  q[3, 0])
            and min(q[0, 1], q[1, 1], q[2, 1], q[3, 1]) <= py <= max(q[0, 1], q[1, 1],
                                                                      q[2, 1], q[3, 1])):
        return False
    crossings = 0
    for k in range(4):
        x1, y1 = q[k, 0], q[k, 1]
        x2, y2 = q[(k + 1) % 4, 0], q[(k + 1) % 4, 1]
        if x1 < px and x2 < px:
            continue
        if px == x2 and py == y2:
            return True
        if y1 == py and y2 == py:
            if min(x1, x2) <= px <= max(x1, x2):
                return True
            continue
        if (y1 > py and y2 <= py) or (y2 > py and y1 <= py):
            det = (x1 - px) * (y2 - py) - (y1 - py) * (x2 - px)
            if det == 0.0:
                return True
            sign = 1 if det > 0.0 else -1
            if y2 < y1:
                sign = -sign
            if sign > 0:
                crossings += 1
    return crossings % 2 == 1


@numba.njit(cache=True)
def quad_distances(a, b):
    """The distance between convex quad a (4, 2) and each quad of b (M, 4, 2), m: shapely's
    (GEOS's ``DistanceOp``) on their polygons, without building them. 0 where a's first corner
    is in or on b[m] or b[m]'s is in or on a, or two edges cross; else the least distance of a
    corner of one from an edge of the other (the values GEOS's segment-to-segment distances
    take their minimum over)."""
    out = np.empty(b.shape[0])
    for m in range(b.shape[0]):
        q = b[m]
        if _in_or_on(a[0, 0], a[0, 1], q) or _in_or_on(q[0, 0], q[0, 1], a):
            out[m] = 0.0
            continue
        best = np.inf
        for i in range(4):
            i1 = (i + 1) % 4
            for j in range(4):
                j1 = (j + 1) % 4
                if _segments_cross(a[i, 0], a[i, 1], a[i1, 0], a[i1, 1], q[j, 0], q[j, 1],
                                   q[j1, 0], q[j1, 1]):
                    best = 0.0
                    break
                best = min(best, _point_segment(a[i, 0], a[i, 1], q[j, 0], q[j, 1], q[j1, 0],
                                                q[j1, 1]),
                           _point_segment(q[j, 0], q[j, 1], a[i, 0], a[i, 1], a[i1, 0],
                                          a[i1, 1]))
            if best == 0.0:
                break
        out[m] = best
    return out


def warm_up() -> None:
    """Load (or compile) the compiled distance with the argument types the episode loop passes:
    the ego's corners (4, 2), the nearby others' (M, 4, 2)."""
    quad = rectangle_corners(np.zeros(2), 0.0, 4.0, 2.0)
    quad_distances(quad, quad[None] + 5.0)
