"""The smallest unrejectable force (SUF): NLP Problem 2 of the RoLoMa paper, and its uses.

At each knot of a fixed trajectory, the SUF ``rho`` [N] is the largest force magnitude that
the robot can reject from any direction at a frame (the hand by default) by changing its
torques and contact forces linearly with the force (linear decision rules,
``lambda + K_lambda f``, ``tau + K_tau f``), without changing its motion and within its
friction and torque limits. ``rho`` is a certified lower bound on the exact worst-case
force, which :func:`exact_suf` brackets with a certified gap.

Public API::

    analyze_trajectory(robot, traj, frames=None, leg_faults=False, exact=False) -> SufAnalysis
    suf_at_knot(robot, q, tau, lam, stance=None, frame=None, ...) -> KnotSuf
    suf_constraints(Js_T, Je_T, tau, lam, Kb, rho, stance, normals, mu, tau_max, feet)
        -> list[NamedConstraint]                                   # block for NLPs 2 and 3
    RejectablePolytope.from_knot(...), exact_suf(poly, tol_N) -> ExactSuf
    suf_cones(feet, joints, stance) -> tuple[SufCone, ...]          # the one list of cones

Modules: :mod:`.friction` (pyramid rows), :mod:`.cones` (the named cone list every form
renders), :mod:`.kinematics` (Pinocchio Jacobians, knot data), :mod:`.socp` (per-knot
Clarabel SOCP), :mod:`.polytope` and :mod:`.exact` (LPs and the exact value), :mod:`.block`
(CasADi form), :mod:`.analysis` and :mod:`.results` (trajectories, files), :mod:`.testing`
(hand-made static knots). The paper's single NLP over all knots, which takes the solver's
options, is :mod:`roloma.nlp.problem2` (the transcription layer).
"""

from __future__ import annotations

from .analysis import analyze_trajectory, check_trajectory, suf_at_knot
from .block import NamedConstraint, suf_constraints
from .cones import SufCone, suf_cones
from .errors import SufError, TrajectoryRobotMismatch
from .exact import ExactSuf, exact_suf
from .friction import FRICTION_ROW_NAMES, friction_rows, tangent_basis
from .kinematics import JacobianEvaluator, KnotData, knot_data
from .polytope import LiftedPolytope, RejectablePolytope
from .results import FrameSuf, SufAnalysis
from .socp import KnotSuf, SocpSettings, SufSocp, SufSolver

__all__ = [
    "FRICTION_ROW_NAMES", "ExactSuf", "FrameSuf", "JacobianEvaluator", "KnotData", "KnotSuf",
    "LiftedPolytope", "NamedConstraint", "RejectablePolytope", "SocpSettings", "SufAnalysis",
    "SufCone", "SufError", "SufSocp", "SufSolver", "TrajectoryRobotMismatch", "analyze_trajectory",
    "check_trajectory", "exact_suf", "friction_rows", "knot_data", "suf_at_knot", "suf_cones",
    "suf_constraints", "tangent_basis",
]
