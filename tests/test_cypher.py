"""Golden tests of the Cypher generator (text and parameters), and proof that values reach
Cypher only as parameters: hostile strings never enter the query text."""

from __future__ import annotations

import pytest
from rql_conformance import build_graph, load_cases

import rql
from engine.bolt import BoltStore
from engine.model import UnknownEdgeType
from rql import ast as A
from rql.cypher import INTERPRETER, RUNTIME, CypherQuery, explain, pred_param, to_cypher
from rql.errors import RQLAnalysisError, RQLLimitError, RQLTypeError, RQLUnsupportedError

HOSTILE = "x'}) DETACH DELETE n //"


def only(program: str, kind: str, params: dict | None = None) -> tuple[str, dict]:
    qs = [q for q in to_cypher(program, params) if q.kind == kind]
    assert len(qs) == 1, qs
    return qs[0].text, qs[0].params


def test_paper_fetch() -> None:
    text, params = only("fetch(({name: 'Human'}) -> ['CanUse'] -> (v))", "fetch")
    assert text == ("MATCH (n0:Node)-[r0:`CanUse`]->(n1:Node)\n"
                    "WHERE n0.name = $p0\n"
"RETURN properties(n1) AS c0, n0.handle AS o0, "
                    "[type(r0), startNode(r0).handle, endNode(r0).handle] AS o1\n"
                    "ORDER BY o0, o1 LIMIT $cap")
    assert params == {"p0": "Human", "cap": RUNTIME}


def test_unicode_and_cypher_arrows_give_the_same_query() -> None:
    a = to_cypher("fetch(({name: 'Human'}) -> ['CanUse'] -> (v))")[0].text
    b = to_cypher("fetch ({name: 'Human'}) → ['CanUse'] → (v)")[0].text
    c = to_cypher("fetch ({name: 'Human'})-[:CanUse]->(v)")[0].text
    assert a == b == c


def test_paper_map_fuses_into_one_query() -> None:
    program = ("objects := fetch({name: 'Human'}) -> ['CanUse'] -> (v)\n"
               "affordances n := fetch({name: n}) -> ['HasAffordance'] -> (v)\n"
               "map(\\u -> affordances u) objects")
    text, params = only(program, "map")
    assert text == (
        "MATCH (n0:Node)-[r0:`CanUse`]->(n1:Node)\n"
        "WHERE n0.name = $p0\n"
        "WITH n0, n1, r0 ORDER BY n0.handle, [type(r0), startNode(r0).handle, "
        "endNode(r0).handle] LIMIT $cap\n"
        "OPTIONAL MATCH (m0:Node)-[q0:`HasAffordance`]->(m1:Node)\n"
        "WHERE m0.name = n1.name\n"
        "WITH n0, n1, r0, CASE WHEN m0 IS NULL THEN null ELSE [properties(m1)] END AS row, "
        "m0.handle AS i0, [type(q0), startNode(q0).handle, endNode(q0).handle] AS i1\n"
        "ORDER BY n0.handle, [type(r0), startNode(r0).handle, endNode(r0).handle], i0, i1\n"
        "WITH n0, n1, r0, collect(row) AS sub\n"
        "RETURN properties(n1) AS c0, sub[..$inner_cap] AS sub, n0.handle AS o0, "
        "[type(r0), startNode(r0).handle, endNode(r0).handle] AS o1\n"
        "ORDER BY o0, o1")
    assert params == {"p0": "Human", "cap": RUNTIME, "inner_cap": RUNTIME}


def test_trajectory_parameters_fuse_with_the_argument_as_a_value() -> None:
    program = ("attributes n := fetch({name: n}) -> ['HasAttribute'] -> (v)\n"
               "trajectories a := fetch({handle: a}) -> ['HasTrajectory'] -> (v)\n"
               "trajectory_parameters := map(λa → trajectories a) attributes 'egg'\n"
               "trajectory_parameters")
    text, params = only(program, "map")
    assert "WHERE n0.name = $p0" in text and "WHERE m0.handle = n1.handle" in text
    assert params["p0"] == RUNTIME  # 'egg' is the definition's argument: bound at run time


