"""The robot's visual meshes, as compact triangle meshes placed on the model's joints.

Pinocchio loads the URDF's visual geometry (``pin.buildGeomFromUrdf``, meshes read by coal /
assimp); each mesh becomes plain ``vertices`` (float32, [m], in the geometry's own frame,
URDF ``scale`` applied by the loader) and ``faces`` (uint32), optionally simplified by
vertex clustering on a grid of ``cell_m`` (ANYmal's COLLADA files hold 540,000 triangles,
about 46 MB as meshcat messages; at 4 mm cells the robot is a few MB and still reads well).
Loading takes a few seconds, so the result is kept in the roloma cache folder
(``$ROLOMA_CACHE`` or ``~/.cache/roloma``, subfolder ``meshes``), keyed by the URDF's
SHA-256, the sizes of its mesh files and the cell size, and written atomically.

Each geometry sits on a joint: its world placement is ``oMi[joint] @ placement``, which is
what ``pin.updateGeometryPlacements`` computes.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..robot import Robot
from .errors import VizError

#: Default grid cell [m] of the mesh simplification (0: keep every triangle).
DEFAULT_CELL_M = 0.004

#: Version of the cache file layout (part of the file name).
_CACHE_VERSION = 1


@dataclass(frozen=True)
class VisualMesh:
    """One visual geometry of the robot.

    Attributes:
        name: Pinocchio geometry name (unique in the model, e.g. ``LF_HIP_0``).
        joint: Index of the Pinocchio joint it moves with.
        placement: (4, 4) pose of the mesh frame in the joint frame.
        vertices: (n, 3) float32 vertex positions [m] in the mesh frame.
        faces: (m, 3) uint32 vertex indices.
        rgba: Colour (red, green, blue, opacity), each in [0, 1].
        mesh_path: The mesh file ("" for primitives such as boxes).
    """

    name: str
    joint: int
    placement: NDArray[np.float64]
    vertices: NDArray[np.float32]
    faces: NDArray[np.uint32]
    rgba: tuple[float, float, float, float]
    mesh_path: str = ""

    @property
    def n_triangles(self) -> int:
        return int(self.faces.shape[0])


def package_dirs(urdf_path: str | Path) -> list[Path]:
    """Folders in which the URDF's ``package://<name>/...`` URIs resolve.

    For each package name, the nearest ancestor of the URDF's folder that contains a folder
    of that name (e.g. ``.../share`` for ``package://example-robot-data/robots/...``).
    Raises :class:`VizError` naming a package that cannot be found.
    """
    urdf_path = Path(urdf_path)
    text = urdf_path.read_text()
    names = sorted(set(re.findall(r"package://([^/\"']+)/", text)))
    dirs: list[Path] = []
    for name in names:
        for parent in urdf_path.resolve().parents:
            if (parent / name).is_dir():
                if parent not in dirs:
                    dirs.append(parent)
                break
        else:
            raise VizError(
                f"{urdf_path.name}: no ancestor folder holds the mesh package {name!r} "
                f"(needed by package://{name}/... URIs)"
            )
    return dirs


def simplify_mesh(
    vertices: NDArray[np.floating], faces: NDArray[np.integer], cell_m: float
) -> tuple[NDArray[np.float32], NDArray[np.uint32]]:
    """Vertex clustering: merge the vertices of each ``cell_m`` grid cell into their mean,
    drop triangles that collapse and duplicates; ``cell_m <= 0`` returns the mesh as is."""
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if cell_m > 0 and len(v):
        keys = np.floor(v / cell_m).astype(np.int64)
        _, cluster = np.unique(keys, axis=0, return_inverse=True)
        cluster = cluster.reshape(-1)
        counts = np.bincount(cluster)
        merged = np.zeros((len(counts), 3))
        np.add.at(merged, cluster, v)
        v = merged / counts[:, None]
        f = cluster[f]
        f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])]
        _, first = np.unique(np.sort(f, axis=1), axis=0, return_index=True)
        f = f[np.sort(first)]
    used, f = np.unique(f, return_inverse=True)
    return v[used].astype(np.float32), f.reshape(-1, 3).astype(np.uint32)


def _box_mesh(half: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float) * half
    faces = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                      [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    return corners, faces


def _geometry_triangles(geom) -> tuple[NDArray[np.float64], NDArray[np.int64]] | None:  # noqa: ANN001
    """Vertices and faces of a coal geometry (BVH mesh or box), or None if unsupported."""
    if hasattr(geom, "tri_indices") and hasattr(geom, "num_tris"):
        faces = np.array([[t[0], t[1], t[2]] for t in map(geom.tri_indices, range(geom.num_tris))],
                         dtype=np.int64).reshape(-1, 3)
        return np.asarray(geom.vertices(), dtype=float), faces
    if type(geom).__name__ == "Box":
        return _box_mesh(np.asarray(geom.halfSide, dtype=float))
    return None


def _load_from_urdf(robot: Robot, cell_m: float) -> list[VisualMesh]:
    import warnings

    import pinocchio as pin

    dirs = [str(d) for d in package_dirs(robot.urdf_path)]
    model = robot.model
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        geom_model = pin.buildGeomFromUrdf(model, str(robot.urdf_path), pin.GeometryType.VISUAL,
                                           package_dirs=dirs)
    by_file: dict[tuple[str, tuple[float, ...]], tuple[NDArray, NDArray]] = {}
    meshes = []
    for obj in geom_model.geometryObjects:
        key = (obj.meshPath, tuple(np.round(np.asarray(obj.meshScale, float), 9)))
        if obj.meshPath and key in by_file:
            v, f = by_file[key]
        else:
            tri = _geometry_triangles(obj.geometry)
            if tri is None:
                continue
            v, f = simplify_mesh(*tri, cell_m)
            if obj.meshPath:
                by_file[key] = (v, f)
        rgba = tuple(float(c) for c in np.clip(np.asarray(obj.meshColor, float), 0.0, 1.0))
        meshes.append(VisualMesh(
            name=obj.name, joint=int(obj.parentJoint), placement=np.array(obj.placement.homogeneous),
            vertices=v, faces=f, rgba=rgba, mesh_path=Path(obj.meshPath).name if obj.meshPath else "",
        ))
    if not meshes:
        raise VizError(f"{robot.urdf_path.name}: the URDF has no visual geometry that can be drawn")
    return meshes


def _cache_file(robot: Robot, cell_m: float) -> Path:
    """Cache file name: keyed by the URDF's bytes, the sizes of the mesh files it names and
    the cell size (a new robot package with other meshes misses the cache)."""
    import hashlib

    from ..codegen import cache_dir_default

    h = hashlib.sha256(robot.urdf_path.read_bytes())
    dirs = package_dirs(robot.urdf_path)
    for uri in sorted(set(re.findall(r"package://([^\"']+)", robot.urdf_path.read_text()))):
        sizes = [(d / uri).stat().st_size for d in dirs if (d / uri).is_file()]
        h.update(f"{uri}:{sizes}".encode())
    tag = f"{h.hexdigest()[:24]}-{int(round(cell_m * 1e6))}um-v{_CACHE_VERSION}"
    return cache_dir_default() / "meshes" / f"{robot.name}-{tag}.npz"


def _save(path: Path, meshes: list[VisualMesh]) -> None:
    from ..trajectory import atomic_write

    arrays: dict[str, NDArray] = {
        "names": np.array([m.name for m in meshes]),
        "mesh_paths": np.array([m.mesh_path for m in meshes]),
        "joints": np.array([m.joint for m in meshes], dtype=np.int64),
        "placements": np.array([m.placement for m in meshes]),
        "rgba": np.array([m.rgba for m in meshes]),
    }
    for i, m in enumerate(meshes):
        arrays[f"v{i}"] = m.vertices
        arrays[f"f{i}"] = m.faces

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)

    atomic_write(path, write)


def _load(path: Path) -> list[VisualMesh]:
    with np.load(path, allow_pickle=False) as data:
        return [
            VisualMesh(name=str(name), joint=int(data["joints"][i]), placement=data["placements"][i],
                       vertices=data[f"v{i}"], faces=data[f"f{i}"],
                       rgba=tuple(float(c) for c in data["rgba"][i]), mesh_path=str(data["mesh_paths"][i]))
            for i, name in enumerate(data["names"])
        ]


#: Meshes loaded in this process, by (robot name, URDF path, cell size [m]).
_MEMORY: dict[tuple[str, str, float], tuple[VisualMesh, ...]] = {}


def _visual_meshes_uncached(robot: Robot, cell_m: float) -> tuple[VisualMesh, ...]:
    import warnings
    import zipfile

    path = _cache_file(robot, cell_m)
    if path.is_file():
        try:
            return tuple(_load(path))
        except (OSError, KeyError, ValueError, zipfile.BadZipFile) as exc:
            warnings.warn(f"rebuilding the damaged mesh cache file {path}: {exc}", stacklevel=3)
    meshes = _load_from_urdf(robot, cell_m)
    try:
        _save(path, meshes)
    except OSError as exc:  # a read-only cache folder only costs the reload next time
        warnings.warn(f"cannot write the mesh cache {path}: {exc}", stacklevel=3)
    return tuple(meshes)


def visual_meshes(robot: Robot, cell_m: float = DEFAULT_CELL_M) -> tuple[VisualMesh, ...]:
    """The robot's visual meshes (see the module docstring); cached on disk and in memory.

    Args:
        robot: The robot (its ``urdf_path`` is read).
        cell_m: Grid cell [m] of the simplification; 0 keeps the meshes as loaded.
    """
    if not np.isfinite(cell_m) or cell_m < 0:
        raise VizError(f"cell_m must be a non-negative length [m], got {cell_m}")
    key = (robot.name, str(robot.urdf_path), float(cell_m))
    if key not in _MEMORY:
        _MEMORY[key] = _visual_meshes_uncached(robot, float(cell_m))
    return _MEMORY[key]


def mesh_placements(robot: Robot, meshes: tuple[VisualMesh, ...], q: NDArray[np.float64]) -> NDArray[np.float64]:
    """World poses (len(meshes), 4, 4) of the meshes at roloma configuration ``q``."""
    import pinocchio as pin

    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, robot.layout.q_to_pinocchio(q))
    return np.array([data.oMi[m.joint].homogeneous @ m.placement for m in meshes])
