"""``roloma library check``: the index of a library folder repaired from its files.

:func:`check_library` compares every planned row with its trajectory file
(:func:`~roloma.library.files.file_state`) and, with ``repair`` (default):

* drops the rows whose file is missing, and those whose file is damaged (truncated, changed,
  unreadable; the file is renamed ``<id>.h5.damaged``): a resumed batch plans them again;
* records the checksum of format 1 rows whose file is a valid trajectory (``unverified``);
* restores rows from valid trajectory files of this spec that have no row (a batch killed
  between the file and the row), from the file's own data (its ``library/...`` tags, solver
  record, certificate and SUF);
* if the SQLite index cannot be read at all, moves it aside (``index.sqlite.damaged``) and
  rebuilds it from the files and the spec (``spec.json`` beside the index, or ``spec``).

Failed rows have no file; a rebuilt index loses them, and a resumed batch plans them again.
"""

from __future__ import annotations

import json
import os
import sqlite3
import time
from contextlib import nullcontext
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..errors import RolomaError
from .errors import IndexDamaged, LibraryError
from .files import (FILE_DAMAGED, FILE_MISSING, FILE_OK, FILE_UNVERIFIED, INDEX_NAME, file_digest, file_state,
                    read_spec_copy)
from .spec import BatchSpec, Instance, spec_from_dict
from .store import TRAJECTORY_DIR, IndexRow, LibraryStore

#: Suffix given to a damaged trajectory file or index moved aside.
DAMAGED_SUFFIX = ".damaged"


@dataclass
class CheckReport:
    """What :func:`check_library` found and did (ids by outcome).

    Attributes:
        directory: The library folder.
        rows: Rows in the index after the check.
        ok: Planned rows whose file matches its checksum.
        adopted: Format 1 rows whose valid file now has its checksum recorded.
        missing, damaged: Planned rows whose file was missing or damaged (rows dropped).
        restored: Rows restored from files that had none.
        rebuilt: The SQLite index was unreadable and was rebuilt (its error).
        repaired: Whether changes were written (False: a dry run).
    """

    directory: Path
    rows: int = 0
    ok: list[str] = field(default_factory=list)
    adopted: list[str] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    damaged: list[str] = field(default_factory=list)
    restored: list[str] = field(default_factory=list)
    rebuilt: str | None = None
    repaired: bool = True

    @property
    def clean(self) -> bool:
        """Nothing was wrong."""
        return not (self.missing or self.damaged or self.restored or self.adopted or self.rebuilt)

    def format(self) -> str:
        verb = "" if self.repaired else " (dry run: nothing changed)"
        intact = len(self.ok) + len(self.adopted) + len(self.restored)
        lines = [f"library {self.directory}: {self.rows} rows, {intact} planned files intact{verb}"]
        if self.rebuilt:
            lines.append(f"  index unreadable ({self.rebuilt}): rebuilt from the trajectory files")
        for label, ids in (("missing file (row dropped)", self.missing), ("damaged file (row dropped, file "
                           f"renamed *{DAMAGED_SUFFIX})", self.damaged), ("checksum recorded", self.adopted),
                           ("row restored from its file", self.restored)):
            if ids:
                shown = ", ".join(ids[:10]) + (f", ... ({len(ids) - 10} more)" if len(ids) > 10 else "")
                lines.append(f"  {label}: {len(ids)}: {shown}")
        if self.missing or self.damaged:
            lines.append("  run the batch again to plan the dropped instances")
        if self.clean:
            lines.append("  nothing to repair")
        return "\n".join(lines)


def _worst(certificate: dict) -> str | None:
    """``"name: value (tolerance t)"`` of the group furthest past (or nearest to) its tolerance."""
    viol = certificate.get("violations") or {}
    tol = certificate.get("tolerances") or {}
    default = float(certificate.get("tolerance", 1e-6))
    if not viol:
        return None
    name = max(viol, key=lambda k: float(viol[k]) / float(tol.get(k, default)))
    return f"{name}: {float(viol[name]):.3e} (tolerance {float(tol.get(name, default)):.0e})"


def row_from_file(inst: Instance, spec: BatchSpec, path: Path, relative: str) -> IndexRow:
    """The planned row of ``inst`` rebuilt from its trajectory file (raises
    :class:`LibraryError` if the file is not a valid trajectory of this instance)."""
    from ..trajectory import load_trajectory

    try:
        traj = load_trajectory(path)
    except RolomaError as exc:
        raise LibraryError(str(exc)) from None
    tags = {k: traj.extras.get(f"library/{k}") for k in ("instance_id", "spec_sha256")}
    if str(tags["instance_id"]) != inst.instance_id or str(tags["spec_sha256"]) != spec.sha256:
        raise LibraryError(f"{path} is not instance {inst.instance_id} of this spec (tags {tags})")
    rho = np.asarray(traj.extras.get(f"suf/{traj.hand_frame}/rho", np.full(0, np.nan)), dtype=float).ravel()
    ok = np.isfinite(rho)
    solver, cert = traj.solver, traj.certificate
    digest, size = file_digest(path)

    def number(key: str) -> float | None:
        value = solver.get(key)
        return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None

    iterations = solver.get("iterations")
    return IndexRow.for_instance(
        inst, "planned", solver_status=str(solver["status"]) if "status" in solver else None,
        iterations=iterations if isinstance(iterations, int) and not isinstance(iterations, bool) else None,
        certificate_passed=bool(cert.get("passed", traj.success)) and traj.success,
        certificate_worst=_worst(cert), suf_min_N=float(rho[ok].min()) if ok.any() else None,
        suf_mean_N=float(rho[ok].mean()) if ok.any() else None, suf_failed_knots=int((~ok).sum()), file=relative,
        solve_time_s=number("solve_time_s"), build_time_s=number("build_time_s"),
        finished_at=path.stat().st_mtime, file_sha256=digest, file_size=size,
    )


