"""What a ``fetch`` means, in one place for every backend.

The interpreter's matcher (rql/matcher.py, on the memory store natively and on any other
GraphStore through the protocol) and the Cypher generator (rql/cypher.py, run by
rql/cypher_run.py on Bolt stores) are two ways to compute the same answer. Everything that
decides *which* answer lives here, and both call it:

- **Anchor**: the node pattern a match starts from, by what is known before running: a
  node bound by the enclosing scope, else a ``handle`` predicate, else ``name``, else a
  node type, else any other predicate, else a scan (first such pattern from the left).
- **Steps**: from the anchor, each edge to the right in turn, then each edge to the left.
- **Order** (deterministic, the same on every backend; docs/rql.md): matches are sorted by
  the anchor's handle, then by the edges of each step in step order, an edge by its key
  ``(type, src, dst)`` and a variable-length step by its list of edge keys in walk order
  (shorter first when one is a prefix of the other). This is the order of a depth-first
  walk that takes the edges at a node in key order, so the matcher never sorts a whole
  answer, and a cut (``take``, the answer limit) keeps the same matches everywhere.
- **Matches**: one match never uses the same edge twice (Cypher's rule); a node variable
  written twice binds one node.
- **Values**: one fresh variable gives its values; several give records (fields in order of
  first appearance, the path variable first); none gives the nodes of a one-node template
  or the paths. A zero-hop segment (``-[*0..0]-``) adds no node to a path.
- **Predicates**: ``handle``, ``name``, ``type``, ``id`` and ``belief`` compare the node's
  field, other keys its props (Python's ``==``, so ``1 == 1.0 == True``); on an edge
  (``-[:T {key: v}]->``) ``belief`` is the field and other keys are props. A bound node
  used as a predicate value stands for its value of that key.

A backend (:class:`FetchBackend`) is chosen once per store kind when a program runs, and
the program is compiled once per backend (as sqlglot has one generator per dialect).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple, Protocol

from engine.model import Edge, Node
from rql import ast as A
from rql.errors import RQLTypeError
from rql.values import Function, Path, Record, describe, get_attr

#: Node fields a predicate compares directly (other keys are props).
NODE_FIELDS = ("handle", "name", "type", "id", "belief")
#: The string-valued ones (a string never equals a number).
STR_FIELDS = ("handle", "name", "type", "id")
#: Edge fields an edge predicate compares directly (other keys are props).
EDGE_FIELDS = ("belief",)
#: How an anchor was chosen, best first.
ANCHOR_BY = ("bound", "handle", "name", "type", "props", "scan")
FLIP = {"out": "in", "in": "out", "both": "both"}


class Step(NamedTuple):
    """One expansion: over template edge ``edge`` from node ``src`` to node ``dst``, in
    ``direction`` as seen from ``src``; ``forward`` when it walks left to right."""

    edge: int
    src: int
    dst: int
    direction: str
    forward: bool


def choose_anchor(template: A.Template, bound: Sequence[str]) -> tuple[int, str]:
    """The node pattern to start from and why (one of :data:`ANCHOR_BY`)."""
    best, best_score = 0, 99
    for i, np in enumerate(template.nodes):
        keys = {p.key for p in np.props}
        score = (0 if np.var is not None and np.var in bound else
                 1 if "handle" in keys else 2 if "name" in keys else
                 3 if np.type is not None or "type" in keys else 4 if keys else 5)
        if score < best_score:
            best, best_score = i, score
    return best, ANCHOR_BY[best_score]


def plan_steps(template: A.Template, anchor: int) -> list[Step]:
    """The expansions from ``anchor``: right first, then left (the order of answers)."""
    edges = template.edges
    steps = [Step(j, j, j + 1, edges[j].direction, True) for j in range(anchor, len(edges))]
    steps += [Step(j, j + 1, j, FLIP[edges[j].direction], False)
              for j in range(anchor - 1, -1, -1)]
    return steps


class FetchSemantics:
    """The backend-independent meaning of one fetch: anchor, steps, output shape, decoding.

    ``seg_at[j]`` is what edge ``j`` of the template matched: an Edge for a single hop, or
    ``(edges, nodes)`` in template order (both endpoints included) for a variable length.
    """

    def __init__(self, fetch: A.Fetch, fresh: tuple[str, ...], bound: tuple[str, ...]) -> None:
        t = fetch.template
        self.fetch = fetch
        self.template = t
        self.fresh = fresh
        self.bound = bound
        self.anchor, self.anchor_by = choose_anchor(t, bound)
        self.steps = plan_steps(t, self.anchor)
        # a node variable written twice binds one node: the earlier slot to compare with
        first_at: dict[str, int] = {}
        self.same_as: list[int | None] = [None] * len(t.nodes)
        for i in [self.anchor] + [s.dst for s in self.steps]:
            v = t.nodes[i].var
            if v is None or v in bound:
                continue
            if v in first_at:
                self.same_as[i] = first_at[v]
            else:
                first_at[v] = i
        self.trail = len(t.edges) > 1 or any(e.var_length for e in t.edges)
        self.types = [tuple(e.types) or None for e in t.edges]
        self.getters = A.output_slots(t, fresh)
        self.record = len(fresh) > 1

    # -- decoding -------------------------------------------------------------------------
    def value(self, node_at: Sequence[Any], seg_at: Sequence[Any]) -> Any:
        """One match as the fetch's value: a node, edge, path or record."""
        vals = []
        for kind, i in self.getters:
            if kind == "node":
                vals.append(node_at[i])
            elif kind == "edge":
                seg = seg_at[i]
                vals.append(seg if isinstance(seg, Edge) else Path(seg[1], seg[0]))
            else:
                vals.append(self.path(node_at, seg_at))
        return Record(self.fresh, vals) if self.record else vals[0]

    @staticmethod
    def path(node_at: Sequence[Any], seg_at: Sequence[Any]) -> Path:
        """The whole match as a path; a zero-hop segment adds no node."""
        nodes = [node_at[0]]
        edges: list[Edge] = []
        for j, seg in enumerate(seg_at):
            if isinstance(seg, Edge):
                edges.append(seg)
            elif not seg[0]:
                continue  # zero hops: the next node is this one
            else:
                edges.extend(seg[0])
                nodes.extend(seg[1][1:-1])
            nodes.append(node_at[j + 1])
        return Path(nodes, edges)

    def describe(self) -> str:
        """One line per step, for ``explain``."""
        t = self.template
        sp = self.fetch.span
        lines = [f"fetch at line {sp.line}, column {sp.column}:"]
        a = t.nodes[self.anchor]
        how = {"bound": f"the bound node '{a.var}'", "handle": "the handle index",
               "name": "the name index", "type": "the type index",
               "props": "a scan of all nodes (no handle, name or type to start from)",
               "scan": "a scan of all nodes (no handle, name or type to start from)"}
        lines.append(f"  start at node pattern {self.anchor} via {how[self.anchor_by]}")
        for s in self.steps:
            e = t.edges[s.edge]
            types = ", ".join(e.types) if e.types else "any type"
            hops = ""
            if e.var_length:
                hops = f", {e.min_hops}..{e.max_hops if e.max_hops is not None else 'max'} hops"
            where = ""
            if e.props:
                where = " where " + ", ".join(p.key for p in e.props)
            lines.append(f"  expand {s.direction} from node {s.src} to node {s.dst} over "
                         f"{types}{hops}{where}")
        shape = ("records of " + ", ".join(self.fresh)) if self.record else (
            f"a list of {self.fresh[0]}" if self.fresh else
            ("a list of nodes" if not t.edges else "a list of paths"))
        lines.append(f"  returns {shape}, ordered by the anchor's handle, then edge keys")
        return "\n".join(lines)


