"""The value checks of task files and preset parameters: one reader per kind of value, and
:func:`read_table`, which checks a table's keys against its fields and reads each value.

Every reader takes the raw value (from TOML, YAML or a Python call) and the field's place
(``hand.segments[0].start``) and returns the checked value or raises :class:`TaskError`
naming that place: booleans must be booleans (``"no"`` is not false), numbers finite (and in
range where a reader says so), vectors of their length, strings printable text, enumerations
one of their values (with the close matches), tables mappings whose keys are all known (an
unknown key names the table and its close matches). The tables themselves (which key has
which reader) are in :mod:`.io`, next to the reader of the task text; preset parameters in
:mod:`.presets`.
"""

from __future__ import annotations

import difflib
import math
import numbers
import reprlib
import unicodedata
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import TaskError

#: Vectors whose norm is this close to 1 are taken as unit vectors as they are (so that a unit
#: vector written out and read back is bit-for-bit the same).
UNIT_NORM_TOL = 4.0 * np.finfo(float).eps

#: A vector shorter than this [its own units] is taken as zero (no direction).
ZERO_VECTOR_NORM = 1e-9

#: How many close matches an unknown key or value lists.
CLOSE_MATCHES = 3

_SHOW = reprlib.Repr()
_SHOW.maxstring, _SHOW.maxother, _SHOW.maxlist, _SHOW.maxdict, _SHOW.maxlevel = 40, 40, 6, 4, 3

Reader = Callable[[Any, str], Any]


def show(value: Any) -> str:
    """A short one-line ``repr`` of ``value`` for messages (long lists and strings cut)."""
    return _SHOW.repr(value)


def _kind(value: Any) -> str:
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, (list, tuple)):
        return "a list"
    if isinstance(value, (bool, np.bool_)):
        return "a boolean"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, numbers.Number):
        return "a number"
    return f"a {type(value).__name__}"


def close_matches(name: Any, valid: Collection[str]) -> list[str]:
    """The names in ``valid`` closest to ``name`` (difflib), best first."""
    return difflib.get_close_matches(str(name), sorted(valid), n=CLOSE_MATCHES, cutoff=0.6)


def _did_you_mean(name: Any, valid: Collection[str]) -> str:
    matches = close_matches(name, valid)
    return f"; did you mean {' or '.join(repr(m) for m in matches)}?" if matches else ""


def unknown_name(where: str, name: Any, valid: Collection[str], what: str, table: str) -> TaskError:
    """The error for ``name`` not among ``valid``: the table, the name, its close matches and
    the valid names."""
    return TaskError(where, f"unknown {what} {show(name)} in {table}{_did_you_mean(name, valid)} "
                            f"(valid {what}s: {', '.join(sorted(valid))})")


# ---------------------------------------------------------------------- scalar readers
def _float(value: numbers.Real) -> float:
    """``float(value)``; an integer too large for a float (YAML allows any) becomes inf."""
    try:
        return float(value)
    except OverflowError:
        return math.copysign(math.inf, value)


def number(value: Any, where: str, positive: bool = False, nonnegative: bool = False) -> float:
    """A finite real number (not a boolean); with ``positive`` > 0, with ``nonnegative`` >= 0."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise TaskError(where, f"must be a number, got {_kind(value)} {show(value)}")
    x = _float(value)
    if not math.isfinite(x):
        raise TaskError(where, f"must be finite, got {x}")
    if positive and x <= 0:
        raise TaskError(where, f"must be positive, got {x}")
    if nonnegative and x < 0:
        raise TaskError(where, f"must be non-negative, got {x}")
    return x


def positive(value: Any, where: str) -> float:
    """A finite number > 0."""
    return number(value, where, positive=True)


def nonnegative(value: Any, where: str) -> float:
    """A finite number >= 0."""
    return number(value, where, nonnegative=True)


def integer(value: Any, where: str) -> int:
    """An integer (not a boolean, not a float)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise TaskError(where, f"must be an integer, got {_kind(value)} {show(value)}")
    return int(value)


