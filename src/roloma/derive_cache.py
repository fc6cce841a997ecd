"""A cache of derived and compiled functions, keyed by the function they are derived from.

The assembly (:mod:`roloma.nlp.assembly`) and the stage functions
(:mod:`roloma.solve.stage_functions`) derive, from every block function, its Jacobian and
Lagrangian derivatives symbolically and compile them (:mod:`roloma.codegen`). With the compiled
libraries cached, that set-up still took 1.6-2.9 s per solve at 50 Hz: the symbolic derivation,
and generating the C source only to hash it into the library's name. :func:`derive` skips both
when nothing changed.

Key: the SHA-256 of the input function's ``serialize()`` text (about three times cheaper than
its C source: 10 ms for the blocks of Problem 1 at any rate), the derivation's name and options (``variant``), the source text of the module that
defines the derivation (an edit there derives again; the libraries stay cached, their names
are keyed by their C source), :data:`FORMAT_VERSION`, and the parts of
:func:`roloma.codegen.cache_key` (flags, compiler, CasADi version, machine).

Value: a JSON manifest ``<name>-<key>.derived.json`` beside the compiled libraries (the folder
of :func:`roloma.codegen.cache_dir_default`), written atomically (:func:`roloma.fileio.atomic_write`),
with the derivation's integer arrays (sparsity triplets) and, for each derived function, its
name and the file name of its library. A hit loads the libraries with ``casadi.external`` after
:func:`roloma.codegen.cached_library_intact` has checked each one; a missing, unreadable or
inconsistent manifest, or a missing or damaged library, is a miss: derive and compile again
(which recompiles a damaged library) and write the manifest anew. An in-process memo in front of
the manifests (same key, and the folder) gives a second solve in one process the loaded
functions without reading a file.

Only a :class:`roloma.codegen.Compiler` as ``compile_fn`` uses the cache; any other callable
(the identity of CasADi's virtual machine, a test's own compile function) gets the derivation
with its functions passed through ``compile_fn``, as before.
"""

from __future__ import annotations

import hashlib
import inspect
import json
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from . import codegen
from ._version import __version__
from .fileio import atomic_write

#: Version of the manifest's layout and of the key's composition; a change misses every entry.
FORMAT_VERSION = 1

#: Suffix of a manifest's file name.
MANIFEST_SUFFIX = ".derived.json"

#: Symbolic derivations run by :func:`derive` in this process (misses and the VM path).
derivation_count = 0

Functions = dict[str, "ca.Function | None"]
Arrays = dict[str, NDArray[np.int64]]
#: ``derivation(fun) -> (functions, arrays)``: the derived SX functions (uncompiled; None for
#: one that is absent) by role, and integer arrays (sparsity triplets) by name.
Derivation = Callable[[ca.Function], tuple[Functions, Arrays]]


@dataclass(frozen=True)
class Derived:
    """The functions of a derivation, compiled (or as ``compile_fn`` returned them), and its
    integer arrays (read-only: a cached entry is shared)."""

    functions: Mapping[str, ca.Function | None]
    arrays: Mapping[str, NDArray[np.int64]]
    #: Each compiled function's symbol and library by role (the cache's entries only), for a
    #: caller that calls the compiled code itself (:mod:`roloma.solve.stage_blocks`).
    libraries: Mapping[str, tuple[str, Path]] = field(default_factory=dict)


_memo: dict[tuple[str, str], Derived] = {}


def clear_memo() -> None:
    """Forget the derivations loaded in this process (the manifests on disk stay)."""
    _memo.clear()


def derive(fun: ca.Function, derivation: Derivation, variant: str,
           compile_fn: Callable[[ca.Function], ca.Function]) -> Derived:
    """``derivation(fun)`` with its functions compiled by ``compile_fn``, from the cache when
    ``compile_fn`` is a :class:`~roloma.codegen.Compiler`.

    Args:
        fun: The input block function (SX).
        derivation: Derives ``fun``'s functions and arrays (see :data:`Derivation`); a
            module-level function or a lambda of the module that owns the derivation.
        variant: Names the derivation and every option that changes its result
            (``"stage_block linear=False"``); part of the key.
        compile_fn: :class:`~roloma.codegen.Compiler` (cached), or any function-to-function map.

    Raises:
        CompilerNotFound, CompilationFailed: As :func:`roloma.codegen.compile_function`.
    """
    return derive_all([(fun, derivation, variant)], compile_fn)[0]


#: One job of :func:`derive_all`: ``(fun, derivation, variant)`` as :func:`derive`'s arguments.
Job = tuple[ca.Function, Derivation, str]


