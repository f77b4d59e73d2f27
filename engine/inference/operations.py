"""Graph operations of the inference (merge, split, move edge) as reversible transactions.

Each operation records the before-image of every node and edge it touches and a digest of
their after-image, in its ops-log entry ``[kind, payload]``. ``undo`` checks that the
touched records still equal the after-image (nothing changed them since) and writes the
before-image back, so the graph is restored exactly (``graph_signature`` equal).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Container, Iterable
from typing import Any

from engine.inference.context import mentions_of
from engine.model import Edge, EdgeKey, Node
from engine.normalize import name_key
from engine.store import GraphStore

Belief = Callable[[Node | Edge], float]


class UndoConflict(ValueError):
    """The records an operation touched have changed since; undoing it would not restore
    the graph exactly."""


def op_id(doc_id: str, index: int, kind: str) -> str:
    """Stable id of the ``index``-th op of a document: the same on every rebuild."""
    return hashlib.blake2b(f"{doc_id}:{index}:{kind}".encode(), digest_size=5).hexdigest()


def _digest(records: Iterable[dict[str, Any] | None]) -> str:
    text = json.dumps(list(records), sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.blake2b(text.encode(), digest_size=12).hexdigest()


class Tx:
    """Writes to the store that remember what they replaced."""

    def __init__(self, store: GraphStore) -> None:
        self.store = store
        self.nodes_before: dict[str, dict[str, Any] | None] = {}
        self.edges_before: dict[EdgeKey, dict[str, Any] | None] = {}

    def _touch_node(self, handle: str) -> None:
        if handle not in self.nodes_before:
            old = self.store.get_nodes([handle]).get(handle)
            self.nodes_before[handle] = old.to_dict() if old is not None else None

    def _touch_edge(self, key: EdgeKey) -> None:
        if key not in self.edges_before:
            old = self.store.get_edges([key]).get(key)
            self.edges_before[key] = old.to_dict() if old is not None else None

    def put_node(self, node: Node) -> None:
        self._touch_node(node.handle)
        self.store.put_nodes([node])

    def put_edge(self, edge: Edge) -> None:
        self._touch_edge(edge.key)
        self.store.put_edges([edge])

    def delete_edge(self, key: EdgeKey) -> None:
        self._touch_edge(key)
        self.store.delete_edges([key])

    def delete_node(self, handle: str) -> None:
        for e in self.store.neighbors(handle, direction="both"):
            self.delete_edge(e.key)
        self._touch_node(handle)
        self.store.delete_nodes([handle])

    def record(self) -> dict[str, Any]:
        """Before-image and after-digest of everything touched."""
        nodes = sorted(self.nodes_before)
        edges = sorted(self.edges_before)
        return {
            "before": {
                "nodes": [[h, self.nodes_before[h]] for h in nodes],
                "edges": [[list(k), self.edges_before[k]] for k in edges],
            },
            "after": _after_digest(self.store, nodes, edges),
        }


def _after_digest(store: GraphStore, nodes: list[str], edges: list[EdgeKey]) -> str:
    got_n = store.get_nodes(nodes)
    got_e = store.get_edges(edges)
    return _digest(
        [got_n[h].to_dict() if h in got_n else None for h in nodes]
        + [got_e[k].to_dict() if k in got_e else None for k in edges]
    )


def undo_record(store: GraphStore, record: dict[str, Any], *, force: bool = False) -> None:
    """Write an operation's before-image back; raises UndoConflict if the touched records
    changed since the operation (unless ``force``)."""
    nodes = [h for h, _ in record["before"]["nodes"]]
    edges = [tuple(k) for k, _ in record["before"]["edges"]]
    if not force and _after_digest(store, nodes, edges) != record["after"]:  # type: ignore[arg-type]
        raise UndoConflict(
            "the nodes and edges this operation touched have changed since; undo the later "
            "operations on them first (robobrain explain HANDLE lists them)"
        )
    store.delete_edges([tuple(k) for k, _ in record["before"]["edges"]])  # type: ignore[misc]
    drop = [h for h, d in record["before"]["nodes"] if d is None]
    store.delete_nodes(drop)
    store.put_nodes(Node.from_dict(d) for _, d in record["before"]["nodes"] if d is not None)
    store.put_edges(Edge.from_dict(d) for _, d in record["before"]["edges"] if d is not None)


def free_handle(store: GraphStore, name: str, type_: str, taken: Container[str] = ()) -> str:
    """A new handle in the core resolver's scheme: ``key``, ``key.type``, ``key.type.N``."""
    key = name_key(name)

    def free(h: str) -> bool:
        return h not in taken and not store.get_nodes([h])

    for cand in (key, f"{key}.{type_.lower()}"):
        if free(cand):
            return cand
    n = 2
    while not free(f"{key}.{type_.lower()}.{n}"):
        n += 1
    return f"{key}.{type_.lower()}.{n}"


