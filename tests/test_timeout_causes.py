"""tools/timeout_causes.py on real bireach-plus timeouts: a zone it names as blocked by hidden
vehicles is one that a car at the assumed speed could reach, from the edge of the view, before
the ego's fastest go plan clears it (a closed-form bound on the numbers it prints)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from tool_modules import load_tool

from sumo_bireach.cli import main as cli_main
from sumo_bireach.config import Config
from sumo_bireach.network import load_roadmap
from sumo_bireach.records import read_rows
from sumo_bireach.scenario import generate_scenario

ROOT = Path(__file__).resolve().parents[1]
# bireach-plus times out in three of this network's first four scenarios (root seed 0)
NET = ROOT / "networks" / "austin-152447356"
SCENARIOS = 4

pytestmark = pytest.mark.sumo


def test_a_zone_blocked_by_hidden_vehicles_cannot_be_cleared_before_they_arrive():
    tool, cfg = load_tool("timeout_causes"), Config()
    pc = cfg.bireach_plus
    rm = load_roadmap(NET, cfg.world)
    hidden_blocked = 0
    for i in range(SCENARIOS):
        row, check = tool._last_check(rm, generate_scenario(rm, 0, i, cfg), cfg)
        if row["outcome"] != "timeout":
            continue
        s, t, gates, agents, s0, v0, clear_s, _ = check
        assert len(s) >= 2, "the main check (go plan first), not the emergency stop's"
        fastest = s[0].max(axis=0)  # the go plans' farthest position at each check time
        for kind, visible, ahead, clear in tool.blockers(check):
            assert kind.split("-")[0] in ("cross", "merge") and ahead <= clear
            if not kind.endswith("hidden"):
                continue
            hidden_blocked += 1
            # the ego passes the clearing point no earlier than this (inf: not within the
            # horizon); the check compares a step's end [t_j, t_j+1] with its start
            past = np.flatnonzero(fastest >= s0 + clear)
            t_clear = float(t[past[0]]) if len(past) else np.inf
            assert visible <= pc.hidden_speed_mps * (t_clear + pc.check_dt_s) + 1e-9, \
                (kind, visible, clear, t_clear)
    assert hidden_blocked, "no zone blocked by hidden vehicles in these timeouts"


def test_it_reruns_the_timeouts_of_a_sweep_and_tallies_them(tmp_path, capsys):
    out = tmp_path / "sweep"
    assert cli_main(["sweep", str(NET), "--scenarios", str(SCENARIOS), "--planners",
                     "bireach-plus", "--jobs", "1", "--out", str(out), "--no-progress"]) == 0
    timeouts = [r for r in read_rows(out / "runs.csv") if r["outcome"] == "timeout"]
    assert timeouts
    capsys.readouterr()
    assert load_tool("timeout_causes").main([str(out), "--sample", "10", "--networks",
                                             str(ROOT / "networks")]) == 0
    text = capsys.readouterr().out
    runs = [line for line in text.splitlines() if line.startswith(NET.name)]
    assert len(runs) == len(timeouts)
    assert f"{len(timeouts)} of {len(timeouts)} timeouts" in text
    tally = sum(int(line.split()[-1]) for line in text.splitlines()
                if line.startswith("  ") and line.split()[-1].isdigit())
    assert tally >= len(timeouts)  # each run counts once per kind of blocker it has
