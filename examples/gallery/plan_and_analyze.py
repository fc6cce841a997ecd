"""Plan the wheel task on ANYmal B + Kinova (Problem 1), then compute its SUF at every knot.

    python examples/gallery/plan_and_analyze.py --rate 10 --out out/gallery

Prints the solver's outcome, the certificate (re-computed with Pinocchio), the SUF [N] over the
knots and the constraint that limits it at its minimum; writes ``OUT/wheel_p1.h5`` with the
SUF stored in it (``roloma report OUT/wheel_p1.h5`` draws it).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import roloma


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rate", type=float, default=10.0, help="knots per second [Hz] (default 10)")
    parser.add_argument("--out", type=Path, default=Path("out") / "gallery", help="output folder")
    args = parser.parse_args(argv)

    robot = roloma.load_robot("anymal_kinova")
    task = roloma.preset_task("wheel", rate_hz=args.rate)
    result = roloma.plan(task, robot, roloma.PlanOptions(problem=1))
    sol = result.solution
    print(f"plan: success {result.success}, {sol.solver_status}, {sol.iterations} iterations, "
          f"{result.trajectory.n_knots} knots")
    print(f"certificate: {'PASS' if result.certificate.passed else 'FAIL'}, "
          f"joint-torque residual {result.certificate.violations['dynamics/joints']:.1e} N m")

    suf = roloma.analyze_trajectory(robot, result.trajectory)
    hand = suf.frames[robot.hand]
    k = int(np.nanargmin(hand.rho))
    print(f"SUF [N]: min {np.nanmin(hand.rho):.3f} mean {np.nanmean(hand.rho):.3f} max {np.nanmax(hand.rho):.3f}")
    print(f"smallest at knot {k} (t = {result.trajectory.t[k]:.2f} s), limited by {hand.limiting[k]}")

    result.trajectory.extras.update(suf.to_extras())
    path = roloma.save_trajectory(result.trajectory, args.out / "wheel_p1.h5")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
