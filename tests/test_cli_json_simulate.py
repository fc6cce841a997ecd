"""``roloma simulate --json``: one JSON object on stdout with each file's playback (and push)
results, the same numbers as the ``<stem>_sim.json`` file the command writes, and the
playback's numbers those of :func:`roloma.sim.playback.play_trajectory` called directly."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

pytest.importorskip("mujoco")

from roloma.__main__ import main  # noqa: E402
from roloma.sim.testing import standing_knot_with_suf  # noqa: E402
from roloma.trajectory import save_trajectory  # noqa: E402


@pytest.fixture(scope="module")
def standing(robot, tmp_path_factory) -> Path:
    traj, _ = standing_knot_with_suf(robot)
    return save_trajectory(traj, tmp_path_factory.mktemp("sim") / "standing.h5")


def test_simulate_json_schema_and_numbers(robot, standing: Path, tmp_path: Path, capsys) -> None:
    from roloma.sim.controller import DEFAULT_GAINS, PdGains
    from roloma.sim.playback import PlaybackSettings, play_trajectory
    from roloma.trajectory import load_trajectory

    assert main(["simulate", str(standing), "--json", "--quiet", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr()
    summary = json.loads(out.out)  # stdout is only the JSON
    assert set(summary) == {"trajectories", "failed_playbacks", "files"}
    assert summary["failed_playbacks"] == []
    (entry,) = summary["trajectories"]
    assert entry["trajectory"] == "standing.h5" and entry["playback_passed"] is True
    assert entry["controller"] == "pd" and entry["feedback"] == "drive" and entry["realism"] == "nominal"
    playback = entry["playback"]
    for key in ("hand_error_m", "base_position_error_m", "joint_error_rad"):
        assert set(playback[key]) >= {"max", "rms"}
    # the file the command wrote holds the same payload
    sim_file = Path(summary["files"]["standing_sim"])
    assert sim_file == tmp_path / "standing_sim.json"
    on_disk = json.loads(sim_file.read_text(), parse_constant=lambda c: None)  # NaN: null in strict JSON
    assert on_disk == {k: v for k, v in entry.items() if k != "playback_passed"}
    # and the playback's numbers are those of the library call with the command's gains
    traj = load_trajectory(standing)
    d = DEFAULT_GAINS["drive"]
    gains = PdGains.for_robot(robot, d["leg"], d["arm"], q=traj.q[0], feedback="drive")
    report = play_trajectory(robot, traj, PlaybackSettings(gains=gains, feedback="drive")).to_dict()
    assert playback["hand_error_m"]["max"] == pytest.approx(report["hand_error_m"]["max"], rel=1e-9, abs=1e-12)
    assert playback["max_slip_m"] == pytest.approx(report["max_slip_m"], rel=1e-9, abs=1e-12)


def test_simulate_text_without_json(standing: Path, tmp_path: Path, capsys) -> None:
    assert main(["simulate", str(standing), "--quiet", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("standing.h5: playback:") and f"wrote {tmp_path / 'standing_sim.json'}" in out
    with pytest.raises(json.JSONDecodeError):
        json.loads(out)
