"""The one list of the SUF's cones: which rows, their names, their scale.

At a knot, the SUF's robust limits are second-order cones ``|| u ||_2 <= t``:

==============================  ======================================  ==================
name                            ``t`` (margin) and ``u``                  scale
==============================  ======================================  ==================
``friction/<foot>/<row>``       ``t = -a^T lambda_i``, ``u = a^T Kb_i``  robot weight [N]
                                for each pyramid row ``a`` of a stance
                                foot (``+t -t +b -b -n``,
                                :mod:`roloma.suf.friction`)
``torque/<joint>/upper``        ``t = tau_max_j - tau_j``,               ``tau_max_j`` [N m]
``torque/<joint>/lower``        ``t = tau_max_j + tau_j``,
                                ``u = e_j^T Kb_tau`` (both)
==============================  ======================================  ==================

:func:`suf_cones` lists them for a stance pattern (stance feet foot by foot, then the joints,
upper before lower); the two renderings read this list:

* the CasADi block (:func:`roloma.suf.block.suf_constraints`, used by NLP Problems 2 and 3)
  writes every cone, grouped as ``suf/friction/<foot>`` (the foot's five) and ``suf/torque``
  (two per joint), each row scaled by :meth:`SufCone.scale` in Problem 3;
* the conic program (:class:`roloma.suf.socp.SufSocp`) leaves out the cones marked
  :attr:`SufCone.implied` (``-n``: implied by the ``+t``/``-t`` pair, exactly the same set) and
  merges the two torque cones of a joint, which share ``u``, into one cone with the smaller
  margin, reported under the name of that side's cone.

The names are the user-facing ones (the SOCP's "limiting constraint", trajectory files, the
README). ``friction/<foot>/<row>`` is the robust form of row ``<row>`` of Problem 1's group
``friction/<foot>`` (``a^T lambda <= 0``), hence the shared prefix; the NLP groups carry the
``suf/`` prefix, so no NLP group name equals a cone name.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .friction import FRICTION_ROW_NAMES

#: Kinds of cone, the first part of their names.
FRICTION, TORQUE = "friction", "torque"

#: The two torque limits of a joint, in cone order.
TORQUE_SIDES: tuple[str, ...] = ("upper", "lower")

#: Pyramid rows whose cone is implied by others: ``-n``, since the robust ``+t`` and ``-t``
#: cones sum to ``-2 mu/sqrt(2) a_n`` and the norms obey the triangle inequality.
IMPLIED_ROWS: tuple[str, ...] = ("-n",)


@dataclass(frozen=True)
class SufCone:
    """One cone ``|| u ||_2 <= t`` of the SUF.

    Attributes:
        kind: :data:`FRICTION` or :data:`TORQUE`.
        owner: The foot or joint name.
        row: The pyramid row name (``+t``, ...) or the torque side (``upper``, ``lower``).
        index: Index of the foot (in the feet order) or of the joint.
        row_index: Index of the pyramid row (:data:`FRICTION_ROW_NAMES`) or of the side
            (:data:`TORQUE_SIDES`).
        implied: Implied by other cones of the list (the conic program leaves it out).
    """

    kind: str
    owner: str
    row: str
    index: int
    row_index: int
    implied: bool = False

    @property
    def name(self) -> str:
        """The user-facing name, ``friction/<foot>/<row>`` or ``torque/<joint>/<side>``."""
        return f"{self.kind}/{self.owner}/{self.row}"

    @property
    def group(self) -> str:
        """The NLP constraint group of the cone, ``suf/friction/<foot>`` or ``suf/torque``."""
        return f"suf/{FRICTION}/{self.owner}" if self.kind == FRICTION else f"suf/{TORQUE}"

    @property
    def unit(self) -> str:
        """Unit of ``t`` and ``u``: ``N`` (friction) or ``N m`` (torque)."""
        return "N" if self.kind == FRICTION else "N m"

    def scale(self, weight_N: float, tau_max: NDArray[np.float64]) -> float:
        """Scale of the cone's rows [N or N m]: the robot weight ``m g`` for friction, the
        joint's torque limit for torque."""
        return float(weight_N) if self.kind == FRICTION else float(tau_max[self.index])


