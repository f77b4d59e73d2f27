"""Static analysis of a parsed RQL program: an ordered list of small passes.

Each pass takes the :class:`Analysis` built so far and either fills in more of it or
raises a positioned :class:`~rql.errors.RQLError`. In order (see :data:`PASSES`):

1. ``check_answer``      the program ends in something that has a value
2. ``check_definitions`` no duplicate definitions / parameters, built-ins not redefined
3. ``check_scopes``      every name is bound before use; template variables are sane
4. ``check_edge_types``  every edge type is registered (closest name suggested)
5. ``check_path_limits`` variable-length bounds are ordered and within the maximum
6. ``check_types``       kinds that are wrong where it can be seen without running
                         (a list where one value is needed, a field a record lacks, ...)

Both consumers (the interpreter and the Cypher generator) take an :class:`Analysis`.
"""

from __future__ import annotations

import difflib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from engine import model
from rql import ast as A
from rql.builtins import BUILTINS
from rql.errors import RQLAnalysisError, RQLError, RQLLimitError, RQLTypeError

DEFAULT_MAX_PATH_LENGTH = 6


@dataclass
class Analysis:
    """What the passes learn about a program; shared by the interpreter and Cypher."""

    program: A.Program
    source: str | None = None
    max_path_length: int = DEFAULT_MAX_PATH_LENGTH
    definitions: dict[str, A.Define] = field(default_factory=dict)
    answer: A.Expr | None = None
    params: set[str] = field(default_factory=set)
    fetches: list[A.Fetch] = field(default_factory=list)
    #: per Fetch (by id): the fresh variables, in output order
    fresh_vars: dict[int, tuple[str, ...]] = field(default_factory=dict)
    #: per Fetch (by id): node-pattern variables bound by the enclosing scope
    bound_vars: dict[int, tuple[str, ...]] = field(default_factory=dict)
    #: per Fetch (by id): the names visible from inside it (to tell bound from fresh)
    scopes: dict[int, frozenset[str]] = field(default_factory=dict)


# -- pass 1: the answer ------------------------------------------------------------------


def check_answer(an: Analysis) -> None:
    last = an.program.statements[-1]
    if isinstance(last, A.ExprStmt):
        an.answer = last.expr
    elif not last.params:
        an.answer = A.Name(last.name, span=last.name_span)
    else:
        raise RQLAnalysisError(
            f"the program ends by defining the function '{last.name}', so it has no answer",
            span=last.name_span, expected=["an expression after the definitions"],
            hint=f"add a last line that uses it, e.g. {last.name} "
                 + " ".join("..." for _ in last.params),
        )


# -- pass 2: definitions -----------------------------------------------------------------


def check_definitions(an: Analysis) -> None:
    for st in an.program.statements:
        if not isinstance(st, A.Define):
            continue
        if st.name in BUILTINS:
            raise RQLAnalysisError(f"'{st.name}' is a built-in and cannot be redefined",
                                   span=st.name_span, hint="pick another name")
        if st.name in an.definitions:
            first = an.definitions[st.name]
            raise RQLAnalysisError(
                f"'{st.name}' is already defined at line {first.name_span.line}",
                span=st.name_span, hint="each name is defined once; pick another name")
        _check_params(st.params, st.param_spans or (st.name_span,) * len(st.params),
                      owner=f"'{st.name}'")
        an.definitions[st.name] = st


def _check_params(params: tuple[str, ...], spans: tuple[A.Span, ...], owner: str) -> None:
    seen: set[str] = set()
    for p, sp in zip(params, spans, strict=False):
        if p in seen:
            raise RQLAnalysisError(f"parameter '{p}' of {owner} is repeated", span=sp)
        seen.add(p)


# -- pass 3: scopes --------------------------------------------------------------------------


def check_scopes(an: Analysis) -> None:
    defined: set[str] = set()
    later = {name: d for name, d in an.definitions.items()}
    for st in an.program.statements:
        if isinstance(st, A.Define):
            _Scoper(an, defined, later, st.name).expr(st.body, frozenset(st.params))
            defined.add(st.name)
        else:
            _Scoper(an, defined, later).expr(st.expr, frozenset())


