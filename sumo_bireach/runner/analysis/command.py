"""``sumo-bireach report``: summary.csv, table.md and the figures from a runs.csv (or
runs.csv.gz, or its parts runs-*.csv.gz), with the paired comparisons asked for."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path

from ...errors import InputError
from ...outputs import check_output_dir
from ...records import RUNS_PARTS, read_runs_files, runs_files
from .figures import REPORT_FIGURES, draw_report_figures
from .report import (
    SUMMARY_CSV,
    TABLE_MD,
    compare,
    compare_markdown,
    planner_order,
    table_data,
    write_reports,
)


def check_out(runs_paths: Sequence[Path], out: Path) -> None:
    """``out`` may take the report's files, and none of them is one of the runs files."""
    check_output_dir(out, "--out")
    for name in (SUMMARY_CSV, TABLE_MD, *REPORT_FIGURES):
        target = out / name
        for runs_path in runs_paths:
            if target.exists() and target.samefile(runs_path):
                raise InputError(f"--out {out}: the report's {name} would overwrite its input "
                                 f"{runs_path}; write the report elsewhere")


def _pairs_arg(specs: Sequence[str], planners: set[str]) -> list[tuple[str, str]]:
    pairs = []
    for spec in specs:
        names = [s.strip() for s in spec.split(",")]
        if len(names) != 2 or not all(names):
            raise InputError(f"--compare {spec!r}: expected two planners, A,B")
        for n in names:
            if n not in planners:
                raise InputError(f"--compare: planner {n!r} is not in the runs "
                                 f"({', '.join(planner_order(planners))})")
        pairs.append((names[0], names[1]))
    return pairs


def report_command(results: Path, *, out: Path | None = None,
                   compare_pairs: Sequence[str] = (), as_json: bool = False) -> int:
    """``sumo-bireach report DIR [--out DIR] [--compare A,B] [--json]``: summary.csv, table.md
    and PNGs from runs.csv (or runs.csv.gz, or its parts runs-*.csv.gz).

    Args:
        results: a results folder, or its runs file.
        out: where to write (default: the results folder).
        compare_pairs: paired comparisons to print, each ``"A,B"``.
        as_json: print the table's numbers as JSON instead of the tables.
    """
    results = Path(results)
    runs_paths = runs_files(results)
    runs_from = runs_paths[0] if len(runs_paths) == 1 else (
        f"{len(runs_paths)} parts {results / RUNS_PARTS}")
    out = Path(out) if out is not None else (results if results.is_dir() else results.parent)
    check_out(runs_paths, out)
    rows = read_runs_files(runs_paths).rows()
    if not rows:
        raise InputError(f"{runs_from}: no runs")
    planners = {r["planner"] for r in rows}
    pairs = _pairs_arg(compare_pairs, planners)
    summary_path, table_path, table = write_reports(rows, out)
    pngs = draw_report_figures(rows, out)
    extra = [compare(rows, a, b) for a, b in pairs]
    if as_json:
        data = table_data(rows)
        data["compare"] = extra
        print(json.dumps(data, sort_keys=True, default=_json_default))
        return 0
    print(table, end="")
    if extra:
        print()
        print(compare_markdown(extra), end="")
    print()
    print(f"{len(rows)} runs from {runs_from}")
    for p in (summary_path, table_path, *pngs):
        print(f"wrote {p}")
    return 0


def _json_default(x):
    if isinstance(x, float) and math.isnan(x):
        return None
    return str(x)
