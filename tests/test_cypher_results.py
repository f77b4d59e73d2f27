"""The Cypher generator judged by its answers: each program runs on the real Bolt server
(ArcadeDB, through rql/cypher.py) and on the memory store (the matcher), on one graph made
to tell the generator's choices apart (Python's ``True == 1`` in props, a name shared by two
types, a node type that cannot be a label, a self-loop, parallel routes to one node). The
answers, their order, truncation and reason included, must be equal, and the round trips
must be the ones the generator promises: one query per fetch, one for a fused ``map`` or
``filter``, none when a fetch is not expressible and the matcher runs it instead.

The golden text of the queries is tests/test_cypher.py's; this file is what makes a wrong
query fail (it is also the Cypher test set of ``tools/mutation.py rql/cypher.py``)."""

from __future__ import annotations

from typing import Any

import pytest
from rql_conformance import build_graph, compact

from engine.bolt import BoltStore
from engine.memory import MemoryStore

GRAPH: dict[str, Any] = {
    "nodes": [
        {"handle": "human", "name": "human", "type": "Concept", "belief": 0.9},
        {"handle": "cup", "name": "cup", "type": "Object", "belief": 0.8,
         "props": {"color": "red", "n": 1, "size": 2.5, "hot": True}},
        {"handle": "mug", "name": "mug", "type": "Object", "belief": 0.6,
         "props": {"color": "blue", "n": 0, "hot": 1}},
        {"handle": "mug.n.02", "name": "mug", "type": "Concept", "belief": 0.5,
         "props": {"n": 1.0}},
        {"handle": "kettle", "name": "kettle", "type": "Object", "belief": 0.7,
         "props": {"color": "red", "n": True}},
        {"handle": "drinking", "name": "drinking", "type": "Activity", "belief": 0.9},
        {"handle": "pouring", "name": "pouring", "type": "Activity", "belief": 0.4,
         "props": {"n": False}},
        {"handle": "gadget", "name": "gadget", "type": "odd-type", "belief": 0.5,
         "props": {"odd key": 1}},
        {"handle": "loopy", "name": "loopy", "type": "Concept", "belief": 0.5,
         "props": {"big": 2**63 - 1, "small": -(2**63), "odd": 2**53 + 1}},
    ],
    "edges": [
        {"src": "human", "type": "CanUse", "dst": "cup", "belief": 0.5},
        {"src": "human", "type": "CanUse", "dst": "mug", "belief": 0.9},
        {"src": "human", "type": "CanUse", "dst": "kettle", "belief": 0.6,
         "props": {"paramtype": "pi"}},
        {"src": "mug", "type": "SimilarTo", "dst": "cup", "belief": 0.8,
         "props": {"paramtype": "pi"}},
        {"src": "human", "type": "CanPerformAction", "dst": "drinking", "belief": 0.7},
        {"src": "human", "type": "CanPerformAction", "dst": "pouring", "belief": 0.4},
        {"src": "cup", "type": "HasAffordance", "dst": "drinking", "belief": 0.9,
         "props": {"paramtype": "pi"}},
        {"src": "cup", "type": "HasAffordance", "dst": "pouring", "belief": 0.6},
        {"src": "kettle", "type": "HasAffordance", "dst": "pouring", "belief": 0.6,
         "props": {"paramtype": "q"}},
        {"src": "mug", "type": "HasAffordance", "dst": "drinking", "belief": 0.5},
        {"src": "mug.n.02", "type": "IsTypeOf", "dst": "mug", "belief": 0.5},
        {"src": "gadget", "type": "IsTypeOf", "dst": "cup", "belief": 0.5},
        {"src": "loopy", "type": "SimilarTo", "dst": "loopy", "belief": 0.5},
    ],
}

PAPER_MAP = ("objects := fetch({name: 'human'}) -> ['CanUse'] -> (v)\n"
             "affordances n := fetch({name: n}) -> ['HasAffordance'] -> (v)\n"
             "map(\\u -> affordances u) objects")

