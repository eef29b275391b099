"""Planners of one's own: the example package installs into a fresh virtual environment, runs by
its entry-point name in a sweep beside bireach, and its rows say where it came from; a planner
that raises or returns NaN gives error rows, never a dead sweep."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
import sysconfig
import time
from pathlib import Path

import pytest

from sumo_bireach.api import Command, Planner
from sumo_bireach.config import Config
from sumo_bireach.errors import InputError
from sumo_bireach.planners.registry import planner_class
from sumo_bireach.runner.sweep.sweep import find_networks, run_sweep

ROOT = Path(__file__).resolve().parents[1]
SYNTHETIC = ROOT / "networks" / "synthetic"
TESTS_DIR = Path(__file__).resolve().parent


class NaNPlanner(Planner):
    """Returns NaN after 1 s."""

    name = "nan"

    def _plan(self, obs):
        return Command(math.nan if obs.t_s > 1.0 else 0.0)


class NotAPlanner:
    pass


@pytest.mark.unit
def test_module_class_specs_must_be_planners():
    assert planner_class(f"{__name__}:NaNPlanner") is NaNPlanner
    with pytest.raises(InputError, match="not a subclass of sumo_bireach.api.Planner"):
        planner_class(f"{__name__}:NotAPlanner")
    with pytest.raises(InputError, match="cannot be imported"):
        planner_class("no_such_module_xyz:Planner")
    with pytest.raises(InputError, match="unknown planner 'no-such'"):
        planner_class("no-such")


@pytest.mark.slow
def test_a_planner_returning_nan_gives_error_rows(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(TESTS_DIR))
    res = run_sweep(find_networks([SYNTHETIC]), ["bireach", "test_external:NaNPlanner"], 2, 0,
                    tmp_path, Config(), jobs=2, progress=False)
    rows = list(csv.DictReader((tmp_path / "runs.csv").open()))
    bad = [r for r in rows if r["planner"] == "test_external:NaNPlanner"]
    assert len(bad) == 2 and all(r["outcome"] == "error" for r in bad)
    assert all("non-finite acceleration" in r["error"] for r in bad)
    assert all(r["outcome"] != "error" for r in rows if r["planner"] == "bireach")
    assert res.errors == 2


@pytest.mark.slow
def test_the_example_planner_installs_into_a_fresh_venv_and_runs_beside_bireach(tmp_path):
    """A new virtual environment sees this one's packages (a .pth file: no download), and the
    example is pip-installed into it; `gap` is then a planner name."""
    venv = tmp_path / "venv"
    t0 = time.monotonic()
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    py = venv / "bin" / "python"
    site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()"
                           "['purelib'])"], check=True, capture_output=True, text=True)
    purelib = Path(site.stdout.strip())
    here = [sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"], str(ROOT)]
    (purelib / "outer-env.pth").write_text("\n".join(dict.fromkeys(here)) + "\n")
    subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-deps",
                    str(ROOT / "examples" / "gap-planner")], check=True)
    t_install = time.monotonic() - t0
    names = subprocess.run([str(py), "-c", "from sumo_bireach.planners.registry import "
                            "available; print(' '.join(available()))"],
                           check=True, capture_output=True, text=True).stdout.split()
    assert "gap" in names and names[0] == "bireach"
    out = tmp_path / "res"
    t0 = time.monotonic()
    p = subprocess.run([str(py), "-m", "sumo_bireach.cli", "sweep", str(SYNTHETIC),
                        "--scenarios", "3", "--planners", "bireach,gap", "--jobs", "2", "--out",
                        str(out), "--no-progress"], capture_output=True, text=True, cwd=tmp_path)
    t_run = time.monotonic() - t0
    assert p.returncode == 0, p.stderr
    rows = list(csv.DictReader((out / "runs.csv").open()))
    assert sorted({r["planner"] for r in rows}) == ["bireach", "gap"] and len(rows) == 6
    gap = [r for r in rows if r["planner"] == "gap"]
    assert all(r["outcome"] in ("goal", "collision", "timeout") for r in gap)
    assert {r["planner_source"] for r in gap} == {
        "gap_planner:GapPlanner (sumo-bireach-gap-planner 0.1.0)"}
    assert "| gap |" in (out / "table.md").read_text()
    # it runs alone too, by name, and in the planner benchmark
    r = subprocess.run([str(py), "-m", "sumo_bireach.cli", "run", str(SYNTHETIC), "--planner",
                        "gap", "--json"], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0 and json.loads(r.stdout)["planner"] == "gap"
    print(f"example planner: venv + install {t_install:.1f} s, sweep of 6 runs {t_run:.1f} s")
