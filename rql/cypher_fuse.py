"""The fused shapes of the Cypher generator: ``map f (fetch ...)`` and ``filter`` over a fetch.

``plan_map`` recognizes a map whose list is a fetch (written in place, a value definition,
or a definition applied to arguments, like the paper's ``attributes 'egg'``) and whose
function is a fetch of its argument (a lambda, or a one-parameter definition such as
``affordances n``); the inner fetch is correlated to the outer element and both run as one
query. ``plan_filter`` turns ``λv → ...`` into WHERE when it compares node or edge fields
that are never null (handle, name, type, id, belief; an edge's type, src, dst) with values
of the matching kind, joined by ``and`` / ``or`` / ``not`` / ``in``. Everything else is
RQLUnsupportedError, and the interpreter evaluates it as usual.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from engine.bolt import flat_value
from rql import ast as A
from rql.cypher import Names, TemplateCypher, fetch_query, map_query, unsupported
from rql.fetch import NODE_FIELDS, STR_FIELDS

# -- filter predicates -> WHERE ---------------------------------------------------------------
_CMP = {"==": "=", "!=": "<>", "<": "<", "<=": "<=", ">": ">", ">=": ">="}
_FLIP = {"==": "==", "!=": "!=", "<": ">", "<=": ">=", ">": "<", ">=": "<="}
# node fields are never null: the fields a template predicate compares (rql/fetch.py)
_NODE_FIELD_KIND = {f: "string" if f in STR_FIELDS else "number" for f in NODE_FIELDS}
_EDGE_FIELD = {"type": ("type({0})", "string"), "src": ("startNode({0}).handle", "string"),
               "dst": ("endNode({0}).handle", "string"), "belief": ("{0}.belief", "number")}


@dataclass(frozen=True)
class Slot:
    """A value the WHERE of a fused filter needs from the program, and the kind it must
    have for Cypher to agree with the interpreter (else: unsupported, run it there)."""

    param: str
    expr: A.Expr
    kind: str  # string | number | list


def names_in(e: A.Node) -> set[str]:
    return {n.id for n in A.walk(e) if isinstance(n, A.Name)}


class FilterCompiler:
    """``λx → pred`` over the elements of a fetch, as a Cypher boolean expression."""

    def __init__(self, tc: TemplateCypher, param: str, names: Names) -> None:
        self.tc = tc
        self.x = param
        self.names = names
        self.slots: list[Slot] = []

    def compile(self, e: A.Expr) -> str:
        method = getattr(self, f"{type(e).__name__}_cypher", None)
        if method is None:
            raise unsupported(f"'{type(e).__name__}' in a filter predicate", e)
        return method(e)

    def UnaryOp_cypher(self, e: A.UnaryOp) -> str:
        if e.op != "not":
            raise unsupported("arithmetic in a filter predicate", e)
        return f"(NOT {self.compile(e.operand)})"

    def BinOp_cypher(self, e: A.BinOp) -> str:
        if e.op in ("and", "or"):
            return f"({self.compile(e.left)} {e.op.upper()} {self.compile(e.right)})"
        if e.op in ("in", "not in"):
            fld, kind = self.field(e.left)
            p = self.value(e.right, "list")
            test = f"coalesce({fld} IN ${p}, false)"  # null elements make IN null
            return test if e.op == "in" else f"(NOT {test})"
        if e.op not in _CMP:
            raise unsupported(f"'{e.op}' in a filter predicate", e)
        op, left, right = e.op, e.left, e.right
        if self.x not in names_in(left):
            op, left, right = _FLIP[op], right, left
        fld, kind = self.field(left)
        p = self.value(right, kind)
        return f"{fld} {_CMP[op]} ${p}"

    def field(self, e: A.Expr) -> tuple[str, str]:
        """A field of the element (or of a record field of it) that is never null."""
        if not isinstance(e, A.Attr):
            raise unsupported("a filter predicate compares a field such as v.belief", e)
        obj, name = e.obj, e.name
        target: tuple[str, str] | None = None
        if isinstance(obj, A.Name) and obj.id == self.x and not self.tc.record:
            target = self._var(*self.tc.getters[0])
        elif (isinstance(obj, A.Attr) and isinstance(obj.obj, A.Name) and obj.obj.id == self.x
              and self.tc.record and obj.name in self.tc.fresh):
            target = self._var(*self.tc.getters[self.tc.fresh.index(obj.name)])
        if target is None:
            raise unsupported("a filter predicate on something other than a matched node or "
                              "edge", e)
        kind, var = target
        if kind == "node" and name in _NODE_FIELD_KIND:
            return f"{var}.{name}", _NODE_FIELD_KIND[name]
        if kind == "edge" and name in _EDGE_FIELD:
            text, k = _EDGE_FIELD[name]
            return text.format(var), k
        raise unsupported(f"the field '{name}' in a filter predicate (props keys may be "
                          "missing or nested)", e)

    def _var(self, kind: str, i: int) -> tuple[str, str] | None:
        t = self.tc.fetch.template
        if kind == "node":
            return "node", self.tc.node_var[i]
        if kind == "edge" and not t.edges[i].var_length:
            return "edge", self.tc.edge_var[i]
        return None

    def value(self, e: A.Expr, kind: str) -> str:
        if self.x in names_in(e):
            raise unsupported("a filter predicate with the element on both sides", e)
        p = self.names.new()
        self.slots.append(Slot(p, e, kind))
        return p


def slot_value(slot: Slot, value: Any) -> Any:
    """The parameter for a filter slot, or unsupported when the interpreter would answer
    differently (a type error, or RQL's ``==`` between kinds)."""
    if slot.kind == "string" and isinstance(value, str):
        return value
    if slot.kind == "number" and isinstance(value, int | float) and not isinstance(value, bool) \
            and flat_value(value) is not None:
        return value
    if slot.kind == "list" and isinstance(value, list) and all(
            v is None or isinstance(v, bool | str) or flat_value(v) is not None for v in value):
        return value
    raise unsupported(f"a filter compares with {value!r}; the interpreter decides that")


# -- shapes that fuse -------------------------------------------------------------------------
@dataclass(frozen=True)
class FetchSource:
    """An expression whose value is exactly one fetch's answer. ``args``: None when the
    fetch is written in the caller's scope; else the definition's parameters with the
    argument expressions (caller's scope) they are bound to (``()`` for a value)."""

    fetch: A.Fetch
    args: tuple[tuple[str, A.Expr], ...] | None


def fetch_source(definitions: dict[str, A.Define], e: A.Expr, local: frozenset[str]
                 ) -> FetchSource | None:
    if isinstance(e, A.Fetch):
        return FetchSource(e, None)
    if isinstance(e, A.Name) and e.id not in local:
        d = definitions.get(e.id)
        if d is not None and not d.params and isinstance(d.body, A.Fetch):
            return FetchSource(d.body, ())
    if isinstance(e, A.Apply) and isinstance(e.fn, A.Name) and e.fn.id not in local:
        d = definitions.get(e.fn.id)
        if d is not None and d.params and len(d.params) == len(e.args) \
                and isinstance(d.body, A.Fetch):
            return FetchSource(d.body, tuple(zip(d.params, e.args, strict=True)))
    return None


@dataclass(frozen=True)
class MappedFetch:
    """``f`` of ``map f xs`` as a fetch of its argument: names of the inner fetch's scope
    that are the element itself (``same``) or depend on it otherwise (``bad``)."""

    param: str
    source: FetchSource
    same: frozenset[str]
    bad: frozenset[str]


def mapped_fetch(definitions: dict[str, A.Define], f: A.Expr, local: frozenset[str]
                 ) -> MappedFetch | None:
    if isinstance(f, A.Lambda) and len(f.params) == 1:
        u = f.params[0]
        src = fetch_source(definitions, f.body, local | {u})
        if src is None:
            return None
        if src.args is None:
            return MappedFetch(u, src, frozenset({u}), frozenset())
        same = {p for p, a in src.args if isinstance(a, A.Name) and a.id == u}
        bad = {p for p, a in src.args if p not in same and u in names_in(a)}
        return MappedFetch(u, src, frozenset(same), frozenset(bad))
    if isinstance(f, A.Name) and f.id not in local:
        d = definitions.get(f.id)
        if d is not None and len(d.params) == 1 and isinstance(d.body, A.Fetch):
            p = d.params[0]
            return MappedFetch(p, FetchSource(d.body, ()), frozenset({p}), frozenset())
    return None


def builtin_call(e: A.Expr, name: str, local: frozenset[str],
                 definitions: dict[str, A.Define]) -> bool:
    """``e`` is ``name a b`` with ``name`` the built-in (not shadowed)."""
    return (isinstance(e, A.Apply) and isinstance(e.fn, A.Name) and e.fn.id == name
            and name not in local and name not in definitions and len(e.args) == 2)


def inner_template(an: Any, m: MappedFetch, names: Names, outer_var: str) -> TemplateCypher:
    """The mapped fetch, correlated to the outer element ``outer_var``."""
    f = m.source.fetch
    same_node: dict[int, str] = {}
    same_pred: dict[tuple[int, int], str] = {}
    dep = m.same | m.bad
    for i, np in enumerate(f.template.nodes):
        if np.var is not None and np.var in m.same:
            same_node[i] = outer_var
        elif np.var is not None and np.var in m.bad:
            raise unsupported(f"the mapped fetch anchors at '{np.var}', computed from the "
                              "element", np)
        for k, pred in enumerate(np.props):
            used = names_in(pred.value) & dep
            if isinstance(pred.value, A.Name) and pred.value.id in m.same:
                same_pred[(i, k)] = outer_var
            elif used:
                raise unsupported(f"the mapped fetch's '{pred.key}' is computed from the element",
                                  pred)
    return TemplateCypher(f, an.fresh_vars.get(id(f), ()), an.bound_vars.get(id(f), ()), names,
                          prefix=("m", "q", "t"), same_node=same_node, same_pred=same_pred,
                          declared=frozenset({outer_var}))


@dataclass
class MapPlan:
    outer: TemplateCypher
    inner: TemplateCypher
    source: FetchSource
    mapped: MappedFetch

    def text(self, max_len: int) -> str:
        return map_query(self.outer, self.inner, max_len)


def plan_map(an: Any, e: A.Apply, local: frozenset[str]) -> MapPlan:
    """The fused form of ``map f xs``; RQLUnsupportedError when it has none."""
    defs = an.definitions
    src = fetch_source(defs, e.args[1], local)
    m = mapped_fetch(defs, e.args[0], local)
    if src is None or m is None:
        raise unsupported("map fuses when its function is a fetch of its argument and its "
                          "list a fetch", e)
    names = Names()
    outer = TemplateCypher(src.fetch, an.fresh_vars.get(id(src.fetch), ()),
                           an.bound_vars.get(id(src.fetch), ()), names)
    ov = outer.node_output()
    if ov is None:
        raise unsupported("map fuses over a fetch of nodes only", e)
    inner = inner_template(an, m, names, ov)
    return MapPlan(outer, inner, src, m)


@dataclass
class FilterPlan:
    tc: TemplateCypher
    source: FetchSource
    where: str
    slots: list[Slot]

    def text(self, max_len: int) -> str:
        return fetch_query(self.tc, max_len, keep=self.where)


def plan_filter(an: Any, e: A.Apply, local: frozenset[str]) -> FilterPlan:
    """``filter (λx → pred) (fetch ...)`` with ``pred`` in WHERE; unsupported otherwise."""
    f, xs = e.args
    src = fetch_source(an.definitions, xs, local)
    if src is None or not isinstance(f, A.Lambda) or len(f.params) != 1:
        raise unsupported("filter fuses when its predicate is a lambda and its list a fetch", e)
    names = Names()
    tc = TemplateCypher(src.fetch, an.fresh_vars.get(id(src.fetch), ()),
                        an.bound_vars.get(id(src.fetch), ()), names)
    fc = FilterCompiler(tc, f.params[0], names)
    where = fc.compile(f.body)
    return FilterPlan(tc, src, where, fc.slots)


