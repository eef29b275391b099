"""The public API: for planners of one's own (what a planner receives, what it returns, and the
helpers the built-in planners use) and for scripts (run one scenario or a sweep, read the rows).
Everything else in the package may change between versions; this module is kept stable: names
are added, never removed or changed.

A planner subclasses :class:`Planner` and implements ``_plan(obs) -> Command``::

    from sumo_bireach.api import Command, Planner, desired_for

    class Cautious(Planner):
        name = "cautious"

        def _plan(self, obs):
            u_d = desired_for(obs, self.config.desired, self.config.ego.accel_min_mps2)
            return Command(min(u_d, 0.0) if obs.observed else u_d)

One instance runs one episode (``__init__(config, roadmap, route, rng)``: the resolved
:class:`Config`, the static :class:`RoadMap`, the ego's :class:`Movement` and a seeded
``numpy.random.Generator``). The base class times each call, clips the command to the ego's
acceleration limits and refuses a non-finite one. Run it by name once a package registers it
under the entry-point group ``sumo_bireach.planners`` (``cautious = "mypkg.module:Cautious"``),
or as ``--planner mypkg.module:Cautious``; see ``examples/`` and the README.

A script runs what the command line runs, with the same results::

    from sumo_bireach.api import read_rows, run_scenario, run_sweep

    row = run_scenario("networks/synthetic", planner="bireach", seed=7, index=4).row
    run_sweep(["networks/synthetic"], scenarios=3, planners=["naive", "bireach"], out="res")
    rows = read_rows("res")  # runs.csv, one dict of column -> text per run

:func:`run_scenario` is ``sumo-bireach run`` (its row is the one ``run --json`` prints),
:func:`run_sweep` is ``sumo-bireach sweep`` (the same results folder, resumable), and the
pieces below them (:func:`load_roadmap`, :func:`generate_scenario`, :func:`run_episode`) run one
episode by hand. The Gymnasium environment is :mod:`sumo_bireach.env`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from .config import Config, load_config, resolve_config
from .geometry.visibility import Visibility
from .network import Lane, Movement, RoadMap, load_roadmap
from .planners.base import Command, EgoObs, Observation, Planner, TrueVehicle, VehicleObs
from .planners.registry import ENTRY_POINT_GROUP
from .planners.registry import available as available_planners
from .planners.shared.conflicts import ConflictZone, zones_for_route
from .planners.shared.desired import desired_accel, desired_for, idm_accel, leader_ahead
from .planners.shared.lane_visibility import PathVisibility, path_visibility
from .records import (
    OUTCOMES,
    RESULT_COLUMNS,
    TRACE_COLUMNS,
    is_timing_column,
    strip_timing,
)
from .records import read_rows as _read_rows
from .runner.episode.loop import EpisodeResult, StepRecord, run_episode
from .runner.sweep.sweep import SweepResult
from .scenario import Scenario, generate_scenario, read_scenario

__all__ = [
    "Command", "Config", "ConflictZone", "ENTRY_POINT_GROUP", "EgoObs", "Lane", "Movement",
    "Observation", "PathVisibility", "Planner", "RoadMap", "TrueVehicle", "VehicleObs",
    "Visibility", "desired_accel", "desired_for", "idm_accel", "leader_ahead",
    "path_visibility", "zones_for_route",
    # for scripts
    "EpisodeResult", "OUTCOMES", "RESULT_COLUMNS", "Scenario", "StepRecord", "SweepResult",
    "TRACE_COLUMNS", "available_planners", "generate_scenario", "is_timing_column",
    "load_config", "load_roadmap", "read_rows", "read_scenario", "resolve_config",
    "run_episode", "run_scenario", "run_sweep", "strip_timing",
]


def run_scenario(target: str | Path, *, planner: str = "bireach", seed: int = 0,
                 index: int = 0, config: Config | str | Path | None = None,
                 config_sets: Sequence[str] = (), record: bool = False) -> EpisodeResult:
    """One scenario, one planner: what ``sumo-bireach run TARGET --planner P --seed S --index
    I`` computes, with the same row (``run --json`` prints it; timing columns aside).

    Args:
        target: a network folder (the scenario from ``seed`` and ``index``) or a scenario
            ``.toml`` file.
        planner: a planner name (built-in, installed, or ``package.module:Class``).
        seed: the root seed (``--seed``).
        index: the scenario index (``--index``).
        config: a :class:`Config`, a TOML file's path (``--config``), or None (the defaults).
            A scenario file's own ``[config]`` sits under it (under a Config's values that
            differ from the defaults).
        config_sets: ``section.key=value`` overrides (``--set``).
        record: keep every step (``EpisodeResult.steps``), as ``--trace`` and ``--plot`` do.

    Returns:
        The :class:`EpisodeResult`: ``row`` (the columns of runs.csv, with the scenario's
        ``feasible`` verdict) and, with ``record``, ``steps``. A failed run is a row with
        outcome ``error``, as in ``run``.

    Raises:
        InputError: bad input (an unknown planner, a missing network, a bad config), before
            anything runs.
    """
    from .planners.registry import planner_class
    from .runner.episode.command import prepare_run
    from .runner.episode.feasibility import feasible_text

    planner_class(planner)
    user = config if isinstance(config, Config) else None
    cfg = resolve_config(config, config_sets)
    sc, rm, cfg, plan = prepare_run(target, seed, index, cfg, planner,
                                    config_file=None if user is not None else config,
                                    config_sets=tuple(config_sets), user_config=user)
    return run_episode(rm, sc, planner, cfg, record=record, feasible=feasible_text(plan),
                       scenario_plan=plan)


def run_sweep(paths: Sequence[str | Path] | str | Path, *, scenarios: int,
              planners: Sequence[str] | None = None, seed: int = 0,
              out: str | Path = "results", config: Config | str | Path | None = None,
              config_sets: Sequence[str] = (), jobs: int | None = None,
              executor: str = "local", ray_address: str | None = None, force: bool = False,
              progress: bool = False, task_timeout_s: float | None = 600.0) -> SweepResult:
    """Many scenarios, many planners: ``sumo-bireach sweep PATHS --scenarios N ...``, writing
    the same results folder (runs.csv, feasibility.csv, summary.csv, table.md, config.toml) and
    resuming it as the command does.

    Args:
        paths: network folders or folders of networks.
        scenarios: scenarios per network (``--scenarios``).
        planners: planner names (default: every planner but the oracle).
        seed: the root seed.
        out: the results folder.
        config: a :class:`Config`, a TOML file's path, or None (the defaults).
        config_sets: ``section.key=value`` overrides.
        jobs: worker processes (default: the usable cores, with the local executor).
        executor: ``"local"`` or ``"ray"``.
        ray_address: a Ray cluster's address (default: a local Ray).
        force: start over when ``out`` holds another sweep's results (they move to
            ``out/previous/``).
        progress: draw progress bars on stderr.
        task_timeout_s: the wall-clock limit of one run (s; None: none).

    Returns:
        The :class:`SweepResult` (counts, errors, the table's text, the files written).
    """
    from .runner.sweep.executors import usable_cores
    from .runner.sweep.sweep import find_networks
    from .runner.sweep.sweep import run_sweep as _run_sweep

    if isinstance(paths, (str, Path)):
        paths = [paths]
    cfg = resolve_config(config, config_sets)
    if executor == "local" and jobs is None:
        jobs = usable_cores()
    return _run_sweep(find_networks(paths), planners, scenarios, seed, Path(out), cfg,
                      executor_kind=executor, jobs=jobs, ray_address=ray_address, force=force,
                      progress=progress, task_timeout_s=task_timeout_s)


def read_rows(path: str | Path) -> list[dict[str, str]]:
    """The rows of a runs.csv, one ``{column: text}`` per run (the columns of
    :data:`RESULT_COLUMNS`, each value the text of its cell), sorted by (network, scenario
    index, planner).

    Args:
        path: a results folder (its runs.csv, else runs.csv.gz, else its parts
            runs-*.csv.gz read together), or the file itself (``.csv`` or ``.csv.gz``).

    Raises:
        InputError: no runs.csv there, or one of another version's columns.
    """
    return _read_rows(Path(path))
