"""Property-based tests of the task reader (hypothesis): generated task files -- valid ones
with a value replaced by one of another type, a non-finite number, a wrong shape, a key
deleted or an unknown key added, free TOML texts, raw bytes, and random preset parameters --
give either a valid :class:`Task` or a one-line :class:`TaskError`, never another exception.

A task that is accepted must be valid by itself: it validates again, and its text
(:func:`task_to_text`) reads back to the same text. Where the mutation makes the input wrong
for sure (an unknown key in a checked table, a value of another kind than the field's, a
non-finite number where no placeholder is allowed), acceptance is a failure ("silently wrong").
"""

from __future__ import annotations

import math
import os
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import hypothesis.strategies as st
from hypothesis import HealthCheck, given, settings

from roloma.errors import TaskError
from roloma.task import PRESETS, Task, load_task, preset_task, task_from_dict, task_from_text, task_to_text
from roloma.task.presets import preset_parameters

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

#: Examples per property: five properties, at least 500 generated task inputs each
#: (``ROLOMA_FUZZ_EXAMPLES`` sets another count for a longer run).
FUZZ = settings(max_examples=int(os.environ.get("ROLOMA_FUZZ_EXAMPLES", "500")), deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])


def _documents() -> list[dict[str, Any]]:
    """Valid task documents: every preset's full text, the example task files, a preset file."""
    docs = [tomllib.loads(task_to_text(preset_task(name))) for name in sorted(PRESETS)]
    docs += [tomllib.loads(p.read_text()) for p in sorted(EXAMPLES.glob("*.toml"))]
    docs.append({"preset": "wheel", "params": {"radius_m": 0.12, "orientation": "follow"}, "rate_hz": 20})
    docs.append({"preset": "bucket", "params": {"walk_back_m": 0.3, "step_length_m": 0.15}})
    for doc in docs:
        task_from_dict(doc)  # each one is valid
    return docs


DOCUMENTS = _documents()

#: Tables whose keys are names chosen by the user (feet), or free-form (params without a preset).
FREE_KEYS = ("stance", "foot_positions", "foot_offsets")
#: Fields where NaN is a placeholder for a value the robot fills in.
NAN_ALLOWED = (".base.position", ".positions")

scalars = st.one_of(
    st.booleans(),
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 1e-300, 1e300, math.inf, -math.inf, math.nan, 1, 0.5]),
    st.text(max_size=8),
    st.sampled_from(["", "no", "yes", "true", "wheel", "hold", "arc", "axis", "LF_FOOT", "../x", "a\x00b"]),
)
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=6), inner, max_size=3)), max_leaves=10)


def _kind(value: Any) -> str:
    if isinstance(value, Mapping):
        return "table"
    if isinstance(value, list):
        return "list"
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, (int, float)):
        return "number"
    return type(value).__name__


def _nonfinite(value: Any) -> bool:
    if isinstance(value, float):
        return not math.isfinite(value)
    if isinstance(value, list):
        return any(_nonfinite(v) for v in value)
    return False


def _accepts(doc: dict[str, Any]) -> Task | None:
    """The task ``doc`` describes, or None for a TaskError (one line); other exceptions fail."""
    try:
        task = task_from_dict(doc)
    except TaskError as exc:
        assert "\n" not in str(exc) and str(exc)
        return None
    assert isinstance(task, Task)
    task.validate()
    text = task_to_text(task)
    assert task_to_text(task_from_text(text)) == text
    return task


