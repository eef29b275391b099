"""One episode: scenario -> SUMO -> (sense, plan, command) every step -> one result row.

The loop owns the controller: it turns the planner's acceleration into a speed command
v + a·dt, detects ego collisions by footprint overlap, and ends on goal, collision or timeout.
It also keeps the planner apart from the tool: what a planner prints goes into the trace (and a
failed run's error), never into the tool's output, and a planner's ``sys.exit`` ends its run as
an error row, not the tool.
"""

from __future__ import annotations

import io
import math
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ...config import Config, TrafficModel
from ...errors import BireachError
from ...geometry.footprint import corners_of_poses, overlap_matrix, quad_distances
from ...geometry.visibility import Visibility, compute_visibility
from ...network import RoadMap
from ...planners.base import Command, EgoObs, Observation, TrueVehicle, VehicleObs
from ...planners.registry import planner_class, planner_source
from ...planners.shared.st_search import Plan, plan_from
from ...records import RESULT_COLUMNS
from ...scenario import Scenario, validate_scenario
from ...sim.session import SumoSession, VehicleState, WorldSnapshot
from .rows import base_row, error_row

ABRUPT_BRAKE_MPS2 = 3.0
PLANNER_OUTPUT_NOTE_CHARS = 200  # a failed run's error ends with this much of the planner's output


@dataclass
class StepRecord:
    """What happened at one step, for traces and plots."""

    t_s: float
    snapshot: WorldSnapshot
    ego: EgoObs
    visibility: Visibility
    observed_ids: tuple[str, ...]
    command: Command
    command_speed_mps: float
    planner_ms: float
    # what the planner wrote (stdout and stderr) during this step's call; the first step's
    # also holds what it wrote in its __init__
    planner_output: str = ""


@dataclass
class EpisodeResult:
    """The result row plus, on request, every step."""

    row: dict[str, Any]
    steps: list[StepRecord] = field(default_factory=list)

    def trace_rows(self) -> list[dict[str, Any]]:
        out = []
        for r in self.steps:
            all_ids = [o.vehicle_id for o in r.snapshot.others]
            out.append({
                "t_s": round(r.t_s, 3), "ego_s_m": r.ego.s_m, "ego_x_m": r.ego.x_m,
                "ego_y_m": r.ego.y_m, "speed_mps": r.ego.speed_mps, "accel_mps2": r.ego.accel_mps2,
                "command_accel_mps2": r.command.accel_mps2,
                "command_speed_mps": r.command_speed_mps, "risk": r.command.risk,
                "observed": " ".join(r.observed_ids),
                "hidden": " ".join(i for i in all_ids if i not in r.observed_ids),
                "planner_output": " ".join(r.planner_output.splitlines()),
                "planner_ms": r.planner_ms,
            })
        return out


def _ego_obs(st: VehicleState, s_m: float, accel: float) -> EgoObs:
    return EgoObs(s_m=s_m, speed_mps=st.speed_mps, accel_mps2=accel, x_m=st.x_m, y_m=st.y_m,
                  heading_rad=st.heading_rad, length_m=st.length_m, width_m=st.width_m)


def _footprints(ego: VehicleState, others: tuple[VehicleState, ...]
                ) -> tuple[np.ndarray, np.ndarray]:
    """The ego's footprint (4, 2) and the others' (M, 4, 2), in one go."""
    every = (ego, *others)
    corners = corners_of_poses([v.x_m for v in every], [v.y_m for v in every],
                               [v.heading_rad for v in every], [v.length_m for v in every],
                               [v.width_m for v in every])
    return corners[0], corners[1:]


def _half_diag(st: VehicleState) -> float:
    return 0.5 * math.hypot(st.length_m, st.width_m)


