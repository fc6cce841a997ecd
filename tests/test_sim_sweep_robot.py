"""``roloma simulate --sweep --robot NAME``: the sweep plans each task for the robot named, as
``roloma plan --robot`` resolves it (:func:`roloma.planning.robot_choice.task_and_robot`).

Fast (no solve): the task the sweep's plan step builds for B1 + Z1 is checked against an
independent Pinocchio model of the robot's URDF (mass, the feet's stance targets and the hand at the start),
and the CLI's option reaches the planner (a stand-in ``plan`` records what it is given) and the
check of kept plan files (a file planned for another robot is refused)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from roloma.nlp.scenario import resolve
from roloma.robots import robot_description
from roloma.sim.errors import SimError
from roloma.sim.sweep import PLANS, SweepSettings, plan_tag, sweep_task

ROBOT = "b1_z1"
RATE_HZ = 10.0
#: Agreement of two Pinocchio evaluations of the same URDF [kg], [m].
TOL = 1e-9


class Stop(SimError):
    """Raised by the stand-in planner once it has recorded its inputs."""


def independent_model() -> pin.Model:
    """B1 + Z1 straight from its URDF (free-flyer base), without roloma's Robot."""
    return pin.buildModelFromUrdf(str(robot_description(ROBOT).urdf), pin.JointModelFreeFlyer())


def test_sweep_task_is_the_preset_on_the_named_robot() -> None:
    """The wheel for B1 + Z1: the task names the robot, the model's mass is Pinocchio's of the
    URDF, and the scenario's start (the feet's stance positions on the ground, the hand) is the
    independent model's forward kinematics at the scenario's initial configuration."""
    task, robot = sweep_task("wheel", RATE_HZ, ROBOT)
    assert task.robot == ROBOT and robot.name == ROBOT and task.rate_hz == RATE_HZ
    model = independent_model()
    assert robot.mass_kg == pytest.approx(pin.computeTotalMass(model), abs=TOL)
    assert robot.mass_kg > 1.5 * sweep_task("wheel", RATE_HZ)[1].mass_kg  # not ANYmal (35.7 kg against 60.9 kg)
    sc = resolve(task, robot)
    data = model.createData()
    pin.framesForwardKinematics(model, data, robot.layout.q_to_pinocchio(sc.q_init))
    feet = np.array([data.oMf[model.getFrameId(f)].translation for f in ("FL_foot", "RL_foot", "FR_foot", "RR_foot")])
    assert robot.feet == ("FL_foot", "RL_foot", "FR_foot", "RR_foot")
    assert np.allclose(sc.foot_targets[0], feet, atol=TOL)
    assert abs(float(feet[:, 2].mean())) < 1e-6  # the nominal pose put on the ground
    hand = data.oMf[model.getFrameId("gripperStator", pin.FrameType.BODY)].translation
    assert robot.hand == "gripperStator"
    assert np.allclose(robot.frame_placement(sc.q_init, robot.hand).translation, hand, atol=TOL)


def test_default_robot_is_the_tasks_own() -> None:
    """Without a robot the sweep's task is the preset's, and the plan names keep their form."""
    task, robot = sweep_task("reach", RATE_HZ)
    assert task.robot == "anymal_kinova" and robot.name == "anymal_kinova" and task.foot_box_m == 0.15
    assert plan_tag("wheel", RATE_HZ) == "wheel_10hz"
    assert plan_tag("wheel", RATE_HZ, 0.2, 0.0, ROBOT) == "wheel_b1_z1_10hz_fm0.2"
    assert plan_tag("wheel", RATE_HZ, robot="robots/my_dog.toml") == "wheel_my_dog_10hz"


def test_unknown_robot_is_refused_before_any_plan() -> None:
    from roloma.errors import RolomaError

    with pytest.raises(RolomaError, match="known robots are: anymal_kinova, b1_z1"):
        SweepSettings(robot="nope")


def test_cli_robot_reaches_the_planner(monkeypatch, tmp_path) -> None:
    """``simulate --sweep --robot b1_z1``: the planner gets the B1 + Z1 wheel and model at the
    sweep's rate, with the friction margin asked for."""
    pytest.importorskip("mujoco")
    import roloma.planning
    from roloma.__main__ import main

    seen = {}

    def stand_in(task, robot=None, options=None, **_):  # noqa: ANN001, ANN202
        seen.update(task=task, robot=robot, options=options)
        raise Stop("stand-in planner")

    monkeypatch.setattr(roloma.planning, "plan", stand_in)
    code = main(["simulate", "--sweep", "--robot", ROBOT, "--tasks", "wheel", "--controllers", "wbc",
                 "--friction-margin", "0.2", "--quiet", "--out", str(tmp_path)])
    assert code == 2  # the stand-in's error, a RolomaError
    assert seen["task"].robot == ROBOT and seen["robot"].name == ROBOT and seen["task"].rate_hz == RATE_HZ
    assert seen["options"].problem == 3 and seen["options"].friction_margin == 0.2
    assert main(["simulate", "--robot", ROBOT, "x.h5", "--quiet"]) == 2  # --robot is --sweep's


def test_kept_plan_for_another_robot_is_refused(monkeypatch, tmp_path) -> None:
    """A kept plan file whose robot is not the sweep's is refused with both names."""
    pytest.importorskip("mujoco")
    from types import SimpleNamespace

    import roloma.planning.recheck
    from roloma.sim.sweep import run_sweep

    folder = tmp_path / "plans"
    folder.mkdir()
    for name in PLANS:
        (folder / f"{plan_tag('wheel', RATE_HZ, robot=ROBOT)}_{name}.h5").write_bytes(b"")
    stand_in = SimpleNamespace(trajectory=SimpleNamespace(robot="anymal_kinova", friction_margin=0.0), robot=None)
    monkeypatch.setattr(roloma.planning.recheck, "checked_trajectory", lambda path: stand_in)
    with pytest.raises(SimError, match="planned for robot 'anymal_kinova', not 'b1_z1'"):
        run_sweep(SweepSettings(tasks=("wheel",), controllers=("wbc",), robot=ROBOT), tmp_path)
