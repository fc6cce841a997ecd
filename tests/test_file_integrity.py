"""Files written and read by roloma: atomic writes (synced before the rename, honouring the
umask, no temporary left on failure) and the compiled-code cache checked by content hash."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from roloma import codegen
from roloma.trajectory import atomic_write


@pytest.fixture()
def umask():  # noqa: ANN201 - sets the umask for one test and restores it
    old = os.umask(0o022)
    yield lambda mask: os.umask(mask)
    os.umask(old)


@pytest.mark.parametrize("mask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_atomic_write_honours_the_umask(tmp_path, umask, mask, mode) -> None:
    umask(mask)
    path = atomic_write(tmp_path / "a.txt", lambda tmp: tmp.write_text("x"))
    assert path.stat().st_mode & 0o777 == mode
    umask(0o022)
    atomic_write(path, lambda tmp: tmp.write_text("y"))  # a rewrite too
    assert path.stat().st_mode & 0o777 == 0o644 and path.read_text() == "y"


def test_atomic_write_removes_its_temporary_and_keeps_the_old_file_on_failure(tmp_path) -> None:
    path = atomic_write(tmp_path / "a.txt", lambda tmp: tmp.write_text("old"))

    def fail(tmp: Path) -> None:
        tmp.write_text("half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        atomic_write(path, fail)
    assert path.read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]

    def interrupted(tmp: Path) -> None:
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write(tmp_path / "b.txt", interrupted)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]


def test_a_killed_writers_old_temporary_is_removed_by_the_next_write(tmp_path) -> None:
    from roloma.trajectory import STALE_TEMPORARY_S

    old = tmp_path / ".a.txt.abc123.tmp"  # what a SIGKILL-ed atomic_write leaves
    fresh = tmp_path / ".a.txt.def456.tmp"  # a writer still at work
    old.write_text("half")
    fresh.write_text("half")
    stale = os.stat(old).st_mtime - 2 * STALE_TEMPORARY_S
    os.utime(old, (stale, stale))
    atomic_write(tmp_path / "a.txt", lambda tmp: tmp.write_text("x"))
    assert not old.exists() and fresh.exists()


def test_atomic_write_syncs_the_file_before_the_rename(tmp_path, monkeypatch) -> None:
    calls: list[str] = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd: int) -> None:
        calls.append("fsync " + os.readlink(f"/proc/self/fd/{fd}"))
        real_fsync(fd)

    def replace(src, dst) -> None:  # noqa: ANN001
        calls.append(f"replace {src}")
        real_replace(src, dst)

    monkeypatch.setattr(os, "fsync", fsync)
    monkeypatch.setattr(os, "replace", replace)
    atomic_write(tmp_path / "a.txt", lambda tmp: tmp.write_text("x"))
    tmp_name = calls[-2].split(" ", 1)[1]
    assert calls[0] == f"fsync {tmp_name}" and calls[1].startswith("replace ")
    assert Path(tmp_name).name.startswith(".a.txt.")
    assert calls[-1] == f"fsync {tmp_path}"  # then the folder, so the rename itself is durable


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_cached_libraries_are_loaded_only_if_their_hash_matches(tmp_path) -> None:
    x = ca.SX.sym("x", 3)
    fun = ca.Function("integrity_probe", [x], [ca.sin(x) * ca.dot(x, x)])
    other = ca.Function("integrity_other", [x], [ca.cos(x)])
    point = np.array([0.3, -1.2, 2.0])
    expect = np.asarray(fun(point)).ravel()

    def compiled_value() -> np.ndarray:
        return np.asarray(codegen.compile_function(fun, cache_dir=tmp_path, flags=("-O0",))(point)).ravel()

    count = codegen.compile_count
    np.testing.assert_allclose(compiled_value(), expect, rtol=1e-14)
    (library,) = tmp_path.glob("integrity_probe-*.so")
    digest = codegen.digest_path(library)
    assert digest.read_text().strip() == _sha256(library)  # recorded beside it, independently recomputed
    assert codegen.compile_count == count + 1
    np.testing.assert_allclose(compiled_value(), expect, rtol=1e-14)
    assert codegen.compile_count == count + 1  # an intact cache entry is loaded, not recompiled

    library.write_bytes(library.read_bytes()[:1000])  # truncated
    np.testing.assert_allclose(compiled_value(), expect, rtol=1e-14)
    assert codegen.compile_count == count + 2 and digest.read_text().strip() == _sha256(library)

    codegen.compile_function(other, cache_dir=tmp_path, flags=("-O0",))
    (other_library,) = tmp_path.glob("integrity_other-*.so")
    library.write_bytes(other_library.read_bytes())  # replaced by another (valid) library
    np.testing.assert_allclose(compiled_value(), expect, rtol=1e-14)
    assert codegen.compile_count == count + 4

    digest.unlink()  # no recorded hash: not trusted by its name
    np.testing.assert_allclose(compiled_value(), expect, rtol=1e-14)
    assert codegen.compile_count == count + 5 and digest.is_file()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporaries left