class _Scoper:
    def __init__(self, an: Analysis, defined: set[str], later: dict[str, A.Define],
                 current: str | None = None) -> None:
        self.an = an
        self.defined = defined
        self.later = later
        self.current = current

    def visible(self, local: frozenset[str]) -> set[str]:
        return set(BUILTINS) | self.defined | local

    def name(self, n: A.Name, local: frozenset[str]) -> None:
        if n.id in local or n.id in self.defined or n.id in BUILTINS:
            return
        if n.id == self.current:
            raise RQLAnalysisError(
                f"'{n.id}' refers to itself; RQL definitions cannot be recursive", span=n.span,
                hint="use map / filter over a fetch instead of recursion")
        if n.id in self.later:
            d = self.later[n.id]
            raise RQLAnalysisError(
                f"'{n.id}' is used before its definition at line {d.name_span.line}",
                span=n.span, hint="move the definition above its first use")
        close = difflib.get_close_matches(n.id, sorted(self.visible(local)), n=3, cutoff=0.6)
        raise RQLAnalysisError(
            f"unknown name '{n.id}'", span=n.span,
            expected=[f"'{c}'" for c in close],
            hint=f"did you mean '{close[0]}'?" if close else
            "define it first (name := ...), or pass it as a parameter ($name)")

    def expr(self, e: A.Expr, local: frozenset[str]) -> None:
        match e:
            case A.Name():
                self.name(e, local)
            case A.Param(name=p):
                self.an.params.add(p)
            case A.Lambda(params=params, body=body):
                _check_params(params, e.param_spans or (e.span,) * len(params), "the lambda")
                self.expr(body, local | frozenset(params))
            case A.Fetch(template=t):
                self.fetch(e, t, local)
            case A.Apply(fn=fn, args=args):  # the commonest inner node: no generic walk
                self.expr(fn, local)
                for a in args:
                    self.expr(a, local)
            case _:
                for c in A.children(e):
                    if isinstance(c, A.Expr):
                        self.expr(c, local)

    def fetch(self, f: A.Fetch, t: A.Template, local: frozenset[str]) -> None:
        outer = local | self.defined
        self.an.fetches.append(f)
        self.an.scopes[id(f)] = frozenset(outer)
        fresh: list[str] = []
        bound: list[str] = []
        node_vars: set[str] = set()
        edge_vars: set[str] = set()
        template_vars = {n.var for n in t.nodes if n.var} | {e.var for e in t.edges if e.var}
        if t.path_var:
            if t.path_var in outer or t.path_var in BUILTINS:
                raise RQLAnalysisError(f"path variable '{t.path_var}' is already bound",
                                       span=t.span, hint="use a fresh name for the path")
            if t.path_var in template_vars:
                raise RQLAnalysisError(f"'{t.path_var}' names both the path and a part of it",
                                       span=t.span)
            fresh.append(t.path_var)
        parts: list[A.NodePattern | A.EdgePattern] = [t.nodes[0]]
        for e, n in zip(t.edges, t.nodes[1:], strict=True):
            parts += [e, n]
        for part in parts:
            if isinstance(part, A.NodePattern):
                keys: set[str] = set()
                for p in part.props:
                    if p.key in keys:
                        raise RQLAnalysisError(f"property '{p.key}' is given twice", span=p.span)
                    keys.add(p.key)
                    self.pred_value(p.value, local, template_vars - outer)
                v = part.var
                if v is None:
                    continue
                sp = part.var_span or part.span
                if v in edge_vars:
                    raise RQLAnalysisError(f"'{v}' is already an edge variable of this template",
                                           span=sp)
                if v in outer:
                    if v not in bound:
                        bound.append(v)
                elif v in BUILTINS:
                    raise RQLAnalysisError(f"'{v}' is a built-in; pick another variable name",
                                           span=sp)
                elif v not in node_vars:
                    fresh.append(v)
                node_vars.add(v)
            else:
                keys = set()
                for p in part.props:
                    if p.key in keys:
                        raise RQLAnalysisError(f"property '{p.key}' is given twice", span=p.span)
                    keys.add(p.key)
                    self.pred_value(p.value, local, template_vars - outer)
                v = part.var
                if v is None:
                    continue
                sp = part.var_span or part.span
                if v in model.EDGE_TYPES:
                    raise RQLAnalysisError(
                        f"'{v}' here is an edge variable, not the edge type {v}",
                        span=sp, expected=[f"['{v}']", f"[:{v}]"],
                        hint=f"write ['{v}'] or [:{v}] to require the type")
                if v in outer or v in BUILTINS:
                    raise RQLAnalysisError(
                        f"edge variable '{v}' is already bound", span=sp,
                        hint="edge variables must be fresh names")
                if v in node_vars or v in edge_vars:
                    raise RQLAnalysisError(f"'{v}' is used twice in this template", span=sp,
                                           hint="an edge variable names one edge")
                edge_vars.add(v)
                fresh.append(v)
        self.an.fresh_vars[id(f)] = tuple(fresh)
        self.an.bound_vars[id(f)] = tuple(bound)

    def pred_value(self, value: A.Expr, local: frozenset[str], own: set[str]) -> None:
        for n in A.walk(value):
            if isinstance(n, A.Name) and n.id in own and n.id not in local:
                raise RQLAnalysisError(
                    f"'{n.id}' is a variable of this template; a property predicate can only "
                    "use values bound outside the fetch", span=n.span,
                    hint="filter the matches afterwards: filter (λr → ...) (fetch ...)")
        self.expr(value, local)


