"""The bidirectional-reachability planner ``bireach`` (SPEC §6; Yu, Vasudevan, Johnson-Roberson):
the paper's method as the paper gives it. Its command is that of the particle filter in
:mod:`~sumo_bireach.planners.shared.reachability` (FRS_e, BRS_o, w_s, eqs. 10-12, resampling,
DBSCAN), with the numbers of the ``bireach`` config section; nothing is added.
"""

from __future__ import annotations

import numpy as np

from .base import Command, Observation, Planner
from .shared.reachability import BidirectionalReachability


class BireachPlanner(Planner):
    """SPEC §6. Carries the resampled actions from step to step (the transition P(θ⁺|θ⁻))."""

    name = "bireach"

    def __init__(self, config, roadmap, route, rng) -> None:
        super().__init__(config, roadmap, route, rng)
        self._reach = BidirectionalReachability(config, config.bireach, roadmap, route, rng)

    @property
    def prev_actions(self) -> np.ndarray | None:
        """The last step's resampled actions (m/s²); None before the first step."""
        return self._reach.prev_actions

    def _plan(self, obs: Observation) -> Command:
        return self._reach.step(obs)
