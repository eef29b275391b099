"""The learning example (examples/learn-creep): its search is reproducible and its result runs
as a planner exactly as the rule drives the environment."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sumo_bireach.records import OUTCOMES, is_timing_column

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "learn-creep"


def _learn(out: Path) -> None:
    subprocess.run([sys.executable, str(EXAMPLE / "learn.py"), "--iterations", "1",
                    "--population", "2", "--elite", "1", "--jobs", "1", "--network-every",
                    "40", "--indices", "0", "--out", str(out)], check=True, cwd=ROOT,
                   capture_output=True, text=True)


@pytest.mark.slow
def test_the_search_gives_the_same_bytes_twice(tmp_path):
    """Same arguments, same params.json and curve.csv (common random numbers, a seeded search);
    the curve has one row per iteration and the learned score is the best seen."""
    a, b = tmp_path / "a", tmp_path / "b"
    _learn(a)
    _learn(b)
    for name in ("params.json", "curve.csv"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    params = json.loads((a / "params.json").read_text())
    lines = (a / "curve.csv").read_text().splitlines()
    assert len(lines) == 1 + 2  # header, the starting point, one iteration
    best = max(float(line.split(",")[3]) for line in lines[1:])  # score_best_so_far
    assert params["score"] == pytest.approx(best)
    assert len(params["training"]["networks"]) == 2  # every 40th of 74
    assert (a / "curve.png").stat().st_size > 0


@pytest.mark.sumo
def test_the_learned_rule_runs_as_a_planner_as_it_drives_the_environment(monkeypatch):
    """`run --planner creep_go:LearnedCreepGo` gives the row that the rule with params.json
    gives when it drives the environment itself (every deterministic column)."""
    monkeypatch.syspath_prepend(str(EXAMPLE))
    import creep_go

    from sumo_bireach.env import OccludedIntersectionEnv, run_policy

    net = ROOT / "networks" / "austin-152388954"
    env = OccludedIntersectionEnv(net, planner="creep_go:LearnedCreepGo")
    try:
        info = run_policy(env, creep_go.load_params(), seed=0, options={"scenario_index": 1})
    finally:
        env.close()
    assert info["outcome"] in OUTCOMES
    proc = subprocess.run([sys.executable, "-m", "sumo_bireach.cli", "run", str(net), "--seed",
                           "0", "--index", "1", "--planner", "creep_go:LearnedCreepGo",
                           "--json"], capture_output=True, text=True, cwd=ROOT,
                          env={**__import__("os").environ, "PYTHONPATH": str(EXAMPLE)})
    assert proc.returncode == 0, proc.stderr
    row = json.loads(proc.stdout)
    row = row.get("row", row)
    mine = info["row"]
    for col in ("outcome", "time_to_goal_s", "terminal_speed_mps", "min_distance_m", "steps",
                "max_decel_mps2", "abrupt_brakes"):
        assert not is_timing_column(col)
        assert str(row[col]) == str(mine[col]), col


@pytest.mark.unit
def test_the_rule_stops_short_of_a_zone_it_may_not_enter():
    """Closed form: with the view shut, the rule's target at the zone's stop point is 0, so at
    speed v it commands -v (gain 1/s); with the view open and no vehicle, it cruises."""
    sys.path.insert(0, str(EXAMPLE))
    try:
        import creep_go
    finally:
        sys.path.remove(str(EXAMPLE))
    rule = creep_go.CreepGo(creep_mps=3.0, open_frac=0.5, gap_s=4.0, cruise_mps=8.0)
    obs = {"ego": np.array([2.0, 0, 10, 50, 1], np.float32), "rays": np.full(64, 0.1, np.float32),
           "vehicles": np.zeros((5, 5), np.float32), "vehicles_mask": np.zeros(5, np.int8),
           "zones": np.zeros((12, 2), np.float32), "zones_mask": np.zeros(12, np.int8)}
    obs["zones"][0] = (0.8, 6.0)
    obs["zones_mask"][0] = 1
    assert rule(obs) == pytest.approx(-2.0)  # 0.3 m to the stop point: target 0
    obs["rays"][:] = 1.0
    assert rule(obs) == pytest.approx(2.5)  # open: cruise at 8, clipped to +2.5
    obs["vehicles"][0] = (10.0, 3.0, 10.0, 0.0, -1.0)  # 10.4 m away at 10 m/s: 1 s < 4 s
    obs["vehicles_mask"][0] = 1
    assert rule(obs) == pytest.approx(-2.0)
