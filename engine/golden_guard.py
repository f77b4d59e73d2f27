"""The golden guard: a feed whose application would change a golden answer is held for review.

How (docs/golden.md): the builder applies each queued feed through a :class:`Journal`, a
store that writes through and keeps the before-image of every record it changes. Then the
golden queries in force run on the graph; if one that held before the feed fails after it,
the journal puts every record back (the graph is as if the feed never came), the builder's
derived state is reset, and the feed is marked ``held`` with the reason. Feeds after it go
on. An admin's approval (or a new version of the golden query it broke) queues it again, at
the end of the queue: it is applied at its approval position, and that order is what the KB
records and what rebuilds and as-of answers replay.

Only feeds are guarded: feedback and edits are the review itself; golden documents, trust and
edge types pass through.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Collection, Iterable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import orjson

from engine.books import BookDB, adopt
from engine.documents import BuildError, Op
from engine.golden import KIND, Golden, goldens_in_force, judge
from engine.kb import Document
from engine.kb_protocol import KBProtocol
from engine.model import Edge, EdgeKey, Node
from engine.store import Direction, GraphStore

if TYPE_CHECKING:  # annotations only: the builder calls the guard
    from engine.builder import GraphBuilder

# Runs one golden program on a store: the answer JSON of rql/answer.py (wired by the runtime).
Runner = Callable[[GraphStore, str, dict[str, Any]], dict[str, Any]]

HOLDS_SCHEMA = """
CREATE TABLE IF NOT EXISTS golden_holds (
    doc_id      TEXT PRIMARY KEY,
    goldens     TEXT NOT NULL,            -- JSON list of the golden queries it broke
    reason      TEXT NOT NULL,
    held_at     {real} NOT NULL,
    released    TEXT,                     -- NULL while held; approved | golden changed
    released_by TEXT,
    released_at {real}
);
"""
_HOLD_COLUMNS = "doc_id, goldens, reason, held_at, released, released_by, released_at"


class Held(Exception):
    """Raised to the builder's loop: the document was held (and its application undone)."""

    def __init__(self, doc_id: str, reason: str) -> None:
        super().__init__(reason)
        self.doc_id = doc_id
        self.reason = reason


# What the guard says of one document: its ops (apply it), or why it changed nothing.
Outcome = list[Op] | BuildError | Held


class NotHeld(ValueError):
    """Approving a document that is not held (the message says its status)."""


@dataclass(frozen=True, slots=True)
class Hold:
    doc_id: str
    goldens: list[str]
    reason: str
    held_at: float
    released: str | None
    released_by: str | None
    released_at: float | None

    def to_dict(self) -> dict[str, Any]:
        return {"doc_id": self.doc_id, "goldens": self.goldens, "reason": self.reason,
                "held_at": self.held_at, "released": self.released,
                "released_by": self.released_by, "released_at": self.released_at}


