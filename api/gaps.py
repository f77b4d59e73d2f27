"""Gaps as the API sees them (engine.gaps): which questions to count, their normalized text,
and a hint for answering one (the node, edge type and direction the program asked about),
which the visualizer turns into a pre-filled edit or feed.
"""

from __future__ import annotations

import logging
import sqlite3
import threading
import weakref
from collections import OrderedDict
from typing import Any

import rql
from api.definitions import DefinitionLibrary
from engine.gaps import GAPS_FILE, GapBook, gap_kind
from rql import ast as A

log = logging.getLogger(__name__)

_NORMALIZED: OrderedDict[str, str] = OrderedDict()
_NORMALIZED_MAX = 2048
_lock = threading.Lock()
_UNKNOWN = object()


def normalize(program: str) -> str:
    """The program as the RQL printer writes it (spacing, arrows and quotes made one), so two
    spellings of one question count as one; the text with its spaces collapsed if it does
    not parse on its own."""
    with _lock:
        hit = _NORMALIZED.get(program)
        if hit is not None:
            _NORMALIZED.move_to_end(program)
            return hit
    try:
        text = rql.print_program(rql.parse(program))
    except (rql.RQLError, RecursionError):
        text = " ".join(program.split())
    with _lock:
        _NORMALIZED[program] = text
        if len(_NORMALIZED) > _NORMALIZED_MAX:
            _NORMALIZED.popitem(last=False)
    return text


def gap_book(service: Any) -> GapBook:
    """The service's gap book, in its KB's database (``gaps.sqlite`` beside the SQLite KB, a
    table of the PostgreSQL KB: engine.books), opened on first use."""
    with _lock:
        book = service.cache.get("gaps")
        if book is None:
            book = GapBook(service.engine.kb.open_books(GAPS_FILE))
            service.cache["gaps"] = book
            weakref.finalize(service, book.close)
        return book


def observe(service: Any, program: str, params: dict[str, Any], answer: dict[str, Any]
            ) -> None:
    """Count a live answer of POST /rql: an empty (or low-belief) one opens or grows its gap,
    an answer closes it."""
    observe_kind(service, program, params,
                 gap_kind(answer, belief_below=service.settings.gaps_belief_below))


def observe_kind(service: Any, program: str, params: dict[str, Any], kind: str | None
                 ) -> None:
    """``observe`` for an answer whose gap kind is known (an answer of the RQL slow lane,
    api/rql_lane.py, which reports the kind instead of sending the answer twice)."""
    book: GapBook | None = None
    try:
        book = gap_book(service)
        book.observe(normalize(program), dict(params), kind)
    except Exception as exc:  # the count is a by-product: the robot still gets its answer
        if not isinstance(exc, (sqlite3.Error, ConnectionError, *(book.errors if book else ()))):
            raise
        log.warning("could not count a gap: %s", exc)


# -- hints --------------------------------------------------------------------------------------
def hint(program: str, params: dict[str, Any], library: DefinitionLibrary
         ) -> dict[str, Any] | None:
    """What the program asked about: ``{node: {handle | name}, node_type, edge_type,
    direction, other_type}`` from its first fetch (through saved definitions it calls), or
    None when that cannot be told (no fetch, or the node is not a literal or a parameter)."""
    try:
        prog = rql.parse(program)
    except (rql.RQLError, RecursionError):
        return None
    defs: dict[str, A.Define] = {}
    for d in library.list():
        try:
            st = rql.parse(d.source).statements[0]
        except (rql.RQLError, IndexError, RecursionError):
            continue
        if isinstance(st, A.Define):
            defs[st.name] = st
    last: A.Expr | None = None
    for st in prog.statements:
        if isinstance(st, A.Define):
            defs[st.name] = st
        elif isinstance(st, A.ExprStmt):
            last = st.expr
    if last is None:
        return None
    return _hint(last, {}, defs, params, 0)


def _value(expr: A.Node, env: dict[str, Any], params: dict[str, Any]) -> Any:
    if isinstance(expr, A.Literal):
        return expr.value
    if isinstance(expr, A.Param):
        return params.get(expr.name, _UNKNOWN)
    if isinstance(expr, A.Name):
        return env.get(expr.id, _UNKNOWN)
    return _UNKNOWN


def _hint(expr: A.Node, env: dict[str, Any], defs: dict[str, A.Define],
          params: dict[str, Any], depth: int) -> dict[str, Any] | None:
    if depth > 8:
        return None
    if isinstance(expr, A.Fetch):
        return _from_template(expr.template, env, params)
    children: list[A.Node] = []
    if isinstance(expr, A.Apply):
        fn = expr.fn
        if isinstance(fn, A.Name) and fn.id in defs:
            d = defs[fn.id]
            inner = {p: _value(a, env, params) for p, a in zip(d.params, expr.args,
                                                                strict=False)}
            found = _hint(d.body, inner, defs, params, depth + 1)
            if found is not None:
                return found
        children = [fn, *expr.args]
    elif isinstance(expr, A.Name) and expr.id in defs and not defs[expr.id].params:
        children = [defs[expr.id].body]
    elif isinstance(expr, A.Lambda):
        children = [expr.body]
    elif isinstance(expr, A.BinOp):
        children = [expr.left, expr.right]
    elif isinstance(expr, A.UnaryOp):
        children = [expr.operand]
    elif isinstance(expr, A.Attr):
        children = [expr.obj]
    elif isinstance(expr, A.ListExpr):
        children = list(expr.items)
    for child in children:
        found = _hint(child, env, defs, params, depth + 1)
        if found is not None:
            return found
    return None


def _from_template(t: A.Template, env: dict[str, Any], params: dict[str, Any]
                   ) -> dict[str, Any] | None:
    """The first node pattern with a known handle or name, and the edge beside it."""
    flip = {"out": "in", "in": "out", "both": "both"}
    for i, pattern in enumerate(t.nodes):
        props = {p.key: _value(p.value, env, params) for p in pattern.props}
        node = {k: props[k] for k in ("handle", "name")
                if isinstance(props.get(k), str) and props[k]}
        if not node:
            continue
        node = {"handle": node["handle"]} if "handle" in node else {"name": node["name"]}
        edge, other, direction = None, None, "out"
        if i < len(t.edges):  # the edge after it: as written
            edge, other, direction = t.edges[i], t.nodes[i + 1], t.edges[i].direction
        elif i > 0:  # the last node: the edge before it, seen from this end
            edge, other, direction = t.edges[i - 1], t.nodes[i - 1], flip[t.edges[i - 1]
                                                                          .direction]
        return {"node": node, "node_type": pattern.type,
                "edge_type": edge.types[0] if edge is not None and edge.types else None,
                "direction": direction, "other_type": other.type if other is not None else None}
    return None
