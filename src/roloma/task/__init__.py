"""What the robot must do, without the robot: task specifications and their text format.

Modules: :mod:`.spec` (:class:`Task`, :class:`HandSegment`, validation), :mod:`.io` (the one
TOML writer and reader), :mod:`.presets` (the paper's tasks by name), :mod:`.gait` (contact
schedules for stepping). Nothing here imports the robot model, the transcription or anything
above them; a task is resolved against a robot in :func:`roloma.nlp.scenario.resolve`.
"""

from __future__ import annotations

from .gait import CRAWL_ORDER, Gait, Step, crawl_gait, crawl_offsets, insert_step
from .io import KNOWN_FIELDS, load_task, task_from_dict, task_from_text, task_to_text
from .presets import BUCKET_ROPE_N, PRESETS, preset_task, ramp_normal
from .spec import ORIENTATION_MODES, OBJECTIVES, SEGMENT_KINDS, HandSegment, HandTarget, Task, min_jerk

__all__ = [
    "BUCKET_ROPE_N", "CRAWL_ORDER", "Gait", "HandSegment", "HandTarget", "KNOWN_FIELDS", "OBJECTIVES",
    "ORIENTATION_MODES", "PRESETS", "SEGMENT_KINDS", "Step", "Task", "crawl_gait", "crawl_offsets",
    "insert_step", "load_task", "min_jerk", "preset_task", "ramp_normal", "task_from_dict",
    "task_from_text", "task_to_text",
]
