"""The RQL abstract syntax tree: frozen dataclasses with source spans.

This is the contract between the parser and its two consumers, the interpreter
(``rql/interpreter.py``) and the Cypher generator (``rql/cypher.py``). Nodes are
immutable and compare by structure: every ``span`` (and ``*_spans``) field is excluded
from ``==`` and ``hash``, so ``parse(print_program(p)) == p``.

What ``rql.parse`` returns is already *resolved*: juxtaposition (``f a b``) has been
turned into :class:`Apply` nodes by arity (see ``rql/parser.py``), parentheses are gone,
and template predicates are plain :class:`PropPred` pairs. A consumer therefore handles
exactly these classes::

    Program(statements)                 Define(name, params, body) | ExprStmt(expr)
    Literal(value)                      str | int | float | bool | None
    ListExpr(items)                     [a, b, c]
    Name(id)                            a variable, definition or built-in
    Param(name)                         $name, bound by the caller
    Attr(obj, name)                     v.name
    Apply(fn, args)                     f a b  (len(args) < arity: a partial application)
    Lambda(params, body)                \\x y -> body
    UnaryOp(op, operand)                op in {"not", "-"}
    BinOp(op, left, right)              op in BINARY_OPS
    Fetch(template)                     fetch TEMPLATE
    Template(nodes, edges, path_var)    nodes[i] -edges[i]- nodes[i+1]
    NodePattern(var, type, props)       (v:Type {key: expr, ...})
    PropPred(key, value)                key: expr
    EdgePattern(var, types, direction, min_hops, max_hops, var_length, props)

Edges of a template are stored left to right in the order written; ``direction`` is
relative to that order: ``"out"`` for ``(a) -> (b)``, ``"in"`` for ``(a) <- (b)``,
``"both"`` for ``(a) - (b)`` (the same words as ``engine.store.Direction``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal as _Lit

Direction = _Lit["out", "in", "both"]

#: Binary operators, loosest first; every ``BinOp.op`` is one of these.
BINARY_OPS: tuple[str, ...] = (
    "or", "and", "==", "!=", "<", "<=", ">", ">=", "in", "not in", "+", "-", "*", "/", "%",
)
#: Unary operators; every ``UnaryOp.op`` is one of these.
UNARY_OPS: tuple[str, ...] = ("not", "-")


@dataclass(frozen=True, slots=True)
class Span:
    """Where a node came from: 1-based line and column, 0-based character offsets."""

    line: int = 0
    column: int = 0
    end_line: int = 0
    end_column: int = 0
    start: int = 0
    end: int = 0

    def __bool__(self) -> bool:
        return self.line > 0


NO_SPAN = Span()


def _span() -> Span:
    return field(default=NO_SPAN, compare=False, repr=False, kw_only=True)


@dataclass(frozen=True, slots=True)
class Node:
    """Base of every AST node; ``span`` locates it in the program text."""

    span: Span = _span()


# -- expressions -----------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Expr(Node):
    """Base of every expression."""


@dataclass(frozen=True, slots=True)
class Literal(Expr):
    """A string, number, boolean or null (``None``)."""

    value: str | int | float | bool | None


@dataclass(frozen=True, slots=True)
class ListExpr(Expr):
    """``[a, b, c]``."""

    items: tuple[Expr, ...]


@dataclass(frozen=True, slots=True)
class Name(Expr):
    """A reference to a lambda parameter, a definition or a built-in."""

    id: str


@dataclass(frozen=True, slots=True)
class Param(Expr):
    """``$name``: a query parameter bound by the caller (never spliced into text)."""

    name: str


@dataclass(frozen=True, slots=True)
class Attr(Expr):
    """``obj.name``: a node / edge / path field, a record field or a props key."""

    obj: Expr
    name: str


@dataclass(frozen=True, slots=True)
class Apply(Expr):
    """``fn args...``; fewer args than the callee's arity make a partial application."""

    fn: Expr
    args: tuple[Expr, ...]


@dataclass(frozen=True, slots=True)
class Lambda(Expr):
    """``\\x y -> body`` (also ``λx y → body``)."""

    params: tuple[str, ...]
    body: Expr
    param_spans: tuple[Span, ...] = field(default=(), compare=False, repr=False, kw_only=True)


@dataclass(frozen=True, slots=True)
class UnaryOp(Expr):
    """``not x`` or ``-x``."""

    op: str
    operand: Expr


@dataclass(frozen=True, slots=True)
class BinOp(Expr):
    """``left op right`` for ``op`` in :data:`BINARY_OPS`."""

    op: str
    left: Expr
    right: Expr


# -- templates -------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class PropPred(Node):
    """``key: value`` inside a node pattern; a node value stands for its ``key``."""

    key: str
    value: Expr


