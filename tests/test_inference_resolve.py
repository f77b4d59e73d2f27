"""How a name-only feed's mentions get their context and their node: context from the spec and
from the feed's own edges, the type, refs and handles of one feed kept distinct, a document
applied twice, the core rule outside a feed, and the registry and undo constraints of a
builder that starts from a snapshot (documents before it are not replayed). In process, no
WordNet, no servers: fast enough for the mutation run of engine/inference/."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from test_inference_checks import World, brief, cup, mention

from engine.edge_types import KIND as EDGE_TYPE
from engine.inference import InferenceBuilder
from engine.memory import MemoryStore
from engine.model import EDGE_TYPES, Node, refresh_edge_types
from engine.oplog import ResolveOp
from engine.resolve import resolve_by_name
from engine.store import graph_signature


@pytest.fixture
def world(tmp_path: Path):
    made: list[World] = []

    def _make(nodes: list[Node] = (), edges: list = (), **th: Any) -> World:
        made.append(World(tmp_path, list(nodes), edges, **th))
        return made[-1]

    yield _make
    for w in made:
        w.kb.close()


def resolved(ops: list[Any]) -> list[ResolveOp]:
    return [op for op in ops if isinstance(op, ResolveOp)]


# -- a mention's context ------------------------------------------------------------------------
def test_a_mention_without_a_ref_is_known_by_its_name_key(world):
    w = world([cup("cup", ["coffee", "saucer"]), cup("cup.concept", ["table", "kitchen"])])
    doc, ops = w.feed([{"name": "Cup", "type": "Concept", "context": ["table", "kitchen"]}])
    assert resolved(ops) == [ResolveOp("cup.concept", "cup", "context", 0.666667,
                                       [["cup.concept", 0.666667], ["cup", 0.0]])]
    assert w.node("cup.concept").mentions[-1] == [doc, "cup", ["table", "kitchen"]]


def test_the_feeds_edges_add_the_names_at_their_other_ends_to_the_context(world):
    w = world()
    doc, _ = w.feed(
        [{"handle": "kitchen_table", "name": "Table"},
         mention(["Cup", "coffee"]), mention([], "plate", "Plate")],
        [("cup", "HasLocation", "kitchen_table"), ("plate", "SimilarTo", "cup")])
    # the spec's own name is no context of it; an exact end is known by its name
    assert w.node("cup").mentions == [[doc, "cup", ["coffee", "table", "plate"]]]
    assert w.node("plate").mentions == [[doc, "plate", ["cup"]]]


def test_a_mention_takes_only_nodes_of_its_type(world):
    w = world([cup("cup", ["coffee", "saucer"])])
    doc, ops = w.feed([{"ref": "c", "name": "Cup", "type": "Object", "context": ["coffee"]}])
    assert resolved(ops) == [ResolveOp("cup.object", "c", "new: no node is named 'cup'", 0.0, [])]
    assert w.node("cup.object").type == "Object"


def test_an_exact_spec_of_the_feed_is_no_candidate_for_its_name_only_specs(world):
    w = world([cup("cup", ["coffee", "saucer"])])
    # the feed names cup exactly and another Cup by name: two nodes, whatever the context says
    _, ops = w.feed([{"handle": "cup", "name": "Cup"}, mention(["coffee", "saucer"], "c2")])
    assert [(op.handle, op.reason) for op in resolved(ops)] == [
        ("cup.concept", "new: no node is named 'cup'")]


def test_a_new_node_does_not_take_the_handle_of_an_exact_spec_of_the_feed(world):
    w = world()
    _, ops = w.feed([{"handle": "cup", "name": "Mug"}, mention(["coffee"], "c")])
    assert [op.handle for op in resolved(ops)] == ["cup.concept"]
    assert w.node("cup").name == "Mug" and w.node("cup.concept").name == "Cup"


def test_a_document_applied_again_resolves_each_ref_to_its_own_node(world):
    w = world()
    doc, _ = w.feed([{**mention(["coffee", "saucer"], "a"), "props": {"ref": "a"}},
                     {**mention(["coffee", "saucer"], "b"), "props": {"ref": "b"}}])
    before = graph_signature(w.store)
    assert [n.handle for n in w.b.candidates("cup", "Concept")] == ["cup", "cup.concept"]
    # e.g. replayed after a crash between the graph write and the KB's mark: same nodes,
    # no second mention, no new decision
    again = w.b.apply(w.kb.get(doc))
    assert resolved(again) == [] and graph_signature(w.store) == before


def test_outside_a_feed_the_resolver_is_the_core_rule(world):
    w = world([Node("cup", "Cup")])
    pending = {"x": Node("x", "Cup")}
    assert w.b.resolver(w.store, {"name": "Cup"}, {}) == "cup"
    assert w.b.resolver(w.store, {"name": "Cup"}, pending) == "x"
    assert w.b.resolver(w.store, {"name": "Mug"}, {}) == resolve_by_name(
        w.store, {"name": "Mug"}, {}) == "mug"
    w.feed([mention(["coffee"])])  # after a feed, and after a reset, still the core rule
    assert w.b.resolver(w.store, {"name": "Cup"}, pending) == "x"
    w.b.reset()
    assert w.b.resolver(w.store, {"name": "Cup"}, {}) == "cup"


# -- exact-handle feeds ---------------------------------------------------------------------------
def test_a_feed_of_exact_handles_only_is_not_checked(world):
    from engine.model import Edge

    nodes = [Node("table", "Table"), cup("cup", ["table", "kitchen", "fork"]),
             cup("cup.concept", ["table", "kitchen"])]
    w = world(nodes, [Edge("table", "Has", "cup", sources=["cup#0"])])
    # with a name-only spec this feed would bridge cup.concept into cup
    # (tests/test_inference_checks.py); exact handles take the core union and nothing else
    _, ops = w.feed([{"handle": "table", "name": "Table", "props": {"legs": 4}}])
    assert brief(ops) == [] and resolved(ops) == []
    assert w.handles() == {"table", "cup", "cup.concept"}


def test_a_feed_without_nodes_is_applied_as_empty(world):
    w = world([Node("cup", "Cup")])
    doc = w.kb.submit("feed", {"source": "t", "edges": []}, source="t").id
    assert w.b.run().applied == 1 and w.kb.get(doc).status == "applied"


# -- a builder that starts from a snapshot ----------------------------------------------------
def test_a_registration_still_queued_is_known_to_the_process(world):
    w = world()
    w.kb.submit(EDGE_TYPE, {"name": "QueuedHoldsUpM", "description": "holds up"}, source="t")
    assert "QueuedHoldsUpM" not in EDGE_TYPES
    InferenceBuilder(w.kb, MemoryStore(), wordnet_dir=w.b.wordnet_dir)
    assert "QueuedHoldsUpM" in EDGE_TYPES  # a feed submitted now may use it
    w.kb.submit(EDGE_TYPE, {"name": "LaterHoldsUpM", "description": "later"}, source="t")
    refresh_edge_types()  # the KB stays a source of types for this process
    assert "LaterHoldsUpM" in EDGE_TYPES


def feed_body(ctx: list[str], extra: list[dict[str, Any]] = ()) -> dict[str, Any]:
    return {"source": "t", "nodes": [*extra, mention(ctx)], "edges": []}


def test_a_builder_from_a_snapshot_knows_the_types_registered_before_its_position(world):
    w = world()
    kb = w.kb
    kb.submit(EDGE_TYPE, {"name": "EarlyTypeM", "description": "early"}, source="t")
    feed = kb.submit("feed", feed_body(["coffee"]), source="t").id
    kb.submit(EDGE_TYPE, {"name": "LateTypeM", "description": "late"}, source="t")
    assert w.b.run().applied == 3
    # a second builder resumes at the feed (the documents before it are in its snapshot)
    b2 = InferenceBuilder(kb, MemoryStore(), wordnet_dir=w.b.wordnet_dir)
    b2.apply(kb.get(feed))
    reg = b2.registry()
    assert reg.known("EarlyTypeM") and not reg.known("LateTypeM")  # as of that position
    b3 = InferenceBuilder(kb, MemoryStore(), wordnet_dir=w.b.wordnet_dir)
    assert b3.registry().known("LateTypeM")  # as of the newest applied document


def undo_history(w: World) -> list[str]:
    """Applied in order: a table and a coffee cup; a Cup of the kitchen (another node);
    a Cup of both (bridges the two); the undo of that merge; the Cup of both again."""
    kb = w.kb
    ids = [kb.submit("feed", feed_body(["coffee", "saucer"], [{"handle": "table",
                                                               "name": "Table"}]),
                     source="t").id,
           kb.submit("feed", feed_body(["table", "kitchen"]), source="t").id,
           kb.submit("feed", feed_body(["coffee", "saucer", "table", "kitchen"]),
                     source="t").id]
    assert w.b.run().applied == 3
    merges = [op for _, _, ops in kb.ops(ids[2]) for op in ops if op.kind == "merge"]
    assert [(m.info["src"], m.info["into"]) for m in merges] == [("cup.concept", "cup")]
    ids.append(kb.submit("undo", {"op": merges[0].id, "user": "u", "nonce": "1"},
                         source="admin").id)
    ids.append(kb.submit("feed", feed_body(["kitchen", "table", "saucer", "coffee"]),
                         source="t").id)
    assert w.b.run().applied == 2
    assert w.b.cannot_link == {frozenset(("cup", "cup.concept"))}
    assert {"cup", "cup.concept"} <= w.handles()  # the undone merge stays undone
    return ids


@pytest.mark.parametrize("position", [1, 2, 3, 4])
def test_a_builder_from_a_snapshot_decides_as_the_live_one(world, position):
    """Replaying from a snapshot at ``position`` gives the live graph: an undo before the
    snapshot still forbids its merge, and one after it does not forbid it earlier."""
    snap = world()
    live = world()
    ids = undo_history(live)
    for doc_id in ids[:position]:  # the snapshot: the graph as of ``position``
        snap.b.apply(live.kb.get(doc_id))
    store = MemoryStore()
    store.put_nodes(snap.store.iter_nodes())
    store.put_edges(list(snap.store.iter_edges()))
    b2 = InferenceBuilder(live.kb, store, wordnet_dir=live.b.wordnet_dir)
    for doc_id in ids[position:]:
        b2.apply(live.kb.get(doc_id))
    assert graph_signature(store) == graph_signature(live.store)
    assert b2.cannot_link == live.b.cannot_link


def test_a_builder_from_a_snapshot_loads_every_undo_before_its_position(world):
    """101 undo documents (100 of one merge, forced again and again, then one of a split):
    the last one's constraint still holds for a builder that starts after them."""
    from test_inference_checks import attractor_world

    w = attractor_world(world, ctx=["gold", "winner"])
    _, ops = w.feed([mention(["coffee", "saucer", "milk"])])
    split, merge = [op for op in ops if op.kind in ("split", "merge")]
    for i in range(100):
        w.kb.submit("undo", {"op": merge.id, "user": "u", "nonce": str(i), "force": i > 0},
                    source="admin")
    w.kb.submit("undo", {"op": split.id, "user": "u", "nonce": "s"}, source="admin")
    report = w.b.run()
    assert (report.applied, report.rejected) == (101, 0), report.rejections
    assert w.b.pinned == {"cup"}
    store = MemoryStore()
    store.put_nodes(w.store.iter_nodes())
    store.put_edges(list(w.store.iter_edges()))
    b2 = InferenceBuilder(w.kb, store, wordnet_dir=w.b.wordnet_dir)
    doc = w.kb.submit("feed", feed_body(["coffee"]), source="t").id
    b2.apply(w.kb.get(doc))
    assert (b2.pinned, b2.cannot_link) == ({"cup"}, {frozenset(("cup.concept", "trophy"))})


