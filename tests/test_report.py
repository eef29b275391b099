"""runs.csv journal and reading, summary.csv, table.md and the report command, on hand-made rows
(no SUMO)."""

from __future__ import annotations

import csv
import gzip
import io
from pathlib import Path

import pytest

from sumo_bireach.errors import InputError
from sumo_bireach.records import (
    HEADER,
    RESULT_COLUMNS,
    format_row,
    is_timing_column,
    read_rows,
    read_runs,
)
from sumo_bireach.runner.analysis.command import report_command
from sumo_bireach.runner.analysis.report import (
    planner_order,
    summarize,
    table_markdown,
    write_reports,
)
from sumo_bireach.runner.sweep.journal import RunsJournal, finalize_runs
from sumo_bireach.runner.sweep.progress import Progress, format_duration

pytestmark = pytest.mark.unit


def _row(network: str, index: int, planner: str, outcome: str = "goal", **kw) -> dict:
    row = {c: "" for c in RESULT_COLUMNS}
    row.update(network=network, scenario_index=index, root_seed=0, planner=planner,
               ego_movement="S2C_0>C2N_0", ego_direction="straight", n_others=2,
               outcome=outcome, terminal_speed_mps=9.0, max_decel_mps2=1.0, abrupt_brakes=0,
               steps=100, planner_mean_ms=1.5, planner_p95_ms=2.0, wall_time_s=0.3,
               sumo_version="1.28.0", package_version="0.1.0", config_hash="abc123abc123")
    if outcome == "goal":
        row["time_to_goal_s"] = 10.0
    if outcome == "collision":
        row.update(collision_other="o1", collision_other_observed="false")
    if outcome == "error":
        row.update(terminal_speed_mps="", max_decel_mps2="", abrupt_brakes="", steps=0,
                   error="boom")
    row.update(kw)
    return row


def _text_rows(rows: list[dict]) -> list[dict[str, str]]:
    """What reading a runs.csv gives back: every value as text."""
    return [dict(zip(RESULT_COLUMNS, next(csv.reader([format_row(r)])), strict=True))
            for r in rows]


def _write_runs(path: Path, rows: list[dict]) -> None:
    path.write_text(HEADER + "".join(format_row(r) for r in rows))


# --- records.py, journal.py ---------------------------------------------------------------------


def test_format_row_keeps_one_row_per_line_and_round_trips():
    msg = 'ValueError: bad "quote", comma\nsecond line'
    line = format_row(_row("n", 0, "naive", "error", error=msg))
    assert line.endswith("\n") and line.count("\n") == 1
    back = dict(zip(RESULT_COLUMNS, next(csv.reader([line])), strict=True))
    assert back["error"] == 'ValueError: bad "quote", comma second line'
    assert back["scenario_index"] == "0" and back["terminal_speed_mps"] == ""


def test_timing_columns_are_named_ms_or_wall():
    timing = [c for c in RESULT_COLUMNS if is_timing_column(c)]
    assert timing == ["planner_mean_ms", "planner_p95_ms", "wall_time_s"]


def test_torn_last_line_is_dropped_and_repaired(tmp_path):
    p = tmp_path / "runs.csv"
    full = [format_row(_row("n", i, "naive")) for i in range(3)]
    p.write_text(HEADER + "".join(full) + full[0][:17])  # a write torn by a power cut
    t = read_runs(p)
    assert len(t.lines) == 3 and t.torn_bytes == 17
    assert p.read_text().endswith(full[0][:17])  # reading alone changes nothing
    read_runs(p, repair=True)
    assert p.read_text() == HEADER + "".join(full)


def test_duplicates_keep_the_last_and_bad_headers_are_refused(tmp_path):
    p = tmp_path / "runs.csv"
    a, b = format_row(_row("n", 0, "naive", "error")), format_row(_row("n", 0, "naive"))
    p.write_text(HEADER + a + b)  # an error row, then its retry
    t = read_runs(p)
    assert t.duplicates == 1 and list(t.lines.values()) == [b]
    p.write_text("network,planner\n" + a)
    with pytest.raises(InputError, match="columns"):
        read_runs(p)
    p.write_text(HEADER + "n,0,0\n")
    with pytest.raises(InputError, match=":2: expected"):
        read_runs(p)
    with pytest.raises(InputError, match="no runs.csv"):
        read_rows(tmp_path / "missing.csv")


