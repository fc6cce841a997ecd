"""The example gallery (``examples/gallery/*.py``) runs as a newcomer would run it, at a low rate,
and what it prints is checked against the files it wrote: the SUF re-computed by the per-knot
SOCPs, the certificate re-computed with Pinocchio, the exports read back with the consuming
libraries, the hand on the wheel's rim."""

from __future__ import annotations

import csv
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from roloma.planning.recheck import recheck_trajectory
from roloma.suf import analyze_trajectory
from roloma.task import preset_task
from roloma.trajectory import load_trajectory

GALLERY = Path(__file__).resolve().parents[1] / "examples" / "gallery"
#: Each script's run must stay short [s] (planning at 5-10 Hz, with the compiled-code cache).
TIMEOUT_S = 120
FLOAT = r"([-+]?\d+\.\d+)"


def run_script(name: str, *args: str) -> str:
    """Run ``examples/gallery/<name>`` in a fresh interpreter; its stdout."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    proc = subprocess.run([sys.executable, str(GALLERY / name), *args], capture_output=True, text=True,
                          timeout=TIMEOUT_S, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stdout


def numbers(pattern: str, text: str) -> list[float]:
    match = re.search(pattern, text)
    assert match, f"{pattern!r} not in:\n{text}"
    return [float(g) for g in match.groups()]


def test_gallery_has_short_runnable_scripts() -> None:
    scripts = sorted(p.name for p in GALLERY.glob("*.py"))
    assert scripts == ["compare_baseline_proposed.py", "export_formats.py", "plan_and_analyze.py"]
    for name in scripts:
        text = (GALLERY / name).read_text()
        assert 'if __name__ == "__main__":' in text and len(text.splitlines()) < 80


def test_plan_and_analyze(robot, tmp_path: Path) -> None:
    out = run_script("plan_and_analyze.py", "--rate", "10", "--out", str(tmp_path))
    assert re.search(r"plan: success True, Solve_Succeeded, \d+ iterations, 41 knots", out), out
    assert "certificate: PASS" in out
    path = tmp_path / "wheel_p1.h5"
    assert f"wrote {path}" in out
    traj = load_trajectory(path)
    assert recheck_trajectory(traj, robot).passed  # the certificate, re-computed on the file
    lo, mean, hi = numbers(rf"SUF \[N\]: min {FLOAT} mean {FLOAT} max {FLOAT}", out)
    rho = analyze_trajectory(robot, traj, threads=1).frames[robot.hand].rho  # the SOCPs again
    np.testing.assert_allclose([lo, mean, hi], [rho.min(), rho.mean(), rho.max()], atol=1e-3)
    np.testing.assert_allclose(traj.extras[f"suf/{robot.hand}/rho"], rho, rtol=1e-9)  # stored in the file
    knot = int(re.search(r"smallest at knot (\d+) \(t = ", out).group(1))
    assert knot == int(np.argmin(rho))


def test_compare_baseline_proposed(robot, tmp_path: Path) -> None:
    out = run_script("compare_baseline_proposed.py", "--rate", "5", "--out", str(tmp_path))
    means = {}
    for name in ("baseline", "proposed"):
        lo, mean, hi = numbers(rf"{name}: success True, SUF \[N\] min {FLOAT} mean {FLOAT} max {FLOAT}", out)
        traj = load_trajectory(tmp_path / f"wheel_{name}.h5")
        assert recheck_trajectory(traj, robot).passed
        rho = analyze_trajectory(robot, traj, threads=1).frames[robot.hand].rho
        np.testing.assert_allclose([lo, mean, hi], [rho.min(), rho.mean(), rho.max()], atol=1e-3)
        means[name] = rho
    (increase,) = numbers(rf"mean SUF increase: {FLOAT} %", out.replace("+", ""))
    expected = 100.0 * (means["proposed"].mean() / means["baseline"].mean() - 1.0)
    assert increase == pytest.approx(expected, abs=0.01)
    assert increase > 10.0  # the robust plan is clearly more robust (the paper: +24 %)
    weaker = int(re.search(r"knots where proposed < baseline: (\d+)", out).group(1))
    assert weaker == int(np.sum(means["proposed"] < means["baseline"]))
    assert (tmp_path / "wheel_suf.png").stat().st_size > 10_000


def test_export_formats(robot, tmp_path: Path) -> None:
    out = run_script("export_formats.py", "--rate", "10", "--out", str(tmp_path))
    with h5py.File(tmp_path / "wheel_p1.h5") as f:
        t, tau = f["t"][()], f["tau"][()]
        joints = [s.decode() for s in f["joint_names"][()]]
    with open(tmp_path / "wheel_p1.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    assert f"csv: {len(t)} rows, {len(header)} columns (first: t [s])" in out
    assert len(rows) == len(t) + 1  # the header and one row per knot
    np.testing.assert_allclose([float(r[0]) for r in rows[1:]], t)
    ros = json.loads((tmp_path / "wheel_p1_joint_trajectory.json").read_text())
    assert f"joint trajectory: {len(t)} points, {len(joints)} joints" in out
    np.testing.assert_allclose(ros["points"][3]["effort"], tau[3], atol=1e-9)
    # the hand the script computed from the .npz equals Pinocchio's on the HDF5 file, on the rim
    hand = np.array(numbers(rf"hand at the last knot \[m\]: {FLOAT} {FLOAT} {FLOAT}", out))
    traj = load_trajectory(tmp_path / "wheel_p1.h5")
    expected = robot.frame_placement(traj.q[-1], robot.hand).translation
    np.testing.assert_allclose(hand, expected, atol=1e-4)
    arc = next(s for s in preset_task("wheel").hand_segments if s.kind == "arc")
    centre, axis = np.asarray(arc.center, float), np.asarray(arc.axis, float)
    radius = np.linalg.norm((np.asarray(arc.start) - centre) - axis * (axis @ (np.asarray(arc.start) - centre)))
    arm = expected - centre
    assert abs(axis @ arm) < 1e-4 and np.linalg.norm(arm) == pytest.approx(radius, abs=1e-4)
