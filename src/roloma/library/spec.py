"""Batch specs: one task preset, its fixed parameters, a problem, a rate and a set of instances.

A spec is a TOML file::

    name = "wheel_front"        # optional label (default: the file's stem); not hashed
    preset = "wheel"            # a preset of roloma.task.PRESETS
    problem = 1                 # 1 (baseline / feasibility) or 3 (robust, maximizes the SUF)
    rate_hz = 10.0              # knots per second [Hz]
    max_iter = 500              # optional IPOPT iteration limit
    objective = "baseline"      # optional (Problem 1's objective)

    [plan]                      # optional: any option of roloma.planning.PlanOptions but problem
    smoothness = 0.01           # (suf_objective, smoothness, regularization, cone_form, ...)
    [plan.solver]               # and of roloma.solve.SolverOptions but max_iter
    max_wall_time_s = 300.0

    [params]                    # fixed preset parameters
    duration_s = 2.0

    [grid]                      # every combination of the axes' values ...
    base_x_m = [-0.05, 0.0, 0.05]                       # a list,
    base_y_m = { start = -0.05, stop = 0.05, num = 3 }  # a linspace (both ends included)
    base_yaw_deg = 0.0                                  # or one value
    radius_m = [0.12, 0.15]                             # any numeric preset parameter

    # ... or a seeded random sample, uniform in the bounds:
    # [random]
    # n = 20
    # seed = 1
    # [random.bounds]
    # base_x_m = [-0.1, 0.1]
    # base_yaw_deg = [-20.0, 20.0]

Axes ``base_x_m``, ``base_y_m`` [m] and ``base_yaw_deg`` [deg] are the robot's base pose
relative to the task object (the preset's ``base_xy`` and ``base_yaw_deg``); an axis not given
is 0. Every other axis is a preset keyword whose default is a number.

Values are rounded to 12 significant digits, so a linspace's last-bit noise does not change
an instance's identity. An instance id (``<preset>-<16 hex digits>``) is the SHA-256 of the
preset, the problem, the rate, the objective and every preset parameter of the instance: the
same instance always gets the same id. The random sample draws the value of axis ``a`` of
instance ``i`` from SHA-256 of ``(seed, i, a)``, so it is the same on every platform and
NumPy version. The spec's hash (:attr:`BatchSpec.sha256`) covers everything but the name.
"""

from __future__ import annotations

import hashlib
import inspect
import itertools
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

from ..errors import RolomaError
from .errors import SpecError
from .sampling import (GridSampling, Instance, RandomSampling, _canonical, _json, _number, canonical_float,
                       uniform)

#: Version of the spec's canonical form (part of its hash).
SPEC_FORMAT = 1

#: The base pose axes: position [m] and yaw [deg] of the base relative to the task object.
BASE_AXES = ("base_x_m", "base_y_m", "base_yaw_deg")

#: The largest number of instances one spec may define.
MAX_INSTANCES = 1_000_000

#: Preset keywords the spec sets itself (from ``rate_hz``, ``objective`` and the base axes).
_RESERVED = ("base_xy", "base_yaw_deg", "rate_hz", "objective")
_TOP_KEYS = ("name", "preset", "problem", "rate_hz", "objective", "max_iter", "plan", "params", "grid", "random")


