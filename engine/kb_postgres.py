"""The KB on PostgreSQL (psycopg 3): the same documents, outbox, status, ops log, trust, meta
and builder lease as the SQLite KB (``engine.kb``), in a server database that several API
processes and workers on several hosts share (docs/deploy.md).

Why the same tables and not a new design: the conformance suite (tests/test_kb_conformance.py)
proves both equal method by method, and the builder's order (``applied_order``) stays the one
truth a replay follows. Concurrent submitters each write a document with its outbox row in one
transaction (``INSERT ... ON CONFLICT DO NOTHING``: a resubmission is a no-op); exactly one
builder marks documents, fenced by the lease row read ``FOR UPDATE`` in the very transaction
that records an application, so a builder that lost the lease never records one.
"""

from __future__ import annotations

import hmac
import os
import secrets
import threading
import time
import weakref
from collections.abc import Callable, Iterator
from contextlib import contextmanager, nullcontext
from pathlib import Path
from typing import Any

import orjson
import psycopg
from psycopg.pq import TransactionStatus

from engine import lease as _lease
from engine.books import BookDB
from engine.books_postgres import SCHEMA_LOCK, PostgresBookDB, connect, redact
from engine.kb import (
    SEAL,
    Document,
    Encoded,
    Submitted,
    _digest,
    body_text,
    canonical_json,
    seal_of,
    stored_text,
)
from engine.lease import BuilderBusy, Lease, LeaseLost
from engine.oplog import OpRecord, parse_op
from engine.oplog import to_json as ops_json

SCHEMA = """
CREATE TABLE IF NOT EXISTS documents (
    seq BIGSERIAL PRIMARY KEY, id TEXT NOT NULL UNIQUE, kind TEXT NOT NULL,
    source TEXT NOT NULL, received_at DOUBLE PRECISION NOT NULL, meta TEXT NOT NULL,
    body TEXT NOT NULL, original TEXT);
CREATE TABLE IF NOT EXISTS status (
    id TEXT PRIMARY KEY REFERENCES documents(id), status TEXT NOT NULL, reason TEXT,
    updated_at DOUBLE PRECISION NOT NULL, applied_order BIGINT UNIQUE);
CREATE TABLE IF NOT EXISTS outbox (
    seq BIGSERIAL PRIMARY KEY, id TEXT NOT NULL UNIQUE REFERENCES documents(id));
CREATE TABLE IF NOT EXISTS ops (
    seq BIGSERIAL PRIMARY KEY, doc_id TEXT NOT NULL, at DOUBLE PRECISION NOT NULL,
    ops TEXT NOT NULL);
CREATE INDEX IF NOT EXISTS ops_doc ON ops(doc_id);
CREATE TABLE IF NOT EXISTS source_trust (
    source TEXT PRIMARY KEY, trust DOUBLE PRECISION NOT NULL CHECK (trust >= 0 AND trust <= 1));
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS seal_key (id INTEGER PRIMARY KEY CHECK (id = 1), key BYTEA NOT NULL);
CREATE TABLE IF NOT EXISTS builder_lease (
    name TEXT PRIMARY KEY, holder TEXT NOT NULL, host TEXT NOT NULL, pid INTEGER NOT NULL,
    acquired_at DOUBLE PRECISION NOT NULL, heartbeat_at DOUBLE PRECISION NOT NULL,
    expires_at DOUBLE PRECISION NOT NULL);
ALTER TABLE builder_lease ADD COLUMN IF NOT EXISTS backend INTEGER NOT NULL DEFAULT 0;
INSERT INTO builder_lease VALUES ('builder', '', '', 0, 0, 0, 0, 0) ON CONFLICT DO NOTHING;
"""
LOCAL_FILE = "kb.local.sqlite"
# mark_applied in one statement (one round trip inside the fenced transaction): dequeue, the
# next applied order, the status, and the ops row when there are operations.
_APPLY = (
    "WITH o AS (DELETE FROM outbox WHERE id = %s RETURNING id), "
    "u AS (UPDATE status SET status = 'applied', reason = NULL, updated_at = %s, "
    "applied_order = (SELECT COALESCE(MAX(applied_order), 0) + 1 FROM status) "
    "WHERE id IN (SELECT id FROM o) RETURNING id), "
    "x AS (INSERT INTO ops (doc_id, at, ops) SELECT u.id, %s, t.ops FROM u, "
    "(SELECT %s::text AS ops) t WHERE t.ops IS NOT NULL) "
    "SELECT COUNT(*) FROM u"
)
_FENCE = ("BEGIN; "
          "SELECT holder FROM builder_lease WHERE name = 'builder' FOR UPDATE")