# -- pass 4: edge types ----------------------------------------------------------------------


def check_edge_types(an: Analysis) -> None:
    for f in an.fetches:
        for e in f.template.edges:
            for i, t in enumerate(e.types):
                if model.edge_type_known(t):  # also types another process registered
                    continue
                close = model.closest_edge_type(t)
                sp = e.type_spans[i] if i < len(e.type_spans) else e.span
                raise RQLAnalysisError(
                    f"unknown edge type '{t}'", span=sp,
                    expected=[f"'{close}'"] if close else ["a registered edge type"],
                    hint=f"did you mean '{close}'?" if close else
                    "registered types: " + ", ".join(sorted(model.EDGE_TYPES)[:8]) + ", ...")


# -- pass 5: path limits ---------------------------------------------------------------------


def check_path_limits(an: Analysis) -> None:
    cap = an.max_path_length
    for f in an.fetches:
        for e in f.template.edges:
            if not e.var_length:
                continue
            if e.max_hops is not None and e.min_hops > e.max_hops:
                raise RQLAnalysisError(
                    f"path length range {e.min_hops}..{e.max_hops} is empty", span=e.span,
                    hint="write the smaller bound first: [*1..3]")
            longest = e.max_hops if e.max_hops is not None else e.min_hops
            if longest > cap:
                raise RQLLimitError(
                    f"path length {longest} exceeds the maximum of {cap} "
                    "(rql_max_path_length)", span=e.span, expected=[f"at most {cap} hops"])


# -- pass 6: kinds -----------------------------------------------------------------------------


@dataclass(frozen=True)
class Kind:
    """What is statically known of a value: a name, plus list element / record fields."""

    name: str  # any null boolean number string node edge path record list map function
    elem: Kind | None = None
    fields: tuple[tuple[str, Kind], ...] | None = None

    def __str__(self) -> str:
        if self.name == "list" and self.elem is not None and self.elem.name != "any":
            return f"a list of {self.elem.name}s"
        return {"any": "a value", "null": "null"}.get(
            self.name, f"a{'n' if self.name[0] in 'aeiou' else ''} {self.name}")


ANY, NULL, BOOL, NUM, STR = Kind("any"), Kind("null"), Kind("boolean"), Kind("number"), Kind("string")
NODE, EDGE, PATH, MAP, FUNC = Kind("node"), Kind("edge"), Kind("path"), Kind("map"), Kind("function")
LIST = Kind("list", ANY)
_SCALARS = {"null", "boolean", "number", "string"}
_FIELD_KINDS = {
    "node": {"id": STR, "handle": STR, "name": STR, "type": STR, "belief": NUM, "props": MAP,
             "media": Kind("list", STR), "sources": Kind("list", STR)},
    "edge": {"type": STR, "src": STR, "dst": STR, "belief": NUM, "props": MAP,
             "sources": Kind("list", STR)},
    "path": {"nodes": Kind("list", NODE), "edges": Kind("list", EDGE), "length": NUM,
             "belief": NUM, "start": NODE, "end": NODE},
}
_RETURNS = {"number": NUM, "string": STR, "map": MAP, "node": NODE, "any": ANY}


def _lit_kind(v: Any) -> Kind:
    if v is None:
        return NULL
    if isinstance(v, bool):
        return BOOL
    if isinstance(v, (int, float)):
        return NUM
    return STR


