"""Template matching (``fetch``) over a graph store, through its indexes.

A :class:`FetchPlan` is built once per ``fetch`` of an analyzed program. It picks the
*anchor*, the node pattern to start from, by what is known before running: a node bound
by the enclosing scope, else a ``handle`` predicate (one index hit), else ``name`` (the
name index), else a node type (the type index); only a template with none of these scans
the nodes. From the anchor it expands edge by edge to the right, then to the left, so
no full scan ever happens for a bound handle, name or type.

Matches follow Cypher's rule that one match never uses the same edge twice, so the
in-memory answers equal the Bolt backend's. Order: anchors by handle, then the store's
adjacency order (unspecified; sort for a fixed order).

On the memory store the plan reads the networkx adjacency directly (``_MemoryAccess``);
any other GraphStore is used through the protocol (``_ProtocolAccess``), with store
failures reported as :class:`~rql.errors.RQLStoreError`.
"""

from __future__ import annotations

import weakref
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from engine.memory import MemoryStore
from engine.model import Edge, Node
from rql import ast as A
from rql.budget import Stop as _Stop
from rql.errors import RQLError, RQLStoreError, RQLTypeError
from rql.values import Function, Path, Record, describe, get_attr

_DIRECT = ("handle", "name", "type", "id", "belief")
_FLIP = {"out": "in", "in": "out", "both": "both"}


# -- store access --------------------------------------------------------------------------


class _MemoryAccess:
    """Native access to a MemoryStore's networkx adjacency (no sorting, no copies).

    Holds the store weakly, so that the per-store cache below never keeps a store alive.
    """

    __slots__ = ("_store", "graph", "succ", "pred", "nodes")

    def __init__(self, store: MemoryStore) -> None:
        g = store.graph
        self._store = weakref.ref(store)
        self.graph = g
        self.succ = g._succ
        self.pred = g._pred
        self.nodes = g._node

    @property
    def store(self) -> MemoryStore:
        store = self._store()
        assert store is not None, "the store of this access is gone"
        return store

    def node(self, handle: str) -> Node | None:
        d = self.nodes.get(handle)
        return d["n"] if d is not None else None

    def by_name(self, name: str, type_: str | None) -> list[Node]:
        return self.store.find_nodes(name=name, type=type_)

    def by_type(self, type_: str) -> list[Node]:
        return self.store.find_nodes(type=type_)

    def scan(self) -> Iterator[Node]:
        return self.store.iter_nodes()

    def expand(self, h: str, types: tuple[str, ...] | None, direction: str) -> list:
        out: list = []
        nodes = self.nodes
        if direction != "in":
            adj = self.succ.get(h)
            if adj:
                if types is None:
                    for other, kd in adj.items():
                        n = nodes[other]["n"]
                        for data in kd.values():
                            out.append((data["e"], n))
                else:
                    for other, kd in adj.items():
                        for t in types:
                            data = kd.get(t)
                            if data is not None:
                                out.append((data["e"], nodes[other]["n"]))
        if direction != "out":
            adj = self.pred.get(h)
            if adj:
                both = direction == "both"
                for other, kd in adj.items():
                    if both and other == h:
                        continue  # a self-loop was already seen from the out side
                    n = nodes[other]["n"]
                    if types is None:
                        for data in kd.values():
                            out.append((data["e"], n))
                    else:
                        for t in types:
                            data = kd.get(t)
                            if data is not None:
                                out.append((data["e"], n))
        return out


