"""The per-knot SUF second-order cone program (NLP Problem 2 at one knot), solved by Clarabel.

Variables ``x = [rho, Kb_lambda]`` with ``Kb_lambda = rho K_lambda`` (3 rows per foot whose
gain is free, 3 columns: the components of the hand force). Constraints (``docs/method.md`` §3):

* ``suf/base`` (18 equalities): ``J_s,base^T Kb_lambda + rho J_e,base^T = 0``;
* ``rho >= 0``;
* ``friction/<foot>/<row>``: ``a^T lambda + || a^T Kb_i ||_2 <= 0`` for the pyramid rows
  of every stance foot (:mod:`roloma.suf.friction`); the ``-n`` row is implied by the
  ``+t``/``-t`` pair (:data:`roloma.suf.cones.IMPLIED_ROWS`) and gets no cone, but is still
  checked on the knot's own forces;
* ``torque/<joint>/<side>``: ``|| e_j^T Kb_tau ||_2 <= tau_max_j - |tau_j|`` with
  ``Kb_tau = -(J_s,joints^T Kb_lambda + rho J_e,joints^T)``.

The torque cones are the paper's two cones per joint (``tau_j + ||.|| <= tau_max_j`` and
``-tau_j + ||.|| <= tau_max_j``) merged into one: both have the same ``||e_j^T Kb_tau||``, so
the pair is exactly equivalent to the single cone with the smaller margin; ``<side>`` names
the limit that margin belongs to (``upper`` if ``tau_j >= 0``). A joint whose ``Kb_tau`` row
involves no gain (an arm joint: the feet do not depend on it) gives the linear row
``rho ||J_e,j|| <= tau_max_j - |tau_j|``; a joint involving neither gains nor the SUF frame
gives a constant condition, checked before solving, like the friction rows of a faulted leg.

The cones, their order and their names come from the one cone list of :mod:`roloma.suf.cones`
(the list the NLP block renders too): its friction cones of the feet with free gains, minus
the implied ones, and its torque cones, the two of a joint merged.

The conic data (scipy CSC) is built once per pattern (which feet have free gains, which are
in stance) from the structural sparsity of the Jacobians; between knots only ``A.data`` and
``b`` change, through one gather from a vector of the knot's numbers.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import clarabel
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from .cones import FRICTION, TORQUE, SufCone, suf_cones
from .errors import SufError
from .friction import FRICTION_ROW_NAMES
from .kinematics import BASE_ROWS, JacobianPattern, KnotData

N_ROWS = len(FRICTION_ROW_NAMES)
N_BASE = BASE_ROWS.stop - BASE_ROWS.start


#: Clarabel's statuses that count as solved (``AlmostSolved``: its reduced tolerances, 5e-5).
SOLVED_STATUSES = ("Solved", "AlmostSolved")


@dataclass(frozen=True)
class SocpSettings:
    """Clarabel settings of the per-knot SOCP.

    Attributes:
        tol: Clarabel's ``tol_gap_abs``, ``tol_gap_rel`` and ``tol_feas`` (1e-8: rho to about
            1e-8 relative; measured ~12 interior-point iterations per knot).
        max_iter: Iteration limit.
        margin_tol: A constraint violated by the trajectory itself by less than this [N or
            N m] counts as active (margin 0); by more, the knot is infeasible (rho NaN).
    """

    tol: float = 1e-8
    max_iter: int = 100
    margin_tol: float = 1e-6

    def clarabel(self) -> clarabel.DefaultSettings:
        s = clarabel.DefaultSettings()
        s.verbose = False
        s.max_iter = self.max_iter
        s.tol_gap_abs = s.tol_gap_rel = s.tol_feas = self.tol
        # Data updates need presolve and chordal decomposition off; equilibration and
        # iterative refinement cost ~30 % per solve on this tiny, well-scaled problem.
        s.presolve_enable = False
        s.chordal_decomposition_enable = False
        s.equilibrate_enable = False
        s.iterative_refinement_enable = False
        s.max_threads = 1
        return s

    def fallback_clarabel(self) -> clarabel.DefaultSettings:
        """The retry of a knot not solved: equilibrated and refined (TALOS's knots, 8 contacts and
        28 joints, can be too badly scaled for the fast settings)."""
        s = self.clarabel()
        s.equilibrate_enable = s.iterative_refinement_enable = True
        return s


@dataclass(frozen=True)
class KnotSuf:
    """The SUF at one knot.

    Attributes:
        rho: Smallest unrejectable force [N] (linear-decision-rule bound); NaN if not solved.
        status: Clarabel's status (``Solved``, ``AlmostSolved``, ...) or ``InfeasibleKnot``.
            ``AlmostSolved`` (Clarabel's reduced tolerances, 5e-5) counts as success: it
            occurs when a single linear row (an arm joint's torque) fixes rho and the gains
            are not unique; rho then still matched the LPs to ~1e-7 in the tests.
        Kb_lambda: (3 n_feet, 3) scaled gains ``rho K_lambda`` [N/N * N]; zero rows for feet
            without free gains.
        Kb_tau: (n_j, 3) scaled torque gains [N m].
        limiting: Name of the cone with the largest dual (e.g. ``friction/LF_FOOT/+t``).
        limiting_dual: Its dual ``d rho / d margin`` [N/N or N/(N m)].
        cone_names, cone_duals, cone_slacks: Every inequality cone, its dual and its slack
            ``margin - ||u||`` [N or N m] at the solution.
        iterations, solve_time_s: Clarabel's.
        reason: Why the knot failed, if it did.
    """

    rho: float
    status: str
    Kb_lambda: NDArray[np.float64]
    Kb_tau: NDArray[np.float64]
    limiting: str = ""
    limiting_dual: float = float("nan")
    cone_names: tuple[str, ...] = ()
    cone_duals: NDArray[np.float64] | None = None
    cone_slacks: NDArray[np.float64] | None = None
    iterations: int = 0
    solve_time_s: float = 0.0
    reason: str = ""

    @property
    def success(self) -> bool:
        return self.status in ("Solved", "AlmostSolved")


class SufSocp:
    """The conic problem of one pattern: ``min -rho  s.t.  A x + s = b, s in K``.

    Args:
        pattern: Structural sparsity of the Jacobians.
        frame: SUF frame (a key of ``pattern.frame_support``).
        free_gain: (n_feet,) feet whose gain rows are variables.
        stance: (n_feet,) feet in contact; ``free_gain`` must be a subset.
        settings: Solver settings.
    """

    def __init__(
        self,
        pattern: JacobianPattern,
        frame: str,
        free_gain: tuple[bool, ...],
        stance: tuple[bool, ...],
        settings: SocpSettings | None = None,
    ) -> None:
        if any(g and not s for g, s in zip(free_gain, stance)):
            raise SufError("a foot in swing cannot have free gains (its Kb_lambda rows are zero)")
        self.pattern = pattern
        self.frame = frame
        self.settings = settings or SocpSettings()
        self.feet = pattern.feet
        self.joints = pattern.joint_names
        nf, nj = len(self.feet), len(self.joints)
        self.nv = 6 + nj
        self.free_feet = tuple(i for i in range(nf) if free_gain[i])
        self.stance = np.asarray(stance, dtype=bool)
        self.n_variables = 1 + 9 * len(self.free_feet)
        fs = pattern.frame_support[frame]
        soc, lin = [], []
        for j in range(nj):
            if any(pattern.foot_support[f, 6 + j] for f in self.free_feet):
                soc.append(j)
            elif fs[6 + j]:
                lin.append(j)
        self.soc_joints, self.linear_joints = np.array(soc, int), np.array(lin, int)
        self.constant_joints = np.array(sorted(set(range(nj)) - set(soc) - set(lin)), int)
        self.constant_friction = [f for f in range(nf) if stance[f] and not free_gain[f]]
        cones = suf_cones(self.feet, self.joints, stance)
        self._by_key = {(c.kind, c.index, c.row_index): c for c in cones}
        #: Friction cones with a cone in this program (free gains, not implied), in row order.
        self.friction_cones: tuple[SufCone, ...] = tuple(
            c for c in cones if c.kind == FRICTION and free_gain[c.index] and not c.implied)
        self._build()
        self._solver: clarabel.DefaultSolver | None = None

    # ------------------------------------------------------------------ layout
    def kb_index(self, slot: int, k: int, c: int) -> int:
        """Index in ``x`` of ``Kb_lambda[3 foot + k, c]`` for the ``slot``-th free foot."""
        return 1 + 9 * slot + 3 * k + c

    def _value_offsets(self) -> dict[str, int]:
        nf, nj = len(self.feet), len(self.joints)
        sizes = {"js": self.nv * 3 * nf, "je": self.nv * 3, "fr": nf * N_ROWS * 3, "norm": nj, "one": 1}
        offsets, at = {}, 0
        for key, size in sizes.items():
            offsets[key] = at
            at += size
        return offsets

    def _build(self) -> None:
        nf = len(self.feet)
        off = self._value_offsets()
        fs = self.pattern.frame_support[self.frame]
        js = lambda r, col: off["js"] + r * 3 * nf + col  # noqa: E731 - source of Js_T[r, col]
        je = lambda r, c: off["je"] + r * 3 + c  # noqa: E731
        rows, cols, src, sign = [], [], [], []

        def put(row: int, col: int, s: int, sg: float) -> None:
            rows.append(row), cols.append(col), src.append(s), sign.append(sg)

        row = 0
        for i in range(N_BASE):  # suf/base: J_s,base^T Kb + rho J_e,base^T = 0
            for c in range(3):
                for slot, f in enumerate(self.free_feet):
                    for k in range(3):
                        put(row, self.kb_index(slot, k, c), js(i, 3 * f + k), 1.0)
                if fs[i]:
                    put(row, 0, je(i, c), 1.0)
                row += 1
        self.rho_row = row
        put(row, 0, off["one"], -1.0)  # rho >= 0
        row += 1
        self.linear_rows = np.arange(row, row + len(self.linear_joints))
        for j in self.linear_joints:  # rho ||J_e,j|| <= margin_j
            put(row, 0, off["norm"] + j, 1.0)
            row += 1
        self.friction_t_rows = []
        slot_of = {f: slot for slot, f in enumerate(self.free_feet)}
        for cone in self.friction_cones:  # (margin, a^T Kb_f) in SOC
            f, r, slot = cone.index, cone.row_index, slot_of[cone.index]
            self.friction_t_rows.append((f, r, row))
            for c in range(3):
                for k in range(3):
                    put(row + 1 + c, self.kb_index(slot, k, c), off["fr"] + (f * N_ROWS + r) * 3 + k, -1.0)
            row += 4
        self.torque_t_rows = []
        for j in self.soc_joints:  # (margin, Kb_tau[j]) in SOC, Kb_tau = -(Js_T Kb + rho Je_T)
            self.torque_t_rows.append((j, row))
            for c in range(3):
                for slot, f in enumerate(self.free_feet):
                    if self.pattern.foot_support[f, 6 + j]:
                        for k in range(3):
                            put(row + 1 + c, self.kb_index(slot, k, c), js(6 + j, 3 * f + k), 1.0)
                if fs[6 + j]:
                    put(row + 1 + c, 0, je(6 + j, c), 1.0)
            row += 4
        self.n_rows = row
        order = np.lexsort((np.array(rows), np.array(cols)))
        self._src = np.array(src)[order]
        self._sign = np.array(sign)[order]
        indptr = np.searchsorted(np.array(cols)[order], np.arange(self.n_variables + 1))
        self.A = sp.csc_matrix(
            (np.zeros(len(order)), np.array(rows)[order], indptr), shape=(self.n_rows, self.n_variables)
        )
        self.P = sp.csc_matrix((self.n_variables, self.n_variables))
        self.q = np.zeros(self.n_variables)
        self.q[0] = -1.0  # maximize rho
        n_lin = 1 + len(self.linear_joints)
        n_soc = len(self.friction_t_rows) + len(self.torque_t_rows)
        self.cones = [clarabel.ZeroConeT(3 * N_BASE), clarabel.NonnegativeConeT(n_lin)]
        self.cones += [clarabel.SecondOrderConeT(4) for _ in range(n_soc)]
        self._fr_t = np.array([r for _, _, r in self.friction_t_rows], int)
        self._fr_fr = np.array([(f, r) for f, r, _ in self.friction_t_rows], int).reshape(-1, 2)
        self._tq_t = np.array([r for _, r in self.torque_t_rows], int)
        # Cone names (the list's): a joint's merged torque cone carries the name of its upper or
        # lower cone, the side of the smaller margin, chosen per knot.
        fr_names = [c.name for c in self.friction_cones]
        n_lin_t = len(self.linear_joints)
        upper, lower = ([self._by_key[TORQUE, int(j), side].name for j in self.linear_joints] for side in (0, 1))
        upper_soc, lower_soc = ([self._by_key[TORQUE, int(j), side].name for j in self.soc_joints] for side in (0, 1))
        self._names_upper = np.array(upper + fr_names + upper_soc, dtype=object)
        self._names_lower = np.array(lower + fr_names + lower_soc, dtype=object)
        # Joint of each cone (friction cones: any index; their two names are equal).
        self._cone_joint = np.array(
            list(self.linear_joints) + [0] * len(fr_names) + list(self.soc_joints), dtype=int)
        self._t_rows = np.concatenate([self.linear_rows, self._fr_t, self._tq_t]).astype(int)
        self._soc_u = self._t_rows[n_lin_t:, None] + np.arange(1, 4)
        # x[1:] -> entries of the row-major (3 n_feet, 3) gain matrix.
        self._kb_dst = np.concatenate([np.arange(9 * f, 9 * f + 9) for f in self.free_feet]).astype(int) \
            if self.free_feet else np.zeros(0, int)
        self.sizes = dict(
            variables=self.n_variables, equalities=3 * N_BASE, soc=n_soc, linear=n_lin, rows=self.n_rows,
            nonzeros=int(self.A.nnz),
        )

    # ------------------------------------------------------------------ numbers
    def fill(self, knot: KnotData) -> tuple[NDArray, NDArray, str]:
        """``(A.data, b, reason)`` for a knot; ``reason`` is non-empty if the knot itself
        violates a limit by more than ``margin_tol`` (then the SOCP is infeasible)."""
        je_j = knot.Je_T[6:]
        norms = np.sqrt((je_j * je_j).sum(axis=1))
        values = np.concatenate([knot.Js_T.ravel(), knot.Je_T.ravel(), knot.friction.ravel(), norms, [1.0]])
        data = self._sign * values[self._src]
        tq = knot.torque_margin()
        fr = knot.friction_margin()
        reason = ""
        tol = self.settings.margin_tol
        if tq.min() < -tol or (self.stance.any() and fr[self.stance].min() < -tol):
            reason = self._check_margins(tq, fr, knot.tau)
        tq, fr = np.maximum(tq, 0.0), np.maximum(fr, 0.0)  # within margin_tol of active: active
        b = np.zeros(self.n_rows)
        b[self.linear_rows] = tq[self.linear_joints]
        if len(self._fr_t):
            b[self._fr_t] = fr[self._fr_fr[:, 0], self._fr_fr[:, 1]]
        b[self._tq_t] = tq[self.soc_joints]
        return data, b, reason

    def _check_margins(self, tq: NDArray, fr: NDArray, tau: NDArray) -> str:
        tol = self.settings.margin_tol
        bad = [
            f"{self._by_key[TORQUE, int(j), 0 if tau[j] >= 0 else 1].name} violated by {-tq[j]:.3g} N m"
            for j in np.flatnonzero(tq < -tol)
        ]
        for f in np.flatnonzero(self.stance):
            bad += [
                f"{self._by_key[FRICTION, int(f), int(r)].name} violated by {-fr[f, r]:.3g} N"
                for r in np.flatnonzero(fr[f] < -tol)
            ]
        return "; ".join(bad)

    def cone_names(self, tau: NDArray) -> tuple[str, ...]:
        """Names of the inequality cones (linear torque rows, friction, torque), in row order."""
        return tuple(np.where(tau[self._cone_joint] >= 0, self._names_upper, self._names_lower))

    # ------------------------------------------------------------------ solve
    def solve(self, knot: KnotData, relax: dict[str, float] | None = None) -> KnotSuf:
        """Solve the SOCP of one knot; a failure is a result with ``rho = NaN``, never hidden.

        ``relax`` adds margin [N or N m] to named cones (``{"torque/LF_KFE/upper": 5.0}``):
        what-if studies of a limiting constraint.
        """
        nf, nj = len(self.feet), len(self.joints)
        data, b, reason = self.fill(knot)
        if relax:
            names = self.cone_names(knot.tau)
            for name, extra in relax.items():
                if name not in names:
                    raise SufError(f"no cone {name!r} in this problem; cones are: {', '.join(names)}")
                b[self._t_rows[names.index(name)]] += extra
        if reason:
            return KnotSuf(float("nan"), "InfeasibleKnot", np.full((3 * nf, 3), np.nan),
                           np.full((nj, 3), np.nan), reason=reason)
        t0 = time.perf_counter()
        if self._solver is None:
            self.A.data[:] = data
            self._solver = clarabel.DefaultSolver(self.P, self.q, self.A, b, self.cones, self.settings.clarabel())
        else:
            self._solver.update(A=data, b=b)
        sol = self._solver.solve()
        if str(sol.status) not in SOLVED_STATUSES:  # one retry, equilibrated and refined
            self.A.data[:] = data
            sol = clarabel.DefaultSolver(self.P, self.q, self.A, b, self.cones, self.settings.fallback_clarabel()).solve()
        elapsed = time.perf_counter() - t0
        status = str(sol.status)
        x, z, s = np.asarray(sol.x), np.asarray(sol.z), np.asarray(sol.s)
        kb = np.zeros(9 * nf)
        kb[self._kb_dst] = x[1:]
        kb = kb.reshape(3 * nf, 3)
        rho = float(x[0])
        kb_tau = -(knot.Js_T[6:] @ kb + rho * knot.Je_T[6:])
        names = self.cone_names(knot.tau)
        t_rows = self._t_rows
        duals = z[t_rows]
        slacks = s[t_rows].copy()
        n_lin = len(self.linear_rows)
        if len(self._soc_u):
            u = s[self._soc_u]
            slacks[n_lin:] -= np.sqrt((u * u).sum(axis=1))
        ok = status in SOLVED_STATUSES
        best = int(np.argmax(duals)) if len(duals) and ok else -1
        return KnotSuf(
            rho=rho if ok else float("nan"),
            status=status,
            Kb_lambda=kb if ok else np.full_like(kb, np.nan),
            Kb_tau=kb_tau if ok else np.full_like(kb_tau, np.nan),
            limiting=names[best] if best >= 0 else "",
            limiting_dual=float(duals[best]) if best >= 0 else float("nan"),
            cone_names=names,
            cone_duals=duals,
            cone_slacks=slacks,
            iterations=int(sol.iterations),
            solve_time_s=elapsed,
            reason="" if ok else f"Clarabel: {status}",
        )


class SufSolver:
    """Per-knot SUF solves with the conic structure cached per pattern (frame, gains, stance)."""

    def __init__(self, pattern: JacobianPattern, settings: SocpSettings | None = None) -> None:
        self.pattern = pattern
        self.settings = settings or SocpSettings()
        self._problems: dict[tuple, SufSocp] = {}

    def problem(self, frame: str, free_gain: NDArray[np.bool_], stance: NDArray[np.bool_]) -> SufSocp:
        """The (cached) conic problem of a pattern."""
        key = (frame, tuple(bool(g) for g in free_gain), tuple(bool(s) for s in stance))
        if key not in self._problems:
            self._problems[key] = SufSocp(self.pattern, frame, key[1], key[2], self.settings)
        return self._problems[key]

    def solve(self, knot: KnotData) -> KnotSuf:
        return self.problem(knot.frame, knot.free_gain, knot.stance).solve(knot)
