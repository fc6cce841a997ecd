"""Plots, series, task geometry and the report folder on small synthetic trajectories.

Numbers are checked against independent computations: Pinocchio for the centre of mass,
the analytic distance to the friction pyramid, the SUF analysis for the report's table.
"""

from __future__ import annotations

import hashlib
import math
import re

import numpy as np
import pinocchio as pin
import pytest

pytest.importorskip("matplotlib")

from matplotlib.figure import Figure  # noqa: E402

from roloma.task import preset_task, task_from_text, task_to_text  # noqa: E402
from roloma.suf import analyze_trajectory  # noqa: E402
from roloma.suf.testing import static_trajectory  # noqa: E402
from roloma.trajectory import save_trajectory  # noqa: E402
from roloma.viz import (  # noqa: E402
    VizError,
    plot_contact_forces,
    plot_friction_margin,
    plot_leg_faults,
    plot_suf,
    plot_support,
    plot_torques,
    task_object,
)
from roloma.viz import series  # noqa: E402
from roloma.viz.meshes import package_dirs, simplify_mesh  # noqa: E402
from roloma.viz.plots import support_knots  # noqa: E402
from roloma.viz.shapes import arrow_poses, rotation_y_to, torus_mesh  # noqa: E402

SWING = slice(3, 6)  # knots where the last foot is in swing



def _synthetic(robot, n_knots: int = 9, offset: float = 0.0, swing: bool = True):
    """A standing trajectory with a swing phase of the last foot and synthetic SUF groups."""
    traj = static_trajectory(robot, n_knots=n_knots, dt_s=0.05)
    n = n_knots - 1
    if swing:
        traj.contact_schedule[SWING, -1] = False
        traj.contact_forces[3:6, -1] = 0.0  # intervals 3..5 start at swing knots
    traj.q[:, 0] += np.linspace(0.0, 0.02, n_knots)  # the base moves forward 2 cm
    rho = 40.0 + offset + np.arange(n, dtype=float)
    traj.extras[f"suf/{traj.hand_frame}/rho"] = rho
    traj.extras[f"suf/{traj.hand_frame}/limiting"] = np.array(
        [b"friction/LF_FOOT/+t" if k % 2 else b"torque/LF_KFE/upper" for k in range(n)], dtype=object)
    for i, foot in enumerate(traj.foot_frames):
        traj.extras[f"suf/leg_fault/{foot}/rho"] = rho - 5.0 * (i + 1)
    return traj


def _axes():
    return Figure().add_subplot()


def _has_unit(label: str) -> bool:
    return bool(re.search(r"\[[^\]]+\]", label))


# ---------------------------------------------------------------------------- plots
def test_plot_suf_one_line_per_trajectory_and_exact(robot):
    a, b = _synthetic(robot), _synthetic(robot, offset=10.0)
    b.extras[f"suf/{b.hand_frame}/exact"] = series.suf_rho(b) + 3.0
    ax = plot_suf(_axes(), [a, b], labels=["baseline", "proposed"])
    assert len(ax.lines) == 3  # two SUF curves, one exact curve
    assert [line.get_label() for line in ax.lines] == ["baseline", "proposed", "proposed, exact"]
    np.testing.assert_allclose(ax.lines[1].get_ydata(), 50.0 + np.arange(8))
    np.testing.assert_allclose(ax.lines[0].get_xdata(), a.t[:-1])
    assert ax.get_xlabel() == "time [s]" and ax.get_ylabel() == "SUF [N]"
    assert len(plot_suf(_axes(), [a, b], exact=False).lines) == 2


def test_plot_leg_faults_solid_nominal_dashed_per_foot(robot):
    traj = _synthetic(robot)
    ax = plot_leg_faults(_axes(), traj)
    styles = [line.get_linestyle() for line in ax.lines]
    assert styles == ["-"] + ["--"] * len(traj.foot_frames)
    assert [line.get_label() for line in ax.lines[1:]] == [f"{f} faulted" for f in traj.foot_frames]
    assert _has_unit(ax.get_xlabel()) and _has_unit(ax.get_ylabel())


