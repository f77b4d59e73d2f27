"""Gaps: the questions robots asked that the graph could not answer, as contributors' work
list (section 6.3's crowdsourcing; docs/golden.md).

An RQL answer is a gap when it has no values (nested lists all empty) or, with a belief bar
(the setting ``gaps_belief_below``), when every believed value in it (node, edge, path) is
below the bar. Gaps are counted by normalized program text and parameters in the KB's
database (engine.books): with the SQLite KB a file of their own beside it in the data dir
(``gaps.sqlite``), with the PostgreSQL KB a table of its database, so every API replica on
every host counts into one work list and an answer through any of them closes a gap. Not graph
state: a rebuild neither needs nor touches them, and they survive a restart. The same program
answered later closes its gap (``answered_at``); asked empty again, it opens with a fresh
count.
"""

from __future__ import annotations

import hashlib
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import orjson

from engine.books import BookDB, SqliteBookDB, adopt

GAPS_FILE = "gaps.sqlite"
MAX_PROGRAM_CHARS = 4096  # a longer program is not counted (robots' questions are short)
MAX_GAPS = 100_000  # rows kept: past it, the least asked (then the oldest) go
PRUNE_EVERY = 1000  # new rows between two prunes
UNDECIDED = "undecided"  # gap_kind of a truncated answer without a value
# How often (seconds) a book reads the gaps other processes opened (one indexed query), so an
# answer through this process closes them: the delay docs/deploy.md states for replicas.
REFRESH_S = 1.0
LOCK = "gaps"  # writers in turn: rev grows in commit order (engine.books)

SCHEMA = """
CREATE TABLE IF NOT EXISTS gaps (
    key         TEXT PRIMARY KEY,         -- hash of the normalized program and the params
    program     TEXT NOT NULL,            -- the normalized program (rql.print_program)
    params      TEXT NOT NULL,            -- canonical JSON of the parameters
    asked       INTEGER NOT NULL,         -- times answered empty (or low-belief) while open
    why         TEXT NOT NULL,            -- empty | low belief (the last time)
    first_at    {real} NOT NULL,
    last_at     {real} NOT NULL,
    answered_at {real}                    -- NULL while open
);
CREATE INDEX IF NOT EXISTS gaps_open ON gaps(answered_at, asked);
"""
# rev: the order of the writes that opened or grew a gap (what another process polls); a
# column added to a book an older version made, so it comes after the table
REV = ("rev", "{bigint} NOT NULL DEFAULT 0")
REV_INDEX = "CREATE INDEX IF NOT EXISTS gaps_rev ON gaps(rev);"


@dataclass(frozen=True, slots=True)
class Gap:
    key: str
    program: str
    params: dict[str, Any]
    asked: int
    why: str
    first_at: float
    last_at: float

    def to_dict(self) -> dict[str, Any]:
        return {"key": self.key, "program": self.program, "params": self.params,
                "asked": self.asked, "why": self.why, "first_at": self.first_at,
                "last_at": self.last_at}


def _values(result: Any) -> list[Any]:
    if isinstance(result, list):
        return [x for v in result for x in _values(v)]
    return [] if result is None else [result]


def _has_value(result: Any) -> bool:
    """Whether an answer has a value (stops at the first: O(1) for most answers)."""
    if isinstance(result, list):
        return any(_has_value(v) for v in result)
    return result is not None


def _beliefs(value: Any) -> list[float]:
    if isinstance(value, dict):
        if value.get("kind") in ("node", "edge", "path"):
            return [float(value.get("belief", 0.0))]
        if value.get("kind") == "record":
            return [b for v in value.get("fields", {}).values() for b in _beliefs(v)]
    return []


def gap_kind(answer: dict[str, Any], *, belief_below: float = 0.0) -> str | None:
    """'empty', 'low belief', None (answered), or ``UNDECIDED``: a truncated answer with no
    value (a limit stopped it before it found one: it neither counts nor closes a gap)."""
    result = answer.get("result")
    if answer.get("truncated"):
        return None if _has_value(result) else UNDECIDED
    if not _has_value(result):
        return "empty"
    if belief_below > 0.0:  # every value believed, and every belief under the bar
        per_value = [_beliefs(v) for v in _values(result)]
        if all(per_value) and all(b < belief_below for bs in per_value for b in bs):
            return "low belief"
    return None


def gap_key(program: str, params: dict[str, Any]) -> str:
    """The identity of a question: normalized program text and canonical parameters."""
    text = program + "\n" + orjson.dumps(params, option=orjson.OPT_SORT_KEYS).decode()
    return hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()[:32]


