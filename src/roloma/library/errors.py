"""Errors of the behaviour library; all derive from :class:`roloma.errors.RolomaError`."""

from __future__ import annotations

from ..errors import RolomaError


class LibraryError(RolomaError):
    """A behaviour library cannot be built, opened or queried; the message says why."""


class SpecError(LibraryError):
    """A batch spec is invalid; the message names the field."""

    def __init__(self, field: str, problem: str) -> None:
        self.field = field
        self.problem = problem
        super().__init__(f"batch spec field {field!r}: {problem}")


class SpecMismatch(LibraryError):
    """A library folder was made from another spec than the one given."""


class LibraryBusy(LibraryError):
    """Another process holds the library folder's write lock."""


class NoMatch(LibraryError):
    """A query found no certified behaviour that satisfies its filters."""


class QueryError(LibraryError, ValueError):
    """A query's arguments are invalid (non-finite pose, bad ``k`` or weight)."""


class IndexDamaged(LibraryError):
    """The library's SQLite index cannot be read; ``roloma library check DIR`` rebuilds it."""

    def __init__(self, directory: object, cause: Exception) -> None:
        self.directory = directory
        self.cause = cause
        super().__init__(f"the index of {directory} is damaged ({type(cause).__name__}: {cause}); "
                         f"run `roloma library check {directory}` to rebuild it from the trajectory files")