class _ProtocolAccess:
    """Any GraphStore, through the protocol's methods only."""

    __slots__ = ("store",)

    def __init__(self, store: Any) -> None:
        self.store = store

    def _fail(self, exc: Exception) -> RQLStoreError:
        return RQLStoreError(f"the graph store failed: {type(exc).__name__}: {exc}",
                             hint="the program may be fine; retry, or check the store")

    def node(self, handle: str) -> Node | None:
        try:
            return self.store.get_nodes([handle]).get(handle)
        except Exception as exc:
            raise self._fail(exc) from exc

    def by_name(self, name: str, type_: str | None) -> list[Node]:
        try:
            return self.store.find_nodes(name=name, type=type_)
        except Exception as exc:
            raise self._fail(exc) from exc

    def by_type(self, type_: str) -> list[Node]:
        try:
            return self.store.find_nodes(type=type_)
        except Exception as exc:
            raise self._fail(exc) from exc

    def scan(self) -> Iterator[Node]:
        try:
            yield from self.store.iter_nodes()
        except Exception as exc:
            raise self._fail(exc) from exc

    def expand(self, h: str, types: tuple[str, ...] | None, direction: str) -> list:
        try:
            edges = self.store.neighbors(h, types=types, direction=direction)
            if direction == "out":
                others = [e.dst for e in edges]
            elif direction == "in":
                others = [e.src for e in edges]
            else:
                others = [e.dst if e.src == h else e.src for e in edges]
            nodes = self.store.get_nodes(set(others)) if others else {}
        except RQLError:
            raise
        except Exception as exc:
            raise self._fail(exc) from exc
        return [(e, nodes[o]) for e, o in zip(edges, others, strict=True) if o in nodes]


_ACCESS: weakref.WeakKeyDictionary[MemoryStore, _MemoryAccess] = weakref.WeakKeyDictionary()


def access_for(store: Any) -> _MemoryAccess | _ProtocolAccess:
    """The fastest correct way to read ``store`` (memory access objects are reused while
    the store keeps the same graph; ``MemoryStore.clear`` makes a new one)."""
    if type(store) is MemoryStore:
        acc = _ACCESS.get(store)
        if acc is None or acc.graph is not store.graph:
            acc = _ACCESS[store] = _MemoryAccess(store)
        return acc
    return _ProtocolAccess(store)


# -- predicates ---------------------------------------------------------------------------------


def _ok(node: Node, checks: list[tuple[str, Any]]) -> bool:
    for key, v in checks:
        if key in _DIRECT:
            if getattr(node, key) != v:
                return False
        elif node.props.get(key) != v:
            return False
    return True


def _pred_value(key: str, v: Any, span: A.Span) -> Any:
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


# -- the plan ---------------------------------------------------------------------------------


