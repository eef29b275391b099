"""The two recreated Baseline-1 scenarios (SPEC §9, after Orzechowski et al. 2018).

A synthetic four-way intersection, one lane each way, one solid 30 m x 30 m occluder at the corner
ahead and to the left of the ego's approach (the south-west corner: it hides traffic from the
left), its corner 3 m from both road edges. The ego comes from the south, straight through,
starting 35 m before the stop line at 9 m/s; runs last 8 s. Scenario 1 has no other vehicle;
in scenario 2 one vehicle from the left (west) at 8 m/s reaches its stop line when the ego would
reach its own if it kept its 9 m/s (35/9 s: the two are on a collision course unless the ego
reacts). The geometry is ours; the paper's is not public.

"When the ego would" has a second reading: when the ego, slowing along u_d to 3 m/s at the stop
line, gets there (2·35/(9+3) = 5.83 s). Then the other crosses just as the ego crawls to the line
and every planner has to stop for it. ``figures baseline1`` runs both planners over a range of
arrival times including both readings (``ARRIVALS_S``) and reports all of them.
"""

from __future__ import annotations

from pathlib import Path

from ..config import Config
from ..network import load_roadmap
from ..scenario import EgoSpec, OtherSpec, Scenario, timed_other
from .synthetic import LANE_WIDTH_M, build_synthetic

NAME = "orzechowski"
SIDE_M = 30.0
CORNER_GAP_M = 3.0
EGO_START_BEFORE_STOP_M = 35.0
EGO_SPEED_MPS = 9.0
OTHER_SPEED_MPS = 8.0
DURATION_S = 8.0
EGO_MOVEMENT = "S2C_0>C2N_0"
OTHER_MOVEMENT = "W2C_0>C2E_0"
OVERRIDES = {"sim": {"timeout_s": DURATION_S}, "world": {"occluders": "osm"}}
# scenario 2's other reaches its stop line when the ego would at its start speed
ARRIVAL_S = EGO_START_BEFORE_STOP_M / EGO_SPEED_MPS
# ... and when the ego would along u_d (9 -> 3 m/s over 35 m at constant deceleration)
ARRIVAL_UD_S = 2.0 * EGO_START_BEFORE_STOP_M / (EGO_SPEED_MPS
                                               + Config().desired.stop_line_speed_mps)
# the arrival times of the sensitivity runs (s), both readings included
ARRIVALS_S = (3.0, 3.5, ARRIVAL_S, 4.5, 5.0, 5.5, ARRIVAL_UD_S, 6.5)


def occluder_ring() -> list[tuple[float, float]]:
    edge = LANE_WIDTH_M + CORNER_GAP_M  # road edges are one lane width from the centre lines
    x1, y1 = -edge, -edge
    x0, y0 = x1 - SIDE_M, y1 - SIDE_M
    return [(x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0)]


def build_network(out_dir: Path, force: bool = False) -> Path:
    return build_synthetic(out_dir, force=force, name=NAME, buildings=[occluder_ring()],
                           occluders="osm", built_with="sumo-bireach baseline-1 network")


def scenarios(network_dir: Path, arrival_s: float = ARRIVAL_S) -> tuple[Scenario, Scenario]:
    """Scenario 1 (nobody else) and scenario 2 (one vehicle from the left whose front reaches
    its stop line at ``arrival_s``)."""
    cfg = Config().merged(OVERRIDES)
    rm = load_roadmap(network_dir, cfg.world)
    ego_m = rm.movements[EGO_MOVEMENT]
    ego = EgoSpec(EGO_MOVEMENT, ego_m.stop_s - EGO_START_BEFORE_STOP_M, EGO_SPEED_MPS,
                  ego_m.exit_s + cfg.ego.goal_after_junction_m)
    other = with_arrival(rm.movements[OTHER_MOVEMENT], arrival_s, cfg)
    common = dict(network=NAME, network_path=str(rm.folder), root_seed=0,
                  config_overrides=OVERRIDES)
    return (Scenario(index=1, ego=ego, others=(), **common),
            Scenario(index=2, ego=ego, others=(other,), **common))


def with_arrival(other_m, arrival_s: float, cfg: Config) -> OtherSpec:
    """Scenario 2's other, timed to reach its stop line at ``arrival_s``."""
    return timed_other(other_m, "o0", OTHER_SPEED_MPS, arrival_s, cfg.traffic.length_m,
                       cfg.sim.step_s)
