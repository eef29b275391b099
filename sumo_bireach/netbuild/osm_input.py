"""Reading OSM extracts (.osm, .osm.gz, .osm.bz2, .osm.pbf) and writing the filtered OSM XML
that netconvert (roads) and polyconvert (buildings) get.

Every input goes through pyosmium, so PBF needs no extra step and several overlapping extracts
merge into one data set in which every object exists once (the newest version wins).
"""

from __future__ import annotations

import bz2
import gzip
import hashlib
import re
import unicodedata
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import quoteattr

from ..errors import InputError

SUPPORTED_SUFFIXES = (".osm", ".osm.gz", ".osm.bz2", ".osm.pbf", ".pbf")

# Node tags are dropped for netconvert: they only carry signals, stop signs, crossings, level
# crossings and transit stops, all of which the project does not model (every junction is
# unsignalized and the roads meet in plain priority / right-before-left junctions).
_MEMBER_TYPE = {"n": "node", "w": "way", "r": "relation"}

EARTH_RADIUS_M = 6_371_008.8


@dataclass
class OsmData:
    """The merged content of one or more extracts.

    nodes: id -> (lon, lat). ways: id -> (node ids, tags). relations: id -> (members, tags) with
    members as (type letter 'n'/'w'/'r', ref, role). node_source: id -> index of the first extract
    (in the given order) that holds the node.
    """

    files: list[Path]
    nodes: dict[int, tuple[float, float]] = field(default_factory=dict)
    ways: dict[int, tuple[tuple[int, ...], dict[str, str]]] = field(default_factory=dict)
    relations: dict[int, tuple[tuple[tuple[str, int, str], ...], dict[str, str]]] = field(
        default_factory=dict
    )
    node_source: dict[int, int] = field(default_factory=dict)
    # per extract: (min lon, min lat, max lon, max lat) from its <bounds> / header box, or the
    # extent of its nodes where it has none
    bounds: list[tuple[float, float, float, float]] = field(default_factory=list)

    def covers(self, box: tuple[float, float, float, float]) -> bool:
        """Whether the lon/lat box lies within the union of the extracts' bounds."""
        from shapely.geometry import box as shp_box
        from shapely.ops import unary_union

        area = unary_union([shp_box(*b) for b in self.bounds])
        return bool(area.buffer(1e-9).contains(shp_box(*box)))

    def road_ways(self) -> dict[int, tuple[tuple[int, ...], dict[str, str]]]:
        """Ways tagged highway=* (netconvert's type map decides which of them are car roads)."""
        return {i: w for i, w in self.ways.items() if "highway" in w[1]}

    def building_ways(self) -> dict[int, tuple[tuple[int, ...], str]]:
        """Closed building outlines: id -> (node ids, building value).

        Ways tagged building=* and the closed outer ways of building multipolygon relations.
        """
        out: dict[int, tuple[tuple[int, ...], str]] = {}
        for wid, (refs, tags) in self.ways.items():
            value = tags.get("building")
            if value and value != "no" and len(refs) >= 4 and refs[0] == refs[-1]:
                out[wid] = (refs, value)
        for _rid, (members, tags) in self.relations.items():
            value = tags.get("building")
            if tags.get("type") != "multipolygon" or not value or value == "no":
                continue
            for mtype, ref, role in members:
                if mtype != "w" or role not in ("outer", "") or ref in out or ref not in self.ways:
                    continue
                refs = self.ways[ref][0]
                if len(refs) >= 4 and refs[0] == refs[-1]:
                    out[ref] = (refs, value)
        return out


# Latin letters that Unicode does not decompose into an ASCII letter and accents.
_LATIN_LETTERS = {"ß": "ss", "æ": "ae", "œ": "oe", "ø": "o", "đ": "d", "ð": "d", "þ": "th",
                  "ł": "l", "ı": "i"}


