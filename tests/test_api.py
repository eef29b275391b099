"""The script API (sumo_bireach.api): its names stay, its functions are documented, and a script
gets what the command line gets: run_scenario's row is `run --json`'s, run_sweep writes the
runs.csv `sweep` writes, read_rows reads it back."""

from __future__ import annotations

import gzip
import inspect
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import sumo_bireach.api as api
from sumo_bireach.config import Config, resolve_config
from sumo_bireach.errors import ConfigError, InputError
from sumo_bireach.records import RESULT_COLUMNS, is_timing_column

ROOT = Path(__file__).resolve().parents[1]
SYNTHETIC = ROOT / "networks" / "synthetic"
UNTIMED = [c for c in RESULT_COLUMNS if not is_timing_column(c)]

# The planner API as it was released; names may be added, never removed.
PLANNER_API = {
    "Command", "Config", "ConflictZone", "ENTRY_POINT_GROUP", "EgoObs", "Lane", "Movement",
    "Observation", "PathVisibility", "Planner", "RoadMap", "TrueVehicle", "VehicleObs",
    "Visibility", "desired_accel", "desired_for", "idm_accel", "leader_ahead",
    "path_visibility", "zones_for_route",
}
SCRIPT_API = {
    "EpisodeResult", "OUTCOMES", "RESULT_COLUMNS", "Scenario", "StepRecord", "SweepResult",
    "TRACE_COLUMNS", "available_planners", "generate_scenario", "is_timing_column",
    "load_config", "load_roadmap", "read_rows", "read_scenario", "resolve_config",
    "run_episode", "run_scenario", "run_sweep", "strip_timing",
}


def cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "sumo_bireach.cli", *args]


@pytest.mark.unit
def test_every_name_stays_and_every_function_is_documented():
    assert PLANNER_API | SCRIPT_API <= set(api.__all__)
    for name in api.__all__:
        obj = getattr(api, name)  # each is really there
        if inspect.isfunction(obj) or inspect.isclass(obj):
            assert obj.__doc__ and obj.__doc__.strip(), name
    for fn in (api.run_scenario, api.run_sweep, api.read_rows):
        assert fn.__module__ == "sumo_bireach.api"
        params = inspect.signature(fn).parameters
        assert all(p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) for p in params.values())
        for name in params:  # every argument is described
            assert name in fn.__doc__, (fn.__name__, name)


@pytest.mark.unit
def test_resolve_config_and_changed(tmp_path):
    assert resolve_config() == Config()
    cfg = resolve_config(Config(), ["sensor.range_m=40"])
    assert cfg.sensor.range_m == 40.0
    assert cfg.changed() == {"sensor": {"range_m": 40.0}} and Config().changed() == {}
    f = tmp_path / "c.toml"
    f.write_text("[sim]\ntimeout_s = 20.0\n")
    both = resolve_config(f, ["sim.timeout_s=30"])
    assert both.sim.timeout_s == 30.0  # --set over the file, as on the command line
    assert resolve_config(str(f)).sim.timeout_s == 20.0
    with pytest.raises(ConfigError, match="expected a Config"):
        resolve_config(42)
    with pytest.raises(ConfigError, match="list of section.key=value"):
        resolve_config(None, "sensor.range_m=40")
    with pytest.raises(ConfigError, match="unknown key"):
        resolve_config(None, ["sensor.nope=1"])


@pytest.mark.sumo
def test_run_scenario_gives_runs_row(tmp_path):
    p = subprocess.run(cli("run", str(SYNTHETIC), "--seed", "2", "--index", "4", "--planner",
                           "naive", "--set", "sensor.range_m=40", "--json"),
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    want = json.loads(p.stdout)
    for config, sets in ((None, ["sensor.range_m=40"]), (Config(), ["sensor.range_m=40"]),
                         (resolve_config(None, ["sensor.range_m=40"]), ())):
        res = api.run_scenario(SYNTHETIC, planner="naive", seed=2, index=4, config=config,
                               config_sets=sets)
        assert {c: res.row[c] for c in UNTIMED} == {c: want[c] for c in UNTIMED}
        assert res.steps == []
    assert want["feasible"] in ("true", "false")
    recorded = api.run_scenario(SYNTHETIC, planner="naive", seed=2, index=4, record=True)
    assert len(recorded.steps) == recorded.row["steps"] > 0
    with pytest.raises(InputError, match="unknown planner"):
        api.run_scenario(SYNTHETIC, planner="no-such")
    with pytest.raises(InputError, match="not found"):
        api.run_scenario(tmp_path / "nowhere")


@pytest.mark.sumo
def test_a_scenario_files_own_config_sits_under_the_scripts(tmp_path):
    """As on the command line: the file's [config] over the defaults, the user's over it (a
    Config counts with the values that differ from the defaults)."""
    sc_file = tmp_path / "s.toml"
    p = subprocess.run(cli("run", str(SYNTHETIC), "--seed", "1", "--index", "3", "--planner",
                           "naive", "--save-scenario", str(sc_file), "--json"),
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    sc_file.write_text(sc_file.read_text() + "\n[config.sim]\ntimeout_s = 12.0\n"
                       "[config.sensor]\nrange_m = 30.0\n")
    p = subprocess.run(cli("run", str(sc_file), "--planner", "naive", "--set",
                           "sensor.range_m=45", "--json"), capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    want = json.loads(p.stdout)
    want_hash = Config().merged({"sim": {"timeout_s": 12.0}, "sensor": {"range_m": 45.0}}).hash()
    assert want["config_hash"] == want_hash
    for config, sets in ((None, ["sensor.range_m=45"]),
                         (resolve_config(None, ["sensor.range_m=45"]), ())):
        row = api.run_scenario(sc_file, planner="naive", config=config, config_sets=sets).row
        assert {c: row[c] for c in UNTIMED} == {c: want[c] for c in UNTIMED}


@pytest.mark.slow
def test_run_sweep_writes_what_sweep_writes_and_read_rows_reads_it(tmp_path):
    args = ["--scenarios", "2", "--planners", "naive,leading-edge", "--jobs", "2"]
    p = subprocess.run(cli("sweep", str(SYNTHETIC), *args, "--out", str(tmp_path / "cli"),
                           "--no-progress"), capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    res = api.run_sweep(SYNTHETIC, scenarios=2, planners=["naive", "leading-edge"], jobs=2,
                        out=tmp_path / "api")
    assert (res.requested, res.ran, res.errors, res.rows_total) == (4, 4, 0, 4)
    assert "| naive |" in res.table
    ours, theirs = api.read_rows(tmp_path / "api"), api.read_rows(tmp_path / "cli" / "runs.csv")
    assert api.strip_timing(ours) == api.strip_timing(theirs) and len(ours) == 4
    assert [(r["scenario_index"], r["planner"]) for r in ours] == [
        ("0", "leading-edge"), ("0", "naive"), ("1", "leading-edge"), ("1", "naive")]
    # the same command again resumes: nothing left to run
    again = api.run_sweep([SYNTHETIC], scenarios=2, planners=["naive", "leading-edge"], jobs=2,
                          out=tmp_path / "api")
    assert (again.resumed, again.ran) == (4, 0)
    # a committed, gzipped runs.csv reads the same
    gz_dir = tmp_path / "gz"
    gz_dir.mkdir()
    with open(tmp_path / "api" / "runs.csv", "rb") as src, \
            gzip.open(gz_dir / "runs.csv.gz", "wb") as dst:
        shutil.copyfileobj(src, dst)
    assert api.read_rows(gz_dir) == ours
    with pytest.raises(InputError, match="no runs.csv"):
        api.read_rows(tmp_path / "nothing")
