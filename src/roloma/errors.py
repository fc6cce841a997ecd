"""The package's exceptions: every error roloma raises derives from :class:`RolomaError`."""

from __future__ import annotations

from collections.abc import Iterable


class RolomaError(Exception):
    """Root of all roloma errors."""


def _listing(valid: Iterable[str], limit: int = 60) -> str:
    names = sorted(set(valid))
    shown = ", ".join(names[:limit])
    more = f", ... ({len(names) - limit} more)" if len(names) > limit else ""
    return shown + more


class FrameNotFound(RolomaError):
    """A frame name that the robot model does not have."""

    def __init__(self, name: str, valid: Iterable[str], what: str = "frame") -> None:
        self.name = name
        self.valid = sorted(set(valid))
        super().__init__(f"unknown {what} {name!r}; valid {what}s are: {_listing(self.valid)}")


class JointNotFound(RolomaError):
    """A joint name that the robot model does not have."""

    def __init__(self, name: str, valid: Iterable[str]) -> None:
        self.name = name
        self.valid = sorted(set(valid))
        super().__init__(f"unknown joint {name!r}; valid joints are: {_listing(self.valid)}")


class UnsupportedJoint(RolomaError):
    """A joint type the symbolic dynamics cannot represent."""


class RobotNotFound(RolomaError):
    """A robot name that is not in the registry."""


class TaskError(RolomaError):
    """A task specification is invalid; the message names the field."""

    def __init__(self, field: str, problem: str) -> None:
        self.field = field
        self.problem = problem
        super().__init__(f"task field {field!r}: {problem}")


class TrajectoryFileError(RolomaError):
    """A trajectory file is missing data or has data of the wrong shape; the message names it."""


class MissingExtra(RolomaError):
    """An optional dependency is not installed; the message names the extra."""

    def __init__(self, module: str, extra: str) -> None:
        super().__init__(
            f"the optional module {module!r} is not installed; install it with "
            f"`pip install 'roloma[{extra}]'`"
        )


class ProblemError(RolomaError):
    """An NLP was built or addressed inconsistently (a block added twice, an unknown variable
    component, indices out of order, an unknown objective)."""


class RobotFileError(RolomaError):
    """A robot file is invalid; the message names the file and the field."""

    def __init__(self, source: str, field: str, problem: str) -> None:
        self.source = source
        self.field = field
        self.problem = problem
        super().__init__(f"robot file {source}: {field!r} {problem}")
