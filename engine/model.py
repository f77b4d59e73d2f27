"""The graph's data model: nodes, edges, and the registries of their types.

Nodes are keyed by ``handle`` (unique, human readable); edges by ``(src, type, dst)``, so
evidence from several feeds accumulates on one edge instead of making parallel edges.
"""

from __future__ import annotations

import difflib
import hashlib
import re
import weakref
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

EdgeKey = tuple[str, str, str]

# Edge-type registry C, built in: Table 6.2 of the dissertation plus the original RoboBrain's
# types. More are registered as KB documents (``robobrain types add``, engine.edge_types).
_BUILTIN: dict[str, str] = {
    "IsTypeOf": "src is a kind (or an instance) of dst: human IsTypeOf mammal",
    "HasAppearance": "src looks like dst (an image): floor HasAppearance image",
    "Has3DShape": "src has the 3D shape dst (a point cloud or mesh)",
    "HasPart": "src has dst as a part: tree HasPart leaf",
    "IsHolonym": "src is a whole of which dst is a part: tree IsHolonym of leaf",
    "IsMeronym": "src is a part of dst",
    "CanPerformAction": "src can perform the action dst: human CanPerformAction cutting",
    "CanBeObjectOf": "src can be the object of the action dst",
    "IsTrajectoryOf": "src is a trajectory of the activity or object dst",
    "UsesFeature": "src uses the learned feature dst: grasping UsesFeature DeepFeature23",
    "SubTaskOf": "src is a sub-task of dst",
    "SimilarTo": "src is similar to dst",
    "CorrespondsTo": "src corresponds to dst (e.g. a word to a concept)",
    "SpatiallyDistributedAs": "the location of src is distributed as dst (a heatmap)",
    "CanUse": "src can use dst: standing human CanUse shoe",
    "IsSynonymOf": "src and dst mean the same",
    "IsAntonymOf": "src means the opposite of dst",
    "IsDerivedFrom": "src is derivationally related to dst",
    "HasAffordance": "src affords the action dst",
    "HasAttribute": "src has the attribute dst: egg HasAttribute fragile",
    "HasTrajectory": "src has the trajectory (parameters) dst",
    "HasParameters": "src has the learned parameters dst",
    "HasMaterial": "src is made of dst",
    "HasMedia": "src is depicted or described by the media node dst",
    "HasDescription": "src is described by the text dst",
    "HasSense": "the word src has the sense (concept) dst",
    "Entails": "doing src entails doing dst",
    "Causes": "src causes dst",
    "InDomain": "src belongs to the domain (topic, region, usage) dst",
    "AlsoSee": "src is related to dst (see also)",
    "HasLocation": "src is found at dst: sweet tea HasLocation refrigerator",
    # The original client's parse relations (Tell Me Dave's language grounding feeds).
    "IsGroundedAsActionSequence": "the instruction src is grounded as the action sequence dst",
    "VerbObject": "the verb src takes the object dst (a parse relation)",
    "PrepositionalObject": "the preposition src takes the object dst (a parse relation)",
    "HasAdjective": "src is qualified by the adjective dst (a parse relation)",
    "AdverbialModifier": "src is modified by the adverbial dst (a parse relation)",
    "SequenceRepresentation": "src is represented by the (action or state) sequence dst",
}
BUILTIN_EDGE_TYPES: Mapping[str, str] = MappingProxyType(_BUILTIN)

# What this process knows: the built-in types plus every type registered in a KB it opened
# (the RQL analyzer, the Bolt store and feed validation at submission read this). The builder
# checks feeds against an ``EdgeTypes`` instead: the registry as of the document's position.
EDGE_TYPES: dict[str, str] = dict(_BUILTIN)

