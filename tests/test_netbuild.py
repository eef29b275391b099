"""OSM -> per-intersection networks: junction choice, crop, buildings, meta, bad input, rebuilds."""

from __future__ import annotations

import bz2
import gzip
import hashlib
import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from rebuilt_files import assert_rebuilt

from sumo_bireach.errors import InputError
from sumo_bireach.netbuild import build_networks
from sumo_bireach.netbuild.build import ATTRIBUTION, deterministic_xml, write_gzip
from sumo_bireach.netbuild.junctions import find_arm_seeds, osm_node_ids, walk_arm
from sumo_bireach.netbuild.osm_input import city_from_filename
from sumo_bireach.netbuild.plain import (
    PlainEdge,
    PlainNet,
    compass_bearing_deg,
    cut_polyline,
    parse_shape,
    polyline_length,
)

REPO_ROOT = Path(__file__).resolve().parent.parent
# On a UTM zone's central meridian (zone 14: -99 deg) grid north is true north, so metres east
# and north of the junction in the network equal the offsets we put into the OSM file.
LAT0, LON0 = 30.0, -99.0
EARTH_R = 6_371_008.8


def lonlat(x_m: float, y_m: float) -> tuple[float, float]:
    lat = LAT0 + math.degrees(y_m / EARTH_R)
    lon = LON0 + math.degrees(x_m / (EARTH_R * math.cos(math.radians(LAT0))))
    return lon, lat


class Osm:
    """A tiny OSM file written by hand: nodes in metres around (LON0, LAT0)."""

    def __init__(self, bounds_m: tuple[float, float, float, float] | None = (-500, -500, 500,
                                                                            500)) -> None:
        self.nodes: dict[int, tuple[float, float]] = {}
        self.ways: list[tuple[int, list[int], dict[str, str]]] = []
        # the <bounds> an OSM export carries (metres around the origin); None: no <bounds>
        self.bounds_m = bounds_m

    def node(self, nid: int, x: float, y: float) -> int:
        self.nodes[nid] = (x, y)
        return nid

    def way(self, wid: int, refs: list[int], **tags: str) -> None:
        self.ways.append((wid, refs, tags))

    def building(self, wid: int, first_node: int, cx: float, cy: float, half: float) -> None:
        corners = [(-half, -half), (half, -half), (half, half), (-half, half)]
        refs = [self.node(first_node + k, cx + dx, cy + dy) for k, (dx, dy) in enumerate(corners)]
        self.way(wid, refs + [refs[0]], building="yes")

    def xml(self) -> str:
        out = ['<?xml version="1.0" encoding="UTF-8"?>', '<osm version="0.6">']
        if self.bounds_m is not None:
            lo, hi = lonlat(*self.bounds_m[:2]), lonlat(*self.bounds_m[2:])
            out.append(f'<bounds minlat="{lo[1]:.8f}" minlon="{lo[0]:.8f}" '
                       f'maxlat="{hi[1]:.8f}" maxlon="{hi[0]:.8f}"/>')
        for nid, (x, y) in sorted(self.nodes.items()):
            lon, lat = lonlat(x, y)
            out.append(f'<node id="{nid}" version="1" lat="{lat:.8f}" lon="{lon:.8f}"/>')
        for wid, refs, tags in self.ways:
            nds = "".join(f'<nd ref="{r}"/>' for r in refs)
            tg = "".join(f'<tag k="{k}" v="{v}"/>' for k, v in sorted(tags.items()))
            out.append(f'<way id="{wid}" version="1">{nds}{tg}</way>')
        out.append("</osm>")
        return "\n".join(out) + "\n"

    def write(self, path: Path) -> Path:
        data = self.xml().encode()
        if path.name.endswith(".gz"):
            path.write_bytes(gzip.compress(data, mtime=0))
        elif path.name.endswith(".bz2"):
            path.write_bytes(bz2.compress(data))
        elif path.name.endswith(".pbf"):
            import osmium

            xml = path.with_name(path.name + ".tmp.osm")
            xml.write_bytes(data)
            header = osmium.io.Header()
            if self.bounds_m is not None:  # the pbf header's box is its <bounds>
                (lon0, lat0), (lon1, lat1) = lonlat(*self.bounds_m[:2]), lonlat(*self.bounds_m[2:])
                header.add_box(osmium.osm.Box(osmium.osm.Location(lon0, lat0),
                                              osmium.osm.Location(lon1, lat1)))
            with osmium.SimpleWriter(str(path), header=header) as writer:
                for obj in osmium.FileProcessor(str(xml)):
                    writer.add(obj)
            xml.unlink()
        else:
            path.write_bytes(data)
        return path


