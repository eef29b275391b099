"""Every committed network is usable: a generated scenario with `oracle` reaches its goal."""

from __future__ import annotations

from pathlib import Path

import pytest
from tool_modules import load_tool

from sumo_bireach.network import load_roadmap
from sumo_bireach.runner.episode.loop import run_episode
from sumo_bireach.scenario import generate_scenario

NETWORKS = sorted(p for p in (Path(__file__).resolve().parents[1] / "networks").iterdir()
                  if (p / "meta.json").is_file())


def test_the_committed_set_has_two_cities_and_at_least_73_real_networks():
    cities = {p.name.split("-")[0] for p in NETWORKS if p.name != "synthetic"}
    assert {"austin", "helsinki"} <= cities
    assert len([p for p in NETWORKS if p.name != "synthetic"]) >= 73
    assert any(p.name == "synthetic" for p in NETWORKS)


@pytest.mark.slow
@pytest.mark.parametrize("folder", NETWORKS, ids=[p.name for p in NETWORKS])
def test_oracle_reaches_the_goal(folder, cfg):
    rm = load_roadmap(folder, cfg.world)
    sc = generate_scenario(rm, 0, 0, cfg)
    assert sc.others, "the scenario has traffic"
    row = run_episode(rm, sc, "oracle", cfg).row
    assert row["outcome"] == "goal", row


def test_committed_subset_rule():
    tool = load_tool("build_networks")
    names = ["a-30", "a-4", "b-7", "a-100", "b-2", "c-1"]
    # round-robin over cities a, b, c, then a again; lowest node ids first (a-4, a-30; not a-100)
    assert tool.select(names, 4) == ["a-30", "a-4", "b-2", "c-1"]
    assert tool.select(names, 5) == ["a-30", "a-4", "b-2", "b-7", "c-1"]
    assert tool.select(names, 99) == sorted(names)
    committed = [p.name for p in NETWORKS if p.name != "synthetic"]
    helsinki = [n for n in committed if n.startswith("helsinki-")]
    austin = sorted(int(n.split("-")[1]) for n in committed if n.startswith("austin-"))
    assert len(committed) == 73 and len(austin) == 73 - len(helsinki)
