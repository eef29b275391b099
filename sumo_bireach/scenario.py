"""Seeded scenarios (SPEC §3): fully determined by (network, root seed, index), identical for every
planner, and serialisable to TOML so that one scenario can be rerun from a file.

Positions are arc lengths of the vehicle's FRONT along its movement's path (SUMO's convention for
departures); the simulation converts to footprint centres.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import shapely
import tomli_w

from .caches import cache
from .config import VEHICLE_SPEED_MAX_MPS, Config, EgoConfig, tomllib
from .errors import InputError
from .geometry.footprint import rectangle_corners
from .network import Movement, RoadMap

SCENARIO_FORMAT = 1
# Vehicle ids of a scenario file: characters SUMO accepts in ids and that need no quoting
# anywhere (SUMO refuses spaces, quotes and |;,!<>&*? in a vehicle id).
VEHICLE_ID = re.compile(r"[A-Za-z0-9_.:-]+")
VEHICLE_ID_TEXT = "letters, digits and _ . : -"
# How far an other's front may be from its stop line at its arrival_s (m): the file's numbers
# are rounded to 6 decimals.
ARRIVAL_TOLERANCE_M = 1e-3


@dataclass(frozen=True)
class EgoSpec:
    """The ego's movement, start (front arc length, m), start speed and goal (front arc length)."""

    movement_id: str
    start_front_s_m: float
    speed_mps: float
    goal_front_s_m: float


@dataclass(frozen=True)
class OtherSpec:
    """One other vehicle: movement, constant speed, departure time and front arc length."""

    vehicle_id: str
    movement_id: str
    speed_mps: float
    depart_s: float
    depart_front_s_m: float
    arrival_s: float  # when its front reaches the stop line


@dataclass(frozen=True)
class Scenario:
    """A scenario; ``config`` holds the overrides it needs (e.g. a shorter timeout)."""

    network: str
    network_path: str
    root_seed: int
    index: int
    ego: EgoSpec
    others: tuple[OtherSpec, ...]
    config_overrides: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def seed_sequence(self) -> np.random.SeedSequence:
        return scenario_seed_sequence(self.network, self.root_seed, self.index)

    def component_rng(self, component: int) -> np.random.Generator:
        """A generator for one component (0: the planner) of this scenario; never global.

        Child 0 of the scenario's seed sequence draws the scenario itself; components take the
        children after it, so no stream repeats another.
        """
        return np.random.default_rng(self.seed_sequence.spawn(component + 2)[component + 1])

    @property
    def sumo_seed(self) -> int:
        return int(self.seed_sequence.generate_state(1, dtype=np.uint32)[0] % (2**31 - 1))

    # --- TOML ----------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "format": SCENARIO_FORMAT, "network": self.network, "network_path": self.network_path,
            "root_seed": self.root_seed, "index": self.index,
            "ego": {"movement": self.ego.movement_id, "start_front_s_m": self.ego.start_front_s_m,
                    "speed_mps": self.ego.speed_mps, "goal_front_s_m": self.ego.goal_front_s_m},
            "others": [{"id": o.vehicle_id, "movement": o.movement_id, "speed_mps": o.speed_mps,
                        "depart_s": o.depart_s, "depart_front_s_m": o.depart_front_s_m,
                        **({"arrival_s": o.arrival_s} if math.isfinite(o.arrival_s) else {})}
                       for o in self.others],
        }
        if self.config_overrides:
            d["config"] = self.config_overrides
        return d

    def to_toml(self) -> str:
        return tomli_w.dumps(self.to_dict())

    def write(self, path: str | Path) -> None:
        """Write as TOML, with the network path relative to the file's folder."""
        p = Path(path)
        d = self.to_dict()
        d["network_path"] = os.path.relpath(Path(self.network_path).resolve(), p.parent.resolve())
        p.write_text(tomli_w.dumps(d))


def scenario_seed_sequence(network: str, root_seed: int, index: int) -> np.random.SeedSequence:
    import zlib

    return np.random.SeedSequence(entropy=int(root_seed),
                                  spawn_key=(zlib.crc32(network.encode()), int(index)))