def boolean(value: Any, where: str) -> bool:
    """``true`` or ``false`` (not a string or a number: ``"no"`` would read as true)."""
    if not isinstance(value, (bool, np.bool_)):
        raise TaskError(where, f"must be true or false, got {_kind(value)} {show(value)}")
    return bool(value)


def text(value: Any, where: str) -> str:
    """A non-empty string of printable characters (no NUL or other control characters)."""
    if not isinstance(value, str):
        raise TaskError(where, f"must be a string, got {_kind(value)} {show(value)}")
    if not value.strip():
        raise TaskError(where, "must not be empty")
    bad = next((c for c in value if unicodedata.category(c) in ("Cc", "Cs")), None)
    if bad is not None:
        raise TaskError(where, f"must be printable text, got the control character {bad!r} in {show(value)}")
    return value


def choice(options: Sequence[str]) -> Reader:
    """A reader of one of ``options`` (an unknown value lists them, with the close matches)."""
    def read(value: Any, where: str) -> str:
        if not isinstance(value, str) or value not in options:
            raise TaskError(where, f"must be one of {', '.join(map(repr, options))}, got {show(value)}"
                                   f"{_did_you_mean(value, options) if isinstance(value, str) else ''}")
        return value
    return read


# ---------------------------------------------------------------------- vector readers
def vector(value: Any, where: str, size: int = 3, allow_nan: bool = False) -> NDArray[np.float64]:
    """A list of ``size`` finite numbers as a float array (NaN too with ``allow_nan``: a
    placeholder the robot fills in)."""
    if isinstance(value, np.ndarray):
        items = list(value.reshape(-1)) if value.ndim <= 1 else None
    else:
        items = list(value) if isinstance(value, (list, tuple)) else None
    if items is None:
        raise TaskError(where, f"must be a list of {size} numbers, got {_kind(value)} {show(value)}")
    if len(items) != size:
        raise TaskError(where, f"must have {size} components, got {len(items)}: {show(value)}")
    out = np.empty(size)
    for i, item in enumerate(items):
        if isinstance(item, (bool, np.bool_)) or not isinstance(item, numbers.Real):
            raise TaskError(where, f"must be a list of {size} numbers; component {i} is {_kind(item)} {show(item)}")
        out[i] = _float(item)
    bad = ~np.isfinite(out) & ~(np.isnan(out) if allow_nan else np.zeros(size, dtype=bool))
    if np.any(bad):
        raise TaskError(where, f"must be finite, got {out.tolist()}")
    return out


def vector3(value: Any, where: str) -> NDArray[np.float64]:
    """Three finite numbers."""
    return vector(value, where)


def vector3_placeholder(value: Any, where: str) -> NDArray[np.float64]:
    """Three numbers, finite or NaN (NaN: filled in from the robot)."""
    return vector(value, where, allow_nan=True)


def unit(value: Any, where: str) -> NDArray[np.float64]:
    """A non-zero 3-vector scaled to unit length (kept as it is if already unit to
    :data:`UNIT_NORM_TOL`, so a unit vector written out and read back is the same)."""
    arr = vector(value, where)
    norm = float(np.linalg.norm(arr))
    if norm < ZERO_VECTOR_NORM:
        raise TaskError(where, "must be a non-zero vector")
    if abs(norm - 1.0) <= UNIT_NORM_TOL:
        return arr
    return arr / norm


def upward_unit(value: Any, where: str) -> NDArray[np.float64]:
    """A unit 3-vector pointing up (z > 0): a ground normal (the robot stands on the plane)."""
    n = unit(value, where)
    if not n[2] > 0:
        raise TaskError(where, f"must point up (z > 0), got {n.tolist()}")
    return n