@dataclass(frozen=True, slots=True)
class NodePattern(Node):
    """``(var:Type {key: value, ...})``; every part optional.

    ``var`` is fresh (it binds) unless the enclosing scope already binds it, in which
    case the pattern is anchored to that node. ``type`` may also be given as the
    ``type`` key of ``props``.
    """

    var: str | None = None
    type: str | None = None
    props: tuple[PropPred, ...] = ()
    var_span: Span = field(default=NO_SPAN, compare=False, repr=False, kw_only=True)


@dataclass(frozen=True, slots=True)
class EdgePattern(Node):
    """``-[var:'T1'|'T2' *min..max {key: value, ...}]->``.

    ``types`` empty means any type; ``props`` are conditions on the edge (on every edge of a
    variable-length one), as node patterns have. ``var_length`` is True for the ``*`` form; then
    ``max_hops`` None means "up to the configured maximum path length". A single hop has
    ``min_hops == max_hops == 1`` and ``var_length`` False. A variable on a
    variable-length edge binds a path; on a single hop, an edge.
    """

    var: str | None = None
    types: tuple[str, ...] = ()
    direction: Direction = "out"
    min_hops: int = 1
    max_hops: int | None = 1
    var_length: bool = False
    props: tuple[PropPred, ...] = ()
    var_span: Span = field(default=NO_SPAN, compare=False, repr=False, kw_only=True)
    type_spans: tuple[Span, ...] = field(default=(), compare=False, repr=False, kw_only=True)


@dataclass(frozen=True, slots=True)
class Template(Node):
    """A chain ``nodes[0] edges[0] nodes[1] ... nodes[-1]`` (``len(nodes) == len(edges)+1``).

    ``path_var`` (``fetch p = (a)->(b)``) binds the whole matched path.
    """

    nodes: tuple[NodePattern, ...]
    edges: tuple[EdgePattern, ...] = ()
    path_var: str | None = None


@dataclass(frozen=True, slots=True)
class Fetch(Expr):
    """``fetch TEMPLATE``: the list of instantiations of the template's fresh variables.

    One fresh variable gives a list of its values; several give a list of records (fields
    in order of first appearance, path variable first); none gives the matched nodes
    (one-node template) or paths.
    """

    template: Template


# -- statements ------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Stmt(Node):
    """Base of statements."""


@dataclass(frozen=True, slots=True)
class Define(Stmt):
    """``name := body`` (no params) or ``f x y := body``."""

    name: str
    params: tuple[str, ...]
    body: Expr
    name_span: Span = field(default=NO_SPAN, compare=False, repr=False, kw_only=True)
    param_spans: tuple[Span, ...] = field(default=(), compare=False, repr=False, kw_only=True)


@dataclass(frozen=True, slots=True)
class ExprStmt(Stmt):
    """A bare expression; the last statement of a program is its answer."""

    expr: Expr


@dataclass(frozen=True, slots=True)
class Program(Node):
    """Statements in order; the answer is the last one (a value definition's value)."""

    statements: tuple[Stmt, ...]


def children(node: Node) -> tuple[Node, ...]:
    """The direct sub-nodes of ``node``, in source order (for generic walks)."""
    match node:
        case Program(statements=s):
            return s
        case Define(body=b) | Lambda(body=b):
            return (b,)
        case ExprStmt(expr=e):
            return (e,)
        case ListExpr(items=items):
            return items
        case Attr(obj=o):
            return (o,)
        case Apply(fn=f, args=args):
            return (f, *args)
        case UnaryOp(operand=o):
            return (o,)
        case BinOp(left=left, right=right):
            return (left, right)
        case Fetch(template=t):
            return (t,)
        case Template(nodes=ns, edges=es):
            out: list[Node] = [ns[0]]
            for e, n in zip(es, ns[1:], strict=True):
                out += [e, n]
            return tuple(out)
        case NodePattern(props=props):
            return props
        case EdgePattern(props=props):
            return props
        case PropPred(value=v):
            return (v,)
    return ()


def walk(node: Node):
    """Every node under ``node`` (itself included), depth first, in source order."""
    stack = [node]
    while stack:
        n = stack.pop()
        yield n
        stack.extend(reversed(children(n)))


def output_slots(template: Template, fresh: Sequence[str]) -> list[tuple[str, int]]:
    """What a fetch of ``template`` returns, as ``(kind, index)`` slots: one per fresh
    variable (``("node", i)``, ``("edge", j)``, or ``("path", -1)`` for the path variable);
    with no fresh variable, the matched nodes, or the paths if the template has edges."""
    slots: list[tuple[str, int]] = []
    for v in fresh:
        if v == template.path_var:
            slots.append(("path", -1))
            continue
        j = next((j for j, e in enumerate(template.edges) if e.var == v), None)
        if j is not None:
            slots.append(("edge", j))
        else:
            slots.append(("node", next(i for i, n in enumerate(template.nodes) if n.var == v)))
    if not fresh:
        slots = [("node", 0)] if not template.edges else [("path", -1)]
    return slots
