"""RQL's own lexer (rql/lexer.py, plugged in through lark's public ``lexer=`` hook) against
lark's basic lexer on the same grammar: the same tokens (kind, text, every position) and
the same errors at the same place, for every program of the case files and for generated
text. A differential test: lark's lexer is the reference."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from lark import Lark
from lark.exceptions import UnexpectedCharacters

from rql.lexer import RQLLexer
from rql.parser import GRAMMAR_PATH

CASES = Path(__file__).parent / "rql_cases"


@pytest.fixture(scope="module")
def lexers() -> tuple[Lark, RQLLexer]:
    reference = Lark(GRAMMAR_PATH.read_text(encoding="utf-8"), parser="lalr", lexer="basic")
    return reference, RQLLexer(reference.lexer_conf)


def _tokens(stream) -> tuple[list[tuple], tuple | None]:
    out: list[tuple] = []
    try:
        for t in stream:
            out.append((t.type, str(t), t.start_pos, t.line, t.column, t.end_line,
                        t.end_column, t.end_pos))
    except UnexpectedCharacters as exc:
        return out, (exc.pos_in_stream, exc.line, exc.column)
    return out, None


def _same(lexers: tuple[Lark, RQLLexer], text: str) -> None:
    reference, ours = lexers
    assert _tokens(ours.lex(text)) == _tokens(reference.lex(text)), text


def _programs() -> list[str]:
    out: list[str] = []

    def walk(doc: object) -> None:
        if isinstance(doc, dict):
            for key, value in doc.items():
                if key == "program" and isinstance(value, str):
                    out.append(value)
                else:
                    walk(value)
        elif isinstance(doc, list):
            for item in doc:
                walk(item)

    for path in sorted(CASES.glob("*.yaml")):
        walk(yaml.safe_load(path.read_text(encoding="utf-8")))
    return out


def test_every_case_program_lexes_as_lark_lexes_it(lexers) -> None:
    programs = _programs()
    assert len(programs) > 100  # the case files are there
    for text in programs:
        _same(lexers, text)


@pytest.mark.parametrize("text", [
    "", "fetch", "fetchx", "x_fetch := 1", "# only a comment\n", "a\n\n  b\r\nc",
    "'unterminated", "'a\\'b' \"c\\\"d\" ‘x′ “y”", "1.5e-3 .. 2", "λx → x", "\\x -> x",
    "f @ g", "$p $", "a <- b ← c", "{name: 'Human'}", "x\tis\fok", "é",
])
def test_edge_cases_lex_as_lark_lexes_them(lexers, text: str) -> None:
    _same(lexers, text)


ALPHABET = st.sampled_from(list("abfhnt_x019 .,:;=<>-+*/%|()[]{}'\"\\$#@\n\t") +
                           ["fetch", "and", "or", "in", "not", "true", "null", "λ", "→",
                            "←", "‘", "′", "“", "”", ":=", "->", "<-", "..", "\r\n"])


@settings(max_examples=300, deadline=None)
@given(st.lists(ALPHABET, max_size=40).map("".join))
def test_generated_text_lexes_as_lark_lexes_it(lexers, text: str) -> None:
    _same(lexers, text)