def fetch_elem_kind(an: Analysis, f: A.Fetch) -> Kind:
    """The kind of one element of a fetch's result list."""
    t = f.template
    fresh = an.fresh_vars.get(id(f), ())

    def var_kind(v: str) -> Kind:
        if v == t.path_var:
            return PATH
        for e in t.edges:
            if e.var == v:
                return PATH if e.var_length else EDGE
        return NODE

    if len(fresh) == 1:
        return var_kind(fresh[0])
    if fresh:
        return Kind("record", fields=tuple((v, var_kind(v)) for v in fresh))
    return NODE if not t.edges else PATH


class _Typer:
    def __init__(self, an: Analysis) -> None:
        self.an = an
        self.globals: dict[str, Kind] = {}
        self.checking: set[tuple] = set()

    def run(self) -> None:
        k = ANY
        for st in self.an.program.statements:
            if isinstance(st, A.Define):
                if st.params:
                    self.infer(st.body, {p: ANY for p in st.params})
                    self.globals[st.name] = FUNC
                else:
                    self.globals[st.name] = self.infer(st.body, {})
            else:
                k = self.infer(st.expr, {})
        answer = self.an.answer
        assert answer is not None
        last = self.an.program.statements[-1]
        if not (isinstance(last, A.ExprStmt) and last.expr is answer):
            k = self.infer(answer, {})  # the answer expression was just inferred: reuse it
        if k.name == "function":
            raise RQLTypeError(
                "the answer is a function, not a value", span=self.an.answer.span,
                hint="apply it to its arguments, e.g. map (λx → x.name) objects")

    def name_kind(self, n: A.Name, env: dict[str, Kind]) -> Kind:
        if n.id in env:
            return env[n.id]
        if n.id in self.globals:
            return self.globals[n.id]
        if n.id in self.an.definitions:  # a function defined with params
            return FUNC
        if n.id in BUILTINS:
            return FUNC
        return ANY

    def infer(self, e: A.Expr, env: dict[str, Kind]) -> Kind:
        match e:  # the commonest kinds of node first
            case A.Name():
                return self.name_kind(e, env)
            case A.Apply():
                return self.apply(e, env)
            case A.Literal(value=v):
                return _lit_kind(v)
            case A.Fetch():
                self.fetch(e, env)
                return Kind("list", fetch_elem_kind(self.an, e))
            case A.Lambda(params=params, body=body):
                self.infer(body, {**env, **{p: ANY for p in params}})
                return FUNC
            case A.Attr(obj=o, name=name):
                return self.attr(e, self.infer(o, env), name)
            case A.BinOp():
                return self.binop(e, env)
            case A.UnaryOp(op=op, operand=o):
                k = self.infer(o, env)
                if op == "not":
                    return BOOL
                self.numeric(e, "-", k)
                return NUM
            case A.ListExpr(items=items):
                kinds = {self.infer(i, env) for i in items}
                return Kind("list", kinds.pop() if len(kinds) == 1 else ANY)
            case A.Param():
                return ANY
        return ANY

    def attr(self, e: A.Attr, k: Kind, name: str) -> Kind:
        if k.name == "list":
            raise RQLTypeError(
                f"{k} has no field '{name}'", span=e.span,
                hint=f"take it from each element: map (λx → x.{name}) ...")
        if k.name in ("number", "string", "boolean", "function"):
            raise RQLTypeError(f"{k} has no field '{name}'", span=e.span)
        if k.name == "record" and k.fields is not None:
            fields = dict(k.fields)
            if name not in fields:
                raise RQLTypeError(f"the record has no field '{name}'", span=e.span,
                                   expected=[f"'{f}'" for f in fields])
            return fields[name]
        if k.name == "path" and name not in _FIELD_KINDS["path"]:
            raise RQLTypeError(f"a path has no field '{name}'", span=e.span,
                               expected=[f"'{f}'" for f in _FIELD_KINDS["path"]])
        return _FIELD_KINDS.get(k.name, {}).get(name, ANY)

    def numeric(self, e: A.Expr, op: str, k: Kind) -> None:
        if k.name not in ("any", "number", "null"):
            raise RQLTypeError(f"'{op}' needs numbers, not {k}", span=e.span)

    def binop(self, e: A.BinOp, env: dict[str, Kind]) -> Kind:
        lk, rk = self.infer(e.left, env), self.infer(e.right, env)
        op = e.op
        if op in ("and", "or", "==", "!="):
            return BOOL
        if op in ("<", "<=", ">", ">="):
            for k in (lk, rk):
                if k.name not in ("any", "number", "string", "null"):
                    raise RQLTypeError(f"'{op}' compares numbers or strings, not {k}",
                                       span=e.span, hint="compare a field, e.g. v.belief > 0.5")
            return BOOL
        if op in ("in", "not in"):
            if rk.name in ("number", "boolean", "node", "edge", "path", "function"):
                raise RQLTypeError(f"'{op}' needs a list, a string or a map on its right, "
                                   f"not {rk}", span=e.right.span)
            return BOOL
        if op == "+":
            known = [k.name for k in (lk, rk) if k.name != "any"]
            if any(k not in ("number", "string", "list") for k in known) or (
                    len(known) == 2 and known[0] != known[1]):
                raise RQLTypeError(f"cannot add {lk} and {rk}", span=e.span,
                                   hint="'+' adds numbers, joins strings or joins lists")
            if "list" in known:
                return LIST
            return STR if "string" in known else (NUM if known else ANY)
        self.numeric(e, op, lk)
        self.numeric(e, op, rk)
        return NUM

    def fetch(self, f: A.Fetch, env: dict[str, Kind]) -> None:
        for part in (*f.template.nodes, *f.template.edges):  # the same rule on either
            for p in part.props:
                k = self.infer(p.value, env)
                if k.name in ("list", "edge", "path", "record", "map", "function"):
                    hint = None
                    if k.name == "list":
                        hint = "a predicate needs one value; to use each element, map over the list"
                    raise RQLTypeError(
                        f"the predicate '{p.key}' needs one value, but gets {k}",
                        span=p.value.span, expected=["a string, number, boolean or node"],
                        hint=hint)
        for v in self.an.bound_vars.get(id(f), ()):
            k = env.get(v) or self.globals.get(v, ANY)
            if k.name not in ("any", "node"):
                sp = next(n.var_span for n in f.template.nodes if n.var == v)
                raise RQLTypeError(
                    f"'({v})' anchors the template at a node, but '{v}' is {k}", span=sp,
                    hint=f"to match by value write ({{handle: {v}}}) or ({{name: {v}}})")

    def apply(self, e: A.Apply, env: dict[str, Kind]) -> Kind:
        fn, args = e.fn, e.args
        arg_kinds = [self.infer(a, env) for a in args]
        if isinstance(fn, A.Name) and fn.id not in env:
            if fn.id in BUILTINS and fn.id not in self.globals:
                return self.builtin(e, BUILTINS[fn.id], args, arg_kinds, env)
            d = self.an.definitions.get(fn.id)
            if d is not None and d.params:
                return self.user_call(e, d, arg_kinds)
        fk = self.infer(fn, env)
        if fk.name not in ("any", "function"):
            if isinstance(fn, A.Apply) and isinstance(fn.fn, A.Name):
                given = len(fn.args) + len(args)
                raise RQLTypeError(
                    f"'{fn.fn.id}' takes {len(fn.args)} argument{'s' if len(fn.args) != 1 else ''}"
                    f" but is given {given}", span=e.span,
                    hint="parenthesize to pass a call as one argument: f (g x)")
            raise RQLTypeError(f"{fk} is not a function; it cannot take arguments",
                               span=e.span)
        if isinstance(fn, A.Lambda) and len(args) == len(fn.params):
            return self.infer(fn.body, {**env, **dict(zip(fn.params, arg_kinds, strict=True))})
        return ANY

    def user_call(self, e: A.Apply, d: A.Define, arg_kinds: list[Kind]) -> Kind:
        if len(arg_kinds) < len(d.params):
            return FUNC
        key = (d.name, tuple(arg_kinds))
        if key in self.checking or len(self.checking) > 32:
            return ANY
        self.checking.add(key)
        try:
            return self.infer(d.body, dict(zip(d.params, arg_kinds, strict=True)))
        except RQLTypeError as err:
            bad = [f"{p} is {k}" for p, k in zip(d.params, arg_kinds, strict=True)
                   if k.name not in ("any",)]
            hint = err.hint
            if any(k.name == "list" for k in arg_kinds):
                hint = f"apply it to each element: map (λx → {d.name} x) ..."
            raise RQLTypeError(
                f"in this call of '{d.name}' ({', '.join(bad)}): {err.message}", span=e.span,
                expected=err.expected, hint=hint) from None
        finally:
            self.checking.discard(key)

    def builtin(self, e: A.Apply, b: Any, args: tuple[A.Expr, ...], kinds: list[Kind],
                env: dict[str, Kind]) -> Kind:
        for a, k, want in zip(args, kinds, b.params, strict=False):
            bad = False
            if want == "fn":
                bad = k.name not in ("any", "function")
            elif want == "key":
                bad = k.name not in ("any", "function", "string")
            elif want == "list":
                bad = k.name not in ("any", "list", "null")
            elif want == "int":
                bad = k.name not in ("any", "number")
            if bad:
                expected = {"fn": "a function", "key": "a function or a property name",
                            "list": "a list", "int": "a number"}[want]
                hint = None
                if want == "list" and k.name in ("node", "path", "edge"):
                    hint = f"{b.name} works on lists; wrap one value as [x]"
                raise RQLTypeError(f"'{b.name}' expects {expected} here, not {k}",
                                   span=a.span, expected=[expected], hint=hint)
        if len(args) < len(b.params):
            return FUNC
        name = b.name
        lk = kinds[1] if len(kinds) > 1 else (kinds[0] if kinds else ANY)
        elem = lk.elem if lk.name == "list" and lk.elem is not None else ANY
        if name in ("map", "filter", "find", "sort_by") and isinstance(args[0], A.Lambda):
            lam = args[0]
            if len(lam.params) == 1:
                body = self.infer(lam.body, {**env, lam.params[0]: elem})
                if name == "map":
                    return Kind("list", body)
        if name in ("filter", "sort_by", "take"):
            return lk if lk.name == "list" else LIST
        if name in ("rank", "distinct", "reverse"):
            return kinds[0] if kinds and kinds[0].name == "list" else LIST
        if name == "find":
            return elem
        if name == "flatten":
            k0 = kinds[0] if kinds else ANY
            inner = k0.elem if k0.name == "list" and k0.elem is not None else ANY
            return Kind("list", inner.elem if inner.name == "list" and inner.elem else ANY)
        if name == "map":
            return LIST
        if name in ("nodes", "similar"):
            return Kind("list", NODE)
        if name in ("edges",):
            return Kind("list", EDGE)
        if name in ("belief", "name", "handle", "type", "props"):
            k0 = kinds[0]
            if k0.name in _SCALARS - {"null"} or k0.name in ("list", "record", "function"):
                allowed = {"belief": "a node, edge or path", "name": "a node", "handle": "a node",
                           "type": "a node or an edge", "props": "a node or an edge"}[name]
                hint = f"apply it to each element: map {name} xs" if k0.name == "list" else None
                raise RQLTypeError(f"'{name}' expects {allowed}, not {k0}", span=args[0].span,
                                   expected=[allowed], hint=hint)
        return _RETURNS.get(b.returns, ANY)


