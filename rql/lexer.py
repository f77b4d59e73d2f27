"""RQL's lexing layer for lark: a post-lexer for significant newlines (off-side line
continuation) and a tight-loop lexer with the same tokens and errors as lark's basic lexer,
both through lark's public hooks (``postlex=``, ``lexer=``): no private name of lark."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from lark import Token
from lark.exceptions import UnexpectedCharacters
from lark.lexer import Lexer

OPEN = {"LPAR", "LSQB", "LBRACE"}
CLOSE = {"RPAR", "RSQB", "RBRACE"}
# a line ending in one of these continues on the next line
_CONT_AFTER = {
    "ARROW", "LARROW", "MINUS", "PLUS", "STAR", "SLASH", "PERCENT", "EQ", "NE", "LT", "LE",
    "GT", "GE", "AND", "OR", "NOT", "IN", "DEFINE", "COMMA", "DOT", "LAMBDA", "EQUAL",
    "FETCH", "COLON", "PIPE", "DOTDOT",
}
# a line starting with one of these continues the previous line
_CONT_BEFORE = {"ARROW", "LARROW", "DOT", "AND", "OR"}


class PostLex:
    """Make newlines significant only where they can end a statement.

    A newline is dropped inside (), [] and {}, after a token that cannot end a statement
    (an arrow, an operator, ':='), before a line that starts with an arrow, '.', 'and' or
    'or', and before a line indented further than the first line of its statement (the
    off-side rule, as in Haskell), so long expressions can span lines.
    """

    always_accept = ("_NL",)

    def process(self, stream):
        depth = 0
        prev: str | None = None
        pending: Token | None = None
        stmt_col = 0
        for tok in stream:
            kind = tok.type
            if kind == "_NL":
                if depth == 0 and prev not in _CONT_AFTER and prev not in (None, "SEMI"):
                    pending = pending or tok
                continue
            if pending is not None:
                if kind not in _CONT_BEFORE and (tok.column or 0) <= stmt_col:
                    yield pending
                    prev = "_NL"
                pending = None
            if prev in (None, "_NL", "SEMI"):
                stmt_col = tok.column or 0
            if kind in OPEN:
                depth += 1
            elif kind in CLOSE and depth:
                depth -= 1
            yield tok
            prev = kind


def _may_hold_newline(regexp: str) -> bool:
    """Whether a terminal's regexp can match a newline (lark's own test, on public data)."""
    return ("\n" in regexp or "\\n" in regexp or "\\s" in regexp or "[^" in regexp
            or ("(?s" in regexp and "." in regexp))


class RQLToken(Token):
    """A lark Token made in the lexer's loop: ``Token(...)`` goes through a deprecation
    shim (two calls a token); this sets the public token fields itself."""

    __slots__ = ()


class RQLLexer(Lexer):
    """RQL's lexer, plugged into lark through its public custom-lexer hook (``lexer=``).

    The same tokens and errors as lark's basic lexer, built from the public terminal
    definitions lark hands over (``lexer_conf.terminals``): terminals ordered as lark orders
    them (priority, longest possible match, longest literal, name), one compiled regex,
    keywords the NAME regex also matches looked up in a dict, lines counted only in the
    terminals that can hold a newline. lark's own loop makes about ten Python calls a
    token, this one two: lark's parse of the paper's examples takes a fifth to a quarter
    less time (bench/lexer_bench.py: 6.6.1 107 -> 84 us, 6.7.1 352 -> 260 us).
    """

    def __init__(self, lexer_conf: Any) -> None:
        if lexer_conf.use_bytes:
            raise ValueError("the RQL lexer reads text, not bytes")
        terminals = sorted(lexer_conf.terminals, key=lambda t: (
            -t.priority, -t.pattern.max_width, -len(t.pattern.value), t.name))
        re_, flags = lexer_conf.re_module, lexer_conf.g_regex_flags
        strs = [t for t in terminals if t.pattern.type == "str"]
        # keyword -> terminal, per regex terminal that also matches it (as lark's "unless")
        self.keywords: dict[str, dict[str, str]] = {}
        embedded: set[str] = set()
        for retok in terminals:
            if retok.pattern.type != "re":
                continue
            regexp = retok.pattern.to_regexp()
            for strtok in strs:
                value = strtok.pattern.value
                if strtok.priority != retok.priority or not re_.fullmatch(regexp, value, flags):
                    continue
                if strtok.pattern.flags:  # e.g. "fetch"i: a dict lookup cannot say
                    raise ValueError(f"terminal {strtok.name}: flagged keywords are not supported")
                self.keywords.setdefault(retok.name, {})[value] = strtok.name
                if set(strtok.pattern.flags) <= set(retok.pattern.flags):
                    embedded.add(strtok.name)
        scanned = [t for t in terminals if t.name not in embedded]
        self.match = re_.compile("|".join(
            f"(?P<{t.name}>{t.pattern.to_regexp()})" for t in scanned), flags).match
        self.ignore = frozenset(lexer_conf.ignore)
        self.newline_types = frozenset(
            t.name for t in terminals if _may_hold_newline(t.pattern.to_regexp()))
        self.allowed = {t.name for t in scanned} - self.ignore
        self.terminals_by_name = {t.name: t for t in lexer_conf.terminals}

    def lex(self, data: Any, *_: Any) -> Iterator[Token]:  # type: ignore[override]
        """Tokens of ``data`` (the program text); raises lark's UnexpectedCharacters."""
        text: str = getattr(data, "text", data)  # lark >= 1.2 may hand over a TextSlice
        match, keywords = self.match, self.keywords
        ignore, newline_types = self.ignore, self.newline_types
        pos, end, line, line_start = 0, len(text), 1, 0
        last: Token | None = None
        new = str.__new__
        while pos < end:
            m = match(text, pos)
            if m is None:
                raise UnexpectedCharacters(
                    text, pos, line, pos - line_start + 1, allowed=self.allowed or
                    {"<END-OF-FILE>"}, token_history=last and [last],
                    terminals_by_name=self.terminals_by_name)
            kind = m.lastgroup
            stop = m.end()
            col = pos - line_start + 1
            start_line = line
            if kind in newline_types:
                value = m.group()
                n = value.count("\n")
                if n:
                    line += n
                    line_start = pos + value.rindex("\n") + 1
            if kind in ignore:
                pos = stop
                continue
            value = m.group()
            if kind in keywords:
                kind = keywords[kind].get(value, kind)
            last = tok = new(RQLToken, value)
            tok.type, tok.value, tok.start_pos, tok.end_pos = kind, value, pos, stop
            tok.line, tok.column, tok.end_line = start_line, col, line
            tok.end_column = stop - line_start + 1
            pos = stop
            yield tok
