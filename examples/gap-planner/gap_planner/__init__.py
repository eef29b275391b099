"""An example planner for sumo-bireach, written only against ``sumo_bireach.api``.

``gap``: the desired action u_d, except that before entering the junction it wants every
conflicting lane to show a clear gap: the visible stretch upstream of each conflict zone must be
at least ``GAP_S`` seconds of travel at ``ASSUMED_SPEED_MPS`` long, and no observed vehicle may
reach a zone within ``GAP_S``. Otherwise it stops at the stop line, then creeps. A deliberately
simple rule: a template to copy, not a contender.
"""

from __future__ import annotations

import numpy as np

from sumo_bireach.api import Command, Planner, desired_for, path_visibility, zones_for_route

__version__ = "0.1.0"

GAP_S = 3.0
ASSUMED_SPEED_MPS = 10.0
CREEP_MPS = 1.0


class GapPlanner(Planner):
    """u_d with a gap-acceptance check at the junction; see the module docstring."""

    name = "gap"

    def _plan(self, obs):
        cfg = self.config
        ego = obs.ego
        u_d = desired_for(obs, cfg.desired, cfg.ego.accel_min_mps2)
        zones = [z for z in zones_for_route(obs.roadmap, obs.route, ego.length_m, ego.width_m,
                                            cfg.traffic.length_m, cfg.traffic.width_m)
                 if ego.s_m < z.ego_s_out]
        if not zones or ego.s_m >= min(z.ego_s_in for z in zones):
            return Command(u_d)  # past the zones, or inside one: keep going
        need = GAP_S * ASSUMED_SPEED_MPS
        clear = True
        for z in zones:
            pv = path_visibility(obs.visibility, z.other)
            if z.other_s_in - pv.leading_edge(z.other_s_in) < need:
                clear = False
            for veh in obs.observed:
                front = z.other.s_of(veh.lane_id, veh.lane_pos_m)
                if front is None or front - 0.5 * veh.length_m > z.other_s_out:
                    continue
                eta = (z.other_s_in - front) / max(veh.speed_mps, 0.1)
                if eta < GAP_S:
                    clear = False
        if clear:
            return Command(u_d, risk=0.0)
        # stop at the line (or just before the first zone once past it), creeping when slow
        stop_at = max(obs.route.stop_s, ego.front_s_m + 0.5) \
            if ego.front_s_m < obs.route.stop_s else min(z.ego_s_in for z in zones) + 2.25
        gap = stop_at - ego.front_s_m
        v = ego.speed_mps
        if gap <= 0.3:
            return Command(cfg.ego.accel_min_mps2, risk=1.0)
        brake = -v * v / (2.0 * gap)
        creep = np.clip((CREEP_MPS - v) / 0.5, -3.0, 1.0)
        return Command(float(min(u_d, brake if v > CREEP_MPS else creep)), risk=1.0)
