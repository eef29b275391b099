"""``sumo-bireach figures baseline1``: the paper's Baseline-1 comparison (its Figure 3 d, e, i, j).

Runs ``bireach`` and ``leading-edge`` on the two recreated scenarios, has viz draw their speed and
acceleration profiles and key frames, and writes a table of abrupt brakes, maximum deceleration,
terminal speed and minimum speed with the percent difference (``baseline1.md``/``.csv``).

Two more tables make the comparison honest about what one run can show:

* ``baseline1-seeds``: ``bireach`` is stochastic, so both scenarios again with ``seeds`` other
  planner seeds (the scenario index changes, nothing else); median, min and max of each metric.
  ``leading-edge`` is deterministic and runs once.
* ``baseline1-arrivals``: scenario 2 with the other's arrival at each time of ``arrivals``
  (both readings of SPEC §9's "when the ego would" among them), both planners.
"""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import numpy as np

from ...config import Config
from ...errors import BireachError
from ...netbuild.baseline1 import ARRIVALS_S, OTHER_MOVEMENT, with_arrival
from ...viz.frames import plot_run
from ...viz.profiles import Profile, profiles_plot
from ..episode.command import resolve_target
from ..episode.loop import EpisodeResult, run_episode

PLANNERS = ("bireach", "leading-edge")
SCENARIO_FILES = ("orzechowski-1.toml", "orzechowski-2.toml")
METRICS = (("abrupt_brakes", "abrupt brakes"), ("max_decel_mps2", "max deceleration [m/s²]"),
           ("terminal_speed_mps", "terminal speed [m/s]"), ("min_speed_mps", "minimum speed [m/s]"))
SEEDS = 10
STOPPED_MPS = 0.05  # slower than this counts as standing (the ``stopped_s`` column)


def default_scenario_dir() -> Path:
    return Path(__file__).resolve().parents[3] / "scenarios"


def _run(rm, sc, planner: str, cfg: Config):
    """One episode; its result row with the minimum speed and time stood still added."""
    res = run_episode(rm, sc, planner, cfg, record=True)
    if res.row["outcome"] == "error":
        raise BireachError(f"{sc.network}-{sc.index} with {planner} failed: {res.row['error']}")
    v = np.array([r.ego.speed_mps for r in res.steps])
    row = dict(res.row, min_speed_mps=round(float(v.min()), 6),
               stopped_s=round(float(np.count_nonzero(v < STOPPED_MPS) * cfg.sim.step_s), 6))
    return row, res


def baseline1(out_dir: Path, config: Config, scenario_dir: Path | None = None,
              planners: tuple[str, ...] = PLANNERS, n_frames: int = 3, dpi: int = 90,
              seeds: int = SEEDS, arrivals: tuple[float, ...] = ARRIVALS_S
              ) -> dict[str, dict[str, dict]]:
    """Run both scenarios with both planners; write profiles, key frames and the tables.

    Returns {scenario: {planner: result row}} of the committed scenarios (the main table).
    """
    scenario_dir = Path(scenario_dir or default_scenario_dir())
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rows: dict[str, dict[str, dict]] = {}
    spread: dict[str, dict[str, list[dict]]] = {}
    loaded = {}
    for fname in SCENARIO_FILES:
        path = scenario_dir / fname
        if not path.is_file():
            raise BireachError(f"Baseline-1 scenario not found: {path}")
        key = path.stem
        rows[key], spread[key] = {}, {}
        profiles, seed_runs = {}, {}
        for planner in planners:
            sc, rm, cfg = resolve_target(path, 0, 0, config)
            loaded[key] = (sc, rm, cfg)
            rows[key][planner], profiles[planner] = _run(rm, sc, planner, cfg)
            plot_run(profiles[planner], rm, sc, cfg, out_dir / f"{key}-{planner}",
                     n_frames=n_frames, dpi=dpi)
            spread[key][planner] = [rows[key][planner]]
            seed_runs[planner] = []
            if planner != "leading-edge":  # the deterministic baseline runs once
                for k in range(1, seeds + 1):
                    other_seed = dataclasses.replace(sc, index=1000 * sc.index + k)
                    row, res = _run(rm, other_seed, planner, cfg)
                    spread[key][planner].append(row)
                    seed_runs[planner].append(res)
        profiles_plot({pl: _profile(res) for pl, res in profiles.items()},
                      out_dir / f"{key}-profiles.png", key, dpi,
                      {pl: [_profile(res) for res in runs] for pl, runs in seed_runs.items()})
    _table(rows, planners, out_dir)
    _write(out_dir / "baseline1-seeds", seeds_markdown(spread, planners), [
        {"scenario": key, "planner": pl, "run": i, **{c: r[c] for c, _ in METRICS}}
        for key, per in spread.items() for pl, rs in per.items() for i, r in enumerate(rs)])
    if arrivals and "orzechowski-2" in loaded:
        sc, rm, cfg = loaded["orzechowski-2"]
        scan = {}
        for t_arr in arrivals:
            other = with_arrival(rm.movements[OTHER_MOVEMENT], t_arr, cfg)
            sc_t = dataclasses.replace(sc, others=(other,))
            scan[round(t_arr, 3)] = {pl: _run(rm, sc_t, pl, cfg)[0] for pl in planners}
        _write(out_dir / "baseline1-arrivals", arrivals_markdown(scan, planners), [
            {"arrival_s": t, "planner": pl, "outcome": r["outcome"], "stopped_s": r["stopped_s"],
             **{c: r[c] for c, _ in METRICS}} for t, per in scan.items() for pl, r in per.items()])
    return rows


