"""Batch runs with a fake planner: resume after an interruption, failures, crashes between the
file and the row, an idempotent task function, and a Dask worker killed mid-batch."""

from __future__ import annotations

import os
import signal
import sqlite3
import time

import pytest

from roloma.errors import RolomaError
from roloma.library import (
    IndexRow, InstanceJob, LibraryStore, plan_instance, run_batch, spec_from_dict,
)
from roloma.library.testing import FakePlanner
from roloma.trajectory import load_trajectory

SPEC = spec_from_dict({
    "preset": "wheel", "rate_hz": 5, "params": {"duration_s": 1.0},
    "grid": {"base_x_m": [0.0, 0.05, 0.1], "base_yaw_deg": [-10.0, 10.0]},
})


def _rows(directory) -> dict[str, IndexRow]:
    with LibraryStore.open(directory) as store:
        return store.rows()


def _comparable(directory) -> dict[str, dict]:
    return {iid: row.without_timing() for iid, row in _rows(directory).items()}


def _stop_after(k: int):
    seen = []

    def hook(row: IndexRow) -> None:
        seen.append(row.instance_id)
        if len(seen) >= k:
            raise KeyboardInterrupt  # what Ctrl-C raises in the client

    return hook


def test_interrupted_run_resumed_gives_the_same_index(tmp_path) -> None:
    fail = frozenset({SPEC.instances()[4].instance_id})
    full = run_batch(SPEC, tmp_path / "a", workers=0, planner=FakePlanner(fail_ids=fail), progress=False)
    assert full.complete and (full.planned, full.failed) == (5, 1)

    first = run_batch(SPEC, tmp_path / "b", workers=0, planner=FakePlanner(fail_ids=fail), progress=False,
                      on_row=_stop_after(2))
    assert first.interrupted and first.finished == 2 and first.remaining == 4 and not first.complete
    assert len(_rows(tmp_path / "b")) == 2
    resumed = run_batch(SPEC, tmp_path / "b", workers=0, planner=FakePlanner(fail_ids=fail), progress=False)
    assert (resumed.already, resumed.submitted, resumed.finished) == (2, 4, 4) and resumed.complete
    assert _comparable(tmp_path / "a") == _comparable(tmp_path / "b")
    assert [r.ordinal for r in _rows(tmp_path / "b").values()] == list(range(6))
    again = run_batch(SPEC, tmp_path / "b", workers=0, planner=FakePlanner(), progress=False)
    assert (again.already, again.submitted) == (6, 0)


def test_failed_instances_are_kept_until_retry_failed(tmp_path) -> None:
    fail_id = SPEC.instances()[1].instance_id
    run_batch(SPEC, tmp_path, workers=0, planner=FakePlanner(fail_ids=frozenset({fail_id})), progress=False)
    row = _rows(tmp_path)[fail_id]
    assert row.status == "failed" and row.file is None
    assert row.failure_reason == "fake failure (FakePlanner.fail_ids)" and row.certificate_passed is False
    assert not (tmp_path / "trajectories" / f"{fail_id}.h5").exists()
    plain = run_batch(SPEC, tmp_path, workers=0, planner=FakePlanner(), progress=False)
    assert plain.submitted == 0 and _rows(tmp_path)[fail_id].status == "failed"
    retry = run_batch(SPEC, tmp_path, workers=0, planner=FakePlanner(), progress=False, retry_failed=True)
    assert (retry.submitted, retry.planned) == (1, 1)
    row = _rows(tmp_path)[fail_id]
    assert row.status == "planned" and load_trajectory(tmp_path / row.file).success


