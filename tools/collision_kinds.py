"""Rerun every collision of a sweep with a trace and tabulate how the planners collide.

    python tools/collision_kinds.py RESULTS_DIR [--networks networks] [--jobs 2]

Writes RESULTS_DIR/collisions.md and collisions.csv (one row per collision): the kind (hit from
behind, ran into the other, crossing), the ego's speed just before, and when and from how far the
ego first saw the vehicle. The reruns use the sweep's own config.toml; a rerun that does not end
in the same collision stops the tool (the code or config differ from the sweep's).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import io
import sys
from concurrent.futures import ProcessPoolExecutor
from functools import partial
from pathlib import Path

from sumo_bireach.config import Config, load_config
from sumo_bireach.outputs import atomic_write_text
from sumo_bireach.records import read_rows
from sumo_bireach.runner.analysis.collisions import CollisionFacts, collision_facts, facts_markdown
from sumo_bireach.runner.analysis.report import planner_order


def _one(row: dict[str, str], networks: Path, config: Config) -> CollisionFacts:
    return collision_facts(networks / row["network"], row, config)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", type=Path)
    ap.add_argument("--networks", type=Path, default=Path("networks"))
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args(argv)
    runs = read_rows(args.results / "runs.csv")
    rows = [r for r in runs if r["outcome"] == "collision"]
    planners = planner_order({r["planner"] for r in runs})
    work = partial(_one, networks=args.networks, config=load_config(args.results / "config.toml"))
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        facts = list(pool.map(work, rows, chunksize=4))
    md = facts_markdown(facts, planners)
    buf = io.StringIO()
    fields = [f.name for f in dataclasses.fields(CollisionFacts)]
    w = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
    w.writeheader()
    for f in facts:
        w.writerow({k: ("" if v is None else (f"{v:.3f}" if isinstance(v, float) else v))
                    for k, v in dataclasses.asdict(f).items()})
    atomic_write_text(args.results / "collisions.csv", buf.getvalue())
    atomic_write_text(args.results / "collisions.md", md)
    print(md, end="")
    print(f"{len(facts)} collisions rerun; wrote {args.results / 'collisions.md'} and "
          f"collisions.csv")
    return 0


if __name__ == "__main__":
    sys.exit(main())
