"""The 3D animation of a trajectory with meshcat: robot, task object, forces and the SUF.

Scene (meshcat paths under ``/meshcat``):

* ``robot/visuals/<geometry>``: the robot's visual meshes (:mod:`roloma.viz.meshes`, or
  with ``meshes="full"`` the URDF's COLLADA files through Pinocchio's ``MeshcatVisualizer``);
* ``task/...``: the wheel (a ring, and a spoke to the hand) or the lever (a bar from the
  pivot toward the hand) of :mod:`roloma.viz.taskgeom`;
* ``forces/<foot>``: the ground's force on each foot as an arrow from the foot,
  ``force_scale_m_per_N`` long per newton (hidden in swing); ``forces/hand``: the force the
  environment applies at the hand, if any;
* ``suf/<frame>/<class>``: a translucent sphere at each analysed frame of radius
  ``suf_scale_m_per_N * rho``, orange when friction limits the SUF, blue for a torque
  limit, grey otherwise (one sphere per class; the inactive ones are hidden).

A line at the top left shows the time [s], the knot and the SUF [N] with its limiting
constraint at the knot on screen (:func:`overlay_data`, :func:`overlay_text`), and the camera
looks at the centre of mass of the first knot (:func:`camera_target`). Interval values
(forces, SUF) are shown at the interval's first knot; the last knot repeats the last interval.
The animation runs in real time (one keyframe per knot, ``1 / dt_s`` keyframes per second) and
loops.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..robot import Robot
from ..trajectory import Trajectory
from . import series
from .errors import VizError, require_meshcat
from .meshes import DEFAULT_CELL_M, visual_meshes
from .shapes import HIDDEN_SCALE, arrow_poses, cone_mesh, pose, rgb_int, rotation_y_to, torus_mesh
from .taskgeom import task_object

#: Sphere colours by limiting-constraint class (0xRRGGBB).
SUF_COLOURS = {"friction": 0xE8772E, "torque": 0x2E7DE8, "": 0x9A9A9A}
FORCE_COLOUR = 0x2EA043
HAND_FORCE_COLOUR = 0xC0392B
TASK_COLOUR = 0x8E6C3A


@dataclass(frozen=True)
class AnimationStyle:
    """How the scene looks.

    Attributes:
        force_scale_m_per_N: Arrow length per newton of contact or hand force [m/N].
        suf_scale_m_per_N: SUF sphere radius per newton [m/N].
        meshes: ``"compact"`` (simplified triangle meshes, a few MB) or ``"full"`` (the
            URDF's COLLADA files with textures; about 50 MB of HTML for ANYmal + Kinova).
        cell_m: Grid cell [m] of the compact meshes' simplification.
        suf_frames: Frames whose SUF is drawn (None: every analysed frame).
        camera_target: World point [m] the camera looks at (None: the robot's centre of
            mass at the first knot, :func:`camera_target`).
        camera_offset: Camera position relative to the target [m, world].
    """

    force_scale_m_per_N: float = 0.002
    suf_scale_m_per_N: float = 0.002
    meshes: str = "compact"
    cell_m: float = DEFAULT_CELL_M
    suf_frames: tuple[str, ...] | None = None
    camera_target: tuple[float, float, float] | None = None
    camera_offset: tuple[float, float, float] = (0.9, -1.5, 0.6)

    def validate(self) -> AnimationStyle:
        if self.meshes not in ("compact", "full"):
            raise VizError(f"meshes must be 'compact' or 'full', got {self.meshes!r}")
        for name in ("force_scale_m_per_N", "suf_scale_m_per_N"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise VizError(f"{name} must be a positive scale [m/N], got {value}")
        return self


def _material(colour: int, opacity: float = 1.0):  # noqa: ANN202
    import meshcat.geometry as mg

    return mg.MeshPhongMaterial(color=colour, opacity=opacity, transparent=opacity < 1.0)


def _robot_nodes(vis: Any, robot: Robot, style: AnimationStyle) -> list[tuple[str, int, NDArray]]:
    """Draw the robot; return ``(node path, joint index, placement in the joint frame)``."""
    import meshcat.geometry as mg

    nodes = []
    if style.meshes == "full":
        import pinocchio as pin
        from pinocchio.visualize import MeshcatVisualizer

        from .meshes import package_dirs

        dirs = [str(d) for d in package_dirs(robot.urdf_path)]
        geom = pin.buildGeomFromUrdf(robot.model, str(robot.urdf_path), pin.GeometryType.VISUAL, package_dirs=dirs)
        viz = MeshcatVisualizer(robot.model, None, geom)
        viz.initViewer(viewer=vis)
        viz.loadViewerModel(rootNodeName="robot")
        for obj in geom.geometryObjects:
            scale = np.diag(np.r_[np.asarray(obj.meshScale, float), 1.0])
            nodes.append((f"robot/visuals/{obj.name}", int(obj.parentJoint), obj.placement.homogeneous @ scale))
        return nodes
    for mesh in visual_meshes(robot, style.cell_m):
        path = f"robot/visuals/{mesh.name}"
        vis[path].set_object(mg.TriangularMeshGeometry(mesh.vertices, mesh.faces),
                             _material(rgb_int(mesh.rgba[:3]), mesh.rgba[3]))
        nodes.append((path, mesh.joint, mesh.placement))
    return nodes


def _arrow(vis: Any, path: str, colour: int, radius_m: float, head_m: float) -> None:
    import meshcat.geometry as mg

    vis[f"{path}/shaft"].set_object(mg.Cylinder(1.0, radius_m), _material(colour, 0.9))
    vis[f"{path}/head"].set_object(mg.TriangularMeshGeometry(*cone_mesh(2.2 * radius_m, head_m)), _material(colour, 0.9))


def _set_arrow(frame: Any, path: str, origin: NDArray, vector: NDArray, head_m: float) -> None:
    shaft_pose, length, head_pose = arrow_poses(origin, vector, head_m)
    shown = np.linalg.norm(vector) > 1e-4
    frame[f"{path}/shaft"].set_transform(shaft_pose)
    frame[f"{path}/shaft"].set_property("scale", "vector3", [1.0, max(length, HIDDEN_SCALE), 1.0] if shown else [HIDDEN_SCALE] * 3)
    frame[f"{path}/head"].set_transform(head_pose)
    frame[f"{path}/head"].set_property("scale", "vector3", [1.0, 1.0, 1.0] if shown else [HIDDEN_SCALE] * 3)


def build_scene(vis: Any, robot: Robot, traj: Trajectory, style: AnimationStyle | None = None) -> Any:
    """Draw ``traj`` into meshcat visualizer ``vis`` and set its animation; returns the
    ``meshcat.animation.Animation``. SUF groups are used if present (see :mod:`.series`)."""
    require_meshcat()
    import meshcat.animation as ma
    import meshcat.geometry as mg
    import pinocchio as pin

    style = (style or AnimationStyle()).validate()
    series.torque_ratio(robot, traj)  # checks the joint names
    m, n = traj.n_knots, traj.n_knots - 1
    obj = task_object(traj.task_text)
    frames = list(style.suf_frames if style.suf_frames is not None else series.suf_frames(traj))
    rho = {f: series.suf_rho(traj, f) for f in frames}
    limits = {f: [series.limit_class(name) for name in series.suf_limiting(traj, f)] for f in frames}
    kin = series.kinematics(robot, traj, tuple(dict.fromkeys([traj.hand_frame, *frames])))

    nodes = _robot_nodes(vis, robot, style)
    head_m = 0.03
    for foot in traj.foot_frames:
        _arrow(vis, f"forces/{foot}", FORCE_COLOUR, 0.01, head_m)
    hand_force = np.any(np.abs(traj.hand_force) > 1e-9)
    if hand_force:
        _arrow(vis, "forces/hand", HAND_FORCE_COLOUR, 0.008, head_m)
    for f in frames:
        for cls, colour in SUF_COLOURS.items():
            vis[f"suf/{f}/{cls or 'other'}"].set_object(mg.Sphere(1.0), _material(colour, 0.4))
    if obj.kind == "wheel":
        ring = mg.TriangularMeshGeometry(*torus_mesh(obj.radius_m, 0.012))
        vis["task/wheel/ring"].set_object(ring, _material(TASK_COLOUR))
        vis["task/wheel/ring"].set_transform(pose(_rotation_x_to(obj.axis), obj.center))
        vis["task/wheel/spoke"].set_object(mg.Cylinder(1.0, 0.008), _material(TASK_COLOUR))
    elif obj.kind == "lever":
        vis["task/lever/pivot"].set_object(mg.Sphere(0.025), _material(TASK_COLOUR))
        vis["task/lever/pivot"].set_transform(pose(np.eye(3), obj.center))
        vis["task/lever/bar"].set_object(mg.Cylinder(1.0, 0.012), _material(TASK_COLOUR))

    anim = ma.Animation(default_framerate=1.0 / traj.dt_s)
    data = robot.model.createData()
    for k in range(m):
        i = min(k, n - 1)  # interval shown at knot k
        pin.forwardKinematics(robot.model, data, robot.layout.q_to_pinocchio(traj.q[k]))
        if k == 0:  # the still scene, before (or without) the animation
            for path, joint, placement in nodes:
                vis[path].set_transform(data.oMi[joint].homogeneous @ placement)
        with anim.at_frame(vis, k) as frame:
            for path, joint, placement in nodes:
                frame[path].set_transform(data.oMi[joint].homogeneous @ placement)
            for j, foot in enumerate(traj.foot_frames):
                force = traj.contact_forces[i, j] if traj.contact_schedule[k, j] else np.zeros(3)
                _set_arrow(frame, f"forces/{foot}", kin["feet"][k, j], style.force_scale_m_per_N * force, head_m)
            if hand_force:
                _set_arrow(frame, "forces/hand", kin[traj.hand_frame][k], style.force_scale_m_per_N * traj.hand_force[i], head_m)
            for f in frames:
                radius = style.suf_scale_m_per_N * rho[f][i] if np.isfinite(rho[f][i]) else 0.0
                for cls in SUF_COLOURS:
                    node = frame[f"suf/{f}/{cls or 'other'}"]
                    node.set_transform(pose(np.eye(3), kin[f][k]))
                    r = radius if (cls == limits[f][i] and radius > 0) else HIDDEN_SCALE
                    node.set_property("scale", "vector3", [r, r, r])
            if obj.kind != "none":
                _set_task_frame(frame, obj, kin[traj.hand_frame][k])
    _draw_ground(vis, np.mean(kin["feet"][0, :, :2], axis=0))
    _set_camera(vis, style, camera_target(robot, traj, style))
    vis.set_animation(anim, play=True, repetitions=10_000)
    return anim


def _rotation_x_to(direction: NDArray) -> NDArray:
    """Rotation taking the local x axis onto ``direction`` (the torus axis is local x)."""
    swap = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # x <-> y, proper
    return rotation_y_to(direction) @ swap


def _set_task_frame(frame: Any, obj: Any, hand: NDArray) -> None:
    """Spoke of the wheel or bar of the lever, pointing from the centre toward the hand."""
    arm = hand - obj.center
    arm = arm - obj.axis * float(obj.axis @ arm)
    length = obj.radius_m if obj.kind == "wheel" else obj.length_m
    norm = float(np.linalg.norm(arm))
    direction = arm / norm if norm > 1e-6 else (obj.start if obj.start is not None else np.array([0.0, 0.0, 1.0]))
    path = "task/wheel/spoke" if obj.kind == "wheel" else "task/lever/bar"
    frame[path].set_transform(pose(rotation_y_to(direction), obj.center + 0.5 * length * direction))
    frame[path].set_property("scale", "vector3", [1.0, length, 1.0])


def _draw_ground(vis: Any, center_xy: NDArray, half_m: float = 1.5, step_m: float = 0.25) -> None:
    """A light square of ground (z = 0) with grid lines every ``step_m``, around ``center_xy``."""
    import meshcat.geometry as mg

    vis["/Grid"].set_property("visible", False)
    cx, cy = (np.round(np.asarray(center_xy, float) / step_m) * step_m).tolist()
    vis["ground/plane"].set_object(mg.Box([2 * half_m, 2 * half_m, 0.002]), _material(0xD8D8D8))
    vis["ground/plane"].set_transform(pose(np.eye(3), [cx, cy, -0.0015]))
    ticks = np.arange(-half_m, half_m + 1e-9, step_m)
    ends = []
    for u in ticks:
        ends += [[cx + u, cy - half_m, 0.0], [cx + u, cy + half_m, 0.0], [cx - half_m, cy + u, 0.0], [cx + half_m, cy + u, 0.0]]
    lines = mg.LineSegments(mg.PointsGeometry(np.array(ends, dtype=np.float32).T), mg.LineBasicMaterial(color=0x9A9A9A))
    vis["ground/grid"].set_object(lines)


def camera_target(robot: Robot, traj: Trajectory, style: AnimationStyle | None = None) -> NDArray[np.float64]:
    """The world point [m] the camera looks at: ``style.camera_target`` if set, else the
    centre of mass at the first knot (``pin.centerOfMass``), so the robot starts centred."""
    style = style or AnimationStyle()
    if style.camera_target is not None:
        return np.asarray(style.camera_target, float)
    import pinocchio as pin

    return np.array(pin.centerOfMass(robot.model, robot.model.createData(), robot.layout.q_to_pinocchio(traj.q[0])))


def _set_camera(vis: Any, style: AnimationStyle, target: NDArray[np.float64]) -> None:
    """Look at ``target`` [m] from ``camera_offset``. meshcat's orbit controls always aim
    at the world origin, so the scene (with its grid and axes) is shifted by ``-target``, and
    the camera sits at the offset; its node is y-up below ``.../rotated``: world (x, y, z) is
    local (x, z, -y). The viewer's own grid is replaced by :func:`_draw_ground`."""
    shift = pose(np.eye(3), -np.asarray(target, float))
    vis.set_transform(shift)
    vis["/Axes"].set_transform(shift)
    x, y, z = style.camera_offset
    vis["/Cameras/default/rotated/<object>"].set_property("position", [x, z, -y])


def animation_html(robot: Robot, traj: Trajectory, style: AnimationStyle | None = None, legend: bool = True) -> str:
    """The animation as one self-contained HTML page (meshcat's viewer and the scene inline;
    plays from a file, no server); ``legend`` adds a small colour key in a corner."""
    from .scene import recording_visualizer

    vis = recording_visualizer()
    build_scene(vis, robot, traj, style)
    html = vis.static_html()
    extra = overlay_html(traj, (style or AnimationStyle()).suf_frames)
    if legend:
        extra = _legend(style or AnimationStyle(), traj) + "\n" + extra
    return html.replace("</body>", extra + "\n</body>", 1)


def overlay_data(traj: Trajectory, suf_frames: tuple[str, ...] | None = None) -> dict[str, Any]:
    """What the on-screen line of the animation shows at each knot ``k``: ``t_s[k]`` [s], the
    knot ``k`` of ``n_knots``, and the SUF [N] at the first drawn frame (``rho_N[k]``, the
    interval shown at knot ``k``, as in the scene; None where not solved or without SUF),
    with its limiting constraint; ``fps`` keyframes per second (one per knot)."""
    frames = list(suf_frames) if suf_frames is not None else series.suf_frames(traj)
    n = traj.n_knots - 1
    shown = [min(k, n - 1) for k in range(traj.n_knots)]
    rho: list[float | None] = [None] * traj.n_knots
    limiting = [""] * traj.n_knots
    frame = frames[0] if frames else ""
    if frame:
        values, names = series.suf_rho(traj, frame), series.suf_limiting(traj, frame)
        rho = [float(values[i]) if np.isfinite(values[i]) else None for i in shown]
        limiting = [names[i] for i in shown]
    return {"fps": 1.0 / traj.dt_s, "n_knots": traj.n_knots, "t_s": [float(x) for x in traj.t],
            "frame": frame, "rho_N": rho, "limiting": limiting}


def overlay_text(data: dict[str, Any], k: int) -> str:
    """The on-screen line at knot ``k`` (the page's script writes the same with the same formats)."""
    rho = data["rho_N"][k]
    suf = f"SUF {rho:.1f} N" if rho is not None else "SUF -"
    if rho is not None and data["limiting"][k]:
        suf += f" ({data['limiting'][k]})"
    return f"t = {data['t_s'][k]:.2f} s | knot {k} / {data['n_knots'] - 1} | {suf}"


#: The script of the on-screen line: reads meshcat's animation clock (``viewer.animator.time``
#: [s], looping) and shows the knot it is at; mirrors :func:`overlay_text`.
_OVERLAY_SCRIPT = """
<script>
(function () {
  var d = JSON.parse(document.getElementById("roloma-overlay-data").textContent);
  var el = document.getElementById("roloma-overlay");
  function text(k) {
    var r = d.rho_N[k], suf = (r === null) ? "SUF -" : "SUF " + r.toFixed(1) + " N";
    if (r !== null && d.limiting[k]) { suf += " (" + d.limiting[k] + ")"; }
    return "t = " + d.t_s[k].toFixed(2) + " s | knot " + k + " / " + (d.n_knots - 1) + " | " + suf;
  }
  var last = -1;
  setInterval(function () {
    if (typeof viewer === "undefined" || !viewer.animator) { return; }
    var k = Math.min(d.n_knots - 1, Math.max(0, Math.floor(viewer.animator.time * d.fps + 1e-6)));
    if (k !== last) { el.textContent = text(k); last = k; }
  }, 40);
})();
</script>
"""


def overlay_html(traj: Trajectory, suf_frames: tuple[str, ...] | None = None) -> str:
    """The on-screen line (time, knot, SUF; top left) with its data and script."""
    import html as _html
    import json

    data = overlay_data(traj, suf_frames)
    payload = json.dumps(data, allow_nan=False).replace("</", "<\\/")
    return ('<div id="roloma-overlay" style="position:fixed;left:8px;top:8px;font:bold 16px monospace;'
            'background:rgba(255,255,255,0.85);padding:4px 8px;border-radius:4px;pointer-events:none">'
            f"{_html.escape(overlay_text(data, 0))}</div>\n"
            f'<script type="application/json" id="roloma-overlay-data">{payload}</script>' + _OVERLAY_SCRIPT)


def _legend(style: AnimationStyle, traj: Trajectory) -> str:
    swatch = '<span style="display:inline-block;width:10px;height:10px;background:#{:06x};margin-right:4px"></span>'
    rows = [
        f"{swatch.format(SUF_COLOURS['friction'])}SUF sphere, friction-limited",
        f"{swatch.format(SUF_COLOURS['torque'])}SUF sphere, torque-limited",
        f"radius {1000 * style.suf_scale_m_per_N:.1f} mm per N",
        f"{swatch.format(FORCE_COLOUR)}contact force, {1000 * style.force_scale_m_per_N:.1f} mm per N",
    ]
    if np.any(np.abs(traj.hand_force) > 1e-9):
        rows.append(f"{swatch.format(HAND_FORCE_COLOUR)}force on the hand, {1000 * style.force_scale_m_per_N:.1f} mm per N")
    return ('<div id="roloma-legend" style="position:fixed;left:8px;bottom:8px;font:12px sans-serif;'
            'background:rgba(255,255,255,0.8);padding:4px 6px;border-radius:4px;pointer-events:none">'
            + "<br>".join(rows) + "</div>")


def write_animation(robot: Robot, traj: Trajectory, path: str | os.PathLike, style: AnimationStyle | None = None) -> Path:
    """Write :func:`animation_html` to ``path`` atomically (:func:`.files.write_shared`);
    returns the path."""
    from .files import write_text_shared

    return write_text_shared(path, animation_html(robot, traj, style))


def live_view(robot: Robot, traj: Trajectory, style: AnimationStyle | None = None, open_browser: bool = True,
              seconds: float | None = None, wait: Any = None) -> str:
    """Serve the animation from a meshcat server until ``seconds`` pass, or (``seconds=None``)
    until ``wait()`` returns (default: Enter or Ctrl-C on the terminal); the server
    subprocess is always terminated. Returns the viewer URL it served."""
    import time

    from .scene import live_server

    with live_server() as vis:
        build_scene(vis, robot, traj, style)
        url = vis.url()
        if open_browser:
            vis.open()
        print(f"roloma: live viewer at {url}", flush=True)
        try:
            if seconds is not None:
                time.sleep(max(float(seconds), 0.0))
            else:
                (wait or (lambda: input("press Enter to stop the viewer ")))()
        except (KeyboardInterrupt, EOFError):
            pass
    return url

