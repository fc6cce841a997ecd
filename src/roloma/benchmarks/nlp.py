"""NLP benchmarks: the wheel task's Problems 1, 2, 3 timed beside the paper's Table I, sizes
beside Table II, the paper-faithful configuration in the same run, a scaling table and memory.

Instances: random base translations (±``translation_m`` in x and y) and yaws (±``yaw_deg``)
relative to the wheel, from a fixed seed, as the paper's averages were made. Every solve is
certified (Pinocchio re-check, and for Problem 3 the SOCP re-check of rho); a solve that fails
its certificate is counted as a failure, whatever its time.

Configurations:

* ``ours``: the default solver (``auto``, :mod:`roloma.solve.choice`): Problem 1 with the
  project's Riccati interior point on the stage-wise form, Problem 2 as per-knot Clarabel
  SOCPs, Problem 3 with the Riccati interior point, warm-started as the pipeline does it: from
  the Problem 1 plan of :meth:`~roloma.planning.PlanOptions.baseline` (IPOPT's: the exact
  Hessian assembled from per-knot symbolic blocks compiled to C, MUMPS with AMD) and its
  Problem 2.
* the candidate, by default ``ipopt`` (IPOPT for both problems: the configuration of before
  ``auto`` became the default, the reference of every speed-up), on the same instances, its
  Problem 3 from the same start as the default's.
* ``paper``: the same transcription with IPOPT's L-BFGS Hessian (the paper used Knitro with
  L-BFGS); Problem 2 as one NLP over all knots (IPOPT, exact Hessian); Problem 3 with L-BFGS
  (only with ``paper_p3``, it takes long).
"""

from __future__ import annotations

import resource
import time
from dataclasses import replace
from typing import Any

import numpy as np


def instances(n: int, seed: int, translation_m: float = 0.05, yaw_deg: float = 10.0) -> list[dict[str, float]]:
    rng = np.random.default_rng(seed)
    return [
        {"base_x": float(rng.uniform(-translation_m, translation_m)),
         "base_y": float(rng.uniform(-translation_m, translation_m)),
         "base_yaw_deg": float(rng.uniform(-yaw_deg, yaw_deg))}
        for _ in range(n)
    ]


def _wheel(rate_hz: float, inst: dict[str, float]):  # noqa: ANN202
    from ..task import preset_task

    return preset_task("wheel", rate_hz=rate_hz, base_xy=(inst["base_x"], inst["base_y"]),
                       base_yaw_deg=inst["base_yaw_deg"])


def _stats(times: list[float]) -> dict[str, float]:
    arr = np.array(times, dtype=float)
    return {"mean": float(arr.mean()) if arr.size else float("nan"),
            "std": float(arr.std()) if arr.size > 1 else 0.0, "n": int(arr.size)}


def _cold_start(task, robot, options, sym) -> dict[str, Any]:  # noqa: ANN001
    """First plans in a fresh compiled-code cache: build, compile and solve Problem 1, then
    Problem 3 as the pipeline plans it, its baseline (IPOPT's Problem 1) included [s, wall].
    The fresh cache stays this process's cache (``$ROLOMA_CACHE``)
    for the rest of the run, so nothing compiles twice and the user's cache is not used."""
    import os
    import tempfile

    from .. import codegen
    from ..planning import PlanOptions, plan

    os.environ[codegen.CACHE_ENV] = tempfile.mkdtemp(prefix="roloma-bench-cache-")
    runs0 = codegen.compile_count
    t0 = time.perf_counter()
    r1 = plan(task, robot, replace(options, problem=1), sym=sym)
    t1 = time.perf_counter()
    runs1 = codegen.compile_count
    # Problem 3 as a user's first run plans it: its baseline (IPOPT's Problem 1) included
    r3 = plan(task, robot, replace(options, problem=3), sym=sym) if r1.success else None
    t3 = time.perf_counter()
    return {"rate_hz": task.rate_hz, "p1_s": t1 - t0, "p1_compiles": runs1 - runs0,
            "p1_solve_s": r1.solution.solve_time_s, "p1_success": bool(r1.success),
            "p3_s": t3 - t1 if r3 is not None else float("nan"), "p3_compiles": codegen.compile_count - runs1,
            "p3_solve_s": r3.solution.solve_time_s if r3 is not None else float("nan"),
            "p3_success": bool(r3 is not None and r3.success)}


