"""``bench planners``: one record per (planner, particles, case) with the documented keys."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

from sumo_bireach.config import Config
from sumo_bireach.runner import bench
from sumo_bireach.runner.bench import bench_command

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.sumo


def test_bench_planners_json_has_light_and_heavy_cases(capsys, monkeypatch):
    monkeypatch.setattr(bench, "NETWORKS_ROOT", ROOT / "networks")
    args = argparse.Namespace(bench_command="planners", planners=["bireach", "naive"],
                              particles=[100], calls=3, json=True)
    assert bench_command(args, Config()) == 0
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
    args = argparse.Namespace(bench_command="feasibility", scenarios=3, json=True)
    assert bench_command(args, Config()) == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec["networks"] == 1 and rec["scenarios"] == 3 and 0 <= rec["feasible"] <= 3
    assert 0 < rec["search_median_ms"] <= rec["search_p95_ms"] <= rec["search_max_ms"]
    assert rec["ratio_search_to_sim"] == pytest.approx(
        rec["search_median_ms"] / rec["naive_sim_median_ms"], rel=0.02)
