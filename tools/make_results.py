"""Regenerate docs/results.md: the sweeps, their reports and raw data, the trade-off curve of
bireach-plus, the Baseline-1 figures, the collision reruns, the benchmarks, and the machine.

    python tools/make_results.py --scenarios 100                       # the committed version
    python tools/make_results.py --scenarios 100 --paper-scale 1000    # and the paper's scale

Every step is a plain `sumo-bireach` command (printed as it runs); every sweep resumes where it
stopped, so an interrupted regeneration continues when rerun with the same arguments. The sweeps
(RESULTS is --results, default results/):

- RESULTS/paper: every planner, root seed 0, --scenarios per intersection (the headline);
- RESULTS/seed1: every planner, root seed 1, --side-scenarios per intersection (the check on a
  seed nothing was tuned on);
- RESULTS/curve-vhV: bireach-plus with the hidden-vehicle speed V in {2, 3, 6, 8, 12} m/s
  (4 is the default, in RESULTS/paper), --curve-scenarios per intersection;
- RESULTS/bireach-cutout: bireach with the earlier reading of observed vehicles;
- RESULTS/traffic-sumo: every planner but the oracle with traffic.model = "sumo",
  --reacting-scenarios per intersection;
- RESULTS/paper-scale (with --paper-scale N): Table 1 at the paper's scale, N scenarios per
  intersection of root seed 0, for the planners the paper compares (bireach, occluded-particles)
  with naive, bireach-plus and the feasibility verdict (the oracle and leading-edge, which cost
  as much again, are left to the headline). A long sweep: it starts from the headline's runs
  of its planners (the same scenarios), resumes across sittings, grows in whole stages (say 300,
  500, 700, 900, 1000), and once it has rows it is published and tabled on every regeneration.

A sweep folder that RESULTS lacks is first seeded from its committed copy in docs/data/, so a
fresh checkout runs only what is missing.

Their runs (and feasibility verdicts) are copied compressed into docs/data/ (the headline's at
its top, so that `sumo-bireach report docs/data` rebuilds docs/figures/sweep/table.md); a sweep
of more than 100 scenarios per intersection in parts of 100 scenario indices each
(runs-0000-0099.csv.gz, ...), which `report`, `read_rows` and the seeding read together.
"""

from __future__ import annotations

import argparse
import gzip
import io
import json
import os
import platform
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

PLANNERS = "bireach,bireach-plus,leading-edge,occluded-particles,naive,oracle"
REACTING_PLANNERS = "bireach,bireach-plus,leading-edge,occluded-particles,naive"
PAPER_SCALE_PLANNERS = "bireach,bireach-plus,occluded-particles,naive"
CURVE_SPEEDS = (2, 3, 6, 8, 12)
SIDE_SWEEPS = ("seed1", *(f"curve-vh{v}" for v in CURVE_SPEEDS), "bireach-cutout",
               "traffic-sumo")
DEFAULT_HIDDEN_SPEED = 4
BENCH_ROUNDS = 5  # bench sweep's rounds: one round's ratio moves by a tenth or more
PAPER = {"bireach": (0.20, "10 out of 74"), "occluded-particles": (1.70, "0 out of 74")}
DATA = ROOT / "docs" / "data"
FIGS = ROOT / "docs" / "figures"


def _cli(*args: str, capture: bool = False) -> str:
    cmd = [sys.executable, "-m", "sumo_bireach.cli", *args]
    print("$ sumo-bireach " + " ".join(args), flush=True)
    proc = subprocess.run(cmd, cwd=ROOT, text=True, check=True,
                          stdout=subprocess.PIPE if capture else None)
    return proc.stdout if capture else ""


def _machine() -> str:
    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    from importlib import metadata

    versions = ", ".join(f"{d} {metadata.version(d)}" for d in
                         ("sumo-bireach", "eclipse-sumo", "libsumo", "numpy", "shapely",
                          "scikit-learn", "numba"))
    return (f"{os.cpu_count()} cores ({cpu}), Python {platform.python_version()} on "
            f"{platform.system()} {platform.machine()}; {versions}")


