"""The library store: one folder per library, an SQLite index and one HDF5 file per behaviour.

Layout::

    <dir>/index.sqlite               the index (SQLite 3, Python's sqlite3): tables below
    <dir>/trajectories/<id>.h5       one file per planned instance (schema: roloma.trajectory)
    <dir>/.lock                      flock-ed by the one process that writes (the batch client)

Table ``meta`` (``key``, ``value`` text): ``format`` (2), ``spec_sha256``, ``spec_json`` (the
spec's canonical form), ``spec_name``, ``created_at`` (UTC, ISO 8601), ``roloma_version``.
The spec's canonical form is also written to ``<dir>/spec.json``, so that a damaged index can
be rebuilt from the files (:mod:`.integrity`, ``roloma library check``).

Table ``instances``, one row per instance that finished (primary key ``instance_id``): the
fields of :class:`IndexRow`. Timing and provenance columns (:data:`TIMING_COLUMNS`) differ
between runs; every other column is a function of the spec and the instance.

Write order (:meth:`LibraryStore.commit`): the trajectory file is written to a temporary
file, renamed into place and synced, then the row is committed in one transaction, with the
file's SHA-256 and size. A crash or Ctrl-C at any point leaves either no row (the instance is
planned again on resume and its file overwritten) or a row whose file is complete.

Files are not trusted over the index: :meth:`LibraryStore.file_status` compares a planned
row's file with its recorded size and SHA-256, a resumed batch plans rows whose file is
missing or damaged again, queries skip them and ``library info`` counts them. Format 1
libraries (no checksum columns) stay readable: their columns read as NULL (the file is then
only checked to exist) until a batch or ``library check`` migrates them to format 2.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import sqlite3
from collections.abc import Iterator
from dataclasses import astuple, dataclass, fields, replace
from pathlib import Path
from typing import Any

from .errors import LibraryError, SpecMismatch
from .files import (FILE_MISSING, FILE_OK, FILE_UNVERIFIED, INDEX_NAME, _lock, _unlock, file_digest, file_state,
                    sqlite_errors, write_spec_copy)
from .spec import BatchSpec, Instance

TRAJECTORY_DIR = "trajectories"
LOCK_NAME = ".lock"

#: Version of the store's layout; a newer store is refused. Format 2 added the columns
#: ``file_sha256`` and ``file_size`` (:data:`ADDED_COLUMNS`).
STORE_FORMAT = 2

#: Columns added after format 1, with their SQL types (read as NULL from older indexes).
ADDED_COLUMNS = {"file_sha256": "TEXT", "file_size": "INTEGER"}


#: Row statuses: ``planned`` (solver converged and the certificate passed) or ``failed``.
STATUSES = ("planned", "failed")

#: Columns that depend on the run (times, which worker, the file's bytes, which hold the
#: solver's times), not on the instance.
TIMING_COLUMNS = ("solve_time_s", "build_time_s", "wall_time_s", "worker", "finished_at", "file_sha256",
                  "file_size")


@dataclass(frozen=True)
class IndexRow:
    """One finished instance in the index.

    Attributes:
        instance_id, ordinal: The instance's id and position in the spec.
        base_x_m, base_y_m, base_yaw_deg: Base pose relative to the task object [m, m, deg].
        params_json: The varying preset parameters (JSON object, keys sorted).
        status: ``planned`` or ``failed``.
        failure_reason: Why it failed (None if planned).
        solver_status, iterations: IPOPT's return status and iteration count.
        certificate_passed: The Pinocchio re-check's verdict.
        certificate_worst: The group with the largest violation relative to its tolerance,
            ``"name: value (tolerance t)"``.
        suf_min_N, suf_mean_N: Smallest and mean SUF over the knots at the hand [N] (planned
            rows; knots whose SOCP failed are left out and counted in ``suf_failed_knots``).
        file: Trajectory file relative to the library folder (planned rows only).
        solve_time_s, build_time_s: IPOPT solve and problem build times [s].
        wall_time_s: Worker time for the whole instance (plan, certify, SUF) [s].
        worker: ``host:pid`` of the process that planned it.
        finished_at: Unix time [s] when the worker finished.
        file_sha256, file_size: SHA-256 (hex) and size [bytes] of the trajectory file, set
            by :meth:`LibraryStore.commit` (None in format 1 libraries).
    """

    instance_id: str
    ordinal: int
    base_x_m: float
    base_y_m: float
    base_yaw_deg: float
    params_json: str
    status: str
    failure_reason: str | None = None
    solver_status: str | None = None
    iterations: int | None = None
    certificate_passed: bool | None = None
    certificate_worst: str | None = None
    suf_min_N: float | None = None
    suf_mean_N: float | None = None
    suf_failed_knots: int | None = None
    file: str | None = None
    solve_time_s: float | None = None
    build_time_s: float | None = None
    wall_time_s: float | None = None
    worker: str | None = None
    finished_at: float | None = None
    file_sha256: str | None = None
    file_size: int | None = None

    @property
    def params(self) -> dict[str, float]:
        return json.loads(self.params_json)

    def without_timing(self) -> dict[str, Any]:
        """The row's columns less :data:`TIMING_COLUMNS` (what a re-run must reproduce)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name not in TIMING_COLUMNS}

    @classmethod
    def for_instance(cls, inst: Instance, status: str, **values: Any) -> IndexRow:
        if status not in STATUSES:
            raise LibraryError(f"row status must be one of {STATUSES}, got {status!r}")
        return cls(instance_id=inst.instance_id, ordinal=inst.ordinal, base_x_m=inst.base_x_m,
                   base_y_m=inst.base_y_m, base_yaw_deg=inst.base_yaw_deg,
                   params_json=json.dumps(inst.params_dict, sort_keys=True), status=status, **values)


