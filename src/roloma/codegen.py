"""C code generation of CasADi functions, compiled once and kept in an on-disk cache.

:func:`compile_function` turns a CasADi function into C (CasADi's ``CodeGenerator``),
compiles it with the machine's C compiler into a shared library and loads it back with
``casadi.external``. The library is stored under a name keyed by the SHA-256 of everything
that determines it -- the generated C source, the compiler flags, the compiler, the CasADi
version and the machine architecture -- so an unchanged function is compiled once per machine
and later runs only load it. The transcription keeps task data out of the source (time step,
hand force, targets, ground normals and friction coefficient are parameters of the compiled
functions, and the cost functions with their weights are not compiled:
:mod:`roloma.nlp.assembly`), so a new task or another ``mu`` or weight compiles nothing.

Cache folder: ``$ROLOMA_CACHE`` if set, else ``~/.cache/roloma``. Each library is compiled
to a temporary name in that folder and renamed into place (``os.replace`` is atomic on one
file system), so a concurrent process sees either no library or a complete one, never a
half-written file; two processes that miss the cache at the same time both compile and the
last rename wins, with identical content.

Each library has its SHA-256 beside it (``<name>.so.sha256``, written before the library is
renamed into place); a cached library is loaded only if its bytes hash to that value, and is
compiled again otherwise (a truncated, damaged or replaced file, or one without its digest),
so a cache file is never loaded on its name alone.

:func:`compile_library` returns the library's path (what :func:`compile_function` loads);
:func:`compile_libraries` does it for several functions, their compiler runs side by side
(:func:`compile_workers`; the derivation cache compiles all of a problem's misses at once);
:class:`Compiler` is :func:`compile_function` with fixed settings, the ``compile_fn`` the
solvers pass to the assembly and the stage functions, whose derivations it lets
:mod:`roloma.derive_cache` keep (that cache skips generating the C source, which is needed
here only for the key).
"""

from __future__ import annotations

import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from .cores import available_cores
from .errors import RolomaError

#: Name (or path) of the C compiler; looked up on ``PATH`` at every compile.
COMPILER = "gcc"

#: Environment variable that overrides the cache folder.
CACHE_ENV = "ROLOMA_CACHE"

#: Number of compiler runs in this process (the cache's tests and benchmarks read it).
compile_count = 0

#: Wall time [s] of the last compiler run in this process (0.0 before any).
last_compile_time_s = 0.0

_count_lock = threading.Lock()  # the two counters above, from the compiler threads

#: Suffix of the file beside each cached library that holds its SHA-256 (hex).
DIGEST_SUFFIX = ".sha256"


class CodegenError(RolomaError):
    """Code generation or compilation of a CasADi function failed."""


class CompilerNotFound(CodegenError):
    """No C compiler was found to compile generated code."""

    def __init__(self, compiler: str) -> None:
        self.compiler = compiler
        super().__init__(
            f"no C compiler found: {compiler!r} is not on PATH or not executable; install one "
            f"(e.g. `apt-get install gcc`) or evaluate in CasADi's virtual machine instead "
            f"(compiled_or_vm(fun, enabled=False))"
        )


class CompilationFailed(CodegenError):
    """The C compiler ran but returned an error."""


def cache_dir_default() -> Path:
    """The cache folder: ``$ROLOMA_CACHE`` or ``~/.cache/roloma``."""
    env = os.environ.get(CACHE_ENV)
    return Path(env).expanduser() if env else Path.home() / ".cache" / "roloma"


def generate_c(fun: ca.Function) -> str:
    """The C source of ``fun`` (one translation unit, no header, no ``main``)."""
    gen = ca.CodeGenerator(f"{fun.name()}.c", {"with_header": False})
    gen.add(fun)
    return gen.dump()


def _find_compiler(compiler: str) -> str:
    path = shutil.which(compiler)
    if path is None:
        raise CompilerNotFound(compiler)
    return path


def cache_key(source: str, flags: Sequence[str], compiler_path: str) -> str:
    """SHA-256 (hex) of the C source, flags, compiler, CasADi version and architecture."""
    h = hashlib.sha256()
    for part in (
        source,
        "\0".join(flags),
        compiler_path,
        ca.__version__,
        platform.machine(),
        platform.system(),
    ):
        h.update(part.encode())
        h.update(b"\n--\n")
    return h.hexdigest()


