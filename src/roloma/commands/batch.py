"""``roloma batch SPEC``: plan every instance of a batch spec into a behaviour library.

Runs on Dask distributed: a local cluster of ``--workers`` processes (one thread each) by
default, an existing cluster with ``--scheduler``, or this process with ``--workers 0``.
Re-running the same command resumes: only instances without a row are planned (failed ones
only with ``--retry-failed``). Exit status: 0 when every instance is recorded (planned or
failed), 1 if some were lost or left out by ``--limit``, 130 if interrupted.
"""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "batch"
HELP = "plan every instance of a batch spec (TOML) into a behaviour library folder, on Dask"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("spec", type=Path, metavar="SPEC.toml", help="batch spec (see examples/library/)")
    parser.add_argument("--out", type=Path, default=None, metavar="DIR",
                        help="library folder (default: out/library/<spec name>)")
    parser.add_argument("--workers", type=int, default=2,
                        help="local Dask worker processes, one thread each (default 2; 0: this process)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="use the Dask cluster of this scheduler (tcp://host:port on a trusted network, or "
                             "tls://host:port with the --tls-* files) instead of a local one; it must be trusted")
    parser.add_argument("--tls-ca-file", default=None, metavar="PEM", help="with tls://: the CA certificate")
    parser.add_argument("--tls-cert", default=None, metavar="PEM", help="with tls://: this client's certificate")
    parser.add_argument("--tls-key", default=None, metavar="PEM", help="with tls://: this client's private key")
    parser.add_argument("--retry-failed", action="store_true", help="plan the instances recorded as failed again")
    parser.add_argument("--limit", type=int, default=None, metavar="N", help="plan at most N instances in this run")
    parser.add_argument("--list", action="store_true", help="list the instances and their status; plan nothing")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from ..library import LibraryError, load_spec, run_batch
    from ..library.cluster import SchedulerConfig

    spec = load_spec(args.spec)
    scheduler = None
    if args.scheduler is not None or args.tls_ca_file or args.tls_cert or args.tls_key:
        if args.scheduler is None:
            raise LibraryError("--tls-ca-file, --tls-cert and --tls-key need --scheduler tls://host:port")
        scheduler = SchedulerConfig.parse(args.scheduler, args.tls_ca_file, args.tls_cert, args.tls_key)
    out = args.out or Path("out") / "library" / spec.name
    if args.workers < 0:
        raise LibraryError(f"--workers must be >= 0, got {args.workers}")
    if args.list:
        return _list(spec, out)
    n = len(spec.instances())
    where = (f"the cluster at {args.scheduler}" if args.scheduler else
             f"{args.workers} local worker process(es)" if args.workers else "this process")
    print(f"batch {spec.name!r}: {n} instances of {spec.preset!r}, problem {spec.problem}, {spec.rate_hz:g} Hz, "
          f"into {out}, on {where}")
    report = run_batch(spec, out, workers=args.workers, scheduler=scheduler, retry_failed=args.retry_failed,
                       limit=args.limit, progress=not args.quiet)
    print(report.format())
    if report.interrupted:
        return 130
    return 0 if report.complete else 1


def _list(spec, out: Path) -> int:  # noqa: ANN001 - BatchSpec
    from ..library import LibraryStore

    rows = {}
    if (out / "index.sqlite").is_file():
        with LibraryStore.open(out) as store:
            rows = store.rows()
    print(f"{'#':>5} {'instance id':<24} {'x [m]':>8} {'y [m]':>8} {'yaw [deg]':>9}  {'status':<8} params")
    for inst in spec.instances():
        row = rows.get(inst.instance_id)
        status = row.status if row else "-"
        params = ", ".join(f"{k}={v:g}" for k, v in inst.params)
        print(f"{inst.ordinal:>5} {inst.instance_id:<24} {inst.base_x_m:>8.3f} {inst.base_y_m:>8.3f} "
              f"{inst.base_yaw_deg:>9.2f}  {status:<8} {params}")
    return 0