def timed_other(m: Movement, vehicle_id: str, speed_mps: float, arrival_s: float,
                length_m: float, step_s: float) -> OtherSpec:
    """An other on movement ``m`` whose front reaches the stop line at ``arrival_s`` (SPEC §3):
    it starts that far upstream at t = 0, or, where the arm is too short, departs later from
    the arm's start (its whole length on the network), on the step grid."""
    front0 = m.stop_s - speed_mps * arrival_s
    if front0 >= length_m:
        depart_s, depart_front = 0.0, front0
    else:
        depart_s = math.ceil((length_m - front0) / speed_mps / step_s - 1e-9) * step_s
        depart_front = front0 + speed_mps * depart_s
    return OtherSpec(vehicle_id, m.movement_id, round(speed_mps, 6), round(depart_s, 6),
                     round(float(depart_front), 6), round(arrival_s, 6))


def ego_start_front_s(m: Movement, ego: EgoConfig) -> float:
    """The ego's start on movement ``m`` (front arc length, m; SPEC §3): ``start_before_stop_m``
    before the stop line, or ``start_min_after_arm_start_m`` after the arm's start where the arm
    is shorter, and never with part of the car off the network."""
    start = m.stop_s - ego.start_before_stop_m
    if start < ego.start_min_after_arm_start_m:
        start = min(ego.start_min_after_arm_start_m, m.stop_s)
    return max(start, ego.length_m)


@cache(maxsize=16)
def _corridors(rm: RoadMap, width_m: float) -> tuple[tuple[str, str, shapely.Geometry], ...]:
    """Every movement's corridor (its path widened to ``width_m``, flat ends), with the edge it
    comes from and its id, in id order."""
    return tuple((m.from_edge, mid, m.corridor(width_m))
                 for mid, m in sorted(rm.movements.items()))


def start_conflict(rm: RoadMap, m: Movement, front_s_m: float, config: Config) -> str | None:
    """The movement of another approach whose corridor (the others' width) the ego's footprint
    overlaps with its front at ``front_s_m`` on ``m``: the ego would start inside a conflict
    zone with it. None when it starts clear of them all."""
    length_m, width_m = config.ego.length_m, config.ego.width_m
    center, heading = m.path.vehicle_pose(front_s_m - 0.5 * length_m, length_m)
    footprint = shapely.Polygon(rectangle_corners(center, heading, length_m, width_m))
    for from_edge, mid, corridor in _corridors(rm, round(config.traffic.width_m, 6)):
        if from_edge != m.from_edge and footprint.intersects(corridor):
            return mid
    return None


def generate_scenario(rm: RoadMap, root_seed: int, index: int, config: Config) -> Scenario:
    """The scenario (root_seed, index) on this network. Same inputs, same scenario, always."""
    if root_seed < 0 or index < 0:
        raise InputError("seed and index must be non-negative integers")
    ss = scenario_seed_sequence(rm.name, root_seed, index)
    rng = np.random.default_rng(ss.spawn(1)[0])
    ego_cfg, tr = config.ego, config.traffic
    arms = [e for e in rm.incoming_edges if rm.edge_movements(e)]
    if not arms:
        raise InputError(f"network {rm.name}: no incoming arm with a movement")
    ego_arm = arms[int(rng.integers(len(arms)))]
    ego_moves = sorted(rm.edge_movements(ego_arm).values(), key=lambda m: m.movement_id)
    ego_m = ego_moves[int(rng.integers(len(ego_moves)))]
    start = ego_start_front_s(ego_m, ego_cfg)
    foe = start_conflict(rm, ego_m, start, config)
    if foe is not None:
        raise InputError(f"network {rm.name}: movement {ego_m.movement_id}: the ego would start "
                         f"inside a conflict zone with movement {foe} ({ego_m.stop_s - start:.2f} "
                         f"m before its stop line)")
    goal = min(ego_m.exit_s + ego_cfg.goal_after_junction_m, ego_m.length)
    ego = EgoSpec(ego_m.movement_id, round(float(start), 6), ego_cfg.start_speed_mps,
                  round(float(goal), 6))

    other_arms = [a for a in arms if a != ego_arm]
    n = int(rng.integers(tr.count_min, tr.count_max + 1)) if other_arms else 0
    others = []
    step = config.sim.step_s
    for k in range(n):
        arm = other_arms[int(rng.integers(len(other_arms)))]
        moves = sorted(rm.edge_movements(arm).values(), key=lambda m: m.movement_id)
        m = moves[int(rng.integers(len(moves)))]
        v = float(rng.uniform(tr.speed_min_mps, tr.speed_max_mps))
        t_arr = float(rng.uniform(tr.arrival_min_s, tr.arrival_max_s))
        others.append(timed_other(m, f"o{k}", v, t_arr, tr.length_m, step))
    return Scenario(network=rm.name, network_path=str(rm.folder), root_seed=int(root_seed),
                    index=int(index), ego=ego, others=tuple(others))


