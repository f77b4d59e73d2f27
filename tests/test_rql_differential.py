"""Differential test of the fetch backends: for generated graphs and generated programs
(hypothesis), the whole answer on the memory store (the matcher, natively) equals the answer
on the real ArcadeDB Bolt server (the Cypher generator) and through the protocol only (the
matcher over the GraphStore methods): values, their order, truncation and its reason, or the
same error. Limits as small as 1 cut answers, so the order decides what survives a cut.

Also the two disagreements issue 9 reported, as regression cases on every backend."""

from __future__ import annotations

from typing import Any

import pytest
from fixtures_rql import ProtocolOnly
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rql_conformance import build_graph

import rql
from engine.bolt import BoltStore
from engine.memory import MemoryStore
from rql.interpreter import backend_for

HANDLES = ("a", "b", "c", "d", "e")
NAMES = ("cup", "mug")
TYPES = ("IsTypeOf", "HasPart", "CanUse")


# -- graphs -----------------------------------------------------------------------------------
@st.composite
def graphs(draw: Any) -> dict[str, Any]:
    handles = draw(st.lists(st.sampled_from(HANDLES), min_size=1, max_size=5, unique=True))
    nodes = []
    for h in handles:
        props = draw(st.sampled_from([{}, {"color": "red"}, {"color": "blue"}, {"n": 1}]))
        nodes.append({"handle": h, "name": draw(st.sampled_from(NAMES)),
                      "type": draw(st.sampled_from(["Concept", "Object"])),
                      "belief": draw(st.sampled_from([0.5, 0.9])), "props": props})
    keys = draw(st.lists(st.tuples(st.sampled_from(handles), st.sampled_from(TYPES),
                                   st.sampled_from(handles)), max_size=9, unique=True))
    edges = [{"src": s, "type": t, "dst": d, "belief": draw(st.sampled_from([0.5, 0.8])),
              "props": draw(st.sampled_from([{}, {"paramtype": "pi"}, {"paramtype": "q"}]))}
             for s, t, d in keys]
    return {"nodes": nodes, "edges": edges}


# -- programs ---------------------------------------------------------------------------------
NODE_PROPS = st.sampled_from([
    "", "{handle: 'a'}", "{handle: 'b'}", "{name: 'cup'}", "{name: 'mug'}", "{color: 'red'}",
    "{type: 'Object'}", "{belief: 0.9}", "{n: 1}", "{name: 'cup', color: 'red'}"])
EDGE_PROPS = st.sampled_from(["", "", "", "{paramtype: 'pi'}", "{belief: 0.8}"])


@st.composite
def node_pattern(draw: Any, var: str | None) -> str:
    label = draw(st.sampled_from(["", "", ":Object"]))
    props = draw(NODE_PROPS)
    inner = (var or "") + label
    return "(" + inner + (" " if inner and props else "") + props + ")"


@st.composite
def edge_pattern(draw: Any, var: str | None) -> str:
    types = draw(st.sampled_from(["", ":IsTypeOf", ":HasPart", ":IsTypeOf|CanUse"]))
    length = draw(st.sampled_from(["", "", "", "*0..0", "*1..2", "*0..2", "*2"]))
    props = draw(EDGE_PROPS)
    spec = (var if var and not length else "") + types + length
    spec += (" " if spec and props else "") + props
    body = f"[{spec}]"
    return draw(st.sampled_from([f"-{body}->", f"<-{body}-", f"-{body}-"]))


@st.composite
def templates(draw: Any) -> str:
    n_edges = draw(st.integers(0, 2))
    node_vars = draw(st.lists(st.sampled_from([None, "u", "v", "w"]), min_size=n_edges + 1,
                              max_size=n_edges + 1))
    edge_vars = draw(st.lists(st.sampled_from([None, "e", "f"]), min_size=n_edges,
                              max_size=n_edges, unique_by=lambda v: v or object()))
    text = draw(node_pattern(node_vars[0]))
    for j in range(n_edges):
        text += " " + draw(edge_pattern(edge_vars[j])) + " " + draw(node_pattern(node_vars[j + 1]))
    if n_edges and draw(st.booleans()):
        text = "p = " + text
    return text


