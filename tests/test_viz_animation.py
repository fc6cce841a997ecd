"""The 3D scene: what is drawn where (against Pinocchio), the serverless recorder against a
real meshcat server, and no meshcat server left running."""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("meshcat")

from roloma.task import preset_task, task_to_text  # noqa: E402
from roloma.suf.testing import static_trajectory  # noqa: E402
from roloma.viz import AnimationStyle, build_scene, live_view  # noqa: E402
from roloma.viz.meshes import visual_meshes  # noqa: E402
from roloma.viz.scene import SceneRecorder, live_server, recording_visualizer  # noqa: E402
from roloma.viz.shapes import HIDDEN_SCALE  # noqa: E402



@pytest.fixture(scope="module")
def traj(robot):
    """Standing, last foot in swing at knots 2..3, the base sliding 3 cm, a wheel task and a
    SUF limited by torque at even intervals and by friction at odd ones."""
    t = static_trajectory(robot, n_knots=6, dt_s=0.1)
    t.contact_schedule[2:4, -1] = False
    t.contact_forces[2:4, -1] = 0.0
    t.q[:, 0] += np.linspace(0.0, 0.03, 6)
    t.q[:, 6 + t.joint_names.index("j2s6s200_joint_2")] += np.linspace(0.0, 0.2, 6)
    t.task_text = task_to_text(preset_task("wheel"))
    n = t.n_knots - 1
    t.extras[f"suf/{t.hand_frame}/rho"] = 30.0 + np.arange(n, dtype=float)
    t.extras[f"suf/{t.hand_frame}/limiting"] = np.array(
        [b"torque/LF_KFE/upper" if k % 2 == 0 else b"friction/RH_FOOT/-n" for k in range(n)], dtype=object)
    return t


def _tracks(anim) -> dict[str, dict[str, list]]:
    """Node path (without the /meshcat root) -> track name -> values per keyframe."""
    out = {}
    for path, clip in anim.clips.items():
        key = path.lower().removeprefix("/meshcat/")
        out[key] = {name: track.values for name, track in clip.tracks.items()}
    return out


def test_scene_draws_robot_forces_suf_and_wheel_where_pinocchio_says(robot, traj):
    vis = recording_visualizer()
    style = AnimationStyle()
    anim = build_scene(vis, robot, traj, style)
    tracks = _tracks(anim)
    tree = vis.window.tree["meshcat"]
    meshes = visual_meshes(robot)
    assert set(tree["robot"]["visuals"]) == {m.name for m in meshes}
    assert {"ring", "spoke"} <= set(tree["task"]["wheel"])
    lam, foot_ids = traj.contact_forces, range(len(traj.foot_frames))
    for k in range(traj.n_knots):
        i = min(k, traj.n_knots - 2)
        q = traj.q[k]
        # the hand's SUF sphere: at the hand, radius scale * rho, in the limiting class's colour
        hand = robot.frame_placement(q, traj.hand_frame).translation
        cls = "torque" if i % 2 == 0 else "friction"
        other = "friction" if cls == "torque" else "torque"
        sphere = tracks[f"suf/{traj.hand_frame}/{cls}"]
        np.testing.assert_allclose(sphere["position"][k], hand, atol=1e-9)
        assert sphere["scale"][k] == pytest.approx([style.suf_scale_m_per_N * (30.0 + i)] * 3)
        assert tracks[f"suf/{traj.hand_frame}/{other}"]["scale"][k] == [HIDDEN_SCALE] * 3
        # contact arrows start at the feet (robot.foot_positions) along the force, hidden in swing
        feet = robot.foot_positions(q)
        for j in foot_ids:
            shaft = tracks[f"forces/{traj.foot_frames[j]}/shaft"]
            if not traj.contact_schedule[k, j]:
                assert shaft["scale"][k] == [HIDDEN_SCALE] * 3
                continue
            vec = style.force_scale_m_per_N * lam[i, j]
            length = np.linalg.norm(vec) - 0.03
            np.testing.assert_allclose(shaft["position"][k], feet[j] + 0.5 * length * vec / np.linalg.norm(vec), atol=1e-9)
            assert shaft["scale"][k][1] == pytest.approx(length)
        # the wheel's spoke points from the centre toward the hand, in the wheel's plane
        spoke = np.asarray(tracks["task/wheel/spoke"]["position"][k])
        centre = np.array([0.85, 0.0, 0.70])
        towards = (hand - centre) * [0.0, 1.0, 1.0]
        np.testing.assert_allclose(spoke, centre + 0.075 * towards / np.linalg.norm(towards), atol=1e-9)
    # the base mesh moves with the base (2 of the 3 cm by the last knot but one)
    base = next(m for m in meshes if m.joint == 1)
    pos = np.array(tracks[f"robot/visuals/{base.name}"]["position"])
    np.testing.assert_allclose(pos[:, 0] - pos[0, 0], traj.q[:, 0] - traj.q[0, 0], atol=1e-9)


