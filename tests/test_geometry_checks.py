"""Geometry that cannot lie (issue "Hardening, round two"): the valid-geometry checks of SPEC §2 on
hand-made networks with one defect each (built by the real netconvert), on every committed
network, in `networks build` (a skip with its reason) and on load (one line, exit 2); scenarios
that would start the ego inside a conflict zone; short arms; city names with accents.
"""

from __future__ import annotations

import gzip
import json
import re
import subprocess
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from test_hardening import _cli, _one_line_exit_2
from test_netbuild import Osm, build, plus_crossing

from sumo_bireach.config import Config
from sumo_bireach.errors import InputError
from sumo_bireach.netbuild.build import _clean_city
from sumo_bireach.netbuild.osm_input import city_from_filename, slug
from sumo_bireach.network import VEHICLE_WIDTH_M, geometry_violation, load_roadmap
from sumo_bireach.planners.shared.conflicts import GRID_M, zones_for_route
from sumo_bireach.scenario import ego_start_front_s, generate_scenario, start_conflict
from sumo_bireach.sumo_tools import tool_path

ROOT = Path(__file__).resolve().parents[1]
SYNTHETIC = ROOT / "networks" / "synthetic"
COMMITTED = sorted(p for p in (ROOT / "networks").iterdir() if (p / "meta.json").is_file())
ARMS = {"N": (0.0, 100.0), "E": (100.0, 0.0), "S": (0.0, -100.0), "W": (-100.0, 0.0)}


# --- hand-made networks ------------------------------------------------------------------------


def _plus(south: tuple[list[str], list[str]] | None = None,
          south_attrs: str = "") -> tuple[list[str], list[str]]:
    """Nodes and edges of a plain-XML crossing at C, one lane each way on 100 m arms; `south`
    (nodes, edges) replaces the south arm, `south_attrs` go onto its edge S2C."""
    nodes, edges = ['<node id="C" x="0" y="0" type="priority"/>'], []
    for arm, (x, y) in ARMS.items():
        if arm == "S" and south is not None:
            continue
        nodes.append(f'<node id="{arm}" x="{x:g}" y="{y:g}"/>')
        extra = south_attrs if arm == "S" else ""
        edges.append(f'<edge id="{arm}2C" from="{arm}" to="C" numLanes="1"{extra}/>')
        edges.append(f'<edge id="C2{arm}" from="C" to="{arm}" numLanes="1"/>')
    if south is not None:
        nodes, edges = nodes + south[0], edges + south[1]
    return nodes, edges


def _net(folder: Path, nodes: list[str], edges: list[str], connections: str = "",
         shapes: dict[str, str] | None = None) -> Path:
    """A network folder from plain XML through the real netconvert (meta.json: junction C);
    `shapes` then overwrite the shapes of lanes or junctions (by id) in the built network: what
    netconvert would not write itself."""
    folder.mkdir(parents=True)
    (folder / "n.nod.xml").write_text("<nodes>\n" + "\n".join(nodes) + "\n</nodes>\n")
    (folder / "n.edg.xml").write_text("<edges>\n" + "\n".join(edges) + "\n</edges>\n")
    (folder / "n.con.xml").write_text(f"<connections>\n{connections}\n</connections>\n")
    subprocess.run([tool_path("netconvert"), "-n", "n.nod.xml", "-e", "n.edg.xml", "-x",
                    "n.con.xml", "-o", "net.net.xml", "--no-turnarounds",
                    "--offset.disable-normalization"], cwd=folder, check=True,
                   capture_output=True)
    text = (folder / "net.net.xml").read_text()
    for element_id, shape in (shapes or {}).items():
        text, n = re.subn(rf'(<(?:lane|junction) id="{re.escape(element_id)}" [^>]*shape=")'
                          rf'[^"]*"', rf'\g<1>{shape}"', text)
        assert n == 1, element_id
    (folder / "net.net.xml.gz").write_bytes(gzip.compress(text.encode(), mtime=0))
    for name in ("n.nod.xml", "n.edg.xml", "n.con.xml", "net.net.xml"):
        (folder / name).unlink()
    (folder / "meta.json").write_text(json.dumps({"name": folder.name, "junction_id": "C"}))
    return folder


