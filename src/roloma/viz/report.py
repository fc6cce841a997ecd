"""A report folder for one or more trajectories: ``index.html``, animations, plots, numbers.

``write_report(paths, out_dir)`` writes, for trajectories 1..n (``<i>_<file stem>`` below):

* ``index.html``: the table of numbers (problem, sizes, solve time, iterations, SUF
  min/mean/max, certificate verdict and worst group), the SUF of all trajectories on one
  plot, and per trajectory its animation (an iframe) and plots;
* ``animation_<i>_<stem>.html``: the self-contained meshcat animation (:mod:`.animation`);
* ``suf.png`` (wide, below the first animation) and ``leg_faults_/support_/torques_/contacts_<i>_<stem>.png``:
  the support and torque plots are small multiples (:mod:`.panels`), one panel per stance
  change and per limb.

Every file is written atomically (:func:`roloma.viz.files.write_shared`); the folder holds
everything the page needs (relative links), so it can be sent as it is. Trajectory files
are only read: a trajectory without SUF groups gets them computed in memory
(:func:`roloma.viz.series.ensure_suf`, with leg faults) and the report says so.
"""

from __future__ import annotations

import html
import os
import re
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..robot import Robot
from ..trajectory import Trajectory, load_trajectory
from . import series
from .animation import AnimationStyle, write_animation
from .errors import VizError, require_matplotlib
from .files import write_shared, write_text_shared


@dataclass
class Entry:
    """One trajectory of a report: its data, numbers and files (names relative to the folder)."""

    path: Path
    slug: str
    traj: Trajectory
    robot: Robot
    suf_computed: bool = False
    notes: list[str] = field(default_factory=list)
    files: dict[str, str] = field(default_factory=dict)

    def numbers(self) -> dict[str, str]:
        """Table cells (already formatted, with units in the column names of :data:`COLUMNS`)."""
        t, solver, cert = self.traj, self.traj.solver, self.traj.certificate
        sizes = solver.get("sizes", {})
        rho = series.suf_rho(t)
        ok = np.isfinite(rho)
        ineq = _sum(sizes, "linear_inequalities", "nonlinear_inequalities")
        if cert.get("violations"):
            worst, value = max(cert["violations"].items(), key=lambda kv: kv[1])
            verdict = "PASS" if cert.get("passed") else "FAIL"
            worst_txt = f"{worst} ({value:.1e} {cert.get('units', {}).get(worst, '')})".replace(" )", ")")
        else:
            verdict, worst_txt = "not certified", "-"
        return {
            "trajectory": self.slug,
            "problem": str(t.problem) if t.problem else "- (hand-made)",
            "knots": f"{t.n_knots} ({t.t[-1] - t.t[0]:.2f} s at {1.0 / t.dt_s:.4g} Hz)",
            "variables": _fmt_int(sizes.get("variables")),
            "equalities": _fmt_int(sizes.get("nonlinear_equalities")),
            "inequalities": _fmt_int(ineq),
            "status": str(solver.get("status", "-")),
            "solve time [s]": _fmt_float(solver.get("solve_time_s"), "{:.2f}"),
            "iterations": _fmt_int(solver.get("iterations")),
            "SUF min [N]": f"{np.nanmin(rho):.1f}" if ok.any() else "-",
            "SUF mean [N]": f"{np.nanmean(rho):.1f}" if ok.any() else "-",
            "SUF max [N]": f"{np.nanmax(rho):.1f}" if ok.any() else "-",
            "certificate": verdict,
            "worst group": worst_txt,
        }


COLUMNS = ("trajectory", "problem", "knots", "variables", "equalities", "inequalities", "status",
           "solve time [s]", "iterations", "SUF min [N]", "SUF mean [N]", "SUF max [N]", "certificate",
           "worst group")


#: Size of the SUF plot beside the animation [in] (width, height).
SUF_FIGSIZE_IN = (11.0, 4.2)


def _sum(d: dict, *keys: str) -> int | None:
    vals = [d[k] for k in keys if d.get(k) is not None]
    return int(sum(vals)) if vals else None


def _fmt_int(v: Any) -> str:
    return f"{int(v):,}" if v is not None else "-"


