"""Files written safely and fields read strictly.

:func:`atomic_write` writes through a temporary file in the same folder (synced, renamed,
honouring the umask), so an interrupted write never leaves a half-written file. The HDF5 field
readers (:func:`numbers`, :func:`strings`, :func:`attr_json`, ...) return a field of an open
``h5py`` file as the type the schema says or raise :class:`~roloma.errors.TrajectoryFileError`
naming the field (a group where a dataset belongs, a wrong dtype, an attribute of another
type, text that is not UTF-8 or JSON); shapes and finiteness are the caller's to check.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import TrajectoryFileError


#: Permissions of a new file before the umask is applied (as ``open(..., "w")`` does).
NEW_FILE_MODE = 0o666


def _current_umask() -> int:
    """The process's umask (read by setting it and setting it back)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def fsync_path(path: str | os.PathLike) -> None:
    """Flush a file's (or a folder's) data and metadata to disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write(path: str | os.PathLike, write: Callable[[Path], None]) -> Path:
    """Call ``write(tmp_path)`` then rename ``tmp_path`` onto ``path`` (same folder).

    The temporary file is synced to disk before the rename and the folder after it, so a
    crash leaves the old file or the complete new one; it is removed if ``write`` raises (or
    on Ctrl-C); temporaries of ``path`` older than :data:`STALE_TEMPORARY_S` (left by killed
    writers) are removed after a successful write. The file gets ``0o666`` less the umask (as
    a plain ``open`` would), not the private mode of :func:`tempfile.mkstemp`.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        write(tmp_path)
        os.chmod(tmp_path, NEW_FILE_MODE & ~_current_umask())
        fsync_path(tmp_path)
        os.replace(tmp_path, path)
        try:
            fsync_path(path.parent)
        except OSError:  # a folder that cannot be opened for syncing (some file systems)
            pass
    finally:
        if tmp_path.exists():
            tmp_path.unlink()
    _remove_stale_temporaries(path)
    return path


#: A temporary of :func:`atomic_write` this old [s] belongs to a writer that was killed.
STALE_TEMPORARY_S = 3600.0


def _remove_stale_temporaries(path: Path) -> None:
    """Remove the temporaries of ``path`` that killed writers (SIGKILL, power loss) left."""
    import glob
    import time

    for tmp in path.parent.glob(f".{glob.escape(path.name)}.*.tmp"):
        try:
            if time.time() - tmp.stat().st_mtime > STALE_TEMPORARY_S:
                tmp.unlink()
        except OSError:  # removed meanwhile by another writer
            pass


def dataset(f: Any, name: str) -> Any:
    import h5py

    obj = f.get(name)
    if obj is None:
        raise TrajectoryFileError(f"dataset '{name}' is missing")
    if not isinstance(obj, h5py.Dataset):
        raise TrajectoryFileError(f"'{name}' is a {type(obj).__name__.lower()}, expected a dataset")
    return obj


def numbers(f: Any, name: str) -> NDArray[np.float64]:
    """Dataset ``name`` as float64 (real numbers only; shapes are checked by ``validate``)."""
    obj = dataset(f, name)
    if obj.dtype.kind not in "fiu":
        raise TrajectoryFileError(f"'{name}' has dtype {obj.dtype}, expected real numbers")
    return np.array(obj[()], dtype=float)


def flags(f: Any, name: str) -> NDArray[np.bool_]:
    """Dataset ``name`` as booleans (stored as HDF5 booleans, or integers 0 and 1)."""
    obj = dataset(f, name)
    data = np.asarray(obj[()])
    if data.dtype.kind == "b":
        return data.astype(bool)
    if data.dtype.kind in "iu" and np.all((data == 0) | (data == 1)):
        return data.astype(bool)
    raise TrajectoryFileError(f"'{name}' must be booleans (or 0/1), got dtype {data.dtype}")


def strings(f: Any, name: str, ndim: int) -> Any:
    """String dataset ``name`` of ``ndim`` dimensions (0: one string, 1: a tuple of them)."""
    import h5py

    obj = dataset(f, name)
    if h5py.check_string_dtype(obj.dtype) is None:
        raise TrajectoryFileError(f"'{name}' has dtype {obj.dtype}, expected strings")
    if obj.ndim != ndim:
        raise TrajectoryFileError(f"'{name}' has {obj.ndim} dimension(s), expected {ndim}")
    try:
        data = obj.asstr()[()]
    except UnicodeDecodeError:
        raise TrajectoryFileError(f"'{name}' is not valid UTF-8 text") from None
    return str(data) if ndim == 0 else tuple(str(v) for v in data)


def attr_value(f: Any, name: str, default: Any) -> Any:
    value = f.attrs.get(name, default)
    return value.item() if isinstance(value, np.generic) else value


def attr_text(f: Any, name: str) -> str:
    value = attr_value(f, name, "")
    if isinstance(value, bytes):
        try:
            value = value.decode()
        except UnicodeDecodeError:
            raise TrajectoryFileError(f"attribute '{name}' is not valid UTF-8 text") from None
    if not isinstance(value, str):
        raise TrajectoryFileError(f"attribute '{name}' must be text, got {type(value).__name__} {value!r}")
    return value


def attr_number(f: Any, name: str, default: float) -> float:
    value = attr_value(f, name, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TrajectoryFileError(f"attribute '{name}' must be a number, got {type(value).__name__} {value!r}")
    return float(value)


def attr_int(f: Any, name: str, default: int, valid: tuple[int, ...]) -> int:
    value = attr_value(f, name, default)
    if isinstance(value, float) and value.is_integer():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int) or value not in valid:
        raise TrajectoryFileError(f"attribute '{name}' must be one of {list(valid)}, got {value!r}")
    return value


def attr_bool(f: Any, name: str) -> bool:
    value = attr_value(f, name, False)
    if not isinstance(value, (bool, int)) or value not in (0, 1):
        raise TrajectoryFileError(f"attribute '{name}' must be a boolean, got {value!r}")
    return bool(value)


def attr_json(f: Any, name: str) -> dict[str, Any]:
    text = attr_text(f, name) or "{}"
    try:
        value = json.loads(text)
    except ValueError:  # json.JSONDecodeError, and the recursion limit's RecursionError is not
        raise TrajectoryFileError(f"attribute '{name}' is not valid JSON") from None
    except RecursionError:
        raise TrajectoryFileError(f"attribute '{name}' is nested too deeply") from None
    if not isinstance(value, dict):
        raise TrajectoryFileError(f"attribute '{name}' must be a JSON object, got {type(value).__name__}")
    return value