def file_sha256(path: str | os.PathLike) -> str:
    """SHA-256 (hex) of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def digest_path(library: Path) -> Path:
    """The file that holds ``library``'s SHA-256."""
    return library.with_name(library.name + DIGEST_SUFFIX)


def cached_library_intact(library: Path) -> bool:
    """Whether ``library`` exists and hashes to the digest recorded beside it."""
    try:
        recorded = digest_path(library).read_text().strip()
        return library.is_file() and file_sha256(library) == recorded
    except (OSError, UnicodeDecodeError):
        return False


def _write_digest(library_tmp: str, target: Path) -> None:
    """Record ``library_tmp``'s SHA-256 as the digest of ``target`` (atomically)."""
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".sha256.tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "w") as handle:
            handle.write(file_sha256(library_tmp) + "\n")
        os.replace(tmp, digest_path(target))
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _library_name(fun: ca.Function, source: str, flags: Sequence[str], compiler_path: str) -> str:
    return f"{fun.name()}-{cache_key(source, flags, compiler_path)[:32]}.so"


def compiler_path() -> str:
    """Full path of :data:`COMPILER` on ``PATH`` (part of every cache key).

    Raises:
        CompilerNotFound: :data:`COMPILER` is not found on ``PATH``.
    """
    return _find_compiler(COMPILER)


def compile_library(
    fun: ca.Function,
    *,
    cache_dir: Path | None = None,
    flags: Sequence[str] = ("-O2",),
    on_compile: Callable[[str, Path], None] | None = None,
) -> Path:
    """The cached shared library of ``fun``'s C code, compiled now if missing or damaged.

    The arguments are :func:`compile_function`'s; the library is checked intact
    (:func:`cached_library_intact`) before it is returned.

    Raises:
        CompilerNotFound: :data:`COMPILER` is not found on ``PATH``.
        CompilationFailed: The compiler returned an error (its output is in the message).
    """
    return compile_libraries([fun], cache_dir=cache_dir, flags=flags, on_compile=on_compile, workers=1)[0]


def compile_libraries(
    funs: Sequence[ca.Function],
    *,
    cache_dir: Path | None = None,
    flags: Sequence[str] = ("-O2",),
    on_compile: Callable[[str, Path], None] | None = None,
    workers: int | None = None,
) -> list[Path]:
    """:func:`compile_library` of each of ``funs``, the compiler runs of the misses side by side
    on up to ``workers`` processes (default :func:`compile_workers`), the largest function
    first. The C sources are generated here, one after the other (CasADi is not called from
    several threads); only the compilers run at once. ``on_compile`` is called one at a time,
    before each compiler run.

    Raises:
        CompilerNotFound: :data:`COMPILER` is not found on ``PATH``.
        CompilationFailed: A compiler returned an error (the first such in the order the runs
            started; the others finish first, and no temporary file is left).
    """
    flags = tuple(flags)
    compiler = compiler_path()
    folder = Path(cache_dir) if cache_dir is not None else cache_dir_default()
    folder.mkdir(parents=True, exist_ok=True)
    targets, misses = [], {}
    for fun in funs:
        source = generate_c(fun)
        target = folder / _library_name(fun, source, flags, compiler)
        targets.append(target)
        if target not in misses and not cached_library_intact(target):
            misses[target] = (fun.name(), source)
    order = sorted(misses, key=lambda t: -len(misses[t][1]))  # the longest source first

    hook = threading.Lock()  # ``on_compile`` is called one at a time

    def build(target: Path) -> None:
        name, source = misses[target]
        if on_compile is not None:
            with hook:
                on_compile(name, folder)
        _build(name, source, target, compiler, flags)

    n = max(1, min(workers or compile_workers(), len(order)))
    if n == 1:
        for target in order:
            build(target)
    else:
        with ThreadPoolExecutor(n, thread_name_prefix="compile") as pool:
            for _ in pool.map(build, order):  # re-raises a compiler's error
                pass
    return targets


#: At most this many compiler runs at once (:func:`compile_workers`) [-].
MAX_COMPILE_WORKERS = 4


def compile_workers() -> int:
    """Compiler runs at once: the cores this process may use, at most :data:`MAX_COMPILE_WORKERS`.
    A cold start on 2 cores: Problem 1 of the bench wheel at 50 Hz compiled its 39 libraries in
    17.1 s one after the other, two of them 7.3 and 5.0 s."""
    return max(1, min(MAX_COMPILE_WORKERS, available_cores()))


