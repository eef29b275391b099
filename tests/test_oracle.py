"""The exact oracle: its model is SUMO's kinematics, its search is conservative, and it finds
the right crossing in closed-form cases (go before, wait behind, neither)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from oracle_invariants import check_oracle_invariants

from sumo_bireach.config import Config
from sumo_bireach.geometry.footprint import (
    pairwise_overlap,
    rect_pairs_overlap,
    rectangle_corners,
)
from sumo_bireach.network import load_roadmap
from sumo_bireach.planners.shared.st_search import (
    known_others,
    obstacles,
    plan_from,
    replay,
    search_settings,
)
from sumo_bireach.runner.episode.feasibility import compute_feasibility, scenario_plan
from sumo_bireach.runner.episode.loop import run_episode, scenario_truth
from sumo_bireach.scenario import EgoSpec, OtherSpec, Scenario, generate_scenario
from sumo_bireach.sim.session import SumoSession

ROOT = Path(__file__).resolve().parents[1]

EGO = "S2C_0>C2N_0"  # synthetic: northbound along x = 1.75, y = -105 + s
CROSS = "W2C_0>C2E_0"  # eastbound along y = -1.75, x = -105 + s


@pytest.mark.unit
def test_rectangle_overlap_is_the_separating_axis_test():
    rng = np.random.default_rng(3)
    k = 20000
    ca, cb = rng.uniform(-4, 4, (k, 2)), rng.uniform(-4, 4, (k, 2))
    ha, hb = rng.uniform(-4, 4, k), rng.uniform(-4, 4, k)
    la, lb = rng.uniform(1, 6, k), rng.uniform(1, 6, k)
    wa, wb = rng.uniform(0.5, 3, k), rng.uniform(0.5, 3, k)
    fast = rect_pairs_overlap(ca, ha, la, wa, cb, hb, lb, wb)
    sat = pairwise_overlap(rectangle_corners(ca, ha, la, wa), rectangle_corners(cb, hb, lb, wb))
    assert 0.1 < fast.mean() < 0.9
    np.testing.assert_array_equal(fast, sat)
    # touching edges are not overlap; a hair more is
    c0, h0 = np.zeros((1, 2)), np.zeros(1)
    assert not rect_pairs_overlap(c0, h0, 2.0, 1.0, np.array([[2.0, 0.0]]), h0, 2.0, 1.0)[0]
    assert rect_pairs_overlap(c0, h0, 2.0, 1.0, np.array([[1.999, 0.0]]), h0, 2.0, 1.0)[0]


@pytest.mark.unit
def test_sumo_distance_round_trip_on_a_stretched_network():
    rm = load_roadmap(ROOT / "networks" / "austin-152393442")
    for mv in rm.movements.values():
        s = np.linspace(0.0, mv.length, 101)
        np.testing.assert_allclose(mv.s_of_sumo_distance(mv.sumo_distance(s)), s, atol=1e-9)
        # SUMO's lengths are not the shapes' metres on this network
        assert abs(mv.sumo_length - sum(rm.lanes[lid].sumo_length_m for lid in mv.lanes)) < 1e-6


@pytest.mark.sumo
def test_the_model_is_sumos_kinematics():
    """Others at their constant speeds and the ego under any held accelerations are where the
    oracle's model puts them, to a millimetre (the margin is 5 cm)."""
    cfg = Config()
    rm = load_roadmap(ROOT / "networks" / "austin-152393442")
    sc = generate_scenario(rm, 0, 22, cfg)  # 5 others, 3 of them departing later
    assert len(sc.others) == 5 and sum(o.depart_s > 0 for o in sc.others) == 3
    route = rm.movements[sc.ego.movement_id]
    st = search_settings(cfg)
    rng = np.random.default_rng(0)
    accels = rng.uniform(-3.0, 2.5, 120)
    accels[40:60] = -6.0  # a full stop, and a start from rest
    t, s_e, _, _ = replay(route, float(route.sumo_distance(sc.ego.start_front_s_m)),
                          sc.ego.speed_mps, accels, 0.0, st, cfg.ego.length_m)
    others = {o.vehicle_id: o for o in known_others(scenario_truth(sc, cfg), rm)}
    worst, seen = 0.0, set()
    with SumoSession(sc, rm, cfg) as sess:
        snap = sess.step()
        for k in range(len(accels)):
            assert abs(snap.t_s - t[k]) < 1e-9
            xy, _ = route.path.vehicle_pose(s_e[k], cfg.ego.length_m)
            worst = max(worst, float(np.hypot(xy[0] - snap.ego.x_m, xy[1] - snap.ego.y_m)))
            for o in snap.others:
                d, present = others[o.vehicle_id].front_d(np.array([snap.t_s]))
                assert present[0]
                mv = others[o.vehicle_id].movement
                oxy, _ = mv.path.vehicle_pose(mv.s_of_sumo_distance(d[0]) - 2.25, o.length_m)
                worst = max(worst, float(np.hypot(oxy[0] - o.x_m, oxy[1] - o.y_m)))
                seen.add(o.vehicle_id)
            v = snap.ego.speed_mps
            sess.set_ego_speed(min(max(v + accels[k] * cfg.sim.step_s, 0.0), 12.0))
            snap = sess.step()
    assert len(seen) >= 4
    assert worst < 1e-3


