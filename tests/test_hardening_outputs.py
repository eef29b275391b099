"""Issue "Hardening, round two": every output error is one clean line.

A bad output path or option is one line on stderr and exit 2 before any work, leaving nothing
behind (root writes almost anywhere, so the unwritable places are /proc and /sys, and files
where folders are expected); `report` refuses rows it cannot count and never overwrites its
input; a sweep that cannot write stops with one line and keeps its rows; a sweep whose runs
errored exits 3; killed workers leave no temporary folders.
"""

from __future__ import annotations

import csv
import errno
import gzip
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from sumo_bireach.api import Planner
from sumo_bireach.cli import main as cli_main
from sumo_bireach.planners.naive import NaivePlanner
from sumo_bireach.records import RESULT_COLUMNS, format_row, read_runs, strip_timing
from sumo_bireach.runner.sweep import journal

ROOT = Path(__file__).resolve().parents[1]
SYNTHETIC = ROOT / "networks" / "synthetic"
TESTS_DIR = Path(__file__).resolve().parent
COMMITTED_RUNS = ROOT / "docs" / "data" / "runs.csv.gz"


def _cli(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sumo_bireach.cli", *args], cwd=ROOT,
                          capture_output=True, text=True, env=env, timeout=600)


def _one_line(p: subprocess.CompletedProcess, code: int, pattern: str) -> None:
    assert p.returncode == code, (p.returncode, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sumo-bireach: error: "), p.stderr
    assert re.search(pattern, lines[0]), lines[0]
    assert "Traceback" not in p.stderr


def _tree(folder: Path) -> dict[str, bytes]:
    """Every file and folder under ``folder`` with its bytes: what must not change."""
    return {str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else b"/")
            for p in sorted(folder.rglob("*"))}


# --- test-only planners, imported by name ("<this module>:Class") in worker processes ---------


class RaisePlanner(Planner):
    """Raises on its first call."""

    name = "raise"

    def _plan(self, obs):
        raise RuntimeError("planted failure")


class KillSelfPlanner(NaivePlanner):
    """Kills its own process half a second into the run, when SUMO's temporary folder exists:
    what a segfaulting SUMO does to a worker."""

    def _plan(self, obs):
        if obs.t_s > 0.5:
            os.kill(os.getpid(), signal.SIGKILL)
        return super()._plan(obs)


# --- the table of bad outputs -------------------------------------------------------------------


def _edit_cell(line: str, column: str, value: str) -> str:
    """A runs.csv line with one cell replaced."""
    cells = next(csv.reader([line]))
    cells[RESULT_COLUMNS.index(column)] = value
    return format_row(dict(zip(RESULT_COLUMNS, cells, strict=True)))


@pytest.fixture()
def places(tmp_path) -> Path:
    """A folder with what the cases need: a small valid results folder (``res``), the same
    rows with one bad cell each (``goal``: outcome GOAL on line 5; ``fast``: a terminal speed
    that is not a number on line 3), a runs file named like the report's own output
    (``named``), a plain file (``afile``) and a tiny OSM extract."""
    lines = gzip.decompress(COMMITTED_RUNS.read_bytes()).decode().splitlines(keepends=True)
    lines = lines[:41]  # the header and 40 rows
    for name, lineno, column, value in (("res", None, None, None),
                                        ("goal", 5, "outcome", "GOAL"),
                                        ("fast", 3, "terminal_speed_mps", "fast")):
        rows = list(lines)
        if lineno:
            rows[lineno - 1] = _edit_cell(rows[lineno - 1], column, value)
        (tmp_path / name).mkdir()
        (tmp_path / name / "runs.csv").write_text("".join(rows))
    (tmp_path / "named").mkdir()
    (tmp_path / "named" / "summary.csv").write_text("".join(lines))
    (tmp_path / "afile").write_text("keep me\n")
    (tmp_path / "tiny.osm").write_text('<?xml version="1.0"?>\n<osm version="0.6"></osm>\n')
    return tmp_path


