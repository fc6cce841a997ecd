"""Layout of the NLP decision vector: named per-interval components and terminal components.

The vector is ``[w_0, w_1, ..., w_{N-1}, z_N, g]`` where every stage ``w_k`` holds the same
named components (``q``, ``v``, ``tau``, ``lam``, ... in declaration order), the terminal
``z_N`` holds the state components (``q``, ``v``) and ``g`` the stage-independent ("global")
components, such as optimized foot locations (empty by default). Builders never compute offsets themselves:
they ask :meth:`VariableLayout.stage_matrix` for a component over all stages as a
(size x N) matrix and :meth:`VariableLayout.indices` for numeric positions.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ..errors import ProblemError


@dataclass(frozen=True)
class VariableLayout:
    """Stage components ``stage``, terminal components ``terminal`` and stage-independent
    components ``globals`` as (name, size) pairs."""

    stage: tuple[tuple[str, int], ...]
    terminal: tuple[tuple[str, int], ...]
    n_stages: int
    globals: tuple[tuple[str, int], ...] = ()

    @property
    def stage_size(self) -> int:
        return sum(size for _, size in self.stage)

    @property
    def terminal_size(self) -> int:
        return sum(size for _, size in self.terminal)

    @property
    def globals_size(self) -> int:
        return sum(size for _, size in self.globals)

    @property
    def size(self) -> int:
        return self.stage_size * self.n_stages + self.terminal_size + self.globals_size

    def global_indices(self, name: str) -> NDArray[np.int64]:
        """Positions in the decision vector of the stage-independent component ``name``."""
        off, size = self._offset(name, self.globals)
        start = self.stage_size * self.n_stages + self.terminal_size + off
        return np.arange(start, start + size)

    def _offset(self, name: str, parts: Sequence[tuple[str, int]]) -> tuple[int, int]:
        off = 0
        for n, size in parts:
            if n == name:
                return off, size
            off += size
        raise ProblemError(f"no component {name!r}; components: {[n for n, _ in parts]}")

    def component_size(self, name: str) -> int:
        return self._offset(name, self.stage)[1]

    def indices(self, name: str, k: int) -> NDArray[np.int64]:
        """Positions in the decision vector of component ``name`` at knot ``k``
        (``k == n_stages`` addresses the terminal knot)."""
        if k == self.n_stages:
            off, size = self._offset(name, self.terminal)
            start = self.stage_size * self.n_stages + off
        elif 0 <= k < self.n_stages:
            off, size = self._offset(name, self.stage)
            start = k * self.stage_size + off
        else:
            raise IndexError(f"knot {k} outside 0..{self.n_stages}")
        return np.arange(start, start + size)

    def locate(self, index: int) -> tuple[str, int, int | None]:
        """The inverse of :meth:`indices` and :meth:`global_indices`: the component at position
        ``index`` of the decision vector, the element within it and its knot (``n_stages``: the
        terminal knot; None: a stage-independent component)."""
        body = self.stage_size * self.n_stages
        if not 0 <= index < self.size:
            raise IndexError(f"position {index} outside 0..{self.size - 1}")
        if index < body:
            knot, off, parts = index // self.stage_size, index % self.stage_size, self.stage
        elif index < body + self.terminal_size:
            knot, off, parts = self.n_stages, index - body, self.terminal
        else:
            knot, off, parts = None, index - body - self.terminal_size, self.globals
        for name, size in parts:
            if off < size:
                return name, off, knot
            off -= size
        raise AssertionError("unreachable: the parts' sizes sum to the section's")

    def start_positions(self, name: str, ks: NDArray[np.int64]) -> NDArray[np.int64]:
        """The first position of component ``name`` at each knot of ``ks``, as
        :meth:`indices` gives it for one knot (``k == n_stages``: the terminal knot)."""
        ks = np.asarray(ks, dtype=np.int64)
        if np.any((ks < 0) | (ks > self.n_stages)):
            raise IndexError(f"knots {ks[(ks < 0) | (ks > self.n_stages)].tolist()} outside 0..{self.n_stages}")
        out = np.empty(ks.shape, dtype=np.int64)
        term = ks == self.n_stages
        if np.any(~term):
            off, _ = self._offset(name, self.stage)
            out[~term] = ks[~term] * self.stage_size + off
        if np.any(term):
            off, _ = self._offset(name, self.terminal)
            out[term] = self.stage_size * self.n_stages + off
        return out

    def has_global(self, name: str) -> bool:
        return any(n == name for n, _ in self.globals)

    def stage_matrix(self, x: ca.MX, name: str) -> ca.MX:
        """Component ``name`` over all stages as a (size x N) matrix (column k = stage k)."""
        off, size = self._offset(name, self.stage)
        W = ca.reshape(x[: self.stage_size * self.n_stages], self.stage_size, self.n_stages)
        return W[off : off + size, :]

    def terminal_vector(self, x: ca.MX, name: str) -> ca.MX:
        off, size = self._offset(name, self.terminal)
        start = self.stage_size * self.n_stages + off
        return x[start : start + size]

    def knot_matrix(self, x: ca.MX, name: str) -> ca.MX:
        """A state component at all M = N + 1 knots as a (size x M) matrix."""
        return ca.horzcat(self.stage_matrix(x, name), self.terminal_vector(x, name))

    def pack(self, values: dict[str, NDArray[np.float64]]) -> NDArray[np.float64]:
        """Build a vector from per-component arrays: stage components (N, size), state
        components may be (N + 1, size) and then also fill the terminal knot."""
        x = np.zeros(self.size)
        for name, size in self.stage:
            arr = np.asarray(values[name], dtype=float).reshape(-1, size)
            for k in range(self.n_stages):
                x[self.indices(name, k)] = arr[k]
        for name, size in self.terminal:
            arr = np.asarray(values[name], dtype=float).reshape(-1, size)
            x[self.indices(name, self.n_stages)] = arr[self.n_stages]
        for name, size in self.globals:
            x[self.global_indices(name)] = np.asarray(values.get(name, np.zeros(size)), dtype=float).reshape(size)
        return x

    def unpack(self, x: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
        """Inverse of :meth:`pack`: state components get N + 1 rows, others N rows."""
        x = np.asarray(x, dtype=float).reshape(-1)
        W = x[: self.stage_size * self.n_stages].reshape(self.n_stages, self.stage_size)
        out: dict[str, NDArray[np.float64]] = {}
        off = 0
        for name, size in self.stage:
            out[name] = W[:, off : off + size].copy()
            off += size
        for name, size in self.terminal:
            out[name] = np.vstack([out[name], x[self.indices(name, self.n_stages)]])
        for name, _ in self.globals:
            out[name] = x[self.global_indices(name)].copy()
        return out