def test_crash_between_file_and_row_and_lost_files_are_replanned(tmp_path) -> None:
    run_batch(SPEC, tmp_path, workers=0, planner=FakePlanner(), progress=False)
    before = _comparable(tmp_path)
    ids = list(before)
    # a run killed after writing the file of ids[0] but before committing its row
    with sqlite3.connect(tmp_path / "index.sqlite") as conn:
        conn.execute("DELETE FROM instances WHERE instance_id = ?", (ids[0],))
    conn.close()
    # a planned row whose file went missing, and a killed writer's temporary file
    (tmp_path / "trajectories" / f"{ids[3]}.h5").unlink()
    tmp = tmp_path / "trajectories" / f".{ids[5]}.h5.x1y2.tmp"
    tmp.write_bytes(b"half a file")
    report = run_batch(SPEC, tmp_path, workers=0, planner=FakePlanner(), progress=False)
    assert (report.submitted, report.planned, report.missing_files) == (2, 2, 1)
    assert _comparable(tmp_path) == before
    assert not tmp.exists()
    files = sorted(p.name for p in (tmp_path / "trajectories").iterdir())
    assert files == sorted(f"{i}.h5" for i in ids)


def test_task_function_is_idempotent(tmp_path) -> None:
    markers = tmp_path / "markers"
    markers.mkdir()
    planner = FakePlanner(marker_dir=str(markers))
    run_batch(SPEC, tmp_path / "lib", workers=0, planner=planner, progress=False)
    assert len(os.listdir(markers)) == 6
    inst = SPEC.instances()[2]
    out = plan_instance(InstanceJob(SPEC, inst, str(tmp_path / "lib")), planner)
    assert out.skipped and out.row is None and len(os.listdir(markers)) == 6  # not planned again
    out = plan_instance(InstanceJob(SPEC, inst, None), planner)  # folder not visible: plans
    assert not out.skipped and out.row.status == "planned" and len(os.listdir(markers)) == 7
    assert out.row.without_timing() == _rows(tmp_path / "lib")[inst.instance_id].without_timing()


class _Raising:
    def __init__(self, exc: BaseException) -> None:
        self.exc = exc

    def __call__(self, task, job):  # noqa: ANN001, ANN204
        raise self.exc


def test_errors_in_a_task_become_failed_rows(tmp_path) -> None:
    run_batch(SPEC, tmp_path / "a", workers=0, planner=_Raising(RolomaError("robot fell over")), progress=False)
    reasons = {r.failure_reason for r in _rows(tmp_path / "a").values()}
    assert reasons == {"RolomaError: robot fell over"}
    run_batch(SPEC, tmp_path / "b", workers=0, planner=_Raising(ZeroDivisionError("bug")), progress=False)
    reasons = {r.failure_reason for r in _rows(tmp_path / "b").values()}
    assert reasons == {"internal error: ZeroDivisionError: bug"}


# ---------------------------------------------------------------------- on Dask
@pytest.fixture(scope="module")
def client():
    pytest.importorskip("distributed")
    from roloma.library.cluster import batch_client

    with batch_client(workers=2) as c:
        yield c


