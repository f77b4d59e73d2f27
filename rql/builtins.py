"""RQL built-in functions: the programming constructs of section 6.6 and the accessors.

Each built-in declares the kind of each parameter. The parser uses them for
arity-directed application (a bare function name in a ``fn`` / ``key`` slot is passed,
not applied); the analyzer uses them for type errors; the interpreter calls ``impl(ctx,
*args)``, where ``ctx`` offers ``call(fn, args)``, ``node(handle)`` and the run's budget
(rql/budget.py): ``tick(n)`` for work done in a loop, ``charge(nbytes)`` before a new list is
made, so every built-in stays within the run's time and memory bounds.

Parameter kinds: ``fn`` a function, ``key`` a function or a property name, ``list``,
``int``, ``any``. Lists are plain Python lists; ``null`` where a list is expected is
treated as the empty list.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from engine.model import Edge, Node
from rql.errors import RQLNotFoundError, RQLStoreError, RQLTypeError
from rql.values import Closure, Function, Path, describe, get_attr, identity, kind_of


@dataclass(frozen=True)
class Builtin:
    """A built-in's signature, documentation and implementation."""

    name: str
    params: tuple[str, ...]
    returns: str
    doc: str
    example: str
    impl: Callable[..., Any]


BUILTINS: dict[str, Builtin] = {}


def _builtin(name: str, params: tuple[str, ...], returns: str, doc: str, example: str):
    def deco(fn: Callable[..., Any]) -> Callable[..., Any]:
        BUILTINS[name] = Builtin(name, params, returns, doc, example, fn)
        return fn

    return deco


def _list(fname: str, value: Any) -> list:
    if isinstance(value, list):
        return value
    if value is None:
        return []
    raise RQLTypeError(f"'{fname}' expects a list, got {describe(value)}",
                       expected=["a list"])


def _func(fname: str, value: Any) -> Function:
    if isinstance(value, Function):
        return value
    raise RQLTypeError(f"'{fname}' expects a function first, got {describe(value)}",
                       expected=["a function, e.g. (λx → x.name)"])


def truthy(value: Any) -> bool:
    """RQL truth: null, false, 0, '' and [] are false; everything else is true."""
    return bool(value) if not isinstance(value, (Node, Edge, Path)) else True


# -- functional constructs -----------------------------------------------------------------


def _unary(f: Function) -> Callable[[Any, Any], Any] | None:
    """A one-parameter lambda / definition as a plain ``(ctx, x) -> value`` (no call
    protocol per element), or None for anything else."""
    if isinstance(f, Closure) and f.arity == 1:
        body, param, base = f.body, f.params[0], f.env
        if base:
            return lambda ctx, x: body(ctx, {**base, param: x})
        return lambda ctx, x: body(ctx, {param: x})
    return None


@_builtin("map", ("fn", "list"), "list", "apply a function to every element of a list",
          "map (λu → affordances u) objects")
def _map(ctx, f, xs):
    f = _func("map", f)
    xs = _list("map", xs)
    tick = ctx.tick
    fast = _unary(f)
    call = fast if fast is not None else (lambda c, x: c.call(f, (x,)))
    ctx.charge(56 + 8 * len(xs))
    out = []
    for x in xs:
        tick()
        out.append(call(ctx, x))
    return out


@_builtin("filter", ("fn", "list"), "list", "the elements for which a predicate holds",
          "filter (λv → v.belief > 0.5) (fetch (:Concept))")
def _filter(ctx, p, xs):
    p = _func("filter", p)
    xs = _list("filter", xs)
    tick = ctx.tick
    fast = _unary(p)
    call = fast if fast is not None else (lambda c, x: c.call(p, (x,)))
    ctx.charge(56 + 8 * len(xs))
    out = []
    for x in xs:
        tick()
        if truthy(call(ctx, x)):
            out.append(x)
    return out


@_builtin("find", ("fn", "list"), "any", "the first element for which a predicate holds, or null",
          "find (λv → v.name == 'cup') objects")
def _find(ctx, p, xs):
    p = _func("find", p)
    for x in _list("find", xs):
        ctx.tick()
        if truthy(ctx.call(p, (x,))):
            return x
    return None


