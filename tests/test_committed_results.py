"""The committed results: the raw runs in docs/data rebuild the published table byte for byte,
and they keep the exact oracle's invariants over every committed network and scenario."""

from __future__ import annotations

import csv
import gzip
import io
from pathlib import Path

import pytest
from oracle_invariants import check_oracle_invariants

from sumo_bireach.records import read_rows, strip_timing
from sumo_bireach.runner.analysis.report import table_markdown

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "docs" / "data"

pytestmark = pytest.mark.unit


def _feasibility(folder: Path) -> list[dict[str, str]]:
    with gzip.open(folder / "feasibility.csv.gz", "rt", newline="") as fh:
        return list(csv.DictReader(io.StringIO(fh.read())))


def test_report_of_the_raw_runs_is_the_published_table():
    rows = read_rows(DATA / "runs.csv.gz")
    assert len({r["network"] for r in rows}) == 74
    published = (ROOT / "docs" / "figures" / "sweep" / "table.md").read_text()
    assert table_markdown(rows) == published
    assert published in (ROOT / "docs" / "results.md").read_text()


@pytest.mark.parametrize("folder", [DATA, DATA / "seed1"], ids=["seed0", "seed1"])
def test_the_oracle_invariants_hold_on_every_committed_run(folder):
    """Once per scenario a verdict; every run that reached the goal was in a feasible scenario;
    the oracle reaches the goal in every feasible one; an infeasible one names its blockers."""
    feas = _feasibility(folder)
    rows = read_rows(folder / "runs.csv.gz")
    verdict = check_oracle_invariants(feas, rows)
    assert {(r["network"], r["scenario_index"]) for r in rows} == set(verdict)
    oracle = [r for r in rows if r["planner"] == "oracle"]
    assert len(oracle) == len(verdict)
    # the new oracle reaches the goal in at least as many scenarios as naive, everywhere
    for net in {r["network"] for r in rows}:
        goals = {p: sum(r["outcome"] == "goal" for r in rows
                        if r["network"] == net and r["planner"] == p)
                 for p in ("oracle", "naive")}
        assert goals["oracle"] >= goals["naive"], (net, goals)


@pytest.mark.skipif(not (DATA / "paper-scale" / "config.toml").is_file(),
                    reason="no paper-scale sweep committed yet")
def test_report_of_the_paper_scale_runs_is_its_published_table():
    """Table 1 at the paper's scale (tools/make_results.py --paper-scale): the committed raw
    runs rebuild its table, which docs/results.md shows."""
    rows = read_rows(DATA / "paper-scale")
    assert len({r["network"] for r in rows}) == 74
    published = (ROOT / "docs" / "figures" / "paper-scale" / "table.md").read_text()
    assert table_markdown(rows) == published
    assert published in (ROOT / "docs" / "results.md").read_text()


@pytest.mark.skipif(not (DATA / "paper-scale" / "config.toml").is_file(),
                    reason="no paper-scale sweep committed yet")
def test_the_paper_scale_runs_are_whole_stages_that_contain_the_headline():
    """The paper-scale sweep grows in stages (--scenarios 300, 500, ... resumed): every
    intersection has every planner's runs of the same scenario indices 0..N-1, and the runs of
    the headline's scenarios are the headline's runs (same scenarios, config and planners)."""
    rows = read_rows(DATA / "paper-scale")
    planners = sorted({r["planner"] for r in rows})
    n = 1 + max(int(r["scenario_index"]) for r in rows)
    keys = {(r["network"], int(r["scenario_index"]), r["planner"]) for r in rows}
    nets = {r["network"] for r in rows}
    assert len(keys) == len(rows) == len(nets) * n * len(planners)
    assert all(r["outcome"] != "error" for r in rows)
    feas = _feasibility(DATA / "paper-scale")
    assert {(f["network"], int(f["scenario_index"])) for f in feas} == {k[:2] for k in keys}
    head = {(r["network"], int(r["scenario_index"]), r["planner"]): r
            for r in read_rows(DATA / "runs.csv.gz") if r["planner"] in planners}
    assert head and set(head) <= keys
    mine = {(r["network"], int(r["scenario_index"]), r["planner"]): r for r in rows}
    for k, r in head.items():  # every column but this machine's timings
        assert strip_timing([r]) == strip_timing([mine[k]]), k


def test_no_committed_data_file_outgrows_the_repository_limit():
    """A long sweep is published in parts (tools/make_results.py), so that every file of
    docs/data stays below 5 MiB however many stages it grows by."""
    sizes = {str(p.relative_to(DATA)): p.stat().st_size for p in DATA.rglob("*") if p.is_file()}
    assert sizes and max(sizes.values()) < 5 * 2**20, max(sizes.items(), key=lambda kv: kv[1])
