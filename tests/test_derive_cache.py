"""The derivation cache: a hit gives the functions and patterns of a fresh derivation without
deriving or compiling; a changed function misses; a damaged library or manifest falls back to a
fresh derivation; the manifest appears whole or not at all; the VM path is not cached."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
import pytest

from roloma import codegen, derive_cache
from roloma.nlp.assembly import CostBlock, _as_derived, _job, assemble, make_block, pattern_nonzeros
from roloma.solve.stage_functions import _as_parts, _block_job

SX = ca.SX
FLAGS = ("-O0",)  # quick to compile; the cache does not depend on the level
PATTERNS = ("jac_rows", "jac_cols", "hess_rows", "hess_cols")


@pytest.fixture
def cache(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> Path:
    """An empty cache folder as ``$ROLOMA_CACHE``, and an empty in-process memo."""
    folder = tmp_path / "cache"
    monkeypatch.setenv(codegen.CACHE_ENV, str(folder))
    derive_cache.clear_memo()
    yield folder
    derive_cache.clear_memo()


def _block(body: str = "sin") -> ca.Function:
    """A small nonlinear block ``r(z, p)``: 3 rows of 4 variables and 2 constants."""
    z, p = SX.sym("z", 4), SX.sym("p", 2)
    first = ca.sin(z[0]) if body == "sin" else ca.cos(z[0])
    r = ca.vertcat(first * z[1] * p[0], z[2] ** 2 - p[1] * z[3], ca.exp(0.3 * z[0] * z[3]) + z[1])
    return ca.Function("tiny", [z, p], [r])


def _stage(fun: ca.Function, compile_fn: Callable[[ca.Function], ca.Function], linear: bool = False) -> dict[str, Any]:
    return _as_parts(derive_cache.derive(*_block_job(fun, linear), compile_fn))


def _assembly(fun: ca.Function, compile_fn: Callable[[ca.Function], ca.Function]) -> dict[str, Any]:
    d = _as_derived(derive_cache.derive(*_job(fun, True), compile_fn))
    return {"jac": d.jac, "hess": d.hess, **{k: getattr(d, k) for k in PATTERNS}}


DERIVATIONS = {"stage_functions": _stage, "assembly": _assembly}


def _assert_same(derived: dict[str, Any], fresh: dict[str, Any], seed: int = 0) -> None:
    """Outputs equal on random inputs (1e-12) and identical patterns."""
    rng = np.random.default_rng(seed)
    for key in PATTERNS:
        np.testing.assert_array_equal(derived[key], fresh[key])
    roles = [k for k, f in fresh.items() if isinstance(f, ca.Function)]
    assert roles and sorted(roles) == sorted(k for k, f in derived.items() if isinstance(f, ca.Function))
    for role in roles:
        f, g = derived[role], fresh[role]
        assert "External" in str(f) and "External" not in str(g)
        for _ in range(5):
            args = [rng.normal(size=g.size_in(i)) for i in range(g.n_in())]
            for a, b in zip(f.call(args), g.call(args)):
                b = np.array(b)
                assert np.abs(b).max() > 1e-3  # not a trivially zero output
                np.testing.assert_allclose(np.array(a), b, rtol=0, atol=1e-12 * max(1.0, np.abs(b).max()))


def _manifests(folder: Path) -> list[Path]:
    return sorted(folder.glob(f"*{derive_cache.MANIFEST_SUFFIX}"))


@pytest.mark.parametrize("derive", DERIVATIONS.values(), ids=DERIVATIONS.keys())
def test_hit_equals_a_fresh_derivation_and_runs_neither_derivation_nor_compiler(cache: Path, derive) -> None:  # noqa: ANN001
    compiler = codegen.Compiler(flags=FLAGS)
    fresh = derive(_block(), lambda f: f)  # CasADi's VM
    compiles = codegen.compile_count
    first = derive(_block(), compiler)  # a miss: derived and compiled, manifest written
    assert codegen.compile_count > compiles
    assert len(_manifests(cache)) == 1
    _assert_same(first, fresh)

    derive_cache.clear_memo()  # as a new process: from the manifest on disk
    compiles, derivations = codegen.compile_count, derive_cache.derivation_count
    hit = derive(_block(), compiler)  # the function rebuilt: same serialization
    assert (codegen.compile_count, derive_cache.derivation_count) == (compiles, derivations)
    _assert_same(hit, fresh, seed=1)
    assert all(not v.flags.writeable for k, v in hit.items() if k in PATTERNS)  # shared entry


def test_memo_serves_a_second_call_without_files(cache: Path) -> None:
    compiler = codegen.Compiler(flags=FLAGS)
    first = _stage(_block(), compiler)
    for path in cache.iterdir():  # the memo needs neither the manifest nor the libraries
        path.unlink()
    again = _stage(_block(), compiler)
    assert all(again[k] is first[k] for k in ("fun", "jac", "lag"))
    assert not list(cache.iterdir())  # nothing read, nothing written
    another_folder = _stage(_block(), codegen.Compiler(flags=FLAGS, cache_dir=cache / "other"))
    assert another_folder["jac"] is not first["jac"]  # the memo is per folder


def test_a_changed_function_or_derivation_misses(cache: Path) -> None:
    compiler = codegen.Compiler(flags=FLAGS)
    _stage(_block(), compiler)
    derivations = derive_cache.derivation_count
    other = _stage(_block("cos"), compiler)  # same name, other body
    assert derive_cache.derivation_count == derivations + 1
    _assert_same(other, _stage(_block("cos"), lambda f: f))
    # the same function under another derivation option, another flag or the other derivation
    _stage(_block(), compiler, linear=True)
    _stage(_block(), codegen.Compiler(flags=("-O1",)))
    _assembly(_block(), compiler)
    assert derive_cache.derivation_count == derivations + 5  # + the VM derivation above
    assert len(_manifests(cache)) == 5


def test_a_damaged_library_is_recompiled(cache: Path) -> None:
    compiler = codegen.Compiler(flags=FLAGS)
    _stage(_block(), compiler)
    derive_cache.clear_memo()  # no loaded copy left (truncating a loaded library in place is unsafe)
    (manifest,) = _manifests(cache)
    library = cache / json.loads(manifest.read_text())["functions"]["lag"]["library"]
    library.write_bytes(library.read_bytes()[:100])  # truncated
    compiles, derivations = codegen.compile_count, derive_cache.derivation_count
    again = _stage(_block(), compiler)
    assert codegen.compile_count == compiles + 1 and derive_cache.derivation_count == derivations + 1
    assert codegen.cached_library_intact(library)
    _assert_same(again, _stage(_block(), lambda f: f))


def _truncated(text: str) -> str:
    return text[: len(text) // 2]


def _garbage(text: str) -> str:
    return "\x00\xff not json"


def _other_pattern(text: str) -> str:  # valid JSON, but not what was written
    content = json.loads(text)
    content["arrays"]["jac_rows"][0] += 1
    return json.dumps(content)


def _other_library(text: str) -> str:  # a library outside the cache folder
    content = json.loads(text)
    content["functions"]["jac"]["library"] = "../" + content["functions"]["jac"]["library"]
    return json.dumps(content)


@pytest.mark.parametrize("damage", [_truncated, _garbage, _other_pattern, _other_library, None],
                         ids=["truncated", "garbage", "other_pattern", "other_library", "missing"])
def test_a_damaged_or_missing_manifest_derives_afresh(cache: Path, damage) -> None:  # noqa: ANN001
    compiler = codegen.Compiler(flags=FLAGS)
    _stage(_block(), compiler)
    (manifest,) = _manifests(cache)
    written = manifest.read_text()
    if damage is None:
        manifest.unlink()
    else:
        manifest.write_text(damage(written))
    derive_cache.clear_memo()
    compiles, derivations = codegen.compile_count, derive_cache.derivation_count
    again = _stage(_block(), compiler)
    assert derive_cache.derivation_count == derivations + 1
    assert codegen.compile_count == compiles  # the libraries were intact
    _assert_same(again, _stage(_block(), lambda f: f))
    assert manifest.read_text() == written  # written again, whole


def test_the_manifest_appears_whole_or_not_at_all(cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    real = derive_cache.atomic_write
    seen: list[bool] = []

    def watched(path: Path, write: Callable[[Path], None]) -> Path:
        def checked(tmp: Path) -> None:
            write(tmp)
            seen.append(Path(path).exists())  # written in full, not yet visible
        return real(path, checked)

    monkeypatch.setattr(derive_cache, "atomic_write", watched)
    compiler = codegen.Compiler(flags=FLAGS)
    _stage(_block(), compiler)
    assert seen == [False]
    (manifest,) = _manifests(cache)
    assert json.loads(manifest.read_text())["format"] == derive_cache.FORMAT_VERSION

    # a writer interrupted half-way leaves no manifest and no temporary
    def interrupted(path: Path, write: Callable[[Path], None]) -> Path:
        def half(tmp: Path) -> None:
            write(tmp)
            tmp.write_text(_truncated(tmp.read_text()))
            raise KeyboardInterrupt
        return real(path, half)

    monkeypatch.setattr(derive_cache, "atomic_write", interrupted)
    derive_cache.clear_memo()
    with pytest.raises(KeyboardInterrupt):
        _stage(_block("cos"), compiler)
    assert _manifests(cache) == [manifest]
    assert not [p for p in cache.iterdir() if p.name.startswith(".")]


def test_the_vm_path_is_not_cached(cache: Path) -> None:
    derivations = derive_cache.derivation_count
    first, second = _stage(_block(), lambda f: f), _stage(_block(), lambda f: f)
    assert derive_cache.derivation_count == derivations + 2
    assert "External" not in str(first["jac"]) and first["jac"] is not second["jac"]
    assert not cache.exists() or not list(cache.iterdir())


def test_assembled_functions_from_the_cache_equal_the_vm(cache: Path) -> None:
    """Two blocks on shared variables and a cost: the global Jacobian and Hessian assembled from
    cached compiled functions (after a miss, then from disk) equal CasADi's VM assembly's."""
    n, K = 9, 3
    x = ca.MX.sym("x", n)
    rng = np.random.default_rng(3)
    index = np.array([[0, 1, 2], [2, 3, 4], [4, 5, 6], [6, 7, 8]])  # (4, K), overlapping columns
    z = SX.sym("z", 2)
    blocks = [make_block("tiny", _block(), index, rng.normal(size=(2, K))),
              make_block("pair", ca.Function("pair", [z, SX.sym("p", 0)], [z[0] * z[1] ** 2]), index[1:3], ub=1.0)]
    vm = assemble(x, blocks, [])
    compiler = codegen.Compiler(flags=FLAGS)
    assemble(x, blocks, [], compiler)
    derive_cache.clear_memo()
    compiles = codegen.compile_count
    cached = assemble(x, blocks, [], compiler)
    assert codegen.compile_count == compiles
    assert cached.jac_sparsity == vm.jac_sparsity and cached.hess_sparsity == vm.hess_sparsity
    for _ in range(5):
        point, lam = rng.normal(size=n), rng.normal(size=sum(b.size for b in blocks))
        for a, b in ((cached.jac_g(point, [])[1], vm.jac_g(point, [])[1]),
                     (cached.hess_lag(point, [], 1.0, lam), vm.hess_lag(point, [], 1.0, lam))):
            np.testing.assert_allclose(np.array(a.nonzeros()), np.array(b.nonzeros()), rtol=0, atol=1e-12)


def test_a_compiled_derivation_names_each_functions_symbol_and_library(cache: Path) -> None:
    """On a miss and on a hit from the manifest, every compiled function's symbol and library are
    reported (the Riccati solver calls them itself): the library in the cache folder, holding
    that symbol, whose C function gives the external function's numbers; the VM path has none."""
    import ctypes

    from roloma.solve.riccati_kernels import CASADI_ENTRY

    compiler = codegen.Compiler(flags=FLAGS)
    miss = _stage(_block(), compiler)
    derive_cache.clear_memo()
    hit = _stage(_block(), compiler)
    assert miss["libraries"] == hit["libraries"] and set(hit["libraries"]) == {"fun", "jac", "lag"}
    assert _stage(_block(), lambda f: f)["libraries"] == {}
    symbol, library = hit["libraries"]["jac"]
    assert library.parent == cache and symbol == hit["jac"].name()
    fn = CASADI_ENTRY((symbol, ctypes.CDLL(str(library))))
    z, p = np.array([0.3, -1.2, 0.7, 2.0]), np.array([1.5, -0.4])
    out = np.zeros(hit["jac"].nnz_out(0))
    arg = (ctypes.c_void_p * 2)(z.ctypes.data, p.ctypes.data)
    res = (ctypes.c_void_p * 1)(out.ctypes.data)
    assert fn(arg, res, None, None, 0) == 0
    np.testing.assert_array_equal(out, np.asarray(hit["jac"](z, p)).ravel())


