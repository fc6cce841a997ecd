"""Per-tick cost of the whole-body QP controller (:mod:`roloma.sim.wbc`) in closed loop.

The robot holds its nominal standing pose in MuJoCo under the WBC at 1 kHz with the momentum
observer while a force ramps up at the hand (25 N/s, to the robot's right, so that the
contact forces keep changing); every tick is timed: the QP's build (Pinocchio terms and
matrices), its solve, and the whole controller tick (state read-out, observer, build, solve,
torque write). Solvers: proxsuite warm-started (the default), proxsuite started cold every
tick, and Clarabel (interior point, no warm start). Medians and 99th percentiles over the
pushed ticks, in microseconds; the physics steps are not included.
"""

from __future__ import annotations

import platform
from dataclasses import replace
from typing import Any

import numpy as np

from ..robot import load_robot

#: Push ramp of the benchmark [N/s] and its duration [s] (after 0.2 s of settling).
RAMP_N_S = 25.0
PUSH_S = 1.0
SETTLE_S = 0.2
#: Solver configurations timed: (label, solver, warm start).
CONFIGURATIONS = (("proxsuite warm", "proxsuite", True), ("proxsuite cold", "proxsuite", False),
                  ("clarabel", "clarabel", True))


def _percentiles_us(samples: list[float]) -> dict[str, float]:
    x = 1e6 * np.asarray(samples)
    return {"median_us": float(np.median(x)), "p99_us": float(np.percentile(x, 99)), "max_us": float(x.max())}


def run_wbc(robot_name: str = "anymal_kinova", push_s: float = PUSH_S) -> dict[str, Any]:
    """Time the WBC's ticks for each of :data:`CONFIGURATIONS` (see the module docstring)."""
    import proxsuite

    from ..sim.controller import run_loop
    from ..sim.model import SimModel
    from ..sim.observer import MomentumObserver
    from ..sim.push import HandForce, ground_of
    from ..sim.testing import static_knot_trajectory
    from ..sim.wbc import WbcSettings
    from ..sim.wbc_control import WbcController, WbcKnotHold

    robot = load_robot(robot_name)
    traj = static_knot_trajectory(robot)
    hold = WbcKnotHold(traj, robot.layout, 0)
    rows = []
    for label, solver, warm in CONFIGURATIONS:
        sim = SimModel(robot, ground_of(traj, robot, 0), q_contact=traj.q[0])
        observer = MomentumObserver(robot, traj.contact_normals)
        controller = WbcController(sim, traj.contact_normals, traj.friction_coefficient,
                                   replace(WbcSettings(), solver=solver, warm_start=warm), estimator=observer)
        sim.set_state(traj.q[0])
        run_loop(controller, hold, SETTLE_S)
        push = HandForce(sim, np.array([0.0, -1.0, 0.0]), RAMP_N_S, t0_s=SETTLE_S)
        builds: list[float] = []
        solves: list[float] = []
        ticks: list[float] = []
        controller.tick_times_s.clear()

        def record(t_s: float, tau: Any, saturated: Any) -> bool:  # noqa: ARG001
            builds.append(controller.qp.build_time_s)
            solves.append(controller.qp.solve_time_s)
            return False

        run_loop(controller, hold, push_s, t0_s=SETTLE_S, disturbance=push, monitor=record)
        ticks = list(controller.tick_times_s)
        rows.append({"solver": label, "ticks": len(ticks), "build": _percentiles_us(builds),
                     "solve": _percentiles_us(solves), "tick": _percentiles_us(ticks),
                     "hand_force_N": float(push.magnitude_N),
                     "estimate_error_N": float(np.linalg.norm(controller.last_estimate
                                                              - push.magnitude_N * push.direction))})
    qp = controller.qp
    return {"robot": robot_name, "rate_hz": controller.rate_hz, "variables": qp.n, "equalities": qp.n_eq,
            "inequalities": qp.n_in, "push_s": push_s, "ramp_N_s": RAMP_N_S, "rows": rows,
            "versions": {"proxsuite": proxsuite.__version__, "python": platform.python_version()}}


def format_wbc(result: dict[str, Any]) -> str:
    """A plain-text table of :func:`run_wbc`'s result."""
    lines = [
        f"whole-body QP controller: {result['robot']}, {result['variables']} variables, "
        f"{result['equalities']} equalities, {result['inequalities']} inequalities, at "
        f"{result['rate_hz']:.0f} Hz; standing, pushed at {result['ramp_N_s']:.0f} N/s for {result['push_s']:.1f} s "
        f"(proxsuite {result['versions']['proxsuite']})",
        f"  {'solver':<15} {'build med [us]':>14} {'solve med [us]':>14} {'solve p99 [us]':>14} "
        f"{'tick med [us]':>13} {'tick p99 [us]':>13} {'estimate err [N]':>16}",
    ]
    for row in result["rows"]:
        lines.append(f"  {row['solver']:<15} {row['build']['median_us']:>14.0f} {row['solve']['median_us']:>14.0f} "
                     f"{row['solve']['p99_us']:>14.0f} {row['tick']['median_us']:>13.0f} "
                     f"{row['tick']['p99_us']:>13.0f} {row['estimate_error_N']:>16.2f}")
    lines.append("  (tick = state read-out + momentum observer + QP build + solve + torque write; "
                 "target <= 1000 us for 1 kHz)")
    return "\n".join(lines)