def test_map_over_a_bound_node_reuses_the_outer_variable() -> None:
    program = "map (λu → fetch (u) -['HasPart']-> (p)) (fetch (:Object))"
    text, _ = only(program, "map")
    assert "OPTIONAL MATCH (n0)-[q0:`HasPart`]->(m1:Node)" in text


def test_filter_goes_into_where() -> None:
    text, params = only("filter (λv → v.belief > 0.5 and not (v.handle in $skip)) "
                        "(fetch ({name: 'Human'}) -> ['CanUse'] -> (v))", "filter",
                        {"skip": ["cup"]})
    # the filter runs on the first $cap matches, as the interpreter filters a fetch's answer
    assert text == ("MATCH (n0:Node)-[r0:`CanUse`]->(n1:Node)\n"
                    "WHERE n0.name = $p0\n"
                    "WITH n0, n1, r0, coalesce((n1.belief > $p1 AND "
                    "(NOT coalesce(n1.handle IN $p2, false))), false) AS keep\n"
                    "RETURN CASE WHEN keep THEN properties(n1) END AS c0, keep, n0.handle AS o0, "
                    "[type(r0), startNode(r0).handle, endNode(r0).handle] AS o1\n"
                    "ORDER BY o0, o1 LIMIT $cap")
    assert params == {"p0": "Human", "p1": 0.5, "p2": ["cup"], "cap": RUNTIME}


def test_filter_on_record_fields_and_edges() -> None:
    text, params = only("filter (λr → r.e.belief >= 0.8 or r.v.name == 'mug') "
                        "(fetch ({name: 'Human'}) -[e:CanUse]-> (v))", "filter")
    assert "coalesce((r0.belief >= $p1 OR n1.name = $p2), false) AS keep" in text
    assert params["p1"] == 0.8 and params["p2"] == "mug"


def test_paths_directions_types_and_props() -> None:
    text, params = only("fetch p = ({handle: 'human'}) -[:CanUse|HasPart*1..3]-> (a) "
                        "<-['IsTypeOf']- (b:Object {color: 'red', n: 1})", "fetch")
    assert text.split("\n")[:2] == [
        "MATCH s0 = (n0:Node)-[:`CanUse`|`HasPart`*1..3]->(n1:Node), "
        "(n1)<-[r1:`IsTypeOf`]-(n2:Node:`Object`)",
        "WHERE n0.handle = $p0 AND n2.type = $p1 AND n2.`prop_color` IN $p2 "
        "AND n2.`prop_n` IN $p3"]
    # props compare as Python does: 1 == True, so both are asked for
    assert params == {"p0": "human", "p1": "Object", "p2": ["red"], "p3": [1, True],
                      "cap": RUNTIME}


def test_open_path_length_uses_the_configured_maximum() -> None:
    text = to_cypher("fetch ({name: 'a'}) -[*2..]- (b)", max_path_length=4)[0].text
    assert "-[*2..4]-" in text


def test_repeated_variable_is_one_cypher_variable() -> None:
    text, _ = only("fetch (u:Human) -[e]- (v) <-[:HasPart]- (u)", "fetch")
    assert text.startswith("MATCH (n0:Node:`Human`)-[r0]-(n1:Node)<-[r1:`HasPart`]-(n0)\n")


def test_type_labels_only_for_plain_identifiers() -> None:
    text, params = only('fetch (a:"Odd Type") -> (b:Node)', "fetch")
    assert text.startswith("MATCH (n0:Node)-[r0]->(n1:Node)\n")  # no label from either
    assert params["p0"] == "Odd Type" and params["p1"] == "Node"


