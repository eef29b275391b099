"""runs.csv while a sweep runs: the crash-safe journal, and its sorted final form.

While a sweep runs, every finished run is appended as ONE complete line by a single ``write()``
on an ``O_APPEND`` descriptor and then ``fsync``'d. A process killed with SIGKILL cannot stop a
write to a regular file half-way, so the file only ever holds whole rows; a torn last line (power
loss) is dropped on the next read. When the sweep ends the file is rewritten sorted by
(network, scenario_index, planner) through a temporary file and ``os.replace``, so its bytes do not
depend on the order in which runs finished (nor on ``--jobs``).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

from ...outputs import atomic_write_text
from ...records import HEADER, RunsTable, read_runs

if TYPE_CHECKING:
    from typing_extensions import Self


class RunsJournal:
    """Append-only writer of runs.csv (or another CSV with ``header``): one ``write()`` +
    ``fsync`` per finished run."""

    def __init__(self, path: Path, header: str = HEADER) -> None:
        self.path = Path(path)
        if not self.path.exists() or self.path.stat().st_size == 0:
            atomic_write_text(self.path, header)
        self._fd: int | None = os.open(self.path, os.O_WRONLY | os.O_APPEND)

    def append(self, line: str) -> None:
        """Append one complete row line (from :func:`~sumo_bireach.records.format_row`) durably."""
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
