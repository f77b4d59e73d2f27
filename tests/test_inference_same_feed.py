"""No two distinct refs of one feed end up as one node (issue 9, section 1): a property test
over random name-only feeds, on first apply, on rebuild and after undo; and the Hallucinating
Humans template series of the original RoboBrain (several poses x several objects), whose
asserted edges must all be in the graph, in a fresh data dir and after a rebuild."""

from __future__ import annotations

import json
import tempfile
from collections import defaultdict
from pathlib import Path
from typing import Any

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from engine.inference.context import mentions_of
from engine.oplog import InferenceOp
from engine.runtime import Engine
from engine.settings import Settings
from engine.store import graph_signature
from ingest.parser import parse_text, submit_feeds

NAMES = ["cup", "mug", "plant", "bank", "shoe", "phone", "tree", "river"]
TYPES = ["CanUse", "HasPart", "IsTypeOf", "HasAppearance"]


@st.composite
def feeds(draw: st.DrawFn) -> dict[str, Any]:
    """A name-only feed over a small vocabulary: names repeat (as distinct refs) on purpose,
    and an exact-handle image may join in."""
    n = draw(st.integers(2, 5))
    nodes: list[dict[str, Any]] = []
    for i in range(n):
        spec: dict[str, Any] = {"ref": f"r{i}", "name": draw(st.sampled_from(NAMES))}
        ctx = draw(st.lists(st.sampled_from(NAMES), max_size=3))
        if ctx:
            spec["context"] = ctx
        nodes.append(spec)
    if draw(st.booleans()):
        img = draw(st.integers(0, 3))
        nodes.append({"ref": "img", "handle": f"media:img{img}.jpg", "type": "Image"})
    refs = [s["ref"] for s in nodes]
    pairs = draw(st.lists(st.tuples(st.sampled_from(refs), st.sampled_from(TYPES),
                                    st.sampled_from(refs)), min_size=1, max_size=6))
    edges = [{"src": a, "type": t, "dst": b} for a, t, b in pairs if a != b]
    return {"source": draw(st.sampled_from(["s1", "s2", "s3"])), "nodes": nodes,
            "edges": edges}


def refs_by_node(engine: Engine) -> dict[str, dict[str, set[str]]]:
    """doc id -> node handle -> the refs of that document the node stands for."""
    exact: dict[str, dict[str, str]] = {}
    for doc in engine.kb.list_documents(kind="feed", status="applied", limit=10_000):
        exact[doc.id] = {s["handle"]: s["ref"] for s in doc.body["nodes"] if s.get("handle")}
    out: dict[str, dict[str, set[str]]] = defaultdict(lambda: defaultdict(set))
    for node in engine.store.iter_nodes():
        for doc_id, ref, _ in mentions_of(node):
            out[doc_id][node.handle].add(ref)
        for doc_id, handles in exact.items():
            if node.handle in handles:
                out[doc_id][node.handle].add(handles[node.handle])
    return out


def assert_refs_distinct(engine: Engine, when: str) -> None:
    for doc_id, nodes in refs_by_node(engine).items():
        for handle, refs in nodes.items():
            assert len(refs) == 1, f"{when}: refs {sorted(refs)} of {doc_id} share {handle}"


def submit(engine: Engine, body: dict[str, Any], at: float, kind: str = "feed") -> str:
    doc_id = engine.kb.submit(kind, body, source=body.get("source", "admin"),
                              received_at=at).id
    engine.drain()
    return doc_id


def inference_ops(engine: Engine) -> list[str]:
    return [op.id for _, _, ops in engine.kb.ops() for op in ops
            if isinstance(op, InferenceOp) and op.kind in ("merge", "split")]


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(before=st.lists(feeds(), min_size=1, max_size=4), new=st.lists(feeds(), min_size=1,
                                                                       max_size=3))
def test_refs_of_one_feed_never_share_a_node(before, new):
    with tempfile.TemporaryDirectory() as tmp:
        engine = Engine(Settings(data_dir=Path(tmp), starter_knowledge="none"))
        try:
            for i, body in enumerate(before + new):
                submit(engine, body, float(i))
                assert_refs_distinct(engine, f"after feed {i}")
            live = graph_signature(engine.store)
            engine.rebuild()
            assert graph_signature(engine.store) == live
            assert_refs_distinct(engine, "after rebuild")
            for n, oid in enumerate(reversed(inference_ops(engine))):
                submit(engine, {"op": oid, "user": "t", "nonce": str(n)}, 100.0 + n, "undo")
                assert_refs_distinct(engine, f"after undo of {oid}")
            undone = graph_signature(engine.store)
            engine.rebuild()
            assert graph_signature(engine.store) == undone
            assert_refs_distinct(engine, "after undo and rebuild")
        finally:
            engine.close()


# -- the Hallucinating Humans template series ------------------------------------------------
POSES = ["Standing_human", "Sitting_human", "Walking_human"]
OBJECTS = ["shoe", "phone", "cup", "book"]


