"""All tunable numbers of the project (SPEC defaults), as frozen dataclasses; TOML in, TOML out.

Precedence: defaults < ``--config FILE.toml`` < ``--set section.key=value``. Unknown sections or
keys and out-of-range values raise :class:`ConfigError` naming the key. The resolved config is
written beside every result and hashed into every result row.
"""

from __future__ import annotations

import enum
import hashlib
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib  # type: ignore[no-redef]

import tomli_w

from .errors import ConfigError


class Occluders(str, enum.Enum):
    """Where the buildings come from: the 2 m buffer rule of the paper, or OSM footprints."""

    BUFFER = "buffer"
    OSM = "osm"


class TrafficModel(str, enum.Enum):
    """How the other vehicles drive: exactly their constant sampled speeds, interacting with
    nothing (the paper's setting, SPEC §3); or SUMO's own driver model (Krauss car-following
    and the junction right-of-way netconvert set), with the sampled speed as desired speed."""

    CONSTANT = "constant"
    SUMO = "sumo"


class Risk(str, enum.Enum):
    """How bireach scores a hypothesis: time fraction visible (eq. 12) or its initial state only."""

    INTEGRAL = "integral"
    INITIAL_STATE = "initial-state"


class ObservedRule(str, enum.Enum):
    """How bireach treats observed vehicles: a hypothesis starting on one IS that vehicle (its
    w_s on that lane is 0, SPEC §6.4), or (the earlier reading) their footprints are only cut
    out of the observable region."""

    ARE_VEHICLES = "are-vehicles"
    CUT_OUT = "cut-out"


class Clusterer(str, enum.Enum):
    """Which DBSCAN runs in the selection step; both give identical labels."""

    FAST = "fast"
    SKLEARN = "sklearn"


# Upper bounds where memory or time would explode (the defaults lie far inside them).
# SUMO's clock counts whole milliseconds: it rounds a step to them, and a shorter one is no
# step (s).
STEP_MIN_S = 0.001
# Steps of one episode (sim.timeout_s / sim.step_s; the default is 400): the episode's record and
# the oracle's s-t search (a grid of steps x cells, one layer of states per step) grow with it;
# measured at 10000 steps, an infeasible scenario's search takes about 30 s and 0.2 GB.
EPISODE_STEPS_MAX = 10_000
# Every vehicle's vType in SUMO has maxSpeed 60 (sim/session.py): SUMO refuses a faster
# departure and caps a faster command (m/s).
VEHICLE_SPEED_MAX_MPS = 60.0


def _check(cond: bool, key: str, msg: str) -> None:
    if not cond:
        raise ConfigError(f"config {key}: {msg}")


def _positive(obj: Any, section: str, *names: str) -> None:
    for n in names:
        v = getattr(obj, n)
        _check(isinstance(v, (int, float)) and math.isfinite(v) and v > 0, f"{section}.{n}",
               f"must be a positive number, got {v!r}")


def _nonneg(obj: Any, section: str, *names: str) -> None:
    for n in names:
        v = getattr(obj, n)
        _check(isinstance(v, (int, float)) and math.isfinite(v) and v >= 0, f"{section}.{n}",
               f"must be a non-negative number, got {v!r}")


def _at_most_vehicle_speed(obj: Any, section: str, name: str) -> None:
    """A speed that SUMO must drive: at most :data:`VEHICLE_SPEED_MAX_MPS`."""
    v = getattr(obj, name)
    _check(v <= VEHICLE_SPEED_MAX_MPS, f"{section}.{name}",
           f"must be at most {VEHICLE_SPEED_MAX_MPS:g} m/s (the vehicles' maxSpeed in SUMO), "
           f"got {v:g}")


