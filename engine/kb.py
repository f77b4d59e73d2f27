"""The KB: the single source of truth. An append-only SQLite (WAL) store of documents
(feeds, feedback, edits), with an outbox queue for the graph builder and the operations log.

A document's id is the hash of its canonical content, so resubmitting it is a no-op that
returns the existing id. Inserting a document and queueing it happen in one transaction.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
import sqlite3
import threading
import time
import weakref
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import orjson

from engine import input_policy
from engine import lease as _lease
from engine.books import BookDB, SqliteBookDB
from engine.lease import Lease
from engine.oplog import OpRecord, parse_op
from engine.oplog import to_json as ops_json

SCHEMA = """
CREATE TABLE IF NOT EXISTS documents (
    seq         INTEGER PRIMARY KEY AUTOINCREMENT,
    id          TEXT NOT NULL UNIQUE,
    kind        TEXT NOT NULL,            -- feed | feedback | edit
    source      TEXT NOT NULL,
    received_at REAL NOT NULL,
    meta        TEXT NOT NULL,            -- JSON: format, source_version, source_url, ...
    body        TEXT NOT NULL,            -- canonical JSON (what the builder applies)
    original    TEXT                      -- the document as received, when it differs
);
CREATE TABLE IF NOT EXISTS status (
    id            TEXT PRIMARY KEY REFERENCES documents(id),
    status        TEXT NOT NULL,          -- queued | applied | rejected | held
    reason        TEXT,
    updated_at    REAL NOT NULL,
    applied_order INTEGER
);
CREATE INDEX IF NOT EXISTS status_applied ON status(applied_order);
CREATE TABLE IF NOT EXISTS outbox (
    seq INTEGER PRIMARY KEY,
    id  TEXT NOT NULL UNIQUE REFERENCES documents(id)
);
CREATE TABLE IF NOT EXISTS ops (
    seq    INTEGER PRIMARY KEY AUTOINCREMENT,
    doc_id TEXT NOT NULL,
    at     REAL NOT NULL,
    ops    TEXT NOT NULL                  -- JSON list of graph operations for that document
);
CREATE INDEX IF NOT EXISTS ops_doc ON ops(doc_id);
CREATE TABLE IF NOT EXISTS source_trust (
    source TEXT PRIMARY KEY,
    trust  REAL NOT NULL CHECK (trust >= 0 AND trust <= 1)
);
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS seal_key (
    id  INTEGER PRIMARY KEY CHECK (id = 1),
    key BLOB NOT NULL                     -- the secret of KB.sealed (made at first open)
);
"""
SEAL = "seal"  # the meta field of a sealed document


def canonical_json(body: dict[str, Any]) -> str:
    """The one serialization a document is hashed and stored in (sorted keys, compact).
    A body it cannot write (a lone surrogate, nesting past 254, an integer beyond 64 bits)
    raises ``InputRejected`` naming the field, not a bare TypeError (a 500 at the API)."""
    try:
        return orjson.dumps(body, option=orjson.OPT_SORT_KEYS).decode()
    except TypeError as exc:
        issues = input_policy.json_issues(body) or [input_policy.Issue("", str(exc))]
        raise input_policy.InputRejected(issues) from None


@dataclass(frozen=True, slots=True)
class Encoded:
    """A document body with its canonical JSON (``canonical_json(body)``), written once by
    whoever checked it (``ingest.bulk``): why: a large feed's serialization is a good part of
    a submit, and the KB stores, hashes and seals that text, so it need not write it again."""

    body: dict[str, Any]
    text: str


def encode(body: dict[str, Any]) -> Encoded:
    """``body`` with its canonical JSON, for ``submit_many`` (raises as ``canonical_json``)."""
    return Encoded(body, canonical_json(body))


def body_text(body: dict[str, Any] | Encoded) -> str:
    """The canonical JSON a document is stored in: an ``Encoded`` body's own text, else
    ``canonical_json(body)``."""
    return body.text if type(body) is Encoded else canonical_json(body)


def document_id(kind: str, body: dict[str, Any]) -> str:
    """Content address of a document: same kind and content, same id."""
    return _digest(kind, canonical_json(body))


def _digest(kind: str, text: str) -> str:
    h = hashlib.sha256(kind.encode())  # of "kind\ntext", without joining a large text
    h.update(b"\n")
    h.update(text.encode())
    return h.hexdigest()[:32]


def seal_of(key: bytes, kind: str, text: str) -> str:
    """HMAC-SHA256 of "kind\ntext" under ``key`` (the seal of a validated document)."""
    m = hmac.new(key, kind.encode() + b"\n", hashlib.sha256)
    m.update(text.encode())
    return m.hexdigest()


@dataclass(frozen=True, slots=True)
class Document:
    seq: int
    id: str
    kind: str
    source: str
    received_at: float
    meta: dict[str, Any]
    body: dict[str, Any]
    status: str
    reason: str | None
    applied_order: int | None
    # (the body object, the stored text it was parsed from), set by the KB that read it:
    # ``sealed`` checks the seal on that text instead of serializing the body again (all
    # of WordNet: 0.15 s of the builder's CPU). A Document made with another body (not
    # this object) is checked on its body's canonical JSON, as before.
    read: tuple[dict[str, Any], str] | None = field(default=None, compare=False, repr=False)


def stored_text(doc: Document) -> str:
    """The canonical JSON of ``doc.body``: the text the KB read it from when this is still
    that body, else written anew."""
    read = doc.read
    return read[1] if read is not None and read[0] is doc.body else canonical_json(doc.body)


@dataclass(frozen=True, slots=True)
class Submitted:
    id: str
    created: bool  # False: the same document was already in the KB


class KB:
    """One SQLite file. Safe to share between threads of a process (one connection, a lock);
    several processes coordinate through SQLite's own locking, and the builder's writes through
    the builder lease (``engine.lease``): one KB object at a time may mark documents."""

    def __init__(self, path: Path, *, lease_s: float = _lease.DEFAULT_TTL_S) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.lease_s = lease_s
        self.holder = _lease.new_holder_id()
        self._holding = False
        self._heartbeat: _lease.Heartbeat | None = None
        _lease.register(self.holder)
        weakref.finalize(self, _lease.forget, self.holder)  # a KB never closed frees it too
        self._lock = threading.RLock()
        self._db = sqlite3.connect(
            self.path, check_same_thread=False, isolation_level=None, timeout=30.0
        )
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=NORMAL")
        self._db.executescript(SCHEMA + _lease.LEASE_SCHEMA)
        self._seal_key = self._load_seal_key()

    def _load_seal_key(self) -> bytes:
        """This KB's secret, made once (of two processes opening a new KB, one writes it);
        an existing KB is only read, so opening it never waits for a writer."""
        row = self._db.execute("SELECT key FROM seal_key").fetchone()
        if row is None:
            with self._lock, self._tx() as db:
                db.execute("INSERT OR IGNORE INTO seal_key (id, key) VALUES (1, ?)",
                           (secrets.token_bytes(32),))
                row = db.execute("SELECT key FROM seal_key").fetchone()
        return bytes(row[0])

    def close(self) -> None:
        with self._lock:
            if self._holding:
                try:
                    self.release_builder()
                except sqlite3.Error:  # closing anyway: the lease expires by itself
                    pass
            _lease.forget(self.holder)
            self._db.close()

    def open_books(self, sqlite_file: str | None = None) -> BookDB:
        """A connection of its own for a review book (engine.books): this KB's file, or
        ``sqlite_file`` beside it (the gap book keeps ``gaps.sqlite``, as it always has)."""
        return SqliteBookDB(self.path if sqlite_file is None else
                            self.path.with_name(sqlite_file))

    # -- the builder lease ----------------------------------------------------------------
    def acquire_builder(self) -> Lease:
        """Try to become this KB's one builder (or renew); ``.mine`` says whether it worked,
        else the lease names the holder."""
        with self._lock:
            with self._tx() as db:
                lease = _lease.acquire(db, self.holder, self.lease_s)
            if lease.mine:
                self._hold()
            else:
                self._unhold()
            return lease

    def release_builder(self) -> None:
        """Give the builder lease back (a waiting worker or server takes it at once)."""
        with self._lock:
            with self._tx() as db:
                _lease.release(db, self.holder)
            self._unhold()

    def builder_lease(self) -> Lease | None:
        """Who holds the builder lease now (None: nobody, or a lease free to take: expired,
        or its holder's process is gone)."""
        with self._lock:
            lease = _lease.read(self._db, self.holder)
        if lease is None or (not lease.mine and _lease.is_free(lease, time.time())):
            return None
        return lease

    @property
    def holds_builder(self) -> bool:
        """Whether this KB object holds the builder lease (as far as its heartbeat knows)."""
        return self._holding and not (self._heartbeat is not None and self._heartbeat.lost)

    def _hold(self) -> None:
        self._holding = True
        if self._heartbeat is None:
            self._heartbeat = _lease.Heartbeat(str(self.path), self.holder, self.lease_s)
            _lease.holding(self.holder, self._heartbeat)

    def _unhold(self) -> None:
        self._holding = False
        if self._heartbeat is not None:
            self._heartbeat.stop()
            self._heartbeat = None
            _lease.holding(self.holder, None)

    @contextmanager
    def _builder_tx(self) -> Iterator[sqlite3.Connection]:
        """A write transaction of the builder: fenced by the lease (taken here if free)."""
        with self._lock:
            try:
                with self._tx() as db:
                    _lease.fence(db, self.holder, self._holding, self.lease_s)
                    yield db
            except _lease.LeaseLost:
                self._unhold()  # a follower from now on (it may take the lease again)
                raise
            self._hold()

    # -- writing --------------------------------------------------------------------------
    def submit(
        self,
        kind: str,
        body: dict[str, Any],
        *,
        source: str,
        meta: dict[str, Any] | None = None,
        original: str | None = None,
        received_at: float | None = None,
        seal: bool = False,
    ) -> Submitted:
        """Store a document and queue it, atomically; a resubmission returns the existing id."""
        return self.submit_many([(kind, body, source, meta, original)], received_at=received_at,
                                seal=seal)[0]

    def submit_many(
        self,
        docs: list[tuple[str, dict[str, Any] | Encoded, str, dict[str, Any] | None,
                         str | None]],
        *,
        received_at: float | None = None,
        seal: bool = False,
    ) -> list[Submitted]:
        """Several ``(kind, body, source, meta, original)`` documents in one transaction; a
        body may come ``Encoded`` (its canonical JSON already written: stored as it is).

        ``seal``: the caller has validated exactly these bodies against their kind's schema
        (``ingest.parser`` does), so the builder need not again: each gets ``meta.seal``, an
        HMAC of its kind and canonical body under this KB's secret (``sealed``). A mark in
        ``meta`` is only data anyone can copy; the seal cannot be made without the secret."""
        now = time.time() if received_at is None else received_at
        rows = []
        for kind, body, source, meta, original in docs:  # all written before the write lock
            text = body_text(body)
            if seal:
                meta = {**(meta or {}), SEAL: self._seal(kind, text)}
            rows.append((_digest(kind, text), kind, source, now, canonical_json(meta or {}), text,
                         original))
        # Only the statements hold SQLite's write lock (BEGIN IMMEDIATE), not the JSON, the
        # hashes and the seals of a large batch: other writers (API processes, the builder
        # marking its work) wait for the rows alone.
        out: list[Submitted] = []
        with self._lock, self._tx() as db:
            for row in rows:
                cur = db.execute(
                    "INSERT OR IGNORE INTO documents (id, kind, source, received_at, meta, body, "
                    "original) VALUES (?, ?, ?, ?, ?, ?, ?)", row)
                doc_id = row[0]
                created = cur.rowcount == 1
                if created:
                    db.execute(
                        "INSERT INTO status (id, status, updated_at) VALUES (?, 'queued', ?)",
                        (doc_id, now),
                    )
                    db.execute("INSERT INTO outbox (id) VALUES (?)", (doc_id,))
                out.append(Submitted(doc_id, created))
        return out

    def _seal(self, kind: str, text: str) -> str:
        return seal_of(self._seal_key, kind, text)

    def sealed(self, doc: Document) -> bool:
        """Whether ``doc`` carries this KB's seal of exactly its kind and body (a seal copied
        onto another body, from another KB, or a body changed in place does not verify)."""
        seal = doc.meta.get(SEAL)
        return isinstance(seal, str) and hmac.compare_digest(
            seal, self._seal(doc.kind, stored_text(doc)))

    def mark_applied(self, doc_id: str, ops: list[OpRecord]) -> None:
        """Record the builder's operations and dequeue, in one transaction."""
        now = time.time()
        with self._builder_tx() as db:
            if db.execute("DELETE FROM outbox WHERE id=?", (doc_id,)).rowcount != 1:
                raise ValueError(f"document {doc_id} is not queued: it cannot be applied again")
            order = db.execute(
                "SELECT COALESCE(MAX(applied_order), 0) + 1 FROM status"
            ).fetchone()[0]
            db.execute(
                "UPDATE status SET status='applied', reason=NULL, updated_at=?, applied_order=? "
                "WHERE id=?",
                (now, order, doc_id),
            )
            if ops:
                db.execute(
                    "INSERT INTO ops (doc_id, at, ops) VALUES (?, ?, ?)",
                    (doc_id, now, orjson.dumps(ops_json(ops)).decode()),
                )

    def mark_rejected(self, doc_id: str, reason: str) -> None:
        """A document the builder cannot apply stays in the KB, marked with the reason."""
        with self._builder_tx() as db:
            db.execute(
                "UPDATE status SET status='rejected', reason=?, updated_at=? WHERE id=?",
                (reason, time.time(), doc_id),
            )
            db.execute("DELETE FROM outbox WHERE id=?", (doc_id,))

    def mark_held(self, doc_id: str, reason: str) -> None:
        """A queued document held for review (engine.golden_guard): out of the queue, kept in
        the KB with the reason, until ``requeue_held``."""
        with self._builder_tx() as db:
            if db.execute("DELETE FROM outbox WHERE id=?", (doc_id,)).rowcount != 1:
                raise ValueError(f"document {doc_id} is not queued: it cannot be held")
            db.execute(
                "UPDATE status SET status='held', reason=?, updated_at=? WHERE id=?",
                (reason, time.time(), doc_id),
            )

    def requeue_held(self, doc_id: str) -> bool:
        """Queue a held document again, at the end of the queue; False if it is not held."""
        with self._lock, self._tx() as db:
            row = db.execute("SELECT status FROM status WHERE id=?", (doc_id,)).fetchone()
            if row is None or row[0] != "held":
                return False
            db.execute("UPDATE status SET status='queued', reason=NULL, updated_at=? WHERE id=?",
                       (time.time(), doc_id))
            db.execute("INSERT INTO outbox (id) VALUES (?)", (doc_id,))
            return True

    def rewrite_ops(self, ops_by_doc: Iterator[tuple[str, list[OpRecord]]]) -> int:
        """Replace the whole operations log (after a rebuild), in one transaction."""
        now = time.time()
        n = 0
        with self._builder_tx() as db:
            db.execute("DELETE FROM ops")
            for doc_id, ops in ops_by_doc:
                if ops:
                    db.execute(
                        "INSERT INTO ops (doc_id, at, ops) VALUES (?, ?, ?)",
                        (doc_id, now, orjson.dumps(ops_json(ops)).decode()),
                    )
                    n += len(ops)
        return n

    def set_trust(self, source: str, trust: float) -> None:
        if not 0.0 <= trust <= 1.0:
            raise ValueError(f"trust of '{source}' must be in [0, 1], got {trust}")
        with self._lock, self._tx() as db:
            db.execute(
                "INSERT INTO source_trust (source, trust) VALUES (?, ?) "
                "ON CONFLICT(source) DO UPDATE SET trust=excluded.trust",
                (source, trust),
            )

    def set_meta(self, key: str, value: str) -> None:
        with self._lock, self._tx() as db:
            db.execute(
                "INSERT INTO meta (key, value) VALUES (?, ?) "
                "ON CONFLICT(key) DO UPDATE SET value=excluded.value",
                (key, value),
            )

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

    def get(self, doc_id: str) -> Document | None:
        with self._lock:
            row = self._db.execute(self._DOC_SQL + "WHERE d.id = ?", (doc_id,)).fetchone()
        return self._doc(row) if row else None

    def queued(self, limit: int) -> list[Document]:
        """The oldest queued documents, in submission order."""
        with self._lock:
            rows = self._db.execute(
                self._DOC_SQL + "JOIN outbox o ON o.id = d.id ORDER BY o.seq LIMIT ?", (limit,)
            ).fetchall()
        return [self._doc(r) for r in rows]

    def applied(self, after_order: int = 0, batch: int = 256) -> Iterator[Document]:
        """Applied documents in the order they were applied (what a replay re-applies)."""
        last = after_order
        while True:
            with self._lock:
                rows = self._db.execute(
                    self._DOC_SQL + "WHERE s.applied_order > ? ORDER BY s.applied_order LIMIT ?",
                    (last, batch),
                ).fetchall()
            if not rows:
                return
            for row in rows:
                doc = self._doc(row)
                last = doc.applied_order or last
                yield doc

    def list_documents(
        self, *, status: str | None = None, kind: str | None = None, limit: int = 100,
        offset: int = 0,
    ) -> list[Document]:
        where, args = [], []
        if status:
            where.append("s.status = ?")
            args.append(status)
        if kind:
            where.append("d.kind = ?")
            args.append(kind)
        sql = self._DOC_SQL + (("WHERE " + " AND ".join(where)) if where else "")
        with self._lock:
            rows = self._db.execute(
                sql + " ORDER BY d.seq LIMIT ? OFFSET ?", (*args, limit, offset)
            ).fetchall()
        return [self._doc(r) for r in rows]

    def counts(self) -> dict[str, int]:
        """Documents by status."""
        with self._lock:
            rows = self._db.execute("SELECT status, COUNT(*) FROM status GROUP BY status")
            return {s: c for s, c in rows}

    def queue_length(self) -> int:
        with self._lock:
            return self._db.execute("SELECT COUNT(*) FROM outbox").fetchone()[0]

    def last_applied_order(self) -> int:
        with self._lock:
            row = self._db.execute("SELECT COALESCE(MAX(applied_order), 0) FROM status")
            return row.fetchone()[0]

    def position_at(self, t: float) -> int:
        """The KB position (applied order) the graph stood at at time ``t`` (epoch seconds):
        the last document applied by then, 0 before the first. Why: as-of answers by time."""
        with self._lock:
            row = self._db.execute(
                "SELECT COALESCE(MAX(applied_order), 0) FROM status "
                "WHERE applied_order IS NOT NULL AND updated_at <= ?", (t,))
            return row.fetchone()[0]

    def applied_at(self, order: int) -> float | None:
        """When the document at KB position ``order`` was applied (None: no such position)."""
        with self._lock:
            row = self._db.execute(
                "SELECT updated_at FROM status WHERE applied_order = ?", (order,)).fetchone()
        return row[0] if row else None

    def sources_of(self, doc_ids: list[str]) -> dict[str, str]:
        with self._lock:
            out: dict[str, str] = {}
            for i in range(0, len(doc_ids), 500):
                chunk = doc_ids[i : i + 500]
                marks = ",".join("?" * len(chunk))
                rows = self._db.execute(
                    f"SELECT id, source FROM documents WHERE id IN ({marks})", chunk
                )
                out.update(rows)
            return out

    def trust(self) -> dict[str, float]:
        with self._lock:
            return dict(self._db.execute("SELECT source, trust FROM source_trust"))

    def get_meta(self, key: str) -> str | None:
        with self._lock:
            row = self._db.execute("SELECT value FROM meta WHERE key=?", (key,)).fetchone()
        return row[0] if row else None

    def ops(self, doc_id: str | None = None, after_seq: int = 0
            ) -> Iterator[tuple[int, str, list[OpRecord]]]:
        """(seq, doc_id, records) rows of the operations log (engine.oplog; rows of the
        positional format before it are read too)."""
        sql, args = "SELECT seq, doc_id, ops FROM ops WHERE seq > ?", [after_seq]
        if doc_id is not None:
            sql += " AND doc_id = ?"
            args.append(doc_id)
        with self._lock:
            rows = self._db.execute(sql + " ORDER BY seq", args).fetchall()
        for seq, did, ops in rows:
            yield seq, did, [parse_op(op) for op in orjson.loads(ops)]

    # -- plumbing -------------------------------------------------------------------------
    def _tx(self) -> _Transaction:
        return _Transaction(self._db)


class _Transaction:
    """BEGIN IMMEDIATE ... COMMIT, rolled back on any error (so a failed write changes nothing)."""

    def __init__(self, db: sqlite3.Connection) -> None:
        self.db = db

    def __enter__(self) -> sqlite3.Connection:
        self.db.execute("BEGIN IMMEDIATE")
        return self.db

    def __exit__(self, exc_type: object, *_: object) -> None:
        self.db.execute("COMMIT" if exc_type is None else "ROLLBACK")
