"""Output paths checked before any work: the one place where commands resolve ``--out`` (a
file or a folder), create its folder and test that they can write there, and where default
file names are made from a task's name (sanitised, so a name cannot leave the folder).

A command calls :func:`output_file` or :func:`output_folder` before planning, analysing or
simulating, so an unwritable ``--out`` fails in a second with one line instead of after the
solve (with the result lost).
"""

from __future__ import annotations

import re
import tempfile
from pathlib import Path

from ..errors import RolomaError

#: Characters a default file name keeps from a task name; every other one becomes ``_``.
_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")
#: Longest stem made from a task name (file systems allow 255 bytes per name).
MAX_STEM = 100


class OutputPathError(RolomaError):
    """An output path cannot be written (a folder that cannot be created or written, a file
    where a folder is needed, a folder where a file is needed)."""


def safe_name(name: str) -> str:
    """``name`` as one file-name component: letters, digits, ``.``, ``_`` and ``-`` only, no
    leading dot (``"../../../x"`` -> ``"_.._.._x"``), at most :data:`MAX_STEM` characters,
    ``"task"`` if nothing is left."""
    stem = _UNSAFE.sub("_", str(name)).lstrip(".")[:MAX_STEM]
    return stem or "task"


def output_folder(path: Path | str, what: str = "output folder") -> Path:
    """``path`` as a folder that exists (created if needed) and that this process can write
    in; :class:`OutputPathError` naming ``what`` and the reason otherwise."""
    folder = Path(path).expanduser()
    if folder.exists() and not folder.is_dir():
        raise OutputPathError(f"{what} {str(path)!r} is a file, not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise OutputPathError(f"{what} {str(path)!r} cannot be created: a part of the path is a file") from None
    except OSError as exc:
        raise OutputPathError(f"{what} {str(path)!r} cannot be created: {exc.strerror or exc}") from None
    _try_write(folder, what, path)
    return folder


def output_file(path: Path | str, what: str = "output file") -> Path:
    """``path`` as a file this process can write (atomically: a temporary file beside it, then
    a rename): not a folder, its folder created if needed and writable."""
    file = Path(path).expanduser()
    if file.is_dir():
        raise OutputPathError(f"{what} {str(path)!r} is a folder; give a file name")
    if file.name in ("", ".", ".."):
        raise OutputPathError(f"{what} {str(path)!r} has no file name")
    output_folder(file.parent, f"the folder of the {what}")
    return file


def _try_write(folder: Path, what: str, shown: Path | str) -> None:
    """Create and remove an empty temporary file in ``folder`` (the test that counts: access
    bits miss read-only file systems and ACLs)."""
    try:
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".roloma-write-test-"):
            pass
    except OSError as exc:
        raise OutputPathError(f"{what} {str(shown)!r} is not writable: {exc.strerror or exc}") from None