def _write(stem: Path, markdown: str, records: list[dict]) -> None:
    stem.with_suffix(".md").write_text(markdown)
    if records:
        with open(stem.with_suffix(".csv"), "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(records[0]), lineterminator="\n")
            w.writeheader()
            w.writerows(records)


def seeds_markdown(spread: dict[str, dict[str, list[dict]]], planners=PLANNERS) -> str:
    """Median [min, max] of each metric over the runs of each (scenario, planner)."""
    lines = ["| scenario | metric | " + " | ".join(f"{p} (runs)" for p in planners) + " |",
             "| --- | --- |" + " --- |" * len(planners)]
    for key, per in spread.items():
        for col, label in METRICS:
            cells = []
            for pl in planners:
                x = np.array([float(r[col]) for r in per[pl]])
                fmt = "{:.0f}" if col == "abrupt_brakes" else "{:.2f}"
                cell = fmt.format(np.median(x))
                if len(x) > 1:
                    cell += f" [{fmt.format(x.min())}, {fmt.format(x.max())}]"
                cells.append(f"{cell} ({len(x)})")
            lines.append(f"| {key} | {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def arrivals_markdown(scan: dict[float, dict[str, dict]], planners=PLANNERS) -> str:
    """Scenario 2 per arrival time of the other: outcome and metrics of each planner."""
    cols = [("outcome", "{}"), ("max_decel_mps2", "{:.2f}"), ("terminal_speed_mps", "{:.2f}"),
            ("min_speed_mps", "{:.2f}"), ("stopped_s", "{:.1f}")]
    head = ["arrival [s]"] + [f"{p} {c}" for p in planners for c in
                              ("outcome", "max decel", "terminal v", "min v", "stood [s]")]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for t, per in scan.items():
        cells = [f"{t:.2f}"] + [fmt.format(per[p][c] if c == "outcome" else float(per[p][c]))
                                for p in planners for c, fmt in cols]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _profile(res: EpisodeResult) -> Profile:
    """A run's speed and commanded acceleration at each recorded step, for viz."""
    return Profile(np.array([r.t_s for r in res.steps]),
                   np.array([r.ego.speed_mps for r in res.steps]),
                   np.array([r.command.accel_mps2 for r in res.steps]), res.row["outcome"])


def _pct(new: float, ref: float) -> str:
    if ref == 0:
        return "n/a" if new == 0 else "n/a (reference is 0)"
    return f"{100.0 * (new - ref) / abs(ref):+.1f}%"


def table_markdown(rows: dict[str, dict[str, dict]], planners=PLANNERS) -> str:
    """The Baseline-1 table: each metric per planner and the first planner's % difference."""
    a, b = planners[0], planners[1]
    lines = [f"| scenario | metric | {a} | {b} | {a} vs {b} |", "| --- | --- | --- | --- | --- |"]
    for key, per in rows.items():
        for col, label in METRICS:
            va, vb = float(per[a][col]), float(per[b][col])
            fmt = "{:.0f}" if col == "abrupt_brakes" else "{:.2f}"
            lines.append(f"| {key} | {label} | {fmt.format(va)} | {fmt.format(vb)} | "
                         f"{_pct(va, vb)} |")
    return "\n".join(lines) + "\n"


def _table(rows, planners, out_dir: Path) -> None:
    (out_dir / "baseline1.md").write_text(table_markdown(rows, planners))
    with open(out_dir / "baseline1.csv", "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["scenario", "planner", "outcome"] + [c for c, _ in METRICS])
        for key, per in rows.items():
            for planner, row in per.items():
                w.writerow([key, planner, row["outcome"]] + [row[c] for c, _ in METRICS])


def baseline1_command(out: Path, config: Config, *, seeds: int = SEEDS) -> int:
    """``sumo-bireach figures baseline1``: :func:`baseline1` into ``out``, its tables printed."""
    rows = baseline1(out, config, seeds=seeds)
    print(table_markdown(rows))
    for name in ("baseline1-seeds.md", "baseline1-arrivals.md"):
        if (out / name).is_file():
            print((out / name).read_text())
    print(f"wrote {out}")
    return 0
