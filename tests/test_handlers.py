"""Handlers of KB document kinds are registered where the builder is built, not by importing
a module for its side effect: a bare GraphBuilder (no engine.runtime, no engine.inference
imported) applies every core kind, and InferenceBuilder adds undo."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from engine.builder import BuildError, GraphBuilder
from engine.edge_types import registration
from engine.kb import KB
from engine.memory import MemoryStore

ROOT = Path(__file__).resolve().parent.parent
FEED = {"source": "lab", "nodes": [{"handle": "human", "name": "Human"},
                                   {"handle": "cup", "name": "cup"}],
        "edges": [{"src": "human", "type": "CanUse", "dst": "cup"}]}
DOCS = [
    ("feed", FEED),
    ("feedback", {"target": {"src": "human", "type": "CanUse", "dst": "cup"},
                  "verdict": "approve", "user": "ann", "nonce": "1"}),
    ("edit", {"op": "add_node", "node": {"handle": "mug", "name": "mug"}, "user": "ann",
              "nonce": "2"}),
    ("trust", {"source": "lab", "trust": 0.9, "user": "admin", "nonce": "3"}),
    ("edge_type", registration("HasWeights", "learned weights of a model", user="admin",
                               nonce="4")),
]


def _apply_all(builder: GraphBuilder, kb: KB) -> None:
    for kind, body in DOCS:
        kb.submit(kind, body, source="lab")
    report = builder.run()
    assert (report.applied, report.rejected) == (len(DOCS), 0), report.rejections


def test_a_bare_graph_builder_applies_every_core_kind(tmp_path: Path) -> None:
    kb, store = KB(tmp_path / "kb.sqlite"), MemoryStore()
    builder = GraphBuilder(kb, store)
    assert set(builder.handlers) == {"feed", "feedback", "edit", "trust", "edge_type",
                                     "label"}
    _apply_all(builder, kb)
    edge = store.get_edges([("human", "CanUse", "cup")])[("human", "CanUse", "cup")]
    assert edge.approvals == 1  # feedback
    assert store.get_nodes(["mug"])  # edit
    assert kb.trust()["lab"] == 0.9  # trust
    assert builder.edge_types.known("HasWeights")  # edge_type
    kb.close()


def test_without_importing_runtime_or_inference(tmp_path: Path) -> None:
    """The defect: a GraphBuilder made without engine/runtime.py imported refused feedback
    with 'no handler'. A fresh interpreter imports only the builder, KB and store."""
    code = (
        "import sys\n"
        "from engine.builder import GraphBuilder\n"
        "from engine.kb import KB\n"
        "from engine.memory import MemoryStore\n"
        f"kb = KB({str(tmp_path / 'kb.sqlite')!r})\n"
        f"feed = {FEED!r}\n"
        "kb.submit('feed', feed, source='lab')\n"
        "kb.submit('feedback', {'target': {'handle': 'cup'}, 'verdict': 'approve',\n"
        "          'user': 'ann', 'nonce': '1'}, source='lab')\n"
        "report = GraphBuilder(kb, MemoryStore()).run()\n"
        "assert 'engine.runtime' not in sys.modules and 'engine.inference' not in sys.modules\n"
        "print(report.applied, report.rejected, report.rejections)\n")
    got = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, timeout=60)
    assert got.returncode == 0, got.stderr
    assert got.stdout.strip() == "2 0 []"


def test_inference_builder_adds_undo_and_an_unknown_kind_is_named(tmp_path: Path) -> None:
    from engine.inference import InferenceBuilder

    kb, store = KB(tmp_path / "kb.sqlite"), MemoryStore()
    inference = InferenceBuilder(kb, store)
    assert set(inference.handlers) == {"feed", "feedback", "edit", "trust", "edge_type",
                                       "label", "undo"}
    kb.submit("undo", {"op": "op:nope", "user": "admin", "nonce": "1"}, source="admin")
    report = inference.run()
    assert report.rejections and "no operation with id 'op:nope'" in report.rejections[0][1]
    bare = GraphBuilder(kb, store)
    doc = kb.get(kb.submit("undo", {"op": "op:x", "user": "a", "nonce": "2"}, source="a").id)
    with pytest.raises(BuildError, match=r"no handler for documents of kind 'undo' in this "
                                         r"GraphBuilder \(it applies: edge_type, edit, feed, "):
        bare.apply(doc)
    kb.close()


def test_handlers_can_be_added_where_the_builder_is_made(tmp_path: Path) -> None:
    kb, store = KB(tmp_path / "kb.sqlite"), MemoryStore()
    seen: list[str] = []
    builder = GraphBuilder(kb, store, handlers={"note": lambda b, d: seen.append(d.id) or []})
    doc_id = kb.submit("note", {"text": "hello"}, source="x").id
    assert builder.run().applied == 1 and seen == [doc_id]
    kb.close()