NET = str(SYNTHETIC)
RUN = ["run", NET, "--planner", "naive"]
# run's outputs in places that cannot be written: (option, path, the folder it names)
UNWRITABLE = [("--plot", "/proc/x", "/proc"), ("--plot", "/sys/x", "/sys"),
              ("--trace", "/proc/version", "/proc"), ("--export-sumo", "/sys/x", "/sys"),
              ("--save-scenario", "/proc/x.toml", "/proc"), ("--explain", "/proc/x/e.csv", "/proc")]
CASES = [(RUN + [flag, path], 2, f"{flag} {re.escape(path)}: cannot write in {folder}")
         for flag, path, folder in UNWRITABLE] + [
    # run: a file in the way, drawing options
    (RUN + ["--plot", "{tmp}/afile/frames"], 2, r"--plot .*afile/frames: .*afile is not a folder"),
    (RUN + ["--animate"], 2, r"--animate: needs --plot DIR"),
    (RUN + ["--plot", "{tmp}/frames", "--frames", "0"], 2, r"--frames: must be at least 1, got 0"),
    (RUN + ["--plot", "{tmp}/f", "--frames", "-2"], 2, r"--frames: must be at least 1, got -2"),
    # sweep
    (["sweep", NET, "--scenarios", "1", "--planners", "naive", "--out", "/proc/x"], 2,
     r"--out /proc/x: cannot write in /proc"),
    (["sweep", NET, "--scenarios", "1", "--planners", "naive", "--out", "/sys/x/y"], 2,
     r"--out /sys/x/y: cannot write in /sys"),
    # report: bad places, its own input, values it cannot count
    (["report", "{tmp}/res", "--out", "/proc/x"], 2, r"--out /proc/x: cannot write in /proc"),
    (["report", "{tmp}/res", "--out", "{tmp}/res/runs.csv"], 2,
     r"--out .*res/runs\.csv: is a file, expected a folder"),
    (["report", "{tmp}/res", "--out", "{tmp}/afile/report"], 2, r"afile is not a folder"),
    (["report", "{tmp}/named/summary.csv"], 2,
     r"--out .*named: the report's summary\.csv would overwrite its input .*summary\.csv"),
    (["report", "{tmp}/goal"], 2,
     r"goal/runs\.csv:5: outcome 'GOAL' is not one of goal, collision, timeout, error"),
    (["report", "{tmp}/fast", "--out", "{tmp}/fast-report"], 2,
     r"fast/runs\.csv:3: terminal_speed_mps 'fast' is not a number"),
    # networks
    (["networks", "synthetic", "-o", "/proc/x"], 2, r"-o /proc/x: cannot write in /proc"),
    (["networks", "synthetic", "-o", "{tmp}/afile"], 2, r"-o .*afile: is a file"),
    (["networks", "synthetic", "-o", "{tmp}/afile/net"], 2, r"afile is not a folder"),
    (["networks", "build", "{tmp}/tiny.osm", "-o", "/proc/x"], 2,
     r"-o /proc/x: cannot write in /proc"),
    (["networks", "build", "{tmp}/tiny.osm", "-o", "/sys/nets"], 2,
     r"-o /sys/nets: cannot write in /sys"),
    (["networks", "build", "{tmp}/tiny.osm", "-o", "{tmp}/afile/nets"], 2,
     r"afile is not a folder"),
    # config: never over an existing file without --force
    (["config", "-o", "{tmp}/afile"], 2, r"-o .*afile: exists \(use --force to replace it\)"),
    (["config", "-o", "/proc/x.toml"], 2, r"-o /proc/x\.toml: cannot write in /proc"),
    # figures
    (["figures", "baseline1", "--out", "/proc/x"], 2, r"--out /proc/x: cannot write in /proc"),
    # bench: the oracle reads hidden state, not the recorded observations
    (["bench", "planners", "--planners", "naive,oracle"], 2,
     r"--planners: oracle reads hidden vehicles"),
]


@pytest.mark.sumo
@pytest.mark.parametrize("argv, code, pattern", CASES,
                         ids=[" ".join(c[0][:1] + c[0][2:]) for c in CASES])
