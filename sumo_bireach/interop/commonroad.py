"""The CommonRoad export (``sumo-bireach export-commonroad``): one scenario (network, root seed,
index) as a CommonRoad XML file, written with commonroad-io.

What goes in: every lane a movement uses as a lanelet (bounds at half the lane's width either
side of its centre line, successors from the movements' lane chains), the centre junction as an
intersection, the occluders as building environment obstacles, every other vehicle with its
constant-speed plan (SPEC §3: exactly what SUMO drives with ``traffic.model = "constant"``) as a
trajectory prediction, and the ego's planning problem. commonroad-io is an optional extra: it is
imported only when an export runs.
"""

from __future__ import annotations

import contextlib
import logging
import re
import sys
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from itertools import count, pairwise
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon
from shapely.ops import split

from .. import __version__
from ..config import Config, TrafficModel
from ..errors import InputError
from ..network import Movement, RoadMap, find_networks, load_roadmap
from ..outputs import atomic_write_text, check_output_dir, check_output_file, write_error
from ..scenario import EgoSpec, OtherSpec, Scenario, generate_scenario

PIP_HINT = "pip install 'sumo-bireach[commonroad]'"
# ISO 3166 alpha-3 country and GeoNames id of the cities the committed networks come from; a
# network of any other city, or of none (the synthetic ones), is CommonRoad's artificial ZAM.
CITIES = {"austin": ("USA", 4671654), "helsinki": ("FIN", 658225)}
ARTIFICIAL_COUNTRY = "ZAM"
# CommonRoad's writer stamps today's date into the file; the export writes this one instead, so
# that the same inputs give the same bytes: the date the export's content last changed.
EXPORT_DATE = "2026-12-18"
# commonroad-io writes every number cut (not rounded) to this many decimals: 0.1 mm.
DECIMALS = 4
# A bound vertex lies on the bisector of the centre line's bend, width/2 from both segments (a
# miter join: 1/cos(bend/2) half-widths from the centre vertex, 1.41 at the 90-degree kinks of
# some committed lanes); past a bend of about 150 degrees it would run away, so it is capped at
# this many half-widths (no committed lane bends that much).
MITER_LIMIT = 4.0
# SUMO lets a vehicle arrive (and removes it) at the first step its front is closer than this
# to its arrival position, the end of its route (SUMO's POSITION_EPS; measured on the committed
# networks: the last step it is there, 0.104 m or more are left, the step after, 0.0998 m or less).
SUMO_ARRIVAL_EPS_M = 0.1
# The commonroad-io versions this module is written against (the shapes API of 2026.1).
COMMONROAD_REQUIREMENT = "commonroad-io 2026.1 or later"


def _commonroad():
    """The commonroad package, or an InputError saying how to install it."""
    try:
        import commonroad
    except ImportError:
        raise InputError(f"export-commonroad needs commonroad-io, which is not installed: "
                         f"{PIP_HINT}") from None
    try:
        from commonroad.geometry.occupancy.rect_occupancy import RectOccupancy  # noqa: F401
    except ImportError:
        from importlib.metadata import version

        raise InputError(f"export-commonroad needs {COMMONROAD_REQUIREMENT}, found "
                         f"{version('commonroad-io')}: {PIP_HINT}") from None
    return commonroad


# --- the geometry, in our terms (no commonroad-io needed) ---------------------------------------


def exported_lanes(rm: RoadMap) -> list[str]:
    """The lanes a movement uses (approach lanes, the junctions' internal lanes, exit lanes), in
    id order: the order their lanelet ids are given in."""
    return sorted({lane_id for m in rm.movements.values() for lane_id in m.lanes})


def lane_successors(rm: RoadMap) -> dict[str, list[str]]:
    """Every exported lane's successors: the lanes that follow it in some movement's chain."""
    succ: dict[str, set[str]] = {lane_id: set() for lane_id in exported_lanes(rm)}
    for m in rm.movements.values():
        for a, b in pairwise(m.lanes):
            succ[a].add(b)
    return {lane_id: sorted(s) for lane_id, s in succ.items()}