@dataclass(frozen=True)
class SimConfig:
    """The SUMO loop: step length, timeout, SUMO's own seed offset."""

    step_s: float = 0.1
    timeout_s: float = 40.0

    def __post_init__(self) -> None:
        _positive(self, "sim", "step_s", "timeout_s")
        _check(self.step_s <= 1.0, "sim.step_s", f"must be at most 1.0 s, got {self.step_s}")
        step_ms = self.step_s * 1000.0
        whole_ms = abs(step_ms - round(step_ms)) < 1e-6
        _check(whole_ms and self.step_s >= STEP_MIN_S * (1 - 1e-9), "sim.step_s",
               f"must be a whole number of milliseconds, at least {STEP_MIN_S:g} s (SUMO's clock "
               f"counts milliseconds and would round it), got {self.step_s:g}")
        steps = self.timeout_s / self.step_s
        _check(steps <= EPISODE_STEPS_MAX * (1 + 1e-9), "sim.timeout_s",  # 40 / 0.004 passes
               f"sim.timeout_s / sim.step_s must be at most {EPISODE_STEPS_MAX} steps per episode "
               f"(a run and its oracle search hold every step), got {steps:.6g}")


@dataclass(frozen=True)
class EgoConfig:
    """The ego vehicle: size, start, goal and the planner model's limits (SPEC §3, §5)."""

    length_m: float = 4.5
    width_m: float = 1.8
    start_before_stop_m: float = 50.0
    start_min_after_arm_start_m: float = 5.0
    start_speed_mps: float = 9.0
    goal_after_junction_m: float = 30.0
    accel_min_mps2: float = -6.0
    accel_max_mps2: float = 2.5
    speed_max_mps: float = 12.0

    def __post_init__(self) -> None:
        _positive(self, "ego", "length_m", "width_m", "start_before_stop_m", "speed_max_mps",
                  "goal_after_junction_m", "accel_max_mps2")
        _nonneg(self, "ego", "start_speed_mps", "start_min_after_arm_start_m")
        _check(self.accel_min_mps2 < 0, "ego.accel_min_mps2",
               f"must be negative, got {self.accel_min_mps2}")
        _check(self.start_speed_mps <= self.speed_max_mps, "ego.start_speed_mps",
               "must not exceed ego.speed_max_mps")
        _at_most_vehicle_speed(self, "ego", "speed_max_mps")


@dataclass(frozen=True)
class TrafficConfig:
    """The other vehicles (SPEC §3): count, constant speeds, arrival times at the stop line."""

    count_min: int = 1
    count_max: int = 5
    speed_min_mps: float = 4.0
    speed_max_mps: float = 12.0
    arrival_min_s: float = 0.0
    arrival_max_s: float = 10.0
    length_m: float = 4.5
    width_m: float = 1.8
    model: TrafficModel = TrafficModel.CONSTANT

    def __post_init__(self) -> None:
        for n in ("count_min", "count_max"):
            v = getattr(self, n)
            _check(isinstance(v, int) and not isinstance(v, bool) and v >= 0, f"traffic.{n}",
                   f"must be a non-negative integer, got {v!r}")
        _check(self.count_min <= self.count_max, "traffic.count_min",
               "must not exceed traffic.count_max")
        _positive(self, "traffic", "speed_min_mps", "speed_max_mps", "length_m", "width_m")
        _check(self.speed_min_mps <= self.speed_max_mps, "traffic.speed_min_mps",
               "must not exceed traffic.speed_max_mps")
        _at_most_vehicle_speed(self, "traffic", "speed_max_mps")
        _nonneg(self, "traffic", "arrival_min_s", "arrival_max_s")
        _check(self.arrival_min_s <= self.arrival_max_s, "traffic.arrival_min_s",
               "must not exceed traffic.arrival_max_s")


@dataclass(frozen=True)
class SensorConfig:
    """The ego's sensor (SPEC §4): 360°, range, angular resolution of the visibility engine."""

    range_m: float = 50.0
    n_bins: int = 1440

    def __post_init__(self) -> None:
        _positive(self, "sensor", "range_m")
        _check(isinstance(self.n_bins, int) and 36 <= self.n_bins <= 36000, "sensor.n_bins",
               f"must be an integer in [36, 36000], got {self.n_bins!r}")


