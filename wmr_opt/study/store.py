"""The study store: ``OUT/store.sqlite`` in WAL mode, written by the driver alone.

One row per planned point (id, stage, parameters, status, result: JSON, its long lists of
numbers packed as binary, :mod:`wmr_opt.study.packing`); a finished point is
committed in its own transaction, so a driver killed at any moment loses nothing that
finished and a re-run computes only what is missing. The store remembers the hash of the
spec that wrote it and refuses another spec.
"""

from __future__ import annotations

import json
import logging
import sqlite3
import time
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from wmr_opt.errors import StudyError
from wmr_opt.study.packing import pack, unpack

logger = logging.getLogger(__name__)

STORE_NAME = "store.sqlite"
SCHEMA_VERSION = "1"
STATUSES = ("pending", "done", "failed")

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS points (
    id TEXT PRIMARY KEY,
    stage TEXT NOT NULL,
    seq INTEGER NOT NULL,
    params TEXT NOT NULL,
    status TEXT NOT NULL DEFAULT 'pending',
    result TEXT,
    error TEXT,
    attempts INTEGER NOT NULL DEFAULT 0,
    elapsed_s REAL,
    finished_at REAL
);
CREATE INDEX IF NOT EXISTS points_stage ON points(stage, seq);
"""


@dataclass(frozen=True)
class PointRecord:
    """One stored point."""

    id: str
    stage: str
    seq: int
    params: dict[str, Any]
    status: str
    result: dict[str, Any] | None
    error: str | None
    attempts: int
    elapsed_s: float | None


def _record(row: tuple) -> PointRecord:
    """A ``points`` row (id, stage, seq, params, status, result, error, attempts, elapsed_s)."""
    return PointRecord(row[0], row[1], row[2], json.loads(row[3]), row[4],
                       unpack(json.loads(row[5])) if row[5] is not None else None, row[6],
                       row[7], row[8])


def _json(value: object) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=True)


class StudyStore:
    """An open study store.

    Parameters
    ----------
    out_dir : path
        The study's output folder (created); the database is ``out_dir/store.sqlite``.
    spec_hash : str, optional
        Hash of the spec about to write. A store written by another spec raises
        :class:`StudyError` unless ``fresh`` (which starts the store anew).
    spec : dict, optional
        The resolved spec, stored for the report.
    code_version : str, optional
        Stored with the spec.
    fresh : bool
        Delete any existing store first.
    """

    def __init__(self, out_dir: str | Path, spec_hash: str | None = None,
                 spec: dict[str, Any] | None = None, code_version: str | None = None,
                 fresh: bool = False) -> None:
        self.out_dir = Path(out_dir)
        self.path = self.out_dir / STORE_NAME
        self._shared: dict[tuple, PointRecord] | None = None  # see shared_reads
        if spec_hash is None and not self.path.exists():
            raise StudyError(f"{self.path}: no study store here (run 'wmr-opt study run' "
                             "first)")
        self.out_dir.mkdir(parents=True, exist_ok=True)
        if fresh:
            for suffix in ("", "-wal", "-shm"):
                Path(str(self.path) + suffix).unlink(missing_ok=True)
        try:
            self.db = sqlite3.connect(self.path, timeout=30.0, isolation_level=None)
            self.db.execute("PRAGMA journal_mode=WAL")
            self.db.execute("PRAGMA synchronous=NORMAL")
            self.db.executescript(_SCHEMA)
        except sqlite3.DatabaseError as err:
            raise StudyError(f"{self.path}: not a readable study store ({err})") from None
        meta = self.meta()
        if spec_hash is not None:
            stored = meta.get("spec_hash")
            if stored is None:
                self._set_meta({"schema": SCHEMA_VERSION, "spec_hash": spec_hash,
                                "spec": _json(spec or {}), "code_version": code_version or "",
                                "created_at": str(time.time())})
            elif stored != spec_hash:
                name = json.loads(meta.get("spec", "{}")).get("study", {}).get("name", "?")
                raise StudyError(
                    f"{self.path}: written by another spec (study '{name}', hash "
                    f"{stored[:12]}; this spec is {spec_hash[:12]}); use --fresh to start "
                    "anew or choose another --out")
            else:
                self._discard_other_version(meta.get("code_version", ""), code_version)
                self._set_meta({"code_version": code_version or meta.get("code_version", "")})

    def _discard_other_version(self, stored: str, current: str | None) -> None:
        """Drop the points of another code version: their ids can never be planned again.

        A point's id includes the code version, so after a code change every point is
        planned anew; the old ones would otherwise be counted beside the new (a Monte
        Carlo would count its samples twice).
        """
        if not current or not stored or stored == current:
            return
        n = self.db.execute("SELECT COUNT(*) FROM points").fetchone()[0]
        if n:
            logger.warning("%s: the code changed since this store was written (%s, now %s): "
                           "its %d point(s) are discarded and computed again", self.path,
                           stored, current, n)
            self.db.execute("DELETE FROM points")
        self.db.execute("DELETE FROM meta WHERE key LIKE 'stopped:%'")

    def close(self) -> None:
        """Close the database."""
        self.db.close()

    def __enter__(self) -> StudyStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _set_meta(self, values: dict[str, str]) -> None:
        with self._transaction():
            self.db.executemany("INSERT OR REPLACE INTO meta(key, value) VALUES (?, ?)",
                                list(values.items()))

    def meta(self) -> dict[str, str]:
        """All metadata (spec hash, resolved spec JSON, code version, ...)."""
        return dict(self.db.execute("SELECT key, value FROM meta").fetchall())

    def spec(self) -> dict[str, Any]:
        """The resolved spec that wrote the store."""
        return json.loads(self.meta().get("spec", "{}"))

    class _Tx:
        def __init__(self, db: sqlite3.Connection) -> None:
            self.db = db

        def __enter__(self) -> None:
            self.db.execute("BEGIN IMMEDIATE")

        def __exit__(self, exc_type: object, *rest: object) -> None:
            self.db.execute("COMMIT" if exc_type is None else "ROLLBACK")

    def _transaction(self) -> StudyStore._Tx:
        return StudyStore._Tx(self.db)

    def register(self, stage: str, points: Iterable[tuple[str, dict[str, Any]]]) -> int:
        """Add planned points (id, params) of a stage; existing ids are kept as they are.

        Returns the number of new points.
        """
        rows = [(pid, stage, seq, _json(params)) for seq, (pid, params) in enumerate(points)]
        with self._transaction():
            before = self.db.total_changes
            self.db.executemany("INSERT OR IGNORE INTO points(id, stage, seq, params) "
                                "VALUES (?, ?, ?, ?)", rows)
            return self.db.total_changes - before

    def commit_result(self, point_id: str, result: dict[str, Any], elapsed_s: float) -> None:
        """Record a finished point (one transaction)."""
        with self._transaction():
            self.db.execute("UPDATE points SET status='done', result=?, error=NULL, "
                            "attempts=attempts+1, elapsed_s=?, finished_at=? WHERE id=?",
                            (_json(pack(result)), elapsed_s, time.time(), point_id))

    def commit_failure(self, point_id: str, error: str) -> None:
        """Record a point whose evaluation raised; it is retried on the next run."""
        with self._transaction():
            self.db.execute("UPDATE points SET status='failed', error=?, attempts=attempts+1, "
                            "finished_at=? WHERE id=?", (error[:4000], time.time(), point_id))

    @contextmanager
    def shared_reads(self) -> Iterator[None]:
        """Within the block, :meth:`points` decodes each stored row once.

        Analysing and reporting a large Monte Carlo study read the same results several
        times, and decoding their JSON was most of the time (2.6 s per read of 293
        chunks of 1024 samples). Inside the block a row read again, unchanged (the same
        id, status and attempt count: every commit counts an attempt), is the record
        decoded before, the *same* objects: for read-only use.
        """
        self._shared = {}
        try:
            yield
        finally:
            self._shared = None

    def _records(self, where: str, args: tuple) -> Iterator[PointRecord]:
        shared = self._shared
        if shared is None:
            cur = self.db.execute("SELECT id, stage, seq, params, status, result, error, "
                                  f"attempts, elapsed_s FROM points WHERE {where} "
                                  "ORDER BY stage, seq", args)
            for row in cur:
                yield _record(row)
            return
        cur = self.db.execute(f"SELECT id, status, attempts FROM points WHERE {where} "
                              "ORDER BY stage, seq", args)
        for key in cur.fetchall():
            if key not in shared:
                row = self.db.execute("SELECT id, stage, seq, params, status, result, error, "
                                      "attempts, elapsed_s FROM points WHERE id = ?",
                                      (key[0],)).fetchone()
                shared[key] = _record(row)
            yield shared[key]

    def points(self, stage: str | None = None, status: str | None = None) -> list[PointRecord]:
        """Stored points, optionally of one stage and/or status, in plan order."""
        clauses, args = [], []
        if stage is not None:
            clauses.append("stage = ?")
            args.append(stage)
        if status is not None:
            clauses.append("status = ?")
            args.append(status)
        return list(self._records(" AND ".join(clauses) or "1", tuple(args)))

    def todo(self, ids: Iterable[str]) -> list[str]:
        """Of ``ids``, those not done yet (pending or failed), in the given order."""
        ids = list(ids)
        done = {r[0] for r in self.db.execute("SELECT id FROM points WHERE status='done'")}
        return [i for i in ids if i not in done]

    def sample_counts(self, stage: str) -> tuple[int, int]:
        """``(samples, failed samples)`` over the finished points of ``stage``.

        Read from each result's ``summary`` (``samples``, ``failed_samples``) inside
        SQLite, without loading the results into Python (their ``NaN`` and ``Infinity``,
        either sign, which SQLite's JSON does not take, read as null).
        """
        clean = ("replace(replace(replace(result, '-Infinity', 'null'), 'Infinity', 'null'), "
                 "'NaN', 'null')")
        row = self.db.execute(
            f"SELECT COALESCE(SUM(json_extract({clean}, '$.summary.samples')), 0), "
            f"COALESCE(SUM(json_extract({clean}, '$.summary.failed_samples')), 0) "
            "FROM points WHERE stage = ? AND status = 'done'", (stage,)).fetchone()
        return int(row[0]), int(row[1])

    def done_params(self, stage: str) -> list[dict[str, Any]]:
        """The parameters of the finished points of ``stage``, in plan order (no results)."""
        cur = self.db.execute("SELECT params FROM points WHERE stage = ? AND status = 'done' "
                              "ORDER BY seq", (stage,))
        return [json.loads(row[0]) for row in cur]

    def stop_stage(self, stage: str, record: dict[str, Any]) -> int:
        """Stop ``stage`` early: keep ``record`` and drop its points not done (one transaction).

        Returns the number of points dropped; :meth:`stop_record` gives ``record`` back.
        """
        with self._transaction():
            self.db.execute("INSERT OR REPLACE INTO meta(key, value) VALUES (?, ?)",
                            (f"stopped:{stage}", _json(record)))
            before = self.db.total_changes
            self.db.execute("DELETE FROM points WHERE stage = ? AND status != 'done'",
                            (stage,))
            return self.db.total_changes - before

    def stop_record(self, stage: str) -> dict[str, Any] | None:
        """What :meth:`stop_stage` kept for ``stage``, or None if it was not stopped."""
        text = self.meta().get(f"stopped:{stage}")
        return None if text is None else json.loads(text)

    def stage_counts(self) -> dict[str, dict[str, int]]:
        """Per registered stage: point counts by status (``done``, ``failed``, ``pending``)."""
        out: dict[str, dict[str, int]] = {}
        for stage, status, count in self.db.execute(
                "SELECT stage, status, COUNT(*) FROM points GROUP BY stage, status"):
            out.setdefault(stage, {s: 0 for s in STATUSES})[status] = int(count)
        return out

    def status(self) -> dict[str, int]:
        """Counts: ``total``, ``done``, ``failed``, ``pending``."""
        counts = dict(self.db.execute("SELECT status, COUNT(*) FROM points GROUP BY status")
                      .fetchall())
        out = {s: int(counts.get(s, 0)) for s in STATUSES}
        return {"total": sum(out.values()), "done": out["done"], "failed": out["failed"],
                "pending": out["pending"]}