def lane_bounds(points: np.ndarray, width_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(left, right) bounds of a lane whose centre line is ``points`` (n, 2): every bound
    segment is its centre segment moved width/2 to the left (left bound, in the driving
    direction) or to the right, and consecutive bound segments meet on the bisector of the
    centre line's bend (a miter join). The bounds have the centre line's vertices, and their
    mean is the centre line: CommonRoad's files keep only the bounds, and a reader takes the
    centre line as their mean."""
    pts = np.asarray(points, dtype=float)
    d = np.diff(pts, axis=0)
    t = d / np.hypot(d[:, 0], d[:, 1])[:, None]
    n = np.stack([-t[:, 1], t[:, 0]], axis=1)  # left normals of the segments
    normal = np.empty_like(pts)
    normal[0], normal[-1] = n[0], n[-1]
    if len(pts) > 2:
        m = n[:-1] + n[1:]
        norm = np.hypot(m[:, 0], m[:, 1])
        m = np.where(norm[:, None] > 1e-9, m / np.maximum(norm, 1e-12)[:, None], n[1:])
        cos_half = np.einsum("ij,ij->i", m, n[1:])
        normal[1:-1] = m / np.maximum(cos_half, 1.0 / MITER_LIMIT)[:, None]
    half = 0.5 * width_m
    return pts + half * normal, pts - half * normal


def polygon_parts(geometry: shapely.Geometry) -> list[Polygon]:
    """The polygons of ``geometry``, each cut where it has a hole (a courtyard) into polygons
    without one (a CommonRoad polygon is one ring); together they cover the same area."""
    out: list[Polygon] = []
    for poly in getattr(geometry, "geoms", [geometry]):
        if isinstance(poly, Polygon) and not poly.is_empty:
            out.extend(_without_holes(poly))
    return out


def _without_holes(poly: Polygon, depth: int = 0) -> list[Polygon]:
    if not poly.interiors:
        return [poly]
    if depth > 64:  # pragma: no cover - a cut through a hole always opens it
        raise InputError("a building polygon could not be cut into polygons without holes")
    x = Polygon(poly.interiors[0]).representative_point().x
    _, y0, _, y1 = poly.bounds
    pieces = split(poly, LineString([(x, y0 - 1.0), (x, y1 + 1.0)])).geoms
    return [part for piece in pieces if isinstance(piece, Polygon)
            for part in _without_holes(piece, depth + 1)]


def vehicle_trajectory(mv: Movement, other: OtherSpec, length_m: float, step_s: float
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The closed-form future of an other vehicle (SPEC §3: constant speed along its movement):
    (time steps, footprint centres (n, 2), headings) at every step from its departure until
    SUMO removes it at the end of its route.

    As SUMO does it: the front moves by the speed in lane-position units
    (``Movement.sumo_distance``), the back is the vehicle's length behind it in those units, the
    heading is the chord from back to front and the centre half a length behind the front along
    it (what ``sim.session`` reads back); the vehicle arrives at the first step its front is
    within :data:`SUMO_ARRIVAL_EPS_M` of the route's end.
    """
    k0 = int(round(other.depart_s / step_s))
    d0 = float(mv.sumo_distance(other.depart_front_s_m))
    room = mv.sumo_length - SUMO_ARRIVAL_EPS_M - d0
    steps = int(np.ceil(room / (other.speed_mps * step_s) - 1e-9)) - 1
    ks = np.arange(k0, k0 + max(steps, 0) + 1)
    centre, heading = sumo_pose(mv, d0 + other.speed_mps * (ks * step_s - other.depart_s),
                                length_m)
    return ks, centre, heading


def sumo_pose(mv: Movement, front_d: np.ndarray | float, length_m: float
              ) -> tuple[np.ndarray, np.ndarray]:
    """Footprint centre(s) (..., 2) and heading(s) of a vehicle whose front is at SUMO route
    distance ``front_d`` on ``mv``, as SUMO reports them: the back ``length_m`` lane-position
    units behind the front, the heading the chord from back to front, the centre half a length
    behind the front along it."""
    d = np.asarray(front_d, dtype=float)
    front = mv.path.xy(mv.s_of_sumo_distance(d))
    back = mv.path.xy(mv.s_of_sumo_distance(d - length_m))
    heading = np.arctan2(front[..., 1] - back[..., 1], front[..., 0] - back[..., 0])
    centre = front - 0.5 * length_m * np.stack([np.cos(heading), np.sin(heading)], axis=-1)
    return centre, heading


def ego_start(route: Movement, ego: EgoSpec, length_m: float) -> tuple[np.ndarray, float]:
    """The ego's footprint centre and heading at t = 0 (its front at ``start_front_s_m``), as
    SUMO places it (:func:`sumo_pose`)."""
    centre, heading = sumo_pose(route, route.sumo_distance(ego.start_front_s_m), length_m)
    return centre, float(heading)


def goal_box(rm: RoadMap, route: Movement, ego: EgoSpec, length_m: float
             ) -> tuple[np.ndarray, float, float, float]:
    """(centre, heading, length, width) of the goal rectangle: one ego length long and one lane
    wide, centred on the goal point of the route. The ego's centre is inside it from the step
    its front reaches the goal (where an episode ends) until it is a length further on."""
    s = ego.goal_front_s_m
    lane_id, _ = route.lane_position(s)
    return (route.path.xy(s), float(route.path.heading(s)), float(length_m),
            float(rm.lanes[lane_id].width_m))


# --- ids and names ----------------------------------------------------------------------------


@dataclass(frozen=True)
class ExportIds:
    """How the file's integer ids (unique across lanelets, the intersection and its incomings,
    obstacles and the planning problem, in this order from 1) map to ours."""

    lanelets: dict[str, int]  # SUMO lane id -> lanelet id
    intersection: int | None
    incomings: dict[str, int]  # incoming SUMO edge of the centre junction -> incoming id
    buildings: tuple[int, ...]  # environment obstacles, in the order of polygon_parts
    vehicles: dict[str, int]  # scenario vehicle id -> dynamic obstacle id
    planning_problem: int


def _alnum(text: str) -> str:
    words = re.split(r"[^A-Za-z0-9]+", text)
    return "".join(w[:1].upper() + w[1:] for w in words if w)


def scenario_id_parts(rm: RoadMap, scenario: Scenario) -> dict[str, Any]:
    """The parts of CommonRoad's benchmark id COUNTRY_MAP-MAPID_CONFIG_T-PREDICTION: the city's
    country (ZAM where it is not known), the city as map name with its OSM junction as map id
    (a network without an OSM node: its own name, map id 1), the scenario index + 1 as
    configuration id and the root seed + 1 as prediction id (CommonRoad's ids start at 1)."""
    meta = rm.meta
    node = meta.get("osm_node_id")
    real = isinstance(node, int) and not isinstance(node, bool) and node > 0
    city = str(meta.get("city") or "").lower()
    country = CITIES.get(city, (ARTIFICIAL_COUNTRY, -999))[0] if real else ARTIFICIAL_COUNTRY
    map_name = _alnum(city if real and city else rm.name) or "Network"
    return {"country_id": country, "map_name": map_name, "map_id": int(node) if real else 1,
            "configuration_id": scenario.index + 1, "obstacle_behavior": "T",
            "prediction_id": scenario.root_seed + 1}


def benchmark_id(rm: RoadMap, scenario: Scenario) -> str:
    """CommonRoad's benchmark id of the scenario, e.g. ``USA_Austin-152393442_5_T-1``."""
    p = scenario_id_parts(rm, scenario)
    return (f"{p['country_id']}_{p['map_name']}-{p['map_id']}_{p['configuration_id']}_"
            f"{p['obstacle_behavior']}-{p['prediction_id']}")


def source_text(rm: RoadMap, scenario: Scenario, config: Config) -> str:
    """The file's ``source``: the tool, its version, the network, seed, index and config hash,
    and the map data's attribution."""
    text = (f"sumo-bireach {__version__} export-commonroad: network {rm.name}, root seed "
            f"{scenario.root_seed}, index {scenario.index}, config hash {config.hash()}; the other "
            f"vehicles follow the scenario's constant-speed plan")
    attribution = rm.meta.get("attribution")
    return text + (f"; map: {attribution}" if attribution else "")


# --- the CommonRoad objects ---------------------------------------------------------------------


@dataclass
class CommonRoadExport:
    """A scenario in commonroad-io's objects, with the id map and the comment that the file
    carries before each element (keyed by the element's id)."""

    scenario: Any  # commonroad.scenario.scenario.Scenario
    planning_problems: Any  # commonroad.planning.planning_problem.PlanningProblemSet
    ids: ExportIds
    benchmark_id: str
    author: str
    affiliation: str
    source: str
    tags: set
    comments: dict[int, str]
    header: str


def build_export(rm: RoadMap, scenario: Scenario, config: Config) -> CommonRoadExport:
    """The scenario (network, root seed, index) in commonroad-io's objects."""
    _commonroad()
    from commonroad.common.common_scenario import FileInformation, ScenarioID
    from commonroad.common.util import Time
    from commonroad.planning.planning_problem import PlanningProblemSet
    from commonroad.scenario.scenario import Scenario as CRScenario
    from commonroad.scenario.scenario import Tag

    route = rm.movements[scenario.ego.movement_id]
    next_id = count(1).__next__  # ids 1, 2, 3, ... in the order asked for
    comments: dict[int, str] = {}
    lanelets, lanelet_ids = _lanelets(rm, next_id, comments)
    intersection, incomings = _intersection(rm, lanelet_ids, next_id, comments)
    buildings = _buildings(rm, config, next_id, comments)
    vehicles, vehicle_ids = _vehicles(rm, scenario, config, next_id, comments)
    problem_id = next_id()
    problem = _planning_problem(rm, route, scenario, config, problem_id)
    comments[problem_id] = (f"planning problem {problem_id}: the ego on movement "
                            f"{route.movement_id} ({route.direction}), its front from "
                            f"{scenario.ego.start_front_s_m:.2f} m to the goal at "
                            f"{scenario.ego.goal_front_s_m:.2f} m along it, within "
                            f"{config.sim.timeout_s:g} s")

    tags = {Tag.INTERSECTION, Tag.URBAN}
    tags |= {"left": {Tag.TURN_LEFT}, "right": {Tag.TURN_RIGHT}}.get(route.direction, set())
    year, month, day = (int(x) for x in EXPORT_DATE.split("-"))
    author, affiliation = f"sumo-bireach {__version__}", "sumo-bireach"
    source = source_text(rm, scenario, config)
    info = FileInformation(date=Time(0, 0, day, month, year), author=author,
                           affiliation=affiliation, source=source)
    parts = scenario_id_parts(rm, scenario)
    cr = CRScenario(dt=config.sim.step_s, scenario_id=ScenarioID(**parts),
                    file_information=info, tags=tags)
    cr.lanelet_network.location = _location(rm, parts["country_id"])
    cr.add_objects(lanelets)
    if intersection is not None:
        cr.add_objects(intersection)
    cr.add_objects(buildings)
    cr.add_objects(vehicles)
    ids = ExportIds(lanelets=lanelet_ids,
                    intersection=None if intersection is None else intersection.intersection_id,
                    incomings=incomings, buildings=tuple(b.obstacle_id for b in buildings),
                    vehicles=vehicle_ids, planning_problem=problem_id)
    bid = benchmark_id(rm, scenario)
    header = (f"sumo-bireach {__version__} export of network {rm.name}, root seed "
              f"{scenario.root_seed}, index {scenario.index} ({bid}). Ids: lanelets "
              f"{_span(lanelet_ids.values())} are SUMO lanes"
              + (f", {ids.intersection} the centre junction {rm.junction_id} (incomings "
                 f"{_span(incomings.values())})" if intersection is not None else "")
              + (f", {_span(ids.buildings)} buildings" if buildings else "")
              + (f", {_span(vehicle_ids.values())} the other vehicles" if vehicles else "")
              + f", {problem_id} the ego's planning problem; the comment before each element "
                "names its source.")
    return CommonRoadExport(cr, PlanningProblemSet([problem]), ids, bid, author, affiliation,
                            source, tags, comments, header)


def _location(rm: RoadMap, country: str):
    """The junction's latitude and longitude from meta.json and its city's GeoNames id
    (CommonRoad's defaults, 999 and -999, where they are not known)."""
    from commonroad.common.common_scenario import Location

    lat, lon = rm.meta.get("lat"), rm.meta.get("lon")
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (lat, lon)):
        return Location()
    city = str(rm.meta.get("city") or "").lower()
    geo_name_id = CITIES[city][1] if country != ARTIFICIAL_COUNTRY and city in CITIES else -999
    return Location(geo_name_id=geo_name_id, gps_latitude=float(lat), gps_longitude=float(lon))


