"""``roloma analyze``'s progress over the knots: the windowed analysis gives the numbers of
one :func:`roloma.suf.analyze_trajectory` call, and its lines appear only when the analysis
runs long, on stderr under ``--json``, never with ``--quiet``."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from roloma.__main__ import main
from roloma.commands import _knot_progress
from roloma.commands._knot_progress import analyze_with_progress, knot_window
from roloma.suf import analyze_trajectory
from roloma.suf.testing import static_trajectory
from roloma.trajectory import save_trajectory

N_KNOTS = 25  # 24 intervals: 3 windows of 8 knots
LINE = re.compile(r"analyze: (\d+) / (\d+) knots \((\d+) %\)")


@pytest.fixture(scope="module")
def moving(robot):
    """Standing with the arm's joints and the base drifting, so that every knot differs, and
    the last foot in swing for a few knots."""
    traj = static_trajectory(robot, n_knots=N_KNOTS, dt_s=0.04)
    arm = [6 + traj.joint_names.index(f"j2s6s200_joint_{i}") for i in (1, 2, 4)]
    traj.q[:, arm] += np.linspace(0.0, 0.3, N_KNOTS)[:, None]
    traj.q[:, 0] += np.linspace(0.0, 0.02, N_KNOTS)
    traj.contact_schedule[10:14, -1] = False
    traj.contact_forces[10:14, -1] = 0.0
    return traj


def test_windowed_analysis_equals_one_call(robot, moving):
    lines: list[str] = []
    windowed = analyze_with_progress(robot, moving, lines.append, leg_faults=True, threads=1)
    whole = analyze_trajectory(robot, moving, leg_faults=True, threads=1)
    a, b = windowed.to_extras(), whole.to_extras()
    assert sorted(a) == sorted(b)
    for key in b:
        if a[key].dtype.kind in "fc":
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)
        else:
            assert list(a[key]) == list(b[key]), key
    assert windowed.frames[robot.hand].rho.shape == (N_KNOTS - 1,)
    assert len(set(np.round(whole.frames[robot.hand].rho, 6))) > 10  # the knots do differ
    assert lines == []  # a short analysis prints no knot line
    # a window is the same knots' data
    w = knot_window(moving, 8, 16)
    w.validate()
    np.testing.assert_array_equal(w.q, moving.q[8:17])
    np.testing.assert_array_equal(w.tau, moving.tau[8:16])


def test_knot_lines_when_long_on_stderr_under_json_none_when_quiet(robot, moving, tmp_path: Path, capsys,
                                                                   monkeypatch) -> None:
    path = save_trajectory(moving, tmp_path / "moving.h5")
    monkeypatch.setattr(_knot_progress, "QUIET_FOR_S", 0.0)  # as if every window took long
    monkeypatch.setattr(_knot_progress, "EVERY_S", 0.0)
    assert main(["analyze", str(path), "--trust-file", "--threads", "1"]) == 0
    out = capsys.readouterr().out
    seen = [tuple(map(int, m.groups())) for m in LINE.finditer(out)]
    assert seen == [(8, 24, 33), (16, 24, 67), (24, 24, 100)]
    assert "about" in out.splitlines()[[i for i, s in enumerate(out.splitlines()) if "8 / 24" in s][0]]
    # --json: the lines on stderr, stdout only the JSON (the SUF of the whole trajectory)
    assert main(["analyze", str(path), "--trust-file", "--threads", "1", "--json"]) == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert len(LINE.findall(captured.err)) == 3
    rho = analyze_trajectory(robot, moving, threads=1).frames[robot.hand].rho
    assert summary["frames"][robot.hand]["rho"]["min_N"] == pytest.approx(float(np.nanmin(rho)), rel=1e-12)
    assert summary["n_intervals"] == N_KNOTS - 1
    # --quiet: no progress at all
    assert main(["analyze", str(path), "--trust-file", "--threads", "1", "--quiet"]) == 0
    captured = capsys.readouterr()
    assert not LINE.search(captured.out + captured.err) and "min [N]" in captured.out