@st.composite
def programs(draw: Any) -> str:
    t = draw(templates())
    shape = draw(st.sampled_from(["fetch", "fetch", "take", "count", "map", "filter",
                                  "params"]))
    if shape == "params":  # values from the caller ($n, $t: see PARAMS)
        edge = draw(st.sampled_from(["-[:HasPart|IsTypeOf {paramtype: $t}]->", "<-[*0..2]-",
                                     "-[e {paramtype: $t}]-"]))
        return f"fetch ({{name: $n}}) {edge} (v)"
    if shape == "take":
        return f"take {draw(st.integers(1, 3))} (fetch {t})"
    if shape == "count":
        return f"count (fetch {t})"
    one = "(" + draw(st.sampled_from(["x", "x:Object", "x {name: 'cup'}"])) + ")"
    if shape == "map":  # the fused map on Bolt: one query
        inner = draw(st.sampled_from(["(x) -[:HasPart]-> (y)", "(x) <-[*1..2]- (y)",
                                      "({name: x}) -[k]- (y)"]))
        return f"map (λx → fetch {inner}) (fetch {one})"
    if shape == "filter":  # the fused filter on Bolt: WHERE
        cond = draw(st.sampled_from(["x.belief > 0.6", "x.name == 'mug'",
                                     "not (x.handle in ['a', 'c'])"]))
        return f"filter (λx → {cond}) (fetch {one} -[:IsTypeOf|HasPart]- ())"
    return f"fetch {t}"


# the answer limit, and rql_max_limit (a fetch cut at that many matches, before a filter)
LIMITS = st.sampled_from([{}, {"limit": 1}, {"limit": 2}, {"limit": 3}, {"max_limit": 1, "limit": 1},
                          {"max_limit": 2, "limit": 2}])


PARAMS = {"n": "cup", "t": "pi"}


def answer(store: Any, program: str, limits: dict[str, Any]) -> dict[str, Any]:
    """The whole answer (elapsed time left out), or the error's kind, message and place."""
    try:
        a = rql.execute(store, program, params=PARAMS, limits=limits)
    except rql.RQLError as err:
        d = err.to_dict()
        return {"error": {k: d[k] for k in ("kind", "message", "line", "column")}}
    a["stats"].pop("elapsed_ms")
    return a


@pytest.fixture(scope="module")
def bolt(_bolt_session_store: BoltStore) -> BoltStore:
    return _bolt_session_store


