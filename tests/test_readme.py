"""The README's runnable and generated parts: the Pinocchio replay snippet of the file section
runs on a planned file and reproduces its torques (and the integration note holds), the
glossary table is the one in the code, and every command is in the command table."""

from __future__ import annotations

import contextlib
import io
import pkgutil
import re
from pathlib import Path

import numpy as np
import pinocchio as pin

from roloma import commands
from roloma.planning import plan
from roloma.suf.cones import LIMITING_GLOSSARY
from roloma.task import preset_task
from roloma.trajectory import save_trajectory

README = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
#: The replay must reproduce the file's dynamics to the certificate's tolerance [N, N m].
REPLAY_TOL = 1e-6


def test_replay_snippet_reproduces_the_file(robot, tmp_path: Path) -> None:
    snippet = re.search(r"<!-- replay snippet -->\n```python\n(.*?)```", README, re.S).group(1)
    assert len(snippet.strip().splitlines()) <= 15
    result = plan(preset_task("wheel", rate_hz=5.0), robot)
    assert result.success
    path = save_trajectory(result.trajectory, tmp_path / "wheel_p1.h5")
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(snippet.replace("out/wheel_p1.h5", str(path)), "README", "exec"), {})  # noqa: S102
    base, joints = (float(x) for x in out.getvalue().split())
    assert base < REPLAY_TOL and joints < REPLAY_TOL
    # the integration note: roloma's MRP step is exact, pin.integrate only close
    traj, h = result.trajectory, result.trajectory.dt_s
    lay = robot.layout
    worst_pin = max(np.abs(pin.integrate(robot.model, lay.q_to_pinocchio(traj.q[k]), h * traj.v[k + 1])
                           - lay.q_to_pinocchio(traj.q[k + 1])).max() for k in range(traj.n_knots - 1))
    worst_mrp = max(np.abs(lay.integrate(traj.q[k], traj.v[k + 1], h) - traj.q[k + 1]).max()
                    for k in range(traj.n_knots - 1))
    assert worst_mrp < REPLAY_TOL and 1e-6 < worst_pin < 5e-3  # 6e-4 at 5 Hz


def test_glossary_table_is_current() -> None:
    block = README.split("<!-- glossary: generated from roloma.suf.cones.LIMITING_GLOSSARY -->\n", 1)[1]
    rows = block.split("<!-- end glossary -->", 1)[0].strip().splitlines()[2:]
    assert rows == [f"| `{name}` | {meaning} |" for name, meaning in LIMITING_GLOSSARY]


def test_every_command_is_in_the_readme() -> None:
    names = [m.name for m in pkgutil.iter_modules(commands.__path__) if not m.name.startswith("_")]
    missing = [n for n in names if f"`roloma {n}" not in README]
    assert not missing, missing
