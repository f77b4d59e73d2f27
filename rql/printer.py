"""Print an RQL AST back as program text that parses to the same AST.

``parse(print_program(p)) == p`` for every ``p`` that ``parse`` returns (spans aside):
the printer adds parentheses wherever the grammar or arity-directed application could
group differently, and never relies on layout. ``unicode=True`` writes ``λ`` and ``→``.
"""

from __future__ import annotations

import re

from rql import ast as A
from rql.builtins import SIGNATURES

_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*\Z")
_KEYWORDS = {"fetch", "and", "or", "not", "in", "true", "false", "null"}
_LEVEL = {"or": 1, "and": 2, "==": 4, "!=": 4, "<": 4, "<=": 4, ">": 4, ">=": 4, "in": 4,
          "not in": 4, "+": 5, "-": 5, "*": 6, "/": 6, "%": 6}
_ATOM = 9


def quote(s: str) -> str:
    """A single-quoted RQL string literal for ``s``."""
    out = []
    for ch in s:
        if ch == "\\":
            out.append("\\\\")
        elif ch == "'":
            out.append("\\'")
        elif ch == "\n":
            out.append("\\n")
        elif ch == "\t":
            out.append("\\t")
        elif ch == "\r":
            out.append("\\r")
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return "'" + "".join(out) + "'"


def _label(s: str) -> str:
    return s if _IDENT.match(s) and s not in _KEYWORDS else quote(s)


class _Printer:
    def __init__(self, functions: set[str], unicode: bool) -> None:
        self.functions = functions | set(SIGNATURES)
        self.lam = "λ" if unicode else "\\"
        self.arrow = "→" if unicode else "->"
        self.larrow = "←" if unicode else "<-"

    def stmt(self, st: A.Stmt) -> str:
        if isinstance(st, A.Define):
            head = " ".join((st.name, *st.params))
            return f"{head} := {self.expr(st.body, 0)}"
        assert isinstance(st, A.ExprStmt)
        return self.expr(st.expr, 0)

    def expr(self, e: A.Expr, level: int) -> str:
        text, own = self._expr(e)
        return f"({text})" if own < level else text

    def _expr(self, e: A.Expr) -> tuple[str, int]:
        match e:
            case A.Literal(value=v):
                return self.literal(v)
            case A.ListExpr(items=items):
                return "[" + ", ".join(self.expr(i, 0) for i in items) + "]", _ATOM
            case A.Name(id=name):
                return name, _ATOM
            case A.Param(name=name):
                return "$" + name, _ATOM
            case A.Attr(obj=o, name=name):
                return f"{self.expr(o, _ATOM)}.{name}", _ATOM
            case A.Apply(fn=fn, args=args):
                parts = [self.expr(fn, _ATOM)] + [self.arg(a) for a in args]
                return " ".join(parts), 8
            case A.Lambda(params=params, body=body):
                return f"{self.lam}{' '.join(params)} {self.arrow} {self.expr(body, 0)}", 0
            case A.UnaryOp(op="not", operand=o):
                return f"not {self.expr(o, 3)}", 3
            case A.UnaryOp(op=op, operand=o):
                return f"{op}{self.expr(o, 7)}", 7
            case A.BinOp(op=op, left=left, right=right):
                lv = _LEVEL[op]
                if lv == 4:  # comparisons do not chain
                    return f"{self.expr(left, 5)} {op} {self.expr(right, 5)}", 4
                return f"{self.expr(left, lv)} {op} {self.expr(right, lv + 1)}", lv
            case A.Fetch(template=t):
                return "fetch " + self.template(t), 0
        raise TypeError(f"cannot print {type(e).__name__}")

    def arg(self, a: A.Expr) -> str:
        if isinstance(a, A.Name) and a.id in self.functions:
            return f"({a.id})"  # bare, it would take the following arguments
        return self.expr(a, _ATOM)

    def literal(self, v: object) -> tuple[str, int]:
        if v is None:
            return "null", _ATOM
        if v is True:
            return "true", _ATOM
        if v is False:
            return "false", _ATOM
        if isinstance(v, str):
            return quote(v), _ATOM
        text = repr(v)
        return text, (7 if text.startswith("-") else _ATOM)

    def template(self, t: A.Template) -> str:
        parts = [self.node(t.nodes[0])]
        for e, n in zip(t.edges, t.nodes[1:], strict=True):
            parts += [self.edge(e), self.node(n)]
        body = "".join(parts)
        return f"{t.path_var} = {body}" if t.path_var else body

    def node(self, n: A.NodePattern) -> str:
        inner = n.var or ""
        if n.type is not None:
            inner += ":" + _label(n.type)
        if n.props:
            props = ", ".join(f"{_label(p.key)}: {self.expr(p.value, 0)}" for p in n.props)
            inner += (" " if inner else "") + "{" + props + "}"
        return f"({inner})"

    def edge(self, e: A.EdgePattern) -> str:
        spec = e.var or ""
        if e.types:
            spec += ":" + "|".join(quote(t) for t in e.types)
        if e.var_length:
            if e.max_hops is None:
                spec += "*" if e.min_hops == 1 else f"*{e.min_hops}.."
            elif e.min_hops == e.max_hops:
                spec += f"*{e.min_hops}"
            else:
                spec += f"*{e.min_hops}..{e.max_hops}"
        if e.props:
            props = ", ".join(f"{_label(p.key)}: {self.expr(p.value, 0)}" for p in e.props)
            spec += (" " if spec else "") + "{" + props + "}"
        left, right = {"out": ("-", self.arrow), "in": (self.larrow, "-"),
                       "both": ("-", "-")}[e.direction]
        if not spec:
            return {"out": self.arrow, "in": self.larrow, "both": "-"}[e.direction]
        return f"{left}[{spec}]{right}"


def _function_names(p: A.Program) -> set[str]:
    out: set[str] = set()
    for st in p.statements:
        if isinstance(st, A.Define) and (st.params or isinstance(st.body, A.Lambda)):
            out.add(st.name)
    return out


def print_program(p: A.Program, *, unicode: bool = False) -> str:
    """The program as text, one statement per line."""
    pr = _Printer(_function_names(p), unicode)
    return "\n".join(pr.stmt(st) for st in p.statements)


def print_expr(e: A.Expr, *, unicode: bool = False, functions: set[str] | None = None) -> str:
    """One expression as text (``functions``: user function names in scope)."""
    return _Printer(functions or set(), unicode).expr(e, 0)
