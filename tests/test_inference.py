"""Inference: lemmatization, beliefs under feedback and trust (incremental = rebuild),
reversible merge / split, the CLI commands, and the WordNet names-only evaluation on a slice."""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from engine.belief import noisy_or, posterior
from engine.builder import GraphBuilder
from engine.inference import get_morphy, merge_nodes, split_node
from engine.inference.operations import UndoConflict, undo_record
from engine.memory import MemoryStore
from engine.model import Edge, Node
from engine.runtime import Engine
from engine.settings import Settings
from engine.store import graph_signature
from ingest.parser import submit_feeds

ROOT = Path(__file__).resolve().parent.parent
WORDNET = Path("/usr/share/wordnet")
needs_wordnet = pytest.mark.skipif(not (WORDNET / "data.noun").exists(),
                                   reason="WordNet 3.0 (wordnet-base) is not installed")


@pytest.fixture
def engine(tmp_path: Path) -> Iterator[Engine]:
    eng = Engine(Settings(data_dir=tmp_path / "data", starter_knowledge="none"))
    yield eng
    eng.close()


def feed(source: str, nodes: list[dict[str, Any]], edges: list[tuple[str, str, str]]
         ) -> dict[str, Any]:
    return {"source": source, "nodes": nodes,
            "edges": [{"src": a, "type": t, "dst": b} for a, t, b in edges]}


def submit(engine: Engine, kind: str, body: dict[str, Any], source: str = "admin") -> str:
    doc_id = engine.kb.submit(kind, body, source=source).id
    engine.drain()
    doc = engine.kb.get(doc_id)
    assert doc is not None and doc.status == "applied", doc and doc.reason
    return doc_id


# -- morphology -------------------------------------------------------------------------------
@needs_wordnet
def test_morphy_exceptions_rules_and_collocations():
    m = get_morphy(str(WORDNET))
    assert m.lemma("mice") == "mouse" and m.lemma("geese") == "goose"  # noun.exc
    assert m.lemma("boxes") == "box" and m.lemma("dishes") == "dish"  # suffix rules
    assert m.lemma("Coffee cups") == "coffee_cup"  # collocation: the head noun
    assert m.lemma("glass") == "glass"  # a lemma already: no rule applied
    assert m.lemma("ran", "v") == "run" and m.lemma("running", "v") == "run"
    assert m.lemma("img3.jpg") == "img3.jpg"  # unknown words keep their key
    assert "glass" in m.base_forms("glasses")


# -- beliefs ----------------------------------------------------------------------------------
def test_beliefs_move_with_feedback_and_trust_and_rebuild_identically(engine):
    submit_feeds(engine.kb, [
        feed("alpha", [{"handle": "egg"}, {"handle": "fragile"}], [("egg", "HasAttribute",
                                                                     "fragile")]),
        feed("beta", [{"handle": "egg"}, {"handle": "fragile"}], [("egg", "HasAttribute",
                                                                    "fragile")]),
        feed("alpha", [{"handle": "egg"}, {"handle": "round"}], [("egg", "HasAttribute",
                                                                  "round")]),
    ])
    engine.drain()
    key = ("egg", "HasAttribute", "fragile")
    store = engine.store
    two, one = store.get_edges([key])[key], store.get_edges([("egg", "HasAttribute",
                                                              "round")])
    one_edge = next(iter(one.values()))
    assert two.belief == posterior(noisy_or([0.6, 0.6])) > one_edge.belief == 0.6
    target = {"src": key[0], "type": key[1], "dst": key[2]}
    for verdict, n in (("approve", 1), ("success", 2), ("failure", 3)):
        submit(engine, "feedback", {"target": target, "verdict": verdict, "user": "u",
                                    "nonce": str(n)})
    edge = store.get_edges([key])[key]
    assert (edge.approvals, edge.disapprovals) == (2, 1)
    assert edge.belief == posterior(noisy_or([0.6, 0.6]), 2, 1)
    # an admin trusts beta less: every belief resting on beta is recomputed
    submit(engine, "trust", {"source": "beta", "trust": 0.1, "user": "admin", "nonce": "1"})
    edge = store.get_edges([key])[key]
    assert edge.belief == posterior(noisy_or([0.6, 0.1]), 2, 1)
    assert engine.kb.trust()["beta"] == 0.1
    live = graph_signature(store)
    engine.rebuild()
    assert graph_signature(engine.store) == live


