"""Sweeps end to end on three tiny synthetic networks: rows and report, SIGKILL + resume,
failing and crashing runs, refusing a changed config, and Ray giving the local rows."""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from importlib import metadata
from pathlib import Path

import pytest

from sumo_bireach.cli import main as cli_main
from sumo_bireach.config import Config
from sumo_bireach.errors import InputError
from sumo_bireach.netbuild.synthetic import build_synthetic
from sumo_bireach.planners.naive import NaivePlanner
from sumo_bireach.records import HEADER, RESULT_COLUMNS, is_timing_column, read_runs, strip_timing
from sumo_bireach.runner.sweep.sweep import find_networks, run_sweep
from sumo_bireach.scenario import generate_scenario

SIMULATOR = metadata.version("libsumo")

pytestmark = pytest.mark.slow

NAMES = ("mini-a", "mini-b", "mini-c")
SCENARIOS = 5
PLANNERS = ("naive", "oracle")
TESTS_DIR = Path(__file__).resolve().parent


# --- test-only planners, imported by name ("<this module>:Class") in the worker processes ------


class _OnOne(NaivePlanner):
    """Naive, except on one scenario (network, root seed 0, index) where it misbehaves after 1 s.

    The scenario is recognised by the planner's random generator, which the episode derives
    from the scenario alone."""

    target: tuple[str, int] = ("", -1)

    def __init__(self, config, roadmap, route, rng) -> None:
        super().__init__(config, roadmap, route, rng)
        net, index = self.target
        sc = generate_scenario(roadmap, 0, index, config) if roadmap.name == net else None
        self._hit = (sc is not None
                     and rng.bit_generator.state == sc.component_rng(0).bit_generator.state)

    def _plan(self, obs):
        if self._hit and obs.t_s > 1.0 and not os.environ.get("SUMO_BIREACH_TEST_HEALED"):
            self.misbehave()
        return super()._plan(obs)

    def misbehave(self) -> None:
        raise NotImplementedError


class RaiseOnOne(_OnOne):
    target = ("mini-b", 1)

    def misbehave(self) -> None:
        raise RuntimeError("planted failure")


class KillOnOne(_OnOne):
    target = ("mini-a", 2)

    def misbehave(self) -> None:  # what a segfaulting SUMO does to its process
        os.kill(os.getpid(), signal.SIGKILL)


class HangOnOne(_OnOne):
    target = ("mini-b", 2)

    def misbehave(self) -> None:  # what a hung SUMO does
        time.sleep(3600)


# --- fixtures --------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def nets(tmp_path_factory) -> Path:
    """Three copies of the synthetic network under different names (so different scenarios)."""
    root = tmp_path_factory.mktemp("networks")
    build_synthetic(root / NAMES[0])
    for name in NAMES[1:]:
        shutil.copytree(root / NAMES[0], root / name)
    for name in NAMES:
        meta_path = root / name / "meta.json"
        meta = json.loads(meta_path.read_text())
        meta["name"] = name
        meta_path.write_text(json.dumps(meta))
    return root


@pytest.fixture(scope="module")
def reference(nets, tmp_path_factory) -> Path:
    """An uninterrupted mini-sweep: 3 networks x 5 scenarios x 2 planners, 2 jobs."""
    out = tmp_path_factory.mktemp("reference")
    res = run_sweep(find_networks([nets]), PLANNERS, SCENARIOS, 0, out, Config(), jobs=2,
                    progress=False)
    assert res.ran == 30 and res.resumed == 0
    return out


def _rows(path: Path) -> list[dict[str, str]]:
    return read_runs(path).rows()


def _without_timing_text(path: Path) -> str:
    """The file's text with the timing columns blanked: what must be byte-identical."""
    lines = path.read_text().splitlines()
    keep = [i for i, c in enumerate(RESULT_COLUMNS) if not is_timing_column(c)]
    return "\n".join(",".join(v for i, v in enumerate(next(csv.reader([ln]))) if i in keep)
                     for ln in lines)