def slug(text: str) -> str:
    """``text`` as a token of a folder name: lower case, Latin letters without their accents
    ('Hälsinki city' -> 'halsinki-city'), letters and digits of other scripts kept as they are,
    every run of anything else one '-'; '' when no letter or digit is left."""
    out = []
    for ch in unicodedata.normalize("NFC", text.lower()):
        if unicodedata.combining(ch):
            continue
        base = "".join(c for c in unicodedata.normalize("NFKD", ch) if not unicodedata.combining(c))
        if base.isascii() and base.isalnum():
            out.append(base)
        elif ch in _LATIN_LETTERS:
            out.append(_LATIN_LETTERS[ch])
        else:
            out.append(ch if ch.isalnum() else "-")
    return re.sub(r"-+", "-", "".join(out)).strip("-")


def city_from_filename(path: str | Path) -> str:
    """The city token of an extract name: 'austin-downtown-south.osm.gz' -> 'austin',
    'Hälsinki.osm' -> 'halsinki' (see :func:`slug`)."""
    name = Path(path).name.lower()
    for suffix in SUPPORTED_SUFFIXES:
        if name.endswith(suffix):
            name = name[: -len(suffix)]
            break
    return slug(name).split("-")[0] or "osm"


def file_sha256(path: Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _check_compressed(path: Path) -> None:
    """Read a .gz/.bz2 file to its end so that truncation is reported as such."""
    name = path.name.lower()
    opener = gzip.open if name.endswith(".gz") else bz2.open if name.endswith(".bz2") else None
    if opener is None:
        return
    kind = "gzip" if opener is gzip.open else "bzip2"
    try:
        with opener(path, "rb") as fh:
            while fh.read(1 << 20):
                pass
    except (EOFError, OSError, ValueError) as exc:
        raise InputError(f"{path.name}: truncated or corrupt {kind} file ({exc})") from None


def check_extract(path: str | Path) -> Path:
    """Validate one extract's name, existence and compression; return it as a Path."""
    p = Path(path)
    if not p.exists():
        raise InputError(f"OSM extract not found: {p.name} (given as {str(path)!r})")
    if not p.is_file():
        raise InputError(f"OSM extract is not a file: {p.name}")
    if not p.name.lower().endswith(SUPPORTED_SUFFIXES):
        raise InputError(
            f"{p.name}: not an OSM extract name (expected one of {', '.join(SUPPORTED_SUFFIXES)})"
        )
    _check_compressed(p)
    return p


def read_extracts(paths: list[str | Path]) -> OsmData:
    """Read and merge extracts with pyosmium; InputError for anything that is not OSM data."""
    import osmium

    files = [check_extract(p) for p in paths]
    data = OsmData(files=files)
    versions: dict[tuple[str, int], int] = {}
    for index, path in enumerate(files):
        count = 0
        try:
            for obj in osmium.FileProcessor(str(path)):
                count += 1
                version = obj.version if obj.version > 0 else 0
                if obj.is_node():
                    data.node_source.setdefault(obj.id, index)
                    key = ("n", obj.id)
                    if versions.get(key, -1) >= version or not obj.location.valid():
                        continue
                    versions[key] = version
                    data.nodes[obj.id] = (obj.location.lon, obj.location.lat)
                elif obj.is_way():
                    key = ("w", obj.id)
                    if versions.get(key, -1) >= version:
                        continue
                    versions[key] = version
                    data.ways[obj.id] = (tuple(n.ref for n in obj.nodes), dict(obj.tags))
                elif obj.is_relation():
                    key = ("r", obj.id)
                    if versions.get(key, -1) >= version:
                        continue
                    versions[key] = version
                    members = tuple((m.type, m.ref, m.role) for m in obj.members)
                    data.relations[obj.id] = (members, dict(obj.tags))
        except RuntimeError as exc:
            msg = " ".join(str(exc).split())
            raise InputError(f"{path.name}: not a readable OSM file ({msg})") from None
        if count == 0:
            raise InputError(f"{path.name}: contains no OSM data")
        data.bounds.append(_bounds(path, data, index))
    if not data.road_ways():
        names = ", ".join(p.name for p in files)
        raise InputError(f"{names}: no roads (no highway=* ways) in the extract")
    return data


def _bounds(path: Path, data: OsmData, index: int) -> tuple[float, float, float, float]:
    """An extract's bounds: its header box (<bounds> of .osm, the header of .pbf), else the
    extent of the nodes it holds."""
    import osmium

    reader = osmium.io.Reader(str(path), osmium.osm.osm_entity_bits.NOTHING)
    try:
        box = reader.header().box()
    finally:
        reader.close()
    if box.valid():
        return (box.bottom_left.lon, box.bottom_left.lat, box.top_right.lon, box.top_right.lat)
    pts = [ll for nid, ll in data.nodes.items() if data.node_source.get(nid) == index]
    lons, lats = [p[0] for p in pts], [p[1] for p in pts]
    return (min(lons), min(lats), max(lons), max(lats))


def _tags_xml(tags: dict[str, str]) -> str:
    return "".join(f"<tag k={quoteattr(k)} v={quoteattr(v)}/>" for k, v in sorted(tags.items()))


def _node_xml(nid: int, lonlat: tuple[float, float]) -> str:
    return f'<node id="{nid}" lat="{lonlat[1]:.7f}" lon="{lonlat[0]:.7f}" version="1"/>\n'


def write_roads_osm(data: OsmData, out: Path) -> None:
    """OSM XML with the highway ways (all tags), their nodes (no tags) and turn restrictions."""
    roads = {
        wid: (tuple(r for r in refs if r in data.nodes), tags)
        for wid, (refs, tags) in data.road_ways().items()
    }
    roads = {wid: w for wid, w in roads.items() if len(w[0]) >= 2}
    used = sorted({r for refs, _ in roads.values() for r in refs})
    with open(out, "w", encoding="utf-8") as fh:
        fh.write('<?xml version="1.0" encoding="UTF-8"?>\n<osm version="0.6">\n')
        for nid in used:
            fh.write(_node_xml(nid, data.nodes[nid]))
        for wid in sorted(roads):
            refs, tags = roads[wid]
            nds = "".join(f'<nd ref="{r}"/>' for r in refs)
            fh.write(f'<way id="{wid}" version="1">{nds}{_tags_xml(tags)}</way>\n')
        for rid in sorted(data.relations):
            members, tags = data.relations[rid]
            if tags.get("type") != "restriction":
                continue
            mem = "".join(
                f'<member type="{_MEMBER_TYPE[t]}" ref="{r}" role={quoteattr(role)}/>'
                for t, r, role in members
            )
            fh.write(f'<relation id="{rid}" version="1">{mem}{_tags_xml(tags)}</relation>\n')
        fh.write("</osm>\n")


def write_buildings_osm(
    data: OsmData,
    buildings: dict[int, tuple[tuple[int, ...], str]],
    bbox_lonlat: tuple[float, float, float, float],
    out: Path,
) -> int:
    """OSM XML with the building outlines whose extent touches bbox (lon0, lat0, lon1, lat1).

    Only the building tag is kept, so that polyconvert types every outline as 'building'.
    Returns the number of outlines written.
    """
    lon0, lat0, lon1, lat1 = bbox_lonlat
    chosen: list[int] = []
    for wid in sorted(buildings):
        refs, _ = buildings[wid]
        pts = [data.nodes[r] for r in refs if r in data.nodes]
        if len(pts) < 4:
            continue
        lons = [p[0] for p in pts]
        lats = [p[1] for p in pts]
        if max(lons) < lon0 or min(lons) > lon1 or max(lats) < lat0 or min(lats) > lat1:
            continue
        chosen.append(wid)
    used = sorted({r for wid in chosen for r in buildings[wid][0] if r in data.nodes})
    with open(out, "w", encoding="utf-8") as fh:
        fh.write('<?xml version="1.0" encoding="UTF-8"?>\n<osm version="0.6">\n')
        for nid in used:
            fh.write(_node_xml(nid, data.nodes[nid]))
        for wid in chosen:
            refs, value = buildings[wid]
            nds = "".join(f'<nd ref="{r}"/>' for r in refs if r in data.nodes)
            fh.write(f'<way id="{wid}" version="1">{nds}{_tags_xml({"building": value})}</way>\n')
        fh.write("</osm>\n")
    return len(chosen)
