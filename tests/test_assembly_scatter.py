"""The assembly's scatter of per-block nonzeros into global sparse matrices: the pattern and the
0/1 summing matrix of :func:`roloma.nlp.assembly.scatter_pattern` against scipy's sum of
duplicate triplets."""

from __future__ import annotations

import casadi as ca
import numpy as np
import scipy.sparse as sps

from roloma.nlp.assembly import scatter_pattern


def test_scatter_pattern_sums_duplicates_like_scipy() -> None:
    rng = np.random.default_rng(7)
    n_rows, n_cols = 40, 30
    keys = rng.integers(0, n_rows * n_cols, 500)  # many duplicates
    sp, S = scatter_pattern(keys, n_rows, n_cols)
    values = rng.normal(size=keys.size)
    cols, rows = np.divmod(keys, n_rows)
    expect = sps.csc_matrix((values, (rows, cols)), shape=(n_rows, n_cols))  # sums duplicates
    expect.sort_indices()
    assert (sp.size1(), sp.size2()) == (n_rows, n_cols)
    np.testing.assert_array_equal(np.array(sp.colind()), expect.indptr)
    np.testing.assert_array_equal(np.array(sp.row()), expect.indices)
    np.testing.assert_allclose(np.array(ca.mtimes(S, ca.DM(values))).ravel(), expect.data, rtol=1e-14)
    assert set(np.array(S.nonzeros())) == {1.0} and S.nnz() == keys.size
    # the matrix scipy builds from the triplets (row inverse[j], column j): the same, so the
    # scatter evaluates to the same bits as with it
    _, inverse = np.unique(keys, return_inverse=True)
    ref = sps.csc_matrix((np.ones(keys.size), (inverse, np.arange(keys.size))), shape=(S.size1(), keys.size))
    np.testing.assert_array_equal(np.array(S.sparsity().colind()), ref.indptr)
    np.testing.assert_array_equal(np.array(S.sparsity().row()), ref.indices)
    np.testing.assert_array_equal(np.array(S.nonzeros()), ref.data)


def test_scatter_pattern_of_no_keys_is_empty() -> None:
    sp, S = scatter_pattern(np.zeros(0, np.int64), 5, 3)
    assert (sp.size1(), sp.size2(), sp.nnz()) == (5, 3, 0)
    assert (S.size1(), S.size2(), S.nnz()) == (0, 0, 0)