def _span(ids) -> str:
    ids = sorted(ids)
    return f"{ids[0]}-{ids[-1]}" if len(ids) > 1 else str(ids[0])


def _lanelets(rm: RoadMap, next_id: Callable[[], int], comments: dict[int, str]
              ) -> tuple[list, dict[str, int]]:
    """The lanelets of every exported lane, with successors, predecessors and same-direction
    neighbours (the lanes of one normal edge, index i + 1 left of index i as in SUMO)."""
    from commonroad.common.common_lanelet import LaneletType, RoadUser
    from commonroad.scenario.lanelet import Lanelet

    lanes = exported_lanes(rm)
    ids = {lane_id: next_id() for lane_id in lanes}
    succ = lane_successors(rm)
    pred: dict[str, list[str]] = {lane_id: [] for lane_id in lanes}
    for a, nexts in succ.items():
        for b in nexts:
            pred[b].append(a)
    index = {(rm.lanes[lid].edge_id, int(lid.rsplit("_", 1)[1])): lid for lid in lanes
             if not rm.lanes[lid].internal}
    out = []
    for lane_id in lanes:
        lane = rm.lanes[lane_id]
        left, right = lane_bounds(lane.path.points, lane.width_m)
        k = int(lane_id.rsplit("_", 1)[1])
        adj_left = None if lane.internal else index.get((lane.edge_id, k + 1))
        adj_right = None if lane.internal else index.get((lane.edge_id, k - 1))
        types = {LaneletType.URBAN} | ({LaneletType.INTERSECTION} if lane.internal else set())
        out.append(Lanelet(
            left_vertices=left, center_vertices=lane.path.points.copy(), right_vertices=right,
            lanelet_id=ids[lane_id], predecessor=sorted(ids[p] for p in pred[lane_id]),
            successor=sorted(ids[s] for s in succ[lane_id]),
            adjacent_left=None if adj_left is None else ids[adj_left],
            adjacent_left_same_direction=None if adj_left is None else True,
            adjacent_right=None if adj_right is None else ids[adj_right],
            adjacent_right_same_direction=None if adj_right is None else True,
            lanelet_type=types, user_one_way={RoadUser.VEHICLE}))
        where = (f"internal, junction {lane.edge_id[1:].rsplit('_', 1)[0]}" if lane.internal
                 else f"edge {lane.edge_id}")
        comments[ids[lane_id]] = (f"lanelet {ids[lane_id]}: SUMO lane {lane_id} ({where}, "
                                  f"{lane.width_m:g} m wide)")
    return out, ids


