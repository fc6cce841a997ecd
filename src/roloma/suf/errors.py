"""Errors of the SUF analysis; all derive from :class:`roloma.errors.RolomaError`."""

from __future__ import annotations

from ..errors import RolomaError


class SufError(RolomaError):
    """Invalid input to the SUF analysis (shapes, names, values); the message names the field."""


class TrajectoryRobotMismatch(SufError):
    """A trajectory's joint, foot or hand names do not match the robot model it is analysed with."""
