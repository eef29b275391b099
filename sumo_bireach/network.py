"""A network folder (SPEC §2) as an immutable road map: lanes, movements through the centre
junction in curvilinear form, the driving surface, and the occluders; and the checks of its
valid geometry (SPEC §2), which every load and every `networks build` runs.

Reads ``net.net.xml.gz`` with sumolib (no simulation) and ``buildings.poly.xml.gz`` as XML.
"""

from __future__ import annotations

import functools
import gzip
import json
import re
import xml.etree.ElementTree as ET
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon, box
from shapely.ops import nearest_points, substring, unary_union

from .caches import cache
from .config import EgoConfig, Occluders, TrafficConfig, WorldConfig
from .errors import InputError
from .geometry.path import Path as CurvePath

DIRECTIONS = {"s": "straight", "l": "left", "L": "left", "r": "right", "R": "right"}
PASSENGER = "passenger"
_MAX_CHAIN_M = 400.0

# Valid geometry (SPEC §2). Two vehicles of the SPEC's width (1.8 m, the config's defaults) on
# centre lines closer than this touch: a conflict zone, as the planners compute it, lies there.
VEHICLE_WIDTH_M = max(EgoConfig().width_m, TrafficConfig().width_m)
# A lane narrower than this cannot hold a 1.8 m vehicle with 0.1 m on either side; one wider than
# this is no traffic lane (SUMO's default is 3.2 m, a motorway's 3.75 m) but a road drawn as one.
LANE_WIDTH_MIN_M = 2.0
LANE_WIDTH_MAX_M = 6.0
# netconvert cuts lanes at the junction's outline (within 1.1 cm on every committed network).
JUNCTION_TOUCH_M = 0.5
# An arm's lane ends at least this fraction of its length away from the junction: a lane that
# curls back is no arm (a half circle reaches 0.64; the committed networks reach 0.74 or more).
ARM_REACH_MIN = 0.5


@dataclass(frozen=True, eq=False)
class Lane:
    """One SUMO lane (normal or internal) with its centre line."""

    lane_id: str
    edge_id: str
    path: CurvePath
    width_m: float
    internal: bool
    sumo_length_m: float  # SUMO's lane length; lane positions are in these units

    @property
    def scale(self) -> float:
        """Shape length per SUMO lane-position unit (SUMO may stretch a lane's length)."""
        return self.path.length / self.sumo_length_m if self.sumo_length_m > 0 else 1.0