_TOP_KEYS = {"format", "network", "network_path", "root_seed", "index", "ego", "others", "config"}
_EGO_KEYS = {"movement", "start_front_s_m", "speed_mps", "goal_front_s_m"}
_OTHER_KEYS = {"id", "movement", "speed_mps", "depart_s", "depart_front_s_m", "arrival_s"}


class _Fields:
    """Strict reading of one table of a scenario file: every field named in its error."""

    def __init__(self, path: Path, table: Any, where: str, known: set[str],
                 required: set[str]) -> None:
        self.path, self.where = path, where
        if not isinstance(table, dict):
            raise self.error("", "must be a table")
        unknown = sorted(set(table) - known)
        if unknown:
            raise self.error(unknown[0], f"unknown key (known: {', '.join(sorted(known))})")
        missing = sorted(required - set(table))
        if missing:
            raise self.error(missing[0], "missing")
        self.table = table

    def error(self, key: str, msg: str) -> InputError:
        name = f"{self.where}.{key}" if self.where and key else (key or self.where)
        return InputError(f"scenario file {self.path}: {name}: {msg}")

    def text(self, key: str) -> str:
        v = self.table[key]
        if not isinstance(v, str) or not v:
            raise self.error(key, f"must be a non-empty string, got {v!r}")
        return v

    def integer(self, key: str, default: int | None = None) -> int:
        v = self.table.get(key, default)
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise self.error(key, f"must be a non-negative integer, got {v!r}")
        return v

    def number(self, key: str, lo: float = 0.0, positive: bool = False,
               default: float | None = None) -> float:
        v = self.table.get(key, default)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise self.error(key, f"must be a finite number, got {v!r}")
        if v < lo or (positive and v <= 0):
            raise self.error(key, f"must be {'positive' if positive else f'at least {lo:g}'}, "
                                  f"got {v!r}")
        return float(v)

    def speed(self, key: str) -> float:
        """A speed SUMO can drive (m/s): positive, at most :data:`VEHICLE_SPEED_MAX_MPS`."""
        v = self.number(key, positive=True)
        if v > VEHICLE_SPEED_MAX_MPS:
            raise self.error(key, f"must be in (0, {VEHICLE_SPEED_MAX_MPS:g}] m/s (the "
                                  f"vehicles' maxSpeed in SUMO), got {v!r}")
        return v

    def vehicle_id(self, key: str) -> str:
        """A vehicle id of :data:`VEHICLE_ID_TEXT` only."""
        v = self.text(key)
        if not VEHICLE_ID.fullmatch(v):
            raise self.error(key, f"must be {VEHICLE_ID_TEXT} only (SUMO-safe), got {v!r}")
        return v