def _intersection(rm: RoadMap, lanelet_ids: dict[str, int], next_id: Callable[[], int],
                  comments: dict[int, str]) -> tuple[Any, dict[str, int]]:
    """The centre junction: per incoming edge, its lanes and the first junction lanelet of its
    right, straight and left movements."""
    from commonroad.scenario.intersection import IncomingGroup, Intersection

    by_edge: dict[str, dict[str, set[int]]] = {}
    for m in sorted(rm.movements.values(), key=lambda m: m.movement_id):
        from_lane = m.movement_id.split(">")[0]
        nxt = m.lanes[m.lanes.index(from_lane) + 1]
        group = by_edge.setdefault(m.from_edge, {"in": set(), "right": set(), "straight": set(),
                                                 "left": set()})
        group["in"].add(lanelet_ids[from_lane])
        group[m.direction].add(lanelet_ids[nxt])
    if not by_edge:
        return None, {}
    intersection_id = next_id()
    incomings, ids = [], {}
    for edge in sorted(by_edge):
        g = by_edge[edge]
        ids[edge] = next_id()
        incomings.append(IncomingGroup(ids[edge], incoming_lanelets=set(g["in"]),
                                       outgoing_right=set(g["right"]),
                                       outgoing_straight=set(g["straight"]),
                                       outgoing_left=set(g["left"])))
        comments[ids[edge]] = f"incoming {ids[edge]}: SUMO edge {edge}"
    comments[intersection_id] = (f"intersection {intersection_id}: SUMO junction "
                                 f"{rm.junction_id}, the centre of network {rm.name}")
    return Intersection(intersection_id, incomings), ids


