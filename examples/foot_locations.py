"""The paper's foot-location experiment (Section VI, Fig. 11): nominal, baseline and proposed
plans of the reach task, their SUF, and a top view of feet, support polygons and the projected
centre of mass of each. Run: ``.venv/bin/python examples/foot_locations.py [RATE_HZ]``."""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from roloma.planning import foot_experiment  # noqa: E402
from roloma.task import preset_task  # noqa: E402
from roloma.robot import load_robot  # noqa: E402
from roloma.viz.plots import plot_support  # noqa: E402


def main(rate_hz: float = 10.0, out: Path = Path("out") / "foot_locations.png") -> None:
    robot = load_robot()
    result = foot_experiment(preset_task("reach", rate_hz=rate_hz), robot, box_m=0.15)
    print(result.format())
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.8))
    for ax, name in zip(axes, ("nominal", "baseline", "proposed")):
        res = getattr(result, name)
        plot_support(ax, robot, res.trajectory)
        ax.set_title(f"{name}: SUF {result.rho[name][-1]:.0f} N while holding the target")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else 10.0)
