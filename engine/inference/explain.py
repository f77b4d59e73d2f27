"""Why a node looks as it does: its belief broken down (sources, trust, feedback), the
mentions it was built from, and every logged operation that touched it, newest last."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from engine.belief import PRIOR_STRENGTH, noisy_or
from engine.builder import GraphBuilder
from engine.inference.context import mentions_of
from engine.kb import KB
from engine.oplog import EdgeOp, InferenceOp, OpRecord, ResolveOp, touches


def _summary(op: OpRecord) -> dict[str, Any]:
    """One history entry: a resolution or inference op by its fields, others by theirs."""
    if isinstance(op, ResolveOp):
        return {"op": "resolve", "ref": op.ref, "reason": op.reason, "score": op.score,
                "candidates": op.candidates}
    if isinstance(op, InferenceOp):
        return {"op": op.kind, **{k: v for k, v in op.info.items()
                                  if k not in ("before", "after")}}
    fields = op.to_json()
    del fields["op"]
    return {"op": op.kind, **fields}


MAX_EVIDENCE_DOCS = 100


def evidence_of(kb: KB, doc_ids: Iterable[str]) -> dict[str, dict[str, Any]]:
    """Where each document's assertions come from: its source, back pointer (``source_url``),
    feed type and keywords (a legacy feed's ``source_text`` / ``source_url`` / ``keywords``),
    by document id. This is the evidence behind every node and edge the document asserted."""
    out: dict[str, dict[str, Any]] = {}
    for doc_id in dict.fromkeys(doc_ids):
        if len(out) >= MAX_EVIDENCE_DOCS:
            break
        doc = kb.get(doc_id)
        if doc is None:
            continue
        body = doc.body if isinstance(doc.body, dict) else {}
        props = body.get("props") if isinstance(body.get("props"), dict) else {}
        keywords = props.get("keywords")
        out[doc_id] = {
            "kind": doc.kind, "source": doc.source,
            "source_url": body.get("source_url") or doc.meta.get("source_url") or "",
            "feed_type": body.get("feed_type") or "", "format": doc.meta.get("format", ""),
            "keywords": list(keywords) if isinstance(keywords, list) else [],
            "received_at": doc.received_at,
        }
    return out


def explain(builder: GraphBuilder, handle: str, *, max_edge_ops: int = 20) -> dict[str, Any] | None:
    """The explanation of ``handle`` as plain data, or None if there is no such node (then
    the operations that deleted or merged it away are still reported under ``history``)."""
    store, kb = builder.store, builder.kb
    node = store.get_nodes([handle]).get(handle)
    history: list[dict[str, Any]] = []
    edge_ops = 0
    for _, doc_id, ops in kb.ops():
        for op in ops:
            if not touches(op, handle):
                continue
            if isinstance(op, EdgeOp):
                edge_ops += 1
                if edge_ops > max_edge_ops:
                    continue
            history.append({"doc": doc_id, **_summary(op)})
    if node is None and not history:
        return None
    out: dict[str, Any] = {"handle": handle, "exists": node is not None, "history": history,
                           "edge_ops": edge_ops}
    if node is None:
        return out
    doc_ids = list(node.sources)
    sources = builder.kb.sources_of(doc_ids)
    distinct = sorted({sources.get(d, "?") for d in doc_ids})
    trust = {s: builder._trust.get(s, builder.default_trust) for s in distinct}
    prior = noisy_or(trust[s] for s in distinct)
    out.update({
        "name": node.name, "type": node.type, "belief": node.belief,
        "belief_model": {
            "sources": trust, "prior_noisy_or": round(prior, 6),
            "prior_strength": PRIOR_STRENGTH, "approvals": node.approvals,
            "disapprovals": node.disapprovals,
            "posterior": round(builder.belief(node), 6),
        },
        "mentions": [{"doc": m[0], "source": sources.get(m[0], "?"), "ref": m[1],
                      "context": m[2]} for m in mentions_of(node)],
        "degree": store.degree(handle),
    })
    edges = store.neighbors(handle, direction="both", limit=max_edge_ops)
    out["edges"] = [{"src": e.src, "type": e.type, "dst": e.dst, "belief": e.belief,
                     "props": e.props, "sources": e.sources} for e in edges]
    out["evidence"] = evidence_of(kb, [*doc_ids, *(d for e in edges for d in e.sources)])
    return out
