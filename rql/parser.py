"""RQL text -> resolved AST (rql/ast.py), with positioned syntax errors.

Three steps, each small:
1. lark LALR(1) parse of ``grammar.lark`` (loaded once, cached), with a post-lexer that
   drops newlines inside brackets and around obvious continuations;
2. a transformer that only converts parse-tree nodes into AST nodes (a grammar rule it
   has no conversion for is an error when the grammar loads, so grammar and AST cannot
   drift apart);
3. arity-directed application: a juxtaposition ``f a b c`` becomes nested
   :class:`~rql.ast.Apply` nodes by the arity of each bare function name, so that
   ``map(λa → trajectories a) attributes 'egg'`` means ``map f (attributes 'egg')``.
   A bare function name in a function slot (``map affordances objects``) is passed,
   not applied; a parenthesized term is always one argument.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path
from typing import Any

from lark import Lark, Token, Transformer
from lark.exceptions import (
    UnexpectedCharacters,
    UnexpectedEOF,
    UnexpectedInput,
    UnexpectedToken,
    VisitError,
)

from rql import ast as A
from rql.builtins import SIGNATURES
from rql.errors import RQLError, RQLLimitError, RQLSyntaxError
from rql.lexer import CLOSE, OPEN, PostLex, RQLLexer

GRAMMAR_PATH = Path(__file__).with_name("grammar.lark")
MAX_PROGRAM_CHARS = 100_000

@lru_cache(maxsize=1)
def _lark() -> Lark:
    """The parser, built once (and cached on disk by lark).

    The transformer runs inside the LALR parser, so no parse tree is built, and spans are
    propagated from tokens by the transformer itself: lark's ``propagate_positions``
    wrappers doubled the parse time for the same spans.
    """
    parser = Lark(
        GRAMMAR_PATH.read_text(encoding="utf-8"),
        parser="lalr",
        lexer=RQLLexer,
        maybe_placeholders=True,
        postlex=PostLex(),
        transformer=_ToAST(),
        cache=True,
    )
    _check_coverage(parser)
    return parser


def _check_coverage(parser: Lark) -> None:
    """Every rule / alias the parser can produce has a conversion in _ToAST."""
    for rule in parser.rules:
        name = rule.alias or rule.origin.name
        name = getattr(name, "value", name)
        if str(name).startswith("_") or (rule.options.expand1 and len(rule.expansion) == 1
                                         and not rule.alias):
            continue
        if not callable(getattr(_ToAST, str(name), None)):
            raise RuntimeError(f"rql grammar rule '{name}' has no AST conversion in _ToAST")


# -- spans -------------------------------------------------------------------------------


def _tok_span(tok: Token) -> A.Span:
    return A.Span(tok.line or 0, tok.column or 0, tok.end_line or 0, tok.end_column or 0,
                  tok.start_pos or 0, tok.end_pos or 0)


def _meta_span(meta: Any) -> A.Span:
    if getattr(meta, "empty", True):
        return A.NO_SPAN
    return A.Span(meta.line, meta.column, meta.end_line, meta.end_column, meta.start_pos,
                  meta.end_pos)


def _join(a: A.Span, b: A.Span) -> A.Span:
    if not a:
        return b
    if not b:
        return a
    return A.Span(a.line, a.column, b.end_line, b.end_column, a.start, b.end)


# -- transformer ---------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class _Juxt(A.Expr):
    """Internal: terms written side by side, before arity resolution."""

    items: tuple[A.Expr, ...]


@dataclass(frozen=True, slots=True)
class _Group(A.Expr):
    """Internal: a parenthesized expression (one argument, never applied by arity)."""

    expr: A.Expr


_ESCAPES = {"n": "\n", "t": "\t", "r": "\r", "0": "\0", "\\": "\\", "'": "'", '"': '"'}
_ESCAPE_RE = re.compile(r"\\(u[0-9a-fA-F]{4}|.)", re.S)


def decode_string(raw: str) -> str:
    """The value of a STRING token (quotes removed, escapes of '…' / "…" decoded)."""
    if raw[0] in "'\"":
        body = raw[1:-1]

        def repl(m: re.Match[str]) -> str:
            esc = m.group(1)
            if esc[0] == "u" and len(esc) == 5:
                return chr(int(esc[1:], 16))
            return _ESCAPES.get(esc, esc)

        return _ESCAPE_RE.sub(repl, body)
    return raw[1:-1]  # typographic quotes: no escapes


def _number(tok: Token) -> int | float:
    raw = str(tok)
    if any(c in raw for c in ".eE"):
        value = float(raw)
        if not math.isfinite(value):
            raise RQLSyntaxError(f"number {raw} is too large", span=_tok_span(tok),
                                 expected=["a number below 1e308"])
        return value
    digits = raw.lstrip("0") or "0"
    if len(digits) > 19:  # past 64 bits, and past what int() may read (4300 digits)
        shown = raw if len(raw) <= 24 else raw[:20] + "..."
        raise RQLLimitError(f"the integer {shown} does not fit in 64 bits",
                            span=_tok_span(tok), hint="RQL integers are 64-bit, as Cypher's; "
                            "use a decimal number (1.0e30) for larger magnitudes")
    return int(digits)


def _sp(x: Any) -> A.Span:
    """The span of a child: a token, an AST node, or None."""
    if isinstance(x, Token):
        return _tok_span(x)
    return getattr(x, "span", A.NO_SPAN)


def _between(first: Any, last: Any) -> A.Span:
    """``_join(_sp(first), _sp(last))``, without building the two spans in between."""
    if isinstance(first, Token):
        line, col, start = first.line or 0, first.column or 0, first.start_pos or 0
    else:
        a = getattr(first, "span", A.NO_SPAN)
        line, col, start = a.line, a.column, a.start
    if isinstance(last, Token):
        last_line = last.line or 0
        end_line, end_col, end = last.end_line or 0, last.end_column or 0, last.end_pos or 0
    else:
        b = getattr(last, "span", A.NO_SPAN)
        last_line, end_line, end_col, end = b.line, b.end_line, b.end_column, b.end
    if line <= 0:
        return _sp(last)
    if last_line <= 0:
        return _sp(first)
    return A.Span(line, col, end_line, end_col, start, end)


# precedence of binary operators (higher binds tighter); `not` sits between and / compare
_PREC = {"or": 1, "and": 2, "==": 4, "!=": 4, "<": 4, "<=": 4, ">": 4, ">=": 4, "in": 4,
         "not in": 4, "+": 5, "-": 5, "*": 6, "/": 6, "%": 6}
_NOT_PREC, _NEG_PREC = 3, 7


@dataclass(frozen=True, slots=True)
class _Op:
    """Internal: an operator token of a flat operator sequence."""

    op: str
    span: A.Span


@dataclass(frozen=True, slots=True)
class _Prefixed:
    """Internal: prefix operators (`not`, `-`) written before an operand."""

    ops: tuple[_Op, ...]
    operand: A.Expr
    span: A.Span


@dataclass(frozen=True, slots=True)
class _PrefixOp:
    """Internal: a prefix operator as the parser reads it (told apart from a binary one)."""

    op: str
    span: A.Span


def _operand(pre: list[_Op], terms: list[A.Expr]) -> Any:
    """One operand of an operator sequence: its terms side by side, after its prefixes."""
    term = terms[0] if len(terms) == 1 else _Juxt(tuple(terms), span=_join(terms[0].span,
                                                                           terms[-1].span))
    if not pre:
        return term
    return _Prefixed(tuple(pre), term, _join(pre[0].span, term.span))


def _group_ops(items: list) -> A.Expr:
    """Precedence climbing over [operand, _Op, operand, ...] (prefixes in _Prefixed)."""
    pos = 0

    def operand(min_prec: int) -> A.Expr:
        nonlocal pos
        item = items[pos]
        pos += 1
        if not isinstance(item, _Prefixed):
            return item
        return prefixed(item.ops, item.operand, min_prec)

    def prefixed(ops: tuple[_Op, ...], base: A.Expr, min_prec: int) -> A.Expr:
        op = ops[0]
        rest = ops[1:]
        if op.op == "not":
            if min_prec > _NOT_PREC:
                raise RQLSyntaxError(
                    "'not' cannot stand here without parentheses", span=op.span,
                    expected=["an expression"], hint="write the negation in parentheses: (not x)")
            inner = prefixed(rest, base, _NOT_PREC) if rest else base
            body = climb(inner, _NOT_PREC)
            return A.UnaryOp("not", body, span=_join(op.span, body.span))
        inner = prefixed(rest, base, _NEG_PREC) if rest else base
        return A.UnaryOp("-", inner, span=_join(op.span, inner.span))

    def climb(lhs: A.Expr, min_prec: int) -> A.Expr:
        nonlocal pos
        last_cmp = False
        while pos < len(items):
            op = items[pos]
            prec = _PREC[op.op]
            if prec < min_prec:
                break
            if prec == 4 and last_cmp:
                raise RQLSyntaxError("comparisons do not chain", span=op.span,
                                     hint="combine them with 'and': a < b and b < c")
            pos += 1
            rhs = operand(prec + 1)
            rhs = climb(rhs, prec + 1)
            lhs = A.BinOp(op.op, lhs, rhs, span=_join(lhs.span, rhs.span))
            last_cmp = prec == 4
        return lhs

    first = operand(0)
    return climb(first, 0)


class _ToAST(Transformer):
    """Parse tree -> AST, run inside the LALR parser (no tree is built).

    Only converts. Every rule and alias of the grammar must have a method here; this is
    checked when the grammar is loaded (``_check_coverage``), so grammar and AST cannot
    drift apart. Spans are propagated from tokens to the nodes built from them.
    """

    # No default hook: lark then builds its helper rules (`x+`, `_rule`) straight as the
    # Trees the parent rule inlines, two calls a reduction cheaper than through
    # Transformer.__default__. A rule without a method here is caught when the grammar
    # loads (_check_coverage). This transformer only runs inside the parser.
    __default__ = None

    # statements
    def start(self, ch):
        stmts = tuple(c for c in ch if isinstance(c, A.Stmt))
        span = _between(stmts[0], stmts[-1]) if stmts else A.NO_SPAN
        return A.Program(stmts, span=span)

    def expr_stmt(self, ch):
        return A.ExprStmt(ch[0], span=_sp(ch[0]))

    def define(self, ch):
        lhs, _, body = ch
        if isinstance(lhs, A.Name):
            names = [lhs]
        elif isinstance(lhs, _Juxt) and all(isinstance(i, A.Name) for i in lhs.items):
            names = list(lhs.items)
        else:
            raise RQLSyntaxError(
                "the left side of ':=' must be a name, or a function name and its parameters",
                span=lhs.span, expected=["a name"], hint="write `objects := ...` or `f x y := ...`",
            )
        head, params = names[0], names[1:]
        return A.Define(
            head.id, tuple(p.id for p in params), body, span=_between(lhs, body),
            name_span=head.span, param_spans=tuple(p.span for p in params),
        )

    # expressions
    def lambda_(self, ch):
        names = [t for t in ch[1:-2] if isinstance(t, Token)]
        return A.Lambda(tuple(str(t) for t in names), ch[-1], span=_between(ch[0], ch[-1]),
                        param_spans=tuple(_tok_span(t) for t in names))

    def opseq(self, ch):
        if len(ch) == 1:
            return ch[0]
        items: list = []  # [operand, _Op, operand, ...]
        pre: list[_Op] = []
        terms: list[A.Expr] = []
        for c in ch:
            if type(c) is _PrefixOp:
                pre.append(_Op(c.op, c.span))
            elif type(c) is _Op:
                items.append(_operand(pre, terms))
                items.append(c)
                pre, terms = [], []
            else:
                terms.append(c)
        items.append(_operand(pre, terms))
        if len(items) == 1 and not pre:
            return items[0]
        return _group_ops(items)

    def binop(self, ch):
        op = "not in" if len(ch) == 2 else str(ch[0])
        return _Op(op, _between(ch[0], ch[-1]))

    def prefix(self, ch):
        return _PrefixOp(str(ch[0]), _tok_span(ch[0]))

    def attr(self, ch):
        return A.Attr(ch[0], str(ch[2]), span=_between(ch[0], ch[2]))

    def string(self, ch):
        return A.Literal(decode_string(str(ch[0])), span=_tok_span(ch[0]))

    def number(self, ch):
        return A.Literal(_number(ch[0]), span=_tok_span(ch[0]))

    def true(self, ch):
        return A.Literal(True, span=_tok_span(ch[0]))

    def false(self, ch):
        return A.Literal(False, span=_tok_span(ch[0]))

    def null(self, ch):
        return A.Literal(None, span=_tok_span(ch[0]))

    def name(self, ch):
        return A.Name(str(ch[0]), span=_tok_span(ch[0]))

    def param(self, ch):
        return A.Param(str(ch[0])[1:], span=_tok_span(ch[0]))

    def list_(self, ch):
        items = tuple(c for c in ch if isinstance(c, A.Expr))
        return A.ListExpr(items, span=_between(ch[0], ch[-1]))

    def group(self, ch):
        inner = ch[1]
        if isinstance(inner, A.Template):
            return inner
        return _Group(inner, span=_between(ch[0], ch[2]))

    def fetch(self, ch):
        template = ch[1] if len(ch) == 2 else ch[2]  # FETCH chain, or FETCH ( template )
        return A.Fetch(template, span=_between(ch[0], template))

    # templates
    def path_bind(self, ch):
        name, _, chain = ch
        return A.Template(chain.nodes, chain.edges, str(name), span=_between(name, chain))

    def chain(self, ch):
        nodes = tuple(c for c in ch if isinstance(c, A.NodePattern))
        edges = tuple(c for c in ch if isinstance(c, A.EdgePattern))
        return A.Template(nodes, edges, span=_between(nodes[0], nodes[-1]))

    def node_pat(self, ch):
        lpar, var, _, label, props, rpar = ch
        return A.NodePattern(
            str(var) if var is not None else None,
            _label(label) if label is not None else None,
            props or (),
            span=_between(lpar, rpar),
            var_span=_tok_span(var) if var is not None else A.NO_SPAN,
        )

    def props(self, ch):
        return tuple(c for c in ch if isinstance(c, A.PropPred))

    def prop(self, ch):
        key, _, value = ch
        return A.PropPred(_label(key), value, span=_between(key, value))

    def connector(self, ch):
        parts = [c for c in ch if isinstance(c, Token)]
        spec = next((c for c in ch if isinstance(c, dict)), None)
        span = _between(parts[0], parts[-1])
        direction = _direction(parts, span)
        spec = spec or {}
        return A.EdgePattern(
            spec.get("var"), tuple(spec.get("types", ())), direction,
            spec.get("min", 1), spec.get("max", 1), spec.get("var_length", False),
            spec.get("props", ()), span=span, var_span=spec.get("var_span", A.NO_SPAN),
            type_spans=tuple(spec.get("type_spans", ())),
        )

    def edge_spec(self, ch):
        _, var, types, var_len, props, _ = ch
        spec: dict[str, Any] = {"props": props or ()}
        if var is not None:
            spec["var"] = str(var)
            spec["var_span"] = _tok_span(var)
        if types is not None:
            spec["types"] = [_label(t) for t in types]
            spec["type_spans"] = [_tok_span(t) for t in types]
        if var_len is not None:
            spec.update(var_len)
        return spec

    def colon_types(self, ch):
        return [t for t in ch if t.type in ("NAME", "STRING")]

    def string_types(self, ch):
        return [t for t in ch if t.type == "STRING"]

    def var_len(self, ch):
        _, lo, dots, hi = ch
        lo_v = _hops(lo) if lo is not None else None
        hi_v = _hops(hi) if hi is not None else None
        if dots is None:  # [*] or [*n]
            return {"var_length": True, "min": 1 if lo_v is None else lo_v, "max": lo_v}
        return {"var_length": True, "min": 1 if lo_v is None else lo_v, "max": hi_v}


def _label(tok: Token) -> str:
    return decode_string(str(tok)) if tok.type == "STRING" else str(tok)


def _hops(tok: Token) -> int:
    raw = str(tok)
    if not raw.isdigit():
        raise RQLSyntaxError(f"path length must be a whole number, not {raw}",
                             span=_tok_span(tok), expected=["a whole number"])
    return int(raw)


def _direction(parts: list[Token], span: A.Span) -> A.Direction:
    kinds = {p.type for p in parts}
    if "ARROW" in kinds and "LARROW" in kinds:
        if parts[0].type == "LARROW":  # <-[e]-> : either direction, like Cypher
            return "both"
        raise RQLSyntaxError(
            "an edge cannot point both ways", span=span, expected=["'->'", "'<-'", "'-'"],
            hint="use (a) -> (b), (a) <- (b), or (a) - (b) for either direction",
        )
    if "ARROW" in kinds:
        return "out"
    if "LARROW" in kinds:
        return "in"
    return "both"


# -- arity-directed application ----------------------------------------------------------


@dataclass(frozen=True, slots=True)
class _Sig:
    arity: int | None  # None: unknown (a parameter)
    fn_slots: frozenset[int] = frozenset()


_UNKNOWN = _Sig(None)
_BUILTIN_SIGS = {
    name: _Sig(len(kinds), frozenset(i for i, k in enumerate(kinds) if k in ("fn", "key")))
    for name, kinds in SIGNATURES.items()
}


#: nodes the resolver returns as they are (nothing under them to resolve)
_LEAVES = frozenset({A.Name, A.Literal, A.Param})


class _Resolver:
    """Rewrites _Juxt / _Group into Apply trees using the arities in scope."""

    def __init__(self) -> None:
        self.globals: dict[str, _Sig] = dict(_BUILTIN_SIGS)

    def lookup(self, name: str, local: dict[str, _Sig]) -> _Sig | None:
        return local.get(name) or self.globals.get(name)

    def program(self, prog: A.Program) -> A.Program:
        out: list[A.Stmt] = []
        for st in prog.statements:
            if isinstance(st, A.Define):
                local = {p: _UNKNOWN for p in st.params}
                body = self.expr(st.body, local)
                if st.params:
                    sig = _Sig(len(st.params), self.fn_slots(body, st.params))
                elif isinstance(body, A.Lambda):
                    sig = _Sig(len(body.params), self.fn_slots(body.body, body.params))
                else:
                    sig = _Sig(0)
                if st.name not in SIGNATURES:  # redefinition is an analysis error
                    self.globals[st.name] = sig
                out.append(A.Define(st.name, st.params, body, span=st.span,
                                    name_span=st.name_span, param_spans=st.param_spans))
            else:
                assert isinstance(st, A.ExprStmt)
                out.append(A.ExprStmt(self.expr(st.expr, {}), span=st.span))
        return A.Program(tuple(out), span=prog.span)

    def fn_slots(self, body: A.Expr, params: tuple[str, ...]) -> frozenset[int]:
        """Which parameters the body uses as functions (so callers pass names unapplied)."""
        slots: set[int] = set()
        for n in A.walk(body):
            if not isinstance(n, A.Apply):
                continue
            if isinstance(n.fn, A.Name) and n.fn.id in params:
                slots.add(params.index(n.fn.id))
            sig = self.globals.get(n.fn.id) if isinstance(n.fn, A.Name) else None
            if sig is not None:
                for i, arg in enumerate(n.args):
                    if i in sig.fn_slots and isinstance(arg, A.Name) and arg.id in params:
                        slots.add(params.index(arg.id))
        return frozenset(slots)

    def expr(self, e: A.Expr, local: dict[str, _Sig]) -> A.Expr:
        if type(e) in _LEAVES:
            return e
        match e:
            case _Juxt(items=items):
                return self.juxt(items, local)
            case _Group(expr=inner):
                return self.expr(inner, local)
            case A.Fetch(template=t):
                return A.Fetch(self.template(t, local), span=e.span)
            case A.Apply(fn=fn, args=args):
                return A.Apply(self.expr(fn, local), tuple(self.expr(a, local) for a in args),
                               span=e.span)
            case A.Lambda(params=params, body=body):
                inner = {**local, **{p: _UNKNOWN for p in params}}
                return A.Lambda(params, self.expr(body, inner), span=e.span,
                                param_spans=e.param_spans)
            case A.BinOp(op=op, left=left, right=right):
                return A.BinOp(op, self.expr(left, local), self.expr(right, local), span=e.span)
            case A.UnaryOp(op=op, operand=o):
                return A.UnaryOp(op, self.expr(o, local), span=e.span)
            case A.Attr(obj=o, name=name):
                return A.Attr(self.expr(o, local), name, span=e.span)
            case A.ListExpr(items=items):
                return A.ListExpr(tuple(self.expr(i, local) for i in items), span=e.span)
        return e

    def template(self, t: A.Template, local: dict[str, _Sig]) -> A.Template:
        if all(type(p.value) in _LEAVES for n in (*t.nodes, *t.edges) for p in n.props):
            return t  # nothing to resolve (the usual case: literals and names)
        nodes = tuple(
            A.NodePattern(
                n.var, n.type,
                tuple(A.PropPred(p.key, self.expr(p.value, local), span=p.span) for p in n.props),
                span=n.span, var_span=n.var_span,
            )
            for n in t.nodes
        )
        edges = tuple(  # edge conditions (B: -[:T {k: v}]->)
            replace(e, props=tuple(
                A.PropPred(p.key, self.expr(p.value, local), span=p.span) for p in e.props))
            if e.props else e for e in t.edges)
        return A.Template(nodes, edges, t.path_var, span=t.span)

    def juxt(self, items: tuple[A.Expr, ...], local: dict[str, _Sig]) -> A.Expr:
        pos = 0

        def term(fn_slot: bool) -> A.Expr:
            nonlocal pos
            raw = items[pos]
            pos += 1
            if isinstance(raw, A.Name) and not fn_slot:
                sig = self.lookup(raw.id, local)
                if sig is not None and sig.arity:
                    args: list[A.Expr] = []
                    for i in range(sig.arity):
                        if pos >= len(items):
                            break
                        args.append(term(i in sig.fn_slots))
                    if args:
                        return A.Apply(raw, tuple(args), span=_join(raw.span, args[-1].span))
                return raw
            return self.expr(raw, local)

        head = term(False)
        while pos < len(items):
            rest: list[A.Expr] = []
            while pos < len(items):
                rest.append(term(False))
            head = A.Apply(head, tuple(rest), span=_join(head.span, rest[-1].span))
        return head


# -- errors --------------------------------------------------------------------------------

_DESCRIBE = {
    "NAME": "a name", "PARAM": "a $parameter", "NUMBER": "a number", "STRING": "a string",
    "_NL": "a newline", "$END": "end of program", "ARROW": "'->'", "LARROW": "'<-'",
    "LAMBDA": "'\\' (a lambda)",
}
_EXPR_START = {"NAME", "PARAM", "NUMBER", "STRING", "LPAR", "LSQB", "FETCH", "TRUE", "FALSE",
               "NULL", "MINUS", "NOT", "LAMBDA"}
_OPERATORS = {"EQ", "NE", "LT", "LE", "GT", "GE", "IN", "PLUS", "MINUS", "STAR", "SLASH",
              "PERCENT", "AND", "OR", "NOT", "DOT"}


@lru_cache(maxsize=1)
def _terminal_text() -> dict[str, str]:
    out: dict[str, str] = {}
    for t in _lark().terminals:
        if t.name in _DESCRIBE:
            out[t.name] = _DESCRIBE[t.name]
        elif t.pattern.type == "str":
            out[t.name] = repr(t.pattern.value)
    out.update(_DESCRIBE)
    return out


def _expected(names: set[str]) -> list[str]:
    names = set(names)
    out: list[str] = []
    if len(names & _EXPR_START) >= 5:
        names -= _EXPR_START
        out.append("an expression")
    if len(names & _OPERATORS) >= 5:
        names -= _OPERATORS
        out.append("an operator")
    text = _terminal_text()
    out += sorted(text.get(n, n) for n in names)
    return out


def _end_span(source: str) -> A.Span:
    """Just after the last non-blank character (where the program stops short)."""
    end = len(source.rstrip())
    head = source[:end]
    line = head.count("\n") + 1
    col = end - (head.rfind("\n") + 1) + 1
    return A.Span(line, col, line, col + 1, end, end)


def _unclosed(source: str) -> Token | None:
    stack: list[Token] = []
    try:
        for tok in _lark().lex(source):
            if tok.type in OPEN:
                stack.append(tok)
            elif tok.type in CLOSE and stack:
                stack.pop()
    except UnexpectedInput:
        pass
    return stack[-1] if stack else None


def _accepts(exc: UnexpectedInput) -> set[str]:
    """The terminals the parser really accepts here (LALR lookaheads over-approximate)."""
    try:
        acc = exc.accepts if isinstance(exc, UnexpectedToken) else None
    except Exception:  # the interactive parser cannot always replay; fall back
        acc = None
    return set(acc or getattr(exc, "expected", ()) or ())


def _syntax_error(exc: UnexpectedInput, source: str) -> RQLSyntaxError:
    hint = None
    if isinstance(exc, UnexpectedCharacters):
        ch = source[exc.pos_in_stream] if exc.pos_in_stream < len(source) else ""
        line, col = exc.line, exc.column
        span = A.Span(line, col, line, col + 1, exc.pos_in_stream, exc.pos_in_stream + 1)
        expected: list[str] = []
        if ch and ch in "'\"‘“":
            msg = "unterminated string"
            expected = ["a closing quote"]
            hint = "close the string on the same line"
        else:
            msg = f"unexpected character {ch!r}"
        return RQLSyntaxError(msg, span=span, source=source, expected=expected, hint=hint)
    if isinstance(exc, UnexpectedToken) and exc.token.type != "$END":
        tok = exc.token
        span = _tok_span(tok)
        expected = set(_accepts(exc))
        desc = _terminal_text().get(tok.type, tok.type)
        if tok.type in ("NAME", "NUMBER", "STRING", "PARAM"):
            desc = f"{desc} {str(tok)!r}"
        msg = f"unexpected {desc}"
        if tok.type == "_NL":
            msg = "unexpected end of line"
        if tok.type == "COMMA" and "RPAR" in expected:
            hint = "functions are applied by juxtaposition: write `f a b`, not `f(a, b)`"
        elif tok.type == "EQUAL":
            hint = "use ':=' to define a name and '==' to compare"
        elif tok.type == "LARROW" and "LARROW" not in expected:
            hint = "'<-' is an arrow; to compare with a negative number write '< -'"
        elif tok.type == "LSQB" and "LPAR" in expected and "LSQB" not in expected:
            hint = "an edge goes between two node patterns: (a) -> [e] -> (b)"
        return RQLSyntaxError(msg, span=span, source=source, expected=_expected(expected),
                              hint=hint)
    expected = set(_accepts(exc))
    opener = _unclosed(source)
    if opener is not None:
        hint = f"the {str(opener)!r} at line {opener.line}, column {opener.column} is not closed"
    return RQLSyntaxError("unexpected end of program", span=_end_span(source), source=source,
                          expected=_expected(expected), hint=hint)


# -- public ----------------------------------------------------------------------------------


def parse(source: str) -> A.Program:
    """Parse an RQL program into its resolved AST.

    Raises :class:`~rql.errors.RQLSyntaxError` (positioned, with what was expected) on
    bad text. Example: ``parse("count (fetch (v:Concept))")``.
    """
    if not isinstance(source, str):
        raise RQLSyntaxError(f"an RQL program is text, not {type(source).__name__}")
    if len(source) > MAX_PROGRAM_CHARS:
        raise RQLLimitError(f"program is {len(source)} characters; the limit is "
                            f"{MAX_PROGRAM_CHARS}")
    try:
        prog = _lark().parse(source)
        prog = _Resolver().program(prog)
    except (UnexpectedEOF, UnexpectedToken, UnexpectedCharacters) as exc:
        raise _syntax_error(exc, source) from None
    except VisitError as exc:
        if isinstance(exc.orig_exc, RQLError):
            raise exc.orig_exc.attach_source(source) from None
        raise
    except RQLError as exc:
        raise exc.attach_source(source) from None
    except RecursionError:
        raise RQLLimitError("program is nested too deeply", source=source) from None
    if not prog.statements:
        raise RQLSyntaxError("empty program", span=_end_span(source), source=source,
                             expected=["an expression"],
                             hint="e.g. fetch ({name: 'Human'}) -> ['CanUse'] -> (v)")
    return prog


def parse_expr(source: str) -> A.Expr:
    """Parse a single expression (the program must be one expression statement)."""
    prog = parse(source)
    if len(prog.statements) != 1 or not isinstance(prog.statements[0], A.ExprStmt):
        raise RQLSyntaxError("expected a single expression", span=prog.span, source=source)
    return prog.statements[0].expr