def test_plot_support_polygons_and_com_against_pinocchio(robot):
    traj = _synthetic(robot)
    assert support_knots(traj) == [0, 3, 6]
    ax = plot_support(_axes(), robot, traj)
    polygons = ax.patches
    assert [len(p.get_xy()) - 1 for p in polygons] == [4, 3, 4]  # closed paths repeat the first vertex
    com_line = next(line for line in ax.lines if line.get_label().startswith("centre of mass"))
    data = robot.model.createData()
    for k in (0, 4, 8):
        com = pin.centerOfMass(robot.model, data, robot.layout.q_to_pinocchio(traj.q[k]))
        assert com_line.get_xdata()[k] == pytest.approx(com[0], abs=1e-12)
        assert com_line.get_ydata()[k] == pytest.approx(com[1], abs=1e-12)
    # the swing foot is drawn only at its stance knots
    foot_line = next(line for line in ax.lines if line.get_label() == traj.foot_frames[-1])
    assert len(foot_line.get_xdata()) == traj.n_knots - 3
    assert ax.get_xlabel() == "x [m]" and ax.get_ylabel() == "y [m]"


def test_plot_torques_normalized_per_joint(robot):
    traj = _synthetic(robot)
    ax = plot_torques(_axes(), robot, traj)
    joint_lines = [line for line in ax.lines if line.get_label() in traj.joint_names]
    assert len(joint_lines) == len(traj.joint_names) == 18
    j = traj.joint_names.index("LF_KFE")
    np.testing.assert_allclose(joint_lines[j].get_ydata(), np.abs(traj.tau[:, j]) / robot.tau_max[j])
    assert _has_unit(ax.get_ylabel()) and ax.get_xlabel() == "time [s]"


def test_contact_forces_gap_in_swing_and_friction_margin_analytic(robot):
    traj = _synthetic(robot)
    ax = plot_contact_forces(_axes(), traj)
    assert len(ax.lines) == len(traj.foot_frames)
    last = ax.lines[-1].get_ydata()
    assert np.all(np.isnan(last[SWING])) and np.all(np.isfinite(np.delete(last, np.r_[SWING])))
    assert ax.get_ylabel() == "normal force [N]"
    # A purely normal force f_n: nearest faces are the four sides, at m f_n / sqrt(1 + m^2),
    # m = mu / sqrt(2); the unilateral face is at f_n.
    traj.contact_forces[:, 0] = [0.0, 0.0, 100.0]
    m = traj.friction_coefficient / math.sqrt(2.0)
    ax = plot_friction_margin(_axes(), traj)
    np.testing.assert_allclose(ax.lines[0].get_ydata(), 100.0 * m / math.sqrt(1.0 + m * m))
    assert np.all(np.isnan(ax.lines[len(traj.foot_frames) - 1].get_ydata()[SWING]))
    assert ax.get_ylabel() == "friction margin [N]"
    # a force leaving the pyramid sideways has a negative margin
    traj.contact_forces[0, 0] = [100.0, 0.0, 100.0]
    assert series.friction_margin(traj)[0, 0] < 0


def test_missing_suf_and_bad_labels_raise_viz_errors(robot):
    traj = static_trajectory(robot, n_knots=4)
    with pytest.raises(VizError, match="roloma analyze"):
        plot_suf(_axes(), [traj])
    with pytest.raises(VizError, match="leg-fault"):
        plot_leg_faults(_axes(), traj)
    with pytest.raises(VizError, match="2 labels for 1"):
        plot_suf(_axes(), [_synthetic(robot)], labels=["a", "b"])


# ---------------------------------------------------------------------------- task geometry
def test_task_text_with_numpy_reprs_rebuilds_the_preset_geometry():
    wheel = preset_task("wheel", center=(0.8, 0.1, 0.65), radius_m=0.2)
    text = task_to_text(wheel)
    import tomllib

    assert tomllib.loads(text)["params"]["center"] == [0.8, 0.1, 0.65]  # the planner writes TOML
    assert task_from_text(text).params["center"] == [0.8, 0.1, 0.65]
    # files written before the planner wrote plain TOML hold NumPy reprs: still readable
    old = text.replace("radius_m = 0.2", "radius_m = np.float64(0.2)")
    assert task_from_text(old).params["radius_m"] == pytest.approx(0.2)
    obj = task_object(text)
    assert obj.kind == "wheel"
    np.testing.assert_allclose(obj.center, [0.8, 0.1, 0.65])
    assert obj.radius_m == pytest.approx(0.2)
    lever = task_object(task_to_text(preset_task("lever", length_m=0.3, start_deg=30.0)))
    assert lever.kind == "lever" and lever.length_m == pytest.approx(0.3)
    np.testing.assert_allclose(lever.start, [-0.5, 0.0, math.sqrt(3) / 2], atol=1e-12)
    assert task_object(task_to_text(preset_task("hind_foot_lift"))).kind == "none"
    assert task_object("").kind == "none"
    with pytest.raises(VizError, match="line 2"):
        task_object('name = "wheel"\ncenter = os.system("x")\n')


