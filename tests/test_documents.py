"""Every kind of KB document is validated at the graph builder, not only where the API
received it: a bad document submitted straight to the KB (``KB.submit``) is rejected with the
field and the problem, the graph is unchanged, and the builder goes on with the next one."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from engine.builder import GraphBuilder
from engine.kb import KB
from engine.memory import MemoryStore
from engine.runtime import Engine
from engine.settings import Settings
from engine.store import graph_signature
from ingest.documents import document_validators
from ingest.parser import VALIDATED, submit_feeds

GOOD_FEED = {"source": "alpha", "nodes": [{"handle": "egg"}, {"handle": "fragile"}],
             "edges": [{"src": "egg", "type": "HasAttribute", "dst": "fragile"}]}
EDGE = {"src": "egg", "type": "HasAttribute", "dst": "fragile"}


@pytest.fixture
def engine(tmp_path: Path) -> Iterator[Engine]:
    eng = Engine(Settings(data_dir=tmp_path / "data", starter_knowledge="none"))
    submit_feeds(eng.kb, [GOOD_FEED])
    eng.drain()
    yield eng
    eng.close()


def rejected(engine: Engine, kind: str, body: Any, *, meta: dict[str, Any] | None = None
             ) -> str:
    """Submit straight to the KB, apply; assert rejected, graph and ops log unchanged, and a
    good document queued behind it still applied. Returns the reason."""
    before = graph_signature(engine.store)
    ops_before = list(engine.kb.ops())
    doc_id = engine.kb.submit(kind, body, source="script", meta=meta).id
    n = len(ops_before)  # a distinct follow-up document each time
    after_id = engine.kb.submit("feed", {"source": "beta", "nodes": [{"handle": f"spoon{n}"}]},
                                source="beta").id
    engine.drain()
    doc = engine.kb.get(doc_id)
    assert doc is not None and doc.status == "rejected", doc
    assert list(engine.kb.ops(doc_id=doc_id)) == []
    assert engine.kb.get(after_id).status == "applied"  # the builder did not stop
    assert engine.store.get_nodes([f"spoon{n}"])
    engine.store.delete_nodes([f"spoon{n}"])
    assert graph_signature(engine.store) == before
    assert [row for row in engine.kb.ops() if row[1] != after_id] == ops_before
    assert doc.reason
    return doc.reason


# -- feed ------------------------------------------------------------------------------------
def test_feed_with_an_unknown_edge_type(engine):
    bad = {**GOOD_FEED, "edges": [{**EDGE, "type": "NoSuchType"}]}
    reason = rejected(engine, "feed", bad)
    assert "edges.0.type" in reason and "unknown edge type 'NoSuchType'" in reason


def test_feed_stamped_by_the_parser_still_meets_the_edge_type_registry(engine):
    bad = {**GOOD_FEED, "edges": [{**EDGE, "type": "NoSuchType"}]}
    reason = rejected(engine, "feed", bad, meta={"validated": VALIDATED})
    assert "unknown edge type 'NoSuchType'" in reason


def test_feed_with_a_dangling_reference(engine):
    bad = {**GOOD_FEED, "edges": [{**EDGE, "dst": "nowhere"}]}
    reason = rejected(engine, "feed", bad)
    assert "edges.0.dst" in reason and "dangling node reference 'nowhere'" in reason


def test_feed_with_an_unknown_field_or_a_bad_node_type(engine):
    reason = rejected(engine, "feed", {**GOOD_FEED, "nodes": [{"handle": "egg", "colour": 1},
                                                              {"handle": "fragile"}]})
    assert "nodes.0.colour: unknown field" in reason
    reason = rejected(engine, "feed", {**GOOD_FEED, "nodes": [{"handle": "egg"},
                                                              {"handle": "fragile"}],
                                       "source": "  "})
    assert "source: source is empty" in reason


def test_feed_that_is_not_normalized(engine):
    """The builder applies the body as stored: it must be what the parser would store."""
    reason = rejected(engine, "feed", {"source": "alpha", "nodes": [{"handle": "egg"},
                                                                    {"name": "Coffee  Mug"}]})
    assert "nodes.1.name: stored as 'Coffee  Mug', which the schema normalizes to " \
        "'Coffee Mug'" in reason
    assert "source: stored as ' alpha'" in rejected(
        engine, "feed", {"source": " alpha", "nodes": [{"handle": "egg"}]})
    assert "node.handle: stored as 'Mug '" in rejected(
        engine, "edit", {"op": "add_node", "node": {"handle": "Mug "}})


def test_feed_without_nodes_or_not_an_object(engine):
    assert "nodes: wrong type" in rejected(engine, "feed", {"source": "x", "nodes": "egg"})
    assert "at least one node" in rejected(engine, "feed", {"source": "x", "nodes": []})
    assert "must be a JSON object" in rejected(engine, "feed", ["not", "a", "feed"])


def test_a_valid_feed_straight_to_the_kb_is_applied(engine):
    doc_id = engine.kb.submit("feed", {"source": "gamma", "nodes": [{"handle": "cup"}]},
                              source="gamma").id
    engine.drain()
    assert engine.kb.get(doc_id).status == "applied"
    assert "cup" in engine.store.get_nodes(["cup"])


# -- feedback ----------------------------------------------------------------------------------
def test_feedback_with_an_unknown_verdict(engine):
    reason = rejected(engine, "feedback", {"target": {"handle": "egg"}, "verdict": "meh"})
    assert reason.startswith("invalid feedback document: verdict:")


def test_feedback_on_an_edge_of_an_unknown_type(engine):
    target = {**EDGE, "type": "NoSuchType"}
    reason = rejected(engine, "feedback", {"target": target, "verdict": "approve"})
    assert "target.EdgeTarget.type: unknown edge type 'NoSuchType'" in reason


def test_feedback_without_a_target_or_with_an_extra_field(engine):
    assert "target: missing field" in rejected(engine, "feedback", {"verdict": "approve"})
    reason = rejected(engine, "feedback", {"target": {"handle": "egg"}, "verdict": "approve",
                                           "weight": 10})
    assert "weight: unknown field" in reason


# -- edit --------------------------------------------------------------------------------------
def test_edit_adding_an_edge_of_an_unknown_type(engine):
    reason = rejected(engine, "edit", {"op": "add_edge", "edge": {**EDGE, "type": "NoSuchType"}})
    assert "edge.type: unknown edge type 'NoSuchType'" in reason


def test_edit_without_its_operand_or_with_an_unknown_op(engine):
    assert "op 'add_node' needs 'node'" in rejected(engine, "edit", {"op": "add_node"})
    assert "delete_node needs node.handle" in rejected(
        engine, "edit", {"op": "delete_node", "node": {"name": "egg"}})
    assert reason_has(rejected(engine, "edit", {"op": "rename", "node": {"handle": "egg"}}),
                      "op:", "add_node")


def test_edit_node_with_an_unknown_field(engine):
    reason = rejected(engine, "edit", {"op": "add_node", "node": {"handle": "q", "bogus": 1}})
    assert "node.bogus: unknown field" in reason


# -- trust, undo, edge_type (their handlers are their validators) -------------------------------
def test_trust_out_of_range_or_without_a_source(engine):
    assert "[0, 1]" in rejected(engine, "trust", {"source": "alpha", "trust": 1.5})
    assert "'source' must be a non-empty string" in rejected(engine, "trust", {"trust": 0.5})
    assert "[0, 1]" in rejected(engine, "trust", {"source": "alpha", "trust": "high"})
    assert "alpha" not in engine.kb.trust()


def test_undo_of_nothing(engine):
    assert "'op' must be an operation id" in rejected(engine, "undo", {"op": 7})
    assert "no operation with id 'op-nope'" in rejected(engine, "undo", {"op": "op-nope"})


def test_edge_type_registration_that_is_not_valid(engine):
    reason = rejected(engine, "edge_type", {"name": "has weights", "description": "x"})
    assert reason.startswith("edge_type:") and "has weights" in reason
    assert "needs a description" in rejected(engine, "edge_type", {"name": "HasWeights"})
    assert "built in" in rejected(engine, "edge_type", {"name": "CanUse", "description": "d"})


def test_a_document_of_an_unknown_kind(engine):
    assert "no handler for documents of kind 'gossip'" in rejected(engine, "gossip", {"x": 1})


# -- the builder's own contract ----------------------------------------------------------------
def test_validators_run_for_queued_documents_only(tmp_path):
    """A replay (start-up, rebuild) re-applies documents that passed when first applied."""
    kb = KB(tmp_path / "kb.sqlite")
    seen: list[str] = []
    builder = GraphBuilder(kb, MemoryStore(), validators={"feed": lambda d: seen.append(d.id)})
    doc_id = kb.submit("feed", GOOD_FEED, source="alpha").id
    assert builder.run().applied == 1 and seen == [doc_id]
    builder.replay(kb.applied(0))
    assert seen == [doc_id]
    kb.close()


def test_the_engine_wires_every_schema(engine):
    assert set(document_validators()) == {"feed", "feedback", "edit"}
    assert engine.builder.validators.keys() == document_validators().keys()


def reason_has(reason: str, *parts: str) -> bool:
    return all(p in reason for p in parts)

