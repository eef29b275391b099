"""OSM extracts -> one SUMO network folder per four-arm intersection (net, buildings, meta).

Per city: the extracts are merged (pyosmium), netconvert builds the city-wide road network once
as plain XML, every four-arm junction with a conflicting pair of movements is cut out with its
arms and rebuilt by netconvert on its own, polyconvert adds the buildings around it, and the
folder `<city>-<osm node id>` gets net.net.xml.gz, buildings.poly.xml.gz and meta.json.
Everything is staged in a hidden folder inside the output folder and moved into place only when
the whole build succeeded; outputs are byte-identical from one build to the next.
"""

from __future__ import annotations

import functools
import json
import math
import os
import re
import shutil
import subprocess
import tempfile
from collections import Counter
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from .. import __version__
from ..config import EgoConfig
from ..errors import InputError, SumoError
from ..network import RoadMap, geometry_violation, roadmap_of_net
from ..outputs import check_output_dir
from ..scenario import ego_start_front_s
from ..sumo_tools import tool_path, tools_version
from .crop import CropArm, NetInfo, edge_length_m, make_crop, read_net_info
from .junctions import Arm, candidate_junctions, find_arm_seeds, osm_node_ids, walk_arm
from .osm_input import (
    EARTH_RADIUS_M,
    OsmData,
    check_extract,
    city_from_filename,
    file_sha256,
    read_extracts,
    slug,
    write_buildings_osm,
    write_roads_osm,
)
from .plain import PlainNet, read_plain
from .synthetic import deterministic_xml, write_gzip

ATTRIBUTION = (
    "Data (c) OpenStreetMap contributors, available under the Open Database License (ODbL 1.0)"
)
NETCONVERT_SEED = 42
# An arm shorter than this (junction centre to the next junction) is a fragment of a bigger
# junction (e.g. the short link between the two carriageways of a divided road), not a road.
MIN_ARM_LENGTH_M = 20.0
# Four arms must point four different ways: two carriageways of one road that netconvert did
# not join (same bearing, different names) are not two arms of a crossing.
MIN_ARM_SEPARATION_DEG = 30.0
# Buildings are kept when they touch the network's bounding box grown by this margin.
BUILDING_MARGIN_M = 20.0

# Road types that never count as car roads, on top of keeping only edges that allow passenger
# cars: service roads (parking aisles, driveways, alleys) and paths (SPEC 2).
REMOVED_ROAD_TYPES = (
    "highway.service",
    "highway.services",
    "highway.service|psv",
    "highway.service|bus",
    "highway.track",
    "highway.footway",
    "highway.path",
    "highway.cycleway",
    "highway.pedestrian",
    "highway.steps",
    "highway.bridleway",
    "highway.platform",
    "highway.raceway",
    "highway.construction",
    "highway.proposed",
)

CITY_NETCONVERT_OPTIONS = (
    "--keep-edges.by-vclass",
    "passenger",
    "--remove-edges.by-type",
    ",".join(REMOVED_ROAD_TYPES),
    "--junctions.join",
    "--tls.discard-loaded",
    "--tls.discard-simple",
    "--no-turnarounds",
    "--output.original-names",
    "--seed",
    str(NETCONVERT_SEED),
)
CROP_NETCONVERT_OPTIONS = (
    "--no-turnarounds",
    "--output.original-names",
    "--seed",
    str(NETCONVERT_SEED),
)
BUILDING_TYPEMAP = """<polygonTypes>
    <polygonType id="building" name="building" color="1.0,.90,.90" layer="-1"/>
</polygonTypes>
"""

# Entries an output folder may hold besides network folders (those with a meta.json).
_ALLOWED_EXTRA = re.compile(r"^(\..*|README(\..*)?|LICENSE(\..*)?)$", re.IGNORECASE)
_STAGE_PREFIX = ".netbuild-"


