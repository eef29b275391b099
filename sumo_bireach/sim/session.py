"""One SUMO simulation through libsumo: load the network, spawn ego and others, step, read states.

SUMO's conventions end here: SUMO headings are degrees clockwise from north and ``getPosition``
is the front bumper's centre; a :class:`VehicleState` has radians CCW from +x and the footprint
centre. libsumo runs one simulation per process, so parallel work means processes.
"""

from __future__ import annotations

import math
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

from ..config import VEHICLE_SPEED_MAX_MPS, Config, TrafficModel
from ..errors import SumoError
from ..network import RoadMap
from ..scenario import Scenario
from ..sumo_tools import tool_path

EGO_ID = "ego"
SPEED_FACTOR = 100.0
# The others' driver under traffic.model = "sumo": SUMO's defaults for a passenger car.
SUMO_DRIVER = ('minGap="2.5" accel="2.6" decel="4.5" emergencyDecel="9" tau="1" '
               'carFollowModel="Krauss"')


@dataclass(frozen=True)
class VehicleState:
    """A vehicle as read from SUMO, in the project's conventions (centre, radians CCW from +x)."""

    vehicle_id: str
    x_m: float
    y_m: float
    heading_rad: float
    speed_mps: float
    lane_id: str
    lane_pos_m: float  # SUMO lane position of the FRONT bumper
    length_m: float
    width_m: float


@dataclass(frozen=True)
class WorldSnapshot:
    """All vehicles at scenario time ``t_s`` (0 when the ego appears)."""

    t_s: float
    ego: VehicleState | None
    others: tuple[VehicleState, ...]


def routes_xml(scenario: Scenario, rm: RoadMap, config: Config) -> str:
    """The SUMO routes file for a scenario: one vType per role, one route per vehicle."""
    ego, tr = config.ego, config.traffic
    lines = ['<?xml version="1.0" encoding="UTF-8"?>', "<routes>"]
    # The speedFactor lets constant speeds above a lane's limit stand at departure (SUMO refuses
    # a departSpeed beyond limit x speedFactor; a living street is 2.78 m/s); speed mode 0 then
    # keeps every speed exactly, whatever the limits.
    reacting = tr.model is TrafficModel.SUMO
    for vt, length, width in (("ego_type", ego.length_m, ego.width_m),
                              ("other_type", tr.length_m, tr.width_m)):
        # reacting others: SUMO's Krauss model with its default car parameters, deterministic
        dyn = (SUMO_DRIVER if reacting and vt == "other_type" else
               'minGap="0" accel="20" decel="20" emergencyDecel="50"')
        lines.append(f'  <vType id="{vt}" length="{length:.3f}" width="{width:.3f}" {dyn} '
                     f'sigma="0" speedFactor="{SPEED_FACTOR:g}" speedDev="0" '
                     f'maxSpeed="{VEHICLE_SPEED_MAX_MPS:g}" '
                     'vClass="passenger"/>')
    entries = [(EGO_ID, "ego_type", scenario.ego.movement_id, 0.0, scenario.ego.start_front_s_m,
                scenario.ego.speed_mps)]
    entries += [(o.vehicle_id, "other_type", o.movement_id, o.depart_s, o.depart_front_s_m,
                 o.speed_mps) for o in scenario.others]
    entries.sort(key=lambda e: (e[3], e[0] != EGO_ID, e[0]))  # SUMO wants departures sorted
    for vid, vtype, mid, depart, front_s, speed in entries:
        m = rm.movements[mid]
        lane_id, pos = m.lane_position(front_s)
        lane = rm.lanes[lane_id]
        if lane.internal:
            raise SumoError(f"vehicle {vid}: cannot depart inside the junction (lane {lane_id})")
        first = m.edges.index(lane.edge_id)
        edges = " ".join(m.edges[first:])
        lines.append(f'  <route id="r_{vid}" edges="{edges}"/>')
        lines.append(f'  <vehicle id={quoteattr(vid)} type="{vtype}" route="r_{vid}" '
                     f'depart="{depart:.2f}" departLane="{lane_id.rsplit("_", 1)[1]}" '
                     f'departPos="{pos:.6f}" departSpeed="{speed:.6f}" insertionChecks="none"/>')
    lines.append("</routes>")
    return "\n".join(lines) + "\n"


def sumo_args(net_file: Path, routes_file: Path, config: Config, seed: int) -> list[str]:
    """The SUMO command line; collisions between others are off (they do not interact)."""
    return [tool_path("sumo"), "-n", str(net_file), "-r", str(routes_file),
            "--step-length", f"{config.sim.step_s:g}", "--seed", str(int(seed)),
            "--step-method.ballistic", "true", "--collision.action", "none",
            "--collision.check-junctions", "false", "--time-to-teleport", "-1",
            "--no-step-log", "true", "--no-warnings", "true", "--duration-log.disable", "true"]