def _contact(ego: VehicleState, ego_c: np.ndarray, others, oth_c: np.ndarray,
             min_dist: float) -> tuple[int | None, float]:
    """(index of an other whose footprint overlaps the ego's, or None; updated min distance).

    Exact footprint distances (:func:`~sumo_bireach.geometry.footprint.quad_distances`,
    shapely's) are computed only for vehicles whose bounding circles could overlap or come
    closer than the minimum distance so far, and the overlap test runs only where the circles
    overlap; the rest cannot change either answer.
    """
    ex, ey, e_half = ego.x_m, ego.y_m, _half_diag(ego)
    near: list[int] = []
    touching: list[int] = []
    for k, o in enumerate(others):
        gap = math.hypot(o.x_m - ex, o.y_m - ey) - (_half_diag(o) + e_half)
        if gap < min_dist:
            near.append(k)
            if gap < 0.0:
                touching.append(k)
    if not near:
        return None, min_dist
    min_dist = min(min_dist, float(quad_distances(ego_c, oth_c[near]).min()))
    if touching:
        hits = overlap_matrix(ego_c, oth_c[touching])[0]
        if hits.any():
            return touching[int(np.argmax(hits))], min_dist
    return None, min_dist


def _s_on(mv, st: VehicleState) -> float:
    """Centre arc length of a vehicle on a movement: from its lane on the path, else projected."""
    front = mv.s_of(st.lane_id, st.lane_pos_m)
    if front is not None:
        return front - 0.5 * st.length_m
    s, _ = mv.path.project(np.array([st.x_m, st.y_m]))
    return float(s)


def scenario_truth(scenario: Scenario, config: Config, snap: WorldSnapshot | None = None,
                   others_mv: dict | None = None) -> tuple[TrueVehicle, ...]:
    """Every other vehicle of the scenario with its known future (for ``uses_oracle`` planners
    and the feasibility search); ``s_m`` from the snapshot when one is given."""
    now = {o.vehicle_id: o for o in snap.others} if snap is not None else {}
    out = []
    for o in scenario.others:
        st = now.get(o.vehicle_id)
        s_now = _s_on(others_mv[o.vehicle_id], st) if st is not None and others_mv else None
        out.append(TrueVehicle(o.vehicle_id, o.movement_id, s_now, o.speed_mps,
                               config.traffic.length_m, config.traffic.width_m, o.depart_s,
                               o.depart_front_s_m))
    return tuple(out)


def applies(config: Config) -> bool:
    """Whether the others' futures are known, so that feasibility is defined: only when they
    keep their constant speeds (``traffic.model = "constant"``); when SUMO drives them they
    react to the ego, and no search before the run can know what they will do."""
    return config.traffic.model is TrafficModel.CONSTANT


def scenario_plan(rm: RoadMap, sc: Scenario, config: Config) -> Plan:
    """The oracle's plan for the whole scenario from its start (t = 0): the feasibility search
    (:mod:`~sumo_bireach.runner.episode.feasibility`)."""
    route = rm.movements[sc.ego.movement_id]
    return plan_from(config, rm, route, scenario_truth(sc, config), sc.ego.start_front_s_m,
                     sc.ego.speed_mps, 0.0, sc.ego.goal_front_s_m, config.ego.length_m,
                     config.ego.width_m)


class PlannerExit(BireachError):
    """A planner called ``sys.exit`` (raised ``SystemExit``): its run fails, the tool goes on."""


