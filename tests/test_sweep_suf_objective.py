"""``roloma simulate --sweep --suf-objective min``: the robust plan's Problem 3 objective (and
``--foot-tilt DEG``: the plans' bound on the stance feet's tilt).

Fast (no solve): a stand-in ``plan`` records the options it is given and returns a result whose
two trajectories the sweep writes; the recorded file names say the objective (so kept plans of
the two objectives are not confused), the default keeps the paper's objective and the names it
had, and a bad objective is refused before any plan, with PlanOptions' message."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from roloma.errors import RolomaError
from roloma.sim.errors import SimError
from roloma.sim.sweep import SweepSettings, plan_pair, plan_tag

RATE_HZ = 25.0
FRICTION_MARGIN = 0.2
REACH_MARGIN = 0.1


class Stop(SimError):
    """Raised by the stand-in planner once it has recorded its inputs."""


def stand_in_planner(seen: dict):  # noqa: ANN201
    """A ``plan`` that records its options and succeeds with two labelled trajectories."""

    def plan(task, robot=None, options=None, **_):  # noqa: ANN001, ANN202
        seen["options"] = options
        baseline = SimpleNamespace(success=True, trajectory="baseline trajectory")
        return SimpleNamespace(success=True, baseline=baseline, trajectory="robust trajectory",
                               failure_reason=lambda: "")

    return plan


def sweep_options(monkeypatch, out, argv: list[str]):  # noqa: ANN001, ANN201 - PlanOptions
    """The options ``simulate --sweep --tasks wheel --controllers wbc *argv`` asks the planner
    for (a stand-in planner records them and stops the sweep with a RolomaError)."""
    import roloma.planning
    from roloma.__main__ import main

    seen: dict = {}

    def stop(task, robot=None, options=None, **_):  # noqa: ANN001, ANN202
        seen["options"] = options
        raise Stop("stand-in planner")

    monkeypatch.setattr(roloma.planning, "plan", stop)
    code = main(["simulate", "--sweep", "--tasks", "wheel", "--controllers", "wbc", *argv, "--quiet", "--out", str(out)])
    assert code == 2  # the stand-in's error, a RolomaError
    return seen["options"]


def test_plan_tag_names_the_objective() -> None:
    """``_suf<objective>`` after the margins, only for an objective other than the paper's."""
    assert plan_tag("bucket", RATE_HZ, FRICTION_MARGIN, REACH_MARGIN) == "bucket_25hz_fm0.2_rm0.1"
    assert plan_tag("bucket", RATE_HZ, FRICTION_MARGIN, REACH_MARGIN, suf_objective="sum") == "bucket_25hz_fm0.2_rm0.1"
    assert (plan_tag("bucket", RATE_HZ, FRICTION_MARGIN, REACH_MARGIN, suf_objective="min")
            == "bucket_25hz_fm0.2_rm0.1_sufmin")
    assert plan_tag("wheel", 10.0, suf_objective="min") == "wheel_10hz_sufmin"


def test_bad_objective_is_refused_before_any_plan() -> None:
    assert SweepSettings().suf_objective == "sum"
    with pytest.raises(RolomaError, match="suf_objective"):
        SweepSettings(suf_objective="mean")


@pytest.mark.parametrize("objective", ["sum", "min"])
def test_plan_pair_plans_and_names_with_the_objective(monkeypatch, tmp_path, objective) -> None:
    """The planner gets Problem 3 with the objective and the margins; both files are written
    under the tag with the objective (the baseline too: it is that Problem 3's first stage)."""
    import roloma.planning
    import roloma.trajectory

    seen: dict = {}
    written: dict = {}
    monkeypatch.setattr(roloma.planning, "plan", stand_in_planner(seen))
    monkeypatch.setattr(roloma.trajectory, "save_trajectory", lambda traj, path: written.__setitem__(path.name, traj))
    paths = plan_pair("bucket", RATE_HZ, tmp_path, friction_margin=FRICTION_MARGIN, reach_margin=REACH_MARGIN,
                      suf_objective=objective)
    options = seen["options"]
    assert options.problem == 3 and options.suf_objective == objective
    assert options.friction_margin == FRICTION_MARGIN and options.reach_margin == REACH_MARGIN
    stem = "bucket_25hz_fm0.2_rm0.1" + ("_sufmin" if objective == "min" else "")
    assert written == {f"{stem}_baseline.h5": "baseline trajectory", f"{stem}_robust.h5": "robust trajectory"}
    assert {k: p.name for k, p in paths.items()} == {"baseline": f"{stem}_baseline.h5", "robust": f"{stem}_robust.h5"}


def test_cli_objective_reaches_the_planner(monkeypatch, tmp_path) -> None:
    """``simulate --sweep --suf-objective min``: the planner is asked for the min objective;
    without the option, for the paper's sum."""
    pytest.importorskip("mujoco")
    for argv, expected in ((["--suf-objective", "min"], "min"), ([], "sum")):
        options = sweep_options(monkeypatch, tmp_path, argv)
        assert options.problem == 3 and options.suf_objective == expected


def test_the_foot_tilt_bound_reaches_the_planner_and_names_the_plans(monkeypatch, tmp_path) -> None:
    """``SweepSettings.foot_tilt_deg`` is validated like the plan option; ``plan_pair`` plans
    both with it and tags the files ``_ft<deg>``; ``simulate --sweep --foot-tilt 30`` asks the
    planner for it (without the option: none, the names as before)."""
    pytest.importorskip("mujoco")
    import roloma.planning
    import roloma.trajectory

    with pytest.raises(RolomaError, match="foot_tilt_deg"):
        SweepSettings(foot_tilt_deg=90.0)
    assert plan_tag("wheel", 10.0, foot_tilt_deg=30.0) == "wheel_10hz_ft30"
    seen: dict = {}
    written: dict = {}
    monkeypatch.setattr(roloma.planning, "plan", stand_in_planner(seen))
    monkeypatch.setattr(roloma.trajectory, "save_trajectory", lambda traj, path: written.__setitem__(path.name, traj))
    plan_pair("wheel", 10.0, tmp_path, foot_tilt_deg=30.0)
    assert seen["options"].foot_tilt_deg == 30.0
    assert sorted(written) == ["wheel_10hz_ft30_baseline.h5", "wheel_10hz_ft30_robust.h5"]
    for argv, expected in ((["--foot-tilt", "30"], 30.0), ([], 0.0)):
        assert sweep_options(monkeypatch, tmp_path / "sweep", argv).foot_tilt_deg == expected
