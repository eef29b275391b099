"""Whether a scenario can be crossed at all (SPEC §7, §8): the exact oracle's search run on the
scenario itself, once per scenario, before any planner drives it.

A scenario is ``feasible`` when a collision-free plan reaches the goal within the timeout. The
verdict depends on the scenario and the config alone, so it is the same for every planner; a
sweep computes it once per scenario into ``feasibility.csv`` (resumable like runs.csv) and copies
it into every run row. A collision in a feasible scenario is *avoidable*.
"""

from __future__ import annotations

import csv
import io
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from ... import __version__
from ...config import Config
from ...errors import InputError
from ...network import RoadMap
from ...planners.shared.st_search import Plan
from ...scenario import Scenario
from .loop import applies, scenario_plan
from .rows import error_text

FEASIBILITY_CSV = "feasibility.csv"
FEASIBILITY_COLUMNS = (
    "network", "scenario_index", "root_seed", "feasible", "plan_ends", "plan_time_to_goal_s",
    "collision_free_until_s", "blockers", "search_ms", "error", "package_version", "config_hash",
)
FEASIBILITY_HEADER = ",".join(FEASIBILITY_COLUMNS) + "\n"


def check_oracle(planners, config: Config) -> None:
    """The oracle needs the others' futures: refuse it under reacting traffic."""
    if "oracle" in planners and not applies(config):
        raise InputError('the oracle knows the others\' futures only with traffic.model = '
                         '"constant" (under "sumo" they react to the ego)')


def feasibility_plan(rm: RoadMap, sc: Scenario, config: Config, *, warn: bool = True
                     ) -> Plan | None:
    """The oracle's plan of the scenario, searched before a run (``run``, the script API, the
    Gymnasium environment): None where feasibility does not apply (reacting traffic) or the
    search failed (then, with ``warn``, a warning on stderr: the run itself reports what is
    wrong)."""
    try:
        if applies(config):
            return scenario_plan(rm, sc, config)
    except Exception as exc:  # noqa: BLE001 - the run itself reports what is wrong
        if warn:
            print(f"sumo-bireach: warning: feasibility search failed: {exc}", file=sys.stderr)
    return None


def feasible_text(plan: Plan | None) -> str:
    """The ``feasible`` cell of a row: true, false, or empty when it could not be computed."""
    return "" if plan is None else ("true" if plan.feasible else "false")


def feasibility_row(network: str, index: int, root_seed: int, config: Config,
                    plan: Plan | None = None, error: str = "") -> dict[str, Any]:
    """One row of feasibility.csv."""
    row: dict[str, Any] = {c: "" for c in FEASIBILITY_COLUMNS}
    row.update(network=network, scenario_index=index, root_seed=root_seed,
               package_version=__version__, config_hash=config.hash(),
               error=error_text(error))
    if plan is not None:
        row.update(feasible=feasible_text(plan), plan_ends=plan.ends,
                   plan_time_to_goal_s=("" if plan.t_goal_s is None
                                        else round(plan.t_goal_s, 6)),
                   collision_free_until_s=round(plan.collision_free_until_s, 6),
                   blockers=" ".join(plan.blockers), search_ms=round(plan.search_ms, 3))
    return row


def compute_feasibility(rm: RoadMap, sc: Scenario, config: Config
                        ) -> tuple[dict[str, Any], Plan | None]:
    """The feasibility row of one scenario and its plan, without the obstacle grid (what the
    oracle drives: see :attr:`~sumo_bireach.planners.base.Observation.scenario_plan`); never
    raises (a failure is the row's error, and the plan None)."""
    w0 = time.perf_counter()
    try:
        plan = scenario_plan(rm, sc, config)
        row = feasibility_row(sc.network, sc.index, sc.root_seed, config, plan)
        return row, replace(plan, obstacles=None)
    except Exception as exc:  # noqa: BLE001 - one bad scenario never stops a sweep
        row = feasibility_row(sc.network, sc.index, sc.root_seed, config,
                              error=f"{type(exc).__name__}: {exc}")
        row["search_ms"] = round((time.perf_counter() - w0) * 1e3, 3)
        return row, None


def format_feasibility(row: dict[str, Any]) -> str:
    """One feasibility row as one CSV line."""
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow([row.get(c, "") for c in FEASIBILITY_COLUMNS])
    return buf.getvalue()


def read_feasibility(path: Path) -> dict[tuple[str, int], dict[str, str]]:
    """The rows of a feasibility.csv by (network, scenario index), later lines winning; a torn
    last line is ignored. A missing file is empty."""
    path = Path(path)
    if not path.is_file():
        return {}
    data = path.read_bytes()
    text = data[:data.rfind(b"\n") + 1].decode("utf-8", errors="replace")
    out: dict[tuple[str, int], dict[str, str]] = {}
    reader = csv.reader(io.StringIO(text))
    header = next(reader, None)
    if header is None or tuple(header) != FEASIBILITY_COLUMNS:
        return {}
    for values in reader:
        if len(values) != len(FEASIBILITY_COLUMNS):
            continue
        row = dict(zip(FEASIBILITY_COLUMNS, values, strict=True))
        try:
            out[(row["network"], int(row["scenario_index"]))] = row
        except ValueError:
            continue
    return out


def feasibility_text(rows: dict[tuple[str, int], dict[str, str]]) -> str:
    """The whole file, sorted by (network, scenario index)."""
    return FEASIBILITY_HEADER + "".join(format_feasibility(rows[k]) for k in sorted(rows))
