"""The native feed format: a documented pydantic schema (JSON or JSON Lines on the wire).

A feed is a set of edges with node specs and metadata (source, version, back pointer).
A node spec is exact (``handle``) or by ``name`` (+ ``type``, ``context``); edges refer to
node specs of the same feed by their ``ref``, which defaults to the handle, else to the
normalized name. ``Feed.model_json_schema()`` is the published JSON schema.

Every document model here keeps the input policy (``engine.input_policy``): its raw input is
walked once before the fields are validated (depth, Unicode, finite numbers), and handles,
refs, types and sources are one line of printable text, normalized as handles are.
"""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    ValidationInfo,
    field_validator,
    model_validator,
)

from engine import input_policy as policy
from engine.model import UnknownEdgeType, check_edge_type
from engine.normalize import collapse_spaces, name_key, normalize_handle

# ``model_validate(..., context={POLICY_CHECKED: True})``: the caller already walked the input.
POLICY_CHECKED = "input_policy_checked"


def _registered_edge_type(name: str) -> str:
    problem = policy.name_problem(name, "an edge type")
    if problem is not None:
        raise ValueError(problem)
    try:
        return check_edge_type(name)
    except UnknownEdgeType as exc:
        raise ValueError(str(exc)) from None


def _handle_ref(v: str) -> str:
    """A handle or a ref to one: normalized as handles are, one line of printable text."""
    v = normalize_handle(v)
    problem = policy.name_problem(v)
    if problem is not None:
        raise ValueError(problem)
    if not v:
        raise ValueError("is empty")
    return v


EdgeTypeName = Annotated[str, AfterValidator(_registered_edge_type)]
HandleRef = Annotated[str, AfterValidator(_handle_ref)]


class PolicyModel(BaseModel):
    """A top-level document: its raw input is checked by the input policy first."""

    @model_validator(mode="before")
    @classmethod
    def _input_policy(cls, data: Any, info: ValidationInfo) -> Any:
        if not (info.context and info.context.get(POLICY_CHECKED)):
            issues = policy.json_issues(data)
            if issues:
                raise ValueError("; ".join(str(i) for i in issues[:5]))
        return data


class MediaRef(BaseModel):
    """A media object: by content key once uploaded to the media store, or by original uri."""

    model_config = ConfigDict(extra="forbid")

    key: str | None = Field(None, description="sha256 content key in the media store")
    uri: str | None = Field(None, description="original file name or URL")
    mime: str | None = Field(None, description="MIME type, e.g. image/jpeg")
    show: bool = Field(True, description="whether viewers should display it")

    @field_validator("key", "uri", "mime")
    @classmethod
    def _one_line(cls, v: str | None) -> str | None:
        problem = None if v is None else policy.name_problem(v, "a media reference")
        if problem is not None:
            raise ValueError(problem)
        return v

    @model_validator(mode="after")
    def _key_or_uri(self) -> MediaRef:
        if not self.key and not self.uri:
            raise ValueError("a media reference needs 'key' or 'uri'")
        return self


class NodeSpec(BaseModel):
    """One node: exact by ``handle``, or by ``name`` (+ type, context) for the resolver."""

    model_config = ConfigDict(extra="forbid")

    ref: HandleRef | None = Field(None, description="local id that edges use; default handle or "
                                  "name key; normalized as a handle")
    handle: str | None = Field(None, description="unique key, e.g. 'mug.n.04'")
    name: str | None = Field(None, description="display name, may be ambiguous: 'plant'")
    type: str | None = Field(None, description="node type, e.g. Concept, Word, Image, Heatmap")
    context: list[str] = Field(
        default_factory=list, description="names or handles of related nodes, for disambiguation"
    )
    props: dict[str, Any] = Field(default_factory=dict)
    media: list[MediaRef] = Field(default_factory=list)

    @field_validator("handle")
    @classmethod
    def _handle(cls, v: str | None) -> str | None:
        if v is None:
            return v
        v = normalize_handle(v)
        if not v:
            raise ValueError("handle is empty")
        problem = policy.name_problem(v)
        if problem is not None:
            raise ValueError(problem)
        return v

    @field_validator("type")
    @classmethod
    def _type(cls, v: str | None) -> str | None:
        if v is None:
            return v
        problem = policy.name_problem(v, "a node type") or policy.node_type_problem(v)
        if problem is not None:
            raise ValueError(problem)
        return v

    @field_validator("name")
    @classmethod
    def _name(cls, v: str | None) -> str | None:
        if v is None:
            return v
        v = collapse_spaces(v)
        if not v:
            raise ValueError("name is empty")
        problem = policy.name_problem(v, "a name")  # a name-only node's ref comes from it
        if problem is not None:
            raise ValueError(problem)
        return v

    @model_validator(mode="after")
    def _identity(self) -> NodeSpec:
        if self.handle is None and self.name is None:
            raise ValueError("a node needs 'handle' or 'name'")
        if self.ref is None:
            self.ref = self.handle if self.handle is not None else name_key(self.name or "")
        return self