class SumoSession:
    """A running SUMO for one scenario. Use as a context manager; ``close()`` always runs."""

    _active = False  # libsumo holds one simulation per process

    def __init__(self, scenario: Scenario, rm: RoadMap, config: Config,
                 extra_args: tuple[str, ...] = ()) -> None:
        self.scenario, self.rm, self.config = scenario, rm, config
        self.extra_args = tuple(extra_args)
        self._speeds = {o.vehicle_id: o.speed_mps for o in scenario.others}
        self._tmp: str | None = None
        self._started = False
        self._t0: float | None = None
        self._ego_speed_cmd: float | None = None

    # --- lifecycle -----------------------------------------------------------------------------
    def __enter__(self) -> SumoSession:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def start(self) -> None:
        import libsumo

        if SumoSession._active:
            raise SumoError("a SUMO session is already running in this process")
        self._tmp = tempfile.mkdtemp(prefix="sumo-bireach-")
        routes = Path(self._tmp) / "routes.rou.xml"
        routes.write_text(routes_xml(self.scenario, self.rm, self.config))
        args = sumo_args(self.rm.folder / "net.net.xml.gz", routes, self.config,
                         self.scenario.sumo_seed) + list(self.extra_args)
        try:
            libsumo.start(args)
        except Exception as exc:
            self._cleanup()
            raise SumoError(f"SUMO did not start: {_msg(exc)}") from None
        SumoSession._active = True
        self._started = True

    def close(self) -> None:
        if self._started:
            import libsumo

            try:
                libsumo.close()
            except Exception:  # pragma: no cover - closing a dead SUMO
                pass
            self._started = False
            SumoSession._active = False
        self._cleanup()

    def _cleanup(self) -> None:
        if self._tmp:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None

    # --- stepping ------------------------------------------------------------------------------
    def step(self) -> WorldSnapshot:
        """Advance one step; others get their constant speed (or SUMO drives them, with
        ``traffic.model = "sumo"``), the ego its last command."""
        import libsumo

        try:
            if self._ego_speed_cmd is not None:
                libsumo.vehicle.setSpeed(EGO_ID, self._ego_speed_cmd)
            libsumo.simulationStep()
            reacting = self.config.traffic.model is TrafficModel.SUMO
            for vid in libsumo.simulation.getDepartedIDList():
                libsumo.vehicle.setLaneChangeMode(vid, 0)
                if vid == EGO_ID:
                    # speed mode 0: no safe-speed, no accel/decel limits, no right of way
                    libsumo.vehicle.setSpeedMode(vid, 0)
                    self._t0 = libsumo.simulation.getTime()
                    libsumo.vehicle.setSpeed(vid, self.scenario.ego.speed_mps)
                elif reacting:  # SUMO drives it, up to its sampled speed
                    libsumo.vehicle.setMaxSpeed(vid, self._speeds[vid])
                else:  # exactly its constant speed, whatever happens
                    libsumo.vehicle.setSpeedMode(vid, 0)
                    libsumo.vehicle.setSpeed(vid, self._speeds[vid])
            return self._snapshot()
        except SumoError:
            raise
        except Exception as exc:
            raise SumoError(f"SUMO failed at t={self._time():.1f}s: {_msg(exc)}") from None

    def set_ego_speed(self, speed_mps: float) -> None:
        """The ego's speed for the next step (speed mode 0: applied exactly)."""
        if not math.isfinite(speed_mps):
            raise SumoError(f"ego speed command is not finite: {speed_mps}")
        self._ego_speed_cmd = max(0.0, float(speed_mps))

    def _time(self) -> float:
        try:
            import libsumo

            return libsumo.simulation.getTime()
        except Exception:  # pragma: no cover
            return float("nan")

    def _snapshot(self) -> WorldSnapshot:
        import libsumo

        now = libsumo.simulation.getTime()
        t = now - self._t0 if self._t0 is not None else -1.0
        ego = None
        others = []
        for vid in libsumo.vehicle.getIDList():
            st = _state(libsumo, vid)
            if vid == EGO_ID:
                ego = st
            else:
                others.append(st)
        others.sort(key=lambda s: s.vehicle_id)
        return WorldSnapshot(t_s=round(t, 9), ego=ego, others=tuple(others))


def _state(libsumo, vid: str) -> VehicleState:
    x, y = libsumo.vehicle.getPosition(vid)
    ang = libsumo.vehicle.getAngle(vid)
    length = libsumo.vehicle.getLength(vid)
    hd = math.radians(90.0 - ang)
    hd = math.atan2(math.sin(hd), math.cos(hd))
    cx, cy = x - 0.5 * length * math.cos(hd), y - 0.5 * length * math.sin(hd)
    return VehicleState(vid, cx, cy, hd, libsumo.vehicle.getSpeed(vid),
                        libsumo.vehicle.getLaneID(vid), libsumo.vehicle.getLanePosition(vid),
                        length, libsumo.vehicle.getWidth(vid))


def _msg(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__
