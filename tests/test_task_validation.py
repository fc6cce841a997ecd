"""Every bad task input of issue 17 ("task files" and the task side of "silently wrong") is
refused with a :class:`TaskError` that names the field, and the close matches of a misspelt
name; valid inputs still give the task they gave before (the presets' numbers are checked
against the values they were built from)."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from roloma.commands._writable import safe_name
from roloma.errors import TaskError
from roloma.planning.size import CoarseTaskWarning, PlanTooLarge, check_size, estimate_size
from roloma.task import load_task, preset_task, task_from_text
from roloma.task.presets import wheel

BASE = 'name = "t"\nduration_s = 2.0\nrate_hz = 10\n'
HOLD = '[[hand.segments]]\nkind = "hold"\nt_start = 0.0\nt_end = 2.0\n'


def _error(text: str) -> TaskError:
    with pytest.raises(TaskError) as err:
        task_from_text(text)
    assert "\n" not in str(err.value)
    return err.value


def _file(tmp_path: Path, data: bytes | str, suffix: str = ".toml") -> Path:
    path = tmp_path / f"task{suffix}"
    path.write_bytes(data if isinstance(data, bytes) else data.encode())
    return path


# ---------------------------------------------------------------- files that are not task texts
def test_binary_file(tmp_path: Path) -> None:
    with pytest.raises(TaskError, match="binary file") as err:
        load_task(_file(tmp_path, b"\x89HDF\r\n\x1a\n\x00\x00\x00\x00"))
    assert err.value.field == "file"


def test_non_utf8_file(tmp_path: Path) -> None:
    with pytest.raises(TaskError, match=r"not UTF-8 text \(byte 0xe9 at offset 11\)"):
        load_task(_file(tmp_path, b'name = "caf\xe9"\n'))


def test_yaml_python_tag_is_refused_not_run(tmp_path: Path) -> None:
    pytest.importorskip("yaml")
    marker = tmp_path / "ran"
    text = f'name: !!python/object/apply:os.system ["touch {marker}"]\n'
    with pytest.raises(TaskError, match="not valid YAML") as err:
        load_task(_file(tmp_path, text, ".yaml"))
    assert "\n" not in str(err.value) and not marker.exists()


def test_yaml_file_is_checked_like_toml(tmp_path: Path) -> None:
    pytest.importorskip("yaml")
    with pytest.raises(TaskError, match="must be true or false") as err:
        load_task(_file(tmp_path, "name: t\nfix_initial_configuration: 'no'\n", ".yaml"))
    assert err.value.field == "fix_initial_configuration"


# ---------------------------------------------------------------- a table where a value is expected, or the reverse
@pytest.mark.parametrize("text, field, message", [
    (BASE + "ground = 5\n", "ground", "must be a table, got a number 5"),
    (BASE + "stance = 3\n", "stance", "must be a table"),
    (BASE + "[hand]\nsegments = [1, 2]\n", "hand.segments[0]", "must be a table, got a number 1"),
    (BASE + "params = 5\n", "params", "must be a table"),
    ('preset = "wheel"\nparams = 5\n', "params", "must be a table"),
    (BASE + 'hand = "left"\n', "hand", "must be a table, got a string 'left'"),
    (BASE + "[ground]\nnormal = {x = 1}\n", "ground.normal", "must be a list of 3 numbers, got a table"),
    (BASE + "foot_positions = 1\n", "foot_positions", "must be a table"),
    (BASE + "[foot_positions]\nLF_FOOT = 1\n", "foot_positions.LF_FOOT", "must be a list"),
    (BASE + "[stance]\nLF_FOOT = [[0, 1, 2]]\n", "stance.LF_FOOT[0]", "must be a [t0, t1] pair"),
    (BASE + "[stance]\nLF_FOOT = [[true, 1]]\n", "stance.LF_FOOT[0]", "must be a number, got a boolean"),
    (BASE + "[hand]\nsegments = 5\n", "hand.segments", "must be a list"),
])
def test_wrong_shapes_of_tables(text: str, field: str, message: str) -> None:
    err = _error(text)
    assert err.field == field and message in str(err)


@pytest.mark.parametrize("rotation, message", [
    ('[["a", 0, 0], [0, 1, 0], [0, 0, 1]]', "component 0 is a string 'a'"),
    ("[[1, 0, 0], [0, 1], [0, 0, 1]]", "must have 3 components, got 2"),
    ("[[1, 0, 0], [0, 1, 0]]", "three rows of three numbers"),
    ("[[1, 0, 0], [0, 1, 0], [0, 0, -1]]", "determinant +1"),
    ("[[2, 0, 0], [0, 1, 0], [0, 0, 1]]", "orthonormal"),
])
def test_rotation_must_be_a_rotation_matrix(rotation: str, message: str) -> None:
    seg = HOLD.replace('t_end = 2.0\n', f't_end = 2.0\nposition = [0.8, 0, 0.6]\norientation = "fixed"\n'
                                         f'rotation = {rotation}\n')
    err = _error(BASE + seg)
    assert err.field.startswith("hand.segments[0].rotation") and message in str(err)


# ---------------------------------------------------------------- unknown keys name the table and the close matches
@pytest.mark.parametrize("text, field, suggestion, table", [
    (BASE + '[[hand.segments]]\nkind = "hold"\nt_start = 0.0\nt_end = 2.0\npositon = [0.8, 0, 0.6]\n',
     "hand.segments[0].positon", "'position'", "[[hand.segments]]"),
    (BASE + "[ground]\nnormall = [0, 0, 1]\n", "ground.normall", "'normal'", "[ground]"),
    (BASE + "[base]\nyaw = 90\n", "base.yaw", "'yaw_deg'", "[base]"),
    (BASE + "[hand]\nforces = [0, 0, 1]\n", "hand.forces", "'force'", "[hand]"),
    (BASE + "duration = 4\n", "duration", "'duration_s'", "the task file"),
    ('preset = "wheel"\n[params]\nradius = 0.2\n', "params.radius", "'radius_m'", "preset 'wheel'"),
])
def test_unknown_keys_list_close_matches(text: str, field: str, suggestion: str, table: str) -> None:
    err = _error(text)
    assert err.field == field
    assert f"did you mean {suggestion}" in str(err) and f"in {table}" in str(err)


def test_misspelt_preset_parameter_lists_the_valid_ones_not_a_signature() -> None:
    with pytest.raises(TaskError) as err:
        preset_task("wheel", radius=0.2)
    message = str(err.value)
    assert "got an unexpected keyword" not in message
    for name in ("center", "radius_m", "sweep_deg", "orientation", "base_xy", "rate_hz"):
        assert name in message
    with pytest.raises(TaskError, match=r"did you mean 'wheel'\?"):
        preset_task("wheell")


def test_a_key_with_no_effect_on_the_segment_kind_is_an_error() -> None:
    line = ('[[hand.segments]]\nkind = "line"\nt_start = 0.0\nt_end = 2.0\nstart = [0.8, 0, 0.6]\n'
            'end = [0.9, 0, 0.6]\nposition = [0.8, 0, 0.6]\n')
    err = _error(BASE + line)
    assert err.field == "hand.segments[0].position" and "has no effect on a 'line' segment" in str(err)
    free = HOLD + 'rotation = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n'
    assert "orientation 'free'" in str(_error(BASE + free))


# ---------------------------------------------------------------- types: booleans, numbers, vectors, strings
@pytest.mark.parametrize("line, field, message", [
    ('fix_initial_configuration = "no"', "fix_initial_configuration", "must be true or false, got a string 'no'"),
    ("fix_initial_configuration = 0", "fix_initial_configuration", "must be true or false, got a number 0"),
    ('friction_coefficient = "0.7"', "friction_coefficient", "must be a number, got a string"),
    ("friction_coefficient = true", "friction_coefficient", "must be a number, got a boolean"),
    ("friction_coefficient = nan", "friction_coefficient", "must be finite"),
    ("swing_height_m = -inf", "swing_height_m", "must be finite"),
    ("name = 5", "name", "must be a string, got a number 5"),
    ('name = "a\\u0000b"', "name", "control character '\\x00'"),
    ('name = "  "', "name", "must not be empty"),
    ('objective = "fastest"', "objective", "must be one of 'baseline', 'feasibility'"),
    ('objective = "feasibilty"', "objective", "did you mean 'feasibility'?"),
    ("robot = [1]", "robot", "must be a string"),
])
def test_top_level_types(line: str, field: str, message: str) -> None:
    err = _error(f'{line}\n' + BASE.replace('name = "t"\n', "") + ("" if line.startswith("name") else 'name = "t"\n'))
    assert err.field == field and message in str(err), str(err)


@pytest.mark.parametrize("table, message", [
    ("[hand]\nforce = [1, 2]\n", "must have 3 components, got 2"),
    ("[hand]\nforce = [1, 2, inf]\n", "must be finite"),
    ("[base]\nposition = [0, 0]\n", "must have 3 components"),
    ("[base]\nyaw_deg = [90]\n", "must be a number, got a list"),
])
def test_vectors_have_their_length_and_are_finite(table: str, message: str) -> None:
    assert message in str(_error(BASE + table))


# ---------------------------------------------------------------- ranges
def test_ground_normal_must_point_up() -> None:
    err = _error(BASE + "[ground]\nnormal = [0, 0, -1]\n")
    assert err.field == "ground.normal" and "must point up (z > 0)" in str(err)
    assert "must point up" in str(_error(BASE + "[ground]\nnormal = [1, 0, 0]\n"))
    assert "non-zero" in str(_error(BASE + "[ground]\nnormal = [0, 0, 0]\n"))
    tilted = task_from_text(BASE + "[ground]\nnormal = [-0.2, 0, 1]\n")  # normalised, as before
    assert tilted.ground_normal == pytest.approx(np.array([-0.2, 0, 1]) / math.hypot(0.2, 1), abs=1e-15)


def test_stance_interval_inside_the_horizon() -> None:
    err = _error(BASE + "[stance]\nLF_FOOT = [[-3, 0.5], [1.0, 2.0]]\n")
    assert err.field == "stance.LF_FOOT" and "outside the horizon [0, 2.0] s" in str(err)
    assert "outside the horizon" in str(_error(BASE + "[stance]\nLF_FOOT = [[0, 2.5]]\n"))


@pytest.mark.parametrize("intervals", ["[]", "[[0.31, 0.38]]"])  # 10 Hz: no knot in (0.3, 0.4)
def test_a_foot_never_in_stance_is_refused_before_the_transcription(intervals: str) -> None:
    err = _error(BASE + f"[stance]\nLF_FOOT = {intervals}\n")
    assert err.field == "stance.LF_FOOT" and "never in stance" in str(err)
    assert task_from_text(BASE + "[stance]\nLF_FOOT = [[0.3, 0.3]]\n")  # one knot (t = 0.3 s) is enough


@pytest.mark.parametrize("rate_hz, t0, t1", [(10, 0.3, 0.3), (10, 0.31, 0.39), (7, 0.0, 0.1), (50, 1.999, 2.0),
                                             (3, 0.34, 0.66), (3, 0.3333333333, 0.3333333334), (1000, 0.0005, 0.0009)])
def test_knot_in_interval_agrees_with_the_schedule(rate_hz: float, t0: float, t1: float) -> None:
    """The O(1) check that a stance interval holds a knot decides as the (M, feet) schedule does."""
    task = replace(task_from_text(BASE.replace("rate_hz = 10", f"rate_hz = {rate_hz}")), stance={"LF": [(t0, t1)]})
    assert task._has_knot_in(t0, t1) == bool(task.stance_schedule(["LF"])[:, 0].any())


def test_waypoint_times_inside_their_segment() -> None:
    seg = ('[[hand.segments]]\nkind = "waypoints"\nt_start = 0.0\nt_end = 1.0\n'
           'positions = [[0.8, 0, 0.6], [0.9, 0, 0.6]]\ntimes = [{}]\n')
    err = _error(BASE + seg.format("1.5, 1.9"))
    assert err.field == "hand.segments[0].times" and "outside the segment [0.0, 1.0] s" in str(err)
    assert "increasing" in str(_error(BASE + seg.format("0.5, 0.2")))
    assert "at least 2 items" in str(_error(BASE + seg.format("0.5")))
    ok = task_from_text(BASE + seg.format("0.0, 1.0"))
    assert ok.hand_segments[0].times.tolist() == [0.0, 1.0]


def test_segment_times_inside_the_horizon() -> None:
    assert "outside [0, 2.0]" in str(_error(BASE + HOLD.replace("t_end = 2.0", "t_end = 3.0") + "position = [1, 0, 1]\n"))


# ---------------------------------------------------------------- presets: parameters checked like task fields
@pytest.mark.parametrize("params, field, message", [
    (dict(orientation="sideways"), "params.orientation", "must be one of 'free', 'follow', 'axis'"),
    (dict(orientation="fixed"), "params.orientation", "must be one of"),
    (dict(radius_m=0), "params.radius_m", "must be positive, got 0.0"),
    (dict(radius_m=-1), "params.radius_m", "must be positive, got -1.0"),
    (dict(center=(0.85, 0.0)), "params.center", "must have 3 components, got 2"),
    (dict(center="middle"), "params.center", "must be a list of 3 numbers"),
    (dict(sweep_deg=math.nan), "params.sweep_deg", "must be finite"),
    (dict(sweep_deg="half"), "params.sweep_deg", "must be a number, got a string"),
    (dict(base_xy=(0, 0, 0)), "params.base_xy", "must have 2 components"),
    (dict(objective="robust"), "params.objective", "must be one of 'baseline', 'feasibility'"),
    (dict(rate_hz=True), "params.rate_hz", "must be a number, got a boolean"),
])
def test_preset_parameters_are_checked(params: dict, field: str, message: str) -> None:
    with pytest.raises(TaskError) as err:
        preset_task("wheel", **params)
    assert err.value.field == field and message in str(err.value), str(err.value)


def test_presets_called_directly_are_checked_too() -> None:
    with pytest.raises(TaskError, match="orientation"):
        wheel(orientation="sideways")


def test_checked_preset_parameters_build_the_same_task() -> None:
    """Checking passes the values through: the wheel's rim start is center + radius up, and the
    TOML route (lists) gives the same task as the Python one (tuples)."""
    task = preset_task("wheel", center=[0.8, 0.1, 0.7], radius_m=0.2, rate_hz=20)
    seg = task.hand_segments[0]
    assert seg.start.tolist() == [0.8, 0.1, 0.7 + 0.2] and task.n_knots == 81
    again = task_from_text('preset = "wheel"\n[params]\ncenter = [0.8, 0.1, 0.7]\nradius_m = 0.2\nrate_hz = 20\n')
    assert np.array_equal(again.hand_segments[0].start, seg.start) and again.params == task.params


@pytest.mark.parametrize("preset, params, field", [
    ("bucket", dict(step_length_m=1e-300), "gait.step_length_m"),
    ("bucket", dict(walk_back_m=1e300), "gait.step_length_m"),
    ("bucket", dict(swing_s=1e300), "rate_hz"),
    ("hind_foot_lift", dict(lift_start_s=-1.0), "params.lift_start_s"),
])
@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_extreme_preset_parameters_are_refused_quickly(preset: str, params: dict, field: str) -> None:
    """Refused with the field named, and without an overflow on the way (1e300 m of travel)."""
    with pytest.raises(TaskError) as err:
        preset_task(preset, **params)
    assert err.value.field == field


# ---------------------------------------------------------------- sizes and rates
def test_rate_with_too_many_knots_for_any_task() -> None:
    err = _error(BASE.replace("rate_hz = 10", "rate_hz = 1e300"))
    assert err.field == "rate_hz" and "at most 1e+09" in str(err)
    with pytest.raises(TaskError, match="need >= 3"):
        preset_task("wheel").with_rate(0.2)


def test_size_estimate_is_linear_in_the_knots_and_refused_above_the_limit() -> None:
    """The estimate reproduces the measured wheel at 25 Hz (7848 variables, Problem 1) and 100 kHz
    is refused with its estimate and the flag that lifts the limit."""
    assert estimate_size(preset_task("wheel", rate_hz=25)).variables == pytest.approx(7848, rel=1e-3)
    big = preset_task("wheel", rate_hz=100_000)
    with pytest.raises(PlanTooLarge) as err:
        check_size(big, 1, max_knots=2000)
    message = str(err.value)
    assert "400001 knots" in message and "variables" in message and "GB" in message and "--max-knots" in message
    assert check_size(big, 1, max_knots=500_000).knots == 400_001


def test_a_coarse_rate_warns() -> None:
    task = preset_task("wheel").with_rate(0.4)  # the 3-knot plan
    assert task.n_knots == 3
    with pytest.warns(CoarseTaskWarning, match="only 3 knots"):
        check_size(task, 1, max_knots=2000)


# ---------------------------------------------------------------- the task name picks the default output file
@pytest.mark.parametrize("name", ["../../../x", "/etc/passwd", "a/b\\c", "..", ".", "", " ", "x" * 500, "wheel\u00e9",
                                  "name\x00nul", "~root"])
def test_default_output_names_stay_in_their_folder(tmp_path: Path, name: str) -> None:
    stem = safe_name(name)
    path = tmp_path / "out" / f"{stem}_p1.h5"
    assert path.resolve().parent == (tmp_path / "out").resolve()
    assert stem and not stem.startswith(".") and len(stem) <= 100 and set(stem) <= set(
        "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789._-")
    assert safe_name("wheel") == "wheel" and safe_name("gate_ramp-2.5") == "gate_ramp-2.5"