_NOW = "extract(epoch FROM clock_timestamp())::float8"  # the server's clock (epoch seconds)
_SUBMIT = (
    "WITH d AS (INSERT INTO documents (id, kind, source, received_at, meta, body, original) "
    "VALUES (%s, %s, %s, %s, %s, %s, %s) ON CONFLICT (id) DO NOTHING RETURNING id), "
    "s AS (INSERT INTO status (id, status, updated_at) SELECT id, 'queued', %s FROM d), "
    "o AS (INSERT INTO outbox (id) SELECT id FROM d) SELECT COUNT(*) FROM d"
)


class PostgresKB:
    """A KB in a PostgreSQL database; the public methods are those of ``engine.kb.KB``.

    One connection and a lock per object (safe between threads); a second connection renews
    the builder lease. The review books are tables of this database too (``open_books``).
    ``path``: where an older version kept the definitions and holds on this host."""

    def __init__(self, url: str, *, data_dir: Path, lease_s: float = _lease.DEFAULT_TTL_S
                 ) -> None:
        self.url = url
        self.path = Path(data_dir) / LOCAL_FILE
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.lease_s = lease_s
        self.holder = _lease.new_holder_id()
        self._holding = False
        self._heartbeat: _Heartbeat | None = None
        self._lock = threading.RLock()
        self._connection = connect(url)
        self._closed = False
        _lease.register(self.holder)
        weakref.finalize(self, _lease.forget, self.holder)
        with self._db.transaction():
            self._db.execute("SELECT pg_advisory_xact_lock(%s)", (SCHEMA_LOCK,))
            self._db.execute(SCHEMA)
            self._db.execute("INSERT INTO seal_key (id, key) VALUES (1, %s) ON CONFLICT DO "
                             "NOTHING", (secrets.token_bytes(32),))
        self._seal_key = bytes(self._one("SELECT key FROM seal_key"))

    def __repr__(self) -> str:
        return f"PostgresKB({redact(self.url)})"

    def open_books(self, sqlite_file: str | None = None) -> BookDB:
        """A connection of its own for a review book (engine.books), in this database; the
        book's file in the data dir, where an older version kept it, is its ``legacy``."""
        return PostgresBookDB(self.url, legacy=self.path if sqlite_file is None else
                              self.path.with_name(sqlite_file))

    def close(self) -> None:
        with self._lock:
            if self._holding:
                try:
                    self.release_builder()
                except psycopg.Error:  # closing anyway: the lease expires by itself
                    pass
            _lease.forget(self.holder)
            self._closed = True
            self._connection.close()

    @property
    def _db(self) -> psycopg.Connection:
        """The connection, opened again when the server dropped it (a restart, a fail-over
        of the database): a replica goes on serving instead of failing every request."""
        if self._connection.broken and not self._closed:
            self._connection = connect(self.url)
        return self._connection

    def _again(self, exc: psycopg.OperationalError) -> None:
        """Whether a failed statement may run once more on a new connection: only when the
        connection broke (callers retry only what is safe to repeat: reads, submits)."""
        if not self._connection.broken or self._closed:
            raise exc

    # -- the builder lease ----------------------------------------------------------------
    def _read_lease(self, db: psycopg.Connection, *, lock: bool = False) -> Lease | None:
        return self._lease_and_now(db, lock=lock)[0]

    def _lease_and_now(self, db: psycopg.Connection, *, lock: bool = False
                       ) -> tuple[Lease | None, float]:
        """The lease row and the database server's clock. Why the server's: hosts' clocks
        differ, and a host whose clock runs ahead would see a live builder's lease expired."""
        row = db.execute(
            f"SELECT holder, host, pid, acquired_at, heartbeat_at, expires_at, {_NOW}, "
            "EXISTS (SELECT 1 FROM pg_stat_activity a WHERE a.pid = l.backend) "
            "FROM builder_lease l WHERE name = 'builder'" + (" FOR UPDATE OF l" if lock else "")
        ).fetchone()
        now, session_alive = row[6], row[7]
        if row[0] == "":
            return None, now
        lease = Lease(*row[:6], mine=row[0] == self.holder)
        if not lease.mine and not session_alive:
            # The holder's database session is gone (its process died, on any host): free
            # at once, as a dead pid on this host is, not after the lease's ttl.
            lease = Lease(*row[:5], expires_at=min(row[5], now), mine=False)
        return lease, now

    def _acquire(self, db: psycopg.Connection) -> Lease:
        """Take or renew the lease in the caller's transaction (the row locked first, so of
        two processes that try at once, one gets it)."""
        current, now = self._lease_and_now(db, lock=True)
        if current is not None and not current.mine and not _lease.is_free(current, now):
            return current
        since = current.acquired_at if current is not None and current.mine else now
        db.execute("UPDATE builder_lease SET holder=%s, host=%s, pid=%s, acquired_at=%s, "
                   "heartbeat_at=%s, expires_at=%s, backend=pg_backend_pid() "
                   "WHERE name='builder'",
                   (self.holder, _lease.HOST, os.getpid(), since, now, now + self.lease_s))
        return Lease(self.holder, _lease.HOST, os.getpid(), since, now,
                     now + self.lease_s, mine=True)

    def acquire_builder(self) -> Lease:
        """Try to become this KB's one builder (or renew); ``.mine`` says whether it worked."""
        with self._lock:
            lease = self._repeatable(self._take)
            self._hold() if lease.mine else self._unhold()
            return lease

    def _take(self) -> Lease:
        db = self._db
        with db.transaction():
            return self._acquire(db)

    def _repeatable(self, fn: Callable[[], Any]) -> Any:
        """``fn`` once more on a new connection if the first broke (``fn`` must be safe to
        repeat: taking or renewing the lease is)."""
        try:
            return fn()
        except psycopg.OperationalError as exc:
            self._again(exc)
            return fn()

    def release_builder(self) -> None:
        """Give the builder lease back (a waiting worker or server takes it at once)."""
        with self._lock:
            self._repeatable(lambda: self._db.execute(
                "UPDATE builder_lease SET holder='', expires_at=0 WHERE name='builder' AND "
                "holder=%s", (self.holder,)))
            self._unhold()

    def builder_lease(self) -> Lease | None:
        """Who holds the builder lease now (None: nobody, or a lease free to take)."""
        with self._lock:
            lease, now = self._repeatable(lambda: self._lease_and_now(self._db))
        if lease is None or (not lease.mine and _lease.is_free(lease, now)):
            return None
        return lease

    @property
    def holds_builder(self) -> bool:
        return self._holding and not (self._heartbeat is not None and self._heartbeat.lost)

    def _hold(self) -> None:
        self._holding = True
        if self._heartbeat is None:
            self._heartbeat = _Heartbeat(self.url, self.holder, self.lease_s)
            _lease.holding(self.holder, self._heartbeat)  # type: ignore[arg-type]

    def _unhold(self) -> None:
        self._holding = False
        if self._heartbeat is not None:
            self._heartbeat.stop()
            self._heartbeat = None
            _lease.holding(self.holder, None)

    @contextmanager
    def _builder_tx(self) -> Iterator[psycopg.Connection]:
        """A builder write transaction, fenced by the lease (taken here if free). BEGIN and
        the fence's locked read go in one round trip.

        Marks are flushed per commit like submits. Why not the cheaper asynchronous commit: a
        database crash would forget the last marks while this builder lives on, and a graph
        snapshot written just before could then claim documents the KB has queued again,
        which the next load would apply twice (the flush cost 7 of 11 ms a mark here)."""
        with self._lock:
            db = self._db
            try:
                cur = db.execute(_FENCE)
                holder = None
                while True:  # the last result set is the fence's row
                    if cur.description is not None:
                        holder = cur.fetchone()[0]
                    if not cur.nextset():
                        break
                if self._holding:
                    if holder != self.holder:
                        raise LeaseLost(self.holder, self._read_lease(db))
                else:
                    lease = self._acquire(db)
                    if not lease.mine:
                        raise BuilderBusy(lease)
                yield db
                db.execute("COMMIT")
            except BaseException as exc:
                if not db.broken and db.info.transaction_status != TransactionStatus.IDLE:
                    db.execute("ROLLBACK")
                if isinstance(exc, LeaseLost):
                    self._unhold()
                raise
            self._hold()

    # -- writing --------------------------------------------------------------------------
    def submit(self, kind: str, body: dict[str, Any], *, source: str,
               meta: dict[str, Any] | None = None, original: str | None = None,
               received_at: float | None = None, seal: bool = False) -> Submitted:
        """Store a document and queue it, atomically; a resubmission returns the existing id."""
        return self.submit_many([(kind, body, source, meta, original)], received_at=received_at,
                                seal=seal)[0]

    def submit_many(
        self, docs: list[tuple[str, dict[str, Any] | Encoded, str, dict[str, Any] | None,
                               str | None]], *,
        received_at: float | None = None, seal: bool = False,
    ) -> list[Submitted]:
        """Several ``(kind, body, source, meta, original)`` documents in one transaction
        (``seal``: as ``engine.kb.KB.submit_many``)."""
        now = time.time() if received_at is None else received_at
        rows = []
        for kind, body, source, meta, original in docs:  # all checked before any write
            text = body_text(body)
            if seal:
                meta = {**(meta or {}), SEAL: self._seal(kind, text)}
            rows.append((_digest(kind, text), kind, source, canonical_json(meta or {}), text,
                         original))
        # One statement per document (its status and outbox rows in the same one): a single
        # document is one round trip, its own transaction; several share one transaction.
        with self._lock:
            try:
                return self._submit_rows(rows, now)
            except psycopg.OperationalError as exc:  # content-addressed: safe to repeat
                self._again(exc)
                return self._submit_rows(rows, now)

    def _submit_rows(self, rows: list[tuple], now: float) -> list[Submitted]:
        out: list[Submitted] = []
        db = self._db
        with db.transaction() if len(rows) > 1 else nullcontext():
            for doc_id, kind, source, meta_text, text, original in rows:
                created = db.execute(_SUBMIT, (doc_id, kind, source, now, meta_text, text,
                                               original, now)).fetchone()[0] == 1
                out.append(Submitted(doc_id, created))
        return out

    def _seal(self, kind: str, text: str) -> str:
        return seal_of(self._seal_key, kind, text)

    def sealed(self, doc: Document) -> bool:
        """Whether ``doc`` carries this KB's seal of exactly its kind and body."""
        seal = doc.meta.get(SEAL)
        return isinstance(seal, str) and hmac.compare_digest(
            seal, self._seal(doc.kind, stored_text(doc)))

    def mark_applied(self, doc_id: str, ops: list[OpRecord]) -> None:
        """Record the builder's operations and dequeue, in one fenced transaction."""
        now = time.time()
        text = orjson.dumps(ops_json(ops)).decode() if ops else None
        with self._builder_tx() as db:
            if db.execute(_APPLY, (doc_id, now, now, text)).fetchone()[0] != 1:
                raise ValueError(f"document {doc_id} is not queued: it cannot be applied again")

    def mark_rejected(self, doc_id: str, reason: str) -> None:
        """A document the builder cannot apply stays in the KB, marked with the reason."""
        with self._builder_tx() as db:
            db.execute("UPDATE status SET status='rejected', reason=%s, updated_at=%s "
                       "WHERE id=%s", (reason, time.time(), doc_id))
            db.execute("DELETE FROM outbox WHERE id=%s", (doc_id,))

    def mark_held(self, doc_id: str, reason: str) -> None:
        """A queued document held for review: out of the queue, kept with the reason."""
        with self._builder_tx() as db:
            if db.execute("DELETE FROM outbox WHERE id=%s", (doc_id,)).rowcount != 1:
                raise ValueError(f"document {doc_id} is not queued: it cannot be held")
            db.execute("UPDATE status SET status='held', reason=%s, updated_at=%s WHERE id=%s",
                       (reason, time.time(), doc_id))

    def requeue_held(self, doc_id: str) -> bool:
        """Queue a held document again, at the end of the queue; False if it is not held."""
        with self._lock, self._db.transaction():
            row = self._db.execute("SELECT status FROM status WHERE id=%s FOR UPDATE",
                                   (doc_id,)).fetchone()
            if row is None or row[0] != "held":
                return False
            self._db.execute("UPDATE status SET status='queued', reason=NULL, updated_at=%s "
                             "WHERE id=%s", (time.time(), doc_id))
            self._db.execute("INSERT INTO outbox (id) VALUES (%s)", (doc_id,))
            return True

    def rewrite_ops(self, ops_by_doc: Iterator[tuple[str, list[OpRecord]]]) -> int:
        """Replace the whole operations log (after a rebuild), in one transaction."""
        now, n = time.time(), 0
        with self._builder_tx() as db:
            db.execute("DELETE FROM ops")
            for doc_id, ops in ops_by_doc:
                if ops:
                    db.execute("INSERT INTO ops (doc_id, at, ops) VALUES (%s, %s, %s)",
                               (doc_id, now, orjson.dumps(ops_json(ops)).decode()))
                    n += len(ops)
        return n

    def set_trust(self, source: str, trust: float) -> None:
        if not 0.0 <= trust <= 1.0:
            raise ValueError(f"trust of '{source}' must be in [0, 1], got {trust}")
        with self._lock:
            self._db.execute("INSERT INTO source_trust (source, trust) VALUES (%s, %s) "
                             "ON CONFLICT (source) DO UPDATE SET trust=excluded.trust",
                             (source, trust))

    def set_meta(self, key: str, value: str) -> None:
        with self._lock:
            self._db.execute("INSERT INTO meta (key, value) VALUES (%s, %s) "
                             "ON CONFLICT (key) DO UPDATE SET value=excluded.value", (key, value))

    # -- reading --------------------------------------------------------------------------
    _DOC_SQL = (
        "SELECT d.seq, d.id, d.kind, d.source, d.received_at, d.meta, d.body, s.status, "
        "s.reason, s.applied_order FROM documents d JOIN status s ON s.id = d.id "
    )

    @staticmethod
    def _doc(row: tuple) -> Document:
        seq, id_, kind, source, at, meta, text, status, reason, order = row
        body = orjson.loads(text)
        return Document(seq, id_, kind, source, at, orjson.loads(meta), body, status, reason,
                        order, (body, text))

    def _rows(self, sql: str, args: tuple | list = ()) -> list[tuple]:
        with self._lock:
            try:
                return self._db.execute(sql, args).fetchall()
            except psycopg.OperationalError as exc:  # a read: safe to repeat
                self._again(exc)
                return self._db.execute(sql, args).fetchall()

    def _one(self, sql: str, args: tuple | list = ()) -> Any:
        rows = self._rows(sql, args)
        return rows[0][0] if rows else None

    def get(self, doc_id: str) -> Document | None:
        rows = self._rows(self._DOC_SQL + "WHERE d.id = %s", (doc_id,))
        return self._doc(rows[0]) if rows else None

    def queued(self, limit: int) -> list[Document]:
        """The oldest queued documents, in submission order."""
        return [self._doc(r) for r in self._rows(
            self._DOC_SQL + "JOIN outbox o ON o.id = d.id ORDER BY o.seq LIMIT %s", (limit,))]

    def applied(self, after_order: int = 0, batch: int = 256) -> Iterator[Document]:
        """Applied documents in the order they were applied (what a replay re-applies)."""
        last = after_order
        while True:
            rows = self._rows(self._DOC_SQL + "WHERE s.applied_order > %s "
                              "ORDER BY s.applied_order LIMIT %s", (last, batch))
            if not rows:
                return
            for row in rows:
                doc = self._doc(row)
                last = doc.applied_order or last
                yield doc

    def list_documents(self, *, status: str | None = None, kind: str | None = None,
                       limit: int = 100, offset: int = 0) -> list[Document]:
        where, args = [], []
        if status:
            where.append("s.status = %s")
            args.append(status)
        if kind:
            where.append("d.kind = %s")
            args.append(kind)
        sql = self._DOC_SQL + (("WHERE " + " AND ".join(where)) if where else "")
        return [self._doc(r) for r in self._rows(sql + " ORDER BY d.seq LIMIT %s OFFSET %s",
                                                 (*args, limit, offset))]

    def counts(self) -> dict[str, int]:
        """Documents by status."""
        return dict(self._rows("SELECT status, COUNT(*) FROM status GROUP BY status"))

    def queue_length(self) -> int:
        return int(self._one("SELECT COUNT(*) FROM outbox"))

    def last_applied_order(self) -> int:
        return int(self._one("SELECT COALESCE(MAX(applied_order), 0) FROM status"))

    def position_at(self, t: float) -> int:
        """The KB position the graph stood at at time ``t`` (0 before the first)."""
        return int(self._one("SELECT COALESCE(MAX(applied_order), 0) FROM status "
                             "WHERE applied_order IS NOT NULL AND updated_at <= %s", (t,)))

    def applied_at(self, order: int) -> float | None:
        """When the document at KB position ``order`` was applied (None: no such position)."""
        return self._one("SELECT updated_at FROM status WHERE applied_order = %s", (order,))

    def sources_of(self, doc_ids: list[str]) -> dict[str, str]:
        return dict(self._rows("SELECT id, source FROM documents WHERE id = ANY(%s)",
                               (list(doc_ids),)))

    def trust(self) -> dict[str, float]:
        return dict(self._rows("SELECT source, trust FROM source_trust"))

    def get_meta(self, key: str) -> str | None:
        return self._one("SELECT value FROM meta WHERE key=%s", (key,))

    def ops(self, doc_id: str | None = None, after_seq: int = 0
            ) -> Iterator[tuple[int, str, list[OpRecord]]]:
        """(seq, doc_id, records) rows of the operations log."""
        sql, args = "SELECT seq, doc_id, ops FROM ops WHERE seq > %s", [after_seq]
        if doc_id is not None:
            sql += " AND doc_id = %s"
            args.append(doc_id)
        for seq, did, ops in self._rows(sql + " ORDER BY seq", args):
            yield seq, did, [parse_op(op) for op in orjson.loads(ops)]