def plus_crossing(osm: Osm, base: int = 0, x0: float = 0.0, arm: float = 150.0) -> None:
    """Two two-way residential roads crossing at node base+1; a 20 m building in each corner.

    The north arm is two OSM ways meeting 50 m from the junction (a node that only splits the
    road), so the crop has to walk through it.
    """
    c = osm.node(base + 1, x0, 0)
    w = osm.node(base + 2, x0 - arm, 0)
    e = osm.node(base + 3, x0 + arm, 0)
    s = osm.node(base + 4, x0, -arm)
    n_mid = osm.node(base + 5, x0, 50)
    n = osm.node(base + 6, x0, arm)
    osm.way(base + 10, [w, c, e], highway="residential", name="East Street")
    osm.way(base + 11, [s, c, n_mid], highway="residential", name="North Street")
    osm.way(base + 12, [n_mid, n], highway="residential", name="North Street")
    for k, (dx, dy) in enumerate([(40, 40), (-40, 40), (-40, -40), (40, -40)]):
        osm.building(base + 100 + k, base + 1000 + 10 * k, x0 + dx, dy, 10)


def read_xml_gz(path: Path) -> ET.Element:
    with gzip.open(path, "rb") as fh:
        return ET.parse(fh).getroot()


def build(files, out: Path, **kw):
    return build_networks([str(f) for f in files], out, log=lambda _m: None, **kw)


def junction_xy(net: ET.Element, jid: str) -> tuple[float, float]:
    (j,) = [j for j in net.iter("junction") if j.get("id") == jid]
    return float(j.get("x")), float(j.get("y"))


def edge_lengths(net: ET.Element) -> dict[str, float]:
    return {
        e.get("id"): float(e.find("lane").get("length"))
        for e in net.iter("edge")
        if not e.get("function")
    }


# ----------------------------------------------------------------------------- unit


@pytest.mark.unit
def test_city_from_filename():
    assert city_from_filename("austin-downtown-south.osm.gz") == "austin"
    assert city_from_filename("Helsinki.osm.pbf") == "helsinki"
    assert city_from_filename("some/dir/plus_crossing.osm.bz2") == "plus"


@pytest.mark.unit
def test_polyline_cut_and_bearing():
    line = [(0.0, 0.0), (0.0, 60.0), (80.0, 60.0)]
    cut = cut_polyline(line, 100.0)
    assert polyline_length(cut) == pytest.approx(100.0)
    assert cut[-1] == pytest.approx((40.0, 60.0))
    assert cut_polyline(line, 500.0) == line
    assert compass_bearing_deg((0, 0), (0, 1)) == pytest.approx(0.0)
    assert compass_bearing_deg((0, 0), (1, 0)) == pytest.approx(90.0)
    assert compass_bearing_deg((0, 0), (-1, 0)) == pytest.approx(270.0)
    assert parse_shape("1.5,2 3,4.25,7") == [(1.5, 2.0), (3.0, 4.25)]


@pytest.mark.unit
def test_osm_node_ids_of_joined_junctions():
    assert osm_node_ids("12345") == [12345]
    assert osm_node_ids("cluster_11_22") == [11, 22]
    assert osm_node_ids("cluster_11_22_#3more") == [11, 22]


