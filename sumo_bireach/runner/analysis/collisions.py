"""What kind of collisions a sweep's planners have: rerun each collision with a trace and ask how
the other met the ego, and how long before the impact the ego first saw it.

The result rows only say whether the other was ever observed before the impact; a vehicle that
touches the ego is nearly always in view a step earlier, so that column says little. The trace
says when it first came into view and from how far.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from ...config import Config
from ...network import cached_roadmap
from ...scenario import generate_scenario
from ..episode.loop import run_episode

#: Headings closer than this count as travelling the same way (a rear-end or a merge).
SAME_WAY_RAD = math.radians(45.0)
#: Below this the ego counts as standing at the impact.
STANDING_MPS = 0.1

KINDS = ("hit from behind", "ran into the other", "crossing")


def collision_kind(ego_xy: tuple[float, float], ego_heading_rad: float,
                   other_xy: tuple[float, float], other_heading_rad: float) -> str:
    """How the two met, from their centres and headings (radians CCW from +x) just before.

    Headings within 45°: the one in front was hit by the one behind ("hit from behind" when the
    other is behind the ego). Otherwise "crossing".
    """
    d = (other_heading_rad - ego_heading_rad + math.pi) % (2.0 * math.pi) - math.pi
    if abs(d) >= SAME_WAY_RAD:
        return "crossing"
    dx, dy = other_xy[0] - ego_xy[0], other_xy[1] - ego_xy[1]
    ahead = dx * math.cos(ego_heading_rad) + dy * math.sin(ego_heading_rad)
    return "hit from behind" if ahead < 0.0 else "ran into the other"


@dataclass(frozen=True)
class CollisionFacts:
    network: str
    scenario_index: int
    planner: str
    kind: str
    ego_speed_mps: float  # at the last planning step before the impact
    first_seen_before_s: float | None  # impact time minus first sighting; None: never seen
    first_seen_distance_m: float | None  # centre distance at the first sighting


def collision_facts(network_dir: Path, row: Mapping[str, str], config: Config) -> CollisionFacts:
    """Rerun one collision row (same seed, index, planner and config) and describe it.

    Raises:
        ValueError: the rerun does not end in the same collision (the code or config differ
            from the sweep's).
    """
    rm = cached_roadmap(network_dir, config.world)  # a sweep has many collisions per network
    sc = generate_scenario(rm, int(row["root_seed"]), int(row["scenario_index"]), config)
    res = run_episode(rm, sc, row["planner"], config, record=True)
    other = row["collision_other"]
    if res.row["outcome"] != "collision" or res.row["collision_other"] != other:
        raise ValueError(f"{row['network']} #{row['scenario_index']} {row['planner']}: the rerun "
                         f"ended in {res.row['outcome']} {res.row['collision_other']!r}, not a "
                         f"collision with {other!r}; code or config differ from the sweep's")
    last = res.steps[-1]
    ego = last.snapshot.ego
    oth = next(o for o in last.snapshot.others if o.vehicle_id == other)
    kind = collision_kind((ego.x_m, ego.y_m), ego.heading_rad, (oth.x_m, oth.y_m),
                          oth.heading_rad)
    first = next((s for s in res.steps if other in s.observed_ids), None)
    seen_before = dist = None
    if first is not None:
        seen_before = float(res.row["collision_time_s"]) - first.t_s
        o1 = next(o for o in first.snapshot.others if o.vehicle_id == other)
        dist = math.hypot(o1.x_m - first.snapshot.ego.x_m, o1.y_m - first.snapshot.ego.y_m)
    return CollisionFacts(row["network"], int(row["scenario_index"]), row["planner"], kind,
                          ego.speed_mps, seen_before, dist)


def _median(xs: Sequence[float]) -> str:
    return f"{statistics.median(xs):.1f}" if xs else "–"


def facts_markdown(facts: Iterable[CollisionFacts], planners: Sequence[str]) -> str:
    """One row per planner: how many collisions of each kind, the ego standing at the impact, and
    the median time and distance at which the ego first saw the vehicle it collided with."""
    by: dict[str, list[CollisionFacts]] = {p: [] for p in planners}
    for f in facts:
        by.setdefault(f.planner, []).append(f)
    lines = ["| planner | collisions | " + " | ".join(KINDS) + " | ego standing | "
             "first seen before impact, median [s] | seen less than 1 s before | "
             "distance at first sight, median [m] |",
             "|---|" + "---:|" * (len(KINDS) + 5)]
    for p, fs in by.items():
        seen = [f.first_seen_before_s for f in fs if f.first_seen_before_s is not None]
        dist = [f.first_seen_distance_m for f in fs if f.first_seen_distance_m is not None]
        late = sum(1 for f in fs if f.first_seen_before_s is None or f.first_seen_before_s < 1.0)
        lines.append(f"| {p} | {len(fs)} | "
                     + " | ".join(str(sum(1 for f in fs if f.kind == k)) for k in KINDS)
                     + f" | {sum(1 for f in fs if f.ego_speed_mps < STANDING_MPS)} | "
                     f"{_median(seen)} | {late} | {_median(dist)} |")
    return "\n".join(lines) + "\n"