@settings(max_examples=60, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(graph=graphs(), cases=st.lists(st.tuples(programs(), LIMITS), min_size=4, max_size=8))
def test_memory_bolt_and_protocol_answers_are_equal(bolt: BoltStore, graph: dict[str, Any],
                                                    cases: list[tuple[str, dict]]) -> None:
    memory = MemoryStore()
    build_graph(memory, graph)
    bolt.clear()
    build_graph(bolt, graph)
    protocol = ProtocolOnly(memory)
    for program, limits in cases:
        want = answer(memory, program, limits)
        assert answer(bolt, program, limits) == want, f"bolt differs on {program!r} {limits}"
        assert answer(protocol, program, limits) == want, f"protocol differs on {program!r}"


# -- the disagreements of issue 9, on every backend --------------------------------------------
CUPS = {"nodes": [["cup", "cup"], ["mug", "mug"], ["bowl", "bowl"]],
        "edges": [["cup", "IsTypeOf", "mug"]]}


def test_zero_hop_path_has_one_node(rql_store: Any) -> None:
    """``-[*0..0]-`` matches the node itself: the path is [cup], not [cup, cup]."""
    build_graph(rql_store, CUPS)
    [path] = rql.execute(rql_store, "fetch ({name:'cup'}) -[*0..0]- ()")["result"]
    assert [n["handle"] for n in path["nodes"]] == ["cup"] and path["edges"] == []
    [rec] = rql.execute(rql_store, "fetch ({name:'cup'}) -[s*0..1]-> (v)",
                        limits={"limit": 1})["result"]
    assert [n["handle"] for n in rec["fields"]["s"]["nodes"]] == ["cup"]


def test_limit_keeps_the_first_nodes_by_handle(rql_store: Any) -> None:
    """``fetch (v)`` cut at 1 gives the smallest handle on every backend, whatever the
    order the nodes were written in."""
    build_graph(rql_store, CUPS)
    a = rql.execute(rql_store, "fetch (v)", limits={"limit": 1})
    assert [n["handle"] for n in a["result"]] == ["bowl"] and a["truncated"]
    b = rql.execute(rql_store, "fetch (v)")
    assert [n["handle"] for n in b["result"]] == ["bowl", "cup", "mug"]


def test_edges_at_a_node_come_in_key_order(rql_store: Any) -> None:
    """Answers follow the edge keys (type, src, dst) at each step, not insertion order."""
    build_graph(rql_store, {
        "nodes": [["h", "h"], ["z", "z"], ["a", "a"], ["m", "m"]],
        "edges": [["h", "IsTypeOf", "z"], ["h", "CanUse", "m"], ["a", "CanUse", "h"],
                  ["h", "IsTypeOf", "a"]]})
    got = rql.execute(rql_store, "fetch ({handle: 'h'}) -[e]- (v)")["result"]
    keys = [(r["fields"]["e"]["type"], r["fields"]["e"]["src"], r["fields"]["e"]["dst"])
            for r in got]
    assert keys == sorted(keys) == [("CanUse", "a", "h"), ("CanUse", "h", "m"),
                                    ("IsTypeOf", "h", "a"), ("IsTypeOf", "h", "z")]


def test_edge_property_filter(rql_store: Any) -> None:
    """``-[:HasParameters {paramtype: 'pi'}]->`` keeps the edges whose props say so."""
    build_graph(rql_store, {
        "nodes": [["driver", "driver"], ["p1", "p1", "Parameters"], ["p2", "p2", "Parameters"]],
        "edges": [{"src": "driver", "type": "HasParameters", "dst": "p1",
                   "props": {"paramtype": "pi"}},
                  {"src": "driver", "type": "HasParameters", "dst": "p2",
                   "props": {"paramtype": "theta"}}]})
    prog = "fetch ({name: 'driver'}) -[:HasParameters {paramtype: 'pi'}]-> (v)"
    assert [n["handle"] for n in rql.execute(rql_store, prog)["result"]] == ["p1"]
    paper = "fetch ({name: 'driver'}) -> ['HasParameters' {paramtype: $t}] -> (v)"
    got = rql.execute(rql_store, paper, params={"t": "theta"})["result"]
    assert [n["handle"] for n in got] == ["p2"]
    assert rql.execute(rql_store, "fetch ({name: 'driver'}) -[:HasParameters {paramtype: "
                                  "'none'}]-> (v)")["result"] == []


def test_a_filtered_fetch_is_cut_before_the_filter(rql_store: Any) -> None:
    """``filter f (fetch ...)`` filters the fetch's answer, cut at ``rql_max_limit``: on Bolt
    the fused query filters the same first matches (not the first matches that pass)."""
    build_graph(rql_store, {
        "nodes": [["cup", "cup"], ["a", "mug"], ["b", "bowl"], ["c", "mug"]],
        "edges": [["cup", "HasPart", "a"], ["cup", "HasPart", "b"], ["cup", "HasPart", "c"]]})
    prog = "filter (λx → x.name == 'mug') (fetch ({name: 'cup'}) -[:HasPart]-> (x))"
    a = rql.execute(rql_store, prog, limits={"max_limit": 2, "limit": 2})
    assert [n["handle"] for n in a["result"]] == ["a"]
    assert a["reason"] == "a fetch stopped at 2 matches (rql_max_limit)"
    b = rql.execute(rql_store, prog)
    assert [n["handle"] for n in b["result"]] == ["a", "c"] and not b["truncated"]


def test_the_backend_is_chosen_once_per_store_kind(bolt: BoltStore) -> None:
    """A prepared program is compiled once per backend (memory matcher, protocol matcher,
    Cypher); running it again on a store of a kind it has seen reuses that code."""
    prep = rql.prepare("fetch ({name: 'cup'}) -[:IsTypeOf]-> (v)")
    memory = MemoryStore()
    stores = {"memory": memory, "protocol": ProtocolOnly(memory), "cypher": bolt}
    for name, store in stores.items():
        assert backend_for(store).name == name
        rql.execute(store, prep)
        code = prep.compiled.code(backend_for(store))
        rql.execute(store, prep)
        assert prep.compiled.code(backend_for(store)) is code
    assert prep.compiled.code(backend_for(memory)) is not prep.compiled.code(backend_for(bolt))
