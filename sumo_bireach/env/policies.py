"""Planners and policies, either as the other: :class:`PlannerPolicy` drives the environment
with any :class:`~sumo_bireach.planners.base.Planner` (its rows are ``run``'s), and
:class:`PolicyPlanner` runs a policy (encoded observation -> action) wherever a planner runs:
``run``, ``sweep`` and ``bench planners`` (``--planner mypkg.module:MyPolicyPlanner``).

A *policy* is a callable ``policy(obs) -> action`` on the environment's observation dict, or
an object with ``predict(obs, deterministic=True)`` returning an action or ``(action, state)``
(Stable-Baselines3's form). An action is one acceleration (m/s²): a number or an array of one.
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from ..errors import InputError
from ..planners.base import Command, Observation, Planner
from ..planners.registry import planner_class, planner_source
from ..runner.episode.feasibility import check_oracle
from .encoding import ObservationEncoder, ObservationLayout, one_acceleration


def policy_action(policy: Any, obs: dict[str, np.ndarray]) -> float:
    """The acceleration (m/s²) a policy (see the module docstring) chooses for ``obs``.

    Raises:
        ValueError: the policy's answer is not one number.
    """
    if hasattr(policy, "predict"):
        action = policy.predict(obs, deterministic=True)
        if isinstance(action, tuple):
            action = action[0]
    else:
        action = policy(obs)
    return one_acceleration(action, "the policy's answer")


def run_policy(env: gym.Env, policy: Any, *, seed: int | None = None,
               options: dict[str, Any] | None = None) -> dict[str, Any]:
    """Drive one episode of ``env`` with ``policy`` from ``reset(seed=seed, options=options)``
    to its end; returns the ``info`` of its last step (``info["row"]`` is the result row)."""
    obs, info = env.reset(seed=seed, options=options)
    while True:
        obs, _, terminated, truncated, info = env.step(
            np.array([policy_action(policy, obs)], dtype=np.float64))
        if terminated or truncated:
            return info


class PlannerPolicy:
    """A planner driving an :class:`~sumo_bireach.env.environment.OccludedIntersectionEnv`.

    For every episode it builds the planner as ``run_episode`` does (the env's config, road map
    and route, and the scenario's ``component_rng(0)``) and answers each step with the
    planner's command for the env's raw :attr:`~OccludedIntersectionEnv.observation`, as a
    float64 action, so the env's result row is ``run``'s (timing columns aside)::

        env = gymnasium.make("sumo_bireach/OccludedIntersection-v0", network="networks/synthetic")
        policy = PlannerPolicy("bireach", env)
        info = run_policy(env, policy, seed=7, options={"scenario_index": 4})
        row = env.unwrapped.result_row(planner=policy.name, planner_source=policy.source)

    It reads the env, not the encoded observation it is called with, so it drives only the env
    it was made for (one env, not a vector of them).

    Args:
        planner: a planner name (built-in, installed, or ``package.module:Class``) or a
            :class:`Planner` subclass.
        env: the environment it drives (wrapped or not).
    """

    def __init__(self, planner: str | type[Planner], env: gym.Env) -> None:
        if isinstance(planner, str):
            self.planner_class, self.name = planner_class(planner), planner
        elif isinstance(planner, type) and issubclass(planner, Planner):
            self.planner_class = planner
            self.name = planner.name or f"{planner.__module__}:{planner.__qualname__}"
        else:
            raise InputError(f"planner {planner!r}: expected a name or a Planner subclass")
        self.source = planner_source(self.planner_class, self.name)
        self.env = env
        if self.planner_class.uses_oracle:
            check_oracle(["oracle"], env.unwrapped.config)
        self.planner: Planner | None = None
        self._episode = -1

    def command(self) -> Command:
        """The planner's command for the env's current observation (a new planner at each new
        episode)."""
        env = self.env.unwrapped
        obs: Observation | None = env.observation
        if obs is None or env.done:
            raise gym.error.ResetNeeded("no observation to plan on: reset the environment")
        if self.planner_class.uses_oracle and obs.truth is None:
            raise InputError(f"planner {self.name} uses the oracle: make the environment with "
                             "truth=True")
        if self.planner is None or self._episode != env.episode_id:
            self.planner = self.planner_class(env.config, env.roadmap, env.route,
                                              env.scenario.component_rng(0))
            self._episode = env.episode_id
        return self.planner.plan(obs)

    def __call__(self, obs: Any = None) -> np.ndarray:
        """The planner's acceleration as a float64 action (``obs`` is not read: see above)."""
        return np.array([self.command().accel_mps2], dtype=np.float64)


class PolicyPlanner(Planner):
    """A policy as a planner: each step encodes the :class:`Observation` with the environment's
    :class:`~sumo_bireach.env.encoding.ObservationEncoder` and returns the policy's action as
    the command, so the policy drives exactly as it does in the environment (the same
    observations, the same actions, the same rows).

    Subclass it, set :attr:`policy` (or override :meth:`make_policy`, e.g. to load a trained
    model; cache the load, it runs once per episode) and, if the environment used other sizes,
    :attr:`layout`; then run it as ``--planner mypkg.module:MyPolicyPlanner``::

        def cautious(obs):
            return -3.0 if obs["vehicles_mask"].any() else 1.0

        class Cautious(PolicyPlanner):
            policy = staticmethod(cautious)
    """

    name = "policy"
    policy: ClassVar[Any] = None
    layout: ClassVar[ObservationLayout] = ObservationLayout()

    def __init__(self, config, roadmap, route, rng) -> None:
        super().__init__(config, roadmap, route, rng)
        self.encoder = ObservationEncoder(config, self.layout)
        self._policy = self.make_policy()
        if self._policy is None:
            raise InputError(f"{type(self).__qualname__}: no policy (set the class attribute "
                             "policy, or override make_policy)")

    def make_policy(self) -> Any:
        """The policy of this episode (default: the class attribute :attr:`policy`)."""
        return type(self).policy

    def _plan(self, obs: Observation) -> Command:
        return Command(policy_action(self._policy, self.encoder.encode(obs)))
