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


TEMPLATE_ERRORS = [
    # id, program, line, column, message, expected, hint
    ("path_var_bound", "p := 1\nfetch p = (a) -> (b)", 2, 7, "path variable 'p' is already bound",
     [], "use a fresh name for the path"),
    ("path_var_builtin", "fetch count = (a) -> (b)", 1, 7,
     "path variable 'count' is already bound", [], "use a fresh name for the path"),
    ("path_var_is_a_node", "fetch p = (p) -> (b)", 1, 7,
     "'p' names both the path and a part of it", [], None),
    ("path_var_is_an_edge", "fetch p = (a) -[p]-> (b)", 1, 7,
     "'p' names both the path and a part of it", [], None),
    ("node_var_is_an_edge", "fetch (a) -[e]-> (e)", 1, 19,
     "'e' is already an edge variable of this template", [], None),
    ("node_var_builtin", "fetch (count) -> (b)", 1, 8,
     "'count' is a built-in; pick another variable name", [], None),
    ("edge_var_is_a_type", "fetch (a) -[IsTypeOf]-> (b)", 1, 13,
     "'IsTypeOf' here is an edge variable, not the edge type IsTypeOf",
     ["['IsTypeOf']", "[:IsTypeOf]"], "write ['IsTypeOf'] or [:IsTypeOf] to require the type"),
    ("edge_var_bound", "x := 1\nfetch (a) -[x]-> (b)", 2, 13, "edge variable 'x' is already bound",
     [], "edge variables must be fresh names"),
    ("edge_var_builtin", "fetch (a) -[count]-> (b)", 1, 13,
     "edge variable 'count' is already bound", [], "edge variables must be fresh names"),
    ("edge_var_twice", "fetch (a) -[e]-> (b) -[e]-> (c)", 1, 24,
     "'e' is used twice in this template", [], "an edge variable names one edge"),
    ("edge_var_is_a_node", "fetch (a) -[a]-> (b)", 1, 13, "'a' is used twice in this template",
     [], "an edge variable names one edge"),
    ("node_pred_uses_template_var", "fetch (a {name: b}) -> (b)", 1, 17,
     "'b' is a variable of this template; a property predicate can only use values bound "
     "outside the fetch", [], "filter the matches afterwards: filter (λr → ...) (fetch ...)"),
    ("edge_pred_uses_template_var", "fetch (a) -[e {w: b}]-> (b)", 1, 19,
     "'b' is a variable of this template; a property predicate can only use values bound "
     "outside the fetch", [], "filter the matches afterwards: filter (λr → ...) (fetch ...)"),
    ("node_prop_twice", "fetch (a {name: 'x', name: 'y'})", 1, 22,
     "property 'name' is given twice", [], None),
    ("edge_prop_twice", "fetch (a) -[e {w: 1, w: 2}]-> (b)", 1, 22,
     "property 'w' is given twice", [], None),
]


@pytest.mark.parametrize(("program", "line", "column", "message", "expected", "hint"),
                         [c[1:] for c in TEMPLATE_ERRORS], ids=[c[0] for c in TEMPLATE_ERRORS])
def test_template_variable_errors(program: str, line: int, column: int, message: str,
                                  expected: list[str], hint: str | None) -> None:
    e = error_of(program)
    assert (e["kind"], e["line"], e["column"], e["message"], e["expected"], e["hint"]) == (
        "analysis", line, column, message, expected, hint)


def test_each_fetch_records_the_names_visible_from_inside_it() -> None:
    an = rql.analyze("x := 1\nf y := fetch (v {name: y})\nmap (λz → fetch (z)) (fetch (w))")
    [in_f, in_map, outer] = an.fetches
    assert an.scopes[id(in_f)] == {"x", "y"}
    assert an.scopes[id(in_map)] == {"x", "f", "z"}
    assert an.scopes[id(outer)] == {"x", "f"}
    assert an.bound_vars[id(in_map)] == ("z",) and an.fresh_vars[id(in_map)] == ()
    assert an.fresh_vars[id(outer)] == ("w",)


def test_a_program_that_ends_defining_a_function_says_what_to_add() -> None:
    e = error_of("f x y := x")
    assert (e["line"], e["column"], e["message"]) == (
        1, 1, "the program ends by defining the function 'f', so it has no answer")
    assert e["expected"] == ["an expression after the definitions"]
    assert e["hint"] == "add a last line that uses it, e.g. f ... ..."


def test_scope_errors_inside_bodies_and_lambdas() -> None:
    e = error_of("g x := h x\nh y := y\ng 1")
    assert (e["line"], e["column"], e["message"]) == (
        1, 8, "'h' is used before its definition at line 2")
    e = error_of("(λx x → x) 1 2")
    assert (e["line"], e["column"], e["message"]) == (
        1, 5, "parameter 'x' of the lambda is repeated")
    with pytest.raises(RQLError, match="'-' needs numbers, not a string"):
        rql.analyze("g := λx → 'a' - 1\n1")  # a lambda's body is checked where it is defined


def test_the_analyzer_itself_checks_params_and_refuses_deep_nesting() -> None:
    import dataclasses

    from rql import ast as A
    from rql.analyzer import analyze

    with pytest.raises(RQLAnalysisError, match=r"the parameter \$n is not bound"):
        analyze(rql.parse("fetch (v {name: $n})"), params={})
    analyze(rql.parse("fetch (v {name: $n})"), params={"n": "cup"})
    prog = rql.parse("[1]")  # deeper than the parser allows, built as a tree
    e = prog.statements[0].expr
    for _ in range(5000):
        e = A.ListExpr(items=(e,), span=e.span)
    deep = dataclasses.replace(prog, statements=(dataclasses.replace(prog.statements[0],
                                                                     expr=e),))
    with pytest.raises(RQLLimitError) as info:
        analyze(deep, source="[1]")
    assert (info.value.message, info.value.source) == ("program is nested too deeply", "[1]")