@dataclass
class ExtractSummary:
    """What one extract contributed.

    found: junctions with three or more arms (road splits and dead ends do not count) whose OSM
    node is in this extract (a junction in several overlapping extracts counts for the first).
    built: network folder names. skipped: (junction, reason) for the others. short_arms:
    (network, its meta.json 'short_arms') for the built ones whose arms the arm length cut too
    short for the ego's start.
    """

    extract: str
    city: str
    found: int = 0
    built: list[str] = field(default_factory=list)
    skipped: list[tuple[str, str]] = field(default_factory=list)
    short_arms: list[tuple[str, dict]] = field(default_factory=list)


@dataclass
class BuildSummary:
    """Outcome of build_networks, per extract; format() is the text the CLI prints."""

    extracts: list[ExtractSummary] = field(default_factory=list)
    out_dir: str = ""

    @property
    def found(self) -> int:
        return sum(e.found for e in self.extracts)

    @property
    def built(self) -> list[str]:
        return [n for e in self.extracts for n in e.built]

    @property
    def skipped(self) -> list[tuple[str, str]]:
        return [s for e in self.extracts for s in e.skipped]

    @property
    def short_arms(self) -> list[tuple[str, dict]]:
        return [s for e in self.extracts for s in e.short_arms]

    def format(self) -> str:
        lines = []
        for e in self.extracts:
            lines.append(
                f"{e.extract} ({e.city}): found {e.found} junctions with 3 or more arms, "
                f"built {len(e.built)}, skipped {len(e.skipped)}"
            )
            for reason, count in sorted(Counter(r for _, r in e.skipped).items()):
                lines.append(f"  skipped {count:4d} x {reason}")
        lines.append(
            f"total: found {self.found}, built {len(self.built)}, skipped {len(self.skipped)}"
            + (f" -> {self.out_dir}" if self.out_dir else "")
        )
        if self.skipped:
            lines.append("skipped junctions:")
            for jid, reason in self.skipped:
                lines.append(f"  {jid}: {reason}")
        lines += _short_arm_lines(self.short_arms)
        return "\n".join(lines)


def _short_arm_lines(short_arms: list[tuple[str, dict]]) -> list[str]:
    """The build summary's warning about networks whose arms are too short for the ego's start:
    why, then per network where the ego starts instead."""
    if not short_arms:
        return []
    lines = [f"warning: {short_arms[0][1]['reason']} (meta.json 'short_arms'):"]
    for name, short in short_arms:
        starts = sorted(short["ego_start_before_stop_m"].values())
        span = f"{starts[0]:g}" + (f" to {starts[-1]:g}" if starts[-1] > starts[0] else "")
        lines.append(f"  {name}: on {len(starts)} arm{'s' if len(starts) > 1 else ''} the ego "
                     f"starts {span} m before the stop line")
    return lines


class _Skip(Exception):
    """A candidate junction that does not qualify; the message is the reason."""


def run_tool(name: str, args: list[str], cwd: Path) -> None:
    """Run a SUMO binary; SumoError with its last error lines when it fails."""
    proc = subprocess.run(
        [tool_path(name), *args], cwd=cwd, capture_output=True, text=True, check=False
    )
    if proc.returncode != 0:
        errors = [ln for ln in (proc.stderr + proc.stdout).splitlines() if "rror" in ln]
        detail = " | ".join(errors[-3:]) or proc.stderr.strip()[-300:]
        raise SumoError(f"{name} failed: {detail}")


def write_json(path: Path, obj: dict) -> None:
    """JSON with sorted keys, indent 2 and a trailing newline."""
    path.write_text(
        json.dumps(obj, sort_keys=True, indent=2, ensure_ascii=False) + "\n", encoding="utf-8"
    )


def _is_network_folder(path: Path) -> bool:
    return path.is_dir() and (path / "meta.json").is_file()


def _check_out_dir(out_dir: Path) -> None:
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"output {out_dir} exists and is not a folder")
    check_output_dir(out_dir, "-o")  # a writable place (a read-only mount, /proc: refused)
    if not out_dir.exists():
        return
    foreign = sorted(
        p.name
        for p in out_dir.iterdir()
        if not _is_network_folder(p) and not _ALLOWED_EXTRA.match(p.name)
    )
    if foreign:
        raise InputError(
            f"output folder {out_dir} is not empty and holds things that are not network "
            f"folders: {', '.join(foreign[:5])}{' ...' if len(foreign) > 5 else ''}"
        )


