"""The analyzer's checks (rql/analyzer.py) beyond what tests/rql_cases/errors.yaml pins: the
hint of each definition error, an unknown edge type with nothing close to it, an unknown type
after a known one in the same edge, and path limits checked on every edge of a template.
Found by mutation testing (docs/mutation.md)."""

from __future__ import annotations

import pytest

import rql
from engine import model
from rql.errors import RQLAnalysisError, RQLError, RQLLimitError


def error_of(program: str) -> dict:
    with pytest.raises(RQLError) as info:
        rql.analyze(program)
    return info.value.to_dict()


def test_definition_errors_say_what_to_do() -> None:
    e = error_of("count := 1\ncount")
    assert (e["message"], e["hint"]) == ("'count' is a built-in and cannot be redefined",
                                         "pick another name")
    e = error_of("a := 1\na := 2\na")
    assert e["message"] == "'a' is already defined at line 1" and e["line"] == 2
    assert e["hint"] == "each name is defined once; pick another name"


def test_an_unknown_edge_type_with_nothing_close_lists_registered_types() -> None:
    e = error_of("fetch (a) -[:Qqqqqqqqqqqq]-> (b)")
    assert e["kind"] == "analysis" and e["expected"] == ["a registered edge type"]
    assert e["hint"] == ("registered types: " + ", ".join(sorted(model.EDGE_TYPES)[:8])
                         + ", ...")


def test_an_unknown_type_after_a_known_one_is_found() -> None:
    with pytest.raises(RQLAnalysisError) as info:
        rql.analyze("fetch (a) -[:CanUse|CanUs]-> (b)")
    e = info.value.to_dict()
    assert e["message"] == "unknown edge type 'CanUs'" and e["column"] == 21
    assert e["hint"] == "did you mean 'CanUse'?"


def test_path_limits_hold_on_every_edge() -> None:
    with pytest.raises(RQLLimitError) as info:  # a fixed edge first, then the long one
        rql.analyze("fetch (a) -[]-> (b) -[*1..9]-> (c)", max_path_length=6)
    e = info.value.to_dict()
    assert e["message"] == "path length 9 exceeds the maximum of 6 (rql_max_path_length)"
    assert e["expected"] == ["at most 6 hops"]
    e = error_of("fetch (a) -[]-> (b) -[*3..1]-> (c)")
    assert e["message"] == "path length range 3..1 is empty"
    assert e["hint"] == "write the smaller bound first: [*1..3]"


def test_an_unbound_parameter_shows_where_and_names_the_ones_given() -> None:
    with pytest.raises(RQLAnalysisError) as info:
        rql.analyze("fetch (v {name: $n})", params={})
    e = info.value.to_dict()
    assert (e["message"], e["line"], e["column"]) == ("the parameter $n is not bound", 1, 17)
    assert e["excerpt"] == "fetch (v {name: $n})\n                ^^"
    assert e["expected"] == ["a value for $n"]
    assert e["hint"] == "pass it: params={'n': ...} (CLI: --param n=...)"
    with pytest.raises(RQLAnalysisError) as info:
        rql.analyze("fetch (v {name: $n})", params={"m": 1, "a": 2})
    assert info.value.to_dict()["expected"] == ["$a", "$m"]


@pytest.mark.parametrize(("program", "line", "column", "message", "expected", "hint"), [
    ("f x := f x\nf 1", 1, 8, "'f' refers to itself; RQL definitions cannot be recursive", [],
     "use map / filter over a fetch instead of recursion"),
    ("a := b\nb := 1\na", 1, 6, "'b' is used before its definition at line 2", [],
     "move the definition above its first use"),
    ("coutn [1]", 1, 1, "unknown name 'coutn'", ["'count'"], "did you mean 'count'?"),
    # at most three suggestions, the closest first
    ("ab1 := 1\nab2 := 2\nab3 := 3\nab4 := 4\nabx", 5, 1, "unknown name 'abx'",
     ["'ab4'", "'ab3'", "'ab2'"], "did you mean 'ab4'?"),
    ("qqqqqq", 1, 1, "unknown name 'qqqqqq'", [],
     "define it first (name := ...), or pass it as a parameter ($name)"),
], ids=["recursive", "before_definition", "one_close", "three_closest", "nothing_close"])
def test_scope_errors_say_what_to_do(program: str, line: int, column: int, message: str,
                                     expected: list[str], hint: str) -> None:
    e = error_of(program)
    assert (e["kind"], e["line"], e["column"], e["message"], e["expected"], e["hint"]) == (
        "analysis", line, column, message, expected, hint)