def derive_all(jobs: Sequence[Job], compile_fn: Callable[[ca.Function], ca.Function]) -> list[Derived]:
    """:func:`derive` of every job, in order; the libraries of all the misses are compiled
    together, side by side (:meth:`~roloma.codegen.Compiler.libraries`): a cold start's
    compiler runs, not one after the other. The same results as the jobs one at a time."""
    if not isinstance(compile_fn, codegen.Compiler):
        out = []
        for fun, derivation, _ in jobs:
            functions, arrays = _run(derivation, fun)
            out.append(Derived({k: None if f is None else compile_fn(f) for k, f in functions.items()}, arrays))
        return out
    root = compile_fn.folder()
    folder = str(root.absolute())
    slots: list[tuple[str, str]] = []
    misses: dict[tuple[str, str], tuple[Path, str, str, Functions, Arrays]] = {}
    for fun, derivation, variant in jobs:
        key = derivation_key(fun, derivation, variant, compile_fn)
        slot = (folder, key)
        slots.append(slot)
        if slot in _memo or slot in misses:
            continue
        manifest = manifest_path(root, fun, key)
        hit = _load(manifest, key)
        if hit is not None:
            _memo[slot] = hit
        else:
            misses[slot] = (manifest, key, variant, *_run(derivation, fun))
    roles = [(slot, role, f) for slot, (_, _, _, functions, _) in misses.items()
             for role, f in functions.items() if f is not None]
    compiled = compile_fn.libraries([f for *_, f in roles]) if roles else []
    libraries = dict(zip(((slot, role) for slot, role, _ in roles), compiled))
    for slot, (manifest, key, variant, functions, arrays) in misses.items():
        hit, payload = _compiled(functions, arrays, {role: libraries[slot, role] for role, f in functions.items()
                                                     if f is not None})
        _write(manifest, key, variant, payload)
        _memo[slot] = hit
    return [Derived(dict(h.functions), dict(h.arrays), dict(h.libraries)) for h in (_memo[s] for s in slots)]


def derivation_key(fun: ca.Function, derivation: Derivation, variant: str, compiler: codegen.Compiler) -> str:
    """SHA-256 (hex) of everything that determines ``derivation(fun)`` compiled by ``compiler``."""
    text = "\n--\n".join((f"roloma-derivation {FORMAT_VERSION}", variant,
                          _module_source_digest(derivation.__module__), fun.serialize()))
    return codegen.cache_key(text, compiler.flags, codegen.compiler_path())


def manifest_path(folder: Path, fun: ca.Function, key: str) -> Path:
    """The manifest of ``fun``'s derivation under ``key`` in ``folder``."""
    return folder / f"{fun.name()}-{key[:32]}{MANIFEST_SUFFIX}"


@lru_cache(maxsize=None)
def _module_source_digest(module: str) -> str:
    """SHA-256 (hex) of the source of ``module`` (the derivation's code is part of the key;
    without a source file, as in a byte-code-only install, the package version stands for it)."""
    try:
        text = inspect.getsource(sys.modules[module])
    except (KeyError, OSError, TypeError):
        text = f"{module} {__version__}"
    return hashlib.sha256(text.encode()).hexdigest()


def _run(derivation: Derivation, fun: ca.Function) -> tuple[Functions, Arrays]:
    """``derivation(fun)``, its arrays as read-only int64 arrays."""
    global derivation_count
    derivation_count += 1
    functions, arrays = derivation(fun)
    return functions, {name: _frozen(a) for name, a in arrays.items()}


def _frozen(values: Any) -> NDArray[np.int64]:
    a = np.array(values, dtype=np.int64)
    a.setflags(write=False)
    return a


def _compiled(functions: Functions, arrays: Arrays, libraries: Mapping[str, Path]) -> tuple[Derived, dict[str, Any]]:
    """A derivation's functions loaded from their compiled ``libraries`` (by role), and the
    manifest's payload that records it."""
    loaded: dict[str, ca.Function | None] = {}
    entries: dict[str, dict[str, str] | None] = {}
    symbols: dict[str, tuple[str, Path]] = {}
    for role, f in functions.items():
        if f is None:
            loaded[role], entries[role] = None, None
            continue
        library = libraries[role]
        loaded[role] = ca.external(f.name(), str(library))
        entries[role] = {"name": f.name(), "library": library.name}
        symbols[role] = (f.name(), library)
    payload = {"functions": entries, "arrays": {name: a.tolist() for name, a in arrays.items()}}
    return Derived(loaded, arrays, symbols), payload


def _payload_digest(payload: Any) -> str:
    return hashlib.sha256(json.dumps(payload, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def _write(manifest: Path, key: str, variant: str, payload: dict[str, Any]) -> None:
    """Write the manifest (atomically: a reader sees the old file, none, or this one)."""
    content = {"format": FORMAT_VERSION, "key": key, "variant": variant,
               "sha256": _payload_digest(payload), **payload}
    atomic_write(manifest, lambda tmp: tmp.write_text(json.dumps(content, separators=(",", ":"))))


def _load(manifest: Path, key: str) -> Derived | None:
    """The derivation ``manifest`` records, its libraries loaded; None if the manifest is
    missing, unreadable, damaged (its payload's SHA-256), not this key's, or a library is
    missing or damaged."""
    try:
        content = json.loads(manifest.read_text())
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    if not (isinstance(content, dict) and content.get("format") == FORMAT_VERSION and content.get("key") == key
            and isinstance(content.get("functions"), dict) and isinstance(content.get("arrays"), dict)):
        return None
    if content.get("sha256") != _payload_digest({"functions": content["functions"], "arrays": content["arrays"]}):
        return None
    arrays: Arrays = {}
    for name, values in content["arrays"].items():
        if not (isinstance(values, list) and all(isinstance(v, int) for v in values)):
            return None
        arrays[name] = _frozen(values)
    functions: dict[str, ca.Function | None] = {}
    libraries: dict[str, tuple[str, Path]] = {}
    for role, entry in content["functions"].items():
        if entry is None:
            functions[role] = None
            continue
        if not (isinstance(entry, dict) and isinstance(entry.get("name"), str)
                and isinstance(entry.get("library"), str) and Path(entry["library"]).name == entry["library"]):
            return None
        library = manifest.parent / entry["library"]
        if not codegen.cached_library_intact(library):
            return None
        try:
            functions[role] = ca.external(entry["name"], str(library))
        except RuntimeError:  # CasADi: no such function in the library
            return None
        libraries[role] = (entry["name"], library)
    return Derived(functions, arrays, libraries)
