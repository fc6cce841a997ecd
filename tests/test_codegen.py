"""Compiled CasADi functions: same numbers as the virtual machine, an on-disk cache, clear errors."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from roloma import codegen
from roloma.codegen import CodegenError, CompilerNotFound, compile_function, compiled_or_vm
from roloma.errors import RolomaError
from roloma.robot import Robot
from roloma.symbolic import SymbolicDynamics


@pytest.fixture(scope="module")
def cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("roloma_cache")


@pytest.fixture(scope="module")
def id_vm(robots: dict[str, Robot]) -> ca.Function:
    robot = robots["anymal_kinova"]
    return SymbolicDynamics(robot).inverse_dynamics((*robot.feet, robot.hand))


@pytest.fixture(scope="module")
def id_compiled(id_vm: ca.Function, cache: Path) -> ca.Function:
    return compile_function(id_vm, cache_dir=cache)


def _libraries(folder: Path) -> list[Path]:
    return sorted(folder.glob("*.so"))


def test_compiled_equals_vm(id_vm: ca.Function, id_compiled: ca.Function) -> None:
    assert id_compiled.name() == id_vm.name()
    assert id_compiled.name_in() == id_vm.name_in() and id_compiled.name_out() == id_vm.name_out()
    assert "External" in str(id_compiled)
    rng = np.random.default_rng(0)
    for _ in range(20):
        args = [rng.normal(scale=2.0, size=id_vm.size_in(i)) for i in range(id_vm.n_in())]
        vm, compiled = (np.array(f(*args)).ravel() for f in (id_vm, id_compiled))
        assert np.abs(vm).max() > 1.0  # not a trivially zero output
        np.testing.assert_allclose(compiled, vm, rtol=0, atol=1e-12 * max(1.0, np.abs(vm).max()))


def test_second_call_hits_the_cache(
    robots: dict[str, Robot], id_vm: ca.Function, id_compiled: ca.Function, cache: Path
) -> None:
    libraries = _libraries(cache)
    assert len(libraries) == 1
    assert not [p for p in cache.iterdir() if p.name.startswith(".")]  # no temporary left over
    stamp = libraries[0].stat().st_mtime_ns
    count = codegen.compile_count
    # the same function, and the same function rebuilt from scratch: no compile
    again = compile_function(id_vm, cache_dir=cache)
    robot = robots["anymal_kinova"]
    rebuilt = SymbolicDynamics(robot).inverse_dynamics((*robot.feet, robot.hand))
    compile_function(rebuilt, cache_dir=cache)
    assert codegen.compile_count == count
    assert _libraries(cache) == libraries and libraries[0].stat().st_mtime_ns == stamp
    args = [np.full(id_vm.size_in(i), 0.3) for i in range(id_vm.n_in())]
    np.testing.assert_array_equal(np.array(again(*args)), np.array(id_compiled(*args)))


def test_cache_key_includes_flags_and_function(cache: Path) -> None:
    x = ca.SX.sym("x", 3)
    fun = ca.Function("small", [x], [ca.sin(x) * ca.dot(x, x)])
    count = codegen.compile_count
    compiled = compile_function(fun, cache_dir=cache, flags=("-O0",))
    compile_function(fun, cache_dir=cache, flags=("-O1",))
    assert codegen.compile_count == count + 2
    compile_function(fun, cache_dir=cache, flags=("-O0",))
    assert codegen.compile_count == count + 2
    other = ca.Function("small", [x], [ca.cos(x) * ca.dot(x, x)])  # same name, other body
    compiled_other = compile_function(other, cache_dir=cache, flags=("-O0",))
    assert codegen.compile_count == count + 3
    x0 = np.array([0.1, -0.7, 1.3])
    np.testing.assert_allclose(np.array(compiled(x0)).ravel(), np.sin(x0) * (x0 @ x0), atol=1e-15)
    np.testing.assert_allclose(np.array(compiled_other(x0)).ravel(), np.cos(x0) * (x0 @ x0), atol=1e-15)


def test_cache_folder_from_environment(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv(codegen.CACHE_ENV, str(tmp_path / "env_cache"))
    assert codegen.cache_dir_default() == tmp_path / "env_cache"
    x = ca.SX.sym("x")
    compile_function(ca.Function("env_fun", [x], [2 * x]), flags=("-O0",))
    assert [p.name.split("-")[0] for p in _libraries(tmp_path / "env_cache")] == ["env_fun"]
    monkeypatch.delenv(codegen.CACHE_ENV)
    assert codegen.cache_dir_default() == Path.home() / ".cache" / "roloma"


def test_missing_compiler_gives_a_clear_error(
    monkeypatch: pytest.MonkeyPatch, id_vm: ca.Function, tmp_path: Path
) -> None:
    monkeypatch.setattr(codegen, "COMPILER", "no-such-cc-roloma")
    with pytest.raises(CompilerNotFound, match=r"no C compiler found: 'no-such-cc-roloma' is not on PATH") as info:
        compile_function(id_vm, cache_dir=tmp_path)
    assert isinstance(info.value, RolomaError)
    assert not list(tmp_path.iterdir())
    # the VM path needs no compiler
    assert compiled_or_vm(id_vm, enabled=False) is id_vm


def test_compiler_error_is_reported(tmp_path: Path) -> None:
    x = ca.SX.sym("x")
    fun = ca.Function("bad_flags", [x], [x])
    with pytest.raises(CodegenError, match="failed") as info:
        compile_function(fun, cache_dir=tmp_path, flags=("-fno-such-flag-roloma",))
    assert "no-such-flag-roloma" in str(info.value)
    assert not list(tmp_path.iterdir())  # temporaries removed, nothing cached


def test_compiled_or_vm(id_vm: ca.Function, cache: Path) -> None:
    count = codegen.compile_count
    compiled = compiled_or_vm(id_vm, cache_dir=cache)
    assert codegen.compile_count == count  # cached by the fixture
    assert "External" in str(compiled) and "External" not in str(compiled_or_vm(id_vm, enabled=False))


def _small(i: int) -> ca.Function:
    """A small function, different for each ``i``."""
    z = ca.SX.sym("z", 3)
    return ca.Function(f"small_{i}", [z], [ca.sin(z[0] * (i + 1)) * z[1] + z[2] ** (i + 2)])


def test_libraries_compiled_side_by_side_equal_one_after_the_other(tmp_path: Path, monkeypatch) -> None:  # noqa: ANN001
    """``compile_libraries`` with two compiler runs at once: the same libraries (names keyed by
    their sources, the same bytes) as one at a time, each miss compiled once (a repeated
    function too), the runs overlapping in time, no temporary file left."""
    funs = [_small(i) for i in range(4)] + [_small(0)]
    spans = []
    run = codegen.subprocess.run

    def timed(cmd, *a, **k):  # noqa: ANN001, ANN002, ANN003, ANN202
        t0 = codegen.time.perf_counter()
        out = run(cmd, *a, **k)
        spans.append((t0, codegen.time.perf_counter()))
        return out

    monkeypatch.setattr(codegen.subprocess, "run", timed)
    count = codegen.compile_count
    parallel = codegen.compile_libraries(funs, cache_dir=tmp_path / "a", workers=2)
    assert codegen.compile_count == count + 4 and len(spans) == 4
    starts, ends = sorted(s for s, _ in spans), sorted(e for _, e in spans)
    assert starts[1] < ends[0]  # a second compiler started before the first ended
    serial = codegen.compile_libraries(funs, cache_dir=tmp_path / "b", workers=1)
    assert [p.name for p in parallel] == [p.name for p in serial] and parallel[0] == parallel[4]
    for p, q in zip(parallel, serial):
        assert codegen.cached_library_intact(p) and codegen.cached_library_intact(q)
    for folder in ("a", "b"):
        assert not [p for p in (tmp_path / folder).iterdir() if p.name.startswith(".")]
    args = [0.3, -1.2, 0.7]
    for f, lib in zip(funs, parallel):
        np.testing.assert_allclose(np.array(ca.external(f.name(), str(lib))(args)), np.array(f(args)),
                                   rtol=0, atol=1e-14)
    count = codegen.compile_count
    assert codegen.compile_libraries(funs, cache_dir=tmp_path / "a", workers=2) == parallel
    assert codegen.compile_count == count  # all cached


def test_a_failed_compile_among_several_raises_and_leaves_no_temporary(tmp_path: Path) -> None:
    funs = [_small(i) for i in range(3)]
    with pytest.raises(codegen.CompilationFailed, match="failed"):
        codegen.compile_libraries(funs, cache_dir=tmp_path, flags=("-O1", "--no-such-flag"), workers=2)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    assert not _libraries(tmp_path)


def test_the_compile_hook_is_called_once_per_miss_and_one_at_a_time(tmp_path: Path) -> None:
    """With the compilers side by side, ``on_compile`` (a progress printer) is called once for
    each library compiled and never from two threads at once; the solvers' progress lines
    have one header and one line per function."""
    import io
    import threading
    import time
    from contextlib import redirect_stderr

    from roloma.solve.compile_progress import CompileProgress

    active, most, names = [0], [0], []
    lock = threading.Lock()
    progress = CompileProgress("p")

    def hook(name: str, folder: Path) -> None:
        with lock:
            active[0] += 1
            most[0] = max(most[0], active[0])
        time.sleep(0.05)  # a window for a second caller
        progress(name, folder)
        names.append(name)
        with lock:
            active[0] -= 1

    err = io.StringIO()
    with redirect_stderr(err):
        codegen.compile_libraries([_small(i) for i in range(4)], cache_dir=tmp_path, on_compile=hook, workers=2)
        progress.done()
    assert most[0] == 1 and sorted(names) == [f"small_{i}" for i in range(4)]
    lines = err.getvalue().splitlines()
    assert sum("compiling its derivative functions" in ln for ln in lines) == 1
    assert sorted(ln.split()[1] for ln in lines if ln.startswith("  compiling ")) == sorted(names)
    assert lines[-1].startswith("p: compiled 4 functions")
