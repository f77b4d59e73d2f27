"""The matcher (rql/matcher.py) beyond its answers (those are tests/rql_cases/matcher.yaml):
the work it reports to the time budget, which is what makes a fetch over a hub or a scan stop
on time while an index hit still answers, the order of index hits, and store failures.

Work is observed exactly, without a clock race: inside ``run_from(an instant long past)``
both deadlines of the run have passed when it starts, so the budget looks at the clock
after its first ``CHECK_EVERY`` units of work and stops the fetch there (rql/budget.py). An
answer then holds what was found within those units, a number the tests work out by hand.
"""

from __future__ import annotations

import time
from typing import Any

import pytest
from fixtures_rql import ProtocolOnly

import rql
from engine.memory import MemoryStore
from engine.model import Edge, Node
from rql.budget import CHECK_EVERY, run_from
from rql.errors import RQLStoreError

SPENT = "the time budget of"  # the start of the reason of an answer cut by the budget


def _store(backend: str, nodes: list[Node], edges: list[Edge]) -> Any:
    store = MemoryStore()
    store.put_nodes(nodes)
    store.put_edges(edges)
    return store if backend == "memory" else ProtocolOnly(store)


def spent(store: Any, program: str) -> dict[str, Any]:
    """The answer of a run whose time budget is spent before it starts."""
    with run_from(time.perf_counter() - 3600):
        return rql.execute(store, program, limits={"limit": 1000, "max_limit": 1000})


def handles(answer: dict[str, Any]) -> list[str]:
    return [v["handle"] for v in answer["result"]]


BACKENDS = pytest.mark.parametrize("backend", ["memory", "memory-protocol"])


@BACKENDS
def test_an_index_hit_answers_where_a_scan_runs_out(backend: str) -> None:
    """100 filler nodes and one target: by name or type the target is one unit of work,
    found; by a props condition every node is examined, one unit each, and the fetch stops
    after CHECK_EVERY of them, before the target (it sorts last)."""
    nodes = [Node(f"a{i:03}", f"filler{i}", "Concept") for i in range(100)]
    nodes.append(Node("zz", "target", "Rare", props={"size": 1}))
    store = _store(backend, nodes, [])
    assert handles(spent(store, "fetch ({name: 'target'})")) == ["zz"]
    assert handles(spent(store, "fetch (v:Rare)")) == ["zz"]
    assert handles(spent(store, "fetch (v {handle: 'zz', name: 'target'})")) == ["zz"]
    assert handles(spent(store, "fetch (v {handle: 'zz', size: 1})")) == ["zz"]
    assert handles(spent(store, "fetch (v:Rare {handle: 'zz'})")) == ["zz"]
    scan = spent(store, "fetch (v {size: 1})")
    assert scan["result"] == [] and scan["truncated"] and scan["reason"].startswith(SPENT)
    cut = spent(store, "fetch (v)")  # a scan without conditions: the first nodes by handle
    assert handles(cut) == [f"a{i:03}" for i in range(CHECK_EVERY - 1)] and cut["truncated"]


@BACKENDS
def test_a_name_and_a_type_are_one_index_hit(backend: str) -> None:
    """100 nodes share the name 'filler' with type Concept, one more has it with type Rare:
    name and type together pick that one (one unit); by the name alone the fetch would
    examine the hundred first and run out of budget."""
    nodes = [Node(f"a{i:03}", "filler", "Concept") for i in range(100)]
    nodes.append(Node("zz", "filler", "Rare"))
    store = _store(backend, nodes, [])
    assert handles(spent(store, "fetch (v:Rare {name: 'filler'})")) == ["zz"]
    assert handles(spent(store, "fetch (v {name: 'filler', type: 'Rare'})")) == ["zz"]
    by_name = spent(store, "fetch (v {name: 'filler'})")
    assert len(by_name["result"]) == CHECK_EVERY - 1 and by_name["truncated"]


