"""The command line as a user meets it: outputs of `run`, and one-line errors for bad input."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import pytest

from sumo_bireach.records import RESULT_COLUMNS

pytestmark = pytest.mark.sumo


def cli(*args: str) -> list[str]:
    """The command line of the tool, run with this interpreter (no PATH needed)."""
    return [sys.executable, "-m", "sumo_bireach.cli", *args]


def _run(*args, cwd=None):
    return subprocess.run(cli(*args), capture_output=True, text=True, cwd=cwd, timeout=300)


def test_run_json_trace_and_plot(synthetic_dir, tmp_path):
    trace = tmp_path / "trace.csv"
    p = _run("run", str(synthetic_dir), "--seed", "7", "--index", "1", "--planner", "naive",
             "--json", "--trace", str(trace), "--plot", str(tmp_path / "plots"), "--frames", "2")
    assert p.returncode == 0, p.stderr
    row = json.loads(p.stdout)
    assert list(row) == list(RESULT_COLUMNS)
    assert row["outcome"] in ("goal", "collision", "timeout")
    for key in ("time_to_goal_s", "terminal_speed_mps", "max_decel_mps2", "config_hash"):
        assert key in row
    with open(trace) as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == row["steps"]
    assert {"t_s", "ego_s_m", "speed_mps", "accel_mps2", "command_accel_mps2", "observed",
            "planner_ms"} <= set(rows[0])
    pngs = sorted((tmp_path / "plots").glob("frame_*.png"))
    assert len(pngs) == 2 and all(f.stat().st_size > 5000 for f in pngs)
    # beside the frames, the oracle's plan in the s-t plane with this run drawn over it
    assert (tmp_path / "plots" / "plan_st.png").stat().st_size > 5000
    assert row["feasible"] in ("true", "false")


def test_scenario_file_reruns_the_same_scenario(synthetic_dir, tmp_path):
    f = tmp_path / "s.toml"
    a = _run("run", str(synthetic_dir), "--seed", "2", "--index", "4", "--planner", "naive",
             "--json", "--save-scenario", str(f))
    b = _run("run", str(f), "--planner", "naive", "--json")
    assert a.returncode == 0 and b.returncode == 0, a.stderr + b.stderr
    ra, rb = json.loads(a.stdout), json.loads(b.stdout)
    for k in ("outcome", "time_to_goal_s", "terminal_speed_mps", "ego_movement", "n_others"):
        assert ra[k] == rb[k]


def test_bad_input_is_one_line_and_non_zero(synthetic_dir, tmp_path):
    notnet = tmp_path / "notnet"
    notnet.mkdir()
    (notnet / "meta.json").write_text('{"junction_id": "C"}')
    (notnet / "net.net.xml.gz").write_text("<html>not a network</html>")
    cases = [
        (["run", str(tmp_path / "missing")], "not found"),
        (["run", str(notnet)], "not a readable SUMO network"),
        (["run", str(synthetic_dir), "--planner", "no-such-planner"], "unknown planner"),
        (["run", str(synthetic_dir), "--set", "sensor.range_m=-3"], "sensor.range_m"),
        (["run", str(synthetic_dir), "--set", "sensor.colour=red"], "sensor.colour"),
        (["run", str(synthetic_dir), "--set", "justtext"], "section.key=value"),
    ]
    for args, needle in cases:
        p = _run(*args)
        assert p.returncode != 0, args
        lines = p.stderr.strip().splitlines()
        assert len(lines) == 1, (args, p.stderr)
        assert needle in lines[0] and "Traceback" not in p.stderr, (args, p.stderr)
