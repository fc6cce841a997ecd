"""Record a push test as a trajectory, to animate it with :mod:`roloma.viz`.

:func:`record_push` re-runs one direction of a :class:`~roloma.sim.push.KnotPush` and samples
the simulation every ``1 / rate_hz`` seconds from the start of the ramp: the configuration and
velocity (roloma's convention), the measured ground force on every foot, and the applied push
as the trajectory's ``hand_force`` (the force the environment applies at the hand), so that
:func:`roloma.viz.write_animation` draws the robot, the contact forces and the push arrow. The
run goes on for ``after_failure_s`` after the failure so the slip, lift or fall is visible.
The recording is marked ``problem = 0`` and ``success = False``: it is a measurement, not a
plan, and no solver or certificate stands behind it.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..trajectory import Trajectory
from .errors import SimError
from .push import KnotPush, PushDirection, PushOutcome

#: Samples per second of a recording [Hz].
RECORD_RATE_HZ = 50.0


def record_push(setup: KnotPush, direction: PushDirection, rate_hz: float = RECORD_RATE_HZ,
                after_failure_s: float = 0.5) -> tuple[PushOutcome, Trajectory]:
    """Push ``setup`` along ``direction`` while recording; returns the outcome (the same as
    :meth:`KnotPush.run` gives) and the recording as a :class:`~roloma.trajectory.Trajectory`."""
    if not rate_hz > 0:
        raise SimError(f"rate_hz must be positive, got {rate_hz}")
    sim, plan = setup.sim, setup.traj
    period = 1.0 / rate_hz
    samples: list[tuple[float, NDArray, NDArray, NDArray, NDArray]] = []

    def observe(t_s: float, force_N: NDArray[np.float64]) -> None:
        if samples and t_s < samples[-1][0] + period - 1e-9:
            return
        q, v = sim.state()
        samples.append((t_s, q, v, sim.foot_contact_forces(), np.array(force_N, dtype=float)))

    outcome = setup.run(direction, observer=observe, after_failure_s=after_failure_s)
    if len(samples) < 2:
        raise SimError("the push ended before two samples were recorded; raise rate_hz")
    t = np.array([s[0] for s in samples])
    stance = np.asarray(plan.contact_schedule[setup.knot], dtype=bool)
    m = len(samples)
    recording = replace(
        plan,
        t=t - t[0],
        q=np.array([s[1] for s in samples]),
        v=np.array([s[2] for s in samples]),
        tau=np.zeros((m - 1, len(plan.joint_names))),
        contact_forces=np.array([s[3] for s in samples[:-1]]),
        contact_schedule=np.tile(stance, (m, 1)),
        hand_force=np.array([s[4] for s in samples[:-1]]),
        problem=0,
        solver={"source": "simulation", "push_direction": direction.name, "knot": setup.knot},
        certificate={},
        success=False,
        extras={},
    )
    recording.validate()
    return outcome, recording


def write_push_animation(setup: KnotPush, direction: PushDirection, path: str | Path,
                         rate_hz: float = RECORD_RATE_HZ) -> tuple[PushOutcome, Path]:
    """Record the push along ``direction`` and write it as a self-contained HTML animation
    (:func:`roloma.viz.write_animation`); returns the outcome and the path."""
    from ..viz import write_animation

    outcome, recording = record_push(setup, direction, rate_hz)
    return outcome, write_animation(setup.robot, recording, path)