def test_recorder_gives_the_same_scene_as_a_meshcat_server():
    import meshcat.animation as ma
    import meshcat.geometry as mg

    # the same objects for both (meshcat gives every new object a random uuid)
    box, red, ball, small = mg.Box([0.1, 0.2, 0.3]), mg.MeshPhongMaterial(color=0xFF0000), mg.Sphere(0.2), mg.Sphere(0.1)

    def draw(vis):
        vis["a/box"].set_object(box, red)
        vis["a/box"].set_transform(np.diag([1.0, 1.0, 1.0, 1.0]))
        vis["a/sphere"].set_object(ball)
        vis["a/sphere"].set_property("visible", False)
        vis["b"].set_object(small)
        vis["b"].delete()
        anim = ma.Animation(default_framerate=10)
        for k in range(3):
            with anim.at_frame(vis, k) as frame:
                frame["a/box"].set_transform(np.eye(4) + np.eye(4, k=3) * 0.1 * k)
        vis.set_animation(anim)

    def payloads(page: str) -> list:
        """The page's meshcat commands, decoded, with uuids numbered in order of appearance
        (``set_object`` wraps geometry and material in a new ``Mesh`` with a random uuid)."""
        import base64

        import umsgpack

        uuids: dict[str, str] = {}

        def norm(x):
            if isinstance(x, dict):
                return {k: norm(v) for k, v in x.items()}
            if isinstance(x, list):
                return [norm(v) for v in x]
            if isinstance(x, str) and re.fullmatch(r"[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}", x):
                return uuids.setdefault(x, f"uuid{len(uuids)}")
            return x

        blobs = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", page)
        return [norm(umsgpack.unpackb(base64.b64decode(b))) for b in blobs]

    rec = recording_visualizer()
    draw(rec)
    with live_server() as vis:
        proc = vis.window.server_proc
        draw(vis)
        served = vis.static_html()
    assert proc.poll() is not None  # the server is gone
    assert payloads(rec.static_html()) == payloads(served)
    assert len(payloads(served)) == 5  # box, its transform, sphere, its property, the animation


def _meshcat_children() -> list[int]:
    """Live child processes of this process that run meshcat's server."""
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        if ppid == os.getpid() and "meshcat.servers.zmqserver" in cmd:
            pids.append(int(entry.name))
    return pids


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc to list processes")
def test_live_view_stops_its_server(robot, traj):
    assert _meshcat_children() == []
    url = live_view(robot, traj, open_browser=False, seconds=0.0)
    assert url.startswith("http://127.0.0.1:")
    assert _meshcat_children() == []


def test_recorder_rejects_unknown_commands():
    from roloma.viz import VizError

    class Odd:
        def lower(self):
            return {"type": "set_control", "path": "/x"}

    with pytest.raises(VizError, match="set_control"):
        SceneRecorder().send(Odd())


@pytest.mark.slow
def test_full_meshes_sit_where_pinocchio_places_the_geometry(robot, traj):
    """With the URDF's COLLADA meshes (Pinocchio's MeshcatVisualizer), every node follows
    ``pin.updateGeometryPlacements`` (about 10 s: the meshes are parsed twice)."""
    import pinocchio as pin

    from roloma.viz.meshes import package_dirs

    anim = build_scene(recording_visualizer(), robot, traj, AnimationStyle(meshes="full"))
    tracks = _tracks(anim)
    geom = pin.buildGeomFromUrdf(robot.model, str(robot.urdf_path), pin.GeometryType.VISUAL,
                                 package_dirs=[str(d) for d in package_dirs(robot.urdf_path)])
    gdata = geom.createData()
    data = robot.model.createData()
    k = traj.n_knots - 1
    pin.forwardKinematics(robot.model, data, robot.layout.q_to_pinocchio(traj.q[k]))
    pin.updateGeometryPlacements(robot.model, data, geom, gdata)
    for g, obj in enumerate(geom.geometryObjects):
        np.testing.assert_allclose(tracks[f"robot/visuals/{obj.name}"]["position"][k],
                                   gdata.oMg[g].translation, atol=1e-9)


def test_missing_viz_extra_names_the_install(monkeypatch):
    import sys

    from roloma.errors import MissingExtra
    from roloma.viz.errors import require_matplotlib, require_meshcat

    monkeypatch.setitem(sys.modules, "meshcat", None)
    with pytest.raises(MissingExtra, match=r"roloma\[viz\]"):
        recording_visualizer()
    with pytest.raises(MissingExtra, match="meshcat"):
        require_meshcat()
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)
    with pytest.raises(MissingExtra, match="matplotlib"):
        require_matplotlib()