@dataclass(frozen=True)
class BatchSpec:
    """A validated batch spec (see the module docstring for the file format).

    Attributes:
        name: Label (not part of the hash).
        preset: Task preset name.
        problem: NLP problem, 1 or 3.
        rate_hz: Knots per second [Hz].
        sampling: The instance set.
        params: Fixed preset parameters (canonical values).
        objective: Problem 1's objective, or None for the preset's.
        max_iter: IPOPT iteration limit.
        plan: The ``[plan]`` table: further :class:`~roloma.planning.PlanOptions` (canonical
            values; hashed only when not empty, so older libraries keep their ids).
    """

    name: str
    preset: str
    problem: int
    rate_hz: float
    sampling: GridSampling | RandomSampling
    params: Mapping[str, Any] = field(default_factory=dict)
    objective: str | None = None
    max_iter: int = 500
    plan: Mapping[str, Any] = field(default_factory=dict)

    def plan_options(self, progress: bool = False):  # noqa: ANN201 - roloma.planning.PlanOptions
        """The :class:`~roloma.planning.PlanOptions` of every instance (raises
        :class:`SpecError` naming the field for a bad option)."""
        from ..errors import RolomaError
        from ..planning import PlanOptions

        values = {k: v for k, v in self.plan.items() if k != "solver"}
        solver = {**dict(self.plan.get("solver", {})), "max_iter": self.max_iter, "progress": progress}
        try:
            return PlanOptions.from_dict({**values, "problem": self.problem, "solver": solver}, where="[plan]")
        except RolomaError as exc:
            raise SpecError("plan", str(exc)) from None

    def as_dict(self) -> dict[str, Any]:
        """The canonical form (everything but the name), as hashed and stored in the index."""
        out: dict[str, Any] = {
            "format": SPEC_FORMAT, "preset": self.preset, "problem": self.problem,
            "rate_hz": self.rate_hz, "objective": self.objective, "max_iter": self.max_iter,
            "params": _canonical(dict(self.params)),
        }
        if self.plan:
            out["plan"] = _canonical(dict(self.plan))
        out.update(self.sampling.as_dict())
        return out

    @property
    def sha256(self) -> str:
        return hashlib.sha256(_json(self.as_dict()).encode()).hexdigest()

    @cached_property
    def supports_base_pose(self) -> bool:
        return "base_xy" in _preset_parameters(self.preset)

    def instances(self) -> list[Instance]:
        """Every instance, in order; ids are unique (a repeated grid value is an error)."""
        out = []
        seen: dict[str, int] = {}
        for ordinal, point in enumerate(self.sampling.points()):
            params = tuple(sorted((k, v) for k, v in point.items() if k not in BASE_AXES))
            inst = Instance(
                ordinal=ordinal, instance_id="",
                base_x_m=point.get("base_x_m", 0.0), base_y_m=point.get("base_y_m", 0.0),
                base_yaw_deg=point.get("base_yaw_deg", 0.0), params=params,
            )
            iid = self.instance_id(inst)
            if iid in seen:
                raise SpecError("grid", f"instances {seen[iid]} and {ordinal} are the same ({point}); "
                                        f"remove the repeated value")
            seen[iid] = ordinal
            out.append(Instance(ordinal, iid, inst.base_x_m, inst.base_y_m, inst.base_yaw_deg, params))
        return out

    def preset_kwargs(self, inst: Instance) -> dict[str, Any]:
        """The keyword arguments of :func:`roloma.task.preset_task` for ``inst``."""
        kwargs: dict[str, Any] = dict(self.params)
        kwargs.update(inst.params)
        kwargs["rate_hz"] = self.rate_hz
        if self.supports_base_pose:
            kwargs["base_xy"] = (inst.base_x_m, inst.base_y_m)
            kwargs["base_yaw_deg"] = inst.base_yaw_deg
        if self.objective is not None:
            kwargs["objective"] = self.objective
        return kwargs

    def instance_id(self, inst: Instance) -> str:
        kwargs = self.preset_kwargs(inst)
        kwargs.pop("rate_hz")
        kwargs.pop("objective", None)
        if "base_xy" in kwargs:
            kwargs["base_xy"] = list(kwargs["base_xy"])
        key = {"preset": self.preset, "problem": self.problem, "rate_hz": self.rate_hz,
               "objective": self.objective, "params": _canonical(kwargs)}
        if self.plan:
            key["plan"] = _canonical(dict(self.plan))
        return f"{self.preset}-{hashlib.sha256(_json(key).encode()).hexdigest()[:16]}"

    def task(self, inst: Instance):  # noqa: ANN201 - roloma.task.Task
        """The task of ``inst`` (raises :class:`roloma.errors.TaskError` for bad values)."""
        from ..task import preset_task

        return preset_task(self.preset, **self.preset_kwargs(inst))


def _preset_parameters(preset: str) -> dict[str, inspect.Parameter]:
    from ..task import PRESETS

    if preset not in PRESETS:
        raise SpecError("preset", f"unknown preset {preset!r}; known presets: {', '.join(sorted(PRESETS))}")
    return dict(inspect.signature(PRESETS[preset]).parameters)


def _axis_length(value: Any, where: str) -> int:
    """How many values an axis has, without building them (a range's ``num`` is checked here,
    so that a huge one is refused before anything is allocated)."""
    if isinstance(value, Mapping):
        extra = set(value) - {"start", "stop", "num"}
        if extra or not {"start", "stop", "num"} <= set(value):
            raise SpecError(where, f"a range needs exactly start, stop and num; got {sorted(map(str, value))}")
        num = value["num"]
        if isinstance(num, bool) or not isinstance(num, int) or num < 1:
            raise SpecError(f"{where}.num", f"must be a positive integer, got {num!r}")
        if num > MAX_INSTANCES:
            raise SpecError(f"{where}.num", f"{num} values; a spec defines at most {MAX_INSTANCES} instances")
        return num
    if isinstance(value, (list, tuple)):
        if not value:
            raise SpecError(where, "must not be empty")
        return len(value)
    return 1