# (id, program, params, limits, round trips on Bolt)
CASES: list[tuple[str, str, dict[str, Any], dict[str, Any], int]] = [
    ("one hop by name", "fetch ({name: 'human'}) -[:CanUse]-> (v)", {}, {}, 1),
    ("in edges by handle, records", "fetch ({handle: 'cup'}) <-[e]- (v)", {}, {}, 1),
    ("both directions, a name of two nodes", "fetch ({name: 'mug'}) -[]- (v)", {}, {}, 1),
    ("label and a string prop", "fetch (v:Object {color: 'red'})", {}, {}, 1),
    ("a prop equal to 1 (1, 1.0 and True)", "fetch (v {n: 1})", {}, {}, 1),
    ("a prop equal to 0 (0 and False)", "fetch (v {n: 0})", {}, {}, 1),
    ("a prop equal to true (True and 1)", "fetch (v {hot: true})", {}, {}, 1),
    ("a float prop", "fetch (v {size: 2.5})", {}, {}, 1),
    ("the largest and smallest 64-bit integers, and one a float cannot hold",
     "[fetch (v {big: $big}), fetch (v {small: $small}), fetch (v {odd: $odd})]",
     {"big": 2**63 - 1, "small": -(2**63), "odd": 2**53 + 1}, {}, 3),
    ("the belief field", "fetch (v {belief: 0.9})", {}, {}, 1),
    ("the type as a property", "fetch (v {type: 'Activity'})", {}, {}, 1),
    ("a type that is no label", 'fetch (v:"odd-type") -[]-> (w)', {}, {}, 1),
    ("a handle and a name together", "fetch (v {handle: 'mug', name: 'mug'}) -[]-> (w)",
     {}, {}, 1),
    ("an edge prop", "fetch ({name: 'human'}) -[:CanUse {paramtype: 'pi'}]-> (v)", {}, {}, 1),
    ("an edge's belief", "fetch ({name: 'human'}) -[e {belief: 0.9}]-> (v)", {}, {}, 1),
    ("a parameter and an edge type set",
     "fetch ({name: $n}) -[:CanUse|CanPerformAction]-> (v)", {"n": "human"}, {}, 1),
    ("variable length, forward", "fetch ({name: 'human'}) -[*1..2]-> (v)", {}, {}, 1),
    ("variable length, backward segments", "fetch ({name: 'cup'}) <-[s*1..2]- (v)", {}, {}, 1),
    ("ranked paths either way",
     "rank (fetch p = ({name: 'human'}) -[*1..3]- ({name: 'cup'}))", {}, {}, 1),
    ("zero hops", "fetch ({name: 'cup'}) -[s*0..1]-> (v)", {}, {}, 1),
    ("exactly two hops", "fetch ({name: 'human'}) -[*2]-> (v)", {}, {}, 1),
    ("every edge of a segment has the prop",
     "fetch ({name: 'human'}) -[*1..2 {paramtype: 'pi'}]-> (v)", {}, {}, 1),
    ("an open length at the maximum path length", "fetch ({name: 'human'}) -[*]-> (v)",
     {}, {"max_path_length": 2}, 1),
    ("two hops, records",
     "fetch (a {name: 'human'}) -[:CanUse]-> (b) -[:HasAffordance]-> (c)", {}, {}, 1),
    ("a fixed hop then a variable one",
     "fetch p = (a {name: 'human'}) -[:CanUse]-> (b) -[*1..2]-> (c)", {}, {}, 1),
    ("a variable hop then a fixed one",
     "fetch (a {name: 'human'}) -[s*1..1]-> (b) -[e:HasAffordance]-> (c)", {}, {}, 1),
    ("two variable hops", "fetch ({name: 'human'}) -[*1..1]-> (b) <-[*1..1]- (c)", {}, {}, 1),
    ("a repeated variable closes a cycle", "fetch (a {name: 'human'}) -[:CanUse]-> (b) "
     "-[:HasAffordance]-> (c) <-[:CanPerformAction]- (a)", {}, {}, 1),
    ("a self-loop either way", "fetch (v) -[:SimilarTo]- (v)", {}, {}, 1),
    ("a cut keeps the first answers in order", "fetch ({name: 'human'}) -[]-> (v)",
     {}, {"limit": 2}, 1),
    ("a cut of records", "fetch (a) -[e]-> (b)", {}, {"limit": 3}, 1),
    ("every node, cut", "fetch (v)", {}, {"limit": 4}, 1),
    ("count", "count (fetch (v) -[]- ())", {}, {}, 1),
    ("map: a lambda over a bound node",
     "map (λx → fetch (x) -[:HasAffordance]-> (y)) (fetch ({name: 'human'}) -[:CanUse]-> (x))",
     {}, {}, 1),
    ("map: the paper's definition by name (6.6.2)", PAPER_MAP, {}, {}, 1),
    ("map: the definition itself as the function",
     "aff n := fetch (n) -[:HasAffordance {paramtype: 'pi'}]-> (v)\n"
     "map aff (fetch (x:Object))", {}, {}, 1),
    ("map: the element with a predicate of its own (none agree)",
     "map (λx → fetch (x {handle: 'cup'}) -[]-> (v)) (fetch ({handle: 'mug'}) -[]- (x))",
     {}, {}, 1),
    ("map: the element with a type of its own",
     "map (λx → fetch (x:Object) <-[]- (v)) (fetch ({handle: 'human'}) -[]-> (x))",
     {}, {}, 1),
    ("map: two conditions outside and two inside",
     "map (λx → fetch (x) -[:HasAffordance {paramtype: 'pi', belief: 0.9}]-> (v)) "
     "(fetch (x:Object {color: 'red'}))", {}, {}, 1),
    ("map: open lengths at the maximum path length, outside and inside",
     "map (λx → fetch (x) <-[*]- (y)) (fetch ({name: 'human'}) -[*]-> (x:Activity))",
     {}, {"max_path_length": 2}, 1),
    ("map: a correlated name and a condition of its own",
     "map (λu → fetch ({name: u, color: 'red'}) -[:HasAffordance]-> (v)) "
     "(fetch ({name: 'human'}) -[:CanUse]-> (u))", {}, {}, 1),
    ("a bound node in a map that does not fuse: one query per element",
     "map (λx → count (fetch (x) -[]- ())) (fetch (x:Object))", {}, {}, 4),
    ("map: a variable-length inner fetch",
     "map (λx → fetch (x) <-[*1..2]- (y)) (fetch (x:Object))", {}, {}, 1),
    ("map: inner records and a cut of the inner answers",
     "map (λx → fetch (x) -[e]- (y)) (fetch (x {color: 'red'}))", {}, {"limit": 2}, 1),
    ("filter: belief above", "filter (λx → x.belief > 0.6) (fetch (x:Object))", {}, {}, 1),
    ("filter: flipped comparison", "filter (λx → 0.6 <= x.belief) (fetch (x:Object))",
     {}, {}, 1),
    ("filter: or, in", "filter (λx → x.name == 'mug' or x.handle in ['cup']) "
     "(fetch ({name: 'human'}) -[]-> (x))", {}, {}, 1),
    ("filter: not in, and, a parameter",
     "filter (λx → x.handle not in ['cup'] and x.belief < $b) (fetch ({name: 'human'}) -[]-> (x))",
     {"b": 0.85}, {}, 1),
    ("filter: not", "filter (λx → not (x.type == 'Activity')) "
     "(fetch ({name: 'human'}) -[]-> (x))", {}, {}, 1),
    ("filter: record fields and edge fields",
     "filter (λr → r.e.belief >= 0.6 and r.v.name != 'cup') (fetch ({name: 'human'}) -[e]-> (v))",
     {}, {}, 1),
    ("filter: edge type, src and dst",
     "filter (λr → r.e.type == 'HasAffordance' or r.e.dst == 'cup' or r.e.src == 'mug') "
     "(fetch (a) -[e]-> (b))", {}, {}, 1),
    ("filter: an edge fetch", "filter (λe → e.dst != 'cup') (fetch ({name: 'human'}) -[e]-> ())",
     {}, {}, 1),
    ("filter: cut before the filter",
     "filter (λx → x.name != 'mug') (fetch ({name: 'human'}) -[]-> (x))",
     {}, {"max_limit": 2, "limit": 2}, 1),
    ("not expressible: a null prop, the matcher runs it", "fetch (v {color: null})", {}, {}, 0),
    ("not expressible: a prop key that is no identifier", "fetch (v {'odd key': 1})", {}, {}, 0),
    ("anchored on the right, segments walked back to the anchor",
     "fetch (v) -[s*1..2]-> ({handle: 'cup'})", {}, {}, 1),
    ("a filter that does not fuse: its fetch, then the lambda",
     "filter (λv → v.props.color == 'red') (fetch (v:Object))", {}, {}, 1),
    ("a map that does not fuse: one query per element",
     "map (λx → fetch ({name: 'human'}) -[]-> (v {name: x.name})) (fetch (x:Object))",
     {}, {}, 4),
]


