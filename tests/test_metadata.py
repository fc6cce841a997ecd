"""Package metadata agree with each other: the version in pyproject.toml, roloma._version and
CITATION.cff; the license pyproject names is the LICENSE file's; the citation names the paper."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from roloma import __version__

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]


def test_version_license_and_citation_agree() -> None:
    yaml = pytest.importorskip("yaml")
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["version"] == __version__
    assert project["license"] == "BSD-3-Clause" and project["authors"] == [{"name": "the roloma developers"}]
    license_text = (ROOT / "LICENSE").read_text()
    assert license_text.startswith("BSD 3-Clause License") and "the roloma developers" in license_text
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert cff["cff-version"] == "1.2.0" and cff["version"] == __version__ and cff["license"] == project["license"]
    paper = cff["preferred-citation"]
    assert paper["title"] == "RoLoMa: Robust Loco-Manipulation for Quadruped Robots with Arms"
    assert paper["authors"][0] == {"family-names": "Ferrolho", "given-names": "Henrique"}
    assert (ROOT / "CHANGELOG.md").read_text().startswith("# Changelog")