def _axis_values(value: Any, where: str) -> tuple[float, ...]:
    if isinstance(value, Mapping):
        num = _axis_length(value, where)
        start, stop = _number(value["start"], f"{where}.start"), _number(value["stop"], f"{where}.stop")
        if num == 1:
            return (start,)
        return tuple(canonical_float(start + (stop - start) * i / (num - 1)) for i in range(num))
    if isinstance(value, (list, tuple)):
        if not value:
            raise SpecError(where, "must not be empty")
        return tuple(_number(v, f"{where}[{i}]") for i, v in enumerate(value))
    return (_number(value, where),)


def _check_axis(name: str, preset: str, params: Mapping[str, inspect.Parameter], fixed: Mapping[str, Any],
                where: str) -> None:
    if name in BASE_AXES:
        if "base_xy" not in params:
            varying = sorted(k for k, p in params.items() if _is_numeric(p) and k not in _RESERVED)
            raise SpecError(where, f"preset {preset!r} has no base pose (base_xy); its numeric "
                                   f"parameters are: {', '.join(varying)}")
        return
    if name in _RESERVED or name not in params:
        valid = sorted(set(BASE_AXES) | {k for k, p in params.items() if _is_numeric(p) and k not in _RESERVED})
        raise SpecError(where, f"unknown axis {name!r} for preset {preset!r}; valid axes are: {', '.join(valid)}")
    if not _is_numeric(params[name]):
        raise SpecError(where, f"preset parameter {name!r} is not a number (default "
                               f"{params[name].default!r}); only numeric parameters can vary")
    if name in fixed:
        raise SpecError(where, f"{name!r} is both fixed in [params] and varied")


def _is_numeric(p: inspect.Parameter) -> bool:
    d = p.default
    return not isinstance(d, bool) and isinstance(d, (int, float))


def _table(value: Any, where: str) -> dict[str, Any]:
    """``value`` as a table (a TOML table / mapping with string keys), or a SpecError."""
    if not isinstance(value, Mapping) or not all(isinstance(k, str) for k in value):
        raise SpecError(where, f"must be a table, got {type(value).__name__} {value!r:.60}")
    return dict(value)


def _check_fixed_value(key: str, value: Any, param: inspect.Parameter) -> None:
    """A fixed preset parameter has the type of the preset's default (number, boolean, text,
    or a vector of numbers of the default's length)."""
    default, where = param.default, f"params.{key}"
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise SpecError(where, f"must be true or false (like the default {default}), got {value!r}")
    elif isinstance(default, (int, float)):
        _number(value, where)
    elif isinstance(default, str):
        if not isinstance(value, str):
            raise SpecError(where, f"must be text (like the default {default!r}), got {value!r}")
    elif isinstance(default, (tuple, list)):
        if not isinstance(value, (list, tuple)) or len(value) != len(default):
            raise SpecError(where, f"must be a list of {len(default)} numbers (like the default {list(default)}), "
                                   f"got {value!r}")
        for i, v in enumerate(value):
            _number(v, f"{where}[{i}]")


