"""The ``sumo-bireach`` command line: argparse subcommands only; the work lives in the modules."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from . import __version__
from .errors import BireachError
from .outputs import WriteError


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", metavar="FILE.toml", help="config file (TOML) over the defaults")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override one config value (repeatable), e.g. --set sensor.range_m=40")


def _config(args):
    from .config import load_config

    return load_config(args.config, args.sets)


def _csv_list(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


def _int_list(text: str) -> list[int]:
    try:
        return [int(t) for t in _csv_list(text)]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated integers, got {text!r}") from None


def _nonneg_float(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        x = -1.0
    if not x >= 0.0 or x == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}")
    return x


def _nonneg_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = -1
    if n < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}")
    return n


def build_parser() -> argparse.ArgumentParser:
    """The whole command line: the program's options and one subparser per subcommand."""
    ap = argparse.ArgumentParser(
        prog="sumo-bireach",
        description="Occlusion-aware planning with bidirectional reachability, "
                    "co-simulated with SUMO at real four-way intersections.")
    ap.add_argument("--version", action="version", version=f"sumo-bireach {__version__}")
    sub = ap.add_subparsers(dest="command", required=True)
    for add in (_add_networks, _add_run, _add_sweep, _add_report, _add_bench, _add_figures,
                _add_config, _add_export_commonroad):
        add(sub)
    return ap


def _add_networks(sub: argparse._SubParsersAction) -> None:
    """`networks build` (from OSM extracts) and `networks synthetic`."""
    net = sub.add_parser("networks", help="build SUMO networks (from OSM, or the synthetic one)")
    nsub = net.add_subparsers(dest="networks_command", required=True)
    _add_networks_build(nsub)
    _add_networks_synthetic(nsub)


def _add_networks_build(nsub: argparse._SubParsersAction) -> None:
    """`networks build`: OSM extracts -> one network folder per four-way junction."""
    b = nsub.add_parser("build", help="OSM extracts -> one SUMO network per four-way junction")
    b.add_argument("extracts", nargs="+", metavar="EXTRACT",
                   help=".osm, .osm.gz, .osm.bz2 or .osm.pbf files (several of one city allowed)")
    b.add_argument("-o", "--out", required=True, type=Path, help="output folder")
    b.add_argument("--city", help="city name for folder names (default: from the file name)")
    b.add_argument("--arm-length", type=float, default=100.0, metavar="M",
                   help="keep each arm up to this length in metres (default 100)")
    b.add_argument("--limit", type=int, metavar="K", help="build at most K junctions")
    b.add_argument("--force", action="store_true", help="replace existing network folders")
    b.add_argument("--keep-edge", action="store_true",
                   help="also build junctions whose arms or buildings reach beyond the "
                        "extract's bounds (default: skipped, their data is incomplete)")
    _common(b)


def _add_networks_synthetic(nsub: argparse._SubParsersAction) -> None:
    """`networks synthetic`: the synthetic intersection."""
    s = nsub.add_parser("synthetic", help="the synthetic intersection (SPEC §2)")
    s.add_argument("-o", "--out", required=True, type=Path, help="output folder")
    s.add_argument("--force", action="store_true", help="replace an existing folder")
    _common(s)


def _add_run(sub: argparse._SubParsersAction) -> None:
    """`run`: one scenario with one planner, and what to write about it."""
    r = sub.add_parser("run", help="simulate one scenario with one planner")
    r.add_argument("target", metavar="NETWORK_OR_SCENARIO_FILE",
                   help="a network folder (scenario from --seed/--index) or a scenario .toml")
    r.add_argument("--seed", type=int, default=0, help="root seed (default 0)")
    r.add_argument("--index", type=int, default=0, help="scenario index (default 0)")
    r.add_argument("--planner", default="bireach", help="planner name (default bireach)")
    r.add_argument("--json", action="store_true", help="print the result row as one JSON object")
    r.add_argument("--trace", type=Path, metavar="FILE.csv", help="write a per-step trace")
    r.add_argument("--plot", type=Path, metavar="DIR", help="write PNG key frames to DIR")
    r.add_argument("--frames", type=int, default=6, help="number of key frames (default 6)")
    r.add_argument("--animate", action="store_true", help="with --plot: also write run.gif")
    r.add_argument("--export-sumo", type=Path, metavar="DIR",
                   help="write a .sumocfg that replays the run in sumo / sumo-gui")
    r.add_argument("--explain", type=Path, metavar="FILE.csv",
                   help="write the planner's explanation (FRS, BRS with w_s, clusters) per step")
    r.add_argument("--save-scenario", type=Path, metavar="FILE.toml",
                   help="write the scenario to a TOML file")
    _common(r)


