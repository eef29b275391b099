"""The planner is kept apart from the tool, and the buildings are not silently lost (issue
"Hardening, round two").

What a planner prints (stdout or stderr, in its ``__init__`` or ``plan``) goes into the trace and a
failed run's error, never into the tool's output; a planner's ``sys.exit`` is an error row (exit
1), not the tool's exit; Ctrl-C still stops the tool. With ``world.occluders = "osm"`` a missing
buildings file is one line naming it (exit 2); an empty one is no buildings.
"""

from __future__ import annotations

import csv
import gzip
import json
import os
import re
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from sumo_bireach.config import Config
from sumo_bireach.runner.sweep.executors import RunTask, execute

ROOT = Path(__file__).resolve().parents[1]
SYNTHETIC = ROOT / "networks" / "synthetic"
MODULE = "isolation_planners"

# Planners of one's own that misbehave, run as `--planner isolation_planners:NAME`.
PLANNERS = '''
import os, signal, sys, warnings
from sumo_bireach.api import Command, Planner, desired_for


class Chatty(Planner):
    name = "chatty"

    def __init__(self, *args):
        super().__init__(*args)
        print("chatty: hello from __init__")

    def _plan(self, obs):
        print(f"chatty: step {obs.t_s:.1f}")
        print("chatty: to stderr", file=sys.stderr)
        warnings.warn("chatty: a warning")
        return Command(desired_for(obs, self.config.desired, self.config.ego.accel_min_mps2))


class ExitInPlan(Planner):
    name = "exit-in-plan"

    def _plan(self, obs):
        if obs.t_s > 0.25:
            sys.exit(3)
        return Command(0.0)


class ExitInInit(Planner):
    name = "exit-in-init"

    def __init__(self, *args):
        super().__init__(*args)
        sys.exit(3)

    def _plan(self, obs):
        return Command(0.0)


class ExitWithMessage(Planner):
    name = "exit-with-message"

    def _plan(self, obs):
        sys.exit("the planner gave up")


class PrintThenRaise(Planner):
    name = "print-then-raise"

    def _plan(self, obs):
        print("diagnostics: gap 4.2 m")
        raise ValueError("boom")


class CtrlC(Planner):
    name = "ctrl-c"

    def _plan(self, obs):
        print("ctrl-c: pressing it")
        os.kill(os.getpid(), signal.SIGINT)  # as if the user pressed Ctrl-C during plan()
        return Command(0.0)
'''


@pytest.fixture
def planners_dir(tmp_path: Path) -> Path:
    """A folder holding the misbehaving planners' module."""
    folder = tmp_path / "planners"
    folder.mkdir()
    (folder / f"{MODULE}.py").write_text(PLANNERS)
    return folder


def _default_sigint() -> None:
    """In the child before it runs: Ctrl-C's default action, as in a terminal. A suite started
    in the background (``cmd &``, nohup) hands its children SIGINT ignored, and Python then
    never turns SIGINT into KeyboardInterrupt."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _cli(planners_dir: Path, *args: str) -> subprocess.CompletedProcess:
    """The real CLI in a subprocess, with the planners' module importable."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(planners_dir), *filter(None, [os.environ.get("PYTHONPATH")])]))
    return subprocess.run([sys.executable, "-m", "sumo_bireach.cli", *args], cwd=ROOT,
                          capture_output=True, text=True, env=env, preexec_fn=_default_sigint)


def _network(tmp_path: Path, buildings: str) -> Path:
    """The synthetic network with its buildings file as asked: ``keep``, ``missing`` or
    ``empty`` (a polygon file without polygons)."""
    if buildings == "keep":
        return SYNTHETIC
    net = tmp_path / f"synthetic-{buildings}"
    shutil.copytree(SYNTHETIC, net)
    path = net / "buildings.poly.xml.gz"
    if buildings == "missing":
        path.unlink()
    else:
        path.write_bytes(gzip.compress(b'<?xml version="1.0"?>\n<additional>\n</additional>\n',
                                       mtime=0))
    return net


OSM = ("--set", "world.occluders=osm")

