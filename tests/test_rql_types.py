"""The analyzer's type pass (rql/analyzer.py, the typer): each kind of type error with its
message, position and hint, the kinds it knows of fields (node, edge, path, record), how it
names kinds in messages, and the programs it must accept. Fast: the mutation run of
rql/analyzer.py uses it (docs/mutation.md)."""

from __future__ import annotations

import re

import pytest

import rql
from rql.errors import RQLTypeError

FETCH_EDGE = "(fetch (u) -[e]-> (v))"
FETCH_PATH = "(fetch p = (u)-[*1..2]->(v))"
CASES = [
    # program, line, column, message, hint (None: no hint)
    ("[1, 2].name", 1, 1, "a list of numbers has no field 'name'",
     "take it from each element: map (λx → x.name) ..."),
    ("1.name", 1, 1, "a number has no field 'name'", None),
    ("'a'.name", 1, 1, "a string has no field 'name'", None),
    ("true.name", 1, 1, "a boolean has no field 'name'", None),
    ("(λx → x).name", 1, 1, "a function has no field 'name'", None),
    ("'a' - 1", 1, 1, "'-' needs numbers, not a string", None),
    ("1 * 'b'", 1, 1, "'*' needs numbers, not a string", None),
    ("true % 2", 1, 1, "'%' needs numbers, not a boolean", None),
    ("-'a'", 1, 1, "'-' needs numbers, not a string", None),
    ("(λx → x) - 1", 1, 1, "'-' needs numbers, not a function", None),
    ("(fetch ({name: 'a'}) -> ['IsTypeOf'] -> (v)) - 1", 1, 1,
     "'-' needs numbers, not a list of nodes", None),
    ("[1] < 2", 1, 1, "'<' compares numbers or strings, not a list of numbers",
     "compare a field, e.g. v.belief > 0.5"),
    ("(λx → x) > 1", 1, 1, "'>' compares numbers or strings, not a function",
     "compare a field, e.g. v.belief > 0.5"),
    ("1 in 2", 1, 6, "'in' needs a list, a string or a map on its right, not a number", None),
    ("'a' in true", 1, 8, "'in' needs a list, a string or a map on its right, not a boolean",
     None),
    ("1 + 'a'", 1, 1, "cannot add a number and a string",
     "'+' adds numbers, joins strings or joins lists"),
    ("[1] + 1", 1, 1, "cannot add a list of numbers and a number",
     "'+' adds numbers, joins strings or joins lists"),
    ("null + 1", 1, 1, "cannot add null and a number",
     "'+' adds numbers, joins strings or joins lists"),
    ("f x := x - 1\nf 'a'", 2, 1, "in this call of 'f' (x is a string): '-' needs numbers, "
     "not a string", None),
    ("f x := x.name\nf [1]", 2, 1, "in this call of 'f' (x is a list of numbers): a list of "
     "numbers has no field 'name'", "apply it to each element: map (λx → f x) ..."),
    ("f x y := x + y\nf 1 'a'", 2, 1, "in this call of 'f' (x is a number, y is a string): "
     "cannot add a number and a string", "'+' adds numbers, joins strings or joins lists"),
    ("g x := x\ng 1 2", 2, 1, "'g' takes 1 argument but is given 2",
     "parenthesize to pass a call as one argument: f (g x)"),
    # the kinds of fields
    (f"map (λr → r.e - 1) {FETCH_EDGE}", 1, 11, "'-' needs numbers, not an edge", None),
    (f"map (λr → r.u - 1) {FETCH_EDGE}", 1, 11, "'-' needs numbers, not a node", None),
    (f"map (λr → r - 1) {FETCH_EDGE}", 1, 11, "'-' needs numbers, not a record", None),
    (f"map (λr → r.e.belief - 'a') {FETCH_EDGE}", 1, 11, "'-' needs numbers, not a string",
     None),
    (f"map (λr → r.e.src - 1) {FETCH_EDGE}", 1, 11, "'-' needs numbers, not a string", None),
    (f"map (λr → r.u.sources - 1) {FETCH_EDGE}", 1, 11,
     "'-' needs numbers, not a list of strings", None),
    (f"map (λr → r.u.props - 1) {FETCH_EDGE}", 1, 11, "'-' needs numbers, not a map", None),
    (f"map (λr → r.p.start - 1) {FETCH_PATH}", 1, 11, "'-' needs numbers, not a node", None),
    (f"map (λr → r.p.edges - 1) {FETCH_PATH}", 1, 11,
     "'-' needs numbers, not a list of edges", None),
    ("map (λr → r.e - 1) (fetch (u) -[e*1..2]-> (v))", 1, 11,
     "'-' needs numbers, not a path", None),  # a variable-length edge variable is a path
    ("(fetch ({name: 'a'}) -> ({name: 'b'})) - 1", 1, 1,
     "'-' needs numbers, not a list of paths", None),  # nothing named: the whole path
    ("(fetch ({name: 'a'})) - 1", 1, 1, "'-' needs numbers, not a list of nodes", None),
    # the kinds operators give (found by mutation testing, docs/mutation.md)
    ("(flatten [1]).name", 1, 1, "a list has no field 'name'",
     "take it from each element: map (λx → x.name) ..."),
    ("([1] + [2]).name", 1, 1, "a list has no field 'name'",
     "take it from each element: map (λx → x.name) ..."),
    ("('a' + 'b') - 1", 1, 1, "'-' needs numbers, not a string", None),
    ("(1 + 2).name", 1, 1, "a number has no field 'name'", None),
    ("(1 != 2) - 1", 1, 1, "'-' needs numbers, not a boolean", None),
    ("[1] <= 2", 1, 1, "'<=' compares numbers or strings, not a list of numbers",
     "compare a field, e.g. v.belief > 0.5"),
    ("1 in (λx → x)", 1, 7, "'in' needs a list, a string or a map on its right, not a function",
     None),
    (f"map (λr → 1 in r.e) {FETCH_EDGE}", 1, 16,
     "'in' needs a list, a string or a map on its right, not an edge", None),
    (f"map (λr → 1 in r.p) {FETCH_PATH}", 1, 16,
     "'in' needs a list, a string or a map on its right, not a path", None),
    (f"map (λr → 1 in r.u) {FETCH_EDGE}", 1, 16,
     "'in' needs a list, a string or a map on its right, not a node", None),
    # calls: a call inside a call is followed; arguments of unknown kind are not named
    ("f x := x - 1\ng y := f y\ng 'a'", 3, 1, "in this call of 'g' (y is a string): in this "
     "call of 'f' (x is a string): '-' needs numbers, not a string", None),
    ("f x y := y - 1\nf $p 'a'", 2, 1, "in this call of 'f' (y is a string): '-' needs "
     "numbers, not a string", None),
    # the built-ins' argument kinds
    ("sort_by 1 [1, 2]", 1, 9, "'sort_by' expects a function or a property name here, not a "
     "number", None),
    ("take 'a' [1]", 1, 6, "'take' expects a number here, not a string", None),
    ("similar (fetch (v)) 'x'", 1, 21, "'similar' expects a number here, not a string", None),
]


