"""Where the review books live: the RQL definitions library (``api.definitions``), the
golden-hold book (``engine.golden_guard.HoldBook``) and the gap book (``engine.gaps``).

Why here and not in a file per host: these books are shared state of the whole deployment
(a definition saved through one API replica must answer on another; a feed an admin approved
must stay approved after the builder fails over to another host), so they live in the KB's
own database: the SQLite KB's file (the gap book in ``gaps.sqlite`` beside it, as before), or
tables of the PostgreSQL KB's database. A book gets a :class:`BookDB` from its KB
(``KBProtocol.open_books``; the PostgreSQL one is ``engine.books_postgres.PostgresBookDB``)
and writes its SQL once, in the subset both dialects run: ``?`` placeholders, ``INSERT ...
ON CONFLICT ... DO UPDATE``, and ``{serial}`` / ``{real}`` / ``{bigint}`` in a schema for
the only type names that differ. tests/test_kb_conformance.py runs the books on both KBs.
"""

from __future__ import annotations

import sqlite3
import threading
import zlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

from engine.lease import HOST

__all__ = ["BookDB", "SqliteBookDB", "adopt", "open_book_db", "lock_key", "LOCK_CLASS", "TYPES"]

Dialect = Literal["sqlite", "postgresql"]
Statement = tuple[str, Sequence[Any]]
TYPES: dict[str, dict[str, str]] = {
    "sqlite": {"serial": "INTEGER PRIMARY KEY AUTOINCREMENT", "real": "REAL",
               "bigint": "INTEGER"},
    "postgresql": {"serial": "BIGSERIAL PRIMARY KEY", "real": "DOUBLE PRECISION",
                   "bigint": "BIGINT"},
}
# pg_advisory_xact_lock(class, key): the class of the books' locks (the KB's schema lock is
# a one-key lock, a different space), the key the book's name.
LOCK_CLASS = 0x424F4F4B - 2**31  # 'BOOK', as a signed int4


def lock_key(name: str) -> int:
    """The advisory lock key of the writers of book ``name`` (a signed int4)."""
    return zlib.crc32(name.encode()) - 2**31


class BookDB:
    """One connection of one book onto its KB's database, with a lock (thread-safe).

    ``rows`` reads; ``write`` runs statements in one transaction, serialized against every
    other writer of the same ``lock`` name in any process on any host: an ``{serial}`` or
    ``MAX(rev) + 1`` counter then grows in commit order, so a reader polling it never skips
    a row committed late with a smaller number (PostgreSQL hands out sequence values at
    insert, not at commit)."""

    dialect: Dialect
    errors: tuple[type[BaseException], ...]  # the driver's errors (a caller may log them)
    # the per-host SQLite file an older version kept this book in (``adopt`` copies it once)
    legacy: Path | None = None

    def schema(self, ddl: str) -> None:
        """Create the book's tables (``{serial}``, ``{real}``, ``{bigint}`` spelled per
        dialect); a no-op on an existing database."""
        raise NotImplementedError

    def add_column(self, table: str, column: str, decl: str) -> None:
        """Add a column a newer version of a book needs to a table an older one made."""
        raise NotImplementedError

    def rows(self, sql: str, args: Sequence[Any] = ()) -> list[tuple]:
        raise NotImplementedError

    def write(self, statements: list[Statement], *, lock: str | None = None) -> list[int]:
        """Run ``statements`` in one transaction; the row count of each."""
        raise NotImplementedError

    def write_many(self, sql: str, rows: list[Sequence[Any]], *, then: Statement,
                   lock: str | None = None) -> int:
        """``sql`` once per row (batched: one round trip for many rows on PostgreSQL), then
        ``then``, in one transaction; the rows ``sql`` changed in all."""
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError

    def _ddl(self, ddl: str) -> str:
        return ddl.format(**TYPES[self.dialect])


