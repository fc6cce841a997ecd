"""``roloma library query DIR --base-pose X Y YAW``, ``roloma library info DIR`` and
``roloma library check DIR``.

``query`` prints the certified behaviour nearest to the base pose (X, Y [m], YAW [deg],
relative to the task object) by the metric ``sqrt(dx^2 + dy^2 + (w * dyaw)^2)`` (yaw
wrapped, ``w`` = ``--yaw-weight`` [m/rad]), with the time the look-up took. Only entries whose
file matches the index's checksum are served, and each served file's data are re-checked
(:func:`roloma.planning.recheck.checked_trajectory`; ``--trust-file`` turns a failure into a
warning). ``info`` counts missing and damaged files; ``check`` repairs the index from the files
(:mod:`roloma.library.integrity`).
"""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "library"
HELP = "look up behaviours in a library folder made by `roloma batch` (query, info, check)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="action", required=True, metavar="ACTION")
    q = sub.add_parser("query", help="the certified behaviour nearest to a base pose",
                       description="the certified behaviour nearest to a base pose")
    q.add_argument("directory", type=Path, metavar="DIR", help="library folder")
    q.add_argument("--base-pose", type=float, nargs=3, required=True, metavar=("X", "Y", "YAW"),
                   help="base pose relative to the task object: x [m], y [m], yaw [deg]")
    q.add_argument("--yaw-weight", type=float, default=None, metavar="W",
                   help="yaw weight of the pose metric [m/rad] (default 0.5)")
    q.add_argument("-k", type=int, default=1, help="how many behaviours, nearest first (default 1)")
    q.add_argument("--min-suf", type=float, default=None, metavar="N",
                   help="only behaviours whose smallest SUF is at least N [N]")
    q.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="only behaviours with this value of a varied preset parameter (repeatable)")
    q.add_argument("--json", action="store_true", help="print JSON")
    q.add_argument("--trust-file", action="store_true",
                   help="serve a behaviour even if the certificate re-computed on its file fails (warns)")
    i = sub.add_parser("info", help="the library's spec and counts", description="the library's spec and counts")
    i.add_argument("directory", type=Path, metavar="DIR", help="library folder")
    c = sub.add_parser("check", help="check every file against the index and repair the index",
                       description="check every trajectory file against the index's checksums; drop the rows "
                                   "of missing or damaged files (a resumed batch plans them again), restore rows "
                                   "from files, rebuild an unreadable index")
    c.add_argument("directory", type=Path, metavar="DIR", help="library folder")
    c.add_argument("--spec", type=Path, default=None, metavar="SPEC.toml",
                   help="the library's spec, if neither the index nor DIR/spec.json has it")
    c.add_argument("--dry-run", action="store_true", help="report only; change nothing")


def run(args: argparse.Namespace) -> int:
    if args.action == "info":
        return _info(args.directory)
    if args.action == "check":
        return _check(args)
    return _query(args)


def _check(args: argparse.Namespace) -> int:
    from ..library import load_spec
    from ..library.integrity import check_library

    report = check_library(args.directory, spec=load_spec(args.spec) if args.spec else None,
                           repair=not args.dry_run)
    print(report.format())
    return 0 if report.clean or not args.dry_run else 1


def _recheck(matches: list, trust: bool) -> None:
    """Re-run the certificate on each served file (refuse, or with ``trust`` warn)."""
    import sys

    from ..errors import RolomaError
    from ..planning.recheck import checked_trajectory

    robots: dict = {}
    for m in matches:
        try:
            warnings = checked_trajectory(m.path, trust=trust, robots=robots).warnings
        except RolomaError as exc:
            if not trust:
                raise
            warnings = [f"{m.path}: cannot re-check ({exc}); served anyway (--trust-file)"]
        for warning in warnings:
            print(f"roloma library: warning: {warning}", file=sys.stderr)


def _parse_params(items: list[str]) -> dict[str, float]:
    from ..library import QueryError

    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            sep = ""
        if not sep or not name.strip():
            raise QueryError(f"--param must be NAME=VALUE with a number, got {item!r}")
    return out