class _PlannerIO:
    """The planner's side of the process: what it writes to stdout and stderr during its calls
    goes into a buffer (the tool's output stays the tool's), and its ``SystemExit`` becomes a
    :class:`PlannerExit`. ``KeyboardInterrupt`` passes: Ctrl-C still stops the tool."""

    def __init__(self) -> None:
        self._buf = io.StringIO()
        self._tail = ""  # the last PLANNER_OUTPUT_NOTE_CHARS characters written so far

    def call(self, what: str, fn: Callable[..., Any], *args: Any) -> Any:
        """``fn(*args)`` with the planner's output captured; ``what`` names the call."""
        out, err = sys.stdout, sys.stderr
        sys.stdout = sys.stderr = self._buf
        try:
            return fn(*args)
        except SystemExit as exc:
            raise PlannerExit(f"the planner called sys.exit({exc.code!r}) in {what}") from None
        finally:
            sys.stdout, sys.stderr = out, err

    def take(self) -> str:
        """What the planner wrote since the last take."""
        text = self._buf.getvalue()
        if text:
            self._buf.seek(0)
            self._buf.truncate()
            self._tail = (self._tail + text)[-PLANNER_OUTPUT_NOTE_CHARS:]
        return text

    def note(self) -> str:
        """The end of the planner's output for a failed run's error ('' if it wrote nothing)."""
        self.take()
        tail = " ".join(self._tail.split())
        return f"; the planner wrote: {tail}" if tail else ""


def run_episode(rm: RoadMap, scenario: Scenario, planner_name: str, config: Config,
                record: bool = False,
                planner_factory: Callable[..., Any] | None = None,
                feasible: str = "", sumo_extra_args: tuple[str, ...] = (),
                scenario_plan: Plan | None = None) -> EpisodeResult:
    """Simulate one scenario with one planner. Never raises for a failing run: the row says
    ``error`` and keeps the message (the traceback's last line). ``feasible`` is the scenario's
    verdict (see :mod:`~sumo_bireach.runner.episode.feasibility`), copied into the row, and
    ``scenario_plan`` the search it came from, if the caller has it (a planner that sees the
    truth reads it as ``Observation.scenario_plan``; without it, it is searched when read);
    ``sumo_extra_args`` go to SUMO's command line (e.g. an FCD output for an export).
    What the planner prints is kept in the steps (``record``) and a failed run's error."""
    wall0 = time.perf_counter()
    pio = _PlannerIO()
    try:
        validate_scenario(scenario, rm, config)
        cls = planner_factory or planner_class(planner_name)
        result = _run(rm, scenario, planner_name, cls, config, record, wall0, sumo_extra_args,
                      pio, scenario_plan)
    except Exception as exc:  # one failing run must never kill a sweep
        msg = str(exc) if isinstance(exc, BireachError) else \
            f"{type(exc).__name__}: {exc} [{traceback.extract_tb(exc.__traceback__)[-1].name}]"
        row = error_row(msg + pio.note(), base_row(scenario, planner_name, rm, config))
        row["wall_time_s"] = round(time.perf_counter() - wall0, 4)
        result = EpisodeResult(row)
    result.row["feasible"] = feasible
    if not result.row.get("planner_source"):
        result.row["planner_source"] = planner_source(planner_factory, planner_name)
    return result


def _run(rm: RoadMap, scenario: Scenario, planner_name: str, cls, config: Config, record: bool,
         wall0: float, sumo_extra_args: tuple[str, ...], pio: _PlannerIO,
         scenario_plan: Plan | None) -> EpisodeResult:
    """The episode itself, an :class:`EpisodeStepper` driven by the planner (called through
    ``pio``); then the row's metrics. Raises what SUMO or the planner raise."""
    stepper = EpisodeStepper(rm, scenario, config, uses_oracle=getattr(cls, "uses_oracle", False),
                             record=record, sumo_extra_args=sumo_extra_args,
                             scenario_plan=scenario_plan)
    planner = pio.call("__init__", cls, config, rm, stepper.route, scenario.component_rng(0))
    with stepper:
        obs = stepper.start()
        while obs is not None:
            cmd = pio.call("plan", planner.plan, obs)
            printed = pio.take()
            obs = stepper.act(cmd, planner.timings_ms[-1] if record else 0.0, printed)
    row = stepper.row(base_row(scenario, planner_name, rm, config), planner.timings_ms)
    row["wall_time_s"] = round(time.perf_counter() - wall0, 4)
    return EpisodeResult(row, stepper.steps)