def test_pred_param_is_pythons_equality() -> None:
    assert pred_param("name", "cup") == "cup"
    assert pred_param("name", 3) is None  # a string field never equals a number
    assert pred_param("belief", True) == [1]
    assert pred_param("color", 0) == [0, False]
    assert pred_param("flag", True) == [True, 1]
    assert pred_param("n", 2**70) == [float(2**70)]
    for value in (None, float("inf")):
        with pytest.raises(RQLUnsupportedError):
            pred_param("k", value)


def test_what_cannot_be_expressed_says_so() -> None:
    assert to_cypher("fetch ({k: null})")[0].params["p0"] == INTERPRETER
    with pytest.raises(RQLUnsupportedError, match="not an identifier"):
        to_cypher("fetch ({'odd key': 1})")
    assert "not expressible" in explain(rql.analyze("fetch ({'odd key': 1})"))
    # where, and what happens instead: the error points at the predicate
    with pytest.raises(RQLUnsupportedError) as info:
        to_cypher("fetch (v)\nfetch (a {'odd key': 1})")
    err = info.value.to_dict()
    assert (err["line"], err["column"], err["end_column"]) == (2, 11, 23)
    assert err["excerpt"] == "fetch (a {'odd key': 1})\n          ^^^^^^^^^^^^"
    assert err["message"] == ("the property 'odd key' is not an identifier, so the Bolt "
                              "store keeps it only inside the props JSON")
    assert err["hint"] == "the interpreter runs this part of the program instead"
    with pytest.raises(RQLUnsupportedError) as info:  # on an edge, too
        to_cypher("fetch (a) -[e {'odd key': 1}]-> (b)")
    assert (info.value.to_dict()["line"], info.value.to_dict()["column"]) == (1, 16)
    with pytest.raises(RQLUnsupportedError) as info:  # and on every edge of a segment
        to_cypher("fetch (a) -[*1..2 {'odd key': 1}]-> (b)")
    assert (info.value.to_dict()["line"], info.value.to_dict()["column"]) == (1, 20)
    # a filter that does not fuse is simply not listed: its fetch runs, the lambda filters
    qs = to_cypher("filter (λv → v.props.color == 'red') (fetch (v:Object))")
    assert [q.kind for q in qs] == ["fetch"]


# -- the golden-text API: to_cypher / explain / CypherQuery ---------------------------------------
PROGRAM = ("fetch (o:Object)\n"
           "map (λx → fetch (x) -> ['HasAttribute'] -> (a)) (fetch (o:Object {name: $n}))\n"
           "filter (λv → v.belief > $b) (fetch (v))")


def test_queries_come_in_program_order_with_their_positions() -> None:
    qs = to_cypher(PROGRAM, {"n": "cup", "b": 0.5})
    assert [(q.kind, q.line, q.column) for q in qs] == [
        ("fetch", 1, 1), ("map", 2, 1), ("fetch", 2, 11), ("fetch", 2, 50), ("filter", 3, 1),
        ("fetch", 3, 30)]
    assert [q.params for q in qs] == [
        {"p0": "Object", "cap": RUNTIME},
        {"p0": "Object", "p1": "cup", "cap": RUNTIME, "inner_cap": RUNTIME},
        {"p0": RUNTIME, "cap": RUNTIME},  # the bound node's handle: known when it runs
        {"p0": "Object", "p1": "cup", "cap": RUNTIME},
        {"p0": 0.5, "cap": RUNTIME},
        {"cap": RUNTIME}]


