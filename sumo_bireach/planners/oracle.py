"""The exact oracle reference (SPEC §7): it sees every vehicle's true route, start and constant
speed, so it knows the future, and drives the soonest collision-free plan to the goal.

It drives the scenario's plan: the search of the ego's speed profiles over the whole episode
from the scenario's start (:func:`~sumo_bireach.planners.shared.st_search.search`:
accelerations held for one step, exact kinematics, the episode's footprints and overlap test with
a small margin), the same search that says whether the scenario is ``feasible``
(:func:`~sumo_bireach.planners.shared.st_search.plan_from`), so a sweep, which has made it
already, hands it over (``Observation.scenario_plan``), and the oracle drives exactly the plan
that its verdict is. It executes the plan step by step. Should the measured state ever leave
the plan by more than SUMO's rounding (it does not: the model is SUMO's own kinematics), it
searches again from there. Where no plan reaches the goal it drives the one that stays
collision-free longest.
"""

from __future__ import annotations

from .base import Command, Observation, Planner
from .shared.st_search import Plan, plan_from

# The measured state may differ from the plan's by SUMO's rounding; beyond this it is replanned.
_DEVIATION_M = 1e-3
_DEVIATION_MPS = 1e-4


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
        if self.plan_ is None:
            self.plan_ = obs.scenario_plan  # None outside an episode of a scenario: search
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
