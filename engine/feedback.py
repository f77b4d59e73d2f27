"""Feedback and graph edits (section 6.3) as KB documents the builder applies.

Both are stored in the KB like feeds, so the KB stays the single source of truth and a
rebuild replays them in order. Bodies (validated by ``ingest.schema``):

- feedback: ``{"target": {"handle": h} | {"src": s, "type": t, "dst": d},
  "verdict": "approve" | "disapprove" | "success" | "failure", "user": u, "nonce": n}``
  (success / failure is robot feedback after acting on an edge);
- edit: ``{"op": "add_node" | "delete_node" | "add_edge" | "delete_edge", "node": {...},
  "edge": {"src", "type", "dst", "props"}, "user": u, "nonce": n}``.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

from engine.documents import BuildError, Op
from engine.kb import Document
from engine.model import Edge, Node
from engine.oplog import EdgeOp, FeedbackOp, NodeOp

if TYPE_CHECKING:  # annotations only: the builder imports this module to register it
    from engine.builder import GraphBuilder

POSITIVE = {"approve", "success"}
NEGATIVE = {"disapprove", "failure"}


def _target(builder: GraphBuilder, target: dict[str, Any]) -> Node | Edge:
    store = builder.store
    if "handle" in target:
        node = store.get_nodes([target["handle"]]).get(target["handle"])
        if node is None:
            raise BuildError(f"feedback on node '{target['handle']}', which does not exist")
        return Node.from_dict(node.to_dict())
    key = (target["src"], target["type"], target["dst"])
    edge = store.get_edges([key]).get(key)
    if edge is None:
        raise BuildError(f"feedback on edge {key}, which does not exist")
    return Edge.from_dict(edge.to_dict())


def apply_feedback(builder: GraphBuilder, doc: Document) -> list[Op]:
    body = doc.body
    verdict = body["verdict"]
    if verdict not in POSITIVE | NEGATIVE:
        raise BuildError(f"unknown verdict '{verdict}'")
    item = _target(builder, body["target"])
    if verdict in POSITIVE:
        item.approvals += 1
    else:
        item.disapprovals += 1
    item.belief = builder.belief(item)
    item.updated_at = doc.received_at
    if isinstance(item, Node):
        builder.store.put_nodes([item])
        return [FeedbackOp(verdict, handle=item.handle)]
    builder.store.put_edges([item])
    return [FeedbackOp(verdict, edge=item.key)]


def apply_edit(builder: GraphBuilder, doc: Document) -> list[Op]:
    body = doc.body
    op = body["op"]
    store = builder.store
    if op == "add_node":
        return builder.apply_feed(dataclasses.replace(doc, body={"nodes": [body["node"]]}))
    if op == "add_edge":
        edge = body["edge"]
        ends = [edge["src"], edge["dst"]]
        found = store.get_nodes(ends)
        for end in ends:
            if end not in found:
                raise BuildError(f"add_edge: node '{end}' does not exist; add it first")
        feed = {"nodes": [{"handle": h} for h in dict.fromkeys(ends)],
                "edges": [{"src": edge["src"], "type": edge["type"], "dst": edge["dst"],
                           "props": edge.get("props") or {}}]}
        return builder.apply_feed(dataclasses.replace(doc, body=feed))
    if op == "delete_node":
        handle = body["node"]["handle"]
        if not store.get_nodes([handle]):
            raise BuildError(f"delete_node: node '{handle}' does not exist")
        incident = store.neighbors(handle, direction="both")
        store.delete_nodes([handle])
        return [*(EdgeOp("-e", *e.key) for e in incident), NodeOp("-n", handle)]
    if op == "delete_edge":
        e = body["edge"]
        key = (e["src"], e["type"], e["dst"])
        if not store.get_edges([key]):
            raise BuildError(f"delete_edge: edge {key} does not exist")
        store.delete_edges([key])
        return [EdgeOp("-e", *key)]
    raise BuildError(f"unknown edit op '{op}'")
