"""The Gymnasium environment: its spaces and encoding, its reward, its episodes against ``run``'s
(same scenario, same row, same trace), a planner as a policy and a policy as a planner in a real
sweep, the observation against the simulator's truth, vector environments, one SUMO session per
process, and bad input."""

from __future__ import annotations

import csv
import io
import json
import math
import os
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from env_policies import KeepGapModelPlanner, KeepGapPlanner, keep_gap
from gymnasium.utils.env_checker import check_env

from sumo_bireach.env import (
    ENV_ID,
    REWARD_TERMS,
    ObservationEncoder,
    ObservationLayout,
    OccludedIntersectionEnv,
    PlannerPolicy,
    RewardWeights,
    policy_action,
    run_policy,
)
from sumo_bireach.errors import InputError
from sumo_bireach.geometry.visibility import Visibility
from sumo_bireach.network import load_roadmap
from sumo_bireach.planners.base import Command, EgoObs, Observation, VehicleObs
from sumo_bireach.planners.registry import planner_source
from sumo_bireach.planners.shared.conflicts import zones_for_route
from sumo_bireach.records import RESULT_COLUMNS, format_row, is_timing_column
from sumo_bireach.runner.episode.loop import EpisodeResult, run_episode
from sumo_bireach.scenario import generate_scenario

ROOT = Path(__file__).resolve().parents[1]
TESTS_DIR = Path(__file__).resolve().parent
SYNTHETIC = ROOT / "networks" / "synthetic"
REAL = [ROOT / "networks" / n for n in
        ("austin-152393442", "helsinki-25291537", "helsinki-1371624190")]
UNTIMED = [c for c in RESULT_COLUMNS if not is_timing_column(c)]


def _untimed(row: dict) -> dict:
    return {c: row[c] for c in UNTIMED}


def _as_text(row: dict) -> dict[str, str]:
    """A row as runs.csv writes it (every value as its cell's text)."""
    return dict(zip(RESULT_COLUMNS, next(csv.reader(io.StringIO(format_row(row)))),
                    strict=True))


def cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "sumo_bireach.cli", *args]


# --- encoding and reward, by hand -------------------------------------------------------------


def _hand_observation(rm, cfg, heading: float, observed: tuple[VehicleObs, ...]) -> Observation:
    """The ego 20 m into its route on synthetic's S2C_0>C2N_0 (straight north), a visibility of
    distinct radii per bin around it."""
    route = rm.movements["S2C_0>C2N_0"]
    s_m = 20.0
    (x, y), hd = route.path.vehicle_pose(s_m, cfg.ego.length_m)
    n_bins = cfg.sensor.n_bins
    radius = 1.0 + (np.arange(n_bins) % 45).astype(float)  # 1..45 m, < range 50
    vis = Visibility(sensor_xy=np.array([x, y]), range_m=50.0, n_bins=n_bins, radius_m=radius,
                     owner=np.full(n_bins, -1), observed=(True,) * len(observed))
    ego = EgoObs(s_m=s_m, speed_mps=8.0, accel_mps2=-1.0, x_m=float(x), y_m=float(y),
                 heading_rad=heading, length_m=cfg.ego.length_m, width_m=cfg.ego.width_m)
    return Observation(t_s=3.2, step_s=0.1, ego=ego, route=route, roadmap=rm, visibility=vis,
                       observed=observed, goal_front_s_m=110.0)


def _vehicle(vid: str, x: float, y: float, heading: float, speed: float = 5.0) -> VehicleObs:
    return VehicleObs(vid, x, y, heading, speed, "E2C_0", 10.0, 4.5, 1.8)