class HoldBook:
    """Why each feed was held, and who released it: a table in the KB's database (engine.books:
    every builder and API replica, on any host, sees one book, so a feed approved through one
    is not held again by a builder that takes over on another). Review records, not graph
    state: a rebuild neither needs nor touches them."""

    def __init__(self, kb: KBProtocol) -> None:
        self.kb = kb
        self._db: BookDB = kb.open_books()
        self._db.schema(HOLDS_SCHEMA)
        # held before the book moved into the PostgreSQL KB: kept (once per host)
        adopt(self._db, "golden_holds", _HOLD_COLUMNS.split(", "), unique="doc_id")

    def close(self) -> None:
        self._db.close()

    def hold(self, doc_id: str, goldens: list[str], reason: str) -> None:
        """Record why, then mark the document held (a crash between leaves it queued: it is
        checked again). Holding it again starts a new record (the old release is cleared)."""
        self._db.write([(
            "INSERT INTO golden_holds (doc_id, goldens, reason, held_at) VALUES (?, ?, ?, ?) "
            "ON CONFLICT (doc_id) DO UPDATE SET goldens=excluded.goldens, "
            "reason=excluded.reason, held_at=excluded.held_at, released=NULL, "
            "released_by=NULL, released_at=NULL",
            (doc_id, orjson.dumps(goldens).decode(), reason, time.time()))])
        self.kb.mark_held(doc_id, reason)

    def get(self, doc_id: str) -> Hold | None:
        """Why ``doc_id`` was held (and how it was released), None if it never was."""
        rows = self._db.rows(f"SELECT {_HOLD_COLUMNS} FROM golden_holds WHERE doc_id=?",
                             (doc_id,))
        return _hold(rows[0]) if rows else None

    def list(self, *, open_only: bool = True, limit: int = 100) -> list[Hold]:
        """The holds, oldest first: the ones still held, or (``open_only`` off) all."""
        where = "WHERE released IS NULL " if open_only else ""
        rows = self._db.rows(f"SELECT {_HOLD_COLUMNS} FROM golden_holds {where}ORDER BY "
                             "held_at, doc_id LIMIT ?", (limit,))
        return [_hold(r) for r in rows]

    def approved(self, doc_id: str) -> bool:
        """Whether an admin released ``doc_id``: the guard then applies it unchecked."""
        rows = self._db.rows("SELECT released FROM golden_holds WHERE doc_id=?", (doc_id,))
        return bool(rows) and rows[0][0] == "approved"

    def approve(self, doc_id: str, *, user: str) -> Hold:
        """Release a held feed: it is queued again and applied without the golden check."""
        doc = self.kb.get(doc_id)
        if doc is None:
            raise KeyError(doc_id)
        if doc.status != "held":
            raise NotHeld(f"document {doc_id} is {doc.status}, not held: only a held feed "
                          "can be approved (robobrain feeds --status held lists them)")
        self._release(doc_id, "approved", user)
        hold = self.get(doc_id)
        assert hold is not None
        return hold

    def release_for(self, name: str, *, user: str) -> list[str]:
        """Queue again every feed held by the golden query ``name`` (it changed): each is
        checked against the golden queries in force now."""
        out = []
        for hold in self.list(limit=10**9):
            if name in hold.goldens:
                self._release(hold.doc_id, "golden changed", user)
                out.append(hold.doc_id)
        return out

    def _release(self, doc_id: str, how: str, user: str) -> None:
        self._db.write([("UPDATE golden_holds SET released=?, released_by=?, released_at=? "
                         "WHERE doc_id=?", (how, user, time.time(), doc_id))])
        self.kb.requeue_held(doc_id)


def _hold(row: tuple) -> Hold:
    doc_id, goldens, reason, held_at, released, by, at = row
    return Hold(doc_id, orjson.loads(goldens), reason, held_at, released, by, at)


# -- undoing one application ------------------------------------------------------------------
class Journal:
    """A GraphStore that writes through to ``base`` and keeps the before-image of each record
    it changes, so that ``undo`` restores the graph exactly (reads go to ``base``)."""

    def __init__(self, base: GraphStore) -> None:
        self.base = base
        self.kind = base.kind
        self._undo: list[Callable[[], None]] = []

    def __getattr__(self, name: str) -> Any:  # reads (and backend extras) go to the base
        return getattr(self.base, name)

    def put_nodes(self, nodes: Iterable[Node]) -> None:
        nodes = list(nodes)
        old = {h: n.copy() for h, n in self.base.get_nodes([n.handle for n in nodes]).items()}
        new = sorted({n.handle for n in nodes} - old.keys())
        self._undo.append(lambda: (self.base.delete_nodes(new),
                                   self.base.put_nodes(old.values())))
        self.base.put_nodes(nodes)

    def put_edges(self, edges: Iterable[Edge]) -> None:
        edges = list(edges)
        old = {k: e.copy() for k, e in self.base.get_edges([e.key for e in edges]).items()}
        new = [e.key for e in edges if e.key not in old]
        self._undo.append(lambda: (self.base.delete_edges(new),
                                   self.base.put_edges(old.values())))
        self.base.put_edges(edges)

    def delete_nodes(self, handles: Iterable[str]) -> None:
        handles = list(handles)
        nodes = [n.copy() for n in self.base.get_nodes(handles).values()]
        edges: dict[EdgeKey, Edge] = {}
        for h in handles:
            for e in self.base.neighbors(h, direction="both"):
                edges.setdefault(e.key, e.copy())
        self._undo.append(lambda: (self.base.put_nodes(nodes),
                                   self.base.put_edges(edges.values())))
        self.base.delete_nodes(handles)

    def delete_edges(self, keys: Iterable[EdgeKey]) -> None:
        keys = list(keys)
        old = [e.copy() for e in self.base.get_edges(keys).values()]
        self._undo.append(lambda: self.base.put_edges(old))
        self.base.delete_edges(keys)

    def clear(self) -> None:
        raise RuntimeError("a journaled application cannot clear the graph")

    def mark(self) -> int:
        """A point to ``undo`` back to."""
        return len(self._undo)

    def undo(self, to: int = 0) -> bool:
        """Put back every record changed since ``to`` (a ``mark``), newest change first;
        whether there was any."""
        undid = len(self._undo) > to
        while len(self._undo) > to:
            self._undo.pop()()
        return undid

    # the protocol's reads, spelled out so that the Journal is a GraphStore for type checks
    def get_nodes(self, handles: Iterable[str]) -> dict[str, Node]:
        return self.base.get_nodes(handles)

    def get_edges(self, keys: Iterable[EdgeKey]) -> dict[EdgeKey, Edge]:
        return self.base.get_edges(keys)

    def neighbors(self, handle: str, *, types: Collection[str] | None = None,
                  direction: Direction = "out", limit: int | None = None,
                  offset: int = 0) -> list[Edge]:
        return self.base.neighbors(handle, types=types, direction=direction, limit=limit,
                                   offset=offset)

    def iter_nodes(self) -> Iterator[Node]:
        return self.base.iter_nodes()


