"""The Cypher fetch backend: RQL on a Bolt store through the Cypher generator.

Chosen once per run for stores that offer ``run_cypher`` (engine.bolt.BoltStore; see
``rql.interpreter.backend_for``), and compiled once per program: each fetch runs as the one
query of rql/cypher.py, and ``map`` / ``filter`` over a fetch as one fused query. A fetch
the generator refuses when the program is compiled (RQLUnsupportedError) runs with the
protocol matcher instead; one refused at run time (a value Cypher cannot compare exactly)
falls back for that call. The rows decode through rql/fetch.py, so the answers, order
included, are the matcher's.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout
from typing import Any

from engine.bolt import edge_from_props, node_from_props
from engine.model import Edge, Node
from rql import ast as A
from rql.cypher import Names, TemplateCypher, fetch_query, pred_param
from rql.cypher_fuse import MapPlan, builtin_call, plan_filter, plan_map, slot_value
from rql.errors import RQLError, RQLLimitError, RQLStoreError, RQLUnsupportedError
from rql.fetch import Compiled, FetchRunner, FetchSpec, capped
from rql.matcher import PROTOCOL, ProtocolAccess


def runner(store: Any) -> Callable[..., list[dict]] | None:
    """The store's ``run_cypher``, when it has one."""
    fn = getattr(store, "run_cypher", None)
    return fn if callable(fn) else None


# how the servers say a query went over their memory bound (ArcadeDB, Neo4j 5)
_STORE_MEMORY = ("Query heap budget exceeded", "MemoryPoolOutOfMemoryError",
                 "MemoryLimitExceeded")


# Bolt round trips run here, so that a run can stop waiting at its deadline even on a server
# that ignores the transaction timeout (ArcadeDB): the abandoned query finishes in the
# background, at most _BOLT_THREADS of them at once (more wait their turn, within budget).
_BOLT_THREADS = 8
_bolt_pool = ThreadPoolExecutor(max_workers=_BOLT_THREADS, thread_name_prefix="rql-bolt")


def query(ctx: Any, text: str, params: dict[str, Any]) -> list[dict]:
    """One round trip, with what is left of the run's time budget as the server-side
    transaction timeout (Neo4j enforces it) and as how long the run waits for the rows
    (which bounds it on servers that ignore the timeout); the rows count as work and memory
    of the run (rql/budget.py)."""
    run = runner(ctx.store)
    assert run is not None
    budget = ctx.budget
    left = budget.remaining_s()
    future = _bolt_pool.submit(run, text, params, timeout_s=left)
    try:
        rows = future.result(timeout=left)
    except RQLError:
        raise
    except FutureTimeout as exc:
        future.cancel()  # not sent yet: never sent
        raise budget.time_error() from exc
    except Exception as exc:
        if "timed" in str(exc).lower() or "timeout" in type(exc).__name__.lower():
            raise budget.time_error() from exc
        if any(m in str(exc) for m in _STORE_MEMORY):  # the server's own memory bound
            raise RQLLimitError(
                "the query needs more memory than the graph store allows one query "
                f"({type(exc).__name__}: {str(exc)[:200]})",
                hint="take fewer results, or narrow the templates") from exc
        raise RQLStoreError(f"the graph store failed: {type(exc).__name__}: {exc}",
                            hint="the program may be fine; retry, or check the store") from exc
    budget.tick(len(rows))
    budget.charge(56 + 8 * len(rows))
    return rows


# -- binding and decoding ---------------------------------------------------------------------
def bind(tc: TemplateCypher, spec: FetchSpec, ctx: Any, env: dict) -> dict[str, Any]:
    """The parameters of ``tc``'s conditions from the values the program computes."""
    params: dict[str, Any] = {}
    nodes = tc.fetch.template.nodes
    for c in tc.conds:
        kind = c.source[0]
        if kind == "type":
            value: Any = nodes[c.pos].type
        elif kind == "pred":
            value = spec.pred(c.pos, c.source[1], ctx, env)
        elif kind == "edge":
            value = spec.edge_pred(c.pos, c.source[1], ctx, env)
        else:
            value = spec.bound_at(c.source[1], c.pos, ctx, env)
        params[c.param] = pred_param(c.key, value)
    return params


def _edge(v: list) -> Edge:
    return edge_from_props(v[1], v[0], v[2], v[3])


def decode(tc: TemplateCypher, vals: list) -> Any:
    """One returned row as the fetch's value (rql.fetch.FetchSemantics.value)."""
    t = tc.fetch.template
    by_var: dict[str, Node] = {}
    seg_at: list[Any] = [None] * len(t.edges)
    for out, v in zip(tc.outputs, vals, strict=True):
        if out.kind == "node":
            by_var[tc.node_var[out.index]] = node_from_props(v)
        elif out.kind == "edge":
            seg_at[out.index] = _edge(v)
        else:
            seg_at[out.index] = ([_edge(x) for x in v[1]], [node_from_props(x) for x in v[0]])
    return tc.sem.value([by_var.get(v) for v in tc.node_var], seg_at)