def _group_extracts(extracts: list[str | Path], city: str | None) -> list[tuple[str, list[Path]]]:
    groups: dict[str, list[Path]] = {}
    seen: set[Path] = set()
    for raw in extracts:
        p = check_extract(raw)
        key = p.resolve()
        if key in seen:
            continue
        seen.add(key)
        name = city or city_from_filename(p)
        groups.setdefault(name, []).append(p)
    return [(c, sorted(ps, key=lambda p: p.name)) for c, ps in groups.items()]


def _clean_city(city: str) -> str:
    cleaned = slug(city)
    if not cleaned:
        raise InputError(f"--city {city!r}: needs letters or digits")
    return cleaned


@dataclass
class _CityContext:
    city: str
    data: OsmData
    files: list[Path]
    built_with: str
    arm_length_m: float
    buildings: dict
    sha256: dict[str, str]
    keep_edge: bool = False


def _lonlat_of(data: OsmData, ids: list[int]) -> tuple[float, float] | None:
    pts = [data.nodes[i] for i in ids if i in data.nodes]
    if not pts:
        return None
    return (sum(p[0] for p in pts) / len(pts), sum(p[1] for p in pts) / len(pts))


def _check_arms(arms: list[Arm]) -> None:
    if len(arms) != 4:
        raise _Skip(f"{len(arms)} arms")
    for arm in arms:
        if arm.min_length_m < MIN_ARM_LENGTH_M:
            raise _Skip(f"arm shorter than {MIN_ARM_LENGTH_M:g} m")
    bearings = sorted(a.seed.bearing_deg for a in arms)
    gaps = [bearings[k + 1] - bearings[k] for k in range(len(bearings) - 1)]
    gaps.append(360.0 - bearings[-1] + bearings[0])
    if min(gaps) < MIN_ARM_SEPARATION_DEG:
        raise _Skip(f"two arms less than {MIN_ARM_SEPARATION_DEG:g} deg apart")


def _build_one(
    ctx: _CityContext,
    net,
    junction: str,
    arms: list[Arm],
    name: str,
    work: Path,
    stage: Path,
) -> dict:
    jdir = work / name
    jdir.mkdir(parents=True)
    crop_arms, files = make_crop(net, junction, arms, ctx.arm_length_m, jdir / "crop")
    net_xml = jdir / "net.net.xml"
    try:
        run_tool(
            "netconvert",
            [
                "-n",
                files["nod"].name,
                "-e",
                files["edg"].name,
                "-x",
                files["con"].name,
                *(["-t", files["typ"].name] if "typ" in files else []),
                "-o",
                net_xml.name,
                *CROP_NETCONVERT_OPTIONS,
            ],
            cwd=jdir,
        )
    except SumoError as exc:
        raise _Skip(f"netconvert failed on the crop ({exc})") from None
    info = read_net_info(net_xml, junction)
    _check_crop(info, crop_arms)
    if not info.conflicting_pairs():
        raise _Skip("no conflicting movement")
    rm = _checked_roadmap(net_xml, junction, jdir)
    short_arms = _short_arms(rm, crop_arms, ctx.arm_length_m)

    ids = osm_node_ids(junction)
    lonlat = _lonlat_of(ctx.data, ids)
    if lonlat is None:
        raise _Skip("junction has no OSM node position")
    arms_box, buildings_box = _surroundings(ctx, net, junction, arms, lonlat)
    # an extract keeps only the ways that cross its border: beyond it, roads and buildings
    # are incomplete
    beyond = [what for what, box in (("arms", arms_box), ("buildings", buildings_box))
              if not ctx.data.covers(box)]
    if beyond and not ctx.keep_edge:
        raise _Skip(f"{' and '.join(beyond)} reach outside the extract's bounds")
    n_buildings = _buildings(ctx, buildings_box, jdir, net_xml)

    out = stage / name
    out.mkdir()
    write_gzip(out / "net.net.xml.gz", deterministic_xml(net_xml.read_bytes()))
    write_gzip(
        out / "buildings.poly.xml.gz", deterministic_xml((jdir / "buildings.poly.xml").read_bytes())
    )
    meta = {
        "name": name,
        "junction_id": junction,
        "junction_type": info.junction_type,
        "city": ctx.city,
        "source": {
            "files": [p.name for p in ctx.files],
            "sha256": ctx.sha256,
        },
        "osm_node_id": min(ids),
        "osm_node_ids": sorted(ids),
        "lat": round(lonlat[1], 7),
        "lon": round(lonlat[0], 7),
        "arm_count": len(crop_arms),
        "arms": [_arm_meta(info, a) for a in crop_arms],
        "buildings": n_buildings,
        "occluders": "buffer",
        **({"beyond_extract_bounds": beyond} if beyond else {}),
        **({"short_arms": short_arms} if short_arms else {}),
        "sumo_version": tools_version(),
        "package_version": __version__,
        "built_with": ctx.built_with,
        "attribution": ATTRIBUTION,
    }
    write_json(out / "meta.json", meta)
    return meta