# Legacy edge names (snake_case, as the original client, Backend and feed generators wrote
# them) -> registered type. Every name the original client listed, plus the aliases its
# feeds used; a legacy name not here is CamelCased (``can_use`` -> ``CanUse``).
LEGACY_EDGE_TYPES: dict[str, str] = {
    # the original client's list (batchUpload.py --help)
    "is_type_of": "IsTypeOf", "has_appearance": "HasAppearance", "has_3dshape": "Has3DShape",
    "has_part": "HasPart", "can_perform_action": "CanPerformAction",
    "can_be_object_of": "CanBeObjectOf", "is_trajectory_of": "IsTrajectoryOf",
    "uses_feature": "UsesFeature", "sub_task_of": "SubTaskOf", "similar_to": "SimilarTo",
    "corresponds_to": "CorrespondsTo", "spatially_distributed_as": "SpatiallyDistributedAs",
    "spatially_distributed_as.activity": "SpatiallyDistributedAs", "can_use": "CanUse",
    "is_synonym_of": "IsSynonymOf",
    "is_grounded_as_action_sequence": "IsGroundedAsActionSequence",
    "verb_object": "VerbObject", "pobj": "PrepositionalObject", "adjectives": "HasAdjective",
    "adverbial_modifier": "AdverbialModifier", "sequence-representation": "SequenceRepresentation",
    # aliases of the original feeds (WordNet and PlanIt generators, the Backend's sample)
    "same_synset": "IsSynonymOf", "is_hyponym_of": "IsTypeOf", "activity_params": "HasParameters",
    "has_parameter": "HasParameters", "has_parameters": "HasParameters",
    "has_weights": "HasParameters", "has_media": "HasMedia",
}

# Node-type registry: open; these are the known ones (Table 6.1 and the original RoboBrain).
NODE_TYPES: set[str] = {
    "Concept", "Word", "Image", "Video", "PointCloud", "Heatmap", "DeepFeature",
    "Parameters", "Trajectory", "Media", "Text", "Activity", "Object", "Attribute",
    "Affordance", "Human",
}

_CAMEL = re.compile(r"^[A-Z][A-Za-z0-9]*\Z")


class UnknownEdgeType(ValueError):
    """An edge type outside the registry C; carries the closest known name and the command
    that would register it."""

    def __init__(self, name: str, known: Iterable[str] | None = None) -> None:
        self.name = name
        self.suggestion = closest_edge_type(name, known)
        self.register_command = register_command(name)
        hint = f"; did you mean '{self.suggestion}'?" if self.suggestion else "."
        super().__init__(f"unknown edge type '{name}'{hint} To add it to the registry: "
                         f"{self.register_command}")


def register_command(name: str) -> str:
    """The admin command that registers ``name`` (CamelCased, as registered types are)."""
    camel = name if _CAMEL.match(name) else _camel(name) or "NewType"
    return f"robobrain types add {camel} --description '...'"


def closest_edge_type(name: str, known: Iterable[str] | None = None) -> str | None:
    """The registered edge type nearest to ``name`` (case-insensitive), if any is close."""
    lowered = {t.lower(): t for t in (EDGE_TYPES if known is None else known)}
    key = re.sub(r"[_\-.\s]", "", name).lower()
    if key in lowered:
        return lowered[key]
    hits = difflib.get_close_matches(key, list(lowered), n=1, cutoff=0.5)
    return lowered[hits[0]] if hits else None


class EdgeTypes:
    """The edge-type registry as of one KB position: the built-in types plus those that the
    ``edge_type`` documents applied so far registered. Each builder holds one, so a feed is
    checked against the registry as it stood where the feed sits in the KB (rebuild too)."""

    def __init__(self) -> None:
        self.registered: dict[str, str] = {}

    def known(self, name: str) -> bool:
        return name in _BUILTIN or name in self.registered

    def check(self, name: str) -> str:
        """``name`` if known here, else UnknownEdgeType (closest name among these types)."""
        if not self.known(name):
            raise UnknownEdgeType(name, known=self.names())
        return name

    def names(self) -> list[str]:
        return sorted({*_BUILTIN, *self.registered})

    def describe(self, name: str) -> str | None:
        return self.registered.get(name, _BUILTIN.get(name))

    def register(self, name: str, description: str) -> bool:
        """Add (or re-describe) a type; also makes it known to this process. Returns whether
        the registry changed."""
        check_type_name(name)
        if name in _BUILTIN:
            return False
        changed = self.registered.get(name) != description
        self.registered[name] = description
        EDGE_TYPES[name] = description
        return changed

    def reset(self) -> None:
        """Back to the built-in types (a rebuild replays the registrations in order)."""
        self.registered.clear()


