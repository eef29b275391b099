"""The result rows, the lowest layer that the runner packages and viz share: the columns of
runs.csv and of a trace, the outcomes, the baselines' citations, and a row's text form in
runs.csv (one row, one physical line) with its reading back.

Every value is written on one physical line (line breaks in messages become spaces), which is
what lets a line be a row: the sweep's journal (:mod:`~sumo_bireach.runner.sweep.journal`)
appends whole lines, and a torn last line (power loss) is dropped on reading.
"""

from __future__ import annotations

import csv
import gzip
import io
import math
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import InputError

# How an episode ends (SPEC §3); ``error``: the run failed (its message is kept).
OUTCOMES = ("goal", "collision", "timeout", "error")

# The columns of runs.csv (SPEC §8), in order. Timing columns end in _ms or start with wall_.
RESULT_COLUMNS = (
    "network", "scenario_index", "root_seed", "planner", "ego_movement", "ego_direction",
    "n_others", "traffic_model", "feasible", "outcome", "time_to_goal_s", "sim_time_s",
    "terminal_speed_mps", "max_decel_mps2", "abrupt_brakes", "max_jerk_mps3", "min_distance_m",
    "collision_other", "collision_other_observed", "collision_time_s", "error", "steps",
    "planner_mean_ms", "planner_p95_ms", "wall_time_s", "sumo_version", "package_version",
    "planner_source", "config_hash",
)

TRACE_COLUMNS = ("t_s", "ego_s_m", "ego_x_m", "ego_y_m", "speed_mps", "accel_mps2",
                 "command_accel_mps2", "command_speed_mps", "risk", "observed", "hidden",
                 "planner_output", "planner_ms")

# The reimplemented baselines and the papers they come from (reports and figures say so).
BASELINES = {"leading-edge": "Orzechowski et al. 2018",
             "occluded-particles": "Yu et al. 2019"}

RUNS_CSV = "runs.csv"
# A long sweep's runs published in parts, by blocks of scenario indices (``runs-0100-0199.csv.gz``,
# tools/make_results.py): read together, they are the sweep's runs.csv.
RUNS_PARTS = "runs-*.csv.gz"
HEADER = ",".join(RESULT_COLUMNS) + "\n"

RunKey = tuple[str, int, str]


def is_timing_column(name: str) -> bool:
    """Columns that measure time on this machine (differ between otherwise identical runs)."""
    return name.endswith("_ms") or name.startswith("wall_")


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if type(value).__module__ == "numpy" and hasattr(value, "item"):
        value = value.item()  # numpy scalars print as e.g. np.float64(1.5)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else str(value)
    return str(value).replace("\r", " ").replace("\n", " ")


def format_row(row: Mapping[str, Any]) -> str:
    """One result row as one CSV line (ending in a newline), columns in ``RESULT_COLUMNS`` order."""
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow([_cell(row.get(c, "")) for c in RESULT_COLUMNS])
    return buf.getvalue()


def row_key(row: Mapping[str, Any]) -> RunKey:
    """The identity of a run: (network, scenario_index, planner)."""
    return str(row["network"]), int(row["scenario_index"]), str(row["planner"])


@dataclass
class RunsTable:
    """The rows of a runs.csv, as their exact text lines keyed by run, in file order."""

    lines: dict[RunKey, str] = field(default_factory=dict)
    torn_bytes: int = 0  # size of a dropped incomplete last line
    duplicates: int = 0  # repeated keys (the last one is kept: a retry replaces an error row)

    def add(self, key: RunKey, line: str) -> None:
        """A run's line; a repeated key replaces the earlier line (a retried error row)."""
        if key in self.lines:
            self.duplicates += 1
            del self.lines[key]
        self.lines[key] = line

    def rows(self) -> list[dict[str, str]]:
        """The rows as ``{column: text}``, sorted by key."""
        return [_parse(self.lines[k]) for k in sorted(self.lines)]

    def sorted_text(self) -> str:
        return HEADER + "".join(self.lines[k] for k in sorted(self.lines))


# The values the readers of runs.csv count and average (the report, a resumed sweep): each
# cell must be one of these, or a number (or empty).
_CHOICES = {"outcome": OUTCOMES, "feasible": ("", "true", "false"),
            "collision_other_observed": ("", "true", "false")}
