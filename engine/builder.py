"""The graph builder: applies queued KB documents to the graph store by the union of eq. 6.1.

Applying is idempotent: a record is written only when the document changes it, so applying a
document twice changes nothing. Each change is a typed record in the KB's operations log
(``engine.oplog``): ``NodeOp('+n' | '~n', handle)``, ``EdgeOp('+e' | '~e', src, type, dst)``
(other layers add their own kinds, e.g. merge and split).
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Callable, Container, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from operator import attrgetter
from typing import Any

from engine import edge_types, feedback, labels, trust
from engine.belief import noisy_or, posterior
from engine.documents import BuildError, Handler, Op
from engine.golden_guard import Guard, Held
from engine.kb import KB, Document
from engine.memory import MemoryStore
from engine.model import (
    NODE_TYPES,
    Edge,
    EdgeKey,
    EdgeTypes,
    Node,
    UnknownEdgeType,
    register_node_type,
)
from engine.normalize import display_name
from engine.oplog import EdgeOp, NodeOp, added_edges, added_nodes
from engine.resolve import DEFAULT_NODE_TYPE, Resolver, resolve_by_name
from engine.store import GraphStore

log = logging.getLogger(__name__)

__all__ = ["BuildError", "BuildReport", "GraphBuilder", "Handler", "Op", "Validator"]

# A kind's schema check on a queued document: raises ValueError saying which field is wrong.
Validator = Callable[[Document], None]

# Documents read from the queue at once when no golden query checks them batch by batch.
FETCH = 4


@dataclass
class BuildReport:
    applied: int = 0
    rejected: int = 0
    held: int = 0  # feeds held for review by the golden guard (engine.golden_guard)
    ops: int = 0
    nodes: int = 0
    edges: int = 0
    rejections: list[tuple[str, str]] = field(default_factory=list)


class GraphBuilder:
    """Turns KB documents into graph records. ``resolver`` is the name-resolution decision;
    ``validators`` (kind -> schema check, ``ingest.documents``) vet each queued document
    before it is applied, whatever path brought it into the KB."""

    def __init__(
        self,
        kb: KB,
        store: GraphStore,
        *,
        default_trust: float = 0.6,
        resolver: Resolver = resolve_by_name,
        validators: Mapping[str, Validator] | None = None,
        handlers: Mapping[str, Handler] | None = None,
    ) -> None:
        self.kb = kb
        self.store = store
        self.default_trust = default_trust
        self.resolver = resolver
        self.validators: dict[str, Validator] = dict(validators or {})
        # Every kind of KB document this builder applies, registered here where it is built
        # (not by importing a module for its side effect); ``handlers`` adds or replaces kinds.
        self.handlers: dict[str, Handler] = {
            "feed": type(self).apply_feed, "feedback": feedback.apply_feedback,
            "edit": feedback.apply_edit, trust.KIND: trust.apply_trust,
            edge_types.KIND: edge_types.apply_edge_type, labels.KIND: labels.apply_label,
            **(handlers or {})}
        self._doc_source: dict[str, str] = {}
        self._trust: dict[str, float] = kb.trust()
        self._prior_cache: dict[tuple[str, ...], float] = {}
        # The edge-type registry as of the position being applied (edge_type documents).
        self.edge_types = EdgeTypes()
        # Checks each queued document against the golden queries (set by the runtime).
        self.guard: Guard | None = None
        # Shortcuts for the common records of a large feed (a new node or edge built with
        # what its spec asserts at once); off, every record takes the general merge path
        # (tests/test_builder_fastpath.py: both give the same graph and ops).
        self.bulk = True

    # -- driving --------------------------------------------------------------------------
    def run(
        self,
        *,
        batch: int = 64,
        max_docs: int | None = None,
        on_applied: Callable[[Document, int], None] | None = None,
    ) -> BuildReport:
        """Apply queued documents until the queue is empty (or ``max_docs`` are done)."""
        report = BuildReport()
        while True:
            done = report.applied + report.rejected + report.held
            if max_docs is not None and done >= max_docs:
                break
            size = batch if max_docs is None else min(batch, max_docs - done)
            if self.guard is None or not self.guard.goldens():
                # No golden query checks a batch as a whole, so read the queue a few
                # documents at a time: each body is parsed just before it is applied and freed
                # after (all of WordNet's 59 bodies parsed at once held 350 MB more, and the
                # CPU paid for the fresh pages: 0.3-0.5 s of the drain's 5 s).
                size = min(size, FETCH)
            docs = self.kb.queued(size)
            if not docs:
                break
            outcomes = (self._apply_each(docs) if self.guard is None
                        else self.guard.apply_all(self, docs))
            for doc, outcome in outcomes:
                if isinstance(outcome, Held):  # the guard held it: out of the queue, unapplied
                    report.held += 1
                    continue
                if isinstance(outcome, BuildError):
                    self.kb.mark_rejected(doc.id, str(outcome))
                    report.rejected += 1
                    report.rejections.append((doc.id, str(outcome)))
                    continue
                ops = outcome
                self.kb.mark_applied(doc.id, ops)
                report.applied += 1
                report.ops += len(ops)
                kinds = Counter(map(_kind, ops))  # one C loop over a large feed's records
                report.nodes += kinds["+n"]
                report.edges += kinds["+e"]
                if on_applied is not None:
                    on_applied(doc, len(ops))
        return report

    def _apply_each(self, docs: list[Document]) -> Iterator[tuple[Document, list[Op] | BuildError]]:
        """Each document's ops, or the BuildError it was rejected with (lazily: the loop
        records one before the next is applied)."""
        for doc in docs:
            try:
                self.check(doc)
                yield doc, self.apply(doc)
            except BuildError as exc:
                yield doc, exc

    def check(self, doc: Document) -> None:
        """Raise BuildError (and change nothing) if a queued document does not match its
        kind's schema: the API checks what it receives, but not every document came that way.
        A document the KB sealed (``KB.sealed``: the parser validated exactly this body)
        skips the schema; replays skip this: an applied document passed it when first applied."""
        if not isinstance(doc.body, dict):
            raise BuildError(f"a '{doc.kind}' document's body must be a JSON object, "
                             f"got {type(doc.body).__name__}")
        validate = self.validators.get(doc.kind)
        if validate is None or self.kb.sealed(doc):  # sealed: validated at submission
            return
        try:
            validate(doc)
        except ValueError as exc:
            raise BuildError(str(exc)) from None

    def apply(self, doc: Document) -> list[Op]:
        """Apply one document to the store; returns the operations performed."""
        self._doc_source[doc.id] = doc.source
        handler = self.handlers.get(doc.kind)
        if handler is None:
            raise BuildError(f"no handler for documents of kind '{doc.kind}' in this "
                             f"{type(self).__name__} (it applies: {', '.join(sorted(self.handlers))})")
        return handler(self, doc)

    def replay(self, docs: Iterable[Document]) -> int:
        """Re-apply already applied documents (start-up or rebuild); returns the op count."""
        return sum(len(self.apply(doc)) for doc in docs)

    # -- beliefs --------------------------------------------------------------------------
    def set_trust(self, source: str, trust: float) -> None:
        self.kb.set_trust(source, trust)
        self._trust[source] = trust
        self._prior_cache.clear()

    def belief(self, item: Node | Edge) -> float:
        """The item's belief from its sources' trust and its feedback (engine.belief)."""
        return posterior(self.source_prior(item.sources), item.approvals, item.disapprovals)

    def source_prior(self, doc_ids: Iterable[str]) -> float:
        """Noisy-or over the distinct sources of the documents that asserted an item."""
        ids = tuple(doc_ids)
        prior = self._prior_cache.get(ids)
        if prior is None:
            missing = [d for d in ids if d not in self._doc_source]
            if missing:
                self._doc_source.update(self.kb.sources_of(missing))
            sources = sorted({self._doc_source.get(d, "?") for d in ids})
            prior = noisy_or(self._trust.get(s, self.default_trust) for s in sources)
            self._prior_cache[ids] = prior
        return prior

    # -- feeds (eq. 6.1) ------------------------------------------------------------------
    def apply_feed(self, doc: Document) -> list[Op]:
        body = doc.body
        ops: list[Op] = []
        # What a record asserted only by this document is believed (the common case).
        fresh = posterior(self.source_prior((doc.id,)))
        existing, pending, ref_handle, created = self._resolve_nodes(
            doc, body.get("nodes", []), ops, fresh)
        changed_nodes = self._settle_nodes(doc, existing, pending, created, fresh, ops)
        edges = self._feed_edges(doc, body.get("edges", []), ref_handle, fresh)
        changed_edges = self._settle_edges(doc, edges, created, ops)
        if changed_nodes:
            self.store.put_nodes(changed_nodes)
        if changed_edges:
            self.store.put_edges(changed_edges)
        return ops

    def _resolve_nodes(
        self, doc: Document, specs: list[dict[str, Any]], ops: list[Op], fresh: float
    ) -> tuple[Mapping[str, Node | None], dict[str, Node], dict[str, str], Container[str]]:
        """Each spec's node, merged with what the spec asserts: (the stored records read,
        the merged records by handle, ref -> handle, the handles not in the store before
        this feed). Appends ``+n`` ops."""
        store, resolver, doc_id, at = self.store, self.resolver, doc.id, doc.received_at
        bulk = self.bulk
        # Exact handles first, in one batched read; then names (which may refer to them).
        named = [s for s in specs if not s.get("handle")]
        if bulk and not named:
            return self._resolve_exact(doc, specs, ops, fresh)
        exact = [s for s in specs if s.get("handle")] if named else specs
        handles = [s["handle"] for s in exact]
        existing: dict[str, Node | None] = dict.fromkeys(handles)
        existing.update(store.get_nodes(handles))
        pending: dict[str, Node] = {}
        ref_handle: dict[str, str] = {}
        created: set[str] = set()
        for spec in exact + named:
            handle = resolver(store, spec, pending)
            ref_handle[spec.get("ref") or handle] = handle
            node = pending.get(handle)
            if node is None:
                if handle in existing:
                    old = existing[handle]
                else:
                    old = existing[handle] = store.get_nodes([handle]).get(handle)
                if old is None:
                    created.add(handle)
                    type_ = spec.get("type") or DEFAULT_NODE_TYPE
                    if bulk and type_ in NODE_TYPES and "media" not in spec:  # a new node,
                        props = spec.get("props")  # built with what the spec asserts at once
                        pending[handle] = Node(
                            handle, spec.get("name") or display_name(handle), type_, fresh,
                            dict(props) if props else {}, [], [doc_id], at, at)
                        ops.append(NodeOp("+n", handle))
                        continue
                    node = self._new_node(handle, spec, at)
                    ops.append(NodeOp("+n", handle))
                else:
                    node = old.copy()
                pending[handle] = node
            _merge_node(node, spec, doc_id)
        return existing, pending, ref_handle, created

    def _resolve_exact(
        self, doc: Document, specs: list[dict[str, Any]], ops: list[Op], fresh: float
    ) -> tuple[Mapping[str, Node | None], dict[str, Node], dict[str, str], Container[str]]:
        """``_resolve_nodes`` of a feed whose every spec has a handle (WordNet's): a spec
        with a handle denotes that handle (every resolver's rule, so none is asked), and a
        new node is built with what its spec asserts at once. Same records, same ops."""
        store, doc_id, at = self.store, doc.id, doc.received_at
        # The records stored before this feed: the memory store's own mapping (nothing is
        # written until the feed is settled), another store's in one batched read.
        stored: Mapping[str, Node | None] = (
            store.nodes_by_handle if isinstance(store, MemoryStore)
            else store.get_nodes([s["handle"] for s in specs]))
        pending: dict[str, Node] = {}
        ref_handle: dict[str, str] = {}
        created: dict[str, None] = {}  # in the order first seen: the order of the +n ops
        types = NODE_TYPES
        for spec in specs:
            handle = spec["handle"]
            ref_handle[spec.get("ref") or handle] = handle
            node = pending.get(handle)
            if node is None:
                old = stored.get(handle)
                if old is None:
                    created[handle] = None
                    type_ = spec.get("type") or DEFAULT_NODE_TYPE
                    if type_ in types and "media" not in spec:
                        props = spec.get("props")
                        pending[handle] = Node(
                            handle, spec.get("name") or display_name(handle), type_, fresh,
                            dict(props) if props else {}, [], [doc_id], at, at)
                        continue
                    node = self._new_node(handle, spec, at)
                else:
                    node = old.copy()
                pending[handle] = node
            _merge_node(node, spec, doc_id)
        ops.extend(added_nodes(created))
        return stored, pending, ref_handle, created

    def _settle_nodes(
        self, doc: Document, existing: Mapping[str, Node | None], pending: dict[str, Node],
        created: Container[str], fresh: float, ops: list[Op],
    ) -> list[Node]:
        """Beliefs of the merged nodes; the new and changed ones (appends ``~n`` ops).
        ``created``: the handles not stored before this feed (a feed-sized container: asking
        it, not the store's mapping of every node, keeps the lookups in the cache)."""
        changed: list[Node] = []
        for handle, node in pending.items():
            if handle in created:  # new: this document is its only evidence, no feedback yet
                node.belief = fresh
                changed.append(node)
                continue
            old = existing[handle]
            node.belief = self.belief(node)
            # a new source (the common change) is seen without comparing every field
            if len(node.sources) != len(old.sources) or node != old:
                node.updated_at = doc.received_at
                changed.append(node)
                ops.append(NodeOp("~n", handle))
        return changed

    def _feed_edges(
        self, doc: Document, specs: list[dict[str, Any]], ref_handle: dict[str, str],
        fresh: float,
    ) -> dict[EdgeKey, Edge]:
        """The feed's edges by key, as this document alone asserts them."""
        doc_id, at = doc.id, doc.received_at
        known = self.edge_types.known
        checked: set[str] = set()  # the feed's edge types found in the registry
        edges: dict[EdgeKey, Edge] = {}
        for spec in specs:
            type_ = spec["type"]
            if type_ not in checked:
                if not known(type_):
                    raise BuildError(str(UnknownEdgeType(type_, known=self.edge_types.names())))
                checked.add(type_)
            try:
                src, dst = ref_handle[spec["src"]], ref_handle[spec["dst"]]
            except KeyError as exc:  # ingest's validators refuse it first; a bare builder here
                raise BuildError(f"edge {spec['src']!r} -{type_}-> {spec['dst']!r}: "
                                 f"{exc.args[0]!r} is no node ref or handle of the feed") from None
            key = (src, type_, dst)
            props = spec.get("props")
            edge = edges.get(key)
            if edge is None:
                edges[key] = Edge(src, type_, dst, fresh, dict(props) if props else {},
                                  [doc_id], at, at)
            elif props:
                edge.props.update(props)
        return edges

    def _settle_edges(self, doc: Document, edges: dict[EdgeKey, Edge], created: Container[str],
                      ops: list[Op]) -> list[Edge]:
        """The feed's edges merged into the stored ones; the new and changed ones (appends
        ``+e`` and ``~e`` ops). ``created``: nodes new in this feed, whose edges are new too."""
        doc_id = doc.id
        if self.bulk:  # only an edge between two stored nodes can be stored already
            old_edges = self.store.get_edges(
                [k for k in edges if k[0] not in created and k[2] not in created])
        else:
            old_edges = self.store.get_edges(edges)
        if not old_edges and self.bulk:  # all new (a source's first feed): nothing to merge
            ops.extend(added_edges(edges))
            return list(edges.values())
        changed: list[Edge] = []
        for key, new in edges.items():
            old = old_edges.get(key)
            if old is None:
                changed.append(new)
                ops.append(EdgeOp("+e", *key))
                continue
            merged = old.copy()
            merged.props.update(new.props)
            if doc_id not in merged.sources:
                merged.sources.append(doc_id)
            merged.belief = self.belief(merged)
            if merged != old:
                merged.updated_at = doc.received_at
                changed.append(merged)
                ops.append(EdgeOp("~e", *key))
        return changed

    @staticmethod
    def _new_node(handle: str, spec: dict[str, Any], at: float) -> Node:
        type_ = spec.get("type") or DEFAULT_NODE_TYPE
        if type_ not in NODE_TYPES:
            try:
                register_node_type(type_)
            except ValueError as exc:
                raise BuildError(str(exc)) from None
        name = spec.get("name") or display_name(handle)
        return Node(handle=handle, name=name, type=type_, created_at=at, updated_at=at)


_kind = attrgetter("kind")


def _merge_node(node: Node, spec: dict[str, Any], doc_id: str) -> None:
    """Union of what the spec asserts into the node: props, media, provenance."""
    if "props" in spec:
        node.props.update(spec["props"])
    for media in spec.get("media", ()):
        ref = media.get("key") or media.get("uri")
        if ref and ref not in node.media:
            node.media.append(ref)
    if doc_id not in node.sources:
        node.sources.append(doc_id)

