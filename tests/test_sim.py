"""The SUMO session with real libsumo: exact speeds, SUMO's conventions, collisions, goal."""

from __future__ import annotations

import numpy as np
import pytest

from sumo_bireach.planners.base import Command, Planner
from sumo_bireach.runner.episode.loop import run_episode
from sumo_bireach.scenario import EgoSpec, OtherSpec, Scenario
from sumo_bireach.sim.session import SumoSession

pytestmark = pytest.mark.sumo


class HoldSpeed(Planner):
    """Test planner: zero acceleration, whatever it sees."""

    name = "hold"

    def _plan(self, obs):
        return Command(0.0)


def _scenario(rm, ego_mv, others, start=50.0, speed=9.0):
    m = rm.movements[ego_mv]
    return Scenario("synthetic", str(rm.folder), 0, 0,
                    EgoSpec(ego_mv, start, speed, m.exit_s + 30.0), tuple(others))


def test_others_keep_their_speed_exactly_through_the_junction(rm, cfg):
    others = [OtherSpec(f"o{i}", mv, v, 0.0, 30.0 + 5 * i, 0.0)
              for i, (mv, v) in enumerate([("W2C_0>C2N_0", 11.7), ("E2C_0>C2N_0", 4.3),
                                           ("N2C_0>C2E_0", 7.77), ("W2C_0>C2E_0", 12.0)])]
    sc = _scenario(rm, "S2C_0>C2N_0", others, start=10.0)
    prev = {}
    with SumoSession(sc, rm, cfg) as sess:
        sess.set_ego_speed(0.0)
        for _ in range(300):
            snap = sess.step()
            for st in snap.others:
                spec = next(o for o in others if o.vehicle_id == st.vehicle_id)
                mv = rm.movements[spec.movement_id]
                assert st.speed_mps == pytest.approx(spec.speed_mps, abs=1e-9)
                front = mv.s_of(st.lane_id, st.lane_pos_m)
                last = prev.get(st.vehicle_id)
                if last is not None and last[0] == st.lane_id:  # SUMO advances in lane units
                    assert st.lane_pos_m - last[1] == pytest.approx(
                        spec.speed_mps * cfg.sim.step_s, abs=1e-9)
                prev[st.vehicle_id] = (st.lane_id, st.lane_pos_m, front)
                # SUMO's position and angle are the chord pose on our path
                c, h = mv.path.vehicle_pose(front - 0.5 * st.length_m, st.length_m)
                # to a few mm: SUMO rounds lane lengths to 1 cm in the network file
                np.testing.assert_allclose([st.x_m, st.y_m], c, atol=5e-3)
                assert np.cos(st.heading_rad - h) == pytest.approx(1.0, abs=1e-5)
    assert len(prev) == 4  # all four went through the junction at their speed
    assert all(v[2] > rm.movements[o.movement_id].exit_s for o in others
               for k, v in prev.items() if k == o.vehicle_id)


def test_ego_follows_commanded_speeds(rm, cfg):
    sc = _scenario(rm, "S2C_0>C2W_0", [], start=20.0, speed=5.0)
    commands = [5.0, 6.0, 7.5, 7.5, 3.0, 0.0, 0.0, 1.25, 11.9]
    with SumoSession(sc, rm, cfg) as sess:
        snap = sess.step()
        pos = snap.ego.lane_pos_m
        v_prev = snap.ego.speed_mps
        for v in commands:
            sess.set_ego_speed(v)
            snap = sess.step()
            assert snap.ego.speed_mps == pytest.approx(v, abs=1e-9)
            # ballistic update: the position advances by the mean speed of the step
            assert snap.ego.lane_pos_m - pos == pytest.approx((v + v_prev) / 2 * 0.1, abs=1e-6)
            pos, v_prev = snap.ego.lane_pos_m, v