@pytest.mark.unit
def test_the_encoding_of_a_hand_made_observation(rm, cfg):
    enc = ObservationEncoder(cfg, ObservationLayout(n_rays=8, route_points=4,
                                                    route_spacing_m=5.0, max_vehicles=2))
    obs0 = _hand_observation(rm, cfg, math.pi / 2, ())
    ex, ey = obs0.ego.x_m, obs0.ego.y_m
    vehicles = (_vehicle("far", ex, ey + 30.0, -math.pi / 2),      # 30 m ahead, facing the ego
                _vehicle("left", ex - 10.0, ey, 0.0, speed=7.0),  # 10 m to its left
                _vehicle("near", ex + 3.0, ey + 4.0, math.pi / 2))  # 5 m away
    obs = _hand_observation(rm, cfg, math.pi / 2, vehicles)
    out = enc.encode(obs)
    assert out in enc.space
    assert {k: v.dtype for k, v in out.items()} == {
        "ego": np.float32, "rays": np.float32, "vehicles": np.float32, "vehicles_mask": np.int8,
        "route": np.float32, "zones": np.float32, "zones_mask": np.int8}
    route = obs.route
    front = 20.0 + cfg.ego.length_m / 2
    np.testing.assert_allclose(out["ego"], [8.0, -1.0, route.stop_s - front, 110.0 - front, 3.2],
                               rtol=1e-6)
    # ray j at heading + 2 pi j / 8, as the bin of that angle (bins from -pi) holds it
    bw = 2 * math.pi / cfg.sensor.n_bins
    for j in range(8):
        ang = math.pi / 2 + 2 * math.pi * j / 8
        b = math.floor(((ang + math.pi) % (2 * math.pi)) / bw + 1e-9)
        assert out["rays"][j] == pytest.approx(obs.visibility.radius_m[b] / 50.0, rel=1e-6)
    # the two nearest vehicles, nearest first, in the ego frame (x ahead, y left)
    np.testing.assert_array_equal(out["vehicles_mask"], [1, 1])
    np.testing.assert_allclose(out["vehicles"][0], [4.0, -3.0, 5.0, 1.0, 0.0], atol=1e-5)
    np.testing.assert_allclose(out["vehicles"][1], [0.0, 10.0, 7.0, 0.0, -1.0], atol=1e-5)
    # the route ahead of the front, straight north: (front offset + k * 5 m, 0)
    np.testing.assert_allclose(out["route"][:, 0], cfg.ego.length_m / 2 + 5.0 * np.arange(4),
                               atol=1e-3)
    np.testing.assert_allclose(out["route"][:, 1], 0.0, atol=1e-3)
    # the zones not yet left, by entry, as distances from the ego (centre arc lengths)
    zones = zones_for_route(rm, route, cfg.ego.length_m, cfg.ego.width_m, cfg.traffic.length_m,
                            cfg.traffic.width_m)
    want = sorted((z.ego_s_in - 20.0, z.ego_s_out - 20.0) for z in zones if z.ego_s_out >= 20.0)
    k = len(want)
    assert 0 < k <= 12 and out["zones_mask"].sum() == k
    np.testing.assert_allclose(out["zones"][:k], want, rtol=1e-6)
    assert not out["zones"][k:].any()
    # a fresh set of arrays every call: a caller that keeps one is never changed behind its back
    again = enc.encode(obs)
    assert all(not np.shares_memory(again[k], out[k]) for k in out)


