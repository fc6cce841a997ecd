"""Planning options: one frozen, validated object built at the boundary (CLI, batch spec, demo,
benchmark, Python call) and passed whole to :func:`roloma.planning.plan`."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

from ..errors import RolomaError
from ..nlp.problem3 import CONE_FORMS, OBJECTIVES, REGULARIZATION, SMOOTHNESS
from ..margins import MARGIN_RANGES, margin_problem
from ..solve import SolverOptions
from ..solve.choice import for_baseline
from ..task import Task
from .size import DEFAULT_MAX_KNOTS

#: The fewest knots a task has (:meth:`roloma.task.Task.validate`).
MIN_KNOTS = 3

#: The NLPs that plan a trajectory: Problem 1 (feasible, minimum effort) and Problem 3
#: (maximum SUF, warm-started from Problems 1 and 2).
PROBLEMS = (1, 3)


def planned_friction_coefficient(mu: float, friction_margin: float) -> float:
    """The friction coefficient a plan with ``friction_margin`` is made for: ``mu (1 - m)``
    (dimensionless); the re-check of a file compares its task's ``mu`` through this."""
    return mu * (1.0 - friction_margin)


class PlanOptionsError(RolomaError):
    """A planning option is invalid; the message names the option."""

    def __init__(self, option: str, problem: str) -> None:
        self.option = option
        super().__init__(f"plan option {option!r}: {problem}")


def _frame_weights(value: Any) -> tuple[tuple[str, float], ...]:
    """``suf_frames`` as ``((frame, weight), ...)``: from pairs or a mapping (a TOML table);
    distinct frame names, weights finite and > 0."""
    items = list(value.items()) if isinstance(value, Mapping) else value
    if isinstance(items, (str, bytes)) or not isinstance(items, (list, tuple)):
        raise PlanOptionsError("suf_frames", f"must be (frame, weight) pairs or a table of frame = weight, got {value!r}")
    out = []
    for item in items:
        if not (isinstance(item, (list, tuple)) and len(item) == 2 and isinstance(item[0], str) and item[0]):
            raise PlanOptionsError("suf_frames", f"each entry must be a (frame, weight) pair, got {item!r}")
        frame, weight = item
        if isinstance(weight, bool) or not isinstance(weight, (int, float)) or not 0 < weight < float("inf"):
            raise PlanOptionsError("suf_frames", f"the weight of {frame!r} must be a finite number > 0, got {weight!r}")
        out.append((frame, float(weight)))
    names = [f for f, _ in out]
    if len(set(names)) != len(names):
        raise PlanOptionsError("suf_frames", f"names a frame twice: {names}")
    return tuple(out)