def _buildings(rm: RoadMap, config: Config, next_id: Callable[[], int], comments: dict[int, str]
               ) -> list:
    """The occluders as environment obstacles of type building (CommonRoad's schema allows
    buildings there only), one per polygon without holes."""
    from commonroad.geometry.occupancy.polygon_occupancy import PolygonOccupancy
    from commonroad.scenario.obstacle import EnvironmentObstacle, ObstacleType

    out = []
    parts = polygon_parts(rm.occluders)
    for k, poly in enumerate(parts):
        oid = next_id()
        out.append(EnvironmentObstacle(oid, ObstacleType.BUILDING, PolygonOccupancy(poly)))
        comments[oid] = (f"environment obstacle {oid}: building {k + 1} of {len(parts)} "
                         f"(world.occluders = {config.world.occluders.value}), "
                         f"{poly.area:.1f} m2")
    return out


def _vehicles(rm: RoadMap, scenario: Scenario, config: Config, next_id: Callable[[], int],
              comments: dict[int, str]) -> tuple[list, dict[str, int]]:
    """The other vehicles as dynamic obstacles (cars) with their constant-speed trajectories."""
    from commonroad.geometry.obstacle_shapes.rect_obstacle_shape import RectObstacleShape
    from commonroad.prediction.prediction import TrajectoryPrediction
    from commonroad.scenario.obstacle import DynamicObstacle, ObstacleType
    from commonroad.scenario.state import ExtendedPMState, InitialState
    from commonroad.scenario.trajectory import Trajectory

    tr, dt = config.traffic, config.sim.step_s
    shape = RectObstacleShape(width=tr.width_m, length=tr.length_m)
    out, ids = [], {}
    for o in scenario.others:
        mv = rm.movements[o.movement_id]
        ks, centre, heading = vehicle_trajectory(mv, o, tr.length_m, dt)
        oid = ids[o.vehicle_id] = next_id()
        initial = InitialState(time_step=int(ks[0]), position=centre[0].copy(),
                               orientation=float(heading[0]), velocity=o.speed_mps,
                               acceleration=0.0, yaw_rate=0.0, slip_angle=0.0)
        states = [ExtendedPMState(time_step=int(k), position=c.copy(), orientation=float(h),
                                  velocity=o.speed_mps, acceleration=0.0)
                  for k, c, h in zip(ks[1:], centre[1:], heading[1:], strict=True)]
        prediction = (TrajectoryPrediction(Trajectory(int(ks[1]), states), shape)
                      if states else None)
        out.append(DynamicObstacle(oid, ObstacleType.CAR, shape, initial, prediction))
        comments[oid] = (f"dynamic obstacle {oid}: SUMO vehicle {o.vehicle_id} on movement "
                         f"{o.movement_id} ({mv.direction}) at {o.speed_mps:g} m/s, from "
                         f"{ks[0] * dt:g} s to {ks[-1] * dt:g} s")
    return out, ids