class SqliteBookDB(BookDB):
    """A book in an SQLite file (WAL: the KB's readers and writers do not block it)."""

    dialect: Dialect = "sqlite"
    errors = (sqlite3.Error,)

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = threading.RLock()
        self._db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None,
                                   timeout=30.0)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=NORMAL")

    def schema(self, ddl: str) -> None:
        with self._lock:
            self._db.executescript(self._ddl(ddl))

    def add_column(self, table: str, column: str, decl: str) -> None:
        with self._lock:
            have = {row[1] for row in self._db.execute(f"PRAGMA table_info({table})")}
            if column not in have:
                try:
                    self._db.execute(f"ALTER TABLE {table} ADD COLUMN {column} "
                                     f"{self._ddl(decl)}")
                except sqlite3.OperationalError as exc:  # another process added it first
                    if "duplicate column" not in str(exc):
                        raise

    def rows(self, sql: str, args: Sequence[Any] = ()) -> list[tuple]:
        with self._lock:
            return self._db.execute(sql, tuple(args)).fetchall()

    def write(self, statements: list[Statement], *, lock: str | None = None) -> list[int]:
        # BEGIN IMMEDIATE takes SQLite's one write lock: writers are serialized anyway.
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                counts = [self._db.execute(sql, tuple(args)).rowcount
                          for sql, args in statements]
            except BaseException:
                self._db.execute("ROLLBACK")
                raise
            self._db.execute("COMMIT")
            return counts

    def write_many(self, sql: str, rows: list[Sequence[Any]], *, then: Statement,
                   lock: str | None = None) -> int:
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                n = self._db.executemany(sql, [tuple(r) for r in rows]).rowcount
                self._db.execute(then[0], tuple(then[1]))
            except BaseException:
                self._db.execute("ROLLBACK")
                raise
            self._db.execute("COMMIT")
            return n

    def close(self) -> None:
        with self._lock:
            self._db.close()


def adopt(db: BookDB, table: str, columns: Sequence[str], *, unique: str | None = None,
          lock: str | None = None) -> int:
    """Copy the rows of ``table`` that an older version kept in this host's file
    (``db.legacy``: ``data_dir/kb.local.sqlite`` or ``gaps.sqlite`` beside a PostgreSQL KB)
    into the KB's database, once per host and file (a mark in the KB's ``meta`` table, in the
    same transaction). Rows already there are skipped (``unique``: by that key; else when
    every column is equal), so hosts that shared one file adopt it once. Why: books saved
    before they moved into the KB must not vanish on upgrade. How many rows were copied."""
    if db.legacy is None or not db.legacy.exists():
        return 0
    mark = f"books: adopted {table} from {HOST}:{db.legacy.resolve()}"
    if db.rows("SELECT 1 FROM meta WHERE key = ?", (mark,)):
        return 0
    names = ", ".join(f'"{c}"' for c in columns)
    try:
        src = sqlite3.connect(f"file:{db.legacy}?mode=ro", uri=True)
        try:
            rows = src.execute(f"SELECT {names} FROM {table} ORDER BY rowid").fetchall()
        finally:
            src.close()
    except sqlite3.OperationalError:  # no such table (or file) there: nothing to adopt
        rows = []
    marks = ", ".join("?" * len(columns))
    if unique is not None:
        insert = f"INSERT INTO {table} ({names}) VALUES ({marks}) ON CONFLICT ({unique}) " \
                 "DO NOTHING"
    else:
        alias = ", ".join(f"c{i}" for i in range(len(columns)))
        same = " AND ".join(f't."{c}" = v.c{i}' for i, c in enumerate(columns))
        insert = (f"INSERT INTO {table} ({names}) SELECT * FROM (VALUES ({marks})) AS "
                  f"v({alias}) WHERE NOT EXISTS (SELECT 1 FROM {table} t WHERE {same})")
    return db.write_many(insert, rows, then=(
        "INSERT INTO meta (key, value) VALUES (?, ?) ON CONFLICT (key) DO NOTHING",
        (mark, str(len(rows)))), lock=lock)


def open_book_db(kb: str, data_dir: Path, sqlite_file: str) -> BookDB:
    """A book's database for the ``ROBOBRAIN_KB`` setting ``kb`` without opening the KB
    (a CLI command that only reads a book): 'sqlite' is ``data_dir/sqlite_file``, a
    postgresql:// URL that database."""
    if kb == "sqlite":
        return SqliteBookDB(Path(data_dir) / sqlite_file)
    if kb.startswith(("postgresql://", "postgres://")):
        from engine.books_postgres import PostgresBookDB  # psycopg only for it (as open_kb)

        return PostgresBookDB(kb)  # no ``legacy``: a reader leaves adopting to the servers
    raise ValueError(f"KB '{kb[:40]}' is not known: use 'sqlite' or "
                     "postgresql://user:password@host:port/database (ROBOBRAIN_KB)")
