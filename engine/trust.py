"""The ``trust`` KB document: an admin sets a source's prior trust, and every belief is
recomputed from the new table. A document, so a rebuild replays it in order.

Body: ``{"source": s, "trust": t, "user": u, "nonce": n}``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from engine.documents import BuildError, Op
from engine.kb import Document
from engine.model import Edge, Node
from engine.oplog import TrustOp

if TYPE_CHECKING:  # annotations only: the builder imports this module to register it
    from engine.builder import GraphBuilder

KIND = "trust"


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
    """Set the source's trust (in the KB too, unless a rebuild is replaying) and recompute."""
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