def test_bad_trust_is_rejected(engine):
    doc_id = engine.kb.submit("trust", {"source": "x", "trust": 2}, source="admin").id
    engine.drain()
    doc = engine.kb.get(doc_id)
    assert doc.status == "rejected" and "[0, 1]" in doc.reason


def test_a_feeds_own_mentions_prop_survives_and_bookkeeping_stays_out_of_answers(engine):
    import rql

    own = {"mentions": ["a user prop"], "color": "red"}
    submit_feeds(engine.kb, [
        feed("a", [{"ref": "cup", "name": "cup", "context": ["coffee"], "props": own}], []),
        feed("b", [{"ref": "cup", "name": "cups", "context": ["coffee", "saucer"]}], []),
    ])
    engine.drain()
    [node] = list(engine.store.iter_nodes())
    assert node.props == own and len(node.mentions) == 2
    [value] = rql.execute(engine.store, "fetch ({name: 'cup'})")["result"]
    assert value["props"] == own and "mentions" not in value
    from engine.inference.explain import explain

    got = explain(engine.builder, node.handle)
    assert [m["context"] for m in got["mentions"]] == [["coffee"], ["coffee", "saucer"]]


# -- operations -------------------------------------------------------------------------------
def small_graph() -> MemoryStore:
    store = MemoryStore()
    mentions = {"plant": [["d1", "p", ["tree", "leaf"]], ["d2", "p", ["factory", "worker"]]],
                "plant.concept": [["d3", "p", ["tree", "root"]]]}
    store.put_nodes(Node(h, "plant" if h.startswith("plant") else h, sources=sources,
                         mentions=mentions.get(h, []))
                    for h, sources in (("plant", ["d1", "d2"]), ("plant.concept", ["d3"]),
                                       ("tree", ["d1", "d3"]), ("leaf", ["d1"]),
                                       ("factory", ["d2"]), ("root", ["d3"])))
    store.put_edges([Edge("plant", "IsTypeOf", "tree", sources=["d1"], approvals=2),
                     Edge("plant", "HasPart", "leaf", sources=["d1"]),
                     Edge("plant", "IsTypeOf", "factory", sources=["d2"]),
                     Edge("plant.concept", "IsTypeOf", "tree", sources=["d3"]),
                     Edge("plant.concept", "HasPart", "root", sources=["d3"])])
    return store


def test_split_then_merge_and_undo_restore_exactly():
    store = small_graph()
    start = graph_signature(store)

    def belief(item: Node | Edge) -> float:  # each document its own source, trust 0.6
        return posterior(noisy_or(0.6 for _ in set(item.sources)), item.approvals,
                         item.disapprovals)

    rec1 = split_node(store, "plant", frozenset({"d2"}), at=5.0, belief=belief,
                      new_handle="plant.concept.2")
    assert {e.key for e in store.neighbors("plant.concept.2", direction="both")} == {
        ("plant.concept.2", "IsTypeOf", "factory")}
    mid = graph_signature(store)
    rec2 = merge_nodes(store, "plant.concept", "plant", at=6.0, belief=belief)
    tree = store.get_edges([("plant", "IsTypeOf", "tree")])[("plant", "IsTypeOf", "tree")]
    assert tree.sources == ["d1", "d3"] and tree.approvals == 2  # evidence accumulated
    assert "plant.concept" not in {n.handle for n in store.iter_nodes()}
    with pytest.raises(UndoConflict):
        undo_record(store, rec1)  # the merge touched the same records since
    undo_record(store, rec2)
    assert graph_signature(store) == mid
    undo_record(store, rec1)
    assert graph_signature(store) == start


