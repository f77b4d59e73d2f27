"""The inference builder: the core graph builder plus context-aware resolution of name-only
node specs and the merge / split checks that follow each feed.

Every decision is a deterministic function of the graph and the document being applied
(candidates and ties are taken in sorted order), so a rebuild from the KB replays the same
decisions and yields the same graph. Exact-handle feeds take the core path unchanged.

Ops-log records this module writes (``engine.oplog``; besides the core's ``+n ~n +e ~e``):
- ``ResolveOp(handle, ref, reason, score, candidates)``: a mention resolved to a node;
- ``InferenceOp("merge", {id, src, into, reason, score, before, after})``;
- ``InferenceOp("split", {id, node, part, docs, reason, scores, before, after})``.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Mapping
from dataclasses import dataclass, field
from operator import methodcaller
from pathlib import Path
from typing import Any

from engine.builder import GraphBuilder, Op, Validator
from engine.edge_types import load_registry, registered_types
from engine.inference.context import (
    Mention,
    keys_of,
    mentions_of,
    overlap,
    profile,
)
from engine.inference.handlers import apply_undo, constraint_of
from engine.inference.media_signal import MediaSignal
from engine.inference.morphy import WORDNET_DIR, Morphy, get_morphy
from engine.inference.operations import free_handle, merge_nodes, op_id, split_node
from engine.kb import KB, Document
from engine.model import EDGE_TYPES, EdgeTypes, Node, add_edge_type_source
from engine.normalize import display_name, name_key
from engine.oplog import InferenceOp, NodeOp, ResolveOp
from engine.resolve import DEFAULT_NODE_TYPE, resolve_by_name
from engine.store import GraphStore

MAX_CANDIDATES_SHOWN = 5
MAX_ATTRACTORS = 20
NEIGHBOR_SCAN = 50
_HANDLE = methodcaller("get", "handle")  # a spec's handle, None when it names only


@dataclass(frozen=True)
class Thresholds:
    """Decision thresholds on the overlap coefficient of contexts (docs/inference.md)."""

    resolve: float = 0.5  # a mention joins the best candidate covering this much of it
    link: float = 0.3  # two mentions of a node are of one sense
    attract: float = 0.5  # a split-off part joins a node of another name (Mug' -> Mug)
    bridge: float = 0.6  # two nodes of one name are found to be the same
    checks: bool = True  # run the merge / split checks after each name-only feed
    bridges: bool = True  # run the bridge-merge check (with ``checks``)


@dataclass
class _FeedState:
    doc_id: str
    ctx: dict[str, list[str]]
    used: set[str] = field(default_factory=set)
    looks: dict[str, Any] = field(default_factory=dict)  # ref -> appearance (media_signal.py)
    decisions: list[tuple[str, str, str, float, list[list[Any]]]] = field(default_factory=list)


class InferenceBuilder(GraphBuilder):
    """GraphBuilder whose name resolution and post-feed checks are the inference."""

    def __init__(
        self,
        kb: KB,
        store: GraphStore,
        *,
        default_trust: float = 0.6,
        wordnet_dir: Path | str = WORDNET_DIR,
        thresholds: Thresholds | None = None,
        validators: Mapping[str, Validator] | None = None,
        media_signal: MediaSignal | None = None,
    ) -> None:
        super().__init__(kb, store, default_trust=default_trust, resolver=self._resolve,
                         validators=validators, handlers={"undo": apply_undo})
        # This process learns the types registered in this KB (queued ones too: a feed
        # submitted after a registration may use it; the builder checks at its position).
        EDGE_TYPES.update(registered_types(kb, queued=True))
        add_edge_type_source(kb, lambda k: registered_types(k, queued=True))
        self.wordnet_dir = str(wordnet_dir)
        self.thresholds = thresholds or Thresholds()
        self.media_signal = media_signal
        self._morphy: Morphy | None = None
        self.reset()

    # -- state ----------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget derived state (before a rebuild replays the KB from the start)."""
        self._index: dict[str, set[str]] | None = None
        self._index_pending: set[str] = set()
        self._feed: _FeedState | None = None
        self.op_records: dict[str, tuple[str, InferenceOp]] = {}
        self.cannot_link: set[frozenset[str]] = set()
        self.pinned: set[str] = set()
        self.edge_types.reset()
        self._registry_loaded = False
        self._constraints_loaded = False

    @property
    def morphy(self) -> Morphy:
        if self._morphy is None:
            self._morphy = get_morphy(self.wordnet_dir)
        return self._morphy

    def lemma(self, name: str) -> str:
        return self.morphy.lemma(name)

    def _ensure_index(self) -> dict[str, set[str]]:
        """lemma key -> handles, built on first need and kept up to date from the ops."""
        if self._index is None:
            index: dict[str, set[str]] = defaultdict(set)
            for node in self.store.iter_nodes():
                index[self.lemma(node.name)].add(node.handle)
            self._index = index
            self._index_pending.clear()
        elif self._index_pending:
            for node in self.store.get_nodes(sorted(self._index_pending)).values():
                self._index[self.lemma(node.name)].add(node.handle)
            self._index_pending.clear()
        return self._index

    def _note_ops(self, ops: list[Op]) -> None:
        if self._index is None:
            return
        for op in ops:
            if isinstance(op, NodeOp) and op.kind == "+n":
                self._index_pending.add(op.handle)

    def candidates(self, lemma: str, type_: str) -> list[Node]:
        """Existing nodes of ``type_`` whose name lemmatizes to ``lemma``, by handle."""
        index = self._ensure_index()
        handles = sorted(index.get(lemma, ()))
        got = self.store.get_nodes(handles)
        return [got[h] for h in handles
                if h in got and got[h].type == type_ and self.lemma(got[h].name) == lemma]

    def registry(self) -> EdgeTypes:
        """The edge-type registry as of the last document applied here (after a snapshot
        start, the registrations before the snapshot are loaded on this first need)."""
        self._ensure_registry(None)
        return self.edge_types

    def _ensure_registry(self, before_order: int | None) -> None:
        if not self._registry_loaded:
            self._registry_loaded = True
            load_registry(self.edge_types, self.kb, before_order=before_order)

    def _ensure_constraints(self, doc: Document) -> None:
        """Constraints from undo documents, and the edge types registered, before ``doc``
        (after a snapshot start, those documents are not replayed)."""
        self._ensure_registry(doc.applied_order)
        if self._constraints_loaded:
            return
        self._constraints_loaded = True
        limit = doc.applied_order if doc.applied_order is not None else float("inf")
        for undo in self.kb.list_documents(kind="undo", status="applied", limit=10**9):
            if undo.applied_order is not None and undo.applied_order < limit:
                for _, _, ops in self.kb.ops(undo.id):
                    for op in ops:
                        constraint_of(self, op)

    # -- applying -------------------------------------------------------------------------
    def apply(self, doc: Document) -> list[Op]:
        self._ensure_constraints(doc)
        ops = super().apply(doc)
        self._note_ops(ops)
        return ops

    def apply_feed(self, doc: Document) -> list[Op]:
        specs = doc.body.get("nodes", [])
        if all(map(_HANDLE, specs)):  # (C-level: 265K specs for all of WordNet)
            return super().apply_feed(doc)  # exact handles: the core union, nothing to infer
        self._ensure_index()
        state = self._begin(doc)
        self._feed = state
        try:
            ops = super().apply_feed(doc)
        finally:
            self._feed = None
        self._note_ops(ops)
        self._ensure_index()
        ops.extend(self._record_mentions(doc, state))
        if self.thresholds.checks:
            self._checks(doc, state, ops)
        return ops

    def _begin(self, doc: Document) -> _FeedState:
        """Each name-only spec's context: its own context names and its feed neighbors."""
        body = doc.body
        names: dict[str, str] = {}
        refs: dict[str, dict[str, Any]] = {}
        for s in body.get("nodes", []):
            ref = s.get("ref") or s.get("handle") or name_key(s["name"])
            refs[ref] = s
            names[ref] = s.get("name") or display_name(s["handle"])
        around: dict[str, list[str]] = defaultdict(list)
        for e in body.get("edges", []):
            if e["src"] in names and e["dst"] in names:
                around[e["src"]].append(names[e["dst"]])
                around[e["dst"]].append(names[e["src"]])
        ctx = {
            ref: keys_of(self.morphy, list(s.get("context") or ()) + around[ref],
                         exclude=self.lemma(names[ref]))
            for ref, s in refs.items() if not s.get("handle")
        }
        sig = self.media_signal
        return _FeedState(doc.id, ctx, looks=sig.looks(body) if sig is not None else {})

    # -- resolution (the decision resolve_by_name stands for in the core) ---------------------
    def _resolve(
        self, store: GraphStore, spec: Mapping[str, Any], pending: Mapping[str, Node]
    ) -> str:
        if spec.get("handle"):
            return spec["handle"]
        st = self._feed
        if st is None:  # called outside a feed (e.g. by another layer): the core rule
            return resolve_by_name(store, spec, pending)
        name = display_name(spec["name"])
        ref = spec.get("ref") or name_key(name)
        type_ = spec.get("type") or DEFAULT_NODE_TYPE
        lemma = self.lemma(name)
        ctx = st.ctx.get(ref, [])
        cands = self.candidates(lemma, type_)
        for node in cands:  # the same document applied again: the same node, no new mention
            if any(m[0] == st.doc_id and m[1] == ref for m in mentions_of(node)):
                st.used.add(node.handle)
                return node.handle
        # Distinct refs of one feed are distinct nodes (the feed said so).
        cands = [n for n in cands if n.handle not in st.used and n.handle not in pending]
        handle, reason, score, shown = self.decide(name, ctx, cands, look=st.looks.get(ref))
        if handle is None:
            handle = free_handle(store, name, type_, taken=_Taken(pending, st.used))
        st.used.add(handle)
        st.decisions.append((ref, handle, reason, score, shown))
        return handle

    def decide(
        self, name: str, ctx: list[str], cands: list[Node], *, look: Any = None
    ) -> tuple[str | None, str, float, list[list[Any]]]:
        """(handle or None for a new node, reason, score, scored candidates) for a mention
        of ``name`` with context keys ``ctx`` among ``cands``; ``look``: the mention's
        appearance, scored by the media signal where a candidate has one."""
        lemma = self.lemma(name)
        if not cands:
            return None, f"new: no node is named '{lemma}'", 0.0, []
        profiles = [profile(self.store, self.morphy, n) for n in cands]
        shared = _shared(profiles)
        sig = self.media_signal if look is not None else None
        looks = [sig.look(self.store, look, n) if sig else None for n in cands]
        seen = any(lk is not None for lk in looks)
        scored = sorted(
            (((sig.combine if sig else _context)(overlap(ctx, p, ignore=shared), lk), n)
             for p, n, lk in zip(profiles, cands, looks, strict=True)),
            key=lambda t: (-t[0], -len(mentions_of(t[1])), t[1].handle),
        )
        shown = [[n.handle, s] for s, n in scored[:MAX_CANDIDATES_SHOWN]]
        best_score, best = scored[0]
        if best_score >= self.thresholds.resolve:
            return best.handle, "context and appearance" if seen else "context", best_score, shown
        if seen:
            return (None, "new: neither its context nor its appearance matches a node of that "
                    "name", best_score, shown)
        index = self._ensure_index()
        if not any(k in index for k in ctx):
            dominant = min(cands, key=lambda n: (-len(mentions_of(n)), n.handle))
            return (dominant.handle, "name: none of its context is in the graph yet", 0.0,
                    shown)
        return None, "new: its context matches no node of that name", best_score, shown

    def _record_mentions(self, doc: Document, st: _FeedState) -> list[Op]:
        """Keep each resolved mention on its node, so later decisions can see it."""
        ops: list[Op] = []
        copies: dict[str, Node] = {}
        for ref, handle, reason, score, shown in st.decisions:
            node = copies.get(handle)
            if node is None:
                live = self.store.get_nodes([handle]).get(handle)
                if live is None:
                    continue
                node = copies[handle] = live.copy()
            node.mentions.append([doc.id, ref, st.ctx.get(ref, [])])
            ops.append(ResolveOp(handle, ref, reason, score, shown))
        if copies:
            self.store.put_nodes(copies.values())
        return ops

    # -- merge and split checks -----------------------------------------------------------
    def _checks(self, doc: Document, st: _FeedState, ops: list[Op]) -> None:
        check = {h for _, h, *_ in st.decisions}
        for s in doc.body.get("nodes", []):  # name-built nodes next to this feed's exact ones
            if s.get("handle"):
                for e in self.store.neighbors(s["handle"], direction="both",
                                              limit=NEIGHBOR_SCAN):
                    check.add(e.dst if e.src == s["handle"] else e.src)
        for h in sorted(check):
            self._check_split(doc, h, ops)
        if self.thresholds.bridges:
            for h in sorted(check):
                self._check_bridge(doc, h, ops)

    def _append(self, doc: Document, ops: list[Op], kind: str, payload: dict[str, Any]) -> None:
        oid = op_id(doc.id, len(ops), kind)
        op = InferenceOp(kind, {"id": oid, **payload})
        ops.append(op)
        self.op_records[oid] = (doc.id, op)

    def components(self, mentions: list[Mention]) -> list[list[int]]:
        """Mentions of one sense: connected components of 'contexts overlap >= link'."""
        parent = list(range(len(mentions)))

        def find(i: int) -> int:
            while parent[i] != i:
                parent[i] = parent[parent[i]]
                i = parent[i]
            return i

        sets = [set(m[2]) for m in mentions]
        for i in range(len(mentions)):
            for j in range(i + 1, len(mentions)):
                if find(i) != find(j) and overlap(sets[i], sets[j]) >= self.thresholds.link:
                    parent[find(j)] = find(i)
        groups: dict[int, list[int]] = defaultdict(list)
        for i in range(len(mentions)):
            groups[find(i)].append(i)
        return sorted(groups.values(), key=lambda g: g[0])

    def _check_split(self, doc: Document, handle: str, ops: list[Op]) -> None:
        """Split off each group of mentions that, re-resolved now, would not join the rest
        of its node (polysemy), and merge it where it belongs (Fig. 6.3)."""
        node = self.store.get_nodes([handle]).get(handle)
        if node is None or handle in self.pinned:
            return
        ms = mentions_of(node)
        if len(ms) < 2:
            return
        comps = self.components(ms)
        if len(comps) < 2:
            return
        main = max(comps, key=lambda g: (len(g), -g[0]))
        index = self._ensure_index()
        own = self.lemma(node.name)
        for group in comps:
            if group is main:
                continue
            node = self.store.get_nodes([handle])[handle]
            docs = frozenset(ms[i][0] for i in group)
            ctx = keys_of(self.morphy, [k for i in group for k in ms[i][2]], exclude=own)
            if not any(self._known_elsewhere(k, handle) for k in ctx):
                continue  # nothing known about this part: no evidence against the node
            rest = overlap(ctx, profile(self.store, self.morphy, node, skip_docs=docs))
            if self.media_signal is not None:  # a part that looks like the rest stays
                rest = self.media_signal.combine(
                    rest, self.media_signal.split_look(self.store, node, docs))
            if rest >= self.thresholds.resolve:
                continue
            best, best_score, why = self._home_of(node, docs, ctx)
            part = free_handle(self.store, node.name, node.type)
            rec = split_node(self.store, handle, docs, at=doc.received_at, belief=self.belief,
                             new_handle=part)
            index[own].add(part)
            reason = (f"mentions from {len(docs)} document(s) overlap the rest of the node "
                      f"by {rest} < {self.thresholds.resolve}")
            self._append(doc, ops, "split", {
                "node": handle, "part": part, "docs": sorted(docs), "reason": reason,
                "scores": {"rest": rest, **({best.handle: best_score} if best else {})},
                **rec})
            if best is not None:
                self._merge(doc, ops, part, best.handle, best_score, why)

    def _known_elsewhere(self, key: str, handle: str) -> bool:
        """Whether a node named ``key`` is known other than as a neighbor of ``handle``
        only (an image first seen on this node says nothing against it)."""
        index = self._ensure_index()
        for x in sorted(index.get(key, ()))[:5]:
            if x == handle:
                continue
            ends = {e.dst if e.src == x else e.src
                    for e in self.store.neighbors(x, direction="both", limit=4)}
            if ends - {handle} or handle not in ends:
                return True
        return False

    def _home_of(
        self, node: Node, docs: frozenset[str], ctx: list[str]
    ) -> tuple[Node | None, float, str]:
        """The node a split-off part belongs to: another node of the same name, or a node
        of another name next to its neighbors (an attractor), if one matches well enough."""
        t = self.thresholds
        scored: list[tuple[float, str, Node, str]] = []
        for other in self.candidates(self.lemma(node.name), node.type):
            if other.handle != node.handle and not self._apart(node.handle, docs, other):
                s = overlap(ctx, profile(self.store, self.morphy, other))
                if s >= t.resolve:
                    scored.append((s, other.handle, other, "same name, matching context"))
        near: dict[str, int] = defaultdict(int)
        parts: set[str] = set()
        for e in self.store.neighbors(node.handle, direction="both"):
            if not set(e.sources) & docs:
                continue
            u = e.dst if e.src == node.handle else e.src
            parts.add(u)
            for f in self.store.neighbors(u, direction="both", limit=NEIGHBOR_SCAN):
                w = f.dst if f.src == u else f.src
                if w not in (node.handle, u):
                    near[w] += 1
        ranked = sorted(near, key=lambda w: (-near[w], w))[:MAX_ATTRACTORS]
        got = self.store.get_nodes(ranked)
        for w in ranked:
            other = got.get(w)
            if other is None or other.type != node.type or self._apart(node.handle, docs, other):
                continue
            s = overlap(ctx, profile(self.store, self.morphy, other))
            if s >= t.attract and near[w] >= max(2, len(parts) / 2):
                scored.append((s, w, other, f"shares {near[w]} neighbor(s) of the part"))
        if not scored:
            return None, 0.0, ""
        s, _, best, why = min(scored, key=lambda x: (-x[0], x[1]))
        return best, s, why

    def _linked_out(self, a: str, b: str) -> bool:
        return frozenset((a, b)) in self.cannot_link

    def _apart(self, handle: str, docs: frozenset[str] | set[str], other: Node) -> bool:
        """Whether the node ``handle``, named by the documents ``docs``, must stay apart from
        ``other``: an undo separated them, or one document named both. Distinct refs of one
        feed are distinct nodes by the feed's own account, so no merge may join them; every
        merge candidate passes this test, and ``_merge`` checks it once more."""
        return self._linked_out(handle, other.handle) or bool(docs & named_by(other))

    def _check_bridge(self, doc: Document, handle: str, ops: list[Op]) -> None:
        """Merge two nodes of one name whose contexts have come to agree."""
        node = self.store.get_nodes([handle]).get(handle)
        if node is None or not mentions_of(node):
            return
        mine = named_by(node)
        others = [o for o in self.candidates(self.lemma(node.name), node.type)
                  if o.handle != handle and not self._apart(handle, mine, o)]
        if not others:
            return
        prof = profile(self.store, self.morphy, node)
        best: tuple[float, str] | None = None
        for other in others:
            s = overlap(prof, profile(self.store, self.morphy, other))
            if s >= self.thresholds.bridge and (best is None or (-s, other.handle) < best):
                best = (-s, other.handle)
        if best is None:
            return
        other = self.store.get_nodes([best[1]])[best[1]]
        # The node with fewer mentions goes into the one with more (ties: into the lower handle).
        a, b = sorted([node, other], key=lambda n: (-len(mentions_of(n)), n.handle))
        self._merge(doc, ops, b.handle, a.handle, -best[0], "same name, contexts agree")

    def _merge(self, doc: Document, ops: list[Op], src: str, into: str, score: float,
               why: str) -> None:
        got = self.store.get_nodes([src, into])
        if self._apart(src, named_by(got[src]), got[into]):
            return  # the one rule no merge may break (a caller's candidate filter missed it)
        rec = merge_nodes(self.store, src, into, at=doc.received_at, belief=self.belief)
        self._append(doc, ops, "merge", {"src": src, "into": into, "reason": why,
                                         "score": score, **rec})


def _context(score: float, _look: float | None) -> float:
    return score


def named_by(node: Node) -> set[str]:
    """The documents that named ``node`` (its sources and its mentions' documents)."""
    return set(node.sources).union(m[0] for m in mentions_of(node))


def _shared(profiles: list[set[str]]) -> set[str]:
    """Keys in the profiles of two or more candidates: they say nothing about which one."""
    if len(profiles) < 2:
        return set()
    seen: set[str] = set()
    out: set[str] = set()
    for p in profiles:
        out |= p & seen
        seen |= p
    return out


class _Taken:
    """Handles a new node may not take: this feed's pending nodes and resolved handles."""

    def __init__(self, pending: Mapping[str, Node], used: set[str]) -> None:
        self.pending, self.used = pending, used

    def __contains__(self, handle: object) -> bool:
        return handle in self.pending or handle in self.used
