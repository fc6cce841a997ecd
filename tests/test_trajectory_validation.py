"""Bad trajectory files: one-line errors naming the field, never a traceback; loaded data
re-checked by the certificate (not the file's own verdict); a hypothesis fuzz of files."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from roloma.__main__ import main
from roloma.errors import RolomaError, TrajectoryFileError
from roloma.planning import PlanOptions, plan
from roloma.planning.recheck import TrajectoryNotCertified, checked_trajectory, recheck_trajectory
from roloma.suf.testing import static_trajectory
from roloma.task import preset_task
from roloma.trajectory import load_trajectory, save_trajectory

#: Examples of the trajectory-file fuzz in the default suite.
FUZZ_EXAMPLES = 500


@pytest.fixture(scope="module")
def planned(robot, tmp_path_factory) -> Path:
    """A planned, certified wheel trajectory (6 knots)."""
    result = plan(preset_task("wheel", rate_hz=5, duration_s=1.0), robot, PlanOptions())
    assert result.success
    return save_trajectory(result.trajectory, tmp_path_factory.mktemp("planned") / "wheel.h5")


@pytest.fixture()
def planned_copy(planned, tmp_path) -> Path:
    return Path(shutil.copy(planned, tmp_path / "wheel.h5"))


@pytest.fixture()
def static_file(robot, tmp_path) -> Path:
    """A hand-made trajectory (no task): standing still on static forces, 4 knots."""
    return save_trajectory(static_trajectory(robot, n_knots=4), tmp_path / "static.h5")


def _tamper(path: Path, edit) -> None:  # noqa: ANN001 - a function of the open file
    with h5py.File(path, "r+") as f:
        edit(f)


def _replace(name: str, data, **kw):  # noqa: ANN001, ANN202
    def edit(f) -> None:  # noqa: ANN001
        del f[name]
        f.create_dataset(name, data=data, **kw)
    return edit


def _group(name: str):  # noqa: ANN202
    def edit(f) -> None:  # noqa: ANN001
        del f[name]
        f.create_group(name)
    return edit


def _set_attr(name: str, value):  # noqa: ANN001, ANN202
    return lambda f: f.attrs.__setitem__(name, value)


def _set_item(name: str, index, value):  # noqa: ANN001, ANN202
    return lambda f: f[name].__setitem__(index, value)


BAD_FILES = [
    ("solver-not-json", _set_attr("solver", "{not json"), "attribute 'solver' is not valid JSON"),
    ("solver-not-object", _set_attr("solver", "[1, 2]"), "attribute 'solver' must be a JSON object"),
    ("certificate-deep", _set_attr("certificate", "[" * 20_000 + "]" * 20_000), "attribute 'certificate'"),
    ("problem-text", _set_attr("problem", "abc"), "attribute 'problem' must be one of [0, 1, 2, 3]"),
    ("problem-7", _set_attr("problem", 7), "attribute 'problem' must be one of"),
    ("mu-text", _set_attr("friction_coefficient", "abc"), "attribute 'friction_coefficient' must be a number"),
    ("mu-negative", _set_attr("friction_coefficient", -0.5), "'friction_coefficient' must be positive"),
    ("mu-nan", _set_attr("friction_coefficient", np.nan), "'friction_coefficient' must be positive"),
    ("mu-array", _set_attr("friction_coefficient", np.array([0.5, 0.6])), "'friction_coefficient' must be a number"),
    ("success-text", _set_attr("success", "yes"), "attribute 'success' must be a boolean"),
    ("robot-number", _set_attr("robot", 5), "attribute 'robot' must be text"),
    ("task-bad-utf8", _set_attr("task", np.bytes_(b"\xff\xfe")), "attribute 'task' is not valid UTF-8"),
    ("schema-version-text", _set_attr("schema_version", "two"), "attribute 'schema_version'"),
    ("schema-array", _set_attr("schema", np.array([1, 2])), "not a roloma trajectory"),
    ("q-strings", _replace("q_mrp", np.array([["a"] * 3] * 2, dtype=object), dtype=h5py.string_dtype()),
     "'q_mrp' has dtype object, expected real numbers"),
    ("tau-group", _group("tau"), "'tau' is a group, expected a dataset"),
    ("t-group", _group("t"), "'t' is a group, expected a dataset"),
    ("foot-frames-group", _group("foot_frames"), "'foot_frames' is a group"),
    ("tau-missing", lambda f: f.__delitem__("tau"), "dataset 'tau' is missing"),
    ("tau-shape", _replace("tau", np.zeros((3, 5))), "'tau' has shape (3, 5)"),
    ("q-shape", _replace("q_mrp", np.zeros((4, 3))), "'q' has shape (4, 3)"),
    ("t-matrix", _replace("t", np.zeros((4, 2))), "'t' must be a vector"),
    ("t-decreasing", _replace("t", np.array([0.0, 0.02, 0.01, 0.03])), "'t' must be strictly increasing"),
    ("forces-inf", _set_item("contact_forces", (1, 2, 2), np.inf), "'contact_forces' contains NaN or infinite"),
    ("v-nan", _set_item("v", (0, 0), np.nan), "'v' contains NaN or infinite"),
    ("schedule-floats", _replace("contact_schedule", np.full((4, 4), 0.5)), "'contact_schedule' must be booleans"),
    ("schedule-2", _replace("contact_schedule", np.full((4, 4), 2)), "'contact_schedule' must be booleans"),
    ("foot-frames-numbers", _replace("foot_frames", np.arange(4.0)),
     "'foot_frames' has dtype float64, expected strings"),
    ("hand-frame-list", _replace("hand_frame", ["a", "b"], dtype=h5py.string_dtype()),
     "'hand_frame' has 1 dimension(s), expected 0"),
    ("joint-names-utf8", _replace("joint_names", np.array([b"\xff"] * 18)), "'joint_names' is not valid UTF-8"),
    ("normals-zero", _replace("contact_normals", np.zeros((4, 3))), "'contact_normals'"),
    ("normals-complex", _replace("contact_normals", np.ones((4, 3)) * 1j), "'contact_normals' has dtype complex128"),
]


@pytest.mark.parametrize("edit, message", [c[1:] for c in BAD_FILES], ids=[c[0] for c in BAD_FILES])
def test_bad_files_one_line_naming_the_field(static_file, edit, message, capsys) -> None:
    _tamper(static_file, edit)
    with pytest.raises(TrajectoryFileError) as info:
        load_trajectory(static_file)
    assert message in str(info.value) and str(static_file) in str(info.value)
    assert "\n" not in str(info.value)
    # the CLI: exit 2, one line on stderr, no traceback, in every command that reads files
    for argv in (["analyze", str(static_file)], ["report", str(static_file), "--out", str(static_file.parent / "r")],
                 ["simulate", str(static_file), "--out", str(static_file.parent / "s")]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"roloma {argv[0]}: error:") and message in err, err
        assert err.count("\n") == 1 and "Traceback" not in err


def test_a_certified_plan_passes_its_re_check_with_the_stored_numbers(planned, robot) -> None:
    """The re-check recomputes the planner's own certificate: the same groups, the same values
    (independent of the stored verdict, which it never reads)."""
    checked = checked_trajectory(planned)
    assert checked.recheck.passed and checked.recheck.targets == "task" and checked.warnings == []
    stored = checked.trajectory.certificate["violations"]
    again = checked.recheck.certificate.violations
    for name, value in stored.items():
        if name in again:
            assert again[name] == pytest.approx(value, rel=1e-9, abs=1e-15), name
    assert again["task/schedule"] == 0.0 and again["task/knots"] == 0.0


def test_a_huge_coordinate_at_one_knot_is_refused(planned_copy, capsys) -> None:
    _tamper(planned_copy, _set_item("q_mrp", (2, 0), 1e300))
    for argv in (["analyze", str(planned_copy)], ["report", str(planned_copy), "--out", str(planned_copy.parent / "r")],
                 ["simulate", str(planned_copy), "--out", str(planned_copy.parent / "s")]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "certificate re-computed on the file's data fails" in err and "integration" in err, err
        assert err.count("\n") == 1 and "--trust-file" in err
    report_dir = planned_copy.parent / "r"
    assert not report_dir.exists() or not any(report_dir.rglob("*"))  # refused before writing anything


def test_an_all_swing_schedule_is_refused_or_flagged(planned_copy, robot, capsys) -> None:
    _tamper(planned_copy, _replace("contact_schedule", np.zeros((6, 4), bool)))
    traj = load_trajectory(planned_copy)
    failures = recheck_trajectory(traj, robot).failures()
    assert "swing force" in failures and "task/schedule" in failures
    for argv in (["analyze", str(planned_copy)], ["simulate", str(planned_copy), "--out", str(planned_copy.parent)]):
        assert main(argv) == 2
        assert "swing force" in capsys.readouterr().err
    with pytest.raises(TrajectoryNotCertified, match="the file says success = true"):
        checked_trajectory(planned_copy)
    flagged = checked_trajectory(planned_copy, trust=True)
    assert any("used anyway (--trust-file)" in w for w in flagged.warnings)


def test_a_hand_made_file_is_checked_against_itself(static_file, robot) -> None:
    assert checked_trajectory(static_file).recheck.targets == "trajectory"
    traj = load_trajectory(static_file)
    traj.contact_schedule[:] = False  # all swing, forces still there
    assert "swing force" in recheck_trajectory(traj, robot).failures()
    traj = load_trajectory(static_file)
    traj.contact_forces[:] = 0.0
    traj.contact_schedule[:] = False  # all swing, no forces: gravity is not balanced
    assert "dynamics/base" in recheck_trajectory(traj, robot).failures()
    traj = load_trajectory(static_file)
    traj.tau = 1.01 * traj.tau
    assert "dynamics/joints" in recheck_trajectory(traj, robot).failures()
    traj = load_trajectory(static_file)
    traj.q[2:, 0] += 0.01  # the base jumps 1 cm with zero velocity, and the feet slide with it
    failures = recheck_trajectory(traj, robot).failures()
    assert "integration" in failures and "contact" in failures


def test_file_data_must_agree_with_the_task(planned_copy, robot) -> None:
    _tamper(planned_copy, _set_attr("friction_coefficient", 0.9))
    assert "task/friction" in recheck_trajectory(load_trajectory(planned_copy), robot).failures()
    _tamper(planned_copy, _set_attr("task", 'name = "x"\nnot toml ['))
    recheck = recheck_trajectory(load_trajectory(planned_copy), robot)
    assert not recheck.passed and "task" in recheck.failures() and "cannot be used" in recheck.notes[0]


def test_simulate_knot_out_of_range_lists_the_valid_range(planned, tmp_path, capsys) -> None:
    for knot in ("999", "-1", "5"):
        assert main(["simulate", str(planned), "--push", "--knot", knot, "--out", str(tmp_path)]) == 2
        err = capsys.readouterr().err
        assert f"--knot {knot} is out of range" in err and "knots 0 to 4" in err and err.count("\n") == 1


# ---------------------------------------------------------------------- fuzz

OWNED = ("t", "q", "q_mrp", "v", "tau", "contact_forces", "hand_force", "contact_schedule", "contact_normals",
         "foot_frames", "hand_frame", "joint_names")
ATTRS = ("schema", "schema_version", "robot", "urdf_sha256", "friction_coefficient", "task", "problem", "solver",
         "certificate", "success", "data_sha256")

def _cast(data: np.ndarray, kind: str) -> np.ndarray:
    with np.errstate(all="ignore"):
        return data.astype(kind)


_numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64), st.integers(-3, 3),
                     st.sampled_from([1e300, -1e300, 0.0]))
_arrays = st.builds(
    lambda shape, fill, kind: _cast(np.full(shape, fill), kind),
    st.lists(st.integers(0, 5), max_size=3).map(tuple), st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(["f8", "f4", "i8", "bool", "c16"]),
)
_attr_values = st.one_of(st.text(max_size=20), _numbers, st.booleans(), st.binary(max_size=8).map(np.bytes_),
                         st.lists(st.floats(width=32), min_size=1, max_size=3).map(np.array),
                         st.sampled_from(['{"a": 1}', "[]", "{", "null", '"text"', "0"]))
_mutation = st.one_of(
    st.tuples(st.just("delete"), st.sampled_from(OWNED)),
    st.tuples(st.just("group"), st.sampled_from(OWNED)),
    st.tuples(st.just("array"), st.sampled_from(OWNED), _arrays),
    st.tuples(st.just("strings"), st.sampled_from(OWNED), st.lists(st.text(max_size=5), max_size=4)),
    st.tuples(st.just("element"), st.sampled_from(("t", "q_mrp", "v", "tau", "contact_forces", "hand_force",
                                                    "contact_normals")), st.integers(0, 10**6), _numbers),
    st.tuples(st.just("attr"), st.sampled_from(ATTRS), _attr_values),
    st.tuples(st.just("del-attr"), st.sampled_from(ATTRS)),
)


def _mutate(f, mutation) -> None:  # noqa: ANN001
    kind, name, *rest = mutation
    if kind in ("delete", "group", "array", "strings") and name in f:
        del f[name]
    if kind == "group":
        f.create_group(name)
    elif kind == "array":
        f.create_dataset(name, data=rest[0])
    elif kind == "strings":
        f.create_dataset(name, data=np.array(rest[0], dtype=object), dtype=h5py.string_dtype())
    elif kind == "element" and name in f:
        data = f[name][()]
        if data.size:
            data.reshape(-1)[rest[0] % data.size] = rest[1]
            f[name][...] = data
    elif kind == "attr":
        f.attrs[name] = rest[0]
    elif kind == "del-attr" and name in f.attrs:
        del f.attrs[name]


@pytest.fixture(scope="module")
def template(robots, tmp_path_factory) -> bytes:
    path = save_trajectory(static_trajectory(robots["anymal_kinova"], n_knots=3),
                           tmp_path_factory.mktemp("fuzz") / "template.h5")
    return path.read_bytes()


@settings(max_examples=FUZZ_EXAMPLES, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(mutations=st.lists(_mutation, min_size=1, max_size=3))
def test_fuzzed_trajectory_files_load_or_fail_with_the_files_error(template, robot, tmp_path, mutations) -> None:
    path = tmp_path / "fuzz.h5"
    path.write_bytes(template)
    with h5py.File(path, "r+") as f:
        for m in mutations:
            try:
                _mutate(f, m)
            except (TypeError, ValueError, OSError):  # h5py cannot store that value: not a test case
                pass
    try:
        traj = load_trajectory(path)
    except TrajectoryFileError as exc:
        assert "\n" not in str(exc)
        event("refused by the reader")
        return
    # accepted: what the reader returns is valid, and the re-check answers with a verdict
    traj.validate()
    assert math.isfinite(traj.friction_coefficient) and traj.friction_coefficient > 0
    assert traj.problem in (0, 1, 2, 3) and isinstance(traj.solver, dict) and isinstance(traj.certificate, dict)
    assert all(np.isfinite(a).all() for a in (traj.t, traj.q, traj.v, traj.tau, traj.contact_forces))
    try:
        recheck = recheck_trajectory(traj, robot)
    except RolomaError:
        event("loaded, refused by the re-check's robot match")
        return
    event(f"loaded, re-check {'passed' if recheck.passed else 'failed'}")
    huge = any(m[0] == "element" and m[1] != "contact_normals" and isinstance(m[3], float) and abs(m[3]) > 1e100
               for m in mutations)  # (a normal is normalized: its length does not matter)
    if huge:
        assert not recheck.passed  # a 1e300 anywhere in the motion, torques or forces never passes
    json.dumps(recheck.certificate.as_dict())


def test_fuzz_template_is_valid(template, robot, tmp_path) -> None:
    path = tmp_path / "t.h5"
    path.write_bytes(template)
    assert recheck_trajectory(load_trajectory(path), robot).passed