@dataclass(frozen=True)
class WorldConfig:
    """Static world: which occluders, and the buffer rule's distance to the driving surface."""

    occluders: Occluders = Occluders.BUFFER
    buffer_m: float = 2.0

    def __post_init__(self) -> None:
        _nonneg(self, "world", "buffer_m")


@dataclass(frozen=True)
class DesiredConfig:
    """u_d (SPEC §5): constant deceleration to the stop line, then a saturating P-controller;
    behind an observed vehicle ahead on the route, at most the IDM following acceleration."""

    stop_line_speed_mps: float = 3.0
    target_speed_mps: float = 9.0
    gain_per_s: float = 1.0
    accel_low_mps2: float = -3.0
    accel_high_mps2: float = 2.5
    idm_accel_mps2: float = 2.5
    idm_decel_mps2: float = 3.0
    idm_min_gap_m: float = 2.0
    idm_time_gap_s: float = 1.0
    idm_delta: float = 4.0
    idm_speed_mps: float = 9.0

    def __post_init__(self) -> None:
        _nonneg(self, "desired", "stop_line_speed_mps", "idm_min_gap_m", "idm_time_gap_s")
        _positive(self, "desired", "target_speed_mps", "gain_per_s", "accel_high_mps2",
                  "idm_accel_mps2", "idm_decel_mps2", "idm_delta", "idm_speed_mps")
        _check(self.accel_low_mps2 < 0, "desired.accel_low_mps2", "must be negative")


@dataclass(frozen=True)
class BireachConfig:
    """The bidirectional-reachability planner (SPEC §6)."""

    particles: int = 2000
    horizon_s: float = 1.5
    replan_s: float = 0.1
    init_pos_m: float = 0.2
    init_speed_mps: float = 0.2
    transition_std_mps2: float = 0.3
    uniform_fraction: float = 0.1
    other_speed_min_mps: float = 4.0
    other_speed_max_mps: float = 12.0
    sigma_u_mps2: float = 1.0
    epsilon: float = 1e-4
    dbscan_eps_mps2: float = 0.2
    dbscan_min_fraction: float = 0.05
    risk: Risk = Risk.INTEGRAL
    clusterer: Clusterer = Clusterer.FAST
    lane_sample_m: float = 0.5
    observed: ObservedRule = ObservedRule.ARE_VEHICLES
    observed_inflate_m: float = 0.5

    def __post_init__(self) -> None:
        _check(isinstance(self.particles, int) and self.particles >= 20, "bireach.particles",
               f"must be an integer >= 20, got {self.particles!r}")
        _positive(self, "bireach", "horizon_s", "replan_s", "sigma_u_mps2", "epsilon",
                  "dbscan_eps_mps2", "dbscan_min_fraction", "other_speed_max_mps",
                  "other_speed_min_mps", "lane_sample_m")
        _nonneg(self, "bireach", "init_pos_m", "init_speed_mps", "transition_std_mps2",
                "observed_inflate_m")
        _check(0 <= self.uniform_fraction <= 1, "bireach.uniform_fraction", "must be in [0, 1]")
        _check(self.epsilon < 1, "bireach.epsilon", "must be below 1")
        _check(self.dbscan_min_fraction <= 1, "bireach.dbscan_min_fraction", "must be in (0, 1]")
        _check(self.other_speed_min_mps <= self.other_speed_max_mps,
               "bireach.other_speed_min_mps", "must not exceed bireach.other_speed_max_mps")


