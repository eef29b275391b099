"""Output files: paths checked before any work is done (a bad one is one line and exit 2, and
nothing is left behind), and files written whole or not at all."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from .errors import BireachError, InputError


class WriteError(BireachError):
    """An output could not be written once the work had begun (a full disk, a folder gone):
    what was finished is kept, and the command line exits 1, not 2 (the input was fine)."""


def write_error(exc: OSError, path: str | Path, kept: str = "") -> WriteError:
    """The one line of a failed write of ``path``: the system's reason and, when given, what
    was ``kept``."""
    reason = exc.strerror or type(exc).__name__
    return WriteError(f"cannot write {path}: {reason}" + (f"; {kept}" if kept else ""))


def _probe(folder: Path, what: str, path: Path) -> None:
    """Create and remove a file in ``folder``: the one test of writability that root, read-only
    mounts and /proc or /sys answer truthfully (``os.access`` says yes to root everywhere)."""
    try:
        fd, name = tempfile.mkstemp(prefix=".sumo-bireach-probe-", dir=folder)
    except OSError as exc:
        raise InputError(f"{what} {path}: cannot write in {folder} ({exc.strerror})") from None
    os.close(fd)
    os.unlink(name)


def _writable_ancestor(path: Path, what: str) -> None:
    """The nearest existing ancestor of ``path`` must be a writable folder (the rest is made)."""
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise InputError(f"{what} {path}: {parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"{what} {path}: cannot write in {parent}")
    _probe(parent, what, path)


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
        _probe(p, what, p)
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
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """:func:`atomic_write_text` for bytes (a gzip file, say)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)  # a failed write (a full disk) leaves no part behind
    _fsync_dir(path.parent)
