"""A rebuilt network against its committed files: the same bytes, but for the version of the
SUMO tools that meta.json names (the eclipse-sumo wheel is released apart from ours)."""

from __future__ import annotations

import json
from importlib import metadata
from pathlib import Path

from sumo_bireach.sumo_tools import tools_version

BUILT_FILES = ("net.net.xml.gz", "buildings.poly.xml.gz", "meta.json")


def assert_rebuilt(out: Path, committed: Path) -> None:
    """``out``'s network files equal ``committed``'s byte for byte; meta.json too, once the
    committed one's ``sumo_version`` is this machine's tools version."""
    for name in BUILT_FILES[:2]:
        assert (out / name).read_bytes() == (committed / name).read_bytes(), name
    text = (committed / "meta.json").read_text(encoding="utf-8")
    old = json.loads(text)["sumo_version"]
    assert old.count(".") == 2, old
    stamp = '"sumo_version": "{}"'
    assert text.count(stamp.format(old)) == 1
    assert tools_version() == metadata.version("eclipse-sumo")  # netconvert's wheel
    expected = text.replace(stamp.format(old), stamp.format(tools_version()))
    assert (out / "meta.json").read_text(encoding="utf-8") == expected, "meta.json"
