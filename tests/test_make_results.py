"""tools/make_results.py's paper-scale section: a real (tiny) sweep is published to the data
folder and tabled, and its raw runs rebuild the table byte for byte."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from tool_modules import load_tool

from sumo_bireach.records import read_rows
from sumo_bireach.runner.analysis.report import table_markdown

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.slow


def test_the_paper_scale_section_publishes_and_tables_its_sweep(tmp_path, monkeypatch):
    tool = load_tool("make_results")
    results, data, figs = tmp_path / "results", tmp_path / "data", tmp_path / "figures"
    monkeypatch.setattr(tool, "DATA", data)
    monkeypatch.setattr(tool, "FIGS", figs)
    assert tool._paper_scale(results) == ""  # no sweep yet: no section
    subprocess.run([sys.executable, "-m", "sumo_bireach.cli", "sweep",
                    str(ROOT / "networks" / "synthetic"), "--scenarios", "2", "--planners",
                    "naive,bireach", "--out", str(results / "paper-scale"), "--no-progress",
                    "--jobs", "1"], cwd=ROOT, check=True, capture_output=True)
    md = tool._paper_scale(results)
    table = (figs / "paper-scale" / "table.md").read_text()
    assert table in md and "The paper's numbers" in md
    assert "2 scenarios at each" in md and "a stage of the paper's 1000" in md
    rows = read_rows(data / "paper-scale" / "runs.csv.gz")
    assert len(rows) == 4 and table_markdown(rows) == table
    assert (data / "paper-scale" / "feasibility.csv.gz").is_file()


def _sweep(out: Path, scenarios: int, planners: str) -> str:
    proc = subprocess.run([sys.executable, "-m", "sumo_bireach.cli", "sweep",
                           str(ROOT / "networks" / "synthetic"), "--scenarios", str(scenarios),
                           "--planners", planners, "--out", str(out), "--no-progress",
                           "--jobs", "1"], cwd=ROOT, check=True, capture_output=True, text=True)
    return proc.stdout


def test_a_new_machine_resumes_from_the_committed_runs(tmp_path, monkeypatch):
    """The published copies seed the sweep folders a fresh checkout lacks: the sweeps then find
    every run done, and paper-scale starts from the headline's runs of its planners (the same
    scenarios under the same config), so only the scenarios beyond the headline's run."""
    tool = load_tool("make_results")
    data, old, new = tmp_path / "data", tmp_path / "old", tmp_path / "new"
    monkeypatch.setattr(tool, "DATA", data)
    _sweep(old / "paper", 2, "naive,oracle,bireach")
    tool._publish(old / "paper", data)

    assert tool.restore(new, data) == ["paper"]
    assert tool.restore(new, data) == []  # never over a folder that has runs
    assert (new / "paper" / "runs.csv").read_bytes() == (old / "paper" / "runs.csv").read_bytes()
    assert "6 runs requested, 6 already done" in _sweep(new / "paper", 2, "naive,oracle,bireach")

    monkeypatch.setattr(tool, "PAPER_SCALE_PLANNERS", "bireach,naive")
    assert tool.seed_paper_scale(new) == 4  # 2 scenarios x (bireach, naive); no oracle
    assert tool.seed_paper_scale(new) == 0  # paper-scale has runs: left alone
    seeded = read_rows(new / "paper-scale" / "runs.csv")
    assert {r["planner"] for r in seeded} == {"bireach", "naive"}
    out = _sweep(new / "paper-scale", 3, "bireach,naive")
    assert "6 runs requested, 4 already done" in out
    rows = read_rows(new / "paper-scale" / "runs.csv")
    assert len(rows) == 6
    key = ("network", "scenario_index", "planner")
    kept = {tuple(r[k] for k in key): r for r in rows}
    for r in seeded:  # the seeded rows are kept as they were
        assert kept[tuple(r[k] for k in key)] == r


def test_a_long_sweep_is_published_in_parts_that_restore_its_runs(tmp_path, monkeypatch):
    """Runs spanning more than one block of scenario indices are published as parts; read
    together (report, api) they are the sweep's rows, restored they are its runs.csv byte for
    byte, and publishing again with one block leaves runs.csv.gz alone (no stale parts)."""
    tool = load_tool("make_results")
    results, data, new = tmp_path / "results", tmp_path / "data", tmp_path / "new"
    _sweep(results, 3, "naive")
    monkeypatch.setattr(tool, "PART_SCENARIOS", 2)
    tool._publish(results, data)
    assert sorted(p.name for p in data.glob("runs*")) == ["runs-0000-0001.csv.gz",
                                                          "runs-0002-0003.csv.gz"]
    part = read_rows(data / "runs-0002-0003.csv.gz")
    assert {r["scenario_index"] for r in part} == {"2"}
    assert read_rows(data) == read_rows(results / "runs.csv")
    assert tool.restore(new, data) == ["paper"]
    assert (new / "paper" / "runs.csv").read_bytes() == (results / "runs.csv").read_bytes()

    monkeypatch.setattr(tool, "PART_SCENARIOS", 100)
    tool._publish(results, data)
    assert sorted(p.name for p in data.glob("runs*")) == ["runs.csv.gz"]
    assert read_rows(data) == read_rows(results / "runs.csv")