def _first_overlap_step(ego_c0, v_e, other_c0, v_o, dt=0.1):
    """Axis-aligned ego (north-bound at x=1.75) and other (east-bound at y=-1.75)."""
    for k in range(400):
        ey, ox = ego_c0 + v_e * k * dt, other_c0 + v_o * k * dt
        x_ok = abs(ox - 1.75) < 2.25 + 0.9 - 1e-9
        y_ok = abs(ey + 1.75) < 2.25 + 0.9 - 1e-9
        if x_ok and y_ok:
            return k
    return None


def test_scripted_crossing_collision_is_detected_at_the_right_step(rm, cfg):
    # ego S->N at 9 m/s, front 50 m before the stop line; other W->E at 10 m/s
    other = OtherSpec("o0", "W2C_0>C2E_0", 10.0, 0.0, 48.0, 0.0)
    sc = _scenario(rm, "S2C_0>C2N_0", [other])
    res = run_episode(rm, sc, "hold", cfg, planner_factory=HoldSpeed)
    ego_y0 = -105.0 + 50.0 - 2.25  # lane starts at y=-105; centre 2.25 m behind the front
    oth_x0 = -105.0 + 48.0 - 2.25
    k = _first_overlap_step(ego_y0, 9.0, oth_x0, 10.0)
    assert k is not None
    assert res.row["outcome"] == "collision"
    assert res.row["collision_other"] == "o0"
    assert res.row["collision_time_s"] == pytest.approx(k * 0.1, abs=1e-9)


def test_the_run_ends_at_the_goal_when_nothing_is_in_the_way(rm, cfg):
    sc = _scenario(rm, "S2C_0>C2E_0", [])
    res = run_episode(rm, sc, "naive", cfg, record=True)
    assert res.row["outcome"] == "goal"
    last = res.steps[-1]
    assert last.ego.front_s_m < sc.ego.goal_front_s_m <= last.ego.front_s_m + 1.3
    # u_d: decelerate to 3 m/s at the stop line, then back up towards 9 m/s
    at_stop = min(res.steps, key=lambda r: abs(r.ego.front_s_m - 100.0))
    assert at_stop.ego.speed_mps == pytest.approx(3.0, abs=0.15)
    assert max(r.command.accel_mps2 for r in res.steps) <= 2.5 + 1e-9


class _Halt(Planner):
    """Rolls on at its speed until its front is 4 m into the junction, then stops there."""

    name = "halt"

    def _plan(self, obs):
        return Command(0.0 if obs.ego.front_s_m < obs.route.stop_s + 4.0 else -6.0)


@pytest.mark.sumo
def test_reacting_traffic_brakes_for_the_ego_and_constant_traffic_does_not(rm, cfg):
    """A car from the west at 10 m/s meets the ego, which stands in the crossing: under
    traffic.model = "constant" it keeps 10 m/s into the ego; under "sumo" it brakes (SUMO's
    car-following treats the ego as an obstacle in its path) and keeps its distance."""
    from sumo_bireach.scenario import timed_other

    other = timed_other(rm.movements["W2C_0>C2E_0"], "o0", 10.0, 6.0, 4.5, 0.1)
    # the ego rolls in at 2 m/s and stops in the crossing lane, 4 m past the line, at about 4.6 s
    route = rm.movements["S2C_0>C2N_0"]
    sc = Scenario("synthetic", str(rm.folder), 0, 0,
                  EgoSpec(route.movement_id, route.stop_s - 5.0, 2.0, route.exit_s + 30.0),
                  (other,))
    const = run_episode(rm, sc, "halt", cfg, record=True, planner_factory=_Halt)
    assert const.row["outcome"] == "collision"
    react = run_episode(rm, sc, "halt", cfg.merged({"traffic": {"model": "sumo"}}),
                        record=True, planner_factory=_Halt)
    assert react.row["outcome"] == "timeout" and react.row["traffic_model"] == "sumo"
    speeds = [o.speed_mps for st in react.steps for o in st.snapshot.others]
    assert min(speeds) < 0.5 and np.isclose(max(speeds), 10.0)  # it stopped for the ego
    assert float(react.row["min_distance_m"]) > 0.5
