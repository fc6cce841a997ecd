"""An in-process memo of the stage-wise form's symbolic work (:mod:`roloma.nlp.stagewise`).

Building the stage-wise form of a problem substitutes ``v_{k+1} = v_k + h a_k`` into every
block's function, splits off the integration rows and finds which rows depend on ``q_{k+1}``:
CasADi work of 0.15-0.26 s per build at 50 Hz that depends only on the block's function and
its signature, not on the task's numbers (those are the blocks' parameters). A second plan in
one process -- the bench's instances, a batch worker's tasks, a robot re-planning on the spot --
gets the same functions from here.

Key: the SHA-256 of the block function's ``serialize()`` text (its name and expression) and
the transform's own arguments (signature, items, rows). Value: the CasADi functions and masks,
shared (they are immutable). The memo holds at most :data:`MAX_ENTRIES` entries and is emptied
when full.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Hashable
from typing import Any, TypeVar

import casadi as ca

T = TypeVar("T")

#: Entries kept before the memo is emptied [-].
MAX_ENTRIES = 1024

#: Symbolic transforms run in this process (misses of :func:`memoized`; tests read it).
transform_count = 0

_memo: dict[Hashable, Any] = {}


def fingerprint(fun: ca.Function) -> str:
    """SHA-256 (hex) of ``fun``'s serialized text."""
    return hashlib.sha256(fun.serialize().encode()).hexdigest()


def memoized(key: Hashable, make: Callable[[], T]) -> T:
    """``make()``, or what it returned for ``key`` earlier in this process (an exception it
    raises is not kept)."""
    global transform_count
    try:
        return _memo[key]
    except KeyError:
        pass
    value = make()
    transform_count += 1
    if len(_memo) >= MAX_ENTRIES:
        _memo.clear()
    _memo[key] = value
    return value


def clear_memo() -> None:
    """Forget every memoized transform."""
    _memo.clear()
