"""The search index on its own: ranking, and following the builder's operations (including
the inference layer's merge / split / undo records)."""

from __future__ import annotations

from api.search import SearchIndex, normalize
from engine.memory import MemoryStore
from engine.model import Node
from engine.oplog import InferenceOp, NodeOp


def store_with(*pairs: tuple[str, str]) -> MemoryStore:
    store = MemoryStore()
    store.put_nodes(Node(handle=h, name=n) for h, n in pairs)
    return store


def test_normalize() -> None:
    assert normalize("  Sweet_Tea  ") == "sweet tea"
    assert normalize("mug.n.04") == "mug.n.04"


def test_ranking_exact_prefix_fuzzy() -> None:
    store = store_with(("mug.n.04", "mug"), ("mugger", "mugger"), ("muffin", "muffin"),
                       ("smug", "smug"))
    index = SearchIndex()
    index.rebuild(store)
    hits = index.search(store, "mug")
    assert [h.handle for h in hits[:2]] == ["mug.n.04", "mugger"]
    assert [h.match for h in hits[:2]] == ["exact", "prefix"]
    assert index.search(store, "mgu")[0].handle == "mug.n.04"  # a typo
    assert index.search(store, "mug", fuzzy=False, limit=1)[0].handle == "mug.n.04"
    assert index.search(store, "") == []


def test_follows_core_and_inference_operations() -> None:
    store = store_with(("plant.n.01", "plant"), ("plant.n.02", "plant"))
    index = SearchIndex()
    index.rebuild(store)
    follow = index.apply_ops_for(store)
    store.put_nodes([Node(handle="fern", name="fern")])
    follow([NodeOp("+n", "fern")])
    assert index.search(store, "fern")[0].handle == "fern"
    # a merge: plant.n.02 folded into plant.n.01
    record = {"id": "m1", "src": "plant.n.02", "into": "plant.n.01",
              "before": {"nodes": [["plant.n.02", {}], ["plant.n.01", {}]], "edges": []}}
    store.delete_nodes(["plant.n.02"])
    follow([InferenceOp("merge", record)])
    assert [h.handle for h in index.search(store, "plant", fuzzy=False)] == ["plant.n.01"]
    # an undo brings it back
    store.put_nodes([Node(handle="plant.n.02", name="plant")])
    follow([InferenceOp("undo", {"op": "m1", "kind": "merge", "src": "plant.n.02",
                                 "into": "plant.n.01"})])
    assert len(index.search(store, "plant", fuzzy=False)) == 2
    # a rename (~n) re-keys the node; a delete drops it
    store.put_nodes([Node(handle="fern", name="bracken")])
    follow([NodeOp("~n", "fern")])
    assert index.search(store, "bracken")[0].handle == "fern"
    store.delete_nodes(["fern"])
    follow([NodeOp("-n", "fern")])
    assert index.search(store, "bracken", fuzzy=False) == []
    assert len(index) == 2