def _baseline(task, robot, ours, sym, r1):  # noqa: ANN001, ANN202
    """Problem 3's start as the pipeline makes it: the Problem 1 plan of ``ours.baseline()``
    (``r1``, the default's Problem 1, where its solver is that one)."""
    from ..planning import plan

    options = ours.baseline()
    if r1.solution.stats.get("solver") == options.solver.solver:
        return r1
    return plan(task, robot, options, sym=sym)


def _candidate(task, robot, solver: str, max_iter: int, sym, baseline) -> dict[str, Any]:  # noqa: ANN001
    """Problems 1 and 3 with the candidate ``solver``; Problem 3 from the default's
    ``baseline`` (the same start as the default's Problem 3), so the two are compared on the
    same NLP. Where the baseline was solved by ``solver`` already (the default's baseline is
    IPOPT's), its Problem 1 is the candidate's, not solved again."""
    from ..planning import PlanOptions, plan
    from ..solve import SolverOptions

    opts = PlanOptions(solver=SolverOptions(solver=solver, max_iter=max_iter, fallback=False))
    same = baseline is not None and baseline.solution.stats.get("solver") == solver
    r1 = baseline if same else plan(task, robot, replace(opts, problem=1), sym=sym)
    rec = {"p1_ok": bool(r1.success), "p1_s": r1.solution.solve_time_s, "p1_it": r1.solution.iterations,
           "p1_obj": r1.solution.objective}
    if baseline is not None and baseline.success:
        r3 = plan(task, robot, replace(opts, problem=3), sym=sym, baseline=baseline)
        suf = r3.as_summary()["suf"] or {}
        rec.update({"p3_ok": bool(r3.success), "p3_s": r3.solution.solve_time_s, "p3_it": r3.solution.iterations,
                    "p3_obj": r3.solution.objective, "p3_status": r3.solution.solver_status,
                    "p3_suf_min": suf.get("min_N"), "p3_suf_mean": suf.get("mean_N")})
    return rec


