"""``SolverOptions.solver == "auto"`` (:mod:`roloma.solve.choice`): the Riccati interior point
for Problem 1 and for a warm-started Problem 3 (free feet included), IPOPT for the Problem 1 a
Problem 3 starts from and for the options only IPOPT reads; the plans it makes are certified.
It is the default."""

from __future__ import annotations

from dataclasses import replace

import pytest

from roloma.planning import PlanOptions, plan
from roloma.solve import SolverOptions
from roloma.solve.choice import resolve
from roloma.task import preset_task

RATE_HZ = 10.0


@pytest.fixture(scope="module")
def wheel(robot, sym):  # noqa: ANN001, ANN201
    task = preset_task("wheel", duration_s=1.0, sweep_deg=30.0, rate_hz=RATE_HZ)
    p1 = plan(task, robot, PlanOptions(), sym=sym)  # the default solver
    p3 = plan(task, robot, PlanOptions(problem=3, smoothness=0.01), sym=sym, baseline=p1)
    return p1, p3


def test_auto_plans_problems_1_and_3_with_riccati(wheel) -> None:  # noqa: ANN001
    p1, p3 = wheel
    assert SolverOptions().solver == "auto"  # the default
    assert p1.success and p1.solution.stats["solver"] == "riccati" and p1.certificate.passed
    assert "attempts" not in p1.solution.stats
    assert p3.success and p3.solution.stats["solver"] == "riccati" and p3.certificate.passed
    assert "attempts" not in p3.solution.stats  # the first attempt converged
    # the plan's record names the solver that ran
    assert p3.as_summary()["solver"]["name"] == "riccati"


def test_the_baseline_problem3_starts_from_is_ipopts(robot, sym) -> None:  # noqa: ANN001
    """The pipeline's Problem 1 for a Problem 3 is IPOPT's under ``auto`` (a named solver is
    kept), and the Problem 3 from it is the Riccati solver's, certified."""
    task = preset_task("wheel", duration_s=1.0, sweep_deg=30.0, rate_hz=RATE_HZ)
    p3 = plan(task, robot, PlanOptions(problem=3, smoothness=0.01), sym=sym)
    assert p3.baseline is not None and p3.baseline.solution.stats["solver"] == "ipopt"
    assert p3.success and p3.solution.stats["solver"] == "riccati" and p3.certificate.passed
    assert PlanOptions(problem=3, solver=SolverOptions(solver="riccati")).baseline().solver.solver == "riccati"


def test_options_only_ipopt_reads_go_to_ipopt(wheel) -> None:  # noqa: ANN001
    p1, p3 = wheel
    auto = SolverOptions(solver="auto")
    assert resolve(p1.problem, auto).solver == "riccati"
    assert resolve(p3.problem, auto).solver == "riccati"
    assert resolve(p1.problem, replace(auto, hessian="limited-memory")).solver == "ipopt"
    for ipopt_only in (replace(auto, hessian="limited-memory"), replace(auto, warm_start_barrier=True),
                       replace(auto, warm_start_duals=True)):
        assert resolve(p3.problem, ipopt_only).solver == "ipopt"
    for named in ("ipopt", "riccati", "fatrop"):  # a named solver is kept
        assert resolve(p1.problem, replace(auto, solver=named)).solver == named


def test_free_feet_go_to_riccati(robot, sym) -> None:  # noqa: ANN001
    """Foot locations as variables are a global component, which the stage-wise form carries as
    a state: auto gives such a Problem 3 to the Riccati solver, whose plan is certified with its
    feet in their boxes (Problem 1 too)."""
    task = preset_task("reach", rate_hz=5.0, foot_box_m=0.15)
    auto = SolverOptions(solver="auto")
    p1 = plan(task, robot, PlanOptions(solver=auto), sym=sym)
    p3 = plan(task, robot, PlanOptions(problem=3, solver=auto), sym=sym, baseline=p1)
    assert p1.success and p1.solution.stats["solver"] == "riccati" and p1.certificate.passed
    assert p3.success and p3.certificate.passed and p3.solution.stats["solver"] == "riccati"
    assert p3.certificate.violations["feet/box"] <= p3.certificate.tolerance_of("feet/box")


@pytest.mark.parametrize("command", ["plan", "compare", "demo", "bench"])
def test_every_planning_command_offers_every_solver(command) -> None:  # noqa: ANN001
    """``--solver`` on plan, compare, demo and ``bench --convergence`` takes every solver the
    library knows (the command modules write the names out, so they cannot drift from SOLVERS
    unnoticed)."""
    from roloma.__main__ import build_parser
    from roloma.solve.options import SOLVERS

    words = {"demo": ["demo"], "bench": ["bench", "--convergence"]}.get(command, [command, "wheel"])
    parser = build_parser()
    for name in SOLVERS:
        assert parser.parse_args([*words, "--solver", name]).solver == name
    assert parser.parse_args(words).solver == "auto"
    with pytest.raises(SystemExit):
        parser.parse_args([*words, "--solver", "knitro"])


def test_the_kernels_make_install_compiles_are_the_ones_the_solver_calls(wheel) -> None:  # noqa: ANN001
    """``make install`` compiles the numba kernels for :func:`riccati_kernels._signatures`
    into their cache; a Riccati solve (the fixture's Problem 3) calls each of them with exactly
    those types, so a first solve after set-up loads them instead of compiling."""
    from roloma.solve import riccati_kernels as rk

    for name, sig in rk._signatures().items():
        used = getattr(rk, name).signatures
        assert used and all(tuple(s) == sig for s in used), (name, used)


def test_the_kernels_compiled_by_several_processes_load_from_their_cache() -> None:
    """``make install``'s warm-up on two processes (each takes the next kernel) leaves every
    kernel in numba's cache: a fresh process then loads each one (a cache hit for every
    compiled form) and compiles none."""
    import json
    import subprocess
    import sys

    from roloma.solve import riccati_kernels as rk

    names = rk.warm(workers=2)
    assert sorted(names) == sorted(rk._signatures())
    probe = (
        "import json\n"
        "from roloma.solve import riccati_kernels as rk\n"
        "out = {}\n"
        "for name in rk._signatures():\n"
        "    k = getattr(rk, name)\n"
        "    forms = [k.serial, k.parallel] if isinstance(k, rk.StageKernel) else [k]\n"
        "    rk.compile_kernel(name)\n"
        "    out[name] = [[sum(f._cache_hits.values()), sum(f._cache_misses.values())] for f in forms]\n"
        "print(json.dumps(out))\n"
    )
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    loaded = json.loads(done.stdout.strip().splitlines()[-1])
    assert sorted(loaded) == sorted(names)
    for name, forms in loaded.items():
        assert all(hits == 1 and misses == 0 for hits, misses in forms), (name, forms)
