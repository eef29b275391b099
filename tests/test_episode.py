"""Whole episodes: reproducibility, and the two references on 50 synthetic scenarios."""

from __future__ import annotations

import pytest

from sumo_bireach.records import RESULT_COLUMNS
from sumo_bireach.runner.episode.command import write_trace
from sumo_bireach.runner.episode.loop import run_episode
from sumo_bireach.scenario import generate_scenario

TIMING = {c for c in RESULT_COLUMNS if c.endswith("_ms") or c.startswith("wall_")}


def _untimed_trace(path):
    lines = path.read_text().splitlines()
    return [",".join(line.split(",")[:-1]) for line in lines]  # planner_ms is the last column


@pytest.mark.sumo
def test_same_inputs_give_identical_rows_and_traces(rm, cfg, tmp_path):
    sc = generate_scenario(rm, 5, 3, cfg)
    runs = [run_episode(rm, sc, "naive", cfg, record=True) for _ in range(2)]
    rows = [{k: v for k, v in r.row.items() if k not in TIMING} for r in runs]
    assert rows[0] == rows[1]
    for i, r in enumerate(runs):
        write_trace(r, tmp_path / f"t{i}.csv")
    assert _untimed_trace(tmp_path / "t0.csv") == _untimed_trace(tmp_path / "t1.csv")
    assert len(_untimed_trace(tmp_path / "t0.csv")) == runs[0].row["steps"] + 1  # header


@pytest.mark.slow
def test_oracle_never_collides_and_naive_does(rm, cfg):
    outcomes = {"oracle": [], "naive": []}
    for i in range(50):
        sc = generate_scenario(rm, 0, i, cfg)
        for p in outcomes:
            outcomes[p].append(run_episode(rm, sc, p, cfg).row["outcome"])
    assert "error" not in outcomes["oracle"] + outcomes["naive"]
    assert outcomes["oracle"].count("collision") == 0
    assert outcomes["oracle"].count("goal") == 50
    assert outcomes["naive"].count("collision") >= 1  # occlusion matters