def _one_ways_apart(gap_m: float) -> tuple[list[str], list[str]]:
    """The south arm as two one-way edges whose lanes run `gap_m` apart (two one-way OSM ways
    drawn close together), meeting at the junction."""
    h = gap_m / 2.0
    return ([f'<node id="Si" x="{h:g}" y="-100"/>', f'<node id="So" x="{-h:g}" y="-100"/>'],
            [f'<edge id="S2C" from="Si" to="C" numLanes="1" spreadType="center" '
             f'shape="{h:g},-100 {h:g},-20 0,0"/>',
             f'<edge id="C2S" from="C" to="So" numLanes="1" spreadType="center" '
             f'shape="0,0 {-h:g},-20 {-h:g},-100"/>'])


def close_one_ways(tmp: Path) -> Path:
    return _net(tmp / "close", *_plus(south=_one_ways_apart(1.35)))


def narrow_lane(tmp: Path) -> Path:
    return _net(tmp / "narrow", *_plus(south_attrs=' width="1.5"'))


def wide_lane(tmp: Path) -> Path:
    return _net(tmp / "wide", *_plus(south_attrs=' width="8"'))


def lane_short_of_junction(tmp: Path) -> Path:
    return _net(tmp / "short", *_plus(), shapes={"S2C_0": "1.60,-100.00 1.60,-20.00"})


def lane_away_from_junction(tmp: Path) -> Path:
    return _net(tmp / "away", *_plus(), shapes={"C2S_0": "-1.60,-20.00 -1.60,-100.00"})


def lane_into_junction(tmp: Path) -> Path:
    return _net(tmp / "into", *_plus(), shapes={"S2C_0": "1.60,-100.00 1.60,3.00"})


def junction_crossing_itself(tmp: Path) -> Path:
    """The junction's outline drawn as a bow tie (two of its corners swapped)."""
    return _net(tmp / "bowtie", *_plus(), shapes={
        "C": "-7.20,3.20 -3.20,7.20 3.20,7.20 7.20,3.20 7.20,-3.20 3.20,-7.20 -3.20,-7.20 "
             "-7.20,-3.20 -7.20,3.20".replace("7.20,3.20 7.20,-3.20", "7.20,-3.20 7.20,3.20")})


def arm_curling_back(tmp: Path) -> Path:
    """The south arm leaves the junction and comes back: its far end is 6 m from it."""
    south = (['<node id="S" x="3" y="-14"/>'],
             ['<edge id="S2C" from="S" to="C" numLanes="1" '
              'shape="3,-14 3,-60 -3,-60 -3,-14 0,0"/>'])
    return _net(tmp / "curl", *_plus(south=south))


def conflict_before_stop_line(tmp: Path) -> Path:
    """W -> E dips 20 m south through the junction: it crosses the south approach 12.8 m before
    that one's stop line."""
    return _net(tmp / "cross", *_plus(), connections=(
        '<connection from="W2C" to="C2E" fromLane="0" toLane="0" '
        'shape="-7,-1.6 -3,-20 3,-20 7,-1.6"/>'))


def _scenario_file(tmp: Path, start_front_s_m: float) -> Path:
    """A scenario on the synthetic network: the ego from the south, straight on."""
    path = tmp / "sc.toml"
    path.write_text(f'format = 1\nnetwork = "synthetic"\nnetwork_path = "{SYNTHETIC}"\n'
                    f'[ego]\nmovement = "S2C_0>C2N_0"\nstart_front_s_m = {start_front_s_m}\n'
                    f'speed_mps = 9.0\ngoal_front_s_m = 140.0\n')
    return path


def _plus_osm(tmp: Path, name: str) -> Path:
    osm = Osm()
    plus_crossing(osm)
    return osm.write(tmp / name)


