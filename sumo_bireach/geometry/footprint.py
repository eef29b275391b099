"""Vehicle footprints as oriented rectangles, and their overlap tests (separating axes)."""

from __future__ import annotations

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
