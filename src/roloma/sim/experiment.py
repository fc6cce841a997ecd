"""The validation experiment: predicted SUF vs the simulated robot's capacity, per trajectory.

:func:`push_test` holds one knot (default: the knot of the trajectory's smallest SUF), pushes
the hand in every direction of a Fibonacci sphere plus the paper's three horizontal pulls
(:mod:`roloma.sim.push`), and compares three numbers per direction ``d`` and overall:

* ``rho`` -- the predicted SUF at the knot (the file's ``suf/<hand>/rho``, or computed with
  :func:`roloma.suf.suf_at_knot`): a force of that size must be rejectable from *every*
  direction by the planner's model;
* the static capacity ``c_LP(d)`` -- the directional LP of :mod:`roloma.suf.polytope`, the
  largest force along ``d`` that *some* redistribution of foot forces and torques rejects
  (``min_d c_LP(d) >= rho``);
* the empirical capacity ``c_sim(d)`` -- the force at which the simulated robot, under the
  tracking controller, fails (:mod:`roloma.sim.monitor`). Its minimum is the *empirical SUF*.

:func:`compare_push_tests` puts several trajectories (baseline vs proposed) in one table.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..mrp import mrp_to_matrix
from ..robot import Robot
from ..trajectory import Trajectory, json_default
from .errors import SimError
from .push import KnotPush, PushDirection, PushOutcome, PushSettings, fibonacci_directions, horizontal_pulls, run_pushes


def predicted_suf(robot: Robot, traj: Trajectory) -> tuple[NDArray[np.float64], str]:
    """``(rho, source)``: the SUF [N] at the hand of knots ``0 .. N-1``, read from the file
    (``source = "file"``) or computed with :func:`roloma.suf.analyze_trajectory`
    (``"computed"``)."""
    key = f"suf/{traj.hand_frame}/rho"
    rho = traj.extras.get(key)
    if rho is not None and np.shape(rho) == (traj.n_knots - 1,) and np.all(np.isfinite(rho)):
        return np.asarray(rho, dtype=float), "file"
    from ..suf import analyze_trajectory

    return np.asarray(analyze_trajectory(robot, traj).frames[traj.hand_frame].rho, dtype=float), "computed"


def static_capacities(
    robot: Robot, traj: Trajectory, knot: int, directions: list[PushDirection]
) -> NDArray[np.float64]:
    """The directional LP capacity [N] at ``knot`` along each direction (NaN if the LP fails)."""
    from ..suf import RejectablePolytope, knot_data

    kd = knot_data(robot, traj.q[knot], traj.tau[knot], traj.contact_forces[knot], traj.contact_schedule[knot],
                   frame=traj.hand_frame, normals=traj.contact_normals, mu=traj.friction_coefficient,
                   feet=traj.foot_frames)
    poly = RejectablePolytope.from_knot(kd, traj.foot_frames, robot.joint_names)
    return np.array([poly.capacity(d.vector)[0] for d in directions])


def push_directions(robot: Robot, traj: Trajectory, knot: int, n_sphere: int) -> list[PushDirection]:
    """``n_sphere`` Fibonacci directions plus the three horizontal pulls at ``knot``."""
    rot = mrp_to_matrix(traj.q[knot, robot.layout.base_mrp])
    return fibonacci_directions(n_sphere) + horizontal_pulls(rot)


@dataclass
class PushTestResult:
    """Predicted vs empirical SUF at one knot of one trajectory.

    Attributes:
        label: Name of the trajectory (e.g. its file name).
        problem: The NLP problem that planned it.
        knot, t_s: The knot held and its time [s].
        frame: The pushed frame (the hand).
        rho_N: Predicted SUF at the knot [N].
        rho_source: ``"file"`` or ``"computed"``.
        rho_min_N: The trajectory's smallest SUF (over its knots) [N].
        outcomes: One per direction, with ``lp_capacity_N`` filled in.
        settings: The push settings (as a dict).
        wall_s: Wall time of the pushes [s].
    """

    label: str
    problem: int
    knot: int
    t_s: float
    frame: str
    rho_N: float
    rho_source: str
    rho_min_N: float
    outcomes: list[PushOutcome]
    settings: dict[str, Any] = field(default_factory=dict)
    wall_s: float = 0.0

    @property
    def capacities_N(self) -> NDArray[np.float64]:
        return np.array([o.capacity_N for o in self.outcomes])

    @property
    def lp_capacities_N(self) -> NDArray[np.float64]:
        return np.array([o.lp_capacity_N for o in self.outcomes])

    @property
    def worst(self) -> PushOutcome:
        """The direction of the smallest empirical capacity."""
        return self.outcomes[int(np.argmin(self.capacities_N))]

    @property
    def empirical_suf_N(self) -> float:
        """Smallest empirical capacity over the directions [N] (a lower bound if that
        direction did not fail: then it is ``max_force_N``)."""
        return float(self.capacities_N.min())

    @property
    def ratio(self) -> float:
        """Empirical SUF / predicted SUF."""
        return self.empirical_suf_N / self.rho_N if self.rho_N > 0 else float("nan")

    @property
    def lp_min_N(self) -> float:
        """Smallest static (LP) capacity over the tested directions [N] (``>= rho``)."""
        return float(np.nanmin(self.lp_capacities_N))

    def to_dict(self) -> dict[str, Any]:
        w = self.worst
        return {
            "label": self.label, "problem": self.problem, "knot": self.knot, "t_s": self.t_s, "frame": self.frame,
            "predicted_suf_N": self.rho_N, "predicted_source": self.rho_source, "trajectory_min_suf_N": self.rho_min_N,
            "empirical_suf_N": self.empirical_suf_N, "ratio_empirical_to_predicted": self.ratio,
            "worst_direction": {"name": w.name, "direction": list(w.direction), "mode": w.mode, "foot": w.foot},
            "lp_min_capacity_N": self.lp_min_N, "n_directions": len(self.outcomes),
            "n_not_failed": int(sum(not o.failed for o in self.outcomes)),
            "failure_modes": {m: sum(o.mode == m for o in self.outcomes)
                              for m in sorted({o.mode for o in self.outcomes})},
            "wall_s": self.wall_s, "settings": self.settings,
            "directions": [o.to_dict() for o in self.outcomes],
        }

    def summary(self) -> str:
        w = self.worst
        modes = ", ".join(f"{m} {n}" for m, n in self.to_dict()["failure_modes"].items())
        lines = [
            f"push test {self.label} (Problem {self.problem}), knot {self.knot} (t = {self.t_s:.2f} s), "
            f"{len(self.outcomes)} directions, {self.wall_s:.1f} s",
            f"  predicted SUF rho            {self.rho_N:8.2f} N  "
            f"({self.rho_source}; trajectory minimum {self.rho_min_N:.2f} N)",
            f"  static capacity (LP), min    {self.lp_min_N:8.2f} N  over the tested directions",
            f"  empirical SUF (simulation)   {self.empirical_suf_N:8.2f} N  worst: {w.name} "
            f"{np.round(w.direction, 2).tolist()} -> {w.mode} {w.foot}",
            f"  ratio empirical / predicted  {self.ratio:8.3f}",
            f"  failure modes: {modes}",
            f"  {'direction':<11} {'d (world)':<22} {'sim [N]':>8} {'LP [N]':>8} {'sim/LP':>7}  mode",
        ]
        for o in self.outcomes:
            d = "(" + ", ".join(f"{x:+.2f}" for x in o.direction) + ")"
            ratio = o.capacity_N / o.lp_capacity_N if o.lp_capacity_N > 0 else float("nan")
            mark = "" if o.failed else " (no failure up to the maximum)"
            lines.append(f"  {o.name:<11} {d:<22} {o.capacity_N:8.1f} {o.lp_capacity_N:8.1f} {ratio:7.2f}  "
                         f"{o.mode} {o.foot}{mark}")
        return "\n".join(lines)

    def write_json(self, path: str | Path, extra: dict[str, Any] | None = None) -> Path:
        return write_json(path, self.to_dict() | (extra or {}))


def write_json(path: str | Path, payload: dict[str, Any]) -> Path:
    """Write ``payload`` as indented JSON to ``path`` atomically (NumPy values allowed)."""
    from ..trajectory import atomic_write

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(payload, indent=2, default=json_default)
    return atomic_write(path, lambda tmp: tmp.write_text(text))


def push_test(
    robot: Robot,
    traj: Trajectory,
    knot: int | None = None,
    n_directions: int = 26,
    settings: PushSettings | None = None,
    processes: int = 2,
    progress: bool = True,
    label: str = "",
    directions: list[PushDirection] | None = None,
) -> PushTestResult:
    """Push the hand of ``traj`` held at ``knot`` in every direction and compare with the SUF.

    Args:
        robot: The robot model.
        traj: The trajectory.
        knot: Knot to hold (default: the knot of the smallest predicted SUF).
        n_directions: Fibonacci directions (the three horizontal pulls are added).
        settings: Push settings.
        processes: Worker processes over the directions.
        progress: Show a progress bar.
        label: Name for the tables.
        directions: Use these directions instead of the Fibonacci sphere and the pulls.
    """
    settings = settings or PushSettings()
    rho, source = predicted_suf(robot, traj)
    if knot is None:
        knot = int(np.argmin(rho))
    if not 0 <= knot < traj.n_knots - 1:
        raise SimError(f"knot must be in 0 .. {traj.n_knots - 2}, got {knot}")
    dirs = directions if directions is not None else push_directions(robot, traj, knot, n_directions)
    if not dirs:
        raise SimError("no push directions")
    t0 = time.perf_counter()
    setup = KnotPush(robot, traj, knot, settings)
    outcomes = run_pushes(setup, dirs, processes=processes, progress=progress)
    wall = time.perf_counter() - t0
    for o, c in zip(outcomes, static_capacities(robot, traj, knot, dirs)):
        o.lp_capacity_N = float(c)
    s = asdict(settings)
    gains = getattr(setup.controller, "gains", None)  # the WBC has task gains in settings["wbc"]
    s["gains"] = {"kp": gains.kp.tolist(), "kd": gains.kd.tolist()} if gains is not None else None
    return PushTestResult(
        label=label or traj.robot, problem=traj.problem, knot=knot, t_s=float(traj.t[knot] - traj.t[0]),
        frame=traj.hand_frame, rho_N=float(rho[knot]), rho_source=source, rho_min_N=float(rho.min()),
        outcomes=outcomes, settings=s, wall_s=wall,
    )


def compare_push_tests(results: list[PushTestResult]) -> str:
    """One table: predicted vs empirical SUF of several trajectories, and which one wins."""
    if not results:
        raise SimError("no results to compare")
    head = (f"{'trajectory':<24} {'problem':>7} {'knot':>5} {'rho [N]':>8} {'LP min [N]':>10} "
            f"{'sim SUF [N]':>11} {'sim/rho':>8}  worst direction -> failure")
    lines = [head, "-" * len(head)]
    for r in results:
        w = r.worst
        lines.append(f"{r.label:<24} {r.problem:>7} {r.knot:>5} {r.rho_N:8.2f} {r.lp_min_N:10.2f} "
                     f"{r.empirical_suf_N:11.2f} {r.ratio:8.3f}  {w.name} -> {w.mode} {w.foot}")
    if len(results) > 1:
        best_pred = max(results, key=lambda r: r.rho_N)
        best_sim = max(results, key=lambda r: r.empirical_suf_N)
        agree = "agree" if best_pred is best_sim else "DISAGREE"
        lines.append(f"largest predicted SUF: {best_pred.label}; largest empirical SUF: {best_sim.label} ({agree})")
    return "\n".join(lines)


def compare_trajectories(
    robot: Robot,
    trajectories: dict[str, Trajectory],
    **kwargs: Any,
) -> tuple[list[PushTestResult], str]:
    """:func:`push_test` on each ``{label: trajectory}`` (same keyword arguments) and the
    :func:`compare_push_tests` table."""
    results = [push_test(robot, traj, label=label, **kwargs) for label, traj in trajectories.items()]
    return results, compare_push_tests(results)


def plot_capacities(result: PushTestResult, ax: Any) -> Any:
    """Capacity per direction (simulation and LP, sorted by LP capacity) against the predicted
    SUF and the empirical SUF, on a matplotlib ``ax``."""
    order = np.argsort(result.lp_capacities_N)
    x = np.arange(len(order))
    sim = result.capacities_N[order]
    failed = np.array([result.outcomes[i].failed for i in order])
    ax.plot(x, result.lp_capacities_N[order], "s", mfc="none", color="tab:blue", label="static capacity (LP)")
    ax.plot(x[failed], sim[failed], "o", color="tab:red", label="simulation: capacity (failure or slip onset)")
    if (~failed).any():
        ax.plot(x[~failed], sim[~failed], "^", color="tab:gray", label="simulation: no failure up to max")
    ax.axhline(result.rho_N, color="k", lw=1.5, label=f"predicted SUF rho = {result.rho_N:.1f} N")
    ax.axhline(result.empirical_suf_N, color="tab:red", ls="--", lw=1,
               label=f"empirical SUF = {result.empirical_suf_N:.1f} N")
    ax.set_xticks(x)
    ax.set_xticklabels([result.outcomes[i].name for i in order], rotation=90, fontsize=7)
    ax.set_ylabel("force at the hand [N]")
    ax.set_title(f"{result.label}: knot {result.knot} (t = {result.t_s:.2f} s), ratio {result.ratio:.2f}")
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=7, loc="upper left")
    return ax


def save_plot(result: PushTestResult, path: str | Path) -> Path:
    """Write :func:`plot_capacities` to ``path`` (matplotlib's Agg backend)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - depends on the environment
        from ..errors import MissingExtra

        raise MissingExtra("matplotlib", "viz") from exc
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(10, 4.5), layout="constrained")
    plot_capacities(result, ax)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
