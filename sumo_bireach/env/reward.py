"""The environment's reward: progress along the route, the episode's end (goal, collision,
timeout) and comfort, each term weighted by :class:`RewardWeights`.

Per step of ``dt`` seconds (``sim.step_s``), with ``a`` the acceleration the controller applied
over it ((speed command - speed) / dt: the action after clipping to the limits and to speeds in
[0, ego.speed_max_mps]):

==================  ==========================================================  ========
term                value                                                       default
==================  ==========================================================  ========
``progress``        ``progress_per_m`` x metres the ego's front gained, counted      0.1
                    up to the goal
``goal``            ``goal`` once, when the ego reaches the goal                     1.0
``collision``       ``collision`` once, when it collides                           -10.0
``timeout``         ``timeout`` once, when the episode times out (truncated)         0.0
``comfort``         ``comfort_per_mps2_sq_s`` x a² x dt                            -0.01
``abrupt_brake``    ``abrupt_brake_per_s`` x dt when a < -3 m/s² (runs.csv's         -0.5
                    ``abrupt_brakes`` threshold)
==================  ==========================================================  ========

The reward is their sum; ``info["reward_terms"]`` gives each. A crossing of a committed
intersection is worth 3.9 to 12.9 in progress (9.4 at the median).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

from ..errors import InputError
from ..runner.episode.loop import ABRUPT_BRAKE_MPS2

REWARD_TERMS = ("progress", "goal", "collision", "timeout", "comfort", "abrupt_brake")


@dataclass(frozen=True)
class RewardWeights:
    """The weights of the reward's terms (see the module docstring); every one a finite
    number, added as given (a penalty is a negative weight)."""

    progress_per_m: float = 0.1
    goal: float = 1.0
    collision: float = -10.0
    timeout: float = 0.0
    comfort_per_mps2_sq_s: float = -0.01
    abrupt_brake_per_s: float = -0.5

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise InputError(f"reward weight {f.name}: must be a finite number, got {v!r}")

    @classmethod
    def from_dict(cls, weights: dict[str, float]) -> RewardWeights:
        """Weights from a dict of some of the field names (the rest keep their defaults)."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(weights) - known)
        if unknown:
            raise InputError(f"reward weight {unknown[0]}: unknown (known: "
                             f"{', '.join(sorted(known))})")
        return cls(**weights)

    def to_dict(self) -> dict[str, float]:
        return asdict(self)

    def terms(self, gained_m: float, accel_mps2: float, dt_s: float, outcome: str
              ) -> dict[str, float]:
        """The terms of one step: the front gained ``gained_m`` (m), the applied acceleration
        ``accel_mps2`` over ``dt_s`` seconds, and the outcome the step ended the episode with
        ('' while it goes on)."""
        return {
            "progress": self.progress_per_m * gained_m,
            "goal": self.goal if outcome == "goal" else 0.0,
            "collision": self.collision if outcome == "collision" else 0.0,
            "timeout": self.timeout if outcome == "timeout" else 0.0,
            "comfort": self.comfort_per_mps2_sq_s * accel_mps2 * accel_mps2 * dt_s,
            "abrupt_brake": (self.abrupt_brake_per_s * dt_s
                             if accel_mps2 < -ABRUPT_BRAKE_MPS2 - 1e-9 else 0.0),
        }
