"""Cut one intersection out of the city-wide plain network and inspect the network netconvert
builds from it.

Each arm becomes one edge per direction: the edge that touches the junction keeps its id, lanes,
type and priority, and its shape becomes the road line from the junction outward, cut at the
arm length or at the next junction, whichever is nearer. The junction keeps its connections from
the city-wide network (so turn restrictions and lane use stay as netconvert first built them).
"""

from __future__ import annotations

import copy
import gzip
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

from shapely.geometry import LineString

from .junctions import Arm
from .plain import (
    PlainNet,
    cut_polyline,
    format_shape,
    parse_shape,
    write_plain,
)

# Junction types that stand for signals or rail; the crop turns them into priority junctions.
_SIGNAL_TYPES = ("traffic_light", "rail_signal", "rail_crossing")
_NODE_TLS_ATTRS = ("tl", "tlType", "tlLayout", "controlledInner")


@dataclass
class CropArm:
    """An arm of the cropped network: its edge ids, the node where it ends, and whether the arm
    length cut its incoming edge (the road goes on beyond the crop)."""

    incoming_edge: str | None
    outgoing_edge: str | None
    bearing_deg: float
    end_nodes: list[str] = field(default_factory=list)
    ends_at_junction: bool = False
    incoming_cut: bool = False


def _edge_copy(net: PlainNet, edge_id: str, from_node: str, to_node: str, shape) -> ET.Element:
    el = copy.deepcopy(net.edges[edge_id].elem)
    el.set("from", from_node)
    el.set("to", to_node)
    el.set("shape", format_shape(shape))
    el.attrib.pop("length", None)
    for lane in el.findall("lane"):
        for key in ("shape", "customShape", "length"):
            lane.attrib.pop(key, None)
    return el


def make_crop(
    net: PlainNet, junction: str, arms: list[Arm], arm_length_m: float, prefix: Path
) -> tuple[list[CropArm], dict[str, Path]]:
    """Write the plain-XML files of one cropped intersection; returns its arms and the files."""
    center = copy.deepcopy(net.nodes[junction])
    if center.get("type", "").startswith(_SIGNAL_TYPES):
        center.set("type", "priority")
    for key in _NODE_TLS_ATTRS:
        center.attrib.pop(key, None)
    nodes = [center]
    edges: list[ET.Element] = []
    used_ids = {junction}
    crop_arms: list[CropArm] = []

    def end_node(original: str | None, reached: bool, point, k: int, tag: str) -> str:
        if reached and original and original not in used_ids:
            node_id = original
        else:
            node_id = f"{junction}_arm{k}{tag}"
        used_ids.add(node_id)
        nodes.append(
            ET.Element("node", {"id": node_id, "x": f"{point[0]:.2f}", "y": f"{point[1]:.2f}"})
        )
        return node_id

    for k, arm in enumerate(arms):
        seed = arm.seed
        ca = CropArm(seed.incoming, seed.outgoing, seed.bearing_deg)
        if arm.two_way:
            line = cut_polyline(arm.polyline_out, arm_length_m)
            reached = (
                arm.end_node_out is not None
                and len(line) == len(arm.polyline_out)
                and (line[-1] == arm.polyline_out[-1])
            )
            nid = end_node(arm.end_node_out, reached, line[-1], k, "")
            ca.end_nodes.append(nid)
            ca.ends_at_junction = reached and len(net.neighbours(arm.end_node_out)) >= 3
            ca.incoming_cut = not reached
            edges.append(_edge_copy(net, seed.outgoing, junction, nid, line))
            edges.append(_edge_copy(net, seed.incoming, nid, junction, list(reversed(line))))
        else:
            for edge_id, poly, end, tag, outgoing in (
                (seed.outgoing, arm.polyline_out, arm.end_node_out, "o", True),
                (seed.incoming, arm.polyline_in, arm.end_node_in, "i", False),
            ):
                if edge_id is None:
                    continue
                line = cut_polyline(poly, arm_length_m)
                reached = end is not None and line[-1] == poly[-1]
                nid = end_node(end, reached, line[-1], k, tag)
                ca.end_nodes.append(nid)
                ca.ends_at_junction = ca.ends_at_junction or (
                    reached and len(net.neighbours(end)) >= 3
                )
                if outgoing:
                    edges.append(_edge_copy(net, edge_id, junction, nid, line))
                else:
                    ca.incoming_cut = not reached
                    edges.append(_edge_copy(net, edge_id, nid, junction, list(reversed(line))))
        crop_arms.append(ca)
    inc = {a.incoming_edge for a in crop_arms if a.incoming_edge}
    out = {a.outgoing_edge for a in crop_arms if a.outgoing_edge}
    connections = [
        copy.deepcopy(c) for c in net.connections if c.get("from") in inc and c.get("to") in out
    ]
    files = write_plain(prefix, net.location, nodes, edges, connections, net.types)
    return crop_arms, files