# -- CLI --------------------------------------------------------------------------------------
def test_cli_explain_undo_trust(tmp_path, monkeypatch):
    from api.cli import app

    sys.path.insert(0, str(ROOT / "tests"))
    import test_inference_fig63 as fig

    monkeypatch.setenv("ROBOBRAIN_STARTER_KNOWLEDGE", "none")
    runner = CliRunner()
    base = ["--data-dir", str(tmp_path / "d")]
    for i, f in enumerate((fig.CUP, fig.CUP_IMAGES, fig.MUG)):
        path = tmp_path / f"f{i}.json"
        path.write_text(json.dumps(f))
        assert runner.invoke(app, [*base, "ingest", str(path)]).exit_code == 0
    got = runner.invoke(app, [*base, "explain", "mug", "--json"])
    assert got.exit_code == 0, got.output
    info = json.loads(got.stdout)
    merge = next(h for h in info["history"] if h["op"] == "merge")
    assert merge["into"] == "mug" and info["belief_model"]["prior_noisy_or"] > 0.6
    assert runner.invoke(app, [*base, "explain", "no-such-node"]).exit_code == 4
    assert runner.invoke(app, [*base, "undo", "ffffffffff"]).exit_code == 4
    assert runner.invoke(app, [*base, "undo", merge["id"]]).exit_code == 0
    assert runner.invoke(app, [*base, "undo", merge["id"]]).exit_code == 3  # already undone
    got = runner.invoke(app, [*base, "trust", "hallucinating-humans", "0.9"])
    assert got.exit_code == 0 and "recomputed" in got.output
    assert runner.invoke(app, [*base, "trust", "x", "1.5"]).exit_code == 3


# -- WordNet names-only, on a slice -----------------------------------------------------------
AMBIGUOUS = ["plant.n.01", "plant.n.02", "bank.n.01", "bank.n.02", "bass.n.01", "bass.n.07",
             "crane.n.04", "crane.n.05", "mug.n.04", "cup.n.01"]


@needs_wordnet
def test_wordnet_names_only_beats_both_baselines(tmp_path):
    sys.path.insert(0, str(ROOT / "bench"))
    import inference_eval as ev

    from engine.kb import KB

    kb = KB(tmp_path / "kb.sqlite")
    t0 = time.perf_counter()
    result, runs, _ = ev.wordnet_part(kb, WORDNET, limit=1500, seeds=AMBIGUOUS, chunk_size=150,
                                      log=lambda _: None)
    m = result["methods"]
    assert result["polysemous_mentions"] > 150
    f1 = {k: v["polysemous"]["b3_f1"] for k, v in m.items()}
    assert f1["inference"] > f1["never_merge"] + 0.02
    assert f1["inference"] > f1["merge_same_name"] + 0.2
    assert m["inference"]["polysemous"]["pair_f1"] > 0.7
    # rebuild: the same documents applied again in order give the same graph
    again = ev.Run("inference", kb, WORDNET)
    again.apply(d for d in kb.list_documents(limit=10_000))
    assert graph_signature(again.store) == graph_signature(runs["inference"].store)
    assert time.perf_counter() - t0 < 60
    kb.close()


@needs_wordnet
def test_exact_handle_feeds_take_the_core_path(tmp_path):
    """Plain WordNet (exact handles): no resolution op, and the graph the core builder makes."""
    from engine.kb import KB
    from ingest.wordnet import wordnet_feeds

    kb = KB(tmp_path / "kb.sqlite")
    subs = submit_feeds(kb, list(wordnet_feeds(WORDNET, seeds=AMBIGUOUS, limit=300)))
    docs = [kb.get(s.id) for s in subs]
    from engine.inference import InferenceBuilder

    a, b = MemoryStore(), MemoryStore()
    inf = InferenceBuilder(kb, a, wordnet_dir=WORDNET)
    ops = [op for d in docs for op in inf.apply(d)]
    core = [op for d in docs for op in GraphBuilder(kb, b).apply(d)]
    assert ops == core and not any(op.kind == "=n" for op in ops)
    assert graph_signature(a) == graph_signature(b)
    kb.close()