@pytest.mark.unit
def test_header_comment_stripped_and_gzip_deterministic(tmp_path):
    xml = b'<?xml version="1.0"?>\n\n<!-- generated on 2024 by netconvert\n<cfg/>\n-->\n\n<net/>\n'
    assert deterministic_xml(xml) == b'<?xml version="1.0"?>\n\n<net/>\n'
    write_gzip(tmp_path / "a.gz", b"data")
    write_gzip(tmp_path / "b.gz", b"data")
    raw = (tmp_path / "a.gz").read_bytes()
    assert raw == (tmp_path / "b.gz").read_bytes()
    assert raw[4:8] == b"\0\0\0\0"  # mtime 0
    assert raw[3] & 0x08 == 0  # no file name stored


def _plain_net(nodes: dict[str, tuple[float, float]], edges: list[tuple]) -> PlainNet:
    """A hand-made plain network: edges as (id, from, to, name); straight shapes."""
    net = PlainNet(ET.Element("location"), {}, {}, [], None)
    for nid, (x, y) in nodes.items():
        net.nodes[nid] = ET.Element("node", {"id": nid, "x": str(x), "y": str(y)})
    for eid, fr, to, name in edges:
        elem = ET.Element("edge", {"id": eid, "from": fr, "to": to, "name": name})
        net.edges[eid] = PlainEdge(eid, fr, to, [nodes[fr], nodes[to]], elem)
        net.out_edges.setdefault(fr, []).append(eid)
        net.in_edges.setdefault(to, []).append(eid)
    return net


@pytest.mark.unit
def test_arms_of_a_joined_junction_with_a_divided_road():
    # J: a divided road to the west (two carriageways 8 m apart, same name), two-way roads to
    # the north and south, and a one-way road leaving to the east.
    nodes = {
        "J": (0, 0),
        "wi": (-100, 4),
        "wo": (-100, -4),
        "n": (0, 100),
        "s": (0, -100),
        "e": (100, 0),
    }
    edges = [
        ("in_w", "wi", "J", "Main"),
        ("out_w", "J", "wo", "Main"),
        ("in_n", "n", "J", "North"),
        ("out_n", "J", "n", "North"),
        ("in_s", "s", "J", "North"),
        ("out_s", "J", "s", "North"),
        ("out_e", "J", "e", "East"),
    ]
    seeds = find_arm_seeds(_plain_net(nodes, edges), "J")
    assert [(a.incoming, a.outgoing) for a in seeds] == [
        ("in_n", "out_n"),
        (None, "out_e"),
        ("in_s", "out_s"),
        ("in_w", "out_w"),
    ]
    assert [round(a.bearing_deg) for a in seeds] == [0, 90, 180, 270]
    # different names: two one-way arms, not one divided road
    edges[1] = ("out_w", "J", "wo", "Other")
    assert len(find_arm_seeds(_plain_net(nodes, edges), "J")) == 5


@pytest.mark.unit
def test_arm_walks_through_road_splits_and_stops_at_junction_or_length():
    # J -> a (40 m, only splits the road) -> b (junction: a side road) -> c
    nodes = {
        "J": (0, 0),
        "a": (40, 0),
        "b": (70, 0),
        "c": (200, 0),
        "side": (70, 50),
        "x": (-100, 0),
        "y": (0, 100),
        "z": (0, -100),
    }
    edges = [
        ("Ja", "J", "a", ""),
        ("aJ", "a", "J", ""),
        ("ab", "a", "b", ""),
        ("ba", "b", "a", ""),
        ("bc", "b", "c", ""),
        ("cb", "c", "b", ""),
        ("bs", "b", "side", ""),
        ("sb", "side", "b", ""),
    ]
    for far in ("x", "y", "z"):
        edges += [(f"J{far}", "J", far, ""), (f"{far}J", far, "J", "")]
    net = _plain_net(nodes, edges)
    east = [s for s in find_arm_seeds(net, "J") if s.outgoing == "Ja"][0]
    arm = walk_arm(net, "J", east, 100.0)
    assert arm.two_way and arm.outgoing_chain == ["Ja", "ab"] and arm.incoming_chain == ["aJ", "ba"]
    assert arm.end_node_out == "b" and arm.length_m == pytest.approx(70.0)
    short = walk_arm(net, "J", east, 50.0)  # long enough before reaching b
    assert short.end_node_out is None and short.length_m >= 50.0


