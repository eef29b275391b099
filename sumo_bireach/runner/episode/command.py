"""``sumo-bireach run``: one scenario, one planner; prints the result row, writes trace/plots."""

from __future__ import annotations

import csv
import json
import shutil
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from ...config import Config, load_config
from ...errors import InputError
from ...network import RoadMap, load_roadmap
from ...outputs import check_output_dir, check_output_file
from ...planners.registry import planner_class
from ...records import TRACE_COLUMNS
from ...scenario import Scenario, generate_scenario, read_scenario, validate_scenario_file
from ...sim.export import FCD_FILE, export_sumo, fcd_args
from .explain import write_explain
from .loop import EpisodeResult, run_episode

if TYPE_CHECKING:
    from ...planners.shared.st_search import Plan


def resolve_target(target: str | Path, seed: int, index: int, config: Config,
                   config_file: str | Path | None = None, config_sets: Sequence[str] = (),
                   user_config: Config | None = None) -> tuple[Scenario, RoadMap, Config]:
    """A network folder (scenario from seed/index) or a scenario file -> (scenario, map, config).

    A scenario file's own ``[config]`` table sits between the defaults and the user's config
    (``config_file``, then each of ``config_sets``: the command line's ``--config``/``--set``;
    a script's ``user_config`` counts as a config file saying what differs from the defaults).
    """
    p = Path(target)
    if p.is_file() and p.suffix == ".toml":
        sc = read_scenario(p)
        if sc.config_overrides:
            base = Config().merged(sc.config_overrides,
                                   user_config.changed() if user_config is not None else {})
            config = load_config(config_file, tuple(config_sets), base=base)
        rm = load_roadmap(sc.network_path, config.world)
        validate_scenario_file(sc, rm, config)
        return sc, rm, config
    if p.is_file():
        raise InputError(f"{p}: expected a network folder or a scenario .toml file")
    rm = load_roadmap(p, config.world)
    return generate_scenario(rm, seed, index, config), rm, config


def prepare_run(target: str | Path, seed: int, index: int, config: Config, planner: str,
                config_file: str | Path | None = None, config_sets: Sequence[str] = (),
                user_config: Config | None = None
                ) -> tuple[Scenario, RoadMap, Config, Plan | None]:
    """What ``run`` settles before SUMO starts: the scenario, map and config
    (:func:`resolve_target`), that ``planner`` may see the truth under that config, and the
    feasibility plan (:func:`feasibility_plan`)."""
    from .feasibility import check_oracle, feasibility_plan

    sc, rm, config = resolve_target(target, seed, index, config, config_file, config_sets,
                                    user_config)
    check_oracle([planner], config)
    return sc, rm, config, feasibility_plan(rm, sc, config)


