"""RQL errors: one root class, a subclass per kind, each positioned in the program text.

Every error carries ``line`` / ``column`` (1-based; 0 when it has no position), a caret
``excerpt`` of the offending line, what was ``expected`` and an optional ``hint``, plus
the ``http_status`` the API answers with. ``to_dict()`` is the error's JSON body.

Example::

    >>> try:
    ...     rql.parse("fetch (a) -> ['CanUse' -> (b)")
    ... except RQLError as e:
    ...     print(e)
    syntax error at line 1, column 24: unexpected '->'
      fetch (a) -> ['CanUse' -> (b)
                             ^^
    expected: ',', ']', '|', '*'
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from rql.ast import NO_SPAN, Span


class RQLError(Exception):
    """Root of every RQL error; catch this one to catch them all."""

    kind = "error"
    http_status = 400

    def __init__(
        self,
        message: str,
        *,
        span: Span | None = None,
        source: str | None = None,
        expected: Iterable[str] = (),
        hint: str | None = None,
    ) -> None:
        super().__init__(message)
        self.message = message
        self.span = span or NO_SPAN
        self.expected = list(expected)
        self.hint = hint
        self.source: str | None = None
        self.excerpt = ""
        if source is not None:
            self.attach_source(source)

    # -- position ------------------------------------------------------------------------
    @property
    def line(self) -> int:
        return self.span.line

    @property
    def column(self) -> int:
        return self.span.column

    def attach_source(self, source: str) -> RQLError:
        """Fill in the caret excerpt from the program text (once); returns self."""
        if self.source is not None:
            return self
        self.source = source
        self.excerpt = caret_excerpt(source, self.span)
        return self

    # -- rendering -----------------------------------------------------------------------
    def __str__(self) -> str:
        where = f" at line {self.line}, column {self.column}" if self.line else ""
        parts = [f"{self.kind.replace('_', ' ')} error{where}: {self.message}"]
        if self.excerpt:
            parts += ["  " + ln for ln in self.excerpt.split("\n")]
        if self.expected:
            parts.append("expected: " + ", ".join(self.expected))
        if self.hint:
            parts.append("hint: " + self.hint)
        return "\n".join(parts)

    def to_dict(self) -> dict[str, Any]:
        """The JSON body of this error (the API wraps it in its error envelope)."""
        return {
            "kind": self.kind,
            "message": self.message,
            "line": self.span.line,
            "column": self.span.column,
            "end_line": self.span.end_line,
            "end_column": self.span.end_column,
            "excerpt": self.excerpt,
            "expected": self.expected,
            "hint": self.hint,
            "http_status": self.http_status,
        }


class RQLSyntaxError(RQLError):
    """The text is not an RQL program."""

    kind = "syntax"
    http_status = 400


class RQLAnalysisError(RQLError):
    """The program parses but cannot mean anything: unknown names, arities, edge types."""

    kind = "analysis"
    http_status = 422


class RQLTypeError(RQLAnalysisError):
    """A value of the wrong kind (found statically where possible, else while running)."""

    kind = "type"


class RQLLimitError(RQLError):
    """A configured bound (path length, result size, time budget) was exceeded."""

    kind = "limit"
    http_status = 422


class RQLStoreError(RQLError):
    """The graph store failed while answering (the program itself may be fine)."""

    kind = "store"
    http_status = 503


class RQLNotFoundError(RQLError):
    """Something the program names explicitly does not exist (``node 'no.such.handle'``)."""

    kind = "not_found"
    http_status = 404


class RQLUnsupportedError(RQLError):
    """The Cypher generator cannot express this (part of a) program exactly; the caller may
    run it with the interpreter instead (rql/cypher.py says what it covers)."""

    kind = "unsupported"
    http_status = 422


ERROR_KINDS: tuple[type[RQLError], ...] = (
    RQLSyntaxError, RQLAnalysisError, RQLTypeError, RQLLimitError, RQLStoreError,
    RQLNotFoundError,
)


EXCERPT_MAX = 160  # characters of a long line shown around the span


def caret_excerpt(source: str, span: Span) -> str:
    """The span's first line and a caret line under it (``^`` for each spanned column);
    of a line longer than ``EXCERPT_MAX``, the window around the span, with ``…`` marks."""
    if not span.line:
        return ""
    lines = source.split("\n")
    if span.line > len(lines):
        return ""
    text = lines[span.line - 1].rstrip("\r")
    start = max(span.column - 1, 0)
    if span.end_line == span.line and span.end_column > span.column:
        stop = span.end_column - 1
    else:
        stop = max(len(text), start + 1)
    stop = max(stop, start + 1)
    if len(text) > EXCERPT_MAX:  # a window around the culprit, not a 100 KB line
        lo = max(0, min(start - EXCERPT_MAX // 3, len(text) - EXCERPT_MAX))
        hi = lo + EXCERPT_MAX
        text = ("…" if lo else "") + text[lo:hi] + ("…" if hi < len(text) else "")
        shift = lo - (1 if lo else 0)
        start, stop = start - shift, min(stop, hi) - shift
        stop = max(stop, start + 1)
    # keep tabs so the caret lines up under the text whatever the tab width
    pad = "".join(ch if ch == "\t" else " " for ch in text[:start])
    return f"{text}\n{pad}{'^' * (stop - start)}"