# ----------------------------------------------------------------------------- sumo


@pytest.fixture(scope="module")
def plus_build(tmp_path_factory):
    d = tmp_path_factory.mktemp("plus")
    osm = Osm()
    plus_crossing(osm)
    osm.building(900, 9000, 400, 400, 10)  # far outside the crop: must not be kept
    osm.building(901, 9010, 140, 140, 5)  # just beyond the crop's box + margin: dropped too
    src = osm.write(d / "plus-crossing.osm")
    out = d / "networks"
    summary = build([src], out)
    return src, out, summary


@pytest.mark.sumo
def test_plus_crossing_builds_one_network_with_meta(plus_build):
    src, out, summary = plus_build
    assert summary.built == ["plus-1"]
    assert [p.name for p in out.iterdir()] == ["plus-1"]
    folder = out / "plus-1"
    assert sorted(p.name for p in folder.iterdir()) == [
        "buildings.poly.xml.gz",
        "meta.json",
        "net.net.xml.gz",
    ]
    meta = json.loads((folder / "meta.json").read_text())
    assert meta["name"] == "plus-1"
    assert meta["city"] == "plus"
    assert meta["junction_id"] == "1"
    assert meta["osm_node_id"] == 1
    assert meta["arm_count"] == 4 and len(meta["arms"]) == 4
    assert meta["lat"] == pytest.approx(LAT0, abs=1e-6)
    assert meta["lon"] == pytest.approx(LON0, abs=1e-6)
    assert meta["source"]["files"] == ["plus-crossing.osm"]
    assert meta["source"]["sha256"] == {
        "plus-crossing.osm": hashlib.sha256(src.read_bytes()).hexdigest()
    }
    assert meta["attribution"] == ATTRIBUTION
    assert meta["occluders"] == "buffer"
    assert meta["sumo_version"].count(".") == 2
    assert "/" not in meta["built_with"]
    bearings = sorted(a["bearing_deg"] for a in meta["arms"])
    assert bearings == pytest.approx([0, 90, 180, 270], abs=1.0)
    assert all(a["incoming_edge"] and a["outgoing_edge"] for a in meta["arms"])
    text = (folder / "meta.json").read_text()
    assert text.endswith("}\n") and json.dumps(meta, sort_keys=True, indent=2) + "\n" == text


@pytest.mark.sumo
def test_plus_network_center_arms_internal_lanes(plus_build):
    _, out, _ = plus_build
    meta = json.loads((out / "plus-1" / "meta.json").read_text())
    net = read_xml_gz(out / "plus-1" / "net.net.xml.gz")
    assert net.find("tlLogic") is None
    (center,) = [j for j in net.iter("junction") if j.get("id") == meta["junction_id"]]
    assert center.get("type") in ("priority", "right_before_left")
    normal = [e for e in net.iter("edge") if not e.get("function")]
    # exactly one edge per arm and direction, every one touching the center
    assert len(normal) == 8
    arm_edges = {a["incoming_edge"] for a in meta["arms"]} | {
        a["outgoing_edge"] for a in meta["arms"]
    }
    assert {e.get("id") for e in normal} == arm_edges
    for e in normal:
        assert meta["junction_id"] in (e.get("from"), e.get("to"))
    internal = [e for e in net.iter("edge") if e.get("function") == "internal"]
    assert internal and all(e.get("id").startswith(f":{meta['junction_id']}_") for e in internal)
    vias = [c.get("via") for c in net.iter("connection") if c.get("from") in arm_edges]
    assert len(vias) == 12 and all(vias)  # 4 approaches x (left, straight, right), no U-turns
    # the north arm (two OSM ways) is still one edge per direction, cut at 100 m
    lengths = edge_lengths(net)
    for arm in meta["arms"]:
        assert lengths[arm["incoming_edge"]] <= 100.0 + 0.5
        assert lengths[arm["incoming_edge"]] > 85.0
        assert arm["length_m"] == pytest.approx(lengths[arm["incoming_edge"]], abs=0.01)


