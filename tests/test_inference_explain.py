"""``explain``: why a node looks as it does, pinned entry by entry on a graph small enough to
work out by hand (docs/beliefs.md: noisy-or of the distinct sources' trust, then the prior of
strength 2 moved by feedback). The mutation run of engine/inference/ relies on it."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from api.runtime import open_engine
from engine.inference.explain import MAX_EVIDENCE_DOCS, evidence_of, explain
from engine.oplog import InferenceOp
from engine.runtime import Engine
from engine.settings import Settings
from ingest.parser import submit_feeds

ALPHA = {"source": "alpha", "source_url": "http://a.example/1", "feed_type": "Object Attributes",
         "props": {"keywords": ["food", "shell"]},
         "nodes": [{"handle": "egg", "name": "egg"}, {"handle": "fragile"}],
         "edges": [{"src": "egg", "type": "HasAttribute", "dst": "fragile"}]}
BETA = {"source": "beta",
        "nodes": [{"ref": "e", "name": "egg", "context": ["shell", "yolk"]}, {"handle": "shell"}],
        "edges": [{"src": "e", "type": "HasPart", "dst": "shell"}]}


@pytest.fixture
def world(tmp_path: Path) -> Iterator[tuple[Engine, dict[str, str]]]:
    eng = open_engine(Settings(data_dir=tmp_path / "data", starter_knowledge="none"))
    eng.kb.submit("trust", {"source": "beta", "trust": 0.8}, source="admin")
    a, b = (s.id for s in submit_feeds(eng.kb, [ALPHA, BETA]))
    fb = eng.kb.submit("feedback", {"target": {"handle": "egg"}, "verdict": "approve",
                                    "user": "u"}, source="u").id
    eng.drain()
    yield eng, {"a": a, "b": b, "fb": fb}
    eng.close()


def test_a_node_explained_entry_by_entry(world):
    eng, ids = world
    a, b = ids["a"], ids["b"]
    got = explain(eng.builder, "egg")
    at = {d: eng.kb.get(d).received_at for d in (a, b)}
    assert got == {
        "handle": "egg", "exists": True, "name": "egg", "type": "Concept",
        "history": [
            {"doc": a, "op": "+n", "handle": "egg"},
            {"doc": a, "op": "+e", "src": "egg", "type": "HasAttribute", "dst": "fragile"},
            {"doc": b, "op": "~n", "handle": "egg"},
            {"doc": b, "op": "+e", "src": "egg", "type": "HasPart", "dst": "shell"},
            {"doc": b, "op": "resolve", "ref": "e",
             "reason": "name: none of its context is in the graph yet", "score": 0.0,
             "candidates": [["egg", 0.0]]},
            {"doc": ids["fb"], "op": "fb", "verdict": "approve", "handle": "egg"},
        ],
        "edge_ops": 2,
        # 1 - (1 - 0.6)(1 - 0.8) = 0.92; one approval: (0.92 * 2 + 1) / (2 + 1) = 0.946667
        "belief": pytest.approx(0.946667, abs=1e-6),
        "belief_model": {"sources": {"alpha": 0.6, "beta": 0.8}, "prior_noisy_or": 0.92,
                         "prior_strength": 2.0, "approvals": 1, "disapprovals": 0,
                         "posterior": 0.946667},
        "mentions": [{"doc": b, "source": "beta", "ref": "e", "context": ["shell", "yolk"]}],
        "degree": 2,
        "edges": [
            {"src": "egg", "type": "HasAttribute", "dst": "fragile", "belief": 0.6,
             "props": {}, "sources": [a]},
            {"src": "egg", "type": "HasPart", "dst": "shell", "belief": 0.8, "props": {},
             "sources": [b]},
        ],
        "evidence": {
            a: {"kind": "feed", "source": "alpha", "source_url": "http://a.example/1",
                "feed_type": "Object Attributes", "format": "native",
                "keywords": ["food", "shell"], "received_at": at[a]},
            b: {"kind": "feed", "source": "beta", "source_url": "", "feed_type": "",
                "format": "native", "keywords": [], "received_at": at[b]},
        },
    }


def test_edge_operations_are_counted_past_the_limit_but_not_listed(world):
    eng, ids = world
    got = explain(eng.builder, "egg", max_edge_ops=1)
    assert got["edge_ops"] == 2
    assert [h["op"] for h in got["history"]] == ["+n", "+e", "~n", "resolve", "fb"]
    assert [e["type"] for e in got["edges"]] == ["HasAttribute"]
    assert list(got["evidence"]) == [ids["a"], ids["b"]]  # the node's own sources


def test_a_deleted_node_still_has_its_history(world):
    eng, ids = world
    gone = eng.kb.submit("edit", {"op": "delete_node", "node": {"handle": "shell"}},
                         source="u").id
    eng.drain()
    got = explain(eng.builder, "shell")
    assert got == {"handle": "shell", "exists": False, "edge_ops": 2, "history": [
        {"doc": ids["b"], "op": "+n", "handle": "shell"},
        {"doc": ids["b"], "op": "+e", "src": "egg", "type": "HasPart", "dst": "shell"},
        {"doc": gone, "op": "-e", "src": "egg", "type": "HasPart", "dst": "shell"},
        {"doc": gone, "op": "-n", "handle": "shell"}]}
    assert explain(eng.builder, "never-there") is None


def test_a_merge_in_the_history_is_shown_without_its_before_image(world):
    eng, _ = world
    doc = eng.kb.submit("feed", {"source": "x", "nodes": [{"handle": "eggs"}]}, source="x").id
    info = {"id": "op-m1", "src": "eggs", "into": "egg", "score": 0.9,
            "before": {"nodes": [["eggs", {}]]}, "after": {"nodes": []}}
    eng.kb.mark_applied(doc, [InferenceOp("merge", info)])
    assert explain(eng.builder, "egg")["history"][-1] == {
        "doc": doc, "op": "merge", "id": "op-m1", "src": "eggs", "into": "egg", "score": 0.9}


def test_evidence_of_reads_back_pointers_from_body_or_meta(world):
    eng, ids = world
    kb = eng.kb
    meta_only = kb.submit("feed", {"source": "m", "nodes": [{"handle": "m"}]}, source="m",
                          meta={"source_url": "http://meta.example", "format": "legacy"}).id
    odd = kb.submit("feed", {"source": "o", "props": {"keywords": "not a list"},
                             "nodes": [{"handle": "o"}]}, source="o").id
    flat = kb.submit("feed", {"source": "p", "props": ["not", "a", "dict"],
                              "nodes": [{"handle": "p"}]}, source="p").id
    got = evidence_of(kb, [meta_only, "0" * 32, meta_only, odd, flat])
    assert list(got) == [meta_only, odd, flat]  # once each, in order; unknown ids skipped
    assert (got[meta_only]["source_url"], got[meta_only]["format"]) == (
        "http://meta.example", "legacy")
    assert got[odd]["keywords"] == [] and got[odd]["format"] == ""
    assert got[flat]["keywords"] == [] and got[flat]["kind"] == "feed"


def test_evidence_is_bounded(world):
    eng, _ = world
    subs = eng.kb.submit_many([("feed", {"source": "s", "nodes": [{"handle": f"n{i}"}]}, "s",
                                None, None) for i in range(MAX_EVIDENCE_DOCS + 1)])
    got: dict[str, Any] = evidence_of(eng.kb, [s.id for s in subs])
    assert list(got) == [s.id for s in subs[:MAX_EVIDENCE_DOCS]]


def test_twenty_edge_operations_are_listed_by_default(world):
    eng, _ = world
    hub = {"source": "hub", "nodes": [{"handle": "hub"}, *({"handle": f"s{i}"} for i in range(21))],
           "edges": [{"src": "hub", "type": "HasPart", "dst": f"s{i}"} for i in range(21)]}
    submit_feeds(eng.kb, [hub])
    eng.drain()
    got = explain(eng.builder, "hub")
    assert got["edge_ops"] == 21 and len(got["edges"]) == 20
    assert sum(1 for h in got["history"] if h["op"] == "+e") == 20


def test_a_source_document_the_kb_does_not_hold_shows_as_unknown(world):
    eng, ids = world
    [node] = eng.store.get_nodes(["fragile"]).values()
    eng.store.put_nodes([replace(node, sources=[*node.sources, "f" * 32])])
    got = explain(eng.builder, "fragile")
    assert got["belief_model"]["sources"] == {"?": 0.6, "alpha": 0.6}


def test_incoming_edges_rounding_and_unknown_mention_sources(world):
    eng, ids = world
    got = explain(eng.builder, "fragile")
    assert [(e["src"], e["dst"]) for e in got["edges"]] == [("egg", "fragile")]  # incoming
    eng.kb.submit("trust", {"source": "odd", "trust": 0.1234567}, source="admin")
    submit_feeds(eng.kb, [{"source": "odd", "nodes": [{"handle": "odd"}]}])
    eng.drain()
    assert explain(eng.builder, "odd")["belief_model"]["prior_noisy_or"] == 0.123457
    [egg] = eng.store.get_nodes(["egg"]).values()
    eng.store.put_nodes([replace(egg, mentions=[*egg.mentions, ["e" * 32, "x", ["y"]]])])
    mentions = explain(eng.builder, "egg")["mentions"]
    assert mentions[-1] == {"doc": "e" * 32, "source": "?", "ref": "x", "context": ["y"]}


def test_evidence_prefers_the_body_and_reads_a_body_that_is_not_an_object(world):
    eng, _ = world
    both = eng.kb.submit("feed", {"source": "b", "source_url": "http://body.example",
                                  "nodes": [{"handle": "b"}]}, source="b",
                         meta={"source_url": "http://meta.example"}).id
    listed = eng.kb.submit("feed", ["not", "an", "object"], source="l",  # type: ignore[arg-type]
                           meta={"source_url": "http://meta.example"}).id
    got = evidence_of(eng.kb, [both, listed])
    assert got[both]["source_url"] == "http://body.example"
    assert got[listed]["source_url"] == "http://meta.example" and got[listed]["keywords"] == []
