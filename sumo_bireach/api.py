"""The public API for planners of one's own: what a planner receives, what it returns, and the
helpers the built-in planners use. Everything else in the package may change between versions;
this module is kept stable.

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
"""

from __future__ import annotations

from .config import Config
from .geometry.visibility import Visibility
from .network import Lane, Movement, RoadMap
from .planners.base import Command, EgoObs, Observation, Planner, TrueVehicle, VehicleObs
from .planners.registry import ENTRY_POINT_GROUP
from .planners.shared.conflicts import ConflictZone, zones_for_route
from .planners.shared.desired import desired_accel, desired_for, idm_accel, leader_ahead
from .planners.shared.lane_visibility import PathVisibility, path_visibility

__all__ = [
    "Command", "Config", "ConflictZone", "ENTRY_POINT_GROUP", "EgoObs", "Lane", "Movement",
    "Observation", "PathVisibility", "Planner", "RoadMap", "TrueVehicle", "VehicleObs",
    "Visibility", "desired_accel", "desired_for", "idm_accel", "leader_ahead",
    "path_visibility", "zones_for_route",
]
