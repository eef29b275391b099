"""``bench planners``, ``feasibility``, ``sweep`` and ``env``: the records they print, as
documented."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sumo_bireach.config import Config
from sumo_bireach.runner.bench import calls as bench
from sumo_bireach.runner.bench.calls import bench_feasibility_command, bench_planners_command

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.sumo


def test_bench_planners_json_has_light_and_heavy_cases(capsys, monkeypatch):
    monkeypatch.setattr(bench, "NETWORKS_ROOT", ROOT / "networks")
    assert bench_planners_command(Config(), planners=["bireach", "naive"], particles=[100],
                                  calls=3, as_json=True) == 0
    records = json.loads(capsys.readouterr().out)
    keys = {"planner", "particles", "case", "occluded_m", "median_ms", "p95_ms"}
    assert all(keys <= set(r) for r in records)
    by = {(r["planner"], r["particles"], r["case"].split()[0]): r for r in records}
    assert set(by) == {("bireach", 100, "light"), ("bireach", 100, "heavy"),
                       ("naive", 0, "light"), ("naive", 0, "heavy")}
    for r in records:
        assert 0 < r["median_ms"] <= r["p95_ms"]
        assert r["occluded_m"] >= 0
    light, heavy = by[("bireach", 100, "light")], by[("bireach", 100, "heavy")]
    assert heavy["ratio_heavy_light"] == pytest.approx(heavy["median_ms"] / light["median_ms"],
                                                       rel=1e-2)
    # the heavy case hides more of the conflicting lanes within sensor range than the light one
    assert heavy["hidden_in_range_m"] > light["hidden_in_range_m"]


def test_bench_feasibility_reports_search_and_baseline_times(capsys, monkeypatch):
    monkeypatch.setattr(bench, "NETWORKS_ROOT", ROOT / "networks" / "synthetic")
    assert bench_feasibility_command(Config(), scenarios=3, as_json=True) == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec["networks"] == 1 and rec["scenarios"] == 3 and 0 <= rec["feasible"] <= 3
    assert 0 < rec["search_median_ms"] <= rec["search_p95_ms"] <= rec["search_max_ms"]
    assert rec["ratio_search_to_sim"] == pytest.approx(
        rec["search_median_ms"] / rec["naive_sim_median_ms"], rel=0.02)


def test_bench_sweep_reports_medians_of_rounds_and_the_ratio_to_naive():
    from statistics import median

    from sumo_bireach.errors import InputError
    from sumo_bireach.runner.bench.sweep import format_bench, run_bench

    records, nets = run_bench(Config(), ["bireach-plus"], jobs_list=(1,), scenarios=2,
                              rounds=3, root=ROOT / "networks" / "synthetic")
    assert nets == ["synthetic"]
    by = {r["planner"]: r for r in records}
    assert set(by) == {"bireach-plus", "naive"}  # naive always runs: it is the baseline
    for r in records:
        assert r["sims"] == 2 and r["rounds"] == 3 and r["errors"] == 0
        rounds = r["rounds_core_s_per_sim"]
        assert len(rounds) == 3 and all(c > 0 for c in rounds)
        assert r["core_s_per_sim"] == pytest.approx(median(rounds), abs=1e-4)
    assert by["naive"]["core_s_vs_naive"] == 1.0
    ratios = [p / n for p, n in zip(by["bireach-plus"]["rounds_core_s_per_sim"],
                                    by["naive"]["rounds_core_s_per_sim"], strict=True)]
    assert by["bireach-plus"]["core_s_vs_naive"] == pytest.approx(median(ratios), rel=1e-2)
    assert by["bireach-plus"]["rounds_core_s_vs_naive"] == pytest.approx(ratios, rel=1e-2)
    assert by["naive"]["rounds_core_s_vs_naive"] == [1.0, 1.0, 1.0]
    # the steps are the runs' own (the same two episodes every round)
    from sumo_bireach.network import load_roadmap
    from sumo_bireach.runner.episode.loop import run_episode
    from sumo_bireach.scenario import generate_scenario

    rm = load_roadmap(ROOT / "networks" / "synthetic")
    steps = {p: sum(run_episode(rm, generate_scenario(rm, 0, i, Config()), p, Config()).row[
        "steps"] for i in range(2)) / 2 for p in by}
    assert {p: by[p]["steps_per_sim"] for p in by} == pytest.approx(steps, abs=0.01)
    assert by["naive"]["steps_vs_naive"] == 1.0
    assert by["bireach-plus"]["steps_vs_naive"] == pytest.approx(
        steps["bireach-plus"] / steps["naive"], abs=1e-3)
    assert by["bireach-plus"]["per_step_vs_naive"] == pytest.approx(
        by["bireach-plus"]["core_s_vs_naive"] / by["bireach-plus"]["steps_vs_naive"], rel=1e-2)
    text = format_bench(records, nets, scenarios=2)
    assert "medians of 3 rounds" in text
    assert "target: bireach-plus <= 0.25 core-s/sim at j=1" in text
    each = ", ".join(f"{q:.2f}" for q in by["bireach-plus"]["rounds_core_s_vs_naive"])
    verdict = "meets" if by["bireach-plus"]["core_s_vs_naive"] <= 3.5 else "MISSES"
    assert (f"target: bireach-plus <= 3.5 x naive at j=1: "
            f"{by['bireach-plus']['core_s_vs_naive']:.2f} ({verdict}; rounds {each})") in text
    assert "target: bireach <= 1.8" not in text  # only the planners the bench ran
    with pytest.raises(InputError, match="--rounds"):
        run_bench(Config(), ["naive"], jobs_list=(1,), scenarios=1, rounds=0)


def test_bench_env_times_both_ways_on_the_same_steps(capsys):
    from sumo_bireach.errors import InputError
    from sumo_bireach.network import load_roadmap
    from sumo_bireach.runner.bench.env import bench_env_command, format_bench_env, run_bench_env
    from sumo_bireach.runner.episode.loop import run_episode
    from sumo_bireach.scenario import generate_scenario

    cfg = Config()
    res = run_bench_env(cfg, scenarios=2, rounds=2, root=ROOT / "networks" / "synthetic")
    assert res["networks"] == ["synthetic"] and res["rounds"] == 2
    # every step of naive's two episodes, twice, both ways (the loop's first step has no
    # predecessor to be timed from)
    rm = load_roadmap(ROOT / "networks" / "synthetic")
    naive_steps = sum(run_episode(rm, generate_scenario(rm, 0, i, cfg), "naive", cfg).row["steps"]
                      for i in range(2))
    assert res["steps"] == {"env": 2 * naive_steps, "loop": 2 * (naive_steps - 2)}
    for key in ("loop", "env"):
        assert 0 < res["median_ms"][key] <= res["p90_ms"][key]
    assert res["ratio"] == pytest.approx(res["median_ms"]["env"] / res["median_ms"]["loop"],
                                         rel=1e-2)
    text = format_bench_env(res)
    assert "ratio env / loop (medians)" in text and "target <= 1.2" in text
    with pytest.raises(InputError, match="--rounds"):
        run_bench_env(cfg, scenarios=1, rounds=0)
    with pytest.raises(InputError, match="--scenarios"):
        run_bench_env(cfg, scenarios=0)
    assert bench_env_command(cfg, scenarios=1, rounds=1, as_json=True,
                             root=ROOT / "networks") == 0
    out = json.loads(capsys.readouterr().out)
    assert out["networks"][0] == "synthetic" and len(out["networks"]) == 3
