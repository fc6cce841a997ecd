"""Modified Rodrigues parameters (MRP) for the base orientation.

Convention (used everywhere in roloma): ``psi = e * tan(theta / 4)`` for a rotation of
angle ``theta`` about the unit axis ``e``; ``R(psi)`` maps base-frame vectors to the world
frame. Quaternions follow Pinocchio's storage order ``(x, y, z, w)``.

Every function here accepts NumPy arrays; :func:`mrp_to_matrix` and
:func:`mrp_rate_matrix` also accept CasADi ``SX``/``MX`` column vectors so the same
formula serves the numeric checks and the symbolic NLP.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

_SYMBOLIC = (ca.SX, ca.MX)


def skew(w):  # noqa: ANN001, ANN201 - numeric or symbolic
    """The cross-product matrix ``[w]x`` such that ``[w]x @ u == w x u``."""
    if isinstance(w, _SYMBOLIC):
        return ca.skew(w)
    w = np.asarray(w, dtype=float).reshape(3)
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def mrp_to_matrix(psi):  # noqa: ANN001, ANN201
    """Rotation matrix ``R(psi) = I + (8 S^2 + 4 (1 - |psi|^2) S) / (1 + |psi|^2)^2``, ``S = [psi]x``."""
    if isinstance(psi, _SYMBOLIC):
        s = ca.skew(psi)
        n2 = ca.dot(psi, psi)
        eye = ca.SX.eye(3) if isinstance(psi, ca.SX) else ca.MX.eye(3)
        return eye + (8 * ca.mtimes(s, s) + 4 * (1 - n2) * s) / (1 + n2) ** 2
    psi = np.asarray(psi, dtype=float).reshape(3)
    s = skew(psi)
    n2 = float(psi @ psi)
    return np.eye(3) + (8.0 * s @ s + 4.0 * (1.0 - n2) * s) / (1.0 + n2) ** 2


def mrp_rate_matrix(psi):  # noqa: ANN001, ANN201
    """``E(psi)`` with ``psi_dot = E(psi) @ omega_body``:
    ``E = 1/4 ((1 - |psi|^2) I + 2 [psi]x + 2 psi psi^T)``."""
    if isinstance(psi, _SYMBOLIC):
        n2 = ca.dot(psi, psi)
        eye = ca.SX.eye(3) if isinstance(psi, ca.SX) else ca.MX.eye(3)
        return 0.25 * ((1 - n2) * eye + 2 * ca.skew(psi) + 2 * ca.mtimes(psi, psi.T))
    psi = np.asarray(psi, dtype=float).reshape(3)
    n2 = float(psi @ psi)
    return 0.25 * ((1.0 - n2) * np.eye(3) + 2.0 * skew(psi) + 2.0 * np.outer(psi, psi))


def quaternion_to_mrp(quat_xyzw: ArrayLike) -> NDArray[np.float64]:
    """MRP of a unit quaternion ``(x, y, z, w)``; the sign is chosen so that ``|psi| <= 1``."""
    q = np.asarray(quat_xyzw, dtype=float).reshape(4)
    norm = np.linalg.norm(q)
    if not np.isfinite(norm) or norm < 1e-12:
        raise ValueError(f"quaternion {q} is not finite or has zero norm")
    q = q / norm
    if q[3] < 0.0:
        q = -q
    return q[:3] / (1.0 + q[3])


def mrp_to_quaternion(psi: ArrayLike) -> NDArray[np.float64]:
    """Unit quaternion ``(x, y, z, w)`` of an MRP."""
    psi = np.asarray(psi, dtype=float).reshape(3)
    n2 = float(psi @ psi)
    return np.concatenate([2.0 * psi / (1.0 + n2), [(1.0 - n2) / (1.0 + n2)]])


def matrix_to_mrp(rotation: ArrayLike) -> NDArray[np.float64]:
    """MRP of a rotation matrix (through the quaternion; ``|psi| <= 1``)."""
    import pinocchio as pin

    quat = pin.Quaternion(np.asarray(rotation, dtype=float).reshape(3, 3))
    return quaternion_to_mrp(quat.coeffs())


def rotation_about(axis: ArrayLike, angle_rad: float) -> NDArray[np.float64]:
    """Rotation matrix of ``angle_rad`` about the unit vector ``axis`` (Rodrigues' formula)."""
    a = np.asarray(axis, dtype=float).reshape(3)
    a = a / np.linalg.norm(a)
    s = skew(a)
    return np.eye(3) + np.sin(angle_rad) * s + (1.0 - np.cos(angle_rad)) * s @ s