@BACKENDS
def test_one_hop_from_a_handle_costs_one_plus_its_edges(backend: str) -> None:
    """From a handle, one hop is 1 + edges units in one report: 62 edges (63 units) fit in
    the 64 the budget allows before it looks at the clock, 63 edges (64 units) do not."""
    for spokes, by_handle, by_name in ((61, True, True), (62, True, False), (63, False, False)):
        nodes = [Node("hub", "hub")] + [Node(f"s{i:03}", f"s{i:03}") for i in range(spokes)]
        edges = [Edge("hub", "HasPart", f"s{i:03}", 0.5) for i in range(spokes)]
        store = _store(backend, nodes, edges)
        # by name, the index hit is one more unit: 61 edges fit, 62 do not
        for program, whole in (("fetch ({handle: 'hub'}) -[]-> (v)", by_handle),
                               ("fetch ({name: 'hub'}) -[]-> (v)", by_name)):
            a = spent(store, program)
            assert len(a["result"]) == (spokes if whole else 0), (spokes, program)
            assert a["truncated"] is not whole, (spokes, program)


def tree(backend: str, children: int, grandchildren: int) -> Any:
    """root -> c0..c{children-1}, each -> its own grandchildren (HasPart)."""
    nodes = [Node("root", "root")]
    edges = []
    for i in range(children):
        c = f"c{i}"
        nodes.append(Node(c, c))
        edges.append(Edge("root", "HasPart", c, 0.5))
        for k in range(grandchildren):
            g = f"{c}.g{k}"
            nodes.append(Node(g, g))
            edges.append(Edge(c, "HasPart", g, 0.5))
    return _store(backend, nodes, edges)


@BACKENDS
def test_every_examined_edge_is_work(backend: str) -> None:
    """Expanding a node costs 1 + its edges. root has 10 children (11 units), each child 6
    grandchildren (7 units): of the budget's 64 units the root leaves 53, which pay for 7
    children (49; the 8th would need 56), so 7 x 6 = 42 grandchildren come back."""
    store = tree(backend, 10, 6)
    two = spent(store, "fetch ({handle: 'root'}) -[]-> (b) -[]-> (c)")
    assert len(two["result"]) == 42 and two["truncated"]
    assert [r["fields"]["b"]["handle"] for r in two["result"]][::6] == [f"c{i}" for i in range(7)]
    # the same walk as a segment of exactly two hops: the same units, the same 42
    seg = spent(store, "count (fetch ({handle: 'root'}) -[*2]-> (c))")
    assert seg["result"] == 42
    # one hop: 11 units, well within the budget, whole
    one = spent(store, "fetch ({handle: 'root'}) -[]-> (b)")
    assert len(one["result"]) == 10 and not one["truncated"]


@BACKENDS
def test_a_hub_stops_a_fetch_at_once(backend: str) -> None:
    """A node with 100 edges is 101 units at once: nothing comes back, whichever way the
    fetch reaches the hub (its handle alone, its name, a type, or a second step)."""
    nodes = [Node("hub", "hub", "Hub")] + [Node(f"s{i:03}", f"s{i:03}") for i in range(100)]
    nodes.append(Node("door", "door"))
    edges = [Edge("hub", "HasPart", f"s{i:03}", 0.5) for i in range(100)]
    edges.append(Edge("door", "HasPart", "hub", 0.5))
    store = _store(backend, nodes, edges)
    for program in ("fetch ({handle: 'hub'}) -[]-> (v)", "fetch ({name: 'hub'}) -[]-> (v)",
                    "fetch (h:Hub) -[e]-> (v)", "fetch ({handle: 'door'}) -[]-> () -[]-> (v)",
                    "fetch ({handle: 'hub'}) -[*1..2]-> (v)"):
        a = spent(store, program)
        assert a["result"] == [] and a["truncated"], program
        assert a["reason"].startswith(SPENT), program
    # the door itself (2 units) is fine
    assert handles(spent(store, "fetch ({handle: 'door'}) -[]-> (v)")) == ["hub"]


