"""MemoryStore owns plain dicts (engine/memory.py) and exports networkx: after any sequence
of writes, its adjacency and its export must be exactly what networkx's own public
``add_node`` / ``add_edge`` / ``remove_node`` / ``remove_edge`` build from the same writes."""

from __future__ import annotations

import random

import networkx as nx

from engine.memory import MemoryStore
from engine.model import Edge, Node

TYPES = ("IsTypeOf", "HasPart", "SimilarTo")


def _reference(nodes: list[Node], batches: list[list[Edge]]) -> nx.MultiDiGraph:
    g = nx.MultiDiGraph()
    for node in nodes:
        g.add_node(node.handle, n=node)
    for batch in batches:
        for e in batch:
            g.add_edge(e.src, e.dst, key=e.type, e=e)
    return g


def _layout(g: nx.MultiDiGraph) -> tuple:
    """Every adjacency of the graph with its order, through networkx's public views."""
    succ = [(u, [(v, [(k, d["e"]) for k, d in kd.items()]) for v, kd in g.succ[u].items()])
            for u in g]
    pred = [(u, [(v, [(k, d["e"]) for k, d in kd.items()]) for v, kd in g.pred[u].items()])
            for u in g]
    return [(h, d["n"]) for h, d in g.nodes(data=True)], succ, pred


def _store_layout(store: MemoryStore) -> tuple:
    """The same, read through the store's own accessors (values are Node / Edge)."""
    succ = [(u, [(v, list(kd.items())) for v, kd in store.out_adjacency[u].items()])
            for u in store.nodes_by_handle]
    pred = [(u, [(v, list(kd.items())) for v, kd in store.in_adjacency[u].items()])
            for u in store.nodes_by_handle]
    return list(store.nodes_by_handle.items()), succ, pred


def _same(store: MemoryStore, expected: nx.MultiDiGraph) -> None:
    assert _store_layout(store) == _layout(expected)
    # the export is built in iter_edges order: nodes and out-adjacency in the same order
    assert _layout(store.to_networkx())[:2] == _layout(expected)[:2]
    assert nx.utils.graphs_equal(store.graph, expected)
    assert store.count_nodes() == expected.number_of_nodes()
    assert store.count_edges() == expected.number_of_edges()
    assert list(store.iter_edges()) == [e for _, _, e in expected.edges(data="e")]
    assert list(store.iter_nodes()) == [n for _, n in expected.nodes(data="n")]
    # networkx counts a self-loop twice in degree(); the store counts an edge once
    assert store.degrees() == {h: d - len(expected.get_edge_data(h, h, default={}))
                               for h, d in expected.degree()}
    for h in expected:
        assert store.degree(h, direction="out") == expected.out_degree(h)
        assert store.degree(h, direction="in") == expected.in_degree(h)


def test_writes_equal_networkx_add_edge() -> None:
    nodes = [Node(h, h) for h in ("a", "b", "c")]
    first = [Edge("a", "IsTypeOf", "b"), Edge("a", "HasPart", "b"), Edge("b", "IsTypeOf", "a"),
             Edge("c", "SimilarTo", "c"), Edge("a", "IsTypeOf", "b", belief=0.9)]
    second = [Edge("a", "HasPart", "b", belief=0.7), Edge("b", "HasPart", "c"),
              Edge("c", "SimilarTo", "c", belief=0.8)]
    store = MemoryStore()
    store.put_nodes(nodes)
    store.put_edges(first)
    store.put_edges(second)
    _same(store, _reference(nodes, [first, second]))
    assert store.count_edges() == 5


def test_random_writes_and_deletes_equal_networkx() -> None:
    """A differential test: random puts and deletes on the store and on networkx."""
    for seed in range(30):
        rng = random.Random(seed)
        store, g = MemoryStore(), nx.MultiDiGraph()
        handles = [f"h{i}" for i in range(6)]
        for _ in range(60):
            op = rng.random()
            if op < 0.3:
                batch = [Node(h, rng.choice("xyz"), type=rng.choice(("Concept", "Word")))
                         for h in rng.sample(handles, rng.randint(1, 3))]
                store.put_nodes(batch)
                for n in batch:
                    g.add_node(n.handle, n=n)
            elif op < 0.7 and len(g) > 0:
                present = list(g)
                batch = [Edge(rng.choice(present), rng.choice(TYPES), rng.choice(present),
                              belief=rng.random()) for _ in range(rng.randint(1, 4))]
                store.put_edges(batch)
                for e in batch:
                    g.add_edge(e.src, e.dst, key=e.type, e=e)
            elif op < 0.85:
                gone = rng.sample(handles, 1)
                store.delete_nodes(gone)
                g.remove_nodes_from(gone)
            else:
                keys = [(rng.choice(handles), rng.choice(TYPES), rng.choice(handles))
                        for _ in range(3)] + [e.key for e in list(store.iter_edges())[:1]]
                store.delete_edges(keys)
                for src, type_, dst in keys:
                    if g.has_edge(src, dst, key=type_):
                        g.remove_edge(src, dst, key=type_)
            _same(store, g)


