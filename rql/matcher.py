"""The matcher: template matching (``fetch``) over a graph store, through its indexes.

The fetch semantics (anchor, steps, order, decoding) are rql/fetch.py's; this module walks
them. From the anchor (a bound node, or the handle, name or type index; a scan only when
the template gives none of these) it expands edge by edge, depth first, taking the edges
at a node in key order ``(type, src, dst)``: the answers come out in the documented order
and a fetch stops as soon as it has as many as asked for.

Two backends use it: on the memory store it reads the store's adjacency dicts directly
(:class:`MemoryAccess`, the store's public read accessors); any other GraphStore is read
through the protocol (:class:`ProtocolAccess`), with store failures reported as
:class:`~rql.errors.RQLStoreError`.
"""

from __future__ import annotations

import heapq
from collections.abc import Callable, Iterable, Iterator
from operator import attrgetter
from typing import Any

from engine.memory import MemoryStore
from engine.model import Edge, Node
from rql import ast as A
from rql.budget import Stop
from rql.errors import RQLError, RQLStoreError
from rql.fetch import Compiled, FetchRunner, FetchSpec, edge_ok, node_ok
from rql.values import Path, Record

_handle = attrgetter("handle")


def _edge_order(pair: tuple[Edge, Node]) -> tuple[str, str, str]:
    e = pair[0]
    return (e.type, e.src, e.dst)


class _Enough(Exception):
    """Internal: the fetch has as many matches as asked for."""


# -- store access --------------------------------------------------------------------------


class MemoryAccess:
    """A MemoryStore's own adjacency dicts, read through its public accessors."""

    __slots__ = ("store", "nodes", "out", "inn")

    def __init__(self, store: MemoryStore) -> None:
        self.store = store
        self.nodes = store.nodes_by_handle
        self.out = store.out_adjacency
        self.inn = store.in_adjacency

    def node(self, handle: str) -> Node | None:
        return self.nodes.get(handle)

    def by_name(self, name: str, type_: str | None) -> list[Node]:
        return self.store.find_nodes(name=name, type=type_)

    def by_type(self, type_: str) -> list[Node]:
        return self.store.find_nodes(type=type_)

    def scan(self, first: int | None = None) -> list[Node]:
        """Every node by handle (only the ``first`` ones when given: O(n log first))."""
        if first is not None:
            return heapq.nsmallest(first, self.nodes.values(), key=_handle)
        return sorted(self.nodes.values(), key=_handle)

    def expand(self, h: str, types: tuple[str, ...] | None, direction: str) -> list:
        """``(edge, other node)`` at ``h``, in edge key order."""
        out: list = []
        nodes = self.nodes
        if direction != "in":
            adj = self.out.get(h)
            if adj:
                if types is None:
                    for other, kd in adj.items():
                        n = nodes[other]
                        for e in kd.values():
                            out.append((e, n))
                else:
                    for other, kd in adj.items():
                        for t in types:
                            e = kd.get(t)
                            if e is not None:
                                out.append((e, nodes[other]))
        if direction != "out":
            adj = self.inn.get(h)
            if adj:
                both = direction == "both"
                for other, kd in adj.items():
                    if both and other == h:
                        continue  # a self-loop was already seen from the out side
                    n = nodes[other]
                    if types is None:
                        for e in kd.values():
                            out.append((e, n))
                    else:
                        for t in types:
                            e = kd.get(t)
                            if e is not None:
                                out.append((e, n))
        if len(out) > 1:
            out.sort(key=_edge_order)
        return out


class ProtocolAccess:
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
            return sorted(self.store.find_nodes(name=name, type=type_), key=_handle)
        except Exception as exc:
            raise self._fail(exc) from exc

    def by_type(self, type_: str) -> list[Node]:
        try:
            return sorted(self.store.find_nodes(type=type_), key=_handle)
        except Exception as exc:
            raise self._fail(exc) from exc

    def scan(self, first: int | None = None) -> list[Node]:
        try:
            if first is not None:
                return heapq.nsmallest(first, self.store.iter_nodes(), key=_handle)
            return sorted(self.store.iter_nodes(), key=_handle)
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
        out = [(e, nodes[o]) for e, o in zip(edges, others, strict=True) if o in nodes]
        if len(out) > 1:
            out.sort(key=_edge_order)
        return out


# -- the plan ---------------------------------------------------------------------------------


