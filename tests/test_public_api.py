"""The public API: ``import roloma`` gives the names of the README, lazily and without side
effects; the CLI limits library threads itself, before the numeric libraries load."""

from __future__ import annotations

import importlib
import json
import os
import subprocess
import sys

import pytest

import roloma

# the API name -> the module that defines it (written here independently of roloma._EXPORTS)
HOMES = {
    "load_robot": "roloma.robot", "Robot": "roloma.robot",
    "Task": "roloma.task", "preset_task": "roloma.task", "load_task": "roloma.task",
    "PlanOptions": "roloma.planning", "plan": "roloma.planning", "PlanResult": "roloma.planning",
    "analyze_trajectory": "roloma.suf", "SufAnalysis": "roloma.suf",
    "Trajectory": "roloma.trajectory", "load_trajectory": "roloma.trajectory",
    "save_trajectory": "roloma.trajectory", "RolomaError": "roloma.errors",
}
HEAVY = ("numpy", "scipy", "casadi", "pinocchio", "h5py", "clarabel")
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")


def _python(code: str, env: dict[str, str] | None = None) -> dict:
    """Run ``code`` in a fresh interpreter; it prints one JSON object."""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env=env, timeout=120)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_all_lists_the_api() -> None:
    assert set(roloma.__all__) == set(HOMES) | {"__version__"}
    assert len(roloma.__all__) == len(set(roloma.__all__))


@pytest.mark.parametrize("name", sorted(HOMES))
def test_each_name_is_the_object_of_its_home_module(name: str) -> None:
    value = getattr(roloma, name)
    assert value is getattr(importlib.import_module(HOMES[name]), name)
    assert name in dir(roloma)


def test_from_import_star() -> None:
    namespace: dict = {}
    exec("from roloma import *", namespace)
    assert all(namespace[name] is getattr(roloma, name) for name in HOMES)


def test_errors_share_one_root() -> None:
    from roloma import errors

    assert issubclass(errors.TrajectoryFileError, roloma.RolomaError)


def test_unknown_name_is_an_attribute_error() -> None:
    with pytest.raises(AttributeError, match="no attribute 'plann'"):
        roloma.plann  # noqa: B018


def test_version_matches_the_distribution() -> None:
    from importlib import metadata

    from roloma._version import __version__

    assert roloma.__version__ == __version__ == metadata.version("roloma")


def test_plan_is_the_function_after_the_planning_package_was_imported() -> None:
    """``roloma.plan`` is the function of the package ``roloma.planning`` (named apart so that
    importing the package never shadows the function)."""
    got = _python(
        "import json, roloma, roloma.planning.pipeline as _p, sys\n"
        "print(json.dumps({'callable': callable(roloma.plan), "
        "'same': roloma.plan is sys.modules['roloma.planning.pipeline'].plan}))"
    )
    assert got == {"callable": True, "same": True}


def test_import_is_cheap_and_changes_no_environment_variable() -> None:
    env = {k: v for k, v in os.environ.items() if k not in THREAD_VARS}
    got = _python(
        "import json, os, sys\n"
        "before = dict(os.environ)\n"
        "import roloma\n"
        f"heavy = sorted(m for m in sys.modules if m.split('.')[0] in {HEAVY!r})\n"
        "print(json.dumps({'same': dict(os.environ) == before, 'heavy': heavy}))",
        env=env,
    )
    assert got == {"same": True, "heavy": []}


_CLI_PROBE = """
import json, os, sys
from importlib.abc import MetaPathFinder

seen = {}

class Probe(MetaPathFinder):
    # records the thread variables when each numeric library is first imported
    def find_spec(self, name, path=None, target=None):
        if name in %(heavy)r and name not in seen:
            seen[name] = {v: os.environ.get(v) for v in %(vars)r}
        return None

sys.meta_path.insert(0, Probe())
from roloma.__main__ import main
code = main(["robot", "anymal_kinova", "--samples", "1"])
print(json.dumps({"code": code, "seen": seen}))
"""


@pytest.mark.parametrize("user_value", [None, "3"])
def test_cli_limits_threads_before_numeric_libraries_load(user_value: str | None) -> None:
    env = {k: v for k, v in os.environ.items() if k not in THREAD_VARS}
    if user_value is not None:
        env.update({v: user_value for v in THREAD_VARS})
    got = _python(_CLI_PROBE % {"heavy": HEAVY, "vars": THREAD_VARS}, env=env)
    assert got["code"] == 0
    assert {"numpy", "pinocchio", "casadi"} <= set(got["seen"])  # `roloma robot` loads all three
    expected = user_value or "1"  # a value the user set is kept
    assert all(values == {v: expected for v in THREAD_VARS} for values in got["seen"].values()), got


_OPENMP_PROBE = """
import ctypes, json, os
from roloma.__main__ import main
code = main(["robot", "anymal_kinova", "--samples", "1"])
libs = sorted({line.split()[-1] for line in open("/proc/self/maps") if "libgomp" in line})
if libs:
    ctypes.CDLL(libs[0]).omp_display_env(1)  # GNU OpenMP's own report of what it read, on stderr
print(json.dumps({"code": code, "libgomp": bool(libs), "var": os.environ.get("GOMP_SPINCOUNT")}))
"""


@pytest.mark.parametrize("user_policy", [None, "ACTIVE"])
def test_cli_bounds_openmp_spinning_before_it_loads(user_policy: str | None) -> None:
    """The CLI sets ``GOMP_SPINCOUNT`` before GNU OpenMP loads (with Pinocchio), and OpenMP
    reads it: its own environment report says so. A wait policy the user set is left alone."""
    from roloma.__main__ import OPENMP_SPIN_COUNT

    env = {k: v for k, v in os.environ.items() if k not in ("GOMP_SPINCOUNT", "OMP_WAIT_POLICY")}
    if user_policy is not None:
        env["OMP_WAIT_POLICY"] = user_policy
    out = subprocess.run([sys.executable, "-c", _OPENMP_PROBE], capture_output=True, text=True, check=True,
                         env=env, timeout=120)
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["code"] == 0
    if not got["libgomp"]:
        pytest.skip("no GNU OpenMP in this process (Pinocchio built without it)")
    if user_policy is None:
        assert got["var"] == str(OPENMP_SPIN_COUNT)
        assert f"GOMP_SPINCOUNT = '{OPENMP_SPIN_COUNT}'" in out.stderr, out.stderr[-2000:]
    else:
        assert got["var"] is None
        assert f"OMP_WAIT_POLICY = '{user_policy}'" in out.stderr, out.stderr[-2000:]


def test_readme_python_section_uses_only_the_public_api() -> None:
    """The README's Python example imports ``roloma`` only and uses names of ``__all__``."""
    import ast
    import re
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    section = readme.split("## Python", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    tree = ast.parse(code)
    imports = [n for n in ast.walk(tree) if isinstance(n, ast.Import | ast.ImportFrom)]
    assert [ast.unparse(n) for n in imports] == ["import roloma"]
    used = {n.attr for n in ast.walk(tree)
            if isinstance(n, ast.Attribute) and isinstance(n.value, ast.Name) and n.value.id == "roloma"}
    assert used and used <= set(roloma.__all__), used - set(roloma.__all__)