@dataclass(frozen=True)
class BireachPlusConfig:
    """bireach-plus's commitment gate (SPEC §7): the assumed speed of a hidden vehicle (its one
    knob: lower crosses sooner and risks more; docs/results.md draws the curve), the creep
    speed, the comfortable stop that must stay possible before a zone, the margin around
    others' footprints, and the candidates and horizon of its checks."""

    hidden_speed_mps: float = 4.0
    creep_speed_mps: float = 1.4
    stop_decel_mps2: float = 3.0
    margin_m: float = 0.5
    n_candidates: int = 9
    horizon_s: float = 7.0
    check_dt_s: float = 0.1
    # traffic that reacts (SPEC §3): an observed vehicle slower than slow_mps may be speeding
    # up at start_accel_mps2 (constant traffic drives at traffic.speed_min_mps or more, so there
    # this never applies); one that has stood for yield_after_s while the ego held the junction
    # yields to it
    slow_mps: float = 4.0
    start_accel_mps2: float = 2.6
    yield_after_s: float = 1.0
    # remember ground seen empty (Foresee the Unseen): a stretch seen empty one step ago and
    # shadowed now can only hold what came from behind it at hidden_speed_mps
    memory: bool = True

    def __post_init__(self) -> None:
        _positive(self, "bireach_plus", "hidden_speed_mps", "creep_speed_mps",
                  "stop_decel_mps2", "horizon_s", "check_dt_s", "start_accel_mps2",
                  "yield_after_s")
        _nonneg(self, "bireach_plus", "slow_mps")
        _check(isinstance(self.memory, bool), "bireach_plus.memory", "must be true or false")
        _nonneg(self, "bireach_plus", "margin_m")
        _check(isinstance(self.n_candidates, int) and self.n_candidates >= 2,
               "bireach_plus.n_candidates", "must be an integer >= 2")


@dataclass(frozen=True)
class LeadingEdgeConfig:
    """Orzechowski et al. 2018 reimplementation (SPEC §7)."""

    phantom_speed_mps: float = 12.0
    n_candidates: int = 43
    lane_sample_m: float = 0.5  # cell length of the visibility sampled along each lane
    margin_m: float = 0.5  # others' footprints inflated by this on every side

    def __post_init__(self) -> None:
        _positive(self, "leading_edge", "phantom_speed_mps", "lane_sample_m")
        _nonneg(self, "leading_edge", "margin_m")
        _check(isinstance(self.n_candidates, int) and self.n_candidates >= 2,
               "leading_edge.n_candidates", "must be an integer >= 2")


@dataclass(frozen=True)
class OccludedParticlesConfig:
    """Yu et al. 2019 reimplementation (SPEC §7): phantoms over all occluded lane stretches."""

    particles: int = 2000
    horizon_s: float = 1.5
    phantoms_per_m: float = 1.0
    speed_min_mps: float = 4.0
    speed_max_mps: float = 12.0
    lane_sample_m: float = 0.5  # cell length of the visibility sampled along each lane
    margin_m: float = 0.5  # others' footprints inflated by this on every side

    def __post_init__(self) -> None:
        _check(isinstance(self.particles, int) and self.particles >= 20,
               "occluded_particles.particles", "must be an integer >= 20")
        _positive(self, "occluded_particles", "horizon_s", "phantoms_per_m", "speed_min_mps",
                  "speed_max_mps", "lane_sample_m")
        _nonneg(self, "occluded_particles", "margin_m")
        _check(self.speed_min_mps <= self.speed_max_mps, "occluded_particles.speed_min_mps",
               "must not exceed occluded_particles.speed_max_mps")


@dataclass(frozen=True)
class NaiveConfig:
    """The naive reference: u_d, braking only for observed vehicles (time-gap check)."""

    time_gap_s: float = 1.5

    def __post_init__(self) -> None:
        _nonneg(self, "naive", "time_gap_s")


