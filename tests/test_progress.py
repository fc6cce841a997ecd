"""Progress output: IPOPT's plain progress lines off a terminal (iteration / limit, objective,
infeasibility) leave the plan bit-for-bit unchanged; Problem 3 announces its Problem 1 stage;
the compile hook runs on a cache miss only, and the Riccati solver announces its compile
as IPOPT does."""

from __future__ import annotations

import re
from pathlib import Path

import casadi as ca
import numpy as np

from roloma import codegen
from roloma.solve import ipopt as solve_module
from roloma.planning import PlanOptions, plan
from roloma.solve import SolverOptions
from roloma.task import preset_task

LINE = re.compile(r"problem1: IPOPT: iteration (\d+)/(\d+), objective (\S+), infeasibility (\S+)")


def test_plain_progress_lines_leave_the_plan_unchanged(robot, capsys, monkeypatch) -> None:
    monkeypatch.setattr(solve_module, "PLAIN_PROGRESS_ITERATIONS", 4)
    task = preset_task("wheel", rate_hz=5.0)
    # IPOPT's iteration callback prints the plain lines (the Riccati solver prints its own)
    quiet = plan(task, robot, PlanOptions(solver=SolverOptions(solver="ipopt", progress=False)))
    capsys.readouterr()
    loud = plan(task, robot, PlanOptions(solver=SolverOptions(solver="ipopt", progress=True, max_iter=400)))
    err = capsys.readouterr().err  # pytest's capture is not a terminal: plain lines
    assert loud.success and quiet.success
    assert loud.solution.iterations == quiet.solution.iterations
    assert np.array_equal(loud.solution.x, quiet.solution.x)
    lines = [LINE.search(line) for line in err.splitlines() if LINE.search(line)]
    its = [int(m.group(1)) for m in lines]
    assert its and its == list(range(4, quiet.solution.iterations + 1, 4))
    assert all(int(m.group(2)) == 400 for m in lines)
    assert all(np.isfinite(float(m.group(3))) and float(m.group(4)) >= 0 for m in lines)


def test_problem3_announces_its_problem1_stage(robot, capsys) -> None:
    task = preset_task("wheel", rate_hz=5.0, duration_s=1.0, sweep_deg=90.0)
    result = plan(task, robot, PlanOptions(problem=3, solver=SolverOptions(progress=True)))
    err = capsys.readouterr().err
    assert result.baseline is not None
    assert "stage 1/3, Problem 1" in err and "stage 3/3, Problem 3" in err
    assert err.index("stage 1/3") < err.index("stage 3/3")


def test_compile_hook_runs_on_a_cache_miss_only(tmp_path: Path) -> None:
    x = ca.SX.sym("x", 2)
    fun = ca.Function("roloma_test_progress", [x], [ca.sin(x) * 3.0])
    calls: list[tuple[str, Path]] = []
    hook = lambda name, folder: calls.append((name, folder))  # noqa: E731
    first = codegen.compile_function(fun, cache_dir=tmp_path, flags=("-O0",), on_compile=hook)
    again = codegen.compile_function(fun, cache_dir=tmp_path, flags=("-O0",), on_compile=hook)
    assert calls == [("roloma_test_progress", tmp_path)]
    value = np.array([0.3, -1.2])
    assert np.allclose(np.array(first(value)).ravel(), 3.0 * np.sin(value))
    assert np.allclose(np.array(again(value)).ravel(), 3.0 * np.sin(value))


def test_a_limit_that_was_hit_is_named(robot) -> None:
    # one solver (the fallback would split the limit between two)
    options = PlanOptions(solver=SolverOptions(max_iter=3, fallback=False))
    result = plan(preset_task("wheel", rate_hz=5.0), robot, options)
    assert not result.success and result.solution.iterations == 3
    assert "the limit is 3 iterations (--max-iter)" in result.failure_reason()


def test_the_riccati_solver_announces_its_compile_on_a_fresh_cache(robot, sym, capsys, monkeypatch,
                                                                   tmp_path: Path) -> None:
    """A first Riccati solve (a fresh compiled-code cache) prints the compile lines: one
    header, one line per compiled function, the total; a second solve compiles and prints
    nothing of it."""
    from roloma.derive_cache import clear_memo
    from roloma.nlp.problem1 import build_problem1
    from roloma.solve import solve

    monkeypatch.setenv(codegen.CACHE_ENV, str(tmp_path / "cache"))
    clear_memo()
    problem = build_problem1(preset_task("wheel", duration_s=0.5, sweep_deg=20.0, rate_hz=10), robot, sym=sym)
    options = SolverOptions(solver="riccati", progress=True, compile_flags=("-O0",), fallback=False)
    compiles = codegen.compile_count
    first = solve(problem, options)
    err = capsys.readouterr().err.splitlines()
    n = codegen.compile_count - compiles
    assert first.success and n > 0
    assert sum("problem1: compiling its derivative functions to C" in ln for ln in err) == 1
    assert sum(ln.startswith("  compiling ") for ln in err) == n
    assert any(ln.startswith(f"problem1: compiled {n} functions") for ln in err)
    clear_memo()
    second = solve(problem, options)
    err = capsys.readouterr().err
    assert second.success and codegen.compile_count == compiles + n and "compiling" not in err
    clear_memo()
