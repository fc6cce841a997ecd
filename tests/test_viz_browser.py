"""The report in a real browser: headless Chromium renders index.html and the animation.

Chromium is Debian's ``chromium``; if it is missing and the tests run as root, the session
fixture installs it with apt-get (once, a few minutes), else the tests are skipped with the
reason. WebGL runs on SwiftShader (software). Screenshots are taken after a fixed wait
(``--timeout``): ``--virtual-time-budget`` never returned on the robot scene here (meshcat
renders continuously, and SwiftShader frames are slow). Set ``ROLOMA_SCREENSHOT_DIR`` to
keep copies of the screenshots.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("meshcat")
pytest.importorskip("matplotlib")
Image = pytest.importorskip("PIL.Image")

#: Wait before the screenshot of a page with a 3D scene [ms] (SwiftShader on 2 cores).
WAIT_3D_MS = 8_000
FLAGS = (
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--hide-scrollbars",
)


def _find_chromium() -> str | None:
    for candidate in ("/usr/bin/chromium", shutil.which("chromium"), shutil.which("chromium-browser")):
        if candidate and os.access(candidate, os.X_OK):
            return candidate
    return None


@pytest.fixture(scope="session")
def chromium(tmp_path_factory) -> str:
    path = _find_chromium()
    if path is None:
        if os.name != "posix" or os.geteuid() != 0 or shutil.which("apt-get") is None:
            pytest.skip("chromium is not installed (Debian: `apt-get install chromium`) and we are not root to install it")
        env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
        try:
            subprocess.run(["apt-get", "update"], env=env, check=True, capture_output=True, timeout=300)
            subprocess.run(["apt-get", "install", "-y", "chromium"], env=env, check=True, capture_output=True, timeout=900)
        except (subprocess.CalledProcessError, subprocess.TimeoutExpired, OSError) as exc:
            pytest.skip(f"chromium is missing and `apt-get install -y chromium` failed: {exc}")
        path = _find_chromium()
        if path is None:
            pytest.skip("apt-get installed chromium but no chromium executable was found")
    # Can it screenshot at all here? (a missing library or a sandbox rule is not our bug)
    page = tmp_path_factory.mktemp("probe") / "probe.html"
    page.write_text('<html><body style="background:#c33"></body></html>')
    try:
        probe = screenshot(path, page, page.with_suffix(".png"), wait_ms=500)
    except RuntimeError as exc:
        pytest.skip(f"chromium cannot take screenshots here: {exc}")
    if np.asarray(probe)[10, 10, 0] < 150:
        pytest.skip("chromium's screenshot of a plain red page is not red")
    return path


def screenshot(chromium: str, page: Path, out: Path, size: tuple[int, int] = (1280, 900),
               wait_ms: int = WAIT_3D_MS) -> Image.Image:
    """Screenshot ``page`` into ``out``; Chromium runs in its own process group, killed on a hang."""
    with tempfile.TemporaryDirectory(prefix="roloma-chromium-") as profile:
        cmd = [chromium, *FLAGS, f"--user-data-dir={profile}", f"--screenshot={out}",
               f"--window-size={size[0]},{size[1]}", f"--timeout={wait_ms}", page.resolve().as_uri()]
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
        try:
            _, err = proc.communicate(timeout=wait_ms / 1000 + 60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
            raise RuntimeError(f"chromium did not finish within {wait_ms / 1000 + 60:.0f} s") from None
        finally:
            try:  # helpers left in chromium's group (ours: it was started in a new session)
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    if not out.is_file():
        tail = err.decode(errors="replace").strip().splitlines()[-3:]
        raise RuntimeError(f"chromium wrote no screenshot (exit {proc.returncode}): {' | '.join(tail)}")
    keep = os.environ.get("ROLOMA_SCREENSHOT_DIR")
    if keep:
        Path(keep).mkdir(parents=True, exist_ok=True)
        shutil.copy(out, Path(keep) / out.name)
    with Image.open(out) as im:
        return im.convert("RGB")


@pytest.fixture(scope="module")
def report(robots, tmp_path_factory) -> Path:
    """A report of a short standing trajectory with the wheel task (SUF computed on the fly)."""
    from roloma.task import preset_task, task_to_text
    from roloma.suf.testing import static_trajectory
    from roloma.trajectory import save_trajectory
    from roloma.viz import write_report

    robot = robots["anymal_kinova"]
    traj = static_trajectory(robot, n_knots=5)
    traj.task_text = task_to_text(preset_task("wheel"))
    folder = tmp_path_factory.mktemp("browser")
    src = save_trajectory(traj, folder / "standing_wheel.h5")
    return write_report([src], folder / "report", robots={robot.name: robot}, progress=False).parent


def _canvas_box(rgb: np.ndarray) -> tuple[int, int, int, int]:
    """Bounding box (x0, y0, x1, y1) of meshcat's blue background, drawn by WebGL."""
    r, g, b = (rgb[..., c].astype(int) for c in range(3))
    blue = (b > r + 40) & (b > g + 10)
    rows, cols = np.flatnonzero(blue.sum(axis=1) > 20), np.flatnonzero(blue.sum(axis=0) > 20)
    if rows.size == 0 or cols.size == 0:
        raise AssertionError("no 3D canvas in the screenshot: meshcat's WebGL background is not drawn")
    return int(cols[0]), int(rows[0]), int(cols[-1]) + 1, int(rows[-1]) + 1