def _close_one_ways_osm(tmp: Path) -> Path:
    """A good crossing (OSM node 2001) and one (node 1) whose south arm is two one-way ways drawn
    1.35 m apart."""
    osm = Osm(bounds_m=(-500, -500, 1500, 500))
    plus_crossing(osm, base=2000, x0=1000)
    c = osm.node(1, 0, 0)
    osm.way(10, [osm.node(2, -150, 0), c, osm.node(3, 150, 0)], highway="residential",
            name="East Street")
    osm.way(11, [c, osm.node(4, 0, 150)], highway="residential", name="North Street")
    osm.way(12, [osm.node(5, 0.675, -150), osm.node(6, 0.675, -30), c], highway="residential",
            oneway="yes", name="South Street")
    osm.way(13, [c, osm.node(7, -0.675, -30), osm.node(8, -0.675, -150)],
            highway="residential", oneway="yes", name="South Street")
    return osm.write(tmp / "close.osm")


# --- every input, one table --------------------------------------------------------------------


def _run(make: Callable[[Path], Path]) -> Callable[[Path], list[str]]:
    return lambda tmp: ["run", str(make(tmp)), "--planner", "naive"]


CASES = [
    ("one-way lanes 1.35 m apart", _run(close_one_ways), 2,
     r"close: invalid geometry: lanes C2S_0 and S2C_0 of different edges are 1\.3\d m apart "
     r"outside the junction"),
    ("lane 1.5 m wide", _run(narrow_lane), 2,
     r"narrow: invalid geometry: lane S2C_0 is 1\.5 m wide \(a traffic lane is 2 to 6 m\)"),
    ("lane 8 m wide", _run(wide_lane), 2, r"wide: invalid geometry: lane S2C_0 is 8 m wide"),
    ("incoming lane ends short of the junction", _run(lane_short_of_junction), 2,
     r"incoming lane S2C_0 ends 12\.80 m away from junction C"),
    ("outgoing lane begins away from the junction", _run(lane_away_from_junction), 2,
     r"outgoing lane C2S_0 begins 12\.80 m away from junction C"),
    ("lane runs into the junction", _run(lane_into_junction), 2,
     r"incoming lane S2C_0 runs 10\.\d\d m inside junction C"),
    ("junction outline crosses itself", _run(junction_crossing_itself), 2,
     r"bowtie: invalid geometry: the outline of junction C is not a simple polygon "
     r"\(Self-intersection\[5\.97 0\.00\]\)"),
    ("arm curls back to the junction", _run(arm_curling_back), 2,
     r"incoming lane S2C_0 does not lead away from junction C: its far end is 6\.\d\d m"),
    ("conflict before the stop line", _run(conflict_before_stop_line), 2,
     r"movement S2C_0>C2\w_0 has no stop line before its conflict with movement W2C_0>C2E_0: "
     r"that one passes 0\.00 m from its path 12\.80 m before the stop line"),
    ("scenario file: ego starts in a merge zone",
     lambda tmp: ["run", str(_scenario_file(tmp, 120.0)), "--planner", "naive"], 2,
     r"scenario: ego\.start_front_s_m = 120 is inside a conflict zone with movement "
     r"E2C_0>C2N_0 of network synthetic"),
    ("generated start inside a conflict zone (vehicles wider than half the road)",
     lambda tmp: ["run", str(SYNTHETIC), "--planner", "naive", "--set", "ego.width_m=3.4",
                  "--set", "traffic.width_m=3.8"], 2,
     r"network synthetic: movement S2C_0>C2E_0: the ego would start inside a conflict zone "
     r"with movement E2C_0>C2S_0 \(50\.00 m before its stop line\)"),
    ("networks build skips one-way ways 1.35 m apart",
     lambda tmp: ["networks", "build", str(_close_one_ways_osm(tmp)), "-o", str(tmp / "out")], 0,
     r"^  1: invalid geometry: lanes 12_0 and 13_0 of different edges are 1\.35 m apart"),
    ("networks build --arm-length 20 says where the ego starts",
     lambda tmp: ["networks", "build", str(_plus_osm(tmp, "plus.osm")), "-o", str(tmp / "out"),
                  "--arm-length", "20"], 0,
     r"^warning: --arm-length 20 cut arms shorter than the ego's start, 50 m before the stop "
     r"line: there it starts 5 m after the arm's start instead"),
    ("networks build --city with an accent",
     lambda tmp: ["networks", "build", str(_plus_osm(tmp, "plus.osm")), "-o", str(tmp / "out"),
                  "--city", "Hälsinki city"], 0, r"^halsinki-city: 1 networks built$"),
    ("networks build: a city from an accented file name",
     lambda tmp: ["networks", "build", str(_plus_osm(tmp, "Hälsinki city.osm")), "-o",
                  str(tmp / "out")], 0, r"^Hälsinki city\.osm \(halsinki\): found 1"),
]


