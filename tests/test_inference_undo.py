"""Merges and undos as records, pinned field by field: what a merge leaves on the node it
keeps (props, media, provenance, feedback, times, belief, edges), what an undo document logs,
its errors, and ``force``. Fast, for the mutation run of engine/inference/."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from test_inference_fig63 import CUP, CUP_IMAGES, MUG, inference_ops, submit

from engine.inference import merge_nodes
from engine.memory import MemoryStore
from engine.model import Edge, Node
from engine.oplog import InferenceOp
from engine.runtime import Engine
from engine.settings import Settings


def test_a_merge_keeps_everything_on_the_node_it_keeps():
    store = MemoryStore()
    store.put_nodes([
        Node("mugs", "mugs", props={"colour": "red", "size": 1}, media=["m1", "m2"],
             sources=["d1", "d2"], created_at=5.0, approvals=1, disapprovals=2),
        Node("mug", "mug", props={"size": 2}, media=["m2", "m3"], sources=["d2", "d3"],
             created_at=3.0, approvals=4, disapprovals=1),
        Node("table", "table"), Node("human", "human"),
    ])
    store.put_edges([Edge("mugs", "IsOn", "table", sources=["d1"]),
                     Edge("human", "CanUse", "mugs", sources=["d1"])])
    seen = []
    merge_nodes(store, "mugs", "mug", at=9.0,
                belief=lambda item: seen.append(item.handle if isinstance(item, Node) else
                                                item.key) or 0.25)
    assert store.get_nodes(["mugs"]) == {}
    mug = store.get_nodes(["mug"])["mug"]
    assert mug.props == {"colour": "red", "size": 2}  # the kept node's value wins
    assert mug.media == ["m2", "m3", "m1"] and mug.sources == ["d2", "d3", "d1"]
    assert (mug.approvals, mug.disapprovals) == (5, 3)
    assert (mug.created_at, mug.updated_at, mug.belief) == (3.0, 9.0, 0.25)
    assert {e.key for e in store.iter_edges()} == {("mug", "IsOn", "table"),
                                                    ("human", "CanUse", "mug")}
    assert "mug" in seen


@pytest.fixture
def fig63(tmp_path: Path) -> Iterator[tuple[Engine, InferenceOp, InferenceOp, str]]:
    eng = Engine(Settings(data_dir=tmp_path / "data", starter_knowledge="none"))
    submit(eng, CUP, 1.0)
    submit(eng, CUP_IMAGES, 2.0)
    b = submit(eng, MUG, 3.0)
    split, merge = inference_ops(eng, b)
    yield eng, split, merge, b
    eng.close()


def undo(eng: Engine, body: dict) -> tuple[str, str | None, list]:
    doc = eng.kb.submit("undo", {"user": "t", "nonce": str(time.time_ns()), **body},
                        source="admin").id
    eng.drain()
    got = eng.kb.get(doc)
    return got.status, got.reason, [op for _, _, ops in eng.kb.ops(doc) for op in ops]


def test_the_merge_record_and_the_kept_node(fig63):
    eng, split, merge, b = fig63
    assert merge.info["reason"] and merge.info["src"] == split.info["part"] == "cup.concept"
    assert eng.store.get_nodes(["mug"])["mug"].updated_at == 3.0  # the merging feed's time


def test_undo_documents_log_what_they_undid(fig63):
    eng, split, merge, _ = fig63
    assert undo(eng, {"op": merge.id}) == ("applied", None, [InferenceOp("undo", {
        "op": merge.id, "kind": "merge", "src": "cup.concept", "into": "mug"})])
    assert undo(eng, {"op": split.id}) == ("applied", None, [InferenceOp("undo", {
        "op": split.id, "kind": "split", "node": "cup", "part": "cup.concept"})])


def test_undo_errors_and_force(fig63):
    eng, split, merge, _ = fig63
    assert undo(eng, {"op": 7})[:2] == (
        "rejected", "undo: 'op' must be an operation id (robobrain explain HANDLE shows them)")
    assert undo(eng, {"op": split.id})[1] == (
        f"undo {split.id}: the nodes and edges this operation touched have changed since; "
        "undo the later operations on them first (robobrain explain HANDLE lists them)")
    doc = eng.kb.submit("feed", {"source": "x", "nodes": [{"handle": "x"}]}, source="x").id
    eng.kb.mark_applied(doc, [InferenceOp("undo", {"id": "op-u1", "op": merge.id,
                                                   "kind": "merge"})])
    assert undo(eng, {"op": "op-u1"})[:2] == (
        "rejected", "undo: 'undo' operations cannot be undone (only ('merge', 'split'))")
    status, _, [op] = undo(eng, {"op": split.id, "force": True})  # before its merge: forced
    assert status == "applied" and op.info["kind"] == "split"


def test_a_merge_accumulates_evidence_on_an_edge_both_nodes_had():
    store = MemoryStore()
    store.put_nodes([Node("mugs", "mugs"), Node("mug", "mug"), Node("table", "table")])
    store.put_edges([
        Edge("mugs", "IsOn", "table", props={"a": 1, "b": 1}, sources=["d1"], approvals=2,
             disapprovals=1, created_at=2.0),
        Edge("mug", "IsOn", "table", props={"b": 2}, sources=["d2"], approvals=1,
             disapprovals=3, created_at=4.0),
        Edge("mugs", "SimilarTo", "mug", sources=["d1"]),  # would become a self-loop: dropped
        Edge("table", "SimilarTo", "table", sources=["d3"]),  # a self-loop of another node
    ])
    merge_nodes(store, "mugs", "mug", at=7.0, belief=lambda item: 0.5)
    [edge] = store.get_edges([("mug", "IsOn", "table")]).values()
    assert edge.props == {"a": 1, "b": 2} and edge.sources == ["d2", "d1"]
    assert (edge.approvals, edge.disapprovals) == (3, 4)
    assert (edge.created_at, edge.updated_at, edge.belief) == (2.0, 7.0, 0.5)
    assert {e.key for e in store.iter_edges()} == {("mug", "IsOn", "table"),
                                                    ("table", "SimilarTo", "table")}