def write_trace(result: EpisodeResult, path: Path) -> None:
    """The per-step trace as CSV, written whole or not at all."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.part")
    try:
        with open(tmp, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=TRACE_COLUMNS, lineterminator="\n")
            w.writeheader()
            for row in result.trace_rows():
                w.writerow({k: (f"{v:.6f}" if isinstance(v, float) else v)
                            for k, v in row.items()})
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)


def format_row(row: dict) -> str:
    width = max(len(k) for k in row)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in row.items() if v != "")


@dataclass(frozen=True)
class RunOutputs:
    """What ``run`` writes besides the row it prints; None: not written."""

    trace: Path | None = None  # the per-step trace (CSV)
    plot: Path | None = None  # a folder for the key frames and the oracle's plan (PNG)
    frames: int = 6  # key frames to draw
    animate: bool = False  # with ``plot``: also the animated run.gif
    export_sumo: Path | None = None  # a folder for a .sumocfg that replays the run
    explain: Path | None = None  # the planner's explanation of every step (CSV)
    save_scenario: Path | None = None  # the scenario (TOML)

    @property
    def record(self) -> bool:
        """Whether the run must keep its steps."""
        return bool(self.trace or self.plot or self.explain)

    def check(self) -> None:
        """Every output path and drawing option, checked before anything runs."""
        if self.animate and not self.plot:
            raise InputError("--animate: needs --plot DIR (the GIF is written beside the frames)")
        if self.frames < 1:
            raise InputError(f"--frames: must be at least 1, got {self.frames}")
        check_output_file(self.trace, "--trace")
        check_output_dir(self.plot, "--plot")
        check_output_dir(self.export_sumo, "--export-sumo")
        check_output_file(self.save_scenario, "--save-scenario")
        check_output_file(self.explain, "--explain")


def run_command(target: str | Path, config: Config, *, planner: str, seed: int, index: int,
                as_json: bool = False, outputs: RunOutputs = RunOutputs(),
                config_file: str | Path | None = None, config_sets: Sequence[str] = ()) -> int:
    """``sumo-bireach run``: simulate one scenario with one planner, print its row and write
    ``outputs``; returns the exit status (1 when the run failed).

    Args:
        target: a network folder (the scenario from ``seed`` and ``index``) or a scenario file.
        config: the resolved config; a scenario file's own ``[config]`` goes under
            ``config_file`` and ``config_sets`` (see :func:`resolve_target`).
        planner: the planner's name.
        seed: root seed of the scenario.
        index: scenario index.
        as_json: print the row as one JSON object (else one ``column  value`` line each).
        outputs: the files to write.
        config_file: the user's config file, if any.
        config_sets: the user's ``SECTION.KEY=VALUE`` overrides.
    """
    planner_class(planner)  # an unknown planner fails before SUMO starts
    outputs.check()
    sc, rm, config, plan = prepare_run(target, seed, index, config, planner, config_file,
                                       config_sets)
    from .feasibility import feasible_text

    with tempfile.TemporaryDirectory(prefix="sumo-bireach-export-") as tmp:
        extra = fcd_args(Path(tmp) / FCD_FILE) if outputs.export_sumo else ()
        result = run_episode(rm, sc, planner, config, record=outputs.record,
                             feasible=feasible_text(plan), sumo_extra_args=extra,
                             scenario_plan=plan)
        row = result.row
        if as_json:
            print(json.dumps(row, sort_keys=False))
        else:
            print(format_row(row))
        if row["outcome"] == "error":
            print(f"sumo-bireach: error: the run failed: {row['error']}", file=sys.stderr)
            return 1
        if outputs.export_sumo:
            out = Path(outputs.export_sumo)
            out.mkdir(parents=True, exist_ok=True)
            shutil.move(str(Path(tmp) / FCD_FILE), out / FCD_FILE)
            export_sumo(sc, rm, config, out, float(row["sim_time_s"]))
    if outputs.save_scenario:
        sc.write(outputs.save_scenario)
    if outputs.trace:
        write_trace(result, outputs.trace)
    if outputs.explain:
        write_explain(result, outputs.explain)
    if outputs.plot:
        _draw(result, rm, sc, config, plan, planner, outputs)
    return 0


def _draw(result: EpisodeResult, rm: RoadMap, sc: Scenario, config: Config, plan: Plan | None,
          planner: str, outputs: RunOutputs) -> None:
    """The key frames (and GIF) of the run, and the oracle's plan beside the driven profile."""
    from ...viz.frames import plot_run

    plot_run(result, rm, sc, config, outputs.plot, n_frames=outputs.frames,
             animate=outputs.animate)
    if plan is not None:
        from ...viz.plan_plot import draw_plan

        driven = None
        if planner != "oracle" and result.steps:
            driven = (planner, [r.t_s for r in result.steps], [r.ego.s_m for r in result.steps])
        draw_plan(plan, rm.movements[sc.ego.movement_id], sc.ego.goal_front_s_m,
                  config.ego.length_m, Path(outputs.plot) / "plan_st.png",
                  title=f"{sc.network} #{sc.index} (seed {sc.root_seed}): oracle plan",
                  driven=driven)