def _scenario(rm, ego_front_m: float, other_speed: float, other_enters_s: float) -> Scenario:
    """The synthetic crossing: the ego northbound at 9 m/s, one other eastbound whose centre
    reaches the start of the footprint conflict (x = 1.75 - 3.2 m) at ``other_enters_s``."""
    c0 = 103.55 - other_speed * other_enters_s  # its centre at t = 0
    other = OtherSpec("o0", CROSS, other_speed, 0.0, c0 + 2.25, float("nan"))
    ego = EgoSpec(EGO, ego_front_m, 9.0, 140.0)
    return Scenario("synthetic", str(rm.folder), 0, 0, ego, (other,))


def _in_conflict(rm, plan, sc):
    """Closed form on the synthetic cross (straight perpendicular lanes, footprints aligned with
    them): the footprints overlap iff |x_o - x_e| < (W_e + L_o)/2 + m and |y_e - y_o| <
    (L_e + W_o)/2 + m. Per plan step: (ego in its band, other in its band)."""
    half = 0.5 * (1.8 + 4.5) + 0.05
    y_e = -105.0 + plan.s
    o = sc.others[0]
    x_o = -105.0 + (o.depart_front_s_m - 2.25) + o.speed_mps * plan.t
    return np.abs(y_e + 1.75) < half, np.abs(x_o - 1.75) < half


@pytest.mark.sumo
@pytest.mark.parametrize("case", ["wait behind", "go before", "neither"])
def test_closed_form_crossings(rm, cfg, case):
    # Ego 50 m before the line (centre 47.75 m): its footprint can clear the conflict band
    # (centre beyond 106.45 m) at full acceleration no sooner than 5.0 s, so an other that
    # enters the band at 4.0 s (and leaves it at 4.8 s) can only be waited for.
    # Ego front at 97.3 m (centre 95.05 m, 5 m short of the band): at 9 m/s it cannot stop before
    # the band (6.75 m), and clears it no sooner than 1.14 s; an other entering at 2.0 s can
    # only be crossed in front of; one entering at 0.8 s at 12 m/s (gone at 1.33 s) leaves
    # neither, since a braking ego stands inside the band from 0.67 s on.
    ego_front, v_o, t_in = {"wait behind": (50.0, 8.0, 4.0), "go before": (97.3, 8.0, 2.0),
                            "neither": (97.3, 12.0, 0.8)}[case]
    sc = _scenario(rm, ego_front, v_o, t_in)
    plan = scenario_plan(rm, sc, cfg)
    ego_in, other_in = _in_conflict(rm, plan, sc)
    if case == "neither":
        assert not plan.feasible and plan.ends == "collision"
        assert plan.blockers == ("o0",)
        row = run_episode(rm, sc, "oracle", cfg, feasible="false").row
        assert row["outcome"] == "collision"
        return
    assert plan.feasible and plan.ends == "goal"
    assert not np.any(ego_in & other_in)
    first_in = int(np.argmax(ego_in))
    last_in = len(ego_in) - 1 - int(np.argmax(ego_in[::-1]))
    if case == "wait behind":
        assert plan.t[first_in] > t_in + 6.4 / v_o - 1e-9  # enters after the other left
    else:
        assert plan.t[last_in] < t_in  # out of the band before the other enters
    res = run_episode(rm, sc, "oracle", cfg, record=True, feasible="true")
    assert res.row["outcome"] == "goal"
    assert float(res.row["time_to_goal_s"]) == pytest.approx(plan.t_goal_s, abs=1e-9)
    # SUMO drove exactly the plan
    s_run = np.array([r.ego.s_m for r in res.steps])
    np.testing.assert_allclose(s_run, plan.s[:len(s_run)], atol=1e-6)