def _checked_roadmap(net_xml: Path, junction: str, jdir: Path) -> RoadMap:
    """The road map of the network netconvert built from the crop; a skip with the reason when
    it does not load or breaks the valid geometry (SPEC §2)."""
    try:
        rm = roadmap_of_net(net_xml, junction)
    except InputError as exc:
        raise _Skip(f"cropped network does not load ({str(exc).replace(f'{jdir}{os.sep}', '')})"
                    ) from None
    violation = geometry_violation(rm)
    if violation is not None:
        raise _Skip(f"invalid geometry: {violation}")
    return rm


def _short_arms(rm: RoadMap, arms: list[CropArm], arm_length_m: float) -> dict | None:
    """The arms whose incoming edge the arm length cut too short for the ego's start (SPEC §3:
    its ``start_before_stop_m`` before the stop line, with the config's defaults): why, and where
    the ego starts on each instead (m before the stop line); None when there is none."""
    ego = EgoConfig()
    starts = {}
    for arm in arms:
        moves = rm.edge_movements(arm.incoming_edge).values() if arm.incoming_edge else ()
        if not (arm.incoming_cut and moves):
            continue
        before_m = min(m.stop_s - ego_start_front_s(m, ego) for m in moves)
        if before_m < ego.start_before_stop_m - 1e-6:
            starts[arm.incoming_edge] = round(before_m, 2)
    if not starts:
        return None
    reason = (f"--arm-length {arm_length_m:g} cut arms shorter than the ego's start, "
              f"{ego.start_before_stop_m:g} m before the stop line: there it starts "
              f"{ego.start_min_after_arm_start_m:g} m after the arm's start instead")
    return {"reason": reason, "ego_start_before_stop_m": dict(sorted(starts.items()))}


def _arm_meta(info: NetInfo, arm: CropArm) -> dict:
    lengths = [edge_length_m(info, e) for e in (arm.incoming_edge, arm.outgoing_edge) if e]
    return {
        "incoming_edge": arm.incoming_edge,
        "outgoing_edge": arm.outgoing_edge,
        "length_m": round(max(lengths), 2),
        "bearing_deg": round(arm.bearing_deg, 1),
        "ends_at_junction": arm.ends_at_junction,
    }


def _check_crop(info: NetInfo, arms: list[CropArm]) -> None:
    want_in = {a.incoming_edge for a in arms if a.incoming_edge}
    want_out = {a.outgoing_edge for a in arms if a.outgoing_edge}
    if not info.junction_type:
        raise _Skip("center junction missing from the cropped network")
    if info.incoming != want_in or info.outgoing != want_out:
        raise _Skip("cropped network lost arm edges")
    if info.tls_count or "traffic_light" in info.junction_type:
        raise _Skip("cropped network has a traffic light")
    if info.internal_lanes == 0:
        raise _Skip("cropped network has no internal lanes")