def test_an_undo_after_a_snapshot_does_not_forbid_a_merge_before_it(world):
    """Two undone merges, the snapshot between the undos: replaying from it makes the second
    merge (and undoes it) as the live builder did."""
    live = world()
    ids = undo_history(live)
    kb = live.kb
    plate = [kb.submit("feed", {"source": "t", "nodes": [{"handle": "fork", "name": "Fork"},
                                                          mention(["spoon", "knife"], "p", "Plate")],
                                "edges": []}, source="t").id,
             kb.submit("feed", {"source": "t", "nodes": [mention(["fork", "bowl"], "p", "Plate")],
                                "edges": []}, source="t").id,
             kb.submit("feed", {"source": "t", "nodes": [
                 mention(["spoon", "knife", "fork", "bowl"], "p", "Plate")], "edges": []},
                       source="t").id]
    assert live.b.run().applied == 3
    merges = [op for _, _, ops in kb.ops(plate[2]) for op in ops if op.kind == "merge"]
    assert [(m.info["src"], m.info["into"]) for m in merges] == [("plate.concept", "plate")]
    plate.append(kb.submit("undo", {"op": merges[0].id, "user": "u", "nonce": "2"},
                           source="admin").id)
    assert live.b.run().applied == 1
    snap = world()
    for doc_id in ids[:4]:  # the snapshot: after the first undo
        snap.b.apply(kb.get(doc_id))
    store = MemoryStore()
    store.put_nodes(snap.store.iter_nodes())
    store.put_edges(list(snap.store.iter_edges()))
    b2 = InferenceBuilder(kb, store, wordnet_dir=live.b.wordnet_dir)
    for doc_id in [*ids[4:], *plate]:
        b2.apply(kb.get(doc_id))
    assert graph_signature(store) == graph_signature(live.store)
    assert b2.cannot_link == live.b.cannot_link == {frozenset(("cup", "cup.concept")),
                                                     frozenset(("plate", "plate.concept"))}
