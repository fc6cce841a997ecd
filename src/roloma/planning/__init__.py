"""Planning: options, the pipeline (build -> solve -> certify -> SUF check) and the paper's
experiments built on it."""

from .experiments import Comparison, FootExperiment, compare, foot_experiment, paper_tables
from .options import PROBLEMS, PlanOptions, PlanOptionsError
from .pipeline import plan, warm_start
from .result import SUF_MATCH_RTOL, PlanResult, finish, verdict
from .size import CoarseTaskWarning, PlanTooLarge, SizeEstimate, estimate_size

__all__ = [
    "PROBLEMS", "CoarseTaskWarning", "Comparison", "FootExperiment", "PlanOptions", "PlanOptionsError", "PlanResult",
    "PlanTooLarge", "SUF_MATCH_RTOL", "SizeEstimate", "compare", "estimate_size", "finish", "foot_experiment",
    "paper_tables", "plan", "verdict", "warm_start",
]