# -- predicate values and messages ------------------------------------------------------------
def pred_value(key: str, v: Any, span: A.Span) -> Any:
    """A bound node stands for its value of ``key``; other non-scalars are errors."""
    if isinstance(v, Node):
        return get_attr(v, key)
    if isinstance(v, (list, Edge, Path, Record, dict, Function)):
        hint = None
        if isinstance(v, list):
            hint = "a predicate needs one value; map over the list instead"
        raise RQLTypeError(f"the predicate '{key}' needs one value, but gets {describe(v)}",
                           span=span, expected=["a string, number, boolean or node"], hint=hint)
    return v


def bound_handle(np: A.NodePattern, v: Any) -> str:
    """The handle of the node a bound template variable anchors at (else a type error)."""
    if not isinstance(v, Node):
        raise RQLTypeError(
            f"'({np.var})' anchors the template at a node, but '{np.var}' is {describe(v)}",
            span=np.var_span or np.span, hint=f"to match by value write ({{handle: {np.var}}})")
    return v.handle


def node_ok(node: Node, checks: Sequence[tuple[str, Any]]) -> bool:
    """``node`` meets every ``(key, value)`` condition (fields or props, Python ``==``)."""
    for key, v in checks:
        if key in NODE_FIELDS:
            if getattr(node, key) != v:
                return False
        elif node.props.get(key) != v:
            return False
    return True