def _md_table(records: list[dict], keys: list[str]) -> str:
    head = "| " + " | ".join(keys) + " |\n|" + "---|" * len(keys) + "\n"
    def cell(v: object) -> str:
        return ", ".join(f"{x}" for x in v) if isinstance(v, list) else f"{v}"

    body = "".join("| " + " | ".join(cell(r.get(k, "")) for k in keys) + " |\n"
                   for r in records)
    return head + body


def _rows(results: Path) -> list[dict[str, str]]:
    from sumo_bireach.records import read_rows

    return read_rows(results / "runs.csv")


def _core_hours(rows: list[dict[str, str]]) -> float:
    return sum(float(r["wall_time_s"] or 0.0) for r in rows) / 3600.0


def _gz_bytes(data: bytes) -> bytes:
    """A byte-reproducible gzip of ``data`` (no name, no time stamp in the header)."""
    buf = io.BytesIO()
    with gzip.GzipFile(filename="", mode="wb", fileobj=buf, mtime=0, compresslevel=9) as gz:
        gz.write(data)
    return buf.getvalue()


def _gz_copy(src: Path, dst: Path) -> None:
    """A byte-reproducible gzip copy, written whole or not at all."""
    from sumo_bireach.outputs import atomic_write_bytes

    dst.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(dst, _gz_bytes(src.read_bytes()))


# Published runs come in parts of this many scenario indices once a sweep spans more (each part
# a few MiB, so no committed file grows past the repository's limit; a new stage of the paper's
# scale adds parts and leaves the earlier ones byte for byte as they were).
PART_SCENARIOS = 100


