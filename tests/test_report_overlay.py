"""The animation's on-screen line (time, knot, SUF) and its camera, against the trajectory.

The line's values are the trajectory's knot times and the SUF of the interval shown at each
knot; the page's script gives the same text as :func:`roloma.viz.animation.overlay_text` for
the knot at the animation clock (run in headless Chromium with a stand-in clock); the camera
looks at the centre of mass of the first knot (``pin.centerOfMass``).
"""

from __future__ import annotations

import html
import json
import os
import re
import shutil
import signal
import subprocess
import tempfile

import numpy as np
import pinocchio as pin
import pytest

pytest.importorskip("meshcat")

from roloma.suf.testing import static_trajectory  # noqa: E402
from roloma.task import preset_task, task_to_text  # noqa: E402
from roloma.viz import AnimationStyle, animation_html, build_scene  # noqa: E402
from roloma.viz.animation import camera_target, overlay_data, overlay_html, overlay_text  # noqa: E402
from roloma.viz.scene import recording_visualizer  # noqa: E402

CHROMIUM = "/usr/bin/chromium"
#: Virtual time the page runs in the browser check [ms].
BUDGET_MS = 1500


@pytest.fixture(scope="module")
def traj(robot):
    """Standing 0.5 s at 10 Hz, the base sliding 3 cm, a wheel task, a SUF per interval with a
    NaN at interval 2 and alternating limiting constraints."""
    t = static_trajectory(robot, n_knots=6, dt_s=0.1)
    t.q[:, 0] += np.linspace(0.0, 0.03, 6)
    t.task_text = task_to_text(preset_task("wheel"))
    rho = 30.0 + 1.25 * np.arange(t.n_knots - 1, dtype=float)
    rho[2] = np.nan
    t.extras[f"suf/{t.hand_frame}/rho"] = rho
    t.extras[f"suf/{t.hand_frame}/limiting"] = np.array(
        [b"torque/LF_KFE/upper" if k % 2 == 0 else b"friction/RH_FOOT/-n" for k in range(t.n_knots - 1)], dtype=object)
    return t


def test_overlay_values_are_the_trajectorys_times_and_suf(traj):
    data = overlay_data(traj)
    rho = np.asarray(traj.extras[f"suf/{traj.hand_frame}/rho"])
    n = traj.n_knots - 1
    assert data["t_s"] == list(traj.t) and data["n_knots"] == traj.n_knots
    assert data["fps"] == pytest.approx(10.0)
    assert data["frame"] == traj.hand_frame
    for k in range(traj.n_knots):
        i = min(k, n - 1)  # the interval the scene shows at knot k
        assert data["rho_N"][k] == (None if np.isnan(rho[i]) else rho[i])
    assert overlay_text(data, 1) == f"t = 0.10 s | knot 1 / 5 | SUF {rho[1]:.1f} N (friction/RH_FOOT/-n)"
    assert overlay_text(data, 2) == "t = 0.20 s | knot 2 / 5 | SUF -"
    assert overlay_text(data, 5) == f"t = 0.50 s | knot 5 / 5 | SUF {rho[4]:.1f} N (torque/LF_KFE/upper)"


def test_animation_page_carries_the_overlay_data_and_starts_at_knot_0(robot, traj):
    page = animation_html(robot, traj)
    raw = re.search(r'<script type="application/json" id="roloma-overlay-data">(.*?)</script>', page, re.S).group(1)
    assert json.loads(raw) == overlay_data(traj)
    shown = re.search(r'<div id="roloma-overlay"[^>]*>(.*?)</div>', page).group(1)
    assert html.unescape(shown) == overlay_text(overlay_data(traj), 0) == \
        f"t = 0.00 s | knot 0 / 5 | SUF {30.0:.1f} N (torque/LF_KFE/upper)"


def test_camera_looks_at_the_centre_of_mass_of_the_first_knot(robot, traj):
    import umsgpack

    com = pin.centerOfMass(robot.model, robot.model.createData(), robot.layout.q_to_pinocchio(traj.q[0]))
    np.testing.assert_allclose(camera_target(robot, traj), com, atol=1e-12)
    vis = recording_visualizer()
    style = AnimationStyle()
    build_scene(vis, robot, traj, style)
    root = umsgpack.unpackb(vis.window.tree["meshcat"].transform)
    shift = np.asarray(root["matrix"], float).reshape(4, 4).T  # meshcat sends column-major
    np.testing.assert_allclose(shift[:3, 3], -com, atol=1e-6)  # the scene moves so the CoM is at the orbit centre
    fixed = AnimationStyle(camera_target=(0.1, 0.2, 0.3))
    np.testing.assert_allclose(camera_target(robot, traj, fixed), [0.1, 0.2, 0.3])


def _chromium_dom(page: str) -> str:
    """The DOM of ``page`` after :data:`BUDGET_MS` of virtual time in headless Chromium."""
    if not os.access(CHROMIUM, os.X_OK):
        pytest.skip("chromium is not installed")
    with tempfile.TemporaryDirectory(prefix="roloma-overlay-") as tmp:
        path = os.path.join(tmp, "page.html")
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(page)
        cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
               "--disable-background-networking", "--disable-component-update", "--disable-sync",
               f"--user-data-dir={os.path.join(tmp, 'profile')}", f"--virtual-time-budget={BUDGET_MS}",
               "--dump-dom", f"file://{path}"]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, start_new_session=True)
        try:
            out, _ = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
            pytest.fail("chromium did not finish within 60 s")
        finally:
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    return out.decode()


@pytest.mark.skipif(shutil.which("chromium") is None and not os.path.exists(CHROMIUM), reason="no chromium")
def test_the_pages_script_shows_the_knot_at_the_animation_clock(traj):
    """meshcat's clock (``viewer.animator.time``) replaced by a stand-in set to 0.34 s: the
    script must show knot 3 (keyframes at 10 Hz) with the text Python gives for knot 3."""
    data = overlay_data(traj)
    clock_s = 0.34
    stand_in = ("<script>var viewer = {animator: {time: 0.0}};"
                f"setTimeout(function () {{ viewer.animator.time = {clock_s}; }}, 200);</script>")
    page = f"<!DOCTYPE html><html><body>{stand_in}{overlay_html(traj)}</body></html>"
    dom = _chromium_dom(page)
    shown = html.unescape(re.search(r'<div id="roloma-overlay"[^>]*>(.*?)</div>', dom).group(1))
    k = int(np.floor(clock_s * data["fps"]))
    assert k == 3
    assert shown == overlay_text(data, k)
