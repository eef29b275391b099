"""Limits that are checked (issue "Hardening, round two"): each regression a test.

The config is validated as a whole once every ``--set`` is in; the numbers whose memory or time
would explode (steps of an episode, runs of a sweep, workers, task timeout, vehicle speeds) have
documented bounds; scenario files keep their speeds, ids and arrivals to what SUMO and their own
starts allow. Bad input is one line on stderr and exit 2, before anything runs or is written.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import pytest
from test_hardening import ROOT, SYNTHETIC, _cli, _one_line_exit_2, _scenario_text

from sumo_bireach.config import Config, load_config
from sumo_bireach.errors import ConfigError, InputError
from sumo_bireach.network import load_roadmap
from sumo_bireach.runner.sweep.sweep import NetworkRef, SweepRequest
from sumo_bireach.scenario import generate_scenario, read_scenario, validate_scenario_file

ORZECHOWSKI = (ROOT / "scenarios" / "networks" / "orzechowski").resolve()


def _other(key: str, value: str) -> Callable[[str], str]:
    """An edit of the first other vehicle's ``key`` in a scenario file."""
    return lambda t: re.sub(rf"(\[\[others\]\][^\[]*?\n{key} = )[^\n]+", rf"\g<1>{value}", t,
                            count=1, flags=re.S)


def _ego(key: str, value: str) -> Callable[[str], str]:
    """An edit of the ego's ``key`` in a scenario file."""
    return lambda t: re.sub(rf"(\[ego\][^\[]*?\n{key} = )[^\n]+", rf"\g<1>{value}", t, count=1,
                            flags=re.S)


def _scenario_file(path: Path, edit: Callable[[str], str]) -> Path:
    """The committed Baseline-1 scenario 2, edited, with its network path made absolute."""
    text = edit(_scenario_text())
    assert text != _scenario_text(), "the edit changed nothing"
    path.write_text(re.sub(r'network_path = "[^"]*"', f'network_path = "{ORZECHOWSKI}"', text))
    return path


SWEEP = ("sweep", str(SYNTHETIC), "--out", "{tmp}/out", "--no-progress")
RUN = ("run", str(SYNTHETIC), "--planner", "naive")
SC = "{tmp}/sc.toml"