@pytest.mark.sumo
def test_buildings_where_osm_put_them(plus_build):
    _, out, _ = plus_build
    net = read_xml_gz(out / "plus-1" / "net.net.xml.gz")
    cx, cy = junction_xy(net, "1")
    polys = list(read_xml_gz(out / "plus-1" / "buildings.poly.xml.gz").iter("poly"))
    assert len(polys) == 4  # the far building is dropped
    found = set()
    for p in polys:
        pts = parse_shape(p.get("shape"))[:-1]
        mx = sum(x for x, _ in pts) / len(pts) - cx
        my = sum(y for _, y in pts) / len(pts) - cy
        quadrant = (mx > 0, my > 0)
        assert quadrant not in found
        found.add(quadrant)
        assert abs(mx) == pytest.approx(40.0, abs=1.0)
        assert abs(my) == pytest.approx(40.0, abs=1.0)
        assert p.get("type") == "building"
    assert len(found) == 4


@pytest.mark.sumo
@pytest.mark.parametrize("suffix", [".osm.gz", ".osm.bz2", ".osm.pbf"])
def test_compressed_and_pbf_inputs(tmp_path, suffix):
    osm = Osm()
    plus_crossing(osm)
    src = osm.write(tmp_path / f"plus{suffix}")
    summary = build([src], tmp_path / "out")
    assert summary.built == ["plus-1"]
    assert (tmp_path / "out" / "plus-1" / "net.net.xml.gz").is_file()


@pytest.mark.sumo
def test_t_junction_skipped_with_reason(tmp_path):
    osm = Osm()
    plus_crossing(osm)
    t = osm.node(501, 1000, 0)
    osm.way(510, [osm.node(502, 850, 0), t, osm.node(503, 1150, 0)], highway="residential")
    osm.way(511, [t, osm.node(504, 1000, -150)], highway="residential")
    star = osm.node(601, 2000, 0)
    for k in range(5):
        a = math.radians(72 * k)
        end = osm.node(610 + k, 2000 + 150 * math.sin(a), 150 * math.cos(a))
        osm.way(620 + k, [star, end], highway="residential")
    summary = build([osm.write(tmp_path / "mixed.osm")], tmp_path / "out", city="Test City")
    assert summary.built == ["test-city-1"]
    assert ("501", "3 arms") in summary.skipped
    assert ("601", "5 arms") in summary.skipped
    assert summary.found == 3
    assert "3 arms" in summary.format()


def test_four_ways_in_two_directions_are_not_a_crossing(tmp_path):
    """Two roads merging into one corridor (arms 15 deg apart) are skipped, not built."""
    osm = Osm()
    plus_crossing(osm)
    c = osm.node(701, 3000, 0)
    for k, deg in enumerate((0.0, 15.0, 180.0, 195.0)):
        a = math.radians(deg)
        end = osm.node(710 + k, 3000 + 150 * math.sin(a), 150 * math.cos(a))
        osm.way(720 + k, [c, end], highway="residential", name=f"Road {k}")
    summary = build([osm.write(tmp_path / "merge.osm")], tmp_path / "out", city="Test City")
    assert summary.built == ["test-city-1"]
    assert ("701", "two arms less than 30 deg apart") in summary.skipped