# (id, the network's buildings file, the run's arguments, exit code, regex of the one stderr
# line; None: nothing on stderr)
CASES = [
    ("osm occluders, buildings file missing", "missing", ("--planner", "naive", *OSM), 2,
     r"^sumo-bireach: error: .*synthetic-missing/buildings\.poly\.xml\.gz: buildings file not "
     r"found \(world\.occluders = \"osm\""),
    ("osm occluders, buildings file empty", "empty", ("--planner", "naive", *OSM), 0, None),
    ("a planner printing to stdout and stderr", "keep",
     ("--planner", f"{MODULE}:Chatty"), 0, None),
    ("a planner calling sys.exit(3) in plan", "keep",
     ("--planner", f"{MODULE}:ExitInPlan"), 1,
     r"^sumo-bireach: error: the run failed: the planner called sys\.exit\(3\) in plan$"),
    ("a planner calling sys.exit(3) in __init__", "keep",
     ("--planner", f"{MODULE}:ExitInInit"), 1,
     r"^sumo-bireach: error: the run failed: the planner called sys\.exit\(3\) in __init__$"),
    ("a planner calling sys.exit with a message", "keep",
     ("--planner", f"{MODULE}:ExitWithMessage"), 1,
     r"^sumo-bireach: error: the run failed: the planner called "
     r"sys\.exit\('the planner gave up'\) in plan$"),
    ("a planner printing, then raising", "keep",
     ("--planner", f"{MODULE}:PrintThenRaise"), 1,
     r"^sumo-bireach: error: the run failed: ValueError: boom \[_plan\]; the planner wrote: "
     r"diagnostics: gap 4\.2 m"),
]


@pytest.mark.sumo
@pytest.mark.parametrize("buildings, args, code, line", [c[1:] for c in CASES],
                         ids=[c[0] for c in CASES])
def test_run_keeps_the_planner_apart_and_the_buildings_in(tmp_path, planners_dir, buildings,
                                                         args, code, line):
    net = _network(tmp_path, buildings)
    p = _cli(planners_dir, "run", str(net), "--json", *args)
    assert p.returncode == code, (p.returncode, p.stdout[-500:], p.stderr)
    assert "Traceback" not in p.stderr
    lines = p.stderr.strip().splitlines()
    if line is None:
        assert lines == [], p.stderr
    else:
        assert len(lines) == 1 and re.search(line, lines[0]), p.stderr
    if code == 2:  # refused before any work: no row
        assert p.stdout == ""
        return
    row = json.loads(p.stdout)  # the whole of stdout is the row: nothing the planner printed
    assert (row["outcome"] == "error") == (code == 1), row
    if code == 1:
        assert lines[0].endswith(row["error"])  # the row keeps the same message


@pytest.mark.sumo
def test_the_trace_holds_what_the_planner_printed(tmp_path, planners_dir):
    trace = tmp_path / "trace.csv"
    p = _cli(planners_dir, "run", str(SYNTHETIC), "--planner", f"{MODULE}:Chatty", "--trace",
             str(trace))
    assert p.returncode == 0 and p.stderr == "", p.stderr
    assert "chatty" not in p.stdout
    rows = list(csv.DictReader(trace.open()))
    assert rows[0]["planner_output"].startswith(
        "chatty: hello from __init__ chatty: step 0.0 chatty: to stderr")
    assert "chatty: a warning" in rows[0]["planner_output"]
    for row in rows[1:]:
        assert row["planner_output"].startswith(f"chatty: step {float(row['t_s']):.1f} ")
        assert "__init__" not in row["planner_output"]


@pytest.mark.sumo
def test_ctrl_c_in_a_planner_still_stops_run(planners_dir):
    p = _cli(planners_dir, "run", str(SYNTHETIC), "--planner", f"{MODULE}:CtrlC")
    assert p.returncode == 130, (p.returncode, p.stderr)
    assert p.stderr.strip() == "sumo-bireach: interrupted"  # the tool's stderr is its own again
    assert "outcome" not in p.stdout and "ctrl-c" not in p.stdout


@pytest.mark.sumo
def test_a_sweep_worker_turns_a_planner_exit_into_its_error_row(planners_dir, monkeypatch):
    monkeypatch.syspath_prepend(str(planners_dir))
    task = RunTask("synthetic", str(SYNTHETIC), 0, 0, f"{MODULE}:ExitInPlan", "true")
    result = execute(task, Config())  # a SystemExit would end the worker (and this test)
    assert result.row["outcome"] == "error"
    assert result.row["error"] == "the planner called sys.exit(3) in plan"
    assert result.row["planner"] == f"{MODULE}:ExitInPlan" and result.row["feasible"] == "true"


@pytest.mark.slow
def test_a_sweep_table_is_not_interleaved_with_a_planner_output(tmp_path, planners_dir):
    out = tmp_path / "results"
    p = _cli(planners_dir, "sweep", str(SYNTHETIC), "--scenarios", "2", "--planners",
             f"naive,{MODULE}:Chatty", "--jobs", "1", "--out", str(out), "--no-progress")
    assert p.returncode == 0, p.stderr
    assert "chatty" not in p.stdout and p.stderr == "", p.stderr
    assert p.stdout.startswith("sweep: 4 runs requested")
    with open(out / "runs.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 4 and "error" not in {r["outcome"] for r in rows}
