"""Shared fixtures: the registry robots, loaded once per test session."""

from __future__ import annotations

import pytest

from roloma.robot import Robot, load_robot

ROBOT_NAMES = ("anymal_kinova", "b1_z1")


@pytest.fixture(scope="session")
def robots() -> dict[str, Robot]:
    """Every registry robot by name (loading takes a few tens of milliseconds each)."""
    return {name: load_robot(name) for name in ROBOT_NAMES}