def _sort_key(fname: str, v: Any, kinds: dict[str, Any]) -> tuple:
    """A key C can compare: nulls last, then numbers (booleans among them) or strings; a
    mix of numbers and strings is an error, as it would be in a comparison."""
    if v is None:
        return (1, 0)
    if isinstance(v, (Node, Edge, Path, list, dict)):
        raise RQLTypeError(f"'{fname}' key gave {describe(v)}; keys must be numbers or strings",
                           hint="sort by a field, e.g. sort_by 'name' xs")
    kind = "string" if isinstance(v, str) else "number" if isinstance(v, (int, float)) else None
    if kind is None:
        raise RQLTypeError(f"'{fname}' key gave {describe(v)}; keys must be numbers or strings")
    kinds.setdefault(kind, v)
    if len(kinds) > 1:
        a, b = kinds.get("number"), kinds.get("string")
        raise RQLTypeError(f"cannot order {describe(a)} and {describe(b)}",
                           hint="sort keys must be all numbers or all strings")
    return (0, v)


@_builtin("sort_by", ("key", "list"), "list",
          "sort ascending by a key function or a property name (nulls last, stable)",
          "sort_by 'name' objects")
def _sort_by(ctx, key, xs):
    xs = _list("sort_by", xs)
    ctx.charge(56 + 80 * len(xs))  # the keys and the sorted list
    kinds: dict[str, Any] = {}
    keys = []
    if isinstance(key, str):
        ctx.tick(len(xs))
        keys = [_sort_key("sort_by", get_attr(x, key), kinds) for x in xs]
    else:
        f = _func("sort_by", key)
        for x in xs:
            ctx.tick()
            keys.append(_sort_key("sort_by", ctx.call(f, (x,)), kinds))
    order = sorted(range(len(xs)), key=keys.__getitem__)
    return [xs[i] for i in order]


def _belief_of(fname: str, x: Any) -> float:
    if isinstance(x, (Node, Edge, Path)):
        return x.belief
    raise RQLTypeError(f"'{fname}' ranks nodes, edges or paths, got {describe(x)}",
                       hint="for records use sort_by (λr → -r.v.belief)")


@_builtin("rank", ("list",), "list",
          "sort nodes, edges or paths by belief, highest first (a path's belief is the "
          "product of its edge beliefs)", "take 3 (rank (fetch (h {name: 'human'})-[*1..3]->(c {name: 'cup'})))")
def _rank(ctx, xs):
    xs = _list("rank", xs)
    ctx.charge(56 + 40 * len(xs))
    ctx.tick(len(xs))
    return sorted(xs, key=lambda x: -_belief_of("rank", x))


@_builtin("take", ("int", "list"), "list", "the first n elements of a list",
          "take 5 (fetch (:Concept))")
def _take(ctx, n, xs):
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise RQLTypeError(f"'take' expects a whole number >= 0 first, got {describe(n)}",
                           expected=["a whole number"])
    out = _list("take", xs)[:n]
    ctx.charge(56 + 8 * len(out))
    return out


@_builtin("count", ("list",), "number", "the number of elements of a list",
          "count (fetch ({name: 'human'}) -> ['CanUse'] -> (v))")
def _count(ctx, xs):
    return len(_list("count", xs))


@_builtin("distinct", ("list",), "list",
          "the list without repeats (nodes by handle, edges by key), first occurrence kept",
          "distinct (flatten (map affordances objects))")
def _distinct(ctx, xs):
    xs = _list("distinct", xs)
    ctx.charge(56 + 80 * len(xs))  # the set of keys and the list
    seen: set = set()
    out = []
    budget = ctx.budget
    for x in xs:
        budget.tick()
        k = identity(x, budget)
        if k not in seen:
            seen.add(k)
            out.append(x)
    return out


@_builtin("flatten", ("list",), "list", "concatenate a list of lists (one level)",
          "flatten (map affordances objects)")
