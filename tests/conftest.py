"""Shared fixtures: the registry robots, loaded once per test session."""

from __future__ import annotations

import pytest

from roloma.__main__ import limit_library_threads

limit_library_threads()  # as the CLI does, before NumPy/CasADi load (import roloma changes nothing)

from roloma.robot import Robot, load_robot  # noqa: E402 - after the thread limits

ROBOT_NAMES = ("anymal_kinova", "b1_z1")


@pytest.fixture(scope="session")
def robots() -> dict[str, Robot]:
    """Every registry robot by name (loading takes a few tens of milliseconds each)."""
    return {name: load_robot(name) for name in ROBOT_NAMES}


@pytest.fixture(scope="session")
def robot(robots: dict[str, Robot]) -> Robot:
    """The default robot (ANYmal B + Kinova)."""
    return robots["anymal_kinova"]


@pytest.fixture(scope="session")
def sym(robot: Robot):  # noqa: ANN201 - SymbolicDynamics
    """The default robot's symbolic dynamics, built once per session."""
    from roloma.symbolic import SymbolicDynamics

    return SymbolicDynamics(robot)