def type_error(program: str) -> RQLTypeError:
    with pytest.raises(RQLTypeError) as info:
        rql.analyze(rql.parse(program))
    return info.value


def case_id(program: str) -> str:
    """A plain test id (tools that select tests by id choke on newlines and brackets)."""
    return re.sub(r"\W+", "_", program.replace("λ", "lambda")).strip("_")[:60]


@pytest.mark.parametrize(("program", "line", "column", "message", "hint"), CASES,
                         ids=[case_id(c[0]) for c in CASES])
def test_type_errors(program: str, line: int, column: int, message: str, hint: str | None
                     ) -> None:
    got = type_error(program).to_dict()
    assert (got["kind"], got["line"], got["column"], got["message"], got["hint"]) == (
        "type", line, column, message, hint)


def test_a_missing_record_or_path_field_lists_the_fields():
    got = type_error(f"map (λr → r.nope) {FETCH_EDGE}").to_dict()
    assert (got["message"], got["expected"]) == ("the record has no field 'nope'",
                                                 ["'u'", "'e'", "'v'"])  # template order
    got = type_error(f"map (λr → r.p.nope) {FETCH_PATH}").to_dict()
    assert (got["message"], got["line"], got["column"]) == ("a path has no field 'nope'", 1, 11)
    assert got["expected"] == ["'nodes'", "'edges'", "'length'", "'belief'", "'start'",
                               "'end'"]


