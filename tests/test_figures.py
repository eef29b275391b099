"""Figures: the Baseline-1 comparison, key frames and the animated GIF, all written for real."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
from PIL import Image

from sumo_bireach.config import Config
from sumo_bireach.netbuild.baseline1 import ARRIVAL_S, ARRIVAL_UD_S
from sumo_bireach.runner.episode.command import resolve_target
from sumo_bireach.runner.episode.loop import run_episode
from sumo_bireach.runner.experiments.baseline1 import baseline1, table_markdown
from sumo_bireach.viz.frames import key_frame_indices, plot_run

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.sumo


@pytest.fixture(scope="module")
def fig_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("baseline1")
    rows = baseline1(out, Config(), n_frames=2, dpi=40, seeds=2,
                     arrivals=(ARRIVAL_S, ARRIVAL_UD_S))
    return out, rows


def test_baseline1_writes_profiles_frames_and_table(fig_dir):
    out, rows = fig_dir
    for key in ("orzechowski-1", "orzechowski-2"):
        assert (out / f"{key}-profiles.png").stat().st_size > 2000
        for planner in ("bireach", "leading-edge"):
            frames = sorted((out / f"{key}-{planner}").glob("frame_*.png"))
            assert len(frames) == 2 and all(f.stat().st_size > 2000 for f in frames)
            Image.open(frames[0]).verify()
    md = (out / "baseline1.md").read_text()
    assert md == table_markdown(rows)
    assert md.count("\n") == 2 + 2 * 4  # header, rule, 4 metrics x 2 scenarios
    assert (out / "baseline1.csv").read_text().count("\n") == 1 + 4
    assert (out / "baseline1-seeds.md").read_text().count("\n") == 2 + 2 * 4
    # bireach: the committed run and 2 more seeds; leading-edge once; per scenario
    assert (out / "baseline1-seeds.csv").read_text().count("\n") == 1 + 2 * (3 + 1)
    assert (out / "baseline1-arrivals.md").read_text().count("\n") == 2 + 2
    assert (out / "baseline1-arrivals.csv").read_text().count("\n") == 1 + 2 * 2


def test_baseline1_both_safe_and_bireach_brakes_no_harder_in_scenario_2(fig_dir):
    _, rows = fig_dir
    for key, per in rows.items():
        assert per["bireach"]["outcome"] != "collision", key
        assert per["leading-edge"]["outcome"] != "collision", key
    # the scenario with the crossing vehicle, where the paper reports 27.5% less braking.
    # (Scenario 1: leading-edge follows u_d exactly and never brakes harder; bireach's noisy
    # cluster mean overshoots u_d by a few percent, so the paper's claim does not hold there.)
    s2 = rows["orzechowski-2"]
    assert s2["bireach"]["max_decel_mps2"] <= s2["leading-edge"]["max_decel_mps2"] + 1e-9


def test_baseline1_bireach_creeps_in_scenario_2_for_every_seed(fig_dir):
    out, rows = fig_dir
    s2 = rows["orzechowski-2"]
    le = s2["leading-edge"]
    assert float(le["min_speed_mps"]) == 0.0  # the baseline stands still at the line
    with open(out / "baseline1-seeds.csv") as fh:
        runs = [r for r in csv.DictReader(fh)
                if r["scenario"] == "orzechowski-2" and r["planner"] == "bireach"]
    assert len(runs) == 3
    for r in runs:
        # never stands still, and is faster at the end than at its slowest: it creeps, then
        # proceeds; and it brakes less hard than the baseline
        assert float(r["min_speed_mps"]) > 0.1, r
        assert float(r["terminal_speed_mps"]) > float(r["min_speed_mps"]) + 1.0, r
        assert float(r["max_decel_mps2"]) < float(le["max_decel_mps2"]), r
    assert s2["bireach"]["stopped_s"] == 0.0 and s2["bireach"]["outcome"] != "collision"


def test_baseline1_arrivals_include_both_readings(fig_dir):
    out, _ = fig_dir
    with open(out / "baseline1-arrivals.csv") as fh:
        runs = list(csv.DictReader(fh))
    assert {round(float(r["arrival_s"]), 3) for r in runs} == {round(ARRIVAL_S, 3),
                                                                 round(ARRIVAL_UD_S, 3)}
    assert all(r["outcome"] != "collision" for r in runs)


def test_run_animation_has_many_frames(tmp_path):
    sc, rm, cfg = resolve_target(ROOT / "scenarios" / "orzechowski-2.toml", 0, 0, Config())
    res = run_episode(rm, sc, "naive", cfg, record=True)
    written = plot_run(res, rm, sc, cfg, tmp_path, n_frames=1, animate=True, dpi=30)
    gif = tmp_path / "run.gif"
    assert gif in written
    with Image.open(gif) as im:
        assert im.n_frames > 1


@pytest.mark.unit
def test_key_frames_show_start_end_riskiest_and_slowest_steps():
    from types import SimpleNamespace as NS

    speeds = [9.0, 8.0, 6.0, 3.0, 0.5, 1.0, 2.0, 4.0, 6.0, 8.0]
    risks = [0.0, 0.0, 0.2, 0.9, 0.4, 0.1, 0.0, 0.0, 0.0, 0.0]
    steps = [NS(ego=NS(speed_mps=v), command=NS(risk=r))
             for v, r in zip(speeds, risks, strict=True)]
    assert key_frame_indices(steps, 1) == [0]
    assert key_frame_indices(steps, 2) == [0, 9]
    assert key_frame_indices(steps, 3) == [0, 3, 9]  # + the riskiest
    assert key_frame_indices(steps, 4) == [0, 3, 4, 9]  # + the slowest
    five = key_frame_indices(steps, 5)
    assert len(five) == 5 and set(five) > {0, 3, 4, 9} and 6 <= five[-2] <= 7  # the widest gap
    assert key_frame_indices(steps, 50) == list(range(10))
    assert key_frame_indices([], 3) == []
    no_risk = [NS(ego=s.ego, command=NS(risk=0.0)) for s in steps]
    assert key_frame_indices(no_risk, 3) == [0, 4, 9]


def test_key_frames_show_the_whole_start_and_a_legend_of_every_kind(tmp_path):
    from sumo_bireach.network import load_roadmap
    from sumo_bireach.scenario import generate_scenario
    from sumo_bireach.viz.frames import legend_handles, view_half

    rm = load_roadmap(ROOT / "networks" / "austin-152393442")
    cfg = Config()
    sc = generate_scenario(rm, 0, 22, cfg)
    route = rm.movements[sc.ego.movement_id]
    half = view_half(rm, sc, route)
    from sumo_bireach.viz.frames import _center

    c = _center(rm)
    for s in (sc.ego.start_front_s_m, sc.ego.start_front_s_m - 4.5, sc.ego.goal_front_s_m):
        assert (abs(route.path.xy(s) - c) < half - 1.0).all()  # inside, with room
    labels = [h.get_label() for h in legend_handles()]
    for kind in ("buildings", "observable region", "ego", "other, observed", "other, hidden",
                 "FRS", "BRS: other at t=0", "risk-inducing", "phantom", "goal"):
        assert any(kind in lb for lb in labels), kind
    res = run_episode(rm, sc, "bireach", cfg, record=True)
    paths = plot_run(res, rm, sc, cfg, tmp_path, n_frames=2, dpi=40)
    assert len(paths) == 2 and all(p.stat().st_size > 2000 for p in paths)
