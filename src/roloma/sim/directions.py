"""Push directions: a Fibonacci sphere of unit vectors and the paper's horizontal pulls."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .errors import SimError

#: Golden angle [rad] of the Fibonacci sphere.
_GOLDEN = np.pi * (3.0 - np.sqrt(5.0))


@dataclass(frozen=True)
class PushDirection:
    """A named unit direction of the hand force (world frame)."""

    name: str
    direction: tuple[float, float, float]

    @property
    def vector(self) -> NDArray[np.float64]:
        return np.asarray(self.direction, dtype=float)


def fibonacci_directions(n: int) -> list[PushDirection]:
    """``n`` unit vectors spread evenly over the sphere (``fib/00`` ... ), world frame."""
    if n < 1:
        raise SimError(f"the number of directions must be >= 1, got {n}")
    out = []
    for i in range(n):
        z = 1.0 - (2.0 * i + 1.0) / n
        r = np.sqrt(max(0.0, 1.0 - z * z))
        phi = i * _GOLDEN
        out.append(PushDirection(f"fib/{i:02d}", (float(r * np.cos(phi)), float(r * np.sin(phi)), float(z))))
    return out


def horizontal_pulls(base_rotation: NDArray[np.float64]) -> list[PushDirection]:
    """Horizontal pulls to the robot's left, back and right (base heading frame, world z up)."""
    x = np.asarray(base_rotation, dtype=float)[:, 0].copy()
    x[2] = 0.0
    if np.linalg.norm(x) < 1e-6:
        raise SimError("the base's x axis is vertical: no heading for the horizontal pulls")
    x /= np.linalg.norm(x)
    y = np.cross([0.0, 0.0, 1.0], x)
    return [PushDirection("pull/left", tuple(y)), PushDirection("pull/back", tuple(-x)),
            PushDirection("pull/right", tuple(-y))]