def _check_scene(img: Image.Image, min_size: tuple[int, int]) -> dict[str, float]:
    """The canvas is there, large, not blank, and shows the robot, the ground and the wheel."""
    rgb = np.asarray(img)
    x0, y0, x1, y1 = _canvas_box(rgb)
    assert x1 - x0 >= min_size[0] and y1 - y0 >= min_size[1], f"3D canvas only {x1 - x0} x {y1 - y0} px"
    region = rgb[y0:y1, x0:x1].astype(int)
    r, g, b = region[..., 0], region[..., 1], region[..., 2]
    grey = (np.abs(r - g) < 14) & (np.abs(g - b) < 14)
    stats = {
        "std": float(region.std()),
        "ground": float(np.mean(grey & (r > 150))),  # light grey ground and robot shell
        "dark": float(np.mean(grey & (r < 90))),  # the arm's black links
        "wheel": float(np.mean((r > g + 15) & (g > b + 15))),  # the brown ring (and warm SUF sphere)
    }
    assert stats["std"] > 20, f"the 3D canvas is nearly uniform: {stats}"
    assert stats["ground"] > 0.03, f"no ground / robot shell drawn: {stats}"
    assert stats["dark"] > 0.002, f"no robot arm drawn: {stats}"
    assert stats["wheel"] > 0.0005, f"no wheel drawn: {stats}"
    return stats


def test_index_page_shows_the_animation(chromium, report):
    img = screenshot(chromium, report / "index.html", report.parent / "report_index.png")
    _check_scene(img, min_size=(500, 350))


def test_animation_page_alone(chromium, report):
    (anim,) = report.glob("animation_*.html")
    img = screenshot(chromium, anim, report.parent / "report_animation.png")
    stats = _check_scene(img, min_size=(1200, 850))
    assert stats["dark"] < 0.5  # the camera frames the robot, not a close-up of one link


def test_plots_render_in_the_browser(chromium, report):
    """Each PNG the index references decodes and shows a plot (coloured lines on white)."""
    import re

    pngs = re.findall(r'<img[^>]*src="([^"]+\.png)"', (report / "index.html").read_text())
    assert len(pngs) == 5
    cells = "".join(f'<img src="{name}" style="position:absolute;left:{400 * (i % 3)}px;top:{300 * (i // 3)}px;'
                    f'width:390px;height:290px">' for i, name in enumerate(pngs))
    page = report / "_plots_only.html"
    page.write_text(f'<html><body style="margin:0;background:white">{cells}</body></html>')
    img = np.asarray(screenshot(chromium, page, report.parent / "report_plots.png", size=(1200, 600), wait_ms=1500))
    for i, name in enumerate(pngs):
        x, y = 400 * (i % 3), 300 * (i // 3)
        cell = img[y:y + 290, x:x + 390].astype(int)
        coloured = np.mean(np.ptp(cell, axis=2) > 60)  # saturated pixels: plot lines and markers
        ink = np.mean(cell.min(axis=2) < 128)  # axes, ticks, labels
        assert coloured > 0.002 and ink > 0.01, f"{name} looks empty in the browser ({coloured:.4f}, {ink:.4f})"