@pytest.mark.unit
def test_obstacles_are_conservative_and_tight(rm, cfg):
    """Every exactly overlapping (step, centre) pair is blocked, and blocked cells lie within a
    cell of an exact overlap (the growth is the cell and the margin, nothing more)."""
    sc = _scenario(rm, 50.0, 8.0, 4.0)
    route = rm.movements[EGO]
    st = search_settings(cfg)
    obst = obstacles(route, 4.5, 1.8, known_others(scenario_truth(sc, cfg), rm), 0.0, 80, st)
    grid = obst.grid()
    o = known_others(scenario_truth(sc, cfg), rm)[0]
    mv = o.movement
    s_fine = np.arange(90.0, 115.0, 0.01)
    ec, eh = route.path.vehicle_pose(s_fine, 4.5)
    for k in (41, 44, 47):
        d, _ = o.front_d(np.array([0.1 * k]))
        oc, oh = mv.path.vehicle_pose(mv.s_of_sumo_distance(d) - 2.25, 4.5)
        hit = rect_pairs_overlap(ec, eh, 4.5, 1.8, np.repeat(oc, len(s_fine), 0),
                                 np.repeat(oh, len(s_fine)), 4.6, 1.9)
        cells = np.floor(s_fine / st.cell_m).astype(int)
        assert hit.any()
        assert grid[k, cells[hit]].all()
        blocked_s = (np.flatnonzero(grid[k, :-1]) + 0.5) * st.cell_m
        assert blocked_s.min() > s_fine[hit].min() - 2 * st.cell_m
        assert blocked_s.max() < s_fine[hit].max() + 2 * st.cell_m


@pytest.mark.unit
def test_plan_is_the_soonest_on_a_free_road(rm, cfg):
    """With nobody else the soonest plan is full acceleration to v_max: the closed-form
    arrival, to a step."""
    sc = Scenario("synthetic", str(rm.folder), 0, 0, EgoSpec(EGO, 50.0, 9.0, 140.0), ())
    plan = scenario_plan(rm, sc, cfg)
    assert plan.feasible
    t_acc = (12.0 - 9.0) / 2.5
    d_acc = 0.5 * (9.0 + 12.0) * t_acc
    t_free = t_acc + (90.0 - d_acc) / 12.0
    assert t_free - 1e-9 <= plan.t_goal_s <= t_free + 0.1 + 1e-9
    assert np.all(plan.accels[:12] == cfg.ego.accel_max_mps2)


@pytest.mark.unit
def test_a_start_inside_an_other_is_infeasible_at_step_zero(rm, cfg):
    truth = scenario_truth(_scenario(rm, 50.0, 8.0, 4.0), cfg)
    route = rm.movements[EGO]
    # the ego's centre at the crossing point while the other is there (t = 4.4 s)
    plan = plan_from(cfg, rm, route, truth, 103.25 + 2.25, 0.0, 4.4, 140.0, 4.5, 1.8)
    assert not plan.feasible and plan.ends == "collision" and len(plan.accels) == 0
    assert plan.blockers == ("o0",)


