"""Timings of the per-knot building blocks: inverse dynamics and its full Jacobian.

What is timed, at one random state near the nominal pose, with world-frame forces at the feet:

* ``inverse_dynamics(feet)``: ``(q, v, a, F) -> tau`` (nv), and its Jacobian with respect to
  ``(q, v, a, vec F)`` (nv x (nq + 2 nv + 3 n_feet)), each
  - in CasADi's virtual machine (the SX function as built), and
  - compiled to C by :func:`roloma.codegen.compile_function`;
* ``pin.rnea`` (without contact forces) and ``pin.computeRNEADerivatives`` for scale.

Two figures per CasADi function: the median time of one call from Python (prebuilt ``DM``
inputs; includes CasADi's per-call overhead, shown separately by a trivial function) and the
time per evaluation inside a ``Function.map`` of ``batch`` evaluations (no Python in the loop:
closest to what a solver pays per knot). All times are medians over ``repeats`` samples, in
microseconds. Compile times are cold (a fresh cache folder unless ``cache_dir`` is given)
and then with the cache hit.
"""

from __future__ import annotations

import platform
import statistics
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
import pinocchio as pin

from .. import codegen
from ..robot import load_robot
from ..symbolic import SymbolicDynamics


def median_us(call: Callable[[], object], repeats: int, inner: int = 1) -> float:
    """Median over ``repeats`` samples of the time of one ``call()`` [us]; each sample times
    ``inner`` consecutive calls and divides."""
    call()  # warm up
    samples = []
    for _ in range(repeats):
        start = time.perf_counter_ns()
        for _ in range(inner):
            call()
        samples.append((time.perf_counter_ns() - start) / inner / 1e3)
    return float(statistics.median(samples))


def _full_jacobian(fun: ca.Function) -> ca.Function:
    """``(inputs) -> d out / d [vec(in_1); vec(in_2); ...]`` as an SX function."""
    ins = fun.sx_in()
    x = ca.vertcat(*[ca.vec(i) for i in ins])
    return ca.Function(f"{fun.name()}_jac", ins, [ca.jacobian(fun(*ins), x)], fun.name_in(), ["jac"])


def _compile_timed(fun: ca.Function, cache_dir: Path, flags: Sequence[str]) -> tuple[ca.Function, dict[str, Any]]:
    count = codegen.compile_count
    start = time.perf_counter()
    compiled = codegen.compile_function(fun, cache_dir=cache_dir, flags=flags)
    first_s = time.perf_counter() - start
    compiled_now = codegen.compile_count > count
    start = time.perf_counter()
    codegen.compile_function(fun, cache_dir=cache_dir, flags=flags)
    hit_s = time.perf_counter() - start
    return compiled, {
        "cold_s": first_s if compiled_now else None,
        "compiler_s": codegen.last_compile_time_s if compiled_now else None,
        "cache_hit_s": hit_s,
    }


