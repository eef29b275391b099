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
    assert table in md and "The paper's numbers" in md and "up to 2 scenarios" in md
    rows = read_rows(data / "paper-scale" / "runs.csv.gz")
    assert len(rows) == 4 and table_markdown(rows) == table
    assert (data / "paper-scale" / "feasibility.csv.gz").is_file()
