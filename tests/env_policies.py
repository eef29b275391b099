"""Policies of the environment's observation, and the same policies as planners, for the tests
of ``sumo_bireach.env`` (the sweep's workers import them by name, so they live in a module)."""

from __future__ import annotations

import numpy as np

from sumo_bireach.env import PolicyPlanner


def keep_gap(obs: dict[str, np.ndarray]) -> np.ndarray:
    """Brake hard for an observed vehicle within 25 m before the ego has passed the stop line,
    else track 9 m/s; float32, as a trained model answers."""
    ego = obs["ego"]
    vehicles = obs["vehicles"][obs["vehicles_mask"] == 1]
    near = np.hypot(vehicles[:, 0], vehicles[:, 1]) < 25.0
    if near.any() and ego[2] > -2.0:
        return np.array([-4.0], dtype=np.float32)
    return np.array([np.clip(9.0 - ego[0], -2.0, 1.5)], dtype=np.float32)


class KeepGapModel:
    """keep_gap behind Stable-Baselines3's ``predict``."""

    def predict(self, obs, deterministic: bool = False):
        assert deterministic  # a policy planner asks for the deterministic action
        return keep_gap(obs), None


class KeepGapPlanner(PolicyPlanner):
    """keep_gap as a planner (a callable policy)."""

    name = "keep-gap"
    policy = staticmethod(keep_gap)


class KeepGapModelPlanner(PolicyPlanner):
    """keep_gap as a planner (a model with predict, made per episode)."""

    name = "keep-gap-model"

    def make_policy(self):
        return KeepGapModel()
