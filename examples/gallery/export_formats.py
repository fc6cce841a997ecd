"""Plan the wheel task and hand it to other tools: CSV, NumPy and a ROS-style joint trajectory;
then read the NumPy export back with plain NumPy and Pinocchio.

    python examples/gallery/export_formats.py --rate 10 --out out/gallery

Prints the files written, the sizes of the exports and, from the ``.npz`` alone, the hand's
position at the last knot [m] computed by Pinocchio (the wheel's rim after the turn).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pinocchio as pin

import roloma
from roloma.exports import export_trajectory


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rate", type=float, default=10.0, help="knots per second [Hz] (default 10)")
    parser.add_argument("--out", type=Path, default=Path("out") / "gallery", help="output folder")
    args = parser.parse_args(argv)

    robot = roloma.load_robot("anymal_kinova")
    result = roloma.plan(roloma.preset_task("wheel", rate_hz=args.rate), robot)
    traj = result.trajectory
    print(f"wrote {roloma.save_trajectory(traj, args.out / 'wheel_p1.h5')}")
    csv = export_trajectory(traj, "csv", args.out / "wheel_p1.csv", robot)
    npz = export_trajectory(traj, "npz", args.out / "wheel_p1.npz", robot)
    ros = export_trajectory(traj, "joint-trajectory", args.out / "wheel_p1_joint_trajectory.json", robot)
    header = csv.read_text().splitlines()[0].split(",")
    print(f"csv: {traj.n_knots} rows, {len(header)} columns (first: {header[0]}) -> {csv}")
    points = json.loads(ros.read_text())["points"]
    print(f"joint trajectory: {len(points)} points, {len(points[0]['positions'])} joints -> {ros}")

    # the .npz read back with plain NumPy: "q" is Pinocchio's configuration (quaternion base)
    data = np.load(npz)
    q_last = data["q"][-1]
    model = robot.model
    pdata = model.createData()
    pin.framesForwardKinematics(model, pdata, q_last)
    hand = pdata.oMf[model.getFrameId(robot.hand)].translation
    print(f"npz: {len(data.files)} arrays -> {npz}")
    print(f"hand at the last knot [m]: {hand[0]:.4f} {hand[1]:.4f} {hand[2]:.4f}")


if __name__ == "__main__":
    main()