def read_scenario(path: str | Path) -> Scenario:
    """A scenario from its TOML file; ``network_path`` is relative to the file's folder.

    Read strictly, like the config: unknown keys and tables are refused, numbers must be numbers
    (not booleans), integers integers, speeds positive (the others' at most
    :data:`VEHICLE_SPEED_MAX_MPS`), times and positions non-negative and finite, vehicle ids
    unique and SUMO-safe; the error names the field. Whether the movements exist, the positions
    lie on them, the arrivals agree with the starts and the ego's speed with the run's config is
    checked against the network (:func:`validate_scenario_file`).
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"scenario file not found: {p}")
    try:
        d = tomllib.loads(p.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"scenario file {p} is not valid TOML: {exc}") from None
    top = _Fields(p, d, "", _TOP_KEYS, {"network", "network_path", "ego"})
    fmt = d.get("format", SCENARIO_FORMAT)
    if fmt != SCENARIO_FORMAT or isinstance(fmt, bool):
        raise top.error("format", f"must be {SCENARIO_FORMAT}, got {fmt!r}")
    net_path = Path(top.text("network_path"))
    if not net_path.is_absolute():
        net_path = (p.parent / net_path).resolve()
    e = _Fields(p, d["ego"], "ego", _EGO_KEYS, _EGO_KEYS)
    ego = EgoSpec(e.text("movement"), e.number("start_front_s_m"), e.number("speed_mps"),
                  e.number("goal_front_s_m"))
    if ego.goal_front_s_m <= ego.start_front_s_m:
        raise e.error("goal_front_s_m", "must lie beyond start_front_s_m")
    raw_others = d.get("others", [])
    if not isinstance(raw_others, list):
        raise top.error("others", "must be an array of tables ([[others]])")
    others = []
    for k, o in enumerate(raw_others):
        f = _Fields(p, o, f"others[{k}]", _OTHER_KEYS, _OTHER_KEYS - {"arrival_s"})
        others.append(OtherSpec(f.vehicle_id("id"), f.text("movement"),
                                f.speed("speed_mps"), f.number("depart_s"),
                                f.number("depart_front_s_m"),
                                f.number("arrival_s", default=0.0) if "arrival_s" in o
                                else math.nan))
    ids = [o.vehicle_id for o in others]
    dup = next((i for i in ids if ids.count(i) > 1 or i == "ego"), None)
    if dup is not None:
        raise top.error("others", f"vehicle id {dup!r} is not unique (or is the ego's)")
    overrides = d.get("config", {})
    if not isinstance(overrides, dict):
        raise top.error("config", "must be a table of config sections")
    try:
        Config().merged(overrides)
    except InputError as exc:
        raise InputError(f"scenario file {p}: [config] {exc}") from None
    return Scenario(network=top.text("network"), network_path=str(net_path),
                    root_seed=top.integer("root_seed", 0), index=top.integer("index", 0),
                    ego=ego, others=tuple(others), config_overrides=dict(overrides))


def validate_scenario(sc: Scenario, rm: RoadMap, config: Config | None = None) -> None:
    """Every movement must exist on the network, every position lie on its movement (a
    departure on a normal lane, not past the route's end), and the ego start outside every
    conflict zone (sized by ``config``; by default the defaults with the scenario's own
    ``[config]``); a one-line InputError otherwise."""
    for mid in [sc.ego.movement_id] + [o.movement_id for o in sc.others]:
        if mid not in rm.movements:
            raise InputError(f"scenario: movement {mid!r} is not in network {rm.name}")
    route = rm.movements[sc.ego.movement_id]
    for what, s in (("ego.start_front_s_m", sc.ego.start_front_s_m),
                    ("ego.goal_front_s_m", sc.ego.goal_front_s_m)):
        if not 0.0 <= s <= route.length + 1e-6:
            raise InputError(f"scenario: {what} = {s:g} is not on the ego's movement "
                             f"(0 to {route.length:.2f} m)")
    config = config or Config().merged(sc.config_overrides)
    foe = start_conflict(rm, route, sc.ego.start_front_s_m, config)
    if foe is not None:
        raise InputError(f"scenario: ego.start_front_s_m = {sc.ego.start_front_s_m:g} is inside a "
                         f"conflict zone with movement {foe} of network {rm.name} (the ego must "
                         f"start clear of every other approach)")
    for k, o in enumerate(sc.others):
        mv = rm.movements[o.movement_id]
        if not 0.0 <= o.depart_front_s_m <= mv.length + 1e-6:
            raise InputError(f"scenario: others[{k}].depart_front_s_m = {o.depart_front_s_m:g} "
                             f"is not on movement {o.movement_id} (0 to {mv.length:.2f} m)")


def validate_scenario_file(sc: Scenario, rm: RoadMap, config: Config) -> None:
    """A scenario read from a file, against its network and the run's resolved config: what
    :func:`validate_scenario` checks, the ego's speed within [0, ego.speed_max_mps], and every
    ``arrival_s`` given where the other's start and speed put its front at its stop line."""
    validate_scenario(sc, rm, config)
    v_max = config.ego.speed_max_mps
    if not sc.ego.speed_mps <= v_max:
        raise InputError(f"scenario: ego.speed_mps = {sc.ego.speed_mps:g} is not in "
                         f"[0, {v_max:g}] m/s (0 to ego.speed_max_mps)")
    for k, o in enumerate(sc.others):
        if math.isnan(o.arrival_s):
            continue  # not given
        stop_s = rm.movements[o.movement_id].stop_s
        implied_s = o.depart_s + (stop_s - o.depart_front_s_m) / o.speed_mps
        miss_m = abs(o.depart_front_s_m + o.speed_mps * (o.arrival_s - o.depart_s) - stop_s)
        if miss_m > ARRIVAL_TOLERANCE_M:
            raise InputError(
                f"scenario: others[{k}].arrival_s = {o.arrival_s:g} must be {implied_s:.6f} s, "
                f"when its depart_s, depart_front_s_m and speed_mps bring its front to the stop "
                f"line at {stop_s:.2f} m (within {ARRIVAL_TOLERANCE_M * 1e3:g} mm)")