# -- the guard ----------------------------------------------------------------------------------
@dataclass
class _Verdict:
    fails: list[str]


def _broken(before: dict[str, _Verdict], after: dict[str, _Verdict]) -> list[str]:
    """The golden queries that held before and fail after."""
    return [n for n, v in after.items() if v.fails and n in before and not before[n].fails]


def _reset(builder: GraphBuilder) -> None:
    reset = getattr(builder, "reset", None)
    if reset is not None:  # the inference's caches may have seen the undone records
        reset()


class Guard:
    """Called by the builder's loop for the queued documents (``apply_all``); replays (start-up,
    followers, rebuild) apply without it: what they replay was checked when first applied."""

    def __init__(self, kb: KBProtocol, run: Runner | None, *, holds: HoldBook | None = None
                 ) -> None:
        self.kb = kb
        self.run = run
        self.holds = holds or HoldBook(kb)
        self._order = -1  # the KB position the caches below reflect
        self._goldens: dict[str, Golden] = {}
        self._before: dict[str, _Verdict] | None = None
        self.checked = 0  # golden evaluations run (for tests and benchmarks)
        self.pending = 0  # feeds of the batch being recorded that are applied but not recorded

    def close(self) -> None:
        self.holds.close()

    def forget(self) -> None:
        """Drop the cached golden queries and answers (the graph was reloaded or rebuilt)."""
        self._order = -1
        self._before = None

    def goldens(self) -> dict[str, Golden]:
        """The golden queries in force (cached while only this guard moves the KB position)."""
        now = self.kb.last_applied_order()
        if now != self._order:
            self._goldens = goldens_in_force(self.kb)
            self._before = None
            self._order = now
        return self._goldens

    def evaluate(self, store: GraphStore, goldens: dict[str, Golden] | None = None
                 ) -> dict[str, _Verdict]:
        """Each golden query's failures on ``store`` now ([]: it holds)."""
        out: dict[str, _Verdict] = {}
        if self.run is None:
            raise RuntimeError("this guard has no runner for golden queries")
        for name, g in (self.goldens() if goldens is None else goldens).items():
            self.checked += 1
            try:
                answer = self.run(store, g.program, g.params)
            except Exception as exc:  # a program that fails is a golden answer that fails
                out[name] = _Verdict([f"the query failed: {type(exc).__name__}: {exc}"])
                continue
            if answer.get("truncated"):  # a partial answer proves nothing either way
                out[name] = _Verdict([f"the answer was cut ({answer.get('reason')}): a golden "
                                      "query must answer in full"])
                continue
            out[name] = _Verdict(judge(g.expect, answer))
        return out

    def apply_all(self, builder: GraphBuilder, docs: list[Document]) -> Iterator[
            tuple[Document, Outcome]]:
        """Check and apply ``docs`` in order with ``builder``: each one's ops, its BuildError
        (changed nothing), or :class:`Held` (changed nothing). Consecutive guarded feeds are
        applied together and the golden queries run once after them; only when one breaks
        are they applied again one by one, to hold exactly the feeds that break it. Yields
        unit by unit: the builder records each before the next unit is applied."""
        i = 0
        while i < len(docs):
            j = i
            while j < len(docs) and self._guarded(docs[j]):
                j += 1
            if j == i:
                yield docs[i], self._unguarded(builder, docs[i])
                i += 1
                continue
            results = self._feeds(builder, docs[i:j])
            for k, item in enumerate(results):
                # applied to the graph, not recorded yet: a snapshot now would claim too little
                self.pending = sum(1 for _, r in results[k + 1:] if isinstance(r, list))
                yield item
            self.pending = 0
            i = j

    def _guarded(self, doc: Document) -> bool:
        return doc.kind == "feed" and bool(self.goldens()) and not self.holds.approved(doc.id)

    def _unguarded(self, builder: GraphBuilder, doc: Document) -> Outcome:
        try:
            builder.check(doc)
            ops = builder.apply(doc)
        except BuildError as exc:
            return exc
        self._passed(doc)
        return ops

    def _feeds(self, builder: GraphBuilder, segment: list[Document]
               ) -> list[tuple[Document, Outcome]]:
        goldens = self.goldens()
        if self.run is None:  # fail closed: a feed that cannot be checked waits for review
            names = sorted(goldens)
            reason = (f"golden queries are in force ({', '.join(names)}) but this builder "
                      "cannot run them: build with api.runtime.open_engine (the CLI, the "
                      "server and the worker do), or approve the feed")
            return [(doc, self._hold(doc, names, reason)) for doc in segment]
        before = self._before if self._before is not None else self.evaluate(builder.store,
                                                                              goldens)
        results: list[tuple[Document, Outcome]] = []
        after = before
        if len(segment) > 1:  # the common case: nothing breaks, one run of the golden queries
            journal, results = self._trial(builder, segment)
            if any(isinstance(r, list) and r for _, r in results):
                after = self.evaluate(builder.store, goldens)
            if _broken(before, after):
                journal.undo()
                _reset(builder)
                results, after = [], before
        if not results:
            for doc in segment:
                outcome, after = self._one(builder, doc, goldens, after)
                results.append((doc, outcome))
        self._order += sum(1 for _, r in results if isinstance(r, list))  # marked applied next
        self._before = after
        return results

    def _one(self, builder: GraphBuilder, doc: Document, goldens: dict[str, Golden],
             before: dict[str, _Verdict]) -> tuple[Outcome, dict[str, _Verdict]]:
        journal, [(_, outcome)] = self._trial(builder, [doc])
        if not isinstance(outcome, list) or not outcome:
            return outcome, before
        after = self.evaluate(builder.store, goldens)
        broken = _broken(before, after)
        if not broken:
            return outcome, after
        journal.undo()
        _reset(builder)
        reason = "; ".join(f"golden '{n}' broke: {', '.join(after[n].fails)}" for n in broken)
        return self._hold(doc, broken, reason), before

    @staticmethod
    def _trial(builder: GraphBuilder, docs: list[Document]
               ) -> tuple[Journal, list[tuple[Document, Outcome]]]:
        """Apply ``docs`` through one journal; a document the builder rejects is undone."""
        store = builder.store
        journal = Journal(store)
        builder.store = journal
        results: list[tuple[Document, Outcome]] = []
        try:
            for doc in docs:
                mark = journal.mark()
                try:
                    builder.check(doc)
                    results.append((doc, builder.apply(doc)))
                except BuildError as exc:
                    if journal.undo(mark):
                        _reset(builder)
                    results.append((doc, exc))
        except BaseException:
            journal.undo()
            raise
        finally:
            builder.store = store
        return journal, results

    def _hold(self, doc: Document, goldens: list[str], reason: str) -> Held:
        self.holds.hold(doc.id, goldens, reason)
        return Held(doc.id, reason)

    def _passed(self, doc: Document) -> None:
        self._order += 1
        self._before = None  # an unguarded document may have moved any answer
        if doc.kind == KIND:
            self._order = -1  # the golden queries changed: read them again
            name = doc.body.get("name")
            if isinstance(name, str):
                self.holds.release_for(name, user=str(doc.body.get("user", "?")))

