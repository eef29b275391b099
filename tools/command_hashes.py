"""Per-step command hashes of every built-in planner on a fixed sample: a behaviour fingerprint.

    python tools/command_hashes.py [--networks networks] [--every 10] [--scenarios 6]
                                   [--jobs 2] [-o hashes.json]

Runs every built-in planner on every ``--every``-th network folder (sorted by name), scenarios
0..``--scenarios``-1 of root seed 0, once with constant traffic and once with SUMO's reacting
traffic, and hashes each run's per-step commands (acceleration and risk, as exact floats) and
its outcome. Two codes that behave alike give the same JSON byte for byte; a refactoring that
claims to change no behaviour is checked by comparing the two files (``cmp``). Prints one line
per planner with its digest over all runs.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import struct
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from multiprocessing import get_context
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sumo_bireach.config import Config, TrafficModel  # noqa: E402
from sumo_bireach.network import cached_roadmap  # noqa: E402
from sumo_bireach.planners.registry import KNOWN  # noqa: E402
from sumo_bireach.runner.episode.loop import run_episode  # noqa: E402
from sumo_bireach.scenario import generate_scenario  # noqa: E402


def _config(model: str) -> Config:
    cfg = Config()
    return replace(cfg, traffic=replace(cfg.traffic, model=TrafficModel(model)))


def one(job: tuple[str, int, str, str]) -> tuple[str, str]:
    """(key, hex digest) of one run's per-step commands."""
    folder, index, model, planner = job
    cfg = _config(model)
    rm = cached_roadmap(folder, cfg.world)
    sc = generate_scenario(rm, 0, index, cfg)
    res = run_episode(rm, sc, planner, cfg, record=True)
    h = hashlib.sha256()
    for st in res.steps:
        h.update(struct.pack("<dd", st.command.accel_mps2, st.command.risk))
    h.update(f"{res.row['outcome']}|{res.row['steps']}|{res.row['error']}".encode())
    return f"{planner}|{Path(folder).name}|{index}|{model}", h.hexdigest()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--networks", default=str(ROOT / "networks"))
    ap.add_argument("--every", type=int, default=10)
    ap.add_argument("--scenarios", type=int, default=6)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("-o", "--out", default="-")
    a = ap.parse_args(argv)
    folders = sorted(p for p in Path(a.networks).iterdir() if (p / "meta.json").exists())
    folders = folders[::a.every]
    jobs = [(str(f), i, m, p) for p in sorted(KNOWN) for f in folders
            for i in range(a.scenarios) for m in ("constant", "sumo")]
    with ProcessPoolExecutor(a.jobs, mp_context=get_context("spawn")) as ex:
        hashes = dict(ex.map(one, jobs, chunksize=4))
    text = json.dumps(dict(sorted(hashes.items())), indent=1) + "\n"
    if a.out == "-":
        sys.stdout.write(text)
    else:
        Path(a.out).write_text(text)
    print(f"{len(folders)} networks x {a.scenarios} scenarios x 2 traffic models", file=sys.stderr)
    for p in sorted(KNOWN):
        digest = hashlib.sha256("".join(v for k, v in sorted(hashes.items())
                                        if k.startswith(p + "|")).encode()).hexdigest()[:16]
        print(f"{p:20s} {sum(k.startswith(p + '|') for k in hashes):4d} runs  {digest}",
              file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
