"""Errors of the simulation subpackage; all derive from :class:`roloma.errors.RolomaError`."""

from __future__ import annotations

from types import ModuleType

from ..errors import MissingExtra, RolomaError


class SimError(RolomaError):
    """Invalid input to the simulator (model, trajectory, options); the message names the field."""


def import_mujoco() -> ModuleType:
    """The ``mujoco`` module, imported on first use; :class:`MissingExtra` names the ``sim``
    extra if it is not installed."""
    try:
        import mujoco
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise MissingExtra("mujoco", "sim") from exc
    return mujoco