class GapBook:
    """The gaps of one deployment. Thread-safe; several processes (on several hosts, with the
    PostgreSQL KB) share it.

    ``where``: a book database (the KB's ``open_books(GAPS_FILE)``, or
    ``engine.books.open_book_db``), or the path of an SQLite file of its own."""

    def __init__(self, where: BookDB | Path) -> None:
        self._lock = threading.Lock()
        self._db = where if isinstance(where, BookDB) else SqliteBookDB(Path(where))
        self.errors: tuple[type[BaseException], ...] = self._db.errors
        self._db.schema(SCHEMA)
        self._db.add_column("gaps", *REV)
        self._db.schema(REV_INDEX)
        # counted before the book moved into the PostgreSQL KB: kept (once per host)
        adopt(self._db, "gaps", ("key", "program", "params", "asked", "why", "first_at",
                                 "last_at", "answered_at"), unique="key", lock=LOCK)
        self._open: set[str] = set()
        self._rev = 0  # the highest rev this book has read
        self._read_at = 0.0
        with self._lock:
            self._reload()
        self._since_prune = 0

    def close(self) -> None:
        with self._lock:
            self._db.close()

    def _reload(self) -> None:
        """The open gaps, all of them (at open and after a prune). Called with the lock."""
        [(self._rev,)] = self._db.rows("SELECT COALESCE(MAX(rev), 0) FROM gaps")
        self._open = {k for (k,) in self._db.rows(
            "SELECT key FROM gaps WHERE answered_at IS NULL")}
        self._read_at = time.monotonic()

    def refresh(self) -> int:
        """Read the gaps others opened or grew since the last read (one indexed query when
        there are none); how many rows were read. Why: an answer through this process must
        close a gap another process opened."""
        with self._lock:
            return self._refresh()

    def _refresh(self) -> int:
        rows = self._db.rows("SELECT key, rev, answered_at FROM gaps WHERE rev > ? "
                             "ORDER BY rev", (self._rev,))
        for key, rev, answered_at in rows:
            (self._open.add if answered_at is None else self._open.discard)(key)
            self._rev = rev
        self._read_at = time.monotonic()
        return len(rows)

    def observe(self, program: str, params: dict[str, Any], kind: str | None,
                *, at: float | None = None) -> str | None:
        """Count one answer of ``program`` (normalized) with ``params``: a gap of ``kind``
        opens or grows; an answer (``kind`` None) closes the open gap of the same question.
        Returns the key when it wrote. Cost: a set lookup when nothing changes."""
        if len(program) > MAX_PROGRAM_CHARS or kind == UNDECIDED:
            return None
        key = gap_key(program, params)
        if kind is None and key not in self._open:
            if time.monotonic() - self._read_at < REFRESH_S:
                return None
            with self._lock:  # others' gaps, at most every REFRESH_S
                self._refresh()
            if key not in self._open:
                return None
        now = time.time() if at is None else at
        with self._lock:
            if kind is None:
                self._db.write([("UPDATE gaps SET answered_at=? WHERE key=? AND answered_at "
                                 "IS NULL", (now, key))])
                self._open.discard(key)
                return key
            # the table named in full inside ON CONFLICT: PostgreSQL would find `asked`
            # ambiguous between the row and `excluded`
            self._db.write([(
                "INSERT INTO gaps (key, program, params, asked, why, first_at, last_at, rev) "
                "VALUES (?, ?, ?, 1, ?, ?, ?, (SELECT COALESCE(MAX(rev), 0) + 1 FROM gaps)) "
                "ON CONFLICT (key) DO UPDATE SET "
                "asked = CASE WHEN gaps.answered_at IS NULL THEN gaps.asked + 1 ELSE 1 END, "
                "first_at = CASE WHEN gaps.answered_at IS NULL THEN gaps.first_at "
                "ELSE excluded.first_at END, why=excluded.why, last_at=excluded.last_at, "
                "answered_at=NULL, rev=excluded.rev",
                (key, program, orjson.dumps(params, option=orjson.OPT_SORT_KEYS).decode(),
                 kind, now, now))], lock=LOCK)
            self._open.add(key)
            self._since_prune += 1
            if self._since_prune >= PRUNE_EVERY:
                self._prune()
        return key

    def _prune(self, keep: int | None = None) -> int:
        """Keep the ``keep`` (``MAX_GAPS``) most asked rows, so a flood of distinct empty
        programs cannot grow the file without bound. Called with the lock held."""
        self._since_prune = 0
        [deleted] = self._db.write([(
            "DELETE FROM gaps WHERE key NOT IN (SELECT key FROM gaps ORDER BY "
            "answered_at IS NOT NULL, asked DESC, last_at DESC LIMIT ?)",
            (MAX_GAPS if keep is None else keep,))])
        if deleted:
            self._reload()
        return deleted

    def close_gap(self, key: str, *, at: float | None = None) -> None:
        """Mark a gap answered (its program has an answer now)."""
        with self._lock:
            self._db.write([("UPDATE gaps SET answered_at=? WHERE key=? AND answered_at "
                             "IS NULL", (time.time() if at is None else at, key))])
            self._open.discard(key)

    def top(self, limit: int = 20, offset: int = 0) -> list[Gap]:
        """The open gaps, most asked first (then the most recently asked)."""
        with self._lock:
            rows = self._db.rows(
                "SELECT key, program, params, asked, why, first_at, last_at FROM gaps WHERE "
                "answered_at IS NULL ORDER BY asked DESC, last_at DESC, key LIMIT ? OFFSET ?",
                (limit, offset))
        return [Gap(k, p, orjson.loads(pa), a, w, f, la) for k, p, pa, a, w, f, la in rows]

    def count_open(self) -> int:
        """How many questions are open (unanswered) now."""
        with self._lock:
            return self._db.rows("SELECT COUNT(*) FROM gaps WHERE answered_at IS NULL")[0][0]