@dataclass(frozen=True, eq=False)
class Movement:
    """A lane-level movement through the centre junction, with the arm before and after it.

    ``path`` runs from the start of the upstream arm to the end of the downstream arm; the
    ``lane_offsets`` give where each lane starts along it. ``stop_s`` is the stop line (the end of
    the incoming lane, where the junction begins) and ``exit_s`` where the outgoing lane begins.
    """

    movement_id: str  # "<from lane>><to lane>"
    from_edge: str
    to_edge: str
    direction: str  # straight | left | right
    lanes: tuple[str, ...]
    lane_offsets: dict[str, float]
    lane_scales: dict[str, float]
    edges: tuple[str, ...]  # the non-internal edges, the SUMO route
    path: CurvePath
    stop_s: float
    exit_s: float
    # SUMO's route distance (lane-position units, summed over the lanes) at each lane's start;
    # empty: SUMO's units are the path's (a hand-made movement)
    sumo_offsets: dict[str, float] = field(default_factory=dict)

    @property
    def length(self) -> float:
        return self.path.length

    def corridor(self, width_m: float) -> shapely.Geometry:
        """The strip a vehicle ``width_m`` wide sweeps along the path (flat ends): what the
        conflict zones and the ego-start check test footprints against."""
        return shapely.buffer(shapely.linestrings(self.path.points), width_m / 2.0,
                              cap_style="flat")

    @functools.cached_property
    def _sumo_table(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if not self.sumo_offsets:
            return np.zeros(1), np.zeros(1), np.ones(1)
        lanes = self.lanes
        return (np.array([self.lane_offsets[lid] for lid in lanes]),
                np.array([self.sumo_offsets[lid] for lid in lanes]),
                np.array([self.lane_scales[lid] for lid in lanes]))

    def sumo_distance(self, s: np.ndarray | float) -> np.ndarray:
        """SUMO's distance along the route (lane-position units) at arc length(s) ``s`` (m).

        SUMO moves a vehicle by its speed in lane-position units, which differ from the shape's
        metres where netconvert stretched a lane (``Lane.scale``): exact kinematics along a
        movement run in these units and convert with :meth:`s_of_sumo_distance`.
        """
        geo, sumo, scale = self._sumo_table
        s = np.asarray(s, dtype=float)
        i = np.clip(np.searchsorted(geo, s, side="right") - 1, 0, len(geo) - 1)
        return sumo[i] + (s - geo[i]) / scale[i]

    def s_of_sumo_distance(self, d: np.ndarray | float) -> np.ndarray:
        """Arc length (m) on the path of SUMO route distance(s) ``d`` (the inverse of
        :meth:`sumo_distance`)."""
        geo, sumo, scale = self._sumo_table
        d = np.asarray(d, dtype=float)
        i = np.clip(np.searchsorted(sumo, d, side="right") - 1, 0, len(sumo) - 1)
        return geo[i] + (d - sumo[i]) * scale[i]

    @functools.cached_property
    def sumo_length(self) -> float:
        """SUMO's length of the whole route (lane-position units): a vehicle leaves the network
        once its front passes it."""
        return float(self.sumo_distance(self.length))

    def s_of(self, lane_id: str, lane_pos_m: float) -> float | None:
        """Arc length on this movement of a position given as (lane, position on lane)."""
        off = self.lane_offsets.get(lane_id)
        return None if off is None else off + lane_pos_m * self.lane_scales[lane_id]

    def lane_position(self, s: float) -> tuple[str, float]:
        """The (lane, SUMO lane position) at arc length ``s`` on this movement."""
        lane_id = self.lanes[0]
        for lid in self.lanes:
            if self.lane_offsets[lid] <= s + 1e-9:
                lane_id = lid
        return lane_id, (s - self.lane_offsets[lane_id]) / self.lane_scales[lane_id]


@dataclass(frozen=True, eq=False)
class RoadMap:
    """Everything static a planner may know about one network."""

    name: str
    folder: Path
    junction_id: str
    junction_shape: Polygon
    lanes: dict[str, Lane]
    movements: dict[str, Movement]
    incoming_edges: tuple[str, ...]
    bbox: tuple[float, float, float, float]
    surface: Polygon  # union of lane and junction shapes (the driving surface)
    occluders: shapely.Geometry  # solid buildings (buffer rule or OSM footprints)
    meta: dict = field(repr=False)
    # every junction's area (the centre's and those at the arms' ends), for the geometry checks
    junction_areas: shapely.Geometry = field(default_factory=Polygon, repr=False)

    @property
    def name_key(self) -> int:
        """A stable integer for seeding, derived from the network name."""
        return zlib.crc32(self.name.encode())

    def movements_from(self, edge_id: str) -> list[Movement]:
        return [m for m in self.movements.values() if m.from_edge == edge_id]

    def edge_movements(self, edge_id: str) -> dict[tuple[str, str], Movement]:
        """One canonical lane-level movement per (to_edge, direction) from an incoming edge."""
        out: dict[tuple[str, str], Movement] = {}
        for m in sorted(self.movements_from(edge_id), key=lambda m: m.movement_id):
            key = (m.to_edge, m.direction)
            if key not in out:
                out[key] = m
                continue
            # right turns from the rightmost lane, left turns from the leftmost, else rightmost
            cur = out[key]
            idx = _lane_index(m.lanes[_first_inc(m)])
            cur_idx = _lane_index(cur.lanes[_first_inc(cur)])
            if idx > cur_idx if m.direction == "left" else idx < cur_idx:
                out[key] = m
        return out

    def movements_containing(self, lane_id: str) -> list[Movement]:
        return [m for m in self.movements.values() if lane_id in m.lane_offsets]

    @functools.cached_property
    def occluder_segments(self) -> np.ndarray:
        """Occluder boundary segments (K, 4) for the visibility engine, simplified to 5 cm."""
        from .geometry.visibility import segments_from_geometry

        return segments_from_geometry(self.occluders.simplify(0.05))


def _lane_index(lane_id: str) -> int:
    return int(lane_id.rsplit("_", 1)[1])


def _first_inc(m: Movement) -> int:
    return m.lanes.index(next(lane for lane in m.lanes if lane.startswith(m.from_edge + "_")))


def read_meta(folder: str | Path) -> dict:
    """A network folder's ``meta.json`` as a dict (not checked further).

    Raises:
        InputError: one line naming the folder or file: no meta.json, a file that cannot be
            read, not valid JSON, or not a JSON object.
    """
    folder = Path(folder)
    meta_path = folder / "meta.json"
    if not meta_path.is_file():
        raise InputError(f"{folder}: not a network folder (no meta.json)")
    try:
        text = meta_path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{meta_path}: cannot be read ({exc})") from None
    try:
        meta = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"{meta_path}: not valid JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise InputError(f"{meta_path}: not a JSON object")
    return meta


@dataclass(frozen=True)
class NetworkRef:
    """A network folder and the name its scenarios are seeded with (meta.json ``name``)."""

    name: str
    path: Path


def _network_name(folder: Path) -> str:
    return str(read_meta(folder).get("name") or folder.name)


def find_networks(paths: Sequence[str | Path]) -> list[NetworkRef]:
    """Every network folder in ``paths``: a path is a network (has meta.json) or a folder of them.

    Raises:
        InputError: a path that does not exist, holds no network, or two networks of one name.
    """
    found: list[Path] = []
    for p in map(Path, paths):
        if not p.exists():
            raise InputError(f"not found: {p}")
        if (p / "meta.json").is_file():
            found.append(p)
            continue
        if not p.is_dir():
            raise InputError(f"{p}: not a network folder nor a folder of networks")
        inside = sorted(m.parent for m in p.rglob("meta.json")
                        if not any(part.startswith(".") for part in m.relative_to(p).parts))
        if not inside:
            raise InputError(f"{p}: no network folders (with meta.json) inside")
        found.extend(inside)
    refs: dict[str, NetworkRef] = {}
    for folder in found:
        if not (folder / "net.net.xml.gz").is_file():
            raise InputError(f"{folder}: network folder without net.net.xml.gz")
        name = _network_name(folder)
        ref = NetworkRef(name, folder.resolve())
        if name in refs and refs[name].path != ref.path:
            raise InputError(f"two networks are named {name!r}: {refs[name].path} and {folder}")
        refs[name] = ref
    return sorted(refs.values(), key=lambda r: r.name)


def _read_net(net_path: Path):
    import sumolib

    if not net_path.is_file():
        raise InputError(f"{net_path.parent}: not a network folder (no net.net.xml.gz)")
    try:
        return sumolib.net.readNet(str(net_path), withInternal=True)
    except Exception as exc:  # sumolib raises SAX, gzip, attribute errors alike
        raise InputError(f"{net_path}: not a readable SUMO network ({type(exc).__name__}: "
                         f"{str(exc).splitlines()[0] if str(exc) else 'no details'})") from None


def read_buildings(path: Path) -> list[Polygon]:
    """Building polygons from a polyconvert additional file (``<poly shape="x,y x,y ...">``);
    an InputError when the file is missing (a file without polygons is no buildings)."""
    if not path.is_file():
        raise InputError(f"{path}: buildings file not found (world.occluders = \"osm\" reads "
                         "the building footprints from it)")
    try:
        with gzip.open(path, "rb") if path.suffix == ".gz" else open(path, "rb") as fh:
            root = ET.parse(fh).getroot()
    except (OSError, ET.ParseError, EOFError) as exc:
        raise InputError(f"{path}: not a readable polygon file ({exc})") from None
    polys = []
    for el in root.iter("poly"):
        try:
            pts = [(float(a), float(b)) for a, b, *_ in
                   (p.split(",") for p in el.get("shape", "").split())]
        except ValueError:
            raise InputError(f"{path}: not a readable polygon file (poly "
                             f"{el.get('id', '?')!r} has a shape that is not x,y numbers)"
                             ) from None
        if pts and not np.isfinite(np.array(pts)).all():
            raise InputError(f"{path}: not a readable polygon file (poly "
                             f"{el.get('id', '?')!r} has a non-finite coordinate)")
        if len(pts) >= 3:
            poly = Polygon(pts)
            if not poly.is_valid:
                poly = poly.buffer(0)
            if not poly.is_empty and poly.area > 0.5:
                polys.append(poly)
    return polys


def _lane_polygon(path: CurvePath, width: float) -> Polygon:
    return LineString(path.points).buffer(width / 2.0, cap_style="flat", join_style="round")


def load_roadmap(folder: str | Path, world: WorldConfig | None = None) -> RoadMap:
    """Load a network folder; raise :class:`InputError` with a one-line reason when it is bad,
    its geometry included (:func:`geometry_violation`)."""
    world = world or WorldConfig()
    folder = Path(folder)
    if not folder.exists():
        raise InputError(f"network folder not found: {folder}")
    if not folder.is_dir():
        raise InputError(f"{folder}: not a network folder")
    meta = read_meta(folder)
    if "junction_id" not in meta:
        raise InputError(f"{folder / 'meta.json'}: missing 'junction_id'")
    rm = _build_roadmap(folder.resolve(), meta, world)
    violation = geometry_violation(rm)
    if violation is not None:
        raise InputError(f"{folder}: invalid geometry: {violation}")
    return rm


def roadmap_of_net(net_path: Path, junction_id: str) -> RoadMap:
    """The road map of one SUMO network file around one junction, unchecked and without
    occluders (``networks build`` checks what netconvert made before it keeps it)."""
    return _build_roadmap(Path(net_path).parent, {"junction_id": junction_id},
                          WorldConfig(occluders=Occluders.OSM), net_path=Path(net_path),
                          with_occluders=False)


@cache(maxsize=8)
def _cached(folder: str, occluders: str, buffer_m: float) -> RoadMap:
    return load_roadmap(folder, WorldConfig(occluders=Occluders(occluders), buffer_m=buffer_m))


def cached_roadmap(folder: str | Path, world: WorldConfig) -> RoadMap:
    """Like :func:`load_roadmap`, cached per process (sweeps run many scenarios per network)."""
    return _cached(str(Path(folder).resolve()), world.occluders.value, world.buffer_m)


def _build_roadmap(folder: Path, meta: dict, world: WorldConfig,
                   net_path: Path | None = None, with_occluders: bool = True) -> RoadMap:
    net_path = net_path or folder / "net.net.xml.gz"
    net = _read_net(net_path)
    if not net.getEdges():
        raise InputError(f"{net_path}: not a readable SUMO network (no edges)")
    jid = str(meta["junction_id"])
    try:
        node = net.getNode(jid)
    except KeyError:
        raise InputError(f"{folder}: junction {jid!r} from meta.json is not in the network"
                         ) from None
    if node is None:
        raise InputError(f"{folder}: junction {jid!r} from meta.json is not in the network")

    lanes: dict[str, Lane] = {}

    def lane_of(sl) -> Lane:
        lid = sl.getID()
        if lid not in lanes:
            lanes[lid] = Lane(lid, sl.getEdge().getID(), CurvePath(np.array(sl.getShape())),
                              float(sl.getWidth()), lid.startswith(":"), float(sl.getLength()))
        return lanes[lid]

    for edge in net.getEdges(withInternal=True):
        for sl in edge.getLanes():
            if sl.allows(PASSENGER):
                lane_of(sl)

    incoming = sorted(e.getID() for e in node.getIncoming()
                      if not e.getID().startswith(":")
                      and any(lane.allows(PASSENGER) for lane in e.getLanes()))
    movements: dict[str, Movement] = {}
    for eid in incoming:
        edge = net.getEdge(eid)
        for _, conns in sorted(edge.getOutgoing().items(), key=lambda kv: kv[0].getID()):
            for c in conns:
                if c.getDirection() not in DIRECTIONS:
                    continue  # turnarounds and unknown directions are not movements
                fl, tl = c.getFromLane(), c.getToLane()
                if not (fl.allows(PASSENGER) and tl.allows(PASSENGER)):
                    continue
                m = _make_movement(net, lane_of, c)
                if m is not None:
                    movements[m.movement_id] = m
    if not movements:
        raise InputError(f"{folder}: junction {jid!r} has no passenger movements")

    xmin, ymin, xmax, ymax = net.getBBoxXY()[0] + net.getBBoxXY()[1]
    junction_shape = Polygon(node.getShape()) if len(node.getShape()) >= 3 else Polygon()
    nodes = [Polygon(n.getShape()).buffer(0) for n in net.getNodes() if len(n.getShape()) >= 3]
    surface = unary_union([_lane_polygon(lane.path, lane.width_m) for lane in lanes.values()]
                          + nodes)
    bounds = box(xmin, ymin, xmax, ymax)
    if not with_occluders:
        occluders = unary_union([])  # none: only the lanes are checked
    elif world.occluders is Occluders.BUFFER:
        occluders = bounds.difference(surface.buffer(world.buffer_m))
    else:
        occluders = unary_union(read_buildings(folder / "buildings.poly.xml.gz"))
    return RoadMap(name=str(meta.get("name") or folder.name), folder=folder, junction_id=jid,
                   junction_shape=junction_shape, lanes=lanes, movements=movements,
                   incoming_edges=tuple(incoming), bbox=(xmin, ymin, xmax, ymax), surface=surface,
                   occluders=occluders, meta=meta, junction_areas=unary_union(nodes))


def _unique(items: list):
    return items[0] if len(items) == 1 else None


def _make_movement(net, lane_of, conn) -> Movement | None:
    fl, tl = conn.getFromLane(), conn.getToLane()
    # the internal lanes of the connection (one or more: left turns may have an internal stop)
    via: list = []
    vid = conn.getViaLaneID()
    while vid:
        vl = net.getLane(vid)
        via.append(vl)
        nxt = [c for c in vl.getOutgoing() if c.getToLane().getID() == tl.getID()]
        vid = nxt[0].getViaLaneID() if nxt else ""
    # the upstream arm: follow unique normal predecessors (each one the only way in)
    upstream: list = []
    cur, total = fl, 0.0
    while total < _MAX_CHAIN_M:
        preds = [p for p in cur.getIncoming()
                 if p.allows(PASSENGER) and not p.getID().startswith(":")]
        pred = _unique(preds)
        if pred is None or pred in upstream or pred.getEdge() == fl.getEdge():
            break
        if pred.getEdge().getToNode() == fl.getEdge().getToNode():
            break
        upstream.insert(0, pred)
        total += pred.getLength()
        cur = pred
    # the downstream arm: follow unique normal successors
    downstream: list = []
    cur, total = tl, 0.0
    while total < _MAX_CHAIN_M:
        succ = _unique([c.getToLane() for c in cur.getOutgoing()
                        if c.getToLane().allows(PASSENGER) and c.getDirection() != "t"])
        if succ is None or succ in downstream or succ == tl:
            break
        if succ.getEdge().getFromNode() == tl.getEdge().getFromNode():
            break
        downstream.append(succ)
        total += succ.getLength()
        cur = succ
    chain: list = []
    for sl in upstream:
        chain.append(sl)
        chain.extend(_internal_between(net, sl, chain_next(upstream, fl, sl)))
    chain.append(fl)
    chain.extend(via)
    chain.append(tl)
    prev = tl
    for sl in downstream:
        chain.extend(_internal_between(net, prev, sl))
        chain.append(sl)
        prev = sl
    pts: list[np.ndarray] = []
    offsets: dict[str, float] = {}
    s = 0.0
    for sl in chain:
        lane = lane_of(sl)
        offsets[lane.lane_id] = s
        p = lane.path.points
        if pts and np.hypot(*(pts[-1][-1] - p[0])) < 1e-6:
            p = p[1:]
        elif pts:  # gap between consecutive lane shapes: bridge it, and count the bridge
            s += float(np.hypot(*(pts[-1][-1] - p[0])))
            offsets[lane.lane_id] = s
        if len(p):
            pts.append(p)
        s += lane.path.length
    path = CurvePath(np.concatenate(pts))
    edges = tuple(dict.fromkeys(sl.getEdge().getID() for sl in chain
                                if not sl.getID().startswith(":")))
    stop_s = offsets[fl.getID()] + lane_of(fl).path.length
    sumo_offsets: dict[str, float] = {}
    d = 0.0
    for sl in chain:
        sumo_offsets[sl.getID()] = d
        d += lane_of(sl).sumo_length_m
    return Movement(movement_id=f"{fl.getID()}>{tl.getID()}", from_edge=fl.getEdge().getID(),
                    to_edge=tl.getEdge().getID(), direction=DIRECTIONS[conn.getDirection()],
                    lanes=tuple(offsets), lane_offsets=offsets,
                    lane_scales={lid: lanes_scale(lane_of, sl) for lid, sl in
                                 ((s_.getID(), s_) for s_ in chain)}, edges=edges, path=path,
                    stop_s=stop_s, exit_s=offsets[tl.getID()], sumo_offsets=sumo_offsets)


def lanes_scale(lane_of, sl) -> float:
    return lane_of(sl).scale


def chain_next(upstream: list, fl, sl):
    i = upstream.index(sl)
    return upstream[i + 1] if i + 1 < len(upstream) else fl


def _internal_between(net, a, b) -> list:
    """The internal lanes SUMO uses from normal lane a to normal lane b (empty when direct)."""
    out = []
    conn = a.getConnection(b) if hasattr(a, "getConnection") else None
    vid = conn.getViaLaneID() if conn is not None else ""
    while vid:
        vl = net.getLane(vid)
        out.append(vl)
        nxt = [c for c in vl.getOutgoing() if c.getToLane().getID() == b.getID()]
        vid = nxt[0].getViaLaneID() if nxt else ""
    return out


# --- valid geometry (SPEC §2) ---------------------------------------------------------------------


def geometry_violation(rm: RoadMap) -> str | None:
    """The first way in which a road map breaks SPEC §2's valid geometry, as a one-line reason
    (None: it holds): lane widths of traffic lanes, arms that leave the junction, lanes of
    different edges apart outside the junctions, a stop line before every conflict."""
    for check in (_lane_width_violation, _arm_violation, _lane_overlap_violation,
                  _stop_line_violation):
        try:
            violation = check(rm)
        except shapely.errors.GEOSException as exc:  # shapes GEOS cannot work with
            return f"its shapes cannot be checked ({exc})"
        if violation is not None:
            return violation
    return None


def _lane_width_violation(rm: RoadMap) -> str | None:
    """A lane narrower or wider than a traffic lane can be."""
    for lane_id in sorted(rm.lanes):
        width_m = rm.lanes[lane_id].width_m
        if not LANE_WIDTH_MIN_M <= width_m <= LANE_WIDTH_MAX_M:
            return (f"lane {lane_id} is {width_m:g} m wide (a traffic lane is "
                    f"{LANE_WIDTH_MIN_M:g} to {LANE_WIDTH_MAX_M:g} m)")
    return None


def _arm_lanes(rm: RoadMap) -> list[tuple[Lane, bool]]:
    """The arms' lanes at the centre junction that movements use, in id order: (lane, True)
    for an incoming lane, (lane, False) for an outgoing one."""
    incoming: dict[str, bool] = {}
    for m in rm.movements.values():
        for lane_id in m.lanes:
            edge_id = rm.lanes[lane_id].edge_id
            if edge_id in (m.from_edge, m.to_edge):
                incoming[lane_id] = edge_id == m.from_edge
    return [(rm.lanes[lane_id], incoming[lane_id]) for lane_id in sorted(incoming)]


def _arm_violation(rm: RoadMap) -> str | None:
    """A junction without a proper outline, or an arm that does not really leave it: an
    incoming lane that does not end at the outline (its stop line) or an outgoing one that does
    not begin there, a lane that runs inside the junction, or one whose far end is not well away
    from it."""
    junction = rm.junction_shape
    if junction.is_empty or not junction.area > 0:
        return f"junction {rm.junction_id} has no outline"
    if not junction.is_valid:  # netconvert's outline of odd geometry may cross itself
        where = re.sub(r"-?\d+(\.\d+)?", lambda x: f"{float(x.group()):.2f}",
                       shapely.is_valid_reason(junction))
        return f"the outline of junction {rm.junction_id} is not a simple polygon ({where})"
    for lane, incoming in _arm_lanes(rm):
        kind = "incoming" if incoming else "outgoing"
        points = lane.path.points
        near, far = (points[-1], points[0]) if incoming else (points[0], points[-1])
        gap_m = junction.distance(Point(near))
        if gap_m > JUNCTION_TOUCH_M:
            return (f"{kind} lane {lane.lane_id} {'ends' if incoming else 'begins'} {gap_m:.2f} m "
                    f"away from junction {rm.junction_id} (its stop line must be on the outline)")
        inside_m = LineString(points).intersection(junction).length
        if inside_m > JUNCTION_TOUCH_M:
            return (f"{kind} lane {lane.lane_id} runs {inside_m:.2f} m inside junction "
                    f"{rm.junction_id}")
        reach_m = junction.distance(Point(far))
        if reach_m < ARM_REACH_MIN * lane.path.length:
            return (f"{kind} lane {lane.lane_id} does not lead away from junction "
                    f"{rm.junction_id}: its far end is {reach_m:.2f} m from it after "
                    f"{lane.path.length:.2f} m of lane")
    return None


def _joined(a: Lane, b: Lane) -> bool:
    """Whether one lane continues the other (they meet end to start, at a node without area)."""
    return bool(np.hypot(*(a.path.points[-1] - b.path.points[0])) < 0.1
                or np.hypot(*(b.path.points[-1] - a.path.points[0])) < 0.1)


def _lane_overlap_violation(rm: RoadMap) -> str | None:
    """The closest two lanes of different edges whose centre lines come nearer than a vehicle
    width outside the junctions: vehicles on them would touch, an ego there would start inside a
    conflict zone (two one-way OSM ways drawn close together make such lanes)."""
    lanes = sorted((lane for lane in rm.lanes.values() if not lane.internal),
                   key=lambda lane: lane.lane_id)
    lines = [LineString(lane.path.points).difference(rm.junction_areas) for lane in lanes]
    pairs = shapely.STRtree(lines).query(lines, predicate="dwithin", distance=VEHICLE_WIDTH_M)
    close = []
    for i, j in zip(*pairs, strict=True):
        a, b = lanes[i], lanes[j]
        if i < j and a.edge_id != b.edge_id and not _joined(a, b):
            gap_m = float(lines[i].distance(lines[j]))
            if gap_m < VEHICLE_WIDTH_M:
                close.append((gap_m, a.lane_id, b.lane_id))
    if not close:
        return None
    gap_m, a_id, b_id = min(close)
    return (f"lanes {a_id} and {b_id} of different edges are {gap_m:.2f} m apart outside the "
            f"junction, centre to centre (vehicles {VEHICLE_WIDTH_M:g} m wide on them would "
            f"touch)")


def _stop_line_violation(rm: RoadMap) -> str | None:
    """A movement whose approach (its path up to the stop line) comes nearer than a vehicle
    width to a movement of another approach: a vehicle waiting at that stop line would already
    stand in the other's way, so the stop line is not before every conflict."""
    ids = sorted(rm.movements)
    paths = [LineString(rm.movements[mid].path.points) for mid in ids]
    approaches = [substring(path, 0.0, rm.movements[mid].stop_s) for path, mid in zip(
        paths, ids, strict=True)]
    pairs = shapely.STRtree(paths).query(approaches, predicate="dwithin",
                                         distance=VEHICLE_WIDTH_M)
    for i, j in sorted(zip(*pairs, strict=True)):
        m, other = rm.movements[ids[i]], rm.movements[ids[j]]
        gap_m = float(approaches[i].distance(paths[j]))
        if m.from_edge == other.from_edge or gap_m >= VEHICLE_WIDTH_M:
            continue
        where = nearest_points(approaches[i], paths[j])[0]
        before_m = m.stop_s - float(approaches[i].project(where))
        return (f"movement {m.movement_id} has no stop line before its conflict with movement "
                f"{other.movement_id}: that one passes {gap_m:.2f} m from its path "
                f"{before_m:.2f} m before the stop line (less than a vehicle width, "
                f"{VEHICLE_WIDTH_M:g} m)")
    return None