@dataclass
class NetInfo:
    """What the loader will see in a built network: the center junction and its movements."""

    junction_type: str
    incoming: set[str]
    outgoing: set[str]
    internal_lanes: int
    tls_count: int
    lane_length_m: dict[str, float]
    movements: list[tuple[str, str, LineString, str]]  # (from edge, to lane, path, dir)
    junction_xy: tuple[float, float]

    def conflicting_pairs(self) -> list[tuple[int, int]]:
        """Pairs of movements from different approaches that cross or merge into one lane."""
        pairs = []
        for a in range(len(self.movements)):
            for b in range(a + 1, len(self.movements)):
                fa, la, pa, _ = self.movements[a]
                fb, lb, pb, _ = self.movements[b]
                if fa == fb:
                    continue
                if la == lb or pa.intersects(pb):
                    pairs.append((a, b))
        return pairs


def read_net_info(net_file: Path, junction: str) -> NetInfo:
    """Parse a built .net.xml(.gz) for the facts the project relies on."""
    opener = gzip.open if str(net_file).endswith(".gz") else open
    with opener(net_file, "rb") as fh:
        root = ET.parse(fh).getroot()
    lanes: dict[str, list] = {}
    lane_len: dict[str, float] = {}
    incoming: set[str] = set()
    outgoing: set[str] = set()
    internal = 0
    for edge in root.iter("edge"):
        func = edge.get("function", "")
        for lane in edge.findall("lane"):
            lanes[lane.get("id")] = parse_shape(lane.get("shape"))
            lane_len[lane.get("id")] = float(lane.get("length"))
        if func == "internal":
            if edge.get("id").startswith(f":{junction}_"):
                internal += len(edge.findall("lane"))
            continue
        if func:
            continue
        if edge.get("to") == junction:
            incoming.add(edge.get("id"))
        if edge.get("from") == junction:
            outgoing.add(edge.get("id"))
    jtype, jxy = "", (0.0, 0.0)
    for j in root.iter("junction"):
        if j.get("id") == junction:
            jtype = j.get("type")
            jxy = (float(j.get("x")), float(j.get("y")))
    conns: dict[tuple[str, int], list[ET.Element]] = {}
    for c in root.iter("connection"):
        conns.setdefault((c.get("from"), int(c.get("fromLane"))), []).append(c)
    movements = []
    for c in root.iter("connection"):
        if c.get("from") not in incoming or not c.get("via"):
            continue
        path = []
        via = c.get("via")
        seen = set()
        while via and via not in seen:
            seen.add(via)
            path += lanes.get(via, [])
            edge_id, _, idx = via.rpartition("_")
            nxt = conns.get((edge_id, int(idx)), [])
            via = nxt[0].get("via") if nxt else None
        if len(path) < 2:
            continue
        to_lane = f"{c.get('to')}_{c.get('toLane')}"
        movements.append((c.get("from"), to_lane, LineString(path), c.get("dir", "")))
    return NetInfo(
        junction_type=jtype,
        incoming=incoming,
        outgoing=outgoing,
        internal_lanes=internal,
        tls_count=len(root.findall("tlLogic")),
        lane_length_m=lane_len,
        movements=movements,
        junction_xy=jxy,
    )


def edge_length_m(info: NetInfo, edge_id: str) -> float:
    """Length of an edge's first lane in the built network."""
    return info.lane_length_m[f"{edge_id}_0"]
