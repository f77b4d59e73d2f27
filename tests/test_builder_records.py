"""What the graph builder writes, field by field (eq. 6.1's union): new and merged node and
edge records (names, types, times, provenance, props, media), the operations it logs, the
report of a run (counts, rejections, ``max_docs``, batches), and the reasons it gives. Fast
and in process: the mutation run of engine/builder.py relies on it (docs/mutation.md)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from engine.builder import GraphBuilder
from engine.kb import KB
from engine.memory import MemoryStore
from engine.oplog import EdgeOp, NodeOp
from ingest.documents import document_validators

T1, T2 = 1000.0, 2000.0


@pytest.fixture
def kb(tmp_path: Path) -> Iterator[KB]:
    k = KB(tmp_path / "kb.sqlite")
    yield k
    k.close()


@pytest.fixture
def builder(kb: KB) -> GraphBuilder:
    return GraphBuilder(kb, MemoryStore(), validators=document_validators())


def submit(kb: KB, body: Any, *, at: float = T1, kind: str = "feed") -> str:
    source = body.get("source", "s") if isinstance(body, dict) else "s"
    return kb.submit(kind, body, source=source, received_at=at).id


def ops_of(kb: KB, doc_id: str) -> list[Any]:
    return [op for _, _, ops in kb.ops(doc_id=doc_id) for op in ops]


# -- node records --------------------------------------------------------------------------
def test_a_new_node_takes_its_spec_or_defaults(kb, builder):
    doc = submit(kb, {"source": "s", "nodes": [
        {"handle": "mug_handle"},
        {"handle": "cup", "name": "Tea cup", "type": "Object", "props": {"ml": 200},
         "media": [{"key": "k1"}, {"uri": "cup.jpg"}, {"key": "k1", "uri": "x.jpg"}]}]})
    builder.run()
    got = builder.store.get_nodes(["mug_handle", "cup"])
    plain, cup = got["mug_handle"], got["cup"]
    assert (plain.name, plain.type, plain.props, plain.media) == ("mug handle", "Concept", {}, [])
    assert (cup.name, cup.type, cup.props) == ("Tea cup", "Object", {"ml": 200})
    assert cup.media == ["k1", "cup.jpg"]  # by key, else by uri; once each
    for node in (plain, cup):
        assert (node.created_at, node.updated_at, node.sources) == (T1, T1, [doc])
        assert node.belief == 0.6  # one source at the default trust
    assert ops_of(kb, doc) == [NodeOp("+n", "mug_handle"), NodeOp("+n", "cup")]


def test_a_second_feed_merges_into_the_node(kb, builder):
    first = submit(kb, {"source": "a", "nodes": [{"handle": "cup", "props": {"ml": 200,
                                                                             "c": "red"}}]})
    second = submit(kb, {"source": "b", "nodes": [{"handle": "cup", "props": {"c": "blue"},
                                                   "media": [{"uri": "c.png"}]}]}, at=T2)
    report = builder.run()
    cup = builder.store.get_nodes(["cup"])["cup"]
    assert cup.props == {"ml": 200, "c": "blue"} and cup.media == ["c.png"]
    assert (cup.created_at, cup.updated_at) == (T1, T2)
    assert cup.sources == [first, second] and cup.belief == pytest.approx(0.84, abs=1e-12)
    assert ops_of(kb, second) == [NodeOp("~n", "cup")]
    assert (report.applied, report.nodes, report.ops) == (2, 1, 2)


def test_a_feed_that_changes_nothing_logs_nothing(kb, builder):
    body = {"source": "a", "nodes": [{"handle": "cup"}]}
    submit(kb, body)
    builder.run()
    again = builder.apply(kb.get(submit(kb, body)))  # the same document once more
    assert again == []


def test_name_only_specs_and_refs(kb, builder):
    doc = submit(kb, {"source": "s", "nodes": [
        {"name": "Coffee Mug", "type": "Object"}, {"ref": "h", "handle": "human"}],
        "edges": [{"src": "h", "type": "CanUse", "dst": "coffee_mug"}]})
    builder.run()
    mug = builder.store.get_nodes(["coffee_mug"])["coffee_mug"]
    assert (mug.name, mug.type) == ("Coffee Mug", "Object")
    assert ("human", "CanUse", "coffee_mug") in builder.store.get_edges(
        [("human", "CanUse", "coffee_mug")])
    assert ops_of(kb, doc)[-1] == EdgeOp("+e", "human", "CanUse", "coffee_mug")


# -- edge records --------------------------------------------------------------------------
def test_edges_are_one_record_per_key_with_sources_props_and_times(kb, builder):
    key = ("egg", "HasAttribute", "fragile")
    edge = {"src": "egg", "type": "HasAttribute", "dst": "fragile"}
    nodes = [{"handle": "egg"}, {"handle": "fragile"}]
    first = submit(kb, {"source": "a", "nodes": nodes,
                        "edges": [{**edge, "props": {"w": 1}}, {**edge, "props": {"v": 2}}]})
    builder.run()
    rec = builder.store.get_edges([key])[key]
    assert rec.props == {"w": 1, "v": 2} and rec.sources == [first]  # one record, not two
    assert (rec.created_at, rec.updated_at, rec.belief) == (T1, T1, 0.6)
    assert ops_of(kb, first).count(EdgeOp("+e", *key)) == 1
    second = submit(kb, {"source": "b", "nodes": nodes, "edges": [{**edge,
                                                                   "props": {"w": 3}}]}, at=T2)
    builder.run()
    rec = builder.store.get_edges([key])[key]
    assert rec.props == {"w": 3, "v": 2} and rec.sources == [first, second]
    assert (rec.created_at, rec.updated_at) == (T1, T2)
    assert rec.belief == pytest.approx(0.84, abs=1e-12)
    assert EdgeOp("~e", *key) in ops_of(kb, second)


# -- the report of a run -------------------------------------------------------------------
def test_the_report_counts_and_a_rejection_does_not_stop_the_batch(kb, builder):
    good = [submit(kb, {"source": "s", "nodes": [{"handle": f"n{i}"}, {"handle": "hub"}],
                        "edges": [{"src": f"n{i}", "type": "IsTypeOf", "dst": "hub"}]})
            for i in range(2)]
    bad = submit(kb, {"source": "s", "nodes": [{"handle": "x"}],
                      "edges": [{"src": "x", "type": "NoSuchType", "dst": "x"}]})
    last = submit(kb, {"source": "s", "nodes": [{"handle": "last"}]})
    seen: list[tuple[str, int]] = []
    report = builder.run(on_applied=lambda doc, n: seen.append((doc.id, n)))
    assert (report.applied, report.rejected) == (3, 1)
    assert (report.nodes, report.edges) == (4, 2)  # n0, hub, n1, last; two edges
    assert report.ops == 4 + 2 + 1  # + one ~n: hub gains a source
    [(doc_id, reason)] = report.rejections
    assert doc_id == bad and "unknown edge type 'NoSuchType'" in reason
    assert seen == [(good[0], 3), (good[1], 3), (last, 1)]
    assert kb.get(bad).reason == reason


def test_max_docs_and_batches(kb, builder):
    ids = [submit(kb, {"source": "s", "nodes": [{"handle": f"n{i}"}]}) for i in range(5)]
    assert builder.run(max_docs=2).applied == 2
    assert [d.id for d in kb.queued(10)] == ids[2:]
    assert builder.run(batch=1, max_docs=1).applied == 1
    report = builder.run(batch=1)
    assert report.applied == 2 and kb.queue_length() == 0


# -- reasons -------------------------------------------------------------------------------
def test_reasons_name_what_is_wrong(kb, builder):
    body_list = kb.submit("feed", [1, 2], source="s").id  # type: ignore[arg-type]
    kind = submit(kb, {"x": 1}, kind="gossip")
    camel = submit(kb, {"source": "s", "nodes": [{"handle": "x", "type": "not camel"}]})
    near = submit(kb, {"source": "s", "nodes": [{"handle": "x"}],
                       "edges": [{"src": "x", "type": "CanUs", "dst": "x"}]})
    builder.run()
    assert kb.get(body_list).reason == "a 'feed' document's body must be a JSON object, got list"
    assert kb.get(kind).reason.startswith(
        "no handler for documents of kind 'gossip' in this GraphBuilder (it applies: edge_type, "
        "edit, feed, feedback, label, trust)")
    assert "nodes.0.type: node type 'not camel' must be CamelCase" in kb.get(camel).reason
    assert "unknown edge type 'CanUs'; did you mean 'CanUse'?" in kb.get(near).reason
    assert builder.store.count_nodes() == 0


def test_a_builder_without_validators_still_refuses_unknown_types(kb):
    bare = GraphBuilder(kb, MemoryStore())
    doc = submit(kb, {"source": "s", "nodes": [{"handle": "x"}],
                      "edges": [{"src": "x", "type": "CanUs", "dst": "x"}]})
    camel = submit(kb, {"source": "s", "nodes": [{"handle": "x", "type": "not camel"}]})
    dangling = submit(kb, {"source": "s", "nodes": [{"handle": "x"}],
                           "edges": [{"src": "x", "type": "CanUse", "dst": "nowhere"}]})
    named = submit(kb, {"source": "s", "nodes": [{"ref": "a", "name": "cup"}],
                        "edges": [{"src": "a", "type": "CanUse", "dst": "b"}]})
    assert bare.run().rejected == 4
    assert kb.get(doc).reason.startswith("unknown edge type 'CanUs'; did you mean 'CanUse'?")
    assert kb.get(camel).reason.startswith("node type 'not camel' must be CamelCase")
    assert kb.get(dangling).reason == ("edge 'x' -CanUse-> 'nowhere': 'nowhere' is no node ref "
                                       "or handle of the feed")
    assert "'b' is no node ref" in kb.get(named).reason
    assert bare.store.count_nodes() == 0


# -- beliefs from the KB's provenance ------------------------------------------------------
def test_a_fresh_builder_reads_sources_and_trust_from_the_kb(kb, builder):
    kb.set_trust("lab", 0.9)
    a = submit(kb, {"source": "lab", "nodes": [{"handle": "x"}]})
    b = submit(kb, {"source": "crawler", "nodes": [{"handle": "x"}]})
    builder.run()
    later = GraphBuilder(kb, MemoryStore())  # knows no document yet: asks the KB
    assert later.source_prior([a]) == pytest.approx(0.9)
    assert later.source_prior([a, b]) == pytest.approx(1 - 0.1 * 0.4)
    assert later.source_prior([b, b]) == pytest.approx(0.6)  # the default trust, once
    assert later.source_prior(["f" * 32]) == pytest.approx(0.6)  # unknown: default trust
    assert later.source_prior([a, "f" * 32]) == pytest.approx(1 - 0.1 * 0.4)
    later.set_trust("crawler", 0.5)
    assert later.source_prior([a, b]) == pytest.approx(1 - 0.1 * 0.5)
    assert kb.trust() == {"lab": 0.9, "crawler": 0.5}
    assert GraphBuilder(kb, MemoryStore(), default_trust=0.3).source_prior(
        ["f" * 32]) == pytest.approx(0.3)


def test_two_specs_of_one_handle_in_one_feed_make_one_node(kb, builder):
    doc = submit(kb, {"source": "s", "nodes": [
        {"ref": "a", "handle": "x", "props": {"p": 1}},
        {"ref": "b", "handle": "x", "props": {"q": 2}, "media": [{"uri": "x.png"}]},
        {"name": "cup"}, {"ref": "cup2", "name": "Cup"}]})
    builder.run()
    x = builder.store.get_nodes(["x"])["x"]
    assert x.props == {"p": 1, "q": 2} and x.media == ["x.png"] and x.sources == [doc]
    assert builder.store.count_nodes() == 2  # x and cup: 'Cup' is the same name as 'cup'
    assert ops_of(kb, doc) == [NodeOp("+n", "x"), NodeOp("+n", "cup")]


def test_max_docs_counts_rejected_documents_too(kb, builder):
    bad = submit(kb, {"source": "s", "nodes": [{"handle": "x"}],
                      "edges": [{"src": "x", "type": "NoSuchType", "dst": "x"}]})
    ids = [submit(kb, {"source": "s", "nodes": [{"handle": f"n{i}"}]}) for i in range(2)]
    report = builder.run(max_docs=2)
    assert (report.applied, report.rejected) == (1, 1)
    assert kb.get(bad).status == "rejected" and [d.id for d in kb.queued(10)] == ids[1:]


def test_a_builder_without_validators_applies_a_feed_without_nodes_as_empty(kb):
    """No schema check (a bare builder): a feed with no 'nodes' is an empty feed, not a crash."""
    bare = GraphBuilder(kb, MemoryStore())
    doc = submit(kb, {"source": "s"})
    report = bare.run()
    assert (report.applied, report.rejected, report.ops) == (1, 0, 0)
    assert kb.get(doc).status == "applied" and bare.store.count_nodes() == 0


@pytest.mark.parametrize("bulk", [True, False])
def test_a_new_node_without_a_name_is_named_after_its_handle_on_every_path(kb, bulk):
    """The bulk shortcut builds plain new nodes; a node with media or of a new type takes the
    general path (``_new_node``): each gets its display name from the handle."""
    builder = GraphBuilder(kb, MemoryStore(), validators=document_validators())
    builder.bulk = bulk
    submit(kb, {"source": "s", "nodes": [
        {"handle": "coffee_mug"}, {"handle": "tea_cup", "media": [{"key": "a" * 64}]},
        {"handle": "sugar_bowl", "type": "Tableware"}]})
    assert builder.run().applied == 1
    got = builder.store.get_nodes(["coffee_mug", "tea_cup", "sugar_bowl"])
    assert {h: (n.name, n.type) for h, n in got.items()} == {
        "coffee_mug": ("coffee mug", "Concept"), "tea_cup": ("tea cup", "Concept"),
        "sugar_bowl": ("sugar bowl", "Tableware")}
    assert got["tea_cup"].media == ["a" * 64]
