"""Fakes for tests and benchmarks: a fast planner and synthetic libraries (no IPOPT).

:class:`FakePlanner` returns a small, valid trajectory and a made-up SUF that is a fixed
function of the instance (so a re-run reproduces it exactly); it can sleep, fail given
instances, and leave a marker file per call (``<id>.<pid>.<ns>``) so a test can see which
worker process started which instance and how often.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass

import numpy as np

from ..trajectory import Trajectory
from .spec import BatchSpec, Instance, spec_from_dict
from .store import IndexRow, LibraryStore
from .worker import InstanceJob, PlannedInstance


def fake_suf_N(inst: Instance, n_knots: int) -> np.ndarray:
    """A made-up per-knot SUF [N] that falls with the distance from the nominal base pose."""
    base = 40.0 - 100.0 * math.hypot(inst.base_x_m, inst.base_y_m) - 10.0 * abs(math.radians(inst.base_yaw_deg))
    return base + 0.5 * np.sin(np.arange(n_knots - 1))


def synthetic_trajectory(inst: Instance, n_knots: int = 5, dt_s: float = 0.2) -> Trajectory:
    """A valid trajectory (2 joints, 1 foot, standing still) with the base at ``inst``'s pose."""
    m, n, nj = n_knots, n_knots - 1, 2
    q = np.zeros((m, 6 + nj))
    q[:, 0], q[:, 1], q[:, 2] = inst.base_x_m, inst.base_y_m, 0.5
    q[:, 5] = math.tan(math.radians(inst.base_yaw_deg) / 4.0)  # MRP of a yaw about z
    return Trajectory(
        t=dt_s * np.arange(m), q=q, v=np.zeros((m, 6 + nj)), tau=np.zeros((n, nj)),
        contact_forces=np.tile([0.0, 0.0, 100.0], (n, 1, 1)), contact_schedule=np.ones((m, 1), bool),
        contact_normals=np.array([[0.0, 0.0, 1.0]]), hand_force=np.zeros((n, 3)), foot_frames=("FOOT",),
        hand_frame="HAND", joint_names=("j1", "j2"), robot="fake", problem=0, success=True,
    )


@dataclass(frozen=True)
class FakePlanner:
    """A planner (:class:`~roloma.library.worker.Planner`) that takes ``delay_s`` [s], fails
    the instances in ``fail_ids`` and succeeds on the others."""

    delay_s: float = 0.0
    fail_ids: frozenset[str] = frozenset()
    marker_dir: str | None = None
    n_knots: int = 5

    def __call__(self, task: object, job: InstanceJob) -> PlannedInstance:
        inst = job.instance
        if self.marker_dir is not None:
            marker = os.path.join(self.marker_dir, f"{inst.instance_id}.{os.getpid()}.{time.time_ns()}")
            with open(marker, "w"):
                pass
        time.sleep(self.delay_s)
        if inst.instance_id in self.fail_ids:
            return PlannedInstance(False, "fake failure (FakePlanner.fail_ids)", "Fake_Failure", 3,
                                   self.delay_s, 0.0, False, "fake: 1.0e+00 (tolerance 1e-06)")
        rho = fake_suf_N(inst, self.n_knots)
        traj = synthetic_trajectory(inst, self.n_knots)
        traj.extras[f"suf/{traj.hand_frame}/rho"] = rho  # where the real planner keeps it (library check reads it)
        return PlannedInstance(True, None, "Fake_Solved", 1, self.delay_s, 0.0, True,
                               "fake: 0.000e+00 (tolerance 1e-06)", rho, traj)


def synthetic_spec(n: int, seed: int = 0) -> BatchSpec:
    """A wheel spec of ``n`` random base poses (x, y in [-0.3, 0.3] m, yaw in [-180, 180) deg)."""
    return spec_from_dict({
        "name": "synthetic", "preset": "wheel", "rate_hz": 10.0,
        "random": {"n": n, "seed": seed, "bounds": {
            "base_x_m": [-0.3, 0.3], "base_y_m": [-0.3, 0.3], "base_yaw_deg": [-180.0, 180.0]}},
    })


def synthetic_library(directory: str | os.PathLike, n: int = 1000, seed: int = 0,
                      failed_every: int = 10) -> BatchSpec:
    """Write the index of a library of ``n`` random base poses (every ``failed_every``-th
    failed, the others planned with :func:`fake_suf_N`) without trajectory files; for
    look-up tests and timings."""
    spec = synthetic_spec(n, seed)
    rows = []
    for inst in spec.instances():
        if failed_every and inst.ordinal % failed_every == failed_every - 1:
            rows.append(IndexRow.for_instance(inst, "failed", failure_reason="synthetic failure",
                                              certificate_passed=False))
            continue
        rho = fake_suf_N(inst, 5)
        rows.append(IndexRow.for_instance(inst, "planned", certificate_passed=True, suf_min_N=float(rho.min()),
                                          suf_mean_N=float(rho.mean()), suf_failed_knots=0,
                                          file=f"trajectories/{inst.instance_id}.h5"))
    with LibraryStore.open_for_batch(directory, spec) as store:
        store.insert_rows(rows)
    return spec
