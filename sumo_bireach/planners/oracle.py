"""The exact oracle reference (SPEC §7): it sees every vehicle's true route, start and constant
speed, so it knows the future, and drives the soonest collision-free plan to the goal.

At its first step it searches the ego's speed profiles over the whole episode
(:func:`~sumo_bireach.planners.st_search.search`: accelerations held for one step, exact
kinematics, the episode's footprints and overlap test with a small margin) and then executes the
plan step by step. Should the measured state ever leave the plan (it does not: the model is
SUMO's own kinematics), it searches again from there. Where no plan reaches the goal it drives the
one that stays collision-free longest. The same search, run on a scenario before any planner
drives it, says whether the scenario is ``feasible`` (:func:`scenario_plan`).
"""

from __future__ import annotations

import numpy as np

from ..config import Config
from ..network import Movement, RoadMap
from .base import Command, Observation, Planner, TrueVehicle
from .st_search import KnownOther, Plan, SearchSettings, search

# The measured state may differ from the plan's by SUMO's rounding; beyond this it is replanned.
_DEVIATION_M = 1e-3
_DEVIATION_MPS = 1e-4


def search_settings(config: Config) -> SearchSettings:
    """The search's resolution from the config (SPEC defaults: 18 actions over [-6, 2.5])."""
    oc, ec = config.oracle, config.ego
    actions = tuple(float(a) for a in np.linspace(ec.accel_min_mps2, ec.accel_max_mps2,
                                                  oc.n_actions))
    return SearchSettings(actions=actions, dt_s=config.sim.step_s, speed_max_mps=ec.speed_max_mps,
                          margin_m=oc.margin_m, cell_m=oc.cell_m, bin_d_m=oc.bin_d_m,
                          bin_v_mps=oc.bin_v_mps)


def known_others(truth: tuple[TrueVehicle, ...], rm: RoadMap) -> tuple[KnownOther, ...]:
    """The others' futures in the search's terms (SUMO distances along their movements)."""
    out = []
    for o in truth:
        mv = rm.movements[o.movement_id]
        out.append(KnownOther(o.vehicle_id, mv, o.speed_mps, o.depart_s,
                              float(mv.sumo_distance(o.depart_front_s_m)), o.length_m,
                              o.width_m))
    return tuple(out)


def plan_from(config: Config, rm: RoadMap, route: Movement, truth: tuple[TrueVehicle, ...],
              front_s_m: float, speed_mps: float, t_s: float, goal_front_s_m: float,
              ego_length_m: float, ego_width_m: float, explain_blockers: bool = True) -> Plan:
    """The soonest collision-free plan from an ego state at scenario time ``t_s``."""
    return search(route, front_s_m, speed_mps, t_s, config.sim.timeout_s, goal_front_s_m,
                  ego_length_m, ego_width_m, known_others(truth, rm), search_settings(config),
                  explain_blockers=explain_blockers)


class OraclePlanner(Planner):
    """Plans once from the true future, then executes; see the module docstring."""

    name = "oracle"
    uses_oracle = True

    def __init__(self, config, roadmap, route, rng) -> None:
        super().__init__(config, roadmap, route, rng)
        self.plan_: Plan | None = None
        self.replans = 0

    def _search(self, obs: Observation) -> Plan:
        if obs.goal_front_s_m is None:
            raise ValueError("the oracle needs the goal in its observation")
        return plan_from(self.config, obs.roadmap, obs.route, obs.truth or (),
                         obs.ego.front_s_m, obs.ego.speed_mps, obs.t_s, obs.goal_front_s_m,
                         obs.ego.length_m, obs.ego.width_m)

    def _plan(self, obs: Observation) -> Command:
        plan = self.plan_
        k = plan.state_at(obs.t_s) if plan is not None else None
        if plan is not None and k is not None:
            d_now = float(obs.route.sumo_distance(obs.ego.front_s_m))
            if (abs(d_now - plan.d[k]) > _DEVIATION_M
                    or abs(obs.ego.speed_mps - plan.v[k]) > _DEVIATION_MPS):
                k = None
        if k is None:
            if plan is not None:
                self.replans += 1
            plan = self.plan_ = self._search(obs)
            k = 0
        if k < len(plan.accels):
            accel = float(plan.accels[k])
        else:  # past the end of a plan that cannot avoid a collision: brake
            accel = self.config.ego.accel_min_mps2
        return Command(accel, risk=0.0 if plan.feasible else 1.0,
                       explain={"plan": plan, "step": k, "replans": self.replans})
