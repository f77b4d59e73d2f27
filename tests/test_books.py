"""The review books in the KB's database (engine.books): files an older version wrote keep
working, and on PostgreSQL a book's writers take turns, so a replica polling a book's counter
never skips a row another host committed late with a smaller number."""

from __future__ import annotations

import sqlite3
import threading
import time
from pathlib import Path

import orjson
import psycopg
import pytest
from typer.testing import CliRunner

from api.cli import app
from api.definitions import DefinitionLibrary
from engine.books import LOCK_CLASS, lock_key, open_book_db
from engine.gaps import GAPS_FILE, GapBook
from engine.golden_guard import HoldBook
from engine.kb import KB
from engine.kb_protocol import open_kb

# The tables as the version before engine.books wrote them (a `user` column unquoted, the
# gap book without `rev`), with one row each.
OLD_KB = """
CREATE TABLE rql_definitions (seq INTEGER PRIMARY KEY AUTOINCREMENT, name TEXT NOT NULL,
    source TEXT NOT NULL, user TEXT NOT NULL, at REAL NOT NULL,
    deleted INTEGER NOT NULL DEFAULT 0);
CREATE INDEX rql_definitions_name ON rql_definitions(name);
CREATE TABLE golden_holds (doc_id TEXT PRIMARY KEY, goldens TEXT NOT NULL, reason TEXT NOT NULL,
    held_at REAL NOT NULL, released TEXT, released_by TEXT, released_at REAL);
INSERT INTO rql_definitions (name, source, user, at)
    VALUES ('uses', 'uses n := fetch ({handle: n}) -[''CanUse'']-> (v)', 'ann', 1.0);
INSERT INTO golden_holds VALUES ('d1', '["q1"]', 'golden ''q1'' broke', 2.0, NULL, NULL, NULL);
"""
OLD_GAPS = """
CREATE TABLE gaps (key TEXT PRIMARY KEY, program TEXT NOT NULL, params TEXT NOT NULL,
    asked INTEGER NOT NULL, why TEXT NOT NULL, first_at REAL NOT NULL, last_at REAL NOT NULL,
    answered_at REAL);
CREATE INDEX gaps_open ON gaps(answered_at, asked);
"""


def test_books_an_older_version_wrote_keep_working(tmp_path: Path) -> None:
    from engine.gaps import gap_key

    with sqlite3.connect(tmp_path / "kb.sqlite") as db:
        db.executescript(OLD_KB)
    with sqlite3.connect(tmp_path / GAPS_FILE) as db:
        db.executescript(OLD_GAPS)
        db.execute("INSERT INTO gaps VALUES (?, 'p', '{}', 4, 'empty', 1.0, 2.0, NULL)",
                   (gap_key("p", {}),))
    kb = KB(tmp_path / "kb.sqlite")
    library, holds = DefinitionLibrary(kb), HoldBook(kb)
    gaps = GapBook(kb.open_books(GAPS_FILE))
    try:
        library.refresh()
        assert [(d.name, d.user, d.params) for d in library.list()] == [("uses", "ann", ["n"])]
        library.save("uses", "uses n := fetch ({handle: n}) -['HasPart']-> (v)", user="bob")
        assert [h["user"] for h in library.history("uses")] == ["ann", "bob"]
        hold = holds.get("d1")
        assert (hold.goldens, hold.released) == (["q1"], None) and not holds.approved("d1")
        assert [(g.program, g.asked) for g in gaps.top()] == [("p", 4)]
        gaps.observe("p", {}, "empty")  # the new column came with the first open
        assert gaps.top()[0].asked == 5
        assert gaps.refresh() == 1 and gaps.refresh() == 0  # its own write, read back once
        assert gaps.observe("p", {}, None) is not None and gaps.count_open() == 0
    finally:
        library.close()
        holds.close()
        gaps.close()
        kb.close()


def old_host(data: Path) -> Path:
    """A data dir as a replica of the previous version left it beside a PostgreSQL KB."""
    data.mkdir(parents=True)
    with sqlite3.connect(data / "kb.local.sqlite") as db:
        db.executescript(OLD_KB)
    with sqlite3.connect(data / GAPS_FILE) as db:
        db.executescript(OLD_GAPS)
        db.execute("INSERT INTO gaps VALUES ('k1', 'p', '{}', 4, 'empty', 1.0, 2.0, NULL)")
    return data


def test_books_kept_per_host_before_are_adopted_into_the_postgresql_kb_once(
        tmp_path: Path, postgres_url: str) -> None:
    """Upgrading must not lose what the per-host files held: each host's rows are copied
    into the KB's database once; hosts that shared one file (compose) add nothing twice."""
    from engine.books import adopt

    a = open_kb(postgres_url, old_host(tmp_path / "a"))
    b = open_kb(postgres_url, old_host(tmp_path / "b"))  # the same rows, on another host
    with sqlite3.connect(tmp_path / "b" / "kb.local.sqlite") as db:
        db.execute("INSERT INTO rql_definitions (name, source, user, at) VALUES "
                   "('b_only', 'b_only := 1', 'bea', 3.0)")
    books = [DefinitionLibrary(a), HoldBook(a), GapBook(a.open_books(GAPS_FILE)),
             DefinitionLibrary(b), HoldBook(b), GapBook(b.open_books(GAPS_FILE))]
    try:
        lib, holds, gaps = books[3:]
        lib.refresh()
        assert [(d.name, d.user) for d in lib.list()] == [("uses", "ann"), ("b_only", "bea")]
        assert [h["user"] for h in lib.history("uses")] == ["ann"]  # not once per host
        assert holds.get("d1").goldens == ["q1"] and len(holds.list()) == 1
        assert [(g.program, g.asked) for g in gaps.top()] == [("p", 4)]
        with sqlite3.connect(tmp_path / "a" / "kb.local.sqlite") as db:  # an old writer
            db.execute("INSERT INTO rql_definitions (name, source, user, at) VALUES "
                       "('late', 'late := 1', 'ann', 4.0)")
        again = a.open_books()
        try:
            assert adopt(again, "rql_definitions", ("name", "source", "user", "at",
                                                    "deleted")) == 0  # once per host
        finally:
            again.close()
    finally:
        for book in books:
            book.close()
        a.close()
        b.close()