def _fmt_float(v: Any, fmt: str) -> str:
    return fmt.format(float(v)) if v is not None else "-"


def _slug(index: int, path: Path) -> str:
    stem = re.sub(r"[^A-Za-z0-9_.-]+", "_", path.stem) or "trajectory"
    return f"{index + 1}_{stem}"


def _save_figure(fig: Any, path: Path) -> None:
    fig.tight_layout()
    write_shared(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110))


def _figure(width_in: float = 7.0, height_in: float = 3.6, rows: int = 1) -> tuple[Any, list[Any]]:
    Figure = require_matplotlib()
    fig = Figure(figsize=(width_in, height_in * rows))
    axes = [fig.add_subplot(rows, 1, r + 1) for r in range(rows)]
    return fig, axes


def _panels(draw: Callable[[Any], Any], n_panels: int) -> Any:
    """A figure of ``n_panels`` small multiples drawn by ``draw(fig)`` (:mod:`.panels`)."""
    from .panels import panel_figsize

    Figure = require_matplotlib()
    fig = Figure(figsize=panel_figsize(n_panels))
    draw(fig)
    return fig


def _plots(entry: Entry, out_dir: Path) -> None:
    from . import panels, plots
    from .limbs import robot_limbs
    from .support import support_knots

    robot, traj = entry.robot, entry.traj
    n_changes = len(support_knots(traj))
    if n_changes > panels.MAX_SUPPORT_PANELS:
        entry.notes.append(f"{n_changes} stance changes: the support plot shows the first {panels.MAX_SUPPORT_PANELS}")
    figures: list[tuple[str, Callable[[], Any]]] = [
        ("support", lambda: _panels(lambda fig: panels.support_panels(fig, robot, traj),
                                    min(n_changes, panels.MAX_SUPPORT_PANELS))),
        ("torques", lambda: _panels(lambda fig: panels.torque_panels(fig, robot, traj), len(robot_limbs(robot)))),
    ]
    if series.leg_faults(traj):
        figures.insert(0, ("leg_faults", lambda: _drawn(1, lambda ax: plots.plot_leg_faults(ax[0], traj))))
    else:
        entry.notes.append("no leg-fault SUF in the file: leg-fault plot omitted")
    figures.append(("contacts", lambda: _drawn(2, lambda ax: (plots.plot_contact_forces(ax[0], traj),
                                                              plots.plot_friction_margin(ax[1], traj)))))
    for name, make in figures:
        file = f"{name}_{entry.slug}.png"
        _save_figure(make(), out_dir / file)
        entry.files[name] = file


def _drawn(rows: int, draw: Callable[[list[Any]], Any]) -> Any:
    fig, axes = _figure(width_in=7.0, rows=rows, height_in=3.6 if rows == 1 else 3.0)
    draw(axes)
    return fig


def _load(paths: Sequence[str | os.PathLike], robots: dict[str, Robot]) -> list[Entry]:
    from ..suf import check_trajectory
    from ..trajectory import load_trajectory_robot

    entries = []
    for i, p in enumerate(paths):
        path = Path(p)
        traj = load_trajectory(path)
        robot = load_trajectory_robot(traj, path, cache=robots)
        entry = Entry(path=path, slug=_slug(i, path), traj=traj, robot=robot)
        entry.notes += check_trajectory(robot, traj)
        entries.append(entry)
    return entries