class EpisodeStepper:
    """One episode, one controller step at a time: :meth:`start` runs SUMO until the ego is in
    and gives the first :class:`Observation`; :meth:`act` turns a :class:`Command` into the
    speed command, steps SUMO and gives the next Observation, or None once the episode has ended
    (goal, collision or timeout: :attr:`end`); :meth:`row` is then the result row.

    :func:`run_episode` drives it with a planner, the Gymnasium environment
    (:mod:`sumo_bireach.env`) with an agent's actions: both are this code. SUMO runs from
    :meth:`start` until the episode ends or :meth:`close` (a context manager closes it too);
    libsumo holds one simulation per process, so one stepper runs at a time.
    """

    def __init__(self, rm: RoadMap, scenario: Scenario, config: Config, *,
                 uses_oracle: bool = False, record: bool = False,
                 sumo_extra_args: tuple[str, ...] = (),
                 scenario_plan: Plan | None = None) -> None:
        self.rm, self.scenario, self.config = rm, scenario, config
        self.route = rm.movements[scenario.ego.movement_id]
        self.record = record
        self.sumo_extra_args = tuple(sumo_extra_args)
        self._loop = _Loop(rm, scenario, self.route, config, uses_oracle, scenario_plan)
        self._session: SumoSession | None = None
        self.snapshot: WorldSnapshot | None = None  # the world at the current step
        self.observation: Observation | None = None  # what the controller senses now
        self.end: EpisodeEnd | None = None  # how the episode ended (None: it goes on)
        self.speed_command_mps: float | None = None  # the last step's speed command
        self._ego: _Ego | None = None

    def __enter__(self) -> EpisodeStepper:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def steps(self) -> list[StepRecord]:
        """Every step so far, when recording (else empty)."""
        return self._loop.steps

    @property
    def running(self) -> bool:
        """Whether SUMO runs for this stepper (from :meth:`start` until the end or close)."""
        return self._session is not None

    def start(self) -> Observation | None:
        """Start SUMO, step until the ego is in, and give the first observation (None: the
        episode ended at its first step)."""
        if self._session is not None or self.end is not None:
            raise BireachError("the episode has already started")
        self._session = SumoSession(self.scenario, self.rm, self.config, self.sumo_extra_args)
        self._session.start()
        return self._advance(_insert_ego(self._session))

    def act(self, cmd: Command, planner_ms: float = 0.0, printed: str = "") -> Observation | None:
        """Apply ``cmd`` for one step (the controller's speed command v + a·dt); the next
        observation, or None when the episode has ended. ``planner_ms`` and ``printed`` (what
        the planner wrote) go into the step's record."""
        if self.observation is None or self._session is None:
            raise BireachError("no step to act on: the episode has "
                               + ("ended" if self.end is not None else "not started"))
        obs, ego = self.observation, self._ego
        v_cmd = _speed_command(ego.state, cmd, self.config)
        self._session.set_ego_speed(v_cmd)
        self.speed_command_mps = v_cmd
        if self.record:
            self._loop.steps.append(StepRecord(obs.t_s, self.snapshot, obs.ego, obs.visibility,
                                               tuple(o.vehicle_id for o in obs.observed), cmd,
                                               v_cmd, planner_ms, printed))
        return self._advance(self._session.step())

    def _advance(self, snap: WorldSnapshot) -> Observation | None:
        """Measure the ego in ``snap``, check the end, and sense unless it ended."""
        self.snapshot = snap
        self._ego = ego = self._loop.measure(snap)
        self.end = self._loop.end(snap, ego)
        if self.end is not None:
            self.observation = None
            self.close()
            return None
        self.observation = self._loop.sense(snap, ego)
        return self.observation

    def final_observation(self) -> Observation | None:
        """What the sensor would see in the last snapshot, once the episode has ended (None
        when SUMO removed the ego at the goal); it changes nothing of the row."""
        if self.end is None or self._ego is None:
            return None
        return self._loop.sense(self.snapshot, self._ego, remember=False)

    def row(self, columns: dict[str, Any], timings_ms: list[float]) -> dict[str, Any]:
        """The result row of the ended episode (see :func:`_result_row`); ``timings_ms`` holds
        one entry per planning step."""
        if self.end is None:
            raise BireachError("the episode has not ended")
        return _result_row(columns, self._loop, self.end, timings_ms, self.config.sim.step_s)

    def close(self) -> None:
        """Stop SUMO (again: nothing)."""
        if self._session is not None:
            sess, self._session = self._session, None
            sess.close()