WELL_TYPED = [
    "'a' + 'b'", "[1] + [2]", "1 + 2", "null - 1", "1 - null", "'a' < 'b'", "1 in [1]",
    "'a' in 'abc'", f"map (λr → r.e.belief + 1) {FETCH_EDGE}",
    f"map (λr → r.p.length * 2) {FETCH_PATH}", f"map (λr → r.u.name + '!') {FETCH_EDGE}",
    "f x := x + 1\nf 2", "f x := x.name\nmap f (fetch (v))",
    "'a' != 'b'", "'a' <= 'b'", "null < 1", "1 >= null", "map (λx → (x + x).name) []",
    "map $f [1]", "sort_by $k [1]", "sort_by 'name' (fetch (v))", "take $n [1]",
]


@pytest.mark.parametrize("program", WELL_TYPED, ids=[case_id(p) for p in WELL_TYPED])
def test_well_typed_programs_pass(program: str) -> None:
    rql.analyze(rql.parse(program))


def test_a_call_error_keeps_the_expected_fields_of_the_inner_error() -> None:
    got = type_error("f x := x.nope\nf (find (λr → true) (fetch (u) -[e]-> (v)))").to_dict()
    assert got["message"] == ("in this call of 'f' (x is a record): the record has no field "
                              "'nope'")
    assert got["expected"] == ["'u'", "'e'", "'v'"]


def _chain(depth: int) -> str:
    """f0 x := x - 1, f1 x := f0 x, ... and a call of the last with a string."""
    lines = ["f0 x := x - 1", *(f"f{i} x := f{i - 1} x" for i in range(1, depth)),
             f"f{depth - 1} 'a'"]
    return "\n".join(lines)


def test_the_type_pass_follows_calls_33_deep_then_leaves_it_to_the_run() -> None:
    # the cap keeps the pass linear on long chains of definitions; past it the interpreter
    # still refuses the value when the program runs
    from engine.memory import MemoryStore

    assert type_error(_chain(33)).message.startswith("in this call of 'f32' (x is a string)")
    rql.analyze(rql.parse(_chain(34)))
    with pytest.raises(RQLTypeError, match="'-' needs numbers, not the string 'a'"):
        rql.execute(MemoryStore(), _chain(34))


ONE_NODE = "(find (λx → true) (fetch (v)))"
# the kind each built-in gives back, seen through the error of using it as a number (or a
# record); '$x' has no known kind, so only what the built-in itself promises shows
RESULT_KINDS = [
    ("(map (λx → x + 1) [1]) - 1", "'-' needs numbers, not a list of numbers"),
    ("(map $f [1]) - 1", "'-' needs numbers, not a list"),
    ("(filter (λx → true) [1]) - 1", "'-' needs numbers, not a list of numbers"),
    ("(filter (λx → true) $xs) - 1", "'-' needs numbers, not a list"),
    ("(take 1 [1]) - 1", "'-' needs numbers, not a list of numbers"),
    ("(sort_by 'a' [1]) - 1", "'-' needs numbers, not a list of numbers"),
    ("(rank [1]) - 1", "'-' needs numbers, not a list of numbers"),
    ("(distinct [1]) - 1", "'-' needs numbers, not a list of numbers"),
    ("(reverse [1]) - 1", "'-' needs numbers, not a list of numbers"),
    ("(reverse $x) - 1", "'-' needs numbers, not a list"),
    ("(rank $x) - 1", "'-' needs numbers, not a list"),
    ("(distinct $x) - 1", "'-' needs numbers, not a list"),
    ("(find (λx → true) [1]).name", "a number has no field 'name'"),
    ("(flatten [[1]]) - 1", "'-' needs numbers, not a list of numbers"),
    ("(flatten $x) - 1", "'-' needs numbers, not a list"),
    ("(nodes $x) - 1", "'-' needs numbers, not a list of nodes"),
    ("(similar $x 1) - 1", "'-' needs numbers, not a list of nodes"),
    ("(edges $x) - 1", "'-' needs numbers, not a list of edges"),
    ("(count [1]).name", "a number has no field 'name'"),
    ("(name $x) - 1", "'-' needs numbers, not a string"),
    ("(props $x) - 1", "'-' needs numbers, not a map"),
    ("(node $x) - 1", "'-' needs numbers, not a node"),
    # a lambda's body is checked with the element's kind
    ("filter (λx → x.name) [1]", "a number has no field 'name'"),
    ("find (λx → x.name) [1]", "a number has no field 'name'"),
    ("sort_by (λx → x.name) [1]", "a number has no field 'name'"),
    ("map (λx → x.name) [1]", "a number has no field 'name'"),
]