def check_type_name(name: str) -> str:
    """``name`` if it is a valid edge-type name (CamelCase, like the paper's), else ValueError."""
    if not isinstance(name, str) or not _CAMEL.match(name):
        raise ValueError(f"edge type {name!r} must be CamelCase (letters and digits, first an "
                         f"upper-case letter), e.g. 'HasPart'")
    return name


# Where the process learns types registered in a KB by another process (a worker, the CLI):
# each opened KB adds a loader; a name missed by EDGE_TYPES is looked up there once.
_SOURCES: list[Callable[[], Mapping[str, str] | None]] = []


def add_edge_type_source(owner: object, load: Callable[[Any], Mapping[str, str]]) -> None:
    """Register ``load(owner)`` as a source of registered types, held weakly (a closed or
    collected KB drops out)."""
    ref = weakref.ref(owner)

    def loader() -> Mapping[str, str] | None:
        target = ref()
        if target is None:
            return None
        try:
            return load(target)
        except Exception:  # a closed KB: nothing to learn from it any more
            return None

    _SOURCES.append(loader)


def refresh_edge_types() -> None:
    """Learn the types registered in the KBs this process opened (from their loaders)."""
    for loader in list(_SOURCES):
        got = loader()
        if got is None:
            _SOURCES.remove(loader)
            continue
        EDGE_TYPES.update(got)


def edge_type_known(name: str, registry: EdgeTypes | None = None) -> bool:
    """Whether ``name`` is a registered edge type: in ``registry`` (a builder's, as of its KB
    position), or else anywhere this process knows of (built in or registered in a KB)."""
    if registry is not None:
        return registry.known(name)
    if name in EDGE_TYPES:
        return True
    refresh_edge_types()
    return name in EDGE_TYPES


def check_edge_type(name: str) -> str:
    """Return ``name`` if registered (see ``edge_type_known``), else raise UnknownEdgeType."""
    if not edge_type_known(name):
        raise UnknownEdgeType(name)
    return name


def register_edge_type(name: str, description: str) -> None:
    """Add an edge type to this process's registry only (tests, extensions); to register one
    for good, submit an ``edge_type`` document (``robobrain types add``)."""
    EDGE_TYPES[check_type_name(name)] = description


def register_node_type(name: str) -> None:
    """Node types are an open registry; new ones are recorded as they appear."""
    if not _CAMEL.match(name):
        raise ValueError(f"node type '{name}' must be CamelCase, e.g. 'PointCloud'")
    NODE_TYPES.add(name)


def _camel(name: str) -> str:
    return "".join(p[:1].upper() + p[1:] for p in re.split(r"[_\-.\s]+", name.strip()) if p)


def legacy_edge_type(name: str, registry: EdgeTypes | None = None) -> str:
    """The registered type of a legacy edge name (``can_use``, ``#same_synset``,
    ``has_3dshape``, ``sequence-representation``): through ``LEGACY_EDGE_TYPES``, else
    CamelCased; UnknownEdgeType (closest name, register command) if not registered."""
    key = name.strip().lstrip("#").strip()
    mapped = LEGACY_EDGE_TYPES.get(key.lower())
    if mapped is None:
        mapped = key if _CAMEL.match(key) else _camel(key)
    if not edge_type_known(mapped, registry):
        raise UnknownEdgeType(key, known=None if registry is None else registry.names())
    return mapped