@dataclass(frozen=True)
class OracleConfig:
    """The exact oracle (SPEC §7): the soonest collision-free speed profile, knowing the future.

    ``n_actions`` accelerations evenly over [a_min, a_max] are held for one step each; states are
    thinned to one per ``bin_d_m`` x ``bin_v_mps`` bin (the plan's states stay exact); blocked
    centre positions are resolved in cells of ``cell_m``; others' footprints are inflated by
    ``margin_m`` on every side (SUMO's positions agree with the model to about a millimetre).
    """

    margin_m: float = 0.05
    n_actions: int = 18
    cell_m: float = 0.05
    bin_d_m: float = 0.25
    bin_v_mps: float = 0.25

    def __post_init__(self) -> None:
        _nonneg(self, "oracle", "margin_m")
        _positive(self, "oracle", "cell_m", "bin_d_m", "bin_v_mps")
        _check(isinstance(self.n_actions, int) and self.n_actions >= 2,
               "oracle.n_actions", "must be an integer >= 2")
        _check(self.cell_m <= 0.5, "oracle.cell_m", f"must be at most 0.5 m, got {self.cell_m}")


@dataclass(frozen=True)
class Config:
    """The whole configuration; one section per concern."""

    sim: SimConfig = field(default_factory=SimConfig)
    ego: EgoConfig = field(default_factory=EgoConfig)
    traffic: TrafficConfig = field(default_factory=TrafficConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    world: WorldConfig = field(default_factory=WorldConfig)
    desired: DesiredConfig = field(default_factory=DesiredConfig)
    bireach: BireachConfig = field(default_factory=BireachConfig)
    bireach_plus: BireachPlusConfig = field(default_factory=BireachPlusConfig)
    leading_edge: LeadingEdgeConfig = field(default_factory=LeadingEdgeConfig)
    occluded_particles: OccludedParticlesConfig = field(default_factory=OccludedParticlesConfig)
    naive: NaiveConfig = field(default_factory=NaiveConfig)
    oracle: OracleConfig = field(default_factory=OracleConfig)

    # --- (de)serialisation -------------------------------------------------------------------
    def to_dict(self) -> dict[str, dict[str, Any]]:
        out: dict[str, dict[str, Any]] = {}
        for f in fields(self):
            section = getattr(self, f.name)
            out[f.name] = {
                sf.name: (v.value if isinstance(v := getattr(section, sf.name), enum.Enum) else v)
                for sf in fields(section)
            }
        return out

    def to_toml(self) -> str:
        return tomli_w.dumps(self.to_dict())

    def hash(self) -> str:
        """Short, stable hash of the resolved config (12 hex digits of SHA-256 of its TOML)."""
        return hashlib.sha256(self.to_toml().encode()).hexdigest()[:12]

    def write(self, path: Path) -> None:
        Path(path).write_text(self.to_toml())

    def changed(self) -> dict[str, dict[str, Any]]:
        """The values that differ from the defaults, as ``{section: {key: value}}`` (what a
        config file would have to say to make this config)."""
        default = Config().to_dict()
        return {sec: diff for sec, values in self.to_dict().items()
                if (diff := {k: v for k, v in values.items() if default[sec][k] != v})}

    def merged(self, *layers: dict[str, dict[str, Any]]) -> Config:
        """A new config with each ``{section: {key: value}}`` layer applied in turn (a later one
        wins); unknown keys are rejected, and each section is validated once, as a whole,
        after every layer is in (so that the order of two related values does not matter)."""
        sections = {f.name: f for f in fields(self)}
        changes: dict[str, dict[str, Any]] = {}
        for overrides in layers:
            for sec_name, values in overrides.items():
                if sec_name not in sections:
                    raise ConfigError(f"config: unknown section {sec_name!r} "
                                      f"(known: {', '.join(sections)})")
                if not isinstance(values, dict):
                    raise ConfigError(f"config {sec_name}: must be a table of keys")
                section = getattr(self, sec_name)
                known = {sf.name: sf for sf in fields(section)}
                for key, value in values.items():
                    if key not in known:
                        raise ConfigError(f"config: unknown key {sec_name}.{key} "
                                          f"(known: {', '.join(known)})")
                    changes.setdefault(sec_name, {})[key] = _coerce(
                        f"{sec_name}.{key}", getattr(section, key), value)
        return replace(self, **{name: replace(getattr(self, name), **kwargs)
                                for name, kwargs in changes.items()})


def _coerce(key: str, default: Any, value: Any) -> Any:
    """Bring a TOML/command-line value to the type of the default, or raise naming the key."""
    if isinstance(default, enum.Enum):
        try:
            return type(default)(value)
        except ValueError:
            allowed = ", ".join(repr(m.value) for m in type(default))
            raise ConfigError(f"config {key}: {value!r} is not one of {allowed}") from None
    if isinstance(default, bool):
        if isinstance(value, bool):
            return value
        raise ConfigError(f"config {key}: must be true or false, got {value!r}")
    if isinstance(default, int):
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise ConfigError(f"config {key}: must be an integer, got {value!r}")
    if isinstance(default, float):
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        raise ConfigError(f"config {key}: must be a number, got {value!r}")
    if isinstance(default, str):
        if isinstance(value, str):
            return value
        raise ConfigError(f"config {key}: must be a string, got {value!r}")
    return value  # pragma: no cover


def parse_set(item: str) -> tuple[str, str, Any]:
    """Parse one ``section.key=value``; the value is read as TOML (bare words become strings)."""
    if "=" not in item:
        raise ConfigError(f"--set {item!r}: expected section.key=value")
    lhs, raw = item.split("=", 1)
    parts = lhs.strip().split(".")
    if len(parts) != 2 or not all(parts):
        raise ConfigError(f"--set {item!r}: expected section.key=value")
    raw = raw.strip()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return parts[0], parts[1], value


def load_config(path: str | Path | None = None, sets: list[str] | tuple[str, ...] = (),
                base: Config | None = None) -> Config:
    """Defaults (or ``base``), then the TOML file (if any), then each ``--set`` in order; the
    result is validated as a whole (see :meth:`Config.merged`)."""
    cfg = base if base is not None else Config()
    layers: list[dict[str, Any]] = []
    if path is not None:
        p = Path(path)
        if not p.is_file():
            raise ConfigError(f"config file not found: {p}")
        try:
            layers.append(tomllib.loads(p.read_text()))
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise ConfigError(f"config file {p} is not valid TOML: {exc}") from None
    for item in sets:
        sec, key, value = parse_set(item)
        layers.append({sec: {key: value}})
    return cfg.merged(*layers)


def resolve_config(config: Config | str | Path | None = None, sets: Sequence[str] = ()
                   ) -> Config:
    """A resolved config from a script's arguments: ``config`` (a :class:`Config`, a TOML
    file's path, or None for the defaults), then each ``section.key=value`` of ``sets`` (as
    ``--set``)."""
    if isinstance(config, Config):
        return load_config(None, tuple(sets), base=config) if sets else config
    if config is not None and not isinstance(config, (str, Path)):
        raise ConfigError(f"config: expected a Config, a TOML file's path or None, got "
                          f"{type(config).__name__}")
    if isinstance(sets, str):
        raise ConfigError(f"config sets: expected a list of section.key=value, got {sets!r}")
    return load_config(config, tuple(sets))


def config_from_dict(data: dict[str, dict[str, Any]]) -> Config:
    """Rebuild a config from :meth:`Config.to_dict` output (e.g. a scenario or results file)."""
    return Config().merged(data)


__all__ = [
    "Config", "SimConfig", "EgoConfig", "TrafficConfig", "SensorConfig", "WorldConfig",
    "DesiredConfig", "BireachConfig", "BireachPlusConfig", "LeadingEdgeConfig",
    "OccludedParticlesConfig", "NaiveConfig", "OracleConfig", "Occluders", "Risk", "Clusterer",
    "ObservedRule", "TrafficModel", "load_config", "parse_set", "config_from_dict",
    "resolve_config",
]
