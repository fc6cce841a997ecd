"""``roloma simulate --sweep`` (:mod:`roloma.sim.sweep`), in a tiny version: the wheel at 10 Hz,
one controller, four push directions. Independent sources: a direct
:func:`roloma.sim.experiment.push_test` on the same plans, and the SUF's SOCP at the pushed knot
for the predicted rho."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("mujoco")

from roloma.__main__ import main  # noqa: E402
from roloma.sim.experiment import push_test  # noqa: E402
from roloma.sim.push import PushSettings  # noqa: E402
from roloma.sim.sweep import SweepSettings  # noqa: E402
from roloma.suf import suf_at_knot  # noqa: E402
from roloma.trajectory import load_trajectory  # noqa: E402


def test_sweep_json_matches_direct_push_tests(robot, tmp_path):
    """The sweep's rows (baseline and robust wheel, decision-rule response) carry the numbers
    of a direct push test of the same plan files, and its rho is the SOCP's at that knot; the
    robust plan is Problem 3, the baseline Problem 1; the plot is written."""
    code = main(["simulate", "--sweep", "--tasks", "wheel", "--controllers", "rule", "--directions", "1",
                 "--quiet", "--out", str(tmp_path)])
    assert code == 0
    data = json.loads((tmp_path / "sweep.json").read_text())
    assert (tmp_path / "sweep.png").stat().st_size > 0
    rows = {r["plan"]: r for r in data["rows"]}
    assert set(rows) == {"baseline", "robust"} and rows["baseline"]["problem"] == 1 and rows["robust"]["problem"] == 3
    settings = SweepSettings(**{**data["settings"], "tasks": tuple(data["settings"]["tasks"]),
                                "controllers": tuple(data["settings"]["controllers"]),
                                "realisms": tuple(data["settings"]["realisms"])})
    for name, row in rows.items():
        traj = load_trajectory(data["plans"][f"wheel/{name}"])
        direct = push_test(robot, traj, n_directions=settings.directions, processes=1, progress=False,
                           settings=PushSettings(ramp_N_s=settings.ramp_N_s, max_force_N=settings.max_force_N,
                                                 response="decision_rule"))
        assert row["knot"] == direct.knot
        assert row["empirical_suf_N"] == pytest.approx(direct.empirical_suf_N, abs=1e-9)
        assert row["lp_min_N"] == pytest.approx(direct.lp_min_N, rel=1e-9)
        assert row["worst_direction"] == direct.worst.name and row["playback"] is None
        k = row["knot"]
        socp = suf_at_knot(robot, traj.q[k], traj.tau[k], traj.contact_forces[k], normals=traj.contact_normals,
                           mu=traj.friction_coefficient)
        assert row["predicted_suf_N"] == pytest.approx(socp.rho, rel=1e-5)
        assert row["ratio"] == pytest.approx(row["empirical_suf_N"] / row["predicted_suf_N"], rel=1e-12)
        rho = np.asarray(traj.extras.get(f"suf/{traj.hand_frame}/rho", socp.rho * np.ones(1)))
        assert row["predicted_suf_N"] == pytest.approx(float(np.min(rho)), rel=1e-5)  # the weakest knot