def run_nlp(rates: tuple[float, ...] = (50.0, 100.0), n_instances: int = 3, seed: int = 0,
            paper: bool = True, paper_p3: bool = False, scaling_rates: tuple[float, ...] = (25.0, 50.0, 100.0, 200.0),
            max_iter: int = 500, candidate: str | None = "ipopt") -> dict[str, Any]:
    """Run the benchmark; returns a JSON-serializable dict (see :func:`format_nlp`).

    ``candidate``: another solver (:data:`roloma.solve.SOLVERS`; ``ipopt``: the reference) run
    on the same instances, Problem 3 from the default solver's baseline (None: skip)."""
    from tqdm import tqdm

    from ..solve import SolverOptions
    from ..solve.options import AUTO
    from ..planning import PlanOptions, plan
    from ..robot import load_robot
    from ..nlp.problem2 import suf_single_nlp
    from ..suf import analyze_trajectory
    from ..symbolic import SymbolicDynamics

    robot = load_robot()
    sym = SymbolicDynamics(robot)
    # each solver alone (no fallback attempts), so the times are one solver's
    ours = PlanOptions(solver=SolverOptions(solver=AUTO, max_iter=max_iter, fallback=False))
    lbfgs = PlanOptions(solver=SolverOptions(solver="ipopt", max_iter=max(max_iter, 3000), hessian="limited-memory",
                                             fallback=False))
    out: dict[str, Any] = {"robot": robot.name, "instances": instances(n_instances, seed), "seed": seed,
                           "rates": {}, "scaling": {}}
    out["cold"] = _cold_start(_wheel(rates[0], out["instances"][0]), robot, ours, sym)
    out["cold_start_s"] = out["cold"]["p1_s"]
    total = len(rates) * n_instances
    bar = tqdm(total=total, desc="bench: wheel instances", unit="instance")
    for rate in rates:
        rec: dict[str, Any] = {k: [] for k in ("p1", "p2", "p3", "p1_paper", "p2_paper", "p3_paper")}
        fails: dict[str, int] = {k: 0 for k in rec}
        sizes: dict[str, Any] = {}
        iters: dict[str, list[int]] = {"p1": [], "p3": [], "p1_paper": [], "p3_paper": []}
        cand: list[dict[str, Any]] = []
        for inst in out["instances"]:
            task = _wheel(rate, inst)
            r1 = plan(task, robot, replace(ours, problem=1), sym=sym)
            sizes["p1"] = r1.solution.sizes.as_dict() if r1.solution.sizes else {}
            (rec["p1"] if r1.success else []).append(r1.solution.solve_time_s)
            fails["p1"] += 0 if r1.success else 1
            iters["p1"].append(r1.solution.iterations)
            if r1.success:
                t0 = time.perf_counter()
                analysis = analyze_trajectory(robot, r1.trajectory)
                rec["p2"].append(time.perf_counter() - t0)
                out["p2_threads"] = analysis.threads
                fails["p2"] += int(np.sum(~np.isfinite(analysis.frames[robot.hand].rho)) > 0)
                base = _baseline(task, robot, ours, sym, r1)
                r3 = plan(task, robot, replace(ours, problem=3), sym=sym, baseline=base)
                suf3 = r3.as_summary()["suf"] or {}
                ref = {"p1_s": r1.solution.solve_time_s, "p1_it": r1.solution.iterations,
                       "p1_obj": r1.solution.objective, "p3_ok": bool(r3.success), "p3_s": r3.solution.solve_time_s,
                       "p3_it": r3.solution.iterations, "p3_obj": r3.solution.objective,
                       "p3_suf_min": suf3.get("min_N"), "p3_suf_mean": suf3.get("mean_N")}
                sizes["p3"] = r3.solution.sizes.as_dict() if r3.solution.sizes else {}
                (rec["p3"] if r3.success else []).append(r3.solution.solve_time_s)
                fails["p3"] += 0 if r3.success else 1
                iters["p3"].append(r3.solution.iterations)
                if r3.solution.stats.get("threads"):
                    out["p3_threads"] = r3.solution.stats["threads"]
                if paper:
                    nlp2 = suf_single_nlp(robot, r1.trajectory)
                    ok2 = bool(np.allclose(nlp2.rho, analysis.frames[robot.hand].rho, rtol=1e-3, atol=1e-2))
                    (rec["p2_paper"] if ok2 else []).append(nlp2.solve_time_s)
                    fails["p2_paper"] += 0 if ok2 else 1
                    raw = dict(getattr(nlp2, "sizes", {}) or {})
                    # the single NLP's cones are nonlinear inequalities, its base rows equalities
                    sizes["p2"] = {"variables": raw.get("variables"), "linear_inequalities": 0,
                                   "nonlinear_equalities": raw.get("equalities"),
                                   "nonlinear_inequalities": raw.get("inequalities"),
                                   "jacobian_nonzeros": raw.get("jacobian_nonzeros")}
                    if paper_p3:
                        r3p = plan(task, robot, replace(lbfgs, problem=3), sym=sym, baseline=base)
                        (rec["p3_paper"] if r3p.success else []).append(r3p.solution.solve_time_s)
                        fails["p3_paper"] += 0 if r3p.success else 1
                        iters["p3_paper"].append(r3p.solution.iterations)
                if candidate:
                    cand.append({"ours": ref, "candidate": _candidate(task, robot, candidate, max_iter, sym, base)})
            else:
                fails["p2"] += 1
                fails["p3"] += 1
            if paper:
                r1p = plan(task, robot, replace(lbfgs, problem=1), sym=sym)
                (rec["p1_paper"] if r1p.success else []).append(r1p.solution.solve_time_s)
                fails["p1_paper"] += 0 if r1p.success else 1
                iters["p1_paper"].append(r1p.solution.iterations)
            bar.update(1)
        out["rates"][f"{rate:g}"] = {"times": {k: _stats(v) for k, v in rec.items()}, "failures": fails,
                                    "iterations": iters, "sizes": sizes, "candidate": cand}
    out["candidate"] = candidate
    bar.close()
    for rate in tqdm(scaling_rates, desc="bench: scaling", unit="rate"):
        task = _wheel(rate, out["instances"][0])
        r1 = plan(task, robot, replace(ours, problem=1), sym=sym)
        entry = {"knots": task.n_knots, "p1_s": r1.solution.solve_time_s if r1.success else None,
                 "p1_iterations": r1.solution.iterations}
        if r1.success:
            t0 = time.perf_counter()
            analyze_trajectory(robot, r1.trajectory)
            entry["p2_s"] = time.perf_counter() - t0
        out["scaling"][f"{rate:g}"] = entry
    pts = [(v["knots"], v["p1_s"]) for v in out["scaling"].values() if v.get("p1_s")]
    if len(pts) >= 2:
        k, t = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
        out["scaling_exponent_p1"] = float(np.polyfit(k, t, 1)[0])
    pts = [(v["knots"], v["p2_s"]) for v in out["scaling"].values() if v.get("p2_s")]
    if len(pts) >= 2:
        k, t = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
        out["scaling_exponent_p2"] = float(np.polyfit(k, t, 1)[0])
    out["peak_memory_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return out


def format_nlp(res: dict[str, Any]) -> str:
    """Tables: ours vs the paper's Table I and vs the paper-faithful configuration; sizes vs
    Table II; scaling; memory."""
    from ..planning import paper_tables

    paper = paper_tables()
    t1, t2 = paper["table1_seconds_valve_task"], paper["table2_sizes_4s_100Hz_401_knots"]
    lines = [f"wheel task, {len(res['instances'])} instances (seed {res['seed']}), solve times [s] mean (std); "
             f"failures (certificate included) in brackets; speed-up = their time / ours",
             f"  {'':<14} {'rate':>5} {'ours':>16} {'paper-faithful':>18} {'paper (M1)':>14} "
             f"{'vs paper':>11} {'vs faithful':>14}"]
    for rate, rec in res["rates"].items():
        for prob, label in (("p1", "NLP Problem 1"), ("p2", "NLP Problem 2"), ("p3", "NLP Problem 3")):
            o, f = rec["times"][prob], rec["times"][f"{prob}_paper"]
            pp = t1[f"nlp{prob[1]}"].get(f"{rate}Hz")
            pm = pp["mean"] if pp else float("nan")
            lines.append(
                f"  {label:<14} {rate:>5} {o['mean']:>8.3f} ({o['std']:.3f}) [{rec['failures'][prob]}] "
                f"{f['mean']:>9.3f} ({f['std']:.3f}) [{rec['failures'][f'{prob}_paper']}] "
                f"{pm:>8.2f}      {pm / o['mean'] if o['mean'] else float('nan'):>8.1f}x "
                f"{f['mean'] / o['mean'] if o['mean'] and f['n'] else float('nan'):>12.1f}x")
    for rate, rec in res["rates"].items():
        its = rec.get("iterations", {})
        lines.append(f"  iterations at {rate} Hz (ours: P1 riccati, P3 riccati from IPOPT's P1): " + ", ".join(
            f"{label} {min(its[key])}-{max(its[key])}" for key, label in
            (("p1", "P1"), ("p3", "P3"), ("p1_paper", "P1 paper-faithful"), ("p3_paper", "P3 paper-faithful"))
            if its.get(key)))
    if res.get("p2_threads"):
        lines.append(f"  Problem 2: per-knot SOCPs (Clarabel) on {res['p2_threads']} thread(s)")
    if res.get("p3_threads"):
        lines.append(f"  Problem 3: the Riccati solver's per-stage work on {res['p3_threads']} thread(s)")
    if res.get("candidate"):
        lines += _format_candidate(res)
    r100 = res["rates"].get("100")
    if r100:
        lines.append("sizes at 100 Hz (ours | paper's Table II):")
        for prob in ("p1", "p2", "p3"):
            ours = r100["sizes"].get(prob, {})
            ref = t2[f"nlp{prob[1]}"]
            lines.append(f"  {prob}: " + ", ".join(f"{k} {ours.get(k, '-')} | {v}" for k, v in ref.items()))
    lines.append("scaling (one instance): " + ", ".join(
        f"{r} Hz ({v['knots']} knots): P1 {v['p1_s'] if v['p1_s'] is not None else float('nan'):.2f} s, "
        f"P2 {v.get('p2_s', float('nan')):.3f} s" for r, v in res["scaling"].items()))
    for key in ("scaling_exponent_p1", "scaling_exponent_p2"):
        if key in res:
            lines.append(f"  {key}: time ~ knots^{res[key]:.2f}")
    lines.append(f"peak memory: {res['peak_memory_mb']:.0f} MB")
    cold = res.get("cold")
    if cold:
        lines.append(
            f"cold start at {cold['rate_hz']:g} Hz (fresh compiled-code cache; build + compile + solve, wall): "
            f"P1 {cold['p1_s']:.1f} s ({cold['p1_compiles']} compiler runs; solve {cold['p1_solve_s']:.1f} s), "
            f"P3 {cold['p3_s']:.1f} s with its baseline ({cold['p3_compiles']} compiler runs; "
            f"solve {cold['p3_solve_s']:.1f} s)")
    return "\n".join(lines)


def _format_candidate(res: dict[str, Any]) -> list[str]:
    """Per instance: the candidate solver beside the default one (same machine, same run)."""
    name = res["candidate"]
    lines = [f"solver '{name}' beside the default (auto: riccati's Problems 1 and 3) on the same "
             f"instances; Problem 3 of both from the pipeline's start (IPOPT's Problem 1); "
             f"time ratio = {name} / default; "
             f"SUF [N] min / mean"]
    for rate, rec in res["rates"].items():
        for i, pair in enumerate(rec.get("candidate", [])):
            o, c = pair["ours"], pair["candidate"]
            lines.append(
                f"  {rate:>4} Hz #{i} P1: default {o['p1_it']} it {o['p1_s']:.2f} s obj {o['p1_obj']:.6g} | {name} "
                f"{'ok' if c['p1_ok'] else 'FAILED'} {c['p1_it']} it {c['p1_s']:.2f} s obj {c['p1_obj']:.6g} "
                f"| ratio {_ratio(c['p1_s'], o['p1_s'])}")
            if "p3_s" in c:
                lines.append(
                    f"  {'':>4}       P3: default {'ok' if o['p3_ok'] else 'FAILED'} {o['p3_it']} it {o['p3_s']:.1f} s "
                    f"obj {o['p3_obj']:.6g} SUF {_f(o['p3_suf_min'])} / {_f(o['p3_suf_mean'])} | {name} "
                    f"{'ok' if c['p3_ok'] else 'FAILED (' + str(c['p3_status']) + ')'} {c['p3_it']} it "
                    f"{c['p3_s']:.1f} s obj {c['p3_obj']:.6g} SUF {_f(c['p3_suf_min'])} / {_f(c['p3_suf_mean'])} "
                    f"| ratio {_ratio(c['p3_s'], o['p3_s'])}")
    lines += _mean_ratios(res, name)
    return lines


def _ratio(theirs: float, ours: float) -> str:
    """``2.31x`` (their time / ours; ``nanx`` without a time of ours)."""
    return f"{theirs / ours if ours else float('nan'):.2f}x"


def _mean_ratios(res: dict[str, Any], name: str) -> list[str]:
    """Per rate: the candidate's mean solve times over the instances beside the default's, and
    their ratio (every instance counted, certified or not: the per-instance lines say which)."""
    lines = []
    for rate, rec in res["rates"].items():
        pairs = rec.get("candidate", [])
        for prob in ("p1", "p3"):
            o = [p["ours"][f"{prob}_s"] for p in pairs if f"{prob}_s" in p["candidate"]]
            c = [p["candidate"][f"{prob}_s"] for p in pairs if f"{prob}_s" in p["candidate"]]
            if o:
                lines.append(f"  {rate:>4} Hz Problem {prob[1]} means: default {np.mean(o):.2f} s, {name} "
                             f"{np.mean(c):.2f} s, ratio {_ratio(float(np.mean(c)), float(np.mean(o)))}")
    return lines


def _f(v: float | None) -> str:
    return "-" if v is None else f"{v:.1f}"