@pytest.mark.parametrize(("program", "message"), RESULT_KINDS,
                         ids=[case_id(c[0]) for c in RESULT_KINDS])
def test_what_each_builtin_gives_back(program: str, message: str) -> None:
    assert type_error(program).message == message


@pytest.mark.parametrize(("program", "message", "hint"), [
    ("count 1", "'count' expects a list here, not a number", None),
    (f"count {ONE_NODE}", "'count' expects a list here, not a node",
     "count works on lists; wrap one value as [x]"),
    ("count (find (λx → true) (fetch (u) -[e]-> (v))).e",
     "'count' expects a list here, not an edge", "count works on lists; wrap one value as [x]"),
    ("count (find (λx → true) (fetch p = (u)-[*1..2]->(v))).p",
     "'count' expects a list here, not a path", "count works on lists; wrap one value as [x]"),
    (f"take {ONE_NODE} [1]", "'take' expects a number here, not a node", None),
], ids=["number", "node", "edge", "path", "take_a_node"])
def test_wrap_one_value_is_suggested_only_where_a_list_is_wanted(program: str, message: str,
                                                                 hint: str | None) -> None:
    got = type_error(program).to_dict()
    assert (got["message"], got["hint"]) == (message, hint)


ONE_RECORD = "(find (λr → true) (fetch (u) -[e]-> (v)))"


@pytest.mark.parametrize(("program", "line", "column", "message", "expected", "hint"), [
    ("x := 1\nx 2", 2, 1, "a number is not a function; it cannot take arguments", [], None),
    ("(1) 2", 1, 2, "a number is not a function; it cannot take arguments", [], None),
    ("g x y := x\ng 1 2 3", 2, 1, "'g' takes 2 arguments but is given 3", [],
     "parenthesize to pass a call as one argument: f (g x)"),
    ("(λx → x.name) 1", 1, 7, "a number has no field 'name'", [], None),
    ("belief 1", 1, 8, "'belief' expects a node, edge or path, not a number",
     ["a node, edge or path"], None),
    (f"belief {ONE_RECORD}", 1, 9, "'belief' expects a node, edge or path, not a record",
     ["a node, edge or path"], None),
    ("name 'a'", 1, 6, "'name' expects a node, not a string", ["a node"], None),
    ("handle true", 1, 8, "'handle' expects a node, not a boolean", ["a node"], None),
    ("handle (λx → x)", 1, 9, "'handle' expects a node, not a function", ["a node"], None),
    ("type [1]", 1, 6, "'type' expects a node or an edge, not a list of numbers",
     ["a node or an edge"], "apply it to each element: map type xs"),
    ("props (λx → x)", 1, 8, "'props' expects a node or an edge, not a function",
     ["a node or an edge"], None),
], ids=["name_applied", "literal_applied", "plural_arguments", "lambda_applied", "belief",
        "belief_record", "name", "handle", "handle_function", "type_list", "props"])
def test_calls_of_what_cannot_take_them(program: str, line: int, column: int, message: str,
                                        expected: list[str], hint: str | None) -> None:
    got = type_error(program).to_dict()
    assert (got["line"], got["column"], got["message"], got["expected"], got["hint"]) == (
        line, column, message, expected, hint)


@pytest.mark.parametrize("program", [
    "belief null", "name $x", "belief (find (λx → true) (fetch (v)))",
    f"type {ONE_RECORD}.e", "(λx y → x.name) 1"],
    ids=["null", "param", "node", "edge", "partial_lambda"])
def test_field_builtins_take_what_may_be_a_node(program: str) -> None:
    rql.analyze(rql.parse(program))