@pytest.mark.sumo
@pytest.mark.parametrize("argv_of, code, pattern", [c[1:] for c in CASES],
                         ids=[c[0] for c in CASES])
def test_every_geometry_input(tmp_path, argv_of, code, pattern):
    """Bad geometry is one line and exit 2 before any work; a build says what it skipped or
    warns, and exits 0."""
    p = _cli(*argv_of(tmp_path))
    if code == 2:
        _one_line_exit_2(p, pattern)
        assert "network " not in p.stdout  # no result row: nothing ran
    else:
        assert p.returncode == code, p.stderr
        assert any(re.search(pattern, line) for line in p.stdout.splitlines()), p.stdout
        assert "Traceback" not in p.stderr


# --- the rules, one by one ---------------------------------------------------------------------


@pytest.mark.sumo
def test_lanes_a_vehicle_width_apart_are_valid_and_closer_are_not(tmp_path):
    """The overlap rule is the vehicles' (SPEC §2: an ego there would start inside a conflict
    zone): two one-way lanes 2.0 m apart hold two 1.8 m cars, 1.6 m apart do not."""
    apart = _net(tmp_path / "apart", *_plus(south=_one_ways_apart(2.0)))
    rm = load_roadmap(apart)
    assert geometry_violation(rm) is None
    with pytest.raises(InputError, match=r"lanes C2S_0 and S2C_0 .* 1\.6\d m apart"):
        load_roadmap(_net(tmp_path / "close", *_plus(south=_one_ways_apart(1.6))))
    assert VEHICLE_WIDTH_M == Config().ego.width_m == Config().traffic.width_m


def test_every_committed_network_passes_and_every_ego_start_is_clear(cfg):
    """SPEC §2 on the committed set: every network loads (the check runs on load), and on every
    approach the ego's start (SPEC §3) lies outside every conflict zone."""
    for folder in COMMITTED:
        rm = load_roadmap(folder, cfg.world)
        assert geometry_violation(rm) is None, folder.name
        for edge in rm.incoming_edges:
            for m in rm.edge_movements(edge).values():
                start = ego_start_front_s(m, cfg.ego)
                assert start_conflict(rm, m, start, cfg) is None, (folder.name, m.movement_id)


@pytest.mark.unit
def test_start_conflict_agrees_with_the_planners_conflict_zones(rm, cfg):
    """The scenario's test of a start (scenario.py may not import planners) says 'inside' where
    the planners' zones hold the ego's centre, on every route of the synthetic network, at
    every metre of its normal lanes (one grid step of slack at the zones' borders)."""
    ego, tr = cfg.ego, cfg.traffic
    checked = inside = 0
    for route in rm.movements.values():
        zones = zones_for_route(rm, route, ego.length_m, ego.width_m, tr.length_m, tr.width_m)
        centres = np.concatenate([z.ego_s for z in zones]) if zones else np.zeros(0)
        for front in np.arange(ego.length_m, route.length, 1.0):
            near = np.abs(centres - (front - 0.5 * ego.length_m))
            if near.size and GRID_M / 2 < near.min() < 1.5 * GRID_M:
                continue  # at a zone's border the two grids may differ by one step
            in_zone = bool(near.size and near.min() <= GRID_M / 2)
            assert (start_conflict(rm, route, front, cfg) is not None) == in_zone, \
                (route.movement_id, front)
            checked += 1
            inside += in_zone
    assert checked > 1000 and inside > 100


