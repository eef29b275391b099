"""``sumo-bireach run``: one scenario, one planner; prints the result row, writes trace/plots."""

from __future__ import annotations

import csv
import json
import shutil
import sys
import tempfile
from pathlib import Path

from ...config import Config, load_config
from ...errors import InputError
from ...network import load_roadmap
from ...outputs import check_output_dir, check_output_file
from ...planners.registry import planner_class
from ...records import TRACE_COLUMNS
from ...scenario import Scenario, generate_scenario, read_scenario, validate_scenario
from ...sim.export import FCD_FILE, export_sumo, fcd_args
from .explain import write_explain
from .loop import EpisodeResult, run_episode


def resolve_target(target: str | Path, seed: int, index: int, config: Config,
                   args=None) -> tuple[Scenario, object, Config]:
    """A network folder (scenario from seed/index) or a scenario file -> (scenario, map, config).

    A scenario file's own ``[config]`` table sits between the defaults and the user's
    ``--config``/``--set``.
    """
    p = Path(target)
    if p.is_file() and p.suffix == ".toml":
        sc = read_scenario(p)
        if sc.config_overrides:
            base = Config().merged(sc.config_overrides)
            config = load_config(getattr(args, "config", None), getattr(args, "sets", ()),
                                 base=base)
        rm = load_roadmap(sc.network_path, config.world)
        validate_scenario(sc, rm)
        return sc, rm, config
    if p.is_file():
        raise InputError(f"{p}: expected a network folder or a scenario .toml file")
    rm = load_roadmap(p, config.world)
    return generate_scenario(rm, seed, index, config), rm, config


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


def check_outputs(args) -> None:
    """Every output path of ``run``, checked before anything runs."""
    check_output_file(args.trace, "--trace")
    check_output_dir(args.plot, "--plot")
    check_output_dir(args.export_sumo, "--export-sumo")
    check_output_file(args.save_scenario, "--save-scenario")
    if getattr(args, "explain", None) is not None:
        check_output_file(args.explain, "--explain")


def run_command(args, config: Config) -> int:
    planner_class(args.planner)  # an unknown planner fails before SUMO starts
    check_outputs(args)
    sc, rm, config = resolve_target(args.target, args.seed, args.index, config, args)
    record = bool(args.trace or args.plot or getattr(args, "explain", None))
    from .feasibility import applies, check_oracle, feasible_text, scenario_plan

    check_oracle([args.planner], config)
    plan = None
    try:
        if applies(config):
            plan = scenario_plan(rm, sc, config)
    except Exception as exc:  # noqa: BLE001 - the run itself reports what is wrong
        print(f"sumo-bireach: warning: feasibility search failed: {exc}", file=sys.stderr)
    with tempfile.TemporaryDirectory(prefix="sumo-bireach-export-") as tmp:
        extra = fcd_args(Path(tmp) / FCD_FILE) if args.export_sumo else ()
        result = run_episode(rm, sc, args.planner, config, record=record,
                             feasible=feasible_text(plan), sumo_extra_args=extra)
        row = result.row
        if args.json:
            print(json.dumps(row, sort_keys=False))
        else:
            print(format_row(row))
        if row["outcome"] == "error":
            print(f"sumo-bireach: error: the run failed: {row['error']}", file=sys.stderr)
            return 1
        if args.export_sumo:
            out = Path(args.export_sumo)
            out.mkdir(parents=True, exist_ok=True)
            shutil.move(str(Path(tmp) / FCD_FILE), out / FCD_FILE)
            export_sumo(sc, rm, config, out, float(row["sim_time_s"]))
    if args.save_scenario:
        sc.write(args.save_scenario)
    if args.trace:
        write_trace(result, args.trace)
    if getattr(args, "explain", None):
        write_explain(result, args.explain)
    if args.plot:
        from ...viz.frames import plot_run

        plot_run(result, rm, sc, config, args.plot, n_frames=args.frames, animate=args.animate)
        if plan is not None:
            from ...viz.plan_plot import draw_plan

            driven = None
            if args.planner != "oracle" and result.steps:
                driven = (args.planner, [r.t_s for r in result.steps],
                          [r.ego.s_m for r in result.steps])
            draw_plan(plan, rm.movements[sc.ego.movement_id], sc.ego.goal_front_s_m,
                      config.ego.length_m, Path(args.plot) / "plan_st.png",
                      title=f"{sc.network} #{sc.index} (seed {sc.root_seed}): oracle plan",
                      driven=driven)
    return 0