class FetchPlan:
    """How one ``fetch`` runs: anchor, expansion steps and the shape of its output."""

    def __init__(
        self,
        fetch: A.Fetch,
        fresh: tuple[str, ...],
        bound: tuple[str, ...],
        pred_fns: list[list[tuple[str, Callable, A.Span]]],
        bound_fns: dict[str, Callable],
    ) -> None:
        t = fetch.template
        self.fetch = fetch
        self.template = t
        self.nodes = t.nodes
        self.edges = t.edges
        self.fresh = fresh
        self.pred_fns = pred_fns
        self.bound_fns = bound_fns  # var -> fn(ctx, env) giving the bound node
        self.types = [tuple(e.types) or None for e in t.edges]
        self.anchor, self.anchor_by = self._choose_anchor(bound)
        n = len(t.nodes)
        steps: list[tuple[int, int, int, str, bool]] = []
        for j in range(self.anchor, len(t.edges)):
            steps.append((j, j, j + 1, t.edges[j].direction, True))
        for j in range(self.anchor - 1, -1, -1):
            steps.append((j, j + 1, j, _FLIP[t.edges[j].direction], False))
        self.steps = steps
        # a node variable written twice must bind the same node: which earlier slot to match
        order = [self.anchor] + [s[2] for s in steps]
        first_at: dict[str, int] = {}
        self.same_as: list[int | None] = [None] * n
        for i in order:
            v = t.nodes[i].var
            if v is None or v in bound:
                continue
            if v in first_at:
                self.same_as[i] = first_at[v]
            else:
                first_at[v] = i
        self.trail = len(t.edges) > 1 or any(e.var_length for e in t.edges)
        self.static_checks = [[("type", np.type)] if np.type is not None else []
                              for np in t.nodes]
        self.dynamic = [bool(pred_fns[i]) or (np.var is not None and np.var in bound_fns)
                        for i, np in enumerate(t.nodes)]
        self.any_dynamic = any(self.dynamic)
        self._build_output()
        self.one_hop = self._one_hop_emit()
        a = self.anchor
        np = t.nodes[a]
        # the commonest query of all: one hop from a node given by its handle alone
        self.by_handle_only = (self.one_hop is not None and self.anchor_by == "handle"
                               and len(np.props) == 1 and np.type is None
                               and not (np.var is not None and np.var in bound_fns))

    def _choose_anchor(self, bound: tuple[str, ...]) -> tuple[int, str]:
        best, best_score, by = 0, 99, "scan"
        names = {0: "bound", 1: "handle", 2: "name", 3: "type", 4: "scan", 5: "scan"}
        for i, np in enumerate(self.nodes):
            keys = {p.key for p in np.props}
            if np.var is not None and np.var in bound:
                score = 0
            elif "handle" in keys:
                score = 1
            elif "name" in keys:
                score = 2
            elif np.type is not None or "type" in keys:
                score = 3
            elif keys:
                score = 4
            else:
                score = 5
            if score < best_score:
                best, best_score, by = i, score, names[score]
        return best, by

    def _build_output(self) -> None:
        t = self.template
        fresh = self.fresh
        getters = A.output_slots(t, fresh)
        self.getters = getters
        self.record = len(fresh) > 1

    def _one_hop_emit(self) -> Callable | None:
        """For ``(a) -[]- (b)`` (one single-hop edge, the most common query): how to turn
        (anchor node, edge, other node) into the output without the general search."""
        t = self.template
        if len(t.edges) != 1 or t.edges[0].var_length or self.same_as[1 - self.anchor] \
                is not None:
            return None
        a = self.anchor
        if self.record:
            fields = self.fresh

            def rec(start: Node, edge: Edge, other: Node) -> Record:
                by_kind = {("node", a): start, ("node", 1 - a): other, ("edge", 0): edge}
                vals = [by_kind.get(g) if g[0] != "path" else
                        Path((start, other) if a == 0 else (other, start), (edge,))
                        for g in self.getters]
                return Record(fields, vals)

            return rec
        kind, i = self.getters[0]
        if kind == "node":
            return (lambda s, e, o: s) if i == a else (lambda s, e, o: o)
        if kind == "edge":
            return lambda s, e, o: e
        if a == 0:
            return lambda s, e, o: Path((s, o), (e,))
        return lambda s, e, o: Path((o, s), (e,))

    def describe(self) -> str:
        """One line per step, for ``explain``."""
        t = self.template
        sp = self.fetch.span
        lines = [f"fetch at line {sp.line}, column {sp.column}:"]
        a = t.nodes[self.anchor]
        how = {"bound": f"the bound node '{a.var}'", "handle": "the handle index",
               "name": "the name index", "type": "the type index",
               "scan": "a scan of all nodes (no handle, name or type to start from)"}
        lines.append(f"  start at node pattern {self.anchor} via {how[self.anchor_by]}")
        for j, a_i, b_i, d, _ in self.steps:
            e = t.edges[j]
            types = ", ".join(e.types) if e.types else "any type"
            hops = ""
            if e.var_length:
                hops = f", {e.min_hops}..{e.max_hops if e.max_hops is not None else 'max'} hops"
            lines.append(f"  expand {d} from node {a_i} to node {b_i} over {types}{hops}")
        shape = ("records of " + ", ".join(self.fresh)) if self.record else (
            f"a list of {self.fresh[0]}" if self.fresh else
            ("a list of nodes" if not t.edges else "a list of paths"))
        lines.append(f"  returns {shape}")
        return "\n".join(lines)

    # -- running ---------------------------------------------------------------------------

    def run(self, ctx: Any, env: dict, cap: int) -> list:
        """Up to ``cap`` matches, as values (one variable), records or paths."""
        if cap <= 0:
            return []
        if self.by_handle_only:
            try:
                return self._one_hop_from_handle(ctx, env, cap)
            except _Stop:
                ctx.truncate(f"the time budget of {ctx.limits.time_budget_s:g} s ran out "
                             "during a fetch (rql_time_budget_s)")
                return []
        checks = self.static_checks
        if self.any_dynamic:
            checks = [self._checks(i, ctx, env) if dyn else static
                      for i, (dyn, static) in enumerate(zip(self.dynamic, self.static_checks,
                                                            strict=True))]
        out: list = []
        try:
            emit = self.one_hop
            if emit is not None:
                a = self.anchor
                c = checks[1 - a]
                types = self.types[0]
                d = self.steps[0][3]
                expand = ctx.access.expand
                tick = ctx.fetch_tick
                for start in self._anchors(ctx, checks[a]):
                    adj = expand(start.handle, types, d)
                    tick(1 + len(adj))  # every examined edge counts (a hub is many)
                    for edge, other in adj:
                        if c and not _ok(other, c):
                            continue
                        out.append(emit(start, edge, other))
                    if len(out) >= cap:
                        del out[cap:]
                        break
                return out
            for start in self._anchors(ctx, checks[self.anchor]):
                ctx.fetch_tick()
                self._from(ctx, start, checks, out, cap)
                if len(out) >= cap:
                    break
        except _Stop:
            ctx.truncate(f"the time budget of {ctx.limits.time_budget_s:g} s ran out during a "
                         "fetch (rql_time_budget_s)")
        return out

    def _one_hop_from_handle(self, ctx: Any, env: dict, cap: int) -> list:
        """``({handle: h}) -[...]- (v)``: one index hit, one adjacency read."""
        a = self.anchor
        key, fn, span = self.pred_fns[a][0]
        h = _pred_value(key, fn(ctx, env), span)
        acc = ctx.access
        start = acc.node(h) if isinstance(h, str) else None
        if start is None:
            return []
        b = 1 - a
        c = self._checks(b, ctx, env) if self.dynamic[b] else self.static_checks[b]
        emit = self.one_hop
        out = []
        adj = acc.expand(h, self.types[0], self.steps[0][3])
        ctx.fetch_tick(1 + len(adj))  # every examined edge counts (a hub is many)
        for edge, other in adj:
            if c and not _ok(other, c):
                continue
            out.append(emit(start, edge, other))
        if len(out) > cap:
            del out[cap:]
        return out

    def _checks(self, i: int, ctx: Any, env: dict) -> list[tuple[str, Any]]:
        """Node pattern i's conditions, with the predicate values computed in ``env``."""
        np = self.nodes[i]
        c = list(self.static_checks[i])
        for key, fn, span in self.pred_fns[i]:
            c.append((key, _pred_value(key, fn(ctx, env), span)))
        if np.var is not None and np.var in self.bound_fns:
            n = self.bound_fns[np.var](ctx, env)
            if not isinstance(n, Node):
                raise RQLTypeError(
                    f"'({np.var})' anchors the template at a node, but '{np.var}' is "
                    f"{describe(n)}", span=np.var_span or np.span,
                    hint=f"to match by value write ({{handle: {np.var}}})")
            c.append(("handle", n.handle))
        return c

    def _anchors(self, ctx: Any, c: list[tuple[str, Any]]) -> Iterable[Node]:
        acc = ctx.access
        if len(c) == 1 and c[0][0] == "handle":  # the common case: one index hit
            h = c[0][1]
            n = acc.node(h) if isinstance(h, str) else None
            return (n,) if n is not None else ()
        keys = dict(c)
        if "handle" in keys:
            hs = {v for k, v in c if k == "handle"}
            if len(hs) > 1 or not isinstance(keys["handle"], str):
                return ()
            n = acc.node(keys["handle"])
            return (n,) if n is not None and _ok(n, c) else ()
        if "name" in keys:
            name, type_ = keys["name"], keys.get("type")
            if not isinstance(name, str) or (type_ is not None and not isinstance(type_, str)):
                return ()
            cands = acc.by_name(name, type_)
        elif "type" in keys:
            if not isinstance(keys["type"], str):
                return ()
            cands = acc.by_type(keys["type"])
        else:
            cands = acc.scan()
        return _ticked(ctx.fetch_tick, cands, c)

    def _from(self, ctx: Any, start: Node, checks: list, out: list, cap: int) -> None:
        steps = self.steps
        if not steps:
            self._emit([start], [], out)
            return
        n = len(self.nodes)
        node_at: list[Any] = [None] * n
        seg_at: list[Any] = [None] * len(self.edges)
        node_at[self.anchor] = start
        used: set = set()
        acc = ctx.access
        same_as = self.same_as
        trail = self.trail

        def step(k: int) -> None:
            if k == len(steps):
                self._emit(node_at, seg_at, out)
                if len(out) >= cap:
                    raise _Enough
                return
            j, a, b, d, fwd = steps[k]
            e = self.edges[j]
            c = checks[b]
            same = same_as[b]
            if not e.var_length:
                adj = acc.expand(node_at[a].handle, self.types[j], d)
                ctx.fetch_tick(1 + len(adj))  # every examined edge counts
                for edge, other in adj:
                    if c and not _ok(other, c):
                        continue
                    if same is not None and node_at[same].handle != other.handle:
                        continue
                    if trail:
                        key = edge.key
                        if key in used:
                            continue
                        used.add(key)
                    node_at[b] = other
                    seg_at[j] = edge
                    step(k + 1)
                    if trail:
                        used.discard(key)
                return
            # variable length: walk trails of lo..hi hops (no edge twice in the match)
            lo = e.min_hops
            hi = e.max_hops if e.max_hops is not None else ctx.limits.max_path_length
            types = self.types[j]
            p_edges: list[Edge] = []
            p_nodes: list[Node] = [node_at[a]]

            def walk(cur: Node, depth: int) -> None:
                if depth >= lo and (not c or _ok(cur, c)) and (
                        same is None or node_at[same].handle == cur.handle):
                    node_at[b] = cur
                    te, tn = tuple(p_edges), tuple(p_nodes)
                    seg_at[j] = (te, tn) if fwd else (te[::-1], tn[::-1])
                    step(k + 1)
                if depth == hi:
                    return
                adj = acc.expand(cur.handle, types, d)
                ctx.fetch_tick(1 + len(adj))  # every examined edge counts
                for edge, other in adj:
                    key = edge.key
                    if key in used:
                        continue
                    used.add(key)
                    p_edges.append(edge)
                    p_nodes.append(other)
                    walk(other, depth + 1)
                    p_edges.pop()
                    p_nodes.pop()
                    used.discard(key)

            walk(node_at[a], 0)

        try:
            step(0)
        except _Enough:
            pass

    def _emit(self, node_at: list, seg_at: list, out: list) -> None:
        vals = []
        for kind, i in self.getters:
            if kind == "node":
                vals.append(node_at[i])
            elif kind == "edge":
                seg = seg_at[i]
                if isinstance(seg, Edge):
                    vals.append(seg)
                else:
                    vals.append(Path(seg[1], seg[0]))
            else:
                vals.append(self._path(node_at, seg_at))
        if self.record:
            out.append(Record(self.fresh, vals))
        else:
            out.append(vals[0])

    def _path(self, node_at: list, seg_at: list) -> Path:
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


def _ticked(tick: Callable[..., None], cands: Iterable[Node], c: list[tuple[str, Any]]
            ) -> Iterator[Node]:
    """The candidates that pass ``c``, each examined one reported to the budget (a scan
    that rejects a million nodes is a million units of work)."""
    for n in cands:
        tick()
        if not c or _ok(n, c):
            yield n


class _Enough(Exception):
    """Internal: the fetch has as many matches as asked for."""