@st.composite
def mutated(draw: st.DrawFn) -> tuple[dict[str, Any], str, str, bool]:
    """A valid document with one mutation: (document, path, operation, certainly wrong)."""
    doc = _copy(draw(st.sampled_from(DOCUMENTS)))
    preset = doc.get("preset")
    node: Any = doc
    path, parent_key, free_values = "", "", False
    while True:  # descend into a random table or list
        keys = list(node) if isinstance(node, dict) else list(range(len(node)))
        key = draw(st.sampled_from(keys))
        child = node[key]
        if not isinstance(child, (dict, list)) or not child or draw(st.booleans()):
            break
        free_values = free_values or (key == "params" and preset is None)
        node, parent_key = child, key
        path = f"{path}.{key}" if isinstance(key, str) else f"{path}[{key}]"
    ops = ["replace", "delete", "add"] if isinstance(node, dict) else ["replace", "delete"]
    op = draw(st.sampled_from(ops))
    if op == "add":
        name = draw(st.one_of(st.text(min_size=1, max_size=8), st.sampled_from(["positon", "yaw", "normall", "kindd"])))
        if name in node:
            return doc, path, "noop", False
        node[name] = draw(values)
        if parent_key == "params":  # a preset's parameters are checked by name; other params are free-form
            wrong = preset is not None and name not in preset_parameters(preset)
        else:
            wrong = not free_values and parent_key not in FREE_KEYS
        return doc, f"{path}.{name}", "add", wrong
    key = draw(st.sampled_from(list(node) if isinstance(node, dict) else range(len(node))))
    where = f"{path}.{key}" if isinstance(key, str) else f"{path}[{key}]"
    old = node[key]
    if op == "delete":
        del node[key]
        required = (key in ("kind", "t_start", "t_end") and "segments" in path) or (where == ".name" and preset is None)
        return doc, where, "delete", required
    new = draw(values)
    node[key] = new
    placeholder = isinstance(new, float) and math.isnan(new) and any(p in where for p in NAN_ALLOWED)
    wrong = not free_values and (_kind(old) != _kind(new)
                                 or (_kind(new) == "number" and _nonfinite(new) and not placeholder))
    return doc, where, "replace", wrong


def _copy(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _copy(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_copy(v) for v in value]
    return value


@FUZZ
@given(mutated())
def test_mutated_task_documents(case: tuple[dict[str, Any], str, str, bool]) -> None:
    doc, where, op, wrong = case
    task = _accepts(doc)
    assert not (wrong and task is not None), f"{op} at {where!r} was accepted: {doc}"


@FUZZ
@given(st.dictionaries(st.sampled_from(sorted({k for d in DOCUMENTS for k in d} | {"junk"})), values, max_size=8))
def test_generated_top_level_tables(doc: dict[str, Any]) -> None:
    _accepts(doc)


_lines = st.lists(st.one_of(
    st.builds(lambda k, v: f"{k} = {v}", st.sampled_from(["name", "rate_hz", "duration_s", "preset", "robot",
                                                          "fix_initial_configuration", "x"]),
              st.sampled_from(['"t"', '"wheel"', "5", "0", "-1", "nan", "inf", "true", '"no"', "[1, 2]", "{a = 1}",
                               "1e400", '"\\u0000"', "[[0, 1]]"])),
    st.sampled_from(["[ground]", "normal = [0, 0, -1]", "[base]", "yaw = 90", "[hand]", "[[hand.segments]]",
                     'kind = "hold"', "t_start = 0", "t_end = 1", "[stance]", "LF_FOOT = [[-3, 0.5]]", "[params]",
                     "radius_m = 0", 'orientation = "sideways"', "[foot_positions]", "LF_FOOT = [[1, 2, 3]]",
                     "segments = [1, 2]", "= =", "[[", "\x00"]),
    st.text(max_size=20)), max_size=12)


@FUZZ
@given(_lines)
def test_generated_task_texts(lines: list[str]) -> None:
    try:
        task = task_from_text("\n".join(lines) + "\n")
    except TaskError as exc:
        assert "\n" not in str(exc)
    else:
        assert task_to_text(task_from_text(task_to_text(task))) == task_to_text(task)


@FUZZ
@given(st.binary(max_size=64), st.sampled_from([".toml", ".yaml"]))
def test_generated_bytes_as_task_files(tmp_path_factory, data: bytes, suffix: str) -> None:  # noqa: ANN001
    path = tmp_path_factory.mktemp("fuzz", numbered=True) / f"t{suffix}"
    path.write_bytes(data)
    try:
        load_task(path)
    except TaskError as exc:
        assert "\n" not in str(exc)


@FUZZ
@given(st.sampled_from(sorted(PRESETS)), st.data())
def test_generated_preset_parameters(name: str, data: st.DataObject) -> None:
    names = sorted(preset_parameters(name)) + ["radius", "junk"]
    params = data.draw(st.dictionaries(st.sampled_from(names), values, max_size=3))
    try:
        task = preset_task(name, **params)
    except TaskError as exc:
        assert "\n" not in str(exc)
    else:
        task.validate()
        assert set(params) <= set(preset_parameters(name))