def _add_sweep(sub: argparse._SubParsersAction) -> None:
    """`sweep`: scenarios x planners x networks, with its executor and time limit."""
    sw = sub.add_parser("sweep", help="many scenarios x planners x networks, in parallel")
    sw.add_argument("paths", nargs="+", metavar="PATH", help="a networks folder or networks")
    sw.add_argument("--scenarios", type=int, default=1000, help="scenarios per network")
    sw.add_argument("--planners", type=_csv_list, default=None,
                    help="comma-separated planners (default: every non-oracle planner)")
    sw.add_argument("--seed", type=int, default=0, help="root seed (default 0)")
    sw.add_argument("--jobs", type=int, default=None, help="worker processes (default: all cores)")
    sw.add_argument("--out", type=Path, default=Path("results"), help="output folder")
    sw.add_argument("--executor", choices=("local", "ray"), default="local")
    sw.add_argument("--ray-address", default=None, help="Ray cluster address (default: local)")
    sw.add_argument("--force", action="store_true",
                    help="start over even if DIR holds results of another config")
    sw.add_argument("--no-progress", action="store_true", help="no live progress bar")
    sw.add_argument("--task-timeout", type=_nonneg_float, default=600.0, metavar="SECONDS",
                    help="wall-clock limit of one run (default 600, 0: none); a run that "
                         "exceeds it becomes an error row")
    _common(sw)


def _add_report(sub: argparse._SubParsersAction) -> None:
    """`report`: summary, table and plots of a sweep's runs."""
    rp = sub.add_parser("report", help="summary.csv, table.md and plots from a runs.csv")
    rp.add_argument("results", type=Path, metavar="DIR",
                    help="a sweep's output folder (runs.csv, runs.csv.gz, or its parts "
                    "runs-*.csv.gz)")
    rp.add_argument("--out", type=Path, default=None, help="where to write (default: DIR)")
    rp.add_argument("--compare", action="append", default=[], metavar="A,B",
                    help="a paired comparison of two planners (repeatable)")
    rp.add_argument("--json", action="store_true",
                    help="print the table's numbers (with intervals) as JSON")
    _common(rp)


def _add_bench(sub: argparse._SubParsersAction) -> None:
    """`bench planners`, `bench feasibility`, `bench sweep`, `bench env` and `bench profile`."""
    be = sub.add_parser("bench", help="benchmarks that print their numbers")
    bsub = be.add_subparsers(dest="bench_command", required=True)
    _add_bench_planners(bsub)
    _add_bench_feasibility(bsub)
    _add_bench_sweep(bsub)
    _add_bench_env(bsub)
    _add_bench_profile(bsub)


def _add_bench_planners(bsub: argparse._SubParsersAction) -> None:
    """`bench planners`: plan() times on recorded observations."""
    bp = bsub.add_parser("planners", help="time plan() on recorded observations")
    bp.add_argument("--planners", type=_csv_list, default=None)
    bp.add_argument("--particles", type=_int_list, default=[500, 2000, 8000])
    bp.add_argument("--calls", type=int, default=200, help="timed calls per case (default 200)")
    bp.add_argument("--json", action="store_true")
    _common(bp)


def _add_bench_feasibility(bsub: argparse._SubParsersAction) -> None:
    """`bench feasibility`: the exact oracle's search time per scenario."""
    bf = bsub.add_parser("feasibility",
                         help="time of the exact oracle's search per scenario")
    bf.add_argument("--scenarios", type=int, default=2,
                    help="scenarios per committed network (default 2)")
    bf.add_argument("--json", action="store_true")
    _common(bf)


def _add_bench_sweep(bsub: argparse._SubParsersAction) -> None:
    """`bench sweep`: simulations per second of a fixed small sweep."""
    bs = bsub.add_parser("sweep", help="simulations per second of a fixed small sweep")
    bs.add_argument("--planners", type=_csv_list, default=None)
    bs.add_argument("--rounds", type=int, default=3,
                    help="repeats of the whole bench; medians are reported (default 3)")
    bs.add_argument("--json", action="store_true")
    _common(bs)


