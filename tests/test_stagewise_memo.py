"""The stage-wise form's in-process memo (:mod:`roloma.nlp.stagewise_memo`): a second build of
the same problem, or of another task or rate on the same blocks, runs no symbolic transform and
gives the stage-wise problem a fresh build gives (the same blocks, positions, parameters and
bounds; functions equal on random inputs)."""

from __future__ import annotations

import numpy as np
import pytest

from roloma.nlp import stagewise_memo
from roloma.nlp.problem1 import build_problem1
from roloma.nlp.stagewise import build_stagewise
from roloma.task import preset_task


def _problem(robot, sym, task: str, rate: float):  # noqa: ANN001, ANN202
    kwargs = {"duration_s": 0.5, "sweep_deg": 20.0} if task == "wheel" else {}
    return build_problem1(preset_task(task, rate_hz=rate, **kwargs), robot, sym=sym)


def _assert_same(a, b, seed: int = 0) -> None:  # noqa: ANN001
    """Two stage-wise problems equal block by block: names, positions, parameters, bounds and
    the functions' values at random inputs (1e-12)."""
    rng = np.random.default_rng(seed)
    assert [blk.name for blk in a.blocks] == [blk.name for blk in b.blocks]
    np.testing.assert_array_equal(a.lby, b.lby)
    np.testing.assert_array_equal(a.uby, b.uby)
    for x, y in zip(a.blocks, b.blocks):
        np.testing.assert_array_equal(x.index, y.index)
        np.testing.assert_array_equal(x.params, y.params)
        np.testing.assert_array_equal(x.lb, y.lb)
        np.testing.assert_array_equal(x.ub, y.ub)
        assert x.fun.name() == y.fun.name()
        for _ in range(2):
            args = [rng.normal(size=x.fun.size_in(i)) for i in range(x.fun.n_in())]
            np.testing.assert_allclose(np.array(x.fun(*args)), np.array(y.fun(*args)), rtol=0, atol=1e-12)


@pytest.mark.parametrize("other", [("wheel", 10.0), ("wheel", 20.0), ("hind_foot_lift", 10.0)])
def test_a_second_build_runs_no_transform_and_equals_a_fresh_one(robot, sym, other) -> None:  # noqa: ANN001
    first = _problem(robot, sym, "wheel", 10.0)
    stagewise_memo.clear_memo()
    build_stagewise(first)
    problem = _problem(robot, sym, *other)
    count = stagewise_memo.transform_count
    memo = build_stagewise(problem)
    if other[0] == "wheel":  # the same blocks: no transform runs
        assert stagewise_memo.transform_count == count
    stagewise_memo.clear_memo()
    count = stagewise_memo.transform_count
    fresh = build_stagewise(problem)
    assert stagewise_memo.transform_count > count
    _assert_same(memo, fresh)