def test_worker_killed_mid_batch_every_instance_planned_once(client, tmp_path) -> None:
    from roloma.library.cluster import worker_pids

    markers = tmp_path / "markers"
    markers.mkdir()
    spec = spec_from_dict({"preset": "wheel", "rate_hz": 5, "params": {"duration_s": 1.0},
                           "grid": {"base_x_m": [0.0, 0.02, 0.04, 0.06], "base_y_m": [0.0, 0.03]}})
    pids = set(worker_pids(client).values())
    assert len(pids) == 2 and os.getpid() not in pids
    killed: list[tuple[str, int]] = []

    def kill_a_busy_worker(row: IndexRow) -> None:
        if killed:
            return
        done = set(_rows(tmp_path / "lib"))
        deadline = time.monotonic() + 5.0
        while not killed and time.monotonic() < deadline:
            for name in sorted(os.listdir(markers)):
                iid, pid, _ = name.split(".")
                if iid not in done and int(pid) in pids:  # started, not finished, on one of OUR workers
                    os.kill(int(pid), signal.SIGKILL)
                    killed.append((iid, int(pid)))
                    return
            time.sleep(0.05)

    report = run_batch(spec, tmp_path / "lib", client=client, planner=FakePlanner(delay_s=1.0, marker_dir=str(markers)),
                       progress=False, on_row=kill_a_busy_worker)
    assert killed, "no worker was busy to be killed"
    iid, pid = killed[0]
    starts = [n for n in os.listdir(markers) if n.startswith(iid + ".")]
    assert len(starts) >= 2 and any(int(n.split(".")[1]) != pid for n in starts)  # re-run elsewhere
    assert report.complete and report.planned == 8 and not report.lost
    with sqlite3.connect(tmp_path / "lib" / "index.sqlite") as conn:
        n, unique = conn.execute("SELECT COUNT(*), COUNT(DISTINCT instance_id) FROM instances").fetchone()
        statuses = dict(conn.execute("SELECT status, COUNT(*) FROM instances GROUP BY status").fetchall())
    conn.close()
    assert (n, unique, statuses) == (8, 8, {"planned": 8})
    assert set(_rows(tmp_path / "lib")) == {i.instance_id for i in spec.instances()}
    for row in _rows(tmp_path / "lib").values():
        assert load_trajectory(tmp_path / "lib" / row.file).extras["library/instance_id"] == row.instance_id
    deadline = time.monotonic() + 30.0  # the nanny restarts the killed worker
    while len(worker_pids(client)) < 2 and time.monotonic() < deadline:
        time.sleep(0.2)


def test_dask_run_interrupted_then_resumed_gives_the_same_index(client, tmp_path) -> None:
    planner = FakePlanner(delay_s=0.3)
    full = run_batch(SPEC, tmp_path / "a", client=client, planner=planner, progress=False)
    first = run_batch(SPEC, tmp_path / "b", client=client, planner=planner, progress=False, on_row=_stop_after(2))
    assert first.interrupted and len(_rows(tmp_path / "b")) == 2
    resumed = run_batch(SPEC, tmp_path / "b", client=client, planner=planner, progress=False)
    assert full.complete and resumed.complete and resumed.already == 2
    assert _comparable(tmp_path / "a") == _comparable(tmp_path / "b")
    workers = {r.worker for r in _rows(tmp_path / "a").values()}
    assert all(w.split(":")[1] != str(os.getpid()) for w in workers)  # planned on the workers


def test_without_dask_the_error_names_the_extra(tmp_path, monkeypatch) -> None:
    import sys

    from roloma.errors import MissingExtra

    monkeypatch.setitem(sys.modules, "distributed", None)  # as if not installed
    with pytest.raises(MissingExtra, match=r"pip install 'roloma\[cluster\]'"):
        run_batch(SPEC, tmp_path, workers=2, planner=FakePlanner(), progress=False)
    report = run_batch(SPEC, tmp_path, workers=0, planner=FakePlanner(), progress=False)  # in-process: no Dask
    assert report.complete


def test_cli_lists_instances_and_limit_leaves_the_batch_incomplete(tmp_path, capsys) -> None:
    from roloma.__main__ import main

    spec_file = tmp_path / "spec.toml"
    spec_file.write_text('preset = "wheel"\nrate_hz = 5\n[params]\nduration_s = 1.0\n'
                         '[grid]\nbase_x_m = [0.0, 0.05, 0.1]\nbase_yaw_deg = [-10.0, 10.0]\n')
    run_batch(SPEC, tmp_path / "lib", workers=0, planner=FakePlanner(), progress=False, limit=2)
    assert main(["batch", str(spec_file), "--out", str(tmp_path / "lib"), "--list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 7 and sum(" planned " in line for line in lines) == 2
    assert main(["batch", str(spec_file), "--out", str(tmp_path / "lib"), "--limit", "0", "--quiet"]) == 1
    assert "2 recorded before this run" in capsys.readouterr().out
    other = tmp_path / "other.toml"
    other.write_text(spec_file.read_text().replace("rate_hz = 5", "rate_hz = 10"))
    assert main(["batch", str(other), "--out", str(tmp_path / "lib"), "--quiet"]) == 2
    assert "holds the library of another spec" in capsys.readouterr().err