def spec_from_dict(data: Mapping[str, Any], name: str = "library") -> BatchSpec:
    """Validate a parsed spec (see the module docstring); errors name the field."""
    data = _table(data, "spec")
    for key in data:
        if key not in _TOP_KEYS:
            raise SpecError(key, f"unknown field; known fields are: {', '.join(_TOP_KEYS)}")
    if "preset" not in data:
        raise SpecError("preset", "is required")
    if not isinstance(data["preset"], str):
        raise SpecError("preset", f"must be a preset name (text), got {data['preset']!r}")
    preset = data["preset"]
    if not isinstance(data.get("name", name), str):
        raise SpecError("name", f"must be text, got {data['name']!r}")
    params_sig = _preset_parameters(preset)
    problem = data.get("problem", 1)
    if problem not in (1, 3) or isinstance(problem, bool):
        raise SpecError("problem", f"must be 1 or 3, got {problem!r}")
    if "rate_hz" not in data:
        raise SpecError("rate_hz", "is required (knots per second [Hz])")
    rate_hz = _number(data["rate_hz"], "rate_hz")
    if rate_hz <= 0:
        raise SpecError("rate_hz", f"must be positive, got {rate_hz}")
    max_iter = data.get("max_iter", 500)
    if isinstance(max_iter, bool) or not isinstance(max_iter, int) or max_iter < 1:
        raise SpecError("max_iter", f"must be a positive integer, got {max_iter!r}")
    plan = _table(data.get("plan", {}), "plan")
    if "problem" in plan or "max_iter" in _table(plan.get("solver", {}), "plan.solver"):
        raise SpecError("plan", "must be a table of plan options; problem and max_iter are top-level fields")
    objective = data.get("objective")
    if objective is not None and "objective" not in params_sig:
        raise SpecError("objective", f"preset {preset!r} has no objective parameter")
    if objective is not None and not isinstance(objective, str):
        raise SpecError("objective", f"must be an objective name (text), got {objective!r}")
    fixed = _table(data.get("params", {}), "params")
    for key in fixed:
        if key in _RESERVED:
            raise SpecError(f"params.{key}", "is set by the spec itself (rate_hz, objective, base axes)")
        if key not in params_sig:
            raise SpecError(f"params.{key}", f"unknown parameter of preset {preset!r}; its parameters are: "
                                             f"{', '.join(k for k in params_sig if k not in _RESERVED)}")
        _check_fixed_value(key, fixed[key], params_sig[key])
    if ("grid" in data) == ("random" in data):
        raise SpecError("grid", "give exactly one of [grid] and [random]")
    sampling: GridSampling | RandomSampling
    if "grid" in data:
        grid = _table(data["grid"], "grid")
        if not grid:
            raise SpecError("grid", "needs at least one axis")
        for axis in grid:
            _check_axis(axis, preset, params_sig, fixed, f"grid.{axis}")
        count = math.prod(_axis_length(grid[axis], f"grid.{axis}") for axis in grid)  # before building any
        if count > MAX_INSTANCES:
            raise SpecError("grid", f"defines {count} instances; at most {MAX_INSTANCES}")
        axes = tuple((axis, _axis_values(grid[axis], f"grid.{axis}")) for axis in _axis_order(grid))
        sampling = GridSampling(axes)
    else:
        rnd = _table(data["random"], "random")
        for key in rnd:
            if key not in ("n", "seed", "bounds"):
                raise SpecError(f"random.{key}", "unknown field; known fields are: n, seed, bounds")
        n, seed = rnd.get("n"), rnd.get("seed")
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_INSTANCES:
            raise SpecError("random.n", f"must be an integer in [1, {MAX_INSTANCES}], got {n!r}")
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise SpecError("random.seed", f"must be an integer, got {seed!r}")
        bounds_d = _table(rnd.get("bounds", {}), "random.bounds")
        if not bounds_d:
            raise SpecError("random.bounds", "needs at least one axis = [low, high]")
        bounds = []
        for axis in _axis_order(bounds_d):
            where = f"random.bounds.{axis}"
            _check_axis(axis, preset, params_sig, fixed, where)
            pair = bounds_d[axis]
            if not isinstance(pair, (list, tuple)) or len(pair) != 2:
                raise SpecError(where, f"must be [low, high], got {pair!r}")
            low, high = _number(pair[0], f"{where}[0]"), _number(pair[1], f"{where}[1]")
            if high < low:
                raise SpecError(where, f"low {low} > high {high}")
            bounds.append((axis, (low, high)))
        sampling = RandomSampling(n, seed, tuple(bounds))
    spec = BatchSpec(
        name=str(data.get("name", name)), preset=preset, problem=int(problem), rate_hz=rate_hz,
        sampling=sampling, params=_canonical(fixed), objective=None if objective is None else str(objective),
        max_iter=max_iter, plan=_canonical(dict(plan)),
    )
    spec.plan_options()  # bad options fail here, before anything is planned
    try:
        spec.task(spec.instances()[0])  # bad parameter values fail here, not on the workers
    except SpecError:
        raise
    except RolomaError as exc:
        raise SpecError("params", f"the first instance's task is invalid: {exc}") from None
    except (TypeError, ValueError, ArithmeticError) as exc:  # a preset that does not check its arguments
        raise SpecError("params", f"the first instance's task cannot be built: {type(exc).__name__}: {exc}") from None
    return spec


def _axis_order(axes: Mapping[str, Any]) -> list[str]:
    return [a for a in BASE_AXES if a in axes] + sorted(a for a in axes if a not in BASE_AXES)


def load_spec(path: str | Path) -> BatchSpec:
    """Read and validate a spec from a TOML file."""
    p = Path(path)
    if not p.is_file():
        raise SpecError("file", f"spec file not found: {p}")
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib
    try:
        data = tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise SpecError("file", f"{p.name} is not valid TOML: {exc}") from None
    return spec_from_dict(data, name=p.stem)
