"""sumo-bireach as a Gymnasium environment: ``sumo_bireach/OccludedIntersection-v0``.

Importing this package registers the environment (and so does Gymnasium's entry point group
``gymnasium.envs``, through :func:`register_envs`)::

    import gymnasium as gym
    import sumo_bireach.env

    env = gym.make("sumo_bireach/OccludedIntersection-v0", network="networks/synthetic")
    obs, info = env.reset(seed=7, options={"scenario_index": 4})  # `run --seed 7 --index 4`

or, without the import, ``gym.make("sumo_bireach.env:sumo_bireach/OccludedIntersection-v0",
...)`` (the form a subprocess of ``gymnasium.vector.AsyncVectorEnv`` needs).

- :class:`OccludedIntersectionEnv`: the environment (action, observation, reward, seeding, the
  one SUMO session per process);
- :mod:`~sumo_bireach.env.encoding`: the observation (:class:`ObservationLayout`,
  :class:`ObservationEncoder`); :mod:`~sumo_bireach.env.reward`: the reward
  (:class:`RewardWeights`);
- :class:`PlannerPolicy` (a planner drives the environment), :class:`PolicyPlanner` (a policy
  runs as a planner, in ``run`` and ``sweep``), :func:`run_policy`, :func:`policy_action`.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from .encoding import (
    EGO_FEATURES,
    VEHICLE_FEATURES,
    ZONE_FEATURES,
    ObservationEncoder,
    ObservationLayout,
)
from .environment import OccludedIntersectionEnv
from .policies import PlannerPolicy, PolicyPlanner, policy_action, run_policy
from .reward import REWARD_TERMS, RewardWeights

ENV_ID = "sumo_bireach/OccludedIntersection-v0"
ENTRY_POINT = "sumo_bireach.env.environment:OccludedIntersectionEnv"


def register_envs() -> None:
    """Register :data:`ENV_ID` with Gymnasium (again: nothing)."""
    if ENV_ID not in registry:
        # the environment ends episodes itself (sim.timeout_s): no TimeLimit wrapper
        register(id=ENV_ID, entry_point=ENTRY_POINT, nondeterministic=False)


register_envs()

__all__ = [
    "EGO_FEATURES", "ENV_ID", "OccludedIntersectionEnv", "ObservationEncoder",
    "ObservationLayout", "PlannerPolicy", "PolicyPlanner", "REWARD_TERMS", "RewardWeights",
    "VEHICLE_FEATURES", "ZONE_FEATURES", "policy_action", "register_envs", "run_policy",
]