def test_journal_appends_and_finalize_sorts_numerically(tmp_path):
    p = tmp_path / "runs.csv"
    order = [("b", 10, "naive"), ("a", 2, "oracle"), ("b", 9, "naive"), ("a", 2, "bireach")]
    with RunsJournal(p) as j:
        for n, i, pl in order:
            j.append(format_row(_row(n, i, pl)))
    assert p.read_text().splitlines()[0] + "\n" == HEADER
    assert len(p.read_text().splitlines()) == 5
    with RunsJournal(p) as j:  # reopening appends, it does not rewrite the header
        j.append(format_row(_row("a", 0, "naive")))
    finalize_runs(p)
    keys = [(r[0], int(r[1]), r[3]) for r in csv.reader(p.read_text().splitlines()[1:])]
    assert keys == [("a", 0, "naive"), ("a", 2, "bireach"), ("a", 2, "oracle"),
                    ("b", 9, "naive"), ("b", 10, "naive")]
    assert not list(tmp_path.glob(".*tmp*"))  # the temporary file was renamed into place


# --- report.py ----------------------------------------------------------------------------------


def _rows_three_networks() -> list[dict[str, str]]:
    """bireach: 1/4, 0/4, 2/4 collisions on A, B, C (one of C's with a vehicle it had observed);
    naive: 0 collisions, one error on A."""
    rows = []
    outcomes = {"A": ["collision", "goal", "goal", "goal"],
                "B": ["goal", "goal", "timeout", "goal"],
                "C": ["collision", "collision", "goal", "goal"]}
    for net, outs in outcomes.items():
        for i, o in enumerate(outs):
            seen = {"collision_other_observed": "true"} if (net, i) == ("C", 0) else {}
            feas = "false" if (net, i) == ("C", 1) else "true"  # no plan avoids C #1
            rows.append(_row(net, i, "bireach", o, terminal_speed_mps=float(i + 1),
                             feasible=feas, **seen))
            rows.append(_row(net, i, "naive", "error" if (net, i) == ("A", 0) else "goal",
                             feasible=feas))
    return _text_rows(rows)


def test_summary_rates_and_means():
    s = {(r["network"], r["planner"]): r for r in summarize(_rows_three_networks())}
    a = s[("A", "bireach")]
    assert a["runs"] == "4" and a["finished"] == "4" and a["collision_rate"] == "0.250000"
    assert a["goal_rate"] == "0.750000" and a["errors"] == "0"
    assert a["unobserved_collision_rate"] == "0.250000"
    assert a["mean_terminal_speed_mps"] == "2.500000"  # speeds 1, 2, 3, 4
    assert a["mean_time_to_goal_s"] == "10.000000"  # over the three goals only
    lo, hi = float(a["collision_rate_lo"]), float(a["collision_rate_hi"])
    assert lo < 0.25 < hi  # Wilson interval of 1 in 4
    n = s[("A", "naive")]
    # rates over the finished runs: the error is counted beside them, not as a goal or a miss
    assert n["runs"] == "4" and n["finished"] == "3" and n["errors"] == "1"
    assert n["goal_rate"] == "1.000000" and n["collision_rate"] == "0.000000"
    assert n["mean_terminal_speed_mps"] == "9.000000"  # the error row has no speed
    keys = list(s)
    assert keys[:6] == [(net, p) for net in "ABC" for p in ("bireach", "naive")]
    assert keys[6:] == [("ALL", "bireach"), ("ALL", "naive")]
    total = s[("ALL", "bireach")]
    assert total["median_collision_rate"] == "0.250000" and total["zero_collision_networks"] == "1"
    assert float(total["median_collision_rate_lo"]) <= 0.25 <= float(
        total["median_collision_rate_hi"])