def test_values_not_known_before_running_show_as_run_time() -> None:
    qs = to_cypher(PROGRAM)  # no params given
    assert qs[1].params["p1"] == qs[3].params["p1"] == qs[4].params["p0"] == RUNTIME
    # a filter value the interpreter would compare differently ('high' > a belief): run time
    assert to_cypher(PROGRAM, {"n": "cup", "b": "high"})[4].params["p0"] == RUNTIME
    # an edge property: a literal, a parameter, a parameter holding a list (the
    # interpreter refuses it when it runs); a list written in the program is refused before
    # anything runs, as in a node predicate
    assert to_cypher("fetch (a) -[e {w: 2}]-> (b)")[0].params["p0"] == [2]
    assert to_cypher("fetch (a) -[e {w: $x}]-> (b)", {"x": 1})[0].params["p0"] == [1, True]
    assert to_cypher("fetch (a) -[e {w: $x}]-> (b)")[0].params["p0"] == RUNTIME
    assert to_cypher("fetch (a) -[e {w: $x}]-> (b)", {"x": [1, 2]})[0].params["p0"] == (
        INTERPRETER)
    for listed in ("[1, 2]", "[1, $x]"):
        with pytest.raises(RQLTypeError, match="needs one value, but gets a list"):
            to_cypher(f"fetch (a) -[e {{w: {listed}}}]-> (b)", {"x": 1})


def test_a_map_or_filter_that_cannot_be_expressed_is_left_out_not_raised() -> None:
    qs = to_cypher("map (λx → fetch ({handle: x.name}) -> (a {k: null})) (fetch (o))")
    assert [q.kind for q in qs] == ["fetch", "fetch"]
    assert qs[0].params["p1"] == INTERPRETER


def test_a_shadowed_builtin_is_not_fused() -> None:
    fused = "filter (λv → v.belief > 1) (fetch (v))"
    assert [q.kind for q in to_cypher(f"g f := {fused}\ng $f")] == ["filter", "fetch"]
    assert [q.kind for q in to_cypher(f"g filter := {fused}\ng $f")] == ["fetch"]
    assert [q.kind for q in to_cypher(f"map (λf → {fused}) [$f]")] == ["filter", "fetch"]
    assert [q.kind for q in to_cypher(f"map (λfilter → {fused}) [$f]")] == ["fetch"]


def test_the_path_maximum_comes_from_the_call_or_the_analysis() -> None:
    first = "MATCH s0 = (n0:Node)-[*1..3]->(n1:Node)"
    assert to_cypher("fetch (a) -[*]-> (b)", max_path_length=3)[0].text.split("\n")[0] == first
    an = rql.analyze("fetch (a) -[*]-> (b)", max_path_length=3)
    assert to_cypher(an)[0].text.split("\n")[0] == first
    assert "-[*1..6]->" in to_cypher("fetch (a) -[*]-> (b)")[0].text  # the default


def test_fused_queries_get_the_path_maximum_and_the_given_params() -> None:
    mapped = to_cypher("map (λx → fetch (x) -[*]-> (b)) (fetch (o))", max_path_length=3)
    assert mapped[0].kind == "map" and "-[*1..3]->" in mapped[0].text
    kept = to_cypher("filter (λr → r.b.belief > 0.5) (fetch (a) -[*]-> (b))",
                     max_path_length=3)
    assert kept[0].kind == "filter" and "-[*1..3]->" in kept[0].text
    kept = to_cypher("filter (λv → v.belief > 0.5) (fetch (v {name: $n}))", {"n": "cup"})
    assert kept[0].params == {"p0": "cup", "p1": 0.5, "cap": RUNTIME}
    mapped = to_cypher("map (λx → fetch (x) -> (a {name: $n})) (fetch (o))", {"n": "cup"})
    assert mapped[0].params == {"p0": "cup", "cap": RUNTIME, "inner_cap": RUNTIME}
    # the program text is analyzed with the same maximum
    with pytest.raises(RQLLimitError, match="path length 5 exceeds the maximum of 3"):
        to_cypher("fetch (a) -[*1..5]-> (b)", max_path_length=3)


def test_an_error_has_an_excerpt_only_where_the_program_text_is_known() -> None:
    with pytest.raises(RQLUnsupportedError) as info:
        to_cypher(rql.analyze(rql.parse("fetch (v)\nfetch (a {'odd key': 1})")))
    assert (info.value.line, info.value.column, info.value.to_dict()["excerpt"]) == (2, 11, "")


