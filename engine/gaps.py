"""Gaps: the questions robots asked that the graph could not answer, as contributors' work
list (section 6.3's crowdsourcing; docs/golden.md).

An RQL answer is a gap when it has no values (nested lists all empty) or, with a belief bar
(the setting ``gaps_belief_below``), when every believed value in it (node, edge, path) is
below the bar. Gaps are counted by normalized program text and parameters in their own
SQLite file in the data dir (``gaps.sqlite``): not graph state, so a rebuild neither needs nor
touches them, and they survive a restart. The same program answered later closes its gap
(``answered_at``); asked empty again, it opens with a fresh count.
"""

from __future__ import annotations

import hashlib
import sqlite3
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import orjson

GAPS_FILE = "gaps.sqlite"
MAX_PROGRAM_CHARS = 4096  # a longer program is not counted (robots' questions are short)
MAX_GAPS = 100_000  # rows kept: past it, the least asked (then the oldest) go
PRUNE_EVERY = 1000  # new rows between two prunes
UNDECIDED = "undecided"  # gap_kind of a truncated answer without a value

SCHEMA = """
CREATE TABLE IF NOT EXISTS gaps (
    key         TEXT PRIMARY KEY,         -- hash of the normalized program and the params
    program     TEXT NOT NULL,            -- the normalized program (rql.print_program)
    params      TEXT NOT NULL,            -- canonical JSON of the parameters
    asked       INTEGER NOT NULL,         -- times answered empty (or low-belief) while open
    why         TEXT NOT NULL,            -- empty | low belief (the last time)
    first_at    REAL NOT NULL,
    last_at     REAL NOT NULL,
    answered_at REAL                      -- NULL while open
);
CREATE INDEX IF NOT EXISTS gaps_open ON gaps(answered_at, asked);
"""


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
    """The gaps of one data dir. Thread-safe; several processes share it through SQLite."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        self._db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None,
                                   timeout=30.0)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=NORMAL")
        self._db.executescript(SCHEMA)
        with self._lock:
            rows = self._db.execute("SELECT key FROM gaps WHERE answered_at IS NULL")
            self._open: set[str] = {k for (k,) in rows}
        self._since_prune = 0

    def close(self) -> None:
        with self._lock:
            self._db.close()

    def observe(self, program: str, params: dict[str, Any], kind: str | None,
                *, at: float | None = None) -> str | None:
        """Count one answer of ``program`` (normalized) with ``params``: a gap of ``kind``
        opens or grows; an answer (``kind`` None) closes the open gap of the same question.
        Returns the key when it wrote. Cost: a set lookup when nothing changes."""
        if len(program) > MAX_PROGRAM_CHARS or kind == UNDECIDED:
            return None
        key = gap_key(program, params)
        if kind is None and key not in self._open:
            return None
        now = time.time() if at is None else at
        with self._lock:
            if kind is None:
                self._db.execute("UPDATE gaps SET answered_at=? WHERE key=? AND answered_at "
                                 "IS NULL", (now, key))
                self._open.discard(key)
                return key
            self._db.execute(
                "INSERT INTO gaps (key, program, params, asked, why, first_at, last_at) "
                "VALUES (?, ?, ?, 1, ?, ?, ?) ON CONFLICT(key) DO UPDATE SET "
                "asked = CASE WHEN answered_at IS NULL THEN asked + 1 ELSE 1 END, "
                "first_at = CASE WHEN answered_at IS NULL THEN first_at ELSE excluded.first_at "
                "END, why=excluded.why, last_at=excluded.last_at, answered_at=NULL",
                (key, program, orjson.dumps(params, option=orjson.OPT_SORT_KEYS).decode(),
                 kind, now, now))
            self._open.add(key)
            self._since_prune += 1
            if self._since_prune >= PRUNE_EVERY:
                self._prune()
        return key

    def _prune(self, keep: int | None = None) -> int:
        """Keep the ``keep`` (``MAX_GAPS``) most asked rows, so a flood of distinct empty
        programs cannot grow the file without bound. Called with the lock held."""
        self._since_prune = 0
        cur = self._db.execute(
            "DELETE FROM gaps WHERE key NOT IN (SELECT key FROM gaps ORDER BY "
            "answered_at IS NOT NULL, asked DESC, last_at DESC LIMIT ?)",
            (MAX_GAPS if keep is None else keep,))
        if cur.rowcount:
            self._open = {k for (k,) in self._db.execute(
                "SELECT key FROM gaps WHERE answered_at IS NULL")}
        return cur.rowcount

    def close_gap(self, key: str, *, at: float | None = None) -> None:
        """Mark a gap answered (its program has an answer now)."""
        with self._lock:
            self._db.execute("UPDATE gaps SET answered_at=? WHERE key=? AND answered_at IS NULL",
                             (time.time() if at is None else at, key))
            self._open.discard(key)

    def top(self, limit: int = 20, offset: int = 0) -> list[Gap]:
        """The open gaps, most asked first (then the most recently asked)."""
        with self._lock:
            rows = self._db.execute(
                "SELECT key, program, params, asked, why, first_at, last_at FROM gaps WHERE "
                "answered_at IS NULL ORDER BY asked DESC, last_at DESC, key LIMIT ? OFFSET ?",
                (limit, offset)).fetchall()
        return [Gap(k, p, orjson.loads(pa), a, w, f, la) for k, p, pa, a, w, f, la in rows]

    def count_open(self) -> int:
        """How many questions are open (unanswered) now."""
        with self._lock:
            return self._db.execute("SELECT COUNT(*) FROM gaps WHERE answered_at IS NULL"
                                    ).fetchone()[0]
