"""RQL at run time, beyond the case files: the time budget, store failures, the answer
JSON shape, the public API and the AST's spans."""

from __future__ import annotations

import json
import time

import pytest
import yaml
from fixtures_rql import ProtocolOnly
from rql_conformance import GRAPHS_DIR, build_graph

import rql
from engine.memory import MemoryStore
from engine.model import Edge, Node
from engine.settings import Settings
from rql import ast as A
from rql.answer import ANSWER_KEYS
from rql.errors import ERROR_KINDS, RQLError, RQLLimitError, RQLStoreError


def graph(name: str, store=None):
    store = store if store is not None else MemoryStore()
    build_graph(store, yaml.safe_load((GRAPHS_DIR / f"{name}.yaml").read_text()))
    return store


@pytest.fixture(scope="module")
def dense() -> MemoryStore:
    """40 nodes, each linked to the next 8: far too many long paths to enumerate."""
    s = MemoryStore()
    s.put_nodes(Node(f"n{i}", f"node {i}") for i in range(40))
    s.put_edges(Edge(f"n{i}", "SimilarTo", f"n{(i + k) % 40}", 0.5)
                for i in range(40) for k in range(1, 9))
    return s


# -- the time budget -------------------------------------------------------------------------


@pytest.mark.parametrize("wrap", [False, True], ids=["memory", "memory-protocol"])
def test_time_budget_cuts_a_fetch_and_says_so(dense, wrap) -> None:
    store = ProtocolOnly(dense) if wrap else dense
    t0 = time.perf_counter()
    answer = rql.execute(store, "count (fetch ({handle: 'n0'}) -[*1..6]- ())",
                         limits={"time_budget_s": 0.05})
    assert time.perf_counter() - t0 < 2.0
    assert answer["truncated"] is True
    assert "time budget of 0.05 s" in answer["reason"]
    assert answer["result"] > 0


def test_time_budget_aborts_a_run_past_the_budget_and_its_slack(dense) -> None:
    with pytest.raises(RQLLimitError) as info:
        rql.execute(dense, "map (λx → x + 1) $xs", params={"xs": list(range(2_000_000))},
                    limits={"time_budget_s": 0.02})
    assert "time budget of 0.02 s (rql_time_budget_s) plus 0.05 s" in info.value.message
    assert info.value.to_dict()["http_status"] == 422


def test_limits_come_from_settings() -> None:
    s = Settings(rql_default_limit=7, rql_max_limit=70, rql_max_path_length=3,
                 rql_time_budget_s=1.5)
    lim = rql.limits_from(None, s)
    assert (lim.limit, lim.max_limit, lim.max_path_length, lim.time_budget_s) == (7, 70, 3, 1.5)
    assert rql.limits_from({"limit": 2}, s).limit == 2
    store = graph("small")
    answer = rql.execute(store, "fetch (n)", settings=s)
    assert len(answer["result"]) == 6
    answer = rql.execute(store, "fetch (n)", settings=Settings(rql_default_limit=2))
    assert len(answer["result"]) == 2 and answer["truncated"]
    with pytest.raises(RQLLimitError):
        rql.execute(store, "fetch (a) -[*4]-> (b)", settings=s)


# -- store failures ------------------------------------------------------------------------------


class FailingStore(ProtocolOnly):
    """A store whose traversal fails, as a Bolt store does when its server goes away."""

    def neighbors(self, handle, **kw):
        raise ConnectionError("server closed the connection")


def test_store_failure_is_a_store_error() -> None:
    store = FailingStore(graph("small"))
    with pytest.raises(RQLStoreError) as info:
        rql.execute(store, "fetch ({handle: 'a'}) -> (x)")
    err = info.value
    assert err.http_status == 503 and err.kind == "store"
    assert "ConnectionError: server closed the connection" in err.message
    assert err.to_dict()["kind"] == "store"
    # what does not touch the failing call still works
    assert rql.execute(store, "fetch ({handle: 'a'})")["result"][0]["handle"] == "a"


# -- errors ---------------------------------------------------------------------------------------


def test_error_kinds_and_statuses() -> None:
    statuses = {cls.kind: cls.http_status for cls in ERROR_KINDS}
    assert statuses == {"syntax": 400, "analysis": 422, "type": 422, "limit": 422,
                        "store": 503, "not_found": 404}
    for cls in ERROR_KINDS:
        assert issubclass(cls, RQLError)


def test_error_dict_shape() -> None:
    with pytest.raises(RQLError) as info:
        rql.parse("map (λx → x.name\n")
    d = info.value.to_dict()
    assert set(d) == {"kind", "message", "line", "column", "end_line", "end_column",
                      "excerpt", "expected", "hint", "http_status"}
    assert (d["kind"], d["line"], d["column"]) == ("syntax", 1, 17)
    assert d["excerpt"] == "map (λx → x.name\n                ^"
    assert "')'" in d["expected"]
    json.dumps(d)


# -- the answer shape ------------------------------------------------------------------------------