def snake_to_edge_type(name: str) -> str:
    """Map the legacy snake_case name (``can_use``) to its registry type (``CanUse``)."""
    return legacy_edge_type(name)


def node_id(handle: str) -> str:
    """A stable id derived from the handle the node was created with (same on rebuild)."""
    return "n" + hashlib.blake2b(handle.encode(), digest_size=8).hexdigest()


@dataclass(slots=True)
class Node:
    handle: str
    name: str
    type: str = "Concept"
    belief: float = 0.5
    props: dict[str, Any] = field(default_factory=dict)
    media: list[str] = field(default_factory=list)
    sources: list[str] = field(default_factory=list)
    created_at: float = 0.0
    updated_at: float = 0.0
    id: str = ""
    approvals: int = 0
    disapprovals: int = 0
    # The inference's bookkeeping, kept out of ``props`` (what feeds say, what RQL answers
    # show): each name-only mention the node was built from, ``[doc_id, ref, [context
    # keys]]`` (engine.inference.context). ``explain`` shows them.
    mentions: list[list[Any]] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not self.id:
            self.id = node_id(self.handle)

    def to_dict(self) -> dict[str, Any]:
        return {
            "id": self.id, "handle": self.handle, "name": self.name, "type": self.type,
            "belief": self.belief, "props": self.props, "media": self.media,
            "sources": self.sources, "created_at": self.created_at,
            "updated_at": self.updated_at, "approvals": self.approvals,
            "disapprovals": self.disapprovals, "mentions": self.mentions,
        }

    def copy(self) -> Node:
        """A copy whose mutable fields can change without touching the stored record."""
        return Node(self.handle, self.name, self.type, self.belief, dict(self.props),
                    list(self.media), list(self.sources), self.created_at, self.updated_at,
                    self.id, self.approvals, self.disapprovals, list(self.mentions))

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Node:
        return cls(
            handle=d["handle"], name=d["name"], type=d.get("type", "Concept"),
            belief=d.get("belief", 0.5), props=dict(d.get("props") or {}),
            media=list(d.get("media") or []), sources=list(d.get("sources") or []),
            created_at=d.get("created_at", 0.0), updated_at=d.get("updated_at", 0.0),
            id=d.get("id", ""), approvals=d.get("approvals", 0),
            disapprovals=d.get("disapprovals", 0), mentions=list(d.get("mentions") or []),
        )


@dataclass(slots=True)
class Edge:
    src: str
    type: str
    dst: str
    belief: float = 0.5
    props: dict[str, Any] = field(default_factory=dict)
    sources: list[str] = field(default_factory=list)
    created_at: float = 0.0
    updated_at: float = 0.0
    approvals: int = 0
    disapprovals: int = 0

    @property
    def key(self) -> EdgeKey:
        return (self.src, self.type, self.dst)

    def to_dict(self) -> dict[str, Any]:
        return {
            "src": self.src, "type": self.type, "dst": self.dst, "belief": self.belief,
            "props": self.props, "sources": self.sources, "created_at": self.created_at,
            "updated_at": self.updated_at, "approvals": self.approvals,
            "disapprovals": self.disapprovals,
        }

    def copy(self) -> Edge:
        """A copy whose mutable fields can change without touching the stored record."""
        return Edge(self.src, self.type, self.dst, self.belief, dict(self.props),
                    list(self.sources), self.created_at, self.updated_at, self.approvals,
                    self.disapprovals)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Edge:
        return cls(
            src=d["src"], type=d["type"], dst=d["dst"], belief=d.get("belief", 0.5),
            props=dict(d.get("props") or {}), sources=list(d.get("sources") or []),
            created_at=d.get("created_at", 0.0), updated_at=d.get("updated_at", 0.0),
            approvals=d.get("approvals", 0), disapprovals=d.get("disapprovals", 0),
        )
