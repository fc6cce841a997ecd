"""Errors of the visualization package; all derive from :class:`roloma.errors.RolomaError`."""

from __future__ import annotations

from ..errors import MissingExtra, RolomaError


class VizError(RolomaError):
    """Invalid input to a plot, animation or report (names, shapes, files); the message says which."""


def require_matplotlib():  # noqa: ANN201 - the Figure class
    """``matplotlib.figure.Figure`` (figures made from it render with Agg and never touch
    pyplot's global backend), or :class:`MissingExtra` naming the ``viz`` extra."""
    try:
        from matplotlib.figure import Figure
    except ImportError:
        raise MissingExtra("matplotlib", "viz") from None
    return Figure


def require_meshcat():  # noqa: ANN201 - the meshcat module
    """The ``meshcat`` module, or :class:`MissingExtra` naming the ``viz`` extra."""
    try:
        import meshcat
        import meshcat.geometry  # noqa: F401
        import meshcat.animation  # noqa: F401
    except ImportError:
        raise MissingExtra("meshcat", "viz") from None
    return meshcat