def run_blocks(
    robot_name: str = "anymal_kinova",
    repeats: int = 200,
    *,
    batch: int = 100,
    flags: Sequence[str] = ("-O2",),
    cache_dir: Path | None = None,
    seed: int = 0,
) -> dict[str, Any]:
    """Time the building blocks of ``robot_name``; returns a JSON-serializable dict.

    Args:
        robot_name: Registry name of the robot.
        repeats: Samples per timing (the median is reported).
        batch: Evaluations per ``Function.map`` call for the per-evaluation figures.
        flags: C compiler flags for the compiled variants.
        cache_dir: Cache folder for the compiled code; ``None`` compiles into a fresh
            temporary folder so the compile times are cold.
        seed: Seed of the random state.
    """
    robot = load_robot(robot_name)
    lay = robot.layout
    sym = SymbolicDynamics(robot)
    start = time.perf_counter()
    id_vm = sym.inverse_dynamics(robot.feet)
    jac_vm = _full_jacobian(id_vm)
    build_s = time.perf_counter() - start

    rng = np.random.default_rng(seed)
    q = robot.q_nominal.copy()
    q[lay.base_mrp] = rng.uniform(-0.2, 0.2, 3)
    q[lay.joints] += rng.uniform(-0.3, 0.3, robot.n_joints)
    v, a = rng.normal(size=lay.nv), rng.normal(size=lay.nv)
    F = rng.normal(scale=50.0, size=(3, len(robot.feet)))
    args = [ca.DM(x) for x in (q, v, a, F)]

    with tempfile.TemporaryDirectory(prefix="roloma-bench-") as tmp:
        folder = Path(tmp) if cache_dir is None else Path(cache_dir)
        id_c, id_compile = _compile_timed(id_vm, folder, flags)
        jac_c, jac_compile = _compile_timed(jac_vm, folder, flags)

        agreement = {
            "inverse_dynamics": float(np.abs(np.array(id_c(*args)) - np.array(id_vm(*args))).max()),
            "inverse_dynamics_jac": float(np.abs(np.array(jac_c(*args)) - np.array(jac_vm(*args))).max()),
        }
        batch_args = [ca.repmat(x, 1, batch) for x in args]
        rows = []
        for block, vm, compiled in (("inverse_dynamics", id_vm, id_c), ("inverse_dynamics_jac", jac_vm, jac_c)):
            for backend, fun in (("casadi_vm", vm), ("compiled", compiled)):
                mapped = fun.map(batch)
                rows.append({
                    "block": block,
                    "backend": backend,
                    "call_us": median_us(lambda f=fun: f(*args), repeats, inner=5),
                    "map_eval_us": median_us(lambda m=mapped: m(*batch_args), max(repeats // 10, 5)) / batch,
                })

        model, data = robot.model, robot.model.createData()
        q_pin = lay.q_to_pinocchio(q)
        rows.append({
            "block": "rnea",
            "backend": "pinocchio",
            "call_us": median_us(lambda: pin.rnea(model, data, q_pin, v, a), repeats, inner=20),
            "map_eval_us": None,
        })
        rows.append({
            "block": "rnea_derivatives",
            "backend": "pinocchio",
            "call_us": median_us(lambda: pin.computeRNEADerivatives(model, data, q_pin, v, a), repeats, inner=5),
            "map_eval_us": None,
        })
        x = ca.SX.sym("x")
        trivial = ca.Function("trivial", [x], [x])
        one = ca.DM(1.0)
        rows.append({
            "block": "trivial_call",
            "backend": "casadi_vm",
            "call_us": median_us(lambda: trivial(one), repeats, inner=20),
            "map_eval_us": None,
        })

    return {
        "section": "blocks",
        "robot": robot.name,
        "nv": lay.nv,
        "force_frames": list(robot.feet),
        "flags": list(flags),
        "repeats": repeats,
        "batch": batch,
        "versions": {
            "casadi": ca.__version__,
            "pinocchio": pin.__version__,
            "python": platform.python_version(),
            "compiler": codegen.COMPILER,
            "machine": platform.machine(),
        },
        "build_s": build_s,
        "sx": {
            "inverse_dynamics": {
                "nodes": int(id_vm.n_nodes()),
                "instructions": int(id_vm.n_instructions()),
                "shape": list(id_vm.size_out(0)),
            },
            "inverse_dynamics_jac": {
                "nodes": int(jac_vm.n_nodes()),
                "instructions": int(jac_vm.n_instructions()),
                "shape": list(jac_vm.size_out(0)),
                "nnz": int(jac_vm.sparsity_out(0).nnz()),
            },
        },
        "compile": {"inverse_dynamics": id_compile, "inverse_dynamics_jac": jac_compile},
        "compiled_vs_vm_max_abs": agreement,
        "timings": rows,
    }


_BLOCK_LABELS = {
    "inverse_dynamics": "ID(q, v, a, F)",
    "inverse_dynamics_jac": "d ID / d(q, v, a, F)",
    "rnea": "pin.rnea (no F)",
    "rnea_derivatives": "pin.computeRNEADerivatives",
    "trivial_call": "trivial x -> x (call cost)",
}
_BACKEND_LABELS = {"casadi_vm": "CasADi VM", "compiled": "compiled C", "pinocchio": "Pinocchio"}


def _fmt(value: float | None, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def format_blocks(result: dict[str, Any]) -> str:
    """A plain-text table of :func:`run_blocks`' result."""
    ver = result["versions"]
    lines = [
        f"building blocks: {result['robot']} (nv = {result['nv']}, forces at "
        f"{len(result['force_frames'])} feet), CasADi {ver['casadi']}, Pinocchio {ver['pinocchio']}, "
        f"{ver['compiler']} {' '.join(result['flags'])}",
        f"median of {result['repeats']} samples; 'in map' = per evaluation inside "
        f"Function.map({result['batch']})",
        "",
        f"  {'function':<28} {'output':>8} {'SX nodes':>9} {'compile cold [s]':>17} {'cache hit [s]':>14} "
        f"{'|C - VM| max':>13}",
    ]
    for key in ("inverse_dynamics", "inverse_dynamics_jac"):
        sx, comp = result["sx"][key], result["compile"][key]
        shape = "x".join(str(n) for n in sx["shape"])
        lines.append(
            f"  {_BLOCK_LABELS[key]:<28} {shape:>8} {sx['nodes']:>9} {_fmt(comp['cold_s'], '.2f'):>17} "
            f"{comp['cache_hit_s']:>14.3f} {result['compiled_vs_vm_max_abs'][key]:>13.1e}"
        )
    lines += ["", f"  {'block':<28} {'backend':<11} {'per call [us]':>14} {'in map [us]':>12}"]
    for row in result["timings"]:
        lines.append(
            f"  {_BLOCK_LABELS[row['block']]:<28} {_BACKEND_LABELS[row['backend']]:<11} "
            f"{row['call_us']:>14.1f} {_fmt(row['map_eval_us'], '12.1f'):>12}"
        )
    return "\n".join(lines)
