"""roloma: robust whole-body loco-manipulation planning for legged robots with arms.

The method of the RoLoMa paper (Ferrolho et al.; ``docs/method.md``): NLP Problem 1
(whole-body trajectory optimization), Problem 2 (the smallest unrejectable force, SUF, of a
trajectory) and Problem 3 (the trajectory that maximizes it). The layers and what each owns:
``docs/architecture.md``.

Public API (everything a script needs; deeper modules are for extending the method)::

    robot = roloma.load_robot("anymal_kinova")                # Robot (Pinocchio model, limits)
    task = roloma.preset_task("wheel")                        # Task; or roloma.load_task("t.toml")
    result = roloma.plan(task, robot, roloma.PlanOptions(problem=3))   # PlanResult
    if result.success:                                        # solver converged and certified
        roloma.save_trajectory(result.trajectory, "wheel.h5")
    traj = roloma.load_trajectory("wheel.h5")                 # Trajectory
    analysis = roloma.analyze_trajectory(robot, traj)         # SufAnalysis: the SUF per knot

Every error raised on purpose derives from :class:`RolomaError`.

The names are loaded on first use (PEP 562 ``__getattr__``): ``import roloma`` imports no
NumPy, Pinocchio or CasADi, so the CLI and ``roloma --help`` stay fast, and importing the
package changes nothing in the process (no environment variables; the CLI sets its thread
counts itself, see :func:`roloma.__main__.main`).
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

from ._version import __version__

if TYPE_CHECKING:  # for type checkers and IDEs; at run time ``__getattr__`` loads them
    from .errors import RolomaError
    from .planning import PlanOptions, PlanResult, plan
    from .robot import Robot, load_robot
    from .suf import SufAnalysis, analyze_trajectory
    from .task import Task, load_task, preset_task
    from .trajectory import Trajectory, load_trajectory, save_trajectory

# public name -> module that defines it (relative to this package)
_EXPORTS: dict[str, str] = {
    "load_robot": ".robot", "Robot": ".robot",
    "Task": ".task", "preset_task": ".task", "load_task": ".task",
    "PlanOptions": ".planning", "plan": ".planning", "PlanResult": ".planning",
    "analyze_trajectory": ".suf", "SufAnalysis": ".suf",
    "Trajectory": ".trajectory", "load_trajectory": ".trajectory", "save_trajectory": ".trajectory",
    "RolomaError": ".errors",
}

__all__ = [
    "load_robot", "Robot", "Task", "preset_task", "load_task", "PlanOptions", "plan",
    "PlanResult", "analyze_trajectory", "SufAnalysis", "Trajectory", "load_trajectory",
    "save_trajectory", "RolomaError", "__version__",
]


def __getattr__(name: str) -> Any:
    """Load a public name from its module on first access and keep it (PEP 562)."""
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(module, __name__), name)
    globals()[name] = value  # later accesses skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
