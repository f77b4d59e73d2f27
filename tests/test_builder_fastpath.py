"""The embedded write path's fast paths (bench/ingest_wordnet.py): each one gives what the
per-record path gives. The snapshot pickled without a memo, the bulk validation of feeds at
submission, the bulk union of exact feeds at the builder."""

from __future__ import annotations

import pickletools

from engine.memory import MemoryStore
from engine.model import Edge, Node
from engine.store import graph_signature


def _small_store() -> MemoryStore:
    store = MemoryStore()
    store.put_nodes([Node("a", "a", props={"gloss": "x", "lemmas": ["a", "A"]}, sources=["d1"]),
                     Node("b", "b", sources=["d1", "d2"], belief=0.7)])
    store.put_edges([Edge("a", "IsTypeOf", "b", 0.6, {"lemmas": [["a", "b"]]}, ["d1"])])
    return store


def test_snapshot_is_written_without_the_memo_and_loads_the_same_graph(tmp_path):
    store = _small_store()
    path = tmp_path / "graph.snapshot"
    store.save_snapshot(path, {"applied_order": 3})
    ops = {op.name for op, _, _ in pickletools.genops(path.read_bytes())}
    assert not ops & {"MEMOIZE", "PUT", "BINPUT", "LONG_BINPUT"}  # no memo table entries
    loaded = MemoryStore()
    assert loaded.load_snapshot(path) == {"applied_order": 3}
    assert graph_signature(loaded) == graph_signature(store)


def test_snapshot_of_a_cyclic_value_falls_back_to_the_memo(tmp_path):
    store = _small_store()
    cyclic: list = []
    cyclic.append(cyclic)
    store.nodes_by_handle["a"].props["self"] = cyclic  # no feed makes one; a Python caller may
    path = tmp_path / "graph.snapshot"
    store.save_snapshot(path, {"applied_order": 1})
    loaded = MemoryStore()
    loaded.load_snapshot(path)
    got = loaded.nodes_by_handle["a"].props["self"]
    assert got[0] is got and loaded.count_edges() == 1