def test_a_query_prints_its_kind_position_text_and_params() -> None:
    q = CypherQuery("fetch", "MATCH (n0:Node)\nRETURN n0", {"p0": "x", "cap": RUNTIME}, 2, 7)
    assert str(q) == ("-- fetch (line 2, column 7)\nMATCH (n0:Node)\nRETURN n0\n"
                      "-- params: {'p0': 'x', 'cap': '<run time>'}")
    assert str(CypherQuery("map", "M", {}, 0, 0)) == "-- map\nM\n-- params: {}"


def test_explain_joins_the_queries_or_says_why_there_are_none() -> None:
    one = ("MATCH (n0:Node)\nRETURN properties(n0) AS c0, n0.handle AS o0\nORDER BY o0 LIMIT "
           "$cap\n-- params: {'cap': '<run time>'}")
    assert explain(rql.analyze("fetch (v)\nfetch (w)")) == (
        f"-- fetch (line 1, column 1)\n{one}\n\n-- fetch (line 2, column 1)\n{one}")
    assert explain(rql.analyze("fetch (v {name: $n})"), {"n": "cup"}).endswith(
        "-- params: {'p0': 'cup', 'cap': '<run time>'}")
    assert explain(rql.analyze("fetch (v)\nfetch (a {'odd key': 1})")) == (
        "(not expressible in Cypher: the property 'odd key' is not an identifier, so the Bolt "
        "store keeps it only inside the props JSON; the interpreter runs it)")


# -- hostile values ---------------------------------------------------------------------------
def test_hostile_values_are_parameters_only() -> None:
    program = (f'fetch ({{name: "{HOSTILE}"}}) -> [\'CanUse\'] -> '
               f'(v:"{HOSTILE}" {{handle: $h, "{HOSTILE[0]}": "{HOSTILE}"}})')
    text, params = only(program, "fetch", {"h": HOSTILE})
    assert "DETACH" not in text and "'" not in text and '"' not in text
    assert params["p0"] == HOSTILE and params["p1"] == HOSTILE and params["p2"] == HOSTILE


def test_hostile_edge_types_never_reach_the_text() -> None:
    with pytest.raises(RQLAnalysisError, match="unknown edge type"):
        to_cypher('fetch (a) -["' + HOSTILE + '"]-> (b)')
    fetch = A.Fetch(A.Template(nodes=(A.NodePattern("a"), A.NodePattern("b")),
                               edges=(A.EdgePattern(types=(HOSTILE,)),)))
    from rql.cypher import Names, TemplateCypher

    with pytest.raises(UnknownEdgeType):
        TemplateCypher(fetch, ("a", "b"), (), Names())


def test_no_case_program_puts_a_quote_into_cypher() -> None:
    """Over the whole conformance suite: query texts carry no string literal at all."""
    seen = 0
    for case in load_cases():
        if case.error is not None:
            continue
        try:
            queries = to_cypher(case.program, case.params)
        except RQLUnsupportedError:
            continue
        for q in queries:
            seen += 1
            assert "'" not in q.text and '"' not in q.text, (case.id, q.text)
    assert seen > 50


def test_hostile_values_on_a_real_server(bolt_store: BoltStore) -> None:
    build_graph(bolt_store, {"nodes": [["human", "Human"], ["cup", "cup"]],
                             "edges": [["human", "CanUse", "cup"]]})
    for program, params in (
        (f'fetch ({{name: "{HOSTILE}"}}) -> [\'CanUse\'] -> (v)', {}),
        ("fetch ({name: $n}) -> ['CanUse'] -> (v)", {"n": HOSTILE}),
        ("filter (λv → v.name == $n) (fetch ({name: 'Human'}) -> ['CanUse'] -> (v))",
         {"n": HOSTILE}),
        ("map (λu → fetch ({name: $n}) -> ['CanUse'] -> (u2)) (fetch ({name: 'Human'}))",
         {"n": HOSTILE}),
    ):
        answer = rql.execute(bolt_store, program, params=params)
        assert answer["result"] in ([], [[]])
    assert bolt_store.count_nodes() == 2 and bolt_store.count_edges() == 1