def test_answer_json_shapes() -> None:
    store = graph("small")
    answer = rql.execute(store, "fetch (x {handle: 'a'}) -[r:HasPart]-> (y {handle: 'e'})")
    assert tuple(answer) == ANSWER_KEYS
    assert answer["truncated"] is False and answer["reason"] is None
    assert answer["stats"]["values"] == 1 and answer["stats"]["elapsed_ms"] >= 0
    (rec,) = answer["result"]
    assert rec["kind"] == "record" and list(rec["fields"]) == ["x", "r", "y"]
    node = rec["fields"]["y"]
    assert node == {"kind": "node", "id": Node("e", "epsilon").id, "handle": "e",
                    "name": "epsilon", "type": "Word", "belief": 0.5,
                    "props": {"color": "red", "size": 3}, "media": []}
    assert rec["fields"]["r"] == {"kind": "edge", "type": "HasPart", "src": "a", "dst": "e",
                                  "belief": 0.6, "props": {}}
    (path,) = rql.execute(store, "fetch ({handle: 'a'}) -[*2]-> ({handle: 'c'})")["result"]
    assert path["kind"] == "path" and path["length"] == 2
    assert path["belief"] == pytest.approx(0.9 * 0.8)
    assert [n["handle"] for n in path["nodes"]] == ["a", "b", "c"]
    assert [(e["src"], e["dst"]) for e in path["edges"]] == [("a", "b"), ("b", "c")]
    props = rql.execute(store, "(node 'e').props")["result"]
    assert props == {"kind": "map", "entries": {"color": "red", "size": 3}}
    scalars = rql.execute(store, "[1, 2.5, 'x', true, null]")["result"]
    assert scalars == [1, 2.5, "x", True, None]
    json.dumps(answer)


# -- the public API ------------------------------------------------------------------------------


def test_public_api() -> None:
    for name in ("parse", "analyze", "execute", "evaluate", "explain", "prepare",
                 "print_program", "RQLError", "Limits"):
        assert name in rql.__all__ and hasattr(rql, name)


def test_evaluate_gives_raw_values() -> None:
    store = graph("paper")
    res = rql.evaluate(store, "fetch ({name: 'Human'}) -> ['CanUse'] -> (v)")
    assert {n.handle for n in res.value} == {"cup", "mug", "shoe"}
    assert all(isinstance(n, Node) for n in res.value) and not res.truncated


def test_prepare_is_cached_by_text() -> None:
    text = "fetch ({name: $who}) -> ['CanUse'] -> (v)"
    assert rql.prepare(text) is rql.prepare(text)
    assert rql.prepare(text).analysis.params == {"who"}


def test_explain_shows_plan_and_normalized_program() -> None:
    out = rql.explain("objects := fetch({name: 'Human'}) -> ['CanUse'] -> (v)\n"
                      "map(λu → count (fetch (u) -> (x))) objects")
    assert out["program"].splitlines()[0] == "objects := fetch ({name: 'Human'})-[:'CanUse']->(v)"
    assert "via the name index" in out["plan"]
    assert "via the bound node 'u'" in out["plan"]
    scan = rql.explain("fetch (v {color: 'red'})")["plan"]
    assert "a scan of all nodes" in scan


def test_bound_predicates_never_scan() -> None:
    """A handle, name or type predicate starts at its index, whatever the template."""
    for q, how in [("fetch ({handle: $h}) -> (v)", "handle index"),
                   ("fetch (v) <- ({name: 'x'})", "name index"),
                   ("fetch (a) -> (b:Word) -> (c)", "type index"),
                   ("fetch (a) -> ({type: 'Word'})", "type index")]:
        assert f"via the {how}" in rql.explain(q)["plan"], q


def test_ast_spans_and_equality() -> None:
    prog = rql.parse("x := 1\nfetch (v {name: x}) -[e:CanUse]-> (w)")
    fetch = prog.statements[1].expr
    assert isinstance(fetch, A.Fetch)
    assert (fetch.span.line, fetch.span.column) == (2, 1)
    edge = fetch.template.edges[0]
    assert (edge.span.column, edge.type_spans[0].column) == (21, 25)
    assert fetch.template.nodes[0].props[0].value.span.column == 17
    # equality ignores positions, so a re-parse of printed text is equal
    assert rql.parse("x := 1;   fetch (v {name: x})-[e:'CanUse']->(w)") == prog
    with pytest.raises(AttributeError):
        fetch.template = None  # frozen


class NoScanStore(ProtocolOnly):
    """A store that refuses full scans: a bound handle, name or type must use an index."""

    def iter_nodes(self):
        raise AssertionError("full scan of the nodes")

    def find_nodes(self, *, name=None, type=None, props=None, limit=None):
        if name is None and type is None:
            raise AssertionError("find_nodes without an indexed field is a scan")
        return super().find_nodes(name=name, type=type, props=props, limit=limit)


@pytest.mark.parametrize("program, params", [
    ("fetch ({handle: $h}) -> ['HasPart'] -> (v)", {"h": "a"}),
    ("fetch ({name: 'alpha'}) -> (v)", {}),
    ("fetch (v) <- ({name: 'alpha'})", {}),
    ("fetch (x:Word) -> ['SimilarTo'] -> (y)", {}),
    ("fetch (x) -[*1..2]-> ({type: 'Concept', name: 'gamma'})", {}),
    ("map (λn → fetch (n) -> (m)) (fetch ({handle: 'a'}) -> (x))", {}),
])
def test_bound_properties_never_scan_at_run_time(program, params) -> None:
    store = NoScanStore(graph("small"))
    rql.execute(store, program, params=params)
