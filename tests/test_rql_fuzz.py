"""Property-based tests: random and mutated programs only ever raise RQLError, programs
generated from rql/grammar.lark either parse or break a rule the parser names, and the
printer's output parses back to the same AST (every generated program must parse: none is
skipped)."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.lark import from_lark
from lark import Lark
from lark.lexer import PatternStr
from rql_conformance import GRAPHS_DIR, build_graph, load_cases

import rql
from engine.memory import MemoryStore
from rql.errors import RQLError, RQLLimitError, RQLSyntaxError

_GRAPH: MemoryStore | None = None
LIMITS = {"limit": 50, "max_limit": 200, "max_path_length": 3, "time_budget_s": 0.05}
SETTINGS = settings(max_examples=150, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow])


def graph() -> MemoryStore:
    global _GRAPH
    if _GRAPH is None:
        import yaml

        _GRAPH = MemoryStore()
        build_graph(_GRAPH, yaml.safe_load((GRAPHS_DIR / "small.yaml").read_text()))
    return _GRAPH


def run_any(text: str) -> None:
    """Parse, analyze, run: either an answer or an RQLError, nothing else."""
    try:
        rql.execute(graph(), text, params={"p": "a", "n": 1}, limits=LIMITS)
    except RQLError as err:
        str(err)
        err.to_dict()


TOKENS = [
    "fetch", "(", ")", "[", "]", "{", "}", "->", "<-", "-", "→", "←", "λ", "\\", "x", "y", "n",
    "map", "filter", "count", "take", "rank", "sort_by", "flatten", "distinct", "name", "node",
    "belief", "length", "nodes", "'a'", "'alpha'", "1", "0", "2.5", ":", ":=", ";", "\n", ",",
    "*", "..", "|", "$p", "$n", "$q", "=", "==", "<", ">=", "and", "or", "not", "in", ".",
    "'IsTypeOf'", "IsTypeOf", "HasPart", "true", "null", "+", "/", "%", "{name: 'alpha'}",
    "{handle: x}", "(v)", "(:Word)", "[*1..2]", "[*]", "[e]", "f", "f x := x", "#c\n", "  ",
    "‘a′", "p =",
]
token_soup = st.lists(st.sampled_from(TOKENS), min_size=1, max_size=25).map(" ".join)
token_glued = st.lists(st.sampled_from(TOKENS), min_size=1, max_size=25).map("".join)


@SETTINGS
@given(token_soup)
def test_token_soup_raises_only_rql_errors(text: str) -> None:
    run_any(text)


@SETTINGS
@given(token_glued)
def test_glued_tokens_raise_only_rql_errors(text: str) -> None:
    run_any(text)


@SETTINGS
@given(st.text(max_size=60))
def test_random_text_raises_only_rql_errors(text: str) -> None:
    run_any(text)


VALID = sorted({c.program for c in load_cases() if c.error is None})


@st.composite
def mutated(draw: st.DrawFn) -> str:
    text = draw(st.sampled_from(VALID))
    for _ in range(draw(st.integers(1, 3))):
        if not text:
            break
        i = draw(st.integers(0, len(text) - 1))
        op = draw(st.sampled_from(["delete", "insert", "replace", "cut", "dup"]))
        ch = draw(st.sampled_from(list("()[]{}-><:=;,.'*|$λ→\\ \nxa1") + TOKENS))
        if op == "delete":
            text = text[:i] + text[i + 1:]
        elif op == "insert":
            text = text[:i] + ch + text[i:]
        elif op == "replace":
            text = text[:i] + ch + text[i + 1:]
        elif op == "cut":
            text = text[:i]
        else:
            j = draw(st.integers(i, len(text)))
            text = text[:j] + text[i:j] + text[j:]
    return text


@settings(max_examples=400, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(mutated())
def test_mutated_programs_raise_only_rql_errors(text: str) -> None:
    run_any(text)


def test_deep_nesting_is_a_limit_error() -> None:
    """The nesting limit, not a RecursionError turned into some other RQLError."""
    for run in (lambda: rql.parse("(" * 5000 + "1" + ")" * 5000),
                lambda: rql.execute(graph(), "[" * 3000 + "]" * 3000)):
        with pytest.raises(RQLLimitError, match="nested too deeply") as info:
            run()
        got = info.value.to_dict()
        assert (got["kind"], got["http_status"]) == ("limit", 422), got


# -- printer round trip --------------------------------------------------------------------


def round_trip(text: str) -> None:
    """Print and parse back, in ASCII and Unicode; ``text`` must parse."""
    prog = rql.parse(text)
    for uni in (False, True):
        printed = rql.print_program(prog, unicode=uni)
        again = rql.parse(printed)
        assert again == prog, f"{text!r}\nprinted as\n{printed}"
        assert rql.print_program(again, unicode=uni) == printed


@pytest.mark.parametrize("text", VALID)
def test_printer_round_trips_every_case(text: str) -> None:
    round_trip(text)


# -- programs generated from the grammar file itself ---------------------------------------
# Every terminal is spelled with a trailing space (glued tokens would lex differently) and the
# %ignore lines are left out (a generated comment would swallow the rest of its line).
# Strings the grammar allows but the parser refuses after parsing, each with its message:
POST_PARSE_RULES = (
    "empty program",  # only separators
    "'not' cannot stand here without parentheses",  # `- not x`, `f not x`
    "the left side of ':=' must be a name, or a function name and its parameters",
    "an edge cannot point both ways",  # `<- [e] ->`
    "comparisons do not chain",  # `a < b < c`
    "path length must be a whole number",  # `[*2.5]`
)


def _grammar_strategy() -> st.SearchStrategy[str]:
    text = (Path(rql.__file__).parent / "grammar.lark").read_text(encoding="utf-8")
    text = "\n".join(line for line in text.splitlines() if not line.startswith("%ignore"))
    grammar = Lark(text, parser="lalr", lexer="basic")
    explicit: dict[str, st.SearchStrategy[str]] = {
        t.name: st.just(t.pattern.value + " ") for t in grammar.terminals
        if isinstance(t.pattern, PatternStr)}
    explicit |= {
        "NAME": st.sampled_from(["x ", "y ", "objects ", "count ", "map ", "belief "]),
        "STRING": st.sampled_from(["'a' ", '"b c" ', "‘Human′ ", "'IsTypeOf' "]),
        "NUMBER": st.sampled_from(["0 ", "1 ", "3 ", "2.5 ", "1e3 "]),
        "PARAM": st.sampled_from(["$p ", "$n "]),
        "ARROW": st.sampled_from(["-> ", "→ "]), "LARROW": st.sampled_from(["<- ", "← "]),
        "LAMBDA": st.sampled_from(["\\", "λ"]), "_NL": st.just("\n"),
    }
    names = {t.name for t in grammar.terminals}
    return from_lark(grammar, explicit={k: v for k, v in explicit.items() if k in names})


grammar_programs = _grammar_strategy()
# The grammar's one intended conflict (grammar.lark, top): after a node pattern '-' continues
# the template as an undirected edge, so `fetch (x) - 1` is an edge missing its node.
AFTER_EDGE_MINUS = ["'('", "'-'", "'->'", "'<-'", "'['"]


def breaks_a_named_rule(err: RQLSyntaxError) -> bool:
    got = err.to_dict()
    return (any(rule in got["message"] for rule in POST_PARSE_RULES)
            or (got["expected"] == AFTER_EDGE_MINUS and got["excerpt"].split("\n")[0][
                max(0, got["column"] - 3):got["column"] - 1] == "- "))


@settings(max_examples=200, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(grammar_programs)
def test_grammar_programs_parse_or_break_a_named_rule(text: str) -> None:
    try:
        rql.parse(text)
    except RQLSyntaxError as err:
        assert breaks_a_named_rule(err), (text, err.to_dict())
        return
    round_trip(text)


# A generator of well-formed programs (each must parse), so that the round trip sees deep
# structure: the grammar's constructs nested, with names the analyzer knows.
NAMES = st.sampled_from(["x", "y", "objects", "f", "g", "count", "map", "take", "sort_by",
                         "belief", "name"])
LITS = st.one_of(st.integers(-5, 10**12), st.floats(allow_nan=False, allow_infinity=False,
                                                    width=32),
                 st.text(max_size=6), st.booleans(), st.none())


def lit_text(v: object) -> str:
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return rql.printer.quote(v)
    return repr(v)


node_pat = st.builds(
    lambda var, typ, key, val: "(" + (var or "") + (f":{typ}" if typ else "") + (
        f" {{{key}: {val}}}" if key else "") + ")",
    st.sampled_from([None, "u", "v", "w"]), st.sampled_from([None, "Concept", "Word"]),
    st.sampled_from([None, "name", "handle", "size"]), st.sampled_from(["'a'", "$p", "x", "1"]))
edge_pat = st.sampled_from(["->", "<-", "-", "-[e]->", "<-[:IsTypeOf]-", "-[:HasPart|IsTypeOf]-",
                            "-[*1..3]->", "-[r:SimilarTo*2]-", "-> ['HasPart'] ->",
                            "<- ['IsTypeOf', 'HasPart'] <-", "-[*]-", "→ [‘HasPart′] →",
                            "-[*0..]->"])
template = st.builds(lambda first, rest: first + "".join(e + n for e, n in rest), node_pat,
                     st.lists(st.tuples(edge_pat, node_pat), max_size=3))


def exprs(children: st.SearchStrategy[str]) -> st.SearchStrategy[str]:
    return st.one_of(
        st.builds(lambda a, b: f"{a} {b}", children, children),
        st.builds(lambda f, a: f"{f} ({a})", NAMES, children),
        st.builds(lambda p, b: f"(λ{p} → {b})", st.sampled_from(["x", "x y", "n"]), children),
        st.builds(lambda a, op, b: f"({a} {op} {b})", children,
                  st.sampled_from(["+", "-", "*", "/", "%", "==", "<", "and", "or", "in",
                                   "not in", "!="]), children),
        st.builds(lambda a: f"(not {a})", children),  # bare `not` only heads an operand
        st.builds(lambda a: f"(-{a})", children),
        st.builds(lambda a, n: f"({a}).{n}", children, st.sampled_from(["name", "belief", "x"])),
        st.builds(lambda items: "[" + ", ".join(items) + "]", st.lists(children, max_size=3)),
        st.builds(lambda t: f"(fetch {t})", template),
    )


program_expr = st.recursive(
    st.one_of(NAMES, LITS.map(lit_text), st.sampled_from(["$p", "$n"]),
              template.map(lambda t: f"(fetch {t})")),
    exprs, max_leaves=12)
programs = st.builds(
    lambda defs, last: "\n".join(defs + [last]),
    st.lists(st.builds(lambda h, b: f"{h} := {b}", st.sampled_from(["objects", "f x", "g x y",
                                                                    "h"]), program_expr),
             max_size=3),
    program_expr)


@settings(max_examples=300, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(programs)
def test_printer_round_trips_generated_programs(text: str) -> None:
    round_trip(text)


@SETTINGS
@given(programs)
def test_generated_programs_raise_only_rql_errors(text: str) -> None:
    run_any(text)