def _surroundings(ctx, net, junction, arms, lonlat) -> tuple[tuple[float, ...], ...]:
    """Lon/lat boxes around the junction: one that holds its arms as cropped, and the wider one
    whose buildings are read."""
    cx, cy = net.node_xy(junction)
    reach = max(
        math.hypot(x - cx, y - cy)
        for arm in arms
        for line in (arm.polyline_in, arm.polyline_out)
        for x, y in line
    )
    lon, lat = lonlat

    def box(r: float) -> tuple[float, float, float, float]:
        dlat = math.degrees(r / EARTH_RADIUS_M)
        dlon = dlat / max(math.cos(math.radians(lat)), 1e-6)
        return (lon - dlon, lat - dlat, lon + dlon, lat + dlat)

    return (box(min(reach, ctx.arm_length_m)),
            box(min(reach, ctx.arm_length_m + 50.0) + 2 * BUILDING_MARGIN_M))


def _buildings(ctx, box, jdir: Path, net_xml: Path) -> int:
    osm = jdir / "buildings.osm"
    write_buildings_osm(ctx.data, ctx.buildings, box, osm)
    (jdir / "buildings.typ.xml").write_text(BUILDING_TYPEMAP, encoding="utf-8")
    margin = f"{BUILDING_MARGIN_M:g}"
    run_tool(
        "polyconvert",
        [
            "--net-file",
            net_xml.name,
            "--osm-files",
            osm.name,
            "--type-file",
            "buildings.typ.xml",
            "--prune.in-net",
            "--prune.in-net.offsets",
            ",".join([margin] * 4),
            "-o",
            "buildings.poly.xml",
        ],
        cwd=jdir,
    )
    text = (jdir / "buildings.poly.xml").read_text(encoding="utf-8")
    return text.count("<poly ")


@dataclass
class _Candidate:
    """A junction with three or more arms: the summary that counts it, its name in the skip list,
    and (once screened and built) its arms, folder name, the reason it was skipped, if any, and
    its meta.json 'short_arms', if any."""

    junction: str
    summary: ExtractSummary
    label: str
    arms: list[Arm] = field(default_factory=list)
    name: str | None = None
    reason: str | None = None
    short_arms: dict | None = None


def _city_network(city: str, data: OsmData, work: Path, log: Callable[[str], None]) -> PlainNet:
    """netconvert's city-wide road network of the merged extracts, read back from plain XML."""
    roads = work / f"{city}.roads.osm"
    write_roads_osm(data, roads)
    plain_prefix = work / f"{city}-plain" / city
    plain_prefix.parent.mkdir()
    log(f"{city}: netconvert (city-wide network)")
    run_tool(
        "netconvert",
        ["--osm-files", roads.name, "-p", str(plain_prefix), *CITY_NETCONVERT_OPTIONS],
        cwd=work,
    )
    return read_plain(plain_prefix)


def _built_with(city: str, files: list[Path], arm_length_m: float, keep_edge: bool) -> str:
    """The command that rebuilds a city's networks (meta.json 'built_with')."""
    return " ".join(
        [
            "sumo-bireach networks build",
            *(p.name for p in files),
            "--city",
            city,
            "--arm-length",
            f"{arm_length_m:g}",
            *(["--keep-edge"] if keep_edge else []),
        ]
    )


def _summary_of(data: OsmData, summaries: list[ExtractSummary], ids: list[int]) -> ExtractSummary:
    """The summary of the first extract holding one of these OSM nodes (the first extract's if
    none does)."""
    idx = min((data.node_source[i] for i in ids if i in data.node_source), default=0)
    return summaries[idx]


def _skip_label(junction: str, ids: list[int]) -> str:
    """A junction's name in the skip list: its SUMO id, with its OSM node id when they differ."""
    if [str(i) for i in ids] == [junction]:
        return junction
    return f"osm {min(ids)} (junction {junction})" if ids else junction