def test_table_is_the_papers_form():
    table = table_markdown(_rows_three_networks())
    lines = table.splitlines()
    bireach = next(ln for ln in lines if ln.startswith("| bireach |"))
    naive = next(ln for ln in lines if ln.startswith("| naive |"))
    # median of 25 %, 0 %, 50 % is 25 %; only B had no collision
    assert bireach.startswith("| bireach | 25.00 [")
    assert "| 1 out of 3 [" in bireach
    # 3 of bireach's 12 runs collided, 2 avoidably (C #1 is infeasible): 16.67 %
    cells = [c.strip() for c in bireach.split("|")]
    assert cells[4].startswith("25.00 [") and cells[5] == "16.67"
    assert naive.startswith("| naive | 0.00 [0.00, 0.00] | 3 out of 3 [3, 3] |")
    assert naive.endswith("| 100.00 | 9.00 | 12 | 1 |")
    assert lines.index(bireach) < lines.index(naive)
    detail = [ln for ln in lines if ln.startswith("| bireach |")][1]
    assert "| 3 (2) | 1 |" in detail  # collisions (never observed), infeasible scenarios
    assert "not the authors' code" not in table  # no baseline in these runs
    assert "`naive` is a reference." in table
    assert "config hash: abc123abc123" in table and "SUMO 1.28.0" in table
    assert "scenarios per intersection: 4" in table
    # bireach vs naive paired: 3 scenarios only bireach collided in (A#0 naive failed: left out)
    pair = next(ln for ln in lines if ln.startswith("| bireach | naive |"))
    assert pair.startswith("| bireach | naive | 11 | 0 | 2 | 0 | 9 | 0.500 |")


def test_a_network_whose_runs_all_failed_is_not_a_zero_collision_network():
    rows = _text_rows([_row("A", i, "naive", "error") for i in range(3)]
                      + [_row("B", i, "naive") for i in range(3)])
    table = table_markdown(rows)
    line = next(ln for ln in table.splitlines() if ln.startswith("| naive |"))
    assert "| 1 out of 1 [" in line and line.endswith("| 6 | 3 |")


def test_planner_order_follows_the_registry():
    assert planner_order(["naive", "x:Custom", "bireach", "oracle", "leading-edge"]) == [
        "bireach", "leading-edge", "naive", "oracle", "x:Custom"]


def test_report_command_rebuilds_files_and_draws(tmp_path, capsys):
    rows = _rows_three_networks()
    res = tmp_path / "results"
    res.mkdir()
    _write_runs(res / "runs.csv", rows)
    write_reports(read_rows(res / "runs.csv"), tmp_path / "expected")
    assert report_command(res, out=None, compare_pairs=["naive,bireach"], as_json=False) == 0
    for name in ("summary.csv", "table.md"):
        assert (res / name).read_bytes() == (tmp_path / "expected" / name).read_bytes()
    for png in ("collision_rate_by_intersection.png", "terminal_speed.png", "outcomes.png"):
        assert (res / png).stat().st_size > 1000
    out = capsys.readouterr().out
    assert "| bireach | 25.00 [" in out and "| naive | bireach | 11 |" in out
    # the compressed form reads the same
    gz = tmp_path / "gz"
    gz.mkdir()
    (gz / "runs.csv.gz").write_bytes(gzip.compress((res / "runs.csv").read_bytes(), mtime=0))
    assert report_command(gz, out=None, compare_pairs=[], as_json=False) == 0
    assert (gz / "table.md").read_bytes() == (res / "table.md").read_bytes()
    with pytest.raises(InputError, match="not in the runs"):
        report_command(res, out=None, compare_pairs=["naive,oracle"], as_json=False)


# --- progress.py --------------------------------------------------------------------------------


def test_progress_lines_without_a_terminal():
    buf = io.StringIO()
    bar = Progress(40, already=20, stream=buf)
    for _ in range(20):
        bar.update()
    bar.close()
    lines = buf.getvalue().splitlines()
    assert lines[0].startswith("sweep: 20/40") and lines[-1].startswith("sweep: 40/40  100%")
    assert "runs/s" in lines[-1] and "ETA" in lines[-1]
    assert len(lines) <= 22
    assert format_duration(3725) == "1h02m" and format_duration(75) == "1m15s"
    assert format_duration(float("nan")) == "--"


def test_a_results_folder_takes_one_sweep_at_a_time(tmp_path):
    from sumo_bireach.runner.sweep.sweep import lock_results

    lock = lock_results(tmp_path)
    with pytest.raises(InputError, match="another sweep"):
        lock_results(tmp_path)
    lock.close()
    lock_results(tmp_path).close()  # free again once the first sweep is gone