def _insert_ego(sess: SumoSession) -> WorldSnapshot:
    """Step until SUMO has inserted the ego (it departs at t = 0 of the scenario)."""
    snap = sess.step()
    while snap.ego is None:
        snap = sess.step()
        if snap.t_s > 1.0:
            raise BireachError("the ego vehicle was not inserted by SUMO")
    return snap


@dataclass(frozen=True)
class _Ego:
    """The ego at one step, as the loop measures it."""

    state: VehicleState
    s_m: float  # its centre's arc length along its route
    accel_mps2: float  # from its last two speeds (0 at the first step)
    corners: np.ndarray  # its footprint
    others_corners: np.ndarray  # every other vehicle's footprint, in the snapshot's order


@dataclass(frozen=True)
class EpisodeEnd:
    """How and when the episode ended."""

    outcome: str  # goal, collision or timeout
    t_s: float
    collision_other: str = ""  # the vehicle the ego collided with


class _Loop:
    """What the loop keeps between steps: the ego's speeds so far, the vehicles it has observed,
    its closest approach to another, and (on request) every step."""

    def __init__(self, rm: RoadMap, scenario: Scenario, route, config: Config,
                 uses_oracle: bool, scenario_plan: Plan | None = None) -> None:
        self.rm, self.scenario, self.route, self.config = rm, scenario, route, config
        self.others_mv = {o.vehicle_id: rm.movements[o.movement_id] for o in scenario.others}
        self.uses_oracle = uses_oracle
        self._plan, self._plan_known = scenario_plan, scenario_plan is not None
        self.speeds: list[float] = []
        self.observed_ever: set[str] = set()
        self.min_dist = math.inf
        self.steps: list[StepRecord] = []
        self._prev_speed: float | None = None

    def scenario_plan(self) -> Plan | None:
        """The scenario's plan from its start (:func:`scenario_plan`): as given, or searched
        the first time it is asked for; None under reacting traffic."""
        if not self._plan_known:
            self._plan = (scenario_plan(self.rm, self.scenario, self.config)
                          if applies(self.config) else None)
            self._plan_known = True
        return self._plan

    def measure(self, snap: WorldSnapshot) -> _Ego | None:
        """The ego in this snapshot; None once SUMO removed it at the end of its route (past
        the goal)."""
        st = snap.ego
        if st is None:
            return None
        s_e = _s_on(self.route, st)
        dt = self.config.sim.step_s
        accel = 0.0 if self._prev_speed is None else (st.speed_mps - self._prev_speed) / dt
        self._prev_speed = st.speed_mps
        self.speeds.append(st.speed_mps)
        ego_c, others_c = _footprints(st, snap.others)
        return _Ego(st, s_e, accel, ego_c, others_c)

    def end(self, snap: WorldSnapshot, ego: _Ego | None) -> EpisodeEnd | None:
        """Goal, collision or timeout at this step; None: the episode goes on. Updates the
        closest approach."""
        t = snap.t_s
        if ego is None:
            return EpisodeEnd("goal", t)
        if len(snap.others):
            hit, self.min_dist = _contact(ego.state, ego.corners, snap.others,
                                          ego.others_corners, self.min_dist)
            if hit is not None:
                return EpisodeEnd("collision", t, snap.others[hit].vehicle_id)
        if ego.s_m + 0.5 * ego.state.length_m >= self.scenario.ego.goal_front_s_m - 1e-9:
            return EpisodeEnd("goal", t)
        if t >= self.config.sim.timeout_s - 1e-9:
            return EpisodeEnd("timeout", t)
        return None

    def sense(self, snap: WorldSnapshot, ego: _Ego, remember: bool = True) -> Observation:
        """What the planner receives at this step: what the ego's sensor sees (SPEC §4), and the
        truth for planners that use the oracle. ``remember``: count the observed vehicles as
        seen (``collision_other_observed``)."""
        st, config = ego.state, self.config
        vis = compute_visibility((st.x_m, st.y_m), self.rm.occluder_segments,
                                 ego.others_corners, config.sensor.range_m, config.sensor.n_bins)
        observed = tuple(VehicleObs(o.vehicle_id, o.x_m, o.y_m, o.heading_rad, o.speed_mps,
                                    o.lane_id, o.lane_pos_m, o.length_m, o.width_m)
                         for o, seen in zip(snap.others, vis.observed, strict=True) if seen)
        if remember:
            self.observed_ever.update(o.vehicle_id for o in observed)
        truth = (scenario_truth(self.scenario, config, snap, self.others_mv)
                 if self.uses_oracle else None)
        return Observation(t_s=snap.t_s, step_s=config.sim.step_s,
                           ego=_ego_obs(st, ego.s_m, ego.accel_mps2), route=self.route,
                           roadmap=self.rm, visibility=vis, observed=observed, truth=truth,
                           goal_front_s_m=self.scenario.ego.goal_front_s_m,
                           plan_source=self.scenario_plan if self.uses_oracle else None)