class MatchPlan:
    """How the matcher runs one fetch (rql.fetch.FetchSpec): fast paths chosen once."""

    def __init__(self, spec: FetchSpec) -> None:
        self.spec = spec
        t = spec.template
        self.nodes = t.nodes
        self.edges = t.edges
        self.static_checks = [[("type", np.type)] if np.type is not None else []
                              for np in t.nodes]
        self.dynamic = [bool(spec.pred_fns[i]) or (np.var is not None and np.var in spec.bound)
                        for i, np in enumerate(t.nodes)]
        self.any_dynamic = any(self.dynamic)
        self.edge_dynamic = any(spec.edge_fns)
        self.one_hop = self._one_hop_emit()
        a = spec.anchor
        np = t.nodes[a]
        # the commonest query of all: one hop from a node given by its handle alone
        self.by_handle_only = (self.one_hop is not None and spec.anchor_by == "handle"
                               and len(np.props) == 1 and np.type is None
                               and not (np.var is not None and np.var in spec.bound))

    def _one_hop_emit(self) -> Callable | None:
        """For ``(a) -[]- (b)`` (one single-hop edge, the most common query): how to turn
        (anchor node, edge, other node) into the output without the general search."""
        spec = self.spec
        t = spec.template
        if len(t.edges) != 1 or t.edges[0].var_length or spec.same_as[1 - spec.anchor] \
                is not None:
            return None
        a = spec.anchor
        if spec.record:
            fields, getters = spec.fresh, spec.getters

            def rec(start: Node, edge: Edge, other: Node) -> Record:
                by_kind = {("node", a): start, ("node", 1 - a): other, ("edge", 0): edge}
                vals = [by_kind.get(g) if g[0] != "path" else
                        Path((start, other) if a == 0 else (other, start), (edge,))
                        for g in getters]
                return Record(fields, vals)

            return rec
        kind, i = spec.getters[0]
        if kind == "node":
            return (lambda s, e, o: s) if i == a else (lambda s, e, o: o)
        if kind == "edge":
            return lambda s, e, o: e
        if a == 0:
            return lambda s, e, o: Path((s, o), (e,))
        return lambda s, e, o: Path((o, s), (e,))

    # -- running ---------------------------------------------------------------------------

    def run(self, ctx: Any, env: dict, cap: int) -> list:
        """Up to ``cap`` matches, as values (one variable), records or paths, in order."""
        if cap <= 0:
            return []
        out: list = []
        try:
            if self.by_handle_only:
                self._one_hop_from_handle(ctx, env, cap, out)
            else:
                self._run(ctx, env, cap, out)
        except Stop:  # the run's time budget is spent (rql/budget.py): keep what was found
            ctx.truncate(ctx.budget.truncation_reason)
        if len(out) > cap:
            del out[cap:]
        return out

    def _edge_checks(self, ctx: Any, env: dict) -> list[list[tuple[str, Any]]]:
        spec = self.spec
        return [[(fn[0], spec.edge_pred(j, k, ctx, env)) for k, fn in enumerate(fns)]
                for j, fns in enumerate(spec.edge_fns)]

    def _run(self, ctx: Any, env: dict, cap: int, out: list) -> None:
        spec = self.spec
        checks = self.static_checks
        if self.any_dynamic:
            checks = [self._checks(i, ctx, env) if dyn else static
                      for i, (dyn, static) in enumerate(zip(self.dynamic, self.static_checks,
                                                            strict=True))]
        echecks = self._edge_checks(ctx, env) if self.edge_dynamic else None
        emit = self.one_hop
        if emit is not None:
            a = spec.anchor
            c = checks[1 - a]
            ec = echecks[0] if echecks else None
            types = spec.types[0]
            d = spec.steps[0].direction
            expand = ctx.access.expand
            tick = ctx.fetch_tick
            for start in self._anchors(ctx, checks[a]):
                adj = expand(start.handle, types, d)
                tick(1 + len(adj))  # every examined edge counts (a hub is many)
                for edge, other in adj:
                    if c and not node_ok(other, c):
                        continue
                    if ec and not edge_ok(edge, ec):
                        continue
                    out.append(emit(start, edge, other))
                if len(out) >= cap:
                    return
            return
        # a one-node template without conditions, cut at cap: only the first cap nodes
        first = cap if not spec.steps and not checks[spec.anchor] else None
        for start in self._anchors(ctx, checks[spec.anchor], first):
            self._from(ctx, start, checks, echecks, out, cap)
            if len(out) >= cap:
                return

    def _one_hop_from_handle(self, ctx: Any, env: dict, cap: int, out: list) -> None:
        """``({handle: h}) -[...]- (v)``: one index hit, one adjacency read."""
        spec = self.spec
        a = spec.anchor
        h = spec.pred(a, 0, ctx, env)
        acc = ctx.access
        start = acc.node(h) if isinstance(h, str) else None
        if start is None:
            return
        b = 1 - a
        c = self._checks(b, ctx, env) if self.dynamic[b] else self.static_checks[b]
        ec = self._edge_checks(ctx, env)[0] if self.edge_dynamic else None
        emit = self.one_hop
        adj = acc.expand(h, spec.types[0], spec.steps[0].direction)
        ctx.fetch_tick(1 + len(adj))  # every examined edge counts (a hub is many)
        for edge, other in adj:
            if c and not node_ok(other, c):
                continue
            if ec and not edge_ok(edge, ec):
                continue
            out.append(emit(start, edge, other))

    def _checks(self, i: int, ctx: Any, env: dict) -> list[tuple[str, Any]]:
        """Node pattern i's conditions, with the predicate values computed in ``env``."""
        spec = self.spec
        np = self.nodes[i]
        c = list(self.static_checks[i])
        for k, p in enumerate(np.props):
            c.append((p.key, spec.pred(i, k, ctx, env)))
        if np.var is not None and np.var in spec.bound_fns:
            c.append(("handle", spec.bound_at(np.var, i, ctx, env)))
        return c

    def _anchors(self, ctx: Any, c: list[tuple[str, Any]], first: int | None = None
                 ) -> Iterable[Node]:
        """The anchor's candidates, by handle."""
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
            return (n,) if n is not None and node_ok(n, c) else ()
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
            cands = acc.scan(first)
        return _ticked(ctx.fetch_tick, cands, c)

    def _from(self, ctx: Any, start: Node, checks: list, echecks: list | None, out: list,
              cap: int) -> None:
        spec = self.spec
        steps = spec.steps
        if not steps:
            out.append(spec.value([start], []))
            return
        node_at: list[Any] = [None] * len(self.nodes)
        seg_at: list[Any] = [None] * len(self.edges)
        node_at[spec.anchor] = start
        used: set = set()
        acc = ctx.access
        same_as = spec.same_as
        trail = spec.trail
        value = spec.value

        def step(k: int) -> None:
            if k == len(steps):
                out.append(value(node_at, seg_at))
                if len(out) >= cap:
                    raise _Enough
                return
            j, a, b, d, fwd = steps[k]
            e = self.edges[j]
            c = checks[b]
            ec = echecks[j] if echecks else None
            same = same_as[b]
            if not e.var_length:
                adj = acc.expand(node_at[a].handle, spec.types[j], d)
                ctx.fetch_tick(1 + len(adj))  # every examined edge counts
                for edge, other in adj:
                    if c and not node_ok(other, c):
                        continue
                    if ec and not edge_ok(edge, ec):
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
            types = spec.types[j]
            p_edges: list[Edge] = []
            p_nodes: list[Node] = [node_at[a]]

            def walk(cur: Node, depth: int) -> None:
                if depth >= lo and (not c or node_ok(cur, c)) and (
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
                    if key in used or (ec and not edge_ok(edge, ec)):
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


def _ticked(tick: Callable[..., None], cands: Iterable[Node], c: list[tuple[str, Any]]
            ) -> Iterator[Node]:
    """The candidates that pass ``c``, each examined one reported to the budget (a scan
    that rejects a million nodes is a million units of work)."""
    for n in cands:
        tick()
        if not c or node_ok(n, c):
            yield n


# -- the two matcher backends (rql.fetch.FetchBackend) ----------------------------------------


class MatcherBackend:
    """Fetches walked by the matcher: ``memory`` (native) or ``protocol`` (any store)."""

    def __init__(self, name: str) -> None:
        self.name = name

    def access(self, store: Any) -> MemoryAccess | ProtocolAccess:
        return MemoryAccess(store) if self.name == "memory" else ProtocolAccess(store)

    def fetch(self, spec: FetchSpec) -> FetchRunner:
        return MatchPlan(spec).run

    def fuse(self, compiler: Any, e: A.Apply, local: frozenset[str],
             plain: Compiled) -> Compiled:
        return plain


MEMORY = MatcherBackend("memory")
PROTOCOL = MatcherBackend("protocol")
