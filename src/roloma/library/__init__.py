"""Behaviour libraries: many instances of a task planned in batches, stored, and looked up.

A library is a folder (:mod:`.store`): an SQLite index with one row per instance (its
parameters, status, failure reason, solve time, SUF min/mean, certificate verdict and file)
and one HDF5 trajectory file per planned instance. A batch spec (:mod:`.spec`, TOML) names a
task preset, its fixed parameters, a problem, a rate and a grid or a seeded random sample of
base poses and task parameters. :func:`run_batch` (:mod:`.batch`) plans what the folder does
not record yet, on a local Dask cluster, an existing one, or in this process; each worker
(:mod:`.worker`) keeps one robot and its symbolic dynamics. :class:`BehaviourLibrary`
(:mod:`.query`) answers "which certified behaviour is nearest to this base pose?".

Public API::

    load_spec(path) -> BatchSpec;  spec.instances() -> list[Instance]
    run_batch(spec, directory, workers=2, scheduler=None, retry_failed=False, ...) -> BatchReport
    LibraryStore.open(directory).rows() -> dict[id, IndexRow]
    BehaviourLibrary.load(directory).nearest(x_m, y_m, yaw_deg, k=1, ...) -> list[Match]
    query_library(directory, x_m, y_m, yaw_deg) -> Match
    check_library(directory, spec=None, repair=True) -> CheckReport   (roloma library check)

Dask (``pip install 'roloma[cluster]'``) is imported only when a batch runs on it.
"""

from __future__ import annotations

from .batch import BatchReport, pending_instances, run_batch
from .errors import IndexDamaged, LibraryBusy, LibraryError, NoMatch, QueryError, SpecError, SpecMismatch
from .integrity import CheckReport, check_library
from .query import DEFAULT_YAW_WEIGHT_M_PER_RAD, BehaviourLibrary, Match, pose_distance, query_library, wrap_angle
from .spec import BASE_AXES, BatchSpec, GridSampling, Instance, RandomSampling, load_spec, spec_from_dict
from .store import COLUMNS, TIMING_COLUMNS, IndexRow, LibraryStore
from .worker import InstanceJob, InstanceOutcome, PlannedInstance, Planner, cached_model, plan_and_analyse, plan_instance

__all__ = [
    "BASE_AXES", "COLUMNS", "DEFAULT_YAW_WEIGHT_M_PER_RAD", "TIMING_COLUMNS", "BatchReport", "BatchSpec",
    "BehaviourLibrary", "CheckReport", "GridSampling", "IndexRow", "Instance", "IndexDamaged", "InstanceJob", "InstanceOutcome", "LibraryBusy",
    "LibraryError", "LibraryStore", "Match", "NoMatch", "PlannedInstance", "Planner", "QueryError",
    "RandomSampling", "SpecError", "SpecMismatch", "cached_model", "check_library", "load_spec", "pending_instances",
    "plan_and_analyse", "plan_instance", "pose_distance", "query_library", "run_batch", "spec_from_dict",
    "wrap_angle",
]