# (argv with {tmp} for the test's folder, files to write there first (text, or an edit of the
# committed scenario), exit status, the pattern of the one line on stderr (of stdout with 0))
CASES = {
    "set count_min then count_max": (
        ("config", "--set", "traffic.count_min=10", "--set", "traffic.count_max=10"), {}, 0,
        r"count_min = 10\ncount_max = 10\n"),
    "set count_max then count_min": (
        ("config", "--set", "traffic.count_max=10", "--set", "traffic.count_min=10"), {}, 0,
        r"count_min = 10\ncount_max = 10\n"),
    "file count_min, set count_max": (
        ("config", "--config", "{tmp}/c.toml", "--set", "traffic.count_max=10"),
        {"c.toml": "[traffic]\ncount_min = 10\n"}, 0, r"count_min = 10\ncount_max = 10\n"),
    "count_min above count_max": (
        ("config", "--set", "traffic.count_max=9", "--set", "traffic.count_min=10"), {}, 2,
        r"config traffic\.count_min: must not exceed traffic\.count_max"),
    "step of a nanosecond": (
        (*RUN, "--set", "sim.step_s=1e-9"), {}, 2,
        r"config sim\.step_s: must be a whole number of milliseconds, at least 0\.001 s"),
    "step SUMO would round": (
        (*RUN, "--set", "sim.step_s=0.1234"), {}, 2,
        r"config sim\.step_s: must be a whole number of milliseconds.*got 0\.1234"),
    "timeout of 1e12 s in a sweep": (
        (*SWEEP, "--scenarios", "2", "--set", "sim.timeout_s=1e12"), {}, 2,
        r"config sim\.timeout_s: sim\.timeout_s / sim\.step_s must be at most 10000 steps "
        r"per episode .*got 1e\+13"),
    "one step too many": (
        (*RUN, "--set", "sim.step_s=0.004", "--set", "sim.timeout_s=40.004"), {}, 2,
        r"sim\.timeout_s / sim\.step_s must be at most 10000 steps .*got 10001"),
    "ten million scenarios": (
        (*SWEEP, "--scenarios", "10000000"), {}, 2,
        r"--scenarios 10000000: 1 network x 10000000 scenarios x \d+ planners is \d+ runs, "
        r"more than the 1000000 of one sweep"),
    "a thousand jobs": (
        (*SWEEP, "--scenarios", "1", "--planners", "naive", "--jobs", "1000"), {}, 2,
        r"--jobs 1000: at most \d+ worker processes on this machine \(4 per usable core"),
    "task timeout beyond a week": (
        (*SWEEP, "--scenarios", "1", "--task-timeout", "1e300"), {}, 2,
        r"--task-timeout 1e\+300: at most 604800 s"),
    "others faster than SUMO drives": (
        (*RUN, "--set", "traffic.speed_max_mps=500"), {}, 2,
        r"config traffic\.speed_max_mps: must be at most 60 m/s"),
    "ego faster than SUMO drives": (
        (*RUN, "--set", "ego.speed_max_mps=1e9"), {}, 2,
        r"config ego\.speed_max_mps: must be at most 60 m/s"),
    "scenario: other at 500 m/s": (
        ("run", SC), {"sc.toml": _other("speed_mps", "500.0")}, 2,
        r"sc\.toml: others\[0\]\.speed_mps: must be in \(0, 60\] m/s .*got 500\.0"),
    "scenario: ego at 1e9 m/s": (
        ("run", SC), {"sc.toml": _ego("speed_mps", "1e9")}, 2,
        r"ego\.speed_mps = 1e\+09 is not in \[0, 12\] m/s"),
    "scenario: id with a space": (
        ("run", SC), {"sc.toml": _other("id", '"o 0"')}, 2,
        r"others\[0\]\.id: must be letters, digits and _ \. : - only .*got 'o 0'"),
    "scenario: id with a quote": (
        ("run", SC), {"sc.toml": _other("id", "\"o'0\"")}, 2, r"others\[0\]\.id: must be"),
    "scenario: arrival_s its start does not imply": (
        ("run", SC), {"sc.toml": _other("arrival_s", "1.5")}, 2,
        r"others\[0\]\.arrival_s = 1\.5 must be 3\.888889 s"),
    "scenario: its own config's speed": (
        ("run", SC), {"sc.toml": lambda t: t + "\n[config.traffic]\nspeed_max_mps = 61.0\n"}, 2,
        r"sc\.toml: \[config\] config traffic\.speed_max_mps: must be at most 60 m/s"),
}


@pytest.mark.unit
@pytest.mark.parametrize("argv, files, rc, pattern", CASES.values(), ids=CASES.keys())
def test_limits_are_checked(tmp_path, argv, files, rc, pattern):
    for name, content in files.items():
        if callable(content):
            _scenario_file(tmp_path / name, content)
        else:
            (tmp_path / name).write_text(content)
    before = sorted(p.name for p in tmp_path.rglob("*"))
    p = _cli(*(a.replace("{tmp}", str(tmp_path)) for a in argv))
    if rc == 0:
        assert p.returncode == 0, p.stderr
        assert re.search(pattern, p.stdout), p.stdout
        return
    _one_line_exit_2(p, pattern)
    assert "network" not in p.stdout  # no result row: nothing ran
    assert sorted(p.name for p in tmp_path.rglob("*")) == before  # nothing left behind


# --- the config as a whole --------------------------------------------------------------------


@pytest.mark.unit
def test_layers_are_validated_once_all_are_in(tmp_path):
    both = Config().merged({"traffic": {"count_min": 10}}, {"traffic": {"count_max": 10}})
    assert (both.traffic.count_min, both.traffic.count_max) == (10, 10)
    # a later layer wins, even over a value that alone would be refused
    assert Config().merged({"sensor": {"range_m": -1}}, {"sensor": {"range_m": 30}}) \
        .sensor.range_m == 30.0
    f = tmp_path / "c.toml"
    f.write_text("[traffic]\ncount_min = 10\n")  # above the default count_max alone
    assert load_config(f, ["traffic.count_max=12"]).traffic.count_min == 10
    with pytest.raises(ConfigError, match=r"traffic\.count_min: must not exceed"):
        load_config(f)
    with pytest.raises(ConfigError, match=r"traffic\.count_min: must not exceed"):
        Config().merged({"traffic": {"count_min": 10}}, {"traffic": {"count_max": 9}})
    f.write_text("[sim]\ntimeout_s = 2000.0\n")  # 20000 steps alone
    assert load_config(f, ["sim.step_s=0.2"]).sim.timeout_s == 2000.0
    with pytest.raises(ConfigError, match=r"sim\.timeout_s / sim\.step_s"):
        load_config(f)


