"""Task specification: presets, TOML files, and the errors bad input gets."""

from __future__ import annotations

from pathlib import Path

import hypothesis.strategies as st
import numpy as np
import pytest
from hypothesis import given, settings

from roloma.errors import FrameNotFound, TaskError
from roloma.nlp.scenario import resolve
from roloma.robot import load_robot
from roloma.task import (PRESETS, HandSegment, Task, load_task, min_jerk, preset_task, task_from_text,
                         task_to_text)

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_min_jerk_profile() -> None:
    s = np.linspace(0, 1, 101)
    y = min_jerk(s)
    assert y[0] == 0 and y[-1] == pytest.approx(1.0)
    dy = np.gradient(y, s)
    assert abs(dy[0]) < 1e-3 and abs(dy[-1]) < 1e-3  # zero speed at both ends
    assert dy.max() == pytest.approx(1.875, rel=1e-3)  # known peak speed of min-jerk


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_presets_and_example_files_agree(name: str, robots) -> None:
    from_file = load_task(EXAMPLES / f"{name}.toml")
    direct = preset_task(name)
    assert from_file.name == direct.name
    assert from_file.n_knots == direct.n_knots
    robot = robots["anymal_kinova"] if direct.robot == "anymal_kinova" else load_robot(direct.robot)
    a, b = resolve(from_file, robot).hand_targets, resolve(direct, robot).hand_targets
    assert len(a) == len(b)
    assert all(np.allclose(x.position, y.position, equal_nan=True) for x, y in zip(a, b))


def test_wheel_targets_follow_the_rim(robots) -> None:
    task = preset_task("wheel", rate_hz=20)
    sc = resolve(task, robots["anymal_kinova"])
    c = np.array(task.params["center"])
    radii = [np.linalg.norm(t.position - c) for t in sc.hand_targets]
    assert np.allclose(radii, task.params["radius_m"], atol=1e-12)
    # all targets in the wheel plane (normal along +x)
    assert np.allclose([t.position[0] for t in sc.hand_targets], c[0])
    # clockwise as seen by the robot (looking along +x): from the top toward the robot's right (-y)
    quarter = [t for t in sc.hand_targets if t.position[1] < -0.1]
    assert quarter and quarter[0].knot < len(sc.hand_targets) // 2
    # a full revolution: the last target is back at the start, and the last two coincide
    assert np.allclose(sc.hand_targets[-1].position, sc.hand_targets[0].position, atol=1e-12)
    assert np.allclose(sc.hand_targets[-1].position, sc.hand_targets[-2].position)


def test_custom_task_file(robots) -> None:
    task = load_task(EXAMPLES / "custom_reach.toml")
    sc = resolve(task, robots["anymal_kinova"])
    lf = robots["anymal_kinova"].feet.index("LF_FOOT")
    assert not sc.schedule[:, lf].all() and sc.schedule[0, lf] and sc.schedule[-1, lf]
    mid = [c for c in sc.clearances if c.height_m > 0]
    assert len(mid) == 1 and mid[0].height_m == pytest.approx(0.04)
    assert all(c.height_m == 0.0 for c in sc.clearances if c is not mid[0])  # above ground elsewhere
    assert sc.hand_targets[0].position == pytest.approx([0.90, 0.0, 0.85])


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "task.toml"
    p.write_text(text)
    return p


BASE = 'name = "t"\nduration_s = 2.0\nrate_hz = 10\n'


@pytest.mark.parametrize(
    "text, field",
    [
        ('name = "t"\nduration_s = -1.0\n', "duration_s"),
        (BASE + "color = 3\n", "color"),
        (BASE + 'objective = "fastest"\n', "objective"),
        (BASE + "friction_coefficient = 0\n", "friction_coefficient"),
        (BASE + '[[hand.segments]]\nkind = "line"\nt_start = 0.0\nt_end = 1.0\nstart = [0, 0, nan]\nend = [1, 0, 0]\n', "hand.segments[0].start"),
        (BASE + '[[hand.segments]]\nkind = "spiral"\nt_start = 0.0\nt_end = 1.0\n', "hand.segments[0].kind"),
        (BASE + '[[hand.segments]]\nkind = "arc"\nt_start = 0.0\nt_end = 1.0\nstart = [0, 0, 1]\n', "hand.segments[0].center"),
        (BASE + "[stance]\nLF_FOOT = [[1.0, 0.5]]\n", "stance.LF_FOOT[0]"),
    ],
)
def test_bad_task_files_name_the_field(tmp_path: Path, text: str, field: str) -> None:
    with pytest.raises(TaskError) as err:
        load_task(_write(tmp_path, text))
    assert err.value.field == field
    assert field in str(err.value)