def _flatten(ctx, xs):
    xs = _list("flatten", xs)
    ctx.tick(len(xs))
    ctx.charge(56 + 8 * sum(len(x) if isinstance(x, list) else 1 for x in xs))
    out: list = []
    for x in xs:
        if isinstance(x, list):
            out.extend(x)
        else:
            out.append(x)
    return out


@_builtin("reverse", ("list",), "list", "the list in reverse order", "reverse (sort_by 'name' xs)")
def _reverse(ctx, xs):
    xs = _list("reverse", xs)
    ctx.charge(56 + 8 * len(xs))
    return list(reversed(xs))


# -- accessors -------------------------------------------------------------------------------


def _accessor(name: str, kinds: tuple[type, ...], returns: str, doc: str, example: str,
              attr: str | None = None):
    field = attr or name

    def impl(ctx, x):
        if x is None:
            return None
        if isinstance(x, kinds):
            return get_attr(x, field)
        hint = None
        if isinstance(x, list):
            hint = f"apply it to each element: map {name} xs"
        allowed = ", ".join(k.__name__.lower() for k in kinds)
        raise RQLTypeError(f"'{name}' expects a {allowed.replace(', ', ' or ')}, got "
                           f"{describe(x)}", expected=[f"a {k}" for k in allowed.split(", ")],
                           hint=hint)

    BUILTINS[name] = Builtin(name, ("any",), returns, doc, example, impl)


_accessor("belief", (Node, Edge, Path), "number",
          "belief in [0, 1]; for a path the product of its edge beliefs", "belief p")
_accessor("name", (Node,), "string", "a node's display name", "map name objects")
_accessor("handle", (Node,), "string", "a node's unique handle", "map handle objects")
_accessor("type", (Node, Edge), "string", "a node's or an edge's type", "type e")
_accessor("props", (Node, Edge), "map", "a node's or an edge's properties", "props v")
_accessor("nodes", (Path,), "list", "the nodes of a path, in order", "nodes p")
_accessor("edges", (Path,), "list", "the edges of a path, in order", "edges p")


@_builtin("length", ("any",), "number",
          "the number of edges of a path, or of elements of a list, or of characters of a string",
          "length p")
def _length(ctx, x):
    if isinstance(x, Path):
        return x.length
    if isinstance(x, (list, str)):
        return len(x)
    if x is None:
        return None
    raise RQLTypeError(f"'length' expects a path, a list or a string, got {describe(x)}",
                       expected=["a path", "a list", "a string"])


@_builtin("node", ("any",), "node", "the node with this handle (not-found error if none)",
          "node 'mug.n.04'")
def _node(ctx, h):
    if isinstance(h, Node):
        h = h.handle
    if not isinstance(h, str):
        raise RQLTypeError(f"'node' expects a handle (a string), got {describe(h)}",
                           expected=["a string"])
    n = ctx.node(h)
    if n is None:
        raise RQLNotFoundError(f"no node has the handle {h!r}")
    return n


@_builtin("similar", ("any", "int"), "list",
          "the n nodes that look most like this one (a handle or a node), nearest first: cosine "
          "distance of their DeepFeature appearance vectors (docs/multimodal.md)",
          "similar 'mug.n.04' 5")
def _similar(ctx, h, n):
    from engine import features
    from engine.media import open_media
    from engine.settings import get_settings

    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise RQLTypeError(f"'similar' expects a whole number >= 0 second, got {describe(n)}",
                           expected=["a whole number"])
    node = _node(ctx, h)
    try:
        media = features.media_of(ctx.store) or open_media(get_settings())
        ranked = features.similar(ctx.store, media, node.handle, n, on_cap=ctx.truncate)
    except features.FeatureError as exc:
        raise RQLStoreError(f"'similar': {exc}") from None
    ctx.tick(len(ranked) + 1)
    ctx.charge(56 + 8 * len(ranked))
    return [c for c, _ in ranked]


#: name -> parameter kinds; what the parser needs for arity-directed application.
SIGNATURES: dict[str, tuple[str, ...]] = {b.name: b.params for b in BUILTINS.values()}

__all__ = ["BUILTINS", "SIGNATURES", "Builtin", "kind_of", "truthy"]
