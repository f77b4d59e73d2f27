"""The graph builder (eq. 6.1) and the KB as single source of truth: idempotence, evidence,
the operations log, rejection, snapshot / replay durability and rebuild."""

from __future__ import annotations

import pytest
from fixtures_core import chain_feed

from engine.oplog import EdgeOp, NodeOp
from engine.runtime import Engine
from engine.store import graph_signature
from ingest.errors import FeedError
from ingest.parser import submit_feeds


def test_union_of_feeds_accumulates_evidence(engine):
    a, b = chain_feed("alpha", 0), chain_feed("beta", 1)  # share c1 -> c2
    submit_feeds(engine.kb, [a, b])
    report = engine.drain()
    assert (report.applied, report.rejected) == (2, 0)
    store = engine.store
    assert store.count_nodes() == 4 and store.count_edges() == 3
    shared = store.get_edges([("c1", "IsTypeOf", "c2")])[("c1", "IsTypeOf", "c2")]
    only_a = store.get_edges([("c0", "IsTypeOf", "c1")])[("c0", "IsTypeOf", "c1")]
    assert len(shared.sources) == 2 and len(only_a.sources) == 1
    assert shared.belief > only_a.belief  # agreement of independent sources raises belief


def test_applying_a_feed_twice_changes_nothing(engine):
    submit_feeds(engine.kb, [chain_feed("alpha", 0)])
    engine.drain()
    before = graph_signature(engine.store)
    doc = engine.kb.list_documents()[0]
    assert engine.builder.apply(doc) == []  # no operation: nothing to change
    assert graph_signature(engine.store) == before


def test_ops_log_records_every_operation(engine):
    [sub] = submit_feeds(engine.kb, [chain_feed("alpha", 0)])
    engine.drain()
    [(_, doc_id, ops)] = list(engine.kb.ops())
    assert doc_id == sub.id
    assert set(ops) == {
        NodeOp("+n", "c0"), NodeOp("+n", "c1"), NodeOp("+n", "c2"),
        EdgeOp("+e", "c0", "IsTypeOf", "c1"), EdgeOp("+e", "c1", "IsTypeOf", "c2")}
    submit_feeds(engine.kb, [chain_feed("beta", 1)])
    engine.drain()
    _, _, ops = list(engine.kb.ops())[-1]
    assert EdgeOp("~e", "c1", "IsTypeOf", "c2") in ops and NodeOp("+n", "c3") in ops


def test_builder_rejection_is_recorded_and_changes_nothing(engine):
    bad = chain_feed("alpha", 0)
    bad["nodes"][0]["type"] = "not camel case"
    with pytest.raises(FeedError, match="CamelCase"):  # refused at submission
        submit_feeds(engine.kb, [bad])
    sub = engine.kb.submit("feed", bad, source="alpha")  # a path that skips the parser
    report = engine.drain()
    assert report.rejected == 1
    doc = engine.kb.get(sub.id)
    assert doc.status == "rejected" and "CamelCase" in doc.reason
    assert engine.store.count_nodes() == 0 and engine.kb.queue_length() == 0


def test_name_only_specs_resolve_to_the_same_node(engine):
    feed = {"source": "s", "nodes": [{"name": "Coffee mug"}, {"name": "cup"}],
            "edges": [{"src": "coffee_mug", "type": "IsTypeOf", "dst": "cup"}]}
    again = {"source": "t", "nodes": [{"name": "coffee  MUG"}, {"handle": "table"}],
             "edges": [{"src": "coffee_mug", "type": "HasLocation", "dst": "table"}]}
    submit_feeds(engine.kb, [feed, again])
    engine.drain()
    nodes = {n.handle for n in engine.store.iter_nodes()}
    assert nodes == {"coffee_mug", "cup", "table"}
    assert len(engine.store.get_nodes(["coffee_mug"])["coffee_mug"].sources) == 2


def test_feedback_and_edits_move_the_graph(engine):
    submit_feeds(engine.kb, [chain_feed("alpha", 0)])
    engine.drain()
    key = ("c0", "IsTypeOf", "c1")
    before = engine.store.get_edges([key])[key].belief
    target = {"src": key[0], "type": key[1], "dst": key[2]}
    engine.kb.submit("feedback", {"target": target, "verdict": "approve", "nonce": "1"},
                     source="user:ann")
    engine.drain()
    up = engine.store.get_edges([key])[key].belief
    engine.kb.submit("feedback", {"target": target, "verdict": "failure", "nonce": "2"},
                     source="robot:pr2")
    engine.kb.submit("feedback", {"target": target, "verdict": "disapprove", "nonce": "3"},
                     source="user:bob")
    engine.drain()
    down = engine.store.get_edges([key])[key].belief
    assert up > before > down
    engine.kb.submit("edit", {"op": "delete_edge", "edge": target}, source="user:ann")
    engine.kb.submit("edit", {"op": "add_edge", "edge": {"src": "c2", "type": "CanUse",
                                                          "dst": "c0"}}, source="user:ann")
    engine.drain()
    keys = {e.key for e in engine.store.iter_edges()}
    assert key not in keys and ("c2", "CanUse", "c0") in keys


def test_rebuild_equals_live_graph(engine, legacy_example):
    from ingest.parser import parse_object

    submit_feeds(engine.kb, [chain_feed("alpha", i) for i in range(0, 30, 2)])
    submit_feeds(engine.kb, [parse_object(legacy_example)])
    engine.drain()
    engine.kb.submit("feedback", {"target": {"handle": "c4"}, "verdict": "approve"},
                     source="user:ann")
    engine.kb.submit("edit", {"op": "delete_node", "node": {"handle": "c6"}}, source="user:ann")
    engine.drain()
    live = graph_signature(engine.store)
    live_ops = [ops for _, _, ops in engine.kb.ops()]
    engine.rebuild()
    assert graph_signature(engine.store) == live
    assert [ops for _, _, ops in engine.kb.ops()] == live_ops


def test_start_from_snapshot_and_from_replay(settings):
    eng = Engine(settings)
    submit_feeds(eng.kb, [chain_feed("alpha", i) for i in range(10)])
    eng.drain()  # writes a snapshot when the queue is empty
    submit_feeds(eng.kb, [chain_feed("beta", 100)])
    eng.builder.run()  # applied, but no new snapshot
    live = graph_signature(eng.store)
    eng.close()

    warm = Engine(settings)
    assert warm.loaded["from"] == "snapshot" and warm.loaded["replayed"] == 1
    assert graph_signature(warm.store) == live
    warm.close()

    warm.snapshot_path.unlink()
    cold = Engine(settings)
    assert cold.loaded["from"] == "replay" and cold.loaded["replayed"] == 11
    assert graph_signature(cold.store) == live
    cold.close()


def test_corrupt_snapshot_falls_back_to_replay(settings):
    eng = Engine(settings)
    submit_feeds(eng.kb, [chain_feed("alpha", 0)])
    eng.drain()
    live = graph_signature(eng.store)
    eng.close()
    eng.snapshot_path.write_bytes(b"garbage")
    again = Engine(settings)
    assert again.loaded["from"] == "replay"
    assert graph_signature(again.store) == live
    again.close()

