"""Regenerate docs/results.md: the sweep over every committed network, the Baseline-1 figures,
the benchmarks, and the machine they came from.

    python tools/make_results.py --scenarios 100      # the committed version
    python tools/make_results.py --scenarios 1000     # the paper's scale (resumable)

Every step is a plain `sumo-bireach` command (printed as it runs); the sweep resumes where it
stopped, so an interrupted regeneration continues when rerun with the same arguments.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PLANNERS = "bireach,bireach-plus,leading-edge,occluded-particles,naive,oracle"
PAPER = {"bireach": (0.20, "10 out of 74"), "occluded-particles": (1.70, "0 out of 74")}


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
                          "scikit-learn"))
    return (f"{os.cpu_count()} cores ({cpu}), Python {platform.python_version()} on "
            f"{platform.system()} {platform.machine()}; {versions}")


def _bench_table(records: list[dict], keys: list[str]) -> str:
    head = "| " + " | ".join(keys) + " |\n|" + "---|" * len(keys) + "\n"
    body = "".join("| " + " | ".join(f"{r.get(k, '')}" for k in keys) + " |\n" for r in records)
    return head + body


def _sweep_note(results: Path, scenarios: int, t_sweep_s: float) -> tuple[str, str]:
    """How much work the sweep's rows are (they may come from several resumed runs), and, below
    100 scenarios per intersection, that this is an interim version."""
    import csv

    with open(results / "runs.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    core_h = sum(float(r["wall_time_s"] or 0.0) for r in rows) / 3600.0
    nets = len({r["network"] for r in rows})
    text = (f"The sweep has {len(rows)} runs ({nets} intersections x {scenarios} scenarios x "
            f"{len(PLANNERS.split(','))} planners), {core_h:.1f} core-hours of simulation in "
            f"all (the sum of the runs' wall times; the sweep resumes, so this may span several "
            f"sittings); this regeneration's sweep step took {t_sweep_s / 60:.0f} minutes.")
    interim = ""
    if scenarios < 100:
        interim = (f"\n**This is an interim version with {scenarios} scenarios per "
                 f"intersection; the committed version is meant to have at least 100.** With "
                 f"{scenarios} scenarios a per-intersection collision rate is a multiple of "
                 f"{100 / scenarios:g}%, so the medians below say little and the zero-collision "
                 f"counts carry the comparison.\n")
    return text, interim


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", type=int, default=100)
    ap.add_argument("--results", type=Path, default=ROOT / "results" / "paper")
    ap.add_argument("--jobs", type=int, default=None)
    ap.add_argument("--skip-bench", action="store_true", help="keep the benchmark section out")
    args = ap.parse_args(argv)
    t0 = time.monotonic()
    jobs = ["--jobs", str(args.jobs)] if args.jobs else []
    _cli("sweep", "networks", "--scenarios", str(args.scenarios), "--planners", PLANNERS,
         "--out", str(args.results), "--no-progress", *jobs)
    t_sweep = time.monotonic() - t0
    sweep_note, interim = _sweep_note(args.results, args.scenarios, t_sweep)
    figs = ROOT / "docs" / "figures"
    shutil.rmtree(figs, ignore_errors=True)
    _cli("report", str(args.results), "--out", str(figs / "sweep"))
    _cli("figures", "baseline1", "--out", str(figs / "baseline1"))
    kinds = [sys.executable, str(ROOT / "tools" / "collision_kinds.py"), str(args.results),
             "--networks", str(ROOT / "networks"), *jobs]
    print("$ python tools/collision_kinds.py " + " ".join(kinds[2:]), flush=True)
    subprocess.run(kinds, cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
    collisions = (args.results / "collisions.md").read_text()
    shutil.copy(args.results / "collisions.csv", figs / "sweep" / "collisions.csv")
    table = (args.results / "table.md").read_text()
    b1 = (figs / "baseline1" / "baseline1.md").read_text()
    b1_seeds = (figs / "baseline1" / "baseline1-seeds.md").read_text()
    b1_arrivals = (figs / "baseline1" / "baseline1-arrivals.md").read_text()
    bench = ""
    if not args.skip_bench:
        planners = json.loads(_cli("bench", "planners", "--planners",
                                   "bireach,leading-edge,occluded-particles,naive", "--json",
                                   capture=True))
        sweep = json.loads(_cli("bench", "sweep", "--json", capture=True))
        bench = ("## Benchmarks\n\n`sumo-bireach bench planners --json` (median and p95 of "
                 "`plan()` over 200 calls after warm-up, recorded observations):\n\n"
                 + _bench_table(planners, ["planner", "particles", "case", "occluded_m",
                                           "median_ms", "p95_ms"])
                 + "\n`sumo-bireach bench sweep --json`:\n\n"
                 + _bench_table(sweep, ["planner", "jobs", "sims", "sims_per_s",
                                        "core_s_per_sim"]) + "\n")
    pngs = sorted(p.relative_to(ROOT / "docs") for p in figs.rglob("*.png")
                  if "frame_" not in p.name or p.name.endswith("000.png"))
    figures = "".join(f"![{p.stem}]({p.as_posix()})\n" for p in pngs)
    paper = "".join(f"| {k} | {v[0]:.2f}% | {v[1]} |\n" for k, v in PAPER.items())
    disc = ROOT / "docs" / "discussion.md"  # written by hand from the numbers; not regenerated
    discussion = disc.read_text() if disc.is_file() else "(docs/discussion.md is missing)\n"
    elapsed = time.monotonic() - t0
    extra_min = (elapsed - t_sweep) / 60.0
    text = f"""# Results

Regenerated by `python tools/make_results.py --scenarios {args.scenarios}` on: {_machine()}.
{sweep_note} Report, figures, the collision reruns and the benchmarks took {extra_min:.1f} minutes
more.
{interim}
The baselines `leading-edge` (Orzechowski et al. 2018) and `occluded-particles` (Yu et al. 2019)
are **our reimplementations from the papers' descriptions, not the authors' code**
(docs/baselines.md says what we assumed). `naive` and `oracle` are references; `oracle` sees
hidden vehicles.

## Table 1 form: {args.scenarios} scenarios at each committed intersection

{table}
The paper's numbers (74 intersections x 1000 scenarios):

| planner | median collision rate | zero-collision intersections |
|---|---:|---:|
{paper}
### How the planners collide

Every collision of the sweep rerun with a trace (`tools/collision_kinds.py`; the reruns end in
the same collisions, and `docs/figures/sweep/collisions.csv` lists them). The kind is read from
the two vehicles just before the impact: headings within 45° and the other behind the ego is
"hit from behind" (the other vehicles never react to the ego, SPEC §3); any other angle is
"crossing". "First seen": how long before the impact, and from how far, the ego first observed
the vehicle it collided with.

{collisions}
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
    print(f"wrote docs/results.md ({elapsed:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