def _assert_others_are_naive_runs(rows: list[dict[str, str]], reference: Path) -> None:
    """Every non-error row is exactly the naive planner's run of the reference sweep (the
    test planners are naive until they misbehave)."""
    ref = {(r["network"], r["scenario_index"]): r for r in _rows(reference / "runs.csv")
           if r["planner"] == "naive"}
    for r in rows:
        if r["outcome"] != "error":
            # an outside planner's rows say where it came from (a module of no distribution)
            assert r["planner_source"] == r["planner"]
            expect = dict(ref[(r["network"], r["scenario_index"])], planner=r["planner"],
                          planner_source=r["planner_source"])
            assert strip_timing([r]) == strip_timing([expect])


# --- tests ------------------------------------------------------------------------------------


def test_mini_sweep_rows_and_report(reference, tmp_path):
    runs = reference / "runs.csv"
    assert runs.read_text().splitlines()[0] == ",".join(RESULT_COLUMNS)
    rows = _rows(runs)
    assert len(rows) == 30
    assert {(r["network"], int(r["scenario_index"]), r["planner"]) for r in rows} == {
        (n, i, p) for n in NAMES for i in range(SCENARIOS) for p in PLANNERS}
    # the file is sorted by (network, scenario_index, planner)
    keys = [(r["network"], int(r["scenario_index"]), r["planner"]) for r in rows]
    file_keys = [(r[0], int(r[1]), r[3]) for r in csv.reader(runs.read_text().splitlines()[1:])]
    assert file_keys == keys == sorted(keys)
    cfg = Config()
    for r in rows:
        assert r["outcome"] in ("goal", "collision", "timeout"), r["error"]
        assert r["config_hash"] == cfg.hash() and r["package_version"]
        assert r["sumo_version"] == SIMULATOR  # the libsumo that ran it, not the tools' wheel
        assert r["root_seed"] == "0"
    # every planner faced the same scenarios
    by_scenario: dict = {}
    for r in rows:
        by_scenario.setdefault((r["network"], r["scenario_index"]), set()).add(
            (r["ego_movement"], r["n_others"]))
    assert all(len(v) == 1 for v in by_scenario.values())
    # the three copies got different scenarios (seeding by network name)
    assert len({tuple((r["ego_movement"], r["n_others"]) for r in rows if r["network"] == n)
                for n in NAMES}) > 1
    assert (reference / "config.toml").read_text() == cfg.to_toml()
    summary = list(csv.DictReader((reference / "summary.csv").open()))
    per_net = [s for s in summary if s["network"] != "ALL"]
    assert len(per_net) == 6 and all(s["runs"] == str(SCENARIOS) for s in per_net)
    totals = [s for s in summary if s["network"] == "ALL"]
    assert [s["planner"] for s in totals] == list(PLANNERS)
    assert all(s["runs"] == str(3 * SCENARIOS) for s in totals)
    table = (reference / "table.md").read_text()
    assert "| naive |" in table and "out of 3" in table
    assert "reimplementation" not in table  # no baseline ran
    # the feasibility search ran once per scenario, and every row carries its verdict
    feas = list(csv.DictReader((reference / "feasibility.csv").open()))
    assert len(feas) == 3 * SCENARIOS and all(f["feasible"] in ("true", "false") for f in feas)
    verdict = {(f["network"], f["scenario_index"]): f["feasible"] for f in feas}
    assert all(r["feasible"] == verdict[(r["network"], r["scenario_index"])] for r in rows)

    # `report` rebuilds the same summary.csv and table.md, and draws the PNGs
    assert cli_main(["report", str(reference), "--out", str(tmp_path)]) == 0
    for name in ("summary.csv", "table.md"):
        assert (tmp_path / name).read_bytes() == (reference / name).read_bytes(), name
    for png in ("collision_rate_by_intersection.png", "terminal_speed.png", "outcomes.png"):
        assert (tmp_path / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_kill_mid_sweep_then_resume_equals_uninterrupted(nets, reference, tmp_path):
    out = tmp_path / "killed"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    cmd = [sys.executable, "-m", "sumo_bireach.cli", "sweep", str(nets), "--scenarios",
           str(SCENARIOS), "--planners", ",".join(PLANNERS), "--jobs", "2", "--out", str(out),
           "--no-progress"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            runs = out / "runs.csv"
            if runs.exists() and runs.read_bytes().count(b"\n") >= 1 + 8:
                break
            time.sleep(0.01)
        assert proc.poll() is None, "the sweep ended before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # the orphaned workers of the killed sweep
        except ProcessLookupError:
            pass
    # what kill -9 left: whole rows only, no duplicates, not finished
    data = (out / "runs.csv").read_bytes()
    assert data.endswith(b"\n") and data.startswith(HEADER.encode())
    lines = data.decode().splitlines()[1:]
    assert all(len(v) == len(RESULT_COLUMNS) for v in csv.reader(lines))
    killed = read_runs(out / "runs.csv")
    assert killed.duplicates == 0 and killed.torn_bytes == 0
    assert 8 <= len(killed.lines) < 30

    # rerun (with another --jobs): only the missing runs execute, the result is the reference's
    res = run_sweep(find_networks([nets]), PLANNERS, SCENARIOS, 0, out, Config(), jobs=1,
                    progress=False)
    assert res.resumed == len(killed.lines) and res.ran == 30 - len(killed.lines)
    assert strip_timing(_rows(out / "runs.csv")) == strip_timing(_rows(reference / "runs.csv"))
    assert _without_timing_text(out / "runs.csv") == _without_timing_text(reference / "runs.csv")
    assert (out / "table.md").read_bytes() == (reference / "table.md").read_bytes()

    # and once more: nothing repeats, the file does not change
    before = (out / "runs.csv").read_bytes()
    res = run_sweep(find_networks([nets]), PLANNERS, SCENARIOS, 0, out, Config(), jobs=2,
                    progress=False)
    assert res.ran == 0 and (out / "runs.csv").read_bytes() == before


def test_failing_and_crashing_runs_become_one_error_row_each(nets, reference, tmp_path,
                                                            monkeypatch):
    monkeypatch.syspath_prepend(str(TESTS_DIR))  # the workers import this module by name
    raise_p, kill_p = f"{__name__}:RaiseOnOne", f"{__name__}:KillOnOne"
    networks = find_networks([nets / "mini-a", nets / "mini-b"])
    res = run_sweep(networks, [raise_p, kill_p], 3, 0, tmp_path, Config(), jobs=2,
                    progress=False)
    rows = _rows(tmp_path / "runs.csv")
    assert len(rows) == 12
    errors = {(r["network"], int(r["scenario_index"]), r["planner"]): r["error"]
              for r in rows if r["outcome"] == "error"}
    assert set(errors) == {("mini-b", 1, raise_p), ("mini-a", 2, kill_p)}
    assert "planted failure" in errors[("mini-b", 1, raise_p)]
    assert "SIGKILL" in errors[("mini-a", 2, kill_p)]
    assert res.errors == 2
    # the error rows still say which scenario it was
    crash = next(r for r in rows if r["outcome"] == "error" and r["planner"] == kill_p)
    assert crash["ego_movement"] and crash["config_hash"] == Config().hash()
    _assert_others_are_naive_runs(rows, reference)
    # the table counts them apart: rates over the 10 finished runs
    assert "| 6 | 1 |" in (tmp_path / "table.md").read_text()

    # a rerun retries exactly the error rows; once the runs work, their rows replace the errors
    again = run_sweep(networks, [raise_p, kill_p], 3, 0, tmp_path, Config(), jobs=2,
                      progress=False)
    assert (again.ran, again.errors, len(_rows(tmp_path / "runs.csv"))) == (2, 2, 12)
    monkeypatch.setenv("SUMO_BIREACH_TEST_HEALED", "1")  # inherited by the spawned workers
    healed = run_sweep(networks, [raise_p, kill_p], 3, 0, tmp_path, Config(), jobs=2,
                       progress=False)
    rows = _rows(tmp_path / "runs.csv")
    assert (healed.ran, healed.errors, len(rows)) == (2, 0, 12)
    assert not [r for r in rows if r["outcome"] == "error"]
    assert len((tmp_path / "runs.csv").read_text().splitlines()) == 13  # no duplicate lines
    _assert_others_are_naive_runs(rows, reference)


def test_a_hung_run_becomes_an_error_row_and_the_sweep_goes_on(nets, reference, tmp_path,
                                                             monkeypatch):
    monkeypatch.syspath_prepend(str(TESTS_DIR))
    hang_p = f"{__name__}:HangOnOne"
    networks = find_networks([nets / "mini-a", nets / "mini-b"])
    res = run_sweep(networks, [hang_p], 3, 0, tmp_path, Config(), jobs=2, progress=False,
                    task_timeout_s=8.0)
    rows = _rows(tmp_path / "runs.csv")
    assert len(rows) == 6 and res.errors == 1
    (hung,) = [r for r in rows if r["outcome"] == "error"]
    assert (hung["network"], hung["scenario_index"]) == ("mini-b", "2")
    assert "--task-timeout 8 s" in hung["error"] and hung["ego_movement"]
    _assert_others_are_naive_runs(rows, reference)


def test_changed_config_is_refused_unless_force_and_sweeps_extend(nets, reference, tmp_path):
    out = tmp_path / "res"
    shutil.copytree(reference, out)
    networks = find_networks([nets])
    with pytest.raises(InputError, match=r"sensor\.range_m: 50\.0 -> 40\.0"):
        run_sweep(networks, PLANNERS, SCENARIOS, 0, out, Config().merged(
            {"sensor": {"range_m": 40.0}}), progress=False)
    with pytest.raises(InputError, match="root seed 0 -> 1"):
        run_sweep(networks, PLANNERS, SCENARIOS, 1, out, Config(), progress=False)
    assert (out / "runs.csv").read_bytes() == (reference / "runs.csv").read_bytes()

    # more scenarios extend the sweep: only the new run executes
    one = find_networks([nets / "mini-c"])
    res = run_sweep(one, ["naive"], SCENARIOS + 1, 0, out, Config(), jobs=1, progress=False)
    assert (res.resumed, res.ran, res.rows_total) == (SCENARIOS, 1, 31)

    # --force starts over and keeps the old results aside
    cfg40 = Config().merged({"sensor": {"range_m": 40.0}})
    res = run_sweep(one, ["naive"], 1, 0, out, cfg40, jobs=1, force=True, progress=False)
    assert res.ran == 1 and len(_rows(out / "runs.csv")) == 1
    assert _rows(out / "runs.csv")[0]["config_hash"] == cfg40.hash()
    assert len(_rows(out / "previous" / "runs.csv")) == 31
    assert (out / "config.toml").read_text() == cfg40.to_toml()


def test_ray_executor_gives_the_local_rows(nets, reference, tmp_path):
    try:
        import ray
    except ImportError:  # not a skip: CI installs the extra, and this is the Ray path's test
        pytest.fail("Ray is not installed: pip install 'sumo-bireach[ray]'")
    ray.init(address="local", num_cpus=2, include_dashboard=False, logging_level="warning")
    try:
        assert ray.cluster_resources()["CPU"] == 2
        res = run_sweep(find_networks([nets]), PLANNERS, SCENARIOS, 0, tmp_path, Config(),
                        executor_kind="ray", progress=False)
    finally:
        ray.shutdown()
    assert res.ran == 30
    assert strip_timing(_rows(tmp_path / "runs.csv")) == strip_timing(
        _rows(reference / "runs.csv"))
    assert _without_timing_text(tmp_path / "runs.csv") == _without_timing_text(
        reference / "runs.csv")


def test_ray_cancels_a_hung_run_and_goes_on(nets, reference, tmp_path, monkeypatch):
    import ray

    # Ray's workers inherit the environment of ray.init: they import this module by name
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(
        [str(TESTS_DIR)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
    ray.init(address="local", num_cpus=2, include_dashboard=False, logging_level="warning")
    try:
        # The clock runs from submission, so it would include a fresh Ray worker's start (tens
        # of seconds on a loaded machine): a sweep of two runs first starts both workers and
        # loads the package into them, and then a run takes about a second, the hung one the
        # limit.
        warm = run_sweep(find_networks([nets / "mini-a"]), ["naive"], 2, 0, tmp_path / "warm",
                         Config(), executor_kind="ray", progress=False)
        assert warm.ran == 2 and warm.errors == 0
        hang_p = f"{__name__}:HangOnOne"
        res = run_sweep(find_networks([nets / "mini-b"]), [hang_p], 3, 0, tmp_path / "hang",
                        Config(), executor_kind="ray", progress=False, task_timeout_s=20.0)
    finally:
        ray.shutdown()
    rows = _rows(tmp_path / "hang" / "runs.csv")
    assert len(rows) == 3 and res.errors == 1
    (hung,) = [r for r in rows if r["outcome"] == "error"]
    assert (hung["network"], hung["scenario_index"]) == ("mini-b", "2")
    assert "Ray task was cancelled" in hung["error"]
    _assert_others_are_naive_runs(rows, reference)


# --- a real Ray cluster: a head and a second node as separate processes ----------------------

HEAD_IP, NODE_IP = "127.0.0.2", "127.0.0.3"  # loopback addresses: Ray maps 127.0.0.1 away


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind((HEAD_IP, 0))
        return s.getsockname()[1]


def _ray_node(args: list[str], log: Path) -> subprocess.Popen:
    ray_cli = Path(sys.executable).with_name("ray")
    env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0")
    return subprocess.Popen([str(ray_cli), "start", "--block", "--num-cpus", "1", *args],
                            env=env, stdout=log.open("w"), stderr=subprocess.STDOUT,
                            start_new_session=True)


def _stop(proc: subprocess.Popen) -> None:
    """Stop one `ray start --block` and everything it started (its own process group)."""
    if proc.poll() is not None:
        return
    try:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(15)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(15)
    except ProcessLookupError:
        pass


def _rows_written(path: Path) -> int:
    return max(0, path.read_bytes().count(b"\n") - 1) if path.exists() else 0


def test_a_real_ray_cluster_gives_the_local_rows_while_nodes_join_and_die(nets, reference,
                                                                          tmp_path):
    """`ray start --head` and `ray start --address` in their own processes; the sweep joins
    with --ray-address. A second node joins after the sweep started and is killed in the
    middle of it: every run is in runs.csv, as the local pool gave it, and no error row."""
    import tempfile

    port = _free_port()
    ray_tmp = Path(tempfile.mkdtemp(prefix="rb-", dir="/tmp"))  # Unix sockets: short paths
    head = _ray_node(["--head", "--node-ip-address", HEAD_IP, "--port", str(port),
                      "--include-dashboard", "false", "--disable-usage-stats", "--temp-dir",
                      str(ray_tmp)], tmp_path / "head.log")
    node = None
    sweep = None
    try:
        time.sleep(5)
        out = tmp_path / "out"
        cmd = [sys.executable, "-m", "sumo_bireach.cli", "sweep", str(nets), "--scenarios",
               str(SCENARIOS), "--planners", ",".join(PLANNERS), "--executor", "ray",
               "--ray-address", f"{HEAD_IP}:{port}", "--out", str(out), "--no-progress"]
        sweep = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                 text=True)
        deadline = time.monotonic() + 300
        node = _ray_node(["--address", f"{HEAD_IP}:{port}", "--node-ip-address", NODE_IP],
                         tmp_path / "node.log")  # joins once the sweep is under way
        while ("Ray runtime started" not in (tmp_path / "node.log").read_text()
               and time.monotonic() < deadline):
            time.sleep(0.2)
        joined_at = _rows_written(out / "runs.csv")
        while (_rows_written(out / "runs.csv") < joined_at + 6 and sweep.poll() is None
               and time.monotonic() < deadline):
            time.sleep(0.1)
        assert sweep.poll() is None, "the sweep ended before the second node could die"
        os.killpg(node.pid, signal.SIGKILL)  # dies mid-sweep, with whatever it ran
        node.wait(15)
        stdout, stderr = sweep.communicate(timeout=600)
        assert sweep.returncode == 0, stderr
    finally:
        if sweep is not None and sweep.poll() is None:
            sweep.kill()
        if node is not None:
            _stop(node)
        _stop(head)
    node_log = (tmp_path / "node.log").read_text()
    assert NODE_IP in node_log  # the second node did join
    summary_line = next(ln for ln in stdout.splitlines() if ln.startswith("sweep: "))
    assert "ray at" in summary_line and "errors" not in summary_line
    assert strip_timing(_rows(out / "runs.csv")) == strip_timing(_rows(reference / "runs.csv"))
    assert _without_timing_text(out / "runs.csv") == _without_timing_text(
        reference / "runs.csv")
    leftovers = subprocess.run(["pgrep", "-f", str(ray_tmp)], capture_output=True,
                               text=True).stdout.split()
    assert not leftovers  # only what this test started, and all of it stopped
    shutil.rmtree(ray_tmp, ignore_errors=True)
