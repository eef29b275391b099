"""Learn the four parameters of the creep-and-go rule (creep_go.py) with the cross-entropy
method, in the environment, on two cores; write params.json, curve.csv and curve.png.

    python examples/learn-creep/learn.py [--iterations 6] [--population 12] [--jobs 2]

Every candidate drives the same training episodes (common random numbers: root seed 1,
scenarios 0-2 of every fourth committed network, 57 episodes), so candidates are compared on
equal terms and the whole search is reproducible: the same arguments give the same params.json. The
committed networks' root seed 0, on which the README's sweep compares the result with the
built-in planners, is never used here.

The score of a candidate is its mean episode return under the reward weights below (the
environment's, with a collision weighing -50 instead of -10) minus ``TIME_COST_PER_S`` per
second the episode lasted: progress alone pays a slow crossing as well as a brisk one.
"""

from __future__ import annotations

import argparse
import csv
import json
import multiprocessing as mp
import os
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
sys.path.insert(0, str(HERE))

from creep_go import HIGH, INITIAL, LOW, PARAMS, CreepGo  # noqa: E402

TRAIN_SEED = 1
NETWORK_EVERY = 4
TRAIN_INDICES = (0, 1, 2)
REWARD = {"collision": -50.0}
TIME_COST_PER_S = 0.1

_env = None  # one environment per worker process (libsumo: one simulation per process)


def train_networks(every: int = NETWORK_EVERY) -> list[str]:
    """Every ``every``-th committed network folder, sorted by name."""
    nets = sorted(p for p in (ROOT / "networks").iterdir() if (p / "meta.json").is_file())
    return [str(p) for p in nets[::every]]


