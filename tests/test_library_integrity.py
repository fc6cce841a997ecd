"""Libraries trust their files only as far as the index's checksums go: damaged and deleted
files are never served, info reports them, ``library check`` repairs the index (and rebuilds
a damaged SQLite file), resumed batches re-plan them; bad specs and scheduler addresses give
the library's error; a hypothesis fuzz of specs."""

from __future__ import annotations

import hashlib
import shutil
import sqlite3
import tracemalloc
from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from roloma.__main__ import main
from roloma.library import (
    BatchSpec, BehaviourLibrary, LibraryError, LibraryStore, NoMatch, SpecError, run_batch, spec_from_dict,
)
from roloma.library.cluster import SchedulerConfig
from roloma.library.errors import IndexDamaged
from roloma.library.files import FILE_DAMAGED, FILE_MISSING, FILE_OK, FILE_UNVERIFIED
from roloma.library.integrity import check_library
from roloma.library.spec import MAX_INSTANCES
from roloma.library.store import ADDED_COLUMNS, COLUMNS
from roloma.library.testing import FakePlanner

#: Examples of the batch-spec fuzz in the default suite.
FUZZ_EXAMPLES = 500

SPEC = {"preset": "wheel", "rate_hz": 5, "params": {"duration_s": 1.0},
        "grid": {"base_x_m": [-0.1, 0.0, 0.1], "base_yaw_deg": [0.0, 45.0]}}


def _library(directory: Path) -> BatchSpec:
    spec = spec_from_dict(SPEC)
    report = run_batch(spec, directory, workers=0, planner=FakePlanner(), progress=False)
    assert report.planned == 6
    return spec


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_index_records_each_files_checksum(tmp_path) -> None:
    _library(tmp_path)
    with LibraryStore.open(tmp_path) as store:
        rows = list(store.iter_rows())
        assert store.meta["format"] == "2"
        for row in rows:
            path = tmp_path / row.file
            assert row.file_sha256 == _sha256(path) and row.file_size == path.stat().st_size
            assert store.file_status(row) == FILE_OK
    assert (tmp_path / "spec.json").is_file()


