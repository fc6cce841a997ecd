"""The CLI's last line of defence and its checks before work (issue 17): a bad input is one line
on stderr naming the command and the input, exit 2, in seconds and before any solve; a bug is
one line and exit 3 (the traceback with ``--debug``); outputs are checked writable first; a
task's name cannot move its default output out of the output folder; a task too large is
refused with its estimate."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

import roloma.commands._writable as writable
from roloma.__main__ import EXIT_BAD_INPUT, EXIT_BUG, main
from roloma.errors import RolomaError

#: A bad input must be refused in this time [s] (the issue's bound; a solve takes far longer).
REFUSAL_S = 5.0


def _cli(*args: str, cwd: Path) -> tuple[int, str, float]:
    """(exit status, stderr, wall time [s]) of ``python -m roloma ARGS``."""
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "roloma", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=120, env=env)
    return proc.returncode, proc.stderr, time.perf_counter() - t0


def _one_error_line(err: str, command: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"roloma {command}: error: ") and "Traceback" not in err
    return lines[0]


@pytest.fixture
def unwritable(tmp_path: Path) -> Path:
    """A folder this process cannot write in (a read-only mount; root ignores permission bits)."""
    if os.geteuid() != 0:
        folder = tmp_path / "ro"
        folder.mkdir()
        folder.chmod(0o555)
        return folder
    return Path("/proc/roloma-cannot-write-here")


def test_plan_refuses_bad_outputs_before_solving(tmp_path: Path, unwritable: Path) -> None:
    (tmp_path / "afile").write_text("x")
    (tmp_path / "adir").mkdir()
    cases = {unwritable / "x.h5": str(unwritable), tmp_path / "afile" / "x.h5": "is a file, not a folder",
             tmp_path / "adir": "is a folder; give a file name"}
    for out, message in cases.items():
        status, err, wall = _cli("plan", "wheel", "--out", str(out), cwd=tmp_path)
        line = _one_error_line(err, "plan")
        assert status == EXIT_BAD_INPUT and message in line and "[input: wheel]" in line
        assert wall < REFUSAL_S, f"{out}: {wall:.1f} s"
    assert list((tmp_path / "adir").iterdir()) == []  # nothing left behind


def test_a_100_khz_task_is_refused_with_its_estimate(tmp_path: Path) -> None:
    status, err, wall = _cli("plan", "wheel", "--rate", "100000", cwd=tmp_path)
    line = _one_error_line(err, "plan")
    assert status == EXIT_BAD_INPUT and wall < REFUSAL_S
    assert "400001 knots" in line and "variables" in line and "GB of memory" in line and "--max-knots" in line


@pytest.mark.parametrize("text", [
    b"\x00\x01binary\xff",
    b'name = "t"\nground = 5\n',
    b'name = "t"\nfix_initial_configuration = "no"\n',
    b'preset = "wheel"\n[params]\norientation = "sideways"\n',
])
def test_bad_task_files_exit_2_with_one_line(tmp_path: Path, text: bytes) -> None:
    path = tmp_path / "bad.toml"
    path.write_bytes(text)
    status, err, wall = _cli("plan", str(path), cwd=tmp_path)
    assert status == EXIT_BAD_INPUT and "[input: " in _one_error_line(err, "plan") and wall < REFUSAL_S
    assert not (tmp_path / "out").exists()


def test_default_output_of_a_hostile_name_stays_in_out(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                       capsys: pytest.CaptureFixture) -> None:
    """``name = "../../../x"``: the default output is ``out/_.._.._x_p1.h5`` inside the folder."""
    task = tmp_path / "t.toml"
    task.write_text('preset = "wheel"\nname = "../../../x"\n')
    seen: list[Path] = []

    def record(path: Path, what: str = "output file") -> Path:
        seen.append(Path(path))
        raise RolomaError("stop before planning")

    monkeypatch.setattr(writable, "output_file", record)
    monkeypatch.chdir(tmp_path)
    assert main(["plan", str(task)]) == EXIT_BAD_INPUT
    assert seen == [Path("out") / "_.._.._x_p1.h5"]
    assert (tmp_path / seen[0]).resolve().parent == (tmp_path / "out").resolve()


@pytest.mark.parametrize("argv", [
    ["compare", "wheel", "--out", "{file}"],
    ["analyze", "missing.h5", "--out", "{file}/x.h5"],
    ["report", "missing.h5", "--out", "{file}"],
    ["demo", "--out", "{file}"],
])
def test_other_commands_check_outputs_first(tmp_path: Path, argv: list[str], capsys: pytest.CaptureFixture) -> None:
    file = tmp_path / "afile"
    file.write_text("x")
    assert main([a.format(file=file) for a in argv]) == EXIT_BAD_INPUT
    line = _one_error_line(capsys.readouterr().err, argv[0])
    assert "is a file" in line


def test_simulate_checks_its_output_folder_first(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    pytest.importorskip("mujoco")
    file = tmp_path / "afile"
    file.write_text("x")
    assert main(["simulate", "missing.h5", "--out", str(file)]) == EXIT_BAD_INPUT
    assert "is a file" in _one_error_line(capsys.readouterr().err, "simulate")


def test_solver_limits_are_bad_input(capsys: pytest.CaptureFixture) -> None:
    assert main(["plan", "wheel", "--max-iter", "-1"]) == EXIT_BAD_INPUT
    assert "max_iter" in _one_error_line(capsys.readouterr().err, "plan")
    assert main(["plan", "wheel", "--max-knots", "2"]) == EXIT_BAD_INPUT
    assert "max_knots" in _one_error_line(capsys.readouterr().err, "plan")


def test_a_bug_is_one_line_with_status_3_and_debug_shows_the_traceback(monkeypatch: pytest.MonkeyPatch,
                                                                        capsys: pytest.CaptureFixture) -> None:
    import roloma.commands.plan as plan_command

    def broken(args: object) -> int:
        return 1 // 0

    monkeypatch.setattr(plan_command, "run", broken)
    assert main(["plan", "wheel"]) == EXIT_BUG
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err
    assert lines[0].startswith("roloma plan: internal error (ZeroDivisionError): integer division or modulo by zero")
    assert "[input: wheel]" in lines[0] and "--debug" in lines[0]
    assert main(["plan", "wheel", "--debug"]) == EXIT_BUG
    err = capsys.readouterr().err
    assert "Traceback" in err and "ZeroDivisionError" in err and err.strip().splitlines()[-1].startswith("roloma plan:")
    assert main(["--debug", "plan", "wheel"]) == EXIT_BUG and "Traceback" in capsys.readouterr().err


def test_a_coarse_plan_says_so_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """``--rate 0.4``: the issue's "certified" 3-knot plan now comes with a one-line warning."""
    assert main(["plan", "wheel", "--rate", "0.4", "--out", str(tmp_path / "coarse.h5"), "--quiet"]) == 0
    warnings = [line for line in capsys.readouterr().err.splitlines() if "warning" in line]
    assert warnings == ["roloma plan: warning: task 'wheel' at 0.4 Hz has only 3 knots over 4 s; the dynamics and "
                        "the certificate hold at the knots only (use >= 5 Hz)"]