def _publish_runs(runs: Path, dst: Path) -> list[Path]:
    """A sweep's runs.csv into ``dst``: runs.csv.gz, or its parts ``runs-LLLL-HHHH.csv.gz``
    (scenario indices LLLL to HHHH, rows in runs.csv's order) when it spans more than one block
    of PART_SCENARIOS; the other form's files there are removed. Returns the files written."""
    from sumo_bireach.outputs import atomic_write_bytes
    from sumo_bireach.records import HEADER, RUNS_PARTS, read_runs

    dst.mkdir(parents=True, exist_ok=True)
    table = read_runs(runs)
    blocks: dict[int, list[str]] = {}
    for key in sorted(table.lines):
        blocks.setdefault(key[1] // PART_SCENARIOS, []).append(table.lines[key])
    if len(blocks) <= 1:
        written = [dst / "runs.csv.gz"]
        _gz_copy(runs, written[0])
    else:
        written = []
        for b, lines in sorted(blocks.items()):
            lo, hi = b * PART_SCENARIOS, (b + 1) * PART_SCENARIOS - 1
            written.append(dst / f"runs-{lo:04d}-{hi:04d}.csv.gz")
            atomic_write_bytes(written[-1], _gz_bytes((HEADER + "".join(lines)).encode()))
    for stale in [dst / "runs.csv.gz", *dst.glob(RUNS_PARTS)]:
        if stale.is_file() and stale not in written:
            stale.unlink()
    return written


def _publish(results: Path, dst: Path) -> None:
    """runs.csv (see _publish_runs), feasibility.csv (gzip) and config.toml of a sweep into
    docs/data."""
    _publish_runs(results / "runs.csv", dst)
    if (results / "feasibility.csv").is_file():
        _gz_copy(results / "feasibility.csv", dst / "feasibility.csv.gz")
    shutil.copy(results / "config.toml", dst / "config.toml")


def _gunzip_copy(src: Path, dst: Path) -> None:
    from sumo_bireach.outputs import atomic_write_bytes

    dst.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(dst, gzip.decompress(src.read_bytes()))


def _restore_runs(files: list[Path], dst: Path) -> None:
    """Published runs ``files`` as ``dst``'s runs.csv, the sweep's own bytes: the one
    runs.csv.gz decompressed, or the parts' rows together in runs.csv's order."""
    from sumo_bireach.outputs import atomic_write_text
    from sumo_bireach.records import read_runs_files

    if len(files) == 1:
        _gunzip_copy(files[0], dst / "runs.csv")
    else:
        dst.mkdir(parents=True, exist_ok=True)
        atomic_write_text(dst / "runs.csv", read_runs_files(files).sorted_text())


def restore(results: Path, data: Path = DATA) -> list[str]:
    """Seed every sweep folder that ``results`` lacks from its published copy in ``data`` (the
    headline's at the top, the others in sub-folders), so that a regeneration on a new machine
    resumes from the committed runs instead of running them again. The sweeps then check the
    seeded rows' provenance (config, seed, versions) as they check their own. Returns the
    folders seeded."""
    from sumo_bireach.errors import InputError
    from sumo_bireach.records import runs_files

    seeded = []
    for name in ("paper", *SIDE_SWEEPS, "paper-scale"):
        src = data if name == "paper" else data / name
        dst = results / name
        if (dst / "runs.csv").exists():
            continue
        try:
            files = runs_files(src)
        except InputError:  # nothing published for this sweep
            continue
        _restore_runs(files, dst)
        if (src / "feasibility.csv.gz").is_file():
            _gunzip_copy(src / "feasibility.csv.gz", dst / "feasibility.csv")
        shutil.copy(src / "config.toml", dst / "config.toml")
        seeded.append(name)
    return seeded


def seed_paper_scale(results: Path) -> int:
    """Start RESULTS/paper-scale from the headline sweep's runs of the planners it shares: the
    same scenarios (root seed 0, indices below the headline's count) under the same config are
    the same runs, so they are not run again. Only when paper-scale has no runs yet and the
    headline's config is the one paper-scale will run (the default); returns the rows taken."""
    import csv

    from sumo_bireach.config import Config
    from sumo_bireach.outputs import atomic_write_text

    src, dst = results / "paper", results / "paper-scale"
    if (dst / "runs.csv").exists() or not (src / "runs.csv").is_file():
        return 0
    if (src / "config.toml").read_text() != Config().to_toml():
        return 0
    keep = set(PAPER_SCALE_PLANNERS.split(","))
    lines = (src / "runs.csv").read_text().splitlines(keepends=True)
    head = next(csv.reader([lines[0]]))
    col = head.index("planner")
    kept = [ln for ln in lines[1:] if next(csv.reader([ln]))[col] in keep]
    dst.mkdir(parents=True, exist_ok=True)
    shutil.copy(src / "config.toml", dst / "config.toml")
    if (src / "feasibility.csv").is_file():
        shutil.copy(src / "feasibility.csv", dst / "feasibility.csv")
    atomic_write_text(dst / "runs.csv", lines[0] + "".join(kept))
    return len(kept)


def _sweeps(args, results: Path) -> dict[str, float]:
    """Run (or resume) every sweep; returns the minutes each took this time."""
    for name in restore(results):
        print(f"make_results: {results / name} seeded from its committed runs", flush=True)
    if args.paper_scale:
        n = seed_paper_scale(results)
        if n:
            print(f"make_results: {results / 'paper-scale'} starts from the headline's {n} "
                  "runs of the same scenarios", flush=True)
    jobs = ["--jobs", str(args.jobs)] if args.jobs else []
    side = str(args.side_scenarios)
    took: dict[str, float] = {}

    def sweep(name: str, *extra: str) -> None:
        t0 = time.monotonic()
        _cli("sweep", "networks", "--out", str(results / name), "--no-progress", *jobs, *extra)
        took[name] = (time.monotonic() - t0) / 60.0

    sweep("paper", "--scenarios", str(args.scenarios), "--planners", PLANNERS)
    sweep("seed1", "--scenarios", side, "--seed", "1", "--planners", PLANNERS)
    for v in CURVE_SPEEDS:
        sweep(f"curve-vh{v}", "--scenarios", str(args.curve_scenarios), "--planners",
              "bireach-plus", "--set",
              f"bireach_plus.hidden_speed_mps={v}")
    sweep("bireach-cutout", "--scenarios", side, "--planners", "bireach", "--set",
          "bireach.observed=cut-out")
    sweep("traffic-sumo", "--scenarios", str(args.reacting_scenarios), "--planners",
          REACTING_PLANNERS, "--set", "traffic.model=sumo")
    if args.paper_scale:
        sweep("paper-scale", "--scenarios", str(args.paper_scale), "--planners",
              PAPER_SCALE_PLANNERS)
    return took


def _paper_scale(results: Path) -> str:
    """The section on the paper-scale sweep (empty without one): published to
    docs/data/paper-scale, its table beside the paper's numbers."""
    folder = results / "paper-scale"
    if not (folder / "runs.csv").is_file():
        return ""
    _cli("report", str(folder), "--out", str(FIGS / "paper-scale"))
    _publish(folder, DATA / "paper-scale")
    rows = _rows(folder)
    per_net = len({r["scenario_index"] for r in rows})
    stage = ("" if per_net >= 1000 else
             f" (a stage of the paper's 1000: the sweep grows in whole stages, resumed across "
             f"sittings, so every intersection has the same {per_net} scenarios; the first 100 "
             "are the headline's runs)")
    return (f"## Table 1 at the paper's scale: {per_net} scenarios at each committed "
            "intersection, root seed 0\n\n"
            f"{len(rows)} runs of {PAPER_SCALE_PLANNERS.replace(',', ', ')}{stage}. The oracle "
            "and leading-edge are in the headline above; the feasibility verdict is the "
            "oracle's search. `sumo-bireach report docs/data/paper-scale` rebuilds this table "
            "byte for byte.\n\n" + (FIGS / "paper-scale" / "table.md").read_text()
            + "\n" + _paper_numbers() + "\n")


def _paper_numbers() -> str:
    """The paper's Table 1 numbers, to set beside ours."""
    return ("The paper's numbers (74 intersections x 1000 scenarios):\n\n"
            "| planner | median collision rate | zero-collision intersections |\n|---|---:|---:|\n"
            + "".join(f"| {k} | {v[0]:.2f}% | {v[1]} |\n" for k, v in PAPER.items()))


def _took(t_sweeps: float, elapsed: float) -> str:
    """How long this regeneration's sweep steps and the rest took (minutes)."""
    rest = f"the rest (reports, reruns, benchmarks) {(elapsed - t_sweeps) / 60:.1f}"
    if t_sweeps < 60:
        return ("This regeneration found every sweep complete (they resume, so none ran again); "
                f"{rest} minutes.")
    return f"This regeneration's sweep steps took {t_sweeps / 60:.0f} minutes, {rest} minutes."


def _curve(results: Path, main: list[dict[str, str]], side: int) -> tuple[str, list]:
    """bireach-plus's collision and goal rates against the hidden-vehicle speed, on the first
    `side` scenarios of every intersection (the default from the headline sweep)."""
    from sumo_bireach.runner.analysis.figures import rate_point
    from sumo_bireach.runner.analysis.report import _pct, planner_totals

    points, lines = [], []
    for v in sorted((*CURVE_SPEEDS, DEFAULT_HIDDEN_SPEED)):
        if v == DEFAULT_HIDDEN_SPEED:
            rows = [r for r in main if r["planner"] == "bireach-plus"
                    and int(r["scenario_index"]) < side]
        else:
            rows = _rows(results / f"curve-vh{v}")
        st = planner_totals(rows)
        p = rate_point(st, f"{v} m/s")
        points.append(p)
        timeouts = sum(r["outcome"] == "timeout" for r in rows) / max(1, len(rows))
        lines.append(f"| {v} | {len(rows)} | {_pct(p[1])} [{_pct(p[2])}, {_pct(p[3])}] "
                     f"| {_pct(p[4])} | {_pct(timeouts)} | {st['mean_terminal_speed_mps']:.2f} |")
    table = ("| hidden-vehicle speed (m/s) | runs | collision rate (%) [95% CI] | goal rate (%) "
             "| timeout rate (%) | mean terminal speed (m/s) |\n|---:|---:|---:|---:|---:|---:|\n"
             + "\n".join(lines) + "\n")
    return table, points


def _compare(rows_a, rows_b, a: str, b: str) -> str:
    from sumo_bireach.runner.analysis.report import compare, compare_markdown

    return compare_markdown([compare(list(rows_a) + list(rows_b), a, b)])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", type=int, default=100)
    ap.add_argument("--side-scenarios", type=int, default=20,
                    help="scenarios per intersection of the side sweeps (default 20)")
    ap.add_argument("--curve-scenarios", type=int, default=10,
                    help="scenarios per intersection of each point of bireach-plus's curve "
                         "(default 10)")
    ap.add_argument("--reacting-scenarios", type=int, default=10,
                    help="scenarios per intersection of the reacting-traffic sweep (default 10)")
    ap.add_argument("--paper-scale", type=int, default=0, metavar="N",
                    help="also sweep N scenarios per intersection for Table 1 at the paper's "
                         "scale (1000; resumable; default: none)")
    ap.add_argument("--results", type=Path, default=ROOT / "results")
    ap.add_argument("--jobs", type=int, default=None)
    ap.add_argument("--skip-bench", action="store_true", help="keep the benchmark section out")
    args = ap.parse_args(argv)
    t0 = time.monotonic()
    results = args.results
    took = _sweeps(args, results)
    t_sweeps = time.monotonic() - t0

    from sumo_bireach.runner.analysis.figures import tradeoff_points
    from sumo_bireach.viz.report_plots import tradeoff_plot

    shutil.rmtree(FIGS, ignore_errors=True)
    shutil.rmtree(DATA, ignore_errors=True)
    _cli("report", str(results / "paper"), "--out", str(FIGS / "sweep"))
    _cli("report", str(results / "seed1"), "--out", str(FIGS / "seed1"))
    _cli("report", str(results / "traffic-sumo"), "--out", str(FIGS / "traffic-sumo"))
    _publish(results / "paper", DATA)
    for name in SIDE_SWEEPS:
        _publish(results / name, DATA / name)

    paper_scale_md = _paper_scale(results)
    regen_cmd = f"python tools/make_results.py --scenarios {args.scenarios}" + (
        f" --paper-scale {args.paper_scale}" if args.paper_scale else "")
    main_rows = _rows(results / "paper")
    curve_md, points = _curve(results, main_rows, args.curve_scenarios)
    tradeoff_plot(*tradeoff_points(main_rows), FIGS / "sweep" / "tradeoff.png", extra=points,
                  curve_label=f"bireach-plus by hidden-vehicle speed ({args.curve_scenarios} "
                              "scenarios per intersection)")
    side_faithful = [r for r in main_rows if r["planner"] == "bireach"
                     and int(r["scenario_index"]) < args.side_scenarios]
    cut = [dict(r, planner="bireach (cut-out)") for r in _rows(results / "bireach-cutout")]
    cutout_md = _compare(side_faithful, cut, "bireach", "bireach (cut-out)")

    _cli("figures", "baseline1", "--out", str(FIGS / "baseline1"))
    kinds = {}
    for name in ("paper", "traffic-sumo"):
        cmd = [sys.executable, str(ROOT / "tools" / "collision_kinds.py"), str(results / name),
               "--networks", str(ROOT / "networks")]
        if args.jobs:
            cmd += ["--jobs", str(args.jobs)]
        print("$ python tools/collision_kinds.py " + " ".join(cmd[2:]), flush=True)
        subprocess.run(cmd, cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
        kinds[name] = (results / name / "collisions.md").read_text()
    shutil.copy(results / "paper" / "collisions.csv", FIGS / "sweep" / "collisions.csv")
    shutil.copy(results / "traffic-sumo" / "collisions.csv",
                FIGS / "traffic-sumo" / "collisions.csv")

    table = (FIGS / "sweep" / "table.md").read_text()
    seed1_table = (FIGS / "seed1" / "table.md").read_text()
    sumo_table = (FIGS / "traffic-sumo" / "table.md").read_text()
    b1 = (FIGS / "baseline1" / "baseline1.md").read_text()
    b1_seeds = (FIGS / "baseline1" / "baseline1-seeds.md").read_text()
    b1_arrivals = (FIGS / "baseline1" / "baseline1-arrivals.md").read_text()
    bench = ""
    if not args.skip_bench:
        planners = json.loads(_cli("bench", "planners", "--planners",
                                   "bireach,bireach-plus,leading-edge,occluded-particles,naive",
                                   "--json", capture=True))
        feas = json.loads(_cli("bench", "feasibility", "--json", capture=True))
        sweep = json.loads(_cli("bench", "sweep", "--planners",
                                "bireach,bireach-plus,leading-edge,occluded-particles,naive,"
                                "oracle", "--rounds", str(BENCH_ROUNDS), "--json",
                                capture=True))
        bench = ("## Benchmarks\n\n`sumo-bireach bench planners --json` (median and p95 of "
                 "`plan()` over 200 calls after warm-up, recorded observations):\n\n"
                 + _md_table(planners, ["planner", "particles", "case", "occluded_m",
                                        "median_ms", "p95_ms", "ratio_heavy_light"])
                 + "\n`sumo-bireach bench feasibility --json` (the exact oracle's search, "
                   "per scenario, 2 scenarios of every committed intersection; the baseline is "
                   "one `naive` simulation of the same scenario):\n\n"
                 + _md_table([feas], ["scenarios", "feasible", "search_median_ms",
                                      "search_p95_ms", "search_max_ms", "naive_sim_median_ms",
                                      "ratio_search_to_sim"])
                 + f"\n`sumo-bireach bench sweep --rounds {BENCH_ROUNDS} --json` (medians of "
                   f"{BENCH_ROUNDS} rounds; in each, every planner with fresh workers, the "
                   "planners in turn network by network; `core_s_vs_naive`: over naive's in "
                   "the same round, and each round's; `steps_vs_naive`: simulation steps per "
                   "simulation over naive's; `per_step_vs_naive`: the one over the other, what "
                   "a step costs):\n\n"
                 + _md_table(sweep, ["planner", "jobs", "sims", "sims_per_s",
                                     "core_s_per_sim", "core_s_vs_naive", "steps_vs_naive",
                                     "per_step_vs_naive", "rounds_core_s_vs_naive"]) + "\n")
    pngs = sorted(p.relative_to(ROOT / "docs") for p in FIGS.rglob("*.png")
                  if "frame_" not in p.name or p.name.endswith("000.png"))
    figures = "".join(f"![{p.stem}]({p.as_posix()})\n" for p in pngs)
    disc = ROOT / "docs" / "discussion.md"  # written by hand from the numbers; not regenerated
    discussion = disc.read_text() if disc.is_file() else "(docs/discussion.md is missing)\n"
    core_h = {name: _core_hours(_rows(results / name)) for name in
              ("paper", "seed1", "traffic-sumo")}
    elapsed = time.monotonic() - t0
    text = f"""# Results

Regenerated by `{regen_cmd}` on: {_machine()}.
The headline sweep has {len(main_rows)} runs (74 intersections x {args.scenarios} scenarios x
{len(PLANNERS.split(','))} planners), {core_h['paper']:.1f} core-hours of simulation (the sum
of the runs' wall times; the sweeps resume, so this may span several sittings); the side sweeps
({args.side_scenarios} scenarios per intersection, {args.reacting_scenarios} for reacting traffic)
add {core_h['seed1']:.1f} (seed 1) and {core_h['traffic-sumo']:.1f} (reacting traffic)
core-hours and the curve a little more. {_took(t_sweeps, elapsed)}
The raw runs of every sweep are in `docs/data/` (`sumo-bireach report docs/data` rebuilds the
headline table below byte for byte).

The baselines `leading-edge` (Orzechowski et al. 2018) and `occluded-particles` (Yu et al. 2019)
are **our reimplementations from the papers' descriptions, not the authors' code**
(docs/baselines.md says what we assumed). `bireach-plus` is ours, beyond the paper. `naive` and
`oracle` are references; `oracle` knows the others' futures and is exact: a collision in a
scenario it calls feasible was avoidable.

## Table 1 form: {args.scenarios} scenarios at each committed intersection, root seed 0

{table}
{_paper_numbers()}
### How the planners collide

Every collision of the sweep rerun with a trace (`tools/collision_kinds.py`; the reruns end in
the same collisions, and `docs/figures/sweep/collisions.csv` lists them). The kind is read from
the two vehicles just before the impact: headings within 45° and the other behind the ego is
"hit from behind" (the other vehicles never react to the ego, SPEC §3); any other angle is
"crossing". "First seen": how long before the impact, and from how far, the ego first observed
the vehicle it collided with.

{kinds['paper']}
{paper_scale_md}## The same on root seed 1 ({args.side_scenarios} scenarios per intersection)

Nothing was tuned on these scenarios.

{seed1_table}
## bireach-plus: safety against progress

bireach-plus judges a crossing against every vehicle that may hide behind the view at an
assumed speed (`bireach_plus.hidden_speed_mps`, default {DEFAULT_HIDDEN_SPEED} m/s). The same
{args.curve_scenarios} scenarios per intersection with that speed varied (the default's runs are
the headline sweep's first {args.curve_scenarios} scenarios):

{curve_md}
The curve, beside every planner's headline point (95% intervals), is `figures/sweep/tradeoff.png`
below.

## bireach, two readings of observed vehicles

The faithful reading (a hypothesis that starts on an observed vehicle is that vehicle) against
the earlier one (observed footprints only cut out of the observable region), on the same
{args.side_scenarios} scenarios per intersection:

{cutout_md}
## Reacting traffic: `traffic.model = "sumo"` ({args.reacting_scenarios} scenarios per intersection)

The same scenarios, but SUMO drives the others (Krauss car-following, the junction right-of-way
netconvert set, the sampled speed as desired speed): they brake for the ego and yield where the
rules say. The oracle is left out (the others' futures depend on the ego), and so is the
feasibility verdict.

{sumo_table}
How these collide:

{kinds['traffic-sumo']}
## Baseline 1: the two recreated scenarios of Orzechowski et al.

{b1}
The paper reports, in scenario 2, 27.5% lower maximum deceleration and 57.9% higher terminal
speed for its method, with one brake instead of two, and that it creeps instead of stopping.

`bireach` is stochastic; the same scenarios with 10 more planner seeds (median [min, max], number
of runs; `leading-edge` is deterministic):

{b1_seeds}
SPEC §9 times scenario 2's other to reach the junction "when the ego would". We read it as: when
the ego would at its 9 m/s (3.89 s, the committed file). The other reading, when the ego would
slowing along u_d (5.83 s), has the other cross just as the ego crawls to the stop line. Both
planners over a range of arrival times (min v: lowest speed; stood: time below 0.05 m/s):

{b1_arrivals}

{bench}## Figures

{figures}
## Where the numbers differ from the paper's, and why

{discussion}"""
    (ROOT / "docs" / "results.md").write_text(text)
    print(f"wrote docs/results.md ({elapsed:.0f} s; sweeps: "
          + ", ".join(f"{k} {v:.0f} min" for k, v in took.items()) + ")")
    return 0


if __name__ == "__main__":
    sys.exit(main())