@pytest.mark.unit
def test_the_bounds_keep_the_defaults_and_their_edges():
    assert Config().hash() == "7eae877e54f0"  # the defaults (bounds must not move them)
    for sets in (["sim.step_s=0.001", "sim.timeout_s=10"], ["sim.step_s=0.004"],
                 ["sim.step_s=1.0", "sim.timeout_s=10000"], ["sim.step_s=0.05"],
                 ["ego.speed_max_mps=60", "ego.start_speed_mps=60"],
                 ["traffic.speed_max_mps=60"]):
        load_config(None, sets)
    for sets, key in ((["sim.step_s=0.0005"], "sim.step_s"),
                      (["sim.step_s=0.0015"], "sim.step_s"),
                      (["sim.timeout_s=1000.1"], "sim.timeout_s"),
                      (["ego.speed_max_mps=60.001"], "ego.speed_max_mps"),
                      (["traffic.speed_max_mps=60.001"], "traffic.speed_max_mps")):
        with pytest.raises(ConfigError, match=re.escape(key)):
            load_config(None, sets)


# --- the sweep's workers ----------------------------------------------------------------------


@pytest.mark.unit
def test_never_more_workers_than_runs(tmp_path):
    request = SweepRequest((NetworkRef("synthetic", SYNTHETIC),), ("naive",), 2, 0, tmp_path,
                           Config(), jobs=8)
    for n_tasks, workers in ((2, 2), (8, 8), (100, 8)):
        executor = request.new_executor(n_tasks)
        try:
            assert executor.jobs == workers
        finally:
            executor.close()  # never started: no process to stop
    assert replace(request, jobs=None).workers(2) is None  # the executor's own default


@pytest.mark.slow
def test_a_sweep_of_one_run_says_one_job(tmp_path):
    p = _cli("sweep", str(SYNTHETIC), "--scenarios", "1", "--planners", "naive", "--jobs", "4",
             "--out", str(tmp_path / "o"), "--no-progress")
    assert p.returncode == 0, p.stderr
    assert re.search(r"runs/s, 1 job, local\)", p.stdout), p.stdout


# --- scenario files ---------------------------------------------------------------------------


@pytest.mark.unit
def test_a_scenario_files_ego_speed_follows_the_runs_config(tmp_path):
    path = _scenario_file(tmp_path / "fast.toml", _ego("speed_mps", "13.0"))
    sc = read_scenario(path)
    rm = load_roadmap(sc.network_path, Config().merged(sc.config_overrides).world)
    with pytest.raises(InputError, match=r"ego\.speed_mps = 13 is not in \[0, 12\] m/s"):
        validate_scenario_file(sc, rm, Config())
    validate_scenario_file(sc, rm, load_config(None, ["ego.speed_max_mps=15"]))
    # an other at exactly SUMO's maxSpeed is read; without an arrival_s there is none to check
    at_max = read_scenario(_scenario_file(tmp_path / "max.toml", lambda t: re.sub(
        r"\narrival_s = [^\n]+", "", _other("speed_mps", "60.0")(t))))
    assert at_max.others[0].speed_mps == 60.0
    validate_scenario_file(at_max, rm, Config())


@pytest.mark.slow
def test_every_scenario_the_tool_makes_passes_the_file_checks(tmp_path):
    """No false refusal: scenarios of every committed network (arms too short for an upstream
    start included: those depart later), and one written and read back."""
    cfg = Config()
    nets = sorted(p.parent for p in (ROOT / "networks").glob("*/meta.json"))
    assert len(nets) >= 74
    later = 0
    for net in nets:
        rm = load_roadmap(net, cfg.world)
        for i in range(20):
            sc = generate_scenario(rm, 3, i, cfg)
            validate_scenario_file(sc, rm, cfg)
            later += sum(o.depart_s > 0 for o in sc.others)
    assert later > 0
    sc.write(tmp_path / "sc.toml")
    back = read_scenario(tmp_path / "sc.toml")
    validate_scenario_file(back, load_roadmap(back.network_path, cfg.world), cfg)
    assert back.others == sc.others
    for committed in sorted((ROOT / "scenarios").glob("*.toml")):
        s = read_scenario(committed)
        c = Config().merged(s.config_overrides)
        validate_scenario_file(s, load_roadmap(s.network_path, c.world), c)