def _planning_problem(rm: RoadMap, route: Movement, scenario: Scenario, config: Config,
                      problem_id: int):
    """The ego's planning problem: its start state and the goal rectangle up to the timeout."""
    from commonroad.common.util import Interval
    from commonroad.geometry.occupancy.rect_occupancy import RectOccupancy
    from commonroad.planning.goal import GoalRegion
    from commonroad.planning.planning_problem import PlanningProblem
    from commonroad.scenario.state import CustomState, InitialState

    ego = scenario.ego
    centre, heading = ego_start(route, ego, config.ego.length_m)
    initial = InitialState(time_step=0, position=centre.copy(), orientation=heading,
                           velocity=float(ego.speed_mps), acceleration=0.0, yaw_rate=0.0,
                           slip_angle=0.0)
    g_centre, g_heading, g_length, g_width = goal_box(rm, route, ego, config.ego.length_m)
    n_steps = int(round(config.sim.timeout_s / config.sim.step_s))
    goal_state = CustomState(
        time_step=Interval(0, n_steps),
        position=RectOccupancy(rect_center=shapely.Point(*g_centre), width=g_width,
                               length=g_length, orientation=g_heading))
    return PlanningProblem(problem_id, initial, GoalRegion([goal_state]))


# --- the file -----------------------------------------------------------------------------------


