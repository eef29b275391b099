"""The builders of a result row's columns: those every row has (which run, which versions), those
known before the run (the scenario's), and THE error row, for a run that failed before, during
or around its simulation (in the loop, in its worker, or in a worker that died)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from ... import __version__
from ...config import Config
from ...records import RESULT_COLUMNS
from ...sumo_tools import sumo_version

if TYPE_CHECKING:
    from ...network import RoadMap
    from ...scenario import Scenario

ERROR_MAX_CHARS = 500  # an error message is cut to this in its row's cell


def error_text(message: str) -> str:
    """A failure's message as it goes into a row: one line, at most :data:`ERROR_MAX_CHARS`."""
    return message.replace("\n", " ")[:ERROR_MAX_CHARS]


def run_columns(network: str, scenario_index: int, root_seed: int, planner: str,
                config: Config) -> dict[str, Any]:
    """The columns a row has even when its scenario could not be built: which run it is, the
    traffic model, and the versions of SUMO, the package and the config."""
    return {"network": network, "scenario_index": scenario_index, "root_seed": root_seed,
            "planner": planner, "traffic_model": config.traffic.model.value,
            "sumo_version": sumo_version(), "package_version": __version__,
            "config_hash": config.hash()}


def base_row(scenario: Scenario, planner: str, rm: RoadMap, config: Config) -> dict[str, Any]:
    """The columns known before the run: :func:`run_columns` and the scenario's ego and others."""
    route = rm.movements.get(scenario.ego.movement_id)
    row = run_columns(scenario.network, scenario.index, scenario.root_seed, planner, config)
    row.update(ego_movement=scenario.ego.movement_id,
               ego_direction=route.direction if route else "", n_others=len(scenario.others))
    return row


def error_row(message: str, columns: Mapping[str, Any], feasible: str = "") -> dict[str, Any]:
    """The result row of a run that failed.

    Args:
        message: what went wrong (cut by :func:`error_text`).
        columns: what is known of the run: :func:`base_row`, or :func:`run_columns` when its
            scenario could not be built.
        feasible: the scenario's verdict, when known.
    """
    row = {c: "" for c in RESULT_COLUMNS}
    row.update(columns)
    row.update(feasible=feasible, outcome="error", error=error_text(message), steps=0)
    return row
