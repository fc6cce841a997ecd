"""Look-up: nearest certified behaviour against a brute-force loop, filters, timing, CLI."""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest

from roloma.__main__ import main
from roloma.library import (
    BehaviourLibrary, LibraryError, LibraryStore, NoMatch, QueryError, pose_distance, run_batch, spec_from_dict,
)
from roloma.library.testing import FakePlanner, synthetic_library

N_ENTRIES = 1000


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    directory = tmp_path_factory.mktemp("synthetic")
    synthetic_library(directory, n=N_ENTRIES, seed=0, failed_every=10)
    return directory


def _brute_force(rows, x, y, yaw_deg, w):
    """Nearest certified row by an independent loop (math.atan2 wrap, no NumPy)."""
    best, best_d = None, math.inf
    for r in rows:
        if r.status != "planned" or not r.certificate_passed:
            continue
        dyaw = math.radians(yaw_deg - r.base_yaw_deg)
        dyaw = math.atan2(math.sin(dyaw), math.cos(dyaw))
        d = math.sqrt((x - r.base_x_m) ** 2 + (y - r.base_y_m) ** 2 + (w * dyaw) ** 2)
        if d < best_d:
            best, best_d = r, d
    return best, best_d


def test_nearest_matches_brute_force_with_yaw_wrap(synthetic) -> None:
    lib = BehaviourLibrary.load(synthetic, verify_files=False)
    with LibraryStore.open(synthetic) as store:
        rows = list(store.iter_rows())
    assert len(rows) == N_ENTRIES and len(lib) == N_ENTRIES - N_ENTRIES // 10
    rng = np.random.default_rng(1)
    for w in (0.0, 0.5, 2.0):
        for _ in range(40):
            x, y = rng.uniform(-0.35, 0.35, 2)
            yaw = rng.uniform(-540.0, 540.0)  # beyond one turn: the metric wraps
            match = lib.nearest(x, y, yaw, yaw_weight_m_per_rad=w)[0]
            ref, ref_d = _brute_force(rows, x, y, yaw, w)
            assert match.instance_id == ref.instance_id
            assert match.distance_m == pytest.approx(ref_d, rel=1e-12, abs=1e-12)
    # across the +-180 deg seam: 179 deg and -179 deg are 2 deg apart, and +-180 is one pose
    assert float(pose_distance(0.0, 0.0, math.radians(179.0), 0.0, 0.0, math.radians(-179.0), 1.0)) == \
        pytest.approx(math.radians(2.0), rel=1e-12)
    a, b = lib.nearest(0.1, 0.1, 180.0)[0], lib.nearest(0.1, 0.1, -180.0)[0]
    assert a.instance_id == b.instance_id and a.distance_m == pytest.approx(b.distance_m, rel=1e-12)


def test_k_nearest_are_sorted_and_failed_rows_never_returned(synthetic) -> None:
    lib = BehaviourLibrary.load(synthetic, verify_files=False)
    with LibraryStore.open(synthetic) as store:
        failed = {r.instance_id for r in store.iter_rows() if r.status == "failed"}
    matches = lib.nearest(0.05, -0.02, 30.0, k=25)
    d = [m.distance_m for m in matches]
    assert len(matches) == 25 and d == sorted(d)
    assert not failed & {m.instance_id for m in matches}
    everything = lib.nearest(0.0, 0.0, 0.0, k=10 * N_ENTRIES)
    assert len(everything) == len(lib) and not failed & {m.instance_id for m in everything}


def test_filters(synthetic) -> None:
    lib = BehaviourLibrary.load(synthetic, verify_files=False)
    strong = lib.nearest(0.25, 0.25, 170.0, min_suf_N=30.0, k=5)
    assert all(m.suf_min_N >= 30.0 for m in strong)
    with pytest.raises(NoMatch, match="smallest SUF >= 1000"):
        lib.nearest(0.0, 0.0, 0.0, min_suf_N=1000.0)
    with pytest.raises(LibraryError, match="does not vary 'radius_m'"):
        lib.nearest(0.0, 0.0, 0.0, params={"radius_m": 0.15})
    for bad in ({"x_m": math.nan}, {"k": 0}, {"yaw_weight_m_per_rad": -1.0}):
        args = {"x_m": 0.0, "y_m": 0.0, "yaw_deg": 0.0, **bad}
        with pytest.raises(QueryError):
            lib.nearest(args.pop("x_m"), args.pop("y_m"), args.pop("yaw_deg"), **args)


