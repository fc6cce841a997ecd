"""Batch specs: instance sets, deterministic ids and hashes, field errors; the store's guards."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from roloma.library import LibraryBusy, LibraryStore, SpecError, SpecMismatch, load_spec, spec_from_dict
from roloma.library.spec import uniform

GRID = {
    "preset": "wheel", "rate_hz": 5, "params": {"duration_s": 1.0},
    "grid": {"base_yaw_deg": [-10.0, 10.0], "base_x_m": {"start": -0.1, "stop": 0.1, "num": 3},
             "radius_m": [0.12, 0.15]},
}


def test_grid_is_the_product_in_canonical_order() -> None:
    spec = spec_from_dict(GRID)
    insts = spec.instances()
    expected = list(itertools.product([-0.1, 0.0, 0.1], [-10.0, 10.0], [0.12, 0.15]))
    got = [(i.base_x_m, i.base_yaw_deg, i.params_dict["radius_m"]) for i in insts]
    assert got == expected  # the linspace's 0.0 is exactly 0.0, not 1e-17
    assert [i.ordinal for i in insts] == list(range(12))
    assert all(i.base_y_m == 0.0 for i in insts)
    assert len({i.instance_id for i in insts}) == 12
    assert all(i.instance_id.startswith("wheel-") and len(i.instance_id) == 22 for i in insts)


def test_ids_and_hash_are_deterministic_and_ignore_key_order_and_name(tmp_path) -> None:
    a = spec_from_dict(GRID)
    reordered = dict(reversed(list(GRID.items())))
    reordered["grid"] = dict(reversed(list(GRID["grid"].items())))
    reordered["name"] = "another label"
    b = spec_from_dict(reordered)
    assert a.sha256 == b.sha256
    assert [i.instance_id for i in a.instances()] == [i.instance_id for i in b.instances()]
    path = tmp_path / "spec.toml"
    path.write_text(
        'preset = "wheel"\nrate_hz = 5.0\n[params]\nduration_s = 1.0\n[grid]\nbase_x_m = [-0.1, 0.0, 0.1]\n'
        'base_yaw_deg = [-10, 10]\nradius_m = [0.12, 0.15]\n'
    )
    c = load_spec(path)
    assert c.name == "spec" and c.sha256 == a.sha256
    changed = spec_from_dict({**GRID, "params": {"duration_s": 2.0}})
    assert changed.sha256 != a.sha256
    # an instance's id depends on its own values only: the same pose in another grid keeps it
    other = spec_from_dict({**GRID, "grid": {"base_x_m": [0.0], "base_yaw_deg": [10.0], "radius_m": [0.15]}})
    same = next(i for i in a.instances() if (i.base_x_m, i.base_yaw_deg, i.params_dict["radius_m"]) == (0.0, 10.0, 0.15))
    assert other.instances()[0].instance_id == same.instance_id


def test_random_sample_is_seeded_within_bounds_and_prefix_stable() -> None:
    def spec(n: int, seed: int = 3):
        return spec_from_dict({"preset": "wheel", "rate_hz": 10, "random": {"n": n, "seed": seed, "bounds": {
            "base_x_m": [-0.1, 0.1], "base_yaw_deg": [-20.0, 20.0], "radius_m": [0.12, 0.18]}}})

    a, b = spec(50).instances(), spec(50).instances()
    assert a == b
    x = np.array([i.base_x_m for i in a])
    yaw = np.array([i.base_yaw_deg for i in a])
    r = np.array([i.params_dict["radius_m"] for i in a])
    assert x.min() >= -0.1 and x.max() <= 0.1 and yaw.min() >= -20 and yaw.max() <= 20
    assert r.min() >= 0.12 and r.max() <= 0.18
    assert np.std(x) > 0.03  # spread over the interval, not a constant
    assert spec(10).instances() == a[:10]  # instance i depends on (seed, i) only
    assert spec(10, seed=4).instances()[0].base_x_m != a[0].base_x_m
    u = [uniform(0, i, "a") for i in range(2000)]
    assert 0.0 <= min(u) and max(u) < 1.0 and abs(np.mean(u) - 0.5) < 0.03


def test_instance_task_gets_the_pose_and_parameters() -> None:
    spec = spec_from_dict(GRID)
    inst = spec.instances()[-1]
    task = spec.task(inst)
    assert task.rate_hz == 5.0 and task.duration_s == 1.0
    np.testing.assert_allclose(task.base_position[:2], [0.1, 0.0])
    assert task.base_yaw_deg == 10.0
    assert task.params["radius_m"] == 0.15
    # a preset without a base pose: only its parameters vary, the pose is recorded as 0
    lift = spec_from_dict({"preset": "hind_foot_lift", "rate_hz": 5, "grid": {"swing_height_m": [0.03, 0.05]}})
    assert [i.params_dict["swing_height_m"] for i in lift.instances()] == [0.03, 0.05]
    assert lift.task(lift.instances()[1]).swing_height_m == 0.05


@pytest.mark.parametrize(
    ("change", "field", "message"),
    [
        ({"grid": {"base_z_m": [0.0]}}, "grid.base_z_m", "valid axes are: base_x_m, base_y_m, base_yaw_deg"),
        ({"grid": {"center": [0.0]}}, "grid.center", "only numeric parameters can vary"),
        ({"grid": {"duration_s": [1.0, 2.0]}}, "grid.duration_s", "both fixed in [params] and varied"),
        ({"grid": {"base_x_m": {"start": 0, "stop": 1}}}, "grid.base_x_m", "start, stop and num"),
        ({"grid": {"base_x_m": [0.0, 0.0]}}, "grid", "remove the repeated value"),
        ({"random": {"n": 3, "seed": 0, "bounds": {"base_x_m": [0, 1]}}}, "grid", "exactly one of"),
        ({"problem": 2}, "problem", "must be 1 or 3"),
        ({"rate_hz": 0}, "rate_hz", "must be positive"),
        ({"params": {"radius": 0.1}}, "params.radius", "its parameters are"),
        ({"preset": "valve"}, "preset", "known presets"),
        ({"extra": 1}, "extra", "unknown field"),
    ],
)
def test_bad_specs_name_the_field(change, field, message) -> None:
    with pytest.raises(SpecError) as info:
        spec_from_dict({**GRID, **change})
    assert info.value.field == field
    assert message in str(info.value)


def test_base_axis_on_a_preset_without_base_pose_is_refused() -> None:
    with pytest.raises(SpecError, match="has no base pose .* lift_end_s"):
        spec_from_dict({"preset": "hind_foot_lift", "rate_hz": 5, "grid": {"base_x_m": [0.0]}})


def test_random_bounds_errors() -> None:
    with pytest.raises(SpecError, match="low 1.0 > high 0.0"):
        spec_from_dict({"preset": "wheel", "rate_hz": 5, "random": {"n": 2, "seed": 0,
                                                                   "bounds": {"base_x_m": [1.0, 0.0]}}})
    with pytest.raises(SpecError, match="random.n"):
        spec_from_dict({"preset": "wheel", "rate_hz": 5, "random": {"n": 0, "seed": 0,
                                                                   "bounds": {"base_x_m": [0.0, 1.0]}}})


def test_store_refuses_another_spec_and_a_second_writer(tmp_path) -> None:
    spec = spec_from_dict(GRID)
    with LibraryStore.open_for_batch(tmp_path, spec) as store:
        assert store.spec_sha256 == spec.sha256
        with pytest.raises(LibraryBusy, match="being written by another process"):
            LibraryStore.open_for_batch(tmp_path, spec)
    other = spec_from_dict({**GRID, "rate_hz": 10})
    with pytest.raises(SpecMismatch, match="holds the library of another spec") as info:
        LibraryStore.open_for_batch(tmp_path, other)
    assert spec.sha256[:12] in str(info.value) and other.sha256[:12] in str(info.value)
    with LibraryStore.open_for_batch(tmp_path, spec) as store:  # the same spec reopens (lock released)
        assert store.counts() == {"planned": 0, "failed": 0}