@contextlib.contextmanager
def _quiet_writer():
    """commonroad-io's XML writer logs a warning for every turn of an intersection it writes in
    the 2020a form (the only one its reader and schema know): keep them off stderr."""
    log = logging.getLogger("commonroad.common.writer.file_writer_xml")
    level = log.level
    log.setLevel(logging.ERROR)
    try:
        yield
    finally:
        log.setLevel(level)


def _comment(text: str):
    from lxml import etree

    while "--" in text:  # an XML comment may not hold "--"
        text = text.replace("--", "- -")
    return etree.Comment(f" {text} ")


# Sibling elements that commonroad-io writes from a set of enums, whose order follows string
# hashes and so changes from one Python process to the next: the export sorts them.
_SET_ELEMENTS = ("laneletType", "userOneWay", "userBidirectional")


def _canonical(root) -> None:
    """The writer's output made independent of set iteration order."""
    for tags in root.iter("scenarioTags"):
        tags[:] = sorted(tags, key=lambda el: el.tag)
    for lanelet in root.iter("lanelet"):
        children = list(lanelet)
        for name in _SET_ELEMENTS:
            same = [i for i, el in enumerate(children) if el.tag == name]
            ordered = sorted((children[i] for i in same), key=lambda el: el.text or "")
            for i, el in zip(same, ordered, strict=True):
                children[i] = el
        lanelet[:] = children


def export_xml(rm: RoadMap, scenario: Scenario, config: Config) -> str:
    """The CommonRoad XML text of the scenario (the same inputs give the same text)."""
    export = build_export(rm, scenario, config)
    return xml_text(export)


def xml_text(export: CommonRoadExport) -> str:
    """The XML of an export: commonroad-io's writer, then the fixed date, the elements' comments
    and a canonical order of the writer's set-valued elements."""
    from commonroad.common.file_writer import CommonRoadFileWriter, OverwriteExistingFile
    from commonroad.common.util import FileFormat
    from lxml import etree

    writer = CommonRoadFileWriter(export.scenario, export.planning_problems,
                                  author=export.author, affiliation=export.affiliation,
                                  source=export.source, tags=export.tags,
                                  decimal_precision=DECIMALS, file_format=FileFormat.XML)
    with tempfile.TemporaryDirectory(prefix="sumo-bireach-cr-") as tmp:
        path = Path(tmp) / "scenario.xml"
        with _quiet_writer():
            writer.write_to_file(str(path), OverwriteExistingFile.ALWAYS)
        data = path.read_bytes()
    root = etree.fromstring(data, etree.XMLParser(remove_blank_text=True))
    root.set("date", EXPORT_DATE)
    _canonical(root)
    for el in list(root):
        text = export.comments.get(int(el.get("id", "0") or 0))
        if text is not None:
            el.addprevious(_comment(text))
    root.insert(0, _comment(export.header))
    return etree.tostring(root, pretty_print=True, xml_declaration=True,
                          encoding="UTF-8").decode("utf-8")


# --- the command --------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Job:
    """One file to write: a scenario of a network."""

    rm: RoadMap
    scenario: Scenario
    path: Path


