"""Registry of the robots roloma knows by name, with their files located in installed packages.

The URDFs come from the ``example-robot-data`` wheel, whose Python loader is not shipped in
the wheel: the files are found through the installed distribution's file list.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

from .errors import RobotNotFound, RolomaError


@dataclass(frozen=True)
class RobotDescription:
    """Where a robot's files are and which of its frames play which role.

    Attributes:
        name: Registry name.
        urdf: Path of the URDF relative to example-robot-data's ``robots`` folder.
        srdf: Path of the SRDF (for the nominal state) relative to the same folder, or None.
        feet: Frame names of the point feet, in a fixed order (left front, left hind,
            right front, right hind for quadrupeds).
        hand: Frame name of the hand (the end effector that manipulates).
        nominal_state: Name of the SRDF ``group_state`` used as the nominal standing pose.
        summary: One line for listings.
    """

    name: str
    urdf: str
    srdf: str | None
    feet: tuple[str, ...]
    hand: str
    nominal_state: str
    summary: str


ROBOTS: dict[str, RobotDescription] = {
    "anymal_kinova": RobotDescription(
        name="anymal_kinova",
        urdf="anymal_b_simple_description/robots/anymal-kinova.urdf",
        srdf="anymal_b_simple_description/srdf/anymal-kinova.srdf",
        feet=("LF_FOOT", "LH_FOOT", "RF_FOOT", "RH_FOOT"),
        hand="j2s6s200_end_effector",
        nominal_state="standing_with_arm_up",
        summary="ANYmal B with a Kinova JACO2 (j2s6s200) arm: the robot of the RoLoMa paper",
    ),
    "b1_z1": RobotDescription(
        name="b1_z1",
        urdf="b1_description/urdf/b1-z1.urdf",
        srdf="b1_description/srdf/b1-z1.srdf",
        feet=("FL_foot", "RL_foot", "FR_foot", "RR_foot"),
        hand="gripperStator",
        nominal_state="standing_with_arm_up",
        summary="Unitree B1 with a Unitree Z1 arm",
    ),
}

DEFAULT_ROBOT = "anymal_kinova"


def example_robot_data_dir() -> Path:
    """The ``robots`` folder of the installed ``example-robot-data`` distribution."""
    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError as exc:
        raise RolomaError(
            "the package 'example-robot-data' is not installed; `pip install example-robot-data`"
        ) from exc
    for entry in dist.files or ():
        parts = Path(str(entry)).parts
        if "robots" in parts and parts[-1].endswith(".urdf"):
            idx = parts.index("robots")
            return Path(str(dist.locate_file(Path(*parts[: idx + 1]))))
    raise RolomaError("the installed 'example-robot-data' has no robots folder")


def describe(name: str) -> RobotDescription:
    """The registry entry of ``name``; an unknown name lists the known ones."""
    try:
        return ROBOTS[name]
    except KeyError:
        raise RobotNotFound(
            f"unknown robot {name!r}; known robots are: {', '.join(sorted(ROBOTS))}"
        ) from None
