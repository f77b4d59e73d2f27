"""The Cypher generator: RQL fetches as parameterized Cypher for Bolt stores (engine/bolt.py).

One consumer of the analyzed AST beside the interpreter. Each ``fetch`` becomes one query
whose text depends only on the program (and the maximum path length): every value a
template compares with (a literal, a ``$param``, a bound variable) travels as a Cypher
parameter and is never spliced into the text. Edge types enter the text only after the
registry check (``engine.bolt.rel_type``); a node type written in a template becomes a
label only when it is a plain identifier (``engine.bolt.type_match``), and is compared as a
property (a parameter) in any case. Two shapes are fused into one round trip:

- ``map f (fetch ...)`` where ``f`` is itself a fetch of its argument (a lambda, or a
  definition such as the paper's ``affordances n := fetch({name: n}) -> ...``): the outer
  match, then ``OPTIONAL MATCH`` of the inner one correlated to it, ``collect`` per outer
  match. No N+1 round trips.
- ``filter (λv → ...) (fetch ...)``: comparisons of node / edge fields with values, and
  ``and`` / ``or`` / ``not`` / ``in`` over them, go into ``WHERE``.

What cannot be expressed exactly raises :class:`~rql.errors.RQLUnsupportedError`; the
executor (rql/cypher_run.py) then runs that part with the interpreter's matcher instead,
so an answer is never silently different. Portability: only standard Cypher that runs on
Neo4j 5 and ArcadeDB (no APOC, no pattern comprehensions: ArcadeDB returns undirected
self-loops twice in those, see ArcadeData/arcadedb#5456; no ``COLLECT {}`` subqueries).

The fused shapes are recognized in rql/cypher_fuse.py; rql/cypher_run.py runs the queries
(the interpreter dispatches to it). Golden text and parameters: ``to_cypher(program,
params)``; ``explain`` prints them.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

from engine.bolt import flat_prop_key, flat_value, rel_type, type_match
from rql import ast as A
from rql.errors import RQLUnsupportedError
from rql.fetch import EDGE_FIELDS, NODE_FIELDS, STR_FIELDS, FetchSemantics

DIRECT = NODE_FIELDS
_INT64 = (-(2**63), 2**63 - 1)
_REL = "[type({0}), startNode({0}).handle, endNode({0}).handle, properties({0})]"
_SEG = ("[[x IN nodes({0}) | properties(x)], [x IN relationships({0}) | "
        + _REL.format("x") + "]]")


def unsupported(message: str, node: A.Node | None = None, hint: str | None = None
                ) -> RQLUnsupportedError:
    return RQLUnsupportedError(message, span=getattr(node, "span", None), hint=hint or
                               "the interpreter runs this part of the program instead")


class Names:
    """Fresh parameter names of one query: p0, p1, ..."""

    def __init__(self) -> None:
        self._n = itertools.count()

    def new(self) -> str:
        return f"p{next(self._n)}"


# -- values -> parameters ---------------------------------------------------------------------
def pred_param(key: str, value: Any) -> Any:
    """The parameter value for ``key: value`` such that Cypher's answer equals the matcher's
    (Python ``==``, so ``True == 1 == 1.0``); RQLUnsupportedError when no value can be exact.
    String fields compare with ``=``; ``belief`` and props with ``IN`` a list of the values
    Python would call equal."""
    if key in STR_FIELDS:
        return value if isinstance(value, str) else None  # only a string equals a string
    if isinstance(value, int) and not isinstance(value, bool) and not (
            _INT64[0] <= value <= _INT64[1]):
        value = float(value)  # Bolt integers are 64-bit; the float is the same number
    if key == "belief":
        if isinstance(value, bool):
            return [int(value)]
        return [value] if isinstance(value, int | float) else []
    if isinstance(value, str):
        return [value]
    if isinstance(value, bool):
        return [value, int(value)]
    if isinstance(value, int | float):
        if flat_value(value) is None:
            raise unsupported(f"the value {value!r} of '{key}' is not stored in a form Cypher "
                              "can compare")
        return [value, bool(value)] if value in (0, 1) else [value]
    raise unsupported(f"a null (or missing) '{key}' cannot be matched exactly in Cypher",
                      hint="null matches nodes without the key; the interpreter does that")


def edge_cond_text(var: str, key: str, param: str, var_length: bool,
                   node: A.Node | None = None) -> str:
    """Edge ``var``'s ``key`` compared with ``$param``: ``belief`` is the field, other keys
    props; on a variable-length edge, every edge of the segment."""
    if var_length:
        inner = edge_cond_text("x", key, param, False, node)
        return f"all(x IN relationships({var}) WHERE {inner})"
    if key in EDGE_FIELDS:
        return f"{var}.{key} IN ${param}"
    return cond_text(var, key, param, node)


def cond_text(var: str, key: str, param: str, node: A.Node | None = None) -> str:
    """``var``'s ``key`` compared with ``$param`` (see pred_param); ``node``, the predicate
    written in the program, is where an error about it points."""
    if key in STR_FIELDS:
        return f"{var}.{key} = ${param}"
    if key == "belief":
        return f"{var}.belief IN ${param}"
    flat = flat_prop_key(key)
    if flat is None:
        raise unsupported(f"the property '{key}' is not an identifier, so the Bolt store "
                          "keeps it only inside the props JSON", node)
    return f"{var}.`{flat}` IN ${param}"


# -- one template -----------------------------------------------------------------------------
@dataclass(frozen=True)
class Cond:
    """One condition on a node position. ``source``: ``("pred", k)`` the k-th predicate of the
    node pattern, ``("type",)`` its type, ``("bound", var)`` a node bound outside;
    ``("edge", k)`` the k-th predicate of edge pattern ``pos``."""

    pos: int
    key: str
    source: tuple
    param: str
    text: str


@dataclass(frozen=True)
class Out:
    """One returned column: a node position, a single edge, or a variable-length segment."""

    kind: str  # node | edge | seg
    index: int
    expr: str


@dataclass
class TemplateCypher:
    """The Cypher of one template: pattern, conditions, returned columns, output shape.

    ``correlated`` maps node positions to a variable of an enclosing query (the fused map's
    outer element) and ``(pos, k)`` predicate slots to such an expression."""

    fetch: A.Fetch
    fresh: tuple[str, ...]
    bound: tuple[str, ...]
    names: Names
    prefix: tuple[str, str, str] = ("n", "r", "s")
    same_node: dict[int, str] = field(default_factory=dict)
    same_pred: dict[tuple[int, int], str] = field(default_factory=dict)
    declared: frozenset[str] = frozenset()

    def __post_init__(self) -> None:
        t = self.fetch.template
        self.sem = FetchSemantics(self.fetch, self.fresh, self.bound)
        pn, pr, ps = self.prefix
        first: dict[str, int] = {}
        self.node_var: list[str] = []
        for i, np in enumerate(t.nodes):
            if i in self.same_node:
                self.node_var.append(self.same_node[i])
            elif np.var is not None and np.var in first:
                self.node_var.append(self.node_var[first[np.var]])
            else:
                if np.var is not None:
                    first[np.var] = i
                self.node_var.append(f"{pn}{i}")
        self.edge_var = [f"{ps if e.var_length else pr}{j}" for j, e in enumerate(t.edges)]
        for e in t.edges:
            for ty in e.types:
                rel_type(ty)  # registry check before any text is made
        self.conds: list[Cond] = []
        self.extra: list[str] = []  # correlated conditions (no parameter)
        for i, np in enumerate(t.nodes):
            v = self.node_var[i]
            # a node that is the enclosing query's element still has its own type and
            # predicates (``map (λx → fetch (x {handle: 'cup'}) ...)``): only its binding is
            # the correlation, and needs no condition
            if np.type is not None:
                p = self.names.new()
                self.conds.append(Cond(i, "type", ("type",), p, cond_text(v, "type", p)))
            for k, pred in enumerate(np.props):
                outer = self.same_pred.get((i, k))
                if outer is not None:
                    if pred.key not in DIRECT:
                        raise unsupported(f"a fused map compares '{pred.key}' of two nodes; "
                                          "only handle, name, type, id and belief", pred)
                    self.extra.append(f"{v}.{pred.key} = {outer}.{pred.key}")
                    continue
                p = self.names.new()
                self.conds.append(Cond(i, pred.key, ("pred", k), p,
                                       cond_text(v, pred.key, p, pred)))
            if i not in self.same_node and np.var is not None and np.var in self.bound \
                    and first.get(np.var, i) == i:
                p = self.names.new()
                self.conds.append(Cond(i, "handle", ("bound", np.var), p,
                                       cond_text(v, "handle", p)))
        for j, e in enumerate(t.edges):
            for k, pred in enumerate(e.props):
                p = self.names.new()
                self.conds.append(Cond(j, pred.key, ("edge", k), p,
                                       edge_cond_text(self.edge_var[j], pred.key, p,
                                                      e.var_length, pred)))
        self._outputs()
        self.anchor = self.sem.anchor

    def order_keys(self) -> list[str]:
        """The answer order of rql/fetch.py as Cypher expressions: the anchor's handle,
        then each step's edge key (a list of keys for a variable-length step, in walk
        order; Cypher orders lists element by element, a prefix first)."""
        t = self.fetch.template
        keys = [f"{self.node_var[self.anchor]}.handle"]
        for s in self.sem.steps:
            v = self.edge_var[s.edge]
            if t.edges[s.edge].var_length:
                seg = f"[x IN relationships({v}) | [type(x), startNode(x).handle, " \
                      "endNode(x).handle]]"
                keys.append(seg if s.forward else f"reverse({seg})")
            else:
                keys.append(f"[type({v}), startNode({v}).handle, endNode({v}).handle]")
        return keys

    # -- text ---------------------------------------------------------------------------
    def pattern(self, max_len: int) -> str:
        """The MATCH pattern; each variable-length edge is a named path of its own (its
        nodes and edges come back in template order)."""
        t = self.fetch.template
        declared = set(self.declared)

        def node(i: int) -> str:
            v = self.node_var[i]
            if v in declared:
                return f"({v})"
            declared.add(v)
            return type_match(v, t.nodes[i].type)

        pieces: list[str] = []
        chain = node(0)
        bare = True  # chain is one node so far
        for j, e in enumerate(t.edges):
            types = "|".join(rel_type(ty) for ty in e.types)
            types = f":{types}" if types else ""
            if e.var_length:
                hi = e.max_hops if e.max_hops is not None else max_len
                body = f"[{types}*{int(e.min_hops)}..{int(hi)}]"
            else:
                body = f"[{self.edge_var[j]}{types}]"
            arrow = {"out": f"-{body}->", "in": f"<-{body}-", "both": f"-{body}-"}[e.direction]
            if e.var_length:
                start = chain if bare else f"({self.node_var[j]})"
                if not bare:
                    pieces.append(chain)
                pieces.append(f"{self.edge_var[j]} = {start}{arrow}{node(j + 1)}")
                chain, bare = f"({self.node_var[j + 1]})", True
            else:
                chain += arrow + node(j + 1)
                bare = False
        if not pieces or not bare:
            pieces.append(chain)
        return ", ".join(pieces)

    def where(self, more: Iterable[str] = ()) -> list[str]:
        return [c.text for c in self.conds] + self.extra + list(more)

    def variables(self) -> list[str]:
        """Every Cypher variable this template introduces (grouping keys of a fused map)."""
        out = [v for v in dict.fromkeys(self.node_var) if v not in self.declared]
        return out + self.edge_var

    def _outputs(self) -> None:
        t = self.fetch.template
        getters = self.sem.getters
        self.getters = getters
        self.record = self.sem.record
        need_nodes: set[int] = set()
        need_segs: set[int] = set()
        for kind, i in getters:
            if kind == "node":
                need_nodes.add(i)
            elif kind == "edge":
                need_segs.add(i)
            else:
                need_nodes.update(range(len(t.nodes)))
                need_segs.update(range(len(t.edges)))
        outs: list[Out] = []
        seen: set[str] = set()
        for i in sorted(need_nodes):
            v = self.node_var[i]
            if v not in seen:
                seen.add(v)
                outs.append(Out("node", i, f"properties({v})"))
        for j in sorted(need_segs):
            v = self.edge_var[j]
            kind = "seg" if t.edges[j].var_length else "edge"
            outs.append(Out(kind, j, (_SEG if kind == "seg" else _REL).format(v)))
        self.outputs = outs

    def node_output(self) -> str | None:
        """The Cypher variable of the single node this fetch yields, if it yields nodes."""
        if len(self.getters) == 1 and self.getters[0][0] == "node" and not self.record:
            return self.node_var[self.getters[0][1]]
        return None


def _order_cols(keys: list[str], prefix: str) -> tuple[str, str]:
    """``k AS o0, ...`` and ``o0, ...``: the order keys as returned columns and their names."""
    names = [f"{prefix}{k}" for k in range(len(keys))]
    return (", ".join(f"{k} AS {n}" for k, n in zip(keys, names, strict=True)),
            ", ".join(names))


def fetch_query(tc: TemplateCypher, max_len: int, keep: str | None = None) -> str:
    """``MATCH ... WHERE ... RETURN <columns>, <order keys> ORDER BY <order keys> LIMIT
    $cap``: the answer order of rql/fetch.py.

    ``keep`` (a fused filter's predicate) is evaluated on the first ``$cap`` matches, as the
    interpreter filters what the fetch returned: each row says whether it is kept, and the
    columns of a dropped row are null (nothing of it travels)."""
    lines = [f"MATCH {tc.pattern(max_len)}"]
    where = tc.where()
    if where:
        lines.append("WHERE " + " AND ".join(where))
    ocols, onames = _order_cols(tc.order_keys(), "o")
    if keep is None:
        cols = ", ".join(f"{o.expr} AS c{k}" for k, o in enumerate(tc.outputs))
        lines.append(f"RETURN {cols}, {ocols}")
    else:
        lines.append(f"WITH {', '.join(tc.variables())}, coalesce({keep}, false) AS keep")
        cols = ", ".join(f"CASE WHEN keep THEN {o.expr} END AS c{k}"
                         for k, o in enumerate(tc.outputs))
        lines.append(f"RETURN {cols}, keep, {ocols}")
    lines.append(f"ORDER BY {onames} LIMIT $cap")
    return "\n".join(lines)


def map_query(outer: TemplateCypher, inner: TemplateCypher, max_len: int) -> str:
    """The fused ``map f (fetch ...)``: one row per outer match with its inner answers."""
    keys = ", ".join(outer.variables())
    okeys = outer.order_keys()
    lines = [f"MATCH {outer.pattern(max_len)}"]
    where = outer.where()
    if where:
        lines.append("WHERE " + " AND ".join(where))
    lines.append(f"WITH {keys} ORDER BY {', '.join(okeys)} LIMIT $cap")
    lines.append(f"OPTIONAL MATCH {inner.pattern(max_len)}")
    where = inner.where()
    if where:
        lines.append("WHERE " + " AND ".join(where))
    new = inner.variables()
    if not new:
        raise unsupported("the mapped fetch introduces no variable of its own")
    cols = ", ".join(o.expr for o in inner.outputs)
    # OPTIONAL MATCH gives nulls when the inner template does not match: collect none then.
    # The rows are sorted before collect (which keeps row order): each inner list comes in
    # the inner fetch's own order.
    icols, inames = _order_cols(inner.order_keys(), "i")
    lines.append(f"WITH {keys}, CASE WHEN {new[0]} IS NULL THEN null ELSE [{cols}] END AS row, "
                 f"{icols}")
    lines.append(f"ORDER BY {', '.join(okeys)}, {inames}")
    lines.append(f"WITH {keys}, collect(row) AS sub")
    outs = ", ".join(f"{o.expr} AS c{k}" for k, o in enumerate(outer.outputs))
    ocols, onames = _order_cols(okeys, "o")
    lines.append(f"RETURN {outs}, sub[..$inner_cap] AS sub, {ocols}")
    lines.append(f"ORDER BY {onames}")
    return "\n".join(lines)


# -- golden text: to_cypher / explain ---------------------------------------------------------
@dataclass(frozen=True)
class CypherQuery:
    """One query the program runs on a Bolt store: ``kind`` fetch | map | filter."""

    kind: str
    text: str
    params: dict[str, Any]
    line: int = 0
    column: int = 0

    def __str__(self) -> str:
        where = f" (line {self.line}, column {self.column})" if self.line else ""
        return f"-- {self.kind}{where}\n{self.text}\n-- params: {self.params!r}"


RUNTIME = "<run time>"
INTERPRETER = "<not expressible: the interpreter runs this fetch>"


def _static(expr: A.Expr, params: dict[str, Any] | None) -> Any:
    if isinstance(expr, A.Literal):
        return expr.value
    if isinstance(expr, A.Param) and params is not None and expr.name in params:
        return params[expr.name]
    raise LookupError  # a list is refused by the analyzer before this runs


def static_params(tc: TemplateCypher, params: dict[str, Any] | None) -> dict[str, Any]:
    """The parameters of a template's conditions as far as they are known before running."""
    out: dict[str, Any] = {}
    nodes = tc.fetch.template.nodes
    for c in tc.conds:
        try:
            if c.source[0] == "type":
                value = nodes[c.pos].type
            elif c.source[0] == "pred":
                value = _static(nodes[c.pos].props[c.source[1]].value, params)
            elif c.source[0] == "edge":
                value = _static(tc.fetch.template.edges[c.pos].props[c.source[1]].value, params)
            else:
                raise LookupError
            out[c.param] = pred_param(c.key, value)
        except LookupError:
            out[c.param] = RUNTIME
        except RQLUnsupportedError:
            out[c.param] = INTERPRETER
    return out


def _sites(an: Any):
    """(expr, local scope) of every Apply and Fetch, in program order."""
    def walk(e: A.Node, local: frozenset[str]):
        if isinstance(e, A.Apply | A.Fetch):
            yield e, local
        if isinstance(e, A.Lambda):
            local = local | frozenset(e.params)
        for c in A.children(e):
            yield from walk(c, local)

    for st in an.program.statements:
        local = frozenset(st.params) if isinstance(st, A.Define) else frozenset()
        yield from walk(st, local)


def to_cypher(program: Any, params: dict[str, Any] | None = None, *,
              max_path_length: int | None = None) -> list[CypherQuery]:
    """The Cypher a program runs on a Bolt store: each fetch's own query, and the fused
    query of each ``map`` / ``filter`` that fuses. Values known before running (literals,
    given ``$params``) are filled in; the rest show as ``<run time>``.

    >>> to_cypher("fetch ({name: 'Human'}) -> ['CanUse'] -> (v)")[0].text
    'MATCH (n0:Node)-[r0:`CanUse`]->(n1:Node)\\nWHERE n0.name = $p0\\nRETURN properties(n1) AS c0, n0.handle AS o0, [type(r0), startNode(r0).handle, endNode(r0).handle] AS o1\\nORDER BY o0, o1 LIMIT $cap'
    """
    import rql
    from rql.cypher_fuse import builtin_call, plan_filter, plan_map, slot_value

    an = program if hasattr(program, "fresh_vars") else rql.analyze(
        program, max_path_length=max_path_length)
    max_len = max_path_length or an.max_path_length
    out: list[CypherQuery] = []
    for e, local in _sites(an):
        sp = e.span
        try:
            if isinstance(e, A.Fetch):
                tc = TemplateCypher(e, an.fresh_vars.get(id(e), ()), an.bound_vars.get(id(e), ()),
                                    Names())
                ps = {**static_params(tc, params), "cap": RUNTIME}
                out.append(CypherQuery("fetch", fetch_query(tc, max_len), ps, sp.line, sp.column))
            elif builtin_call(e, "map", local, an.definitions):
                mp = plan_map(an, e, local)
                ps = {**static_params(mp.outer, params), **static_params(mp.inner, params),
                      "cap": RUNTIME, "inner_cap": RUNTIME}
                out.append(CypherQuery("map", mp.text(max_len), ps, sp.line, sp.column))
            elif builtin_call(e, "filter", local, an.definitions):
                fp = plan_filter(an, e, local)
                ps = static_params(fp.tc, params)
                for s in fp.slots:
                    try:
                        ps[s.param] = slot_value(s, _static(s.expr, params))
                    except (LookupError, RQLUnsupportedError):
                        ps[s.param] = RUNTIME
                ps["cap"] = RUNTIME
                out.append(CypherQuery("filter", fp.text(max_len), ps, sp.line, sp.column))
        except RQLUnsupportedError as err:
            if isinstance(e, A.Fetch):
                if an.source:
                    err.attach_source(an.source)
                raise
    return out


def explain(an: Any, params: dict[str, Any] | None = None) -> str:
    """The queries of ``to_cypher``, as text (``robobrain query --explain`` prints it)."""
    try:
        return "\n\n".join(str(q) for q in to_cypher(an, params))
    except RQLUnsupportedError as err:
        return f"(not expressible in Cypher: {err.message}; the interpreter runs it)"