_SQL_TYPES = {"str": "TEXT", "int": "INTEGER", "float": "REAL", "bool": "INTEGER"}
COLUMNS: tuple[str, ...] = tuple(f.name for f in fields(IndexRow))


def _column_sql(f) -> str:  # noqa: ANN001 - dataclasses.Field
    base = str(f.type).split("|")[0].strip()
    sql = f"{f.name} {_SQL_TYPES[base]}"
    if f.name == "instance_id":
        return sql + " PRIMARY KEY"
    if f.name == "status":
        return sql + " NOT NULL CHECK (status IN ('planned', 'failed'))"
    return sql + (" NOT NULL" if "None" not in str(f.type) else "")


_SCHEMA = (
    "CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);\n"
    f"CREATE TABLE IF NOT EXISTS instances ({', '.join(_column_sql(f) for f in fields(IndexRow))});\n"
)


def _row_from_sql(values: tuple) -> IndexRow:
    d = dict(zip(COLUMNS, values, strict=True))
    if d["certificate_passed"] is not None:
        d["certificate_passed"] = bool(d["certificate_passed"])
    return IndexRow(**d)


def _readonly_uri(path: Path) -> str:
    return path.resolve().as_uri() + "?mode=ro"


class LibraryStore:
    """A library folder: its index and trajectory files. Open it with :meth:`open` (read)
    or :meth:`open_for_batch` (write: takes the folder's lock, checks the spec's hash)."""

    def __init__(self, directory: Path, conn: sqlite3.Connection, lock_fd: int | None = None) -> None:
        self.directory = directory
        self._conn = conn
        self._lock_fd = lock_fd
        try:
            with sqlite_errors(directory):
                self.meta: dict[str, str] = dict(conn.execute("SELECT key, value FROM meta").fetchall())
                present = {r[1] for r in conn.execute("PRAGMA table_info(instances)")}
        except BaseException:
            self.close()
            raise
        fmt = self.meta.get("format", str(STORE_FORMAT))
        if not fmt.isdigit() or int(fmt) > STORE_FORMAT:
            self.close()
            raise LibraryError(f"{directory} has store format {fmt!r}; this roloma reads up to {STORE_FORMAT}")
        # a format 1 index lacks the added columns: select NULL in their place
        self._select = ", ".join(c if c in present or c not in ADDED_COLUMNS else f"NULL AS {c}" for c in COLUMNS)

    # ------------------------------------------------------------------ opening
    @classmethod
    def open(cls, directory: str | os.PathLike) -> LibraryStore:
        """Open an existing library read-only."""
        directory = Path(directory)
        index = directory / INDEX_NAME
        if not index.is_file():
            raise LibraryError(f"{directory} is not a behaviour library (no {INDEX_NAME})")
        return cls(directory, sqlite3.connect(_readonly_uri(index), uri=True, timeout=30.0))

    @classmethod
    def open_for_batch(cls, directory: str | os.PathLike, spec: BatchSpec) -> LibraryStore:
        """Create or reopen the library of ``spec`` in ``directory`` for writing.

        Raises:
            LibraryBusy: Another process is writing to the folder.
            SpecMismatch: The folder holds a library of another spec.
        """
        directory = Path(directory)
        (directory / TRAJECTORY_DIR).mkdir(parents=True, exist_ok=True)
        lock_fd = _lock(directory / LOCK_NAME)
        try:
            conn = sqlite3.connect(directory / INDEX_NAME, timeout=30.0)
            with sqlite_errors(directory):
                meta = _create_or_migrate(conn, spec)
            if meta.get("spec_sha256") != spec.sha256:
                conn.close()
                raise SpecMismatch(
                    f"{directory} holds the library of another spec ({meta.get('spec_name', '?')!r}, spec "
                    f"sha256 {meta.get('spec_sha256', '?')[:12]}..., created {meta.get('created_at', '?')}); "
                    f"spec {spec.name!r} hashes to {spec.sha256[:12]}.... Give another output folder, or "
                    f"delete {directory} to start over"
                )
            for tmp in (directory / TRAJECTORY_DIR).glob(".*.tmp"):  # a killed writer's leftovers
                tmp.unlink()
            write_spec_copy(directory, meta)
            return cls(directory, conn, lock_fd)
        except BaseException:
            _unlock(lock_fd)
            raise

    def close(self) -> None:
        self._conn.close()
        if self._lock_fd is not None:
            _unlock(self._lock_fd)
            self._lock_fd = None

    def __enter__(self) -> LibraryStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ reading
    @property
    def spec_sha256(self) -> str:
        return self.meta.get("spec_sha256", "")

    @property
    def spec_dict(self) -> dict[str, Any]:
        return json.loads(self.meta.get("spec_json", "{}"))

    def rows(self) -> dict[str, IndexRow]:
        """Every row by instance id, in spec order."""
        with sqlite_errors(self.directory):
            cur = self._conn.execute(f"SELECT {self._select} FROM instances ORDER BY ordinal")
            return {r[0]: _row_from_sql(r) for r in cur}

    def iter_rows(self) -> Iterator[IndexRow]:
        yield from self.rows().values()

    def row(self, instance_id: str) -> IndexRow | None:
        with sqlite_errors(self.directory):
            r = self._conn.execute(f"SELECT {self._select} FROM instances WHERE instance_id = ?",
                                   (instance_id,)).fetchone()
        return None if r is None else _row_from_sql(r)

    def certified(self, columns: tuple[str, ...]) -> list[tuple]:
        """``columns`` of the certified rows (planned, certificate passed), in spec order."""
        for c in columns:
            if c not in COLUMNS:
                raise LibraryError(f"unknown index column {c!r}; columns are: {', '.join(COLUMNS)}")
        select = dict(zip(COLUMNS, self._select.split(", "), strict=True))
        with sqlite_errors(self.directory):
            return self._conn.execute(
                f"SELECT {', '.join(select[c] for c in columns)} FROM instances "
                "WHERE status = 'planned' AND certificate_passed = 1 ORDER BY ordinal"
            ).fetchall()

    def counts(self) -> dict[str, int]:
        """Rows per status."""
        out = dict.fromkeys(STATUSES, 0)
        with sqlite_errors(self.directory):
            out.update(dict(self._conn.execute("SELECT status, COUNT(*) FROM instances GROUP BY status").fetchall()))
        return out

    def trajectory_path(self, instance_id: str) -> Path:
        return self.directory / TRAJECTORY_DIR / f"{instance_id}.h5"

    def file_status(self, row: IndexRow) -> str:
        """A planned row's file against the index: :data:`FILE_OK` (size and SHA-256 as
        recorded), :data:`FILE_UNVERIFIED` (present; a format 1 row records no checksum),
        :data:`FILE_MISSING` or :data:`FILE_DAMAGED` (truncated, changed, unreadable)."""
        if row.file is None:
            return FILE_MISSING
        return file_state(self.directory / row.file, row.file_sha256, row.file_size)

    def is_recorded(self, row: IndexRow | None) -> bool:
        """A row that counts as done: failed, or planned with its file intact
        (:meth:`file_status` ``ok`` or ``unverified``)."""
        if row is None:
            return False
        return row.status == "failed" or self.file_status(row) in (FILE_OK, FILE_UNVERIFIED)

    # ------------------------------------------------------------------ writing
    def commit(self, row: IndexRow, trajectory: Any = None) -> None:
        """Write ``trajectory`` (a :class:`roloma.trajectory.Trajectory`, for planned rows)
        atomically to ``row.file``, sync it, then commit ``row`` (replacing an older row)."""
        if self._lock_fd is None:
            raise LibraryError(f"{self.directory} was opened read-only")
        stale = self.trajectory_path(row.instance_id)
        if stale.exists():  # from a run that died between the file and the row: not merged into
            stale.unlink()
        if row.status == "planned":
            if trajectory is None or row.file is None:
                raise LibraryError(f"planned row {row.instance_id} needs a trajectory and a file name")
            from ..trajectory import save_trajectory

            path = save_trajectory(trajectory, self.directory / row.file)  # synced before and after the rename
            digest, size = file_digest(path)
            row = replace(row, file_sha256=digest, file_size=size)
        self.insert_rows([row])

    def insert_rows(self, rows: list[IndexRow]) -> None:
        """Commit ``rows`` in one transaction, replacing older rows of the same ids, without
        writing files (those of planned rows must be in place already; synthetic libraries
        and imports use this, :meth:`commit` writes the file first)."""
        if self._lock_fd is None:
            raise LibraryError(f"{self.directory} was opened read-only")
        placeholders = ", ".join("?" for _ in COLUMNS)
        with sqlite_errors(self.directory), self._conn:
            self._conn.executemany(f"INSERT OR REPLACE INTO instances ({', '.join(COLUMNS)}) VALUES ({placeholders})",
                                   [astuple(r) for r in rows])

    def delete_rows(self, instance_ids: list[str]) -> None:
        """Remove the rows of ``instance_ids`` (their instances are planned again on resume)."""
        if self._lock_fd is None:
            raise LibraryError(f"{self.directory} was opened read-only")
        with sqlite_errors(self.directory), self._conn:
            self._conn.executemany("DELETE FROM instances WHERE instance_id = ?", [(i,) for i in instance_ids])