def _union(a: list[str], b: Iterable[str]) -> list[str]:
    out = list(a)
    out.extend(x for x in b if x not in out)
    return out


def _rekey(edge: Edge, old: str, new: str) -> EdgeKey:
    return (new if edge.src == old else edge.src, edge.type, new if edge.dst == old else edge.dst)


def _move_edge(tx: Tx, edge: Edge, key: EdgeKey, at: float, belief: Belief) -> None:
    """Move ``edge`` to ``key``; evidence accumulates on an edge already there."""
    tx.delete_edge(edge.key)
    if key[0] == key[2] and edge.src != edge.dst:
        return  # an edge between the two merged nodes would become a self-loop: drop it
    existing = tx.store.get_edges([key]).get(key)
    if existing is None:
        moved = Edge.from_dict({**edge.to_dict(), "src": key[0], "dst": key[2]})
    else:
        moved = Edge.from_dict(existing.to_dict())
        moved.sources = _union(existing.sources, edge.sources)
        moved.props = {**edge.props, **existing.props}
        moved.approvals += edge.approvals
        moved.disapprovals += edge.disapprovals
        moved.created_at = min(existing.created_at, edge.created_at)
    moved.updated_at = at
    moved.belief = belief(moved)
    tx.put_edge(moved)


def merge_nodes(
    store: GraphStore, src: str, into: str, *, at: float, belief: Belief
) -> dict[str, Any]:
    """merge(src, into): ``into`` takes src's mentions, provenance, feedback, media and
    edges (evidence accumulating on edges both had); ``src`` is deleted. Returns the record."""
    got = store.get_nodes([src, into])
    a, b = got[src], got[into]
    tx = Tx(store)
    merged = Node.from_dict(b.to_dict())
    merged.props = {**a.props, **b.props}
    merged.mentions = mentions_of(b) + [m for m in mentions_of(a) if m not in mentions_of(b)]
    merged.sources = _union(b.sources, a.sources)
    merged.media = _union(b.media, a.media)
    merged.approvals += a.approvals
    merged.disapprovals += a.disapprovals
    merged.created_at = min(a.created_at, b.created_at)
    merged.updated_at = at
    merged.belief = belief(merged)
    tx.put_node(merged)
    for e in store.neighbors(src, direction="both"):
        _move_edge(tx, e, _rekey(e, src, into), at, belief)
    tx.delete_node(src)
    return tx.record()


def split_node(
    store: GraphStore, handle: str, docs: frozenset[str], *, at: float, belief: Belief,
    new_handle: str,
) -> dict[str, Any]:
    """split(handle -> handle, new_handle): the mentions from ``docs`` go to the new node,
    and so does each edge most of whose asserting mentions are among them. Feedback stays
    with the original node (it was given to the node as a whole)."""
    node = store.get_nodes([handle])[handle]
    tx = Tx(store)
    moved_m = [m for m in mentions_of(node) if m[0] in docs]
    kept_m = [m for m in mentions_of(node) if m[0] not in docs]
    part = Node(
        handle=new_handle, name=node.name, type=node.type,
        props=dict(node.props), mentions=moved_m,
        sources=[d for d in node.sources if d in docs], created_at=at, updated_at=at,
    )
    part.belief = belief(part)
    rest = Node.from_dict(node.to_dict())
    rest.mentions = kept_m
    rest.sources = [d for d in node.sources if d not in docs] or list(node.sources)
    rest.updated_at = at
    rest.belief = belief(rest)
    tx.put_node(rest)
    tx.put_node(part)
    for e in store.neighbors(handle, direction="both"):
        asserted = set(e.sources)
        if len(asserted & docs) > len(asserted - docs):
            _move_edge(tx, e, _rekey(e, handle, new_handle), at, belief)
    return tx.record()
