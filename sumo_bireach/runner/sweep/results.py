"""runs.csv: the crash-safe journal of a sweep, its sorted final form, and reading it back.

While a sweep runs, every finished run is appended as ONE complete line by a single ``write()``
on an ``O_APPEND`` descriptor and then ``fsync``'d. A process killed with SIGKILL cannot stop a
write to a regular file half-way, so the file only ever holds whole rows; a torn last line (power
loss) is dropped on the next read. When the sweep ends the file is rewritten sorted by
(network, scenario_index, planner) through a temporary file and ``os.replace``, so its bytes do not
depend on the order in which runs finished (nor on ``--jobs``).

Every value is written on one physical line (line breaks in messages become spaces), which is
what lets a line be a row.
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
from typing import TYPE_CHECKING, Any

from ...errors import InputError
from ..episode.loop import RESULT_COLUMNS

if TYPE_CHECKING:
    from typing_extensions import Self

RUNS_CSV = "runs.csv"
KEY_COLUMNS = ("network", "scenario_index", "planner")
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

    def rows(self) -> list[dict[str, str]]:
        """The rows as ``{column: text}``, sorted by key."""
        return [_parse(self.lines[k]) for k in sorted(self.lines)]

    def sorted_text(self) -> str:
        return HEADER + "".join(self.lines[k] for k in sorted(self.lines))


def _parse(line: str) -> dict[str, str]:
    values = next(csv.reader([line]))
    return dict(zip(RESULT_COLUMNS, values, strict=True))


def read_runs(path: Path, repair: bool = False) -> RunsTable:
    """Read a runs.csv; an incomplete last line is ignored (and cut off when ``repair``).

    Raises:
        InputError: the header is not this version's columns, or a complete line is malformed.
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
        if key in table.lines:  # a retried error row: the later line replaces it
            table.duplicates += 1
            del table.lines[key]
        table.lines[key] = line
    return table


def read_rows(path: Path) -> list[dict[str, str]]:
    """The rows of a runs.csv as ``{column: text}``, sorted by (network, scenario, planner)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"no runs.csv found: {path}")
    return read_runs(path).rows()


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory descriptors
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def atomic_write_text(path: Path, text: str) -> None:
    """Write a file so that readers see either the old or the new content, never a part."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "w", encoding="utf-8", newline="") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    _fsync_dir(path.parent)


class RunsJournal:
    """Append-only writer of runs.csv (or another CSV with ``header``): one ``write()`` +
    ``fsync`` per finished run."""

    def __init__(self, path: Path, header: str = HEADER) -> None:
        self.path = Path(path)
        if not self.path.exists() or self.path.stat().st_size == 0:
            atomic_write_text(self.path, header)
        self._fd: int | None = os.open(self.path, os.O_WRONLY | os.O_APPEND)

    def append(self, line: str) -> None:
        """Append one complete row line (from :func:`format_row`) durably."""
        if self._fd is None:
            raise ValueError("journal is closed")
        data = line.encode("utf-8")
        view = memoryview(data)
        while view:  # regular files never write short, but do not assume it
            n = os.write(self._fd, view)
            view = view[n:]
        os.fsync(self._fd)

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def finalize_runs(path: Path) -> RunsTable:
    """Rewrite runs.csv sorted by key (atomically); returns the table."""
    table = read_runs(path, repair=True)
    text = table.sorted_text()
    if Path(path).read_text(encoding="utf-8") != text:
        atomic_write_text(path, text)
    return table


def strip_timing(rows: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Rows without their timing columns (for comparing two sweeps)."""
    return [{k: v for k, v in r.items() if not is_timing_column(k)} for r in rows]