def rotation(value: Any, where: str) -> NDArray[np.float64]:
    """A 3x3 rotation matrix, as three rows of three numbers."""
    if not isinstance(value, (list, tuple, np.ndarray)) or len(value) != 3:
        raise TaskError(where, f"must be a 3x3 rotation matrix (three rows of three numbers), got {show(value)}")
    rot = np.array([vector(row, f"{where}[{i}]") for i, row in enumerate(value)])
    if not np.allclose(rot @ rot.T, np.eye(3), atol=1e-6) or np.linalg.det(rot) <= 0:
        raise TaskError(where, "must be a 3x3 rotation matrix (orthonormal, determinant +1)")
    return rot


def list_of(item: Reader, min_length: int = 0) -> Reader:
    """A reader of a list whose items ``item`` reads (``where[i]`` names each)."""
    def read(value: Any, where: str) -> list[Any]:
        if not isinstance(value, (list, tuple)):
            raise TaskError(where, f"must be a list, got {_kind(value)} {show(value)}")
        if len(value) < min_length:
            raise TaskError(where, f"needs at least {min_length} items, got {len(value)}")
        return [item(v, f"{where}[{i}]") for i, v in enumerate(value)]
    return read


def interval(value: Any, where: str) -> tuple[float, float]:
    """``[t0, t1]``: two finite times [s] with ``t0 <= t1``."""
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise TaskError(where, f"must be a [t0, t1] pair, got {show(value)}")
    t0, t1 = number(value[0], where), number(value[1], where)
    if t1 < t0:
        raise TaskError(where, f"interval [{t0}, {t1}] is not increasing")
    return (t0, t1)


# ---------------------------------------------------------------------- tables
@dataclass(frozen=True)
class Field:
    """One key of a table: its reader and what it means (units included)."""

    read: Reader
    doc: str


def mapping(value: Any, where: str) -> dict[str, Any]:
    """``value`` as a dict with string keys, or a :class:`TaskError` saying it is not a table."""
    if not isinstance(value, Mapping):
        raise TaskError(where, f"must be a table, got {_kind(value)} {show(value)}")
    for key in value:
        if not isinstance(key, str):
            raise TaskError(where, f"keys must be strings, got {show(key)}")
    return dict(value)


def plain(value: Any, where: str) -> Any:
    """A value the task text can hold as it is: a boolean, number, string or list of them."""
    if isinstance(value, (list, tuple)):
        return [plain(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if not isinstance(value, (bool, np.bool_, numbers.Real, str)):
        raise TaskError(where, f"must be a number, string, boolean or list of them, got {_kind(value)} {show(value)}")
    return value


def plain_table(value: Any, where: str) -> dict[str, Any]:
    """A table of :func:`plain` values (a preset's parameters, kept for the record)."""
    return {key: plain(v, f"{where}.{key}") for key, v in mapping(value, where).items()}


def read_table(value: Any, where: str, fields: Mapping[str, Field], table: str | None = None) -> dict[str, Any]:
    """The keys of table ``value`` read by their fields; an unknown key is an error naming the
    table (``table``, default ``[where]``), the key and its close matches."""
    data = mapping(value, where)
    label = table or (f"[{where}]" if where else "the task file")
    out = {}
    for key, raw in data.items():
        if key not in fields:
            raise unknown_name(f"{where}.{key}" if where else key, key, fields, "key", label)
        out[key] = fields[key].read(raw, f"{where}.{key}" if where else key)
    return out


def foot_map(item: Reader) -> Reader:
    """A reader of a table from foot names (checked against the robot later) to values."""
    def read(value: Any, where: str) -> dict[str, Any]:
        data = mapping(value, where)
        return {text(foot, f"{where} key"): item(v, f"{where}.{foot}") for foot, v in data.items()}
    return read


def sub_table(fields: Mapping[str, Field], table: str | None = None) -> Reader:
    """A reader of a nested table with its own fields."""
    def read(value: Any, where: str) -> dict[str, Any]:
        return read_table(value, where, fields, table)
    return read
