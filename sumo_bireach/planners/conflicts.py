"""Conflict zones between the ego's route and every movement of the other approaches.

Computed once per (network, ego route) and cached: where along its route the ego's footprint
overlaps another movement's corridor, where along that movement the other's footprint overlaps
the ego's corridor, and the matching point on the other path for each ego position (the BRS
target of SPEC §6 step 3).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import shapely

from ..geometry.footprint import rectangle_corners
from ..network import Movement, RoadMap

GRID_M = 0.25


@dataclass(frozen=True, eq=False)
class ConflictZone:
    """Ego route x other movement. All arc lengths are footprint-centre positions (m)."""

    other: Movement
    ego_s: np.ndarray  # ego centre positions (grid) whose footprint overlaps the other corridor
    match_s: np.ndarray  # for each, the other's centre position at the matching point
    ego_s_in: float
    ego_s_out: float
    other_s_in: float
    other_s_out: float


def _overlap_mask(path_s: np.ndarray, mover: Movement, length: float, width: float,
                  corridor: shapely.Geometry) -> np.ndarray:
    xy, hd = mover.path.vehicle_pose(path_s, length)
    corners = rectangle_corners(xy, hd, length, width)
    # only footprints whose bounding box meets the corridor's can intersect it: the exact
    # test runs on those alone
    x0, y0, x1, y1 = shapely.bounds(corridor)
    lo, hi = corners.min(axis=1), corners.max(axis=1)
    near = np.flatnonzero((hi[:, 0] >= x0) & (lo[:, 0] <= x1) & (hi[:, 1] >= y0)
                          & (lo[:, 1] <= y1))
    mask = np.zeros(len(path_s), dtype=bool)
    mask[near] = shapely.intersects(shapely.polygons(corners[near]), corridor)
    return mask


def zones_for_route(rm: RoadMap, route: Movement, ego_length_m: float, ego_width_m: float,
                    other_length_m: float, other_width_m: float) -> tuple[ConflictZone, ...]:
    """All conflict zones of ``route`` with movements from other approaches (cached)."""
    return _zones(rm, route.movement_id, round(ego_length_m, 6), round(ego_width_m, 6),
                  round(other_length_m, 6), round(other_width_m, 6))


@functools.lru_cache(maxsize=256)
def _zones(rm: RoadMap, route_id: str, le: float, we: float, lo: float, wo: float
           ) -> tuple[ConflictZone, ...]:
    route = rm.movements[route_id]
    ego_grid = np.arange(0.0, route.length + 1e-9, GRID_M)
    ego_corridor = shapely.buffer(shapely.linestrings(route.path.points), we / 2.0,
                                  cap_style="flat")
    zones = []
    for mid in sorted(rm.movements):
        other = rm.movements[mid]
        if other.from_edge == route.from_edge:
            continue
        corridor = shapely.buffer(shapely.linestrings(other.path.points), wo / 2.0,
                                  cap_style="flat")
        if not shapely.intersects(shapely.buffer(corridor, le), ego_corridor):
            continue
        mask = _overlap_mask(ego_grid, route, le, we, corridor)
        if not mask.any():
            continue
        other_grid = np.arange(0.0, other.length + 1e-9, GRID_M)
        omask = _overlap_mask(other_grid, other, lo, wo, ego_corridor)
        if not omask.any():
            continue
        es = ego_grid[mask]
        match, _ = other.path.project(route.path.xy(es))
        zones.append(ConflictZone(other=other, ego_s=es, match_s=np.asarray(match),
                                  ego_s_in=float(es[0]), ego_s_out=float(es[-1]),
                                  other_s_in=float(other_grid[omask][0]),
                                  other_s_out=float(other_grid[omask][-1])))
    return tuple(zones)