def friction_cones(feet: Sequence[str], stance: Sequence[bool]) -> tuple[SufCone, ...]:
    """The friction cones of the stance feet, foot by foot, rows in pyramid order."""
    return tuple(
        SufCone(FRICTION, foot, row, i, r, row in IMPLIED_ROWS)
        for i, foot in enumerate(feet) if stance[i]
        for r, row in enumerate(FRICTION_ROW_NAMES)
    )


def torque_cones(joints: Sequence[str]) -> tuple[SufCone, ...]:
    """The torque cones, joint by joint, upper then lower."""
    return tuple(SufCone(TORQUE, joint, side, j, s) for j, joint in enumerate(joints)
                 for s, side in enumerate(TORQUE_SIDES))


def suf_cones(feet: Sequence[str], joints: Sequence[str], stance: Sequence[bool]) -> tuple[SufCone, ...]:
    """Every cone of a knot with the given stance: :func:`friction_cones` then
    :func:`torque_cones` (the order of the NLP block's rows)."""
    return friction_cones(feet, stance) + torque_cones(joints)


def cone_groups(cones: Sequence[SufCone]) -> list[tuple[str, tuple[SufCone, ...]]]:
    """``(group, cones)`` in the order of first appearance (:attr:`SufCone.group`)."""
    groups: dict[str, list[SufCone]] = {}
    for cone in cones:
        groups.setdefault(cone.group, []).append(cone)
    return [(name, tuple(members)) for name, members in groups.items()]


def torque_cone_name(joint: str, side: int) -> str:
    """Name of the torque cone of ``joint`` on ``side`` (0 upper, 1 lower)."""
    return SufCone(TORQUE, joint, TORQUE_SIDES[side], 0, side).name


def friction_cone_name(foot: str, row: int) -> str:
    """Name of the friction cone of ``foot`` on pyramid row ``row``."""
    return SufCone(FRICTION, foot, FRICTION_ROW_NAMES[row], 0, row).name


#: What each limiting-constraint name means (``roloma analyze`` tables, ``suf/<frame>/limiting``
#: in trajectory files): pattern -> meaning. ``t`` and ``b`` are the ground tangents of
#: :func:`roloma.suf.friction.tangent_basis` (world x and y on flat ground), ``n`` the normal.
LIMITING_GLOSSARY: tuple[tuple[str, str], ...] = (
    ("friction/<foot>/+t", "the foot's ground force along +t reaches mu/sqrt(2) times its normal "
                           "force (the edge of the friction pyramid): the foot would slip"),
    ("friction/<foot>/-t", "the same along -t"),
    ("friction/<foot>/+b", "the same along +b (b = n x t)"),
    ("friction/<foot>/-b", "the same along -b"),
    ("friction/<foot>/-n", "the foot's normal force reaches zero: the foot would lift off (implied "
                           "by +t and -t, so never reported as limiting)"),
    ("torque/<joint>/upper", "the joint's torque reaches its upper limit +tau_max"),
    ("torque/<joint>/lower", "the joint's torque reaches its lower limit -tau_max"),
)


def glossary_text(indent: str = "  ", line_width: int = 92) -> str:
    """:data:`LIMITING_GLOSSARY` as aligned plain-text lines, wrapped at ``line_width``."""
    import textwrap

    width = max(len(name) for name, _ in LIMITING_GLOSSARY)
    hang = " " * (len(indent) + width + 2)
    return "\n".join(
        textwrap.fill(meaning, line_width, initial_indent=f"{indent}{name:<{width}}  ", subsequent_indent=hang)
        for name, meaning in LIMITING_GLOSSARY
    )