_NUMBERS = ("time_to_goal_s", "terminal_speed_mps", "max_decel_mps2", "abrupt_brakes",
            "planner_mean_ms")


def _bad_cell(column: str, value: str) -> str | None:
    """What is wrong with one counted cell (None: nothing)."""
    if column in _CHOICES:
        return None if value in _CHOICES[column] else (
            f"one of {', '.join(c or '(empty)' for c in _CHOICES[column])}")
    if value == "":
        return None
    try:
        float(value)
    except ValueError:
        return "a number"
    return None


def _parse(line: str) -> dict[str, str]:
    values = next(csv.reader([line]))
    return dict(zip(RESULT_COLUMNS, values, strict=True))


def read_runs(path: Path, repair: bool = False) -> RunsTable:
    """Read a runs.csv; an incomplete last line is ignored (and cut off when ``repair``).

    Raises:
        InputError: the header is not this version's columns, or a complete line is malformed
            or holds a value its readers cannot count (e.g. an outcome ``GOAL``), naming the
            file, the line and the value.
    """
    path = Path(path)
    data = path.read_bytes()
    if path.suffix == ".gz":
        try:
            data = gzip.decompress(data)
        except (OSError, EOFError) as exc:
            raise InputError(f"{path}: not a readable gzip file ({exc})") from None
        repair = False
    table = RunsTable()
    end = data.rfind(b"\n") + 1  # everything after the last newline is a torn write
    table.torn_bytes = len(data) - end
    if repair and table.torn_bytes:
        with open(path, "r+b") as fh:
            fh.truncate(end)
            fh.flush()
            os.fsync(fh.fileno())
    text = data[:end].decode("utf-8", errors="replace")
    if not text:
        return table
    header, _, body = text.partition("\n")
    if header + "\n" != HEADER:
        raise InputError(f"{path}: its columns are not those of this sumo-bireach version "
                         "(use --force to start over, or a new --out)")
    n = len(RESULT_COLUMNS)
    for lineno, line in enumerate(body.splitlines(keepends=True), start=2):
        values = next(csv.reader([line]))
        if len(values) != n:
            raise InputError(f"{path}:{lineno}: expected {n} fields, found {len(values)}")
        row = dict(zip(RESULT_COLUMNS, values, strict=True))
        try:
            key = row_key(row)
        except ValueError:
            raise InputError(f"{path}:{lineno}: scenario_index is not an integer") from None
        for col in (*_CHOICES, *_NUMBERS):
            want = _bad_cell(col, row[col])
            if want is not None:
                raise InputError(f"{path}:{lineno}: {col} {row[col]!r} is not {want}")
        table.add(key, line)
    return table


def runs_files(path: Path) -> list[Path]:
    """The runs of a results folder: its runs.csv, else runs.csv.gz, else its parts
    (``runs-*.csv.gz``, in name order); a file is its own runs.

    Raises:
        InputError: none of them there.
    """
    path = Path(path)
    if path.is_file():
        return [path]
    for name in (RUNS_CSV, RUNS_CSV + ".gz"):
        if (path / name).is_file():
            return [path / name]
    parts = sorted(p for p in path.glob(RUNS_PARTS) if p.is_file())
    if parts:
        return parts
    raise InputError(f"no runs.csv found: {path} (nor runs.csv.gz, nor parts {RUNS_PARTS})")


def read_runs_files(paths: Iterable[Path]) -> RunsTable:
    """The runs of several files as one table (a run in two files: the later file's line)."""
    table = RunsTable()
    for path in paths:
        part = read_runs(path)
        table.torn_bytes += part.torn_bytes
        table.duplicates += part.duplicates
        for key, line in part.lines.items():
            table.add(key, line)
    return table


def read_rows(path: Path) -> list[dict[str, str]]:
    """The rows of a runs file, or of a results folder's runs (:func:`runs_files`), as
    ``{column: text}``, sorted by (network, scenario, planner)."""
    return read_runs_files(runs_files(path)).rows()


def strip_timing(rows: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Rows without their timing columns (for comparing two sweeps)."""
    return [{k: v for k, v in r.items() if not is_timing_column(k)} for r in rows]
