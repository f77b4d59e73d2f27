"""The PostgreSQL side of the review books (engine.books: the RQL definitions, the golden
holds, the gaps as tables of the KB's database), and the one way this package connects to
that server (engine.kb_postgres uses it too).

Why a module of its own: engine.books stays free of psycopg (the SQLite KB never imports
it), and the KB and its books share the connection rules: autocommit, a clear error that
names the server without its password, the schema lock.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import psycopg

from engine.books import LOCK_CLASS, BookDB, Dialect, Statement, lock_key

__all__ = ["PostgresBookDB", "SCHEMA_LOCK", "connect", "redact"]

# Two processes creating tables at once would collide in PostgreSQL's catalog: the KB's and
# the books' schemas are created under this transaction-scoped advisory lock.
SCHEMA_LOCK = 0x524F424F  # 'ROBO'


def connect(url: str) -> psycopg.Connection:
    """An autocommit connection to the KB's server; an unreachable one is a ConnectionError
    that says what to check and never shows the password."""
    try:
        return psycopg.connect(url, autocommit=True, connect_timeout=10)
    except psycopg.OperationalError as exc:
        raise ConnectionError(
            f"cannot reach the PostgreSQL KB at {redact(url)} ({str(exc).strip()[:200]}): "
            "check ROBOBRAIN_KB (postgresql://user:password@host:port/database) and that the "
            "server runs") from None


def redact(url: str) -> str:
    """The URL without its password (errors and logs never show it)."""
    head, sep, tail = url.rpartition("@")
    if not sep:
        return url
    scheme, _, cred = head.partition("://")
    return f"{scheme}://{cred.split(':', 1)[0]}:***@{tail}"


class PostgresBookDB(BookDB):
    """A review book (engine.books) in this KB's database. A dropped connection (a restart,
    a fail-over) is opened again; reads are repeated once on the new one, writes are not (the
    caller cannot tell whether the first try committed)."""

    dialect: Dialect = "postgresql"
    errors = (psycopg.Error, ConnectionError)

    def __init__(self, url: str, *, legacy: Path | None = None) -> None:
        self.url = url
        self.legacy = legacy
        self._lock = threading.RLock()
        self._closed = False
        self._conn = connect(url)

    def _db(self) -> psycopg.Connection:
        if self._conn.broken and not self._closed:
            self._conn = connect(self.url)
        return self._conn

    @staticmethod
    def _sql(sql: str) -> str:
        return sql.replace("?", "%s")  # the books' SQL has no '?' or '%' of its own

    def schema(self, ddl: str) -> None:
        # under the KB's schema lock, as its own tables (two creators would collide)
        with self._lock:
            db = self._db()
            with db.transaction():
                db.execute("SELECT pg_advisory_xact_lock(%s)", (SCHEMA_LOCK,))
                db.execute(self._ddl(ddl))

    def add_column(self, table: str, column: str, decl: str) -> None:
        self.schema(f"ALTER TABLE {table} ADD COLUMN IF NOT EXISTS {column} {decl}")

    def rows(self, sql: str, args: Sequence[Any] = ()) -> list[tuple]:
        with self._lock:
            try:
                return self._db().execute(self._sql(sql), tuple(args)).fetchall()
            except psycopg.OperationalError:
                if not self._conn.broken or self._closed:
                    raise
                return self._db().execute(self._sql(sql), tuple(args)).fetchall()

    def write(self, statements: list[Statement], *, lock: str | None = None) -> list[int]:
        with self._lock:
            db = self._db()
            with db.transaction():
                if lock is not None:
                    db.execute("SELECT pg_advisory_xact_lock(%s, %s)",
                               (LOCK_CLASS, lock_key(lock)))
                return [db.execute(self._sql(sql), tuple(args)).rowcount
                        for sql, args in statements]

    def write_many(self, sql: str, rows: list[Sequence[Any]], *, then: Statement,
                   lock: str | None = None) -> int:
        with self._lock:
            db = self._db()
            with db.transaction(), db.cursor() as cur:
                if lock is not None:
                    cur.execute("SELECT pg_advisory_xact_lock(%s, %s)",
                                (LOCK_CLASS, lock_key(lock)))
                cur.executemany(self._sql(sql), [tuple(r) for r in rows])
                n = cur.rowcount if rows else 0
                cur.execute(self._sql(then[0]), tuple(then[1]))
                return n

    def close(self) -> None:
        with self._lock:
            self._closed = True
            self._conn.close()