@pytest.mark.sumo
def test_one_way_street_crossing_two_way(tmp_path):
    osm = Osm()
    c = osm.node(1, 0, 0)
    osm.way(10, [osm.node(2, -150, 0), c, osm.node(3, 150, 0)], highway="tertiary", oneway="yes")
    osm.way(11, [osm.node(4, 0, -150), c, osm.node(5, 0, 150)], highway="residential")
    summary = build([osm.write(tmp_path / "oneway.osm")], tmp_path / "out")
    assert summary.built == ["oneway-1"]
    meta = json.loads((tmp_path / "out" / "oneway-1" / "meta.json").read_text())
    assert meta["arm_count"] == 4
    by_bearing = {round(a["bearing_deg"] / 90) % 4: a for a in meta["arms"]}
    west, east = by_bearing[3], by_bearing[1]
    assert west["incoming_edge"] and west["outgoing_edge"] is None  # traffic enters from west
    assert east["outgoing_edge"] and east["incoming_edge"] is None
    assert by_bearing[0]["incoming_edge"] and by_bearing[0]["outgoing_edge"]


@pytest.mark.sumo
def test_arm_ends_at_nearer_junction(tmp_path):
    osm = Osm()
    plus_crossing(osm)  # junction 1 at x=0, its east road runs on to x=150
    # a second north-south road crossing the east arm 60 m from junction 1
    osm.way(
        20,
        [osm.node(21, 60, -150), osm.node(22, 60, 0), osm.node(23, 60, 150)],
        highway="residential",
    )
    # ... and OSM node 22 must be the east road's node, so rebuild the east road through it
    osm.ways = [w for w in osm.ways if w[0] != 10]
    osm.way(10, [2, 1, 22, 3], highway="residential", name="East Street")
    summary = build([osm.write(tmp_path / "grid.osm")], tmp_path / "out", arm_length_m=100)
    assert set(summary.built) == {"grid-1", "grid-22"}
    meta = json.loads((tmp_path / "out" / "grid-1" / "meta.json").read_text())
    net = read_xml_gz(tmp_path / "out" / "grid-1" / "net.net.xml.gz")
    lengths = edge_lengths(net)
    east = [a for a in meta["arms"] if abs(a["bearing_deg"] - 90) < 5][0]
    assert east["ends_at_junction"] is True
    assert lengths[east["incoming_edge"]] <= 60.0
    assert lengths[east["incoming_edge"]] > 45.0
    # the arm's far end is where junction 22 was
    (end,) = [e for e in net.iter("edge") if e.get("id") == east["outgoing_edge"]]
    x_end, y_end = parse_shape(end.find("lane").get("shape"))[-1]
    cx, cy = junction_xy(net, "1")
    assert math.hypot(x_end - cx, y_end - cy) == pytest.approx(60.0, abs=2.0)
    for arm in meta["arms"]:
        assert lengths[arm["incoming_edge"]] <= 100.0 + 0.5
        if arm is not east:
            assert not arm["ends_at_junction"]


@pytest.mark.sumo
def test_overlapping_extracts_built_once(tmp_path):
    a, b = Osm(), Osm(bounds_m=(-500, -500, 1500, 500))
    plus_crossing(a)
    plus_crossing(b)
    plus_crossing(b, base=2000, x0=1000)
    files = [a.write(tmp_path / "plus-a.osm"), b.write(tmp_path / "plus-b.osm")]
    summary = build(files, tmp_path / "out")
    assert sorted(summary.built) == ["plus-1", "plus-2001"]
    assert summary.found == 2
    meta = json.loads((tmp_path / "out" / "plus-1" / "meta.json").read_text())
    assert meta["source"]["files"] == ["plus-a.osm", "plus-b.osm"]
    # --limit keeps the first networks by OSM node id, however many run at once
    limited = build(files, tmp_path / "lim", limit=1, jobs=2)
    assert limited.built == ["plus-1"]
    assert limited.skipped == [("2001", "over --limit")]
    assert sorted(p.name for p in (tmp_path / "lim").iterdir()) == ["plus-1"]
    for name in ("net.net.xml.gz", "buildings.poly.xml.gz", "meta.json"):
        one = (tmp_path / "lim" / "plus-1" / name).read_bytes()
        assert one == (tmp_path / "out" / "plus-1" / name).read_bytes()