def write_report(
    paths: Sequence[str | os.PathLike],
    out_dir: str | os.PathLike,
    style: AnimationStyle | None = None,
    progress: bool | None = None,
    robots: dict[str, Robot] | None = None,
    title: str = "roloma report",
) -> Path:
    """Write the report folder (see the module docstring) and return the path of index.html.

    Args:
        paths: Trajectory files (HDF5), shown in this order.
        out_dir: Output folder (created if needed; files of the same names are replaced).
        style: Look of the animations.
        progress: Show a progress bar (None: on a terminal, after 2 s).
        robots: Robot models by registry name, to skip loading them again.
        title: Page title.
    """
    from tqdm import tqdm

    if not paths:
        raise VizError("write_report needs at least one trajectory file")
    require_matplotlib()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    entries = _load(paths, dict(robots or {}))
    show = sys.stderr.isatty() if progress is None else progress
    steps = 3 * len(entries) + 1
    with tqdm(total=steps, desc="roloma report", unit="step", delay=2.0, disable=not show, leave=False) as bar:
        for entry in entries:
            bar.set_postfix_str(f"{entry.slug}: SUF")
            entry.suf_computed = series.ensure_suf(entry.robot, entry.traj)
            if entry.suf_computed:
                entry.notes.append("SUF computed for this report (the file has no suf/ groups)")
            bar.update()
            bar.set_postfix_str(f"{entry.slug}: animation")
            file = f"animation_{entry.slug}.html"
            write_animation(entry.robot, entry.traj, out / file, style)
            entry.files["animation"] = file
            bar.update()
            bar.set_postfix_str(f"{entry.slug}: plots")
            _plots(entry, out)
            bar.update()
        from .plots import plot_suf

        fig, (ax,) = _figure(width_in=SUF_FIGSIZE_IN[0], height_in=SUF_FIGSIZE_IN[1])
        plot_suf(ax, [e.traj for e in entries], labels=[e.slug for e in entries])
        _save_figure(fig, out / "suf.png")
        bar.update()
    page = render_index(entries, title)
    return write_text_shared(out / "index.html", page)


_CSS = """
body { font-family: sans-serif; margin: 16px; color: #222; }
table { border-collapse: collapse; font-size: 13px; margin-bottom: 16px; }
th, td { border: 1px solid #bbb; padding: 3px 6px; text-align: right; }
th { background: #eee; } td:first-child { text-align: left; }
iframe.animation { width: 100%; max-width: 1200px; height: 560px; border: 1px solid #999; display: block; }
.overview { max-width: 1200px; }
.overview p { font-size: 13px; }
img { max-width: 48%; margin: 4px; vertical-align: top; }
img.wide { max-width: 100%; display: block; }
img.suf { width: 100%; max-width: 1200px; display: block; }
.notes { color: #845; font-size: 13px; }
"""


def _iframe(entry: Entry) -> str:
    file = html.escape(entry.files["animation"])
    return f'<iframe class="animation" src="{file}" title="3D animation of {html.escape(entry.slug)}"></iframe>'


def render_index(entries: Sequence[Entry], title: str = "roloma report") -> str:
    """The HTML of ``index.html`` for written ``entries``."""
    esc = html.escape
    rows = [e.numbers() for e in entries]
    head = "".join(f"<th>{esc(c)}</th>" for c in COLUMNS)
    body = "".join("<tr>" + "".join(f"<td>{esc(r[c])}</td>" for c in COLUMNS) + "</tr>" for r in rows)
    first = entries[0]
    parts = [
        "<!DOCTYPE html>", '<html><head><meta charset="utf-8">', f"<title>{esc(title)}</title>",
        f"<style>{_CSS}</style></head><body>", f"<h1>{esc(title)}</h1>",
        f'<table id="numbers"><tr>{head}</tr>{body}</table>',
        '<div class="overview">',
        _iframe(first),
        f'<p>The animation shows {esc(first.slug)}: time, knot and SUF at the top left; drag to turn, '
        'scroll to zoom, "Open Controls" for the timeline.</p>',
        '<img class="suf" src="suf.png" alt="SUF over time">'
        '<p>SUF: the smallest force at the hand, from any direction, that the robot cannot reject '
        'without changing its motion (linear decision rules, NLP Problem 2) [N].</p>',
        "</div>",
    ]
    for e in entries:
        parts.append(f'<h2 id="{esc(e.slug)}">{esc(e.slug)} <small>({esc(e.path.name)})</small></h2>')
        if e.notes:
            parts.append('<p class="notes">' + "<br>".join(esc(n) for n in e.notes) + "</p>")
        if e is not first:
            parts.append(_iframe(e))
        parts.append(f'<p><a href="{esc(e.files["animation"])}">open the animation of {esc(e.slug)} alone</a></p>')
        for key in ("leg_faults", "support", "torques", "contacts"):
            if key in e.files:
                wide = ' class="wide"' if key in ("torques", "support") else ""
                parts.append(f'<img{wide} src="{esc(e.files[key])}" alt="{esc(key)} of {esc(e.slug)}">')
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"