class RecordingBolt(BoltStore):
    """The session's BoltStore, keeping the text of each query RQL runs on it."""

    def __init__(self, inner: BoltStore) -> None:
        super().__init__(inner.driver, database=inner.database, owns_driver=False,
                         ensure_schema=False)
        self.queries: list[str] = []

    def run_cypher(self, query: str, params: dict[str, Any] | None = None, *,
                   timeout_s: float | None = None) -> list[dict]:
        self.queries.append(query)
        return super().run_cypher(query, params, timeout_s=timeout_s)


@pytest.fixture(scope="module")
def memory() -> MemoryStore:
    store = MemoryStore()
    build_graph(store, GRAPH)
    return store


@pytest.fixture
def bolt(_bolt_session_store: BoltStore) -> RecordingBolt:
    """The graph on the Bolt server (written again only when another test cleared it)."""
    store = RecordingBolt(_bolt_session_store)
    if (store.count_nodes(), store.count_edges()) != (len(GRAPH["nodes"]), len(GRAPH["edges"])) \
            or store.get_nodes(["loopy"]) == {}:
        store.clear()
        build_graph(store, GRAPH)
    return store


@pytest.mark.parametrize(("program", "params", "limits", "trips"),
                         [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bolt_answers_equal_the_matchers(memory: MemoryStore, bolt: RecordingBolt, program: str,
                                         params: dict, limits: dict, trips: int) -> None:
    want = answer_with(memory, program, params, limits)
    assert "error" not in want, want
    got = answer_with(bolt, program, params, limits)
    assert got == want, f"bolt: {compact(got.get('result'))}\nmemory: {compact(want['result'])}"
    assert len(bolt.queries) == trips, bolt.queries


def answer_with(store: Any, program: str, params: dict, limits: dict) -> dict[str, Any]:
    """``answer`` of the differential test, with this case's parameters."""
    import rql

    try:
        a = rql.execute(store, program, params=params, limits=limits)
    except rql.RQLError as err:
        return {"error": err.to_dict()}
    a["stats"].pop("elapsed_ms")
    return a


def test_every_case_has_an_answer(memory: MemoryStore) -> None:
    """A case whose answer is empty on both backends would let a wrong query pass."""
    for name, program, params, limits, _ in CASES:
        result = answer_with(memory, program, params, limits)["result"]
        flat = result if not isinstance(result, list) else [x for x in result if x not in ([], None)]
        assert flat, f"{name}: empty answer"

