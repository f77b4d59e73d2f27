"""Feedback and graph edits as the builder applies them (engine/feedback.py), field by field:
counts, belief, times, the operations logged, what a delete removes, and the reasons for each
refusal. Fast and in process: the mutation run of engine/feedback.py relies on it."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from engine.builder import GraphBuilder
from engine.kb import KB
from engine.memory import MemoryStore
from engine.oplog import EdgeOp, FeedbackOp, NodeOp
from ingest.documents import document_validators

T0, T1 = 100.0, 200.0
KEY = ("egg", "HasAttribute", "fragile")
SEED = {"source": "alpha", "nodes": [{"handle": "egg"}, {"handle": "fragile"},
                                     {"handle": "hen"}],
        "edges": [{"src": "egg", "type": "HasAttribute", "dst": "fragile"},
                  {"src": "hen", "type": "HasPart", "dst": "egg"}]}


@pytest.fixture
def kb(tmp_path: Path) -> Iterator[KB]:
    k = KB(tmp_path / "kb.sqlite")
    yield k
    k.close()


@pytest.fixture
def builder(kb: KB) -> GraphBuilder:
    b = GraphBuilder(kb, MemoryStore(), validators=document_validators())
    kb.submit("feed", SEED, source="alpha", received_at=T0)
    assert b.run().applied == 1
    return b


def apply(builder: GraphBuilder, kind: str, body: dict[str, Any]) -> tuple[str, Any]:
    """Submit, run; (doc id, the document as stored after the run)."""
    doc_id = builder.kb.submit(kind, {"user": "ann", "nonce": str(T1), **body},
                               source="user:ann", received_at=T1).id
    builder.run()
    return doc_id, builder.kb.get(doc_id)


def ops_of(kb: KB, doc_id: str) -> list[Any]:
    return [op for _, _, ops in kb.ops(doc_id=doc_id) for op in ops]


# -- feedback --------------------------------------------------------------------------------
def test_feedback_on_a_node(kb, builder):
    doc_id, doc = apply(builder, "feedback", {"target": {"handle": "egg"},
                                              "verdict": "disapprove"})
    egg = builder.store.get_nodes(["egg"])["egg"]
    assert (egg.approvals, egg.disapprovals) == (0, 1)
    assert egg.belief == pytest.approx(0.4, abs=1e-12)  # (0.6 x 2) / 3
    assert (egg.created_at, egg.updated_at) == (T0, T1)
    assert ops_of(kb, doc_id) == [FeedbackOp("disapprove", handle="egg")]
    assert doc.status == "applied"


def test_feedback_on_an_edge(kb, builder):
    target = dict(zip(("src", "type", "dst"), KEY, strict=True))
    doc_id, _ = apply(builder, "feedback", {"target": target, "verdict": "success"})
    edge = builder.store.get_edges([KEY])[KEY]
    assert (edge.approvals, edge.disapprovals) == (1, 0)
    assert edge.belief == pytest.approx(0.733333333333, abs=1e-12)  # (1.2 + 1) / 3
    assert (edge.created_at, edge.updated_at) == (T0, T1)
    assert ops_of(kb, doc_id) == [FeedbackOp("success", edge=KEY)]
    assert builder.store.get_nodes(["egg"])["egg"].approvals == 0  # the edge's, not its end's


def test_feedback_on_what_does_not_exist(builder):
    _, doc = apply(builder, "feedback", {"target": {"handle": "ghost"}, "verdict": "approve"})
    assert doc.reason == "feedback on node 'ghost', which does not exist"
    _, doc = apply(builder, "feedback", {"target": {"src": "egg", "type": "CanUse",
                                                    "dst": "hen"}, "verdict": "failure"})
    assert doc.reason == "feedback on edge ('egg', 'CanUse', 'hen'), which does not exist"


# -- edits -----------------------------------------------------------------------------------
def test_add_node_is_asserted_by_the_editing_user(kb, builder):
    doc_id, _ = apply(builder, "edit", {"op": "add_node", "node": {"handle": "nest",
                                                                   "type": "Object"}})
    nest = builder.store.get_nodes(["nest"])["nest"]
    assert (nest.type, nest.sources, nest.created_at) == ("Object", [doc_id], T1)
    assert ops_of(kb, doc_id) == [NodeOp("+n", "nest")]


def test_add_edge_between_existing_nodes(kb, builder):
    doc_id, _ = apply(builder, "edit", {"op": "add_edge", "edge": {
        "src": "hen", "type": "CanUse", "dst": "egg", "props": {"why": "food"}}})
    key = ("hen", "CanUse", "egg")
    edge = builder.store.get_edges([key])[key]
    assert (edge.props, edge.sources, edge.created_at) == ({"why": "food"}, [doc_id], T1)
    assert ops_of(kb, doc_id)[-1] == EdgeOp("+e", *key)
    loop_id, _ = apply(builder, "edit", {"op": "add_edge", "edge": {
        "src": "egg", "type": "SimilarTo", "dst": "egg"}})  # both ends one node
    assert ("egg", "SimilarTo", "egg") in builder.store.get_edges([("egg", "SimilarTo", "egg")])
    assert builder.store.get_edges([("egg", "SimilarTo", "egg")])[
        ("egg", "SimilarTo", "egg")].props == {}
    assert EdgeOp("+e", "egg", "SimilarTo", "egg") in ops_of(kb, loop_id)


def test_add_edge_that_exists_adds_the_user_as_a_source(kb, builder):
    doc_id, _ = apply(builder, "edit", {"op": "add_edge", "edge": dict(zip(
        ("src", "type", "dst"), KEY, strict=True))})
    edge = builder.store.get_edges([KEY])[KEY]
    assert len(edge.sources) == 2 and edge.sources[-1] == doc_id
    assert edge.belief == pytest.approx(0.84, abs=1e-12) and edge.updated_at == T1
    assert EdgeOp("~e", *KEY) in ops_of(kb, doc_id)


def test_add_edge_to_a_missing_node(builder):
    _, doc = apply(builder, "edit", {"op": "add_edge", "edge": {"src": "egg", "type": "CanUse",
                                                                "dst": "ghost"}})
    assert doc.reason == "add_edge: node 'ghost' does not exist; add it first"
    assert builder.store.count_edges() == 2


def test_delete_node_removes_its_edges_both_ways(kb, builder):
    doc_id, _ = apply(builder, "edit", {"op": "delete_node", "node": {"handle": "egg"}})
    assert not builder.store.get_nodes(["egg"]) and builder.store.count_edges() == 0
    ops = ops_of(kb, doc_id)
    assert ops[-1] == NodeOp("-n", "egg")
    assert sorted(ops[:-1], key=str) == sorted([EdgeOp("-e", *KEY),
                                                EdgeOp("-e", "hen", "HasPart", "egg")], key=str)
    assert set(builder.store.get_nodes(["hen", "fragile"])) == {"hen", "fragile"}


def test_delete_edge_removes_that_edge_only(kb, builder):
    doc_id, _ = apply(builder, "edit", {"op": "delete_edge", "edge": dict(zip(
        ("src", "type", "dst"), KEY, strict=True))})
    assert not builder.store.get_edges([KEY]) and builder.store.count_edges() == 1
    assert ops_of(kb, doc_id) == [EdgeOp("-e", *KEY)]
    assert builder.store.count_nodes() == 3


def test_deleting_what_does_not_exist(builder):
    _, doc = apply(builder, "edit", {"op": "delete_node", "node": {"handle": "ghost"}})
    assert doc.reason == "delete_node: node 'ghost' does not exist"
    _, doc = apply(builder, "edit", {"op": "delete_edge", "edge": {"src": "egg",
                                                                   "type": "CanUse",
                                                                   "dst": "hen"}})
    assert doc.reason == "delete_edge: edge ('egg', 'CanUse', 'hen') does not exist"
    assert builder.store.count_edges() == 2


def test_handlers_refuse_what_the_schema_would(kb):
    """Without validators (a bare builder), the handlers still name a bad verdict or op."""
    bare = GraphBuilder(kb, MemoryStore())
    kb.submit("feed", SEED, source="alpha", received_at=T0)
    bare.run()
    verdict = kb.submit("feedback", {"target": {"handle": "egg"}, "verdict": "meh"},
                        source="u").id
    op = kb.submit("edit", {"op": "frob", "node": {"handle": "egg"}}, source="u").id
    bare.run()
    assert kb.get(verdict).reason == "unknown verdict 'meh'"
    assert kb.get(op).reason == "unknown edit op 'frob'"
