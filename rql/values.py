"""Runtime values of RQL besides plain Python scalars, lists and dicts.

Nodes and edges are the store's own ``engine.model.Node`` / ``Edge`` objects (no copies,
no wrappers: the interpreter adds little over direct store calls). A :class:`Path` is a
matched chain; a :class:`Record` is one match of a template with several variables.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from engine.model import Edge, Node
from rql.errors import RQLTypeError


class Path:
    """Nodes ``n0 .. nk`` and the ``k`` edges between them, in template order.

    ``belief`` is the product of the edge beliefs (1.0 for a zero-length path), so ranking
    paths by belief ranks them by how likely every hop is to be right.
    """

    __slots__ = ("nodes", "edges")

    def __init__(self, nodes: Sequence[Node], edges: Sequence[Edge]) -> None:
        self.nodes = tuple(nodes)
        self.edges = tuple(edges)

    @property
    def belief(self) -> float:
        b = 1.0
        for e in self.edges:
            b *= e.belief
        return b

    @property
    def length(self) -> int:
        return len(self.edges)

    @property
    def start(self) -> Node:
        return self.nodes[0]

    @property
    def end(self) -> Node:
        return self.nodes[-1]

    @property
    def key(self) -> tuple:
        return (self.nodes[0].handle, tuple(e.key for e in self.edges))

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Path) and self.key == other.key

    def __hash__(self) -> int:
        return hash(self.key)

    def __repr__(self) -> str:
        hops = " ".join(f"-{e.type}-> {n.handle}" for e, n in zip(self.edges, self.nodes[1:],
                                                                  strict=True))
        return f"Path({self.nodes[0].handle} {hops})".replace(" )", ")")


class Record:
    """One match of a template with several fresh variables (fields in template order)."""

    __slots__ = ("fields", "values")

    def __init__(self, fields: tuple[str, ...], values: Sequence[Any]) -> None:
        self.fields = fields
        self.values = tuple(values)

    def get(self, name: str) -> Any:
        try:
            return self.values[self.fields.index(name)]
        except ValueError:
            raise RQLTypeError(
                f"the record has no field '{name}'",
                expected=[f"'{f}'" for f in self.fields],
            ) from None

    def as_dict(self) -> dict[str, Any]:
        return dict(zip(self.fields, self.values, strict=True))

    def __eq__(self, other: object) -> bool:
        return (isinstance(other, Record) and self.fields == other.fields
                and [identity(v) for v in self.values] == [identity(v) for v in other.values])

    def __hash__(self) -> int:
        return hash(identity(self))

    def __repr__(self) -> str:
        inner = ", ".join(f"{k}={v!r}" for k, v in zip(self.fields, self.values, strict=True))
        return f"Record({inner})"


class Function:
    """A callable RQL value: a built-in, a lambda / definition, or a partial application."""

    __slots__ = ("name", "arity")

    def __init__(self, name: str, arity: int) -> None:
        self.name = name
        self.arity = arity

    def __repr__(self) -> str:
        return f"<function {self.name}/{self.arity}>"


class Closure(Function):
    """A lambda or ``f x y := ...`` with the local environment it was created in."""

    __slots__ = ("params", "body", "env")

    def __init__(self, name: str, params: tuple[str, ...], body: Callable, env: dict) -> None:
        super().__init__(name, len(params))
        self.params = params
        self.body = body
        self.env = env


class BuiltinFn(Function):
    """A built-in; ``impl(ctx, *args)`` does the work."""

    __slots__ = ("impl",)

    def __init__(self, name: str, arity: int, impl: Callable) -> None:
        super().__init__(name, arity)
        self.impl = impl


class Partial(Function):
    """``f a`` where ``f`` takes more arguments: waits for the rest."""

    __slots__ = ("fn", "args")

    def __init__(self, fn: Function, args: tuple) -> None:
        super().__init__(fn.name, fn.arity - len(args))
        self.fn = fn
        self.args = args


def kind_of(value: Any) -> str:
    """The RQL kind of a runtime value, as error messages name it."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "boolean"
    if isinstance(value, (int, float)):
        return "number"
    if isinstance(value, str):
        return "string"
    if isinstance(value, Node):
        return "node"
    if isinstance(value, Edge):
        return "edge"
    if isinstance(value, Path):
        return "path"
    if isinstance(value, Record):
        return "record"
    if isinstance(value, list):
        return "list"
    if isinstance(value, dict):
        return "map"
    if isinstance(value, Function):
        return "function"
    return type(value).__name__


def describe(value: Any) -> str:
    """A short phrase for error messages: "a list of 3 values", "the node 'egg'"."""
    if isinstance(value, list):
        return f"a list of {len(value)} value{'s' if len(value) != 1 else ''}"
    if isinstance(value, Node):
        return f"the node '{value.handle}'"
    if isinstance(value, Function):
        return f"the function '{value.name}'"
    k = kind_of(value)
    if k in ("string", "number", "boolean"):
        return f"the {k} {value!r}"
    return "null" if k == "null" else f"a{'n' if k[0] in 'aeiou' else ''} {k}"


def identity(value: Any, budget: Any = None) -> Any:
    """A hashable key under which two values are "the same" (for distinct, ==, in).

    A list's key holds its elements' keys, so a list of N references to one list of N
    costs N * N: with a ``budget`` (rql.budget.Budget) that work and the key's memory are
    reported to it, so comparing such values stays within the run's bounds.
    """
    if isinstance(value, list):
        if budget is not None:
            budget.tick(len(value))
            budget.charge(56 + 8 * len(value))
        return ("l", tuple(identity(v, budget) for v in value))
    if isinstance(value, Node):
        return ("n", value.handle)
    if isinstance(value, Edge):
        return ("e", value.key)
    if isinstance(value, Path):
        return ("p", value.key)
    if isinstance(value, Record):
        return ("r", value.fields, tuple(identity(v, budget) for v in value.values))
    if isinstance(value, dict):
        return ("d", tuple(sorted((str(k), repr(identity(v, budget)))
                                  for k, v in value.items())))
    if isinstance(value, bool):
        return ("b", value)
    if isinstance(value, Function):
        return ("f", id(value))
    return ("s", value)


_NODE_FIELDS = ("id", "handle", "name", "type", "belief", "props", "media", "sources")
_EDGE_FIELDS = ("type", "src", "dst", "belief", "props", "sources")


def get_attr(value: Any, name: str) -> Any:
    """``value.name``: a field of a node / edge / path / record, else a props key (or null)."""
    if isinstance(value, Node):
        if name in _NODE_FIELDS:
            return getattr(value, name)
        return value.props.get(name)
    if isinstance(value, Edge):
        if name in _EDGE_FIELDS:
            return getattr(value, name)
        return value.props.get(name)
    if isinstance(value, Path):
        if name == "nodes":
            return list(value.nodes)
        if name == "edges":
            return list(value.edges)
        if name in ("length", "belief", "start", "end"):
            return getattr(value, name)
        raise RQLTypeError(f"a path has no field '{name}'",
                           expected=["'nodes'", "'edges'", "'length'", "'belief'", "'start'",
                                     "'end'"])
    if isinstance(value, Record):
        return value.get(name)
    if isinstance(value, dict):
        return value.get(name)
    if value is None:
        return None
    hint = None
    if isinstance(value, list):
        hint = f"a list has no fields; use map (λx → x.{name}) to take each element's"
    raise RQLTypeError(f"{describe(value)} has no field '{name}'", hint=hint)
