"""What each preset takes: its parameters, their defaults and units (``roloma presets``).

Read from the preset functions themselves (:data:`roloma.task.presets.PRESETS`, their keyword
parameters and docstrings), so the list cannot fall behind the code. A unit comes from the
parameter's name (``_m`` metres, ``_deg`` degrees, ``_s`` seconds, ``_hz`` hertz, ``_N``
newtons) or, for the points and offsets that carry none, from :data:`NAMED_UNITS`.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass
from typing import Any

from ..errors import TaskError
from .presets import PRESETS

#: Unit of a parameter by the suffix of its name (checked case-sensitively, then lower-case).
SUFFIX_UNITS: dict[str, str] = {"_m": "m", "_deg": "deg", "_s": "s", "_hz": "Hz", "_N": "N", "_n": "N"}

#: Units of parameters whose names carry none.
NAMED_UNITS: dict[str, str] = {
    "center": "m, world", "pivot": "m, world", "target": "m, world", "hinge": "m, world",
    "handle_start": "m, world", "base_xy": "m, world",
}


@dataclass(frozen=True)
class PresetParameter:
    """One keyword parameter of a preset: name, default value, unit ("" if none)."""

    name: str
    default: Any
    unit: str


def parameter_unit(name: str) -> str:
    """The unit a parameter's name implies ("" if it implies none)."""
    if name in NAMED_UNITS:
        return NAMED_UNITS[name]
    for suffix, unit in SUFFIX_UNITS.items():
        if name.endswith(suffix):
            return unit
    return ""


def preset_parameters(name: str) -> tuple[PresetParameter, ...]:
    """The keyword parameters of preset ``name`` in signature order; unknown names list the
    known presets."""
    if name not in PRESETS:
        raise TaskError("preset", f"unknown preset {name!r}; known presets: {', '.join(sorted(PRESETS))}")
    sig = inspect.signature(PRESETS[name])
    return tuple(PresetParameter(p.name, p.default, parameter_unit(p.name)) for p in sig.parameters.values()
                 if p.kind is inspect.Parameter.KEYWORD_ONLY)


def preset_summary(name: str) -> str:
    """The first sentence of the preset's docstring (what the task is), without markup."""
    doc = inspect.getdoc(PRESETS[name]) or ""
    first = " ".join(doc.split("\n\n")[0].split()).replace("``", "")
    return first.split(". ")[0].rstrip(".")


def format_preset(name: str, line_width: int = 96) -> str:
    """A preset's summary and its parameters (name, default, unit) as aligned text lines."""
    import textwrap

    params = preset_parameters(name)
    shown = [_show(p.default) for p in params]
    width = max(len(p.name) for p in params)
    width_default = max(len(s) for s in shown)
    lines = [textwrap.fill(f"{name}: {preset_summary(name)}", line_width, subsequent_indent="    ")]
    for p, default in zip(params, shown):
        unit = f"[{p.unit}]" if p.unit else ""
        lines.append(f"  {p.name:<{width}}  {default:<{width_default}}  {unit}".rstrip())
    return "\n".join(lines)


def _show(value: Any) -> str:
    if isinstance(value, tuple):
        return "[" + ", ".join(_show(v) for v in value) + "]"
    if isinstance(value, str):
        return f'"{value}"'
    return repr(value)
