"""The memory graph's snapshot file (engine/snapshot.py, version 3): what is loaded is what was
saved, value for value and type for type, in every chunk layout; document ids are written once;
an old, foreign or cut-short file is refused with the graph left for the caller's replay."""

from __future__ import annotations

import io
import pickle
import pickletools

import pytest
from fixtures_core import chain_feed

from engine import snapshot
from engine.memory import MemoryStore
from engine.model import Edge, Node
from engine.runtime import Engine
from engine.snapshot import NODE_FIELDS, SNAPSHOT_VERSION
from engine.store import graph_signature
from ingest.parser import submit_feeds


class Tag(str):
    """A str subclass (a StrEnum member, say): equal to a plain str, not the same type."""


def exact(store: MemoryStore) -> bytes:
    """Every record's fields in store order, pickled without the memo: equal bytes only for
    the same values of the same types (1 vs 1.0, -0.0 vs 0.0, tuple vs list, str subclass)."""
    rows = ([tuple(getattr(n, f) for f in NODE_FIELDS) for n in store.iter_nodes()],
            [tuple(getattr(e, f) for f in snapshot.EDGE_FIELDS) for e in store.iter_edges()])
    buf = io.BytesIO()
    pickler = pickle.Pickler(buf, protocol=pickle.HIGHEST_PROTOCOL)
    pickler.fast = True
    pickler.dump(rows)
    return buf.getvalue() + repr(rows).encode()  # repr: a str subclass shows its class too


