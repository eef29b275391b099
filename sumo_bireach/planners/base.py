"""The planner contract: ``plan(observation) -> Command`` on immutable inputs, timed by the base.

A planner sees the ego state, the observable region, the observed vehicles and the static map,
never the SUMO session. Planners that see hidden state say so with ``uses_oracle = True``.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from ..config import Config
from ..geometry.visibility import Visibility
from ..network import Movement, RoadMap


@dataclass(frozen=True)
class EgoObs:
    """The ego's measured state; ``s_m`` is its footprint centre's arc length on its route."""

    s_m: float
    speed_mps: float
    accel_mps2: float
    x_m: float
    y_m: float
    heading_rad: float
    length_m: float
    width_m: float

    @property
    def front_s_m(self) -> float:
        return self.s_m + 0.5 * self.length_m


@dataclass(frozen=True)
class VehicleObs:
    """An observed vehicle as a sensor reports it (centre, heading CCW from +x, lane)."""

    vehicle_id: str
    x_m: float
    y_m: float
    heading_rad: float
    speed_mps: float
    lane_id: str
    lane_pos_m: float  # SUMO lane position of its front
    length_m: float
    width_m: float


@dataclass(frozen=True)
class TrueVehicle:
    """Hidden truth about another vehicle of the scenario (only for ``uses_oracle`` planners).

    Others keep their speed exactly along a known movement (SPEC §3), so this is their whole
    future: the front is at ``depart_front_s_m`` on the movement at scenario time ``depart_s``
    and moves on at ``speed_mps``. ``s_m`` is the footprint centre's arc length now, or None
    while the vehicle has not departed or has left the network.
    """

    vehicle_id: str
    movement_id: str
    s_m: float | None
    speed_mps: float
    length_m: float
    width_m: float
    depart_s: float = 0.0
    depart_front_s_m: float = 0.0


@dataclass(frozen=True)
class Observation:
    """Everything a planner may use at one planning step."""

    t_s: float
    step_s: float
    ego: EgoObs
    route: Movement
    roadmap: RoadMap
    visibility: Visibility
    observed: tuple[VehicleObs, ...]
    truth: tuple[TrueVehicle, ...] | None = None
    goal_front_s_m: float | None = None  # where the ego's front must get to on its route
    # (with the truth) the scenario's plan, made when first read: see scenario_plan
    plan_source: Callable[[], Any] | None = field(default=None, repr=False, compare=False)

    @property
    def scenario_plan(self) -> Any:
        """For planners that see the truth: the exact oracle's search from the scenario's own
        start (t = 0), the plan (:class:`~sumo_bireach.planners.shared.st_search.Plan`) whose
        verdict is the scenario's ``feasible``
        (:func:`~sumo_bireach.planners.shared.st_search.plan_from`); searched once per episode
        when first read, or given by the sweep, which searched it already. None without the
        truth, or under reacting traffic (no search can know the others' futures)."""
        return self.plan_source() if self.plan_source is not None else None


@dataclass(frozen=True)
class Command:
    """The planner's answer: a constant acceleration for the next step, and why."""

    accel_mps2: float
    risk: float = 0.0  # 1 - min w_s for particle planners, 0/1 flags for the others
    explain: Mapping[str, Any] | None = field(default=None, compare=False)


class Planner(ABC):
    """Base class; subclasses implement :meth:`_plan`. One instance per episode."""

    name: ClassVar[str] = ""
    uses_oracle: ClassVar[bool] = False

    def __init__(self, config: Config, roadmap: RoadMap, route: Movement,
                 rng: np.random.Generator) -> None:
        self.config, self.roadmap, self.route, self.rng = config, roadmap, route, rng
        self.timings_ms: list[float] = []

    def plan(self, obs: Observation) -> Command:
        """Timed call of :meth:`_plan`; the command is clipped to the ego's acceleration limits."""
        t0 = time.perf_counter()
        cmd = self._plan(obs)
        self.timings_ms.append((time.perf_counter() - t0) * 1e3)
        lo, hi = self.config.ego.accel_min_mps2, self.config.ego.accel_max_mps2
        a = float(cmd.accel_mps2)
        if not np.isfinite(a):
            raise ValueError(f"planner {self.name} returned a non-finite acceleration")
        if a < lo or a > hi:
            cmd = Command(min(max(a, lo), hi), cmd.risk, cmd.explain)
        return cmd

    @abstractmethod
    def _plan(self, obs: Observation) -> Command:
        """The planner's decision for one step."""
