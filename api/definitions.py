"""The server-side library of saved RQL definitions (``affordances n := fetch ...``).

Where it lives: an append-only table ``rql_definitions`` in the KB's database (engine.books:
the SQLite KB's file, or the PostgreSQL KB's database, so API replicas on several hosts share
one library). Every save or delete is a new row (who, when, the text), so history is kept; the
current library is the latest row per name, and every process picks up another's change at
its next ``refresh`` (the server's sync thread calls it every ``sync_interval_s``). It is not
a graph document, so a rebuild of the graph neither needs nor touches it.

Every query runs with the library in scope: its definitions, in the order they were first
saved, form a prelude ahead of the caller's program (``prelude()``). A saved source is exactly
one definition, checked by the RQL parser (``parse_definition``), so one name cannot bring
others into scope; rows saved before that check that hold several statements are left out of
the prelude.
"""

from __future__ import annotations

import re
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import rql
from engine.books import BookDB, SqliteBookDB, adopt
from engine.kb_protocol import KBProtocol
from rql import ast as A

# "user" quoted: a reserved word in PostgreSQL (SQLite reads the quoted name as the column)
SCHEMA = """
CREATE TABLE IF NOT EXISTS rql_definitions (
    seq     {serial},
    name    TEXT NOT NULL,
    source  TEXT NOT NULL,            -- the definition as written; '' when deleted
    "user"  TEXT NOT NULL,
    at      {real} NOT NULL,
    deleted INTEGER NOT NULL DEFAULT 0
);
CREATE INDEX IF NOT EXISTS rql_definitions_name ON rql_definitions(name);
"""
LOCK = "rql_definitions"  # writers in turn: seq grows in commit order (engine.books)

NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")  # a path pattern: pydantic's Rust regex, where $ is the end of text


@dataclass(frozen=True, slots=True)
class Definition:
    name: str
    source: str
    params: list[str]
    user: str
    updated_at: float
    created_at: float
    version: int  # seq of the row that set it

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "source": self.source, "params": self.params,
                "user": self.user, "updated_at": self.updated_at,
                "created_at": self.created_at, "version": self.version}


class NotOneDefinition(ValueError):
    """A saved source that is not exactly one ``name params := expression``."""


def parse_definition(source: str) -> tuple[str, list[str]]:
    """(name, params) of the one definition ``source`` holds.

    Parsed, not pattern-matched: ``innocent := 1\nobjects := 5`` is two statements and is
    refused, so saving one name can never define another.
    Raises ``rql.RQLError`` when the source does not parse, ``NotOneDefinition`` when it parses
    to anything but a single definition.
    """
    program = rql.parse(source)
    statements = program.statements
    if len(statements) != 1 or not isinstance(statements[0], A.Define):
        kinds = ", ".join("a definition of '" + st.name + "'" if isinstance(st, A.Define)
                          else "an expression" for st in statements) or "nothing"
        raise NotOneDefinition(
            f"a saved definition is exactly one `name params := expression`; this source "
            f"holds {len(statements)} statement(s): {kinds}. Save each definition under its "
            f"own name (PUT /definitions/NAME)")
    st = statements[0]
    return st.name, list(st.params)


def definition_head(source: str) -> tuple[str, list[str]] | None:
    """(name, params) of a source that is one definition, else None."""
    try:
        return parse_definition(source)
    except (rql.RQLError, NotOneDefinition):
        return None


class DefinitionLibrary:
    """Saved definitions in the KB's database; ``refresh`` picks up other processes' (and
    other hosts') changes.

    ``where``: the KB (its ``open_books``), a book database, or the path of an SQLite KB
    file (as before the books moved behind the KB protocol)."""

    def __init__(self, where: KBProtocol | BookDB | Path) -> None:
        self._lock = threading.RLock()
        self._db = (where if isinstance(where, BookDB) else
                    SqliteBookDB(where) if isinstance(where, Path) else where.open_books())
        self._db.schema(SCHEMA)
        # saved before the library moved into the PostgreSQL KB: kept (once per host)
        adopt(self._db, "rql_definitions", ("name", "source", "user", "at", "deleted"),
              lock=LOCK)
        self.version = -1
        self._current: dict[str, Definition] = {}
        self._prelude = ""
        self._prelude_lines = 0

    def close(self) -> None:
        with self._lock:
            self._db.close()

    def refresh(self) -> bool:
        """Reload when the table changed; True if it did. One indexed query when it did not."""
        with self._lock:
            [(top,)] = self._db.rows("SELECT COALESCE(MAX(seq), 0) FROM rql_definitions")
            if top == self.version:
                return False
            rows = self._db.rows('SELECT seq, name, source, "user", at, deleted '
                                 "FROM rql_definitions ORDER BY seq")
            first_at: dict[str, tuple[int, float]] = {}
            current: dict[str, Definition] = {}
            for seq, name, source, user, at, deleted in rows:
                first_at.setdefault(name, (seq, at))
                head = None if deleted else definition_head(source)
                if head is None or head[0] != name:  # deleted, or not one definition of name
                    current.pop(name, None)
                    first_at.pop(name, None)
                    continue
                current[name] = Definition(name, source, head[1], user, at,
                                           first_at[name][1], seq)
            order = sorted(current, key=lambda n: first_at[n][0])
            self._current = {n: current[n] for n in order}
            self._prelude = "\n".join(current[n].source.strip() for n in order)
            self._prelude_lines = self._prelude.count("\n") + 1 if self._prelude else 0
            self.version = top
            return True

    # -- reading --------------------------------------------------------------------------
    def list(self) -> list[Definition]:
        with self._lock:
            return list(self._current.values())

    def get(self, name: str) -> Definition | None:
        with self._lock:
            return self._current.get(name)

    def prelude(self) -> tuple[str, int, int]:
        """(text, number of lines, version) of the library as one program prefix."""
        with self._lock:
            return self._prelude, self._prelude_lines, self.version

    def prelude_with(self, name: str, source: str | None) -> str:
        """The prelude as it would be after saving (or, with None, deleting) ``name``."""
        with self._lock:
            items = {n: d.source.strip() for n, d in self._current.items()}
        if source is None:
            items.pop(name, None)
        else:
            items[name] = source.strip()
        return "\n".join(items.values())

    def history(self, name: str) -> list[dict[str, Any]]:
        with self._lock:
            rows = self._db.rows('SELECT seq, source, "user", at, deleted FROM '
                                 "rql_definitions WHERE name=? ORDER BY seq", (name,))
        return [{"version": s, "source": src, "user": u, "at": at, "deleted": bool(d)}
                for s, src, u, at, d in rows]

    # -- writing --------------------------------------------------------------------------
    def save(self, name: str, source: str, *, user: str) -> Definition:
        with self._lock:
            self._db.write([('INSERT INTO rql_definitions (name, source, "user", at) '
                             "VALUES (?, ?, ?, ?)", (name, source.strip(), user, time.time()))],
                           lock=LOCK)
            self.refresh()
            return self._current[name]

    def delete(self, name: str, *, user: str) -> bool:
        with self._lock:
            self.refresh()
            if name not in self._current:
                return False
            self._db.write([('INSERT INTO rql_definitions (name, source, "user", at, deleted) '
                             "VALUES (?, '', ?, ?, 1)", (name, user, time.time()))], lock=LOCK)
            self.refresh()
            return True