@dataclass(frozen=True)
class PlanOptions:
    """How to plan a task.

    Attributes:
        problem: 1 (NLP Problem 1) or 3 (NLP Problem 3: maximize the SUF).
        suf_objective: Problem 3's objective: ``"sum"`` (the paper's ``max sum_k rho_k``) or
            ``"min"`` (the smallest SUF over the trajectory, plus a small share of the sum).
        smoothness: Weight of Problem 3's acceleration cost (dimensionless; 0: off, the paper's
            objective; :data:`roloma.nlp.problem3.TRACKING_SMOOTHNESS` for plans a joint-PD
            tracker must follow).
        regularization: Weight of Problem 1's baseline cost inside Problem 3's objective.
        cone_form: Problem 3's SUF cones, ``"smooth"`` or ``"squared"``
            (:func:`roloma.nlp.problem3.build_problem3`).
        suf_frame: Where Problem 3 maximizes the SUF (None: the robot's hand, and the other end
            effectors the task gives targets to, each with weight 1).
        suf_frames: Several frames where Problem 3 maximizes the SUF, each with its weight
            (``(frame, weight)`` pairs, or a mapping; weights > 0, dimensionless): with
            ``suf_objective="sum"`` the weighted sum over frames and knots, with ``"min"`` the
            smallest weighted SUF over them. Empty (default): ``suf_frame``'s rule.
        fix_legs: The leg joints stay at their angles of the initial configuration (only the
            arm moves; the paper's *nominal* version of the foot-location experiment).
        friction_margin: Plan with the friction coefficient ``mu (1 - friction_margin)``
            (dimensionless, ``0 <= m < 1``; 0: the task's ``mu``): Problems 1 and 3, the SUF's
            cones and the certificate see the smaller pyramid, the task (and a simulator) keep
            the true ``mu``; the trajectory records the margin
            (:func:`planned_friction_coefficient`).
        reach_margin: Keep every foot within ``(1 - reach_margin) L`` of its hip, and at least
            ``MIN_REACH_FRACTION L`` from it (:data:`roloma.margins.MIN_REACH_FRACTION`),
            at every knot of Problems 1 and 3 (dimensionless, ``0 <= m < 1 - MIN_REACH_FRACTION``,
            a fraction of the leg's length ``L`` at full extension,
            :meth:`~roloma.robot.Robot.leg_reach`; 0: no reach rows): the constraint group
            ``feet/reach/<foot>``, re-checked by the certificate (``feet/reach``). A foothold at
            the edge of the leg's workspace is reachable only with the leg straight, which a
            tracking controller cannot follow.
        foot_tilt_deg: Tilt no stance foot's frame by more than this [deg] from its orientation
            at the first knot, at every stance knot of Problems 1 and 3 (``0 <= deg < 90``; 0:
            no tilt rows): the constraint group ``feet/tilt/<foot>``, re-checked by the
            certificate (``feet/tilt``). A point foot may turn freely about its contact, a real
            (sphere) foot rolls; :data:`roloma.margins.TRACKING_FOOT_TILT_DEG` for plans a
            joint-PD tracker must follow.
        solver: The NLP solver's settings.
        max_knots: The largest task :func:`~roloma.planning.plan` builds (knots); a larger one
            is refused before anything is built, with its estimated size
            (:mod:`roloma.planning.size`).
    """

    problem: int = 1
    suf_objective: str = "sum"
    smoothness: float = SMOOTHNESS
    regularization: float = REGULARIZATION
    cone_form: str = "smooth"
    suf_frame: str | None = None
    suf_frames: tuple[tuple[str, float], ...] = ()
    fix_legs: bool = False
    friction_margin: float = 0.0
    reach_margin: float = 0.0
    foot_tilt_deg: float = 0.0
    solver: SolverOptions = field(default_factory=SolverOptions)
    max_knots: int = DEFAULT_MAX_KNOTS

    def __post_init__(self) -> None:
        if isinstance(self.max_knots, bool) or not isinstance(self.max_knots, int) or self.max_knots < MIN_KNOTS:
            raise PlanOptionsError("max_knots", f"must be an integer >= {MIN_KNOTS}, got {self.max_knots!r}")
        if self.problem not in PROBLEMS:
            raise PlanOptionsError("problem", f"must be one of {PROBLEMS}, got {self.problem!r}")
        if self.suf_objective not in OBJECTIVES:
            raise PlanOptionsError("suf_objective", f"must be one of {OBJECTIVES}, got {self.suf_objective!r}")
        if self.cone_form not in CONE_FORMS:
            raise PlanOptionsError("cone_form", f"must be one of {CONE_FORMS}, got {self.cone_form!r}")
        for name in ("smoothness", "regularization"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and value >= 0 and value < float("inf")):
                raise PlanOptionsError(name, f"must be a finite number >= 0, got {value!r}")
        for name in MARGIN_RANGES:
            problem = margin_problem(name, getattr(self, name))
            if problem is not None:
                raise PlanOptionsError(name, problem)
            object.__setattr__(self, name, float(getattr(self, name)))
        object.__setattr__(self, "suf_frames", _frame_weights(self.suf_frames))
        if self.suf_frames and self.suf_frame is not None:
            raise PlanOptionsError("suf_frames", "give suf_frame or suf_frames, not both")
        if self.fix_legs and self.problem != 1:
            raise PlanOptionsError("fix_legs", "applies to Problem 1 only (the nominal version of the foot experiment)")
        if not isinstance(self.solver, SolverOptions):
            raise PlanOptionsError("solver", f"must be a SolverOptions, got {type(self.solver).__name__}")

    def check_task(self, task: Task) -> None:
        """Raise :class:`PlanOptionsError` if these options do not apply to ``task`` (checked
        before any solve)."""
        if task.foot_box_m > 0 and self.problem == 3 and self.suf_objective != "sum":
            raise PlanOptionsError("suf_objective", f"{self.suf_objective!r} is not available with free foot "
                                   f"locations (foot_box_m > 0); use 'sum'")

    def planning_task(self, task: Task) -> Task:
        """``task`` as the planner sees it: its friction coefficient times ``1 - friction_margin``
        (the task itself at margin 0). The one place the margin is applied."""
        if self.friction_margin == 0.0:
            return task
        mu = planned_friction_coefficient(task.friction_coefficient, self.friction_margin)
        return replace(task, friction_coefficient=mu)

    def baseline(self) -> PlanOptions:
        """The options of the Problem 1 plan that warm-starts Problem 3 (its solver:
        :func:`~roloma.solve.choice.for_baseline`)."""
        return replace(self, problem=1, solver=for_baseline(self.solver))

    def as_dict(self) -> dict[str, Any]:
        """Plain values (for files and batch specs); :meth:`from_dict` inverts it."""
        out = asdict(self)
        out["solver"] = {k: v for k, v in out["solver"].items() if k != "extra"}
        return out

    @classmethod
    def from_dict(cls, values: dict[str, Any], where: str = "plan options") -> PlanOptions:
        """Options from plain values (unknown names are an error that lists the valid ones);
        ``solver`` is a table of :class:`~roloma.solve.SolverOptions` fields."""
        valid = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - valid)
        if unknown:
            raise PlanOptionsError(unknown[0], f"unknown in {where}; valid options are: {', '.join(sorted(valid))}")
        values = dict(values)
        solver = values.pop("solver", {})
        if isinstance(solver, dict):
            svalid = {f.name for f in fields(SolverOptions)} - {"extra"}
            bad = sorted(set(solver) - svalid)
            if bad:
                raise PlanOptionsError(f"solver.{bad[0]}", f"unknown in {where}; valid solver options are: "
                                       f"{', '.join(sorted(svalid))}")
            if "compile_flags" in solver:
                solver = {**solver, "compile_flags": tuple(solver["compile_flags"])}
            try:
                solver = SolverOptions(**solver)
            except TypeError as exc:
                raise PlanOptionsError("solver", str(exc)) from None
        try:
            return cls(solver=solver, **values)
        except TypeError as exc:
            raise PlanOptionsError("plan options", str(exc)) from None
