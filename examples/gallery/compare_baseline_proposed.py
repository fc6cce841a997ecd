"""The paper's main experiment in a few lines: the wheel task planned twice, with the baseline
cost (Problem 1) and for the largest SUF (Problem 3), and the SUF of both compared.

    python examples/gallery/compare_baseline_proposed.py --rate 5 --out out/gallery

Prints each plan's SUF [N] (min, mean, max over the knots), the mean increase and at how many
knots the robust plan is weaker; writes both trajectories (with their SUF) and the plot of
both SUF curves to ``OUT``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import roloma
from roloma.planning import compare
from roloma.viz.plots import save_comparison_plot


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rate", type=float, default=5.0, help="knots per second [Hz] (default 5)")
    parser.add_argument("--out", type=Path, default=Path("out") / "gallery", help="output folder")
    args = parser.parse_args(argv)

    robot = roloma.load_robot("anymal_kinova")
    task = roloma.preset_task("wheel", rate_hz=args.rate)
    result = compare(task, robot, roloma.PlanOptions(), exact=False)  # exact=True adds the exact worst case (slower)
    for name, plan in (("baseline", result.baseline), ("proposed", result.proposed)):
        rho = result.rho[name]
        print(f"{name}: success {plan.success}, SUF [N] min {np.nanmin(rho):.3f} mean {np.nanmean(rho):.3f} "
              f"max {np.nanmax(rho):.3f}")
        print(f"wrote {roloma.save_trajectory(plan.trajectory, args.out / f'wheel_{name}.h5')}")
    weaker = int(np.sum(result.rho["proposed"] < result.rho["baseline"]))
    print(f"mean SUF increase: {result.mean_increase_percent:+.2f} %; knots where proposed < baseline: {weaker}")
    print(f"wrote {save_comparison_plot(result, args.out / 'wheel_suf.png')}")


if __name__ == "__main__":
    main()