def template(pose: str, obj: str, n: int) -> dict[str, Any]:
    """One feed of the template the original README shows, for one pose and one object."""
    return {
        "feedtype": "Object Affordance",
        "text": f"The position of a #{pose} while using a #{obj} is distributed as "
                f"#$heatmap_{n}.",
        "source_text": "Hallucinating Humans",
        "source_url": "http://pr.cs.cornell.edu/hallucinatinghumans/",
        "mediashow": ["True", "True"],
        "media": [f"{obj}_.jpg", f"{obj}_{n}_1.jpg_cr.jpg"],
        "mediatype": ["Image", "Image"],
        "keywords": ["Human", "Affordance", "Object", obj, pose.split("_")[0]],
        "mediamap": ["#1", "#0#1#2"],
        "graphStructure": ["spatially_distributed_as: #1 ->#2",
                           "spatially_distributed_as: #0 ->#2", "can_use: #0 ->#1"],
    }


def asserted(pose: str, obj: str, n: int) -> set[tuple[str, str, str]]:
    """The edges one template feed asserts, by the display names of their ends."""
    human, heat = pose.replace("_", " ").capitalize(), f"Heatmap {n}"
    return {(human, "CanUse", obj.capitalize()), (obj.capitalize(), "SpatiallyDistributedAs",
            heat), (human, "SpatiallyDistributedAs", heat)}


def named_edges(engine: Engine) -> set[tuple[str, str, str]]:
    names = {n.handle: n.name for n in engine.store.iter_nodes()}
    return {(names[e.src].capitalize(), e.type, names[e.dst].capitalize())
            for e in engine.store.iter_edges()}


def media_of(engine: Engine) -> dict[str, set[str]]:
    """Node name -> its own media files and those of the media nodes it HasMedia."""
    nodes = {n.handle: n for n in engine.store.iter_nodes()}
    out: dict[str, set[str]] = defaultdict(set)
    for n in nodes.values():
        out[n.name.capitalize()].update(n.media)
    for e in engine.store.iter_edges():
        if e.type == "HasMedia":
            out[nodes[e.src].name.capitalize()].update(nodes[e.dst].media)
    return out


def test_template_series_keeps_every_edge(tmp_path):
    engine = Engine(Settings(data_dir=tmp_path / "data", starter_knowledge="none"))
    expected: set[tuple[str, str, str]] = set()
    n = 0
    for pose in POSES:
        for obj in OBJECTS:
            n += 1
            submit_feeds(engine.kb, parse_text(json.dumps(template(pose, obj, n))))
            engine.drain()
            expected |= asserted(pose, obj, n)
            missing = expected - named_edges(engine)
            assert not missing, f"after feed {n} ({pose}, {obj}): {sorted(missing)}"
            media = media_of(engine)
            assert f"{obj}_.jpg" in media[obj.capitalize()]
            assert media[f"Heatmap {n}"] == {f"{obj}_{n}_1.jpg_cr.jpg"}  # the #$ node itself
    assert all(d.status == "applied" for d in engine.kb.list_documents(limit=100))
    assert_refs_distinct(engine, "after the series")
    live = graph_signature(engine.store)
    engine.rebuild()
    assert graph_signature(engine.store) == live
    assert not expected - named_edges(engine)
    engine.close()


def test_second_template_feed_is_not_merged_into_its_object(tmp_path):
    """The case of the issue: `merge(standing_human.concept, phone) -> phone` no more."""
    engine = Engine(Settings(data_dir=tmp_path / "data", starter_knowledge="none"))
    for n, obj in enumerate(("shoe", "phone"), 1):
        submit_feeds(engine.kb, parse_text(json.dumps(template("Standing_human", obj, n))))
        engine.drain()
    merges = [op.info for _, _, ops in engine.kb.ops() for op in ops
              if isinstance(op, InferenceOp) and op.kind == "merge"]
    assert not [m for m in merges if m["into"] in ("phone", "shoe")]
    assert not asserted("Standing_human", "phone", 2) - named_edges(engine)
    engine.close()


def test_template_series_on_bolt_equals_memory(bolt_server, tmp_path):
    """The same series on the Bolt backend: the same graph, mentions (Node.mentions) and
    all, in a fresh data dir and after a rebuild."""
    memory = Engine(Settings(data_dir=tmp_path / "m", starter_knowledge="none"))
    bolt = Engine(Settings(data_dir=tmp_path / "b", starter_knowledge="none",
                           graph=bolt_server.fresh_database("template_series")))
    try:
        n = 0
        for pose in POSES[:2]:
            for obj in OBJECTS[:3]:
                n += 1
                for eng in (memory, bolt):
                    submit_feeds(eng.kb, parse_text(json.dumps(template(pose, obj, n))))
                    eng.drain()
        assert any(node.mentions for node in bolt.store.iter_nodes())
        assert timeless(bolt) == timeless(memory)  # each engine stamped its own arrivals
        bolt.rebuild()
        assert timeless(bolt) == timeless(memory)
    finally:
        memory.close()
        bolt.close()


def timeless(engine: Engine) -> tuple[list[dict], list[dict]]:
    """The graph signature without the arrival times."""
    nodes, edges = graph_signature(engine.store)
    drop = ("created_at", "updated_at")
    return ([{k: v for k, v in n.items() if k not in drop} for n in nodes],
            [{k: v for k, v in e.items() if k not in drop} for e in edges])