def test_pattern_counts_from_the_cache_equal_the_assembly_and_compile_nothing(cache: Path) -> None:
    """The nonzero counts of Problem sizes (``pattern_nonzeros``) through the cache equal those
    of the assembled global Jacobian and Hessian; they compile nothing, and a second call (memo
    cleared, from the manifests) derives nothing."""
    n, K = 9, 3
    x = ca.MX.sym("x", n)
    rng = np.random.default_rng(4)
    index = np.array([[0, 1, 2], [2, 3, 4], [4, 5, 6], [6, 7, 8]])
    z = SX.sym("z", 2)
    blocks = [make_block("tiny", _block(), index, rng.normal(size=(2, K))),
              make_block("pair", ca.Function("pair", [z, SX.sym("p", 0)], [z[0] * z[1] ** 2]), index[1:3], ub=1.0)]
    zc, pc = SX.sym("z", 2), SX.sym("p", 1)
    costs = [CostBlock("cost", ca.Function("c", [zc, pc], [pc[0] * zc[0] ** 2 + zc[0] * zc[1]]),
                       index[[0, 3]], np.ones((1, K)))]
    vm = assemble(x, blocks, costs)
    expected = (vm.jac_sparsity.nnz(), vm.hess_sparsity.nnz())
    compiler = codegen.Compiler(flags=FLAGS)
    compiles = codegen.compile_count
    assert pattern_nonzeros(n, blocks, costs, compiler) == expected == pattern_nonzeros(n, blocks, costs)
    assert codegen.compile_count == compiles and len(_manifests(cache)) == 3
    derive_cache.clear_memo()
    derivations = derive_cache.derivation_count
    assert pattern_nonzeros(n, blocks, costs, compiler) == expected
    assert derive_cache.derivation_count == derivations