def test_a_bad_edge_in_a_batch_writes_nothing() -> None:
    store = MemoryStore()
    store.put_nodes([Node("a", "A")])
    try:
        store.put_edges([Edge("a", "IsTypeOf", "a"), Edge("a", "IsTypeOf", "nowhere")])
    except KeyError as exc:
        assert "nowhere" in str(exc)
    else:
        raise AssertionError("an edge to a missing node must be refused")
    assert store.count_edges() == 0 and list(store.iter_edges()) == []


def test_the_export_follows_writes() -> None:
    store = MemoryStore()
    store.put_nodes([Node("a", "A"), Node("b", "B")])
    first = store.graph
    assert store.graph is first  # no write: the same export
    store.put_edges([Edge("a", "IsTypeOf", "b")])
    assert store.graph is not first and store.graph.has_edge("a", "b", key="IsTypeOf")
    store.delete_edges([("a", "IsTypeOf", "b")])
    assert not store.graph.has_edge("a", "b")


def test_replacing_a_node_keeps_its_edges_and_indexes() -> None:
    store = MemoryStore()
    store.put_nodes([Node("a", "A"), Node("b", "B")])
    store.put_edges([Edge("a", "IsTypeOf", "b")])
    store.put_nodes([Node("a", "Alpha", type="Word")])
    assert store.graph.has_edge("a", "b", key="IsTypeOf")
    assert [n.name for n in store.find_nodes(name="Alpha")] == ["Alpha"]
    assert store.find_nodes(name="A") == []
    assert [n.handle for n in store.find_nodes(type="Word")] == ["a"]


def _index_answers(store: MemoryStore) -> tuple:
    """What the name and type indexes answer for every name and type in use."""
    nodes = list(store.iter_nodes())
    names = sorted({n.name for n in nodes} | {"nobody"})
    types = sorted({n.type for n in nodes} | {"NoType"})
    return ([[n.handle for n in store.find_nodes(name=x)] for x in names],
            [[n.handle for n in store.find_nodes(type=t)] for t in types],
            [[n.handle for n in store.find_nodes(name=x, type=t)] for x in names for t in types],
            store.counts_by_type())


def _expected(store: MemoryStore) -> tuple:
    """The same answers computed from the nodes alone."""
    nodes = list(store.iter_nodes())
    names = sorted({n.name for n in nodes} | {"nobody"})
    types = sorted({n.type for n in nodes} | {"NoType"})
    by = sorted(nodes, key=lambda n: n.handle)
    counts = {t: sum(n.type == t for n in nodes) for t in sorted({n.type for n in nodes})}
    return ([[n.handle for n in by if n.name == x] for x in names],
            [[n.handle for n in by if n.type == t] for t in types],
            [[n.handle for n in by if n.name == x and n.type == t] for x in names for t in types],
            (counts, store.counts_by_type()[1]))


def _random_node_writes(store: MemoryStore, rng: random.Random, n: int) -> None:
    for _ in range(n):
        h = f"h{rng.randrange(30)}"
        if rng.random() < 0.2:
            store.delete_nodes([h])
        else:  # a new node, or the stored one renamed or retyped (or as it was)
            store.put_nodes([Node(h, f"name{rng.randrange(6)}", rng.choice(["Concept", "Word"]))])


def test_the_indexes_are_made_when_first_read_and_kept_after() -> None:
    """A build or a load writes the nodes without the name and type indexes; the first read
    that needs one makes them, and later writes keep them: the answers are those of the
    nodes, whichever writes came before and after."""
    rng = random.Random(7)
    store = MemoryStore()
    _random_node_writes(store, rng, 200)
    assert not store._indexed  # nothing asked yet: no index made
    assert _index_answers(store) == _expected(store)
    assert store._indexed
    for _ in range(5):
        _random_node_writes(store, rng, 60)
        assert _index_answers(store) == _expected(store)
    store.clear()
    assert not store._indexed and store.find_nodes(name="name1") == []