def _screen_junctions(
    ctx: _CityContext, net: PlainNet, summaries: list[ExtractSummary]
) -> list[_Candidate]:
    """The cheap topological checks, in a stable order: every junction with three or more arms,
    counted as found in its extract's summary, with its arms and folder name, or the reason it
    is skipped."""
    candidates = []
    for junction in candidate_junctions(net):
        seeds = find_arm_seeds(net, junction)
        if len(seeds) < 3:
            continue
        ids = osm_node_ids(junction)
        summary = _summary_of(ctx.data, summaries, ids)
        cand = _Candidate(junction, summary, _skip_label(junction, ids))
        cand.summary.found += 1
        candidates.append(cand)
        try:
            cand.arms = [walk_arm(net, junction, s, ctx.arm_length_m) for s in seeds]
            _check_arms(cand.arms)
            if not ids:
                raise _Skip("junction id carries no OSM node id")
        except _Skip as skip:
            cand.reason = str(skip)
            continue
        cand.name = f"{ctx.city}-{min(ids)}"
    return candidates


def _try_build(
    ctx: _CityContext, net: PlainNet, work: Path, stage: Path, cand: _Candidate
) -> str | None:
    """Crop and build one junction into stage; the reason it does not qualify, or None."""
    try:
        meta = _build_one(ctx, net, cand.junction, cand.arms, cand.name, work, stage)
    except _Skip as skip:
        return str(skip)
    cand.short_arms = meta.get("short_arms")
    return None


def _build_candidates(
    ctx: _CityContext,
    net: PlainNet,
    eligible: list[_Candidate],
    limit: int | None,
    work: Path,
    stage: Path,
    jobs: int,
) -> None:
    """Build the screened junctions `jobs` at a time, in threads (the work is in the SUMO
    subprocesses), and set the reason of each that does not qualify or comes after `limit`
    built ones; chunk by chunk, so the result does not depend on `jobs`."""
    attempt = functools.partial(_try_build, ctx, net, work, stage)
    qualified = 0
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        for start in range(0, len(eligible), jobs):
            chunk = eligible[start : start + jobs]
            if limit is not None and qualified >= limit:
                reasons: list[str | None] = ["over --limit"] * len(chunk)
            else:
                reasons = list(pool.map(attempt, chunk))
            for cand, reason in zip(chunk, reasons, strict=True):
                if reason is None and limit is not None and qualified >= limit:
                    shutil.rmtree(stage / cand.name)
                    reason = "over --limit"
                if reason is None:
                    qualified += 1
                cand.reason = reason


def _record(candidates: list[_Candidate]) -> None:
    """Each junction into its extract's summary, in screening order: built or skipped."""
    for cand in candidates:
        if cand.reason is None:
            cand.summary.built.append(cand.name)
            if cand.short_arms:
                cand.summary.short_arms.append((cand.name, cand.short_arms))
        else:
            cand.summary.skipped.append((cand.label, cand.reason))


def _nothing_qualified(files: list[Path], summaries: list[ExtractSummary]) -> InputError:
    """The error for a city none of whose junctions qualifies, with the commonest reasons."""
    reasons = Counter(r for s in summaries for _, r in s.skipped)
    found = sum(s.found for s in summaries)
    detail = ", ".join(f"{n} x {r}" for r, n in reasons.most_common(4))
    return InputError(
        f"{', '.join(p.name for p in files)}: no qualifying four-arm junction "
        f"(found {found} junctions with 3 or more arms{': ' + detail if detail else ''})"
    )


def _build_city(
    city: str,
    files: list[Path],
    arm_length_m: float,
    limit: int | None,
    work: Path,
    stage: Path,
    log: Callable[[str], None],
    jobs: int,
    keep_edge: bool = False,
) -> list[ExtractSummary]:
    """Build every qualifying junction of one city's extracts into `stage`; one summary per
    extract. InputError when none qualifies."""
    log(f"{city}: reading {', '.join(p.name for p in files)}")
    data = read_extracts(files)
    net = _city_network(city, data, work, log)
    ctx = _CityContext(
        city,
        data,
        files,
        _built_with(city, files, arm_length_m, keep_edge),
        arm_length_m,
        data.building_ways(),
        {p.name: file_sha256(p) for p in files},
        keep_edge,
    )
    summaries = [ExtractSummary(p.name, city) for p in files]
    candidates = _screen_junctions(ctx, net, summaries)
    eligible = [c for c in candidates if c.reason is None]
    _build_candidates(ctx, net, eligible, limit, work, stage, jobs)
    _record(candidates)
    n_built = sum(len(s.built) for s in summaries)
    log(f"{city}: {n_built} networks built")
    if n_built == 0:
        raise _nothing_qualified(files, summaries)
    return summaries


