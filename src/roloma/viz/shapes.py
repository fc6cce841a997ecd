"""Small geometry helpers for the 3D scene: meshes meshcat lacks (torus, cone) and poses.

meshcat follows Three.js: a ``Cylinder`` is centred on its origin with its axis along the
local y axis. An *arrow* here is a unit-length cylinder (and a cone head) whose pose maps
local y onto the arrow direction and whose y scale is the arrow length.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

#: Scale used to hide an object in an animation frame (Three.js cannot invert a zero scale).
HIDDEN_SCALE = 1e-6


def rotation_y_to(direction: NDArray[np.float64]) -> NDArray[np.float64]:
    """The smallest rotation (3, 3) taking the unit y axis onto unit vector ``direction``."""
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    y = np.array([0.0, 1.0, 0.0])
    c = float(y @ d)
    if c < -1.0 + 1e-12:
        return np.diag([1.0, -1.0, -1.0])  # half turn about x
    v = np.cross(y, d)
    vx = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


def pose(rotation: NDArray[np.float64], translation: NDArray[np.float64]) -> NDArray[np.float64]:
    """Homogeneous (4, 4) transform."""
    out = np.eye(4)
    out[:3, :3] = rotation
    out[:3, 3] = translation
    return out


def arrow_poses(origin: NDArray[np.float64], vector: NDArray[np.float64], head_m: float
                ) -> tuple[NDArray[np.float64], float, NDArray[np.float64]]:
    """Poses of an arrow from ``origin`` along ``vector`` (both [m]): the shaft's pose (at its
    middle) and length [m], and the head's pose (its base at the tip of the shaft)."""
    length = float(np.linalg.norm(vector))
    direction = vector / length if length > 0 else np.array([0.0, 0.0, 1.0])
    rot = rotation_y_to(direction)
    shaft = max(length - head_m, 0.0)
    return (pose(rot, origin + 0.5 * shaft * direction), shaft,
            pose(rot, origin + (shaft + 0.5 * head_m) * direction))


def torus_mesh(radius_m: float, tube_m: float, segments: int = 64, sides: int = 12
               ) -> tuple[NDArray[np.float32], NDArray[np.uint32]]:
    """A torus about the local x axis (ring in the y-z plane): vertices [m] and faces."""
    u = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    w = np.linspace(0.0, 2 * np.pi, sides, endpoint=False)
    uu, ww = np.meshgrid(u, w, indexing="ij")
    r = radius_m + tube_m * np.cos(ww)
    verts = np.stack([tube_m * np.sin(ww), r * np.cos(uu), r * np.sin(uu)], axis=-1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(segments), np.arange(sides), indexing="ij")
    a = i * sides + j
    b = ((i + 1) % segments) * sides + j
    c = ((i + 1) % segments) * sides + (j + 1) % sides
    d = i * sides + (j + 1) % sides
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return verts.astype(np.float32), faces.astype(np.uint32)


def cone_mesh(radius_m: float, height_m: float, sides: int = 16) -> tuple[NDArray[np.float32], NDArray[np.uint32]]:
    """A closed cone along the local y axis, centred on its mid-height, apex at +y."""
    ang = np.linspace(0.0, 2 * np.pi, sides, endpoint=False)
    rim = np.stack([radius_m * np.cos(ang), np.full(sides, -0.5 * height_m), radius_m * np.sin(ang)], -1)
    verts = np.vstack([rim, [[0.0, 0.5 * height_m, 0.0]], [[0.0, -0.5 * height_m, 0.0]]])
    k = np.arange(sides)
    side = np.stack([k, np.full(sides, sides), (k + 1) % sides], -1)
    base = np.stack([(k + 1) % sides, np.full(sides, sides + 1), k], -1)
    return verts.astype(np.float32), np.vstack([side, base]).astype(np.uint32)


def rgb_int(rgb: tuple[float, float, float]) -> int:
    """``0xRRGGBB`` from components in [0, 1]."""
    r, g, b = (int(round(255 * min(max(float(c), 0.0), 1.0))) for c in rgb[:3])
    return (r << 16) + (g << 8) + b
