"""The desired action u_d (SPEC §5): what the ego does when nothing is at risk, shared by every
planner: the stop-line / P-controller term, and behind an observed vehicle ahead on the ego's
route the minimum of that and an IDM following term."""

from __future__ import annotations

import math

from ...config import DesiredConfig
from ..base import Observation


def desired_accel(front_s_m: float, speed_mps: float, stop_s_m: float, cfg: DesiredConfig,
                  accel_min_mps2: float, leader: tuple[float, float] | None = None) -> float:
    """u_d in m/s².

    Before the stop line: the constant deceleration that brings the speed to the stop-line speed
    at the stop line (never positive while approaching faster than that). Below the stop-line
    speed before the line, the same saturating P-controller as past it, but towards the stop-line
    speed; otherwise a stopped ego could never move again. Past the stop line:
    clip(k·(v_target − v), a_low, a_high).

    Args:
        leader: (bumper-to-bumper gap in m, speed in m/s) of an observed vehicle ahead on the
            ego's route; u_d is then at most the IDM acceleration behind it (:func:`idm_accel`).
    """
    v = max(speed_mps, 0.0)
    d = stop_s_m - front_s_m
    if d > 0.0:
        v_stop = cfg.stop_line_speed_mps
        if v > v_stop:
            a = (v_stop * v_stop - v * v) / (2.0 * max(d, 0.05))
            a = max(min(a, 0.0), accel_min_mps2)
        else:
            a = min(max(cfg.gain_per_s * (v_stop - v), 0.0), cfg.accel_high_mps2)
    else:
        a = cfg.gain_per_s * (cfg.target_speed_mps - v)
        a = min(max(a, cfg.accel_low_mps2), cfg.accel_high_mps2)
    if leader is not None:
        a = min(a, idm_accel(v, leader[0], leader[1], cfg))
    return max(a, accel_min_mps2)


def idm_accel(speed_mps: float, gap_m: float, leader_speed_mps: float,
              cfg: DesiredConfig) -> float:
    """The Intelligent Driver Model's acceleration (Treiber et al. 2000) behind a leader:
    a·(1 − (v/v0)^δ − (s*/s)²), s* = s0 + max(0, v·T + v·Δv / (2·sqrt(a·b))), Δv = v − v_lead.
    """
    v = max(speed_mps, 0.0)
    s = max(gap_m, 0.1)
    dv = v - max(leader_speed_mps, 0.0)
    a, b = cfg.idm_accel_mps2, cfg.idm_decel_mps2
    s_star = cfg.idm_min_gap_m + max(0.0, v * cfg.idm_time_gap_s
                                     + v * dv / (2.0 * math.sqrt(a * b)))
    return a * (1.0 - (v / cfg.idm_speed_mps) ** cfg.idm_delta - (s_star / s) ** 2)


def leader_ahead(obs: Observation) -> tuple[float, float] | None:
    """(bumper-to-bumper gap in m, speed in m/s) of the nearest observed vehicle ahead on the
    ego's route (on one of its lanes, internal ones included), or None."""
    ego, route = obs.ego, obs.route
    best = None
    for veh in obs.observed:
        front = route.s_of(veh.lane_id, veh.lane_pos_m)
        if front is None:
            continue
        centre = front - 0.5 * veh.length_m
        if centre <= ego.s_m:
            continue
        gap = centre - ego.s_m - 0.5 * (ego.length_m + veh.length_m)
        if best is None or gap < best[0]:
            best = (gap, veh.speed_mps)
    return best


def desired_for(obs: Observation, cfg: DesiredConfig, accel_min_mps2: float) -> float:
    """u_d at this observation: :func:`desired_accel` with the leader from :func:`leader_ahead`."""
    return desired_accel(obs.ego.front_s_m, obs.ego.speed_mps, obs.route.stop_s, cfg,
                         accel_min_mps2, leader_ahead(obs))
