"""A creep-and-go rule over the environment's observation, with four parameters to learn.

The rule only reads what ``sumo_bireach/OccludedIntersection-v0`` observes (see the README's
observation table): the ego's speed, the conflict zones ahead on its route, the rays of its
view and the vehicles it sees. Before the next conflict zone it slows to a creep, and it stops
short of the zone unless the view to both sides is open and no seen vehicle is close in time:

- ``creep_mps``: the speed at which it approaches a zone it may not enter yet;
- ``open_frac``: how open the view to each side must be (the median ray of the side's sector,
  as a fraction of the sensor's range) before it enters;
- ``gap_s``: a seen vehicle closer than this many seconds (distance over speed) holds it back;
- ``cruise_mps``: its speed otherwise.

``CreepGo`` is the rule as a policy (a callable on the observation dict). ``LearnedCreepGo``
and ``InitialCreepGo`` are the learned and the starting parameters as planners, so that
``sweep`` runs them beside the built-in planners (``--planner creep_go:LearnedCreepGo`` with
this folder on ``PYTHONPATH``).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sumo_bireach.env import PolicyPlanner

HERE = Path(__file__).resolve().parent
PARAMS = ("creep_mps", "open_frac", "gap_s", "cruise_mps")
# The search box of each parameter (the cross-entropy search samples inside it).
LOW = np.array([0.5, 0.0, 0.0, 4.0])
HIGH = np.array([6.0, 1.0, 8.0, 12.0])
INITIAL = (3.0, 0.5, 4.0, 8.0)  # the middle of the box, roughly: where the search starts

BRAKE_MPS2 = 2.5  # comfortable braking towards the stop point
STOP_MARGIN_M = 0.5  # stop this far before the zone
GAIN_PER_S = 1.0  # speed error -> acceleration
SIDE_RAYS = (slice(8, 25), slice(40, 57))  # of 64 rays: 45-135 degrees left and right


@dataclass(frozen=True)
class CreepGo:
    """The rule with one set of parameters (see the module docstring)."""

    creep_mps: float
    open_frac: float
    gap_s: float
    cruise_mps: float

    @classmethod
    def from_vector(cls, theta) -> CreepGo:
        theta = np.clip(np.asarray(theta, dtype=float), LOW, HIGH)
        return cls(*(float(x) for x in theta))

    def vector(self) -> np.ndarray:
        return np.array([getattr(self, p) for p in PARAMS])

    def __call__(self, obs: dict[str, np.ndarray]) -> float:
        speed = float(obs["ego"][0])
        target = self.cruise_mps
        zones = obs["zones"][obs["zones_mask"] == 1]
        ahead = zones[zones[:, 1] > 0.0]  # zones not yet left
        if len(ahead) and ahead[0, 0] > 0.0 and not self._may_enter(obs):
            room = ahead[0, 0] - STOP_MARGIN_M  # to the stop point before the zone
            reachable = math.sqrt(2.0 * BRAKE_MPS2 * max(room, 0.0))
            target = min(self.creep_mps if room > 1.0 else 0.0, reachable, target)
        return float(np.clip(GAIN_PER_S * (target - speed), -6.0, 2.5))

    def _may_enter(self, obs: dict[str, np.ndarray]) -> bool:
        rays = obs["rays"]
        if min(float(np.median(rays[s])) for s in SIDE_RAYS) < self.open_frac:
            return False
        seen = obs["vehicles"][obs["vehicles_mask"] == 1]
        for x, y, v, _, _ in seen:
            if x > -2.0 and math.hypot(x, y) < self.gap_s * max(float(v), 0.1):
                return False
        return True


def load_params(path: Path = HERE / "params.json") -> CreepGo:
    """The learned parameters that ``learn.py`` wrote."""
    data = json.loads(path.read_text())
    return CreepGo(*(float(data["params"][p]) for p in PARAMS))


class LearnedCreepGo(PolicyPlanner):
    """The learned rule as a planner (``params.json``)."""

    name = "creep-go-learned"

    def make_policy(self):
        return load_params()


class InitialCreepGo(PolicyPlanner):
    """The rule with the parameters the search starts from, for comparison."""

    name = "creep-go-initial"
    policy = CreepGo(*INITIAL)
