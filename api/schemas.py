"""Request and response models of the HTTP API (what the OpenAPI schema publishes).

Request models are ``PolicyModel``s: the input policy (``engine.input_policy``: depth,
Unicode, finite numbers) is checked on the raw body before any field, so a hostile value
answers 422 with its path instead of failing later in a serializer."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from engine.model import Edge, Node
from ingest.schema import PolicyModel

NODE_EXAMPLE = {
    "id": "n3f2a9c1d5e7b8a60", "handle": "mug.n.04", "name": "mug", "type": "Concept",
    "belief": 0.6, "props": {"pos": "n", "gloss": "with handle and usually cylindrical"},
    "media": [], "sources": ["5f0c2a7e9b1d4c3a8e6f0b2d4a6c8e0f"], "created_at": 1.7e9,
    "updated_at": 1.7e9, "approvals": 0, "disapprovals": 0,
}
EDGE_EXAMPLE = {
    "src": "mug.n.04", "type": "IsTypeOf", "dst": "drinking_vessel.n.01", "belief": 0.6,
    "props": {}, "sources": ["5f0c2a7e9b1d4c3a8e6f0b2d4a6c8e0f"], "created_at": 1.7e9,
    "updated_at": 1.7e9, "approvals": 0, "disapprovals": 0,
}


class NodeOut(BaseModel):
    """A node as stored: identity, display, belief, provenance (KB document ids)."""

    model_config = ConfigDict(json_schema_extra={"examples": [NODE_EXAMPLE]})

    id: str
    handle: str
    name: str
    type: str
    belief: float = Field(ge=0, le=1)
    props: dict[str, Any]
    media: list[str] = Field(description="media store keys (GET /media/{key})")
    sources: list[str] = Field(description="ids of the KB documents that asserted it")
    created_at: float
    updated_at: float
    approvals: int
    disapprovals: int

    @classmethod
    def of(cls, node: Node) -> NodeOut:
        return cls.model_construct(**node.to_dict())


class EdgeOut(BaseModel):
    """An edge ``(src, type, dst)``: one per triple, evidence accumulates in ``sources``."""

    model_config = ConfigDict(json_schema_extra={"examples": [EDGE_EXAMPLE]})

    src: str
    type: str
    dst: str
    belief: float = Field(ge=0, le=1)
    props: dict[str, Any]
    sources: list[str]
    created_at: float
    updated_at: float
    approvals: int
    disapprovals: int

    @classmethod
    def of(cls, edge: Edge) -> EdgeOut:
        return cls.model_construct(**edge.to_dict())


class NodeSummary(BaseModel):
    handle: str
    name: str
    type: str
    belief: float
    media: list[str] = Field(default_factory=list, description="its media keys: the "
                             "visualizer draws an Image node as its picture and shows a "
                             "node's first medium on hover")


class Page(BaseModel):
    offset: int
    limit: int
    total: int = Field(description="edges matching the filters, over all pages")
    next_offset: int | None = Field(description="offset of the next page, null on the last")


class Neighborhood(BaseModel):
    """A node, its edge counts per type and direction, and one page of its edges."""

    node: NodeOut
    degree: int
    counts: dict[str, dict[str, int]] = Field(
        description="edge counts per type: {'out': {'IsTypeOf': 1}, 'in': {'HasPart': 3}}")
    edges: list[EdgeOut]
    neighbors: dict[str, NodeSummary] = Field(description="the other end of each edge, by handle")
    page: Page
    evidence: dict[str, dict[str, Any]] = Field(
        default_factory=dict,
        description="the KB documents behind the node and this page's edges, by id: source, "
        "source_url, feed_type, keywords (a legacy feed's source_text / source_url / keywords)")


class SearchHitOut(BaseModel):
    handle: str
    name: str
    type: str
    belief: float
    match: Literal["exact", "prefix", "fuzzy"]
    score: float = Field(description="100 for an exact match; lower is farther")
    matched: str = Field(description="the normalized name or handle that matched")


class SearchResult(BaseModel):
    model_config = ConfigDict(json_schema_extra={"examples": [{
        "query": "mug", "count": 1, "hits": [{
            "handle": "mug.n.04", "name": "mug", "type": "Concept", "belief": 0.6,
            "match": "exact", "score": 100.0, "matched": "mug"}]}]})

    query: str
    count: int
    hits: list[SearchHitOut]


class FeedAccepted(BaseModel):
    """Feeds stored in the KB and queued for the graph builder."""

    model_config = ConfigDict(json_schema_extra={"examples": [{
        "id": "5f0c2a7e9b1d4c3a8e6f0b2d4a6c8e0f", "ids": ["5f0c2a7e9b1d4c3a8e6f0b2d4a6c8e0f"],
        "created": [True], "status": "queued"}]})

    id: str = Field(description="id of the (first) feed: GET /feeds/{id} tells its status")
    ids: list[str] = Field(description="ids of every feed in the request, in order")
    created: list[bool] = Field(description="false where the same feed was already in the KB")
    status: str = Field(description="status of the first feed when the answer was sent")


class DocumentOut(BaseModel):
    """A KB document (feed, feedback or edit) and where the builder is with it."""

    model_config = ConfigDict(json_schema_extra={"examples": [{
        "id": "5f0c2a7e9b1d4c3a8e6f0b2d4a6c8e0f", "kind": "feed", "source": "partner-lab",
        "status": "rejected", "reason": "edge ('a', 'CanUse', 'b'): node 'b' does not exist",
        "received_at": 1.7e9, "applied_order": None,
        "meta": {"format": "native", "source_version": "1"}}]})

    id: str
    kind: str
    source: str
    status: Literal["queued", "applied", "rejected", "held"]
    reason: str | None
    received_at: float
    applied_order: int | None
    meta: dict[str, Any]
    body: dict[str, Any] | None = Field(None, description="the document, with ?body=true")


class DocumentList(BaseModel):
    documents: list[DocumentOut]
    offset: int
    limit: int


class WriteResult(BaseModel):
    """A feedback or edit document and its effect once applied (null while queued)."""

    model_config = ConfigDict(json_schema_extra={"examples": [{
        "id": "0b1c2d3e4f5a6b7c8d9e0f1a2b3c4d5e", "kind": "feedback", "status": "applied",
        "reason": None, "node": None, "edge": EDGE_EXAMPLE | {"belief": 0.7333,
                                                              "approvals": 1}}]})

    id: str
    kind: Literal["feedback", "edit"]
    status: Literal["queued", "applied", "rejected", "held"]
    reason: str | None
    node: NodeOut | None = Field(None, description="the target node after it was applied")
    edge: EdgeOut | None = Field(None, description="the target edge after it was applied")


class RQLRequest(PolicyModel):
    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [
        {"program": "fetch ({handle: $h}) -> ['IsTypeOf'] -> (v)", "params": {"h": "mug.n.04"}},
        {"program": "affordances n := fetch({name: n}) -> ['HasAffordance'] -> (v)\n"
                    "affordances 'cup'", "params": {}},
    ]})

    program: str = Field(max_length=100_000, description="an RQL program; the last "
                         "expression is the answer; saved definitions are in scope")
    params: dict[str, Any] = Field(default_factory=dict,
                                   description="values of the program's $parameters")
    limit: int | None = Field(None, ge=1, description="answer size (default and maximum from "
                              "the settings rql_default_limit / rql_max_limit)")
    as_of: int | str | None = Field(
        None, description="answer as the graph stood at this KB position (an integer) or "
        "time (ISO 8601, e.g. 2026-12-01T00:00Z; no zone: UTC); the answer's `as_of` says "
        "which position it reflects (docs/asof.md)", examples=[1234, "2026-12-01T00:00Z"])
    media_links: bool = Field(
        True, description="give each node with media its `media_links` (MIME type, size, "
        "download URL, presigned on S3; api/media_links.py); false: media keys only")


class DefinitionIn(PolicyModel):
    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [
        {"source": "affordances n := fetch({name: n}) -> ['HasAffordance'] -> (v)"}]})

    source: str = Field(min_length=1, max_length=20_000,
                        description="one definition: `name params := expression`")


class DefinitionOut(BaseModel):
    model_config = ConfigDict(json_schema_extra={"examples": [{
        "name": "affordances", "source":
        "affordances n := fetch({name: n}) -> ['HasAffordance'] -> (v)", "params": ["n"],
        "user": "anonymous", "updated_at": 1.7e9, "created_at": 1.7e9, "version": 3}]})

    name: str
    source: str
    params: list[str]
    user: str
    updated_at: float
    created_at: float
    version: int


class DefinitionList(BaseModel):
    definitions: list[DefinitionOut]
    version: int = Field(description="changes whenever the library does")


class MediaOut(BaseModel):
    model_config = ConfigDict(json_schema_extra={"examples": [{
        "key": "9f86d081884c7d659a2feaa0c55ad015a3bf4f1b2b0b822cd15d6c15b0f00a08",
        "size": 4, "mime": "image/png",
        "url": "/media/9f86d081884c7d659a2feaa0c55ad015a3bf4f1b2b0b822cd15d6c15b0f00a08"}]})

    key: str = Field(description="sha256 of the content: reference it from a node's media")
    size: int
    mime: str
    url: str


class TrustIn(PolicyModel):
    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [{"trust": 0.9}]})

    trust: float = Field(ge=0, le=1, description="prior probability that the source is right")


class TrustOut(BaseModel):
    trust: dict[str, float]
    default: float


class RebuildOut(BaseModel):
    operations: int
    nodes: int
    edges: int
    seconds: float


class Health(BaseModel):
    status: Literal["ok"]


class Ready(BaseModel):
    model_config = ConfigDict(json_schema_extra={"examples": [{
        "status": "ready", "nodes": 270000, "edges": 410000, "queued": 0, "builder": True,
        "store": "memory", "position": 61, "version": 1, "error": None}]})

    status: Literal["ready", "starting"]
    nodes: int
    edges: int
    queued: int
    builder: bool = Field(description="whether this process applies the queue")
    store: str
    position: int = Field(description="KB applied order this process's graph reflects")
    version: int
    error: str | None = Field(description="last error of the sync thread, if any")
