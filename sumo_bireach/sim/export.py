"""Write one run as plain SUMO files for ``sumo`` / ``sumo-gui``: the network, the buildings, and
every vehicle's trajectory as it was driven, replayed by SUMO's fcd-replay device.

The run writes its own floating-car data (:func:`fcd_args`, to pass to the episode); the export
adds a ``.sumocfg`` that replays it with ``--device.fcd-replay.files``: the other vehicles at
their scenario speeds on their routes, the ego along the planner's trajectory. SUMO inserts each
replayed vehicle at its first recorded position; from the next step on every position and speed
is the run's.

The device gives a vehicle the next recorded point at every step, counted from its insertion, so
a vehicle inserted one step late stays one step behind for the whole replay. SUMO's default
insertion checks delay a vehicle that starts close behind (or, since the others do not interact,
on top of) another on its lane; the run inserts without them (``insertionChecks="none"``), and
so does the replay (``insertion-checks``).
"""

from __future__ import annotations

import shutil
from pathlib import Path

from ..config import Config
from ..network import RoadMap
from ..scenario import Scenario

FCD_FILE = "trajectories.fcd.xml"
SUMOCFG = "scenario.sumocfg"
POLY_FILE = "buildings.add.xml"


def fcd_args(path: Path) -> tuple[str, ...]:
    """SUMO options that record every vehicle's trajectory to ``path`` at full precision."""
    return ("--fcd-output", str(path), "--fcd-output.attributes",
            "x,y,angle,type,speed,lane,pos", "--precision", "6")


def _additional_xml(rm: RoadMap, config: Config) -> str:
    """The buildings (outlines filled, holes drawn as unfilled rings) and the two vehicle types
    of the replay (the run's sizes)."""
    lines = ['<?xml version="1.0" encoding="UTF-8"?>', "<additional>"]
    for vt, length, width, colour in (
            ("ego_type", config.ego.length_m, config.ego.width_m, "0,90,200"),
            ("other_type", config.traffic.length_m, config.traffic.width_m, "200,40,40")):
        lines.append(f'  <vType id="{vt}" length="{length:.3f}" width="{width:.3f}" minGap="0" '
                     f'color="{colour}" vClass="passenger"/>')
    k = 0
    for g in getattr(rm.occluders, "geoms", [rm.occluders]):
        if g.is_empty or g.geom_type != "Polygon":
            continue
        # sumo-gui draws simple polygons: the outline filled, each hole an unfilled ring
        for i, ring in enumerate([g.exterior, *g.interiors]):
            shape = " ".join(f"{x:.2f},{y:.2f}" for x, y in ring.coords)
            lines.append(f'  <poly id="building_{k}" type="building" color="160,160,160" '
                         f'fill="{"1" if i == 0 else "0"}" layer="-1" shape="{shape}"/>')
            k += 1
    lines.append("</additional>")
    return "\n".join(lines) + "\n"


def export_sumo(scenario: Scenario, rm: RoadMap, config: Config, out_dir: Path,
                end_s: float) -> Path:
    """Write ``scenario.sumocfg`` and its files into ``out_dir`` (which already holds the run's
    :data:`FCD_FILE`); returns the .sumocfg path. ``end_s``: the run's last time (s)."""
    out = Path(out_dir)
    if not (out / FCD_FILE).is_file():
        raise FileNotFoundError(f"{out / FCD_FILE}: the run's trajectories are missing")
    shutil.copyfile(rm.folder / "net.net.xml.gz", out / "net.net.xml.gz")
    (out / POLY_FILE).write_text(_additional_xml(rm, config))
    cfg = out / SUMOCFG
    cfg.write_text(
        '<?xml version="1.0" encoding="UTF-8"?>\n<configuration>\n'
        '  <input>\n    <net-file value="net.net.xml.gz"/>\n'
        f'    <additional-files value="{POLY_FILE}"/>\n  </input>\n'
        f'  <time>\n    <begin value="0"/>\n    <end value="{end_s + config.sim.step_s:g}"/>\n'
        f'    <step-length value="{config.sim.step_s:g}"/>\n  </time>\n'
        f'  <random_number>\n    <seed value="{scenario.sumo_seed}"/>\n  </random_number>\n'
        '  <processing>\n    <step-method.ballistic value="true"/>\n'
        '    <collision.action value="none"/>\n    <time-to-teleport value="-1"/>\n'
        '    <insertion-checks value="none"/>\n'
        '  </processing>\n'
        '  <fcd_replay_device>\n'
        f'    <device.fcd-replay.files value="{FCD_FILE}"/>\n'
        '  </fcd_replay_device>\n</configuration>\n')
    return cfg