def test_truncated_and_deleted_files_end_to_end(tmp_path, capsys) -> None:
    """One truncated and one deleted trajectory: query never returns them, info reports them,
    library check repairs the index, a resumed batch re-plans both (with and without check)."""
    lib_dir = tmp_path / "lib"
    spec = _library(lib_dir)
    with LibraryStore.open(lib_dir) as store:
        rows = list(store.iter_rows())
    truncated, deleted = rows[1], rows[4]
    path = lib_dir / truncated.file
    path.write_bytes(path.read_bytes()[: truncated.file_size // 2])
    (lib_dir / deleted.file).unlink()
    bad = {truncated.instance_id, deleted.instance_id}

    # query: never served, even at their own poses; the next nearest comes instead
    lib = BehaviourLibrary.load(lib_dir)
    for row in (truncated, deleted):
        match = lib.nearest(row.base_x_m, row.base_y_m, row.base_yaw_deg)[0]
        assert match.instance_id not in bad and match.distance_m > 0
    everything = lib.nearest(0.0, 0.0, 0.0, k=10)
    assert {m.instance_id for m in everything} == {r.instance_id for r in rows} - bad
    assert lib.damaged == {truncated.instance_id: FILE_DAMAGED, deleted.instance_id: FILE_MISSING}
    assert main(["library", "query", str(lib_dir), "--base-pose", str(truncated.base_x_m), str(truncated.base_y_m),
                 str(truncated.base_yaw_deg), "--trust-file", "--json"]) == 0
    captured = capsys.readouterr()
    assert truncated.instance_id not in captured.out and "skipped 1 behaviour(s)" in captured.err

    # info reports them
    assert main(["library", "info", str(lib_dir)]) == 0
    text = capsys.readouterr().out
    assert "files: 1 damaged, 1 missing, 4 ok" in text
    assert truncated.instance_id in text and deleted.instance_id in text

    # a resumed batch (without check) re-plans both
    copy = tmp_path / "copy"
    shutil.copytree(lib_dir, copy)
    resumed = run_batch(spec, copy, workers=0, planner=FakePlanner(), progress=False)
    assert (resumed.already, resumed.planned, resumed.missing_files) == (4, 2, 2) and resumed.complete
    assert check_library(copy).clean

    # library check: a dry run changes nothing, then the repair drops both rows
    dry = check_library(lib_dir, repair=False)
    assert set(dry.missing) == {deleted.instance_id} and set(dry.damaged) == {truncated.instance_id}
    with LibraryStore.open(lib_dir) as store:
        assert len(store.rows()) == 6
    assert main(["library", "check", str(lib_dir)]) == 0
    assert "missing file (row dropped): 1" in capsys.readouterr().out
    with LibraryStore.open(lib_dir) as store:
        assert set(store.rows()) == {r.instance_id for r in rows} - bad
    assert (lib_dir / (truncated.file + ".damaged")).is_file()
    assert check_library(lib_dir).clean
    resumed = run_batch(spec, lib_dir, workers=0, planner=FakePlanner(), progress=False)
    assert (resumed.already, resumed.planned) == (4, 2) and resumed.complete
    with LibraryStore.open(lib_dir) as store:
        assert all(store.file_status(r) == FILE_OK for r in store.iter_rows())
    assert len(BehaviourLibrary.load(lib_dir).nearest(0.0, 0.0, 0.0, k=10)) == 6


def test_a_changed_file_of_the_same_size_is_not_served(tmp_path) -> None:
    _library(tmp_path)
    with LibraryStore.open(tmp_path) as store:
        rows = list(store.iter_rows())
    path = tmp_path / rows[0].file
    data = bytearray(path.read_bytes())
    data[-1] ^= 0xFF
    path.write_bytes(bytes(data))
    lib = BehaviourLibrary.load(tmp_path)
    assert rows[0].instance_id not in [m.instance_id for m in lib.nearest(0, 0, 0, k=6)]
    assert lib.damaged == {rows[0].instance_id: FILE_DAMAGED}
    everything_gone = BehaviourLibrary.load(tmp_path)
    for row in rows:
        (tmp_path / row.file).unlink()
    with pytest.raises(NoMatch, match="library check"):
        everything_gone.nearest(0, 0, 0)


@pytest.mark.parametrize("damage", ["garbage", "page"])
def test_damaged_sqlite_gives_a_clear_error_and_check_rebuilds_it(tmp_path, damage, capsys) -> None:
    spec = _library(tmp_path)
    with LibraryStore.open(tmp_path) as store:
        before = {r.instance_id: r for r in store.iter_rows()}
    index = tmp_path / "index.sqlite"
    data = bytearray(index.read_bytes())
    if damage == "garbage":
        data = bytearray(b"this is not a database" * 200)
    else:  # a page of the instances table overwritten
        data[4096:4196] = b"x" * 100
    index.write_bytes(bytes(data))
    with pytest.raises(IndexDamaged, match="library check"):
        BehaviourLibrary.load(tmp_path)
    for argv in (["library", "query", str(tmp_path), "--base-pose", "0", "0", "0"], ["library", "info", str(tmp_path)]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "is damaged" in err and f"roloma library check {tmp_path}" in err and err.count("\n") == 1
    with pytest.raises(LibraryError, match="library check"):
        run_batch(spec, tmp_path, workers=0, planner=FakePlanner(), progress=False)
    report = check_library(tmp_path)
    assert report.rebuilt and sorted(report.restored) == sorted(before)
    assert list(tmp_path.glob("index.sqlite.damaged*"))
    with LibraryStore.open(tmp_path) as store:
        after = store.rows()
    assert set(after) == set(before)
    for iid, row in before.items():  # rebuilt from the files: the instance, its file and its SUF
        again = after[iid]
        for name in ("ordinal", "base_x_m", "base_y_m", "base_yaw_deg", "params_json", "status", "file",
                     "file_sha256", "file_size", "certificate_passed", "suf_failed_knots"):
            assert getattr(again, name) == getattr(row, name), name
        assert again.suf_min_N == pytest.approx(row.suf_min_N) and again.suf_mean_N == pytest.approx(row.suf_mean_N)
    assert run_batch(spec, tmp_path, workers=0, planner=FakePlanner(), progress=False).submitted == 0


def test_format_1_library_stays_readable_and_is_migrated(tmp_path) -> None:
    spec = _library(tmp_path)
    index = tmp_path / "index.sqlite"
    old = [c for c in COLUMNS if c not in ADDED_COLUMNS]
    with sqlite3.connect(index) as conn:  # the format 1 layout: no checksum columns
        for c in ADDED_COLUMNS:
            conn.execute(f"ALTER TABLE instances DROP COLUMN {c}")
        conn.execute("UPDATE meta SET value = '1' WHERE key = 'format'")
    conn.close()
    with LibraryStore.open(tmp_path) as store:
        rows = list(store.iter_rows())
        assert len(rows) == 6 and all(r.file_sha256 is None for r in rows)
        assert {store.file_status(r) for r in rows} == {FILE_UNVERIFIED}
    assert len(BehaviourLibrary.load(tmp_path).nearest(0, 0, 0, k=6)) == 6  # served: files present
    report = check_library(tmp_path)
    assert sorted(report.adopted) == sorted(r.instance_id for r in rows)
    with LibraryStore.open(tmp_path) as store:
        assert store.meta["format"] == "2"
        assert all(r.file_sha256 == _sha256(tmp_path / r.file) for r in store.iter_rows())
    with sqlite3.connect(index) as conn:
        assert set(old) | set(ADDED_COLUMNS) == {r[1] for r in conn.execute("PRAGMA table_info(instances)")}
    conn.close()
    assert run_batch(spec, tmp_path, workers=0, planner=FakePlanner(), progress=False).submitted == 0


def test_spec_values_of_the_wrong_type_fail_the_spec_check() -> None:
    for params, field in (({"sweep_deg": "half"}, "params.sweep_deg"), ({"center": [1.0, 2.0]}, "params.center"),
                          ({"center": "up"}, "params.center"), ({"orientation": 3}, "params.orientation"),
                          ({"duration_s": True}, "params.duration_s"),
                          ({"duration_s": float("nan")}, "params.duration_s")):
        with pytest.raises(SpecError) as info:
            spec_from_dict({**SPEC, "params": params})
        assert info.value.field == field, params
    for change, field in (({"grid": [1, 2]}, "grid"), ({"params": 5}, "params"), ({"preset": 5}, "preset"),
                          ({"plan": {"solver": 3}}, "plan.solver"), ({"name": 5}, "name")):
        with pytest.raises(SpecError) as info:
            spec_from_dict({**SPEC, **change})
        assert info.value.field == field, change


def test_a_grid_of_a_billion_instances_is_refused_without_allocating_it() -> None:
    tracemalloc.start()
    try:
        with pytest.raises(SpecError, match="at most 1000000"):
            spec_from_dict({**SPEC, "grid": {"base_x_m": {"start": -0.1, "stop": 0.1, "num": 10**9}}})
        with pytest.raises(SpecError, match=r"defines 1000000000 instances"):
            spec_from_dict({**SPEC, "grid": {"base_x_m": {"start": 0.0, "stop": 0.1, "num": 1000},
                                             "base_y_m": {"start": 0.0, "stop": 0.1, "num": 1000},
                                             "base_yaw_deg": {"start": 0.0, "stop": 0.1, "num": 1000}}})
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 20e6  # bytes; the old code built the range first (21 GB before the kernel killed it)


@pytest.mark.parametrize("address, message", [
    ("not-an-address", "is not an address of the form tcp://host:port"),
    ("inproc://x", "unsupported scheme 'inproc'"),
    ("tcp://host", "is not an address"),
    ("tcp://host:99999", "is not an address"),
    ("tcp://host:8786/path", "is not an address"),
    ("tls://host:8786", "needs --tls-ca-file, --tls-cert, --tls-key"),
    ("ws://host:8786", "unsupported scheme 'ws'"),
])
def test_bad_scheduler_addresses_are_refused_before_anything_runs(tmp_path, address, message, capsys) -> None:
    with pytest.raises(LibraryError, match=message):
        SchedulerConfig.parse(address)
    with pytest.raises(LibraryError, match=message):
        run_batch(spec_from_dict(SPEC), tmp_path / "lib", scheduler=address, planner=FakePlanner(), progress=False)
    assert not (tmp_path / "lib").exists()
    spec_file = tmp_path / "spec.toml"
    spec_file.write_text('preset = "wheel"\nrate_hz = 5\n[params]\nduration_s = 1.0\n[grid]\nbase_x_m = [0.0]\n')
    assert main(["batch", str(spec_file), "--out", str(tmp_path / "lib"), "--scheduler", address]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_tls_scheduler_with_certificates(tmp_path) -> None:
    files = {name: tmp_path / f"{name}.pem" for name in ("ca", "cert", "key")}
    for path in files.values():
        path.write_text("-----BEGIN CERTIFICATE-----\n")
    config = SchedulerConfig.parse("tls://10.0.0.5:8786", files["ca"], files["cert"], files["key"])
    assert config.address == "tls://10.0.0.5:8786"
    security = config.security()
    assert security.require_encryption and security.tls_ca_file == str(files["ca"])
    assert security.tls_client_cert == str(files["cert"]) and security.tls_client_key == str(files["key"])
    assert SchedulerConfig.parse("localhost:8786").address == "tcp://localhost:8786"
    assert SchedulerConfig.parse("tcp://localhost:8786").security() is None
    with pytest.raises(LibraryError, match="need a tls:// scheduler address"):
        SchedulerConfig.parse("tcp://h:1", files["ca"], files["cert"], files["key"])
    with pytest.raises(LibraryError, match="no such file"):
        SchedulerConfig.parse("tls://h:1", files["ca"], tmp_path / "nope.pem", files["key"])


# ---------------------------------------------------------------------- fuzz

_scalar = st.one_of(st.none(), st.booleans(), st.integers(-3, 12), st.sampled_from([10**9, -1, 0]),
                    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=6),
                    st.sampled_from(["wheel", "lever", "reach", "baseline", "half", "axis", "free"]))
_value = st.recursive(_scalar, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.sampled_from(["start", "stop", "num", "n", "seed", "bounds",
                                                                  "base_x_m", "radius_m", "x"]), inner, max_size=4)),
    max_leaves=8)
_axis = st.one_of(st.floats(-0.2, 0.2), st.lists(st.floats(-0.2, 0.2), max_size=3),
                  st.fixed_dictionaries({"start": st.floats(-0.2, 0.0), "stop": st.floats(0.0, 0.2),
                                         "num": st.one_of(st.integers(-1, 4), st.just(10**9))}), _value)
_grid = st.dictionaries(st.sampled_from(["base_x_m", "base_y_m", "base_yaw_deg", "radius_m", "sweep_deg", "nope",
                                         "lift_end_s"]), _axis, max_size=3)
_random = st.fixed_dictionaries({}, optional={
    "n": st.one_of(st.integers(-1, 5), st.just(10**9), _scalar), "seed": st.one_of(st.integers(0, 3), _scalar),
    "bounds": st.one_of(st.dictionaries(st.sampled_from(["base_x_m", "radius_m", "q"]),
                                        st.one_of(st.lists(st.floats(-0.2, 0.2), min_size=2, max_size=2), _value),
                                        max_size=2), _value)})
_params = st.dictionaries(st.sampled_from(["duration_s", "radius_m", "sweep_deg", "center", "orientation",
                                           "base_xy", "nope", "foot"]), st.one_of(st.floats(0.5, 2.0), _value),
                          max_size=3)
_override = st.one_of(
    st.tuples(st.just("name"), st.one_of(st.text(max_size=5), _scalar)),
    st.tuples(st.just("preset"), st.one_of(st.sampled_from(["wheel", "lever", "hind_foot_lift"]), _scalar)),
    st.tuples(st.just("problem"), st.one_of(st.sampled_from([1, 3]), _scalar)),
    st.tuples(st.just("rate_hz"), st.one_of(st.sampled_from([5, 5.0, 8]), _scalar)),
    st.tuples(st.just("objective"), _scalar),
    st.tuples(st.just("max_iter"), st.one_of(st.integers(1, 5), _scalar)),
    st.tuples(st.just("params"), st.one_of(_params, _value)),
    st.tuples(st.just("grid"), st.one_of(_grid, _value)),
    st.tuples(st.just("random"), st.one_of(_random, _value)),
    st.tuples(st.just("plan"), st.one_of(st.dictionaries(st.sampled_from(["smoothness", "solver", "problem", "nope"]),
                                                         _value, max_size=2), _value)),
    st.tuples(st.just("unknown"), _scalar),
)

#: The spec the fuzz starts from (valid); each example overrides up to 2 fields and drops some.
_BASE = {"preset": "wheel", "rate_hz": 5, "params": {"duration_s": 1.0}, "grid": {"base_x_m": [0.0, 0.1]}}
_spec = st.builds(lambda overrides, drop: {k: v for k, v in {**_BASE, **dict(overrides)}.items() if k not in drop},
                  st.lists(_override, max_size=2), st.sets(st.sampled_from(["grid", "params", "rate_hz", "preset"]),
                                                           max_size=2))


@settings(max_examples=FUZZ_EXAMPLES, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(data=_spec)
def test_fuzzed_specs_give_the_spec_error_or_a_valid_spec(data) -> None:
    try:
        spec = spec_from_dict(data)
    except LibraryError as exc:
        assert "\n" not in str(exc).strip() or isinstance(exc, SpecError)
        event(f"refused: {type(exc).__name__}")
        return
    event("accepted")
    instances = spec.instances()
    assert 1 <= len(instances) <= MAX_INSTANCES
    assert len({i.instance_id for i in instances}) == len(instances)
    again = spec_from_dict({k: v for k, v in spec.as_dict().items() if k != "format"})  # the stored form
    assert again.sha256 == spec.sha256
