"""KB documents of the inference: ``trust`` (an admin sets a source's prior trust) and
``undo`` (reverse a merge or split). Both are documents, so a rebuild replays them in order.

Bodies:
- trust: ``{"source": s, "trust": t, "user": u, "nonce": n}``;
- undo: ``{"op": op_id, "user": u, "nonce": n, "force": false}``.
"""

from __future__ import annotations

from typing import Any

from engine.builder import HANDLERS, BuildError, GraphBuilder, Op
from engine.edge_types import KIND as EDGE_TYPE_KIND
from engine.edge_types import apply_edge_type
from engine.inference.builder import InferenceBuilder
from engine.inference.operations import UndoConflict, undo_record
from engine.kb import Document
from engine.model import Edge, Node
from engine.oplog import InferenceOp, TrustOp

UNDOABLE = ("merge", "split")


def recompute_beliefs(builder: GraphBuilder, at: float) -> tuple[int, int]:
    """Recompute every belief from the current trust table; returns (nodes, edges) changed.
    Beliefs are a function of (sources, trust, feedback counts), so this equals what a
    rebuild under the new table computes."""
    store = builder.store

    def changed(items):
        out = []
        for item in items:
            b = builder.belief(item)
            if b != item.belief:
                copy = item.copy()
                copy.belief = b
                out.append(copy)
        return out

    nodes: list[Node] = changed(store.iter_nodes())
    edges: list[Edge] = changed(store.iter_edges())
    store.put_nodes(nodes)
    store.put_edges(edges)
    return len(nodes), len(edges)


def apply_trust(builder: GraphBuilder, doc: Document) -> list[Op]:
    body = doc.body
    source, trust = body.get("source"), body.get("trust")
    if not isinstance(source, str) or not source.strip():
        raise BuildError("trust: 'source' must be a non-empty string")
    if not isinstance(trust, int | float) or not 0.0 <= float(trust) <= 1.0:
        raise BuildError(f"trust: 'trust' must be a number in [0, 1], got {trust!r}")
    builder._trust[source] = float(trust)
    cache = getattr(builder, "_prior_cache", None)  # the core memoizes priors by sources
    if cache is not None:
        cache.clear()
    db = getattr(builder.kb, "_db", None)
    if db is None or not db.in_transaction:  # a rebuild replays inside the ops rewrite
        builder.kb.set_trust(source, float(trust))
    n, m = recompute_beliefs(builder, doc.received_at)
    return [TrustOp(source, float(trust), n, m)]


def find_op(builder: GraphBuilder, oid: str) -> tuple[str, InferenceOp] | None:
    """(doc_id, op) of the inference op with id ``oid``: from memory, else the ops log."""
    if isinstance(builder, InferenceBuilder) and oid in builder.op_records:
        return builder.op_records[oid]
    for _, doc_id, ops in builder.kb.ops():
        for op in ops:
            if isinstance(op, InferenceOp) and op.id == oid:
                return doc_id, op
    return None


def constraint_of(builder: InferenceBuilder, op: Op) -> None:
    """What an applied undo forbids from then on: the same merge, or splitting the node."""
    if not isinstance(op, InferenceOp) or op.kind != "undo":
        return
    info = op.info
    if info.get("kind") == "merge":
        builder.cannot_link.add(frozenset((info["src"], info["into"])))
    elif info.get("kind") == "split":
        builder.pinned.add(info["node"])


def apply_undo(builder: GraphBuilder, doc: Document) -> list[Op]:
    oid = doc.body.get("op")
    if not isinstance(oid, str):
        raise BuildError("undo: 'op' must be an operation id (robobrain explain HANDLE shows them)")
    found = find_op(builder, oid)
    if found is None:
        raise BuildError(f"undo: no operation with id '{oid}'")
    kind, payload = found[1].kind, found[1].info
    if kind not in UNDOABLE:
        raise BuildError(f"undo: '{kind}' operations cannot be undone (only {UNDOABLE})")
    try:
        undo_record(builder.store, payload, force=bool(doc.body.get("force")))
    except UndoConflict as exc:
        raise BuildError(f"undo {oid}: {exc}") from None
    info: dict[str, Any] = {"op": oid, "kind": kind}
    if kind == "merge":
        info |= {"src": payload["src"], "into": payload["into"]}
    else:
        info |= {"node": payload["node"], "part": payload["part"]}
    op = InferenceOp("undo", info)
    if isinstance(builder, InferenceBuilder):
        constraint_of(builder, op)
        builder._index_pending.update(h for h, d in payload["before"]["nodes"] if d)
    return [op]


HANDLERS["trust"] = apply_trust
HANDLERS["undo"] = apply_undo
HANDLERS[EDGE_TYPE_KIND] = apply_edge_type
