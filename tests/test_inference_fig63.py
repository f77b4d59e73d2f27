"""Fig. 6.3 of the dissertation: inserting 'sitting human can use a mug' splits the Cup node
(its mug images go to Mug' ) and merges Mug' with Mug; undo and rebuild are exact."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from engine.oplog import InferenceOp
from engine.runtime import Engine
from engine.settings import Settings
from engine.store import graph_signature


def img(name: str) -> dict[str, Any]:
    return {"handle": f"media:{name}", "name": name, "type": "Image",
            "media": [{"uri": name, "mime": "image/jpeg"}]}


CUP = {  # (a) a crawler's cup, with its context
    "source": "cup-crawler",
    "nodes": [{"ref": "cup", "name": "Cup", "type": "Concept", "context": ["coffee", "saucer"]},
              img("cup1.jpg"), img("cup2.jpg")],
    "edges": [{"src": "cup", "type": "HasAppearance", "dst": "media:cup1.jpg"},
              {"src": "cup", "type": "HasAppearance", "dst": "media:cup2.jpg"}],
}
CUP_IMAGES = {  # (a) more 'cup' images, from a source that says nothing else: they are mugs
    "source": "image-crawler",
    "nodes": [{"ref": "cup", "name": "cups", "type": "Concept"},
              img("mug1.jpg"), img("mug2.jpg")],
    "edges": [{"src": "cup", "type": "HasAppearance", "dst": "media:mug1.jpg"},
              {"src": "cup", "type": "HasAppearance", "dst": "media:mug2.jpg"}],
}
MUG = {  # (b) 'sitting human can use a mug', with the mug's pictures
    "source": "hallucinating-humans",
    "nodes": [{"ref": "sitting_human", "name": "Sitting human", "type": "Concept"},
              {"ref": "mug", "name": "Mug", "type": "Concept"},
              img("mug1.jpg"), img("mug2.jpg")],
    "edges": [{"src": "sitting_human", "type": "CanUse", "dst": "mug"},
              {"src": "mug", "type": "HasAppearance", "dst": "media:mug1.jpg"},
              {"src": "mug", "type": "HasAppearance", "dst": "media:mug2.jpg"}],
}


@pytest.fixture
def engine(tmp_path: Path) -> Iterator[Engine]:
    eng = Engine(Settings(data_dir=tmp_path / "data", starter_knowledge="none"))
    yield eng
    eng.close()


def submit(engine: Engine, feed: dict[str, Any], at: float) -> str:
    from ingest.schema import Feed

    body = Feed.model_validate(feed).model_dump(mode="json", exclude_none=True)
    doc_id = engine.kb.submit("feed", body, source=feed["source"], received_at=at).id
    engine.drain()
    assert engine.kb.get(doc_id).status == "applied", engine.kb.get(doc_id).reason
    return doc_id


def edges(engine: Engine) -> set[tuple[str, str, str]]:
    return {e.key for e in engine.store.iter_edges()}


def inference_ops(engine: Engine, doc_id: str) -> list[list[Any]]:
    return [op for _, _, ops in engine.kb.ops(doc_id) for op in ops
            if isinstance(op, InferenceOp) and op.kind in ("merge", "split")]


def test_fig_6_3_split_and_merge(engine):
    submit(engine, CUP, 1.0)
    a2 = submit(engine, CUP_IMAGES, 2.0)
    # (a): 'cups' (lemma cup) had no context the graph knew: it joined Cup.
    assert {h for h, _, _ in edges(engine)} == {"cup"}
    cup = engine.store.get_nodes(["cup"])["cup"]
    assert len(cup.mentions) == 2 and "mentions" not in cup.props
    before_b = graph_signature(engine.store)

    b = submit(engine, MUG, 3.0)
    # (c): split(Cup -> Cup, Mug'), then merge(Mug', Mug).
    split, merge = inference_ops(engine, b)
    assert split.kind == "split" and split.info["node"] == "cup" and split.info["docs"] == [a2]
    assert merge.kind == "merge" and merge.info["src"] == split.info["part"]
    assert merge.info["into"] == "mug"
    assert edges(engine) == {
        ("cup", "HasAppearance", "media:cup1.jpg"), ("cup", "HasAppearance", "media:cup2.jpg"),
        ("mug", "HasAppearance", "media:mug1.jpg"), ("mug", "HasAppearance", "media:mug2.jpg"),
        ("sitting_human", "CanUse", "mug"),
    }
    mug = engine.store.get_nodes(["mug"])["mug"]
    assert [m[0] for m in mug.mentions] == [b, a2]
    # Two independent sources now assert the mug images: the belief rose (noisy-or).
    e = engine.store.get_edges([("mug", "HasAppearance", "media:mug1.jpg")])
    edge = next(iter(e.values()))
    assert sorted(edge.sources) == sorted([a2, b]) and edge.belief > 0.6
    live = graph_signature(engine.store)

    # rebuild replays the same decisions
    engine.rebuild()
    assert graph_signature(engine.store) == live
    assert [op.id for op in inference_ops(engine, b)] == [split.id, merge.id]

    # undo the merge, then the split: the graph is exactly (a) + the union of (b)
    from engine.inference.handlers import apply_undo  # noqa: F401  (registered handler)

    undo(engine, split.id, expect_error="undo the later operations on them first "
                                        "(robobrain explain HANDLE lists them)")
    undo(engine, merge.id)
    undo(engine, split.id)
    after_undo = graph_signature(engine.store)
    nodes = {n["handle"] for n in after_undo[0]}
    assert "cup.concept" not in nodes and {"cup", "mug"} <= nodes
    assert ("cup", "HasAppearance", "media:mug1.jpg") in edges(engine)
    # What (b)'s union alone makes of (a): the graph before (b) plus (b)'s nodes and edges.
    expected = union_only(engine, before_b)
    assert after_undo == expected
    # and the undone decisions are not redone by a rebuild, which replays the undos too
    engine.rebuild()
    assert graph_signature(engine.store) == after_undo


def undo(engine: Engine, oid: str, expect_error: str | None = None) -> None:
    import time

    doc = engine.kb.submit("undo", {"op": oid, "user": "test", "nonce": str(time.time_ns())},
                           source="admin", received_at=10.0).id
    engine.drain()
    got = engine.kb.get(doc)
    if expect_error:
        assert got.status == "rejected" and expect_error in (got.reason or "")
    else:
        assert got.status == "applied", got.reason


def union_only(engine: Engine, before: tuple[list[dict], list[dict]]) -> Any:
    """The graph an inference-free builder makes of ``before`` plus feed (b)."""
    from engine.builder import GraphBuilder
    from engine.kb import KB
    from engine.memory import MemoryStore
    from engine.model import Edge, Node

    store = MemoryStore()
    store.put_nodes(Node.from_dict(d) for d in before[0])
    store.put_edges(Edge.from_dict(d) for d in before[1])
    kb: KB = engine.kb
    b = next(d for d in kb.applied(0) if d.source == "hallucinating-humans")
    GraphBuilder(kb, store).apply_feed(b)
    # the inference keeps each mention on its node; the plain builder does not
    for node in store.iter_nodes():
        if node.handle == "mug":
            node.mentions = [[b.id, "mug", ["sitting_human", "mug1.jpg", "mug2.jpg"]]]
        if node.handle == "sitting_human":
            node.mentions = [[b.id, "sitting_human", ["mug"]]]
    return graph_signature(store)


def test_restart_from_snapshot_takes_the_same_decisions(tmp_path):
    """The inference's state (lemma index, constraints) is derived from the graph and the
    KB, so an engine restarted from its snapshot decides as one that never stopped."""
    one = Engine(Settings(data_dir=tmp_path / "one", starter_knowledge="none"))
    for i, f in enumerate((CUP, CUP_IMAGES, MUG)):
        submit(one, f, float(i))
    expected = graph_signature(one.store)
    one.close()
    two = Engine(Settings(data_dir=tmp_path / "two", starter_knowledge="none"))
    submit(two, CUP, 0.0)
    submit(two, CUP_IMAGES, 1.0)
    two.close()
    two = Engine(Settings(data_dir=tmp_path / "two", starter_knowledge="none"))
    assert two.loaded["from"] == "snapshot"
    submit(two, MUG, 2.0)
    assert graph_signature(two.store) == expected
    two.close()


def test_undone_decisions_stay_undone_for_later_feeds(tmp_path):
    """An undo forbids its decision from then on: the same evidence again does not split Cup
    (it is pinned) nor merge Mug' into Mug, in this process and after a restart from the
    snapshot (the constraints come back from the undo documents, which are not replayed)."""
    data = tmp_path / "data"
    eng = Engine(Settings(data_dir=data, starter_knowledge="none"))
    try:
        submit(eng, CUP, 1.0)
        submit(eng, CUP_IMAGES, 2.0)
        split, merge = inference_ops(eng, submit(eng, MUG, 3.0))
        undo(eng, merge.id)
        undo(eng, split.id)
        assert inference_ops(eng, submit(eng, {**MUG, "source": "another-lab"}, 5.0)) == []
    finally:
        eng.close()
    eng = Engine(Settings(data_dir=data, starter_knowledge="none"))
    try:
        assert eng.loaded["from"] == "snapshot"
        assert inference_ops(eng, submit(eng, {**MUG, "source": "third-lab"}, 6.0)) == []
        assert "cup.concept" not in {n.handle for n in eng.store.iter_nodes()}
    finally:
        eng.close()
