"""The task text format has one writer and one reader: every preset and every example file
written and read back equals itself field by field; older trajectory texts still read; the
bucket's task object renders; and the task layer loads nothing of the robot model."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from roloma.nlp.scenario import resolve
from roloma.task import PRESETS, HandSegment, Task, crawl_gait, load_task, preset_task, task_from_text, task_to_text

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

#: Non-default parameters per preset, so the round trip also covers moved bases and options.
VARIANTS: dict[str, dict[str, Any]] = {
    "wheel": dict(base_xy=(0.03, -0.02), base_yaw_deg=7.0, orientation="follow", rate_hz=20),
    "lever": dict(length_m=0.3, start_deg=30.0, orientation="axis"),
    "hind_foot_lift": dict(foot="LF_FOOT", lift_start_s=1.0),
    "pick_up": dict(target=(0.7, 0.1, 0.2)),
    "bucket": dict(walk_back_m=0.37, step_length_m=0.1, rate_hz=10),
    "gate_ramp": dict(pitch_deg=-7.5),
    "reach": dict(foot_box_m=0.05),
    "two_hand_wheel": dict(radius_m=0.4, sweep_deg=20.0, second_hand="arm_right_7_link"),
}


def _same(a: Any, b: Any, where: str) -> None:
    """``a`` equals ``b``: arrays exactly (NaN placeholders equal), containers element-wise."""
    if isinstance(a, (Task, HandSegment)):
        assert type(a) is type(b), where
        for f in dataclasses.fields(a):
            _same(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
    elif isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        assert np.asarray(a).shape == np.asarray(b).shape, where
        assert np.array_equal(a, b, equal_nan=True), f"{where}: {a} != {b}"
    elif isinstance(a, Mapping):
        assert isinstance(b, Mapping) and list(a) == list(b), f"{where}: keys {list(a)} != {list(b)}"
        for k in a:
            _same(a[k], b[k], f"{where}[{k!r}]")
    elif isinstance(a, (list, tuple)):
        assert isinstance(b, (list, tuple)) and len(a) == len(b), f"{where}: {a} != {b}"
        for i, (x, y) in enumerate(zip(a, b)):
            _same(x, y, f"{where}[{i}]")
    else:
        assert type(a) is type(b) or {type(a), type(b)} <= {int, float, np.float64}, f"{where}: {a!r} vs {b!r}"
        assert a == b, f"{where}: {a!r} != {b!r}"


def _round_trip(task: Task) -> None:
    text = task_to_text(task)
    again = task_from_text(text)
    _same(task, again, task.name)
    assert task_to_text(again) == text  # the writer is a fixed point of the reader


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_every_preset_written_and_read_back_equals_itself(name: str) -> None:
    _round_trip(preset_task(name))
    _round_trip(preset_task(name, **VARIANTS[name]))


@pytest.mark.parametrize("path", sorted(EXAMPLES.glob("*.toml")), ids=lambda p: p.stem)
def test_every_example_file_written_and_read_back_equals_itself(path: Path) -> None:
    _round_trip(load_task(path))


def test_the_text_is_plain_toml_with_every_field() -> None:
    task = preset_task("pick_up", rate_hz=20)
    data = tomllib.loads(task_to_text(task))  # an independent reader
    assert data["rate_hz"] == 20.0 and data["duration_s"] == task.duration_s
    seg = data["hand"]["segments"][0]
    assert seg["kind"] == "waypoints" and seg["times"] == [0.0, 2.0, 4.0]
    assert np.isnan(seg["positions"][0]).all() and seg["positions"][1] == [0.75, 0.0, 0.15]  # nan: the start
    assert "preset" not in data  # the text is the task itself, not a recipe
    assert data["params"] == {"target": [0.75, 0.0, 0.15], "reach_s": 2.0}


def test_bucket_feet_resolve_to_the_crawl_of_the_nominal_stance(robot) -> None:
    """The bucket preset steps by offsets (no robot model in the task layer); resolved on the
    robot they give, bit for bit, the crawl of the stance Pinocchio puts the feet in."""
    for params in ({}, VARIANTS["bucket"]):
        task = preset_task("bucket", **params)
        sc = resolve(task, robot)
        feet = dict(zip(robot.feet, robot.foot_positions(robot.q_nominal)))
        gait = crawl_gait(feet, (-params.get("walk_back_m", 0.24), 0.0), 0.0,
                          step_length_m=params.get("step_length_m", 0.25), swing_s=0.6, shift_s=0.4,
                          start_s=0.4, end_s=0.4)
        assert gait.duration_s == task.duration_s and gait.stance == dict(task.stance)
        for i, foot in enumerate(robot.feet):
            stance = ~np.isnan(sc.foot_targets[:, i, 0])
            phases = np.unique(sc.foot_targets[stance, i], axis=0)
            expected = np.unique(np.vstack([feet[foot][None], *gait.foot_positions[foot]]), axis=0)
            assert np.array_equal(phases, expected), foot
        again = resolve(task_from_text(task_to_text(task)), robot)
        assert np.array_equal(again.foot_targets, sc.foot_targets, equal_nan=True)


#: The task text a bucket trajectory carried before the one writer (scalars, the preset and its
#: parameters, some as NumPy reprs): its duration is not a parameter of the preset.
LEGACY_BUCKET = """# task bucket
name = "bucket"
preset = "bucket"
robot = "anymal_kinova"
duration_s = 4.4
rate_hz = 10.0
friction_coefficient = 0.7
objective = "baseline"
[params]
handle_start = [np.float64(0.85), np.float64(0.0), np.float64(0.6)]
pull_m = 0.5
walk_back_m = 0.24
rope_force_n = 10.8
step_length_m = 0.25
swing_s = 0.6
shift_s = 0.4
start_s = 0.4
end_s = 0.4
swing_height_m = 0.05
"""


def test_a_legacy_bucket_text_reads_as_the_preset() -> None:
    _same(preset_task("bucket", rate_hz=10), task_from_text(LEGACY_BUCKET), "bucket")


def test_a_bucket_trajectory_renders_its_task_object(robot) -> None:
    from roloma.viz import task_object

    for text in (task_to_text(preset_task("bucket", rate_hz=10)), LEGACY_BUCKET):
        obj = task_object(text)  # raised TaskError (duration_s given to the preset) before
        assert obj.kind == "none" and obj.center.shape == (3,)
    pytest.importorskip("meshcat")
    from roloma.suf.testing import static_trajectory
    from roloma.viz import animation_html

    traj = static_trajectory(robot, n_knots=4, dt_s=0.1)
    traj.task_text = LEGACY_BUCKET
    assert "<html" in animation_html(robot, traj).lower()


#: Modules of layers above the task layer (and the libraries only they need).
ABOVE_TASK = ("roloma.robot", "roloma.symbolic", "roloma.checks", "roloma.nlp", "roloma.suf",
              "roloma.trajectory", "roloma.certificate", "roloma.solve", "roloma.planning",
              "roloma.sim", "roloma.viz", "roloma.library", "roloma.commands", "pinocchio")


def test_the_task_layer_loads_no_robot_model() -> None:
    """In a fresh interpreter: import roloma.task, build every preset (the bucket's crawl
    too), write and read each; no module of a higher layer, nor Pinocchio, is loaded."""
    code = (
        "import json, sys\n"
        "from roloma.task import PRESETS, preset_task, task_from_text, task_to_text\n"
        "for name in PRESETS: task_from_text(task_to_text(preset_task(name)))\n"
        "print(json.dumps(sorted(sys.modules)))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    loaded = json.loads(out.stdout)
    bad = [m for m in loaded if any(m == p or m.startswith(p + ".") for p in ABOVE_TASK)]
    assert not bad, f"roloma.task loaded {bad}"
    assert "roloma.task.presets" in loaded