def test_derive_all_equals_the_jobs_one_at_a_time(cache: Path) -> None:
    """A batch of jobs (two blocks, one of them twice) through ``derive_all``: each distinct
    derivation runs and compiles once, the functions and patterns equal a fresh derivation's in
    CasADi's VM; a second batch from the manifests derives and compiles nothing."""
    jobs = [_block_job(_block("sin"), False), _block_job(_block("cos"), True), _block_job(_block("sin"), False)]
    compiler = codegen.Compiler(flags=FLAGS)
    derivations, compiles = derive_cache.derivation_count, codegen.compile_count
    batch = derive_cache.derive_all(jobs, compiler)
    assert derive_cache.derivation_count == derivations + 2
    compiled = codegen.compile_count - compiles
    assert compiled == sum(f is not None for d in batch[:2] for f in d.functions.values())
    for d, job in zip(batch, jobs):  # each equals a fresh derivation in CasADi's VM
        fresh = derive_cache.derive(*job, lambda f: f)
        _assert_same({**d.functions, **d.arrays}, {**fresh.functions, **fresh.arrays})
    derive_cache.clear_memo()
    derivations, compiles = derive_cache.derivation_count, codegen.compile_count
    again = derive_cache.derive_all(jobs, compiler)
    assert (derive_cache.derivation_count, codegen.compile_count) == (derivations, compiles)
    for d, e in zip(batch, again):
        assert {k: p.name for k, (_, p) in d.libraries.items()} == {k: p.name for k, (_, p) in e.libraries.items()}
