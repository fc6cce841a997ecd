"""The report of a real plan (the wheel task at 10 Hz, Problem 1): the animation's on-screen
line carries the file's knot times and the SUF that an independent SOCP analysis gives, and
the page shows the wide SUF plot and the per-limb and per-stance-change panels."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("meshcat")
pytest.importorskip("matplotlib")

import roloma  # noqa: E402
from roloma.suf import analyze_trajectory  # noqa: E402
from roloma.viz import write_report  # noqa: E402

RATE_HZ = 10.0


@pytest.fixture(scope="module")
def planned(robot, tmp_path_factory) -> Path:
    result = roloma.plan(roloma.preset_task("wheel", rate_hz=RATE_HZ), robot)
    assert result.success
    return roloma.save_trajectory(result.trajectory, tmp_path_factory.mktemp("wheel") / "wheel10.h5")


def test_report_of_the_wheel_plan(robot, planned: Path, tmp_path: Path) -> None:
    index = write_report([planned], tmp_path / "report", robots={robot.name: robot}, progress=False)
    page = index.read_text()
    anim = (tmp_path / "report" / "animation_1_wheel10.html").read_text()
    raw = re.search(r'<script type="application/json" id="roloma-overlay-data">(.*?)</script>', anim, re.S).group(1)
    data = json.loads(raw)
    traj = roloma.load_trajectory(planned)  # the file has no SUF: the report computed it
    assert not any(k.startswith("suf/") for k in traj.extras)
    rho = analyze_trajectory(robot, traj, threads=1).frames[robot.hand].rho
    n = traj.n_knots - 1
    assert data["n_knots"] == traj.n_knots == 41 and data["fps"] == pytest.approx(RATE_HZ)
    np.testing.assert_allclose(data["t_s"], traj.t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(data["rho_N"], [rho[min(k, n - 1)] for k in range(traj.n_knots)], rtol=1e-9)
    shown = re.search(r'<div id="roloma-overlay"[^>]*>(.*?)</div>', anim).group(1)
    assert shown.startswith(f"t = 0.00 s | knot 0 / 40 | SUF {rho[0]:.1f} N (")
    # the page: the SUF plot wide below the first animation, then the panels of the trajectory
    assert '<img class="suf" src="suf.png"' in page
    assert page.index('class="animation"') < page.index('class="suf"')
    for name in ("torques", "support"):
        assert f'<img class="wide" src="{name}_1_wheel10.png"' in page
    cells = re.findall(r"<td>([^<]*)</td>", page)
    assert f"{rho.min():.1f}" in cells and f"{rho.mean():.1f}" in cells
