"""The inspectable NLP: decision vector, named constraint groups, objective, bounds.

``Problem`` is built by a builder (:func:`roloma.nlp.problem1.build_problem1`, ...) and can be
inspected before solving: :meth:`Problem.sizes` (in the form of the paper's Table II),
:attr:`Problem.blocks` (named constraint groups with their bounds), :meth:`Problem.violations`.
Solving is :func:`roloma.solve.solve`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ..errors import ProblemError
from ..symbolic import SymbolicDynamics
from .assembly import Assembled, Block, CostBlock, assemble, pattern_nonzeros
from .scenario import Scenario
from .variables import VariableLayout


@dataclass(frozen=True)
class ProblemSizes:
    """Counts in the form of the paper's Table II."""

    variables: int
    free_variables: int
    linear_inequalities: int
    nonlinear_equalities: int
    nonlinear_inequalities: int
    jacobian_nonzeros: int
    hessian_nonzeros: int

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)


@dataclass(frozen=True)
class HandMiss:
    """The hand target an initial guess misses most (:func:`roloma.nlp.problem1.hand_miss`).

    Attributes:
        knot: Knot of the target; ``time_s`` its time [s].
        target_m: The target point [m, world].
        distance_m: How far the guess's hand (its inverse kinematics) stays from it [m].
        base_m: The task's initial base position [m, world].
    """

    knot: int
    time_s: float
    target_m: NDArray[np.float64]
    distance_m: float
    base_m: NDArray[np.float64]

    def describe(self) -> str:
        """One sentence: which target, where, how far, and what to change."""
        point = "(" + ", ".join(f"{float(x):.3f}" for x in self.target_m) + ") m"
        base = "(" + ", ".join(f"{float(x):.2f}" for x in self.base_m[:2]) + ") m"
        horizontal = float(np.linalg.norm(self.target_m[:2] - self.base_m[:2]))
        return (f"the hand target at knot {self.knot} (t = {self.time_s:.2f} s), {point}, is out of reach: "
                f"the inverse kinematics of the initial guess misses it by {self.distance_m:.3f} m; it is "
                f"{horizontal:.2f} m (horizontally) from the base at x, y = {base}; move the target or the "
                "base closer (a preset's base_xy parameter, or [base] position in a task file)")


