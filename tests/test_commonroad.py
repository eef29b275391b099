"""The CommonRoad export: written with commonroad-io, read back with commonroad-io's own reader,
it gives our geometry (lanes, buildings, trajectories, the ego's start and goal) within a
centimetre, the others' trajectories are what SUMO drives, and the same inputs give the same
bytes. The command line: the one-file and sweep forms, and bad input refused whole."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path

import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon

from sumo_bireach import __version__
from sumo_bireach.config import Config
from sumo_bireach.network import RoadMap, load_roadmap
from sumo_bireach.scenario import Scenario, generate_scenario

pytest.importorskip("commonroad")
from commonroad.common.file_reader import CommonRoadFileReader  # noqa: E402
from commonroad.common.file_writer import CommonRoadFileWriter  # noqa: E402
from commonroad.scenario.state import InitialState  # noqa: E402

from sumo_bireach.interop.commonroad import (  # noqa: E402
    CommonRoadExport,
    build_export,
    ego_start,
    exported_lanes,
    lane_bounds,
    lane_successors,
    polygon_parts,
    vehicle_trajectory,
    xml_text,
)

ROOT = Path(__file__).resolve().parents[1]
NETWORKS = ROOT / "networks"
TOL_M = 0.01  # the "within centimetres"
# (network, scenario index): the synthetic junction (five others, every direction), two lanes
# per edge and a departure 2.5 s in (Austin), and a junction cluster with 90-degree kinks in its
# lanes and an ego turning left (Helsinki)
CASES = [("synthetic", 5), ("austin-152393442", 2), ("helsinki-25413717", 4)]


@dataclass
class ReadBack:
    rm: RoadMap
    sc: Scenario
    config: Config
    export: CommonRoadExport
    path: Path
    scenario: object  # commonroad's Scenario, as its reader made it
    problems: object


def _read_back(tmp: Path, network: str, index: int, config: Config, seed: int = 0) -> ReadBack:
    rm = load_roadmap(NETWORKS / network, config.world)
    sc = generate_scenario(rm, seed, index, config)
    export = build_export(rm, sc, config)
    path = tmp / f"{network}-{index}.xml"
    path.write_text(xml_text(export))
    scenario, problems = CommonRoadFileReader(str(path)).open()
    return ReadBack(rm, sc, config, export, path, scenario, problems)


@pytest.fixture(scope="module", params=CASES, ids=[c[0] for c in CASES])
def case(request, tmp_path_factory) -> ReadBack:
    network, index = request.param
    return _read_back(tmp_path_factory.mktemp("cr"), network, index, Config())


def _lane_of(case: ReadBack) -> dict[int, str]:
    return {cid: lane_id for lane_id, cid in case.export.ids.lanelets.items()}


# --- the lanelet network ------------------------------------------------------------------------


@pytest.mark.unit
def test_every_used_lane_is_a_lanelet_with_our_centre_line(case):
    lanelets = {ll.lanelet_id: ll for ll in case.scenario.lanelet_network.lanelets}
    assert set(_lane_of(case).values()) == set(exported_lanes(case.rm))
    assert set(lanelets) == set(case.export.ids.lanelets.values())
    for lane_id, cid in case.export.ids.lanelets.items():
        centre = lanelets[cid].center_vertices  # the reader's: the mean of the two bounds
        ours = case.rm.lanes[lane_id].path.points
        assert centre.shape == ours.shape, lane_id
        assert np.abs(centre - ours).max() < TOL_M, lane_id


@pytest.mark.unit
def test_bounds_run_half_a_width_left_and_right_of_every_centre_segment(case):
    """Each bound segment is its centre segment moved width/2 to the left (left bound) or the
    right (right bound) of the driving direction; the lanelet is a simple polygon."""
    lanelets = {ll.lanelet_id: ll for ll in case.scenario.lanelet_network.lanelets}
    for lane_id, cid in case.export.ids.lanelets.items():
        lane, ll = case.rm.lanes[lane_id], lanelets[cid]
        c = lane.path.points
        t = np.diff(c, axis=0)
        t /= np.hypot(t[:, 0], t[:, 1])[:, None]
        n = np.stack([-t[:, 1], t[:, 0]], axis=1)  # left of the driving direction
        for bound, sign in ((ll.left_vertices, 1.0), (ll.right_vertices, -1.0)):
            for end in (0, 1):  # both ends of every segment
                off = np.einsum("ij,ij->i", bound[end:len(bound) - 1 + end] - c[:-1], n)
                assert np.abs(off - sign * lane.width_m / 2).max() < TOL_M, (lane_id, sign)
        assert ll.polygon.shapely_object.is_valid, lane_id


@pytest.mark.unit
def test_successors_and_predecessors_are_our_lane_chains(case):
    lane_of = _lane_of(case)
    ids = case.export.ids.lanelets
    succ = lane_successors(case.rm)
    pred: dict[str, set[str]] = {lid: set() for lid in succ}
    for a, nexts in succ.items():
        for b in nexts:
            pred[b].add(a)
    for ll in case.scenario.lanelet_network.lanelets:
        lane_id = lane_of[ll.lanelet_id]
        assert {lane_of[i] for i in ll.successor} == set(succ[lane_id]), lane_id
        assert {lane_of[i] for i in ll.predecessor} == pred[lane_id], lane_id
    # and every movement is a connected chain of lanelets
    for m in case.rm.movements.values():
        for a, b in pairwise(m.lanes):
            assert ids[b] in case.scenario.lanelet_network.find_lanelet_by_id(ids[a]).successor


@pytest.mark.unit
def test_neighbours_types_and_the_intersection(case):
    lane_of = _lane_of(case)
    net = case.scenario.lanelet_network
    for ll in net.lanelets:
        lane = case.rm.lanes[lane_of[ll.lanelet_id]]
        assert {t.value for t in ll.lanelet_type} == (
            {"urban", "intersection"} if lane.internal else {"urban"})
        if ll.adj_left is not None:  # SUMO's lane index + 1 of the same edge
            left = case.rm.lanes[lane_of[ll.adj_left]]
            assert ll.adj_left_same_direction and left.edge_id == lane.edge_id
            assert int(left.lane_id.rsplit("_", 1)[1]) == int(lane.lane_id.rsplit("_", 1)[1]) + 1
            assert net.find_lanelet_by_id(ll.adj_left).adj_right == ll.lanelet_id
    (inter,) = net.intersections
    assert inter.intersection_id == case.export.ids.intersection
    by_id = {inc.incoming_id: inc for inc in inter.incomings}
    for edge, inc_id in case.export.ids.incomings.items():
        inc = by_id[inc_id]
        moves = case.rm.movements_from(edge)
        assert {lane_of[i] for i in inc.incoming_lanelets} == {
            m.movement_id.split(">")[0] for m in moves}
        for direction, got in (("right", inc.outgoing_right), ("straight", inc.outgoing_straight),
                               ("left", inc.outgoing_left)):
            want = {m.lanes[m.lanes.index(m.movement_id.split(">")[0]) + 1] for m in moves
                    if m.direction == direction}
            assert {lane_of[i] for i in got} == want, (edge, direction)
    if case.rm.name == "austin-152393442":  # an edge of two lanes: neighbours
        assert any(ll.adj_left is not None for ll in net.lanelets)


# --- buildings ----------------------------------------------------------------------------------


def _same_ring(got: Polygon, ours: Polygon) -> float:
    """The farthest a vertex of one ring lies from the nearest vertex of the other (m)."""
    a = np.array(got.exterior.coords)[:-1]
    b = np.array(ours.exterior.coords)[:-1]
    assert len(a) == len(b)
    d = np.hypot(*(a[:, None, :] - b[None, :, :]).transpose(2, 0, 1))
    return float(max(d.min(axis=1).max(), d.min(axis=0).max()))


@pytest.mark.unit
def test_buildings_are_our_occluder_polygons(case):
    """Environment obstacles of type building (CommonRoad's schema allows buildings nowhere
    else): every vertex within 1 cm, areas within 1 cm times the perimeter."""
    parts = polygon_parts(case.rm.occluders)
    assert len(parts) == len(case.export.ids.buildings) > 0
    for poly, oid in zip(parts, case.export.ids.buildings, strict=True):
        ob = case.scenario.obstacle_by_id(oid)
        assert ob.obstacle_type.value == "building" and ob.obstacle_role.value == "environment"
        got = ob.occupancy.polygon
        assert _same_ring(got, poly) < TOL_M
        assert abs(got.area - poly.area) < TOL_M * poly.length
    union = shapely.union_all([case.scenario.obstacle_by_id(i).occupancy.polygon
                               for i in case.export.ids.buildings])
    assert union.symmetric_difference(case.rm.occluders).area < TOL_M * case.rm.occluders.length


@pytest.mark.unit
def test_osm_buildings_with_courtyards_are_cut_into_rings(tmp_path):
    """OSM footprints may have holes (Helsinki's courtyards); a CommonRoad polygon is one ring,
    so they are cut, and the pieces cover the footprints exactly."""
    config = Config().merged({"world": {"occluders": "osm"}})
    rb = _read_back(tmp_path, "helsinki-1380510464", 0, config)
    holes = sum(len(g.interiors) for g in rb.rm.occluders.geoms)
    assert holes > 0
    got = [rb.scenario.obstacle_by_id(i).occupancy.polygon for i in rb.export.ids.buildings]
    assert all(not g.interiors for g in got)
    assert len(got) > len(rb.rm.occluders.geoms)
    assert abs(sum(g.area for g in got) - rb.rm.occluders.area) < TOL_M * rb.rm.occluders.length
    outline = TOL_M * rb.rm.occluders.length  # a centimetre along every edge
    assert shapely.union_all(got).symmetric_difference(rb.rm.occluders).area < outline
    for g, part in zip(got, polygon_parts(rb.rm.occluders), strict=True):
        assert _same_ring(g, part) < TOL_M


@pytest.mark.unit
def test_polygon_parts_and_lane_bounds_by_hand():
    ring = Polygon([(0, 0), (10, 0), (10, 10), (0, 10)], [[(4, 4), (6, 4), (6, 6), (4, 6)]])
    parts = polygon_parts(ring)
    assert len(parts) == 2 and all(not p.interiors for p in parts)
    assert sum(p.area for p in parts) == pytest.approx(96.0)
    # an L: east 10 m, then north 10 m; a 3 m lane: the left bound is north/west of it
    left, right = lane_bounds(np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]]), 3.0)
    assert np.allclose(left, [[0, 1.5], [8.5, 1.5], [8.5, 10]])
    assert np.allclose(right, [[0, -1.5], [11.5, -1.5], [11.5, 10]])


# --- the other vehicles -------------------------------------------------------------------------


@pytest.mark.unit
def test_trajectories_are_the_constant_speed_plan(case):
    """Every state from the departure step on: the front (centre plus half a length along the
    heading) is on the movement where constant speed puts it, d = d0 + v (t - t_depart) in
    SUMO's lane units; the centre and heading are the closed form's; no state after SUMO
    would have removed the vehicle (its front within 0.1 m of the route's end)."""
    dt = case.config.sim.step_s
    length = case.config.traffic.length_m
    assert case.scenario.dt == pytest.approx(dt)
    for o in case.sc.others:
        mv = case.rm.movements[o.movement_id]
        ob = case.scenario.obstacle_by_id(case.export.ids.vehicles[o.vehicle_id])
        assert ob.obstacle_type.value == "car"
        assert (ob.obstacle_shape.length, ob.obstacle_shape.width) == (
            length, case.config.traffic.width_m)
        ks, centre, heading = vehicle_trajectory(mv, o, length, dt)
        assert ks[0] == round(o.depart_s / dt) and ob.initial_state.time_step == ks[0]
        assert ob.state_at_time(int(ks[-1]) + 1) is None
        d0 = float(mv.sumo_distance(o.depart_front_s_m))
        d_last = d0 + o.speed_mps * (ks[-1] * dt - o.depart_s)
        assert mv.sumo_length - 0.1 - o.speed_mps * dt <= d_last < mv.sumo_length - 0.1
        for k, c, h in zip(ks, centre, heading, strict=True):
            st = ob.state_at_time(int(k))
            assert math.hypot(*(st.position - c)) < TOL_M
            assert abs(st.orientation - h) < 1e-3
            assert st.velocity == pytest.approx(o.speed_mps, abs=1e-4)
            s_front = float(mv.s_of_sumo_distance(d0 + o.speed_mps * (k * dt - o.depart_s)))
            front = st.position + 0.5 * length * np.array([math.cos(st.orientation),
                                                           math.sin(st.orientation)])
            assert math.hypot(*(front - mv.path.xy(s_front))) < TOL_M


@pytest.mark.sumo
@pytest.mark.parametrize("network,index", [("synthetic", 5), ("austin-152393442", 2),
                                           ("helsinki-25413717", 3), ("austin-152456593", 0)])
def test_trajectories_are_what_sumo_drives(network, index, tmp_path):
    """The strongest check: SUMO with constant traffic (speed mode 0), every step until every
    other has left: each other's centre and heading as SUMO reports them against the exported
    state of that step, and the same vehicles present at every step.

    Measured when this test was written (these four scenarios, and 50 more on 25 networks): the
    closed form and SUMO differ by less than 1 micrometre, so the file differs by what
    commonroad-io's writer cuts off, at most 0.14 mm (4 decimals: 0.1 mm per coordinate). We
    assert 1 mm: ten times that cut, ten times tighter than the issue's centimetre, and failed by
    every error of the kinematics tried: SUMO's lane-length units ignored (5 mm on the synthetic
    network, up to 3.8 m on the committed ones: austin-152456593 is here for that), the heading
    taken from the lane's geometry instead of SUMO's back point (1.8 mm), one step late (0.4 to
    1.2 m), the arrival 0.1 m before the route's end ignored (a vehicle one step too many). The
    ego's exported start is checked against SUMO's at t = 0 too."""
    from sumo_bireach.sim.session import SumoSession

    config = Config()
    rb = _read_back(tmp_path, network, index, config)
    dt = config.sim.step_s
    obstacles = {vid: rb.scenario.obstacle_by_id(oid)
                 for vid, oid in rb.export.ids.vehicles.items()}
    worst, compared = 0.0, 0
    with SumoSession(rb.sc, rb.rm, config) as session:
        snap = session.step()
        while snap.ego is None:
            snap = session.step()
        start = rb.problems.find_planning_problem_by_id(rb.export.ids.planning_problem)
        assert math.hypot(start.initial_state.position[0] - snap.ego.x_m,
                          start.initial_state.position[1] - snap.ego.y_m) < 1e-3
        assert abs(start.initial_state.orientation - snap.ego.heading_rad) < 1e-3
        for _ in range(int(config.sim.timeout_s / dt)):
            k = int(round(snap.t_s / dt))
            present = {v.vehicle_id for v in snap.others}
            expected = {vid for vid, ob in obstacles.items() if ob.state_at_time(k) is not None}
            assert present == expected, k
            for v in snap.others:
                st = obstacles[v.vehicle_id].state_at_time(k)
                err = math.hypot(st.position[0] - v.x_m, st.position[1] - v.y_m)
                worst = max(worst, err)
                compared += 1
                turn = (st.orientation - v.heading_rad + math.pi) % (2 * math.pi) - math.pi
                assert abs(turn) < 1e-3, (v.vehicle_id, k)
            if not present and k > max(ob.initial_state.time_step for ob in obstacles.values()):
                break
            snap = session.step()
    assert compared > 100
    assert worst < 1e-3, worst


# --- the planning problem, ids, metadata ------------------------------------------------------


@pytest.mark.unit
def test_planning_problem_is_the_egos_start_and_goal(case):
    (problem,) = case.problems.planning_problem_dict.values()
    assert problem.planning_problem_id == case.export.ids.planning_problem
    route = case.rm.movements[case.sc.ego.movement_id]
    length = case.config.ego.length_m
    centre, heading = ego_start(route, case.sc.ego, length)
    init = problem.initial_state
    assert init.time_step == 0 and math.hypot(*(init.position - centre)) < TOL_M
    assert init.orientation == pytest.approx(heading, abs=1e-3)
    assert init.velocity == case.sc.ego.speed_mps
    assert init.yaw_rate == 0.0 and init.slip_angle == 0.0
    (goal,) = problem.goal.state_list
    n_steps = round(case.config.sim.timeout_s / case.config.sim.step_s)
    assert (goal.time_step.start, goal.time_step.end) == (0, n_steps)

    def ego_at(front_s: float, step: int) -> InitialState:
        c, h = route.path.vehicle_pose(front_s - 0.5 * length, length)
        return InitialState(time_step=step, position=c, orientation=float(h), velocity=9.0,
                            acceleration=0.0, yaw_rate=0.0, slip_angle=0.0)

    g = case.sc.ego.goal_front_s_m
    assert problem.goal.is_reached(ego_at(g + 0.05, 100))  # its front just reached the goal
    assert problem.goal.is_reached(ego_at(g + 0.9 * length, n_steps))
    assert not problem.goal.is_reached(ego_at(g - 0.3, 100))  # not yet
    assert not problem.goal.is_reached(ego_at(g + 0.05, n_steps + 1))  # after the timeout


@pytest.mark.unit
def test_ids_metadata_and_schema(case):
    ids = case.export.ids
    every = (list(ids.lanelets.values()) + [ids.intersection] + list(ids.incomings.values())
             + list(ids.buildings) + list(ids.vehicles.values()) + [ids.planning_problem])
    assert sorted(every) == list(range(1, len(every) + 1))  # unique, from 1, in this order
    sid = case.scenario.scenario_id
    country = {"synthetic": "ZAM", "austin": "USA", "helsinki": "FIN"}[case.rm.name.split("-")[0]]
    assert sid.country_id == country
    assert (sid.configuration_id, sid.obstacle_behavior, sid.prediction_id) == (
        case.sc.index + 1, "T", case.sc.root_seed + 1)
    assert str(sid) == case.export.benchmark_id
    if country != "ZAM":
        assert sid.map_name == {"USA": "Austin", "FIN": "Helsinki"}[country]
        assert sid.map_id == case.rm.meta["osm_node_id"]
        loc = case.scenario.lanelet_network.location
        assert (loc.gps_latitude, loc.gps_longitude) == (case.rm.meta["lat"],
                                                          case.rm.meta["lon"])
        assert loc.geo_name_id in (4671654, 658225)
    info = case.scenario.file_information
    for part in (f"sumo-bireach {__version__}", f"network {case.rm.name}",
                 f"root seed {case.sc.root_seed}", f"index {case.sc.index}",
                 f"config hash {case.config.hash()}"):
        assert part in info.source
    assert info.author == f"sumo-bireach {__version__}"
    assert {t.value for t in case.scenario.tags} >= {"intersection", "urban"}
    text = case.path.read_text()
    late = [o for o in case.sc.others if o.depart_s > 0]
    assert CommonRoadFileWriter.check_validity_of_commonroad_file(text.encode()) == (not late)
    # the one thing the 2020a schema bundled with commonroad-io refuses: an obstacle whose
    # initial state is not at time 0 (a vehicle that enters later, here 2.5 s in)
    errors = _schema_errors(text)
    assert len(errors) == len(late)
    assert all("'exact'" in e and "greater than the maximum value allowed ('0')" in e
               for e in errors), errors
    # the comment before each lanelet names its SUMO lane
    for lane_id, cid in ids.lanelets.items():
        assert f'<!-- lanelet {cid}: SUMO lane {lane_id} (' in text


def _schema_errors(text: str) -> list[str]:
    import commonroad
    from lxml import etree

    xsd = Path(commonroad.__file__).parent / "common/xml_definition_files/XML_commonRoad_XSD.xsd"
    schema = etree.XMLSchema(etree.parse(str(xsd)))
    schema.validate(etree.fromstring(text.encode()))
    return [e.message for e in schema.error_log]


@pytest.mark.unit
def test_the_config_is_followed(tmp_path):
    """A run's config shapes the export: the step (CommonRoad's dt and the states' spacing),
    the others' size, the timeout of the goal."""
    config = Config().merged({"sim": {"step_s": 0.2, "timeout_s": 30.0},
                              "traffic": {"length_m": 5.0, "width_m": 2.0}})
    rb = _read_back(tmp_path, "synthetic", 5, config)
    assert rb.scenario.dt == pytest.approx(0.2)
    ob = rb.scenario.obstacle_by_id(next(iter(rb.export.ids.vehicles.values())))
    assert (ob.obstacle_shape.length, ob.obstacle_shape.width) == (5.0, 2.0)
    o = rb.sc.others[0]
    a, b = ob.state_at_time(1), ob.state_at_time(2)
    assert math.hypot(*(b.position - a.position)) == pytest.approx(o.speed_mps * 0.2, abs=0.05)
    (problem,) = rb.problems.planning_problem_dict.values()
    assert problem.goal.state_list[0].time_step.end == 150


# --- reproducible bytes, the command line ------------------------------------------------------


def _cli(*args: str, env: dict | None = None, cwd: Path | None = None):
    return subprocess.run([sys.executable, "-m", "sumo_bireach.cli", "export-commonroad", *args],
                          capture_output=True, text=True, timeout=300, env=env, cwd=cwd)


@pytest.mark.unit
def test_the_exact_form_writes_one_file_and_the_same_bytes_every_time(tmp_path):
    """Two processes with different string hashes (commonroad-io writes some sets of enums in
    hash order) give byte-identical files, and the date is not today's but fixed."""
    net = str(NETWORKS / "austin-152393442")
    outs = []
    for seed in ("1", "2"):
        out = tmp_path / f"s{seed}.xml"
        p = _cli(net, "--seed", "3", "--index", "2", "-o", str(out),
                 env={**os.environ, "PYTHONHASHSEED": seed})
        assert p.returncode == 0, p.stderr
        assert p.stdout.startswith(f"wrote {out}  USA_Austin-152393442_3_T-4 "
                                   "(austin-152393442, root seed 3, index 2): ")
        outs.append(out.read_bytes())
    assert outs[0] == outs[1]
    assert b'date="2026-12-18"' in outs[0]
    rm = load_roadmap(net, Config().world)
    assert xml_text(build_export(rm, generate_scenario(rm, 3, 2, Config()), Config())).encode(
        "utf-8") == outs[0]


@pytest.mark.unit
def test_bad_input_exits_2_with_one_line_and_leaves_nothing(tmp_path):
    syn = str(NETWORKS / "synthetic")
    out = tmp_path / "x.xml"
    cases = [
        ((str(tmp_path / "nowhere"), "-o", str(out)), "network folder not found"),
        ((syn, "--index", "-1", "-o", str(out)), "--index: must be a non-negative integer"),
        ((syn, "--seed", "-1", "-o", str(out)), "--seed: must be a non-negative integer"),
        ((str(NETWORKS), "-o", str(out)), "not a network folder (no meta.json); for a folder"),
        ((syn, syn, "-o", str(out)), "one NETWORK per file"),
        ((syn, "-o", str(tmp_path)), "is a folder, expected a file"),
        ((syn, "-o", "/proc/x.xml"), "cannot write in /proc"),
        ((syn, "--set", "sim.step_s=0", "-o", str(out)), "config sim.step_s"),
        ((syn, "--scenarios", "0", "-o", str(tmp_path / "d")), "--scenarios: must be at least 1"),
        ((syn, "--scenarios", "2", "--index", "1", "-o", str(tmp_path / "d")),
         "--index and --scenarios exclude each other"),
    ]
    for args, message in cases:
        p = _cli(*args)
        assert p.returncode == 2, (args, p.stderr)
        assert message in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr
        assert p.stdout == ""
    assert sorted(tmp_path.iterdir()) == []
    # an existing file is replaced only with --force
    out.write_text("mine")
    p = _cli(syn, "-o", str(out))
    assert p.returncode == 2 and "exists (use --force to replace it)" in p.stderr
    assert out.read_text() == "mine"
    assert _cli(syn, "-o", str(out), "--force").returncode == 0
    assert out.read_text().startswith("<?xml")


@pytest.mark.unit
def test_reacting_traffic_is_not_exported_and_the_command_says_so(tmp_path):
    out = tmp_path / "x.xml"
    p = _cli(str(NETWORKS / "synthetic"), "--set", "traffic.model=sumo", "-o", str(out))
    assert p.returncode == 0, p.stderr
    assert "reacting traffic is not exported" in p.stderr
    scenario, _ = CommonRoadFileReader(str(out)).open()
    assert f"config hash {Config().merged({'traffic': {'model': 'sumo'}}).hash()}" in \
        scenario.file_information.source


@pytest.mark.unit
def test_without_commonroad_io_the_command_says_how_to_install_it(tmp_path):
    out = tmp_path / "x.xml"
    code = ("import sys; sys.modules['commonroad'] = None\n"
            "from sumo_bireach.cli import main\n"
            f"sys.exit(main(['export-commonroad', {str(NETWORKS / 'synthetic')!r}, '-o', "
            f"{str(out)!r}]))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    assert "needs commonroad-io, which is not installed: pip install " \
           "'sumo-bireach[commonroad]'" in p.stderr
    assert not out.exists()


@pytest.mark.unit
def test_the_sweep_form_writes_n_files_per_network_named_by_benchmark_id(tmp_path):
    out = tmp_path / "cr"
    nets = [str(NETWORKS / "synthetic"), str(NETWORKS / "helsinki-25291537")]
    p = _cli(*nets, "--seed", "1", "--scenarios", "3", "-o", str(out))
    assert p.returncode == 0, p.stderr
    names = sorted(f.name for f in out.iterdir())
    assert names == sorted([f"ZAM_Synthetic-1_{i}_T-2.xml" for i in (1, 2, 3)]
                           + [f"FIN_Helsinki-25291537_{i}_T-2.xml" for i in (1, 2, 3)])
    assert p.stdout.strip().splitlines()[-1] == f"6 CommonRoad files in {out}"
    scenario, _ = CommonRoadFileReader(str(out / "ZAM_Synthetic-1_3_T-2.xml")).open()
    assert "root seed 1, index 2" in scenario.file_information.source
    # a rerun refuses to overwrite, naming a file, and writes nothing; --force replaces them
    before = {f: f.stat().st_mtime_ns for f in out.iterdir()}
    p = _cli(*nets, "--seed", "1", "--scenarios", "3", "-o", str(out))
    assert p.returncode == 2 and "exists (and 5 more) (use --force" in p.stderr
    assert {f: f.stat().st_mtime_ns for f in out.iterdir()} == before
    # a folder of networks whose scenarios cannot all be drawn writes nothing
    bad = tmp_path / "bad"
    p = _cli(*nets, str(tmp_path / "missing"), "--scenarios", "1", "-o", str(bad))
    assert p.returncode == 2 and "not found" in p.stderr and not bad.exists()
