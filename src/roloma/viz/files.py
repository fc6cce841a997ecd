"""Atomic writes of files meant to be shared (report pages, plots, animations)."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

from ..trajectory import atomic_write


def write_shared(path: str | os.PathLike, write: Callable[[Path], None]) -> Path:
    """:func:`roloma.trajectory.atomic_write`, with the file then readable by others as the
    umask allows: ``mkstemp`` creates 0600 files, which a colleague or a web server could not
    read once the folder is copied or served."""

    def write_and_chmod(tmp: Path) -> None:
        write(tmp)
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o666 & ~mask)

    return atomic_write(path, write_and_chmod)


def write_text_shared(path: str | os.PathLike, text: str) -> Path:
    """Write UTF-8 ``text`` to ``path`` with :func:`write_shared`."""
    return write_shared(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))