PREDICATE_OF = "the predicate 'name' needs one value, but gets "
ONE_VALUE = ["a string, number, boolean or node"]
LIST_HINT = "a predicate needs one value; to use each element, map over the list"
ANCHOR_HINT = "to match by value write ({handle: x}) or ({name: x})"
FETCH_TYPE_ERRORS = [
    # id, program, line, column, message, expected, hint
    ("pred_list", "fetch (a {name: [1]})", 1, 17, PREDICATE_OF + "a list of numbers", ONE_VALUE,
     LIST_HINT),
    ("pred_list_name", "x := fetch (v)\nfetch (a {name: x})", 2, 17,
     PREDICATE_OF + "a list of nodes", ONE_VALUE, LIST_HINT),
    ("pred_list_on_edge", "fetch (a) -[e {name: [1, 2]}]-> (b)", 1, 22,
     PREDICATE_OF + "a list of numbers", ONE_VALUE, LIST_HINT),
    ("pred_edge", f"fetch (a {{name: {ONE_RECORD}.e}})", 1, 17, PREDICATE_OF + "an edge",
     ONE_VALUE, None),
    ("pred_path", "fetch (a {name: (find (λr → true) (fetch p = (u) -[*1..2]-> (v))).p})", 1,
     17, PREDICATE_OF + "a path", ONE_VALUE, None),
    ("pred_record", f"fetch (a {{name: {ONE_RECORD}}})", 1, 18, PREDICATE_OF + "a record",
     ONE_VALUE, None),
    ("pred_map", f"fetch (a {{name: {ONE_NODE}.props}})", 1, 17, PREDICATE_OF + "a map",
     ONE_VALUE, None),
    ("pred_function", "fetch (a {name: (λx → x)})", 1, 18, PREDICATE_OF + "a function",
     ONE_VALUE, None),
    ("anchor_number", "x := 1\nfetch (x) -> (b)", 2, 8,
     "'(x)' anchors the template at a node, but 'x' is a number", [], ANCHOR_HINT),
    ("anchor_list", "x := [1]\nfetch (x)", 2, 8,
     "'(x)' anchors the template at a node, but 'x' is a list of numbers", [], ANCHOR_HINT),
    ("anchor_lambda_param", "map (λx → fetch (x) -> (b)) [1]", 1, 18,
     "'(x)' anchors the template at a node, but 'x' is a number", [], ANCHOR_HINT),
    ("anchor_call", "f x := fetch (x) -> (b)\nf 'cup'", 2, 1,
     "in this call of 'f' (x is a string): '(x)' anchors the template at a node, but 'x' is a "
     "string", [], ANCHOR_HINT),
    ("answer_partial_call", "f x y := x\nf", 2, 1, "the answer is a function, not a value", [],
     "apply it to its arguments, e.g. map (λx → x.name) objects"),
    ("answer_lambda", "(λx → x)", 1, 2, "the answer is a function, not a value", [],
     "apply it to its arguments, e.g. map (λx → x.name) objects"),
    ("answer_defined_last", "f x := x\ny := f", 2, 1, "the answer is a function, not a value",
     [], "apply it to its arguments, e.g. map (λx → x.name) objects"),
    ("answer_name", "f x := x\ny := f\ny", 3, 1, "the answer is a function, not a value", [],
     "apply it to its arguments, e.g. map (λx → x.name) objects"),
    ("body_of_a_function", "f x := 'a' - 1\nf", 1, 8, "'-' needs numbers, not a string", [],
     None),
]


@pytest.mark.parametrize(("program", "line", "column", "message", "expected", "hint"),
                         [c[1:] for c in FETCH_TYPE_ERRORS],
                         ids=[c[0] for c in FETCH_TYPE_ERRORS])
def test_fetch_and_answer_type_errors(program: str, line: int, column: int, message: str,
                                      expected: list[str], hint: str | None) -> None:
    got = type_error(program).to_dict()
    assert (got["line"], got["column"], got["message"], got["expected"], got["hint"]) == (
        line, column, message, expected, hint)


@pytest.mark.parametrize("program", [
    "x := 1\ny := x\ny", "f v := fetch (v) -> (b)\nf (find (λx → true) (fetch (w)))",
    "map (λx → fetch (x) -> (b)) (fetch (w))", "fetch (a {name: $n})", "y := fetch (v)"],
    ids=["defined_value", "node_argument", "node_element", "param_pred", "defined_last"])
def test_programs_whose_anchor_and_answer_are_fine(program: str) -> None:
    rql.analyze(rql.parse(program))
