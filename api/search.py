"""Search over node names and handles: exact, prefix and fuzzy, fast on WordNet's ~270K nodes.

Why an index of its own: the store's ``find_nodes`` answers exact names only. Here every node
contributes its normalized name and handle (lower case, ``_`` as a space) to a sorted list, so
a prefix is a binary search (O(log n + hits)); fuzzy matching (rapidfuzz's normalized
Indel ratio) only compares keys of a compatible length that start like the query, kept in
buckets by (first letter, length). The
index follows the graph through the builder's operations (``+n`` / ``~n`` / ``-n``).

Example::

    index = SearchIndex(); index.rebuild(store)
    index.search(store, "mug", limit=10)  # [Hit(handle='mug.n.04', ...), ...]
"""

from __future__ import annotations

import bisect
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from rapidfuzz import fuzz, process

from engine.oplog import InferenceOp, NodeOp, OpRecord
from engine.store import GraphStore

FUZZY_CUTOFF = 65.0  # normalized similarity in [0, 100]
PREFIX_SCAN = 2000  # most prefix entries looked at before ranking


def normalize(text: str) -> str:
    """The form keys and queries are compared in."""
    return " ".join(text.replace("_", " ").lower().split())


@dataclass(frozen=True, slots=True)
class Hit:
    handle: str
    name: str
    type: str
    belief: float
    match: str  # exact | prefix | fuzzy
    score: float  # 100 for exact, lower is farther
    matched: str  # the key that matched (a name or a handle)

    def to_dict(self) -> dict[str, Any]:
        return {"handle": self.handle, "name": self.name, "type": self.type,
                "belief": self.belief, "match": self.match, "score": round(self.score, 2),
                "matched": self.matched}