def _build(name: str, source: str, target: Path, compiler: str, flags: tuple[str, ...]) -> None:
    """Compile ``source`` into the library ``target`` (through temporary files renamed into
    place, its digest written first)."""
    global compile_count, last_compile_time_s
    stem = target.stem
    fd_c, c_tmp = tempfile.mkstemp(prefix=f".{stem}.", suffix=".c", dir=target.parent)
    fd_so, so_tmp = tempfile.mkstemp(prefix=f".{stem}.", suffix=".so.tmp", dir=target.parent)
    os.close(fd_so)
    try:
        with os.fdopen(fd_c, "w") as handle:
            handle.write(source)
        cmd = [compiler, "-shared", "-fPIC", *flags, c_tmp, "-o", so_tmp, "-lm"]
        start = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        with _count_lock:
            last_compile_time_s = time.perf_counter() - start
            compile_count += 1
        if proc.returncode != 0:
            tail = (proc.stderr or proc.stdout).strip()[-2000:]
            raise CompilationFailed(
                f"compiling {name!r} with {Path(compiler).name} "
                f"{' '.join(flags)} failed (exit {proc.returncode}):\n{tail}"
            )
        _write_digest(so_tmp, target)
        os.replace(so_tmp, target)
    finally:
        for tmp in (c_tmp, so_tmp):
            if os.path.exists(tmp):
                os.unlink(tmp)


def compile_function(
    fun: ca.Function,
    *,
    cache_dir: Path | None = None,
    flags: Sequence[str] = ("-O2",),
    on_compile: Callable[[str, Path], None] | None = None,
) -> ca.Function:
    """``fun`` as compiled C code, from the cache or compiled now.

    Args:
        fun: A CasADi function that supports code generation (SX functions do).
        cache_dir: Folder of compiled libraries (default :func:`cache_dir_default`).
        flags: Compiler flags besides ``-shared -fPIC``; part of the cache key. ``-O2`` gives
            the fastest code but compiles large Jacobians slowly (tens of seconds for the
            full inverse-dynamics Jacobian of the default robot); ``-O1`` is about ten times
            quicker to compile.
        on_compile: Called as ``on_compile(name, cache_folder)`` just before the compiler
            runs (a cache miss only), for progress messages.

    Returns:
        A ``casadi.external`` function with the same name, inputs and outputs as ``fun``.

    Raises:
        CompilerNotFound: :data:`COMPILER` is not found on ``PATH``.
        CompilationFailed: The compiler returned an error (its output is in the message).
    """
    library = compile_library(fun, cache_dir=cache_dir, flags=flags, on_compile=on_compile)
    return ca.external(fun.name(), str(library))


@dataclass(frozen=True, eq=False)
class Compiler:
    """:func:`compile_function` with fixed settings, as the ``compile_fn`` of the assembly and
    the stage functions. Passing one (not an arbitrary callable) lets them use the derivation
    cache (:mod:`roloma.derive_cache`), which needs the settings for its key.

    Attributes:
        flags: Compiler flags (see :func:`compile_function`).
        cache_dir: Folder of compiled libraries (None: :func:`cache_dir_default` at each call).
        on_compile: Progress hook, called before each compiler run.
    """

    flags: tuple[str, ...] = ("-O2",)
    cache_dir: Path | None = None
    on_compile: Callable[[str, Path], None] | None = None

    def folder(self) -> Path:
        """The cache folder this compiler uses now."""
        return Path(self.cache_dir) if self.cache_dir is not None else cache_dir_default()

    def libraries(self, funs: Sequence[ca.Function]) -> list[Path]:
        """:func:`compile_libraries` of ``funs`` with these settings (the misses side by side)."""
        return compile_libraries(funs, cache_dir=self.folder(), flags=self.flags, on_compile=self.on_compile)

    def __call__(self, fun: ca.Function) -> ca.Function:
        return compile_function(fun, cache_dir=self.folder(), flags=self.flags, on_compile=self.on_compile)


def compiled_or_vm(
    fun: ca.Function,
    enabled: bool = True,
    *,
    cache_dir: Path | None = None,
    flags: Sequence[str] = ("-O2",),
) -> ca.Function:
    """:func:`compile_function` of ``fun`` if ``enabled``, else ``fun`` itself (CasADi's VM)."""
    if not enabled:
        return fun
    return compile_function(fun, cache_dir=cache_dir, flags=flags)