@pytest.mark.unit
def test_the_encoding_turns_with_the_ego_and_clips_to_its_space(rm, cfg):
    enc = ObservationEncoder(cfg)
    obs = _hand_observation(rm, cfg, math.pi / 2, ())
    turned = _hand_observation(rm, cfg, math.pi / 2 + math.pi / 2, ())  # heading west
    a, b = enc.encode(obs), enc.encode(turned)
    n = len(a["rays"])
    # rays are relative to the heading: turned a quarter, the ray ahead is the old left one
    np.testing.assert_array_equal(b["rays"][0], a["rays"][n // 4])
    wild = Observation(t_s=1e6, step_s=0.1, ego=EgoObs(20.0, 99.0, -50.0, obs.ego.x_m,
                                                       obs.ego.y_m, 1.0, 4.5, 1.8),
                       route=obs.route, roadmap=rm, visibility=obs.visibility, observed=(),
                       goal_front_s_m=1e9)
    out = enc.encode(wild)
    assert out in enc.space
    assert out["ego"][0] == cfg.ego.speed_max_mps and out["ego"][1] == cfg.ego.accel_min_mps2


@pytest.mark.unit
def test_layout_and_reward_weights_are_checked():
    with pytest.raises(InputError, match="n_rays"):
        ObservationLayout(n_rays=0)
    with pytest.raises(InputError, match="route_spacing_m"):
        ObservationLayout(route_spacing_m=float("nan"))
    with pytest.raises(InputError, match="max_vehicles"):
        ObservationLayout(max_vehicles=True)
    with pytest.raises(InputError, match="collision"):
        RewardWeights(collision=float("inf"))
    with pytest.raises(InputError, match="unknown"):
        RewardWeights.from_dict({"speed": 1.0})
    assert RewardWeights.from_dict({"goal": 5}).goal == 5


@pytest.mark.unit
def test_reward_terms():
    w = RewardWeights()
    t = w.terms(gained_m=0.9, accel_mps2=-4.0, dt_s=0.1, outcome="")
    assert set(t) == set(REWARD_TERMS)
    assert t["progress"] == pytest.approx(0.09)
    assert t["comfort"] == pytest.approx(-0.01 * 16 * 0.1)
    assert t["abrupt_brake"] == pytest.approx(-0.05)  # harder than 3 m/s²
    assert t["goal"] == t["collision"] == t["timeout"] == 0.0
    assert w.terms(0.0, -3.0, 0.1, "")["abrupt_brake"] == 0.0  # exactly 3 m/s² is not abrupt
    assert w.terms(0.0, 0.0, 0.1, "collision")["collision"] == -10.0
    assert w.terms(0.0, 0.0, 0.1, "goal")["goal"] == 1.0
    assert RewardWeights(timeout=-2.0).terms(0.0, 0.0, 0.1, "timeout")["timeout"] == -2.0


@pytest.mark.unit
def test_policy_action_takes_callables_and_predict():
    obs = {"ego": np.array([0.0, 0.0, 10.0, 50.0, 0.0], np.float32),
           "vehicles": np.zeros((5, 5), np.float32), "vehicles_mask": np.zeros(5, np.int8)}
    assert policy_action(keep_gap, obs) == 1.5
    assert policy_action(KeepGapModelPlanner.make_policy(None), obs) == 1.5
    assert policy_action(lambda o: 2, obs) == 2.0
    with pytest.raises(ValueError, match="shape"):
        policy_action(lambda o: np.zeros(2), obs)
    with pytest.raises(ValueError, match="not an acceleration"):
        policy_action(lambda o: "fast", obs)


# --- the environment in SUMO ------------------------------------------------------------------


@pytest.fixture
def env():
    e = gym.make(ENV_ID, network=str(SYNTHETIC))
    yield e
    e.close()


@pytest.mark.sumo
def test_check_env_passes_and_renders(env):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
        check_env(env)  # through the spec: a second environment is made for render_mode
    # what is left is Gymnasium's advice to normalise the action (ours is in m/s²) and its
    # note that the second check ran on a wrapped environment
    messages = [str(w.message) for w in caught]
    assert all("normalized space" in m or "different from the unwrapped" in m
               for m in messages), messages
    assert env.action_space.dtype == np.float32
    assert (env.action_space.low[0], env.action_space.high[0]) == (-6.0, 2.5)
    drawn = gym.make(ENV_ID, network=str(SYNTHETIC), render_mode="rgb_array")
    drawn.reset(seed=1)
    drawn.step(np.array([0.0]))
    img = drawn.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 10  # a drawing, not a blank
    drawn.close()


@pytest.mark.sumo
def test_reset_gives_runs_scenario_and_then_the_next_index(env, cfg):
    rm = load_roadmap(SYNTHETIC)
    obs, info = env.reset(seed=7, options={"scenario_index": 4})
    u = env.unwrapped
    assert u.scenario == generate_scenario(rm, 7, 4, cfg)
    assert info == {"network": "synthetic", "root_seed": 7, "scenario_index": 4, "t_s": 0.0,
                    "outcome": "", "feasible": "true"}
    _, info = env.reset()
    assert u.scenario == generate_scenario(rm, 7, 5, cfg) and info["scenario_index"] == 5
    _, info = env.reset(seed=3)
    assert (info["root_seed"], info["scenario_index"]) == (3, 0)
    # the ego starts as the scenario says, at its start speed, its whole route ahead
    obs, _ = env.reset(seed=7, options={"scenario_index": 4, "network": str(SYNTHETIC)})
    sc = u.scenario
    assert obs["ego"][0] == pytest.approx(sc.ego.speed_mps)
    assert obs["ego"][3] == pytest.approx(sc.ego.goal_front_s_m - sc.ego.start_front_s_m,
                                          abs=1e-3)


@pytest.mark.sumo
@pytest.mark.parametrize("network,seed,index", [(SYNTHETIC, 7, 4), (REAL[0], 1, 2)])
def test_bireach_driven_through_the_env_gives_runs_row_and_trace(network, seed, index):
    """`sumo-bireach run --json` and the environment driven by bireach's commands: the same
    row (every deterministic column), and with its commands passed whole, the same trace."""
    p = subprocess.run(cli("run", str(network), "--seed", str(seed), "--index", str(index),
                           "--planner", "bireach", "--json"), capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    want = json.loads(p.stdout)
    env = gym.make(ENV_ID, network=str(network), record=True)
    try:
        policy = PlannerPolicy("bireach", env)
        info = run_policy(env, policy, seed=seed, options={"scenario_index": index})
        u = env.unwrapped
        row = u.result_row(planner=policy.name, planner_source=policy.source)
        assert _untimed(row) == _untimed(want)
        assert _untimed(info["row"]) == _untimed({**want, "planner": "policy",
                                                  "planner_source": ""})
        env.reset(seed=seed, options={"scenario_index": index})
        while not u.done:
            u.step_command(policy.command())
        steps = u.steps()
        ref = run_episode(u.roadmap, u.scenario, "bireach", u.config, record=True)
    finally:
        env.close()
    drop = {"planner_ms", "planner_output"}
    ours = [{k: v for k, v in r.items() if k not in drop}
            for r in EpisodeResult({}, steps).trace_rows()]
    theirs = [{k: v for k, v in r.items() if k not in drop} for r in ref.trace_rows()]
    assert ours == theirs and len(ours) == want["steps"]
    assert any(r["risk"] > 0 for r in ours)  # the risk came through, not a default 0


@pytest.mark.sumo
def test_the_oracle_as_a_policy_needs_the_truth_and_then_gives_runs_row(cfg, monkeypatch):
    import sumo_bireach.runner.episode.loop as loop
    from sumo_bireach.api import run_scenario

    env = gym.make(ENV_ID, network=str(SYNTHETIC))
    try:
        env.reset(seed=7, options={"scenario_index": 4})
        with pytest.raises(InputError, match="truth=True"):
            PlannerPolicy("oracle", env)()
    finally:
        env.close()
    env = gym.make(ENV_ID, network=str(SYNTHETIC), truth=True)
    searches = []
    search = loop.plan_from
    monkeypatch.setattr(loop, "plan_from", lambda *a, **k: searches.append(1) or search(*a, **k))
    try:
        policy = PlannerPolicy("oracle", env)
        enc_truth = env.reset(seed=7, options={"scenario_index": 4})[0]
        assert env.unwrapped.observation.truth is not None
        run_policy(env, policy, seed=7, options={"scenario_index": 4})
        row = env.unwrapped.result_row(planner="oracle", planner_source=policy.source)
    finally:
        env.close()
    assert len(searches) == 1  # the verdict's search is the plan the oracle drives
    assert _untimed(row) == _untimed(run_scenario(SYNTHETIC, planner="oracle", seed=7,
                                                  index=4).row)
    plain = gym.make(ENV_ID, network=str(SYNTHETIC))
    try:  # the truth never reaches the encoded observation
        enc_plain = plain.reset(seed=7, options={"scenario_index": 4})[0]
        assert plain.unwrapped.observation.truth is None
    finally:
        plain.close()
    assert all(np.array_equal(enc_truth[k], enc_plain[k]) for k in enc_plain)


@pytest.mark.sumo
def test_episode_ends_terminated_or_truncated_with_the_outcome_and_reward(cfg):
    # synthetic, root seed 0, index 24: naive collides with o4, which it saw
    env = gym.make(ENV_ID, network=str(SYNTHETIC), feasibility=False)
    try:
        policy = PlannerPolicy("naive", env)
        env.reset(seed=0, options={"scenario_index": 24})
        total = {t: 0.0 for t in REWARD_TERMS}
        while True:
            _, reward, terminated, truncated, info = env.step(policy())
            assert reward == pytest.approx(sum(info["reward_terms"].values()))
            for t in REWARD_TERMS:
                total[t] += info["reward_terms"][t]
            if terminated or truncated:
                break
        assert terminated and not truncated
        assert info["outcome"] == info["row"]["outcome"] == "collision"
        assert info["row"]["collision_other"] == "o4" and info["feasible"] == ""
        assert total["collision"] == -10.0 and total["goal"] == 0.0
        with pytest.raises(gym.error.ResetNeeded, match="ended"):
            env.step(np.array([0.0]))
        # a goal: the progress adds up to the route from the start to the goal
        env.reset(seed=0, options={"scenario_index": 0})
        total = dict.fromkeys(REWARD_TERMS, 0.0)
        while True:
            _, _, terminated, truncated, info = env.step(policy())
            for t in REWARD_TERMS:
                total[t] += info["reward_terms"][t]
            if terminated or truncated:
                break
        sc = env.unwrapped.scenario
        assert terminated and info["outcome"] == "goal" and total["goal"] == 1.0
        assert total["progress"] == pytest.approx(
            0.1 * (sc.ego.goal_front_s_m - sc.ego.start_front_s_m))
        assert total["comfort"] < 0.0
        assert info["t_s"] == pytest.approx(info["row"]["time_to_goal_s"])
    finally:
        env.close()
    short = gym.make(ENV_ID, network=str(SYNTHETIC), config_sets=["sim.timeout_s=1.5"],
                     reward={"timeout": -3.0})
    try:
        short.reset(seed=0)
        n = 0
        while True:
            n += 1
            _, reward, terminated, truncated, info = short.step(np.array([-0.5]))
            if terminated or truncated:
                break
        assert truncated and not terminated and n == 15
        assert info["outcome"] == info["row"]["outcome"] == "timeout" and info["t_s"] == 1.5
        assert info["reward_terms"]["timeout"] == -3.0
    finally:
        short.close()


@pytest.mark.sumo
def test_actions_are_clipped_to_the_limits_and_bad_ones_refused():
    env = gym.make(ENV_ID, network=str(SYNTHETIC), feasibility=False)
    try:
        env.reset(seed=2)
        hi = env.step(np.array([2.5], np.float32))[0]
        env.reset(seed=2)
        over = env.step(np.array([100.0]))[0]  # clipped to 2.5, as the planner base clips
        assert all(np.array_equal(hi[k], over[k]) for k in hi)
        env.reset(seed=2)
        assert env.step(5.0)[0]["ego"][0] == pytest.approx(9.25)  # a plain number, clipped
        with pytest.raises(ValueError, match="finite"):
            env.step(np.array([np.nan]))
        with pytest.raises(ValueError, match="shape"):
            env.step(np.array([0.0, 1.0]))
        with pytest.raises(ValueError, match="acceleration"):
            env.step("fast")
        env.step(np.array([0.0]))  # the episode goes on after refused actions
    finally:
        env.close()


@pytest.mark.sumo
def test_bad_input_gives_clear_errors(tmp_path):
    with pytest.raises(InputError, match="network folder not found"):
        OccludedIntersectionEnv(network=tmp_path / "nowhere")
    with pytest.raises(InputError, match="render_mode"):
        OccludedIntersectionEnv(network=SYNTHETIC, render_mode="human")
    with pytest.raises(InputError, match="sensor.range_m"):
        OccludedIntersectionEnv(network=SYNTHETIC, config_sets=["sensor.range_m=-1"])
    env = OccludedIntersectionEnv(network=SYNTHETIC, feasibility=False)
    try:
        with pytest.raises(gym.error.ResetNeeded, match="before reset"):
            env.step(np.array([0.0]))
        for options, match in (({"scenario_index": -1}, "scenario_index"),
                               ({"scenario_index": 1.5}, "scenario_index"),
                               ({"scenario_index": True}, "scenario_index"),
                               ({"seed": 3}, "unknown"),
                               ({"network": str(tmp_path / "nowhere")}, "not found")):
            with pytest.raises(InputError, match=match):
                env.reset(seed=0, options=options)
        with pytest.raises(gym.error.Error, match="Seed"):  # Gymnasium's own check
            env.reset(seed=-1)
        env.reset(seed=0, options={"network": "synthetic"})  # a name of one given is enough
        assert env.scenario.network == "synthetic"
    finally:
        env.close()
    bare = OccludedIntersectionEnv()
    with pytest.raises(InputError, match="no network"):
        bare.reset(seed=0)
    bare.close()
    bare.close()  # closing twice is fine


@pytest.mark.sumo
def test_a_second_env_takes_the_process_session_over(cfg):
    a = OccludedIntersectionEnv(network=SYNTHETIC, feasibility=False)
    b = OccludedIntersectionEnv(network=SYNTHETIC, feasibility=False)
    try:
        a.reset(seed=0)
        a.step(np.array([0.0]))
        b.reset(seed=1)
        with pytest.raises(gym.error.ResetNeeded, match="another environment"):
            a.step(np.array([0.0]))
        for _ in range(5):
            b.step(np.array([0.0]))  # b goes on undisturbed
        # run_episode in the same process is refused while an environment holds SUMO...
        rm = load_roadmap(SYNTHETIC)
        sc = generate_scenario(rm, 0, 0, cfg)
        busy = run_episode(rm, sc, "naive", cfg).row
        assert busy["outcome"] == "error" and "already running" in busy["error"]
        a.reset(seed=0)  # ... a takes it back
        with pytest.raises(gym.error.ResetNeeded, match="another environment"):
            b.step(np.array([0.0]))
    finally:
        a.close()
        b.close()
    # closed, the process is free again
    assert run_episode(rm, sc, "naive", cfg).row["outcome"] == "goal"


@pytest.mark.slow
def test_the_observation_never_holds_a_hidden_vehicle(cfg):
    """On three real networks, every step: the observed vehicles are exactly those the
    visibility says are seen in the simulator's world, and each encoded vehicle is one of
    them (never a hidden one)."""
    hidden_steps = seen_steps = 0
    for network in REAL:
        env = OccludedIntersectionEnv(network=network, feasibility=False)
        policy = PlannerPolicy("naive", env)
        enc = env.encoder
        try:
            for index in range(3):
                obs, _ = env.reset(seed=0, options={"scenario_index": index})
                while True:
                    raw, snap = env.observation, env.snapshot
                    seen = raw.visibility.observed
                    assert len(seen) == len(snap.others)
                    want = [o.vehicle_id for o, s in zip(snap.others, seen, strict=True) if s]
                    assert [o.vehicle_id for o in raw.observed] == want
                    assert raw.truth is None
                    hidden = [o for o, s in zip(snap.others, seen, strict=True) if not s]
                    hidden_steps += bool(hidden)
                    seen_steps += bool(want)
                    _check_vehicles(obs, snap, set(want), enc.max_vehicles)
                    obs, _, terminated, truncated, _ = env.step(policy())
                    if terminated or truncated:
                        break
        finally:
            env.close()
    assert hidden_steps > 50 and seen_steps > 50  # both kinds occur: the check has teeth


def _check_vehicles(obs, snap, observed: set[str], max_vehicles: int) -> None:
    ego = snap.ego
    c, s = math.cos(ego.heading_rad), math.sin(ego.heading_rad)
    frame = {o.vehicle_id: (c * (o.x_m - ego.x_m) + s * (o.y_m - ego.y_m),
                            c * (o.y_m - ego.y_m) - s * (o.x_m - ego.x_m)) for o in snap.others}
    rows = obs["vehicles"][obs["vehicles_mask"] == 1]
    assert len(rows) == min(len(observed), max_vehicles)
    assert not obs["vehicles"][obs["vehicles_mask"] == 0].any()
    for x, y in rows[:, :2]:
        match = [vid for vid, (fx, fy) in frame.items() if abs(fx - x) + abs(fy - y) < 1e-3]
        assert len(match) == 1 and match[0] in observed, (match, observed)


def _run_vector(seed: int, steps: int) -> tuple[list, list]:
    vec = gym.vector.AsyncVectorEnv(
        [lambda: gym.make(f"sumo_bireach.env:{ENV_ID}", network=str(SYNTHETIC),
                          feasibility=False)] * 2, context="spawn")
    try:
        obs, _ = vec.reset(seed=seed)
        firsts = [{k: v[i].copy() for k, v in obs.items()} for i in range(2)]
        trail = []
        for t in range(steps):
            action = np.full((2, 1), 1.0 if t % 30 < 20 else -2.0, np.float32)
            obs, reward, term, trunc, _ = vec.step(action)
            trail.append((obs["ego"].copy(), obs["rays"].copy(), reward.copy(), term.copy()))
    finally:
        vec.close()
    return firsts, trail


@pytest.mark.slow
def test_a_vector_of_two_runs_in_subprocesses_and_is_reproducible():
    firsts, trail = _run_vector(5, 250)
    again_firsts, again = _run_vector(5, 250)
    for (a, b) in zip(trail, again, strict=True):
        for x, y in zip(a, b, strict=True):
            np.testing.assert_array_equal(x, y)
    assert any(t[3].any() for t in trail)  # an episode ended and the vector reset it
    # each sub-environment is the single environment of seed 5 + i
    for i in range(2):
        for k in firsts[i]:
            np.testing.assert_array_equal(firsts[i][k], again_firsts[i][k])
        env = gym.make(ENV_ID, network=str(SYNTHETIC), feasibility=False)
        try:
            single, _ = env.reset(seed=5 + i)
        finally:
            env.close()
        for k in single:
            np.testing.assert_array_equal(firsts[i][k], single[k])


@pytest.mark.slow
def test_a_policy_planner_in_a_real_sweep_gives_the_rows_the_env_gives(tmp_path):
    """`sumo-bireach sweep --planners env_policies:KeepGapPlanner,...` on two networks: every
    row is the row of the same policy driving the environment."""
    planners = ["env_policies:KeepGapPlanner", "env_policies:KeepGapModelPlanner"]
    out = tmp_path / "res"
    environ = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(TESTS_DIR), os.environ.get("PYTHONPATH", "")])}
    p = subprocess.run(cli("sweep", str(SYNTHETIC), str(REAL[0]), "--scenarios", "2",
                           "--planners", ",".join(planners), "--jobs", "2", "--out", str(out),
                           "--no-progress"), capture_output=True, text=True, env=environ,
                       timeout=600, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    rows = list(csv.DictReader((out / "runs.csv").open()))
    assert len(rows) == 8 and {r["outcome"] for r in rows} <= {"goal", "collision", "timeout"}
    classes = {planners[0]: KeepGapPlanner, planners[1]: KeepGapModelPlanner}
    nets = {"synthetic": SYNTHETIC, REAL[0].name: REAL[0]}
    env = gym.make(ENV_ID, network=[str(n) for n in nets.values()])
    try:
        for r in rows:
            run_policy(env, keep_gap, seed=int(r["root_seed"]),
                       options={"network": str(nets[r["network"]]),
                                "scenario_index": int(r["scenario_index"])})
            ours = env.unwrapped.result_row(
                planner=r["planner"],
                planner_source=planner_source(classes[r["planner"]], r["planner"]))
            assert {c: _as_text(ours)[c] for c in UNTIMED} == {c: r[c] for c in UNTIMED}
    finally:
        env.close()


@pytest.mark.sumo
def test_the_gymnasium_entry_point_registers_the_environment():
    """In a fresh interpreter: the entry point of the group gymnasium.envs is the function that
    registers the id, and gym.make finds the id through its module too."""
    code = (
        "from importlib.metadata import entry_points\n"
        "import gymnasium as gym\n"
        "from gymnasium.envs.registration import registry\n"
        "(ep,) = [e for e in entry_points(group='gymnasium.envs') if e.name == 'sumo_bireach']\n"
        "fn = ep.load()\n"
        "del registry['sumo_bireach/OccludedIntersection-v0']\n"
        "fn()\n"
        f"env = gym.make('sumo_bireach/OccludedIntersection-v0', network={str(SYNTHETIC)!r})\n"
        "print(type(env.unwrapped).__name__, env.spec.id)\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert p.stdout.split() == ["OccludedIntersectionEnv", ENV_ID]
    p = subprocess.run([sys.executable, "-c", "import gymnasium as gym; e = gym.make("
                        f"'sumo_bireach.env:{ENV_ID}', network={str(SYNTHETIC)!r}); "
                        "print(e.unwrapped.observation_space['rays'].shape)"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and p.stdout.strip() == "(64,)", p.stderr


@pytest.mark.sumo
def test_commands_keep_their_risk_and_a_command_outside_the_limits_is_clipped():
    env = OccludedIntersectionEnv(network=SYNTHETIC, feasibility=False, record=True)
    try:
        env.reset(seed=0)
        env.step_command(Command(-100.0, risk=0.75))
        rec = env.steps()[-1]
        assert rec.command.accel_mps2 == -6.0 and rec.command.risk == 0.75
        assert rec.command_speed_mps == pytest.approx(9.0 - 0.6)
    finally:
        env.close()