# ---------------------------------------------------------------------------- shapes, meshes
def test_shapes_rotation_torus_and_arrow():
    rng = np.random.default_rng(0)
    for d in [*rng.normal(size=(5, 3)), np.array([0.0, -1.0, 0.0]), np.array([0.0, 1.0, 0.0])]:
        r = rotation_y_to(d)
        np.testing.assert_allclose(r @ [0.0, 1.0, 0.0], d / np.linalg.norm(d), atol=1e-12)
        np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
        assert np.linalg.det(r) == pytest.approx(1.0)
    v, f = torus_mesh(0.15, 0.01)
    ring = np.hypot(v[:, 1], v[:, 2])
    assert ring.min() == pytest.approx(0.14, abs=1e-6) and ring.max() == pytest.approx(0.16, abs=1e-6)
    assert f.max() < len(v)
    shaft, length, head = arrow_poses(np.zeros(3), np.array([0.0, 0.0, 0.5]), 0.03)
    assert length == pytest.approx(0.47)
    np.testing.assert_allclose(shaft[:3, 3], [0.0, 0.0, 0.235])
    np.testing.assert_allclose(head[:3, 3], [0.0, 0.0, 0.485])


def test_simplify_mesh_merges_a_fine_grid():
    n = 20  # a flat 1 m square of 2 * 20 * 20 triangles
    xs = np.linspace(0.0, 1.0, n + 1)
    verts = np.array([[x, y, 0.0] for x in xs for y in xs])
    idx = lambda i, j: i * (n + 1) + j  # noqa: E731
    faces = np.array([tri for i in range(n) for j in range(n)
                      for tri in ([idx(i, j), idx(i + 1, j), idx(i + 1, j + 1)], [idx(i, j), idx(i + 1, j + 1), idx(i, j + 1)])])
    v, f = simplify_mesh(verts, faces, 0.2)
    assert len(v) < len(verts) / 4 and 0 < len(f) < len(faces) / 4
    assert f.max() < len(v) and np.all((f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]))
    assert v[:, 0].min() >= 0.0 and v[:, 0].max() <= 1.0
    v0, f0 = simplify_mesh(verts, faces, 0.0)
    assert len(v0) == len(verts) and len(f0) == len(faces)


def test_package_dirs_resolve_every_mesh_of_the_urdf(robots):
    for robot in robots.values():
        dirs = package_dirs(robot.urdf_path)
        uris = set(re.findall(r"package://([^\"']+)", robot.urdf_path.read_text()))
        assert uris
        for uri in uris:
            assert any((d / uri).is_file() for d in dirs), uri


# ---------------------------------------------------------------------------- report
def test_report_on_a_tiny_trajectory(robot, tmp_path):
    from PIL import Image

    from roloma.viz import write_report

    traj = static_trajectory(robot, n_knots=5)
    traj.task_text = task_to_text(preset_task("wheel"))
    src = save_trajectory(traj, tmp_path / "tiny.h5")
    before = hashlib.sha256(src.read_bytes()).hexdigest()
    index = write_report([src], tmp_path / "report", robots={robot.name: robot}, progress=False)
    assert index == tmp_path / "report" / "index.html"
    page = index.read_text()
    assert hashlib.sha256(src.read_bytes()).hexdigest() == before  # the input is only read
    refs = re.findall(r'(?:src|href)="([^"]+)"', page)
    pngs = [r for r in refs if r.endswith(".png")]
    assert sorted(pngs) == sorted(["suf.png", "leg_faults_1_tiny.png", "support_1_tiny.png",
                                   "torques_1_tiny.png", "contacts_1_tiny.png"])
    for name in pngs:
        with Image.open(tmp_path / "report" / name) as im:
            im.verify()
    anim = tmp_path / "report" / "animation_1_tiny.html"
    assert "animation_1_tiny.html" in refs and anim.stat().st_size > 500_000
    assert "MeshCat.Viewer" in anim.read_text()
    assert oct(index.stat().st_mode & 0o044) == oct(0o044)  # readable by others
    # the table's SUF is that of an independent analysis of the same trajectory
    rho = analyze_trajectory(robot, traj).frames[traj.hand_frame].rho
    cells = re.findall(r"<td>([^<]*)</td>", page)
    assert f"{np.min(rho):.1f}" in cells and f"{np.mean(rho):.1f}" in cells
    assert "SUF computed for this report" in page
    assert "not certified" in cells and "- (hand-made)" in cells