def edge_ok(edge: Edge, checks: Sequence[tuple[str, Any]]) -> bool:
    """``edge`` meets every ``(key, value)`` condition (belief, else props)."""
    for key, v in checks:
        if key in EDGE_FIELDS:
            if getattr(edge, key) != v:
                return False
        elif edge.props.get(key) != v:
            return False
    return True


def stopped_at(max_limit: int) -> str:
    """The truncation reason of a fetch cut at ``rql_max_limit`` matches."""
    return f"a fetch stopped at {max_limit} matches (rql_max_limit)"


def capped(ctx: Any, out: list) -> list:
    """Cut a fetch's matches (asked for ``max_limit + 1``) at the maximum, saying so."""
    mx = ctx.limits.max_limit
    if len(out) > mx:
        del out[mx:]
        ctx.truncate(stopped_at(mx))
    return out


# -- the compiled form and the backend interface --------------------------------------------
Compiled = Callable[[Any, dict], Any]
PredFns = list[list[tuple[str, Compiled, A.Span]]]


class FetchSpec(FetchSemantics):
    """A fetch of a compiled program: its semantics plus the closures that compute its
    predicate values (``pred_fns[i]`` of node i, ``edge_fns[j]`` of edge j) and bound
    nodes (``bound_fns[var]``) in a run's scope."""

    def __init__(self, fetch: A.Fetch, fresh: tuple[str, ...], bound: tuple[str, ...],
                 pred_fns: PredFns, edge_fns: PredFns, bound_fns: dict[str, Compiled]) -> None:
        super().__init__(fetch, fresh, bound)
        self.pred_fns = pred_fns
        self.edge_fns = edge_fns
        self.bound_fns = bound_fns

    def pred(self, i: int, k: int, ctx: Any, env: dict) -> Any:
        """The value of node pattern i's k-th predicate in ``env``."""
        key, fn, span = self.pred_fns[i][k]
        return pred_value(key, fn(ctx, env), span)

    def edge_pred(self, j: int, k: int, ctx: Any, env: dict) -> Any:
        """The value of edge pattern j's k-th predicate in ``env``."""
        key, fn, span = self.edge_fns[j][k]
        return pred_value(key, fn(ctx, env), span)

    def bound_at(self, var: str, i: int, ctx: Any, env: dict) -> str:
        """The handle of the node ``var`` (at node pattern i) is bound to."""
        return bound_handle(self.template.nodes[i], self.bound_fns[var](ctx, env))


#: How one fetch runs on a backend: ``run(ctx, env, cap)`` gives up to ``cap`` matches, in
#: the order above. The caller cuts at ``max_limit`` (:func:`capped`).
FetchRunner = Callable[[Any, dict, int], list]


class FetchBackend(Protocol):
    """One way to run fetches (memory matcher, protocol matcher, Cypher)."""

    name: str

    def access(self, store: Any) -> Any:
        """The object the matcher reads ``store`` through (also ``ctx.node``)."""

    def fetch(self, spec: FetchSpec) -> FetchRunner:
        """The runner of one fetch, made once when the program is compiled."""

    def fuse(self, compiler: Any, e: A.Apply, local: frozenset[str],
             plain: Compiled) -> Compiled:
        """``e`` (a ``map`` / ``filter`` call) as one backend operation, else ``plain``."""