@dataclass
class Problem:
    """An NLP ``min f(x) s.t. lbg <= g(x) <= ubg, lbx <= x <= ubx`` made of named blocks.

    Attributes:
        scenario: The task resolved against the robot (knots, stance flags, targets).
        sym: The symbolic dynamics the blocks were written with.
        guess_hand_error_m: Largest distance [m] between the initial guess's hand and its
            targets (a large value means an unreachable target; see
            :func:`roloma.nlp.problem1.hand_error`); ``guess_hand_miss`` says which target.
        suf_frame: The frame whose SUF the problem maximizes (Problem 3), else None.
        suf_frames: Problem 3's SUF frames with their weights (the first is ``suf_frame``).
        build_time_s: Wall time [s] of building the problem (its warm start included).
        lam_g0: Multiplier guesses of the rows at ``x0`` (CasADi's sign; NaN: unknown), or
            None; used with ``SolverOptions.warm_start_duals`` (:mod:`roloma.solve.multipliers`).
    """

    name: str
    layout: VariableLayout
    x: ca.MX
    lbx: NDArray[np.float64]
    ubx: NDArray[np.float64]
    x0: NDArray[np.float64]
    scenario: Scenario
    sym: SymbolicDynamics
    blocks: list[Block] = field(default_factory=list)
    costs: list[CostBlock] = field(default_factory=list)
    guess_hand_error_m: float = 0.0
    guess_hand_miss: HandMiss | None = None
    suf_frame: str | None = None
    suf_frames: tuple[tuple[str, float], ...] = ()
    build_time_s: float = 0.0
    lam_g0: NDArray[np.float64] | None = None
    _assembled: Assembled | None = field(default=None, repr=False)
    _assembled_key: int | None = field(default=None, repr=False)

    def add(self, block: Block) -> None:
        if any(b.name == block.name for b in self.blocks):
            raise ProblemError(f"constraint block {block.name!r} added twice")
        if block.n_instances:
            self.blocks.append(block)
            self._assembled = None

    def add_cost(self, cost: CostBlock) -> None:
        self.costs.append(cost)
        self._assembled = None

    def fix(self, indices: NDArray[np.int64], values: Any) -> None:
        """Fix variables by their bounds (IPOPT removes them)."""
        self.lbx[indices] = values
        self.ubx[indices] = values
        self.x0[indices] = values

    def bound(self, indices: NDArray[np.int64], lower: Any, upper: Any) -> None:
        self.lbx[indices] = lower
        self.ubx[indices] = upper

    # ------------------------------------------------------------------ assembly
    def assembled(self, compile_fn=None) -> Assembled:  # noqa: ANN001
        """The global functions; built once per ``compile_fn`` (None: CasADi's VM)."""
        key = id(compile_fn) if compile_fn is not None else None
        if self._assembled is None or self._assembled_key != key:
            self._assembled = assemble(self.x, self.blocks, self.costs, compile_fn or (lambda f: f))
            self._assembled_key = key
        return self._assembled

    def lbg(self) -> NDArray[np.float64]:
        return np.concatenate([b.lb.flatten(order="F") for b in self.blocks]) if self.blocks else np.zeros(0)

    def ubg(self) -> NDArray[np.float64]:
        return np.concatenate([b.ub.flatten(order="F") for b in self.blocks]) if self.blocks else np.zeros(0)

    def sizes(self, compile_fn: Callable[[ca.Function], ca.Function] | None = None) -> ProblemSizes:
        """Table II counts. Fixed variables (lbx == ubx) are excluded from ``free_variables``.
        Without an assembly, the patterns of the blocks' derivatives are derived, or with a
        :class:`~roloma.codegen.Compiler` as ``compile_fn`` read from the derivation cache
        (:func:`~roloma.nlp.assembly.pattern_nonzeros`)."""
        # the patterns do not depend on how the functions are compiled: an assembly's, or the
        # blocks' own without one (building the VM's assembly for them took 0.7-1.3 s at 50 Hz)
        if self._assembled is not None:
            jac_nnz = int(self._assembled.jac_sparsity.nnz())
            hess_nnz = int(self._assembled.hess_sparsity.nnz())
        else:
            jac_nnz, hess_nnz = pattern_nonzeros(self.layout.size, self.blocks, self.costs, compile_fn)
        lin_ineq = nl_eq = nl_ineq = 0
        for b in self.blocks:
            eq = int(np.sum(b.lb == b.ub))
            if b.linear:
                lin_ineq += b.size - eq
                nl_eq += eq
            else:
                nl_eq += eq
                nl_ineq += b.size - eq
        return ProblemSizes(
            variables=self.layout.size,
            free_variables=int(np.sum(self.lbx < self.ubx)),
            linear_inequalities=lin_ineq,
            nonlinear_equalities=nl_eq,
            nonlinear_inequalities=nl_ineq,
            jacobian_nonzeros=jac_nnz,
            hessian_nonzeros=hess_nnz,
        )

    def violations(self, x: NDArray[np.float64]) -> dict[str, float]:
        """Largest bound violation of every named row group at ``x`` (0 where satisfied)."""
        x = np.asarray(x, dtype=float)
        out: dict[str, float] = {}
        for b in self.blocks:
            Z = x[b.index]
            R = np.array(b.fun.map(b.n_instances)(Z, b.params)).reshape(b.n_rows, b.n_instances)
            viol = np.maximum(b.lb - R, R - b.ub)
            for name, rows in b.named_rows():
                out[name] = max(out.get(name, 0.0), float(np.max(viol[rows], initial=0.0)))
        out["bounds"] = float(np.max(np.maximum(self.lbx - x, x - self.ubx), initial=0.0))
        return out
