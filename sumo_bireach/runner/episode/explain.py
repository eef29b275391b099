"""``run --explain FILE.csv``: the planner's explanation of every step as points, for a reader's
own analysis (the paper's Figures 1 and 2 as data).

One row per point, long format. ``kind`` is one of:

- ``command``: the step's command (``value`` = acceleration, m/s²; ``w_s`` = 1 - risk);
- ``frs``: a particle's ego centre at its time T (``x_m``, ``y_m``, ``s_m`` on the ego's route,
  ``T_s``, ``w_s`` the particle's weight of eq. 10);
- ``brs``: a hypothetical other's initial point x_o(0) (``movement`` it is on, ``s_m`` along it,
  ``w_s`` on that lane, ``value`` = the particle it belongs to);
- ``cluster``: a DBSCAN cluster of the resampled actions (``value`` = its mean, m/s²; ``T_s``
  unused, ``w_s`` = its share of the particles; ``movement`` = ``chosen`` for the command's);
- ``phantom``: the leading-edge phantom of a zone (leading-edge, bireach-plus);
- ``gate`` (bireach-plus): the commitment gate's decision (``movement`` = its mode: free,
  approach, creep, commit, committed, escape, refuge, brake; ``value`` = the command);
- ``candidate`` (bireach-plus): one candidate acceleration (``value``) and its verdicts
  (``movement`` = ``go``, ``stop``, ``go stop`` or empty: neither plan stays clear);
- ``zone`` (bireach-plus): a conflict zone not yet cleared (``movement`` = the other movement,
  ``s_m`` = the front centre of the vehicles that may hide on it, empty when none may,
  ``T_s`` = when they could reach the zone at the assumed hidden speed, ``w_s`` = how many
  observed vehicles may come through it, ``value`` = 1 when it alone rules out going at the
  command the ego wants: the zone it waits for).

Planners without an explanation of these kinds (naive, oracle) give their command rows only.
"""

from __future__ import annotations

import csv
from collections.abc import Iterator, Mapping
from pathlib import Path

import numpy as np

from .loop import EpisodeResult

EXPLAIN_COLUMNS = ("t_s", "kind", "x_m", "y_m", "s_m", "T_s", "w_s", "movement", "value")


def _f(x: float) -> str:
    return f"{float(x):.4f}"


def explain_rows(t_s: float, accel: float, risk: float, ex: Mapping | None) -> Iterator[list]:
    """The rows of one step (see the module docstring)."""
    t = f"{t_s:.1f}"
    yield [t, "command", "", "", "", "", _f(1.0 - risk), "", _f(accel)]
    if not ex:
        return
    keys = set(ex)
    if {"frs_xy", "frs_s", "frs_T", "w_s"} <= keys:
        for (x, y), s, tt, w in zip(ex["frs_xy"], ex["frs_s"], ex["frs_T"], ex["w_s"],
                                    strict=True):
            yield [t, "frs", _f(x), _f(y), _f(s), _f(tt), _f(w), "", ""]
    if {"brs_xy", "brs_s", "brs_ws", "brs_movement", "movements"} <= keys:
        mv = ex["movements"]
        for (x, y), s, w, j, p in zip(ex["brs_xy"], ex["brs_s"], ex["brs_ws"],
                                      ex["brs_movement"], ex["brs_particle"], strict=True):
            yield [t, "brs", _f(x), _f(y), _f(s), "", _f(w), mv[int(j)], str(int(p))]
    if {"resampled", "labels"} <= keys:
        acts, labels = np.asarray(ex["resampled"]), np.asarray(ex["labels"])
        for lab in sorted(set(labels.tolist()) - {-1}):
            member = labels == lab
            mean = float(acts[member].mean())
            chosen = "chosen" if abs(mean - accel) < 1e-9 else ""
            yield [t, "cluster", "", "", "", "", _f(member.mean()), chosen, _f(mean)]
    if "phantoms_xy" in keys:
        for x, y in np.asarray(ex["phantoms_xy"], dtype=float).reshape(-1, 2):
            yield [t, "phantom", _f(x), _f(y), "", "", "", "", ""]
    if {"mode", "candidates", "go_safe", "stop_safe", "zones"} <= keys:
        yield [t, "gate", "", "", "", "", "", ex["mode"], _f(accel)]
        for a, go, stop in zip(ex["candidates"], ex["go_safe"], ex["stop_safe"], strict=True):
            verdict = " ".join(w for w, ok in (("go", go), ("stop", stop)) if ok)
            yield [t, "candidate", "", "", "", "", "", verdict, _f(a)]
        for z in ex["zones"]:
            hidden = np.isfinite(z["phantom_front_s"])
            yield [t, "zone", "", "", _f(z["phantom_front_s"]) if hidden else "",
                   _f(z["hidden_arrival_s"]) if hidden else "", str(z["observed"]),
                   z["movement"], "1" if z["binding"] else "0"]


def write_explain(result: EpisodeResult, path: Path) -> None:
    """Write every recorded step's explanation to ``path`` (whole, or not at all)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.part")
    try:
        with open(tmp, "w", newline="") as fh:
            w = csv.writer(fh, lineterminator="\n")
            w.writerow(EXPLAIN_COLUMNS)
            for st in result.steps:
                w.writerows(explain_rows(st.t_s, st.command.accel_mps2, st.command.risk,
                                         st.command.explain))
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
