"""The records of the KB's operations log: typed, with one schema, stored as JSON objects.

Every change the builder makes is one record (``kind`` and named fields), so readers ask for
``op.handle`` or ``op.info["into"]`` instead of indexing positional lists. The JSON form is
``{"op": kind, field: value, ...}``; ``parse_op`` reads it back, and also the positional
lists (``["+e", src, type, dst]``) that data dirs written before this schema hold, which
is also how ``to_json`` stores the node and edge records (the bulk of a large feed's).

| kind | record | fields |
|---|---|---|
| ``+n ~n -n`` | NodeOp | ``handle`` (node added, changed, deleted) |
| ``+e ~e -e`` | EdgeOp | ``src type dst`` |
| ``fb`` | FeedbackOp | ``verdict``, ``handle`` or ``src type dst`` |
| ``=n`` | ResolveOp | ``handle ref reason score candidates`` (a mention resolved) |
| ``merge split undo`` | InferenceOp | ``info`` (id, reason, scores, before-image, ...) |
| ``trust`` | TrustOp | ``source trust nodes edges`` (beliefs recomputed) |
| ``type`` | TypeOp | ``name`` (an edge type registered) |
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from itertools import repeat
from operator import add
from typing import Any, ClassVar, NamedTuple

NODE_KINDS = ("+n", "~n", "-n")
EDGE_KINDS = ("+e", "~e", "-e")
INFERENCE_KINDS = ("merge", "split", "undo")


class OpFormatError(ValueError):
    """A stored record that matches no kind of the schema."""


class NodeOp(NamedTuple):
    """A node added, changed or deleted. A named tuple, not a dataclass: the builder makes one
    per record of a feed (WordNet: 357,000), and a tuple is built in C."""

    kind: str  # +n | ~n | -n
    handle: str

    def to_json(self) -> dict[str, Any]:
        return {"op": self.kind, "handle": self.handle}

    def handles(self) -> set[str]:
        return {self.handle}


class EdgeOp(NamedTuple):
    """An edge added, changed or deleted (a named tuple for the reason NodeOp is)."""

    kind: str  # +e | ~e | -e
    src: str
    type: str
    dst: str

    @property
    def key(self) -> tuple[str, str, str]:
        return (self.src, self.type, self.dst)

    def to_json(self) -> dict[str, Any]:
        return {"op": self.kind, "src": self.src, "type": self.type, "dst": self.dst}

    def handles(self) -> set[str]:
        return {self.src, self.dst}


@dataclass(frozen=True, slots=True)
class FeedbackOp:
    kind: ClassVar[str] = "fb"
    verdict: str
    handle: str | None = None  # feedback on a node
    edge: tuple[str, str, str] | None = None  # feedback on an edge

    def to_json(self) -> dict[str, Any]:
        if self.edge is not None:
            src, type_, dst = self.edge
            return {"op": "fb", "verdict": self.verdict, "src": src, "type": type_, "dst": dst}
        return {"op": "fb", "verdict": self.verdict, "handle": self.handle}

    def handles(self) -> set[str]:
        return {self.edge[0], self.edge[2]} if self.edge is not None else {self.handle or ""}


@dataclass(frozen=True, slots=True)
class ResolveOp:
    kind: ClassVar[str] = "=n"
    handle: str
    ref: str
    reason: str = ""
    score: float = 0.0
    candidates: list[list[Any]] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        return {"op": "=n", "handle": self.handle, "ref": self.ref, "reason": self.reason,
                "score": self.score, "candidates": self.candidates}

    def handles(self) -> set[str]:
        return {self.handle}


@dataclass(frozen=True, slots=True)
class InferenceOp:
    """merge ``{id, src, into, ...}``, split ``{id, node, part, docs, ...}``, undo ``{op,
    kind, src, into | node, part}``; merges and splits carry their before-image."""

    kind: str  # merge | split | undo
    info: dict[str, Any]

    @property
    def id(self) -> str | None:
        return self.info.get("id")

    def to_json(self) -> dict[str, Any]:
        return {"op": self.kind, "info": self.info}

    def handles(self) -> set[str]:
        """The nodes it names, and those of its before-image (what it may have changed)."""
        out = {self.info[k] for k in ("src", "into", "node", "part")
               if isinstance(self.info.get(k), str)}
        before = self.info.get("before")
        if isinstance(before, dict):
            out.update(h for h, _ in before.get("nodes", ()) if isinstance(h, str))
        return out


@dataclass(frozen=True, slots=True)
class TrustOp:
    kind: ClassVar[str] = "trust"
    source: str
    trust: float
    nodes: int = 0  # beliefs that changed
    edges: int = 0

    def to_json(self) -> dict[str, Any]:
        return {"op": "trust", "source": self.source, "trust": self.trust,
                "nodes": self.nodes, "edges": self.edges}

    def handles(self) -> set[str]:
        return set()


@dataclass(frozen=True, slots=True)
class TypeOp:
    kind: ClassVar[str] = "type"
    name: str

    def to_json(self) -> dict[str, Any]:
        return {"op": "type", "name": self.name}

    def handles(self) -> set[str]:
        return set()


OpRecord = NodeOp | EdgeOp | FeedbackOp | ResolveOp | InferenceOp | TrustOp | TypeOp


def touches(op: OpRecord, handle: str) -> bool:
    """Whether ``op`` changed (or named) the node ``handle``; an InferenceOp by the nodes it
    names, not by every node of its before-image."""
    if isinstance(op, InferenceOp):
        return handle in {op.info.get(k) for k in ("src", "into", "node", "part")}
    return handle in op.handles()


def parse_op(raw: Any) -> OpRecord:
    """The record of one stored entry: a JSON object of this schema, or a positional list
    of the format before it (``["+e", src, type, dst]``, ``["merge", {...}]``, ...)."""
    if isinstance(raw, list):
        return _from_positional(raw)
    if not isinstance(raw, dict) or not isinstance(raw.get("op"), str):
        raise OpFormatError(f"an ops-log entry must be an object with 'op', got {raw!r:.80}")
    kind = raw["op"]
    try:
        if kind in NODE_KINDS:
            return NodeOp(kind, raw["handle"])
        if kind in EDGE_KINDS:
            return EdgeOp(kind, raw["src"], raw["type"], raw["dst"])
        if kind == "fb":
            if "handle" in raw:
                return FeedbackOp(raw["verdict"], handle=raw["handle"])
            return FeedbackOp(raw["verdict"], edge=(raw["src"], raw["type"], raw["dst"]))
        if kind == "=n":
            return ResolveOp(raw["handle"], raw["ref"], raw.get("reason", ""),
                             raw.get("score", 0.0), list(raw.get("candidates") or []))
        if kind in INFERENCE_KINDS:
            return InferenceOp(kind, dict(raw["info"]))
        if kind == "trust":
            return TrustOp(raw["source"], float(raw["trust"]), int(raw.get("nodes", 0)),
                           int(raw.get("edges", 0)))
        if kind == "type":
            return TypeOp(raw["name"])
    except (KeyError, TypeError) as exc:
        raise OpFormatError(f"ops-log entry of kind '{kind}' lacks {exc}: {raw!r:.80}") from None
    raise OpFormatError(f"unknown ops-log kind '{kind}'")


def _from_positional(raw: list[Any]) -> OpRecord:
    """Rows written before the schema: the one place that reads them by position."""
    kind = raw[0] if raw else None
    if kind in NODE_KINDS and len(raw) == 2:
        return NodeOp(kind, raw[1])
    if kind in EDGE_KINDS and len(raw) == 4:
        return EdgeOp(kind, raw[1], raw[2], raw[3])
    if kind == "fb" and len(raw) == 3:
        return FeedbackOp(raw[1], handle=raw[2])
    if kind == "fb" and len(raw) == 5:
        return FeedbackOp(raw[1], edge=(raw[2], raw[3], raw[4]))
    if kind == "=n" and len(raw) == 4 and isinstance(raw[3], dict):
        d = raw[3]
        return ResolveOp(raw[1], raw[2], d.get("reason", ""), d.get("score", 0.0),
                         list(d.get("candidates") or []))
    if kind in INFERENCE_KINDS and len(raw) == 2 and isinstance(raw[1], dict):
        return InferenceOp(kind, dict(raw[1]))
    if kind == "trust" and len(raw) == 4 and isinstance(raw[3], dict):
        return TrustOp(raw[1], float(raw[2]), int(raw[3].get("nodes", 0)),
                       int(raw[3].get("edges", 0)))
    if kind == "type" and len(raw) == 2:
        return TypeOp(raw[1])
    raise OpFormatError(f"unknown ops-log entry {raw!r:.80}")


def added_nodes(handles: Iterable[str]) -> list[NodeOp]:
    """``NodeOp("+n", handle)`` of each handle, built in C (a large feed's new nodes): no
    Python frame per record."""
    return list(map(tuple.__new__, repeat(NodeOp), zip(repeat("+n"), handles)))


def added_edges(keys: Iterable[tuple[str, str, str]]) -> list[EdgeOp]:
    """``EdgeOp("+e", *key)`` of each key, built in C (a large feed's new edges at once)."""
    return list(map(tuple.__new__, repeat(EdgeOp), map(add, repeat(("+e",)), keys)))


def to_json(ops: Iterable[OpRecord]) -> list[Any]:
    """The stored form of a document's records. Node and edge records, nearly all of a large
    feed's, are stored as their field tuples (``["+e", src, type, dst]``, the positional rows
    ``parse_op`` reads): no dict per record, and smaller (bench/ingest_wordnet.py: the KB
    of all of WordNet 115 MiB instead of 128); every other kind as its object. Readers get
    the same records."""
    plain = (NodeOp, EdgeOp)
    return [op[:] if type(op) in plain else op.to_json() for op in ops]  # type: ignore[index]