def build_networks(
    extracts: list[str | Path],
    out_dir: Path,
    city: str | None = None,
    arm_length_m: float = 100.0,
    limit: int | None = None,
    force: bool = False,
    log: Callable[[str], None] = print,
    jobs: int | None = None,
    keep_edge: bool = False,
) -> BuildSummary:
    """Build one network folder per qualifying four-arm junction of the given OSM extracts.

    Args:
        extracts: .osm / .osm.gz / .osm.bz2 / .osm.pbf files; extracts of one city are merged
            (objects present in several are built once). Without `city`, files are grouped by
            the first token of their name ('austin-downtown-south.osm.gz' -> 'austin').
        out_dir: folder receiving `<city>-<osm node id>/` folders. It may already hold other
            network folders (those with a meta.json) and README / dot files, nothing else.
        city: city name for all extracts (folder prefix and meta.json 'city').
        arm_length_m: longest arm kept, metres along the road from the junction centre.
        limit: build at most this many networks per city (first by OSM node id).
        force: replace existing network folders of the same names.
        log: progress sink (one line per call).
        jobs: junctions processed at once (threads driving netconvert/polyconvert); default:
            the number of CPUs. The result does not depend on it.
        keep_edge: also build junctions whose arms or building surroundings reach beyond the
            extracts' bounds (recorded in meta.json as ``beyond_extract_bounds``); by default
            they are skipped, since an extract holds only the ways that cross its border.

    Raises:
        InputError: missing or unreadable extract, no qualifying junction, or an output folder
            that is in the way. Nothing is left behind in out_dir then.
    """
    if not extracts:
        raise InputError("no OSM extract given")
    if not (arm_length_m > 0 and math.isfinite(arm_length_m)):
        raise InputError(f"--arm-length must be a positive number of metres, got {arm_length_m}")
    if arm_length_m < MIN_ARM_LENGTH_M:
        raise InputError(f"--arm-length must be at least {MIN_ARM_LENGTH_M:g} m (every arm must "
                         f"hold a vehicle before the junction), got {arm_length_m:g}")
    if limit is not None and limit < 1:
        raise InputError(f"--limit must be at least 1, got {limit}")
    jobs = max(1, jobs or os.cpu_count() or 1)
    out_dir = Path(out_dir)
    groups = _group_extracts(extracts, _clean_city(city) if city is not None else None)
    _check_out_dir(out_dir)
    created_out = not out_dir.exists()
    out_dir.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=_STAGE_PREFIX, dir=out_dir))
    summary = BuildSummary(out_dir=str(out_dir))
    try:
        (stage / "nets").mkdir()
        with tempfile.TemporaryDirectory(prefix="sumo-bireach-netbuild-") as tmp:
            for city_name, files in groups:
                work = Path(tmp) / city_name
                work.mkdir()
                summary.extracts += _build_city(
                    city_name, files, arm_length_m, limit, work, stage / "nets", log, jobs,
                    keep_edge
                )
        names = summary.built
        clashes = [n for n in names if (out_dir / n).exists()]
        if clashes and not force:
            more = f" and {len(clashes) - 1} more" if len(clashes) > 1 else ""
            raise InputError(
                f"network folder {out_dir / clashes[0]} already exists{more} "
                "(use --force to replace)"
            )
        for n in names:
            target = out_dir / n
            if target.exists():
                shutil.rmtree(target)
            os.replace(stage / "nets" / n, target)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        if created_out:
            shutil.rmtree(out_dir, ignore_errors=True)
        raise
    shutil.rmtree(stage, ignore_errors=True)
    return summary