def _create_or_migrate(conn: sqlite3.Connection, spec: BatchSpec) -> dict[str, str]:
    """Create the tables (a new folder) or add the columns of later formats (an older index);
    returns the meta table."""
    with conn:
        conn.executescript(_SCHEMA)
    meta = dict(conn.execute("SELECT key, value FROM meta").fetchall())
    if not meta:
        from .._version import __version__

        meta = {"format": str(STORE_FORMAT), "spec_sha256": spec.sha256,
                "spec_json": json.dumps(spec.as_dict(), sort_keys=True), "spec_name": spec.name,
                "created_at": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
                "roloma_version": __version__}
        with conn:
            conn.executemany("INSERT INTO meta (key, value) VALUES (?, ?)", list(meta.items()))
        return meta
    if meta.get("spec_sha256") == spec.sha256 and meta.get("format") != str(STORE_FORMAT):
        migrate(conn)
        meta["format"] = str(STORE_FORMAT)
    return meta


def migrate(conn: sqlite3.Connection) -> None:
    """Bring an older index to :data:`STORE_FORMAT` (adds :data:`ADDED_COLUMNS`)."""
    present = {r[1] for r in conn.execute("PRAGMA table_info(instances)")}
    with conn:
        for name, sql_type in ADDED_COLUMNS.items():
            if name not in present:
                conn.execute(f"ALTER TABLE instances ADD COLUMN {name} {sql_type}")
        conn.execute("INSERT OR REPLACE INTO meta (key, value) VALUES ('format', ?)", (str(STORE_FORMAT),))


def is_recorded(directory: str | os.PathLike, spec_sha256: str, instance_id: str, failed_counts: bool = True) -> bool:
    """Whether ``directory`` (if this process can see it) already records ``instance_id`` of
    the library with ``spec_sha256`` (as planned, or as failed if ``failed_counts``); False
    when the folder or index is not reachable."""
    index = Path(directory) / INDEX_NAME
    if not index.is_file():
        return False
    try:
        store = LibraryStore(Path(directory), sqlite3.connect(_readonly_uri(index), uri=True, timeout=5.0))
    except (sqlite3.Error, LibraryError):  # locked, being created or damaged: plan it; the client dedupes
        return False
    with store:
        try:
            row = store.row(instance_id)
        except LibraryError:
            return False
        if row is not None and row.status == "failed" and not failed_counts:
            return False
        return store.spec_sha256 == spec_sha256 and store.is_recorded(row)