def test_a_bad_output_is_one_line_and_leaves_nothing_behind(places, argv, code, pattern):
    before = _tree(places)
    p = _cli(*(a.replace("{tmp}", str(places)) for a in argv))
    _one_line(p, code, pattern)
    assert "network " not in p.stdout  # no result row: nothing ran
    assert _tree(places) == before


# --- frames ---------------------------------------------------------------------------------------


@pytest.mark.unit
def test_no_key_frame_is_not_one_key_frame():
    from sumo_bireach.viz.frames import key_frame_indices

    with pytest.raises(ValueError, match="n_frames must be at least 1"):
        key_frame_indices([object()] * 5, 0)


# --- config -o --force --------------------------------------------------------------------------


@pytest.mark.unit
def test_config_replaces_a_file_only_with_force(tmp_path, capsys):
    target = tmp_path / "new" / "c.toml"
    assert cli_main(["config", "-o", str(target)]) == 0  # its folder is made
    text = target.read_text()
    target.write_text("mine\n")
    assert cli_main(["config", "-o", str(target)]) == 2
    assert target.read_text() == "mine\n"
    assert cli_main(["config", "-o", str(target), "--force"]) == 0
    assert target.read_text() == text and text.startswith("[")
    assert sorted(p.name for p in target.parent.iterdir()) == ["c.toml"]  # no temporary file


# --- sweep without Ray ----------------------------------------------------------------------------


@pytest.mark.unit
def test_sweep_with_an_unusable_ray_writes_nothing(tmp_path):
    fake = tmp_path / "fake"
    (fake / "ray").mkdir(parents=True)
    (fake / "ray" / "__init__.py").write_text('raise ImportError("no ray here")\n')
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(fake), *sys.path]))
    out = tmp_path / "out"
    p = _cli("sweep", NET, "--scenarios", "1", "--planners", "naive", "--executor", "ray",
             "--out", str(out), "--no-progress", env=env)
    _one_line(p, 2, r"--executor ray needs Ray")
    assert not out.exists()


# --- a sweep on a full disk -----------------------------------------------------------------------


def _sweep_argv(out: Path, scenarios: int = 4) -> list[str]:
    """A small sweep of naive on the synthetic network, one job, into ``out``."""
    return ["sweep", NET, "--scenarios", str(scenarios), "--planners", "naive", "--jobs", "1",
            "--out", str(out), "--no-progress"]


