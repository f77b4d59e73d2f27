"""RQL on a Bolt store through the Cypher generator: what the interpreter dispatches to.

The interpreter compiles a program once for every store. Where the store it runs on offers
``run_cypher`` (engine.bolt.BoltStore), each fetch runs as the one query of rql/cypher.py
instead of the matcher's index walk over the protocol, and ``map`` / ``filter`` over a
fetch run as one fused query. Anything the generator refuses (RQLUnsupportedError) runs
with the interpreter as before, so the answers are the same either way.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from engine.bolt import edge_from_props, node_from_props
from engine.model import Edge, Node
from rql import ast as A
from rql.cypher import Names, TemplateCypher, fetch_query, pred_param
from rql.cypher_fuse import MapPlan, builtin_call, plan_filter, plan_map, slot_value
from rql.errors import RQLError, RQLStoreError, RQLTypeError, RQLUnsupportedError
from rql.matcher import FetchPlan, _pred_value
from rql.values import Path, Record, describe

Compiled = Callable[[Any, dict], Any]


def runner(store: Any) -> Callable[..., list[dict]] | None:
    """The store's ``run_cypher``, when it has one."""
    fn = getattr(store, "run_cypher", None)
    return fn if callable(fn) else None


def query(ctx: Any, text: str, params: dict[str, Any]) -> list[dict]:
    """One round trip, with what is left of the run's time budget as the server-side
    transaction timeout (Neo4j enforces it); the rows count as work and memory of the run
    (rql/budget.py), so a run over its bounds stops right after the round trip."""
    run = runner(ctx.store)
    assert run is not None
    budget = ctx.budget
    try:
        rows = run(text, params, timeout_s=budget.remaining_s())
    except RQLError:
        raise
    except Exception as exc:
        if "timed" in str(exc).lower() or "timeout" in type(exc).__name__.lower():
            raise budget.time_error() from exc
        raise RQLStoreError(f"the graph store failed: {type(exc).__name__}: {exc}",
                            hint="the program may be fine; retry, or check the store") from exc
    budget.tick(len(rows))
    budget.charge(56 + 8 * len(rows))
    return rows


# -- binding and decoding ---------------------------------------------------------------------
def bind(tc: TemplateCypher, plan: FetchPlan, ctx: Any, env: dict) -> dict[str, Any]:
    """The parameters of ``tc``'s conditions from the values the program computes."""
    params: dict[str, Any] = {}
    nodes = tc.fetch.template.nodes
    for c in tc.conds:
        kind = c.source[0]
        if kind == "type":
            value: Any = nodes[c.pos].type
        elif kind == "pred":
            key, fn, span = plan.pred_fns[c.pos][c.source[1]]
            value = _pred_value(key, fn(ctx, env), span)
        else:
            var = c.source[1]
            n = plan.bound_fns[var](ctx, env)
            if not isinstance(n, Node):
                np = nodes[c.pos]
                raise RQLTypeError(
                    f"'({var})' anchors the template at a node, but '{var}' is {describe(n)}",
                    span=np.var_span or np.span, hint=f"to match by value write ({{handle: {var}}})")
            value = n.handle
        params[c.param] = pred_param(c.key, value)
    return params


def _edge(v: list) -> Edge:
    return edge_from_props(v[1], v[0], v[2], v[3])


def decode(tc: TemplateCypher, vals: list) -> Any:
    """One returned row as the matcher would have produced it (value, record or path)."""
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
    node_at = [by_var.get(v) for v in tc.node_var]
    values = []
    for kind, i in tc.getters:
        if kind == "node":
            values.append(node_at[i])
        elif kind == "edge":
            seg = seg_at[i]
            values.append(seg if isinstance(seg, Edge) else Path(seg[1], seg[0]))
        else:
            values.append(_path(node_at, seg_at))
    return Record(tc.fresh, values) if tc.record else values[0]


def _path(node_at: list, seg_at: list) -> Path:
    nodes = [node_at[0]]
    edges: list[Edge] = []
    for j, seg in enumerate(seg_at):
        if isinstance(seg, Edge):
            edges.append(seg)
        else:
            edges.extend(seg[0])
            nodes.extend(seg[1][1:-1])
        nodes.append(node_at[j + 1])
    return Path(nodes, edges)


# -- a fetch ------------------------------------------------------------------------------------
class CypherPlan:
    """A FetchPlan that runs as one Cypher query on stores with ``run_cypher``."""

    def __init__(self, plan: FetchPlan, analysis: Any) -> None:
        self.plan = plan
        self.analysis = analysis
        self._tc: TemplateCypher | None = None
        self._refused: RQLUnsupportedError | None = None
        self._texts: dict[int, str] = {}

    def __getattr__(self, name: str) -> Any:
        return getattr(self.plan, name)

    def describe(self) -> str:
        return self.plan.describe()

    def template(self) -> TemplateCypher:
        if self._refused is not None:
            raise self._refused
        if self._tc is None:
            try:
                self._tc = TemplateCypher(self.plan.fetch, self.plan.fresh,
                                          tuple(self.plan.bound_fns), Names())
            except RQLUnsupportedError as err:
                self._refused = err
                raise
        return self._tc

    def text(self, max_len: int) -> str:
        if max_len not in self._texts:
            self._texts[max_len] = fetch_query(self.template(), max_len)
        return self._texts[max_len]

    def run(self, ctx: Any, env: dict, cap: int) -> list:
        if runner(ctx.store) is None:
            return self.plan.run(ctx, env, cap)
        try:
            tc = self.template()
            params = bind(tc, self.plan, ctx, env)
        except RQLUnsupportedError:
            return self.plan.run(ctx, env, cap)
        if cap <= 0:
            return []
        params["cap"] = cap
        rows = query(ctx, self.text(ctx.limits.max_path_length), params)
        keys = [f"c{k}" for k in range(len(tc.outputs))]
        out = [decode(tc, [row[k] for k in keys]) for row in rows]
        ctx.charge_list(out)
        return out


