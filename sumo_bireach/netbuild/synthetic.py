"""The synthetic intersection (SPEC §2): straight perpendicular roads, one 3.5 m lane each way.

Arms are 100 m long from the junction's border to the dead end. Built with netconvert from plain
XML; the output is byte-identical from run to run.
"""

from __future__ import annotations

import gzip
import json
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

from .. import __version__
from ..errors import InputError, SumoError
from ..outputs import check_output_dir
from ..sumo_tools import tool_path, tools_version

ARM_LENGTH_M = 100.0
LANE_WIDTH_M = 3.5
# Half-size of the junction netconvert builds for two 1-lane two-way roads crossing (measured once;
# the node distance is set so that each arm edge is exactly ARM_LENGTH_M long).
_JUNCTION_HALF_M = 5.0
_ARMS = {"N": (0.0, 1.0), "E": (1.0, 0.0), "S": (0.0, -1.0), "W": (-1.0, 0.0)}

# The comment SUMO writes after the XML declaration: date, command line, paths.
_HEADER_COMMENT = re.compile(rb"\A(<\?xml[^>]*\?>\s*)<!--.*?-->\s*", re.DOTALL)


def deterministic_xml(data: bytes) -> bytes:
    """SUMO's XML output without its header comment, so that rebuilt files are identical."""
    return _HEADER_COMMENT.sub(rb"\1", data, count=1)


def write_gzip(path: Path, data: bytes) -> None:
    """gzip without a file name or a time stamp, so that equal data gives equal bytes."""
    with (
        open(path, "wb") as raw,
        gzip.GzipFile(filename="", mode="wb", fileobj=raw, mtime=0, compresslevel=9) as gz,
    ):
        gz.write(data)


def _run(cmd: list[str], cwd: Path) -> None:
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    if proc.returncode != 0:
        msg = (proc.stderr or proc.stdout).strip().splitlines()
        raise SumoError(f"{Path(cmd[0]).name} failed: {msg[-1] if msg else proc.returncode}")


def _buildings_xml(buildings: list[list[tuple[float, float]]]) -> bytes:
    lines = ['<?xml version="1.0" encoding="UTF-8"?>', "<additional>"]
    for i, ring in enumerate(buildings):
        shape = " ".join(f"{x:.2f},{y:.2f}" for x, y in ring)
        lines.append(f'    <poly id="building_{i}" type="building" color="160,160,160" fill="1" '
                     f'layer="-1" shape="{shape}"/>')
    lines.append("</additional>")
    return ("\n".join(lines) + "\n").encode()


def build_synthetic(out_dir: Path, force: bool = False, name: str = "synthetic",
                    buildings: list[list[tuple[float, float]]] | None = None,
                    occluders: str = "buffer",
                    built_with: str = "sumo-bireach networks synthetic") -> Path:
    """Write ``net.net.xml.gz``, ``buildings.poly.xml.gz`` (empty unless ``buildings`` rings are
    given) and ``meta.json`` to out_dir."""
    out_dir = Path(out_dir)
    check_output_dir(out_dir, "-o")
    if out_dir.exists() and any(out_dir.iterdir()) and not force:
        raise InputError(f"output folder {out_dir} exists and is not empty (use --force)")
    d = ARM_LENGTH_M + _JUNCTION_HALF_M
    nodes = ["<nodes>", '  <node id="C" x="0.00" y="0.00" type="priority"/>']
    edges = ["<edges>"]
    for arm, (ux, uy) in _ARMS.items():
        nodes.append(f'  <node id="{arm}" x="{ux * d:.2f}" y="{uy * d:.2f}" type="dead_end"/>')
        for eid, frm, to in ((f"{arm}2C", arm, "C"), (f"C2{arm}", "C", arm)):
            edges.append(
                f'  <edge id="{eid}" from="{frm}" to="{to}" numLanes="1" '
                f'speed="13.89" width="{LANE_WIDTH_M:.2f}" priority="1"/>'
            )
    nodes.append("</nodes>")
    edges.append("</edges>")
    with tempfile.TemporaryDirectory(prefix="synthetic-") as tmp:
        tmp_path = Path(tmp)
        (tmp_path / "n.nod.xml").write_text("\n".join(nodes) + "\n")
        (tmp_path / "n.edg.xml").write_text("\n".join(edges) + "\n")
        _run(
            [
                tool_path("netconvert"),
                "-n",
                "n.nod.xml",
                "-e",
                "n.edg.xml",
                "-o",
                "net.net.xml",
                "--no-turnarounds",
                "true",
                "--offset.disable-normalization",
                "true",
                "--default.junctions.radius",
                "1.5",
                "--seed",
                "0",
            ],
            cwd=tmp_path,
        )
        stage = tmp_path / "out"
        stage.mkdir()
        write_gzip(
            stage / "net.net.xml.gz", deterministic_xml((tmp_path / "net.net.xml").read_bytes())
        )
        write_gzip(stage / "buildings.poly.xml.gz", _buildings_xml(buildings or []))
        meta = {
            "name": name,
            "junction_id": "C",
            "city": "synthetic",
            "source": None,
            "osm_node_id": None,
            "lat": None,
            "lon": None,
            "arm_count": 4,
            "arms": [
                {
                    "incoming_edge": f"{n}2C",
                    "outgoing_edge": f"C2{n}",
                    "length_m": ARM_LENGTH_M,
                    "bearing_deg": {"N": 0.0, "E": 90.0, "S": 180.0, "W": 270.0}[n],
                }
                for n in _ARMS
            ],
            "occluders": occluders,
            "sumo_version": tools_version(),
            "package_version": __version__,
            "built_with": built_with,
            "attribution": None,
        }
        (stage / "meta.json").write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n")
        if out_dir.exists():
            shutil.rmtree(out_dir)
        out_dir.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(stage), str(out_dir))
    return out_dir