def _add_bench_env(bsub: argparse._SubParsersAction) -> None:
    """`bench env`: the Gymnasium environment's step against the controller's own."""
    bv = bsub.add_parser("env", help="time per step of the Gymnasium environment against "
                                     "run_episode's loop, same scenarios and actions")
    bv.add_argument("--scenarios", type=int, default=5,
                    help="scenarios per network (default 5)")
    bv.add_argument("--rounds", type=int, default=3,
                    help="rounds over the scenarios, interleaved (default 3)")
    bv.add_argument("--json", action="store_true")
    _common(bv)


def _add_figures(sub: argparse._SubParsersAction) -> None:
    """`figures baseline1`: the paper's figures."""
    fg = sub.add_parser("figures", help="the paper's figures")
    fsub = fg.add_subparsers(dest="figures_command", required=True)
    f1 = fsub.add_parser("baseline1", help="Baseline-1 scenarios: bireach vs leading-edge")
    f1.add_argument("--out", type=Path, required=True)
    f1.add_argument("--seeds", type=_nonneg_int, default=10,
                    help="extra bireach planner seeds per scenario (default 10)")
    _common(f1)


def _add_config(sub: argparse._SubParsersAction) -> None:
    """`config`: print or write the resolved config."""
    c = sub.add_parser("config", help="print (or write) the resolved config")
    c.add_argument("-o", "--out", type=Path, default=None, help="write to this TOML file")
    c.add_argument("--force", action="store_true", help="replace an existing -o file")
    _common(c)


def _add_export_commonroad(sub: argparse._SubParsersAction) -> None:
    """`export-commonroad`: scenarios as CommonRoad XML files."""
    e = sub.add_parser("export-commonroad",
                       help="write scenarios as CommonRoad XML files (needs commonroad-io)")
    e.add_argument("targets", nargs="+", metavar="NETWORK",
                   help="a network folder (one file); with --scenarios also several, or "
                        "folders of networks")
    e.add_argument("--seed", type=int, default=0, help="root seed (default 0)")
    e.add_argument("--index", type=int, default=None,
                   help="scenario index of the one file (default 0)")
    e.add_argument("--scenarios", type=int, default=None, metavar="N",
                   help="write scenarios 0..N-1 of every network, one file each, into -o DIR")
    e.add_argument("-o", "--out", type=Path, required=True, metavar="FILE.xml|DIR",
                   help="the file (one scenario) or the folder (--scenarios)")
    e.add_argument("--force", action="store_true", help="replace existing files")
    _common(e)


def _add_bench_profile(bsub: argparse._SubParsersAction) -> None:
    """`bench profile`: CPU ms per planning step, per part of the loop and of each planner."""
    bp = bsub.add_parser("profile", help="CPU time per planning step, per part and planner")
    bp.add_argument("--planners", type=_csv_list, default=None,
                    help="built-in planners (default: all six)")
    bp.add_argument("--networks", type=_csv_list, default=None,
                    help="network folders or names under networks/ (default: bench sweep's)")
    bp.add_argument("--scenarios", type=int, default=3,
                    help="scenarios per network (default 3)")
    bp.add_argument("--json", action="store_true")
    _common(bp)


def _cmd_bench_profile(args, cfg) -> int:
    from .runner.bench.profile import bench_profile_command

    return bench_profile_command(cfg, planners=args.planners, networks=args.networks,
                                 scenarios=args.scenarios, as_json=args.json)


def _dispatch(args) -> int:
    cmd = args.command
    cfg = _config(args)
    if cmd == "networks":
        return _cmd_networks(args)
    if cmd == "run":
        return _cmd_run(args, cfg)
    if cmd == "sweep":
        return _cmd_sweep(args, cfg)
    if cmd == "report":
        return _cmd_report(args, cfg)
    if cmd == "bench":
        return _cmd_bench(args, cfg)
    if cmd == "figures":
        return _cmd_figures(args, cfg)
    if cmd == "config":
        return _cmd_config(args, cfg)
    if cmd == "export-commonroad":
        return _cmd_export_commonroad(args, cfg)
    raise BireachError(f"unknown command {cmd}")  # pragma: no cover


