"""The files of a library folder against its index: checksums and their states, and the
spec's copy beside the index (see :mod:`roloma.library.store`)."""

from __future__ import annotations

import hashlib
import json
import os
import sqlite3
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from .errors import IndexDamaged, LibraryBusy

#: The index's file name in the library folder.
INDEX_NAME = "index.sqlite"

#: The spec's canonical form beside the index (to rebuild a damaged index from the files).
SPEC_NAME = "spec.json"

#: File states (:func:`file_state`): only ``ok`` and ``unverified`` (a format 1 row, which
#: records no checksum, with its file present) count as recorded and are served.
FILE_OK, FILE_UNVERIFIED, FILE_MISSING, FILE_DAMAGED = "ok", "unverified", "missing", "damaged"


def file_digest(path: str | os.PathLike) -> tuple[str, int]:
    """SHA-256 (hex) and size [bytes] of a file."""
    h = hashlib.sha256()
    size = 0
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
            size += len(block)
    return h.hexdigest(), size


def file_state(path: Path, sha256: str | None, size: int | None) -> str:
    """The state of ``path`` against its recorded SHA-256 and size (None: not recorded):
    :data:`FILE_OK`, :data:`FILE_UNVERIFIED`, :data:`FILE_MISSING` or :data:`FILE_DAMAGED`
    (truncated, changed or unreadable)."""
    if not path.is_file():
        return FILE_MISSING
    if sha256 is None:
        return FILE_UNVERIFIED
    try:
        if size is not None and path.stat().st_size != size:
            return FILE_DAMAGED
        digest, _ = file_digest(path)
    except OSError:
        return FILE_DAMAGED
    return FILE_OK if digest == sha256 else FILE_DAMAGED


def write_spec_copy(directory: Path, meta: dict[str, str]) -> None:
    """Keep ``<dir>/spec.json`` (the spec's name, hash and canonical form) for rebuilding a
    damaged index; written once."""
    path = directory / SPEC_NAME
    if path.is_file() or "spec_json" not in meta:
        return
    from ..trajectory import atomic_write

    text = json.dumps({"name": meta.get("spec_name", "library"), "sha256": meta.get("spec_sha256"),
                       "spec": json.loads(meta["spec_json"])}, sort_keys=True, indent=1)
    atomic_write(path, lambda tmp: tmp.write_text(text + "\n"))


def read_spec_copy(directory: Path) -> dict | None:
    """The content of ``<dir>/spec.json`` (None if absent or unreadable)."""
    try:
        data = json.loads((directory / SPEC_NAME).read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) and isinstance(data.get("spec"), dict) else None


@contextmanager
def sqlite_errors(directory: Path) -> Iterator[None]:
    """Turn SQLite errors into a :class:`LibraryBusy` (locked) or an :class:`IndexDamaged`
    that points at ``roloma library check``."""
    try:
        yield
    except sqlite3.OperationalError as exc:
        if "locked" in str(exc) or "busy" in str(exc):
            raise LibraryBusy(f"{directory / INDEX_NAME} is locked by another process ({exc}); try again") from None
        raise IndexDamaged(directory, exc) from None
    except sqlite3.DatabaseError as exc:
        raise IndexDamaged(directory, exc) from None


def _lock(path: Path) -> int:
    """Take an exclusive, non-blocking lock on ``path`` (released when the process dies)."""
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        import fcntl
    except ModuleNotFoundError:  # not POSIX: no lock (one writer is then the user's job)
        return fd
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = os.read(fd, 64).decode(errors="replace").strip() or "?"
        os.close(fd)
        raise LibraryBusy(f"{path.parent} is being written by another process (pid {holder}); "
                          f"wait for it to finish or stop it") from None
    os.ftruncate(fd, 0)
    os.write(fd, str(os.getpid()).encode())
    return fd


def _unlock(fd: int) -> None:
    os.close(fd)  # closing the descriptor releases the flock