class _Heartbeat:
    """Renews a held lease every ``ttl_s / 3`` from its own connection (as ``lease.Heartbeat``
    does for SQLite); stops by itself when the lease is gone."""

    def __init__(self, url: str, holder: str, ttl_s: float) -> None:
        self.url, self.holder, self.ttl_s = url, holder, ttl_s
        self.lost = False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="robobrain-lease", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        db: psycopg.Connection | None = None
        try:
            while not self._stop.wait(self.ttl_s / 3):
                try:
                    if db is None or db.broken:  # (re)connect: the server may have restarted
                        db = psycopg.connect(self.url, autocommit=True, connect_timeout=10)
                    cur = db.execute(f"UPDATE builder_lease SET heartbeat_at={_NOW}, "
                                     f"expires_at={_NOW} + %s, backend=pg_backend_pid() "
                                     "WHERE name='builder' AND holder=%s",
                                     (self.ttl_s, self.holder))
                except psycopg.Error:  # unreachable for now: try again; the fence decides
                    continue
                if cur.rowcount == 0:
                    self.lost = True
                    return
        finally:
            if db is not None:
                db.close()

    def stop(self, *, wait: bool = True) -> None:
        self._stop.set()
        if wait and self._thread is not threading.current_thread():
            self._thread.join(timeout=5)