def test_parameter_filter_on_a_library_that_varies_the_radius(tmp_path) -> None:
    spec = spec_from_dict({"preset": "wheel", "rate_hz": 5, "params": {"duration_s": 1.0},
                           "grid": {"base_x_m": [0.0, 0.1], "radius_m": [0.12, 0.15]}})
    run_batch(spec, tmp_path, workers=0, planner=FakePlanner(), progress=False)
    lib = BehaviourLibrary.load(tmp_path)
    m = lib.nearest(0.09, 0.0, 0.0, params={"radius_m": 0.15})[0]
    assert (m.base_x_m, m.params["radius_m"]) == (0.1, 0.15)
    assert m.load().extras["library/instance_id"] == m.instance_id
    with pytest.raises(NoMatch, match="values in the library: 0.12, 0.15"):
        lib.nearest(0.0, 0.0, 0.0, params={"radius_m": 0.2})


def test_query_time_on_1000_entries(tmp_path) -> None:
    synthetic_library(tmp_path, n=1000, seed=5, failed_every=0)
    t0 = time.perf_counter()
    lib = BehaviourLibrary.load(tmp_path, verify_files=False)  # the index scan (the index has no files)
    load_s = time.perf_counter() - t0
    rng = np.random.default_rng(2)
    poses = rng.uniform([-0.3, -0.3, -180.0], [0.3, 0.3, 180.0], (2000, 3))
    lib.nearest(*poses[0])
    t0 = time.perf_counter()
    for x, y, yaw in poses:
        lib.nearest(x, y, yaw)
    per_query_s = (time.perf_counter() - t0) / len(poses)
    assert len(lib) == 1000
    print(f"\n{len(lib)} certified entries: index load {1e3 * load_s:.1f} ms, query {1e6 * per_query_s:.1f} us")
    assert per_query_s < 2e-3  # measured 30-60 us on the 2-core development machine under load


def test_cli_query_and_info(synthetic, tmp_path, capsys) -> None:
    # the synthetic index names files that do not exist: nothing is served, info says so
    assert main(["library", "query", str(synthetic), "--base-pose", "0.1", "-0.1", "45"]) == 2
    assert "missing or damaged" in capsys.readouterr().err
    assert main(["library", "info", str(synthetic)]) == 0
    text = capsys.readouterr().out
    assert f"{N_ENTRIES - N_ENTRIES // 10} planned, {N_ENTRIES // 10} failed" in text
    assert f"files: {N_ENTRIES - N_ENTRIES // 10} missing" in text and "NOT SERVED" in text
    assert main(["library", "query", str(synthetic / "nope"), "--base-pose", "0", "0", "0"]) == 2
    assert "is not a behaviour library" in capsys.readouterr().err
    # a library with its files (the fake planner's robot is not in the registry: --trust-file)
    spec = spec_from_dict({"preset": "wheel", "rate_hz": 5, "params": {"duration_s": 1.0},
                           "grid": {"base_x_m": [-0.1, 0.0, 0.1], "base_yaw_deg": [0.0, 45.0]}})
    run_batch(spec, tmp_path, workers=0, planner=FakePlanner(), progress=False)
    assert main(["library", "query", str(tmp_path), "--base-pose", "0.1", "-0.1", "45", "-k", "3", "--json"]) == 2
    assert "unknown robot 'fake'" in capsys.readouterr().err
    assert main(["library", "query", str(tmp_path), "--base-pose", "0.1", "-0.1", "45", "-k", "3", "--json",
                 "--trust-file"]) == 0
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    assert "served anyway (--trust-file)" in captured.err
    lib = BehaviourLibrary.load(tmp_path)
    assert [m["instance_id"] for m in out["matches"]] == [m.instance_id for m in lib.nearest(0.1, -0.1, 45.0, k=3)]
    assert out["entries"] == len(lib) == 6 and out["query_time_s"] < 0.1
    assert main(["library", "query", str(tmp_path), "--base-pose", "0", "0", "0", "--yaw-weight", "1.0",
                 "--trust-file"]) == 0
    text = capsys.readouterr().out
    assert "query time:" in text and "(1 m/rad * dyaw)" in text
    assert main(["library", "info", str(tmp_path)]) == 0
    assert "files: 6 ok" in capsys.readouterr().out
