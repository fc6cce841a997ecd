"""The CLI's shared vocabulary: ``--version``, ``--json`` (one JSON object on stdout whose
figures match the files written), ``--quiet``, ``roloma presets``, and a failed ``compare``
reported in words (no NaN rows, no NumPy warnings)."""

from __future__ import annotations

import inspect
import json
import warnings
from pathlib import Path

import h5py
import numpy as np
import pytest

from roloma import __version__
from roloma.__main__ import main
from roloma.suf.cones import LIMITING_GLOSSARY
from roloma.suf.testing import static_trajectory
from roloma.task import PRESETS, preset_task
from roloma.trajectory import save_trajectory

FAR_WHEEL = 'preset = "wheel"\nrate_hz = 5\n[params]\ncenter = [3.0, 0.0, 0.7]\nduration_s = 1.0\n'


def test_version(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out.strip() == f"roloma {__version__}"


def test_presets_list_every_parameter_with_its_default(capsys) -> None:
    assert main(["presets", "--json"]) == 0
    listed = json.loads(capsys.readouterr().out)["presets"]
    assert set(listed) == set(PRESETS)
    for name, entry in listed.items():
        signature = inspect.signature(PRESETS[name]).parameters
        assert [p["name"] for p in entry["parameters"]] == [n for n in signature]
        task = preset_task(name)  # the defaults the preset really uses
        params = {p["name"]: p for p in entry["parameters"]}
        assert params["rate_hz"]["default"] == task.rate_hz and params["rate_hz"]["unit"] == "Hz"
        if "duration_s" in params:
            assert params["duration_s"]["default"] == task.duration_s and params["duration_s"]["unit"] == "s"
    wheel = {p["name"]: p for p in listed["wheel"]["parameters"]}
    assert wheel["radius_m"]["unit"] == "m" and wheel["sweep_deg"]["unit"] == "deg"
    assert wheel["center"]["default"] == list(inspect.signature(PRESETS["wheel"]).parameters["center"].default)
    assert main(["presets", "wheel"]) == 0
    text = capsys.readouterr().out
    assert "radius_m" in text and "0.15" in text and "[m]" in text and "lever" not in text
    assert main(["presets", "wheeel"]) == 2
    assert "known presets" in capsys.readouterr().err


def test_plan_json_matches_the_file(tmp_path: Path, capsys) -> None:
    out = tmp_path / "wheel.h5"
    assert main(["plan", "wheel", "--rate", "5", "--json", "--quiet", "--out", str(out)]) == 0
    summary = json.loads(capsys.readouterr().out)  # stdout is only the JSON
    assert summary["success"] is True and summary["reason"] is None
    assert summary["files"]["trajectory"] == str(out)
    with h5py.File(out) as f:
        solver = json.loads(f.attrs["solver"])
        n_knots = f["t"].shape[0]
    assert summary["solver"]["iterations"] == solver["iterations"] > 0
    assert summary["solver"]["objective"] == pytest.approx(solver["objective"], rel=1e-12)
    assert summary["n_knots"] == n_knots == 21
    assert summary["certificate"]["passed"] is True
    assert summary["certificate"]["violations"]["dynamics/joints"] <= 1e-6


def test_analyze_json_and_quiet(robot, tmp_path: Path, capsys) -> None:
    path = save_trajectory(static_trajectory(robot, n_knots=4), tmp_path / "s.h5")
    assert main(["analyze", str(path), "--json"]) == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert "analyze: SUF at 3 knots" in captured.err  # progress on stderr under --json
    with h5py.File(path) as f:
        rho = f[f"suf/{robot.hand}/rho"][()]
        limiting = [s.decode() for s in f[f"suf/{robot.hand}/limiting"][()]]
    stats = summary["frames"][robot.hand]["rho"]
    assert stats["min_N"] == pytest.approx(rho.min()) and stats["max_N"] == pytest.approx(rho.max())
    assert stats["mean_N"] == pytest.approx(rho.mean())
    assert summary["frames"][robot.hand]["limiting_at_min"] == limiting[int(np.argmin(rho))]
    assert summary["n_intervals"] == 3 and summary["files"]["trajectory"] == str(path)
    assert main(["analyze", str(path), "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "analyze: SUF at" not in text and "min [N]" in text and f"to {path}" in text


def test_analyze_help_explains_the_limiting_constraints(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["analyze", "--help"])
    text = capsys.readouterr().out
    for name, _ in LIMITING_GLOSSARY:
        assert name in text


def test_failed_compare_says_why_without_nan_or_warnings(tmp_path: Path, capsys) -> None:
    task = tmp_path / "far.toml"
    task.write_text(FAR_WHEEL)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # e.g. NumPy's "Mean of empty slice"
        assert main(["compare", str(task), "--out", str(tmp_path), "--no-exact"]) == 1
    text = capsys.readouterr().out
    assert "no baseline plan: Unreachable_Hand_Target" in text
    assert "no proposed plan: Warm_Start_Failed" in text
    assert "nan" not in text.lower()
    assert "compare wheel: 1/3 planning the baseline" in text
    assert main(["compare", str(task), "--out", str(tmp_path), "--no-exact", "--json"]) == 1
    summary = json.loads(capsys.readouterr().out)
    assert summary["mean_increase_percent"] is None
    assert summary["plans"]["baseline"]["success"] is False
    assert "Unreachable_Hand_Target" in summary["plans"]["baseline"]["reason"]
    assert summary["plans"]["proposed"]["suf"]["mean_N"] is None and summary["files"] == {}
    assert not list(tmp_path.glob("*.h5"))