def varied_store(n: int = 40) -> MemoryStore:
    """Records that a table must not merge: int and float beliefs, -0.0, NaN, tuples inside
    props, an int or a float among the sources, unhashable sources."""
    store = MemoryStore()
    nodes = []
    for i in range(n):
        nodes.append(Node(f"h{i}", f"name{i % 7}", "Concept" if i % 3 else "Word",
                          belief=[0.6, 1, 1.0, -0.0, 0.0, float("nan")][i % 6],
                          props={"gloss": f"g{i}", "pair": (i, str(i)), "n": i % 2},
                          sources=[f"doc{i % 4}"] + ([f"doc{i % 5}"] if i % 2 else []),
                          created_at=float(i // 10), updated_at=i // 10,
                          mentions=[["doc1", f"r{i}", ["k"]]] if i % 9 == 0 else []))
    nodes[22].sources = ["doc1", 7]  # an int where document ids go
    nodes[31].sources = [["doc1"]]  # unhashable
    store.put_nodes(nodes)
    edges = [Edge(f"h{i}", "IsTypeOf" if i % 2 else "HasPart", f"h{(i * 7) % n}",
                  belief=[0.5, 1, -0.0][i % 3], props={"count": i} if i % 4 else {},
                  sources=[f"doc{i % 3}"], created_at=float(i), approvals=i % 2)
             for i in range(n)]
    edges[5].sources = ["doc1", 1.0]
    store.put_edges(edges)
    return store


@pytest.mark.parametrize("chunk", [1, 3, 1024])
def test_round_trip_is_exact_in_every_chunk_layout(tmp_path, monkeypatch, chunk):
    monkeypatch.setattr(snapshot, "CHUNK", chunk)
    store = varied_store()
    path = tmp_path / "graph.snapshot"
    store.save_snapshot(path, {"applied_order": 9, "doc_id": "d9"})
    loaded = MemoryStore()
    assert loaded.load_snapshot(path) == {"applied_order": 9, "doc_id": "d9"}
    assert exact(loaded) == exact(store)
    assert loaded.counts_by_type() == store.counts_by_type()
    # every record owns its lists and dicts: writing one changes no other
    a, b = loaded.nodes_by_handle["h4"], loaded.nodes_by_handle["h8"]
    assert a.sources == b.sources and a.sources is not b.sources
    a.sources.append("x")
    assert b.sources == ["doc0"]


def test_type_names_and_document_ids_come_back_as_str(tmp_path):
    """They are str in every record a KB document makes (JSON); one set from Python as a str
    subclass comes back equal, as a plain str (the price of writing each once)."""
    store = MemoryStore()
    store.put_nodes(Node(f"h{i}", "x", "Concept", sources=[f"doc{i % 3}"]) for i in range(20))
    store.nodes_by_handle["h13"].type = Tag("Concept")
    store.nodes_by_handle["h14"].sources = [Tag("doc2")]
    path = tmp_path / "graph.snapshot"
    store.save_snapshot(path, {"applied_order": 1})
    loaded = MemoryStore()
    loaded.load_snapshot(path)
    got = loaded.nodes_by_handle
    assert (got["h13"].type, type(got["h13"].type)) == ("Concept", str)
    assert (got["h14"].sources, type(got["h14"].sources[0])) == (["doc2"], str)
    store.nodes_by_handle["h13"].type, store.nodes_by_handle["h14"].sources = "Concept", ["doc2"]
    assert exact(loaded) == exact(store)  # all else as it was


def test_document_ids_are_written_once(tmp_path):
    store = MemoryStore()
    doc = "2a01d75808f5ff3d85a2e38b849ffa45"
    store.put_nodes(Node(f"n{i}", f"n{i}", sources=[doc]) for i in range(3000))
    store.put_edges(Edge(f"n{i}", "IsTypeOf", f"n{i + 1}", sources=[doc]) for i in range(2999))
    path = tmp_path / "graph.snapshot"
    store.save_snapshot(path, {"applied_order": 1})
    assert path.read_bytes().count(doc.encode()) == 2  # once in each record kind's table
    loaded = MemoryStore()
    loaded.load_snapshot(path)
    assert graph_signature(loaded) == graph_signature(store)
    ids = {id(n.sources[0]) for n in loaded.iter_nodes()}
    assert len(ids) == 1  # one string for the document, as in the built graph


def test_no_pickle_of_the_file_uses_the_memo(tmp_path):
    store = varied_store()
    path = tmp_path / "graph.snapshot"
    store.save_snapshot(path, {"applied_order": 3})
    data, ops, pickles = io.BytesIO(path.read_bytes()), set(), 0
    while data.tell() < len(data.getvalue()):
        ops |= {op.name for op, _, _ in pickletools.genops(data)}
        pickles += 1
    assert pickles > 2 and not ops & {"MEMOIZE", "PUT", "BINPUT", "LONG_BINPUT"}


def test_a_cyclic_value_is_pickled_with_the_memo(tmp_path):
    store = varied_store()
    cyclic: list = []
    cyclic.append(cyclic)
    store.nodes_by_handle["h2"].props["self"] = cyclic  # no feed makes one; a Python caller may
    path = tmp_path / "graph.snapshot"
    store.save_snapshot(path, {"applied_order": 1})
    loaded = MemoryStore()
    loaded.load_snapshot(path)
    got = loaded.nodes_by_handle["h2"].props["self"]
    assert got[0] is got and loaded.count_edges() == store.count_edges()


def _v2_file(store: MemoryStore, path) -> None:
    """A snapshot as version 2 wrote it: one pickle of every record's field tuple."""
    rows = {"version": 2, "meta": {"applied_order": 1}, "node_fields": NODE_FIELDS,
            "edge_fields": snapshot.EDGE_FIELDS,
            "nodes": [tuple(getattr(n, f) for f in NODE_FIELDS) for n in store.iter_nodes()],
            "edges": [tuple(getattr(e, f) for f in snapshot.EDGE_FIELDS)
                      for e in store.iter_edges()]}
    path.write_bytes(pickle.dumps(rows, protocol=pickle.HIGHEST_PROTOCOL))


def test_an_old_or_foreign_file_is_refused_and_the_graph_kept(tmp_path):
    store = varied_store()
    before = exact(store)
    old = tmp_path / "old.snapshot"
    _v2_file(MemoryStore(), old)
    with pytest.raises(ValueError, match=f"not this version's \\({SNAPSHOT_VERSION}\\)"):
        store.load_snapshot(old)
    foreign = tmp_path / "foreign.snapshot"
    foreign.write_bytes(b"garbage")
    with pytest.raises(ValueError, match="not a graph snapshot"):
        store.load_snapshot(foreign)
    assert exact(store) == before  # refused before anything was replaced


def test_a_file_cut_short_is_refused(tmp_path, monkeypatch):
    monkeypatch.setattr(snapshot, "CHUNK", 4)
    store = varied_store()
    path = tmp_path / "graph.snapshot"
    store.save_snapshot(path, {"applied_order": 1})
    data = path.read_bytes()
    for cut in (len(data) - 3, len(data) // 2):
        path.write_bytes(data[:cut])
        loaded = MemoryStore()
        with pytest.raises(ValueError, match="cut short"):
            loaded.load_snapshot(path)
        assert loaded.count_nodes() == 0  # nothing half loaded: the caller replays


def test_engine_replays_over_a_version_2_snapshot_then_writes_version_3(settings):
    eng = Engine(settings)
    submit_feeds(eng.kb, [chain_feed("alpha", i) for i in range(6)])
    eng.drain()
    live = graph_signature(eng.store)
    eng.close()
    _v2_file(eng.store, eng.snapshot_path)  # what the version before wrote

    again = Engine(settings)
    assert again.loaded["from"] == "replay" and again.loaded["replayed"] == 6
    assert graph_signature(again.store) == live
    again.save_snapshot()
    again.close()
    with open(again.snapshot_path, "rb") as f:
        assert pickle.load(f)["version"] == SNAPSHOT_VERSION
    warm = Engine(settings)
    assert warm.loaded["from"] == "snapshot" and graph_signature(warm.store) == live
    warm.close()


def adjacency_orders(store: MemoryStore) -> tuple[list, list]:
    """Both adjacencies at every level, in their dicts' order (what a matcher walks)."""
    def walk(adj):
        return [(a, [(b, list(keyed)) for b, keyed in nbrs.items()]) for a, nbrs in adj.items()]
    return walk(store.out_adjacency), walk(store.in_adjacency)


def churned_store(seed: int) -> MemoryStore:
    """A store after random puts, re-puts, edge and node deletions (self-loops among them),
    re-creations and refused batches: the orders a snapshot must give back."""
    import random

    rng = random.Random(seed)
    store = MemoryStore()
    handles = [f"h{i}" for i in range(12)]
    store.put_nodes([Node(h, h) for h in handles])
    types = ["IsTypeOf", "HasPart", "UsedFor"]
    for step in range(400):
        op = rng.random()
        live = list(store.nodes_by_handle)
        if op < 0.6 and len(live) > 1:
            batch = [Edge(rng.choice(live), rng.choice(types), rng.choice(live),
                          props={"step": step}) for _ in range(rng.randint(1, 4))]
            if rng.random() < 0.1:  # a bad end: the whole batch is taken back
                batch.insert(rng.randint(0, len(batch)), Edge(live[0], "HasPart", "nowhere"))
                with pytest.raises(KeyError):
                    store.put_edges(batch)
            else:
                store.put_edges(batch)
        elif op < 0.75:
            edges = list(store.iter_edges())
            if edges:
                store.delete_edges([rng.choice(edges).key for _ in range(rng.randint(1, 3))])
        elif op < 0.8 and live:
            store.delete_nodes([rng.choice(live)])
        else:
            store.put_nodes([Node(h, h) for h in rng.sample(handles, 3)])
    return store


@pytest.mark.parametrize("seed", range(6))
def test_both_adjacencies_come_back_in_their_order_after_deletions(tmp_path, monkeypatch,
                                                                     seed):
    """The edges are written pair by pair in the order the store made the pairs; a load
    that puts them back in that order must rebuild the out and the in adjacency in their
    order at every level, whatever deletions and refused batches reordered them."""
    monkeypatch.setattr(snapshot, "CHUNK", 5)
    # odd seeds compact the pair list as often as they may (the default waits for 1024)
    monkeypatch.setattr(MemoryStore, "_COMPACT_AT", 0 if seed % 2 else 1024)
    store = churned_store(seed)
    if seed % 2:
        assert 2 * store._dropped <= len(store._pairs)
    # the pair list holds each of the adjacencies' inner dicts once (the same objects), and
    # only empty dicts besides
    inner = sorted(id(keyed) for nbrs in store.out_adjacency.values() for keyed in nbrs.values())
    assert sorted(id(keyed) for keyed in store._pairs if keyed) == inner
    assert store.count_edges() > 10
    path = tmp_path / "graph.snapshot"
    store.save_snapshot(path, {"applied_order": 1})
    loaded = MemoryStore()
    loaded.load_snapshot(path)
    assert adjacency_orders(loaded) == adjacency_orders(store)
    assert exact(loaded) == exact(store)


@pytest.mark.parametrize("case", ["pair-split", "edge-twice", "end-missing"])
def test_a_file_whose_edges_break_the_pair_order_is_refused(tmp_path, case):
    """The load puts each pair's edges in at once; a file that splits a pair, writes an edge
    twice or names a node it does not hold is refused (ValueError, the store left empty),
    and the engine replays the KB instead."""
    nodes = {h: Node(h, h) for h in ("a", "b", "c")}
    ab1, ab2 = Edge("a", "IsTypeOf", "b"), Edge("a", "HasPart", "b")
    pairs = {"pair-split": [{"IsTypeOf": ab1}, {"HasPart": Edge("a", "HasPart", "c")},
                            {"HasPart": ab2}],
             "edge-twice": [{"IsTypeOf": ab1}, {"IsTypeOf": ab1}],
             "end-missing": [{"IsTypeOf": ab1}, {"HasPart": Edge("a", "HasPart", "z")}]}[case]
    path = tmp_path / "graph.snapshot"
    with open(path, "wb") as f:
        snapshot.write_snapshot(f, {"applied_order": 1}, nodes, pairs,
                                sum(len(p) for p in pairs))
    store = MemoryStore()
    store.put_nodes([Node("kept", "kept")])
    with pytest.raises(ValueError, match="replay instead"):
        store.load_snapshot(path)
    assert store.count_nodes() == 0 and store.count_edges() == 0
    # a well-formed file of the same records loads
    good = [{"IsTypeOf": ab1, "HasPart": ab2}]
    with open(path, "wb") as f:
        snapshot.write_snapshot(f, {"applied_order": 1}, nodes, good, 2)
    store.load_snapshot(path)
    assert [e.key for e in store.iter_edges()] == [ab1.key, ab2.key]
