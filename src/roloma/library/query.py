"""Look-up: the certified behaviour nearest to a base pose.

Pose metric between a query ``(x, y, yaw)`` and an entry ``(x_i, y_i, yaw_i)`` (base poses
relative to the task object)::

    d = sqrt((x - x_i)^2 + (y - y_i)^2 + (w * wrap(yaw - yaw_i))^2)        [m]

with ``wrap`` into [-pi, pi) and ``w`` [m/rad] the yaw weight (default
:data:`DEFAULT_YAW_WEIGHT_M_PER_RAD`: 0.5 m/rad, so 10 degrees count like 8.7 cm). Only
certified entries are candidates: status ``planned`` and certificate passed. A candidate is
served only if its file is intact (size and SHA-256 as the index records them,
:func:`~roloma.library.files.file_state`); a missing or damaged file is skipped, the next
nearest entry served instead, and the skipped ids kept in :attr:`BehaviourLibrary.damaged`
(``roloma library check`` repairs the index).

:meth:`BehaviourLibrary.load` reads the index into NumPy arrays once; :meth:`~BehaviourLibrary.nearest`
is then an exact brute-force scan, O(n) with a small constant (tens of microseconds for
1,000 entries; see ``tests/test_library_query.py``). A KD-tree on
``(x, y, w cos yaw, w sin yaw)`` would measure the chord ``2 w sin(dyaw / 2)`` instead of
``w |dyaw|``; at these sizes the scan is as fast and exact.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import LibraryError, NoMatch, QueryError
from .files import FILE_OK, FILE_UNVERIFIED, file_state
from .store import LibraryStore

#: Default yaw weight [m/rad] of the pose metric.
DEFAULT_YAW_WEIGHT_M_PER_RAD = 0.5


def wrap_angle(angle_rad: NDArray[np.float64] | float) -> NDArray[np.float64]:
    """``angle_rad`` wrapped into [-pi, pi)."""
    return (np.asarray(angle_rad, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi


def pose_distance(
    x_m: NDArray[np.float64] | float, y_m: NDArray[np.float64] | float, yaw_rad: NDArray[np.float64] | float,
    qx_m: float, qy_m: float, qyaw_rad: float, yaw_weight_m_per_rad: float = DEFAULT_YAW_WEIGHT_M_PER_RAD,
) -> NDArray[np.float64]:
    """The pose metric (module docstring) between entries and a query [m]."""
    dyaw = wrap_angle(np.asarray(yaw_rad) - qyaw_rad)
    dx, dy = np.asarray(x_m) - qx_m, np.asarray(y_m) - qy_m
    return np.sqrt(dx * dx + dy * dy + (yaw_weight_m_per_rad * dyaw) ** 2)


@dataclass(frozen=True)
class Match:
    """A certified behaviour found by a query.

    Attributes:
        instance_id: Its id.
        distance_m: Pose metric to the query [m].
        base_x_m, base_y_m, base_yaw_deg: Its base pose relative to the task object.
        params: Its varying preset parameters.
        suf_min_N, suf_mean_N: Its SUF at the hand [N] (min and mean over the knots).
        path: Its trajectory file.
    """

    instance_id: str
    distance_m: float
    base_x_m: float
    base_y_m: float
    base_yaw_deg: float
    params: Mapping[str, float]
    suf_min_N: float
    suf_mean_N: float
    path: Path

    def load(self):  # noqa: ANN201 - roloma.trajectory.Trajectory
        """Read the behaviour's trajectory file."""
        from ..trajectory import load_trajectory

        return load_trajectory(self.path)

    def as_dict(self) -> dict[str, Any]:
        return {"instance_id": self.instance_id, "distance_m": self.distance_m, "base_x_m": self.base_x_m,
                "base_y_m": self.base_y_m, "base_yaw_deg": self.base_yaw_deg, "params": dict(self.params),
                "suf_min_N": self.suf_min_N, "suf_mean_N": self.suf_mean_N, "path": str(self.path)}


