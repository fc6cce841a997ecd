"""Shared fixtures: the registry robots, loaded once per test session."""

from __future__ import annotations

import pytest

from roloma.__main__ import limit_library_threads

limit_library_threads()  # as the CLI does, before NumPy/CasADi load (import roloma changes nothing)

from roloma.robot import Robot, load_robot  # noqa: E402 - after the thread limits

ROBOT_NAMES = ("anymal_kinova", "b1_z1")


@pytest.fixture(scope="session")
def robots() -> dict[str, Robot]:
    """Every registry robot by name (loading takes a few tens of milliseconds each)."""
    return {name: load_robot(name) for name in ROBOT_NAMES}


@pytest.fixture(scope="session")
def robot(robots: dict[str, Robot]) -> Robot:
    """The default robot (ANYmal B + Kinova)."""
    return robots["anymal_kinova"]


@pytest.fixture(scope="session")
def sym(robot: Robot):  # noqa: ANN201 - SymbolicDynamics
    """The default robot's symbolic dynamics, built once per session."""
    from roloma.symbolic import SymbolicDynamics

    return SymbolicDynamics(robot)


@pytest.fixture(scope="session")
def interior_iterate():  # noqa: ANN201 - a factory
    """``make(problem, seed, z_low)``: the Riccati interior point's solver state for
    ``problem``'s stage-wise form at its start, with random row multipliers (0.1 N(0, 1)) and
    bound multipliers (uniform in ``[z_low, 2]``), the Jacobian, gradient and Hessian evaluated
    there; returns ``(sv, sf, it, g, grad_f)``: the solver (its evaluator is ``sv.ev``), the
    stage functions it evaluates, the iterate, the rows and the objective's gradient."""
    import numpy as np

    from roloma.nlp.stagewise import build_stagewise
    from roloma.solve.interior import IPSettings, _Solver
    from roloma.solve.stage_eval import StageEvaluator
    from roloma.solve.stage_functions import stage_functions

    def make(problem, seed: int, z_low: float, compile_fn=None):  # noqa: ANN001, ANN202
        sw = build_stagewise(problem)
        sf = stage_functions(sw, compile_fn or (lambda f: f))
        ev = StageEvaluator(sw, sf)
        sv = _Solver(ev, sw.lby, sw.uby, IPSettings())
        it = sv.start(sw.y0())
        rng = np.random.default_rng(seed)
        it.lam = 0.1 * rng.standard_normal(ev.ng)
        it.zl_y, it.zu_y = rng.uniform(z_low, 2, it.zl_y.size), rng.uniform(z_low, 2, it.zu_y.size)
        it.zl_s, it.zu_s = rng.uniform(z_low, 2, it.zl_s.size), rng.uniform(z_low, 2, it.zu_s.size)
        g, grad_f = ev.jacobian(it.y), ev.grad_f(it.y)
        ev.hessian(it.y, 1.0, it.lam)
        return sv, sf, it, g, grad_f

    return make


@pytest.fixture(scope="session")
def stage_violation():  # noqa: ANN201 - a function
    """``f(sw, x) -> (violation, objective)``: the largest violation of a stage-wise problem's rows
    and bounds at the original problem's vector ``x``, and its objective there."""
    import numpy as np

    from roloma.solve.fatrop import stage_functions

    def violation(sw, x):  # noqa: ANN001, ANN202
        sf = stage_functions(sw)
        y = sw.to_y(x)
        g = np.array(sf.functions["nlp_g"](y, [])).ravel()
        rows = float(np.max(np.maximum(sf.lbg - g, g - sf.ubg)))
        bounds = float(np.max(np.maximum(sw.lby - y, y - sw.uby)))
        return max(rows, bounds), float(sf.functions["nlp_f"](y, []))

    return violation


@pytest.fixture(scope="session")
def plan_stand_in():  # noqa: ANN201 - a function
    """``f(solver="ipopt", seconds=0.1, suf=None) -> result``: a stand-in for a converged
    :class:`~roloma.planning.PlanResult` with what the benchmarks read of one (its solution's
    iterations, times, objective, status and solver; ``as_summary()["suf"]``), for tests that
    replace the planner and check what the benchmarks ask of it, without a solve."""
    from types import SimpleNamespace

    def make(solver: str = "ipopt", seconds: float = 0.1, suf: dict | None = None) -> SimpleNamespace:
        solution = SimpleNamespace(iterations=7, solve_time_s=seconds, build_time_s=0.1, objective=-1.0,
                                   status=SimpleNamespace(value="solved"), solver_status="Solve_Succeeded",
                                   stats={"solver": solver})
        return SimpleNamespace(success=True, solution=solution, as_summary=lambda: {"suf": suf},
                               failure_reason=lambda: "")

    return make
