"""Every kind of KB document is validated at the graph builder, not only where the API
received it: a bad document submitted straight to the KB (``KB.submit``) is rejected with the
field and the problem, the graph is unchanged, and the builder goes on with the next one."""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from api.runtime import open_engine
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
    eng = open_engine(Settings(data_dir=tmp_path / "data", starter_knowledge="none"))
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


def test_a_forged_parser_mark_does_not_skip_the_schema(engine):
    """``meta.validated`` is a label anyone can copy; only the KB's seal (an HMAC of exactly
    this kind and body, keyed by a secret the KB holds) lets a feed skip the schema."""
    bad = {"source": "alpha", "nodes": [{"handle": "egg", "colour": 1}]}
    reason = rejected(engine, "feed", bad, meta={"validated": VALIDATED})
    assert "nodes.0.colour: unknown field" in reason
    [sub] = submit_feeds(engine.kb, [{"source": "alpha", "nodes": [{"handle": "cup"}]}])
    engine.drain()
    genuine = engine.kb.get(sub.id).meta  # a real seal, copied onto another body
    assert engine.kb.sealed(engine.kb.get(sub.id)) and genuine["validated"] == VALIDATED
    assert "nodes.0.colour: unknown field" in rejected(engine, "feed", bad, meta=genuine)
    unnormal = {"source": "alpha", "nodes": [{"name": "Coffee  Mug"}]}
    assert "normalizes to 'Coffee Mug'" in rejected(engine, "feed", unnormal, meta=genuine)


def test_sealed_feeds_skip_the_schema_and_unsealed_ones_do_not(tmp_path):
    """Why the seal: the parser validated exactly this body (WordNet's 357k node specs would
    cost the builder several times its own time to validate again)."""
    kb = KB(tmp_path / "kb.sqlite")
    seen: list[str] = []
    builder = GraphBuilder(kb, MemoryStore(), validators={"feed": lambda d: seen.append(d.id)})
    [sealed] = submit_feeds(kb, [GOOD_FEED])
    plain = kb.submit("feed", {**GOOD_FEED, "source": "beta"}, source="beta",
                      meta=kb.get(sealed.id).meta)
    assert builder.run().applied == 2 and seen == [plain.id]
    kb.close()


LAYERS_ABOVE = {  # DESIGN.md section 2: imports point downward only
    "engine": {"rql", "ingest", "api", "learners", "planners"},
    "rql": {"ingest", "api", "learners", "planners"},
    "ingest": {"api", "learners", "planners"},
}


@pytest.mark.parametrize("layer", sorted(LAYERS_ABOVE))
def test_no_layer_imports_a_layer_above_it(layer: str):
    """DESIGN.md's layers: ``engine`` imports no other package (the schema checks and the
    golden-query runner reach it from ``api.runtime.open_engine``), ``rql`` only ``engine``,
    ``ingest`` neither the API nor the learners (they publish through ``ingest.publish``)."""
    above = LAYERS_ABOVE[layer]
    found = []
    for path in sorted((Path(__file__).parent.parent / layer).rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module or ""] if isinstance(node, ast.ImportFrom) and not node.level
                     else [])
            found += [f"{path.name}: {n}" for n in names if n.split(".")[0] in above]
    assert found == []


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


def test_the_engine_wires_every_schema(engine, tmp_path):
    assert set(document_validators()) == {"feed", "feedback", "edit", "label"}
    assert engine.builder.validators.keys() == document_validators().keys()
    bare = Engine(Settings(data_dir=tmp_path / "bare", starter_knowledge="none"))
    try:  # the engine alone knows no schema: the entry points' open_engine gives them
        assert bare.builder.validators == {}
    finally:
        bare.close()


def reason_has(reason: str, *parts: str) -> bool:
    return all(p in reason for p in parts)

