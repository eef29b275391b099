"""The naive reference (SPEC §7): u_d (which follows an observed leader), braking only for OBSERVED
vehicles on a constant-velocity time-gap check at the conflict zones. It has no notion of what may
hide behind a building."""

from __future__ import annotations

from ..network import Movement
from .base import Command, Observation, Planner
from .shared.conflicts import candidate_zones, zones_for_route
from .shared.desired import desired_for


def occupancy_window(s_now: float, speed: float, s_in: float, s_out: float
                     ) -> tuple[float, float] | None:
    """[enter, leave] times (s) of a constant-speed mover in [s_in, s_out]; None once past it."""
    if s_now > s_out:
        return None
    v = max(speed, 1e-3)
    return max(0.0, (s_in - s_now) / v), (s_out - s_now) / v


class NaivePlanner(Planner):
    """u_d, braking only for observed vehicles; see the module docstring."""

    name = "naive"

    def __init__(self, config, roadmap, route, rng) -> None:
        super().__init__(config, roadmap, route, rng)
        ec, tr = config.ego, config.traffic
        self._zones = zones_for_route(roadmap, route, ec.length_m, ec.width_m, tr.length_m,
                                      tr.width_m)

    def _plan(self, obs: Observation) -> Command:
        cfg = self.config
        ego = obs.ego
        route: Movement = obs.route
        u_d = desired_for(obs, cfg.desired, cfg.ego.accel_min_mps2)
        zones = self._zones
        gap = cfg.naive.time_gap_s
        v_e = max(ego.speed_mps, 1.0)  # a stopped ego would still have to cross at some speed
        accel = u_d
        conflict = False
        for veh in obs.observed:
            if route.s_of(veh.lane_id, veh.lane_pos_m) is not None:
                continue  # on the ego's own lanes: a leader (u_d follows it) or a follower
            for z, s_o in candidate_zones(zones, veh.lane_id, veh.lane_pos_m, veh.length_m):
                w_o = occupancy_window(s_o, veh.speed_mps, z.other_s_in, z.other_s_out)
                w_e = occupancy_window(ego.s_m, v_e, z.ego_s_in, z.ego_s_out)
                if w_o is None or w_e is None:
                    continue
                if w_e[0] < w_o[1] + gap and w_o[0] < w_e[1] + gap:
                    d = z.ego_s_in - ego.s_m
                    if d <= 0.0:
                        continue  # already in the zone: braking would only stop it there
                    conflict = True
                    accel = min(accel, -ego.speed_mps ** 2 / (2.0 * max(d - 0.5, 0.1)))
        return Command(max(accel, cfg.ego.accel_min_mps2), risk=float(conflict))