def _cmd_networks(args) -> int:
    """`networks synthetic` and `networks build`: the folders written, then what was built."""
    if args.networks_command == "synthetic":
        from .netbuild.synthetic import build_synthetic

        out = build_synthetic(args.out, force=args.force)
        print(f"wrote {out}")
        return 0
    from .netbuild import build_networks

    summary = build_networks(args.extracts, args.out, city=args.city,
                             arm_length_m=args.arm_length, limit=args.limit, force=args.force,
                             keep_edge=args.keep_edge)
    print(summary.format())
    return 0


def _cmd_config(args, cfg) -> int:
    """`config`: the resolved config printed, or written whole to ``-o`` (an existing file only
    with ``--force``)."""
    if not args.out:
        sys.stdout.write(cfg.to_toml())
        return 0
    from .errors import InputError
    from .outputs import atomic_write_text, check_output_file

    check_output_file(args.out, "-o")
    if args.out.exists() and not args.force:
        raise InputError(f"-o {args.out}: exists (use --force to replace it)")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out, cfg.to_toml())
    print(f"wrote {args.out}")
    return 0


# The handlers of the subcommands whose work lives in the runner: each reads the parsed arguments
# and calls its command with explicit parameters.


def _cmd_run(args, cfg) -> int:
    from .runner.episode.command import RunOutputs, run_command

    outputs = RunOutputs(trace=args.trace, plot=args.plot, frames=args.frames,
                         animate=args.animate, export_sumo=args.export_sumo,
                         explain=args.explain, save_scenario=args.save_scenario)
    return run_command(args.target, cfg, planner=args.planner, seed=args.seed, index=args.index,
                       as_json=args.json, outputs=outputs, config_file=args.config,
                       config_sets=args.sets)


def _cmd_sweep(args, cfg) -> int:
    from .runner.sweep.sweep import sweep_command

    return sweep_command(args.paths, cfg, planners=args.planners, scenarios=args.scenarios,
                         root_seed=args.seed, out=args.out, executor_kind=args.executor,
                         jobs=args.jobs, ray_address=args.ray_address, force=args.force,
                         progress=not args.no_progress,
                         task_timeout_s=args.task_timeout or None)  # 0: no limit


def _cmd_report(args, cfg) -> int:
    from .runner.analysis.command import report_command

    return report_command(args.results, out=args.out, compare_pairs=args.compare,
                          as_json=args.json)


def _cmd_bench(args, cfg) -> int:
    if args.bench_command == "profile":
        return _cmd_bench_profile(args, cfg)
    if args.bench_command == "sweep":
        from .runner.bench.sweep import bench_sweep_command

        return bench_sweep_command(cfg, planners=args.planners, rounds=args.rounds,
                                   as_json=args.json)
    if args.bench_command == "env":
        from .runner.bench.env import bench_env_command

        return bench_env_command(cfg, scenarios=args.scenarios, rounds=args.rounds,
                                 as_json=args.json)
    from .runner.bench.calls import bench_feasibility_command, bench_planners_command

    if args.bench_command == "feasibility":
        return bench_feasibility_command(cfg, scenarios=args.scenarios, as_json=args.json)
    return bench_planners_command(cfg, planners=args.planners, particles=args.particles,
                                  calls=args.calls, as_json=args.json)


def _cmd_figures(args, cfg) -> int:
    if args.figures_command == "baseline1":
        from .outputs import check_output_dir
        from .runner.experiments.baseline1 import baseline1_command

        check_output_dir(args.out, "--out")
        return baseline1_command(args.out, cfg, seeds=args.seeds)
    raise BireachError(f"unknown figure {args.figures_command}")  # pragma: no cover


def _cmd_export_commonroad(args, cfg) -> int:
    from .interop.commonroad import export_commonroad_command

    return export_commonroad_command(args.targets, cfg, seed=args.seed, index=args.index,
                                     scenarios=args.scenarios, out=args.out, force=args.force)


def main(argv: list[str] | None = None) -> int:
    """Entry point: a BireachError becomes one line on stderr and exit status 2."""
    args = build_parser().parse_args(argv)
    try:
        return _dispatch(args)
    except WriteError as exc:  # the work had begun: what was finished is kept
        print(f"sumo-bireach: error: {exc}", file=sys.stderr)
        return 1
    except BireachError as exc:
        print(f"sumo-bireach: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("sumo-bireach: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader went away (`... | head`): say nothing more, and let Python's exit flush
        # go to /dev/null instead of raising again
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141
    except OSError as exc:  # a file the checks could not foresee (a full disk): one line
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"sumo-bireach: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