# -- a fetch ------------------------------------------------------------------------------------
class CypherFetch:
    """One fetch as one Cypher query (its text made once per maximum path length)."""

    def __init__(self, spec: FetchSpec, tc: TemplateCypher, fallback: FetchRunner) -> None:
        self.spec = spec
        self.tc = tc
        self.fallback = fallback
        self.keys = [f"c{k}" for k in range(len(tc.outputs))]
        self._texts: dict[int, str] = {}

    def text(self, max_len: int) -> str:
        if max_len not in self._texts:
            self._texts[max_len] = fetch_query(self.tc, max_len)
        return self._texts[max_len]

    def run(self, ctx: Any, env: dict, cap: int) -> list:
        try:
            params = bind(self.tc, self.spec, ctx, env)
        except RQLUnsupportedError:
            return self.fallback(ctx, env, cap)
        if cap <= 0:
            return []
        params["cap"] = cap
        rows = query(ctx, self.text(ctx.limits.max_path_length), params)
        keys, tc = self.keys, self.tc
        out = [decode(tc, [row[k] for k in keys]) for row in rows]
        ctx.charge_list(out)
        return out


class CypherBackend:
    """The fetch backend of stores that speak Cypher (rql.fetch.FetchBackend)."""

    name = "cypher"

    def access(self, store: Any) -> ProtocolAccess:
        return ProtocolAccess(store)

    def fetch(self, spec: FetchSpec) -> FetchRunner:
        fallback = PROTOCOL.fetch(spec)
        try:
            tc = TemplateCypher(spec.fetch, spec.fresh, spec.bound, Names())
        except RQLUnsupportedError:
            return fallback
        return CypherFetch(spec, tc, fallback).run

    def fuse(self, compiler: Any, e: A.Apply, local: frozenset[str],
             plain: Compiled) -> Compiled:
        """``plain`` (the interpreter's own closure for ``e``), or, for a ``map`` /
        ``filter`` over a fetch that fuses, a closure that runs one query."""
        an = compiler.an
        try:
            if builtin_call(e, "map", local, an.definitions):
                return _fused_map(compiler, plan_map(an, e, local), local, plain)
            if builtin_call(e, "filter", local, an.definitions):
                return _fused_filter(compiler, e, local, plain)
        except RQLUnsupportedError:
            pass
        return plain


CYPHER = CypherBackend()


# -- fused map / filter -------------------------------------------------------------------------
def _fetch_spec(compiler: Any, fetch: A.Fetch) -> FetchSpec | None:
    return compiler.prog._spec_of.get(id(fetch))


def _env_of(compiler: Any, args: tuple | None, local: frozenset[str], skip: frozenset[str] = frozenset()
            ) -> Callable[[Any, dict], dict]:
    """How to build the scope a fetch's predicates are evaluated in, from the caller's."""
    if args is None:
        return lambda ctx, env: env
    fns = [(p, compiler.expr(a, local)) for p, a in args if p not in skip]
    return lambda ctx, env: {p: fn(ctx, env) for p, fn in fns}


def _fused_map(compiler: Any, mp: MapPlan, local: frozenset[str], plain: Compiled) -> Compiled:
    outer_spec = _fetch_spec(compiler, mp.source.fetch)
    inner_spec = _fetch_spec(compiler, mp.mapped.source.fetch)
    if outer_spec is None or inner_spec is None:
        return plain
    outer_env = _env_of(compiler, mp.source.args, local)
    m = mp.mapped
    inner_args = m.source.args
    # a definition applied in a lambda body: its arguments live in the lambda's scope, and
    # those that are (or depend on) the element are the correlation, not values
    inner_env = _env_of(compiler, inner_args, local | {m.param}, m.same | m.bad)
    texts: dict[int, str] = {}

    def fused(ctx: Any, env: dict) -> Any:
        try:
            params = bind(mp.outer, outer_spec, ctx, outer_env(ctx, env))
            params.update(bind(mp.inner, inner_spec, ctx, inner_env(ctx, env)))
        except RQLUnsupportedError:
            return plain(ctx, env)
        mx = ctx.limits.max_limit
        params["cap"] = params["inner_cap"] = mx + 1
        n = ctx.limits.max_path_length
        if n not in texts:
            texts[n] = mp.text(n)
        rows = capped(ctx, query(ctx, texts[n], params))
        out = []
        for row in rows:
            sub = row["sub"]
            ctx.tick(1 + len(sub))
            inner = capped(ctx, [decode(mp.inner, v) for v in sub])
            ctx.charge_list(inner)
            out.append(inner)
        return out

    return fused


def _fused_filter(compiler: Any, e: A.Apply, local: frozenset[str], plain: Compiled) -> Compiled:
    fp = plan_filter(compiler.an, e, local)
    spec = _fetch_spec(compiler, fp.source.fetch)
    if spec is None:
        return plain
    src_env = _env_of(compiler, fp.source.args, local)
    slots = [(s, compiler.expr(s.expr, local)) for s in fp.slots]
    keys = [f"c{k}" for k in range(len(fp.tc.outputs))]
    texts: dict[int, str] = {}

    def fused(ctx: Any, env: dict) -> Any:
        try:
            params = bind(fp.tc, spec, ctx, src_env(ctx, env))
            for s, fn in slots:
                params[s.param] = slot_value(s, fn(ctx, env))
        except RQLUnsupportedError:
            return plain(ctx, env)
        params["cap"] = ctx.limits.max_limit + 1
        n = ctx.limits.max_path_length
        if n not in texts:
            texts[n] = fp.text(n)
        # the cap counts matches before the filter, as the interpreter's fetch does
        rows = capped(ctx, query(ctx, texts[n], params))
        out = [decode(fp.tc, [row[k] for k in keys]) for row in rows if row["keep"]]
        ctx.charge_list(out)
        return out

    return fused