@pytest.mark.sumo
def test_rebuild_is_byte_identical(tmp_path):
    osm = Osm()
    plus_crossing(osm)
    src = osm.write(tmp_path / "plus.osm.gz")
    build([src], tmp_path / "one")
    build([src], tmp_path / "two")
    files = sorted(p.relative_to(tmp_path / "one") for p in (tmp_path / "one").rglob("*"))
    assert files == sorted(p.relative_to(tmp_path / "two") for p in (tmp_path / "two").rglob("*"))
    for rel in files:
        if (tmp_path / "one" / rel).is_file():
            assert (tmp_path / "one" / rel).read_bytes() == (tmp_path / "two" / rel).read_bytes()
    net = gzip.decompress((tmp_path / "one" / "plus-1" / "net.net.xml.gz").read_bytes())
    assert b"generated on" not in net and str(tmp_path).encode() not in net


# ----------------------------------------------------------------------------- bad input


def _assert_untouched(out: Path, before: list[str] | None) -> None:
    if before is None:
        assert not out.exists()
    else:
        assert sorted(p.name for p in out.iterdir()) == before


@pytest.mark.sumo
def test_bad_inputs_raise_input_error_and_leave_nothing(tmp_path):
    out = tmp_path / "out"
    not_osm = tmp_path / "notes.osm"
    not_osm.write_text("these are not the roads you are looking for\n")
    osm = Osm()
    plus_crossing(osm)
    good = osm.write(tmp_path / "good.osm.gz")
    truncated = tmp_path / "cut.osm.gz"
    truncated.write_bytes(good.read_bytes()[: len(good.read_bytes()) // 2])
    t_only = Osm()
    c = t_only.node(1, 0, 0)
    t_only.way(10, [t_only.node(2, -150, 0), c, t_only.node(3, 150, 0)], highway="residential")
    t_only.way(11, [c, t_only.node(4, 0, -150)], highway="residential")
    t_file = t_only.write(tmp_path / "tee.osm")
    no_roads = Osm()
    no_roads.building(100, 1000, 0, 0, 10)
    nr_file = no_roads.write(tmp_path / "houses.osm")
    cases = [
        ([tmp_path / "missing.osm.gz"], "not found"),
        ([not_osm], "not a readable OSM file"),
        ([truncated], "truncated or corrupt gzip"),
        ([t_file], "no qualifying four-arm junction"),
        ([nr_file], "no roads"),
        ([good, t_file], "no qualifying four-arm junction"),  # two cities, one of them useless
    ]
    for files, words in cases:
        with pytest.raises(InputError, match=words) as err:
            build(files, out)
        assert "\n" not in str(err.value)
        _assert_untouched(out, None)


@pytest.mark.sumo
def test_output_folder_rules(tmp_path):
    osm = Osm()
    plus_crossing(osm)
    src = osm.write(tmp_path / "plus.osm")
    out = tmp_path / "out"
    out.mkdir()
    (out / "stray.txt").write_text("x")
    with pytest.raises(InputError, match="not network folders: stray.txt"):
        build([src], out)
    _assert_untouched(out, ["stray.txt"])
    (out / "stray.txt").unlink()
    # another network folder and a README may be there
    (out / "other").mkdir()
    (out / "other" / "meta.json").write_text("{}\n")
    (out / "README.md").write_text("networks\n")
    build([src], out)
    assert sorted(p.name for p in out.iterdir()) == ["README.md", "other", "plus-1"]
    # the same target again: refused without force, replaced with force
    (out / "plus-1" / "marker").write_text("old")
    with pytest.raises(InputError, match="already exists.*--force"):
        build([src], out)
    _assert_untouched(out, ["README.md", "other", "plus-1"])
    assert (out / "plus-1" / "marker").exists()
    build([src], out, force=True)
    assert not (out / "plus-1" / "marker").exists()
    assert sorted(p.name for p in out.iterdir()) == ["README.md", "other", "plus-1"]


# ----------------------------------------------------------------------------- committed set


@pytest.mark.sumo
def test_committed_network_rebuilds_exactly(tmp_path):
    """The first committed Austin network comes out of the build byte for byte (with
    --keep-edge, as tools/build_networks.py builds the committed set)."""
    import sys

    sys.path.insert(0, str(REPO_ROOT / "tools"))
    try:
        import build_networks as tool
    finally:
        sys.path.pop(0)
    extracts = tool.default_austin()
    committed = sorted(
        (p for p in (REPO_ROOT / "networks").glob("austin-*") if p.is_dir()),
        key=lambda p: int(p.name.split("-")[1]),
    )
    if not extracts or not committed:
        pytest.skip("Austin extracts (../shared/osm) or committed networks not available")
    summary = build(extracts, tmp_path / "out", city="austin", limit=1, keep_edge=True)
    assert summary.built == [committed[0].name]
    assert_rebuilt(tmp_path / "out" / committed[0].name, committed[0])


@pytest.mark.sumo
def test_junctions_reaching_beyond_the_extracts_bounds_are_skipped(tmp_path):
    """An extract keeps only the ways that cross its border: a junction whose arms (or the
    surroundings whose buildings are read) reach beyond <bounds> is skipped with its reason;
    --keep-edge builds it and says so in meta.json. Without <bounds> the data's extent counts."""
    cut = Osm(bounds_m=(-500, -500, 60, 500))  # the border 60 m east of the junction
    plus_crossing(cut)
    src = cut.write(tmp_path / "cut.osm")
    with pytest.raises(InputError, match="arms and buildings reach outside the extract's bounds"):
        build([src], tmp_path / "out")
    assert not (tmp_path / "out").exists()  # nothing half-built
    kept = build([src], tmp_path / "kept", keep_edge=True)
    meta = json.loads((tmp_path / "kept" / kept.built[0] / "meta.json").read_text())
    assert meta["beyond_extract_bounds"] == ["arms", "buildings"]
    assert meta["built_with"].endswith("--keep-edge")
    # only the buildings' surroundings beyond (the crop's arms are 100 m, buildings read 40 m
    # farther): skipped for that reason alone
    near = Osm(bounds_m=(-500, -500, 120, 500))
    plus_crossing(near)
    with pytest.raises(InputError, match="1 x buildings reach outside"):
        build([near.write(tmp_path / "near.osm")], tmp_path / "out2")
    # no <bounds>: the extent of the data counts (the roads end 150 m out, where buildings are
    # read up to 190 m); with longer roads the same junction is inside it
    bare = Osm(bounds_m=None)
    plus_crossing(bare)
    with pytest.raises(InputError, match="buildings reach outside"):
        build([bare.write(tmp_path / "bare.osm")], tmp_path / "bare")
    long_ = Osm(bounds_m=None)
    plus_crossing(long_, arm=300.0)
    summary = build([long_.write(tmp_path / "long.osm")], tmp_path / "long")
    meta = json.loads((tmp_path / "long" / summary.built[0] / "meta.json").read_text())
    assert "beyond_extract_bounds" not in meta


def test_arm_length_too_short_for_a_vehicle_is_refused(tmp_path):
    osm = Osm()
    plus_crossing(osm)
    with pytest.raises(InputError, match="--arm-length must be at least 20 m"):
        build([osm.write(tmp_path / "p.osm")], tmp_path / "out", arm_length_m=5.0)
    assert not (tmp_path / "out").exists()