def test_the_cli_reads_the_gap_book_of_the_kb_the_setting_names(tmp_path: Path,
                                                                postgres_url: str) -> None:
    """``robobrain gaps`` opens no KB: it reads the book where the servers write it."""
    kb = open_kb(postgres_url, tmp_path / "server")
    book = GapBook(kb.open_books(GAPS_FILE))
    book.observe("p", {}, "empty")
    book.close()
    kb.close()
    for setting, count in (("sqlite", 0), (postgres_url, 1)):
        reader = GapBook(open_book_db(setting, tmp_path / "cli", GAPS_FILE))
        try:
            assert reader.count_open() == count
        finally:
            reader.close()
    result = CliRunner().invoke(app, ["--data-dir", str(tmp_path / "cli"), "gaps", "--json"],
                                env={"ROBOBRAIN_KB": postgres_url}, catch_exceptions=False)
    assert result.exit_code == 0 and [g["program"] for g in orjson.loads(result.stdout)] == ["p"]
    with pytest.raises(ValueError, match="use 'sqlite' or postgresql://"):
        open_book_db("mysql://x", tmp_path, GAPS_FILE)


def test_writers_take_turns_so_a_polling_replica_never_skips_a_late_commit(
        tmp_path: Path, postgres_url: str) -> None:
    """PostgreSQL hands out a sequence number at insert, not at commit: a slow writer (on
    another host) holding number 1 while a fast one commits number 2 would leave a reader at
    version 2 that never sees 1. Writers of one book take turns, so the fast one waits."""
    kb = open_kb(postgres_url, tmp_path)
    fast, reader = DefinitionLibrary(kb), DefinitionLibrary(kb)
    slow = psycopg.connect(postgres_url)  # a transaction, as the library's writes run
    try:
        slow.execute("SELECT pg_advisory_xact_lock(%s, %s)", (LOCK_CLASS,
                                                             lock_key("rql_definitions")))
        slow.execute('INSERT INTO rql_definitions (name, source, "user", at) VALUES '
                     "('slow', 'slow := 1', 'ann', 1.0)")
        saved = threading.Thread(target=fast.save, args=("fast", "fast := 2"),
                                 kwargs={"user": "bob"})
        saved.start()
        time.sleep(0.3)
        assert saved.is_alive()  # waiting its turn, its number not taken yet
        reader.refresh()
        assert reader.list() == []
        slow.commit()
        saved.join(10)
        assert not saved.is_alive()
        reader.refresh()
        assert [d.name for d in reader.list()] == ["slow", "fast"]
        assert [d.version for d in reader.list()] == [1, 2]
    finally:
        slow.close()
        fast.close()
        reader.close()
        kb.close()


def test_a_gap_book_survives_the_database_dropping_its_connection(tmp_path: Path,
                                                                  postgres_url: str) -> None:
    """A read runs again on a new connection; a write fails once (it may have committed)
    and the next one reconnects."""
    kb = open_kb(postgres_url, tmp_path)
    book = GapBook(kb.open_books(GAPS_FILE))
    try:
        book.observe("p", {"h": "egg"}, "empty")
        with psycopg.connect(postgres_url, autocommit=True) as admin:
            admin.execute("SELECT pg_terminate_backend(pid) FROM pg_stat_activity "
                          "WHERE datname = current_database() AND pid <> pg_backend_pid()")
        assert [orjson.dumps(g.params) for g in book.top()] == [b'{"h":"egg"}']
        book.observe("p", {"h": "egg"}, "empty")
        assert book.top()[0].asked == 2
    finally:
        book.close()
        kb.close()


@pytest.fixture(params=["sqlite", "postgresql"])
def kb_url(request: pytest.FixtureRequest) -> str:
    return "sqlite" if request.param == "sqlite" else request.getfixturevalue("postgres_url")


def test_a_book_database_writes_in_one_transaction_on_both_kbs(kb_url: str,
                                                               tmp_path: Path) -> None:
    kb = open_kb(kb_url, tmp_path)
    db = kb.open_books("scratch.sqlite")
    try:
        db.schema("CREATE TABLE IF NOT EXISTS scratch (k TEXT PRIMARY KEY, v {real} NOT NULL, "
                  "n {bigint});")
        upsert = "INSERT INTO scratch (k, v) VALUES (?, ?) ON CONFLICT (k) DO NOTHING"
        assert db.write_many(upsert, [("a", 1.5), ("b", 2.0), ("a", 9.0)],
                             then=("UPDATE scratch SET n = 7 WHERE k = ?", ("b",))) == 2
        with pytest.raises(db.errors):  # the last statement fails: nothing of it is kept
            db.write_many(upsert, [("c", 3.0)], then=("INSERT INTO scratch (k) VALUES (?)",
                                                      ("d",)), lock="scratch")
        with pytest.raises(db.errors):
            db.write([(upsert, ("e", 5.0)), ("INSERT INTO nowhere VALUES (?)", (1,))])
        assert db.rows("SELECT k, v, n FROM scratch ORDER BY k") == [("a", 1.5, None),
                                                                      ("b", 2.0, 7)]
        assert db.write([("DELETE FROM scratch WHERE k = ?", ("a",))], lock="scratch") == [1]
    finally:
        db.close()
        kb.close()
