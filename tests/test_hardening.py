"""What a new user and a hostile tester broke (issue "Hardening"): each a regression test.

Bad input is one line on stderr and exit 2 before any work, nothing half-written is left; the
SUMO export replays the run; a slow lane does not break departures.
"""

from __future__ import annotations

import gzip
import json
import math
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from sumo_bireach.cli import main as cli_main
from sumo_bireach.config import Config
from sumo_bireach.errors import InputError
from sumo_bireach.network import load_roadmap
from sumo_bireach.runner.episode.loop import run_episode
from sumo_bireach.scenario import EgoSpec, Scenario, read_scenario, timed_other
from sumo_bireach.sumo_tools import tool_path

ROOT = Path(__file__).resolve().parents[1]
SYNTHETIC = ROOT / "networks" / "synthetic"


def _cli(*args: str, stdin=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sumo_bireach.cli", *args], cwd=ROOT,
                          capture_output=True, text=True)


def _one_line_exit_2(p: subprocess.CompletedProcess, pattern: str) -> None:
    assert p.returncode == 2, (p.returncode, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sumo-bireach: error: "), p.stderr
    assert re.search(pattern, lines[0]), lines[0]
    assert "Traceback" not in p.stderr


# --- 1. the SUMO export replays the run -------------------------------------------------------


def _fcd(path: Path) -> dict[tuple[float, str], tuple[float, float, float]]:
    out = {}
    for ts in ET.parse(path).getroot().iter("timestep"):
        t = round(float(ts.get("time")), 1)
        for v in ts.iter("vehicle"):
            out[(t, v.get("id"))] = (float(v.get("x")), float(v.get("y")), float(v.get("speed")))
    return out


@pytest.mark.sumo
def test_export_sumo_replays_the_run_in_the_sumo_binary(tmp_path):
    net = ROOT / "networks" / "austin-152393442"
    trace, out = tmp_path / "trace.csv", tmp_path / "export"
    p = _cli("run", str(net), "--index", "22", "--planner", "bireach", "--trace", str(trace),
             "--export-sumo", str(out), "--save-scenario", str(tmp_path / "sc.toml"))
    assert p.returncode == 0, p.stderr
    sc = read_scenario(tmp_path / "sc.toml")
    assert len(sc.others) == 5
    # the plain `sumo` binary on the export, with an FCD output
    fcd = tmp_path / "replay.fcd.xml"
    r = subprocess.run([tool_path("sumo"), "-c", str(out / "scenario.sumocfg"), "--fcd-output",
                        str(fcd), "--precision", "6", "--no-step-log", "true"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    replay = _fcd(fcd)
    speeds = {o.vehicle_id: o.speed_mps for o in sc.others}
    firsts = {}
    for (t, vid) in sorted(replay):
        firsts.setdefault(vid, t)
    assert set(firsts) == {"ego", *speeds}
    for (t, vid), (_x, _y, v) in replay.items():
        if vid in speeds and t > firsts[vid] + 1e-9:  # SUMO inserts at its own speed
            assert abs(v - speeds[vid]) < 0.01, (t, vid, v, speeds[vid])
    # the ego along the planner's trajectory: SUMO's front bumper = the trace's centre moved
    # half a length along the heading, at every step of the run
    import csv

    rows = list(csv.DictReader(trace.open()))
    assert len(rows) > 50
    worst = 0.0
    for row in rows[1:]:
        t = round(float(row["t_s"]), 1)
        x, y, _v = replay[(t, "ego")]
        cx, cy = float(row["ego_x_m"]), float(row["ego_y_m"])
        worst = max(worst, math.hypot(x - cx, y - cy))
    assert worst < 4.5 / 2 + 0.01  # the front is half a length from the centre
    text = (out / "buildings.add.xml").read_text()
    assert 'fill="1"' in text  # building outlines are drawn filled


# --- 3. a lane slower than the others' speeds --------------------------------------------------


@pytest.mark.sumo
def test_a_living_street_does_not_break_departures(tmp_path):
    slow = tmp_path / "slow"
    shutil.copytree(SYNTHETIC, slow)
    net = slow / "net.net.xml.gz"
    text = gzip.decompress(net.read_bytes()).decode()
    text = re.sub(r'(<lane id="W2C_0" [^>]*speed=")13\.89"', r'\g<1>2.78"', text)
    assert 'speed="2.78"' in text
    net.write_bytes(gzip.compress(text.encode(), mtime=0))
    meta = json.loads((slow / "meta.json").read_text())
    meta["name"] = "slow"
    (slow / "meta.json").write_text(json.dumps(meta))
    rm = load_roadmap(slow)
    other = timed_other(rm.movements["W2C_0>C2E_0"], "o0", 12.0, 3.0, 4.5, 0.1)
    m = rm.movements["S2C_0>C2N_0"]
    sc = Scenario("slow", str(slow), 0, 0, EgoSpec(m.movement_id, 50.0, 9.0, 140.0), (other,))
    res = run_episode(rm, sc, "naive", Config(), record=True)
    assert res.row["outcome"] != "error", res.row["error"]
    seen = [o.speed_mps for st in res.steps for o in st.snapshot.others]
    assert seen and max(abs(v - 12.0) for v in seen) < 1e-9


# --- 4. scenario files are read strictly -------------------------------------------------------


def _scenario_text() -> str:
    return (ROOT / "scenarios" / "orzechowski-2.toml").read_text()


@pytest.mark.unit
@pytest.mark.parametrize("edit, field", [
    (lambda t: t.replace("[[others]]", "[[other]]"), "other: unknown key"),
    (lambda t: t.replace("[ego]", "[ego]\ncolour = 'red'"), "ego.colour: unknown key"),
    (lambda t: re.sub(r"(\[\[others\]\][^\[]*?speed_mps = )[0-9.]+", r"\1true", t,
                      flags=re.S), r"others\[0\].speed_mps: must be a finite number"),
    (lambda t: re.sub(r"(\[\[others\]\][^\[]*?speed_mps = )[0-9.]+", r"\1-8.0", t,
                      flags=re.S), r"others\[0\].speed_mps: must be positive"),
    (lambda t: re.sub(r"(\[\[others\]\][^\[]*?depart_s = )[0-9.]+", r"\1-1.0", t,
                      flags=re.S), r"others\[0\].depart_s: must be at least 0"),
    (lambda t: re.sub(r"(\[\[others\]\][^\[]*?depart_s = )[0-9.]+", r"\1nan", t,
                      flags=re.S), r"others\[0\].depart_s: must be a finite number"),
    (lambda t: re.sub(r"index = \d+", "index = 4.7", t), "index: must be a non-negative integer"),
    (lambda t: re.sub(r"format = \d+", "format = 2", t), "format: must be 1"),
])
def test_bad_scenario_files_are_refused_naming_the_field(tmp_path, edit, field):
    text = edit(_scenario_text())
    assert text != _scenario_text()
    path = tmp_path / "bad.toml"
    net = (ROOT / "scenarios" / "networks" / "orzechowski").resolve()
    path.write_text(re.sub(r'network_path = "[^"]*"', f'network_path = "{net}"', text))
    with pytest.raises(InputError, match=field):
        read_scenario(path)


@pytest.mark.sumo
def test_a_start_beyond_the_route_is_refused_before_sumo_runs(tmp_path):
    text = _scenario_text()
    text = re.sub(r"start_front_s_m = [0-9.]+", "start_front_s_m = 5000.0", text)
    text = re.sub(r"goal_front_s_m = [0-9.]+", "goal_front_s_m = 6000.0", text)
    net = (ROOT / "scenarios" / "networks" / "orzechowski").resolve()
    text = re.sub(r'network_path = "[^"]*"', f'network_path = "{net}"', text)
    (tmp_path / "far.toml").write_text(text)
    p = _cli("run", str(tmp_path / "far.toml"))
    _one_line_exit_2(p, r"ego.start_front_s_m = 5000 is not on the ego's movement")


# --- 5. output paths are checked before the work -----------------------------------------------


@pytest.mark.sumo
@pytest.mark.parametrize("flag, make", [
    ("--plot", "file"), ("--export-sumo", "file"), ("--trace", "dir"),
    ("--save-scenario", "dir"), ("--explain", "dir")])
def test_run_refuses_a_bad_output_path_before_simulating(tmp_path, flag, make):
    target = tmp_path / "target"
    if make == "file":
        target.write_text("keep me")
    else:
        target.mkdir()
    before = sorted(p.name for p in tmp_path.rglob("*"))
    p = _cli("run", str(SYNTHETIC), "--planner", "naive", flag, str(target))
    _one_line_exit_2(p, re.escape(flag))
    assert "network" not in p.stdout  # no result row: nothing ran
    assert sorted(p.name for p in tmp_path.rglob("*")) == before  # nothing left behind
    if make == "file":
        assert target.read_text() == "keep me"


@pytest.mark.unit
def test_sweep_and_config_refuse_bad_outputs(tmp_path):
    f = tmp_path / "afile"
    f.write_text("x")
    _one_line_exit_2(_cli("sweep", str(SYNTHETIC), "--out", str(f), "--scenarios", "1"),
                     "--out .*is a file")
    _one_line_exit_2(_cli("config", "-o", str(tmp_path)), "-o .*is a folder")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


@pytest.mark.unit
def test_a_closed_pipe_is_not_a_traceback():
    p = subprocess.run(f"{sys.executable} -m sumo_bireach.cli config | head -1", shell=True,
                       cwd=ROOT, capture_output=True, text=True)
    assert p.stdout.startswith("[") and "Traceback" not in p.stderr
    assert "BrokenPipe" not in p.stderr


# --- 7. a corrupt buildings file ---------------------------------------------------------------


@pytest.mark.unit
def test_a_corrupt_buildings_file_is_one_line_naming_it(tmp_path):
    bad = tmp_path / "bad"
    shutil.copytree(SYNTHETIC, bad)
    (bad / "buildings.poly.xml.gz").write_bytes(gzip.compress(
        b'<additional><poly id="b0" shape="1,2 x,4 5,6"/></additional>', mtime=0))
    p = _cli("run", str(bad), "--set", "world.occluders=osm")
    _one_line_exit_2(p, r"buildings\.poly\.xml\.gz: not a readable polygon file .*b0")


# --- 8. small things ---------------------------------------------------------------------------


@pytest.mark.unit
def test_an_empty_planner_list_is_refused(tmp_path):
    _one_line_exit_2(_cli("sweep", str(SYNTHETIC), "--planners", ",", "--out",
                          str(tmp_path / "o")), "--planners: no planner given")
    assert not (tmp_path / "o").exists()
    _one_line_exit_2(_cli("bench", "planners", "--planners", ","), "--planners: no planner")


@pytest.mark.slow
def test_one_job_is_one_job(tmp_path):
    out = tmp_path / "o"
    assert cli_main(["sweep", str(SYNTHETIC), "--scenarios", "1", "--planners", "naive",
                     "--jobs", "1", "--out", str(out), "--no-progress"]) == 0
    p = _cli("sweep", str(SYNTHETIC), "--scenarios", "1", "--planners", "naive", "--jobs", "1",
             "--out", str(out), "--no-progress")
    assert p.returncode == 0 and "1 jobs" not in p.stdout


@pytest.mark.unit
def test_readme_examples_are_current():
    readme = (ROOT / "README.md").read_text()
    hashes = set(re.findall(r"config_hash\s+([0-9a-f]{12})", readme))
    assert hashes == {Config().hash()}, hashes
    assert "../shared" not in readme  # a fresh clone has no such folder