@BACKENDS
def test_index_hits_come_in_handle_order(backend: str) -> None:
    """Nodes written in reverse handle order come back by handle, from the name and the
    type index alike (the protocol's find_nodes promises no order)."""
    nodes = [Node(h, "mug", "Object") for h in ("mug.n.03", "mug.n.02", "mug.n.01")]
    store = _store(backend, nodes, [])
    want = ["mug.n.01", "mug.n.02", "mug.n.03"]
    assert handles(rql.execute(store, "fetch ({name: 'mug'})")) == want
    assert handles(rql.execute(store, "fetch (v:Object)")) == want
    assert handles(rql.execute(store, "fetch (v {name: 'mug', type: 'Object'})")) == want


class FailingStore(ProtocolOnly):
    """A store one of whose read methods fails, as a server that went away does."""

    def __init__(self, inner: MemoryStore, failing: str) -> None:
        super().__init__(inner)
        self.failing = failing

    def _check(self, name: str) -> None:
        if name == self.failing:
            raise ConnectionError(f"{name}: server closed the connection")

    def get_nodes(self, handles: Any) -> dict[str, Node]:
        self._check("get_nodes")
        return super().get_nodes(handles)

    def find_nodes(self, **kw: Any) -> list[Node]:
        self._check("find_nodes")
        return super().find_nodes(**kw)

    def iter_nodes(self) -> Any:
        self._check("iter_nodes")
        return super().iter_nodes()

    def neighbors(self, handle: str, **kw: Any) -> list[Edge]:
        self._check("neighbors")
        return super().neighbors(handle, **kw)


@pytest.mark.parametrize(("failing", "program"), [
    ("get_nodes", "fetch ({handle: 'cup'})"),
    ("get_nodes", "fetch ({name: 'human'}) -[]-> (v)"),  # the other ends of the edges
    ("find_nodes", "fetch ({name: 'cup'})"),
    ("find_nodes", "fetch (v:Object)"),
    ("iter_nodes", "fetch (v)"),
    ("iter_nodes", "fetch (v {color: 'red'})"),
    ("neighbors", "fetch ({name: 'human'}) -[]-> (v)"),
])
def test_a_store_failure_is_a_store_error(failing: str, program: str) -> None:
    """Each read the matcher makes through the protocol reports a failure as a store error
    (HTTP 503, "retry"), naming the exception, not as a wrong or empty answer."""
    inner = MemoryStore()
    inner.put_nodes([Node("human", "human"), Node("cup", "cup", "Object", props={"color": "red"})])
    inner.put_edges([Edge("human", "CanUse", "cup", 0.5)])
    assert rql.execute(ProtocolOnly(inner), program)["result"], program  # it answers when well
    with pytest.raises(RQLStoreError) as info:
        rql.execute(FailingStore(inner, failing), program)
    err = info.value
    assert err.kind == "store" and err.http_status == 503
    assert err.message == (f"the graph store failed: ConnectionError: {failing}: server "
                           "closed the connection")
    assert err.hint == "the program may be fine; retry, or check the store"


class ReversedOrder(ProtocolOnly):
    """A store that lists neighbours and index hits in reverse: the protocol promises no
    order (a Bolt server returns its own), so the matcher must sort them itself."""

    def find_nodes(self, **kw: Any) -> list[Node]:
        return super().find_nodes(**kw)[::-1]

    def neighbors(self, handle: str, **kw: Any) -> list[Edge]:
        return super().neighbors(handle, **kw)[::-1]


def test_answers_do_not_depend_on_the_stores_order() -> None:
    """The same answers, in the same order, from a store that lists everything backwards."""
    memory = MemoryStore()
    memory.put_nodes([Node("h", "h"), Node("a", "x"), Node("b", "x"), Node("c", "c")])
    memory.put_edges([Edge("h", "HasPart", "a", 0.5), Edge("h", "HasPart", "b", 0.5),
                      Edge("c", "CanUse", "h", 0.5)])
    for program in ("fetch ({handle: 'h'}) -[]-> (v)", "fetch ({handle: 'h'}) -[e]- ()",
                    "fetch ({name: 'x'})", "fetch ({name: 'x'}) <-[]- (v)"):
        want = rql.execute(memory, program)["result"]
        assert len(want) >= 2, program
        assert rql.execute(ReversedOrder(memory), program)["result"] == want, program