class EdgeSpec(BaseModel):
    """A directed, typed edge between two node specs of the feed (by ``ref``)."""

    model_config = ConfigDict(extra="forbid")

    src: HandleRef = Field(description="ref of the source node (normalized as a handle)")
    type: EdgeTypeName = Field(description="edge type from the registry, e.g. CanUse")
    dst: HandleRef = Field(description="ref of the destination node (normalized as a handle)")
    props: dict[str, Any] = Field(default_factory=dict)


class Feed(PolicyModel):
    """A feed: what one source asserts, as received (after normalization)."""

    model_config = ConfigDict(extra="forbid")

    source: str = Field(description="who asserts it, e.g. 'wordnet' or a partner project")
    source_version: str = Field("", description="version of the source, e.g. '3.0'")
    source_url: str = Field("", description="back pointer to the original")
    feed_type: str = Field("generic", description="kind of knowledge, e.g. 'Object Affordance'")
    created_at: datetime | None = Field(None, description="when the source produced it")
    nodes: list[NodeSpec] = Field(default_factory=list)
    edges: list[EdgeSpec] = Field(default_factory=list)
    props: dict[str, Any] = Field(default_factory=dict, description="feed-level metadata")

    @field_validator("source")
    @classmethod
    def _source(cls, v: str) -> str:
        v = v.strip()
        if not v:
            raise ValueError("source is empty")
        problem = policy.name_problem(v, "a source")
        if problem is not None:
            raise ValueError(problem)
        return v

    @model_validator(mode="after")
    def _references(self) -> Feed:
        refs: dict[str, int] = {}
        for i, node in enumerate(self.nodes):
            assert node.ref is not None
            if node.ref in refs:
                raise ValueError(
                    f"nodes.{i}: ref '{node.ref}' is already used by nodes.{refs[node.ref]}; "
                    "give one of them an explicit 'ref'"
                )
            refs[node.ref] = i
        for i, edge in enumerate(self.edges):
            for end in ("src", "dst"):
                ref = getattr(edge, end)
                if ref not in refs:
                    raise ValueError(
                        f"edges.{i}.{end}: dangling node reference '{ref}'; "
                        "every edge end must be the ref of a node in 'nodes'"
                    )
        if not self.nodes:
            raise ValueError("a feed needs at least one node")
        return self


class NodeTarget(BaseModel):
    model_config = ConfigDict(extra="forbid")
    handle: HandleRef


class EdgeTarget(BaseModel):
    model_config = ConfigDict(extra="forbid")
    src: HandleRef
    type: EdgeTypeName
    dst: HandleRef


class Feedback(PolicyModel):
    """Coarse (approve / disapprove) or robot (success / failure) feedback on a node or edge."""

    model_config = ConfigDict(extra="forbid")

    target: NodeTarget | EdgeTarget
    verdict: Literal["approve", "disapprove", "success", "failure"]
    user: str = Field("anonymous", description="who gave it")
    nonce: str = Field("", description="makes repeated identical feedback distinct documents")


class EdgeEdit(BaseModel):
    model_config = ConfigDict(extra="forbid")
    src: HandleRef
    type: EdgeTypeName
    dst: HandleRef
    props: dict[str, Any] = Field(default_factory=dict)


class Edit(PolicyModel):
    """A graph edit from the visualizer: add or delete a node or an edge."""

    model_config = ConfigDict(extra="forbid")

    op: Literal["add_node", "delete_node", "add_edge", "delete_edge"]
    node: NodeSpec | None = None
    edge: EdgeEdit | None = None
    user: str = Field("anonymous")
    nonce: str = Field("")

    @model_validator(mode="after")
    def _operand(self) -> Edit:
        needs = "node" if self.op.endswith("_node") else "edge"
        if getattr(self, needs) is None:
            raise ValueError(f"op '{self.op}' needs '{needs}'")
        if self.op == "delete_node" and (self.node is None or not self.node.handle):
            raise ValueError("delete_node needs node.handle")
        return self