def test_invalid_toml_is_reported(tmp_path: Path) -> None:
    with pytest.raises(TaskError, match="not valid TOML"):
        load_task(_write(tmp_path, "name = \n"))


def test_unknown_foot_lists_valid_feet(tmp_path: Path, robots) -> None:
    task = load_task(_write(tmp_path, BASE + "[stance]\nLF_TOE = [[0.0, 1.0]]\n"))
    with pytest.raises(FrameNotFound) as err:
        resolve(task, robots["anymal_kinova"])
    assert "LF_FOOT" in str(err.value) and "LF_TOE" in str(err.value)


def test_schedule_without_feet_on_the_ground_is_rejected(tmp_path: Path, robots) -> None:
    stance = "".join(f"{f} = [[0.0, 0.8], [1.2, 2.0]]\n" for f in robots["anymal_kinova"].feet)
    task = load_task(_write(tmp_path, BASE + "[stance]\n" + stance))
    with pytest.raises(TaskError, match="at least one"):
        resolve(task, robots["anymal_kinova"])


def test_unknown_preset_lists_presets() -> None:
    with pytest.raises(TaskError, match="wheel"):
        preset_task("valve")
    with pytest.raises(TaskError, match="params"):
        preset_task("wheel", diameter=3)


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_task_text_in_trajectory_files_rebuilds_the_task(name: str, robots) -> None:
    task = preset_task(name, rate_hz=20)
    again = task_from_text(task_to_text(task))
    assert again.params == task.params and again.n_knots == task.n_knots
    robot = robots["anymal_kinova"] if task.robot == "anymal_kinova" else load_robot(task.robot)
    a, b = resolve(task, robot).hand_targets, resolve(again, robot).hand_targets
    assert all(np.allclose(x.position, y.position) for x, y in zip(a, b))


def test_task_text_keeps_the_base_pose_relative_to_the_object() -> None:
    task = preset_task("wheel", base_xy=(0.03, -0.02), base_yaw_deg=7.0, rate_hz=10)
    again = task_from_text(task_to_text(task))
    assert again.base_yaw_deg == pytest.approx(7.0)
    assert again.base_position[:2] == pytest.approx([0.03, -0.02])


@settings(max_examples=300, deadline=None, database=None)
@given(duration=st.floats(0.5, 8.0), rate=st.floats(5.0, 200.0), kind=st.sampled_from(["line", "arc", "waypoints"]))
def test_a_path_to_the_horizon_rests_over_the_last_interval(duration: float, rate: float, kind: str) -> None:
    """With ``v_M = 0`` the step gives ``q_M = q_{M-1}``, so a path that ends at the horizon
    arrives one interval early: the last two knots' targets are the same bit for bit (1 ulp
    apart, as the bucket's were at 10 and 50 Hz, they are two linearly dependent rows that the
    stage-wise form cannot drop), for any duration and rate."""
    start, end = np.array([0.8, 0.1, 0.6]), np.array([0.5, -0.1, 0.5])
    seg = {"line": HandSegment(kind="line", t_start=0.0, t_end=duration, start=start, end=end),
           "arc": HandSegment(kind="arc", t_start=0.0, t_end=duration, start=start, center=end,
                              axis=np.array([1.0, 0.0, 0.0]), sweep_deg=90.0),
           "waypoints": HandSegment(kind="waypoints", t_start=0.0, t_end=duration, positions=np.array([start, end]),
                                    times=np.array([0.0, duration]))}[kind]
    task = Task(name="rest", robot="anymal_kinova", duration_s=duration, rate_hz=rate, hand_segments=(seg,))
    if task.n_knots < 3:
        return
    targets = task.hand_targets()
    assert [t.knot for t in targets] == list(range(task.n_knots))
    assert np.array_equal(targets[-1].position, targets[-2].position)
    assert np.array_equal(targets[-1].position, seg.position_at(duration, None))  # the end, exactly


@pytest.mark.parametrize("rate", [10, 25, 50, 100])
def test_bucket_rests_over_its_last_interval(rate: int) -> None:
    """The bucket's pull ends at the horizon: its last two targets are the same bit for bit at
    every rate of the convergence matrix (at 10 and 50 Hz they were 1.1e-16 m apart)."""
    targets = preset_task("bucket", rate_hz=rate).hand_targets()
    assert np.array_equal(targets[-1].position, targets[-2].position)
