"""Instances and their sampling for batch specs: a grid of axis values or a seeded random
sample, with the canonical (rounded) values that instance ids are computed from (see
:mod:`roloma.library.spec`)."""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from .errors import SpecError


def canonical_float(value: float) -> float:
    """``value`` rounded to 12 significant digits, with -0.0 made 0.0."""
    return float(f"{float(value):.12g}") + 0.0


def _canonical(value: Any) -> Any:
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, (int, float)):
        return canonical_float(value) if isinstance(value, float) else int(value)
    if isinstance(value, Mapping):
        return {str(k): _canonical(v) for k, v in sorted(value.items())}
    if isinstance(value, Sequence):
        return [_canonical(v) for v in value]
    if hasattr(value, "tolist"):  # numpy arrays and scalars
        return _canonical(value.tolist())
    raise SpecError("params", f"value {value!r} of type {type(value).__name__} cannot be stored")


def _json(data: Any) -> str:
    return json.dumps(data, sort_keys=True, separators=(",", ":"))


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SpecError(where, f"must be a number, got {value!r}")
    if not math.isfinite(float(value)):
        raise SpecError(where, f"must be finite, got {value}")
    return canonical_float(value)


@dataclass(frozen=True)
class Instance:
    """One instance of a spec: a base pose and the values of the varying preset parameters.

    Attributes:
        ordinal: Position in the spec's instance list (grid order or sample index).
        instance_id: Deterministic id (see the module docstring).
        base_x_m, base_y_m: Base position relative to the task object [m].
        base_yaw_deg: Base yaw relative to the task object [deg].
        params: The varying preset parameters, ``(name, value)`` sorted by name.
    """

    ordinal: int
    instance_id: str
    base_x_m: float
    base_y_m: float
    base_yaw_deg: float
    params: tuple[tuple[str, float], ...] = ()

    @property
    def params_dict(self) -> dict[str, float]:
        return dict(self.params)


@dataclass(frozen=True)
class GridSampling:
    """Every combination of the axes' values; axes in canonical order (base axes, then
    parameters by name), the last axis varying fastest."""

    axes: tuple[tuple[str, tuple[float, ...]], ...]

    def points(self) -> list[dict[str, float]]:
        names = [name for name, _ in self.axes]
        return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*(vals for _, vals in self.axes))]

    def as_dict(self) -> dict[str, Any]:
        return {"grid": {name: list(vals) for name, vals in self.axes}}


@dataclass(frozen=True)
class RandomSampling:
    """``n`` points uniform in ``bounds`` (``(axis, (low, high))``), drawn from ``seed``."""

    n: int
    seed: int
    bounds: tuple[tuple[str, tuple[float, float]], ...]

    def points(self) -> list[dict[str, float]]:
        out = []
        for i in range(self.n):
            point = {}
            for name, (low, high) in self.bounds:
                point[name] = canonical_float(low + (high - low) * uniform(self.seed, i, name))
            out.append(point)
        return out

    def as_dict(self) -> dict[str, Any]:
        return {"random": {"n": self.n, "seed": self.seed, "bounds": {k: list(v) for k, v in self.bounds}}}


def uniform(seed: int, index: int, axis: str) -> float:
    """A number in [0, 1) from SHA-256 of ``(seed, index, axis)`` (platform independent)."""
    digest = hashlib.sha256(f"roloma-library/{seed}/{index}/{axis}".encode()).digest()
    return int.from_bytes(digest[:8], "big") / 2.0**64
