"""Spatio-temporal graphs (st-graphs, section 5.3.1) as knowledge: specs, feeds, RQL reads.

An st-graph is data, not code: its nodes (with a semantic type and a feature size) and its
edges (spatio-temporal between two nodes, temporal on one node, each with a semantic type)
are stored in RoboBrain as an ordinary feed, in the factor-graph form of Algorithm 4:

    stgraph.<g>  -HasPart->  stgraph.<g>.<node>      (type STNode: node_type, dims)
    stgraph.<g>  -HasPart->  stgraph.<g>.~<i>        (type STEdge: edge_type, kind)
    stgraph.<g>.~<i>  -HasPart->  stgraph.<g>.<node> (the edge's one or two ends)

Only built-in edge types are used, so storing a new st-graph needs neither code nor an
admin. ``read_stgraph`` gets it back with two RQL queries; ``learners.srnn.model.SRNN``
builds the RNN mixture from the spec alone.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

__all__ = ["STEdge", "STGraph", "STGraphError", "STNode", "activity_graph", "driver_graph",
           "graph_handle", "motion_graph", "read_stgraph", "stgraph_feed"]

_NAME = re.compile(r"^[a-z][a-z0-9_]*\Z")
KINDS = ("spatial", "temporal")


class STGraphError(ValueError):
    """An st-graph spec that cannot be built (what, where, how to fix)."""


@dataclass(frozen=True)
class STNode:
    """One node of the st-graph: ``type`` picks the shared nodeRNN, ``dims`` its features."""

    name: str
    type: str
    dims: int
    props: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class STEdge:
    """A spatio-temporal edge (two ends) or a temporal edge (one end: the node at t-1 and t);
    ``type`` picks the shared edgeRNN."""

    type: str
    ends: tuple[str, ...]

    @property
    def kind(self) -> str:
        return "temporal" if len(self.ends) == 1 else "spatial"


@dataclass(frozen=True)
class STGraph:
    """A whole st-graph; ``check`` says what is wrong with it before anything is built."""

    name: str
    nodes: tuple[STNode, ...]
    edges: tuple[STEdge, ...]
    description: str = ""

    def check(self) -> STGraph:
        where = f"st-graph {self.name!r}"
        if not _NAME.match(self.name):
            raise STGraphError(f"{where}: the name must be lowercase letters, digits and '_' "
                               "(it becomes part of handles)")
        if not self.nodes:
            raise STGraphError(f"{where}: no nodes; give at least one STNode")
        dims: dict[str, int] = {}
        names: set[str] = set()
        for n in self.nodes:
            if not (_NAME.match(n.name) and _NAME.match(n.type)) or "__" in n.type:
                raise STGraphError(f"{where}: node {n.name!r} of type {n.type!r}: names and "
                                   "types are lowercase letters, digits and single '_'")
            if n.name in names:
                raise STGraphError(f"{where}: node {n.name!r} appears twice")
            names.add(n.name)
            if not isinstance(n.dims, int) or n.dims < 0:
                raise STGraphError(f"{where}: node {n.name!r} needs dims >= 0 (0: a node with "
                                   f"a label and no features), got {n.dims!r}")
            if dims.setdefault(n.type, n.dims) != n.dims:
                raise STGraphError(f"{where}: node {n.name!r} has {n.dims} features but "
                                   f"another {n.type!r} node has {dims[n.type]}; nodes of a "
                                   "type share one nodeRNN, so they need the same dims")
        kinds: dict[str, tuple[str, frozenset[str]]] = {}
        for i, e in enumerate(self.edges):
            if not _NAME.match(e.type) or "__" in e.type:
                raise STGraphError(f"{where}: edges[{i}] type {e.type!r} must be lowercase "
                                   "letters, digits and single '_'")
            if len(e.ends) not in (1, 2):
                raise STGraphError(f"{where}: edges[{i}] ({e.type}) has {len(e.ends)} ends; "
                                   "a temporal edge has one, a spatio-temporal edge two")
            unknown = [x for x in e.ends if x not in names]
            if unknown:
                raise STGraphError(f"{where}: edges[{i}] ({e.type}) names unknown node(s) "
                                   f"{', '.join(unknown)}; known: {', '.join(sorted(names))}")
            if len(e.ends) == 2 and e.ends[0] == e.ends[1]:
                raise STGraphError(f"{where}: edges[{i}] ({e.type}) joins {e.ends[0]!r} to "
                                   "itself; write a temporal edge with one end instead")
            ends = frozenset(self.node(x).type for x in e.ends)
            sig = (e.kind, ends)
            if kinds.setdefault(e.type, sig) != sig:
                raise STGraphError(f"{where}: edge type {e.type!r} joins different node types "
                                   "or kinds in different edges; one edgeRNN per edge type "
                                   "needs the same node types at its ends")
        return self

    def node(self, name: str) -> STNode:
        for n in self.nodes:
            if n.name == name:
                return n
        raise STGraphError(f"st-graph {self.name!r} has no node {name!r}")

    def node_types(self) -> dict[str, int]:
        """Node type -> feature dims, in first-appearance order (one nodeRNN each)."""
        out: dict[str, int] = {}
        for n in self.nodes:
            out.setdefault(n.type, n.dims)
        return out

    def edge_types(self) -> dict[str, STEdge]:
        """Edge type -> one example edge, in first-appearance order (one edgeRNN each)."""
        out: dict[str, STEdge] = {}
        for e in self.edges:
            out.setdefault(e.type, e)
        return out

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "description": self.description,
                "nodes": [{"name": n.name, "type": n.type, "dims": n.dims,
                           "props": dict(n.props)} for n in self.nodes],
                "edges": [{"type": e.type, "ends": list(e.ends)} for e in self.edges]}

    @staticmethod
    def from_json(data: Mapping[str, Any]) -> STGraph:
        try:
            return STGraph(str(data["name"]),
                           tuple(STNode(str(n["name"]), str(n["type"]), int(n["dims"]),
                                        dict(n.get("props", {}))) for n in data["nodes"]),
                           tuple(STEdge(str(e["type"]), tuple(e["ends"]))
                                 for e in data["edges"]),
                           str(data.get("description", ""))).check()
        except (KeyError, TypeError) as exc:
            raise STGraphError(f"st-graph JSON lacks or mistypes {exc}; expected name, nodes "
                               "[{name, type, dims}], edges [{type, ends}]") from None


def graph_handle(name: str) -> str:
    """The RoboBrain handle of an st-graph: ``stgraph.<name>``."""
    return f"stgraph.{name}"


def stgraph_feed(graph: STGraph, *, source: str = "srnn") -> dict[str, Any]:
    """The native feed that stores ``graph`` (see the module docstring for its layout)."""
    graph.check()
    g = graph_handle(graph.name)
    nodes: list[dict[str, Any]] = [{"handle": g, "type": "STGraph", "name": graph.name,
                                    "props": {"description": graph.description,
                                              "nodes": len(graph.nodes),
                                              "edges": len(graph.edges)}}]
    edges: list[dict[str, Any]] = []
    for i, n in enumerate(graph.nodes):
        h = f"{g}.{n.name}"
        nodes.append({"handle": h, "type": "STNode", "name": n.name,
                      "props": {**dict(n.props), "graph": graph.name, "node_type": n.type,
                                "dims": n.dims, "index": i}})
        edges.append({"src": g, "type": "HasPart", "dst": h})
    for i, e in enumerate(graph.edges):
        h = f"{g}.~{i}"
        nodes.append({"handle": h, "type": "STEdge", "name": f"{e.type} {i}",
                      "props": {"graph": graph.name, "edge_type": e.type, "kind": e.kind,
                                "index": i, "ends": list(e.ends)}})
        edges.append({"src": g, "type": "HasPart", "dst": h})
        edges.extend({"src": h, "type": "HasPart", "dst": f"{g}.{x}"} for x in e.ends)
    return {"source": source, "feed_type": "Spatio-temporal Graph", "nodes": nodes,
            "edges": edges, "props": {"stgraph": graph.name}}


def read_stgraph(store: Any, name: str) -> STGraph:
    """The st-graph ``name`` as RoboBrain holds it, read by RQL (no per-graph code)."""
    import rql

    g = graph_handle(name)
    [meta] = rql.execute(store, "fetch ({handle: $g})", params={"g": g})["result"] or [None]
    if meta is None:
        raise STGraphError(f"no st-graph {g!r} in RoboBrain; store it first "
                           "(learners.srnn.stgraph.stgraph_feed)")
    nodes = rql.execute(store, "fetch ({handle: $g}) -> ['HasPart'] -> (n:STNode)",
                        params={"g": g})["result"]
    pairs = rql.execute(store, "fetch ({handle: $g}) -> ['HasPart'] -> (e:STEdge) "
                        "-> ['HasPart'] -> (n:STNode)", params={"g": g})["result"]
    ends: dict[int, tuple[dict[str, Any], list[str]]] = {}
    for rec in pairs:
        e, n = rec["fields"]["e"], rec["fields"]["n"]
        ends.setdefault(int(e["props"]["index"]), (e, []))[1].append(n["name"])
    st_nodes = tuple(STNode(n["name"], n["props"]["node_type"], int(n["props"]["dims"]),
                            {k: v for k, v in n["props"].items()
                             if k not in ("graph", "node_type", "dims", "index")})
                     for n in sorted(nodes, key=lambda n: int(n["props"]["index"])))
    st_edges = []
    for i in sorted(ends):
        e, found = ends[i]
        order = list(e["props"].get("ends", found))  # the spec's end order (edges are sets)
        if sorted(order) != sorted(found):
            raise STGraphError(f"st-graph {g!r}: edge {i} lists ends {order} but the graph "
                               f"links {found}")
        st_edges.append(STEdge(str(e["props"]["edge_type"]), tuple(order)))
    return STGraph(name, st_nodes, tuple(st_edges),
                   str(meta["props"].get("description", ""))).check()


def _edges(pairs: Sequence[tuple[str, str, str]]) -> tuple[STEdge, ...]:
    return tuple(STEdge(t, (a, b) if b else (a,)) for t, a, b in pairs)


def motion_graph(*, split_legs: bool = False) -> STGraph:
    """Fig. 5.5a: spine, two arms, two legs; arms and legs share nodeRNNs by type.

    ``split_legs``: the left and the right leg get nodeRNNs of their own (node types
    ``left_leg`` / ``right_leg``, so their edges get their own types too), as the chapter
    models them for the hybrid motion of Fig. 5.9 (``human_motion_split_legs``)."""
    lt, rt = ("left_leg", "right_leg") if split_legs else ("leg", "leg")
    nodes = (STNode("spine", "spine", 6, {"joints": ["chest", "neck"]}),
             STNode("right_arm", "arm", 4, {"joints": ["right_shoulder", "right_elbow"]}),
             STNode("left_arm", "arm", 4, {"joints": ["left_shoulder", "left_elbow"]}),
             STNode("right_leg", rt, 7, {"joints": ["right_hip", "right_knee",
                                                    "right_ankle"]}),
             STNode("left_leg", lt, 7, {"joints": ["left_hip", "left_knee", "left_ankle"]}))
    r, lft = ("_right", "_left") if split_legs else ("", "")
    return STGraph("human_motion_split_legs" if split_legs else "human_motion", nodes, _edges([
        ("spine_arm", "spine", "right_arm"), ("spine_arm", "spine", "left_arm"),
        (f"spine{r}_leg", "spine", "right_leg"), (f"spine{lft}_leg", "spine", "left_leg"),
        ("arm_arm", "right_arm", "left_arm"), ("leg_leg", "right_leg", "left_leg"),
        (f"arm{r}_leg", "right_arm", "right_leg"), (f"arm{lft}_leg", "left_arm", "left_leg"),
        ("spine_t", "spine", ""), ("arm_t", "right_arm", ""), ("arm_t", "left_arm", ""),
        (f"{rt}_t", "right_leg", ""), (f"{lt}_t", "left_leg", "")]),
        "human motion (dissertation Fig. 5.5a): DeepMimic joints as exponential maps"
        + ("; left and right leg with nodeRNNs of their own (Fig. 5.9)" if split_legs
           else "")).check()


def activity_graph(objects: int = 3, dims_h: int = 8, dims_o: int = 6) -> STGraph:
    """Fig. 5.5b: a human and ``objects`` objects (one objects nodeRNN for any number)."""
    nodes = (STNode("human", "human", dims_h),
             *(STNode(f"object_{i}", "object", dims_o) for i in range(objects)))
    pairs = [("human_object", "human", f"object_{i}") for i in range(objects)]
    pairs += [("object_object", f"object_{i}", f"object_{j}")
              for i in range(objects) for j in range(i + 1, objects)]
    pairs += [("human_t", "human", "")] + [("object_t", f"object_{i}", "")
                                           for i in range(objects)]
    return STGraph(f"activity_{objects}", nodes, _edges(pairs),
                   "human-object interaction (Fig. 5.5b)").check()


def driver_graph(inside: int = 9, outside: int = 4) -> STGraph:
    """Fig. 5.5c: the driver (labelled with the maneuver, no features of its own) and its
    observations inside and outside the car; the S-RNN of this graph is the Fusion-RNN."""
    return STGraph("driver", (STNode("driver", "driver", 0),
                              STNode("inside", "inside", inside),
                              STNode("outside", "outside", outside)),
                   _edges([("driver_outside", "driver", "outside"),
                           ("driver_inside", "driver", "inside")]),
                   "driver maneuver anticipation (Fig. 5.5c)").check()