def check_types(an: Analysis) -> None:
    _Typer(an).run()


#: The passes, in the order they run.
PASSES: tuple[Callable[[Analysis], None], ...] = (
    check_answer, check_definitions, check_scopes, check_edge_types, check_path_limits,
    check_types,
)


def analyze(
    program: A.Program,
    *,
    source: str | None = None,
    params: Mapping[str, Any] | None = None,
    max_path_length: int = DEFAULT_MAX_PATH_LENGTH,
) -> Analysis:
    """Run every pass over ``program``; raises the first positioned RQLError found.

    ``params``, when given, must bind every ``$name`` the program uses.
    """
    an = Analysis(program, source=source, max_path_length=max_path_length)
    try:
        for p in PASSES:
            p(an)
        if params is not None:
            check_params(an, params)
    except RQLError as err:
        if source is not None:
            err.attach_source(source)
        raise
    except RecursionError:
        raise RQLLimitError("program is nested too deeply", source=source) from None
    return an


def check_params(an: Analysis, params: Mapping[str, Any]) -> None:
    """Every ``$name`` used must be bound by the caller."""
    missing = sorted(an.params - set(params))
    if not missing:
        return
    first = next(n for n in A.walk(an.program) if isinstance(n, A.Param) and n.name == missing[0])
    err = RQLAnalysisError(
        f"the parameter ${missing[0]} is not bound", span=first.span,
        expected=[f"${p}" for p in sorted(params)] or ["a value for $" + missing[0]],
        hint=f"pass it: params={{'{missing[0]}': ...}} (CLI: --param {missing[0]}=...)")
    if an.source is not None:
        err.attach_source(an.source)
    raise err
