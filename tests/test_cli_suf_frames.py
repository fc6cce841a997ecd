"""``--suf-frame NAME[=WEIGHT]`` of ``roloma plan`` / ``roloma compare``: parsing into
PlanOptions, errors, and the frames and weights reaching Problem 3 (a tiny solve whose stored
optimizer SUF is re-computed by the per-knot SOCPs)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from roloma.__main__ import EXIT_BAD_INPUT, build_parser, main
from roloma.commands._problem3_options import plan_options
from roloma.planning import PlanOptions
from roloma.planning.options import PlanOptionsError

HAND, WRIST = "j2s6s200_end_effector", "j2s6s200_link_6"  # ANYmal + Kinova frames
#: Largest relative difference between the optimizer's SUF and the SOCPs' (the certificate's
#: tolerance is looser; a converged plan meets this).
SUF_RTOL = 1e-4


def _options(command: str, *flags: str) -> PlanOptions:
    args = build_parser().parse_args([command, "wheel", *flags])
    return plan_options(args, 3, progress=False)


@pytest.mark.parametrize("command", ["plan", "compare"])
def test_frames_and_weights_become_plan_options(command: str) -> None:
    assert _options(command).suf_frame is None and _options(command).suf_frames == ()
    assert _options(command, "--suf-frame", HAND).suf_frame == HAND  # one frame alone: suf_frame
    one = _options(command, "--suf-frame", f"{HAND}=2.5")  # a weight other than 1 is kept
    assert one.suf_frame is None and one.suf_frames == ((HAND, 2.5),)
    two = _options(command, "--suf-frame", f"{HAND}=2", "--suf-frame", WRIST, "--suf-objective", "min")
    assert two.suf_frames == ((HAND, 2.0), (WRIST, 1.0)) and two.suf_objective == "min"


def test_bad_weights_and_repeated_frames_are_refused(capsys) -> None:
    for text in (f"{HAND}=heavy", "=2"):
        with pytest.raises(SystemExit):
            _options("plan", "--suf-frame", text)
        assert "--suf-frame" in capsys.readouterr().err
    for flags, words in (([f"{HAND}=0"], "> 0"), ([f"{HAND}=-1", WRIST], "> 0"), ([f"{HAND}=inf"], "finite"),
                         ([HAND, f"{HAND}=2"], "twice")):
        with pytest.raises(PlanOptionsError, match=words):
            _options("plan", *[a for f in flags for a in ("--suf-frame", f)])


@pytest.mark.parametrize("command", ["plan", "compare"])
def test_unknown_frame_lists_the_valid_ones_before_any_solve(command: str, tmp_path: Path, capsys,
                                                             monkeypatch) -> None:
    import roloma.planning.pipeline as pipeline

    def no_build(*_args, **_kwargs):  # noqa: ANN002, ANN003, ANN202
        raise AssertionError("a problem was built for an unknown frame")

    monkeypatch.setattr(pipeline, "build_problem1", no_build)
    monkeypatch.setattr(pipeline, "build_problem3", no_build)
    out = ["--out", str(tmp_path / ("x.h5" if command == "plan" else "d"))]
    code = main([command, "wheel", "--suf-frame", HAND, "--suf-frame", "no_such_frame", *out])
    err = capsys.readouterr().err
    assert code == EXIT_BAD_INPUT
    assert "unknown frame 'no_such_frame'" in err and "valid frames are" in err and HAND in err


def test_frames_and_weights_reach_problem3(tmp_path: Path, monkeypatch) -> None:
    """A quarter wheel turn at 5 Hz (about 10 s): the built Problem 3 has the flag's frames and
    weights, and the file stores each frame's optimizer SUF, equal to the SOCPs re-computed here."""
    import roloma.planning.pipeline as pipeline
    from roloma.robot import load_robot
    from roloma.suf import analyze_trajectory
    from roloma.trajectory import load_trajectory

    built = []
    original = pipeline.build_problem3

    def recording(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        built.append(original(*args, **kwargs))
        return built[-1]

    monkeypatch.setattr(pipeline, "build_problem3", recording)
    task = tmp_path / "wheel.toml"
    task.write_text('preset = "wheel"\nrate_hz = 5\n[params]\nduration_s = 1.0\nsweep_deg = 90.0\n')
    out = tmp_path / "p3.h5"
    assert main(["plan", str(task), "--problem", "3", "--suf-frame", f"{HAND}=2", "--suf-frame", WRIST,
                 "--quiet", "--out", str(out)]) == 0
    assert [p.suf_frames for p in built] == [((HAND, 2.0), (WRIST, 1.0))]
    traj = load_trajectory(out)
    check = analyze_trajectory(load_robot(traj.robot), traj, frames=[HAND, WRIST])
    for frame in (HAND, WRIST):
        rho_nlp = traj.extras[f"suf/{frame}/rho_optimizer"]
        rho_socp = check.frames[frame].rho
        assert np.all(rho_socp > 0)
        assert np.max(np.abs(rho_nlp - rho_socp) / rho_socp) < SUF_RTOL


def test_compare_reports_every_suf_frame(tmp_path: Path) -> None:
    """``compare`` with two SUF frames (the quarter wheel turn at 5 Hz): the table and the
    summary give each frame's SUF of both plans, equal to the SOCPs re-computed here, to
    Problem 3's own SUF at each frame, and below the exact worst case; one frame keeps the
    one-frame table."""
    from dataclasses import replace

    from roloma.planning import compare
    from roloma.robot import load_robot
    from roloma.suf import analyze_trajectory
    from roloma.task import load_task

    path = tmp_path / "wheel.toml"
    path.write_text('preset = "wheel"\nrate_hz = 5\n[params]\nduration_s = 1.0\nsweep_deg = 90.0\n')
    task = load_task(path)
    robot = load_robot(task.robot)
    result = compare(task, robot, PlanOptions(suf_frames=((HAND, 2.0), (WRIST, 1.0))), exact=True)
    assert result.baseline.success and result.proposed.success and result.frames == (HAND, WRIST)
    table, summary = result.format_table().splitlines(), result.as_summary()
    rows = {name: [line for line in table if line.strip().startswith(name)] for name in ("baseline", "proposed")}
    for frame in (HAND, WRIST):
        rho, exact = result.frame_suf(frame)
        for name, res in (("baseline", result.baseline), ("proposed", result.proposed)):
            check = analyze_trajectory(robot, res.trajectory, frames=[frame]).frames[frame].rho
            np.testing.assert_allclose(rho[name], check, rtol=1e-9)
            assert np.all(exact[name] >= rho[name] * (1 - 1e-6))  # linear gains are one response
            stats = f"{check.min():>7.1f} {check.mean():>7.1f} {check.max():>7.1f}"
            assert any(frame in line and stats in line for line in table), (frame, name, stats)
            assert summary["plans"][name]["exact_frames"][frame]["min_N"] == pytest.approx(exact[name].min())
        optimizer = result.proposed.trajectory.extras[f"suf/{frame}/rho_optimizer"]
        assert np.max(np.abs(optimizer - rho["proposed"]) / rho["proposed"]) < SUF_RTOL
        increase = 100.0 * (rho["proposed"].mean() / rho["baseline"].mean() - 1.0)
        assert summary["frames"][frame]["mean_increase_percent"] == pytest.approx(increase)
        assert f"mean SUF increase at {frame}: {increase:+.1f} %" in result.format_table()
    assert len(rows["baseline"]) == len(rows["proposed"]) == 1  # the second frame's rows are indented
    one = replace(result, frames=(HAND,)).format_table()
    assert one == replace(result, frames=()).format_table() and WRIST not in one
    assert one.splitlines()[1].split() == ["status", "iter", "solve", "[s]", "cert", "rho", "min/mean/max", "[N]",
                                           "exact", "min/mean", "[N]", "paper", "rho", "[N]"]