def _spec_of(directory: Path, spec: BatchSpec | None, meta_json: str | None) -> BatchSpec:
    """The library's spec: ``spec``, else the index's copy, else ``spec.json``."""
    if spec is not None:
        return spec
    data: dict | None = None
    if meta_json:
        data = {"spec": json.loads(meta_json)}
    data = data or read_spec_copy(directory)
    if data is None:
        raise LibraryError(f"{directory}: the spec is neither in the index nor in spec.json; give it with --spec")
    canonical = dict(data["spec"])
    canonical.pop("format", None)
    return spec_from_dict(canonical, name=str(data.get("name", directory.name)))


def _move_aside(path: Path) -> None:
    target = path.with_name(path.name + DAMAGED_SUFFIX)
    if target.exists():
        target = path.with_name(f"{path.name}{DAMAGED_SUFFIX}-{time.time_ns()}")
    os.replace(path, target)


def _read_index(directory: Path) -> tuple[str | None, dict[str, IndexRow] | None, str | None]:
    """(spec JSON, rows, error): the index read in full, or the error that stops it."""
    try:
        with LibraryStore.open(directory) as store:
            verdict = store._conn.execute("PRAGMA integrity_check").fetchone()
            if verdict is None or verdict[0] != "ok":
                return None, None, f"integrity_check: {verdict[0] if verdict else '?'}"
            return store.meta.get("spec_json"), store.rows(), None
    except IndexDamaged as exc:
        return None, None, f"{type(exc.cause).__name__}: {exc.cause}"
    except sqlite3.DatabaseError as exc:
        return None, None, f"{type(exc).__name__}: {exc}"


def check_library(directory: str | os.PathLike, spec: BatchSpec | None = None, repair: bool = True) -> CheckReport:
    """Check (and with ``repair``, repair) the library in ``directory``; see the module
    docstring. Takes the folder's write lock while repairing (a running batch makes it fail
    with :class:`~roloma.library.errors.LibraryBusy`)."""
    directory = Path(directory)
    report = CheckReport(directory, repaired=repair)
    index = directory / INDEX_NAME
    if not index.is_file() and not (directory / TRAJECTORY_DIR).is_dir():
        raise LibraryError(f"{directory} is not a behaviour library (no {INDEX_NAME}, no {TRAJECTORY_DIR}/)")
    spec_json, rows, error = _read_index(directory) if index.is_file() else (None, None, "no index file")
    spec = _spec_of(directory, spec, spec_json)
    if rows is None:
        report.rebuilt = error
        rows = {}
        if repair and index.is_file():
            for extra in (index, index.with_name(INDEX_NAME + "-journal"), index.with_name(INDEX_NAME + "-wal")):
                if extra.is_file():
                    _move_aside(extra)
    by_id = {inst.instance_id: inst for inst in spec.instances()}
    drop, put = [], []
    with LibraryStore.open_for_batch(directory, spec) if repair else nullcontext() as store:
        for row in rows.values():
            if row.status != "planned":
                continue
            path = directory / row.file if row.file else None
            state = file_state(path, row.file_sha256, row.file_size) if path is not None else FILE_MISSING
            if state == FILE_UNVERIFIED and path is not None and row.instance_id in by_id:
                try:
                    fresh = row_from_file(by_id[row.instance_id], spec, path, row.file)
                    put.append(replace(row, file_sha256=fresh.file_sha256, file_size=fresh.file_size))
                    report.adopted.append(row.instance_id)
                    continue
                except LibraryError:
                    state = FILE_DAMAGED
            if state == FILE_OK:
                report.ok.append(row.instance_id)
                continue
            drop.append(row.instance_id)
            (report.missing if state == FILE_MISSING else report.damaged).append(row.instance_id)
            if repair and state == FILE_DAMAGED and path is not None and path.is_file():
                _move_aside(path)
        for path in sorted((directory / TRAJECTORY_DIR).glob("*.h5")):
            iid = path.stem
            if iid in rows or iid not in by_id:
                continue
            try:
                put.append(row_from_file(by_id[iid], spec, path, f"{TRAJECTORY_DIR}/{path.name}"))
                report.restored.append(iid)
            except LibraryError:
                report.damaged.append(iid)
                if repair:
                    _move_aside(path)
        if repair:
            store.delete_rows(drop)
            store.insert_rows(put)
            report.rows = len(store.rows())
        else:
            report.rows = len(rows)
    return report