class BehaviourLibrary:
    """The certified entries of a library, in NumPy arrays, for fast look-ups."""

    def __init__(self, directory: Path, ids: list[str], pose: NDArray[np.float64], suf: NDArray[np.float64],
                 params: dict[str, NDArray[np.float64]], files: list[str], total_rows: int,
                 checksums: list[tuple[str | None, int | None]] | None = None, verify_files: bool = True) -> None:
        self.directory = directory
        self.ids = ids
        self.x_m, self.y_m, self.yaw_deg = pose[:, 0].copy(), pose[:, 1].copy(), pose[:, 2].copy()
        self.yaw_rad = np.radians(self.yaw_deg)
        self.suf_min_N, self.suf_mean_N = suf[:, 0].copy(), suf[:, 1].copy()
        self.params = params  # name -> (n,) values (NaN where an entry lacks it)
        self.files = files
        self.total_rows = total_rows
        self.checksums = checksums if checksums is not None else [(None, None)] * len(ids)
        self.verify_files = verify_files
        self.damaged: dict[str, str] = {}  # id -> file state, of entries skipped for their file
        self._intact: set[int] = set()

    @classmethod
    def load(cls, directory: str | os.PathLike, verify_files: bool = True) -> BehaviourLibrary:
        """Read the certified rows of the library in ``directory`` (once). With
        ``verify_files`` (default) every entry a query would return has its file checked
        first (size and SHA-256, once per entry); False trusts the index (look-up tests and
        timings on synthetic indexes without files)."""
        directory = Path(directory)
        with LibraryStore.open(directory) as store:
            total = sum(store.counts().values())
            rows = store.certified(("instance_id", "base_x_m", "base_y_m", "base_yaw_deg", "suf_min_N",
                                    "suf_mean_N", "params_json", "file", "file_sha256", "file_size"))
        n = len(rows)
        pose = np.array([r[1:4] for r in rows], dtype=float).reshape(n, 3)
        suf = np.array([[np.nan if v is None else v for v in r[4:6]] for r in rows], dtype=float).reshape(n, 2)
        decoded = [json.loads(r[6]) for r in rows]
        names = sorted({k for d in decoded for k in d})
        params = {k: np.array([d.get(k, np.nan) for d in decoded], dtype=float) for k in names}
        return cls(directory, [r[0] for r in rows], pose, suf, params, [r[7] for r in rows], total,
                   [(r[8], r[9]) for r in rows], verify_files)

    def file_intact(self, i: int) -> bool:
        """Whether entry ``i``'s file is as the index records it (checked once; a failure is
        kept in :attr:`damaged`)."""
        if not self.verify_files or i in self._intact:
            return True
        sha, size = self.checksums[i]
        state = file_state(self.directory / self.files[i], sha, size) if self.files[i] else "missing"
        if state in (FILE_OK, FILE_UNVERIFIED):
            self._intact.add(i)
            return True
        self.damaged[self.ids[i]] = state
        return False

    def __len__(self) -> int:
        return len(self.ids)

    def nearest(
        self,
        x_m: float,
        y_m: float,
        yaw_deg: float,
        *,
        k: int = 1,
        yaw_weight_m_per_rad: float = DEFAULT_YAW_WEIGHT_M_PER_RAD,
        min_suf_N: float | None = None,
        params: Mapping[str, float] | None = None,
    ) -> list[Match]:
        """The ``k`` certified entries nearest to the base pose ``(x_m, y_m, yaw_deg)``, nearest
        first (ties: spec order).

        Args:
            x_m, y_m: Base position relative to the task object [m].
            yaw_deg: Base yaw relative to the task object [deg].
            k: How many.
            yaw_weight_m_per_rad: ``w`` of the pose metric [m/rad].
            min_suf_N: Only entries whose smallest SUF is at least this [N].
            params: Only entries with these values of varying preset parameters (relative
                tolerance 1e-9).

        Raises:
            QueryError: Non-finite pose, ``k < 1`` or a negative weight.
            NoMatch: No entry satisfies the filters (the message says which filter).
            LibraryError: ``params`` names a parameter the library does not vary.
        """
        for name, v in (("x_m", x_m), ("y_m", y_m), ("yaw_deg", yaw_deg)):
            if not math.isfinite(v):
                raise QueryError(f"{name} must be finite, got {v}")
        if k < 1:
            raise QueryError(f"k must be >= 1, got {k}")
        if not (yaw_weight_m_per_rad >= 0 and math.isfinite(yaw_weight_m_per_rad)):
            raise QueryError(f"yaw_weight_m_per_rad must be finite and >= 0, got {yaw_weight_m_per_rad}")
        if not self.ids:
            raise NoMatch(f"{self.directory} has no certified behaviour ({self.total_rows} rows in the index)")
        d = self._distances(x_m, y_m, math.radians(yaw_deg), yaw_weight_m_per_rad)
        mask = self._mask(min_suf_N, params)
        if mask is not None:
            d = np.where(mask, d, np.inf)
        while True:
            if k == 1:
                order = np.array([int(np.argmin(d))])
            else:
                kk = min(k, len(d))
                part = np.argpartition(d, kk - 1)[:kk]
                order = part[np.lexsort((part, d[part]))]
            order = order[np.isfinite(d[order])]
            bad = [int(i) for i in order if not self.file_intact(int(i))]
            if not bad:
                break
            d[bad] = np.inf  # skip them: the next nearest
        if not len(order) and self.damaged:
            raise NoMatch(f"no certified behaviour with an intact file satisfies the query; "
                          f"{len(self.damaged)} file(s) missing or damaged (run `roloma library check "
                          f"{self.directory}`)")
        return [self._match(int(i), float(d[i])) for i in order]

    def _distances(self, x_m: float, y_m: float, yaw_rad: float, w: float) -> NDArray[np.float64]:
        """:func:`pose_distance` to every entry, in place in two buffers (about half the time)."""
        d, tmp = np.empty_like(self.x_m), np.empty_like(self.x_m)
        np.subtract(self.yaw_rad, yaw_rad - math.pi, out=d)  # wrap(yaw_i - yaw) + pi
        np.remainder(d, 2.0 * math.pi, out=d)
        np.subtract(d, math.pi, out=d)
        np.multiply(d, w, out=d)
        np.multiply(d, d, out=d)
        np.subtract(self.x_m, x_m, out=tmp)
        np.multiply(tmp, tmp, out=tmp)
        np.add(d, tmp, out=d)
        np.subtract(self.y_m, y_m, out=tmp)
        np.multiply(tmp, tmp, out=tmp)
        np.add(d, tmp, out=d)
        return np.sqrt(d, out=d)

    def _mask(self, min_suf_N: float | None, params: Mapping[str, float] | None) -> NDArray[np.bool_] | None:
        mask = None
        if min_suf_N is not None:
            mask = self.suf_min_N >= min_suf_N
            if not mask.any():
                raise NoMatch(f"no certified behaviour has a smallest SUF >= {min_suf_N} N "
                              f"(the largest is {np.nanmax(self.suf_min_N):.2f} N)")
        for name, value in (params or {}).items():
            if name not in self.params:
                raise LibraryError(f"the library does not vary {name!r}; it varies: "
                                   f"{', '.join(self.params) or 'no preset parameter'}")
            col = self.params[name]
            hit = np.isclose(col, float(value), rtol=1e-9, atol=1e-12)
            mask = hit if mask is None else mask & hit
            if not mask.any():
                available = ", ".join(f"{v:g}" for v in np.unique(col[np.isfinite(col)]))
                raise NoMatch(f"no certified behaviour with {name} = {value} (and the filters before it); "
                              f"values in the library: {available}")
        return mask

    def _match(self, i: int, distance_m: float) -> Match:
        params = {k: float(v[i]) for k, v in self.params.items() if np.isfinite(v[i])}
        return Match(self.ids[i], distance_m, float(self.x_m[i]), float(self.y_m[i]), float(self.yaw_deg[i]),
                     params, float(self.suf_min_N[i]), float(self.suf_mean_N[i]), self.directory / self.files[i])


def query_library(directory: str | os.PathLike, x_m: float, y_m: float, yaw_deg: float, **kwargs: Any) -> Match:
    """The certified behaviour of the library in ``directory`` nearest to the base pose (loads
    the index each call; keep a :class:`BehaviourLibrary` for repeated queries)."""
    return BehaviourLibrary.load(directory).nearest(x_m, y_m, yaw_deg, **kwargs)[0]
