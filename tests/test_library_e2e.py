"""`roloma batch` end to end with the real planner on a local Dask cluster: tiny wheel
instances (5 Hz, 1 s, a quarter turn; a few seconds each), checked against Pinocchio and a
fresh SUF analysis; an interrupted run resumed gives the same index."""

from __future__ import annotations

import numpy as np
import pytest

from roloma.__main__ import main
from roloma.library import BehaviourLibrary, IndexRow, LibraryStore, load_spec, run_batch
from roloma.suf import analyze_trajectory
from roloma.trajectory import load_trajectory

pytest.importorskip("distributed")

SPEC_TEXT = """\
name = "tiny_wheel"
preset = "wheel"
problem = 1
rate_hz = 5.0
[params]
duration_s = 1.0
sweep_deg = 90.0
center = [0.85, 0.0, 0.70]
radius_m = 0.15
[grid]
base_x_m = [-1.0, 0.0, 0.05]   # -1.0: the wheel is out of the arm's reach
"""
WHEEL_TOP = np.array([0.85, 0.0, 0.85])  # where the hand starts: the rim's top [m, world]


@pytest.fixture(scope="module")
def spec_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("spec") / "tiny_wheel.toml"
    path.write_text(SPEC_TEXT)
    return path


@pytest.fixture(scope="module")
def planned(spec_path, tmp_path_factory):
    """The library planned by the CLI on a 1-worker local cluster."""
    out = tmp_path_factory.mktemp("lib") / "a"
    code = main(["batch", str(spec_path), "--out", str(out), "--workers", "1", "--quiet"])
    assert code == 0
    return out


def _rows(directory) -> dict[str, IndexRow]:
    with LibraryStore.open(directory) as store:
        return store.rows()


def test_real_batch_rows_and_files(planned, robots) -> None:
    robot = robots["anymal_kinova"]
    rows = list(_rows(planned).values())
    assert [(r.base_x_m, r.status) for r in rows] == [(-1.0, "failed"), (0.0, "planned"), (0.05, "planned")]
    assert "Unreachable_Hand_Target" in rows[0].failure_reason and rows[0].file is None
    feet_xy = {}
    for row in rows[1:]:
        assert row.certificate_passed and row.solver_status == "Solve_Succeeded" and row.iterations > 0
        assert row.solve_time_s > 0 and row.suf_failed_knots == 0
        traj = load_trajectory(planned / row.file)
        assert traj.success and traj.certificate["passed"] and traj.problem == 1 and traj.n_knots == 6
        # an independent SUF analysis of the stored trajectory gives the index's numbers
        rho = analyze_trajectory(robot, traj, frames=[robot.hand]).frames[robot.hand].rho
        assert row.suf_min_N == pytest.approx(float(np.min(rho)), rel=1e-6)
        assert row.suf_mean_N == pytest.approx(float(np.mean(rho)), rel=1e-6)
        np.testing.assert_allclose(traj.extras[f"suf/{robot.hand}/rho"], rho, rtol=1e-6)
        # Pinocchio: the hand starts on the rim's top; the planted feet carry the base offset
        np.testing.assert_allclose(robot.frame_placement(traj.q[0], robot.hand).translation, WHEEL_TOP, atol=1e-4)
        feet_xy[row.base_x_m] = robot.foot_positions(traj.q[0])[:, :2]
    np.testing.assert_allclose(feet_xy[0.05] - feet_xy[0.0], np.tile([0.05, 0.0], (4, 1)), atol=1e-6)
    assert rows[1].worker == rows[2].worker  # one worker process, its model loaded once

    lib = BehaviourLibrary.load(planned)
    match = lib.nearest(0.04, 0.01, 2.0)[0]
    assert match.instance_id == rows[2].instance_id and match.suf_min_N == rows[2].suf_min_N


def test_interrupted_real_batch_resumes_to_the_same_index(planned, spec_path, tmp_path) -> None:
    from roloma.library.cluster import batch_client
    from roloma.library.worker import cached_robot_names

    spec = load_spec(spec_path)
    stop = []

    def ctrl_c_after_first_row(row: IndexRow) -> None:
        stop.append(row)
        raise KeyboardInterrupt

    with batch_client(workers=1) as client:
        first = run_batch(spec, tmp_path, client=client, progress=False, on_row=ctrl_c_after_first_row)
        assert first.interrupted and first.finished == 1 and len(_rows(tmp_path)) == 1
        resumed = run_batch(spec, tmp_path, client=client, progress=False)
        assert resumed.complete and (resumed.already, resumed.finished) == (1, 2)
        assert list(client.run(cached_robot_names).values()) == [["anymal_kinova"]]  # one model, cached
    a = {k: r.without_timing() for k, r in _rows(planned).items()}
    b = {k: r.without_timing() for k, r in _rows(tmp_path).items()}
    assert a.keys() == b.keys()
    for iid in a:
        for col, value in a[iid].items():
            if isinstance(value, float):
                assert b[iid][col] == pytest.approx(value, rel=1e-9), (iid, col)
            else:
                assert b[iid][col] == value, (iid, col)