def _evaluate(job) -> dict:
    """Drive every training episode with the rule of ``theta``; its score and outcomes."""
    global _env
    import sumo_bireach.env as senv

    theta, every, indices = job
    if _env is None:
        _env = senv.OccludedIntersectionEnv(train_networks(every), feasibility=False,
                                            reward=REWARD)
    policy = CreepGo.from_vector(theta)
    score, seconds, outcomes = 0.0, 0.0, {"goal": 0, "collision": 0, "timeout": 0}
    episodes = [(Path(n).name, i) for n in train_networks(every) for i in indices]
    for network, index in episodes:
        obs, info = _env.reset(seed=TRAIN_SEED, options={"network": network,
                                                         "scenario_index": index})
        ret = 0.0
        while True:
            obs, r, term, trunc, info = _env.step(np.array([policy(obs)]))
            ret += r
            if term or trunc:
                break
        score += ret - TIME_COST_PER_S * info["t_s"]
        seconds += info["t_s"]
        outcomes[info["outcome"]] += 1
    return {"score": score / len(episodes), "mean_time_s": seconds / len(episodes), **outcomes,
            "episodes": len(episodes)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--iterations", type=int, default=6)
    ap.add_argument("--population", type=int, default=12)
    ap.add_argument("--elite", type=int, default=4)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0, help="the search's own random seed")
    ap.add_argument("--network-every", type=int, default=NETWORK_EVERY,
                    help="train on every N-th committed network (default %(default)s)")
    ap.add_argument("--indices", default=",".join(map(str, TRAIN_INDICES)),
                    help="the training scenario indices of root seed 1 (default %(default)s)")
    ap.add_argument("--out", type=Path, default=HERE)
    args = ap.parse_args(argv)
    indices = tuple(int(i) for i in args.indices.split(","))
    if args.network_every < 1 or min(indices) < 0 or not 1 <= args.elite <= args.population:
        ap.error("--network-every >= 1, --indices >= 0 and 1 <= --elite <= --population")

    rng = np.random.default_rng(args.seed)
    mean, std = np.array(INITIAL, dtype=float), (HIGH - LOW) / 4.0
    rows, t0 = [], time.monotonic()
    best = None
    with mp.get_context("spawn").Pool(args.jobs) as pool:
        for it in range(args.iterations + 1):
            # row 0 is the starting point; each later iteration samples a population around
            # the mean, keeps its elite and refits the mean and spread to them
            if it == 0:
                thetas = [mean.copy()]
            else:
                thetas = [mean.copy()] + [np.clip(rng.normal(mean, std), LOW, HIGH)
                                          for _ in range(args.population)]
            results = pool.map(_evaluate, [(t, args.network_every, indices) for t in thetas])
            at_mean = results[0]
            if it > 0:
                pop = results[1:]
                order = np.argsort([-r["score"] for r in pop], kind="stable")[:args.elite]
                elite = np.array([thetas[1 + k] for k in order])
                mean = elite.mean(axis=0)
                std = np.maximum(elite.std(axis=0), 0.02 * (HIGH - LOW))
            for theta, res in zip(thetas, results, strict=True):
                if best is None or res["score"] > best[1]["score"]:
                    best = (theta, res)
            rows.append({"iteration": it, "evaluated": len(thetas),
                         "score_at_mean": round(at_mean["score"], 4),
                         "score_best_so_far": round(best[1]["score"], 4),
                         "mean_time_s": round(at_mean["mean_time_s"], 3),
                         "goal": at_mean["goal"], "collision": at_mean["collision"],
                         "timeout": at_mean["timeout"],
                         **{p: round(float(v), 4)
                            for p, v in zip(PARAMS, thetas[0], strict=True)}})
            r = rows[-1]
            print(f"iteration {it}: score at the mean {r['score_at_mean']:.3f} "
                  f"(goal {r['goal']}, collision {r['collision']}, timeout {r['timeout']} "
                  f"of {at_mean['episodes']}, {r['mean_time_s']:.1f} s each), "
                  f"best so far {r['score_best_so_far']:.3f}, {time.monotonic() - t0:.0f} s",
                  flush=True)
    theta, res = best
    learned = CreepGo.from_vector(theta)
    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / "curve.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    (args.out / "params.json").write_text(json.dumps({
        "params": {p: round(getattr(learned, p), 4) for p in PARAMS},
        "training": {"root_seed": TRAIN_SEED,
                     "networks": [Path(n).name for n in train_networks(args.network_every)],
                     "indices": list(indices), "reward": REWARD,
                     "time_cost_per_s": TIME_COST_PER_S},
        "search": {"method": "cross-entropy", "iterations": args.iterations,
                   "population": args.population, "elite": args.elite, "seed": args.seed},
        "score": round(res["score"], 4),
        "outcomes": {k: res[k] for k in ("goal", "collision", "timeout")},
    }, indent=2) + "\n")
    _plot(rows, args.out / "curve.png")
    print(f"learned {', '.join(f'{p} {getattr(learned, p):.2f}' for p in PARAMS)}: score "
          f"{res['score']:.3f}; wrote params.json, curve.csv, curve.png in "
          f"{os.path.relpath(args.out)}")
    return 0


def _plot(rows, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    it = [r["iteration"] for r in rows]
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.4))
    a.plot(it, [r["score_at_mean"] for r in rows], "o-", label="the search's mean")
    a.plot(it, [r["score_best_so_far"] for r in rows], "s--", label="best so far")
    a.set_xlabel("iteration")
    a.set_ylabel("score (mean return - time cost)")
    a.legend()
    a.grid(alpha=0.3)
    n = rows[0]["goal"] + rows[0]["collision"] + rows[0]["timeout"]
    b.plot(it, [r["mean_time_s"] for r in rows], "o-", color="C2")
    b.set_xlabel("iteration")
    b.set_ylabel("mean episode time (s), the search's mean")
    last = rows[-1]
    b.set_title(f"at the last mean: {last['goal']} goal, {last['collision']} collision, "
                f"{last['timeout']} timeout of {n}", fontsize=9)
    b.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
