"""Closed-loop validation in MuJoCo: playback of planned trajectories and push tests.

The MuJoCo model is written from the Pinocchio model (:mod:`.mjcf`), not imported from the
URDF; a tracking controller like the paper's (feed-forward torque plus joint PD at 400 Hz,
:mod:`.controller`) plays the plan (:mod:`.playback`) or holds one knot while a force ramps up
at the hand until the robot fails (:mod:`.push`); :mod:`.experiment` compares the force at
failure over many directions (the empirical SUF) with the predicted SUF.

Public API::

    SimModel(robot, ground=None, options=None, q_contact=None)     # model + state maps
    build_mjcf(robot, ground, options, q_contact) -> Mjcf
    play_trajectory(robot, traj, settings=None) -> PlaybackReport
    push_test(robot, traj, knot=None, n_directions=26, ...) -> PushTestResult
    compare_trajectories(robot, {label: traj}, ...) -> (results, table)
    PlaybackSettings(wbc=WbcOptions()), PushSettings(wbc=WbcOptions(estimator="observer"))
                                                   # the whole-body QP controller (:mod:`.wbc`)
    Realism.preset("mismatch")                     # model mismatch, noise, delays (:mod:`.realism`)
    run_sweep(SweepSettings(tasks=("wheel",)), out) # plan, play back, push per controller (:mod:`.sweep`)

Stepping plans play back under the WBC with smooth swing paths between the plan's footholds
(:mod:`.swing`) and the stance rules of :mod:`.wbc_reference`.

``mujoco`` is imported lazily; without it, :class:`roloma.errors.MissingExtra` names the
``sim`` extra. This module imports nothing heavy itself.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

_EXPORTS = {
    "SimError": ".errors",
    "Ground": ".mjcf", "MjcfOptions": ".mjcf", "Mjcf": ".mjcf", "build_mjcf": ".mjcf",
    "SimModel": ".model",
    "PdGains": ".controller", "TrackingController": ".controller", "run_loop": ".controller",
    "PlanReference": ".reference", "KnotHold": ".reference",
    "FailureThresholds": ".monitor", "FailureMode": ".monitor", "StabilityMonitor": ".monitor",
    "PlaybackSettings": ".playback", "PlaybackReport": ".playback", "play_trajectory": ".playback",
    "PushSettings": ".push", "PushDirection": ".push", "PushOutcome": ".push", "KnotPush": ".push",
    "fibonacci_directions": ".push", "horizontal_pulls": ".push", "run_pushes": ".push",
    "PushTestResult": ".experiment", "push_test": ".experiment", "compare_push_tests": ".experiment",
    "compare_trajectories": ".experiment", "plot_capacities": ".experiment", "save_plot": ".experiment",
    "predicted_suf": ".experiment", "static_capacities": ".experiment",
    "WbcSettings": ".wbc", "WbcGains": ".wbc", "WbcWeights": ".wbc", "WholeBodyQp": ".wbc",
    "WbcOptions": ".wbc_control", "WbcController": ".wbc_control", "WbcPlanReference": ".wbc_control",
    "WbcKnotHold": ".wbc_control", "MomentumObserver": ".observer", "ObserverSettings": ".observer",
    "Realism": ".realism",
    "SwingPaths": ".swing", "PlannedHandForce": ".push",
    "SweepSettings": ".sweep", "SweepResult": ".sweep", "run_sweep": ".sweep", "plot_sweep": ".sweep",
    "write_sweep": ".sweep",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(import_module(_EXPORTS[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