def _query(args: argparse.Namespace) -> int:
    import json
    import time

    from ..library import DEFAULT_YAW_WEIGHT_M_PER_RAD, BehaviourLibrary

    t0 = time.perf_counter()
    lib = BehaviourLibrary.load(args.directory)
    load_s = time.perf_counter() - t0
    x, y, yaw = args.base_pose
    w = DEFAULT_YAW_WEIGHT_M_PER_RAD if args.yaw_weight is None else args.yaw_weight
    t1 = time.perf_counter()
    matches = lib.nearest(x, y, yaw, k=args.k, yaw_weight_m_per_rad=w, min_suf_N=args.min_suf,
                          params=_parse_params(args.param))
    query_s = time.perf_counter() - t1
    _recheck(matches, args.trust_file)
    if lib.damaged:
        import sys

        print(f"roloma library: warning: skipped {len(lib.damaged)} behaviour(s) whose file is missing or damaged "
              f"({', '.join(sorted(lib.damaged)[:5])}); run `roloma library check {args.directory}`", file=sys.stderr)
    if args.json:
        print(json.dumps({"query": {"base_x_m": x, "base_y_m": y, "base_yaw_deg": yaw, "yaw_weight_m_per_rad": w},
                          "matches": [m.as_dict() for m in matches], "query_time_s": query_s,
                          "load_time_s": load_s, "entries": len(lib)}, indent=2))
        return 0
    print(f"library {args.directory}: {len(lib)} certified behaviours of {lib.total_rows} rows "
          f"(index loaded in {1e3 * load_s:.1f} ms)")
    print(f"query: x {x:g} m, y {y:g} m, yaw {yaw:g} deg; metric sqrt(dx^2 + dy^2 + ({w:g} m/rad * dyaw)^2)")
    for m in matches:
        params = "".join(f", {k} {v:g}" for k, v in m.params.items())
        print(f"  {m.instance_id}  distance {m.distance_m:.4f} m  base ({m.base_x_m:.3f} m, {m.base_y_m:.3f} m, "
              f"{m.base_yaw_deg:.2f} deg){params}  SUF min {m.suf_min_N:.2f} N, mean {m.suf_mean_N:.2f} N")
        print(f"    {m.path}")
    print(f"query time: {1e6 * query_s:.1f} us")
    return 0


def _info(directory: Path) -> int:
    import json

    from ..library import LibraryStore

    with LibraryStore.open(directory) as store:
        counts, meta = store.counts(), store.meta
        rows = list(store.iter_rows())
        states = {r.instance_id: store.file_status(r) for r in rows if r.status == "planned"}
    print(f"library {directory}: spec {meta.get('spec_name', '?')!r} (sha256 {store.spec_sha256[:12]}...), "
          f"created {meta.get('created_at', '?')}")
    print("  spec: " + json.dumps(store.spec_dict, sort_keys=True))
    print(f"  rows: {counts.get('planned', 0)} planned, {counts.get('failed', 0)} failed")
    by_state: dict[str, list[str]] = {}
    for iid, state in states.items():
        by_state.setdefault(state, []).append(iid)
    files = ", ".join(f"{len(v)} {k}" for k, v in sorted(by_state.items()))
    print(f"  files: {files or 'none'}")
    bad = by_state.get("missing", []) + by_state.get("damaged", [])
    if bad:
        print(f"  NOT SERVED ({len(bad)}; missing or damaged file): {', '.join(bad[:10])}"
              f"{' ...' if len(bad) > 10 else ''}; run `roloma library check {directory}`")
    suf = [r.suf_min_N for r in rows if r.status == "planned" and r.suf_min_N is not None]
    if suf:
        print(f"  SUF min over planned behaviours: {min(suf):.2f} .. {max(suf):.2f} N")
    reasons: dict[str, int] = {}
    for r in rows:
        if r.status == "failed":
            key = (r.failure_reason or "?").split(";")[0][:100]
            reasons[key] = reasons.get(key, 0) + 1
    for reason, n in sorted(reasons.items(), key=lambda kv: -kv[1]):
        print(f"  failed x{n}: {reason}")
    return 0
