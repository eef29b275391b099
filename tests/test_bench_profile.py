"""``bench profile``: own times that add up, wrappers that leave no trace, and its errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sumo_bireach import cli
from sumo_bireach.config import Config
from sumo_bireach.errors import BireachError
from sumo_bireach.runner.bench import profile
from sumo_bireach.runner.sweep.sweep import find_networks
from sumo_bireach.sim.session import SumoSession

SYNTHETIC = Path(__file__).resolve().parents[1] / "networks" / "synthetic"


class _Ticks:
    """A clock that advances one nanosecond per reading: every interval is known."""

    def __init__(self) -> None:
        self.now = 0

    def __call__(self) -> int:
        self.now += 1
        return self.now


@pytest.mark.unit
def test_own_times_of_nested_parts_add_up_to_the_outer_call(monkeypatch):
    ticks = _Ticks()
    monkeypatch.setattr(profile.time, "process_time_ns", ticks)
    clock = profile._Clock()
    inner = clock.wrap("inner", lambda: ticks())  # one tick of its own work

    def work():
        ticks()
        inner()
        inner()
        return 7

    outer = clock.wrap("outer", work)
    t0 = ticks()
    assert outer() == 7
    total = ticks() - t0
    assert clock.calls == {"outer": 1, "inner": 2}
    assert all(v >= 0 for v in clock.own_ns.values())
    # each inner call: its 1 tick of work and its closing reading; the outer's own time excludes
    # them exactly, and the parts cover the outer call (but for the test's own two readings)
    assert clock.own_ns["inner"] == 4
    assert clock.own_ns["outer"] + clock.own_ns["inner"] == total - 2


@pytest.mark.unit
def test_the_wrappers_are_removed_after_the_block_even_on_error():
    step, sense = SumoSession.step, profile._resolve(profile.FLOOR_PARTS[6][1])[2]
    clock = profile._Clock()
    with pytest.raises(RuntimeError), profile.installed(clock, profile.FLOOR_PARTS):
        assert SumoSession.step is not step
        raise RuntimeError("planted")
    assert SumoSession.step is step
    assert profile._resolve(profile.FLOOR_PARTS[6][1])[2] is sense
    import sumo_bireach.geometry.visibility as vis
    import sumo_bireach.runner.episode.loop as loop

    assert loop.compute_visibility is vis.compute_visibility
    assert not hasattr(loop.compute_visibility, "__wrapped_part__")


@pytest.mark.unit
def test_a_part_that_is_gone_is_a_clear_error():
    with pytest.raises(BireachError, match="cannot find sumo_bireach.sim.session:Nope.step"):
        with profile.installed(profile._Clock(), (("x", "sumo_bireach.sim.session:Nope.step"),)):
            pass


@pytest.mark.unit
@pytest.mark.parametrize("arg, message", [("nope", "unknown planner 'nope'"),
                                          (",", "no planner given")])
def test_bad_planners_exit_2_with_one_line(capsys, arg, message):
    assert cli.main(["bench", "profile", "--planners", arg]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


@pytest.mark.sumo
def test_profile_parts_are_non_negative_and_add_up_to_the_episodes():
    nets = find_networks([SYNTHETIC])
    records, names = profile.run_profile(Config(), ["naive", "bireach"], nets, scenarios=2)
    assert names == ["synthetic"]
    by = {r["planner"]: r for r in records}
    assert set(by) == {"naive", "bireach"}
    for r in records:
        assert r["episodes"] == 2 and r["steps"] > 0 and r["errors"] == 0
        parts = {p["part"]: p for p in r["parts"]}
        assert all(p["ms_per_step"] >= 0.0 for p in r["parts"])
        # the parts are the episodes' time, as measured around them, up to the clock readings
        assert r["parts_ms_per_step"] == pytest.approx(r["ms_per_step"], rel=0.05)
        assert sum(p["share"] for p in r["parts"]) == pytest.approx(1.0, abs=1e-3)
        # one visibility polygon and one plan() per planning step; SUMO's start once a run
        assert parts["visibility"]["calls_per_step"] == pytest.approx(1.0, abs=0.01)
        assert parts["plan, rest"]["calls_per_step"] == 1.0
        assert parts["sumo start, close"]["calls"] == 2 * r["episodes"]
        floor = sum(p["ms_per_step"] for p in r["parts"] if p["floor"])
        assert r["floor_ms_per_step"] == pytest.approx(floor, abs=1e-4)
        assert {"sumo step", "world read", "visibility", "observation"} <= {
            p["part"] for p in r["parts"] if p["floor"]}
    # a planner's own parts appear where it calls them, and only there
    bireach_parts = {p["part"] for p in by["bireach"]["parts"]}
    naive_parts = {p["part"] for p in by["naive"]["parts"]}
    assert {"resample, select", "FRS, zone pairs", "visible fraction"} <= bireach_parts
    assert not {"resample, select", "FRS, zone pairs", "visible fraction"} & naive_parts
    assert by["bireach"]["ms_per_step"] > by["naive"]["ms_per_step"]


@pytest.mark.sumo
def test_profile_command_prints_a_table_per_planner_and_json(capsys):
    assert profile.bench_profile_command(Config(), planners=["naive"],
                                         networks=[str(SYNTHETIC)], scenarios=1) == 0
    out = capsys.readouterr().out
    assert "naive: 1 simulations" in out and "floor (*)" in out and "total" in out
    assert " *visibility" in out
    assert cli.main(["bench", "profile", "--planners", "naive", "--networks", str(SYNTHETIC),
                     "--scenarios", "1", "--json"]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert [r["planner"] for r in rec] == ["naive"] and rec[0]["parts"]