def _speed_command(ego: VehicleState, cmd: Command, config: Config) -> float:
    """The controller: the planner's acceleration as the next speed, v + a·dt, in [0, v_max]."""
    return min(max(ego.speed_mps + cmd.accel_mps2 * config.sim.step_s, 0.0),
               config.ego.speed_max_mps)


def _result_row(columns: dict[str, Any], loop: _Loop, end: EpisodeEnd, timings_ms: list[float],
                dt: float) -> dict[str, Any]:
    """The row of a finished episode: ``columns`` (:func:`~.rows.base_row`), its outcome and
    the metrics of SPEC §8 from the ego's speeds (one per step, ``dt`` s apart)."""
    sp = np.array(loop.speeds)
    acc = np.diff(sp) / dt if len(sp) > 1 else np.zeros(0)
    jerk = np.diff(acc) / dt if len(acc) > 1 else np.zeros(0)
    braking = acc < -ABRUPT_BRAKE_MPS2 - 1e-9
    onsets = int(np.sum(braking[1:] & ~braking[:-1]) + (braking[0] if len(braking) else 0))
    tm = np.array(timings_ms) if timings_ms else np.zeros(1)
    other = end.collision_other
    row = {c: "" for c in RESULT_COLUMNS}
    row.update(columns)
    row.update(
        outcome=end.outcome,
        time_to_goal_s=_r(end.t_s) if end.outcome == "goal" else "",
        sim_time_s=_r(end.t_s),
        terminal_speed_mps=_r(sp[-1]) if len(sp) else "",
        max_decel_mps2=_r(max(0.0, -float(acc.min())) if len(acc) else 0.0),
        abrupt_brakes=onsets,
        max_jerk_mps3=_r(float(np.abs(jerk).max()) if len(jerk) else 0.0),
        min_distance_m=_r(loop.min_dist) if math.isfinite(loop.min_dist) else "",
        collision_other=other,
        collision_other_observed=(str(other in loop.observed_ever).lower() if other else ""),
        collision_time_s=_r(end.t_s) if end.outcome == "collision" else "",
        steps=len(timings_ms),  # planning steps = trace rows
        planner_mean_ms=round(float(tm.mean()), 4),
        planner_p95_ms=round(float(np.percentile(tm, 95)), 4),
    )
    return row


def _r(x: float) -> float:
    return round(float(x), 6)