@pytest.mark.unit
def test_generated_scenarios_on_the_synthetic_network_are_unchanged(rm, cfg):
    """The check refuses only what it must: the first scenarios keep their start (50 m before
    the stop line), and a wide ego is refused naming the network and the movement."""
    for i in range(20):
        sc = generate_scenario(rm, 0, i, cfg)
        assert sc.ego.start_front_s_m == pytest.approx(rm.movements[sc.ego.movement_id].stop_s
                                                       - 50.0)
    wide = cfg.merged({"ego": {"width_m": 3.4}, "traffic": {"width_m": 3.8}})
    with pytest.raises(InputError, match=r"^network synthetic: movement \S+: the ego would "
                                         r"start inside a conflict zone with movement \S+"):
        generate_scenario(rm, 0, 0, wide)


@pytest.mark.sumo
def test_build_skips_a_junction_with_one_way_ways_drawn_close(tmp_path):
    """The issue's junction: two one-way OSM ways 1.35 m apart. The build skips it with the
    reason, builds the good one beside it, and writes nothing for the skipped one."""
    out = tmp_path / "out"
    summary = build([_close_one_ways_osm(tmp_path)], out)
    assert summary.built == ["close-2001"]
    ((label, reason),) = summary.skipped
    assert label == "1" and reason.startswith("invalid geometry: lanes 12_0 and 13_0 of "
                                              "different edges are 1.35 m apart")
    assert sorted(p.name for p in out.iterdir()) == ["close-2001"]
    load_roadmap(out / "close-2001")  # what it kept passes the check on load


@pytest.mark.sumo
def test_arms_cut_short_are_said_in_the_summary_and_meta(tmp_path):
    """--arm-length 20 builds arms of ~13 m: the summary warns, meta.json says where the ego
    starts on each of them, and that is where generated scenarios start it. The default arm
    length writes no such key."""
    src = _plus_osm(tmp_path, "plus.osm")
    summary = build([src], tmp_path / "short", arm_length_m=20.0)
    meta = json.loads((tmp_path / "short" / "plus-1" / "meta.json").read_text())
    starts = meta["short_arms"]["ego_start_before_stop_m"]
    assert sorted(starts) == sorted(a["incoming_edge"] for a in meta["arms"])
    assert all(5.0 < v < 15.0 for v in starts.values())
    assert "warning: --arm-length 20 cut arms" in summary.format()
    assert re.search(r"plus-1: on 4 arms the ego starts [\d.]+ m before the stop line",
                     summary.format())
    rm = load_roadmap(tmp_path / "short" / "plus-1")
    cfg = Config()
    for i in range(8):
        sc = generate_scenario(rm, 0, i, cfg)
        m = rm.movements[sc.ego.movement_id]
        assert m.stop_s - sc.ego.start_front_s_m == pytest.approx(starts[m.from_edge], abs=0.01)
    full = build([src], tmp_path / "full")
    assert "short_arms" not in json.loads((tmp_path / "full" / "plus-1" / "meta.json")
                                          .read_text())
    assert "warning" not in full.format()


@pytest.mark.unit
@pytest.mark.parametrize("name, expected", [
    ("Hälsinki city", "halsinki-city"), ("São Paulo", "sao-paulo"), ("Straße", "strasse"),
    ("Łódź", "lodz"), ("İstanbul", "istanbul"), ("Москва", "москва"),
    ("  Test City  ", "test-city"), ("austin", "austin"), ("!!!", ""),
])
def test_city_slug_keeps_letters(name, expected):
    assert slug(name) == expected


@pytest.mark.unit
def test_city_names_from_files_and_the_option():
    assert city_from_filename("Hälsinki city.osm.pbf") == "halsinki"
    assert city_from_filename("Zürich-altstadt.osm.gz") == "zurich"
    assert city_from_filename("austin-downtown-south.osm.gz") == "austin"
    assert city_from_filename("!!.osm") == "osm"
    assert _clean_city("Hälsinki city") == "halsinki-city"
    with pytest.raises(InputError, match="needs letters or digits"):
        _clean_city("!!!")
