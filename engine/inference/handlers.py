"""The inference's KB document: ``undo`` (reverse a merge or split), a document so that a
rebuild replays it in order. InferenceBuilder registers it where it is built; ``trust``
moved to engine/trust.py (the core builder applies it), re-exported here.

Body: ``{"op": op_id, "user": u, "nonce": n, "force": false}``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from engine.documents import BuildError, Op
from engine.inference.operations import UndoConflict, undo_record
from engine.kb import Document
from engine.oplog import InferenceOp
from engine.trust import apply_trust, recompute_beliefs

if TYPE_CHECKING:  # annotations only: InferenceBuilder imports this module to register undo
    from engine.inference.builder import InferenceBuilder

__all__ = ["UNDOABLE", "apply_trust", "apply_undo", "constraint_of", "find_op",
           "recompute_beliefs"]

UNDOABLE = ("merge", "split")


def find_op(builder: InferenceBuilder, oid: str) -> tuple[str, InferenceOp] | None:
    """(doc_id, op) of the inference op with id ``oid``: from memory, else the ops log."""
    if oid in builder.op_records:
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


def apply_undo(builder: InferenceBuilder, doc: Document) -> list[Op]:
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
    constraint_of(builder, op)
    builder._index_pending.update(h for h, d in payload["before"]["nodes"] if d)
    return [op]