# -- fused map / filter -------------------------------------------------------------------------
def _fetch_plan(compiler: Any, fetch: A.Fetch) -> FetchPlan | None:
    plan = compiler.prog._plan_of.get(id(fetch))
    return getattr(plan, "plan", plan)


def _env_of(compiler: Any, args: tuple | None, local: frozenset[str], skip: frozenset[str] = frozenset()
            ) -> Callable[[Any, dict], dict]:
    """How to build the scope a fetch's predicates are evaluated in, from the caller's."""
    if args is None:
        return lambda ctx, env: env
    fns = [(p, compiler.expr(a, local)) for p, a in args if p not in skip]
    return lambda ctx, env: {p: fn(ctx, env) for p, fn in fns}


def _capped(ctx: Any, rows: list) -> list:
    mx = ctx.limits.max_limit
    if len(rows) > mx:
        del rows[mx:]
        ctx.truncate(f"a fetch stopped at {mx} matches (rql_max_limit)")
    return rows


def fused_apply(compiler: Any, e: A.Apply, local: frozenset[str], plain: Compiled) -> Compiled:
    """``plain`` (the interpreter's own closure for ``e``), or, for a ``map`` / ``filter``
    over a fetch that fuses, a closure that runs one query on Cypher stores."""
    an = compiler.an
    try:
        if builtin_call(e, "map", local, an.definitions):
            return _fused_map(compiler, plan_map(an, e, local), local, plain)
        if builtin_call(e, "filter", local, an.definitions):
            return _fused_filter(compiler, e, local, plain)
    except RQLUnsupportedError:
        pass
    return plain


def _fused_map(compiler: Any, mp: MapPlan, local: frozenset[str], plain: Compiled) -> Compiled:
    outer_plan = _fetch_plan(compiler, mp.source.fetch)
    inner_plan = _fetch_plan(compiler, mp.mapped.source.fetch)
    if outer_plan is None or inner_plan is None:
        return plain
    outer_env = _env_of(compiler, mp.source.args, local)
    m = mp.mapped
    inner_args = m.source.args
    # a definition applied in a lambda body: its arguments live in the lambda's scope, and
    # those that are (or depend on) the element are the correlation, not values
    inner_env = _env_of(compiler, inner_args, local | {m.param}, m.same | m.bad)
    texts: dict[int, str] = {}

    def fused(ctx: Any, env: dict) -> Any:
        if runner(ctx.store) is None:
            return plain(ctx, env)
        try:
            params = bind(mp.outer, outer_plan, ctx, outer_env(ctx, env))
            params.update(bind(mp.inner, inner_plan, ctx, inner_env(ctx, env)))
        except RQLUnsupportedError:
            return plain(ctx, env)
        mx = ctx.limits.max_limit
        params["cap"] = params["inner_cap"] = mx + 1
        n = ctx.limits.max_path_length
        if n not in texts:
            texts[n] = mp.text(n)
        rows = _capped(ctx, query(ctx, texts[n], params))
        out = []
        for row in rows:
            sub = row["sub"]
            ctx.tick(1 + len(sub))
            inner = _capped(ctx, [decode(mp.inner, v) for v in sub])
            ctx.charge_list(inner)
            out.append(inner)
        return out

    return fused


def _fused_filter(compiler: Any, e: A.Apply, local: frozenset[str], plain: Compiled) -> Compiled:
    fp = plan_filter(compiler.an, e, local)
    plan = _fetch_plan(compiler, fp.source.fetch)
    if plan is None:
        return plain
    src_env = _env_of(compiler, fp.source.args, local)
    slots = [(s, compiler.expr(s.expr, local)) for s in fp.slots]
    keys = [f"c{k}" for k in range(len(fp.tc.outputs))]
    texts: dict[int, str] = {}

    def fused(ctx: Any, env: dict) -> Any:
        if runner(ctx.store) is None:
            return plain(ctx, env)
        try:
            params = bind(fp.tc, plan, ctx, src_env(ctx, env))
            for s, fn in slots:
                params[s.param] = slot_value(s, fn(ctx, env))
        except RQLUnsupportedError:
            return plain(ctx, env)
        params["cap"] = ctx.limits.max_limit + 1
        n = ctx.limits.max_path_length
        if n not in texts:
            texts[n] = fp.text(n)
        rows = _capped(ctx, query(ctx, texts[n], params))
        out = [decode(fp.tc, [row[k] for k in keys]) for row in rows]
        ctx.charge_list(out)
        return out

    return fused
