"""The environment's observation: an :class:`~sumo_bireach.planners.base.Observation` (what a
planner gets) encoded as fixed-size numpy arrays, a Gymnasium ``Dict`` space.

Only what the ego can see goes in: its own state, the observable region as rays, the vehicles
its sensor sees, and the static map ahead (route and conflict zones). Never a hidden vehicle,
never the scenario's truth. Positions are in the ego frame: origin at the ego's footprint
centre, x forward along its heading, y to its left (m).

=================  =========================  ==============================================
key                shape, dtype               contents
=================  =========================  ==============================================
``ego``            (5,) float32               speed (m/s), acceleration over the last step
                                              (m/s²), front to stop line (m, negative past
                                              it), front to goal (m), scenario time (s)
``rays``           (n_rays,) float32          clear distance / sensor range along ray j at
                                              heading + 2πj/n_rays (CCW; ray 0 ahead), in
                                              [0, 1]
``vehicles``       (max_vehicles, 5) float32  per observed vehicle, nearest first: x, y (m),
                                              speed (m/s), cos and sin of its heading
                                              relative to the ego's; zero rows after them
``vehicles_mask``  (max_vehicles,) int8       1 where a row of ``vehicles`` is a vehicle
``route``          (route_points, 2) float32  x, y of the route ahead of the ego's front,
                                              every ``route_spacing_m`` from it (the route's
                                              end repeats past it)
``zones``          (max_zones, 2) float32     per conflict zone not yet left, by entry: how
                                              far the ego still drives until its footprint
                                              enters and until it leaves it (m; negative:
                                              entered already); zero rows after them
``zones_mask``     (max_zones,) int8          1 where a row of ``zones`` is a zone
=================  =========================  ==============================================

Every value is clipped into its space's bounds (they are wide: a value that meets one is an
extreme of the map, e.g. 1000 m). Vehicles beyond ``max_vehicles`` (the farthest) and zones
beyond ``max_zones`` (the last to enter) are left out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces

from ..config import VEHICLE_SPEED_MAX_MPS, Config
from ..errors import InputError
from ..network import Movement, RoadMap
from ..planners.base import Observation
from ..planners.shared.conflicts import zones_for_route

DIST_BOUND_M = 1000.0  # bound of arc-length features (the committed routes are at most 216 m)
EGO_FEATURES = ("speed_mps", "accel_mps2", "to_stop_line_m", "to_goal_m", "t_s")
VEHICLE_FEATURES = ("x_m", "y_m", "speed_mps", "cos_rel_heading", "sin_rel_heading")
ZONE_FEATURES = ("enter_m", "leave_m")


@dataclass(frozen=True)
class ObservationLayout:
    """The sizes of the encoded observation (see the module docstring).

    Attributes:
        n_rays: rays over the full circle.
        max_vehicles: rows of ``vehicles``; None: the config's ``traffic.count_max`` (no
            scenario has more others).
        route_points: points of ``route``.
        route_spacing_m: their spacing along the route, m.
        max_zones: rows of ``zones`` (the committed networks have at most 9 per route).
    """

    n_rays: int = 64
    max_vehicles: int | None = None
    route_points: int = 16
    route_spacing_m: float = 5.0
    max_zones: int = 12

    def __post_init__(self) -> None:
        for name in ("n_rays", "route_points", "max_zones"):
            _check_count(name, getattr(self, name))
        if self.max_vehicles is not None:
            _check_count("max_vehicles", self.max_vehicles)
        s = self.route_spacing_m
        if isinstance(s, bool) or not isinstance(s, (int, float)) or not (
                math.isfinite(s) and s > 0):
            raise InputError(f"observation layout route_spacing_m: must be a positive number, "
                             f"got {s!r}")


def _check_count(name: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise InputError(f"observation layout {name}: must be an integer >= 1, got {value!r}")


class _RouteTable:
    """What the encoding reads of one route, once: its polyline as arc lengths and complex
    points x + iy (for np.interp), its stop line and length, and its conflict zones as
    (ego centre arc length where its footprint enters, where it leaves), by entry."""

    def __init__(self, rm: RoadMap, route: Movement, config: Config) -> None:
        ec, tr = config.ego, config.traffic
        zones = zones_for_route(rm, route, ec.length_m, ec.width_m, tr.length_m, tr.width_m)
        self.zones = sorted((float(z.ego_s_in), float(z.ego_s_out)) for z in zones)
        pts = route.path.points
        self.s, self.z = route.path.s, pts[:, 0] + 1j * pts[:, 1]
        self.length, self.stop_s = route.length, route.stop_s


class ObservationEncoder:
    """Turns an :class:`Observation` into the arrays of :attr:`space` (see the module
    docstring); the environment and :class:`~sumo_bireach.env.PolicyPlanner` share it, so a
    policy sees the same numbers through either."""

    def __init__(self, config: Config, layout: ObservationLayout | None = None) -> None:
        self.config = config
        self.layout = layout = layout if layout is not None else ObservationLayout()
        self.max_vehicles = nv = layout.max_vehicles or config.traffic.count_max
        self._tables: dict[tuple[int, str], tuple[RoadMap, _RouteTable]] = {}
        # ray j's angle from the heading, in the visibility's bins (2 pi / sensor.n_bins)
        self._ray_bins = np.arange(layout.n_rays) * (config.sensor.n_bins / layout.n_rays)
        self._route_ds = layout.route_spacing_m * np.arange(layout.route_points)
        ec = config.ego
        veh_xy = config.sensor.range_m + max(config.traffic.length_m, config.traffic.width_m)
        route_xy = layout.route_spacing_m * layout.route_points + ec.length_m
        nr, nz = layout.route_points, layout.max_zones
        # The float features side by side in one vector (one cast and one clip per step).
        self._shapes = {"ego": (len(EGO_FEATURES),), "rays": (layout.n_rays,),
                        "vehicles": (nv, len(VEHICLE_FEATURES)), "route": (nr, 2),
                        "zones": (nz, len(ZONE_FEATURES))}
        self._slices: dict[str, slice] = {}
        at = 0
        for key, shape in self._shapes.items():
            size = int(np.prod(shape))
            self._slices[key] = slice(at, at + size)
            at += size
        self._size = at
        bounds = {
            "ego": ([0.0, ec.accel_min_mps2, -DIST_BOUND_M, -DIST_BOUND_M, 0.0],
                    [ec.speed_max_mps, ec.accel_max_mps2, DIST_BOUND_M, DIST_BOUND_M,
                     config.sim.timeout_s]),
            "rays": ([0.0], [1.0]),
            "vehicles": ([-veh_xy, -veh_xy, 0.0, -1.0, -1.0],
                         [veh_xy, veh_xy, VEHICLE_SPEED_MAX_MPS, 1.0, 1.0]),
            "route": ([-route_xy], [route_xy]),
            "zones": ([-DIST_BOUND_M], [DIST_BOUND_M]),
        }
        f32 = np.float32
        lo = {k: np.broadcast_to(np.array(b[0], f32), self._shapes[k]) for k, b in bounds.items()}
        hi = {k: np.broadcast_to(np.array(b[1], f32), self._shapes[k]) for k, b in bounds.items()}
        self._lo = np.concatenate([lo[k].ravel() for k in self._shapes])
        self._hi = np.concatenate([hi[k].ravel() for k in self._shapes])
        self._vehicle_masks, self._zone_masks = _masks(nv), _masks(nz)
        self.space = spaces.Dict({
            "ego": spaces.Box(lo["ego"], hi["ego"], dtype=f32),
            "rays": spaces.Box(lo["rays"], hi["rays"], dtype=f32),
            "vehicles": spaces.Box(lo["vehicles"], hi["vehicles"], dtype=f32),
            "vehicles_mask": spaces.MultiBinary(nv),
            "route": spaces.Box(lo["route"], hi["route"], dtype=f32),
            "zones": spaces.Box(lo["zones"], hi["zones"], dtype=f32),
            "zones_mask": spaces.MultiBinary(nz),
        })

    def _table(self, obs: Observation) -> _RouteTable:
        key = (id(obs.roadmap), obs.route.movement_id)
        hit = self._tables.get(key)
        if hit is None or hit[0] is not obs.roadmap:
            hit = (obs.roadmap, _RouteTable(obs.roadmap, obs.route, self.config))
            self._tables[key] = hit
        return hit[1]

    def encode(self, obs: Observation) -> dict[str, np.ndarray]:
        """The observation's arrays, new ones on every call."""
        # This runs every step beside the controller's own work (about 0.4 ms), so it is few
        # numpy calls: every float feature is written into one float64 vector, which is cast
        # to float32 and clipped once, then cut into the keys' arrays (views of a vector of
        # their own, new every call).
        ego, table, sl = obs.ego, self._table(obs), self._slices
        buf = np.zeros(self._size)
        h = ego.heading_rad
        c, s = math.cos(h), math.sin(h)
        front = ego.s_m + 0.5 * ego.length_m
        goal = obs.goal_front_s_m if obs.goal_front_s_m is not None else table.length
        buf[sl["ego"]] = (ego.speed_mps, ego.accel_mps2, table.stop_s - front, goal - front,
                          obs.t_s)
        # rays: the bin of each ray's angle h + 2 pi j / n_rays, bins counted from -pi
        vis = obs.visibility
        if vis.n_bins != self.config.sensor.n_bins:
            raise ValueError(f"the observation's visibility has {vis.n_bins} bins, the "
                             f"config's sensor {self.config.sensor.n_bins}")
        k = self._ray_bins + (h + math.pi) * (vis.n_bins / (2.0 * math.pi))
        rays = buf[sl["rays"]]
        vis.radius_m.take(k.astype(np.intp), out=rays, mode="wrap")
        rays /= vis.range_m  # radius_m <= range_m: in (0, 1]
        n_veh = self._vehicles(obs, c, s, buf, sl["vehicles"].start)
        # route: points on the path (x + iy; np.interp repeats the end past it), minus the
        # ego's centre, turned by -h
        z = np.interp(self._route_ds + front, table.s, table.z)
        z -= complex(ego.x_m, ego.y_m)
        np.multiply(z, complex(c, -s), out=buf[sl["route"]].view(np.complex128))
        ahead = [x for a, b in table.zones if b >= ego.s_m for x in (a - ego.s_m, b - ego.s_m)]
        n_zones = min(len(ahead) // 2, self.layout.max_zones)
        if n_zones:
            zs = sl["zones"].start
            buf[zs:zs + 2 * n_zones] = ahead[:2 * n_zones]
        flat = buf.astype(np.float32)
        np.maximum(flat, self._lo, out=flat)
        np.minimum(flat, self._hi, out=flat)
        shapes = self._shapes
        return {"ego": flat[sl["ego"]], "rays": flat[sl["rays"]],
                "vehicles": flat[sl["vehicles"]].reshape(shapes["vehicles"]),
                "vehicles_mask": self._vehicle_masks[n_veh].copy(),
                "route": flat[sl["route"]].reshape(shapes["route"]),
                "zones": flat[sl["zones"]].reshape(shapes["zones"]),
                "zones_mask": self._zone_masks[n_zones].copy()}

    def _vehicles(self, obs: Observation, c: float, s: float, buf: np.ndarray, at: int) -> int:
        """Write the observed vehicles' features, nearest first, into ``buf`` from ``at``; how
        many were written."""
        if not obs.observed:
            return 0
        ex, ey, eh = obs.ego.x_m, obs.ego.y_m, obs.ego.heading_rad
        rows = []
        for v in obs.observed:
            dx, dy = v.x_m - ex, v.y_m - ey
            dh = v.heading_rad - eh
            rows.append((dx * dx + dy * dy, c * dx + s * dy, c * dy - s * dx, v.speed_mps,
                         math.cos(dh), math.sin(dh)))
        rows.sort(key=lambda r: r[0])  # stable: ties keep the id order of the snapshot
        rows = rows[:self.max_vehicles]
        buf[at:at + len(VEHICLE_FEATURES) * len(rows)] = [x for r in rows for x in r[1:]]
        return len(rows)


def _masks(n: int) -> np.ndarray:
    """Row k: the mask of k present rows out of n (to copy from)."""
    table = (np.arange(n)[None, :] < np.arange(n + 1)[:, None]).astype(np.int8)
    table.setflags(write=False)
    return table


def one_acceleration(value: Any, what: str) -> float:
    """The acceleration (m/s²) in ``value``: a number or an array of one (an action, or what a
    policy answered).

    Raises:
        ValueError: ``value`` is not one number (the message names ``what``).
    """
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{what}: {value!r} is not an acceleration (m/s²)") from None
    if arr.size != 1:
        raise ValueError(f"{what}: shape {arr.shape}, expected one acceleration, shape (1,)")
    return float(arr.reshape(-1)[0])