@pytest.mark.slow
def test_a_full_disk_stops_the_sweep_with_one_line_and_the_rerun_recovers(tmp_path, monkeypatch,
                                                                        capsys):
    reference = tmp_path / "reference"
    assert cli_main(_sweep_argv(reference)) == 0
    capsys.readouterr()

    real_append = journal.RunsJournal.append
    written = []

    def full_disk(self, line):  # two rows fit; the third is cut off half-way, as ENOSPC does
        if self.path.name != "runs.csv":
            return real_append(self, line)
        if len(written) == 2:
            os.write(self._fd, line.encode()[: len(line) // 2])
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        written.append(line)
        return real_append(self, line)

    monkeypatch.setattr(journal.RunsJournal, "append", full_disk)
    out = tmp_path / "full"
    assert cli_main(_sweep_argv(out)) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert re.fullmatch(r"sumo-bireach: error: cannot write .*full/runs\.csv: No space left on "
                        r"device; the 2 finished rows before it are kept; rerun the same "
                        r"command to continue", err[0]), err[0]
    left = read_runs(out / "runs.csv")
    assert len(left.lines) == 2 and left.torn_bytes > 0  # whole rows, and a partial last one

    monkeypatch.setattr(journal.RunsJournal, "append", real_append)  # space again
    assert cli_main(_sweep_argv(out)) == 0
    assert "4 runs requested, 2 already done, 2 run now" in capsys.readouterr().out
    assert strip_timing(read_runs(out / "runs.csv").rows()) == \
        strip_timing(read_runs(reference / "runs.csv").rows())
    assert (out / "table.md").read_bytes() == (reference / "table.md").read_bytes()


# --- exit 3: a sweep that finished with error rows ---------------------------------------------


@pytest.mark.slow
def test_a_sweep_whose_runs_errored_exits_3_and_a_failed_run_1(tmp_path, monkeypatch, capsys):
    monkeypatch.syspath_prepend(str(TESTS_DIR))  # the workers import this module by name
    bad = f"{__name__}:RaisePlanner"
    out = tmp_path / "o"
    argv = ["sweep", NET, "--scenarios", "2", "--planners", f"naive,{bad}", "--jobs", "1",
            "--out", str(out), "--no-progress"]
    assert cli_main(argv) == 3
    printed = capsys.readouterr().out
    assert "4 runs requested" in printed and "; 2 errors" in printed
    rows = read_runs(out / "runs.csv").rows()
    assert sorted(r["outcome"] == "error" for r in rows) == [False, False, True, True]
    assert (out / "table.md").is_file()  # the sweep finished: its report is written
    # a rerun retries the errors, which fail again: still 3; naive alone is clean again: 0
    assert cli_main(argv) == 3
    assert cli_main(["sweep", NET, "--scenarios", "2", "--planners", "naive", "--jobs", "1",
                     "--out", str(out), "--no-progress"]) == 0
    capsys.readouterr()
    # `run` keeps exit 1 for a failed run, with its row
    assert cli_main(["run", NET, "--planner", bad]) == 1
    got = capsys.readouterr()
    assert "outcome" in got.out and "planted failure" in got.err


# --- killed workers leave no temporary folders -----------------------------------------------


@pytest.mark.slow
def test_killed_workers_leave_no_temporary_folders(tmp_path):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = dict(os.environ, TMPDIR=str(tmp),
               PYTHONPATH=os.pathsep.join([str(TESTS_DIR), *sys.path]))
    out = tmp_path / "o"
    p = _cli("sweep", NET, "--scenarios", "2", "--planners", f"{__name__}:KillSelfPlanner",
             "--jobs", "2", "--out", str(out), "--no-progress", env=env)
    assert p.returncode == 3, p.stderr
    rows = read_runs(out / "runs.csv").rows()
    assert len(rows) == 2 and all("SIGKILL" in r["error"] for r in rows)
    assert sorted(p.name for p in tmp.iterdir()) == []


# --- bench planners with a planner that raises --------------------------------------------------


@pytest.mark.sumo
def test_bench_shows_a_raising_planner_in_its_row_and_exits_1(monkeypatch):
    monkeypatch.syspath_prepend(str(TESTS_DIR))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(TESTS_DIR), *sys.path]))
    p = _cli("bench", "planners", "--planners", f"naive,{__name__}:RaisePlanner", "--calls", "3",
             env=env)
    _one_line(p, 1, r"bench planners: test_hardening_outputs:RaisePlanner failed "
                    r"\(0 particles, light\): RuntimeError: planted failure \(and 1 more cases\)")
    table = p.stdout.splitlines()
    naive = [ln for ln in table if ln.startswith("naive ")]
    raising = [ln for ln in table if ln.startswith(f"{__name__}:RaisePlanner")]
    assert len(naive) == 2 and all("error" not in ln for ln in naive)  # still timed
    assert len(raising) == 2 and all(ln.endswith("error: RuntimeError: planted failure")
                                     for ln in raising)


@pytest.mark.slow
def test_a_resumed_sweep_refuses_a_row_it_cannot_count(tmp_path):
    """A runs.csv holding an outcome ``GOAL`` (hand-edited, or another tool's) is refused by the
    resuming sweep, naming the file, the line and the value; before, the sweep counted that
    run as done and reported it as safe."""
    out = tmp_path / "o"
    argv = ["sweep", NET, "--scenarios", "2", "--planners", "naive", "--jobs", "1",
            "--out", str(out), "--no-progress"]
    assert cli_main(argv) == 0
    lines = (out / "runs.csv").read_text().splitlines(keepends=True)
    lines[2] = _edit_cell(lines[2], "outcome", "GOAL")
    (out / "runs.csv").write_text("".join(lines))
    before = _tree(out)
    p = _cli(*argv)
    _one_line(p, 2, r"o/runs\.csv:3: outcome 'GOAL' is not one of goal, collision, timeout, "
                    r"error")
    assert _tree(out) == before
