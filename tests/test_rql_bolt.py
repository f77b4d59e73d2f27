"""RQL on the Bolt store (ArcadeDB) through the Cypher generator: a differential check that
every conformance case's whole answer, in order, equals the memory store's (the expectations
themselves run on bolt in test_rql_conformance.py), and the round trips it takes."""

from __future__ import annotations

import json
from typing import Any

import pytest
from rql_conformance import Case, build_graph, canonical, compact, load_cases

import rql
from engine.bolt import BoltStore
from engine.memory import MemoryStore

CASES = load_cases()


class Counting:
    """Counts the store's Cypher round trips (and nothing else changes)."""

    def __init__(self, store: BoltStore) -> None:
        self.store = store
        self.queries: list[str] = []

    def __call__(self, query: str, params: dict | None = None, **kw: Any) -> list[dict]:
        self.queries.append(query)
        return BoltStore.run_cypher(self.store, query, params, **kw)


@pytest.fixture
def counted(bolt_store: BoltStore) -> tuple[BoltStore, Counting]:
    counter = Counting(bolt_store)
    bolt_store.run_cypher = counter  # type: ignore[method-assign]
    return bolt_store, counter


class Preloaded:
    """The Bolt store with the case's graph already in it: loading it again is a no-op, so
    one graph serves every case written against it (ArcadeDB writes cost milliseconds)."""

    def __init__(self, store: BoltStore) -> None:
        self._store = store

    def __getattr__(self, name: str) -> Any:
        return getattr(self._store, name)

    def put_nodes(self, nodes: Any) -> None:
        pass

    def put_edges(self, edges: Any) -> None:
        pass


@pytest.fixture(scope="module")
def loaded(_bolt_session_store: BoltStore) -> dict[str, Any]:
    """Which graph the session's Bolt database holds for this module (by content)."""
    _bolt_session_store.clear()
    return {"key": None}


def _answer(store: Any, case: Case) -> Any:
    try:
        a = rql.execute(store, case.program, params=case.params, limits=case.limits)
    except rql.RQLError as err:
        d = err.to_dict()
        return {"error": {k: d[k] for k in ("kind", "message", "line", "column")}}
    return {"result": compact(a["result"]), "truncated": a["truncated"], "reason": a["reason"]}


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bolt_answer_equals_memory(_bolt_session_store: BoltStore, loaded: dict[str, Any],
                                   case: Case) -> None:
    """Answer (order included: rql/fetch.py defines it), truncation and reason (or error
    kind, message and position) are the same."""
    key = json.dumps(case.graph, sort_keys=True, default=str)
    if loaded["key"] != key:
        _bolt_session_store.clear()
        loaded["key"] = None
        build_graph(_bolt_session_store, case.graph)
        loaded["key"] = key
    bolt = Preloaded(_bolt_session_store)
    memory = MemoryStore()
    build_graph(memory, case.graph)
    assert _answer(bolt, case) == _answer(memory, case)


PAPER = {"nodes": [["human", "Human"], ["cup", "cup"], ["mug", "mug"], ["egg", "egg"],
                   ["fragile", "fragile"], ["grasp", "grasp"], ["drink", "drink"],
                   ["traj1", "traj1", "Trajectory"], ["traj2", "traj2", "Trajectory"]],
         "edges": [["human", "CanUse", "cup", 0.9], ["human", "CanUse", "mug", 0.8],
                   ["cup", "HasAffordance", "grasp"], ["cup", "HasAffordance", "drink"],
                   ["mug", "HasAffordance", "grasp"], ["egg", "HasAttribute", "fragile"],
                   ["fragile", "HasTrajectory", "traj1"], ["fragile", "HasTrajectory", "traj2"]]}


def test_paper_map_is_one_round_trip(counted: tuple[BoltStore, Counting]) -> None:
    store, counter = counted
    build_graph(store, PAPER)
    program = ("objects := fetch({name: 'Human'}) -> ['CanUse'] -> (v)\n"
               "affordances n := fetch({name: n}) -> ['HasAffordance'] -> (v)\n"
               "map(\\u -> affordances u) objects")
    got = canonical(compact(rql.execute(store, program)["result"]))
    assert got == canonical([["@grasp", "@drink"], ["@grasp"]])
    assert len(counter.queries) == 1 and "OPTIONAL MATCH" in counter.queries[0]


def test_trajectory_parameters_is_one_round_trip(counted: tuple[BoltStore, Counting]) -> None:
    store, counter = counted
    build_graph(store, PAPER)
    program = ("attributes n := fetch({name: n}) -> ['HasAttribute'] -> (v)\n"
               "trajectories a := fetch({handle: a}) -> ['HasTrajectory'] -> (v)\n"
               "trajectory_parameters := map(λa → trajectories a) attributes 'egg'\n"
               "trajectory_parameters")
    got = canonical(compact(rql.execute(store, program)["result"]))
    assert got == canonical([["@traj1", "@traj2"]])
    assert len(counter.queries) == 1


def test_filter_goes_into_where(counted: tuple[BoltStore, Counting]) -> None:
    store, counter = counted
    build_graph(store, PAPER)
    program = "filter (λv → v.name != 'mug' and v.belief >= 0.5) (fetch ({name: 'Human'}) -> ['CanUse'] -> (v))"
    assert compact(rql.execute(store, program)["result"]) == ["@cup"]
    assert len(counter.queries) == 1 and "n1.name <> $" in counter.queries[0]


def test_fetch_is_one_round_trip(counted: tuple[BoltStore, Counting]) -> None:
    store, counter = counted
    build_graph(store, PAPER)
    got = rql.execute(store, "fetch p = ({name: 'egg'}) -[*1..2]-> ()")["result"]
    assert canonical(compact(got)) == canonical([
        {"path": "egg -HasAttribute-> fragile", "belief": 0.5},
        {"path": "egg -HasAttribute-> fragile -HasTrajectory-> traj1", "belief": 0.25},
        {"path": "egg -HasAttribute-> fragile -HasTrajectory-> traj2", "belief": 0.25}])
    assert len(counter.queries) == 1


def test_unsupported_parts_fall_back_to_the_interpreter(
        counted: tuple[BoltStore, Counting]) -> None:
    store, counter = counted
    build_graph(store, {"nodes": [{"handle": "a", "props": {"k": None}}, {"handle": "b"},
                                  {"handle": "c", "props": {"k": 1}}], "edges": []})
    # a null predicate cannot be matched exactly in Cypher (missing vs nested): interpreter
    got = rql.execute(store, "fetch ({k: null})")["result"]
    assert canonical(compact(got)) == ["@a", "@b"]
    assert counter.queries == []
