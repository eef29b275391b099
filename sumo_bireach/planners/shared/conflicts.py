"""Conflict zones between the ego's route and every movement of the other approaches.

Computed once per (network, ego route) and cached: where along its route the ego's footprint
overlaps another movement's corridor, where along that movement the other's footprint overlaps
the ego's corridor, and the matching point on the other path for each ego position (the BRS
target of SPEC §6 step 3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely

from ...caches import cache
from ...geometry.footprint import rectangle_corners
from ...network import Movement, RoadMap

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


class _Footprints:
    """A movement's footprints at every grid position of its path, as SUMO places them, in a
    bounding-box tree: which of them meet a corridor is one query."""

    def __init__(self, mover: Movement, length: float, width: float) -> None:
        self.grid = np.arange(0.0, mover.length + 1e-9, GRID_M)
        xy, hd = mover.path.vehicle_pose(self.grid, length)
        self.tree = shapely.STRtree(shapely.polygons(rectangle_corners(xy, hd, length, width)))

    def overlap_mask(self, corridor: shapely.Geometry) -> np.ndarray:
        """Whether each footprint intersects ``corridor`` (the exact test of
        ``shapely.intersects``, run only on those whose bounding box meets the corridor's)."""
        mask = np.zeros(len(self.grid), dtype=bool)
        mask[self.tree.query(corridor, predicate="intersects")] = True
        return mask


@cache(maxsize=1024)
def _footprints(rm: RoadMap, movement_id: str, length: float, width: float) -> _Footprints:
    return _Footprints(rm.movements[movement_id], length, width)


def zones_for_route(rm: RoadMap, route: Movement, ego_length_m: float, ego_width_m: float,
                    other_length_m: float, other_width_m: float) -> tuple[ConflictZone, ...]:
    """All conflict zones of ``route`` with movements from other approaches (cached)."""
    return _zones(rm, route.movement_id, round(ego_length_m, 6), round(ego_width_m, 6),
                  round(other_length_m, 6), round(other_width_m, 6))


@cache(maxsize=256)
def _zones(rm: RoadMap, route_id: str, le: float, we: float, lo: float, wo: float
           ) -> tuple[ConflictZone, ...]:
    route = rm.movements[route_id]
    ego_fp = _footprints(rm, route_id, le, we)
    ego_corridor = route.corridor(we)
    zones = []
    for mid in sorted(rm.movements):
        other = rm.movements[mid]
        if other.from_edge == route.from_edge:
            continue
        corridor = other.corridor(wo)
        if not shapely.intersects(shapely.buffer(corridor, le), ego_corridor):
            continue
        mask = ego_fp.overlap_mask(corridor)
        if not mask.any():
            continue
        other_fp = _footprints(rm, mid, lo, wo)
        omask = other_fp.overlap_mask(ego_corridor)
        if not omask.any():
            continue
        es = ego_fp.grid[mask]
        match, _ = other.path.project(route.path.xy(es))
        zones.append(ConflictZone(other=other, ego_s=es, match_s=np.asarray(match),
                                  ego_s_in=float(es[0]), ego_s_out=float(es[-1]),
                                  other_s_in=float(other_fp.grid[omask][0]),
                                  other_s_out=float(other_fp.grid[omask][-1])))
    return tuple(zones)


def candidate_zones(zones: tuple[ConflictZone, ...], lane_id: str,
                    lane_pos_m: float, length_m: float) -> list[tuple[ConflictZone, float]]:
    """The zones of every movement an observed vehicle may be on, with its centre on each."""
    out = []
    for z in zones:
        front = z.other.s_of(lane_id, lane_pos_m)
        if front is not None:
            out.append((z, front - 0.5 * length_m))
    return out