@pytest.mark.sumo
def test_feasibility_row(rm, cfg):
    row, plan = compute_feasibility(rm, _scenario(rm, 97.3, 12.0, 0.8), cfg)
    assert row["feasible"] == "false" and row["blockers"] == "o0" and row["error"] == ""
    assert not plan.feasible and plan.obstacles is None  # the grid stays in the worker
    sc = _scenario(rm, 50.0, 8.0, 4.0)
    row, plan = compute_feasibility(rm, sc, cfg)
    assert row["feasible"] == "true" and row["plan_ends"] == "goal"
    assert float(row["plan_time_to_goal_s"]) > 5.0
    full = scenario_plan(rm, sc, cfg)
    assert np.array_equal(plan.accels, full.accels) and np.array_equal(plan.d, full.d)


@pytest.mark.slow
def test_invariants_over_every_committed_network(tmp_path, cfg):
    """On every committed network, 3 scenarios each: the feasibility search runs once per
    scenario; the oracle reaches the goal in every feasible scenario; every run that reached the
    goal was in a feasible scenario; an infeasible scenario names its blockers."""
    import csv

    from sumo_bireach.runner.sweep.sweep import find_networks, run_sweep

    nets = find_networks([ROOT / "networks"])
    res = run_sweep(nets, ["naive", "oracle"], 3, 0, tmp_path, cfg, jobs=2, progress=False)
    assert res.errors == 0
    with open(tmp_path / "feasibility.csv", newline="") as fh:
        feas = list(csv.DictReader(fh))
    assert len(feas) == len(nets) * 3
    with open(tmp_path / "runs.csv", newline="") as fh:
        runs = list(csv.DictReader(fh))
    assert len(runs) == 2 * len(feas)
    check_oracle_invariants(feas, runs)


@pytest.mark.sumo
def test_the_oracle_drives_the_scenario_plan_and_a_sweep_searches_it_once(tmp_path, rm, cfg,
                                                                          monkeypatch):
    """The oracle's commands are the plan of the scenario's own feasibility search, step by
    step; a sweep's feasibility phase hands that plan to the oracle's runs (and to no other
    planner's), which then search nothing, with the same row as a run that searches it."""
    import sumo_bireach.runner.episode.loop as loop
    from sumo_bireach.records import strip_timing
    from sumo_bireach.runner.sweep.executors import RunTask, execute
    from sumo_bireach.runner.sweep.sweep import find_networks, run_sweep

    sent = []

    class InProcess:  # the executor's interface, in this process
        def run(self, tasks):
            for t in tasks:
                sent.append(t)
                yield execute(t, cfg)

    searches = []
    search = loop.plan_from
    monkeypatch.setattr(loop, "plan_from", lambda *a, **k: searches.append(1) or search(*a, **k))
    nets = find_networks([ROOT / "networks" / "synthetic"])
    res = run_sweep(nets, ["naive", "oracle"], 2, 0, tmp_path / "both", cfg, executor=InProcess(),
                    progress=False)
    assert res.errors == 0 and len(searches) == 2  # one search per scenario, none in the runs
    runs = [t for t in sent if isinstance(t, RunTask)]
    assert len(runs) == 4 and all((t.plan is not None) == (t.planner == "oracle") for t in runs)
    del sent[:]
    run_sweep(nets, ["naive"], 2, 0, tmp_path / "naive", cfg, executor=InProcess(),
              progress=False)
    assert all(t.plan is None for t in sent if isinstance(t, RunTask))
    for t in runs[1::2]:
        del searches[:]
        given = execute(t, cfg).row
        assert searches == [] and given["error"] == ""
        own = execute(RunTask(t.network, t.network_path, t.index, 0, "oracle", t.feasible),
                      cfg).row
        assert searches == [1]  # without the plan, the run searches it
        assert strip_timing([given]) == strip_timing([own])
    plan = runs[1].plan
    res = run_episode(rm, generate_scenario(rm, 0, 0, cfg), "oracle", cfg, record=True,
                      scenario_plan=plan)
    accels = [st.command.accel_mps2 for st in res.steps]
    np.testing.assert_array_equal(accels, plan.accels[:len(accels)])
