"""``roloma export`` re-checks its input like ``analyze`` and ``report``: a file whose data fail
the certificate re-computed with Pinocchio is refused (exit status 2, nothing written) unless
``--trust-file``; a planned file passes and its export holds the file's numbers."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from roloma.__main__ import main
from roloma.errors import RolomaError
from roloma.planning.recheck import recheck_trajectory
from roloma.suf.testing import static_trajectory
from roloma.trajectory import load_trajectory, save_trajectory

EXIT_BAD_INPUT = 2


@pytest.fixture(scope="module")
def files(robot, tmp_path_factory) -> dict[str, Path]:
    """A standing trajectory (its torques hold it: passes) and the same with a joint torque
    off by 5 N m (fails dynamics/joints)."""
    folder = tmp_path_factory.mktemp("recheck")
    good = static_trajectory(robot, n_knots=5)
    bad = static_trajectory(robot, n_knots=5)
    bad.tau[:, bad.joint_names.index("LF_KFE")] += 5.0
    return {"good": save_trajectory(good, folder / "good.h5"), "bad": save_trajectory(bad, folder / "bad.h5")}


def test_the_recheck_tells_the_files_apart(robot, files) -> None:
    good = recheck_trajectory(load_trajectory(files["good"]), robot)
    bad = recheck_trajectory(load_trajectory(files["bad"]), robot)
    assert good.passed and not bad.passed
    assert bad.certificate.violations["dynamics/joints"] == pytest.approx(5.0, rel=1e-6)


def test_export_refuses_a_file_that_fails_the_recheck(files, tmp_path: Path, capsys) -> None:
    out = tmp_path / "bad.json"
    assert main(["export", str(files["bad"]), "--format", "joint-trajectory", "--out", str(out)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "dynamics/joints 5" in err and "--trust-file" in err
    assert not out.exists()
    # trusted: exported, with the failure as a warning, and the torque as in the file
    assert main(["export", str(files["bad"]), "--format", "joint-trajectory", "--out", str(out),
                 "--trust-file"]) == 0
    captured = capsys.readouterr()
    assert "warning" in captured.err and "used anyway (--trust-file)" in captured.err
    doc = json.loads(out.read_text())
    with h5py.File(files["bad"]) as f:
        tau = f["tau"][()]
        names = [s.decode() for s in f["joint_names"][()]]
    j = doc["joint_names"].index("LF_KFE")
    assert doc["points"][0]["effort"][j] == pytest.approx(tau[0, names.index("LF_KFE")])


def test_export_of_a_file_that_passes(files, tmp_path: Path, capsys) -> None:
    out = tmp_path / "good.csv"
    assert main(["export", str(files["good"]), "--format", "csv", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "certificate re-computed" not in err  # only the note that a hand-made file says success = false
    rows = np.genfromtxt(out, delimiter=",", skip_header=1)
    with h5py.File(files["good"]) as f:
        t = f["t"][()]
    np.testing.assert_allclose(rows[:, 0], t)


def test_export_names_a_missing_file(tmp_path: Path) -> None:
    with pytest.raises(RolomaError):
        from roloma.planning.recheck import checked_trajectory

        checked_trajectory(tmp_path / "missing.h5")
    assert main(["export", str(tmp_path / "missing.h5"), "--format", "csv"]) == EXIT_BAD_INPUT