def export_commonroad_command(targets: Sequence[str | Path], config: Config, *, seed: int,
                              index: int | None, scenarios: int | None, out: Path,
                              force: bool = False) -> int:
    """``sumo-bireach export-commonroad``: one scenario to one file, or a sweep's scenarios to a
    folder. Everything is checked, and every scenario drawn, before the first file is written;
    each file is written whole or not at all.

    Args:
        targets: one network folder (one scenario), or network folders and folders of them
            (with ``scenarios``).
        config: the resolved config (the trajectories follow its step, sizes and occluders).
        seed: root seed.
        index: scenario index of the one-file form (default 0).
        scenarios: the sweep form: scenario indices 0..N-1 of every network, one file each,
            named by CommonRoad's benchmark id (``<benchmark id>.xml``) in the folder ``out``.
        out: the file (one scenario) or the folder (the sweep form).
        force: replace existing files.
    """
    _commonroad()
    if config.traffic.model is not TrafficModel.CONSTANT:
        print(f"sumo-bireach: note: traffic.model = {config.traffic.model.value}: reacting "
              "traffic is not exported, the files hold the scenario's constant-speed plan",
              file=sys.stderr)
    if seed < 0:
        raise InputError(f"--seed: must be a non-negative integer, got {seed}")
    if scenarios is None:
        jobs = _one_job(targets, config, seed, 0 if index is None else index, out, force)
    else:
        jobs = _sweep_jobs(targets, config, seed, index, scenarios, out, force)
    for done, job in enumerate(jobs):
        text = export_xml(job.rm, job.scenario, config)
        try:
            job.path.parent.mkdir(parents=True, exist_ok=True)
            atomic_write_text(job.path, text)
        except OSError as exc:
            raise write_error(exc, job.path, f"the {done} files before it are kept" if done
                              else "") from None
        print(f"wrote {job.path}  {benchmark_id(job.rm, job.scenario)} ({job.rm.name}, root seed "
              f"{seed}, index {job.scenario.index}): {_counts(job.rm, job.scenario)}")
    if scenarios is not None:
        print(f"{len(jobs)} CommonRoad files in {out}")
    return 0


def _counts(rm: RoadMap, scenario: Scenario) -> str:
    n = len(scenario.others)
    return (f"{len(exported_lanes(rm))} lanelets, {len(polygon_parts(rm.occluders))} buildings, "
            f"{n} other vehicle{'' if n == 1 else 's'}, the ego's planning problem")


def _one_job(targets: Sequence[str | Path], config: Config, seed: int, index: int, out: Path,
             force: bool) -> list[_Job]:
    if len(targets) != 1:
        raise InputError("export-commonroad: one NETWORK per file; for several networks or a "
                         "folder of them give --scenarios N and -o DIR")
    if index < 0:
        raise InputError(f"--index: must be a non-negative integer, got {index}")
    out = Path(out)
    check_output_file(out, "-o")
    if out.exists() and not force:
        raise InputError(f"-o {out}: exists (use --force to replace it)")
    target = Path(targets[0])
    if target.is_dir() and not (target / "meta.json").is_file():
        raise InputError(f"{target}: not a network folder (no meta.json); for a folder of "
                         "networks give --scenarios N and -o DIR")
    rm = load_roadmap(target, config.world)
    return [_Job(rm, generate_scenario(rm, seed, index, config), out)]


def _sweep_jobs(targets: Sequence[str | Path], config: Config, seed: int, index: int | None,
                scenarios: int, out: Path, force: bool) -> list[_Job]:
    if index is not None:
        raise InputError("--index and --scenarios exclude each other (--scenarios N exports "
                         "indices 0 to N-1)")
    if scenarios < 1:
        raise InputError(f"--scenarios: must be at least 1, got {scenarios}")
    out = Path(out)
    check_output_dir(out, "-o")
    jobs: list[_Job] = []
    names: dict[str, str] = {}
    for ref in find_networks(targets):
        rm = load_roadmap(ref.path, config.world)
        for k in range(scenarios):
            sc = generate_scenario(rm, seed, k, config)
            name = benchmark_id(rm, sc) + ".xml"
            if name in names:
                raise InputError(f"networks {names[name]} and {rm.name} have the same CommonRoad "
                                 f"benchmark id ({name[:-4]}): export them apart")
            names[name] = rm.name
            jobs.append(_Job(rm, sc, out / name))
    existing = [j.path for j in jobs if j.path.exists()]
    if existing and not force:
        raise InputError(f"-o {out}: {existing[0].name} exists"
                         + (f" (and {len(existing) - 1} more)" if len(existing) > 1 else "")
                         + " (use --force to replace them)")
    return jobs