class SearchIndex:
    """Sorted (key, handle) pairs plus length buckets of distinct keys for fuzzy matching."""

    def __init__(self) -> None:
        self._entries: list[tuple[str, str]] = []
        self._keys_of: dict[str, tuple[str, ...]] = {}
        self._handles_of: dict[str, set[str]] = defaultdict(set)
        self._buckets: dict[tuple[str, int], list[str]] | None = None  # lazily

    def __len__(self) -> int:
        return len(self._keys_of)

    @staticmethod
    def _keys(handle: str, name: str) -> tuple[str, ...]:
        a, b = normalize(name), normalize(handle)
        return tuple(k for k in ((a, b) if a != b else (a,)) if k)

    def rebuild(self, store: GraphStore) -> None:
        """Index every node of ``store`` (O(n log n); about a second on WordNet)."""
        keys_of: dict[str, tuple[str, ...]] = {}
        handles_of: dict[str, set[str]] = defaultdict(set)
        entries: list[tuple[str, str]] = []
        for node in store.iter_nodes():
            keys = self._keys(node.handle, node.name)
            keys_of[node.handle] = keys
            for key in keys:
                handles_of[key].add(node.handle)
                entries.append((key, node.handle))
        entries.sort()
        self._entries, self._keys_of, self._handles_of = entries, keys_of, handles_of
        self._buckets = None
        self._fuzzy("", 1)  # build the fuzzy buckets now, not on the first search

    def put(self, handle: str, name: str) -> None:
        keys = self._keys(handle, name)
        if self._keys_of.get(handle) == keys:
            return
        self.remove(handle)
        self._keys_of[handle] = keys
        for key in keys:
            bisect.insort(self._entries, (key, handle))
            owners = self._handles_of[key]
            if not owners and self._buckets is not None:
                self._buckets.setdefault((key[0], len(key)), []).append(key)
            owners.add(handle)

    def remove(self, handle: str) -> None:
        keys = self._keys_of.pop(handle, None)
        if keys is None:
            return
        for key in keys:
            i = bisect.bisect_left(self._entries, (key, handle))
            if i < len(self._entries) and self._entries[i] == (key, handle):
                del self._entries[i]
            owners = self._handles_of.get(key)
            if owners is not None:
                owners.discard(handle)
                if not owners:
                    del self._handles_of[key]
                    bucket = (self._buckets or {}).get((key[0], len(key)))
                    if bucket is not None and key in bucket:
                        bucket.remove(key)

    def apply_ops_for(self, store: GraphStore) -> Callable[[list[OpRecord]], None]:
        """A listener that keeps the index in step with the builder's operations."""

        def listener(ops: list[OpRecord]) -> None:
            touched: set[str] = set()
            for op in ops:
                # names change only by node records and the inference's merge / split / undo
                # (recheck every node they name or had in their before-image)
                if isinstance(op, NodeOp | InferenceOp):
                    touched.update(op.handles())
            if not touched:
                return
            found = store.get_nodes(touched)
            for handle in touched:
                node = found.get(handle)
                if node is None:
                    self.remove(handle)
                else:
                    self.put(handle, node.name)

        return listener

    # -- queries --------------------------------------------------------------------------
    def _prefix(self, q: str) -> list[tuple[str, str]]:
        i = bisect.bisect_left(self._entries, (q, ""))
        out = []
        entries = self._entries
        while i < len(entries) and len(out) < PREFIX_SCAN and entries[i][0].startswith(q):
            out.append(entries[i])
            i += 1
        return out

    def _fuzzy(self, q: str, limit: int) -> list[tuple[str, float]]:
        if self._buckets is None:
            buckets: dict[tuple[str, int], list[str]] = defaultdict(list)
            for key in self._handles_of:
                buckets[(key[0], len(key))].append(key)
            self._buckets = dict(buckets)
        n = len(q)
        if not n:
            return []
        # ratio = 2 * matches / (len1 + len2) >= c  needs  min/max length >= c / (2 - c)
        c = FUZZY_CUTOFF / 100.0
        lo, hi = max(int(n * c / (2 - c)), 1), int(n * (2 - c) / c) + 1
        # Typos rarely hit the first letter: compare keys starting like the query, or with
        # its second letter (a dropped or swapped first letter). O(keys in those buckets).
        firsts = dict.fromkeys(q[:2])
        found: list[tuple[str, float]] = []
        for first in firsts:
            for length in range(lo, hi + 1):
                choices = self._buckets.get((first, length))
                if choices:
                    for key, score, _ in process.extract(q, choices, scorer=fuzz.ratio,
                                                         processor=None, limit=limit,
                                                         score_cutoff=FUZZY_CUTOFF):
                        found.append((key, score))
        found.sort(key=lambda ks: (-ks[1], len(ks[0]), ks[0]))
        return found[:limit]

    def search(self, store: GraphStore, query: str, *, limit: int = 20,
               type: str | None = None, fuzzy: bool = True) -> list[Hit]:
        """Best matches first: exact, then prefix (shorter keys first), then fuzzy."""
        q = normalize(query)
        if not q:
            return []
        ranked: dict[str, tuple[tuple[Any, ...], str, float, str]] = {}

        def offer(handle: str, rank: tuple[Any, ...], match: str, score: float, key: str
                  ) -> None:
            if handle not in ranked or rank < ranked[handle][0]:
                ranked[handle] = (rank, match, score, key)

        for key, handle in self._prefix(q):
            if key == q:
                offer(handle, (0, 0, handle), "exact", 100.0, key)
            else:
                score = 100.0 * len(q) / len(key)
                offer(handle, (1, len(key), key, handle), "prefix", score, key)
        if fuzzy and len(ranked) < limit:
            for key, score in self._fuzzy(q, limit):
                for handle in sorted(self._handles_of.get(key, ())):
                    offer(handle, (2, -score, len(key), handle), "fuzzy", score, key)
        order = sorted(ranked.items(), key=lambda kv: kv[1][0])
        hits: list[Hit] = []
        step = limit if type is None else max(limit * 4, 64)
        for i in range(0, len(order), step):  # fetch nodes a page at a time
            chunk = order[i:i + step]
            nodes = store.get_nodes([h for h, _ in chunk])
            for handle, (_, match, score, key) in chunk:
                node = nodes.get(handle)
                if node is None or (type is not None and node.type != type):
                    continue
                hits.append(Hit(handle, node.name, node.type, node.belief, match, score, key))
                if len(hits) >= limit:
                    return hits
        return hits
