"""Output files: paths checked before any work is done (a bad one is one line and exit 2, and
nothing is left behind), and files written whole or not at all."""

from __future__ import annotations

import os
from pathlib import Path

from .errors import InputError


def _writable_ancestor(path: Path, what: str) -> None:
    """The nearest existing ancestor of ``path`` must be a writable folder (the rest is made)."""
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise InputError(f"{what} {path}: {parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"{what} {path}: cannot write in {parent}")


def check_output_file(path: str | Path | None, what: str) -> None:
    """``path`` may be written as a file: not an existing folder, in a writable place."""
    if path is None:
        return
    p = Path(path)
    if p.is_dir():
        raise InputError(f"{what} {p}: is a folder, expected a file")
    if p.exists() and not os.access(p, os.W_OK):
        raise InputError(f"{what} {p}: not writable")
    _writable_ancestor(p, what)


def check_output_dir(path: str | Path | None, what: str) -> None:
    """``path`` may be used as an output folder: not an existing file, in a writable place."""
    if path is None:
        return
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise InputError(f"{what} {p}: is a file, expected a folder")
    if p.is_dir():
        if not os.access(p, os.W_OK | os.X_OK):
            raise InputError(f"{what} {p}: cannot write in it")
        return
    _writable_ancestor(p, what)


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory descriptors
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def atomic_write_text(path: Path, text: str) -> None:
    """Write a file so that readers see either the old or the new content, never a part."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "w", encoding="utf-8", newline="") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    _fsync_dir(path.parent)
